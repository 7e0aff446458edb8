/* http_api.c: the coordinator's HTTP/JSON API, first part (cv_http_api.h).
 * libmicrohttpd runs without threads of its own and is driven by
 * cv_http_api_run from the daemon's loop; every handler builds its whole
 * response from the farm's and the worker server's state at that moment. */
#include "cv_http_api.h"

#include <arpa/inet.h>
#include <jansson.h>
#include <microhttpd.h>
#include <netinet/in.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_LIST 4096

struct cv_http_api {
  struct MHD_Daemon *d;
  cv_farm *farm;
  cv_worker_server *workers;
  const cv_auth_key *token;
  uint16_t port;
  uint64_t requests;
};

/* ---- responses ---- */

static enum MHD_Result send_text(struct MHD_Connection *c, unsigned code, const char *type,
                                 char *body /* taken */) {
  struct MHD_Response *r =
      MHD_create_response_from_buffer(strlen(body), body, MHD_RESPMEM_MUST_FREE);
  if (!r) {
    free(body);
    return MHD_NO;
  }
  MHD_add_response_header(r, "Content-Type", type);
  MHD_add_response_header(r, "Cache-Control", "no-store");
  enum MHD_Result ok = MHD_queue_response(c, code, r);
  MHD_destroy_response(r);
  return ok;
}

static enum MHD_Result send_json(struct MHD_Connection *c, unsigned code, json_t *j /* taken */) {
  char *text = j ? json_dumps(j, JSON_COMPACT) : NULL;
  json_decref(j);
  if (!text) return MHD_NO;
  size_t n = strlen(text);
  char *body = malloc(n + 2);
  if (!body) {
    free(text);
    return MHD_NO;
  }
  memcpy(body, text, n);
  body[n] = '\n';
  body[n + 1] = '\0';
  free(text);
  return send_text(c, code, "application/json", body);
}

static enum MHD_Result send_error(struct MHD_Connection *c, unsigned code, const char *message) {
  return send_json(c, code, json_pack("{s:s}", "error", message));
}

/* ---- handlers ---- */

static json_t *job_json(const cv_http_api *a, uint64_t id) {
  cv_farm_job_status st;
  if (cv_farm_job_status_get(a->farm, id, &st)) return NULL;
  const char *state = st.done ? "done" : st.cancelled ? "cancelled" : "running";
  return json_pack("{s:I, s:s, s:i, s:i, s:i, s:I, s:I, s:I}", "id", (json_int_t)id, "state", state,
                   "spp", (int)st.spp, "spp_done", (int)st.spp_merged, "pass", (int)st.pass,
                   "units_merged", (json_int_t)st.units_merged, "duplicates",
                   (json_int_t)st.duplicates, "reassigned", (json_int_t)st.reassigned);
}

static enum MHD_Result get_jobs(cv_http_api *a, struct MHD_Connection *c) {
  static uint64_t ids[MAX_LIST];
  size_t n = cv_farm_job_ids(a->farm, ids, MAX_LIST);
  json_t *list = json_array();
  for (size_t i = 0; i < n && i < MAX_LIST; i++) json_array_append_new(list, job_json(a, ids[i]));
  return send_json(c, MHD_HTTP_OK, json_pack("{s:o}", "jobs", list));
}

static enum MHD_Result get_workers(cv_http_api *a, struct MHD_Connection *c) {
  static cv_worker_info w[MAX_LIST];
  size_t n = cv_worker_server_list(a->workers, w, MAX_LIST);
  json_t *list = json_array();
  for (size_t i = 0; i < n && i < MAX_LIST; i++)
    json_array_append_new(
        list, json_pack("{s:I, s:s, s:s, s:i, s:f}", "id", (json_int_t)w[i].worker_id, "name",
                        w[i].name, "address", w[i].peer, "cores", (int)w[i].cores,
                        "connected_seconds", (double)w[i].connected_ms / 1000.0));
  return send_json(c, MHD_HTTP_OK, json_pack("{s:o}", "workers", list));
}

