/* cmd_farm.c: `converge submit | status | wait | fetch | cancel`, the
 * farm's client over its HTTP API (HTTP_API.md). The server comes from
 * --server or CONVERGE_SERVER (default http://127.0.0.1:8470), the API
 * token from --token-file or CONVERGE_TOKEN_FILE (needed to submit, upload
 * and cancel). A scene given as a file or folder is uploaded first
 * (POST /api/scenes) and the job names it by the hash the server returns. */
#include "commands.h"

#include "args.h"
#include "cv_auth.h"
#include "cv_goal.h"
#include "cv_wire.h"
#include "http_client.h"
#include "progress.h"
#include "tar_write.h"

#include <errno.h>
#include <fcntl.h>
#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#define MAX_SECONDS_LIMIT (366.0 * 86400.0) /* the server's (daemon/job_spec.c) */
#define HASH_HEX 64

/* The API token as text; wiped by token_wipe. */
typedef struct token {
  char text[CV_AUTH_KEY_MAX + 1];
} token;

static void token_wipe(token *t) { explicit_bzero(t->text, sizeof t->text); }

static const char *server_url(const cv_farm_client *c) {
  if (c->server) return c->server;
  const char *env = getenv("CONVERGE_SERVER");
  return env && *env ? env : "http://127.0.0.1:8470";
}

/* Loads the API token; 0, or 1 after printing why not. */
static int load_token(const cv_farm_client *c, token *t) {
  const char *path = c->token_file ? c->token_file : getenv("CONVERGE_TOKEN_FILE");
  if (!path || !*path) {
    fprintf(stderr,
            "converge: this needs the API token: --token-file FILE or "
            "CONVERGE_TOKEN_FILE (the daemon's DIR/token)\n");
    return 1;
  }
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  cv_auth_key key;
  if (cv_auth_key_load(path, &key, &err)) {
    fprintf(stderr, "converge: %s\n", cv_error_format(&err, buf, sizeof buf));
    return 1;
  }
  memcpy(t->text, key.bytes, key.len);
  t->text[key.len] = '\0';
  cv_auth_key_wipe(&key);
  return 0;
}

/* One request; prints the failure (transport, or the HTTP status with the
 * API's message) and returns 1, or 0 with a 2xx reply. */
