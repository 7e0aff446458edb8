/* http_api.c: the coordinator's HTTP/JSON API (cv_http_api.h).
 * libmicrohttpd runs without threads of its own and is driven by
 * cv_http_api_run from the daemon's loop; every handler builds its whole
 * response from the jobs', farm's and worker server's state at that
 * moment. */
#include "cv_http_api.h"

#include "cv_image.h"
#include "cv_scene_upload.h"
#include "upload_queue.h"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <jansson.h>
#include <microhttpd.h>
#include <netinet/in.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define MAX_LIST 4096
#define MAX_BODY 65536 /* bytes of a request body other than a scene upload */

struct cv_http_api {
  struct MHD_Daemon *d;
  cv_http_api_config cfg;
  uint16_t port;
  uint64_t requests;
  cv__upload_queue *uploads;
  char scenes_dir[4200];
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

/* One request's body, gathered over the upload callbacks, up to limit
 * bytes (a scene upload may be large, anything else is small). */
typedef struct request {
  char *body;
  size_t len, cap, limit;
  int too_big;
  int unauthorized;      /* a write without the token: its body is drained, not kept */
  cv__upload_task *task; /* a scene upload being checked (its connection suspended) */
} request;

static void request_done(void *cls, struct MHD_Connection *c, void **state,
                         enum MHD_RequestTerminationCode why) {
  (void)cls;
  (void)c;
  (void)why;
  request *r = *state;
  if (r) {
    free(r->body);
    free(r->task);
  }
  free(r);
  *state = NULL;
}

/* ---- handlers ---- */

static enum MHD_Result get_jobs(cv_http_api *a, struct MHD_Connection *c) {
  static uint64_t ids[MAX_LIST];
  size_t n = cv_jobs_ids(a->cfg.jobs, ids, MAX_LIST);
  json_t *list = json_array();
  for (size_t i = 0; i < n && i < MAX_LIST; i++)
    json_array_append_new(list, cv_jobs_json(a->cfg.jobs, ids[i], 0));
  return send_json(c, MHD_HTTP_OK, json_pack("{s:o}", "jobs", list));
}

static enum MHD_Result get_workers(cv_http_api *a, struct MHD_Connection *c) {
  static cv_worker_info w[MAX_LIST];
  size_t n = cv_worker_server_list(a->cfg.workers, w, MAX_LIST);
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
  size_t n = cv_jobs_ids(a->cfg.jobs, ids, MAX_LIST);
  uint64_t merged = 0, duplicates = 0, reassigned = 0, failures = 0;
  for (size_t i = 0; i < n && i < MAX_LIST; i++) {
    cv_farm_job_status st;
    if (cv_farm_job_status_get(a->cfg.farm, ids[i], &st)) continue;
    merged += st.units_merged;
    duplicates += st.duplicates;
    reassigned += st.reassigned;
    failures += st.unit_failures;
  }
  cv_jobs_totals t;
  cv_jobs_get_totals(a->cfg.jobs, &t);
  char *body = NULL;
  if (asprintf(&body,
               "# HELP converged_workers Authenticated worker connections.\n"
               "# TYPE converged_workers gauge\nconverged_workers %zu\n"
               "# HELP converged_jobs Jobs known to the coordinator, by state.\n"
               "# TYPE converged_jobs gauge\n"
               "converged_jobs{state=\"active\"} %zu\nconverged_jobs{state=\"done\"} %zu\n"
               "converged_jobs{state=\"cancelled\"} %zu\nconverged_jobs{state=\"failed\"} %zu\n"
               "# HELP converged_passes_analysed_total Passes denoised and estimated.\n"
               "# TYPE converged_passes_analysed_total counter\n"
               "converged_passes_analysed_total %llu\n"
               "# HELP converged_units_merged_total Unit results merged (jobs of this run).\n"
               "# TYPE converged_units_merged_total counter\nconverged_units_merged_total %llu\n"
               "# HELP converged_unit_duplicates_total Late duplicate results dropped.\n"
               "# TYPE converged_unit_duplicates_total counter\n"
               "converged_unit_duplicates_total %llu\n"
               "# HELP converged_units_reassigned_total Units handed out again.\n"
               "# TYPE converged_units_reassigned_total counter\n"
               "converged_units_reassigned_total %llu\n"
               "# HELP converged_unit_failures_total UNIT_FAILED reports from workers.\n"
               "# TYPE converged_unit_failures_total counter\n"
               "converged_unit_failures_total %llu\n"
               "# HELP converged_http_requests_total HTTP requests served.\n"
               "# TYPE converged_http_requests_total counter\nconverged_http_requests_total "
               "%llu\n",
               cv_worker_server_workers(a->cfg.workers), t.active, t.done, t.cancelled, t.failed,
               (unsigned long long)t.passes_analysed, (unsigned long long)merged,
               (unsigned long long)duplicates, (unsigned long long)reassigned,
               (unsigned long long)failures, (unsigned long long)a->requests) < 0)
    return MHD_NO;
  return send_text(c, MHD_HTTP_OK, "text/plain; version=0.0.4", body);
}

/* An error of ours as the HTTP status it means. */
static unsigned status_of(int rc) {
  switch (rc) {
    case CV_ENOTFOUND:
      return MHD_HTTP_NOT_FOUND;
    case CV_ELIMIT:
      return MHD_HTTP_CONTENT_TOO_LARGE;
    case CV_EIO:
    case CV_ENOMEM:
    case CV_EINTERNAL:
      return MHD_HTTP_INTERNAL_SERVER_ERROR;
    default:
      return MHD_HTTP_BAD_REQUEST;
  }
}

/* POST /api/jobs: every field checked (cv_job_spec_parse) before anything
 * is stored. */
static enum MHD_Result post_job(cv_http_api *a, struct MHD_Connection *c, const request *r) {
  cv_job_spec spec;
  cv_error err = {0};
  int rc = cv_job_spec_parse(r->body, r->len, &spec, &err);
  uint64_t id = 0;
  if (!rc) rc = cv_jobs_submit(a->cfg.jobs, &spec, &id, &err);
  if (rc) return send_error(c, status_of(rc), err.message);
  return send_json(c, MHD_HTTP_CREATED, cv_jobs_json(a->cfg.jobs, id, 1));
}

/* GET /api/jobs/{id}/result.exr or /preview.png: a file of the job's. */
static enum MHD_Result get_output(cv_http_api *a, struct MHD_Connection *c, uint64_t id,
                                  const char *kind) {
  char why[300];
  const char *path = cv_jobs_output(a->cfg.jobs, id, kind, why, sizeof why);
  if (!path)
    return send_error(c, strncmp(why, "no job", 6) == 0 ? MHD_HTTP_NOT_FOUND : MHD_HTTP_CONFLICT,
                      why);
  int fd = open(path, O_RDONLY | O_CLOEXEC);
  struct stat sb;
  if (fd < 0 || fstat(fd, &sb) != 0) {
    if (fd >= 0) close(fd);
    return send_error(c, MHD_HTTP_INTERNAL_SERVER_ERROR, "cannot open the output");
  }
  struct MHD_Response *resp = MHD_create_response_from_fd((size_t)sb.st_size, fd);
  if (!resp) {
    close(fd);
    return MHD_NO;
  }
  MHD_add_response_header(resp, "Content-Type",
                          strcmp(kind, "exr") == 0 ? "image/x-exr" : "image/png");
  MHD_add_response_header(resp, "Cache-Control", "no-store");
  enum MHD_Result ok = MHD_queue_response(c, MHD_HTTP_OK, resp);
  MHD_destroy_response(resp);
  return ok;
}

/* POST /api/scenes: a .glb or a tar of a scene folder, checked whole
 * (cv_scene_upload_store) before it is stored and registered with the
 * farm; 201 for a new scene, 200 for one stored already. The check runs on
 * the upload thread with the connection suspended; this is called again
 * when it is resumed, with the task finished. */
static enum MHD_Result post_scene(cv_http_api *a, struct MHD_Connection *c, request *r) {
  if (!r->task) {
    const char *type = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Content-Type");
    const char *kind = NULL;
    if (type && strncmp(type, "model/gltf-binary", 17) == 0) kind = "glb";
    if (type &&
        (strncmp(type, "application/x-tar", 17) == 0 || strncmp(type, "application/tar", 15) == 0))
      kind = "tar";
    if (!kind)
      return send_error(c, MHD_HTTP_UNSUPPORTED_MEDIA_TYPE,
                        "a scene is a .glb (Content-Type: model/gltf-binary) or a tar of an OBJ "
                        "or glTF folder (Content-Type: application/x-tar)");
    r->task = calloc(1, sizeof *r->task);
    if (!r->task) return MHD_NO;
    *r->task = (cv__upload_task){.scenes_dir = a->scenes_dir,
                                 .data = r->body ? r->body : "",
                                 .len = r->len,
                                 .kind = kind,
                                 .max_bytes = a->cfg.max_upload_bytes,
                                 .owner = c};
    MHD_suspend_connection(c);
    cv__upload_queue_submit(a->uploads, r->task);
    return MHD_YES;
  }
  const cv__upload_task *t = r->task;
  const cv_scene_upload_result *up = &t->result;
  cv_error err = t->err;
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  int rc = t->rc;
  if (t->stopped)
    return send_error(c, MHD_HTTP_SERVICE_UNAVAILABLE, cv_error_format(&err, buf, sizeof buf));
  unsigned char hash[CV_WIRE_HASH_BYTES];
  if (!rc) rc = cv_farm_add_scene(a->cfg.farm, up->blob_path, up->entry, hash, &err);
  cv_store_scene row = {up->hex, up->entry, up->blob_path, up->bytes, t->kind, 0};
  struct timespec ts;
  clock_gettime(CLOCK_REALTIME, &ts);
  row.created_ms = (int64_t)ts.tv_sec * 1000 + ts.tv_nsec / 1000000;
  if (!rc) rc = cv_store_scene_put(a->cfg.store, &row, &err);
  if (rc) return send_error(c, status_of(rc), cv_error_format(&err, buf, sizeof buf));
  json_t *bounds = json_pack("[[f,f,f],[f,f,f]]", up->info.bounds_min[0], up->info.bounds_min[1],
                             up->info.bounds_min[2], up->info.bounds_max[0], up->info.bounds_max[1],
                             up->info.bounds_max[2]);
  return send_json(
      c, up->existed ? MHD_HTTP_OK : MHD_HTTP_CREATED,
      json_pack("{s:s, s:s, s:I, s:s, s:I, s:i, s:i, s:i, s:I, s:o}", "scene", up->hex, "kind",
                t->kind, "bytes", (json_int_t)up->bytes, "entry", up->entry, "triangles",
                (json_int_t)up->info.triangles, "meshes", (int)up->info.meshes, "materials",
                (int)up->info.materials, "lights", (int)up->info.punctual_lights,
                "emissive_triangles", (json_int_t)up->info.emissive_triangles, "bounds", bounds));
}

/* 1 if the request carries the API token as a Bearer token. */
static int authorized(const cv_http_api *a, struct MHD_Connection *c) {
  const char *h = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Authorization");
  if (!h || strncmp(h, "Bearer ", 7) != 0) return 0;
  return cv_auth_token_matches(a->cfg.token, h + 7, strlen(h + 7));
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

static enum MHD_Result need_token(struct MHD_Connection *c) {
  return send_error(c, MHD_HTTP_UNAUTHORIZED,
                    "writes need 'Authorization: Bearer TOKEN' with the daemon's API token");
}

/* The body so far plus a piece; over the request's limit it is drained and
 * refused at the end. */
static int take_body(request *r, const char *data, size_t size) {
  if (r->unauthorized) return 0;
  if (r->too_big || size > r->limit - r->len) {
    r->too_big = 1;
    return 0;
  }
  if (r->len + size + 1 > r->cap) {
    size_t cap = r->cap ? r->cap : 65536;
    while (cap < r->len + size + 1) cap *= 2;
    char *grown = realloc(r->body, cap);
    if (!grown) return -1;
    r->body = grown;
    r->cap = cap;
  }
  memcpy(r->body + r->len, data, size);
  r->len += size;
  r->body[r->len] = '\0';
  return 0;
}

static enum MHD_Result handle_job(cv_http_api *a, struct MHD_Connection *c, const char *url,
                                  int get, int post) {
  uint64_t id;
  const char *rest;
  char msg[160];
  if (!parse_job_path(url, &id, &rest))
    return send_error(c, MHD_HTTP_BAD_REQUEST, "a job id is a positive whole number");
  if (strcmp(rest, "") == 0) {
    if (!get) return send_error(c, MHD_HTTP_METHOD_NOT_ALLOWED, "use GET on a job");
    json_t *j = cv_jobs_json(a->cfg.jobs, id, 1);
    if (!j) {
      snprintf(msg, sizeof msg, "no job %llu", (unsigned long long)id);
      return send_error(c, MHD_HTTP_NOT_FOUND, msg);
    }
    return send_json(c, MHD_HTTP_OK, j);
  }
  if (strcmp(rest, "/result.exr") == 0 || strcmp(rest, "/preview.png") == 0) {
    if (!get) return send_error(c, MHD_HTTP_METHOD_NOT_ALLOWED, "use GET on a job's file");
    return get_output(a, c, id, rest[1] == 'r' ? "exr" : "png");
  }
  if (strcmp(rest, "/cancel") == 0) {
    if (!post) return send_error(c, MHD_HTTP_METHOD_NOT_ALLOWED, "use POST to cancel a job");
    if (!authorized(a, c)) return need_token(c);
    cv_error err = {0};
    static cv_unit leased[MAX_LIST];
    size_t count = 0;
    int rc = cv_jobs_cancel(a->cfg.jobs, id, leased, MAX_LIST, &count, &err);
    /* Their workers can stop now (beyond MAX_LIST, their results are
     * dropped when they come). */
    if (!rc)
      cv_worker_server_cancel_units(a->cfg.workers, leased, count < MAX_LIST ? count : MAX_LIST);
    if (rc == CV_ENOTFOUND) return send_error(c, MHD_HTTP_NOT_FOUND, err.message);
    if (rc) return send_error(c, MHD_HTTP_CONFLICT, err.message);
    return send_json(c, MHD_HTTP_OK, cv_jobs_json(a->cfg.jobs, id, 1));
  }
  snprintf(msg, sizeof msg, "no such endpoint under a job: %.100s", rest);
  return send_error(c, MHD_HTTP_NOT_FOUND, msg);
}

static enum MHD_Result handle(void *cls, struct MHD_Connection *c, const char *url,
                              const char *method, const char *version, const char *upload,
                              size_t *upload_size, void **state) {
  (void)version;
  cv_http_api *a = cls;
  /* The first call only announces the request; the body comes in pieces. */
  if (!*state) {
    request *r = calloc(1, sizeof(request));
    if (!r) return MHD_NO;
    r->limit = strcmp(url, "/api/scenes") == 0 ? a->cfg.max_upload_bytes : MAX_BODY;
    /* The token before the body: a write without it is refused as such,
     * whatever its size, and its body is never held. */
    r->unauthorized = strcmp(method, "POST") == 0 && !authorized(a, c);
    *state = r;
    return MHD_YES;
  }
  request *r = *state;
  if (*upload_size) {
    if (take_body(r, upload, *upload_size)) return MHD_NO;
    *upload_size = 0;
    return MHD_YES;
  }
  if (!r->task) a->requests++; /* not again when a checked upload resumes */
  int get = strcmp(method, "GET") == 0, post = strcmp(method, "POST") == 0;
  int write = post && (strcmp(url, "/api/jobs") == 0 || strcmp(url, "/api/scenes") == 0 ||
                       (strncmp(url, "/api/jobs/", 10) == 0 && strstr(url, "/cancel")));
  if (write && r->unauthorized) return need_token(c);
  if (r->too_big) {
    char msg[160];
    snprintf(msg, sizeof msg, "request body over the limit of %zu bytes", r->limit);
    return send_error(c, MHD_HTTP_CONTENT_TOO_LARGE, msg);
  }
  if (strcmp(url, "/api/jobs") == 0) {
    if (post) return authorized(a, c) ? post_job(a, c, r) : need_token(c);
    if (!get) return send_error(c, MHD_HTTP_METHOD_NOT_ALLOWED, "use GET or POST on /api/jobs");
    return get_jobs(a, c);
  }
  if (strcmp(url, "/api/scenes") == 0) {
    if (!post) return send_error(c, MHD_HTTP_METHOD_NOT_ALLOWED, "use POST on /api/scenes");
    return authorized(a, c) ? post_scene(a, c, r) : need_token(c);
  }
  if (strcmp(url, "/api/workers") == 0) {
    if (!get) return send_error(c, MHD_HTTP_METHOD_NOT_ALLOWED, "use GET on /api/workers");
    return get_workers(a, c);
  }
  if (strcmp(url, "/metrics") == 0) {
    if (!get) return send_error(c, MHD_HTTP_METHOD_NOT_ALLOWED, "use GET on /metrics");
    return get_metrics(a, c);
  }
  if (strncmp(url, "/api/jobs/", 10) == 0) return handle_job(a, c, url, get, post);
  char msg[200];
  snprintf(msg, sizeof msg, "no such endpoint: %s %.100s", method, url);
  return send_error(c, MHD_HTTP_NOT_FOUND, msg);
}

/* ---- life cycle ---- */

int cv_http_api_new(const cv_http_api_config *cfg, cv_http_api **out, cv_error *err) {
  const char *listen = cfg->listen;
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
  unsigned flags = MHD_USE_ERROR_LOG | MHD_ALLOW_SUSPEND_RESUME;
  /* One epoll fd for all of MHD's sockets: the daemon's loop polls it with
   * the workers' (cv_http_api_wake_fd), so a request wakes it at once. */
  if (MHD_is_feature_supported(MHD_FEATURE_EPOLL) == MHD_YES) flags |= MHD_USE_EPOLL;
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
  a->cfg = *cfg;
  if (!a->cfg.max_upload_bytes) a->cfg.max_upload_bytes = CV_HTTP_DEFAULT_MAX_UPLOAD;
  snprintf(a->scenes_dir, sizeof a->scenes_dir, "%s/scenes", cfg->state_dir);
  int rc = cv__upload_queue_new(&a->uploads, err);
  if (rc) {
    free(a);
    return rc;
  }
  a->d = MHD_start_daemon(flags, (uint16_t)port, NULL, NULL, handle, a, MHD_OPTION_SOCK_ADDR,
                          (struct sockaddr *)&ss, MHD_OPTION_CONNECTION_LIMIT, (unsigned)256,
                          /* 512 KiB read per connection per loop round (the default 32 KiB
                           * took uploads in at about 1.4 MB/s). */
                          MHD_OPTION_CONNECTION_MEMORY_LIMIT, (size_t)(512u << 10),
                          MHD_OPTION_CONNECTION_TIMEOUT, (unsigned)30, MHD_OPTION_NOTIFY_COMPLETED,
                          request_done, NULL, MHD_OPTION_END);
  if (!a->d) {
    cv__upload_queue_free(a->uploads);
    free(a);
    return cv_error_set(err, CV_EIO, listen, 0, "cannot serve HTTP there (address in use?)");
  }
  const union MHD_DaemonInfo *info = MHD_get_daemon_info(a->d, MHD_DAEMON_INFO_BIND_PORT);
  a->port = info ? info->port : (uint16_t)port;
  *out = a;
  return CV_OK;
}

/* Connections whose uploads were checked go on (their handler is called
 * again in this MHD_run). */
static void resume_checked_uploads(cv_http_api *a) {
  for (cv__upload_task *t = cv__upload_queue_finished(a->uploads), *next; t; t = next) {
    next = t->next;
    MHD_resume_connection(t->owner);
  }
}

void cv_http_api_run(cv_http_api *a) {
  if (!a) return;
  resume_checked_uploads(a);
  MHD_run(a->d);
}

uint16_t cv_http_api_port(const cv_http_api *a) { return a->port; }

int cv_http_api_wake_fd(const cv_http_api *a) {
  if (!a) return -1;
  const union MHD_DaemonInfo *info = MHD_get_daemon_info(a->d, MHD_DAEMON_INFO_EPOLL_FD);
  return info ? info->epoll_fd : -1;
}

void cv_http_api_free(cv_http_api *a) {
  if (!a) return;
  /* Suspended connections must be resumed before MHD stops: those waiting
   * are refused (503), the one being checked is let finish. */
  cv__upload_queue_stop(a->uploads);
  resume_checked_uploads(a);
  MHD_run(a->d);
  MHD_stop_daemon(a->d);
  cv__upload_queue_free(a->uploads);
  free(a);
}
