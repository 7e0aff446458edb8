/* render_process.c: the renderer process (render_process.h): the parent's
 * side (start the child, hand it a unit, read the pixels back, reap it when
 * it dies) and the child's (load the scene, render, reply). */
#include "render_process.h"

#include "cv_monotonic.h"
#include "fault_inject.h"

#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

/* What crosses the socket pair: the same binary on both ends, so plain
 * structs (no pointers inside). */
typedef struct request {
  cv_msg_unit_assign unit;
  cv__unit_options options;
  int32_t inject_nonfinite; /* the test hook's N (fault_inject.h), 0: off */
} request;

typedef struct reply {
  int32_t rc;
  float seconds;
  uint32_t pixel_bytes; /* that many bytes follow: 0, or the tile's */
  char message[CV_WIRE_TEXT_MAX + 1];
} reply;

static int write_all(int fd, const void *data, size_t n) {
  const unsigned char *p = data;
  while (n > 0) {
    ssize_t k = send(fd, p, n, MSG_NOSIGNAL);
    if (k < 0 && errno == EINTR) continue;
    if (k <= 0) return -1;
    p += k;
    n -= (size_t)k;
  }
  return 0;
}

/* 0 when all n bytes came, -1 on an error or the peer's close. */
static int read_all(int fd, void *data, size_t n) {
  unsigned char *p = data;
  while (n > 0) {
    ssize_t k = read(fd, p, n);
    if (k < 0 && errno == EINTR) continue;
    if (k <= 0) return -1;
    p += k;
    n -= (size_t)k;
  }
  return 0;
}

static size_t tile_bytes(const cv_msg_unit_assign *a) {
  return (size_t)a->tile_w * a->tile_h * CV_WIRE_PIXEL_BYTES;
}

/* ---- the parent's side ---- */

int cv__render_process_init(cv__render_process *p, const char *cache_dir, int threads,
                            int inject_nonfinite) {
  memset(p, 0, sizeof *p);
  p->fd = -1;
  p->cache_dir = cache_dir;
  p->threads = threads;
  p->inject_nonfinite = inject_nonfinite;
  long page = sysconf(_SC_PAGESIZE);
  p->cancel_fd = memfd_create("converge-render-cancel", MFD_CLOEXEC);
  if (p->cancel_fd < 0) return -1;
  void *m = MAP_FAILED;
  if (ftruncate(p->cancel_fd, page) == 0)
    m = mmap(NULL, (size_t)page, PROT_READ | PROT_WRITE, MAP_SHARED, p->cancel_fd, 0);
  if (m == MAP_FAILED) {
    close(p->cancel_fd);
    return -1;
  }
  p->cancel = m;
  atomic_init(p->cancel, 0);
  return 0;
}

/* Closes the child's socket and waits for it, killing it if it is still
 * busy; describes how it ended into why (may be NULL). */
static void reap(cv__render_process *p, int kill_it, char *why, size_t why_size) {
  if (p->fd >= 0) close(p->fd);
  p->fd = -1;
  if (!p->pid) return;
  if (kill_it) kill(p->pid, SIGKILL);
  int status = 0;
  pid_t got;
  while ((got = waitpid(p->pid, &status, 0)) < 0 && errno == EINTR) {
  }
  if (why && got == p->pid && WIFSIGNALED(status))
    snprintf(why, why_size, "signal %d (%s)", WTERMSIG(status), strsignal(WTERMSIG(status)));
  else if (why && got == p->pid && WIFEXITED(status))
    snprintf(why, why_size, "exit status %d", WEXITSTATUS(status));
  else if (why)
    snprintf(why, why_size, "an unknown end");
  p->pid = 0;
}

void cv__render_process_free(cv__render_process *p) {
  reap(p, 1, NULL, 0);
  if (p->cancel) munmap(p->cancel, (size_t)sysconf(_SC_PAGESIZE));
  if (p->cancel_fd >= 0) close(p->cancel_fd);
  p->cancel = NULL;
  p->cancel_fd = -1;
}

/* Starts the child: this very binary (/proc/self/exe) with
 * --render-process. Everything the child needs is prepared before fork:
 * between fork and exec a process with threads may only make async-signal-
 * safe calls. */
