/* cv_estimate.h: the error estimator of a denoised image (METHOD.md 3-5, 8).
 *
 * Given the film (noisy mean y, its variance v, the features) and a
 * denoiser committed with that film's guides, it estimates how far the
 * denoised image d = D(y) is from the converged image, without a reference:
 *
 *  - per pixel-channel, SURE and the variance of d from K random probes
 *    through the black-box denoiser (finite differences, features fixed);
 *  - relative versions (the normaliser of METHOD 8.2: d, or y where d is
 *    far outside y's noise);
 *  - bias outliers kept apart, a kd-tree of blocks elsewhere, and per
 *    pixel-channel a scaled noncentral chi-squared model s2 * chi'^2_1(lambda)
 *    of the relative squared error;
 *  - from the mixture of those: the mean relMSE, any percentile, the CDF
 *    curve, the expected-RelSE map, each headline number with a standard
 *    error from the blocks' own sampling error.
 *
 * Life cycle like the denoiser's: cv_estimator_new -> set_param (optional)
 * -> cv_estimator_run(film, noise, denoiser, denoised) after every pass -> the
 * queries -> cv_estimator_release. A run replaces the previous results. No
 * I/O; the denoiser's threads are the only ones used. */
#ifndef CV_ESTIMATE_H
#define CV_ESTIMATE_H

#include "cv_denoise.h"
#include "cv_error.h"
#include "cv_film.h"

#include <stddef.h>

typedef struct cv_estimator cv_estimator;

/* A new estimator with the defaults of METHOD 8 (one +-1 probe, eps_fd 0.1,
 * eps 0.01, kd-tree split above 4096 pixels or at z > 3, leaves >= 256
 * pixels, a 7x7 scale filter). *out is new. */
int cv_estimator_new(cv_estimator **out, cv_error *err);

/* Sets a named parameter: probes (1..64), fd_eps (1e-4..0.3), seed,
 * rel_eps (1e-6..1), min_leaf (16..1e6 pixels), always_split (pixels),
 * split_z (0..100), scale_radius (0..16). CV_EINVAL (with err) for an
 * unknown name or a value out of range. */
int cv_estimator_set_param(cv_estimator *e, const char *name, double value, cv_error *err);

/* Estimates the error of `denoised` = D(film->color) (3 floats/pixel,
 * borrowed for the call). d must be committed with guides of this film
 * (cv_denoise_guides_of_film, its variance may be `noise`); it is executed
 * `probes` more times. SURE and the probes use the film's measured
 * variance. `noise` (3 floats/pixel, or NULL: the film's variance) is the
 * noise level an entry is judged by: an entry of noise 0 (over two or more
 * samples) is exact, and the bias and normaliser tests compare with it;
 * cv_analysis_run passes the film's variance with its untrusted zeros
 * replaced (variance_trust.h). Returns 0, CV_EINVAL (sizes, a non-finite
 * input) or CV_ENOMEM; on failure the previous results are gone. */
int cv_estimator_run(cv_estimator *e, const cv_film *film, const float *noise, cv_denoiser *d,
                     const float *denoised, cv_error *err);

/* The estimated mean relative squared error of the last run, over every
 * pixel-channel; *se (may be NULL) its standard error. NAN before a run. */
double cv_estimator_relmse(const cv_estimator *e, double *se);

/* The estimated p-quantile (0 < p < 1) of the per pixel-channel relative
 * squared error; *se (may be NULL) its standard error. NAN before a run. */
double cv_estimator_percentile(const cv_estimator *e, double p, double *se);

/* Quantiles at count probabilities (the logistic-log percentile plot).
 * Returns 0, CV_EINVAL (no run, p outside (0,1)). */
int cv_estimator_curve(const cv_estimator *e, const double *p, size_t count, double *x_out);

/* Per pixel, the expected relative squared error of the denoised colour
 * (mean over R,G,B); width*height floats, borrowed until the next run. */
const float *cv_estimator_error_map(const cv_estimator *e);

/* Per pixel-channel model parameters (3 floats/pixel, borrowed until the
 * next run): the relative error is s2 * chi'^2_1(lambda). */
const float *cv_estimator_scale(const cv_estimator *e);
const float *cv_estimator_lambda(const cv_estimator *e);

/* kd-tree leaves and bias-outlier pixel-channels of the last run. */
size_t cv_estimator_blocks(const cv_estimator *e);
size_t cv_estimator_outliers(const cv_estimator *e);

/* The noisy image's own estimated relMSE (mean of v / (y^2 + eps)), for
 * comparison: when it already meets a goal, denoising is not needed. */
double cv_estimator_noisy_relmse(const cv_estimator *e);

void cv_estimator_release(cv_estimator *e);

#endif
