/* worker_main.c: the converge-worker program: its command line, the
 * reconnecting loop around sessions with the coordinator, a session's units
 * (PROTOCOL.md), and the render thread.
 *
 * Threads: the main thread owns the socket and is its only writer, so frames
 * never interleave and need no lock; it polls the socket, the heartbeat
 * timer, scene downloads and the render thread's wake-up pipe. Units render
 * on one render thread (which spreads each over --threads with
 * cv_render_image) because a unit can take far longer than the heartbeat
 * period: a render on the main thread would starve heartbeats and let the
 * coordinator's lease on the unit expire. The render thread also loads
 * scenes, which can take as long as rendering. */
#include "cv_worker.h"

#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <poll.h>
#include <pthread.h>
#include <pwd.h>
#include <signal.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define SLOTS 2 /* units held: one renders on all threads, the next waits */
#define CONNECT_TIMEOUT_MS 10000
#define HANDSHAKE_TIMEOUT_MS 30000
#define ONCE_CONNECT_MS 30000 /* --once: how long the first connection is retried */
#define BACKOFF_MIN_MS 100
#define BACKOFF_MAX_MS 5000
#define CLOSE_DRAIN_MS 1000
#define HEALTHY_SESSION_MS 10000 /* a session this long resets the back-off */
#define FRAMES_PER_ROUND 64      /* then the timers get a turn again */

static const char *prog = "converge-worker";

void cv__log(const char *fmt, ...) {
  char buf[1600];
  int n = snprintf(buf, sizeof buf, "%s: ", prog);
  va_list ap;
  va_start(ap, fmt);
  int m = vsnprintf(buf + n, sizeof buf - (size_t)n - 1, fmt, ap);
  va_end(ap);
  size_t len = (size_t)n + (m < 0 ? 0 : (size_t)m);
  if (len > sizeof buf - 2) len = sizeof buf - 2;
  /* Reasons and messages come from the coordinator: keep them on one line. */
  for (size_t i = (size_t)n; i < len; i++)
    if ((unsigned char)buf[i] < 0x20 || buf[i] == 0x7f) buf[i] = '?';
  buf[len++] = '\n';
  /* One write: lines of the render thread and the main thread never mix. */
  ssize_t w = write(STDERR_FILENO, buf, len);
  (void)w;
}

/* ---- command line ---- */

typedef struct config {
  char host[256], port[8];
  const char *coordinator;
  const char *secret_file;
  int threads;
  char *cache_dir; /* owned */
  char name[CV_WIRE_NAME_MAX + 1];
  int once;
} config;

static void usage(FILE *out) {
  fprintf(out,
          "usage: converge-worker --coordinator HOST:PORT --secret-file FILE [options]\n"
          "\n"
          "Renders units of converge jobs for the coordinator (converged).\n"
          "\n"
          "  --coordinator HOST:PORT  the coordinator's worker port ([ADDR]:PORT for IPv6)\n"
          "  --secret-file FILE       the shared worker secret (mode 0600)\n"
          "  --threads N              render threads (default: all cores)\n"
          "  --cache DIR              scene cache (default: $XDG_CACHE_HOME/converge-worker\n"
          "                           or $HOME/.cache/converge-worker)\n"
          "  --name NAME              name shown by the coordinator (default: HOST-PID)\n"
          "  --once                   exit after one session (0 if it ended cleanly)\n");
}

