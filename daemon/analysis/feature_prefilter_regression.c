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

#include <math.h>
#include <string.h>

#define CHUNK 8
#define NQ CV__PF_GROUPS
#define NP CV__PF_MAX_PLANES

/* Per slot (in floats): (CHUNK + 2) rows of per-pixel distances padded by
 * one column on each side, a row of their vertical sums, a row of weights,
 * a row of inverse pair counts, and the accumulators. */
static size_t slot_floats(int w) {
  size_t pad = (size_t)w + 2;
  return (size_t)(CHUNK + 3) * pad + 2 * (size_t)w + (size_t)CHUNK * (NP + 1) * (size_t)w;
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

static void chunk_rows(const cv__prefilter *pf, float *slot, int ya, int yb) {
  int w = pf->width, h = pf->height, R = pf->radius, rows = yb - ya, np = pf->planes;
  size_t pad = (size_t)w + 2;
  float *buf = slot, *vs = buf + (size_t)(CHUNK + 2) * pad, *wrow = vs + pad, *icx = wrow + w;
  /* Float accumulators: at most (2R+1)^2 terms of fixed features, so the
   * rounding (~1e-6 relative) is far below the features' own noise, and it
   * is the same on any thread count. */
  float *acc = icx + w;
  memset(acc, 0, sizeof(float) * (size_t)rows * (np + 1) * (size_t)w);
  for (int dy = -R; dy <= R; dy++)
    for (int dx = -R; dx <= R; dx++) {
      int x0 = dx < 0 ? -dx : 0, x1 = dx > 0 ? w - dx : w;
      if (x1 <= x0) continue; /* the offset is wider than the image */
      /* vs is free until the vertical sums: pair_row's scratch. */
      for (int r = ya - 1; r <= yb; r++) pair_row(pf, r, dx, dy, buf + (size_t)(r - (ya - 1)) * pad, vs);
      /* Inside, all three pairs of a patch row exist; only the end columns
       * can lose one. */
      for (int x = x0; x < x1; x++) icx[x] = 1.0f / 3.0f;
      icx[x0] = 1.0f / (float)pair_count(x0, dx, w);
      icx[x1 - 1] = 1.0f / (float)pair_count(x1 - 1, dx, w);
      for (int y = ya; y < yb; y++) {
        if (y + dy < 0 || y + dy >= h) continue;
        float icy = 1.0f / (float)pair_count(y, dy, h);
        const float *r0 = buf + (size_t)(y - ya) * pad, *r1 = r0 + pad, *r2 = r1 + pad;
        for (size_t i = 0; i < pad; i++) vs[i] = r0[i] + r1[i] + r2[i];
        const float *v = vs + 1;
        for (int x = x0; x < x1; x++) {
          /* ~exp(-d), d >= 0, as (1 + d/8)^-8: no libm call, vectorises. */
          float d = (v[x - 1] + v[x] + v[x + 1]) * icx[x] * icy;
          d = d > 0.0f ? d : 0.0f; /* not fmaxf: that is a libm call here */
          float t = 1.0f + 0.125f * d;
          t *= t;
          t *= t;
          t *= t;
          wrow[x] = 1.0f / t;
        }
        float *ay = acc + (size_t)(y - ya) * (np + 1) * (size_t)w;
        size_t src = (size_t)(y + dy) * w + dx;
        for (int k = 0; k < np; k++) {
          float *ak = ay + (size_t)k * w;
          const float *fk = pf->in[k] + src;
          for (int x = x0; x < x1; x++) ak[x] += wrow[x] * fk[x];
        }
        float *aw = ay + (size_t)np * w;
        for (int x = x0; x < x1; x++) aw[x] += wrow[x];
      }
    }
  for (int y = ya; y < yb; y++) {
    const float *ay = acc + (size_t)(y - ya) * (np + 1) * (size_t)w;
    for (int x = 0; x < w; x++) {
      float inv = 1.0f / ay[(size_t)np * w + x]; /* >= 1: the pixel itself */
      for (int k = 0; k < np; k++) pf->out[k][(size_t)y * w + x] = ay[(size_t)k * w + x] * inv;
    }
  }
}

static void prefilter_band(void *arg, int y0, int y1) {
  band_ctx *c = arg;
  int slot = cv__rbox_pool_acquire(c->pool);
  float *mem = (float *)cv__rbox_pool_slot(c->pool, slot);
  for (int ya = y0; ya < y1; ya += CHUNK) chunk_rows(c->pf, mem, ya, ya + CHUNK < y1 ? ya + CHUNK : y1);
  cv__rbox_pool_release(c->pool, slot);
}

int cv__prefilter_run(const cv__prefilter *pf, int threads) {
  cv__rbox_pool pool;
  if (cv__rbox_pool_init(&pool, cv__thread_count(threads), (slot_floats(pf->width) + 1) / 2) != 0)
    return CV_ENOMEM;
  band_ctx c = {pf, &pool};
  int rc = cv__parallel_rows(pf->height, threads, prefilter_band, &c);
  cv__rbox_pool_free(&pool);
  return rc;
}