static int call(const cv_farm_client *c, const char *method, const char *path, const token *t,
                const cv_http_body *body, cv_http_reply *r) {
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  if (cv_http_request(server_url(c), method, path, t ? t->text : NULL, body, r, &err)) {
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

/* A 2xx reply's JSON object (new), or NULL after printing why. */
static json_t *reply_json(cv_http_reply *r) {
  json_t *j = json_loads((const char *)r->body, 0, NULL);
  cv_http_reply_free(r);
  if (!json_is_object(j)) {
    fprintf(stderr, "converge: the server's reply is not a JSON object\n");
    json_decref(j);
    return NULL;
  }
  return j;
}

/* ---- uploading a scene ---- */

static int has_ext(const char *name, const char *ext) {
  size_t n = strlen(name), e = strlen(ext);
  return n > e && strcasecmp(name + n - e, ext) == 0;
}

static int is_scene_name(const char *name) {
  return has_ext(name, ".obj") || has_ext(name, ".gltf") || has_ext(name, ".glb");
}

/* A file streamed as the body. */
typedef struct file_body {
  int fd;
  const char *path;
} file_body;

static long long read_file_cb(void *user, void *buf, size_t n, cv_error *err) {
  file_body *f = user;
  for (;;) {
    ssize_t k = read(f->fd, buf, n);
    if (k < 0 && errno == EINTR) continue;
    if (k < 0) return cv_error_set(err, CV_EIO, f->path, 0, "%s", strerror(errno));
    if (k == 0) return cv_error_set(err, CV_EIO, f->path, 0, "it shrank while being uploaded");
    return k;
  }
}

static long long read_tar_cb(void *user, void *buf, size_t n, cv_error *err) {
  return cv_tar_writer_read(user, buf, n, err);
}

/* The folder of an .obj or .gltf is uploaded whole, and the server takes
 * the one scene file at its top: the named one must be alone there. */
static int check_alone(const cv_tar_writer *w, const char *folder, const char *name) {
  char others[512] = "";
  size_t count = 0, used = 0;
  for (size_t i = 0; i < cv_tar_writer_files(w); i++) {
    const char *p = cv_tar_writer_path(w, i);
    if (strchr(p, '/') || p[0] == '.' || !is_scene_name(p) || strcmp(p, name) == 0) continue;
    count++;
    int k = snprintf(others + used, sizeof others - used, "%s%s", used ? ", " : "", p);
    if (k > 0 && (size_t)k < sizeof others - used) used += (size_t)k;
  }
  if (!count) return 0;
  fprintf(stderr,
          "converge submit: %s holds other scene files beside %s (%s): an .obj or .gltf is "
          "uploaded with its whole folder, and the server takes the one scene file at the top; "
          "put %s in a folder of its own\n",
          folder, name, others, name);
  return 1;
}

/* Uploads the scene at path (a .glb, a .tar, a folder, or an .obj or .gltf
 * with its folder) and writes its hash into hash. 0, or 1 after printing
 * why not. */
static int upload_scene(const cv_farm_client *c, const token *t, const char *path,
                        char hash[HASH_HEX + 1]) {
  struct stat st;
  if (stat(path, &st) != 0) {
    fprintf(stderr, "converge submit: %s: %s\n", path, strerror(errno));
    return 1;
  }
  cv_http_body body = {0};
  file_body fb = {-1, path};
  cv_tar_writer *w = NULL;
  char *folder = NULL;
  const char *base = strrchr(path, '/') ? strrchr(path, '/') + 1 : path;
  int is_dir = S_ISDIR(st.st_mode);
  if (S_ISREG(st.st_mode) && (has_ext(path, ".glb") || has_ext(path, ".tar"))) {
    fb.fd = open(path, O_RDONLY | O_CLOEXEC);
    if (fb.fd < 0 || fstat(fb.fd, &st) != 0) {
      fprintf(stderr, "converge submit: %s: %s\n", path, strerror(errno));
      if (fb.fd >= 0) close(fb.fd);
      return 1;
    }
    body.type = has_ext(path, ".glb") ? "model/gltf-binary" : "application/x-tar";
    body.len = (uint64_t)st.st_size;
    body.read = read_file_cb;
    body.user = &fb;
    fprintf(stderr, "converge submit: uploading %s (%llu bytes)\n", path,
            (unsigned long long)body.len);
  } else if (is_dir || (S_ISREG(st.st_mode) && (has_ext(path, ".obj") || has_ext(path, ".gltf")))) {
    folder = is_dir         ? strdup(path)
             : base == path ? strdup(".")
                            : strndup(path, (size_t)(base - path - 1));
    if (folder && !folder[0]) { /* "/x.obj" */
      free(folder);
      folder = strdup("/");
    }
    cv_error err = {0};
    char buf[CV_ERROR_MESSAGE_MAX + 300];
    int rc = folder ? cv_tar_writer_open(folder, &w, &err)
                    : cv_error_set(&err, CV_ENOMEM, NULL, 0, "out of memory");
    if (rc) {
      fprintf(stderr, "converge submit: %s\n", cv_error_format(&err, buf, sizeof buf));
      free(folder);
      return 1;
    }
    if (!cv_tar_writer_files(w) || (!is_dir && check_alone(w, folder, base))) {
      if (!cv_tar_writer_files(w))
        fprintf(stderr, "converge submit: %s: the folder has no files\n", folder);
      cv_tar_writer_free(w);
      free(folder);
      return 1;
    }
    body.type = "application/x-tar";
    body.len = cv_tar_writer_size(w);
    body.read = read_tar_cb;
    body.user = w;
    fprintf(stderr, "converge submit: uploading %s (%zu files, %llu bytes)\n", folder,
            cv_tar_writer_files(w), (unsigned long long)body.len);
  } else {
    fprintf(stderr,
            "converge submit: %s: not a scene: give a .glb, a .tar of a scene folder, an .obj "
            "or .gltf (its folder is uploaded), or a folder\n",
            path);
    return 1;
  }
  cv_http_reply r;
  int rc = call(c, "POST", "/api/scenes", t, &body, &r);
  if (fb.fd >= 0) close(fb.fd);
  cv_tar_writer_free(w);
  free(folder);
  if (rc) return 1;
  int existed = r.status == 200;
  json_t *j = reply_json(&r);
  if (!j) return 1;
  const char *h = json_string_value(json_object_get(j, "scene"));
  if (!h || strlen(h) != HASH_HEX) {
    fprintf(stderr, "converge submit: the server's reply names no scene hash\n");
    json_decref(j);
    return 1;
  }
  memcpy(hash, h, HASH_HEX + 1);
  const char *entry = json_string_value(json_object_get(j, "entry"));
  fprintf(stderr,
          "converge submit: scene %s: %s, %lld triangles, %lld materials, %lld lights (%s)\n", hash,
          entry ? entry : "?", (long long)json_integer_value(json_object_get(j, "triangles")),
          (long long)json_integer_value(json_object_get(j, "materials")),
          (long long)json_integer_value(json_object_get(j, "lights")),
          existed ? "stored already" : "new");
  json_decref(j);
  return 0;
}

/* ---- submit ---- */

static void submit_usage(FILE *out) {
  fprintf(out,
          "usage: converge [--server URL] [--token-file FILE] submit [SCENE] (--spp N | --goal "
          "GOAL) [options]\n"
          "  SCENE               a built-in scene (default cornell-box), an uploaded scene's "
          "hash,\n"
          "                      or a file or folder to upload first: a .glb, a .tar of a scene\n"
          "                      folder, a folder, or an .obj or .gltf (its folder is uploaded)\n"
          "  --spp N             samples per pixel; with --goal the sample cap\n"
          "  --goal GOAL         relmse=X or pNN=X: render until the error estimate meets it\n"
          "  --max-seconds S     time cap of a --goal job\n"
          "  --width W --height H --seed S --max-depth D --priority P (-100..100)\n"
          "  --tile T --unit-spp N --pass-spp N   how the farm splits the work\n"
          "  --camera N          the scene's camera N\n"
          "  --camera-pos X,Y,Z --camera-target X,Y,Z [--camera-up X,Y,Z] [--fov DEG]\n"
          "  --env auto|none|sky the environment\n"
          "prints the job id on stdout\n");
}

#define SUBMIT "converge submit"

/* Parses submit's options into the job object (new): 0, or 2 after
 * printing why (usage), or -1 for --help. */
static int submit_args(int argc, char **argv, json_t *job, const char **scene) {
  static const struct {
    const char *flag, *key;
    long long lo, hi;
  } ints[] = {{"--spp", "spp", 1, CV_WIRE_MAX_SPP},
              {"--width", "width", 1, CV_WIRE_MAX_IMAGE_SIDE},
              {"--height", "height", 1, CV_WIRE_MAX_IMAGE_SIDE},
              {"--seed", "seed", 0, 0x7FFFFFFF},
              {"--max-depth", "max_depth", 1, 1024},
              {"--priority", "priority", -100, 100},
              {"--tile", "tile", 8, 256},
              {"--unit-spp", "unit_spp", 1, 4096},
              {"--pass-spp", "pass_spp", 1, CV_WIRE_MAX_SPP},
              {"--camera", "index", 0, 1 << 20}};
  static const char *const vecs[][2] = {
      {"--camera-pos", "position"}, {"--camera-target", "target"}, {"--camera-up", "up"}};
  json_t *cam = json_object();
  json_object_set_new(job, "camera", cam);
  int scene_given = 0;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) return -1;
    if (a[0] != '-') {
      if (scene_given) {
        fprintf(stderr, SUBMIT ": unexpected argument '%s' (one SCENE)\n", a);
        return 2;
      }
      *scene = a;
      scene_given = 1;
      continue;
    }
    if (i + 1 >= argc) {
      fprintf(stderr, SUBMIT ": %s needs a value (or is unknown: try --help)\n", a);
      return 2;
    }
    const char *v = argv[++i];
    int known = 0;
    for (size_t f = 0; f < sizeof ints / sizeof ints[0] && !known; f++) {
      if (strcmp(a, ints[f].flag) != 0) continue;
      known = 1;
      long long n;
      if (cv__parse_int(SUBMIT, a, v, ints[f].lo, ints[f].hi, &n)) return 2;
      json_object_set_new(strcmp(a, "--camera") == 0 ? cam : job, ints[f].key, json_integer(n));
    }
    for (size_t f = 0; f < sizeof vecs / sizeof vecs[0] && !known; f++) {
      if (strcmp(a, vecs[f][0]) != 0) continue;
      known = 1;
      float x[3];
      if (cv__parse_vec3(SUBMIT, a, v, 0, x)) return 2;
      json_object_set_new(cam, vecs[f][1],
                          json_pack("[f, f, f]", (double)x[0], (double)x[1], (double)x[2]));
    }
    if (known) continue;
    if (strcmp(a, "--goal") == 0) {
      cv_goal g = {0};
      cv_error err = {0};
      if (cv_goal_parse(v, &g, &err)) {
        fprintf(stderr, SUBMIT ": --goal: %s\n", err.message);
        return 2;
      }
      json_object_set_new(job, "goal", json_string(v));
    } else if (strcmp(a, "--max-seconds") == 0 || strcmp(a, "--fov") == 0) {
      double d;
      if (cv__parse_double(SUBMIT, a, v, &d)) return 2;
      int secs = a[2] == 'm';
      if (secs && !(d > 0.0 && d <= MAX_SECONDS_LIMIT)) {
        fprintf(stderr, SUBMIT ": --max-seconds must be in (0, %.0f], got '%s'\n",
                MAX_SECONDS_LIMIT, v);
        return 2;
      }
      if (!secs && !(d > 0.0 && d < 180.0)) {
        fprintf(stderr, SUBMIT ": --fov must be in (0, 180) degrees, got '%s'\n", v);
        return 2;
      }
      json_object_set_new(secs ? job : cam, secs ? "max_seconds" : "fov", json_real(d));
    } else if (strcmp(a, "--env") == 0) {
      if (strcmp(v, "auto") && strcmp(v, "none") && strcmp(v, "sky")) {
        fprintf(stderr, SUBMIT ": --env must be auto, none or sky, got '%s'\n", v);
        return 2;
      }
      json_object_set_new(job, "environment", json_string(v));
    } else {
      fprintf(stderr, SUBMIT ": unknown option '%s' (try --help)\n", a);
      return 2;
    }
  }
  int goal = json_object_get(job, "goal") != NULL;
  if (!goal && !json_object_get(job, "spp")) {
    fprintf(stderr, SUBMIT ": --spp N or --goal GOAL is required\n");
    return 2;
  }
  if (!goal && json_object_get(job, "max_seconds")) {
    fprintf(stderr, SUBMIT ": --max-seconds needs --goal (a fixed --spp has no time cap)\n");
    return 2;
  }
  int pos = json_object_get(cam, "position") != NULL;
  if (pos != (json_object_get(cam, "target") != NULL) ||
      (!pos && (json_object_get(cam, "up") || json_object_get(cam, "fov")))) {
    fprintf(stderr, SUBMIT
            ": a camera override needs both --camera-pos and --camera-target (--camera-up and "
            "--fov go with them)\n");
    return 2;
  }
  if (!json_object_size(cam)) json_object_del(job, "camera");
  return 0;
}

