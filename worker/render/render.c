/* render.c: work units: a rectangle x a sample range, on one thread
 * (cv_render_tile) or split into tiles over a thread pool (cv_render_image).
 * Each pixel's samples are added in sample order by exactly one thread, so
 * both produce the same bits. */
#include "integrator.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define CV_MAX_DEPTH_LIMIT 1024
#define CV_MAX_THREADS 1024

void cv_render_settings_default(cv_render_settings *s) {
  memset(s, 0, sizeof *s);
  s->width = 512;
  s->height = 512;
  s->seed = 1;
  s->max_depth = 8;
  s->rr_start_depth = 3;
  s->strategy = CV_STRATEGY_MIS;
  s->threads = 0;
  s->tile_size = 16;
}

static int check_unit(const cv_scene *scene, const cv_render_settings *st, uint32_t s0, uint32_t s1,
                      const cv_moments *out) {
  if (!scene || !st || !out || !out->pixels) return CV_EINVAL;
  if (st->width <= 0 || st->height <= 0 || st->max_depth < 1 ||
      st->max_depth > CV_MAX_DEPTH_LIMIT || s1 < s0)
    return CV_EINVAL;
  if (out->x0 < 0 || out->y0 < 0 || out->x0 + out->width > st->width ||
      out->y0 + out->height > st->height)
    return CV_EINVAL;
  return CV_OK;
}

/* Renders the sub-rectangle (x0, y0, w, h), in image coordinates, of out. */
static void render_rect(const cv_render_context *ctx, int x0, int y0, int w, int h, uint32_t s0,
                        uint32_t s1, cv_moments *out) {
  double rgb[3], features[CV_FEATURE_COUNT];
  for (int y = y0; y < y0 + h; y++) {
    cv_pixel_moments *row = out->pixels + (size_t)(y - out->y0) * out->width - out->x0;
    for (int x = x0; x < x0 + w; x++) {
      for (uint32_t s = s0; s < s1; s++) {
        cv__trace_sample(ctx, (uint32_t)x, (uint32_t)y, s, rgb, features);
        cv_pixel_add_sample(&row[x], rgb, features);
      }
    }
  }
}

int cv_render_tile(const cv_scene *scene, const cv_render_settings *settings, uint32_t sample_begin,
                   uint32_t sample_end, cv_moments *out) {
  int rc = check_unit(scene, settings, sample_begin, sample_end, out);
  if (rc) return rc;
  cv_render_context ctx;
  cv__render_context_init(&ctx, scene, settings);
  render_rect(&ctx, out->x0, out->y0, out->width, out->height, sample_begin, sample_end, out);
  return CV_OK;
}

typedef struct image_job {
  cv_render_context ctx;
  cv_moments *out;
  uint32_t s0, s1;
  int tile, tiles_x;
  uint64_t tiles;
  atomic_uint_fast64_t next;
  atomic_uint_fast64_t done;
  atomic_int cancelled;
} image_job;

/* Claims the next tile and renders it; returns the tiles done so far, or 0
 * when there is nothing left (or the job was cancelled). */
static uint64_t render_next_tile(image_job *job) {
  if (atomic_load(&job->cancelled)) return 0;
  uint64_t i = atomic_fetch_add(&job->next, 1);
  if (i >= job->tiles) return 0;
  const cv_moments *out = job->out;
  int tx = (int)(i % (uint64_t)job->tiles_x), ty = (int)(i / (uint64_t)job->tiles_x);
  int x0 = out->x0 + tx * job->tile, y0 = out->y0 + ty * job->tile;
  int w = out->x0 + out->width - x0, h = out->y0 + out->height - y0;
  render_rect(&job->ctx, x0, y0, w < job->tile ? w : job->tile, h < job->tile ? h : job->tile,
              job->s0, job->s1, job->out);
  return atomic_fetch_add(&job->done, 1) + 1;
}

static void *image_worker(void *arg) {
  while (render_next_tile(arg)) {
  }
  return NULL;
}

int cv_render_image(const cv_scene *scene, const cv_render_settings *settings,
                    uint32_t sample_begin, uint32_t sample_end, cv_moments *out,
                    cv_render_progress_cb progress, void *user) {
  int rc = check_unit(scene, settings, sample_begin, sample_end, out);
  if (rc) return rc;
  int threads = settings->threads > 0 ? settings->threads : (int)sysconf(_SC_NPROCESSORS_ONLN);
  if (threads < 1) threads = 1;
  if (threads > CV_MAX_THREADS) threads = CV_MAX_THREADS;
  image_job *job = calloc(1, sizeof *job);
  pthread_t *tids = calloc((size_t)threads, sizeof *tids);
  if (!job || !tids) {
    free(job);
    free(tids);
    return CV_ENOMEM;
  }
  cv__render_context_init(&job->ctx, scene, settings);
  job->out = out;
  job->s0 = sample_begin;
  job->s1 = sample_end;
  job->tile = settings->tile_size > 0 ? settings->tile_size : 16;
  job->tiles_x = (out->width + job->tile - 1) / job->tile;
  int tiles_y = (out->height + job->tile - 1) / job->tile;
  job->tiles = (uint64_t)job->tiles_x * (uint64_t)tiles_y;
  int started = 0;
  for (; started < threads - 1; started++)
    if (pthread_create(&tids[started], NULL, image_worker, job) != 0) break;
  /* The calling thread renders too, and is the only one that reports
   * progress, so the callback never runs concurrently with itself. */
  for (uint64_t done; (done = render_next_tile(job));)
    if (progress && progress(user, done, job->tiles)) atomic_store(&job->cancelled, 1);
  for (int i = 0; i < started; i++) pthread_join(tids[i], NULL);
  if (progress && !atomic_load(&job->cancelled)) progress(user, job->tiles, job->tiles);
  int cancelled = atomic_load(&job->cancelled);
  free(tids);
  free(job);
  return cancelled ? CV_EINTERNAL : CV_OK;
}
