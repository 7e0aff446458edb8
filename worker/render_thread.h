/* render_thread.h: the converge-worker's render thread (internal, cv__
 * names): one thread that has a unit rendered by the renderer process
 * (render_process.h: the scene is loaded and the unit rendered there, over
 * --threads, so a scene that crashes the renderer costs a unit, not the
 * worker) and waits for it, handing one job at a time between it and the
 * main thread (why a thread of its own: worker_main.c, "Threads"). */
#ifndef CV_RENDER_THREAD_H
#define CV_RENDER_THREAD_H

#include "cv_worker.h"
#include "render_process.h"

#include <pthread.h>
#include <stdatomic.h>

/* The render thread and the one job it holds. The main thread submits a job
 * when cv__render_thread_idle says so, and reads the result fields between
 * cv__render_thread_take returning 1 and the next submit. */
typedef struct cv__render_thread {
  pthread_t tid;
  pthread_mutex_t mu;
  pthread_cond_t cond;
  int quit;
  /* Under mu: has_job while the job is the render thread's; done while the
   * result fields are the main thread's to take. */
  int has_job, done;
  cv_msg_unit_assign job;
  cv__unit_options options;
  /* The result. */
  int rc; /* 0, CV_EINTERNAL if cancelled, CV_ECRASHED, or the failure, with message */
  char message[CV_WIRE_TEXT_MAX + 1];
  unsigned char *pixels; /* tile_w * tile_h * CV_WIRE_PIXEL_BYTES, malloc'd, or NULL */
  float seconds;         /* wall time of the render, the scene load left out */
  int wake_fd;           /* written once per result */
  /* The render thread's own; its cancel flag is shared with the child. */
  cv__render_process process;
} cv__render_thread;

/* Starts the thread with SIGINT and SIGTERM blocked in it (they are the main
 * thread's); cache_dir is borrowed for the thread's life; one byte goes to
 * wake_fd for each result; inject_nonfinite is the test hook's N
 * (fault_inject.h), 0 when off. Returns 0 or -1. */
int cv__render_thread_start(cv__render_thread *r, const char *cache_dir, int threads, int wake_fd,
                            int inject_nonfinite);

/* Cancels any render, joins the thread and frees what it holds. */
void cv__render_thread_stop(cv__render_thread *r);

/* 1 if the thread has no job and no result waiting to be taken. */
int cv__render_thread_idle(cv__render_thread *r);

/* Hands the thread a unit (copied) to render; only when idle. */
void cv__render_thread_submit(cv__render_thread *r, const cv_msg_unit_assign *a,
                              const cv__unit_options *options);

/* Asks the render in progress to stop; its result comes back with rc set. */
void cv__render_thread_cancel(cv__render_thread *r);

/* 1 if a result was waiting: r->job and the result fields are then the
 * caller's until the next submit, r->pixels its to free. Else 0. */
int cv__render_thread_take(cv__render_thread *r);

/* Stops the render in progress, waits for it and drops its result. */
void cv__render_thread_abandon(cv__render_thread *r);

#endif