/* 1 if text is a scene hash as the server names it. */
static int is_hash(const char *text) {
  return strlen(text) == HASH_HEX && strspn(text, "0123456789abcdef") == HASH_HEX;
}

static int cmd_submit(const cv_farm_client *c, int argc, char **argv) {
  const char *scene = "cornell-box";
  json_t *job = json_object();
  int rc = submit_args(argc, argv, job, &scene);
  if (rc) {
    json_decref(job);
    if (rc < 0) submit_usage(stdout);
    return rc < 0 ? 0 : rc;
  }
  /* A path to upload: it exists, or it cannot be a server's name. */
  struct stat st;
  int local = !is_hash(scene) && (stat(scene, &st) == 0 || strchr(scene, '/') ||
                                  is_scene_name(scene) || has_ext(scene, ".tar"));
  token t;
  char hash[HASH_HEX + 1];
  if (load_token(c, &t) || (local && upload_scene(c, &t, scene, hash))) {
    token_wipe(&t);
    json_decref(job);
    return 1;
  }
  json_object_set_new(job, "scene", json_string(local ? hash : scene));
  char *body = json_dumps(job, JSON_COMPACT);
  json_decref(job);
  cv_http_body b = {"application/json", body ? strlen(body) : 0, body, NULL, NULL};
  cv_http_reply r;
  rc = !body || call(c, "POST", "/api/jobs", &t, &b, &r);
  token_wipe(&t);
  free(body);
  if (rc) return 1;
  json_t *j = reply_json(&r);
  json_t *id = j ? json_object_get(j, "id") : NULL;
  int ok = json_is_integer(id);
  if (ok) printf("%lld\n", (long long)json_integer_value(id));
  if (j && !ok) fprintf(stderr, "converge submit: the server's reply has no job id\n");
  json_decref(j);
  return ok ? 0 : 1;
}

