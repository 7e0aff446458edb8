/* variance_trust.c: the variances the denoiser and the estimator are given
 * (variance_trust.h). */
#include "variance_trust.h"

#include <float.h>
#include <stdlib.h>
#include <string.h>

/* 1 if the entry's value depends on random path choices, so that a zero
 * variance over its samples is luck rather than proof; 0 for a channel the
 * surface reflects nothing of, or a pixel whose camera rays all left the
 * scene (the renderer gives every escaping ray the same far depth). */
static int entry_is_random(const cv_film *f, size_t i, int c, uint32_t n) {
  if (n < 2) return 0; /* no variance at all: nothing to trust or borrow */
  if (f->albedo && f->albedo[3 * i + (size_t)c] == 0.0f) return 0;
  if (f->depth_variance && f->depth_variance[i] == 0.0f) return 0;
  return 1;
}

/* Per row, the horizontal window sums of one row's per-sample variances
 * and counts, per channel: 3 * width of each. */
typedef struct row_sums {
  double *sum, *count;
} row_sums;

/* Fresh sums over [x - r, x + r] for every x (no running subtraction: a
 * firefly's 1e12 leaving the window would leave rounding larger than the
 * dim pixels' whole sum). */
static void horizontal_sums(const cv_film *f, int y, int r, double *entry_s, double *entry_k,
                            row_sums out) {
  int w = f->width;
  for (int x = 0; x < w; x++) {
    size_t i = (size_t)y * (size_t)w + (size_t)x;
    uint32_t n = f->spp ? f->spp[i] : 2; /* unknown counts: taken as >= 2, v unscaled */
    for (int c = 0; c < 3; c++) {
      size_t j = 3 * (size_t)x + (size_t)c;
      int random = entry_is_random(f, i, c, n);
      double v = f->variance[3 * i + (size_t)c];
      entry_s[j] = random ? v * (f->spp ? (double)n : 1.0) : 0.0;
      entry_k[j] = random ? 1.0 : 0.0;
    }
  }
  for (int x = 0; x < w; x++) {
    int x0 = x - r < 0 ? 0 : x - r, x1 = x + r >= w ? w - 1 : x + r;
    for (int c = 0; c < 3; c++) {
      double s = 0.0, k = 0.0;
      for (int t = x0; t <= x1; t++) {
        s += entry_s[3 * (size_t)t + (size_t)c];
        k += entry_k[3 * (size_t)t + (size_t)c];
      }
      out.sum[3 * (size_t)x + (size_t)c] = s;
      out.count[3 * (size_t)x + (size_t)c] = k;
    }
  }
}

int cv__variance_trust(const cv_film *film, float *out, size_t *replaced) {
  const int w = film->width, h = film->height, r = CV_VARIANCE_TRUST_RADIUS;
  const int ring = 2 * r + 1;
  size_t row = 3 * (size_t)w, count = 0;
  memcpy(out, film->variance, row * (size_t)h * sizeof *out);
  /* A ring of the horizontal sums of rows y - r .. y + r, and one row of
   * per-entry scratch. */
  double *mem = malloc(((size_t)ring * 2 + 2) * row * sizeof *mem);
  if (!mem) return CV_ENOMEM;
  double *entry_s = mem + (size_t)ring * 2 * row, *entry_k = entry_s + row;
  row_sums rows[2 * CV_VARIANCE_TRUST_RADIUS + 1];
  for (int k = 0; k < ring; k++)
    rows[k] = (row_sums){mem + (size_t)k * 2 * row, mem + (size_t)k * 2 * row + row};
  int filled = -1; /* the last row whose sums are in the ring */
  for (int y = 0; y < h; y++) {
    int y0 = y - r < 0 ? 0 : y - r, y1 = y + r >= h ? h - 1 : y + r;
    for (; filled < y1; filled++)
      horizontal_sums(film, filled + 1, r, entry_s, entry_k, rows[(filled + 1) % ring]);
    for (int x = 0; x < w; x++) {
      size_t i = (size_t)y * (size_t)w + (size_t)x;
      uint32_t n = film->spp ? film->spp[i] : 2;
      for (int c = 0; c < 3; c++) {
        size_t j = 3 * i + (size_t)c;
        if (film->variance[j] != 0.0f || !entry_is_random(film, i, c, n)) continue;
        double s = 0.0, k = 0.0;
        for (int t = y0; t <= y1; t++) {
          s += rows[t % ring].sum[3 * (size_t)x + (size_t)c];
          k += rows[t % ring].count[3 * (size_t)x + (size_t)c];
        }
        if (!(s > 0.0) || !(k > 0.0)) continue; /* nothing near it has varied */
        double v = s / k / (film->spp ? (double)n : 1.0);
        out[j] = v < FLT_MAX ? (float)v : FLT_MAX; /* saturate, as the film does */
        count++;
      }
    }
  }
  free(mem);
  if (replaced) *replaced = count;
  return CV_OK;
}
