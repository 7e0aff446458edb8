/* analysis.c: denoise, then estimate (cv_analysis.h). */
#include "cv_analysis.h"

#include "cv_monotonic.h"
#include "variance_trust.h"

#include <stdlib.h>
#include <string.h>

struct cv_analysis {
  cv_denoiser *denoiser;
  cv_estimator *estimator;
  float *denoised;
  float *variance; /* the film's, untrusted zeros replaced (variance_trust.h) */
  size_t pixels, untrusted_zeros;
  int have_run;
  double denoise_seconds, estimate_seconds;
};

int cv_analysis_new(const char *denoiser, int threads, cv_analysis **out, cv_error *err) {
  if (!out) return cv_error_set(err, CV_EINVAL, NULL, 0, "analysis: no output pointer");
  cv_analysis *a = calloc(1, sizeof *a);
  if (!a) return cv_error_set(err, CV_ENOMEM, NULL, 0, "analysis: out of memory");
  int rc = cv_denoiser_new(denoiser, &a->denoiser, err);
  if (rc == CV_OK) rc = cv_estimator_new(&a->estimator, err);
  if (rc) {
    cv_analysis_release(a);
    return rc;
  }
  cv_denoiser_set_threads(a->denoiser, threads);
  *out = a;
  return CV_OK;
}

int cv_analysis_set_param(cv_analysis *a, const char *name, double value, cv_error *err) {
  if (!a || !name) return cv_error_set(err, CV_EINVAL, NULL, 0, "analysis: no parameter name");
  if (strncmp(name, "denoiser.", 9) == 0)
    return cv_denoiser_set_param(a->denoiser, name + 9, value, err);
  if (strncmp(name, "estimator.", 10) == 0)
    return cv_estimator_set_param(a->estimator, name + 10, value, err);
  return cv_error_set(err, CV_EINVAL, NULL, 0,
                      "unknown parameter '%s' (want denoiser.NAME or estimator.NAME)", name);
}

int cv_analysis_run(cv_analysis *a, const cv_film *film, cv_error *err) {
  if (!a || !film || !film->color)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "analysis: no film");
  a->have_run = 0;
  size_t pixels = cv_film_pixels(film);
  if (pixels != a->pixels) {
    free(a->denoised);
    free(a->variance);
    a->pixels = 0;
    a->denoised = malloc(3 * pixels * sizeof *a->denoised);
    a->variance = malloc(3 * pixels * sizeof *a->variance);
    if (!a->denoised || !a->variance)
      return cv_error_set(err, CV_ENOMEM, NULL, 0, "analysis: no memory for %dx%d pixels",
                          film->width, film->height);
    a->pixels = pixels;
  }
  double t0 = cv__monotonic_seconds();
  /* The denoiser is given the variance with its untrusted zeros replaced
   * (else its inverse-variance weights believe them without bound); the
   * estimator judges entries by it, and keeps the measured one for SURE. */
  if (!film->variance)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "analysis: the film has no variance");
  if (cv__variance_trust(film, a->variance, &a->untrusted_zeros))
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "analysis: no memory for %dx%d pixels",
                        film->width, film->height);
  cv_film trusted = *film;
  trusted.variance = a->variance;
  cv_denoise_guides g = cv_denoise_guides_of_film(&trusted);
  int rc = cv_denoiser_commit(a->denoiser, &g, err);
  if (rc == CV_OK) {
    rc = cv_denoiser_execute(a->denoiser, film->color, a->denoised);
    if (rc)
      return cv_error_set(err, rc, NULL, 0, "the %s denoiser failed: %s",
                          cv_denoiser_name(a->denoiser), cv_strerror(rc));
  }
  if (rc) return rc;
  double t1 = cv__monotonic_seconds();
  rc = cv_estimator_run(a->estimator, film, a->variance, a->denoiser, a->denoised, err);
  if (rc) return rc;
  a->denoise_seconds = t1 - t0;
  a->estimate_seconds = cv__monotonic_seconds() - t1;
  a->have_run = 1;
  return CV_OK;
}

const float *cv_analysis_denoised(const cv_analysis *a) {
  return a && a->have_run ? a->denoised : NULL;
}
const cv_estimator *cv_analysis_estimator(const cv_analysis *a) { return a ? a->estimator : NULL; }
const char *cv_analysis_denoiser_name(const cv_analysis *a) {
  return a ? cv_denoiser_name(a->denoiser) : NULL;
}
double cv_analysis_denoise_seconds(const cv_analysis *a) { return a ? a->denoise_seconds : 0.0; }
double cv_analysis_estimate_seconds(const cv_analysis *a) { return a ? a->estimate_seconds : 0.0; }
size_t cv_analysis_untrusted_zeros(const cv_analysis *a) {
  return a && a->have_run ? a->untrusted_zeros : 0;
}

void cv_analysis_release(cv_analysis *a) {
  if (!a) return;
  cv_denoiser_release(a->denoiser);
  cv_estimator_release(a->estimator);
  free(a->denoised);
  free(a->variance);
  free(a);
}
