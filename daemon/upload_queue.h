/* upload_queue.h: scene uploads checked on a thread of their own.
 *
 * Checking an upload means loading the scene with the renderer: 0.3 s for
 * a 100k-triangle model, seconds for millions. On the daemon's loop that
 * would stall every worker and HTTP client for as long, so the HTTP API
 * suspends the upload's connection, queues it here, and resumes it when
 * the check is done; the rest (the farm, the store, the answer) stays on
 * the loop thread. One thread, first in first out: two uploads of the same
 * bytes never race for the same scene folder. Internal to http_api.c. */
#ifndef CV_UPLOAD_QUEUE_H
#define CV_UPLOAD_QUEUE_H

#include "cv_error.h"
#include "cv_scene_upload.h"

#include <stddef.h>
#include <stdint.h>

typedef struct cv__upload_task {
  /* In: set by the caller, borrowed until the task is finished. */
  const char *scenes_dir;
  const void *data;
  size_t len;
  const char *kind; /* "glb" or "tar" */
  uint64_t max_bytes;
  void *owner; /* the caller's (its connection) */
  /* Out: cv_scene_upload_store's, or stopped (never checked: the daemon
   * is stopping). */
  int rc;
  int stopped;
  cv_error err;
  cv_scene_upload_result result;
  struct cv__upload_task *next; /* the queue's */
} cv__upload_task;

typedef struct cv__upload_queue cv__upload_queue;

int cv__upload_queue_new(cv__upload_queue **out, cv_error *err);

/* Queues a task (the caller keeps it, untouched, until it comes back from
 * cv__upload_queue_finished). */
void cv__upload_queue_submit(cv__upload_queue *q, cv__upload_task *t);

/* The tasks finished since the last call, oldest first, as a list through
 * their next fields (NULL if none). */
cv__upload_task *cv__upload_queue_finished(cv__upload_queue *q);

/* Stops the thread after the task it is checking; the tasks not started
 * finish stopped (rc CV_EINTERNAL, "the daemon is stopping"). All of them are then
 * in the next cv__upload_queue_finished list; call it before the free. */
void cv__upload_queue_stop(cv__upload_queue *q);

/* After cv__upload_queue_stop and its last finished list. */
void cv__upload_queue_free(cv__upload_queue *q);

#endif