static int bad_usage(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static int bad_usage(const char *fmt, ...) {
  fprintf(stderr, "%s: ", prog);
  va_list ap;
  va_start(ap, fmt);
  vfprintf(stderr, fmt, ap);
  va_end(ap);
  fputc('\n', stderr);
  return 2;
}

static int parse_coordinator(const char *text, config *c) {
  const char *host = text, *colon;
  size_t host_len;
  if (text[0] == '[') {
    const char *close = strchr(text, ']');
    if (!close || close[1] != ':') return -1;
    host = text + 1;
    host_len = (size_t)(close - host);
    colon = close + 1;
  } else {
    colon = strchr(text, ':');
    if (!colon || strchr(colon + 1, ':')) return -1; /* IPv6 needs its brackets */
    host_len = (size_t)(colon - text);
  }
  const char *port = colon + 1;
  if (host_len == 0 || host_len >= sizeof c->host || !*port || strlen(port) > 5 ||
      strspn(port, "0123456789") != strlen(port) || atoi(port) < 1 || atoi(port) > 65535)
    return -1;
  memcpy(c->host, host, host_len);
  c->host[host_len] = '\0';
  snprintf(c->port, sizeof c->port, "%d", atoi(port));
  return 0;
}

static char *default_cache_dir(void) {
  const char *xdg = getenv("XDG_CACHE_HOME"), *home = getenv("HOME");
  const char *base = NULL, *sub = "";
  /* The XDG spec says to ignore a relative XDG_CACHE_HOME. */
  if (xdg && xdg[0] == '/')
    base = xdg;
  else {
    if (!home || !*home) {
      struct passwd *pw = getpwuid(getuid());
      home = pw ? pw->pw_dir : NULL;
    }
    if (!home || !*home) return NULL;
    base = home;
    sub = "/.cache";
  }
  size_t n = strlen(base) + strlen(sub) + sizeof "/converge-worker";
  char *dir = malloc(n);
  if (dir) snprintf(dir, n, "%s%s/converge-worker", base, sub);
  return dir;
}

/* Returns 0, or the exit code to stop with (-1: exit 0 after --help). */
static int parse_args(int argc, char **argv, config *c) {
  enum { OPT_COORD = 256, OPT_SECRET, OPT_THREADS, OPT_CACHE, OPT_NAME, OPT_ONCE };
  static const struct option options[] = {
      {"coordinator", required_argument, 0, OPT_COORD},
      {"secret-file", required_argument, 0, OPT_SECRET},
      {"threads", required_argument, 0, OPT_THREADS},
      {"cache", required_argument, 0, OPT_CACHE},
      {"name", required_argument, 0, OPT_NAME},
      {"once", no_argument, 0, OPT_ONCE},
      {"help", no_argument, 0, 'h'},
      {0, 0, 0, 0},
  };
  memset(c, 0, sizeof *c);
  const char *cache = NULL, *name = NULL;
  opterr = 0;
  int opt;
  while ((opt = getopt_long(argc, argv, "h", options, NULL)) != -1) {
    switch (opt) {
      case OPT_COORD:
        c->coordinator = optarg;
        if (parse_coordinator(optarg, c))
          return bad_usage("--coordinator must be HOST:PORT or [IPV6]:PORT, got '%s'", optarg);
        break;
      case OPT_SECRET:
        c->secret_file = optarg;
        break;
      case OPT_THREADS: {
        char *end;
        errno = 0;
        long v = strtol(optarg, &end, 10);
        if (errno || end == optarg || *end || v < 1 || v > 1024)
          return bad_usage("--threads must be an integer in [1, 1024], got '%s'", optarg);
        c->threads = (int)v;
        break;
      }
      case OPT_CACHE:
        if (!*optarg) return bad_usage("--cache must name a directory");
        cache = optarg;
        break;
      case OPT_NAME:
        if (!*optarg || strlen(optarg) > CV_WIRE_NAME_MAX)
          return bad_usage("--name must be 1 to %d bytes, got '%s'", CV_WIRE_NAME_MAX, optarg);
        name = optarg;
        break;
      case OPT_ONCE:
        c->once = 1;
        break;
      case 'h':
        usage(stdout);
        return -1;
      default:
        return bad_usage("unknown or incomplete option '%s' (see --help)", argv[optind - 1]);
    }
  }
  if (optind < argc) return bad_usage("unexpected argument '%s' (see --help)", argv[optind]);
  if (!c->coordinator || !c->secret_file)
    return bad_usage("--coordinator HOST:PORT and --secret-file FILE are required (see --help)");
  if (!c->threads) {
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    c->threads = n < 1 ? 1 : n > 1024 ? 1024 : (int)n;
  }
  c->cache_dir = cache ? strdup(cache) : default_cache_dir();
  if (!c->cache_dir)
    return bad_usage("no --cache given and neither XDG_CACHE_HOME nor HOME is set");
  if (name) {
    snprintf(c->name, sizeof c->name, "%s", name);
  } else {
    char host[256] = "worker", suffix[24];
    if (gethostname(host, sizeof host) != 0) snprintf(host, sizeof host, "worker");
    host[sizeof host - 1] = '\0';
    int n = snprintf(suffix, sizeof suffix, "-%ld", (long)getpid());
    snprintf(c->name, sizeof c->name, "%.*s%s", CV_WIRE_NAME_MAX - n, host, suffix);
  }
  return 0;
}

/* ---- stopping on SIGINT / SIGTERM ---- */

static volatile sig_atomic_t stop_requested;
static int stop_pipe[2] = {-1, -1};

static void on_stop_signal(int sig) {
  (void)sig;
  int saved = errno;
  stop_requested = 1;
  ssize_t w = write(stop_pipe[1], "s", 1);
  (void)w;
  errno = saved;
}

static int make_pipe(int fds[2]) {
  if (pipe2(fds, O_CLOEXEC | O_NONBLOCK) != 0) return -1;
  return 0;
}

static void drain(int fd) {
  char buf[64];
  while (read(fd, buf, sizeof buf) > 0) continue;
}

/* ---- units and the render thread ---- */

typedef enum unit_state { UNIT_NEED_SCENE, UNIT_READY, UNIT_RENDERING } unit_state;

typedef struct unit {
  cv_msg_unit_assign a;
  cv__unit_options options;
  unit_state state;
  int cancelled; /* UNIT_CANCEL came while it rendered */
} unit;

typedef struct renderer {
  pthread_t tid;
  pthread_mutex_t mu;
  pthread_cond_t cond;
  int quit;
  /* Under mu: has_job while job is the render thread's; done while the
   * result fields are the main thread's to take. */
  int has_job, done;
  unit job;
  atomic_int cancel;
  int rc; /* 0, CV_EINTERNAL if cancelled, or the failure, with message */
  char message[CV_WIRE_TEXT_MAX + 1];
  unsigned char *pixels; /* tile_w * tile_h * CV_WIRE_PIXEL_BYTES, malloc'd */
  float seconds;
  int wake_fd; /* written once per result */
  /* The render thread's own. */
  const char *cache_dir;
  int threads;
  cv__loaded_scene loaded;
} renderer;

static int cancel_cb(void *user, uint64_t done, uint64_t total) {
  (void)done;
  (void)total;
  return atomic_load(&((renderer *)user)->cancel);
}

static double seconds_since(uint64_t start_ms) {
  return (double)(cv__now_ms() - start_ms) / 1000.0;
}

/* Renders r->job into r->pixels (or sets r->rc and r->message). */
static void render_unit(renderer *r) {
  const cv_msg_unit_assign *a = &r->job.a;
  const cv_scene *scene = NULL;
  cv_error err = {0};
  r->pixels = NULL;
  r->seconds = 0.0f;
  const cv_scene *before = r->loaded.valid ? r->loaded.scene : NULL;
  uint64_t t0 = cv__now_ms();
  int rc = cv__loaded_scene_get(&r->loaded, r->cache_dir, a->scene_hash, a->scene_entry,
                                &r->job.options, r->threads, &scene, &err);
  char text[CV_ERROR_MESSAGE_MAX + 300];
  if (rc == CV__SCENE_CAMERA_FAILED) {
    r->rc = CV_EINVAL;
    /* Cut to the wire's limit for a UNIT_FAILED message. */
    snprintf(r->message, sizeof r->message, "unit %llu: %.230s", (unsigned long long)a->unit_id,
             err.message);
    return;
  }
  if (rc) {
    r->rc = rc;
    snprintf(r->message, sizeof r->message, "unit %llu: cannot load the scene: %s",
             (unsigned long long)a->unit_id, cv_error_format(&err, text, sizeof text));
    return;
  }
  if (scene != before) {
    cv_scene_info info;
    cv_scene_get_info(scene, &info);
    cv__log("scene %s loaded: %llu triangles, %.2f s", a->scene_entry,
            (unsigned long long)info.triangles, seconds_since(t0));
  }
  cv_render_settings s;
  cv_render_settings_default(&s);
  s.width = (int)a->width;
  s.height = (int)a->height;
  s.seed = a->seed;
  s.max_depth = a->max_depth;
  s.rr_start_depth = a->rr_start_depth;
  s.strategy = (cv_light_strategy)a->strategy;
  s.threads = r->threads;
  cv_moments m = {0};
  rc = cv_moments_init(&m, (int)a->x0, (int)a->y0, (int)a->tile_w, (int)a->tile_h);
  if (rc) {
    r->rc = rc;
    snprintf(r->message, sizeof r->message, "unit %llu: no memory for the tile",
             (unsigned long long)a->unit_id);
    return;
  }
  t0 = cv__now_ms();
  rc = cv_render_image(scene, &s, a->spp_begin, a->spp_end, &m, cancel_cb, r);
  r->seconds = (float)seconds_since(t0);
  if (rc == CV_OK) {
    r->pixels = malloc((size_t)a->tile_w * a->tile_h * CV_WIRE_PIXEL_BYTES);
    if (r->pixels)
      cv_wire_pixels_pack(&m, r->pixels);
    else
      rc = CV_ENOMEM;
  }
  cv_moments_free(&m);
  r->rc = rc;
  if (rc && !atomic_load(&r->cancel))
    snprintf(r->message, sizeof r->message, "unit %llu: render failed: %s",
             (unsigned long long)a->unit_id, cv_strerror(rc));
}

static void *render_main(void *arg) {
  renderer *r = arg;
  pthread_mutex_lock(&r->mu);
  for (;;) {
    while (!r->quit && !r->has_job) pthread_cond_wait(&r->cond, &r->mu);
    if (r->quit) break;
    pthread_mutex_unlock(&r->mu);
    render_unit(r);
    pthread_mutex_lock(&r->mu);
    r->has_job = 0;
    r->done = 1;
    pthread_cond_broadcast(&r->cond);
    ssize_t w = write(r->wake_fd, "r", 1);
    (void)w;
  }
  pthread_mutex_unlock(&r->mu);
  cv__loaded_scene_free(&r->loaded);
  return NULL;
}

static int renderer_start(renderer *r, const config *cfg, int wake_fd) {
  memset(r, 0, sizeof *r);
  pthread_mutex_init(&r->mu, NULL);
  pthread_cond_init(&r->cond, NULL);
  atomic_init(&r->cancel, 0);
  r->wake_fd = wake_fd;
  r->cache_dir = cfg->cache_dir;
  r->threads = cfg->threads;
  /* Signals are for the main thread, whose poll they must interrupt; the
   * render thread and every thread it starts inherit this mask. */
  sigset_t block, old;
  sigemptyset(&block);
  sigaddset(&block, SIGINT);
  sigaddset(&block, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &block, &old);
  int rc = pthread_create(&r->tid, NULL, render_main, r);
  pthread_sigmask(SIG_SETMASK, &old, NULL);
  return rc == 0 ? 0 : -1;
}

static void renderer_stop(renderer *r) {
  pthread_mutex_lock(&r->mu);
  r->quit = 1;
  atomic_store(&r->cancel, 1);
  pthread_cond_broadcast(&r->cond);
  pthread_mutex_unlock(&r->mu);
  pthread_join(r->tid, NULL);
  free(r->pixels);
  pthread_mutex_destroy(&r->mu);
  pthread_cond_destroy(&r->cond);
}

/* ---- a session ---- */

enum {
  SESSION_EOF = 1, /* the coordinator closed between frames (0: the session goes on) */
  SESSION_BYE,     /* the coordinator said BYE */
  SESSION_ERROR,   /* a protocol error (either side) or a failed connection */
  SESSION_STOP,    /* SIGINT / SIGTERM */
};

typedef struct session {
  cv__link *link;
  renderer *rend;
  cv__scene_cache *cache;
  unit *units[SLOTS]; /* held, in the order assigned */
  int count;
  int asked; /* slots requested and not yet assigned: count + asked == SLOTS */
  uint64_t next_heartbeat, heartbeat_every;
} session;

static int find_unit(const session *s, uint64_t id) {
  for (int i = 0; i < s->count; i++)
    if (s->units[i]->a.unit_id == id) return i;
  return -1;
}

static void remove_unit(session *s, int i) {
  free(s->units[i]);
  memmove(&s->units[i], &s->units[i + 1], (size_t)(s->count - i - 1) * sizeof s->units[0]);
  s->count--;
}

static int send_msg(session *s, const cv_wire_msg *m) {
  cv_error err = {0};
  if (cv__link_send(s->link, m, &err) == CV_OK) return 0;
  cv__log("%s", err.message);
  return SESSION_ERROR;
}

/* Asks for n more units. */
static int request_units(session *s, int n) {
  cv_wire_msg m;
  m.type = CV_MSG_UNIT_REQUEST;
  m.u.request_slots = (uint16_t)n;
  s->asked += n;
  return send_msg(s, &m);
}

/* A protocol error: say what it was, then the session ends. */
static int protocol_error(session *s, int code, const char *message) {
  cv__log("protocol error: %s; closing the connection", message);
  cv__link_send_error(s->link, code, message);
  return SESSION_ERROR;
}

/* A unit the worker cannot render (its options, its entry, its scene, its
 * camera, the render): the coordinator is told which and why with
 * UNIT_FAILED, hands it to another worker and fails the job when this keeps
 * happening; the session goes on. The caller frees the unit's slot. */
static int unit_failed(session *s, uint64_t unit_id, int code, const char *message) {
  cv__log("%s", message);
  static cv_wire_msg m; /* main thread only */
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_FAILED;
  m.u.unit_failed.unit_id = unit_id;
  /* The wire takes only failure codes (< 0); a positive internal outcome
   * that got here is the worker's own fault. */
  m.u.unit_failed.code = code < 0 ? code : CV_EINTERNAL;
  size_t n = strlen(message);
  if (n > CV_WIRE_TEXT_MAX) {
    n = CV_WIRE_TEXT_MAX;
    /* Cut before a UTF-8 continuation byte, not inside a character. */
    while (n > 0 && ((unsigned char)message[n] & 0xC0) == 0x80) n--;
  }
  memcpy(m.u.unit_failed.message, message, n);
  m.u.unit_failed.message[n] = '\0';
  return send_msg(s, &m);
}

/* Starts the next download and the next render, whichever can start. */
static int pump(session *s) {
  for (int i = 0; i < s->count && !s->cache->downloading; i++) {
    unit *u = s->units[i];
    if (u->state != UNIT_NEED_SCENE) continue;
    if (cv__cache_has(s->cache, u->a.scene_hash, u->a.scene_entry, u->a.scene_bytes)) {
      u->state = UNIT_READY;
      continue;
    }
    cv_error err = {0};
    if (cv__cache_begin(s->cache, u->a.scene_hash, u->a.scene_entry, u->a.scene_bytes, &err)) {
      char text[CV_ERROR_MESSAGE_MAX + 300];
      cv__log("scene cache: %s", cv_error_format(&err, text, sizeof text));
      cv__link_send_error(s->link, err.code, err.message);
      return SESSION_ERROR;
    }
    cv__log("fetching scene %s (%llu bytes)", u->a.scene_entry,
            (unsigned long long)u->a.scene_bytes);
    cv_wire_msg m;
    m.type = CV_MSG_SCENE_REQUEST;
    memcpy(m.u.scene_request_hash, u->a.scene_hash, CV_WIRE_HASH_BYTES);
    int rc = send_msg(s, &m);
    if (rc) return rc;
  }
  renderer *r = s->rend;
  pthread_mutex_lock(&r->mu);
  int idle = !r->has_job && !r->done;
  pthread_mutex_unlock(&r->mu);
  if (!idle) return 0;
  for (int i = 0; i < s->count; i++) {
    unit *u = s->units[i];
    if (u->state != UNIT_READY) continue;
    u->state = UNIT_RENDERING;
    pthread_mutex_lock(&r->mu);
    r->job = *u;
    atomic_store(&r->cancel, 0);
    r->has_job = 1;
    pthread_cond_broadcast(&r->cond);
    pthread_mutex_unlock(&r->mu);
    break;
  }
  return 0;
}

static int on_assign(session *s, const cv_msg_unit_assign *a) {
  char text[CV_ERROR_MESSAGE_MAX + 64];
  if (s->asked == 0) {
    snprintf(text, sizeof text, "UNIT_ASSIGN of unit %llu beyond the %d slots requested",
             (unsigned long long)a->unit_id, SLOTS);
    return protocol_error(s, CV_EPARSE, text);
  }
  if (find_unit(s, a->unit_id) >= 0) {
    snprintf(text, sizeof text, "unit %llu assigned twice", (unsigned long long)a->unit_id);
    return protocol_error(s, CV_EPARSE, text);
  }
  if (a->strategy > CV_STRATEGY_BSDF_ONLY) {
    snprintf(text, sizeof text, "UNIT_ASSIGN: unit %llu has light strategy %u, expected 0 to 2",
             (unsigned long long)a->unit_id, a->strategy);
    return protocol_error(s, CV_EINVAL, text);
  }
  s->asked--;
  cv__unit_options options;
  cv_error err = {0};
  int rc = cv__entry_check(a->scene_entry, &err);
  if (!rc) rc = cv__unit_options_parse(a->scene_options, &options, &err);
  if (rc) {
    snprintf(text, sizeof text, "unit %llu: %s", (unsigned long long)a->unit_id, err.message);
    rc = unit_failed(s, a->unit_id, rc, text);
    return rc ? rc : request_units(s, 1);
  }
  unit *u = malloc(sizeof *u);
  if (!u) return protocol_error(s, CV_ENOMEM, "out of memory for a unit");
  u->a = *a;
  u->options = options;
  u->cancelled = 0;
  u->state = cv__cache_has(s->cache, a->scene_hash, a->scene_entry, a->scene_bytes)
                 ? UNIT_READY
                 : UNIT_NEED_SCENE;
  s->units[s->count++] = u;
  return pump(s);
}

static int on_cancel(session *s, uint64_t id) {
  int i = find_unit(s, id);
  if (i < 0) {
    /* Its result may be on the way already: not an error. */
    cv__log("UNIT_CANCEL of unit %llu, which is not held (ignored)", (unsigned long long)id);
    return 0;
  }
  if (s->units[i]->state == UNIT_RENDERING) {
    s->units[i]->cancelled = 1;
    atomic_store(&s->rend->cancel, 1);
    cv__log("unit %llu cancelled while rendering; stopping it", (unsigned long long)id);
    return 0; /* its slot frees when the render thread gives it back */
  }
  cv__log("unit %llu cancelled", (unsigned long long)id);
  remove_unit(s, i);
  int rc = request_units(s, 1);
  return rc ? rc : pump(s);
}

static int on_chunk(session *s, const cv_msg_scene_chunk *c) {
  int done = 0;
  cv_error err = {0};
  int rc = cv__cache_chunk(s->cache, c, &done, &err);
  if (rc) {
    char text[CV_ERROR_MESSAGE_MAX + 300];
    return protocol_error(s, rc, cv_error_format(&err, text, sizeof text));
  }
  if (!done) return 0;
  for (int i = 0; i < s->count; i++) {
    unit *u = s->units[i];
    if (u->state == UNIT_NEED_SCENE && memcmp(u->a.scene_hash, c->hash, CV_WIRE_HASH_BYTES) == 0 &&
        cv__cache_has(s->cache, u->a.scene_hash, u->a.scene_entry, u->a.scene_bytes))
      u->state = UNIT_READY;
  }
  cv__log("scene received: %llu bytes, SHA-256 checked", (unsigned long long)c->total);
  return pump(s);
}

/* Takes the render thread's result, if there is one. */
static int on_render_done(session *s) {
  renderer *r = s->rend;
  pthread_mutex_lock(&r->mu);
  int done = r->done;
  r->done = 0;
  pthread_mutex_unlock(&r->mu);
  if (!done) return 0;
  const cv_msg_unit_assign *a = &r->job.a;
  int i = find_unit(s, a->unit_id);
  int rc = 0;
  if (i < 0 || s->units[i]->cancelled) {
    cv__log("unit %llu dropped (cancelled)", (unsigned long long)a->unit_id);
  } else if (r->rc) {
    rc = unit_failed(s, a->unit_id, r->rc, r->message);
  } else {
    cv_wire_msg *m = calloc(1, sizeof *m);
    if (!m) return protocol_error(s, CV_ENOMEM, "out of memory for a result");
    m->type = CV_MSG_UNIT_RESULT;
    m->u.result = (cv_msg_unit_result){a->unit_id,   a->x0,      a->y0,      a->tile_w, a->tile_h,
                                       a->spp_begin, a->spp_end, r->seconds, r->pixels};
    rc = send_msg(s, m);
    free(m);
    if (!rc)
      cv__log("unit %llu done: job %llu, tile %ux%u at (%u, %u), samples [%u, %u), %.2f s",
              (unsigned long long)a->unit_id, (unsigned long long)a->job_id, a->tile_w, a->tile_h,
              a->x0, a->y0, a->spp_begin, a->spp_end, (double)r->seconds);
  }
  free(r->pixels);
  r->pixels = NULL;
  if (i >= 0) remove_unit(s, i);
  if (!rc) rc = request_units(s, 1);
  return rc ? rc : pump(s);
}

static int on_frame(session *s, const cv_wire_msg *m) {
  char text[CV_ERROR_MESSAGE_MAX + 64];
  switch (m->type) {
    case CV_MSG_UNIT_ASSIGN:
      return on_assign(s, &m->u.assign);
    case CV_MSG_UNIT_CANCEL:
      return on_cancel(s, m->u.cancel_unit_id);
    case CV_MSG_SCENE_CHUNK:
      return on_chunk(s, &m->u.chunk);
    case CV_MSG_BYE:
      cv__log("the coordinator said BYE");
      return SESSION_BYE;
    case CV_MSG_ERROR:
      cv__log("the coordinator reports an error (%s): %s", cv_strerror(m->u.error.code),
              m->u.error.message);
      return SESSION_ERROR;
    default:
      snprintf(text, sizeof text, "unexpected %s frame in a session", cv_wire_type_name(m->type));
      return protocol_error(s, CV_EPARSE, text);
  }
}

static int send_heartbeat(session *s) {
  static cv_wire_msg m; /* 2 KiB of ids; main thread only */
  m.type = CV_MSG_HEARTBEAT;
  m.u.heartbeat.count = (uint32_t)s->count;
  for (int i = 0; i < s->count; i++) m.u.heartbeat.unit_ids[i] = s->units[i]->a.unit_id;
  return send_msg(s, &m);
}

/* Reads and handles the frames that have arrived (a bounded number). */
static int read_frames(session *s) {
  static cv_wire_msg m; /* 6 KiB; main thread only */
  for (int k = 0; k < FRAMES_PER_ROUND; k++) {
    cv_error err = {0};
    int rc = cv__link_read(s->link, &m, &err);
    if (rc == CV__LINK_AGAIN) return 0;
    if (rc == CV__LINK_EOF) {
      cv__log("the coordinator closed the connection");
      return SESSION_EOF;
    }
    if (rc == CV_EIO) {
      cv__log("%s", err.message);
      return SESSION_ERROR;
    }
    if (rc < 0) {
      char text[CV_ERROR_MESSAGE_MAX + 300];
      return protocol_error(s, rc, cv_error_format(&err, text, sizeof text));
    }
    rc = on_frame(s, &m);
    if (rc) return rc;
  }
  return 0;
}

static int session_loop(session *s, int wake_fd) {
  int rc = request_units(s, SLOTS);
  if (rc) return rc;
  for (;;) {
    uint64_t now = cv__now_ms();
    if (now >= s->next_heartbeat) {
      rc = send_heartbeat(s);
      if (rc) return rc;
      s->next_heartbeat = now + s->heartbeat_every;
    }
    int buffered = s->link->in_at < s->link->in_len;
    struct pollfd p[3] = {
        {s->link->fd, (short)(POLLIN | (cv__link_pending(s->link) ? POLLOUT : 0)), 0},
        {wake_fd, POLLIN, 0},
        {stop_pipe[0], POLLIN, 0},
    };
    uint64_t wait = s->next_heartbeat - now;
    int n = poll(p, 3, buffered ? 0 : wait > 60000 ? 60000 : (int)wait);
    if (n < 0 && errno != EINTR) {
      cv__log("poll: %s", strerror(errno));
      return SESSION_ERROR;
    }
    if (stop_requested) return SESSION_STOP;
    if (n < 0) continue;
    if (p[1].revents & POLLIN) {
      drain(wake_fd);
      rc = on_render_done(s);
      if (rc) return rc;
    }
    if (buffered || (p[0].revents & (POLLIN | POLLHUP | POLLERR))) {
      rc = read_frames(s);
      if (rc) return rc;
    }
    if (p[0].revents & POLLOUT) {
      cv_error err = {0};
      if (cv__link_flush(s->link, &err)) {
        cv__log("%s", err.message);
        return SESSION_ERROR;
      }
    }
  }
}

/* Ends a session: stops the render (its result is dropped: the units go
 * back to the coordinator by lease expiry) and forgets every unit. */
static void session_end(session *s) {
  renderer *r = s->rend;
  pthread_mutex_lock(&r->mu);
  if (r->has_job) atomic_store(&r->cancel, 1);
  while (r->has_job) pthread_cond_wait(&r->cond, &r->mu);
  r->done = 0;
  free(r->pixels);
  r->pixels = NULL;
  pthread_mutex_unlock(&r->mu);
  if (s->count) cv__log("%d unit(s) dropped with the connection", s->count);
  while (s->count) remove_unit(s, s->count - 1);
  cv__cache_abort(s->cache);
}

/* ---- main: connect, handshake, session, again ---- */

/* Sleeps ms, or less if a stop is requested. */
static void sleep_ms(uint64_t ms) {
  uint64_t deadline = cv__now_ms() + ms;
  while (!stop_requested) {
    uint64_t now = cv__now_ms();
    if (now >= deadline) return;
    struct pollfd p = {stop_pipe[0], POLLIN, 0};
    poll(&p, 1, (int)(deadline - now));
  }
}

int main(int argc, char **argv) {
  config cfg;
  int rc = parse_args(argc, argv, &cfg);
  if (rc) {
    free(cfg.cache_dir);
    return rc < 0 ? 0 : rc;
  }
  cv_error err = {0};
  char text[CV_ERROR_MESSAGE_MAX + 300];
  cv_auth_key key;
  if (cv_auth_init(&err) || cv_auth_key_load(cfg.secret_file, &key, &err)) {
    cv__log("%s", cv_error_format(&err, text, sizeof text));
    free(cfg.cache_dir);
    return 1;
  }
  int exit_code = 1;
  int wake[2] = {-1, -1};
  cv__scene_cache cache;
  renderer rend;
  int rend_started = 0;
  memset(&cache, 0, sizeof cache);
  cache.fd = -1;
  if (cv__cache_init(&cache, cfg.cache_dir, &err)) {
    cv__log("scene cache: %s", cv_error_format(&err, text, sizeof text));
    goto out;
  }
  if (make_pipe(stop_pipe) || make_pipe(wake)) {
    cv__log("pipe: %s", strerror(errno));
    goto out;
  }
  struct sigaction sa;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, NULL);
  sigaction(SIGTERM, &sa, NULL);
  signal(SIGPIPE, SIG_IGN);
  if (renderer_start(&rend, &cfg, wake[1])) {
    cv__log("cannot start the render thread");
    goto out;
  }
  rend_started = 1;
  cv__log("%s: %d threads, cache %s, coordinator %s", cfg.name, cfg.threads, cfg.cache_dir,
          cfg.coordinator);

  static cv__link link;
  uint64_t started = cv__now_ms(), last_report = 0, delay = BACKOFF_MIN_MS;
  unsigned failures = 0, unreported = 0;
  for (;;) {
    if (stop_requested) {
      cv__log("stopping");
      exit_code = 0;
      break;
    }
    cv_error e = {0};
    cv_msg_welcome welcome;
    rc = cv__link_connect(&link, cfg.host, cfg.port, CONNECT_TIMEOUT_MS, &e);
    if (rc == CV_OK)
      rc = cv__link_handshake(&link, &key, (uint16_t)(cfg.threads > 65535 ? 65535 : cfg.threads),
                              cfg.name, HANDSHAKE_TIMEOUT_MS, stop_pipe[0], &welcome, &e);
    if (rc == CV__HANDSHAKE_FATAL || rc == CV__LINK_STOPPED) {
      cv__link_close(&link, CLOSE_DRAIN_MS);
      exit_code = rc == CV__LINK_STOPPED ? 0 : 1;
      break;
    }
    if (rc != CV_OK) {
      cv__link_close(&link, CLOSE_DRAIN_MS);
      uint64_t now = cv__now_ms();
      /* With --once, only reaching the coordinator is retried; a
       * coordinator that misbehaves fails the run. */
      if (cfg.once && (rc != CV_EIO && rc != CV_ENOTFOUND)) {
        cv__log("%s", e.message);
        break;
      }
      if (cfg.once && now - started >= ONCE_CONNECT_MS) {
        cv__log("giving up after %d s: %s", ONCE_CONNECT_MS / 1000, e.message);
        break;
      }
      failures++;
      /* Random jitter in [delay/2, delay] keeps a farm of workers from
       * reconnecting in lockstep after a coordinator restart. */
      uint64_t wait = delay / 2 + randombytes_uniform((uint32_t)(delay / 2 + 1));
      if (cfg.once && wait > started + ONCE_CONNECT_MS - now)
        wait = started + ONCE_CONNECT_MS - now;
      if (last_report == 0 || now - last_report >= 1000) {
        if (unreported)
          cv__log("%s (attempt %u, %u not shown; retrying in %llu ms)", e.message, failures,
                  unreported, (unsigned long long)wait);
        else
          cv__log("%s (attempt %u; retrying in %llu ms)", e.message, failures,
                  (unsigned long long)wait);
        last_report = now;
        unreported = 0;
      } else {
        unreported++;
      }
      sleep_ms(wait);
      delay = delay * 2 > BACKOFF_MAX_MS ? BACKOFF_MAX_MS : delay * 2;
      continue;
    }
    cv__log("connected to %s as worker %llu (heartbeat %u ms, lease %u ms)", link.peer,
            (unsigned long long)welcome.worker_id, welcome.heartbeat_ms, welcome.lease_ms);
    failures = unreported = 0;
    last_report = 0;
    uint64_t session_start = cv__now_ms();
    drain(wake[0]);
    session s = {0};
    s.link = &link;
    s.rend = &rend;
    s.cache = &cache;
    /* "At least every heartbeat ms": a quarter early absorbs timer and
     * scheduling slack. */
    s.heartbeat_every = welcome.heartbeat_ms - welcome.heartbeat_ms / 4;
    if (s.heartbeat_every < 1) s.heartbeat_every = 1;
    s.next_heartbeat = cv__now_ms() + s.heartbeat_every;
    int end = session_loop(&s, wake[0]);
    session_end(&s);
    if (end == SESSION_STOP) {
      cv_wire_msg bye;
      bye.type = CV_MSG_BYE;
      cv_error ignored = {0};
      cv__link_send(&link, &bye, &ignored);
    }
    cv__link_close(&link, CLOSE_DRAIN_MS);
    if (end == SESSION_STOP) {
      cv__log("stopping");
      exit_code = 0;
      break;
    }
    if (cfg.once) {
      exit_code = end == SESSION_ERROR ? 1 : 0;
      break;
    }
    /* A coordinator that fails every session at once (a bad scene, a bug)
     * gets the same back-off as one that cannot be reached. */
    if (end != SESSION_ERROR || cv__now_ms() - session_start >= HEALTHY_SESSION_MS)
      delay = BACKOFF_MIN_MS;
    uint64_t wait = delay / 2 + randombytes_uniform((uint32_t)(delay / 2 + 1));
    cv__log("reconnecting in %llu ms", (unsigned long long)wait);
    sleep_ms(wait);
    delay = delay * 2 > BACKOFF_MAX_MS ? BACKOFF_MAX_MS : delay * 2;
  }

out:
  if (rend_started) renderer_stop(&rend);
  cv__cache_free(&cache);
  cv_auth_key_wipe(&key);
  free(cfg.cache_dir);
  for (int i = 0; i < 2; i++) {
    if (wake[i] >= 0) close(wake[i]);
    if (stop_pipe[i] >= 0) close(stop_pipe[i]);
  }
  return exit_code;
}