/* ---- status, wait ---- */

/* GET /api/jobs/ID into a parsed object (new), NULL after printing why. */
static json_t *get_job(const cv_farm_client *c, const char *id) {
  char path[64];
  snprintf(path, sizeof path, "/api/jobs/%s", id);
  cv_http_reply r;
  if (call(c, "GET", path, NULL, NULL, &r)) return NULL;
  return reply_json(&r);
}

static int finished(const char *state) {
  return state && (strcmp(state, "done") == 0 || strcmp(state, "cancelled") == 0 ||
                   strcmp(state, "failed") == 0);
}

static long long int_of(json_t *o, const char *key) {
  return (long long)json_integer_value(json_object_get(o, key));
}

/* ", LABEL V +- SE" of an estimate's value and standard error (if any). */
static void print_value(const char *label, json_t *v, json_t *se) {
  if (!json_is_number(v)) return;
  printf(", %s %.3g", label, json_number_value(v));
  if (json_is_number(se)) printf(" +- %.2g", json_number_value(se));
}

/* One line: "job ID: STATE, DONE of TARGET spp (GOAL)[, P%][, eta S s],
 * U units merged[, relMSE V +- SE][, pNN V +- SE][, stop: WHY][, error:
 * TEXT]". */
static void print_job(json_t *j) {
  const char *state = json_string_value(json_object_get(j, "state"));
  const char *goal = json_string_value(json_object_get(j, "goal"));
  printf("job %lld: %s, %lld of %lld spp (%s)", int_of(j, "id"), state ? state : "?",
         int_of(j, "spp_done"), int_of(j, "spp_target"), goal ? goal : "?");
  if (!finished(state)) {
    printf(", %.0f%%", 100.0 * json_number_value(json_object_get(j, "progress")));
    json_t *eta = json_object_get(j, "eta_seconds");
    double s = json_number_value(eta);
    if (json_is_number(eta)) printf(s < 10.0 ? ", eta %.1f s" : ", eta %.0f s", s);
  }
  printf(", %lld units merged", int_of(j, "units_merged"));
  json_t *e = json_object_get(j, "estimate");
  if (json_is_object(e)) {
    print_value("relMSE", json_object_get(e, "relmse"), json_object_get(e, "relmse_se"));
    /* A percentile goal's value: "p95<=0.01" names it "p95". */
    if (goal && goal[0] == 'p' && strstr(goal, "<=")) {
      char label[32];
      snprintf(label, sizeof label, "%.*s", (int)(strstr(goal, "<=") - goal), goal);
      print_value(label, json_object_get(e, "goal_value"), json_object_get(e, "goal_se"));
    }
  }
  const char *stop = json_string_value(json_object_get(j, "stop_reason"));
  const char *error = json_string_value(json_object_get(j, "error"));
  if (stop) printf(", stop: %s", stop);
  if (error) printf(", error: %s", error);
  printf("\n");
}

