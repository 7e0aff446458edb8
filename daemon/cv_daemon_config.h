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
/* 4096 x 4096: about 17 GB at the peak of its analysis (CONFIG.md). */
#define CV_CONFIG_DEFAULT_MAX_JOB_PIXELS (4096ull * 4096)

typedef struct cv_daemon_config {
  char state[CV_CONFIG_PATH_MAX];             /* state folder (required) */
  char http[CV_CONFIG_ADDRESS_MAX];           /* HOST:PORT, "" = no HTTP API */
  char workers_listen[CV_CONFIG_ADDRESS_MAX]; /* HOST:PORT */
  char secret_file[CV_CONFIG_PATH_MAX];       /* "" = STATE/worker-secret */
  char token_file[CV_CONFIG_PATH_MAX];        /* "" = STATE/token */
  uint32_t heartbeat_ms, lease_ms;
  uint32_t max_workers;                 /* worker connections at once */
  uint64_t max_upload_bytes;            /* one scene upload */
  char denoiser[64];                    /* "" = the default */
  int analysis_threads;                 /* 0 = all cores */
  uint32_t max_http_connections;        /* HTTP connections at once, from all clients */
  uint32_t max_http_connections_per_ip; /* from one client address */
  uint32_t http_header_timeout_ms;      /* a request's headers must be in by then */
  uint64_t max_job_pixels;              /* width x height of one job */
  uint32_t max_queued_jobs;             /* unfinished jobs of the API token */
} cv_daemon_config;

/* File descriptors the process keeps beside its connections: stdio, the
 * listening sockets, epoll and wake descriptors, sqlite's three files, the
 * state lock, checkpoints and outputs being written, an upload's files. */
#define CV_CONFIG_SPARE_FDS 64

/* Loopback addresses 127.0.0.1:8470 (HTTP) and :8471 (workers),
 * heartbeats 1 s, leases 10 s, 1024 workers, uploads up to 512 MiB, 1024
 * HTTP connections (32 from one address, headers within 5 s), jobs of up
 * to 16 Mpixel, 64 unfinished jobs. */
void cv_daemon_config_default(cv_daemon_config *c);

/* Reads the JSON object at path over c: keys state, http, workers_listen,
 * secret_file, token_file, heartbeat_ms, lease_ms, max_workers,
 * max_upload_bytes, denoiser, analysis_threads, max_http_connections,
 * max_http_connections_per_ip, http_header_timeout_ms, max_job_pixels,
 * max_queued_jobs. CV_EIO, CV_EPARSE or CV_EINVAL with a message naming
 * the key. */
int cv_daemon_config_load(const char *path, cv_daemon_config *c, cv_error *err);

/* The settings' own consistency (lease longer than the heartbeat, a state
 * folder given, the per-address HTTP limit within the global one). */
int cv_daemon_config_check(const cv_daemon_config *c, cv_error *err);

/* The file descriptors the settings may need at once: two per HTTP
 * connection (its socket and a file it is sent), one per worker
 * connection, CV_CONFIG_SPARE_FDS. */
uint64_t cv_daemon_config_fds_needed(const cv_daemon_config *c);

#endif
