/* test_variance_trust.c: which zero variances the analysis believes
 * (daemon/analysis/variance_trust.h). On hand-made films, every zero entry
 * of a surface that reflects light gets exactly the mean per-sample
 * variance of its 13x13 neighbourhood over its own count (checked against
 * a direct double loop), while a channel of albedo 0, a pixel whose depth
 * never varied, a 1-sample pixel and a region where nothing varies keep
 * their 0; entries with a variance are never touched; a 1e24 firefly
 * beside dim pixels leaves no rounding in their borrowed values (the sums
 * are fresh, not running). */
#include "cv_test.h"
#include "test_util.h"
#include "variance_trust.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#define R CV_VARIANCE_TRUST_RADIUS

static uint64_t rng_state = 12345;
static double uniform(void) { return cv_test_uniform(&rng_state); }

/* The rule, written out again: random unless albedo 0, depth variance 0 or
 * fewer than two samples. */
static int random_entry(const cv_film *f, size_t i, int c) {
  uint32_t n = f->spp ? f->spp[i] : 2;
  return n >= 2 && f->albedo[3 * i + (size_t)c] != 0.0f &&
         !(f->depth_variance && f->depth_variance[i] == 0.0f);
}

/* What cv__variance_trust must write, by the direct loop; returns the
 * count of replaced entries. */
static size_t expected(const cv_film *f, double *out) {
  size_t count = 0;
  for (int y = 0; y < f->height; y++)
    for (int x = 0; x < f->width; x++)
      for (int c = 0; c < 3; c++) {
        size_t i = (size_t)y * (size_t)f->width + (size_t)x, j = 3 * i + (size_t)c;
        out[j] = f->variance[j];
        if (f->variance[j] != 0.0f || !random_entry(f, i, c)) continue;
        double s = 0.0, k = 0.0;
        for (int v = y - R; v <= y + R; v++)
          for (int u = x - R; u <= x + R; u++) {
            if (u < 0 || v < 0 || u >= f->width || v >= f->height) continue;
            size_t t = (size_t)v * (size_t)f->width + (size_t)u;
            if (!random_entry(f, t, c)) continue;
            s += (double)f->variance[3 * t + (size_t)c] * (f->spp ? (double)f->spp[t] : 1.0);
            k += 1.0;
          }
        if (s > 0.0) {
          out[j] = s / k / (f->spp ? (double)f->spp[i] : 1.0);
          count++;
        }
      }
  return count;
}

static void check_against_loop(const cv_film *f, const char *what) {
  size_t m = 3 * cv_film_pixels(f), replaced = 0;
  float *got = malloc(m * sizeof *got);
  double *want = malloc(m * sizeof *want);
  ASSERT_TRUE(got && want);
  ASSERT_OK(cv__variance_trust(f, got, &replaced));
  size_t count = expected(f, want);
  if (replaced != count)
    CV_FAIL("%s: %zu entries replaced, the loop says %zu", what, replaced, count);
  for (size_t j = 0; j < m; j++) {
    double tol = 1e-6 * fabs(want[j]);
    if (!(fabs((double)got[j] - want[j]) <= tol))
      CV_FAIL("%s: entry %zu (pixel %zu, channel %zu): %.9g, want %.9g (film %.9g)", what, j, j / 3,
              j % 3, (double)got[j], want[j], (double)f->variance[j]);
  }
  printf("%s: %zu of %zu entries given a neighbourhood variance\n", what, replaced, m);
  free(got);
  free(want);
}

/* A lit floor of w x h: each entry's samples found light with probability
 * `lit` (then variance ~ 1e-3, else exactly 0), albedo 0.6, depth varying. */
static void make_floor(cv_film *f, int w, int h, double lit, uint32_t spp) {
  ASSERT_OK(cv_film_init(f, w, h, 1, NULL));
  for (size_t i = 0; i < cv_film_pixels(f); i++) {
    f->spp[i] = spp;
    f->depth[i] = 3.0f;
    f->depth_variance[i] = 1e-5f;
    for (int c = 0; c < 3; c++) {
      size_t j = 3 * i + (size_t)c;
      f->albedo[j] = 0.6f;
      f->variance[j] = uniform() < lit ? (float)(1e-3 * (0.5 + uniform())) : 0.0f;
      f->color[j] = f->variance[j] > 0.0f ? 0.05f : 0.0f;
    }
  }
}

