/* true_error.c: the true error against a reference (true_error.h). */
#include "true_error.h"

#include <math.h>
#include <stdlib.h>

double cv_true_relse(const float *x, const cv_reference *ref, int corrected, double *relse) {
  size_t n = (size_t)ref->width * (size_t)ref->height * 3;
  double sum = 0.0;
  for (size_t i = 0; i < n; i++) {
    double r = ref->mean[i], d = (double)x[i] - r, norm = r * r + CV_TRUE_REL_EPS;
    double e = d * d;
    if (corrected) e -= (double)ref->variance[i];
    relse[i] = e / norm;
    sum += relse[i];
  }
  return n ? sum / (double)n : 0.0;
}

double cv_true_reference_noise(const cv_reference *ref) {
  size_t n = (size_t)ref->width * (size_t)ref->height * 3;
  double noise = 0.0;
  for (size_t i = 0; i < n; i++)
    noise += (double)ref->variance[i] / ((double)ref->mean[i] * ref->mean[i] + CV_TRUE_REL_EPS);
  return n ? noise / (double)n : 0.0;
}

static int compare_doubles(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

void cv_true_sort(double *v, size_t n) { qsort(v, n, sizeof *v, compare_doubles); }

double cv_true_quantile(const double *sorted, size_t n, double p) {
  if (n == 0) return 0.0;
  double pos = p * (double)(n - 1);
  size_t i = (size_t)pos;
  if (i + 1 >= n) return sorted[n - 1];
  double t = pos - (double)i;
  return sorted[i] * (1.0 - t) + sorted[i + 1] * t;
}

typedef struct ranked {
  double value;
  size_t index;
} ranked;

static int compare_ranked(const void *a, const void *b) {
  double x = ((const ranked *)a)->value, y = ((const ranked *)b)->value;
  return (x > y) - (x < y);
}

/* Ranks of v[0..n) into rank (ties share their mean rank); order is
 * scratch for n entries. */
static void ranks(const double *v, size_t n, ranked *order, double *rank) {
  for (size_t i = 0; i < n; i++) order[i] = (ranked){v[i], i};
  qsort(order, n, sizeof *order, compare_ranked);
  for (size_t i = 0; i < n;) {
    size_t k = i;
    while (k + 1 < n && order[k + 1].value == order[i].value) k++;
    for (size_t t = i; t <= k; t++) rank[order[t].index] = 0.5 * (double)(i + k);
    i = k + 1;
  }
}

double cv_true_tile_rank_correlation(const float *error_map, const double *relse, int width,
                                     int height, int tile) {
  if (!error_map || !relse || width <= 0 || height <= 0 || tile <= 0) return NAN;
  size_t tw = ((size_t)width + (size_t)tile - 1) / (size_t)tile;
  size_t th = ((size_t)height + (size_t)tile - 1) / (size_t)tile, n = tw * th;
  double *buf = calloc(4 * n, sizeof *buf);
  ranked *order = malloc(n * sizeof *order);
  double result = NAN;
  if (!buf || !order || n < 2) goto done;
  double *est = buf, *tru = buf + n, *rank_est = buf + 2 * n, *rank_tru = buf + 3 * n;
  for (size_t y = 0; y < (size_t)height; y++)
    for (size_t x = 0; x < (size_t)width; x++) {
      size_t t = (y / (size_t)tile) * tw + x / (size_t)tile, i = y * (size_t)width + x;
      est[t] += error_map[i];
      tru[t] += relse[3 * i] + relse[3 * i + 1] + relse[3 * i + 2];
    }
  /* Means, so a partial tile at the right or bottom edge ranks like a full one. */
  for (size_t t = 0; t < n; t++) {
    size_t x0 = (t % tw) * (size_t)tile, y0 = (t / tw) * (size_t)tile;
    size_t w = (size_t)width - x0 < (size_t)tile ? (size_t)width - x0 : (size_t)tile;
    size_t h = (size_t)height - y0 < (size_t)tile ? (size_t)height - y0 : (size_t)tile;
    est[t] /= (double)(w * h);
    tru[t] /= (double)(3 * w * h);
  }
  ranks(est, n, order, rank_est);
  ranks(tru, n, order, rank_tru);
  double mean = 0.5 * (double)(n - 1), sxy = 0.0, sxx = 0.0, syy = 0.0;
  for (size_t t = 0; t < n; t++) {
    double a = rank_est[t] - mean, b = rank_tru[t] - mean;
    sxy += a * b;
    sxx += a * a;
    syy += b * b;
  }
  result = sxx > 0.0 && syy > 0.0 ? sxy / sqrt(sxx * syy) : NAN;
done:
  free(buf);
  free(order);
  return result;
}
