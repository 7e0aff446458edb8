/* cv_film.h: the renderer's image of one moment: per-pixel float buffers
 * of everything the denoiser and the error estimator read (the noisy mean,
 * the variance of that mean, the feature means and their variances, the
 * sample count), interleaved per pixel, row 0 at the top.
 *
 * A film is made from a full-image moment buffer (the coordinator and the
 * local renderer, after each pass) or from an EXR with the renderer's
 * channels (image/cv_image.h: cv_film_from_image), so the CLI, the daemon,
 * the tests and the benchmarks hand the same thing to the denoiser. */
#ifndef CV_FILM_H
#define CV_FILM_H

#include "cv_error.h"
#include "cv_moments.h"

#include <stdint.h>

typedef struct cv_film {
  int width, height;
  float *color;           /* 3/pixel: noisy mean */
  float *variance;        /* 3/pixel: variance of the mean, >= 0 */
  float *albedo;          /* 3/pixel */
  float *normal;          /* 3/pixel */
  float *depth;           /* 1/pixel */
  float *albedo_variance; /* 3/pixel variance of the mean, or NULL (unknown) */
  float *normal_variance; /* 3/pixel, or NULL */
  float *depth_variance;  /* 1/pixel, or NULL */
  uint32_t *spp;          /* 1/pixel: samples in the mean (0 = unknown) */
} cv_film;

/* Allocates the buffers of a width x height film (zeroed), the feature
 * variances only if with_feature_variances. Returns 0, CV_EINVAL for a bad
 * size, CV_ENOMEM (film left empty). */
int cv_film_init(cv_film *f, int width, int height, int with_feature_variances, cv_error *err);

/* A new film (cv_film_init) from a moment buffer covering the whole
 * image, with feature variances. Values beyond float range saturate. */
int cv_film_from_moments(cv_film *f, const cv_moments *m, cv_error *err);

/* Releases the buffers; f may be zeroed or already freed. */
void cv_film_free(cv_film *f);

/* Pixels in the film. */
static inline size_t cv_film_pixels(const cv_film *f) {
  return (size_t)f->width * (size_t)f->height;
}

#endif
