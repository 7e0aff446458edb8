/* render_thread.c: the converge-worker's render thread. It hands one unit
 * at a time to the renderer process (render_process.c), which owns the
 * loaded scene (loading one can take as long as rendering, so it happens
 * there and not on the main thread) and renders with cv_render_image over
 * --threads; the main thread hands it units and takes results through
 * render_thread.h. Why a thread of its own: worker_main.c, "Threads". */
#include "render_thread.h"

#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* Renders r->job into r->pixels (or sets r->rc and r->message). */
static void render_unit(cv__render_thread *r) {
  uint64_t before = r->process.started;
  r->rc = cv__render_process_render(&r->process, &r->job, &r->options, &r->pixels, &r->seconds,
                                    r->message, sizeof r->message);
  if (r->rc == CV_ECRASHED) cv__log("%s", r->message);
  if (r->process.started != before && before > 0)
    cv__log("renderer process started again (%llu so far)", (unsigned long long)r->process.started);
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
  /* Here, on this thread: the child is tied to the thread that started it
   * (PR_SET_PDEATHSIG). */
  cv__render_process_free(&r->process);
  return NULL;
}

int cv__render_thread_start(cv__render_thread *r, const char *cache_dir, int threads, int wake_fd,
                            int inject_nonfinite) {
  memset(r, 0, sizeof *r);
  pthread_mutex_init(&r->mu, NULL);
  pthread_cond_init(&r->cond, NULL);
  r->wake_fd = wake_fd;
  if (cv__render_process_init(&r->process, cache_dir, threads, inject_nonfinite) != 0) return -1;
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
  atomic_store(r->process.cancel, 1);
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
  atomic_store(r->process.cancel, 0);
  r->has_job = 1;
  pthread_cond_broadcast(&r->cond);
  pthread_mutex_unlock(&r->mu);
}

void cv__render_thread_cancel(cv__render_thread *r) { atomic_store(r->process.cancel, 1); }

int cv__render_thread_take(cv__render_thread *r) {
  pthread_mutex_lock(&r->mu);
  int done = r->done;
  r->done = 0;
  pthread_mutex_unlock(&r->mu);
  return done;
}

void cv__render_thread_abandon(cv__render_thread *r) {
  pthread_mutex_lock(&r->mu);
  if (r->has_job) atomic_store(r->process.cancel, 1);
  while (r->has_job) pthread_cond_wait(&r->cond, &r->mu);
  r->done = 0;
  free(r->pixels);
  r->pixels = NULL;
  pthread_mutex_unlock(&r->mu);
}
