/* cv_denoise.h: the denoiser interface. Every implementation (feature-guided
 * filters today, an OIDN backend later) sits behind these calls.
 *
 * Life cycle, in the style of OIDN: cv_denoiser_new -> cv_denoiser_set_param
 * (optional) -> cv_denoiser_commit(guides) -> cv_denoiser_execute(colour) any
 * number of times -> cv_denoiser_release.
 *
 * The split between commit and execute is the contract the error estimator
 * relies on (METHOD.md 3): everything except the noisy colour -- features,
 * their variances, and the colour variance the denoiser reads -- is fixed at
 * commit, so execute is a function D(y) of the colour alone, and it must be
 * differentiable almost everywhere in y (smooth weights, no thresholds or
 * argmax switches). Execute is deterministic: the same input gives the same
 * bits on any thread count. */
#ifndef CV_DENOISE_H
#define CV_DENOISE_H

#include "cv_error.h"
#include "cv_film.h"

#include <stddef.h>

/* Guide buffers, interleaved per pixel, row 0 at the top; all borrowed for
 * the duration of cv_denoiser_commit (the denoiser copies what it keeps). */
typedef struct cv_denoise_guides {
  int width, height;
  const float *variance;        /* 3/pixel: variance of the mean of the colour (required) */
  const float *albedo;          /* 3/pixel, required */
  const float *normal;          /* 3/pixel, required (need not be unit) */
  const float *depth;           /* 1/pixel, required */
  const float *albedo_variance; /* 3/pixel variance of the mean, or NULL */
  const float *normal_variance; /* 3/pixel, or NULL */
  const float *depth_variance;  /* 1/pixel, or NULL */
} cv_denoise_guides;

/* The guides of a film (borrowed pointers into it). */
cv_denoise_guides cv_denoise_guides_of_film(const cv_film *f);

typedef struct cv_denoiser cv_denoiser;

/* The built-in denoisers' names, NULL-terminated; the first is the default. */
const char *const *cv_denoiser_names(void);

/* A new denoiser of the named kind (NULL = the default). *out is new. */
int cv_denoiser_new(const char *name, cv_denoiser **out, cv_error *err);

/* The kind's name (static). */
const char *cv_denoiser_name(const cv_denoiser *d);

/* Threads for commit and execute; 0 = all cores (the default). */
void cv_denoiser_set_threads(cv_denoiser *d, int threads);

/* Sets a named numeric parameter of the implementation before commit.
 * Returns CV_EINVAL (with err) for an unknown name or a value out of range. */
int cv_denoiser_set_param(cv_denoiser *d, const char *name, double value, cv_error *err);

/* Validates and takes in the guides (sizes, finite values; a non-finite
 * guide value is an error, not a NaN in the output). */
int cv_denoiser_commit(cv_denoiser *d, const cv_denoise_guides *guides, cv_error *err);

/* Denoises `color` (3 floats/pixel, the committed size) into `out` (3
 * floats/pixel; must not alias color). The colour must be finite (moment
 * buffers never hold non-finite means); a non-finite value is CV_EINVAL.
 * Returns 0, CV_EINVAL (not committed, bad input) or CV_ENOMEM. */
int cv_denoiser_execute(cv_denoiser *d, const float *color, float *out);

void cv_denoiser_release(cv_denoiser *d);

#endif
