/* nlm_prefilter.c: the nlm denoiser's commit-time work on features: padding
 * of planes and the variance-aware non-local-means prefilter of the noisy
 * features (Rousselle et al. 2013 prefilter theirs the same way). Behind
 * glass, on rough metal and at sub-pixel geometry the per-pixel means of
 * albedo, normal and depth are noisy; unfiltered they make the feature
 * weights reject good neighbours and the albedo demodulation add noise. */

/* Lets GCC if-convert (and so vectorise) the selects of the inner loops; we
 * never enable floating-point traps, and no result changes. No FMA
 * contraction: the AVX2 and baseline builds give the same bits. */
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("no-trapping-math", "fp-contract=off")
#endif

#include "nlm_prefilter.h"

#include "denoise_impl.h"

#include <float.h>
#include <stdlib.h>

#define PF_TILE 32
#define PF_MAX_PATCH 4
#define PF_EXT (PF_TILE + 2 * PF_MAX_PATCH)
#define PF_EPS 1e-20f

void cv__nlm_pad(const cv__nlm_geom *g, float *p) {
  int b = g->border, w = g->width, h = g->height;
  for (int y = 0; y < h; y++) {
    float *row = p + cv__nlm_idx(g, 0, y);
    for (int x = -b; x < 0; x++) row[x] = row[0];
    for (int x = w; x < w + b; x++) row[x] = row[w - 1];
  }
  size_t bytes = sizeof(float) * (size_t)g->pw;
  for (int y = -b; y < 0; y++) memcpy(p + cv__nlm_idx(g, -b, y), p + cv__nlm_idx(g, -b, 0), bytes);
  for (int y = h; y < h + b; y++)
    memcpy(p + cv__nlm_idx(g, -b, y), p + cv__nlm_idx(g, -b, h - 1), bytes);
}

typedef struct pf_ctx {
  const cv__nlm_geom *g;
  int nch, radius, patch, tiles_x;
  const float *const *val;
  const float *const *scale; /* per channel: 1 / (eps + 2 k^2 V_p) */
  const float *offset;       /* patch sum of 2 V scale: the expected distance */
  float *const *out;
  float *reduction;
} pf_ctx;

CV__NLM_CLONES static void pf_tile(const pf_ctx *e, int tile) {
  const cv__nlm_geom *g = e->g;
  const int R = e->radius, P = e->patch, W = g->width, H = g->height, nch = e->nch;
  const int tx0 = (tile % e->tiles_x) * PF_TILE, ty0 = (tile / e->tiles_x) * PF_TILE;
  const int tw = tx0 + PF_TILE <= W ? PF_TILE : W - tx0,
            th = ty0 + PF_TILE <= H ? PF_TILE : H - ty0;
  const int ew = tw + 2 * P, eh = th + 2 * P, pn = 2 * P + 1;
  const float inv_cnt = 1.0f / ((float)nch * (float)(pn * pn));
  const ptrdiff_t pw = g->pw;

  float dist[PF_EXT * PF_EXT];
  float hsum[PF_EXT * PF_TILE];
  float wrow[PF_TILE];
  double acc_w[PF_TILE * PF_TILE], acc_w2[PF_TILE * PF_TILE];
  double acc[CV__NLM_PREFILTER_MAX_CH][PF_TILE * PF_TILE];
  memset(acc_w, 0, sizeof acc_w);
  memset(acc_w2, 0, sizeof acc_w2);
  memset(acc, 0, sizeof acc);

  for (int dy = -R; dy <= R; dy++)
    for (int dx = -R; dx <= R; dx++) {
      const ptrdiff_t qo = dy * pw + dx;
      for (int yy = 0; yy < eh; yy++) {
        float *restrict d = dist + yy * PF_EXT;
        for (int x = 0; x < ew; x++) d[x] = 0;
        size_t b = cv__nlm_idx(g, tx0 - P, ty0 - P + yy);
        for (int c = 0; c < nch; c++) {
          const float *restrict fp = e->val[c] + b, *restrict fq = e->val[c] + b + qo;
          const float *restrict rp = e->scale[c] + b;
          for (int x = 0; x < ew; x++) {
            float t = fp[x] - fq[x];
            d[x] += t * t * rp[x];
          }
        }
      }
      cv__nlm_horizontal_sums(dist, PF_EXT, hsum, PF_TILE, eh, tw, pn);
      for (int ty = 0; ty < th; ty++) {
        int y = ty0 + ty;
        if (y + dy < 0 || y + dy >= H) continue;
        int xa = tx0 > -dx ? tx0 : -dx, xb = tx0 + tw < W - dx ? tx0 + tw : W - dx;
        if (xa >= xb) continue;
        int i0 = xa - tx0, n = xb - xa;
        const float *restrict hs = hsum + ty * PF_TILE + i0;
        for (int x = 0; x < n; x++) wrow[x] = hs[x];
        for (int j = 1; j < pn; j++)
          for (int x = 0; x < n; x++) wrow[x] += hs[x + j * PF_TILE];
        double *restrict aw = acc_w + ty * PF_TILE + i0, *restrict aw2 = acc_w2 + ty * PF_TILE + i0;
        const float *restrict off = e->offset + cv__nlm_idx(g, xa, y);
        for (int x = 0; x < n; x++) {
          float D = (wrow[x] - off[x]) * inv_cnt;
          float wgt = cv__nlm_exp_neg(D > 0 ? -D : 0.0f);
          wrow[x] = wgt;
          aw[x] += wgt;
          aw2[x] += (double)wgt * wgt;
        }
        size_t b = cv__nlm_idx(g, xa, y) + (size_t)qo;
        for (int c = 0; c < nch; c++) {
          const float *restrict fq = e->val[c] + b;
          double *restrict ac = acc[c] + ty * PF_TILE + i0;
          for (int x = 0; x < n; x++) ac[x] += (double)wrow[x] * fq[x];
        }
      }
    }
  /* The centre's weight is 1, so acc_w >= 1. */
  for (int ty = 0; ty < th; ty++)
    for (int tx = 0; tx < tw; tx++) {
      int i = ty * PF_TILE + tx;
      size_t q = cv__nlm_idx(g, tx0 + tx, ty0 + ty);
      double inv = 1.0 / acc_w[i];
      for (int c = 0; c < nch; c++) {
        double v = acc[c][i] * inv; /* a weighted mean of floats; rounding may pass FLT_MAX */
        e->out[c][q] = v > FLT_MAX ? FLT_MAX : v < -FLT_MAX ? -FLT_MAX : (float)v;
      }
      e->reduction[q] = (float)(acc_w2[i] * inv * inv);
    }
}

