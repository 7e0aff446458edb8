/* test_image_sizes.c: films of degenerate shape through the analysis
 * library (cv_analysis.h: every registered denoiser, then the estimator),
 * as the coordinator and the CLI run it: 1x1, 2x1, 1x2, 1x10000, 10000x1,
 * 3x5000. A denoiser window, the band threads (more threads than rows), a
 * kd-tree split or the estimator's scale filter larger than the image in
 * one direction must neither crash nor read outside it (the sanitizer
 * build) nor give a non-finite value; on 1 and 2 threads, the same bits.
 * Moment buffers of side 0 or beyond 65536 are refused. test_cli_sizes.sh
 * takes the same shapes through `converge render`, `denoise`, `estimate`. */
#include "cv_analysis.h"
#include "cv_test.h"
#include "test_util.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static uint64_t rng_state;
static double uniform(void) { return cv_test_uniform(&rng_state); }

/* 16 noisy samples a pixel of a gradient with an albedo edge. */
static void make_film(cv_film *f, int w, int h) {
  cv_moments m;
  ASSERT_OK(cv_moments_init(&m, 0, 0, w, h));
  rng_state = (uint64_t)w * 100003u + (uint64_t)h;
  for (int y = 0; y < h; y++)
    for (int x = 0; x < w; x++) {
      double albedo = x < w / 2 ? 0.7 : 0.2;
      for (int s = 0; s < 16; s++) {
        double v = albedo * (0.2 + 0.8 * (double)(x + y) / (w + h)) * (0.5 + uniform());
        double rgb[3] = {v, 0.8 * v, 0.6 * v};
        double feat[CV_FEATURE_COUNT] = {albedo, albedo, albedo, 0, 0, 1, 1.0 + uniform() * 0.01};
        ASSERT_EQ(cv_pixel_add_sample(&m.pixels[(size_t)y * w + x], rgb, feat), 1);
      }
    }
  ASSERT_OK(cv_film_from_moments(f, &m, NULL));
  cv_moments_free(&m);
}

static int all_finite(const float *v, size_t n) {
  for (size_t i = 0; i < n; i++)
    if (!isfinite(v[i])) return 0;
  return 1;
}

/* Runs the analysis on `threads` threads; returns the denoised colour (new). */
static float *analyse(const char *name, const cv_film *f, int threads) {
  cv_analysis *a = NULL;
  cv_error err = {0};
  ASSERT_OK(cv_analysis_new(name, threads, &a, &err));
  if (cv_analysis_run(a, f, &err))
    CV_FAIL("%s on %dx%d, %d threads: %s", name, f->width, f->height, threads, err.message);
  size_t n = cv_film_pixels(f);
  const float *d = cv_analysis_denoised(a);
  const cv_estimator *e = cv_analysis_estimator(a);
  double relmse = cv_estimator_relmse(e, NULL), p95 = cv_estimator_percentile(e, 0.95, NULL);
  if (!all_finite(d, 3 * n) || !all_finite(cv_estimator_error_map(e), n) || !isfinite(relmse) ||
      !isfinite(p95))
    CV_FAIL("%s on %dx%d, %d threads: non-finite output (relmse %g, p95 %g)", name, f->width,
            f->height, threads, relmse, p95);
  float *copy = malloc(3 * n * sizeof *copy);
  ASSERT_TRUE(copy != NULL);
  memcpy(copy, d, 3 * n * sizeof *copy);
  cv_analysis_release(a);
  return copy;
}

int main(void) {
  static const int sizes[][2] = {{1, 1}, {2, 1}, {1, 2}, {1, 10000}, {10000, 1}, {3, 5000}};
  for (size_t s = 0; s < sizeof sizes / sizeof sizes[0]; s++) {
    cv_film f;
    make_film(&f, sizes[s][0], sizes[s][1]);
    for (const char *const *name = cv_denoiser_names(); *name; name++) {
      float *one = analyse(*name, &f, 1), *two = analyse(*name, &f, 2);
      if (memcmp(one, two, 3 * cv_film_pixels(&f) * sizeof *one) != 0)
        CV_FAIL("%s on %dx%d: 1 and 2 threads differ", *name, f.width, f.height);
      free(one);
      free(two);
    }
    cv_film_free(&f);
  }
  cv_moments m;
  ASSERT_EQ(cv_moments_init(&m, 0, 0, 0, 1), CV_EINVAL);
  ASSERT_EQ(cv_moments_init(&m, 0, 0, 1, 0), CV_EINVAL);
  ASSERT_EQ(cv_moments_init(&m, 0, 0, 65537, 1), CV_EINVAL);
  ASSERT_EQ(cv_moments_init(&m, 0, 0, 1, 65537), CV_EINVAL);
  printf("image sizes: ok\n");
  return 0;
}
