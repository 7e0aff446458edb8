/* http_api.c: the coordinator's HTTP/JSON API, first part (cv_http_api.h).
 * libmicrohttpd runs without threads of its own and is driven by
 * cv_http_api_run from the daemon's loop; every handler builds its whole
 * response from the farm's and the worker server's state at that moment. */
#include "cv_http_api.h"

#include "cv_image.h"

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
#define MAX_BODY 65536 /* bytes of a request body (a job spec) */

struct cv_http_api {
  struct MHD_Daemon *d;
  cv_farm *farm;
  cv_worker_server *workers;
  const cv_auth_key *token;
  const char *state_dir;
  long started; /* names this process's outputs: job ids start again at 1 */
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

/* One request's body, gathered over the upload callbacks. */
typedef struct request {
  char *body;
  size_t len;
  int too_big;
} request;

static void request_done(void *cls, struct MHD_Connection *c, void **state,
                         enum MHD_RequestTerminationCode why) {
  (void)cls;
  (void)c;
  (void)why;
  request *r = *state;
  if (r) free(r->body);
  free(r);
  *state = NULL;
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

/* A whole number field of the job object in [lo, hi], or the default. */
static int int_field(json_t *o, const char *key, long long lo, long long hi, long long def,
                     long long *out, char *msg, size_t size) {
  json_t *v = json_object_get(o, key);
  if (!v) {
    *out = def;
    return 0;
  }
  if (!json_is_integer(v) || json_integer_value(v) < lo || json_integer_value(v) > hi) {
    snprintf(msg, size, "'%s' must be a whole number from %lld to %lld", key, lo, hi);
    return -1;
  }
  *out = json_integer_value(v);
  return 0;
}

static int hex_hash(const char *text, unsigned char hash[CV_WIRE_HASH_BYTES]) {
  if (strlen(text) != 2 * CV_WIRE_HASH_BYTES) return 0;
  for (int i = 0; i < CV_WIRE_HASH_BYTES; i++) {
    unsigned v;
    if (sscanf(text + 2 * i, "%2x", &v) != 1 || !strchr("0123456789abcdef", text[2 * i]) ||
        !strchr("0123456789abcdef", text[2 * i + 1]))
      return 0;
    hash[i] = (unsigned char)v;
  }
  return 1;
}

/* POST /api/jobs: a job of a built-in scene or of a registered scene hash,
 * to a sample count. Every field is checked before anything is stored. */
static enum MHD_Result post_job(cv_http_api *a, struct MHD_Connection *c, const request *r) {
  char msg[256];
  json_error_t jerr;
  json_t *o = json_loadb(r->body ? r->body : "", r->len, JSON_REJECT_DUPLICATES, &jerr);
  if (!o) {
    snprintf(msg, sizeof msg, "the job is not valid JSON: %s (line %d, column %d)", jerr.text,
             jerr.line, jerr.column);
    return send_error(c, MHD_HTTP_BAD_REQUEST, msg);
  }
  static const char *const known[] = {"scene",    "spp",       "width",    "height",
                                      "seed",     "max_depth", "priority", "tile",
                                      "unit_spp", "pass_spp",  "goal"};
  const char *key;
  json_t *val;
  enum MHD_Result done = MHD_NO;
  int bad = !json_is_object(o);
  if (bad) snprintf(msg, sizeof msg, "the job must be a JSON object");
  json_object_foreach(o, key, val) {
    int ok = 0;
    for (size_t i = 0; i < sizeof known / sizeof known[0]; i++) ok |= strcmp(key, known[i]) == 0;
    if (!ok && !bad) {
      snprintf(msg, sizeof msg, "unknown field '%.100s'", key);
      bad = 1;
    }
  }
  if (!bad && json_object_get(o, "goal")) {
    snprintf(msg, sizeof msg, "error goals are not served over HTTP yet: give \"spp\"");
    bad = 1;
  }
  json_t *scene = json_object_get(o, "scene");
  if (!bad && !json_is_string(scene)) {
    snprintf(msg, sizeof msg, "'scene' (a built-in scene name or a scene's SHA-256) is required");
    bad = 1;
  }
  long long spp = 0, w, h, seed, depth, prio, tile, unit, pass;
  cv_farm_job_spec d;
  cv_farm_job_spec_default(&d);
  if (!bad && !json_object_get(o, "spp")) {
    snprintf(msg, sizeof msg, "'spp' is required");
    bad = 1;
  }
  if (!bad)
    bad = int_field(o, "spp", 1, CV_WIRE_MAX_SPP, 0, &spp, msg, sizeof msg) ||
          int_field(o, "width", 1, CV_WIRE_MAX_IMAGE_SIDE, d.width, &w, msg, sizeof msg) ||
          int_field(o, "height", 1, CV_WIRE_MAX_IMAGE_SIDE, d.height, &h, msg, sizeof msg) ||
          int_field(o, "seed", 0, 0x7FFFFFFF, (long long)d.seed, &seed, msg, sizeof msg) ||
          int_field(o, "max_depth", 1, 1024, d.max_depth, &depth, msg, sizeof msg) ||
          int_field(o, "priority", -100, 100, d.priority, &prio, msg, sizeof msg) ||
          int_field(o, "tile", 8, 256, d.tile, &tile, msg, sizeof msg) ||
          int_field(o, "unit_spp", 1, 4096, d.unit_spp, &unit, msg, sizeof msg) ||
          int_field(o, "pass_spp", 1, CV_WIRE_MAX_SPP, d.pass_spp, &pass, msg, sizeof msg);
  if (bad) {
    done = send_error(c, MHD_HTTP_BAD_REQUEST, msg);
    json_decref(o);
    return done;
  }
  cv_farm_job_spec spec = d;
  cv_error err = {0};
  const char *name = json_string_value(scene);
  int rc;
  if (hex_hash(name, spec.scene_hash)) {
    uint64_t size;
    rc = cv_farm_scene_path(a->farm, spec.scene_hash, &size) ? CV_OK : CV_ENOTFOUND;
    if (rc) cv_error_set(&err, rc, name, 0, "no scene of that hash");
  } else {
    char dir[4096];
    snprintf(dir, sizeof dir, "%s/scenes", a->state_dir);
    if (mkdir(dir, 0700) != 0 && errno != EEXIST)
      rc = cv_error_set(&err, CV_EIO, dir, 0, "cannot create: %s", strerror(errno));
    else
      rc = cv_farm_add_builtin_scene(a->farm, dir, name, spec.scene_hash, &err);
  }
  uint64_t id = 0;
  if (!rc) {
    spec.width = (uint32_t)w;
    spec.height = (uint32_t)h;
    spec.seed = (uint64_t)seed;
    spec.max_depth = (uint16_t)depth;
    spec.spp = (uint32_t)spp;
    spec.pass_spp = (uint32_t)pass;
    spec.tile = (uint32_t)tile;
    spec.unit_spp = (uint32_t)unit;
    spec.priority = (int)prio;
    rc = cv_farm_add_job(a->farm, &spec, &id, &err);
  }
  json_decref(o);
  if (rc == CV_ENOTFOUND) return send_error(c, MHD_HTTP_NOT_FOUND, err.message);
  if (rc == CV_EIO || rc == CV_ENOMEM)
    return send_error(c, MHD_HTTP_INTERNAL_SERVER_ERROR, err.message);
  if (rc) return send_error(c, MHD_HTTP_BAD_REQUEST, err.message);
  return send_json(c, MHD_HTTP_CREATED, job_json(a, id));
}

/* GET /api/jobs/{id}/result.exr: the merged frame of a done job. */
static enum MHD_Result get_result(cv_http_api *a, struct MHD_Connection *c, uint64_t id) {
  cv_farm_job_status st;
  char msg[200];
  if (cv_farm_job_status_get(a->farm, id, &st)) {
    snprintf(msg, sizeof msg, "no job %llu", (unsigned long long)id);
    return send_error(c, MHD_HTTP_NOT_FOUND, msg);
  }
  if (!st.done) {
    snprintf(msg, sizeof msg, "job %llu is %s: %u of %u spp", (unsigned long long)id,
             st.cancelled ? "cancelled" : "not done", st.spp_merged, st.spp);
    return send_error(c, MHD_HTTP_CONFLICT, msg);
  }
  char path[4200];
  /* HTTP jobs are not persisted yet, so ids restart with the daemon: the
   * file name carries this process's start so a new job 1 never serves an
   * old job 1's file. */
  snprintf(path, sizeof path, "%s/jobs/http-%ld-%ld-%llu.exr", a->state_dir, a->started,
           (long)getpid(), (unsigned long long)id);
  struct stat sb;
  if (stat(path, &sb) != 0) {
    /* Written once, on the first request after the job is done. */
    char dir[4200];
    snprintf(dir, sizeof dir, "%s/jobs", a->state_dir);
    (void)mkdir(dir, 0700);
    cv_image img;
    cv_error err = {0};
    int rc = cv_image_from_moments(&img, cv_farm_job_frame(a->farm, id), &err);
    if (!rc) {
      rc = cv_exr_write(path, &img, &err);
      cv_image_free(&img);
    }
    if (rc) return send_error(c, MHD_HTTP_INTERNAL_SERVER_ERROR, err.message);
    if (stat(path, &sb) != 0) return send_error(c, MHD_HTTP_INTERNAL_SERVER_ERROR, "no output");
  }
  int fd = open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) return send_error(c, MHD_HTTP_INTERNAL_SERVER_ERROR, "cannot open the output");
  struct MHD_Response *resp = MHD_create_response_from_fd((size_t)sb.st_size, fd);
  if (!resp) {
    close(fd);
    return MHD_NO;
  }
  MHD_add_response_header(resp, "Content-Type", "image/x-exr");
  enum MHD_Result ok = MHD_queue_response(c, MHD_HTTP_OK, resp);
  MHD_destroy_response(resp);
  return ok;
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
  /* The first call only announces the request; the body comes in pieces. */
  if (!*state) {
    *state = calloc(1, sizeof(request));
    return *state ? MHD_YES : MHD_NO;
  }
  request *r = *state;
  if (*upload_size) {
    if (!r->too_big && r->len + *upload_size <= MAX_BODY) {
      char *grown = realloc(r->body, r->len + *upload_size + 1);
      if (!grown) return MHD_NO;
      memcpy(grown + r->len, upload, *upload_size);
      r->body = grown;
      r->len += *upload_size;
      r->body[r->len] = '\0';
    } else {
      r->too_big = 1; /* drained, then refused */
    }
    *upload_size = 0;
    return MHD_YES;
  }
  if (r->too_big) return send_error(c, MHD_HTTP_CONTENT_TOO_LARGE, "request body over 64 KiB");
  a->requests++;
  int get = strcmp(method, "GET") == 0, post = strcmp(method, "POST") == 0;
  if (strcmp(url, "/api/jobs") == 0) {
    if (post) {
      if (!authorized(a, c))
        return send_error(c, MHD_HTTP_UNAUTHORIZED,
                          "writes need 'Authorization: Bearer TOKEN' with the daemon's API token");
      return post_job(a, c, r);
    }
    if (!get) return send_error(c, MHD_HTTP_METHOD_NOT_ALLOWED, "use GET or POST on /api/jobs");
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
    if (strcmp(rest, "/result.exr") == 0) {
      if (!get) return send_error(c, MHD_HTTP_METHOD_NOT_ALLOWED, "use GET on a result");
      return get_result(a, c, id);
    }
    if (strcmp(rest, "/cancel") == 0) {
      if (!post) return send_error(c, MHD_HTTP_METHOD_NOT_ALLOWED, "use POST to cancel a job");
      if (!authorized(a, c))
        return send_error(c, MHD_HTTP_UNAUTHORIZED,
                          "writes need 'Authorization: Bearer TOKEN' with the daemon's API token");
      cv_error err = {0};
      static cv_unit leased[MAX_LIST];
      size_t count = 0;
      int rc = cv_farm_cancel_job(a->farm, id, leased, MAX_LIST, &count, &err);
      /* Their workers can stop now (beyond MAX_LIST, their results are
       * dropped when they come). */
      if (!rc)
        cv_worker_server_cancel_units(a->workers, leased, count < MAX_LIST ? count : MAX_LIST);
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
                    const cv_auth_key *token, const char *state_dir, cv_http_api **out,
                    cv_error *err) {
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
  a->state_dir = state_dir;
  a->started = (long)time(NULL);
  a->d = MHD_start_daemon(flags, (uint16_t)port, NULL, NULL, handle, a, MHD_OPTION_SOCK_ADDR,
                          (struct sockaddr *)&ss, MHD_OPTION_CONNECTION_LIMIT, (unsigned)256,
                          MHD_OPTION_CONNECTION_TIMEOUT, (unsigned)30, MHD_OPTION_NOTIFY_COMPLETED,
                          request_done, NULL, MHD_OPTION_END);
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
