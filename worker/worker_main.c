/* worker_main.c: the converge-worker program: its command line, stopping on
 * SIGINT / SIGTERM, and the reconnecting loop (connect, handshake, session,
 * back-off, again). The other files of the program: session.c (a session's
 * units, PROTOCOL.md), inflight.c (how many units to hold), render_thread.c
 * (the render thread), render_process.c (the renderer process it hands each
 * unit to, so a scene that crashes the renderer costs a unit, not the
 * worker), worker_link.c (the connection and its frames), scene_cache.c
 * (scenes on disk and the one loaded), fault_inject.c (a test hook: NaN
 * and Inf samples in every unit).
 *
 * Threads: the main thread owns the socket and is its only writer, so frames
 * never interleave and need no lock; in a session (session.c) it polls the
 * socket, the heartbeat timer, scene downloads and the render thread's
 * wake-up pipe. Units render on one render thread (render_thread.c, which
 * spreads each over --threads with cv_render_image) because a unit can take
 * far longer than the heartbeat period: a render on the main thread would
 * starve heartbeats and let the coordinator's lease on the unit expire. The
 * render thread waits on the renderer process, which loads scenes (that can
 * take as long as rendering) and renders; the main thread and the render
 * thread hand over one unit at a time under the render thread's mutex;
 * signals reach only the main thread. */
#include "cv_worker.h"
#include "fault_inject.h"
#include "render_process.h"
#include "render_thread.h"
#include "session.h"

#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <poll.h>
#include <pwd.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define CONNECT_TIMEOUT_MS 10000
#define HANDSHAKE_TIMEOUT_MS 30000
#define ONCE_CONNECT_MS 30000 /* --once: how long the first connection is retried */
#define BACKOFF_MIN_MS 100
#define BACKOFF_MAX_MS 5000
#define CLOSE_DRAIN_MS 1000
#define HEALTHY_SESSION_MS 10000 /* a session this long resets the back-off */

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
  int inject_nonfinite; /* the test hook's N (fault_inject.h), 0: off */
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
          "  --once                   exit after one session (0 if it ended cleanly)\n"
          "\n"
          "A test hook, never for production: %s=N (0 to %d) puts\n"
          "N NaN, N +Inf and N -Inf samples in every unit, in place of rendered ones.\n",
          CV__INJECT_NONFINITE_ENV, CV__INJECT_NONFINITE_MAX);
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
  const char *inject = getenv(CV__INJECT_NONFINITE_ENV);
  if (inject) {
    char *end;
    errno = 0;
    long v = strtol(inject, &end, 10);
    if (errno || end == inject || *end || v < 0 || v > CV__INJECT_NONFINITE_MAX)
      return bad_usage("%s (a test hook) must be an integer in [0, %d], got '%s'",
                       CV__INJECT_NONFINITE_ENV, CV__INJECT_NONFINITE_MAX, inject);
    c->inject_nonfinite = (int)v;
  }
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

/* `converge-worker --render-process FD CANCEL_FD THREADS CACHE_DIR`: the
 * renderer process the render thread starts (render_process.c), not for
 * users. */
static int render_process_main(int argc, char **argv) {
  prog = "converge-worker (renderer)";
  char *end;
  long fd = argc == 6 ? strtol(argv[2], &end, 10) : -1;
  long cancel_fd = argc == 6 ? strtol(argv[3], &end, 10) : -1;
  long threads = argc == 6 ? strtol(argv[4], &end, 10) : -1;
  if (fd < 0 || cancel_fd < 0 || threads < 0 || threads > 1024) {
    cv__log("--render-process is started by converge-worker itself");
    return 2;
  }
  return cv__render_process_main((int)fd, (int)cancel_fd, argv[5], (int)threads);
}

int main(int argc, char **argv) {
  if (argc > 1 && strcmp(argv[1], "--render-process") == 0) return render_process_main(argc, argv);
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
  cv__render_thread rend;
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
  if (cv__render_thread_start(&rend, cfg.cache_dir, cfg.threads, wake[1], cfg.inject_nonfinite)) {
    cv__log("cannot start the render thread");
    goto out;
  }
  rend_started = 1;
  cv__log("%s: %d threads, cache %s, coordinator %s", cfg.name, cfg.threads, cfg.cache_dir,
          cfg.coordinator);
  if (cfg.inject_nonfinite)
    cv__log(
        "TEST HOOK %s=%d: every unit gets %d NaN, %d +Inf and %d -Inf samples in place of "
        "rendered ones; never use this in production",
        CV__INJECT_NONFINITE_ENV, cfg.inject_nonfinite, cfg.inject_nonfinite, cfg.inject_nonfinite,
        cfg.inject_nonfinite);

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
    cv__session s;
    cv__session_init(&s, &link, &rend, &cache, welcome.heartbeat_ms);
    int end = cv__session_run(&s, wake[0], stop_pipe[0]);
    cv__session_end(&s);
    if (end == CV__SESSION_STOP) {
      cv_wire_msg bye;
      bye.type = CV_MSG_BYE;
      cv_error ignored = {0};
      cv__link_send(&link, &bye, &ignored);
    }
    cv__link_close(&link, CLOSE_DRAIN_MS);
    if (end == CV__SESSION_STOP) {
      cv__log("stopping");
      exit_code = 0;
      break;
    }
    if (cfg.once) {
      exit_code = end == CV__SESSION_ERROR ? 1 : 0;
      break;
    }
    /* A coordinator that fails every session at once (a bad scene, a bug)
     * gets the same back-off as one that cannot be reached. */
    if (end != CV__SESSION_ERROR || cv__now_ms() - session_start >= HEALTHY_SESSION_MS)
      delay = BACKOFF_MIN_MS;
    uint64_t wait = delay / 2 + randombytes_uniform((uint32_t)(delay / 2 + 1));
    cv__log("reconnecting in %llu ms", (unsigned long long)wait);
    sleep_ms(wait);
    delay = delay * 2 > BACKOFF_MAX_MS ? BACKOFF_MAX_MS : delay * 2;
  }

out:
  if (rend_started) cv__render_thread_stop(&rend);
  cv__cache_free(&cache);
  cv_auth_key_wipe(&key);
  free(cfg.cache_dir);
  for (int i = 0; i < 2; i++) {
    if (wake[i] >= 0) close(wake[i]);
    if (stop_pipe[i] >= 0) close(stop_pipe[i]);
  }
  return exit_code;
}
