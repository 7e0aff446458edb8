/* cmd_farm.c: `converge submit | status | wait | fetch | cancel`, the
 * farm's client over its HTTP API (HTTP_API.md). The server comes from
 * --server or CONVERGE_SERVER (default http://127.0.0.1:8470), the API
 * token from --token-file or CONVERGE_TOKEN_FILE (needed to submit and to
 * cancel). */
#include "commands.h"

#include "cv_auth.h"
#include "http_client.h"
#include "progress.h"

#include <errno.h>
#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static const char *server_url(const cv_farm_client *c) {
  if (c->server) return c->server;
  const char *env = getenv("CONVERGE_SERVER");
  return env && *env ? env : "http://127.0.0.1:8470";
}

/* Loads the API token into key; 0, or 1 after printing why not. */
static int load_token(const cv_farm_client *c, cv_auth_key *key) {
  const char *path = c->token_file ? c->token_file : getenv("CONVERGE_TOKEN_FILE");
  if (!path || !*path) {
    fprintf(stderr,
            "converge: this needs the API token: --token-file FILE or "
            "CONVERGE_TOKEN_FILE (the daemon's DIR/token)\n");
    return 1;
  }
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  if (cv_auth_key_load(path, key, &err)) {
    fprintf(stderr, "converge: %s\n", cv_error_format(&err, buf, sizeof buf));
    return 1;
  }
  return 0;
}

/* One request; prints the failure (transport or HTTP error with the API's
 * message) and returns 1, or 0 with the reply. */
static int call(const cv_farm_client *c, const char *method, const char *path,
                const cv_auth_key *token, const char *body, cv_http_reply *r) {
  char tok[CV_AUTH_KEY_MAX + 1];
  if (token) {
    memcpy(tok, token->bytes, token->len);
    tok[token->len] = '\0';
  }
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  int rc = cv_http_request(server_url(c), method, path, token ? tok : NULL, body, r, &err);
  if (token) cv_auth_key_wipe((cv_auth_key *)token);
  memset(tok, 0, sizeof tok);
  if (rc) {
    fprintf(stderr, "converge: %s\n", cv_error_format(&err, buf, sizeof buf));
    return 1;
  }
  if (r->status >= 200 && r->status < 300) return 0;
  json_t *j = json_loads((const char *)r->body, 0, NULL);
  const char *msg = j ? json_string_value(json_object_get(j, "error")) : NULL;
  fprintf(stderr, "converge: %s %s: HTTP %d: %s\n", method, path, r->status,
          msg ? msg : "(no message)");
  json_decref(j);
  cv_http_reply_free(r);
  return 1;
}

/* A whole number argument in [lo, hi] into *out: 0, or -1 after printing
 * why not. */
static int number(const char *flag, const char *text, long long lo, long long hi, long long *out) {
  char *end;
  errno = 0;
  long long v = strtoll(text, &end, 10);
  if (errno || end == text || *end || v < lo || v > hi) {
    fprintf(stderr, "converge: %s %s: expected a whole number from %lld to %lld\n", flag, text, lo,
            hi);
    return -1;
  }
  *out = v;
  return 0;
}