static int spawn(cv__render_process *p) {
  int sv[2];
  if (socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) != 0) return -1;
  char fd_arg[16], cancel_arg[16], threads_arg[16];
  snprintf(fd_arg, sizeof fd_arg, "%d", sv[1]);
  snprintf(cancel_arg, sizeof cancel_arg, "%d", p->cancel_fd);
  snprintf(threads_arg, sizeof threads_arg, "%d", p->threads);
  char *argv[] = {"converge-worker", "--render-process",   fd_arg, cancel_arg,
                  threads_arg,       (char *)p->cache_dir, NULL};
  pid_t parent = getpid();
  pid_t pid = fork();
  if (pid < 0) {
    close(sv[0]);
    close(sv[1]);
    return -1;
  }
  if (pid == 0) {
    /* The child dies with the thread that started it (it would otherwise
     * render on for a worker that is gone). */
    if (prctl(PR_SET_PDEATHSIG, SIGKILL) != 0 || getppid() != parent) _exit(127);
    if (fcntl(sv[1], F_SETFD, 0) != 0 || fcntl(p->cancel_fd, F_SETFD, 0) != 0) _exit(127);
    execv("/proc/self/exe", argv);
    _exit(127);
  }
  close(sv[1]);
  p->fd = sv[0];
  p->pid = pid;
  p->started++;
  return 0;
}

int cv__render_process_render(cv__render_process *p, const cv_msg_unit_assign *a,
                              const cv__unit_options *o, unsigned char **pixels, float *seconds,
                              char *message, size_t message_size) {
  *pixels = NULL;
  *seconds = 0.0f;
  message[0] = '\0';
  unsigned long long id = (unsigned long long)a->unit_id;
  if (!p->pid && spawn(p) != 0) {
    snprintf(message, message_size, "unit %llu: cannot start the renderer process: %s", id,
             strerror(errno));
    return CV_EINTERNAL;
  }
  request rq;
  memset(&rq, 0, sizeof rq);
  rq.unit = *a;
  rq.options = *o;
  rq.inject_nonfinite = p->inject_nonfinite;
  /* A child that died between units (killed from outside) refuses the
   * request itself: that is not this unit's doing, so it goes to a new
   * child. Only a death after the unit was taken counts against it. */
  if (write_all(p->fd, &rq, sizeof rq) != 0) {
    char why[96];
    reap(p, 1, why, sizeof why);
    cv__log("the renderer process had ended between units (%s); starting a new one", why);
    if (spawn(p) != 0 || write_all(p->fd, &rq, sizeof rq) != 0) {
      reap(p, 1, NULL, 0);
      snprintf(message, message_size, "unit %llu: cannot start the renderer process: %s", id,
               strerror(errno));
      return CV_EINTERNAL;
    }
  }
  reply rp;
  if (read_all(p->fd, &rp, sizeof rp) == 0) {
    rp.message[sizeof rp.message - 1] = '\0';
    if (rp.rc == CV_OK && rp.pixel_bytes != tile_bytes(a)) {
      snprintf(message, message_size, "unit %llu: the renderer process sent %u bytes, not %zu", id,
               rp.pixel_bytes, tile_bytes(a));
      reap(p, 1, NULL, 0); /* out of step: start afresh */
      return CV_EINTERNAL;
    }
    if (rp.rc != CV_OK) {
      snprintf(message, message_size, "%s", rp.message);
      return rp.rc < 0 ? rp.rc : CV_EINTERNAL;
    }
    unsigned char *buf = malloc(rp.pixel_bytes);
    if (!buf) {
      reap(p, 1, NULL, 0);
      snprintf(message, message_size, "unit %llu: no memory for the tile", id);
      return CV_ENOMEM;
    }
    if (read_all(p->fd, buf, rp.pixel_bytes) == 0) {
      *pixels = buf;
      *seconds = rp.seconds;
      return CV_OK;
    }
    free(buf);
  }
  /* The child closed the socket mid-unit: it died (or was killed). */
  char why[96];
  reap(p, 0, why, sizeof why);
  snprintf(message, message_size,
           "unit %llu: the renderer process died rendering it (%s); the scene may crash the "
           "renderer",
           id, why);
  return CV_ECRASHED;
}

/* ---- the child's side ---- */

static atomic_int *child_cancel;

static int cancel_cb(void *user, uint64_t done, uint64_t total) {
  (void)user;
  (void)done;
  (void)total;
  return atomic_load(child_cancel);
}

/* Loads a's scene (kept in loaded between units) and renders a into
 * *pixels (new), or fills rp with the failure. */
