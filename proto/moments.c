/* moments.c: Welford accumulation and pairwise merge of pixel moments. */
#include "cv_moments.h"

#include "cv_error.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Larger than any image converge renders (64k x 64k); keeps width*height and
 * the byte count far from overflow. */
#define CV_MOMENTS_MAX_SIDE 65536

int cv_moments_init(cv_moments *m, int x0, int y0, int width, int height) {
  memset(m, 0, sizeof *m);
  if (width <= 0 || height <= 0 || width > CV_MOMENTS_MAX_SIDE || height > CV_MOMENTS_MAX_SIDE ||
      x0 < 0 || y0 < 0)
    return CV_EINVAL;
  m->pixels = calloc((size_t)width * (size_t)height, sizeof *m->pixels);
  if (!m->pixels) return CV_ENOMEM;
  m->x0 = x0;
  m->y0 = y0;
  m->width = width;
  m->height = height;
  return CV_OK;
}

void cv_moments_free(cv_moments *m) {
  if (!m) return;
  free(m->pixels);
  m->pixels = NULL;
  m->width = m->height = 0;
}

static void welford_update(double *mean, double *m2, double x, double inv_n) {
  double delta = x - *mean;
  *mean += delta * inv_n;
  *m2 += delta * (x - *mean);
}

int cv_pixel_add_sample(cv_pixel_moments *p, const double rgb[3],
                        const double features[CV_FEATURE_COUNT]) {
  for (int c = 0; c < 3; c++)
    if (!isfinite(rgb[c])) goto reject;
  for (int f = 0; f < CV_FEATURE_COUNT; f++)
    if (!isfinite(features[f])) goto reject;
  p->n++;
  double inv_n = 1.0 / (double)p->n;
  for (int c = 0; c < 3; c++) welford_update(&p->mean[c], &p->m2[c], rgb[c], inv_n);
  for (int f = 0; f < CV_FEATURE_COUNT; f++)
    welford_update(&p->feature_mean[f], &p->feature_m2[f], features[f], inv_n);
  return 1;
reject:
  p->rejected++;
  return 0;
}

static void pairwise_update(double *mean_a, double *m2_a, double mean_b, double m2_b, double na,
                            double nb, double n) {
  double d = mean_b - *mean_a;
  *mean_a += d * (nb / n);
  *m2_a += m2_b + d * d * (na * nb / n);
}

void cv_pixel_merge(cv_pixel_moments *a, const cv_pixel_moments *b) {
  a->rejected += b->rejected;
  if (b->n == 0) return;
  if (a->n == 0) {
    uint32_t rejected = a->rejected;
    *a = *b;
    a->rejected = rejected;
    return;
  }
  double na = (double)a->n, nb = (double)b->n, n = na + nb;
  for (int c = 0; c < 3; c++)
    pairwise_update(&a->mean[c], &a->m2[c], b->mean[c], b->m2[c], na, nb, n);
  for (int f = 0; f < CV_FEATURE_COUNT; f++)
    pairwise_update(&a->feature_mean[f], &a->feature_m2[f], b->feature_mean[f], b->feature_m2[f],
                    na, nb, n);
  a->n += b->n;
}

int cv_moments_merge(cv_moments *dst, const cv_moments *src) {
  if (!dst->pixels || !src->pixels || src->x0 < dst->x0 || src->y0 < dst->y0 ||
      src->x0 + src->width > dst->x0 + dst->width || src->y0 + src->height > dst->y0 + dst->height)
    return CV_EINVAL;
  for (int y = 0; y < src->height; y++) {
    cv_pixel_moments *drow =
        dst->pixels + (size_t)(src->y0 - dst->y0 + y) * dst->width + (src->x0 - dst->x0);
    const cv_pixel_moments *srow = src->pixels + (size_t)y * src->width;
    for (int x = 0; x < src->width; x++) cv_pixel_merge(&drow[x], &srow[x]);
  }
  return CV_OK;
}

double cv_pixel_variance_of_mean(const cv_pixel_moments *p, int c) {
  if (p->n < 2) return 0.0;
  double n = (double)p->n;
  return p->m2[c] / (n * (n - 1.0));
}

uint64_t cv_moments_rejected(const cv_moments *m) {
  uint64_t total = 0;
  size_t count = (size_t)m->width * (size_t)m->height;
  for (size_t i = 0; i < count; i++) total += m->pixels[i].rejected;
  return total;
}