static int cmd_submit(const cv_farm_client *c, int argc, char **argv) {
  const char *scene = "cornell-box";
  int scene_given = 0;
  json_t *job = json_object();
  static const struct {
    const char *flag, *key;
    long long lo, hi;
  } fields[] = {{"--spp", "spp", 1, 1 << 24},          {"--width", "width", 1, 16384},
                {"--height", "height", 1, 16384},      {"--seed", "seed", 0, 0x7FFFFFFF},
                {"--max-depth", "max_depth", 1, 1024}, {"--priority", "priority", -100, 100}};
  for (int i = 1; i < argc; i++) {
    int matched = 0;
    for (size_t f = 0; f < sizeof fields / sizeof fields[0]; f++) {
      if (strcmp(argv[i], fields[f].flag) != 0) continue;
      matched = 1;
      if (i + 1 >= argc) {
        fprintf(stderr, "converge submit: %s needs a value\n", argv[i]);
        json_decref(job);
        return 2;
      }
      long long v;
      if (number(fields[f].flag, argv[++i], fields[f].lo, fields[f].hi, &v)) {
        json_decref(job);
        return 2;
      }
      json_object_set_new(job, fields[f].key, json_integer(v));
    }
    if (matched) continue;
    if (strcmp(argv[i], "--goal") == 0) {
      fprintf(stderr,
              "converge submit: --goal: the farm renders to a sample count for now "
              "(give --spp; `converge render --goal` runs goals on this machine)\n");
      json_decref(job);
      return 2;
    }
    if (argv[i][0] == '-' || scene_given) {
      fprintf(stderr, "converge submit: unexpected argument '%s'\n", argv[i]);
      json_decref(job);
      return 2;
    }
    scene = argv[i];
    scene_given = 1;
  }
  if (!json_object_get(job, "spp")) {
    fprintf(stderr, "converge submit: --spp N is required\n");
    json_decref(job);
    return 2;
  }
  json_object_set_new(job, "scene", json_string(scene));
  char *body = json_dumps(job, JSON_COMPACT);
  json_decref(job);
  cv_auth_key token;
  cv_http_reply r;
  int rc = !body || load_token(c, &token) || call(c, "POST", "/api/jobs", &token, body, &r);
  free(body);
  if (rc) return 1;
  json_t *j = json_loads((const char *)r.body, 0, NULL);
  json_t *id = j ? json_object_get(j, "id") : NULL;
  int ok = json_is_integer(id);
  if (ok) printf("%lld\n", (long long)json_integer_value(id));
  json_decref(j);
  cv_http_reply_free(&r);
  return ok ? 0 : 1;
}

/* GET /api/jobs/ID into a parsed object (new), NULL after printing why. */
static json_t *get_job(const cv_farm_client *c, const char *id) {
  char path[64];
  snprintf(path, sizeof path, "/api/jobs/%s", id);
  cv_http_reply r;
  if (call(c, "GET", path, NULL, NULL, &r)) return NULL;
  json_t *j = json_loads((const char *)r.body, 0, NULL);
  cv_http_reply_free(&r);
  if (!j) fprintf(stderr, "converge: the server's reply is not JSON\n");
  return j;
}

static void print_job(json_t *j) {
  printf("job %lld: %s, %lld of %lld spp, pass %lld, %lld units merged\n",
         (long long)json_integer_value(json_object_get(j, "id")),
         json_string_value(json_object_get(j, "state")),
         (long long)json_integer_value(json_object_get(j, "spp_done")),
         (long long)json_integer_value(json_object_get(j, "spp")),
         (long long)json_integer_value(json_object_get(j, "pass")),
         (long long)json_integer_value(json_object_get(j, "units_merged")));
}

/* The job id argument: digits only (the server checks the rest). */
static const char *job_arg(int argc, char **argv, const char *cmd) {
  if (argc != 2 || !argv[1][0] || strspn(argv[1], "0123456789") != strlen(argv[1])) {
    fprintf(stderr, "usage: converge %s ID\n", cmd);
    return NULL;
  }
  return argv[1];
}

static int cmd_status(const cv_farm_client *c, int argc, char **argv) {
  if (argc == 1) {
    cv_http_reply r;
    if (call(c, "GET", "/api/jobs", NULL, NULL, &r)) return 1;
    json_t *j = json_loads((const char *)r.body, 0, NULL);
    cv_http_reply_free(&r);
    json_t *jobs = j ? json_object_get(j, "jobs") : NULL;
    size_t i;
    json_t *v;
    json_array_foreach(jobs, i, v) print_job(v);
    if (!json_array_size(jobs)) printf("no jobs\n");
    json_decref(j);
    return 0;
  }
  const char *id = job_arg(argc, argv, "status");
  if (!id) return 2;
  json_t *j = get_job(c, id);
  if (!j) return 1;
  print_job(j);
  json_decref(j);
  return 0;
}

