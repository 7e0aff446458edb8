/* nlm_prefilter.h: the parts of the nlm denoiser shared between its files:
 * the padded-plane geometry, a vectorisable exp, and the commit-time
 * feature prefilter. Internal to daemon/. */
#ifndef CV_NLM_PREFILTER_H
#define CV_NLM_PREFILTER_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

/* The two tile loops are built twice, for AVX2 and for baseline x86-64,
 * and picked at load time (1.7x faster where AVX2 exists). The bits are the
 * same either way: both run the same IEEE operations in the same order (no
 * contraction into FMA, no reassociation), only more lanes at a time. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define CV__NLM_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define CV__NLM_CLONES
#endif

/* Planes of floats, width x height pixels with `border` replicated pixels
 * on every side, rows of pw = width + 2 border floats. */
typedef struct cv__nlm_geom {
  int width, height, border, pw, ph;
} cv__nlm_geom;

/* Index of pixel (x, y) in a padded plane; x, y may reach into the border. */
static inline size_t cv__nlm_idx(const cv__nlm_geom *g, int x, int y) {
  return (size_t)(y + g->border) * (size_t)g->pw + (size_t)(x + g->border);
}

/* Fills the border of a padded plane by replicating its edge pixels. */
void cv__nlm_pad(const cv__nlm_geom *g, float *plane);

/* e^x for x <= 0, written so that GCC vectorises it (with no-trapping-math);
 * exactly 0 below -88. Relative error ~2e-7 and continuous to that precision
 * across the range reduction, so weights built from it stay smooth under
 * finite differences. */
static inline float cv__nlm_exp_neg(float x) {
  float t = x * 1.44269504f;
  t = t < -150.0f ? -150.0f : t;
  float r = (t + 12582912.0f) - 12582912.0f; /* round to nearest integer */
  float f = (t - r) * 0.693147181f;          /* |f| <= ln2 / 2 */
  float p =
      1.0f +
      f * (1.0f + f * (0.5f + f * (0.166666672f + f * (0.0416666679f + f * (0.00833333377f +
                                                                            f * 0.00138888892f)))));
  int32_t n = (int32_t)r;
  n = n < -127 ? -127 : n; /* 2^-127 -> bits 0: exactly 0 */
  int32_t bits = (n + 127) << 23;
  float scale;
  memcpy(&scale, &bits, sizeof scale);
  return p * scale;
}

/* Horizontal patch sums of a tile: hsum[y][x] = sum of dist[y][x .. x+pn-1]
 * for x < tw and y < rows (row strides in floats). Shared by the colour
 * filter and the feature prefilter. */
static inline void cv__nlm_horizontal_sums(const float *dist, int dist_stride, float *hsum,
                                           int hsum_stride, int rows, int tw, int pn) {
  for (int yy = 0; yy < rows; yy++) {
    const float *restrict d = dist + (size_t)yy * dist_stride;
    float *restrict hs = hsum + (size_t)yy * hsum_stride;
    for (int x = 0; x < tw; x++) hs[x] = d[x];
    for (int i = 1; i < pn; i++)
      for (int x = 0; x < tw; x++) hs[x] += d[x + i];
  }
}

/* Non-local-means prefilter of nch (<= CV__NLM_PREFILTER_MAX_CH) feature
 * channels, each with its variance of the mean: patch distances in units of
 * the variance at p, so a feature with zero variance is returned unchanged.
 * val: borrowed padded planes (borders filled). var: padded planes, read and
 * then overwritten (scratch). out: nch padded planes, not aliasing val or
 * var (interior written, borders filled). reduction: a padded plane
 * receiving sum w^2 / (sum w)^2, the factor by which the filter scales a
 * pixel's variance. Features are fixed at commit, so the weights may use any
 * function (here exp(-max(0, d))). Runs on `threads` threads; returns 0,
 * CV_EINVAL (radius + patch > border) or CV_ENOMEM. */
#define CV__NLM_PREFILTER_MAX_CH 7
int cv__nlm_prefilter(const cv__nlm_geom *g, int nch, const float *const *val, float *const *var,
                      float *const *out, float *reduction, int radius, int patch, double k,
                      int threads);

#endif
