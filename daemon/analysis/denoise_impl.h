/* denoise_impl.h: what a denoiser implementation provides to cv_denoise.h,
 * and the helpers they share (row-parallel loops). Internal to daemon/. */
#ifndef CV_DENOISE_IMPL_H
#define CV_DENOISE_IMPL_H

#include "cv_denoise.h"

/* One implementation. `state` is the implementation's own object. */
typedef struct cv__denoiser_impl {
  const char *name;
  /* A new state with default parameters; NULL on allocation failure. */
  void *(*create)(void);
  /* CV_EINVAL (with err) for an unknown name or bad value. */
  int (*set_param)(void *state, const char *name, double value, cv_error *err);
  /* Guides are already validated (sizes, finite values). */
  int (*commit)(void *state, const cv_denoise_guides *g, int threads, cv_error *err);
  /* color is finite and of the committed size. */
  int (*execute)(void *state, const float *color, float *out, int threads);
  void (*destroy)(void *state);
} cv__denoiser_impl;

/* The implementations (one file each). */
extern const cv__denoiser_impl cv__denoiser_nlm;
extern const cv__denoiser_impl cv__denoiser_regression;

/* Runs fn(ctx, y0, y1) over [0, height) in row bands on `threads` threads
 * (0 = all cores), the calling thread included. Each row's output must
 * depend on the input alone, never on the band, so results are the same on
 * any thread count. Returns 0 or CV_ENOMEM (then nothing ran). */
int cv__parallel_rows(int height, int threads, void (*fn)(void *ctx, int y0, int y1), void *ctx);

/* Resolves 0 to the number of online cores. */
int cv__thread_count(int threads);

#endif