/* Prometheus text format 0.0.4. */
static enum MHD_Result get_metrics(cv_http_api *a, struct MHD_Connection *c) {
  static uint64_t ids[MAX_LIST];
  size_t n = cv_farm_job_ids(a->farm, ids, MAX_LIST), running = 0;
  uint64_t merged = 0, duplicates = 0, reassigned = 0;
  for (size_t i = 0; i < n && i < MAX_LIST; i++) {
    cv_farm_job_status st;
    if (cv_farm_job_status_get(a->farm, ids[i], &st)) continue;
    running += !st.done && !st.cancelled;
    merged += st.units_merged;
    duplicates += st.duplicates;
    reassigned += st.reassigned;
  }
  char *body = NULL;
  if (asprintf(&body,
               "# HELP converged_workers Authenticated worker connections.\n"
               "# TYPE converged_workers gauge\nconverged_workers %zu\n"
               "# HELP converged_jobs Jobs known to the coordinator.\n"
               "# TYPE converged_jobs gauge\nconverged_jobs %zu\n"
               "# HELP converged_jobs_running Jobs neither done nor cancelled.\n"
               "# TYPE converged_jobs_running gauge\nconverged_jobs_running %zu\n"
               "# HELP converged_units_merged_total Unit results merged.\n"
               "# TYPE converged_units_merged_total counter\nconverged_units_merged_total %llu\n"
               "# HELP converged_unit_duplicates_total Late duplicate results dropped.\n"
               "# TYPE converged_unit_duplicates_total counter\n"
               "converged_unit_duplicates_total %llu\n"
               "# HELP converged_units_reassigned_total Units handed out again.\n"
               "# TYPE converged_units_reassigned_total counter\n"
               "converged_units_reassigned_total %llu\n"
               "# HELP converged_http_requests_total HTTP requests served.\n"
               "# TYPE converged_http_requests_total counter\nconverged_http_requests_total "
               "%llu\n",
               cv_worker_server_workers(a->workers), n, running, (unsigned long long)merged,
               (unsigned long long)duplicates, (unsigned long long)reassigned,
               (unsigned long long)a->requests) < 0)
    return MHD_NO;
  return send_text(c, MHD_HTTP_OK, "text/plain; version=0.0.4", body);
}

/* 1 if the request carries the API token as a Bearer token. */
static int authorized(const cv_http_api *a, struct MHD_Connection *c) {
  const char *h = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Authorization");
  if (!h || strncmp(h, "Bearer ", 7) != 0) return 0;
  return cv_auth_token_matches(a->token, h + 7, strlen(h + 7));
}

/* The job id of /api/jobs/ID[/rest], with rest pointing after it. */
static int parse_job_path(const char *url, uint64_t *id, const char **rest) {
  const char *p = url + strlen("/api/jobs/");
  if (*p < '1' || *p > '9') return 0;
  uint64_t v = 0;
  for (; *p >= '0' && *p <= '9'; p++) {
    if (v > (UINT64_MAX - 9) / 10) return 0;
    v = v * 10 + (uint64_t)(*p - '0');
  }
  *id = v;
  *rest = p;
  return 1;
}

static enum MHD_Result handle(void *cls, struct MHD_Connection *c, const char *url,
                              const char *method, const char *version, const char *upload,
                              size_t *upload_size, void **state) {
  (void)version;
  (void)upload;
  cv_http_api *a = cls;
  /* The first call only announces the request; bodies are not read yet. */
  if (!*state) {
    *state = a;
    return MHD_YES;
  }
  if (*upload_size) {
    *upload_size = 0; /* no endpoint takes a body yet: drained, then refused */
    return MHD_YES;
  }
  a->requests++;
  int get = strcmp(method, "GET") == 0, post = strcmp(method, "POST") == 0;
  if (strcmp(url, "/api/jobs") == 0) {
    if (!get) return send_error(c, MHD_HTTP_METHOD_NOT_ALLOWED, "use GET on /api/jobs");
    return get_jobs(a, c);
  }
  if (strcmp(url, "/api/workers") == 0) {
    if (!get) return send_error(c, MHD_HTTP_METHOD_NOT_ALLOWED, "use GET on /api/workers");
    return get_workers(a, c);
  }
  if (strcmp(url, "/metrics") == 0) {
    if (!get) return send_error(c, MHD_HTTP_METHOD_NOT_ALLOWED, "use GET on /metrics");
    return get_metrics(a, c);
  }
  if (strncmp(url, "/api/jobs/", 10) == 0) {
    uint64_t id;
    const char *rest;
    char msg[160];
    if (!parse_job_path(url, &id, &rest))
      return send_error(c, MHD_HTTP_BAD_REQUEST, "a job id is a positive whole number");
    if (strcmp(rest, "") == 0) {
      if (!get) return send_error(c, MHD_HTTP_METHOD_NOT_ALLOWED, "use GET on a job");
      json_t *j = job_json(a, id);
      if (!j) {
        snprintf(msg, sizeof msg, "no job %llu", (unsigned long long)id);
        return send_error(c, MHD_HTTP_NOT_FOUND, msg);
      }
      return send_json(c, MHD_HTTP_OK, j);
    }
    if (strcmp(rest, "/cancel") == 0) {
      if (!post) return send_error(c, MHD_HTTP_METHOD_NOT_ALLOWED, "use POST to cancel a job");
      if (!authorized(a, c))
        return send_error(c, MHD_HTTP_UNAUTHORIZED,
                          "writes need 'Authorization: Bearer TOKEN' with the daemon's API token");
      cv_error err = {0};
      int rc = cv_farm_cancel_job(a->farm, id, &err);
      if (rc == CV_ENOTFOUND) return send_error(c, MHD_HTTP_NOT_FOUND, err.message);
      if (rc) return send_error(c, MHD_HTTP_CONFLICT, err.message);
      return send_json(c, MHD_HTTP_OK, job_json(a, id));
    }
  }
  char msg[200];
  snprintf(msg, sizeof msg, "no such endpoint: %s %.100s", method, url);
  return send_error(c, MHD_HTTP_NOT_FOUND, msg);
}

