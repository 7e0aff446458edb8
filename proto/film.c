/* film.c: moment buffers to the float film the denoiser and the estimator
 * read (cv_film.h). */
#include "cv_film.h"

#include <float.h>
#include <stdlib.h>
#include <string.h>

#define MAX_SIDE 65536

int cv_film_init(cv_film *f, int width, int height, int with_feature_variances, cv_error *err) {
  if (!f) return cv_error_set(err, CV_EINVAL, NULL, 0, "film: no film");
  memset(f, 0, sizeof *f);
  if (width <= 0 || height <= 0 || width > MAX_SIDE || height > MAX_SIDE)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "film: bad size %dx%d (1..%d per side)", width,
                        height, MAX_SIDE);
  size_t n = (size_t)width * (size_t)height;
  f->width = width;
  f->height = height;
  f->color = calloc(3 * n, sizeof(float));
  f->variance = calloc(3 * n, sizeof(float));
  f->albedo = calloc(3 * n, sizeof(float));
  f->normal = calloc(3 * n, sizeof(float));
  f->depth = calloc(n, sizeof(float));
  f->spp = calloc(n, sizeof(uint32_t));
  int ok = f->color && f->variance && f->albedo && f->normal && f->depth && f->spp;
  if (ok && with_feature_variances) {
    f->albedo_variance = calloc(3 * n, sizeof(float));
    f->normal_variance = calloc(3 * n, sizeof(float));
    f->depth_variance = calloc(n, sizeof(float));
    ok = f->albedo_variance && f->normal_variance && f->depth_variance;
  }
  if (!ok) {
    cv_film_free(f);
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "film: no memory for %dx%d pixels", width, height);
  }
  return CV_OK;
}

void cv_film_free(cv_film *f) {
  if (!f) return;
  free(f->color);
  free(f->variance);
  free(f->albedo);
  free(f->normal);
  free(f->depth);
  free(f->albedo_variance);
  free(f->normal_variance);
  free(f->depth_variance);
  free(f->spp);
  memset(f, 0, sizeof *f);
}

/* Moment buffers hold finite doubles; only their float conversion can
 * overflow (a sum of bright samples), and NaN cannot occur but would poison
 * every filter that reads it, so it becomes 0. */
static float saturate(double v) {
  if (v != v) return 0.0f;
  if (v > FLT_MAX) return FLT_MAX;
  if (v < -FLT_MAX) return -FLT_MAX;
  return (float)v;
}

int cv_film_from_moments(cv_film *f, const cv_moments *m, cv_error *err) {
  if (f) memset(f, 0, sizeof *f);
  if (!m || !m->pixels) return cv_error_set(err, CV_EINVAL, NULL, 0, "film: no moment buffer");
  if (m->x0 != 0 || m->y0 != 0)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "film: moment buffer starts at (%d, %d), not at (0, 0)", m->x0, m->y0);
  int rc = cv_film_init(f, m->width, m->height, 1, err);
  if (rc) return rc;
  size_t n = cv_film_pixels(f);
  for (size_t i = 0; i < n; i++) {
    const cv_pixel_moments *p = &m->pixels[i];
    /* The features' variances of the mean: M2 / (n (n-1)), as the colour's. */
    double nn = p->n >= 2 ? (double)p->n * ((double)p->n - 1.0) : 0.0;
    for (int c = 0; c < 3; c++) {
      f->color[3 * i + c] = saturate(p->mean[c]);
      f->variance[3 * i + c] = saturate(cv_pixel_variance_of_mean(p, c));
      f->albedo[3 * i + c] = saturate(p->feature_mean[CV_FEATURE_ALBEDO + c]);
      f->normal[3 * i + c] = saturate(p->feature_mean[CV_FEATURE_NORMAL + c]);
      f->albedo_variance[3 * i + c] =
          saturate(nn > 0.0 ? p->feature_m2[CV_FEATURE_ALBEDO + c] / nn : 0.0);
      f->normal_variance[3 * i + c] =
          saturate(nn > 0.0 ? p->feature_m2[CV_FEATURE_NORMAL + c] / nn : 0.0);
    }
    f->depth[i] = saturate(p->feature_mean[CV_FEATURE_DEPTH]);
    f->depth_variance[i] = saturate(nn > 0.0 ? p->feature_m2[CV_FEATURE_DEPTH] / nn : 0.0);
    f->spp[i] = p->n;
  }
  return CV_OK;
}