static void print_cell(json_t *o, const char *key, const char *fmt) {
  json_t *v = json_object_get(o, key);
  if (json_is_number(v))
    printf(fmt, json_number_value(v));
  else
    printf(" %10s", "-");
}

/* The lines under `status ID`'s: scene, size, outputs, the pass table. */
static void print_details(json_t *j) {
  const char *scene = json_string_value(json_object_get(j, "scene"));
  printf("  scene %s, %lldx%lld, priority %lld\n", scene ? scene : "?", int_of(j, "width"),
         int_of(j, "height"), int_of(j, "priority"));
  json_t *out = json_object_get(j, "outputs");
  const char *result = json_string_value(json_object_get(out, "result"));
  const char *preview = json_string_value(json_object_get(out, "preview"));
  if (result || preview)
    printf("  outputs:%s%s%s%s\n", result ? " " : "", result ? result : "", preview ? " " : "",
           preview ? preview : "");
  json_t *passes = json_object_get(j, "passes");
  if (!json_array_size(passes)) {
    printf("  no analysed pass yet\n");
    return;
  }
  printf("  %4s %8s %8s %8s %8s %8s %10s %10s %10s %10s %10s %10s %10s\n", "pass", "spp", "seconds",
         "render", "denoise", "estimate", "relMSE", "+-", "p95", "p99", "goal", "+-", "predicted");
  size_t i;
  json_t *p;
  json_array_foreach(passes, i, p) {
    printf("  %4zu %8lld %8.3f %8.3f %8.3f %8.3f", i + 1, int_of(p, "spp"),
           json_number_value(json_object_get(p, "seconds")),
           json_number_value(json_object_get(p, "render_seconds")),
           json_number_value(json_object_get(p, "denoise_seconds")),
           json_number_value(json_object_get(p, "estimate_seconds")));
    static const char *const stats[] = {"relmse", "relmse_se",  "p95",
                                        "p99",    "goal_value", "goal_se"};
    for (size_t s = 0; s < sizeof stats / sizeof stats[0]; s++) print_cell(p, stats[s], " %10.3e");
    print_cell(p, "predicted_spp", " %10.0f");
    printf("\n");
  }
}

