/* cv_http_api.h: the coordinator's HTTP/JSON API (libmicrohttpd, jansson):
 * uploading scenes, submitting jobs (to an error goal or a sample count),
 * reading jobs and workers, a job's EXR and PNG preview, cancelling a job,
 * Prometheus metrics. Served from the daemon's own loop (no thread of its own: the
 * farm and the worker server are not shared across threads), so a request
 * waits at most one loop round. Writes need `Authorization: Bearer TOKEN`.
 * Errors are JSON `{"error": "..."}` with the right 4xx. Connections are
 * limited per client address and in all, and one whose request headers are
 * not in by the header deadline is closed, so clients that connect and stall
 * cannot lock the others out. HTTP_API.md lists the endpoints. */
#ifndef CV_HTTP_API_H
#define CV_HTTP_API_H

#include "cv_auth.h"
#include "cv_error.h"
#include "cv_farm.h"
#include "cv_jobs.h"
#include "cv_store.h"
#include "cv_worker_server.h"

#include <stdint.h>

typedef struct cv_http_api cv_http_api;

#define CV_HTTP_DEFAULT_MAX_UPLOAD (512ull << 20)
/* Connections at once, from all clients and from one address: one client
 * cannot take more than its share, and the daemon's file descriptors stay
 * well inside its limit (CONFIG.md). */
#define CV_HTTP_DEFAULT_MAX_CONNECTIONS 1024u
#define CV_HTTP_DEFAULT_MAX_CONNECTIONS_PER_IP 32u
/* A request's headers must be in within this of the connection's start
 * (or of the previous request's end on a kept-alive one). */
#define CV_HTTP_DEFAULT_HEADER_TIMEOUT_MS 5000u
/* Unfinished (queued, running, analysing) jobs of the API token. */
#define CV_HTTP_DEFAULT_MAX_QUEUED_JOBS 64u

/* Everything borrowed must outlive the API. */
typedef struct cv_http_api_config {
  const char *listen; /* "HOST:PORT", numeric IPv4 or [IPv6]; port 0: any */
  cv_jobs *jobs;
  cv_farm *farm;
  cv_worker_server *workers;
  cv_store *store;
  const cv_auth_key *token;
  const char *state_dir;     /* uploaded scenes go to STATE/scenes/ */
  uint64_t max_upload_bytes; /* a scene upload; 0: CV_HTTP_DEFAULT_MAX_UPLOAD */
  /* 0 for each: its CV_HTTP_DEFAULT_... */
  uint32_t max_connections, max_connections_per_ip;
  uint32_t header_timeout_ms;
  uint32_t max_queued_jobs;
} cv_http_api_config;

/* Listens. *out is new (cv_http_api_free). Returns 0, CV_EINVAL or CV_EIO
 * with err. */
int cv_http_api_new(const cv_http_api_config *config, cv_http_api **out, cv_error *err);

/* Serves whatever requests are ready, without blocking. */
void cv_http_api_run(cv_http_api *a);

uint16_t cv_http_api_port(const cv_http_api *a);

/* A descriptor that is readable when cv_http_api_run has work (a request
 * came in), for the daemon's loop to poll; -1 where MHD has no epoll. */
int cv_http_api_wake_fd(const cv_http_api *a);

void cv_http_api_free(cv_http_api *a);

#endif
