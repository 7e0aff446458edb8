/* test_gap_room.c: a room lit only through a gap in its ceiling
 * (scenes/gap-room), at 64 spp, through the analysis as the pass loop runs
 * it, against its committed reference. At 64 spp most of its pixel-channels
 * have seen no light: their samples are all 0 and so is their variance,
 * while their truth is not (issue 13). The estimate of the mean relMSE and
 * of the p95 must be within FACTOR of the truth (reference noise
 * subtracted) for every seed, where trusting every zero variance, as the
 * estimator alone does, is not: that is printed beside it, so the scene is
 * shown to be the hard case it is meant to be.
 *
 * The reference is the committed one; a stale one fails at once with the
 * command that renders it (never_render): rendering 16384 spp here would
 * take many minutes, more under the sanitizer. */
#include "cv_analysis.h"
#include "cv_test.h"
#include "reference_scenes.h"
#include "true_error.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#define SPP 64
#define NUM_SEEDS 3
/* estimate / true within [1/FACTOR, FACTOR]. Measured: 1.5-2.0 for both
 * (at the commit that added this test; heavy-tailed noise, a mean of a few
 * rare hits, puts SURE on the high side, METHOD.md 8.8). */
#define FACTOR 2.5

static const double p95 = 0.95;

typedef struct errors {
  double relmse, p95;
} errors;

/* The true errors of `denoised` (reference noise subtracted). */
static errors true_errors(const float *denoised, const cv_reference *ref, double *relse) {
  size_t n = 3 * (size_t)ref->width * (size_t)ref->height;
  errors t;
  t.relmse = cv_true_relse(denoised, ref, 1, relse);
  cv_true_sort(relse, n);
  t.p95 = cv_true_quantile(relse, n, p95);
  return t;
}

/* The old way, for comparison: the estimator given the raw film, every
 * zero variance taken for exact. */
static errors raw_estimate(const cv_film *film, float *denoised) {
  cv_error err = {0};
  cv_denoiser *d = NULL;
  cv_estimator *e = NULL;
  cv_denoise_guides g = cv_denoise_guides_of_film(film);
  ASSERT_OK(cv_denoiser_new(NULL, &d, &err));
  ASSERT_OK(cv_denoiser_commit(d, &g, &err));
  ASSERT_OK(cv_denoiser_execute(d, film->color, denoised));
  ASSERT_OK(cv_estimator_new(&e, &err));
  ASSERT_OK(cv_estimator_run(e, film, NULL, d, denoised, &err));
  errors r = {cv_estimator_relmse(e, NULL), cv_estimator_percentile(e, p95, NULL)};
  cv_estimator_release(e);
  cv_denoiser_release(d);
  return r;
}

static int within(double est, double truth) {
  return truth > 0.0 && est / truth <= FACTOR && est / truth >= 1.0 / FACTOR;
}

int main(void) {
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  cv_error err = {0};
  cv_ref_paths paths;
  if (cv_ref_paths_from_test_env(&paths, "reference-cache", &err))
    CV_FAIL("%s", cv_error_format(&err, buf, sizeof buf));
  paths.never_render = 1;
  const cv_ref_scene *rs = cv_ref_scene_find("gap-room");
  ASSERT_TRUE(rs != NULL);
  cv_scene *scene = NULL;
  cv_render_settings st;
  if (cv_ref_scene_load(&paths, rs, &scene, &st, &err))
    CV_FAIL("%s", cv_error_format(&err, buf, sizeof buf));
  cv_reference ref;
  if (cv_reference_get(&paths, rs, scene, &st, &ref, &err))
    CV_FAIL("%s", cv_error_format(&err, buf, sizeof buf));
  printf("gap-room reference: %u spp, %s, its own relMSE %.2e\n", ref.spp,
         cv_reference_origin_name(ref.origin), cv_true_reference_noise(&ref));

  size_t n = 3 * (size_t)ref.width * (size_t)ref.height;
  double *relse = malloc(n * sizeof *relse);
  float *raw_denoised = malloc(n * sizeof *raw_denoised);
  ASSERT_TRUE(relse && raw_denoised);
  cv_analysis *a = NULL;
  ASSERT_OK(cv_analysis_new(NULL, 0, &a, &err));
  int failures = 0;
  printf(
      "seed  zero var  untrusted  relMSE est / true (ratio)    p95 est / true (ratio)"
      "      every zero trusted: true relMSE, p95; est/true ratios\n");
  for (int seed = 1; seed <= NUM_SEEDS; seed++) {
    st.seed = (uint32_t)seed;
    st.threads = 0;
    cv_moments m;
    ASSERT_OK(cv_moments_init(&m, 0, 0, ref.width, ref.height));
    ASSERT_OK(cv_render_image(scene, &st, 0, SPP, &m, NULL, NULL));
    cv_film film;
    ASSERT_OK(cv_film_from_moments(&film, &m, &err));
    cv_moments_free(&m);
    size_t zeros = 0;
    for (size_t j = 0; j < n; j++) zeros += film.variance[j] == 0.0f;

    if (cv_analysis_run(a, &film, &err)) CV_FAIL("%s", cv_error_format(&err, buf, sizeof buf));
    const cv_estimator *e = cv_analysis_estimator(a);
    errors est = {cv_estimator_relmse(e, NULL), cv_estimator_percentile(e, p95, NULL)};
    errors truth = true_errors(cv_analysis_denoised(a), &ref, relse);
    errors raw = raw_estimate(&film, raw_denoised);
    errors raw_truth = true_errors(raw_denoised, &ref, relse);
    size_t untrusted = cv_analysis_untrusted_zeros(a);
    printf(
        "%4d  %7.1f%%  %8.1f%%  %.3e / %.3e (%.2f)  %.3e / %.3e (%.2f)    %.3e, %.3e; %.2f, "
        "%.2f\n",
        seed, 100.0 * (double)zeros / (double)n, 100.0 * (double)untrusted / (double)n, est.relmse,
        truth.relmse, est.relmse / truth.relmse, est.p95, truth.p95, est.p95 / truth.p95,
        raw_truth.relmse, raw_truth.p95, raw.relmse / raw_truth.relmse, raw.p95 / raw_truth.p95);
    /* The scene is the hard case: most entries are zero at 64 spp. */
    if (2 * zeros < n) {
      printf("  FAIL: only %zu of %zu entries have zero variance\n", zeros, n);
      failures++;
    }
    if (!within(est.relmse, truth.relmse) || !within(est.p95, truth.p95)) {
      printf("  FAIL: seed %d: an estimate is not within a factor %.1f of the truth\n", seed,
             FACTOR);
      failures++;
    }
    cv_film_free(&film);
  }
  cv_analysis_release(a);
  free(relse);
  free(raw_denoised);
  cv_reference_free(&ref);
  cv_scene_free(scene);
  if (failures) CV_FAIL("%d failure(s)", failures);
  printf("ok\n");
  return 0;
}
