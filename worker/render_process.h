/* render_process.h: the converge-worker's renderer process (internal, cv__
 * names). Scenes come from outside and are hostile until proven otherwise:
 * a scene that crashes the renderer (an Embree assertion, a bug of ours)
 * must cost the unit, not the worker. So the scene is loaded and the unit
 * rendered in a child process, the worker binary itself started with
 * --render-process; the render thread hands it one unit at a time over a
 * socket pair and waits for the pixels. When the child dies, the unit fails
 * with the reason (the signal) and the next unit starts a new child.
 *
 * The child keeps the scene it loaded (and its BVH) between units, as the
 * render thread did. The cancel flag lives in a page both processes map, so
 * a cancel reaches a render in progress without a message. */
#ifndef CV_RENDER_PROCESS_H
#define CV_RENDER_PROCESS_H

#include "cv_worker.h"

#include <stdatomic.h>
#include <sys/types.h>

typedef struct cv__render_process {
  pid_t pid;             /* the child, 0 when none runs */
  int fd;                /* the parent's end of the socket pair, -1 when none */
  int cancel_fd;         /* the shared page (a memfd) */
  atomic_int *cancel;    /* in that page: non-zero asks the render to stop */
  const char *cache_dir; /* borrowed */
  int threads;
  int inject_nonfinite; /* the test hook's N (fault_inject.h), 0: off */
  uint64_t started;     /* children started, for the log */
} cv__render_process;

/* Prepares p (the shared page; the child starts with the first unit).
 * cache_dir is borrowed for p's life; inject_nonfinite is the test hook's
 * N (fault_inject.h), 0 when off. Returns 0 or -1 (errno set). */
int cv__render_process_init(cv__render_process *p, const char *cache_dir, int threads,
                            int inject_nonfinite);

/* Stops the child (closing its socket, then SIGKILL) and frees p. */
void cv__render_process_free(cv__render_process *p);

/* Renders unit a with options o in the child, starting one if none runs.
 * Returns 0 with *pixels (tile_w * tile_h * CV_WIRE_PIXEL_BYTES, malloc'd:
 * the caller frees) and *seconds (the render's wall time, the scene load
 * left out); else a negative CV_E code with message (<= CV_WIRE_TEXT_MAX,
 * naming the unit): the child's own failure (the scene does not load, the
 * camera is refused, the render was cancelled: CV_EINTERNAL), or
 * CV_ECRASHED when the child died on the unit (the message names the
 * signal; the child is reaped and the next call starts a new one). */
int cv__render_process_render(cv__render_process *p, const cv_msg_unit_assign *a,
                              const cv__unit_options *o, unsigned char **pixels, float *seconds,
                              char *message, size_t message_size);

/* The child's side: serves units on fd (the socket pair) until it closes,
 * with the cancel page on cancel_fd. Returns the process's exit status. */
int cv__render_process_main(int fd, int cancel_fd, const char *cache_dir, int threads);

#endif
