/* http_api.c: the coordinator's HTTP/JSON API (cv_http_api.h).
 * libmicrohttpd runs without threads of its own and is driven by
 * cv_http_api_run from the daemon's loop; every handler builds its whole
 * response from the jobs', farm's and worker server's state at that
 * moment. MHD limits the connections (in all and per address); the header
 * deadline is kept here (header_wait), since MHD's own timeout is one of
 * inactivity, which a client sending a byte now and then never meets. */
#include "cv_http_api.h"

#include "cv_image.h"
#include "cv_monotonic.h"
#include "cv_scene_upload.h"
#include "daemon_log.h"
#include "upload_queue.h"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <jansson.h>
#include <stdarg.h>
#include <microhttpd.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define MAX_LIST 4096
#define MAX_BODY 65536 /* bytes of a request body other than a scene upload */
/* Seconds a connection may idle inside a request (a slow upload, a client
 * reading a large result): MHD's inactivity timeout. */
#define IDLE_TIMEOUT_S 30u
/* libmicrohttpd's messages logged a minute at most: it has one for every
 * connection refused at a limit and every one closed at the deadline, and
 * a flood of connections must not become a flood of log lines. */
#define LOG_BURST 20
#define LOG_WINDOW_S 60.0

/* A connection's socket context (MHD_OPTION_NOTIFY_CONNECTION): linked in
 * the API's list while it waits for a request's headers, so the deadline
 * can be enforced whatever the client sends meanwhile. */
typedef struct header_wait {
  struct header_wait *prev, *next;
  int fd;
  int linked;
  double deadline; /* monotonic seconds */
} header_wait;

struct cv_http_api {
  struct MHD_Daemon *d;
  cv_http_api_config cfg;
  uint16_t port;
  uint64_t requests;
  cv__upload_queue *uploads;
  /* Connections waiting for headers, oldest deadline first: every deadline
   * is its wait's start plus the same timeout, so appending keeps the
   * order and the sweep stops at the first that is not due. */
  header_wait *waits_head, *waits_tail;
  uint64_t header_timeouts; /* connections closed at the deadline */
  double log_window_end;    /* monotonic: LOG_WINDOW_S after its first message */
  unsigned log_lines;       /* MHD's messages in the window */
  unsigned long long log_left_out;
  char scenes_dir[4200];
};

/* MHD_OPTION_EXTERNAL_LOGGER: LOG_BURST lines a window, and how many were
 * left out with the first line of the next. */
static void mhd_log(void *cls, const char *fmt, va_list ap) {
  cv_http_api *a = cls;
  double now = cv__monotonic_seconds();
  if (now >= a->log_window_end) {
    if (a->log_left_out)
      cv__daemon_log("http: %llu more libmicrohttpd messages left out (at most %d a minute)",
                     a->log_left_out, LOG_BURST);
    a->log_window_end = now + LOG_WINDOW_S;
    a->log_lines = 0;
    a->log_left_out = 0;
  }
  if (a->log_lines >= LOG_BURST) {
    a->log_left_out++;
    return;
  }
  a->log_lines++;
  char line[512];
  vsnprintf(line, sizeof line, fmt, ap);
  line[strcspn(line, "\n")] = '\0';
  cv__daemon_log("http: %s", line);
}

/* ---- the header deadline ---- */

static void wait_unlink(cv_http_api *a, header_wait *w) {
  if (!w->linked) return;
  if (w->prev)
    w->prev->next = w->next;
  else
    a->waits_head = w->next;
  if (w->next)
    w->next->prev = w->prev;
  else
    a->waits_tail = w->prev;
  w->prev = w->next = NULL;
  w->linked = 0;
}

static void wait_start(cv_http_api *a, header_wait *w) {
  wait_unlink(a, w);
  w->deadline = cv__monotonic_seconds() + a->cfg.header_timeout_ms / 1000.0;
  w->prev = a->waits_tail;
  if (a->waits_tail)
    a->waits_tail->next = w;
  else
    a->waits_head = w;
  a->waits_tail = w;
  w->linked = 1;
}

