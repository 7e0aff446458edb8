/* true_error.h: the true error of an image against a reference scene's
 * high-spp reference (reference_scenes.h), one definition for the accuracy
 * tests and the benchmarks: per pixel-channel
 *   RelSE = (x - r)^2 / (r^2 + 0.01),
 * and, "corrected", the same with the reference's own variance of the mean
 * v_ref / (r^2 + 0.01) taken out: the reference is of an independent seed,
 * so its noise adds to the expected squared error and can be subtracted. */
#ifndef CV_TRUE_ERROR_H
#define CV_TRUE_ERROR_H

#include "reference_scenes.h"

#include <stddef.h>

#define CV_TRUE_REL_EPS 0.01

/* Fills relse[0..3*w*h) (caller's) with x's RelSE against ref, each with
 * the reference's own noise subtracted if corrected (may then be < 0), and
 * returns their mean. x is 3 floats/pixel of ref's size, borrowed. */
double cv_true_relse(const float *x, const cv_reference *ref, int corrected, double *relse);

/* The reference's own mean relMSE: mean of v_ref / (r^2 + 0.01). */
double cv_true_reference_noise(const cv_reference *ref);

/* Sorts v[0..n) ascending (for cv_true_quantile). */
void cv_true_sort(double *v, size_t n);

/* The p-quantile (0 <= p <= 1) of sorted[0..n), linear between the two
 * closest ranks. */
double cv_true_quantile(const double *sorted, size_t n, double p);

/* The Spearman rank correlation, over tile x tile pixel tiles, of the
 * estimated error (error_map: one value per pixel, cv_estimator_error_map)
 * against the true one (relse: 3 per pixel, from cv_true_relse): how well
 * the error map orders the tiles, which is what a sampler that spends
 * samples by tile stands on. NAN for fewer than two tiles, a constant side
 * or no memory. */
double cv_true_tile_rank_correlation(const float *error_map, const double *relse, int width,
                                     int height, int tile);

#endif
