/* cv_http_api.h: the coordinator's HTTP/JSON API (libmicrohttpd, jansson),
 * first part: submitting jobs of built-in or registered scenes, reading
 * jobs and workers, a done job's EXR, cancelling a job, Prometheus
 * metrics. Served from the daemon's own loop (no thread of its own: the
 * farm and the worker server are not shared across threads), so a request
 * waits at most one loop round. Writes need `Authorization: Bearer TOKEN`.
 * Errors are JSON `{"error": "..."}` with the right 4xx. HTTP_API.md lists
 * the endpoints. */
#ifndef CV_HTTP_API_H
#define CV_HTTP_API_H

#include "cv_auth.h"
#include "cv_error.h"
#include "cv_farm.h"
#include "cv_worker_server.h"

#include <stdint.h>

typedef struct cv_http_api cv_http_api;

/* Listens on listen ("HOST:PORT", numeric IPv4 or [IPv6]; port 0: any).
 * farm, workers, token and state_dir (the daemon's state folder: scenes and
 * outputs go under it) are borrowed and must outlive the API. *out is new
 * (cv_http_api_free). Returns 0, CV_EINVAL or CV_EIO with err. */
int cv_http_api_new(const char *listen, cv_farm *farm, cv_worker_server *workers,
                    const cv_auth_key *token, const char *state_dir, cv_http_api **out,
                    cv_error *err);

/* Serves whatever requests are ready, without blocking. */
void cv_http_api_run(cv_http_api *a);

uint16_t cv_http_api_port(const cv_http_api *a);

void cv_http_api_free(cv_http_api *a);

#endif