static int cmd_wait(const cv_farm_client *c, int argc, char **argv) {
  const char *id = job_arg(argc, argv, "wait");
  if (!id) return 2;
  cv_progress p;
  char label[64];
  snprintf(label, sizeof label, "job %s", id);
  cv_progress_start(&p, label);
  for (;;) {
    json_t *j = get_job(c, id);
    if (!j) {
      cv_progress_finish(&p);
      return 1;
    }
    const char *state = json_string_value(json_object_get(j, "state"));
    long long done = json_integer_value(json_object_get(j, "spp_done"));
    long long spp = json_integer_value(json_object_get(j, "spp"));
    int finished = state && strcmp(state, "running") != 0;
    (void)cv_progress_update_cb(&p, (uint64_t)(done > 0 ? done : 0), (uint64_t)(spp > 0 ? spp : 1));
    if (finished) {
      cv_progress_finish(&p);
      print_job(j);
      int ok = strcmp(state, "done") == 0;
      json_decref(j);
      return ok ? 0 : 1;
    }
    json_decref(j);
    struct timespec ts = {0, 250 * 1000 * 1000};
    nanosleep(&ts, NULL);
  }
}

static int cmd_fetch(const cv_farm_client *c, int argc, char **argv) {
  const char *out = NULL, *id = NULL;
  for (int i = 1; i < argc; i++) {
    if (strcmp(argv[i], "-o") == 0 && i + 1 < argc)
      out = argv[++i];
    else if (!id && argv[i][0] != '-' && strspn(argv[i], "0123456789") == strlen(argv[i]))
      id = argv[i];
    else {
      fprintf(stderr, "usage: converge fetch ID -o OUT.exr\n");
      return 2;
    }
  }
  if (!id || !out) {
    fprintf(stderr, "usage: converge fetch ID -o OUT.exr\n");
    return 2;
  }
  char path[64];
  snprintf(path, sizeof path, "/api/jobs/%s/result.exr", id);
  cv_http_reply r;
  if (call(c, "GET", path, NULL, NULL, &r)) return 1;
  /* Whole or not at all: a temporary file renamed into place. */
  char tmp[4200];
  snprintf(tmp, sizeof tmp, "%s.part", out);
  FILE *f = fopen(tmp, "wb");
  int bad = !f || fwrite(r.body, 1, r.len, f) != r.len;
  if (f && fclose(f) != 0) bad = 1;
  if (!bad && rename(tmp, out) != 0) bad = 1;
  if (bad) {
    fprintf(stderr, "converge: cannot write %s: %s\n", out, strerror(errno));
    unlink(tmp);
  } else {
    fprintf(stderr, "converge: wrote %s (%zu bytes)\n", out, r.len);
  }
  cv_http_reply_free(&r);
  return bad;
}

static int cmd_cancel(const cv_farm_client *c, int argc, char **argv) {
  const char *id = job_arg(argc, argv, "cancel");
  if (!id) return 2;
  char path[64];
  snprintf(path, sizeof path, "/api/jobs/%s/cancel", id);
  cv_auth_key token;
  cv_http_reply r;
  if (load_token(c, &token) || call(c, "POST", path, &token, NULL, &r)) return 1;
  json_t *j = json_loads((const char *)r.body, 0, NULL);
  if (j) print_job(j);
  json_decref(j);
  cv_http_reply_free(&r);
  return 0;
}

int cv_cmd_farm(const cv_farm_client *c, int argc, char **argv) {
  if (strcmp(argv[0], "submit") == 0) return cmd_submit(c, argc, argv);
  if (strcmp(argv[0], "status") == 0) return cmd_status(c, argc, argv);
  if (strcmp(argv[0], "wait") == 0) return cmd_wait(c, argc, argv);
  if (strcmp(argv[0], "fetch") == 0) return cmd_fetch(c, argc, argv);
  if (strcmp(argv[0], "cancel") == 0) return cmd_cancel(c, argc, argv);
  return 2;
}
