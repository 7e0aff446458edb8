/* parallel.c: row-band parallel loops for the image filters of daemon/. */
#include "denoise_impl.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <unistd.h>

#define CV_MAX_THREADS 1024
/* Rows per claimed band: small enough to balance, large enough that claiming
 * costs nothing. */
#define BAND_ROWS 8

int cv__thread_count(int threads) {
  if (threads > 0) return threads > CV_MAX_THREADS ? CV_MAX_THREADS : threads;
  long n = sysconf(_SC_NPROCESSORS_ONLN);
  return n < 1 ? 1 : (n > CV_MAX_THREADS ? CV_MAX_THREADS : (int)n);
}

typedef struct band_job {
  void (*fn)(void *ctx, int y0, int y1);
  void *ctx;
  int height;
  atomic_int next;
} band_job;

static void *band_worker(void *arg) {
  band_job *job = arg;
  for (;;) {
    int y0 = atomic_fetch_add(&job->next, BAND_ROWS);
    if (y0 >= job->height) break;
    int y1 = y0 + BAND_ROWS < job->height ? y0 + BAND_ROWS : job->height;
    job->fn(job->ctx, y0, y1);
  }
  return NULL;
}

int cv__parallel_rows(int height, int threads, void (*fn)(void *ctx, int y0, int y1), void *ctx) {
  threads = cv__thread_count(threads);
  band_job job = {fn, ctx, height, 0};
  if (threads == 1 || height <= BAND_ROWS) {
    fn(ctx, 0, height);
    return CV_OK;
  }
  pthread_t *tids = malloc(sizeof *tids * (size_t)(threads - 1));
  if (!tids) return CV_ENOMEM;
  int started = 0;
  for (; started < threads - 1; started++)
    if (pthread_create(&tids[started], NULL, band_worker, &job) != 0) break;
  band_worker(&job);
  for (int i = 0; i < started; i++) pthread_join(tids[i], NULL);
  free(tids);
  return CV_OK;
}