/* The job id argument: digits only (the server checks the rest). */
static const char *job_arg(int argc, char **argv, const char *usage) {
  if (argc != 2 || !argv[1][0] || strspn(argv[1], "0123456789") != strlen(argv[1])) {
    fprintf(stderr, "usage: converge %s\n", usage);
    return NULL;
  }
  return argv[1];
}

static int cmd_status(const cv_farm_client *c, int argc, char **argv) {
  if (argc == 1) {
    cv_http_reply r;
    if (call(c, "GET", "/api/jobs", NULL, NULL, &r)) return 1;
    json_t *j = reply_json(&r);
    json_t *jobs = j ? json_object_get(j, "jobs") : NULL;
    if (!json_is_array(jobs)) {
      if (j) fprintf(stderr, "converge status: the server's reply has no job list\n");
      json_decref(j);
      return 1;
    }
    size_t i;
    json_t *v;
    json_array_foreach(jobs, i, v) print_job(v);
    if (!json_array_size(jobs)) printf("no jobs\n");
    json_decref(j);
    return 0;
  }
  const char *id = job_arg(argc, argv, "status [ID]");
  if (!id) return 2;
  json_t *j = get_job(c, id);
  if (!j) return 1;
  print_job(j);
  print_details(j);
  json_decref(j);
  return 0;
}

static int cmd_wait(const cv_farm_client *c, int argc, char **argv) {
  const char *id = job_arg(argc, argv, "wait ID");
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
    if (finished(state)) {
      cv_progress_finish(&p);
      print_job(j);
      int ok = strcmp(state, "done") == 0;
      json_decref(j);
      return ok ? 0 : 1;
    }
    double f = json_number_value(json_object_get(j, "progress"));
    (void)cv_progress_update_cb(&p, (uint64_t)(1000.0 * (f > 0.0 ? f < 1.0 ? f : 1.0 : 0.0)), 1000);
    json_decref(j);
    struct timespec ts = {0, 250 * 1000 * 1000};
    nanosleep(&ts, NULL);
  }
}

/* ---- fetch, cancel ---- */

static int cmd_fetch(const cv_farm_client *c, int argc, char **argv) {
  const char *out = NULL, *id = NULL;
  int preview = 0;
  for (int i = 1; i < argc; i++) {
    if (strcmp(argv[i], "-o") == 0 && i + 1 < argc && !out)
      out = argv[++i];
    else if (strcmp(argv[i], "--preview") == 0)
      preview = 1;
    else if (!id && argv[i][0] && strspn(argv[i], "0123456789") == strlen(argv[i]))
      id = argv[i];
    else
      id = out = NULL, i = argc;
  }
  if (!id || !out) {
    fprintf(stderr,
            "usage: converge fetch ID -o OUT.exr, or converge fetch ID --preview -o "
            "OUT.png\n");
    return 2;
  }
  char path[80];
  snprintf(path, sizeof path, "/api/jobs/%s/%s", id, preview ? "preview.png" : "result.exr");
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
  const char *id = job_arg(argc, argv, "cancel ID");
  if (!id) return 2;
  char path[64];
  snprintf(path, sizeof path, "/api/jobs/%s/cancel", id);
  token t;
  cv_http_reply r;
  int rc = load_token(c, &t) || call(c, "POST", path, &t, NULL, &r);
  token_wipe(&t);
  if (rc) return 1;
  json_t *j = reply_json(&r);
  if (j) print_job(j);
  json_decref(j);
  return j ? 0 : 1;
}

int cv_cmd_farm(const cv_farm_client *c, int argc, char **argv) {
  if (strcmp(argv[0], "submit") == 0) return cmd_submit(c, argc, argv);
  if (strcmp(argv[0], "status") == 0) return cmd_status(c, argc, argv);
  if (strcmp(argv[0], "wait") == 0) return cmd_wait(c, argc, argv);
  if (strcmp(argv[0], "fetch") == 0) return cmd_fetch(c, argc, argv);
  if (strcmp(argv[0], "cancel") == 0) return cmd_cancel(c, argc, argv);
  return 2;
}
