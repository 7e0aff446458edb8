/* cv_moments.h: per-pixel sample moments, the currency between renderer,
 * coordinator and estimator (METHOD.md section 1).
 *
 * Each pixel keeps the sample count, the running mean and M2 = sum (x-mean)^2
 * of its colour and of its denoiser features, in double. Samples are added
 * with Welford's update and buffers are merged with the pairwise (Chan et al.)
 * update, never as sums of squares, which cancel at high counts. */
#ifndef CV_MOMENTS_H
#define CV_MOMENTS_H

#include <stdint.h>

/* Feature channels, in this order: albedo RGB, shading normal XYZ, depth. */
enum {
  CV_FEATURE_ALBEDO = 0,
  CV_FEATURE_NORMAL = 3,
  CV_FEATURE_DEPTH = 6,
  CV_FEATURE_COUNT = 7,
};

typedef struct cv_pixel_moments {
  uint32_t n;        /* accepted samples */
  uint32_t rejected; /* non-finite samples dropped, never merged */
  double mean[3];
  double m2[3];
  double feature_mean[CV_FEATURE_COUNT];
  double feature_m2[CV_FEATURE_COUNT];
} cv_pixel_moments;

/* A rectangle of pixel moments at (x0, y0) in the full image. */
typedef struct cv_moments {
  int x0, y0, width, height;
  cv_pixel_moments *pixels; /* row-major, width*height, owned */
} cv_moments;

/* Allocates a zeroed buffer for the rectangle. Returns 0, CV_EINVAL for an
 * empty or oversized rectangle, CV_ENOMEM. */
int cv_moments_init(cv_moments *m, int x0, int y0, int width, int height);

/* Releases the pixels; m may be zeroed or already freed. */
void cv_moments_free(cv_moments *m);

/* Adds one sample. A sample with any non-finite colour or feature value is
 * counted in p->rejected and changes nothing else. Returns 1 if accepted. */
int cv_pixel_add_sample(cv_pixel_moments *p, const double rgb[3],
                        const double features[CV_FEATURE_COUNT]);

/* Merges b into a with the pairwise update (a := a + b). */
void cv_pixel_merge(cv_pixel_moments *a, const cv_pixel_moments *b);

/* Merges src into the pixels of dst it overlaps; src must lie inside dst.
 * Returns 0 or CV_EINVAL. */
int cv_moments_merge(cv_moments *dst, const cv_moments *src);

/* Variance of the mean of channel c: M2 / (n (n-1)), 0 when n < 2. */
double cv_pixel_variance_of_mean(const cv_pixel_moments *p, int c);

/* Sum of rejected samples over the buffer. */
uint64_t cv_moments_rejected(const cv_moments *m);

#endif
