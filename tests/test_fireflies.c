/* test_fireflies.c: fireflies of 1e8 and 1e12 in a dim image (0.01) through
 * the whole analysis: the moments, every registered denoiser and the error
 * estimator stay finite, and the estimate shows the fireflies. One bright
 * sample among 16 is what a caustic path or an unlucky light sample gives;
 * its square (1e24) is near float range in the film's variance, so this is
 * where an overflow would turn into a NaN in a denoiser weight or the
 * estimator's model.
 *
 * What the estimator can show honestly: it exposes no per-pixel outlier
 * flags, only their count and the expected-RelSE map. So: every firefly
 * pixel's map value is above that of every pixel farther than FAR pixels
 * from all fireflies. Not above its neighbours: the regression denoiser
 * spreads a firefly over its window (radius 5 + blend 1) and rightly
 * gives those dim neighbours the larger relative error. The outlier count
 * is printed, not asserted: an outlier is a *bias* test, and a denoiser
 * that leaves the firefly as it is (NLM finds no similar patch) has none. */
#include "cv_analysis.h"
#include "cv_test.h"
#include "test_util.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define W 64
#define H 48
#define SPP 16
#define NUM_FIREFLIES 3
#define FAR 10 /* beyond every registered denoiser's window */

static const int firefly_xy[NUM_FIREFLIES][2] = {{10, 10}, {40, 20}, {55, 40}};

static uint64_t rng_state;
static double uniform(void) { return cv_test_uniform(&rng_state); }

static int firefly_index(int x, int y) {
  for (int k = 0; k < NUM_FIREFLIES; k++)
    if (firefly_xy[k][0] == x && firefly_xy[k][1] == y) return k;
  return -1;
}

/* Distance (Chebyshev) to the nearest firefly. */
static int firefly_distance(int x, int y) {
  int best = W + H;
  for (int k = 0; k < NUM_FIREFLIES; k++) {
    int dx = abs(x - firefly_xy[k][0]), dy = abs(y - firefly_xy[k][1]);
    int d = dx > dy ? dx : dy;
    if (d < best) best = d;
  }
  return best;
}

/* A dim noisy image (about 0.01) with an albedo edge, SPP samples a pixel
 * added with Welford; at each firefly pixel one sample is `bright`. */
static void make_moments(cv_moments *m, double bright) {
  ASSERT_OK(cv_moments_init(m, 0, 0, W, H));
  rng_state = 7;
  for (int y = 0; y < H; y++)
    for (int x = 0; x < W; x++) {
      cv_pixel_moments *p = &m->pixels[(size_t)y * W + x];
      double albedo = x < W / 2 ? 0.6 : 0.3;
      for (int s = 0; s < SPP; s++) {
        double v = 0.01 * albedo * (0.5 + uniform());
        if (s == 5 && firefly_index(x, y) >= 0) v = bright;
        double rgb[3] = {v, 0.9 * v, 1.1 * v};
        double feat[CV_FEATURE_COUNT] = {albedo, albedo, albedo, 0, 0, 1, 2.0 + 0.01 * uniform()};
        ASSERT_EQ(cv_pixel_add_sample(p, rgb, feat), 1);
      }
    }
}

static void check_moments(const cv_moments *m, double bright) {
  for (size_t i = 0; i < (size_t)W * H; i++) {
    const cv_pixel_moments *p = &m->pixels[i];
    ASSERT_EQ(p->n, SPP);
    for (int c = 0; c < 3; c++) {
      if (!(isfinite(p->mean[c]) && isfinite(p->m2[c]) && p->m2[c] >= 0.0))
        CV_FAIL("firefly %g: pixel %zu channel %d: mean %g M2 %g", bright, i, c, p->mean[c],
                p->m2[c]);
    }
    int x = (int)(i % W), y = (int)(i / W);
    if (firefly_index(x, y) >= 0) {
      /* One bright sample among SPP: mean ~ bright/SPP, M2 ~ bright^2 (SPP-1)/SPP. */
      ASSERT_NEAR(p->mean[0], bright / SPP, 1e-12 * bright + 0.01);
      ASSERT_NEAR(p->m2[0], bright * bright * (SPP - 1) / SPP, 1e-9 * bright * bright);
    }
  }
}

