/* denoise_regression.h: internals shared by the files of the "regression"
 * denoiser (denoise_regression.c): deterministic box sums
 * (box_filter_regression.c) and the feature prefilter
 * (feature_prefilter_regression.c). Internal to daemon/. */
#ifndef CV_DENOISE_REGRESSION_H
#define CV_DENOISE_REGRESSION_H

#include <stdatomic.h>
#include <stddef.h>

/* Scratch memory for row-band workers: one slot per thread that
 * cv__parallel_rows may run at once, so a band always finds a free slot. */
typedef struct cv__rbox_pool {
  int slots;
  size_t per_slot; /* doubles per slot */
  double *mem;
  atomic_int *busy;
} cv__rbox_pool;

/* Allocates `slots` slots of `per_slot` doubles. Returns 0 or CV_ENOMEM. */
int cv__rbox_pool_init(cv__rbox_pool *pool, int slots, size_t per_slot);
void cv__rbox_pool_free(cv__rbox_pool *pool);
/* A free slot's index (marks it busy), and its memory (borrowed). */
int cv__rbox_pool_acquire(cv__rbox_pool *pool);
double *cv__rbox_pool_slot(cv__rbox_pool *pool, int slot);
void cv__rbox_pool_release(cv__rbox_pool *pool, int slot);

/* One box-filter pass: window sums over the clipped (2 radius + 1)^2 square
 * around every pixel of `channels` per-pixel values, in double. gen fills
 * input row y (width * channels doubles); use receives the sums of the
 * windows centred on row y. The sums are sliding sums that restart from an
 * exact sum at fixed rows and columns, so every row gets the same bits
 * whichever band computes it. The pool's slots need
 * cv__rbox_scratch(width, channels) doubles. */
typedef struct cv__rbox_pass {
  int width, height, radius, channels;
  void (*gen)(void *ctx, int y, double *row);
  void (*use)(void *ctx, int y, const double *sums);
  void *ctx;
  cv__rbox_pool *pool;
} cv__rbox_pass;

size_t cv__rbox_scratch(int width, int channels);
/* Returns 0 or CV_ENOMEM. */
int cv__rbox_run(cv__rbox_pass *pass, int threads);

/* Pixels in the clipped (2r+1)^2 window centred on (x, y). */
double cv__rbox_count(int x, int y, int width, int height, int r);

/* Feature prefilter: non-local means on the features themselves, 3x3
 * patches, distances normalised by the features' variance of the mean
 * (Rousselle et al. 2012 style), so noisy features (behind glass, glossy
 * first hits) are averaged while clean edges stay. The weights average
 * `planes` planes: the features, and whatever else should be averaged
 * over feature-similar pixels only. */
enum { CV__PF_FEATURES = 7, CV__PF_GROUPS = 3, CV__PF_MAX_PLANES = 10 };
typedef struct cv__prefilter {
  int width, height, radius;
  double k;                            /* distance scale: larger = more smoothing */
  const float *feat[CV__PF_FEATURES];  /* planes, borrowed */
  const float *var[CV__PF_GROUPS];     /* per group: summed variance of the mean */
  int group_first[CV__PF_GROUPS], group_size[CV__PF_GROUPS];
  double group_floor[CV__PF_GROUPS];   /* distance floor (feature units squared) */
  int planes;                          /* planes averaged with the weights */
  const float *in[CV__PF_MAX_PLANES];  /* borrowed */
  float *out[CV__PF_MAX_PLANES];       /* borrowed; the weighted means */
} cv__prefilter;

/* Returns 0 or CV_ENOMEM. */
int cv__prefilter_run(const cv__prefilter *pf, int threads);

#endif
