/* upload_queue.c: the upload-checking thread (upload_queue.h). */
#include "upload_queue.h"

#include <pthread.h>
#include <stdlib.h>

struct cv__upload_queue {
  pthread_t thread;
  pthread_mutex_t mu;
  pthread_cond_t wake;
  cv__upload_task *todo, **todo_tail;
  cv__upload_task *done, **done_tail;
  int stop;
};

static cv__upload_task *pop(cv__upload_task **head, cv__upload_task ***tail) {
  cv__upload_task *t = *head;
  if (t) {
    *head = t->next;
    if (!*head) *tail = head;
    t->next = NULL;
  }
  return t;
}

static void push(cv__upload_task ***tail, cv__upload_task *t) {
  t->next = NULL;
  **tail = t;
  *tail = &t->next;
}

static void *upload_main(void *arg) {
  cv__upload_queue *q = arg;
  pthread_mutex_lock(&q->mu);
  for (;;) {
    while (!q->todo && !q->stop) pthread_cond_wait(&q->wake, &q->mu);
    if (q->stop) break;
    cv__upload_task *t = pop(&q->todo, &q->todo_tail);
    pthread_mutex_unlock(&q->mu);
    cv_error_clear(&t->err);
    t->rc = cv_scene_upload_store(t->scenes_dir, t->data, t->len, t->kind, t->max_bytes, &t->result,
                                  &t->err);
    pthread_mutex_lock(&q->mu);
    push(&q->done_tail, t);
  }
  /* Stopping: what was never started comes back refused. */
  for (cv__upload_task *t; (t = pop(&q->todo, &q->todo_tail));) {
    t->rc = cv_error_set(&t->err, CV_EINTERNAL, NULL, 0, "the daemon is stopping");
    t->stopped = 1;
    push(&q->done_tail, t);
  }
  pthread_mutex_unlock(&q->mu);
  return NULL;
}

int cv__upload_queue_new(cv__upload_queue **out, cv_error *err) {
  cv__upload_queue *q = calloc(1, sizeof *q);
  if (!q) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  q->todo_tail = &q->todo;
  q->done_tail = &q->done;
  pthread_mutex_init(&q->mu, NULL);
  pthread_cond_init(&q->wake, NULL);
  if (pthread_create(&q->thread, NULL, upload_main, q) != 0) {
    pthread_mutex_destroy(&q->mu);
    pthread_cond_destroy(&q->wake);
    free(q);
    return cv_error_set(err, CV_EINTERNAL, NULL, 0, "cannot start the upload thread");
  }
  *out = q;
  return CV_OK;
}

void cv__upload_queue_submit(cv__upload_queue *q, cv__upload_task *t) {
  pthread_mutex_lock(&q->mu);
  push(&q->todo_tail, t);
  pthread_cond_signal(&q->wake);
  pthread_mutex_unlock(&q->mu);
}

cv__upload_task *cv__upload_queue_finished(cv__upload_queue *q) {
  pthread_mutex_lock(&q->mu);
  cv__upload_task *list = q->done;
  q->done = NULL;
  q->done_tail = &q->done;
  pthread_mutex_unlock(&q->mu);
  return list;
}

void cv__upload_queue_stop(cv__upload_queue *q) {
  if (!q) return;
  pthread_mutex_lock(&q->mu);
  int was = q->stop;
  q->stop = 1;
  pthread_cond_signal(&q->wake);
  pthread_mutex_unlock(&q->mu);
  if (!was) pthread_join(q->thread, NULL);
}

void cv__upload_queue_free(cv__upload_queue *q) {
  if (!q) return;
  cv__upload_queue_stop(q);
  pthread_mutex_destroy(&q->mu);
  pthread_cond_destroy(&q->wake);
  free(q);
}
