/* cv_analysis.h: what happens to the merged image after every pass: denoise
 * it, then estimate the denoised image's error. One object holds the
 * denoiser, the estimator and the denoised image, so the local renderer,
 * `converge estimate` and the coordinator run exactly the same steps.
 *
 * cv_analysis_new -> set params (optional) -> cv_analysis_run(film) after
 * each pass -> read the results -> cv_analysis_release. */
#ifndef CV_ANALYSIS_H
#define CV_ANALYSIS_H

#include "cv_denoise.h"
#include "cv_error.h"
#include "cv_estimate.h"
#include "cv_film.h"

#include <stddef.h>

typedef struct cv_analysis cv_analysis;

/* A new analysis with the named denoiser (NULL = the default) on `threads`
 * threads (0 = all cores). *out is new. */
int cv_analysis_new(const char *denoiser, int threads, cv_analysis **out, cv_error *err);

/* Parameters, "denoiser.NAME" or "estimator.NAME" (see their headers);
 * CV_EINVAL with err for an unknown one or a bad value. */
int cv_analysis_set_param(cv_analysis *a, const char *name, double value, cv_error *err);

/* Commits the film's guides, denoises its colour and estimates the error.
 * Both see the film's variance with the zero entries it cannot trust
 * (samples all equal by luck, not by construction) given their
 * neighbourhood's variance (variance_trust.h). The film is borrowed for
 * the call. Returns 0, CV_EINVAL, CV_ENOMEM. */
int cv_analysis_run(cv_analysis *a, const cv_film *film, cv_error *err);

/* The last run's denoised colour (3 floats/pixel, borrowed until the next
 * run), its estimator (borrowed), and the seconds its steps took. */
const float *cv_analysis_denoised(const cv_analysis *a);
const cv_estimator *cv_analysis_estimator(const cv_analysis *a);
const char *cv_analysis_denoiser_name(const cv_analysis *a);
double cv_analysis_denoise_seconds(const cv_analysis *a);
double cv_analysis_estimate_seconds(const cv_analysis *a);
/* Pixel-channels of the last run whose zero variance was not trusted. */
size_t cv_analysis_untrusted_zeros(const cv_analysis *a);

void cv_analysis_release(cv_analysis *a);

#endif
