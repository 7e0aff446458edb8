/* cv_daemon_config.h: converged's settings: a JSON config file (--config)
 * and the command-line flags on top of it. Every key is checked (type,
 * range) and an unknown key is refused, so a typo is an error at start,
 * not a setting silently ignored. CONFIG.md documents the keys. */
#ifndef CV_DAEMON_CONFIG_H
#define CV_DAEMON_CONFIG_H

#include "cv_error.h"

#include <stdint.h>

#define CV_CONFIG_PATH_MAX 4000
#define CV_CONFIG_ADDRESS_MAX 128

typedef struct cv_daemon_config {
  char state[CV_CONFIG_PATH_MAX];             /* state folder (required) */
  char http[CV_CONFIG_ADDRESS_MAX];           /* HOST:PORT, "" = no HTTP API */
  char workers_listen[CV_CONFIG_ADDRESS_MAX]; /* HOST:PORT */
  char secret_file[CV_CONFIG_PATH_MAX];       /* "" = STATE/worker-secret */
  char token_file[CV_CONFIG_PATH_MAX];        /* "" = STATE/token */
  uint32_t heartbeat_ms, lease_ms;
  uint32_t max_workers;      /* worker connections at once */
  uint64_t max_upload_bytes; /* one scene upload */
  char denoiser[64];         /* "" = the default */
  int analysis_threads;      /* 0 = all cores */
} cv_daemon_config;

/* Loopback addresses 127.0.0.1:8470 (HTTP) and :8471 (workers),
 * heartbeats 1 s, leases 10 s, 1024 workers, uploads up to 512 MiB. */
void cv_daemon_config_default(cv_daemon_config *c);

/* Reads the JSON object at path over c: keys state, http, workers_listen,
 * secret_file, token_file, heartbeat_ms, lease_ms, max_workers,
 * max_upload_bytes, denoiser, analysis_threads. CV_EIO, CV_EPARSE or
 * CV_EINVAL with a message naming the key. */
int cv_daemon_config_load(const char *path, cv_daemon_config *c, cv_error *err);

/* The settings' own consistency (lease longer than the heartbeat, a state
 * folder given). */
int cv_daemon_config_check(const cv_daemon_config *c, cv_error *err);

#endif