int main(void) {
  cv_film f;

  /* Most entries 0, some lit: all the zeros get the neighbourhood's mean. */
  make_floor(&f, 40, 30, 0.2, 64);
  check_against_loop(&f, "a dim floor, 20% of entries lit");
  {
    float *got = malloc(3 * cv_film_pixels(&f) * sizeof *got);
    size_t replaced;
    ASSERT_OK(cv__variance_trust(&f, got, &replaced));
    ASSERT_TRUE(replaced > 3 * cv_film_pixels(&f) / 2); /* nearly all the 80% */
    free(got);
  }
  cv_film_free(&f);

  /* Deterministic entries keep their zero, next to varying ones: channel G
   * of albedo 0 (a red wall), a pixel of depth variance 0 (the camera
   * rays left the scene), 1-sample pixels. */
  make_floor(&f, 32, 32, 0.5, 16);
  for (size_t i = 0; i < cv_film_pixels(&f); i++) {
    f.albedo[3 * i + 1] = 0.0f;
    f.variance[3 * i + 1] = 0.0f;
  }
  for (int y = 0; y < 32; y++)
    for (int x = 20; x < 32; x++) {
      size_t i = (size_t)y * 32 + (size_t)x;
      f.depth_variance[i] = 0.0f;
      for (int c = 0; c < 3; c++) f.variance[3 * i + (size_t)c] = 0.0f;
    }
  for (int x = 0; x < 32; x++) f.spp[x] = 1; /* row 0 */
  check_against_loop(&f, "albedo 0, escaped rays, 1-sample pixels");
  {
    float *got = malloc(3 * cv_film_pixels(&f) * sizeof *got);
    ASSERT_OK(cv__variance_trust(&f, got, NULL));
    for (size_t i = 0; i < cv_film_pixels(&f); i++) {
      ASSERT_EQ(got[3 * i + 1], 0.0f);
      if (i % 32 >= 20) ASSERT_EQ(got[3 * i], 0.0f);
      if (i < 32 && f.variance[3 * i] == 0.0f) ASSERT_EQ(got[3 * i], 0.0f);
    }
    free(got);
  }
  cv_film_free(&f);

  /* A region farther than R from anything that varies keeps 0; the
   * border of the region within R borrows. */
  make_floor(&f, 48, 16, 0.5, 64);
  for (size_t i = 0; i < cv_film_pixels(&f); i++)
    if (i % 48 >= 16)
      for (int c = 0; c < 3; c++) f.variance[3 * i + (size_t)c] = 0.0f;
  check_against_loop(&f, "a region with nothing varying");
  {
    float *got = malloc(3 * cv_film_pixels(&f) * sizeof *got);
    ASSERT_OK(cv__variance_trust(&f, got, NULL));
    for (size_t i = 0; i < cv_film_pixels(&f); i++) {
      int x = (int)(i % 48);
      if (x >= 16 + R) ASSERT_EQ(got[3 * i], 0.0f);
      if (x >= 16 && x < 16 + R) ASSERT_TRUE(got[3 * i] > 0.0f);
    }
    free(got);
  }
  cv_film_free(&f);

  /* A firefly of per-sample variance 1e24 on a dim floor (1e-6): every
   * zero entry's borrowed value is the loop's within 1e-6, also those
   * whose window the firefly has just left. */
  make_floor(&f, 40, 40, 0.3, 16);
  for (size_t j = 0; j < 3 * cv_film_pixels(&f); j++)
    if (f.variance[j] > 0.0f) f.variance[j] = 1e-6f;
  for (int c = 0; c < 3; c++) f.variance[3 * (size_t)(20 * 40 + 20) + (size_t)c] = 1e24f / 16;
  check_against_loop(&f, "a 1e24 firefly on a dim floor");
  cv_film_free(&f);

  /* Unknown counts (a film from an EXR without spp): the mean of v itself. */
  make_floor(&f, 20, 20, 0.3, 64);
  free(f.spp);
  f.spp = NULL;
  check_against_loop(&f, "unknown sample counts");
  cv_film_free(&f);

  /* Without feature variances, only the albedo rule applies. */
  make_floor(&f, 20, 20, 0.3, 64);
  free(f.depth_variance);
  f.depth_variance = NULL;
  check_against_loop(&f, "no depth variance");
  cv_film_free(&f);

  printf("ok\n");
  return 0;
}