static header_wait *wait_of(struct MHD_Connection *c) {
  const union MHD_ConnectionInfo *info =
      MHD_get_connection_info(c, MHD_CONNECTION_INFO_SOCKET_CONTEXT);
  return info ? info->socket_context : NULL;
}

/* MHD_OPTION_NOTIFY_CONNECTION: a connection starts waiting for its first
 * request's headers when it opens, and stops being tracked when it closes. */
static void notify_connection(void *cls, struct MHD_Connection *c, void **socket_context,
                              enum MHD_ConnectionNotificationCode toe) {
  cv_http_api *a = cls;
  header_wait *w = *socket_context;
  if (toe == MHD_CONNECTION_NOTIFY_CLOSED) {
    if (w) wait_unlink(a, w);
    free(w);
    *socket_context = NULL;
    return;
  }
  const union MHD_ConnectionInfo *info =
      MHD_get_connection_info(c, MHD_CONNECTION_INFO_CONNECTION_FD);
  w = calloc(1, sizeof *w);
  if (!w || !info) {
    /* Untracked, it would escape the deadline: refuse it instead. */
    if (info) shutdown(info->connect_fd, SHUT_RDWR);
    free(w);
    return;
  }
  w->fd = info->connect_fd;
  *socket_context = w;
  wait_start(a, w);
}

/* Connections whose deadline has passed are shut down; MHD then reads the
 * end of the stream and closes them in its next run (notify_connection
 * frees their wait). Shut down, not closed: the descriptor stays MHD's
 * until then. */
static void close_overdue(cv_http_api *a) {
  double now = cv__monotonic_seconds();
  while (a->waits_head && a->waits_head->deadline <= now) {
    header_wait *w = a->waits_head;
    wait_unlink(a, w);
    shutdown(w->fd, SHUT_RDWR);
    a->header_timeouts++;
  }
}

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

/* MHD_OPTION_NOTIFY_COMPLETED: a kept-alive connection now waits for its
 * next request's headers, with a deadline of its own (a connection that is
 * closing is unlinked again in notify_connection). */
static void request_done(void *cls, struct MHD_Connection *c, void **state,
                         enum MHD_RequestTerminationCode why) {
  (void)why;
  header_wait *w = wait_of(c);
  if (w) wait_start(cls, w);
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
  uint64_t merged = 0, duplicates = 0, reassigned = 0, failures = 0, rejected = 0;
  for (size_t i = 0; i < n && i < MAX_LIST; i++) {
    cv_farm_job_status st;
    if (cv_farm_job_status_get(a->cfg.farm, ids[i], &st)) continue;
    merged += st.units_merged;
    duplicates += st.duplicates;
    reassigned += st.reassigned;
    failures += st.unit_failures;
    rejected += st.rejected_samples;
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
               "# HELP converged_rejected_samples_total Non-finite samples workers rejected "
               "in merged units (jobs of this run).\n"
               "# TYPE converged_rejected_samples_total counter\n"
               "converged_rejected_samples_total %llu\n"
               "# HELP converged_http_requests_total HTTP requests served.\n"
               "# TYPE converged_http_requests_total counter\nconverged_http_requests_total "
               "%llu\n"
               "# HELP converged_http_header_timeouts_total Connections closed because a "
               "request's headers were not in by the header deadline.\n"
               "# TYPE converged_http_header_timeouts_total counter\n"
               "converged_http_header_timeouts_total %llu\n",
               cv_worker_server_workers(a->cfg.workers), t.active, t.done, t.cancelled, t.failed,
               (unsigned long long)t.passes_analysed, (unsigned long long)merged,
               (unsigned long long)duplicates, (unsigned long long)reassigned,
               (unsigned long long)failures, (unsigned long long)rejected,
               (unsigned long long)a->requests, (unsigned long long)a->header_timeouts) < 0)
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

/* 1 when the API token has max_queued_jobs unfinished jobs, with a message
 * naming the limit: a client cannot fill the daemon with jobs, each of
 * which holds its frame until it ends. There is one API token, so its jobs
 * are all the daemon's jobs. */