static void pf_tiles(void *ctx, int t0, int t1) {
  for (int t = t0; t < t1; t++) pf_tile(ctx, t);
}

typedef struct setup_ctx {
  const cv__nlm_geom *g;
  int nch, patch;
  double k2;
  float *const *var;
  float *const *out;
  float *reduction, *offset;
} setup_ctx;

/* Rows [y0, y1): per channel the scale 1 / (eps + 2 k^2 V) into out[c]
 * (free until the filter runs), V at least its 3x3 mean, and their summed
 * expected distance 2 V scale into reduction. */
static void scale_rows(void *ctx, int y0, int y1) {
  const setup_ctx *e = ctx;
  const cv__nlm_geom *g = e->g;
  for (int y = y0; y < y1; y++)
    for (int x = 0; x < g->width; x++) {
      size_t q = cv__nlm_idx(g, x, y);
      double expect = 0;
      for (int c = 0; c < e->nch; c++) {
        double m = 0;
        for (int j = -1; j <= 1; j++)
          for (int i = -1; i <= 1; i++) m += e->var[c][cv__nlm_idx(g, x + i, y + j)];
        double v = e->var[c][q] > m / 9 ? e->var[c][q] : m / 9, r = 1.0 / (PF_EPS + e->k2 * v);
        e->out[c][q] = (float)r;
        expect += 2.0 * v * r;
      }
      e->reduction[q] = (float)expect;
    }
}

/* Rows [y0, y1): the expected distance summed over the patch. */
static void offset_rows(void *ctx, int y0, int y1) {
  const setup_ctx *e = ctx;
  const cv__nlm_geom *g = e->g;
  for (int y = y0; y < y1; y++)
    for (int x = 0; x < g->width; x++) {
      double a = 0;
      for (int j = -e->patch; j <= e->patch; j++)
        for (int i = -e->patch; i <= e->patch; i++) a += e->reduction[cv__nlm_idx(g, x + i, y + j)];
      e->offset[cv__nlm_idx(g, x, y)] = (float)a;
    }
}

int cv__nlm_prefilter(const cv__nlm_geom *g, int nch, const float *const *val, float *const *var,
                      float *const *out, float *reduction, int radius, int patch, double k,
                      int threads) {
  if (nch < 1 || nch > CV__NLM_PREFILTER_MAX_CH || patch > PF_MAX_PATCH ||
      radius + patch > g->border || g->border < 1)
    return CV_EINVAL;
  size_t ps = (size_t)g->pw * (size_t)g->ph;
  float *offset = malloc(sizeof(float) * ps);
  if (!offset) return CV_ENOMEM;
  /* Distances are judged by p's own noise (a noisy p accepts a clean
   * neighbour within its noise; a clean p rejects a noisy one), so the scale
   * is p's alone and precomputed; a noisy pair is expected to differ by
   * twice p's variance, subtracted as the patch sum `offset`. p's variance
   * is at least its 3x3 mean: a pixel whose few samples happened to agree
   * (zero variance behind glass) is not frozen. */
  setup_ctx se = {g, nch, patch, 2.0 * k * k, var, out, reduction, offset};
  int rc = cv__parallel_rows(g->height, threads, scale_rows, &se);
  if (rc == CV_OK) {
    for (int c = 0; c < nch; c++) { /* the scales replace the variances */
      cv__nlm_pad(g, out[c]);
      memcpy(var[c], out[c], sizeof(float) * ps);
    }
    cv__nlm_pad(g, reduction);
    rc = cv__parallel_rows(g->height, threads, offset_rows, &se);
  }
  if (rc == CV_OK) {
    pf_ctx e = {g,
                nch,
                radius,
                patch,
                (g->width + PF_TILE - 1) / PF_TILE,
                val,
                (const float *const *)var,
                offset,
                out,
                reduction};
    rc =
        cv__parallel_rows(e.tiles_x * ((g->height + PF_TILE - 1) / PF_TILE), threads, pf_tiles, &e);
  }
  free(offset);
  if (rc) return rc;
  for (int c = 0; c < nch; c++) cv__nlm_pad(g, out[c]);
  cv__nlm_pad(g, reduction);
  return CV_OK;
}
