/* render_thread.c: the converge-worker's render thread. It owns the loaded
 * scene (loading one can take as long as rendering, so it happens here and
 * not on the main thread) and renders one unit at a time with
 * cv_render_image over --threads; the main thread hands it units and takes
 * results through render_thread.h. Why a thread of its own: worker_main.c,
 * "Threads". */
#include "render_thread.h"

#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static int cancel_cb(void *user, uint64_t done, uint64_t total) {
  (void)done;
  (void)total;
  return atomic_load(&((cv__render_thread *)user)->cancel);
}

static double seconds_since(uint64_t start_ms) {
  return (double)(cv__now_ms() - start_ms) / 1000.0;
}

/* The render's own clock, finer than cv__now_ms: the session sizes the
 * units it holds from these times, and a unit of under a millisecond would
 * read as 0 s in milliseconds. */
static double now_seconds(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

/* Renders r->job into r->pixels (or sets r->rc and r->message). */
static void render_unit(cv__render_thread *r) {
  const cv_msg_unit_assign *a = &r->job;
  const cv_scene *scene = NULL;
  cv_error err = {0};
  r->pixels = NULL;
  r->seconds = 0.0f;
  const cv_scene *before = r->loaded.valid ? r->loaded.scene : NULL;
  uint64_t t0 = cv__now_ms();
  int rc = cv__loaded_scene_get(&r->loaded, r->cache_dir, a->scene_hash, a->scene_entry,
                                &r->options, r->threads, &scene, &err);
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
  double start = now_seconds();
  rc = cv_render_image(scene, &s, a->spp_begin, a->spp_end, &m, cancel_cb, r);
  r->seconds = (float)(now_seconds() - start);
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
  cv__render_thread *r = arg;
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

int cv__render_thread_start(cv__render_thread *r, const char *cache_dir, int threads, int wake_fd) {
  memset(r, 0, sizeof *r);
  pthread_mutex_init(&r->mu, NULL);
  pthread_cond_init(&r->cond, NULL);
  atomic_init(&r->cancel, 0);
  r->wake_fd = wake_fd;
  r->cache_dir = cache_dir;
  r->threads = threads;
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

void cv__render_thread_stop(cv__render_thread *r) {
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

int cv__render_thread_idle(cv__render_thread *r) {
  pthread_mutex_lock(&r->mu);
  int idle = !r->has_job && !r->done;
  pthread_mutex_unlock(&r->mu);
  return idle;
}

void cv__render_thread_submit(cv__render_thread *r, const cv_msg_unit_assign *a,
                              const cv__unit_options *options) {
  pthread_mutex_lock(&r->mu);
  r->job = *a;
  r->options = *options;
  atomic_store(&r->cancel, 0);
  r->has_job = 1;
  pthread_cond_broadcast(&r->cond);
  pthread_mutex_unlock(&r->mu);
}

void cv__render_thread_cancel(cv__render_thread *r) { atomic_store(&r->cancel, 1); }

int cv__render_thread_take(cv__render_thread *r) {
  pthread_mutex_lock(&r->mu);
  int done = r->done;
  r->done = 0;
  pthread_mutex_unlock(&r->mu);
  return done;
}

void cv__render_thread_abandon(cv__render_thread *r) {
  pthread_mutex_lock(&r->mu);
  if (r->has_job) atomic_store(&r->cancel, 1);
  while (r->has_job) pthread_cond_wait(&r->cond, &r->mu);
  r->done = 0;
  free(r->pixels);
  r->pixels = NULL;
  pthread_mutex_unlock(&r->mu);
}