static int queue_full(const cv_http_api *a, char *msg, size_t size) {
  cv_jobs_totals t;
  cv_jobs_get_totals(a->cfg.jobs, &t);
  if (t.active < a->cfg.max_queued_jobs) return 0;
  snprintf(msg, size,
           "the API token has %zu unfinished jobs; the limit of queued jobs per token "
           "(max_queued_jobs) is %u: wait for one to finish or cancel one",
           t.active, (unsigned)a->cfg.max_queued_jobs);
  return 1;
}

/* POST /api/jobs: every field checked (cv_job_spec_parse) and the job
 * within the daemon's limits before anything is stored: 429 over the
 * queue, 422 for a well-formed job over a limit of this daemon's (pixels
 * per job: cv_jobs_submit's CV_ELIMIT), not the 400 of a bad field. */
static enum MHD_Result post_job(cv_http_api *a, struct MHD_Connection *c, const request *r) {
  char msg[300];
  if (queue_full(a, msg, sizeof msg)) return send_error(c, MHD_HTTP_TOO_MANY_REQUESTS, msg);
  cv_job_spec spec;
  cv_error err = {0};
  int rc = cv_job_spec_parse(r->body, r->len, &spec, &err);
  uint64_t id = 0;
  if (!rc) rc = cv_jobs_submit(a->cfg.jobs, &spec, &id, &err);
  if (rc == CV_ELIMIT) return send_error(c, MHD_HTTP_UNPROCESSABLE_CONTENT, err.message);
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
  /* The first call only announces the request; the body comes in pieces.
   * Its headers are in: the deadline is met, and MHD's idle timeout rules
   * until the request ends. */
  if (!*state) {
    header_wait *w = wait_of(c);
    if (w) wait_unlink(a, w);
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

static void apply_defaults(cv_http_api_config *c) {
  if (!c->max_upload_bytes) c->max_upload_bytes = CV_HTTP_DEFAULT_MAX_UPLOAD;
  if (!c->max_connections) c->max_connections = CV_HTTP_DEFAULT_MAX_CONNECTIONS;
  if (!c->max_connections_per_ip)
    c->max_connections_per_ip = CV_HTTP_DEFAULT_MAX_CONNECTIONS_PER_IP;
  if (!c->header_timeout_ms) c->header_timeout_ms = CV_HTTP_DEFAULT_HEADER_TIMEOUT_MS;
  if (!c->max_queued_jobs) c->max_queued_jobs = CV_HTTP_DEFAULT_MAX_QUEUED_JOBS;
}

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
  apply_defaults(&a->cfg);
  snprintf(a->scenes_dir, sizeof a->scenes_dir, "%s/scenes", cfg->state_dir);
  int rc = cv__upload_queue_new(&a->uploads, err);
  if (rc) {
    free(a);
    return rc;
  }
  a->d = MHD_start_daemon(
      /* The logger first: it then takes the messages of the other options too. */
      flags, (uint16_t)port, NULL, NULL, handle, a, MHD_OPTION_EXTERNAL_LOGGER, mhd_log, a,
      MHD_OPTION_SOCK_ADDR, (struct sockaddr *)&ss, MHD_OPTION_CONNECTION_LIMIT,
      (unsigned)a->cfg.max_connections, MHD_OPTION_PER_IP_CONNECTION_LIMIT,
      (unsigned)a->cfg.max_connections_per_ip,
      /* 512 KiB read per connection per loop round (the default 32 KiB
       * took uploads in at about 1.4 MB/s). */
      MHD_OPTION_CONNECTION_MEMORY_LIMIT, (size_t)(512u << 10), MHD_OPTION_CONNECTION_TIMEOUT,
      IDLE_TIMEOUT_S, MHD_OPTION_NOTIFY_CONNECTION, notify_connection, a,
      MHD_OPTION_NOTIFY_COMPLETED, request_done, a, MHD_OPTION_END);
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
  /* After the run: headers that came in by now have been seen. */
  close_overdue(a);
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
