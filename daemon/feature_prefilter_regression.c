/* feature_prefilter_regression.c: non-local means on the denoiser features
 * (albedo, normal, log depth) before the regression uses them.
 *
 * Features are means over a pixel's samples. Behind glass or at a glossy
 * first hit each sample finds a different surface, so the features are as
 * noisy as the colour and strongly correlated with it; a regression on them
 * would copy that noise into its output. The patch distance between pixels
 * i and j, per feature group q, is
 *   d_q = sum_patch (|f_a - f_b|^2 - (v_a + v_b)) / (n floor_q + k^2 sum_patch (v_a + v_b))
 * (3x3 patches, v the variance of the mean), and the weight is ~exp(-sum d_q):
 * noise-sized differences cost nothing, edges in clean features (v = 0)
 * cost |df|^2 / floor and survive.
 *
 * Work is per offset over whole rows (the per-pixel distance is computed
 * once per row and offset, then box-summed), in chunks of CHUNK rows so the
 * scratch stays in cache. Every output row sums its offsets in the same
 * order whatever band computes it. */
#include "denoise_impl.h"
#include "denoise_regression.h"

#include <string.h>

#define CHUNK 8
#define NQ CV__PF_GROUPS
#define NK CV__PF_FEATURES

/* Per slot: (CHUNK + 2) rows of per-pixel distances, padded by one column
 * on each side; one row of their vertical sums; the accumulators. */
static size_t slot_doubles(int w) {
  size_t pad = (size_t)w + 2;
  size_t floats = (size_t)(CHUNK + 3) * pad;
  return (floats + 1) / 2 + (size_t)CHUNK * (NK + 1) * (size_t)w;
}

/* ~exp(-d) for d >= 0, without a libm call in the inner loop. */
static inline float weight_of(float d) {
  if (d <= 0.0f) return 1.0f;
  float t = 1.0f + 0.125f * d;
  t *= t;
  t *= t;
  t *= t;
  return 1.0f / t;
}

typedef struct band_ctx {
  const cv__prefilter *pf;
  cv__rbox_pool *pool;
} band_ctx;

/* Per-pixel distance of row r to row r + dy shifted by dx, summed over the
 * groups; zero where either pixel is outside (the count leaves it out). */
static void pair_row(const cv__prefilter *pf, int r, int dx, int dy, float *dist, float *tmp) {
  int w = pf->width, h = pf->height;
  float k2 = (float)(pf->k * pf->k);
  memset(dist, 0, sizeof(float) * ((size_t)w + 2));
  if (r < 0 || r >= h || r + dy < 0 || r + dy >= h) return;
  int x0 = dx < 0 ? -dx : 0, x1 = dx > 0 ? w - dx : w;
  size_t a = (size_t)r * w, b = (size_t)(r + dy) * w + dx;
  float *d = dist + 1;
  for (int q = 0; q < NQ; q++) {
    const float *va = pf->var[q] + a, *vb = pf->var[q] + b;
    float fl = (float)pf->group_floor[q];
    for (int x = x0; x < x1; x++) tmp[x] = 0.0f;
    for (int k = pf->group_first[q]; k < pf->group_first[q] + pf->group_size[q]; k++) {
      const float *fa = pf->feat[k] + a, *fb = pf->feat[k] + b;
      for (int x = x0; x < x1; x++) {
        float e = fa[x] - fb[x];
        tmp[x] += e * e;
      }
    }
    for (int x = x0; x < x1; x++) {
      float v = va[x] + vb[x];
      d[x] += (tmp[x] - v) / (fl + k2 * v);
    }
  }
}

/* Pixel pairs (c + p, c + p + d), p in {-1, 0, 1}, with both inside [0, n). */
static int pair_count(int c, int d, int n) {
  int k = 0;
  for (int p = -1; p <= 1; p++)
    if (c + p >= 0 && c + p < n && c + p + d >= 0 && c + p + d < n) k++;
  return k;
}

static void chunk_rows(const cv__prefilter *pf, double *slot, int ya, int yb) {
  int w = pf->width, h = pf->height, R = pf->radius, rows = yb - ya;
  size_t pad = (size_t)w + 2;
  float *buf = (float *)slot, *vs = buf + (size_t)(CHUNK + 2) * pad;
  double *acc = slot + (slot_doubles(w) - (size_t)CHUNK * (NK + 1) * (size_t)w);
  memset(acc, 0, sizeof(double) * (size_t)rows * (NK + 1) * (size_t)w);
  for (int dy = -R; dy <= R; dy++)
    for (int dx = -R; dx <= R; dx++) {
      /* vs is free until the vertical sums: pair_row's scratch. */
      for (int r = ya - 1; r <= yb; r++) pair_row(pf, r, dx, dy, buf + (size_t)(r - (ya - 1)) * pad, vs);
      int x0 = dx < 0 ? -dx : 0, x1 = dx > 0 ? w - dx : w;
      for (int y = ya; y < yb; y++) {
        if (y + dy < 0 || y + dy >= h) continue;
        float cy = (float)pair_count(y, dy, h);
        const float *r0 = buf + (size_t)(y - ya) * pad, *r1 = r0 + pad, *r2 = r1 + pad;
        for (size_t i = 0; i < pad; i++) vs[i] = r0[i] + r1[i] + r2[i];
        double *ay = acc + (size_t)(y - ya) * (NK + 1) * (size_t)w;
        size_t src = (size_t)(y + dy) * w + dx;
        const float *v = vs + 1;
        for (int x = x0; x < x1; x++) {
          float np = cy * (float)((x > 0 && x + dx > 0) + 1 + (x < w - 1 && x + dx < w - 1));
          float wt = weight_of((v[x - 1] + v[x] + v[x + 1]) / np);
          for (int k = 0; k < NK; k++) ay[(size_t)k * w + x] += wt * pf->feat[k][src + x];
          ay[(size_t)NK * w + x] += wt;
        }
      }
    }
  for (int y = ya; y < yb; y++) {
    const double *ay = acc + (size_t)(y - ya) * (NK + 1) * (size_t)w;
    for (int x = 0; x < w; x++) {
      double inv = 1.0 / ay[(size_t)NK * w + x]; /* >= 1: the pixel itself */
      for (int k = 0; k < NK; k++) pf->out[k][(size_t)y * w + x] = (float)(ay[(size_t)k * w + x] * inv);
    }
  }
}

static void prefilter_band(void *arg, int y0, int y1) {
  band_ctx *c = arg;
  int slot = cv__rbox_pool_acquire(c->pool);
  double *mem = cv__rbox_pool_slot(c->pool, slot);
  for (int ya = y0; ya < y1; ya += CHUNK) chunk_rows(c->pf, mem, ya, ya + CHUNK < y1 ? ya + CHUNK : y1);
  cv__rbox_pool_release(c->pool, slot);
}

int cv__prefilter_run(const cv__prefilter *pf, int threads) {
  cv__rbox_pool pool;
  if (cv__rbox_pool_init(&pool, cv__thread_count(threads), slot_doubles(pf->width)) != 0) return CV_ENOMEM;
  band_ctx c = {pf, &pool};
  int rc = cv__parallel_rows(pf->height, threads, prefilter_band, &c);
  cv__rbox_pool_free(&pool);
  return rc;
}