static int all_finite(const float *v, size_t n) {
  for (size_t i = 0; i < n; i++)
    if (!isfinite(v[i])) return 0;
  return 1;
}

static void run_denoiser(const char *name, const cv_film *film, double bright) {
  cv_analysis *a = NULL;
  cv_error err = {0};
  ASSERT_OK(cv_analysis_new(name, 1, &a, &err));
  if (cv_analysis_run(a, film, &err))
    CV_FAIL("%s, firefly %g: analysis failed: %s", name, bright, err.message);
  const float *d = cv_analysis_denoised(a);
  if (!all_finite(d, 3 * (size_t)W * H))
    CV_FAIL("%s, firefly %g: non-finite denoised colour", name, bright);
  const cv_estimator *e = cv_analysis_estimator(a);
  double se = 0.0, relmse = cv_estimator_relmse(e, &se);
  double p50 = cv_estimator_percentile(e, 0.5, NULL), p99 = cv_estimator_percentile(e, 0.99, NULL);
  if (!(isfinite(relmse) && isfinite(se) && isfinite(p50) && isfinite(p99) && p50 <= p99))
    CV_FAIL("%s, firefly %g: relmse %g (se %g), p50 %g, p99 %g", name, bright, relmse, se, p50,
            p99);
  const float *map = cv_estimator_error_map(e);
  if (!all_finite(map, (size_t)W * H))
    CV_FAIL("%s, firefly %g: non-finite error map", name, bright);
  if (!all_finite(cv_estimator_scale(e), 3 * (size_t)W * H) ||
      !all_finite(cv_estimator_lambda(e), 3 * (size_t)W * H))
    CV_FAIL("%s, firefly %g: non-finite model parameters", name, bright);
  /* The fireflies carry the largest expected error of the image, beyond
   * their immediate neighbourhood. */
  float far_max = 0.0f, firefly_min = INFINITY;
  for (int y = 0; y < H; y++)
    for (int x = 0; x < W; x++) {
      float v = map[(size_t)y * W + x];
      if (firefly_index(x, y) >= 0) {
        if (v < firefly_min) firefly_min = v;
      } else if (firefly_distance(x, y) > FAR && v > far_max) {
        far_max = v;
      }
    }
  if (!(firefly_min > far_max))
    CV_FAIL("%s, firefly %g: a firefly's expected RelSE %g is not above the rest's %g", name,
            bright, firefly_min, far_max);
  size_t outliers = cv_estimator_outliers(e);
  printf("%-10s firefly %.0e: relmse %.3g, firefly RelSE >= %.3g vs %.3g elsewhere, %zu outliers\n",
         name, bright, relmse, firefly_min, far_max, outliers);
  cv_analysis_release(a);
}

int main(void) {
  const double brights[] = {1e8, 1e12};
  for (size_t b = 0; b < sizeof brights / sizeof brights[0]; b++) {
    cv_moments m;
    make_moments(&m, brights[b]);
    check_moments(&m, brights[b]);
    cv_film film;
    ASSERT_OK(cv_film_from_moments(&film, &m, NULL));
    ASSERT_TRUE(all_finite(film.color, 3 * (size_t)W * H));
    ASSERT_TRUE(all_finite(film.variance, 3 * (size_t)W * H));
    for (const char *const *name = cv_denoiser_names(); *name; name++)
      run_denoiser(*name, &film, brights[b]);
    cv_film_free(&film);
    cv_moments_free(&m);
  }
  printf("fireflies: ok\n");
  return 0;
}
