/* cv_ncx2.h: the noncentral chi-squared distribution with one degree of
 * freedom, X = (Z + sqrt(lambda))^2 with Z standard normal: the law of a
 * denoised pixel's squared error in units of its variance (METHOD.md 2).
 *
 * All functions are pure (no allocation, no globals, no errno), thread-safe
 * and take doubles. Common conventions:
 *   - a NaN argument gives NaN; lambda < 0 is outside the family and also
 *     gives NaN (the caller validates; a NaN never looks like a probability);
 *   - lambda = +INFINITY is the limit with all mass at +infinity;
 *   - x < 0 is below the support (cdf 0, sf 1, pdf 0); x = +INFINITY has
 *     cdf 1, sf 0, pdf 0.
 * Accuracy against 60-digit references (tests/test_ncx2.c, lambda 0..1e10,
 * x 1e-300..1e15): relative <= 1e-12 on the small side (cdf where cdf < 0.5,
 * sf where sf < 0.5) down to 1e-300 (measured 3e-14 for the cdf, 2e-13 for
 * the sf in its deepest tail, 5e-16 where the cdf is integrated), absolute
 * <= 1e-15 on the large side (measured 2e-16); quantiles ~3e-15 relative.
 */
#ifndef CV_NCX2_H
#define CV_NCX2_H

/* P(X <= x) = Phi(sqrt x - sqrt lambda) - Phi(-sqrt x - sqrt lambda). */
double cv_ncx2_cdf(double x, double lambda);

/* P(X > x) = 1 - cdf, with full relative precision in the upper tail. */
double cv_ncx2_sf(double x, double lambda);

/* Density of X at x; +INFINITY at x = 0 (it diverges like x^-1/2 there). */
double cv_ncx2_pdf(double x, double lambda);

/* Smallest x with cdf(x) >= p, to ~1e-15 relative; p in [0,1] (0 -> 0,
 * 1 -> +INFINITY), NaN outside. For p near 1 the digits of 1 - p are kept. */
double cv_ncx2_quantile(double p, double lambda);

/* Inverse survival function: smallest x with sf(x) <= q, q in [0,1]
 * (0 -> +INFINITY, 1 -> 0), NaN outside; unlike cv_ncx2_quantile(1 - q)
 * it keeps the digits of a tiny q. */
double cv_ncx2_isf(double q, double lambda);

/* Internal to the estimator's numerics (mixture.c brackets its percentile
 * with it): for the small-side probability t in (0, 0.5] of the cdf
 * (upper == 0) or of the sf (upper == 1), sets *z and *uc such that for
 * every lambda, sqrt of the quantile lies in
 * [max(sqrt(lambda) + *z, *uc), sqrt(lambda) + *uc] (to ~1e-15 relative). */
void cv__ncx2_sqrt_quantile_bounds(double t, int upper, double *z, double *uc);

#endif