/* ---- life cycle ---- */

int cv_http_api_new(const char *listen, cv_farm *farm, cv_worker_server *workers,
                    const cv_auth_key *token, cv_http_api **out, cv_error *err) {
  char host[64];
  const char *colon = listen ? strrchr(listen, ':') : NULL;
  if (!colon || (size_t)(colon - listen) >= sizeof host || !colon[1])
    return cv_error_set(err, CV_EINVAL, listen, 0,
                        "HTTP address must be HOST:PORT, e.g. 127.0.0.1:8470");
  memcpy(host, listen, (size_t)(colon - listen));
  host[colon - listen] = '\0';
  char *end;
  long port = strtol(colon + 1, &end, 10);
  if (*end || port < 0 || port > 65535)
    return cv_error_set(err, CV_EINVAL, listen, 0, "HTTP port must be 0 to 65535");
  struct sockaddr_storage ss;
  memset(&ss, 0, sizeof ss);
  unsigned flags = MHD_USE_ERROR_LOG;
  size_t hl = strlen(host);
  if (hl >= 2 && host[0] == '[' && host[hl - 1] == ']') {
    host[hl - 1] = '\0';
    struct sockaddr_in6 *a6 = (struct sockaddr_in6 *)&ss;
    a6->sin6_family = AF_INET6;
    a6->sin6_port = htons((uint16_t)port);
    if (inet_pton(AF_INET6, host + 1, &a6->sin6_addr) != 1)
      return cv_error_set(err, CV_EINVAL, listen, 0, "not a numeric IPv6 address");
    flags |= MHD_USE_IPv6;
  } else {
    struct sockaddr_in *a4 = (struct sockaddr_in *)&ss;
    a4->sin_family = AF_INET;
    a4->sin_port = htons((uint16_t)port);
    if (inet_pton(AF_INET, host, &a4->sin_addr) != 1)
      return cv_error_set(err, CV_EINVAL, listen, 0, "not a numeric IPv4 address");
  }
  cv_http_api *a = calloc(1, sizeof *a);
  if (!a) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  a->farm = farm;
  a->workers = workers;
  a->token = token;
  a->d = MHD_start_daemon(flags, (uint16_t)port, NULL, NULL, handle, a, MHD_OPTION_SOCK_ADDR,
                          (struct sockaddr *)&ss, MHD_OPTION_CONNECTION_LIMIT, (unsigned)256,
                          MHD_OPTION_CONNECTION_TIMEOUT, (unsigned)30, MHD_OPTION_END);
  if (!a->d) {
    free(a);
    return cv_error_set(err, CV_EIO, listen, 0, "cannot serve HTTP there (address in use?)");
  }
  const union MHD_DaemonInfo *info = MHD_get_daemon_info(a->d, MHD_DAEMON_INFO_BIND_PORT);
  a->port = info ? info->port : (uint16_t)port;
  *out = a;
  return CV_OK;
}

void cv_http_api_run(cv_http_api *a) {
  if (a) MHD_run(a->d);
}

uint16_t cv_http_api_port(const cv_http_api *a) { return a->port; }

void cv_http_api_free(cv_http_api *a) {
  if (!a) return;
  MHD_stop_daemon(a->d);
  free(a);
}