static void render_unit(cv__loaded_scene *loaded, const char *cache_dir, int threads,
                        const request *rq, reply *rp, unsigned char **pixels) {
  const cv_msg_unit_assign *a = &rq->unit;
  unsigned long long id = (unsigned long long)a->unit_id;
  const cv_scene *scene = NULL;
  cv_error err = {0};
  const cv_scene *before = loaded->valid ? loaded->scene : NULL;
  uint64_t t0 = cv__now_ms();
  int rc = cv__loaded_scene_get(loaded, cache_dir, a->scene_hash, a->scene_entry, &rq->options,
                                threads, &scene, &err);
  char text[CV_ERROR_MESSAGE_MAX + 300];
  if (rc == CV__SCENE_CAMERA_FAILED) {
    rp->rc = CV_EINVAL;
    /* Cut to the wire's limit for a UNIT_FAILED message. */
    snprintf(rp->message, sizeof rp->message, "unit %llu: %.230s", id, err.message);
    return;
  }
  if (rc) {
    rp->rc = rc;
    snprintf(rp->message, sizeof rp->message, "unit %llu: cannot load the scene: %s", id,
             cv_error_format(&err, text, sizeof text));
    return;
  }
  if (scene != before) {
    cv_scene_info info;
    cv_scene_get_info(scene, &info);
    cv__log("scene %s loaded: %llu triangles, %.2f s", a->scene_entry,
            (unsigned long long)info.triangles, (double)(cv__now_ms() - t0) / 1000.0);
  }
  cv_render_settings s;
  cv_render_settings_default(&s);
  s.width = (int)a->width;
  s.height = (int)a->height;
  s.seed = a->seed;
  s.max_depth = a->max_depth;
  s.rr_start_depth = a->rr_start_depth;
  s.strategy = (cv_light_strategy)a->strategy;
  s.threads = threads;
  cv_moments m = {0};
  if (cv_moments_init(&m, (int)a->x0, (int)a->y0, (int)a->tile_w, (int)a->tile_h)) {
    rp->rc = CV_ENOMEM;
    snprintf(rp->message, sizeof rp->message, "unit %llu: no memory for the tile", id);
    return;
  }
  /* Seconds, finer than cv__now_ms: the session sizes the units it holds
   * from these times, and a unit can take under a millisecond. */
  double start = cv__monotonic_seconds();
  rc = cv_render_image(scene, &s, a->spp_begin, a->spp_end, &m, cancel_cb, NULL);
  rp->seconds = (float)(cv__monotonic_seconds() - start);
  if (rc == CV_OK && rq->inject_nonfinite) {
    static int warned;
    int injected =
        cv__inject_nonfinite(scene, &s, a->spp_begin, a->spp_end, &m, rq->inject_nonfinite);
    if (injected >= 0 && injected < 3 * rq->inject_nonfinite && !warned++)
      cv__log("unit %llu: room for %d of the %d non-finite samples to inject (%s)", id, injected,
              3 * rq->inject_nonfinite, CV__INJECT_NONFINITE_ENV);
    rc = injected < 0 ? injected : CV_OK;
  }
  if (rc == CV_OK) {
    *pixels = malloc(tile_bytes(a));
    if (*pixels)
      cv_wire_pixels_pack(&m, *pixels);
    else
      rc = CV_ENOMEM;
  }
  cv_moments_free(&m);
  rp->rc = rc;
  if (rc == CV_OK)
    rp->pixel_bytes = (uint32_t)tile_bytes(a);
  else if (!atomic_load(child_cancel))
    snprintf(rp->message, sizeof rp->message, "unit %llu: render failed: %s", id, cv_strerror(rc));
  else
    snprintf(rp->message, sizeof rp->message, "unit %llu: cancelled", id);
}

int cv__render_process_main(int fd, int cancel_fd, const char *cache_dir, int threads) {
  /* SIGINT and SIGTERM are the worker's: it ends this process itself. */
  signal(SIGINT, SIG_IGN);
  signal(SIGTERM, SIG_IGN);
  void *m =
      mmap(NULL, (size_t)sysconf(_SC_PAGESIZE), PROT_READ | PROT_WRITE, MAP_SHARED, cancel_fd, 0);
  if (m == MAP_FAILED) {
    cv__log("renderer process: cannot map the cancel page: %s", strerror(errno));
    return 1;
  }
  child_cancel = m;
  cv__loaded_scene loaded;
  memset(&loaded, 0, sizeof loaded);
  request rq;
  while (read_all(fd, &rq, sizeof rq) == 0) {
    reply rp;
    memset(&rp, 0, sizeof rp);
    unsigned char *pixels = NULL;
    render_unit(&loaded, cache_dir, threads, &rq, &rp, &pixels);
    int sent = write_all(fd, &rp, sizeof rp) == 0 &&
               (!pixels || write_all(fd, pixels, rp.pixel_bytes) == 0);
    free(pixels);
    if (!sent) break;
  }
  cv__loaded_scene_free(&loaded);
  return 0;
}
