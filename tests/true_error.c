/* true_error.c: the true error against a reference (true_error.h). */
#include "true_error.h"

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
