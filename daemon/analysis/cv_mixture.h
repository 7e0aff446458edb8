/* cv_mixture.h: the image's relative-squared-error distribution (METHOD.md
 * 5): an equal-weight mixture over N entries (pixel-channels) of
 * s2_i * X_i, X_i ~ chi'^2_1(lambda_i) (cv_ncx2.h).
 *
 * Entries are binned on (ln s2, ln(1 + lambda)) with width 0.02 in both, and
 * each bin stands in for its entries with one representative (the
 * count-weighted mean of ln s2 and of ln(1 + lambda) inside it): cdf and
 * percentiles cost O(bins), not O(N). Percentiles of the binned mixture are
 * within ~2e-6 relative of the unbinned ones for scattered entries and
 * within 1e-4 (p50-p99; 1.1e-4 at p99.9) when every bin is full
 * (tests/test_ncx2.c). Entries with s2 == 0 (exactly converged, e.g. empty
 * background) are a point mass at 0. The mean is exact.
 *
 * A cv_mixture is immutable after cv_mixture_new; its functions are pure and
 * may be called from several threads at once. */
#ifndef CV_MIXTURE_H
#define CV_MIXTURE_H

#include "cv_error.h"

#include <stddef.h>

typedef struct cv_mixture cv_mixture;

/* Builds the mixture of `count` entries; s2 and lambda are borrowed (read
 * during the call only). *out is new (cv_mixture_free). Returns CV_EINVAL
 * (err names the first bad index) for count 0, NULL arrays, or an s2 or
 * lambda that is negative or not finite; CV_ENOMEM. */
int cv_mixture_new(const double *s2, const double *lambda, size_t count, cv_mixture **out,
                   cv_error *err);

/* Exact mean of the mixture, from the unbinned entries: the mean over i of
 * s2_i (1 + lambda_i) (compensated sum; +INFINITY if it overflows). */
double cv_mixture_mean(const cv_mixture *m);

/* P(RelSE <= x): the fraction of the entries' probability at or below x
 * (binned); 0 for x < 0, the zero entries' share at x = 0, NaN for NaN. */
double cv_mixture_cdf(const cv_mixture *m, double x);

/* The p-quantile of the binned mixture (smallest x with cdf(x) >= p) to 1e-6
 * relative, solved in log x inside [min, max] over bins of the bins' own
 * quantile bounds; 0 when the point mass at 0 covers p (or the root is
 * below the double range), +INFINITY at p = 1 (unless every entry is
 * zero), NaN for p outside [0,1]. */
double cv_mixture_quantile(const cv_mixture *m, double p);

/* Quantiles at p[0..count) into x_out[0..count) (both borrowed), e.g. for a
 * logistic-log percentile plot. Returns 0, or CV_EINVAL if some p is
 * outside [0,1] (its x_out is NaN; the others are filled). */
int cv_mixture_curve(const cv_mixture *m, const double *p, size_t count, double *x_out);

/* Number of occupied bins (the zero entries are not a bin). */
size_t cv_mixture_bins(const cv_mixture *m);

/* Frees m and everything it owns; NULL is allowed. */
void cv_mixture_free(cv_mixture *m);

#endif
