/* test_ncx2.c: the error estimator's numerics. chi'^2_1 cdf, sf and
 * quantiles against 60-digit references (tests/data/ncx2/, written by
 * tests/gen_ncx2_table.py), edge cases, monotonicity, round trips and the
 * density's integral; the binned mixture against exact answers and a
 * brute-force unbinned reference. Prints the accuracy reached per region and
 * the mixture's build and percentile times (never asserted). */
#include "cv_mixture.h"
#include "cv_monotonic.h"
#include "cv_ncx2.h"
#include "cv_test.h"
#include "test_util.h"

#include <float.h>
#include <string.h>
#include <time.h>

/* Small side: relative error bound where the reference is >= 1e-300; large
 * side (cdf or sf >= 0.5): absolute bound. */
#define SMALL_REL_TOL 1e-12
#define LARGE_ABS_TOL 1e-15
#define QUANTILE_REL_TOL 1e-12 /* the brief asks 1e-9; ~3e-15 is reached */

static double rel_err(double got, double want) {
  if (got == want) return 0;
  return fabs(got - want) / fabs(want);
}

static double lcg_uniform(unsigned long long *state) {
  *state = *state * 6364136223846793005ull + 1442695040888963407ull;
  return (double)(*state >> 11) * 0x1p-53;
}

/* Parses the next whitespace-separated number of a table line; strtod turns
 * references below the double range into 0 (or a subnormal), which the
 * checks treat as "underflows". */
static double next_number(char **s, const char *what, int line) {
  char *end;
  double v = strtod(*s, &end);
  if (end == *s) CV_FAIL("table line %d: missing %s", line, what);
  *s = end;
  return v;
}

/* Which formula of ncx2.c serves (x, lambda): the regions of the report. */
enum { REGION_QUADRATURE, REGION_BELOW_CENTRE, REGION_ABOVE_CENTRE, REGION_COUNT };
static const char *const region_name[REGION_COUNT] = {
    "quadrature (sqrt x < 1, 2 sqrt(x lambda) < 1)",
    "erfc difference (x < lambda)",
    "erf sum (x >= lambda)",
};

static int region_of(double x, double lambda) {
  double u = sqrt(x), a = sqrt(lambda);
  if (u < 1 && 2 * u * a < 1) return REGION_QUADRATURE;
  return x < lambda ? REGION_BELOW_CENTRE : REGION_ABOVE_CENTRE;
}

static void check_one_value(const char *name, double got, double want, double lambda, double x,
                            int line, double *worst_rel, double *worst_abs) {
  if (want >= 0.5) {
    double e = fabs(got - want);
    if (e > *worst_abs) *worst_abs = e;
    if (!(e <= LARGE_ABS_TOL))
      CV_FAIL("line %d: %s(%.17g, %.17g) = %.17g, want %.17g (abs err %.3g)", line, name, x, lambda,
              got, want, e);
  } else if (want >= 1e-300) {
    double e = rel_err(got, want);
    if (e > *worst_rel) *worst_rel = e;
    if (!(e <= SMALL_REL_TOL))
      CV_FAIL("line %d: %s(%.17g, %.17g) = %.17g, want %.17g (rel err %.3g)", line, name, x, lambda,
              got, want, e);
  } else if (!(got >= 0 && got <= 2e-300)) {
    CV_FAIL("line %d: %s(%.17g, %.17g) = %.17g, want %.3g (below 1e-300)", line, name, x, lambda,
            got, want);
  }
}

static void test_cdf_table(void) {
  char path[4096];
  size_t n;
  char *text = (char *)cv_test_read_file(cv_test_data_path(path, sizeof path, "ncx2/cdf.txt"), &n);
  double worst_rel[REGION_COUNT][2] = {{0}}, worst_abs = 0;
  int rows = 0, line = 0, small_checked = 0;
  for (char *s = text; *s;) {
    char *eol = strchr(s, '\n');
    if (eol) *eol = '\0';
    line++;
    if (*s && *s != '#') {
      double lambda = next_number(&s, "lambda", line), x = next_number(&s, "x", line);
      double cdf = next_number(&s, "cdf", line), sf = next_number(&s, "sf", line);
      int r = region_of(x, lambda);
      check_one_value("cdf", cv_ncx2_cdf(x, lambda), cdf, lambda, x, line, &worst_rel[r][0],
                      &worst_abs);
      check_one_value("sf", cv_ncx2_sf(x, lambda), sf, lambda, x, line, &worst_rel[r][1],
                      &worst_abs);
      small_checked += (cdf < 0.5 && cdf >= 1e-300) + (sf < 0.5 && sf >= 1e-300);
      rows++;
    }
    if (!eol) break;
    s = eol + 1;
  }
  free(text);
  ASSERT_TRUE(rows >= 700);
  ASSERT_TRUE(small_checked >= 500);
  printf("cdf/sf table: %d rows, %d small-side values checked\n", rows, small_checked);
  for (int r = 0; r < REGION_COUNT; r++)
    printf("  %-46s worst rel: cdf %.2e, sf %.2e\n", region_name[r], worst_rel[r][0],
           worst_rel[r][1]);
  printf("  large side worst abs: %.2e\n", worst_abs);
}

static void test_quantile_table(void) {
  char path[4096];
  size_t n;
  char *text =
      (char *)cv_test_read_file(cv_test_data_path(path, sizeof path, "ncx2/quantile.txt"), &n);
  double worst = 0;
  int rows = 0, line = 0;
  for (char *s = text; *s;) {
    char *eol = strchr(s, '\n');
    if (eol) *eol = '\0';
    line++;
    if (*s && *s != '#') {
      double lambda = next_number(&s, "lambda", line), p = next_number(&s, "p", line);
      double want = next_number(&s, "x", line);
      double got = cv_ncx2_quantile(p, lambda), e;
      if (want < 1e-300) { /* the root underflows */
        e = 0;
        if (!(got >= 0 && got < 1e-300)) CV_FAIL("line %d: quantile %.17g", line, got);
      } else {
        e = rel_err(got, want);
      }
      if (e > worst) worst = e;
      if (!(e <= QUANTILE_REL_TOL))
        CV_FAIL("line %d: quantile(%.17g, %.17g) = %.17g, want %.17g (rel err %.3g)", line, p,
                lambda, got, want, e);
      /* the inverse survival function is the same solve from the upper side */
      if (p > 0.5) ASSERT_NEAR(cv_ncx2_isf(1 - p, lambda), got, 0);
      rows++;
    }
    if (!eol) break;
    s = eol + 1;
  }
  free(text);
  ASSERT_TRUE(rows >= 90);
  printf("quantile table: %d rows, worst rel %.2e\n", rows, worst);
}

static void test_edge_cases(void) {
  /* lambda = 0 is the central chi^2_1: cdf = erf(sqrt(x/2)) */
  for (double x = 1e-6; x < 100; x *= 3.7) {
    ASSERT_TRUE(rel_err(cv_ncx2_cdf(x, 0), erf(sqrt(0.5 * x))) <= 1e-14);
    ASSERT_TRUE(rel_err(cv_ncx2_sf(x, 0), erfc(sqrt(0.5 * x))) <= 1e-14);
  }
  double lambdas[] = {0, 1e-3, 1, 1e4, 1e10};
  for (int i = 0; i < 5; i++) {
    double l = lambdas[i];
    ASSERT_TRUE(cv_ncx2_cdf(0, l) == 0 && cv_ncx2_sf(0, l) == 1);
    ASSERT_TRUE(cv_ncx2_cdf(-1, l) == 0 && cv_ncx2_sf(-1, l) == 1 && cv_ncx2_pdf(-1, l) == 0);
    ASSERT_TRUE(cv_ncx2_cdf(-INFINITY, l) == 0);
    ASSERT_TRUE(cv_ncx2_cdf(INFINITY, l) == 1 && cv_ncx2_sf(INFINITY, l) == 0);
    ASSERT_TRUE(cv_ncx2_pdf(INFINITY, l) == 0);
    ASSERT_TRUE(cv_ncx2_pdf(0, l) == INFINITY);
    ASSERT_TRUE(isnan(cv_ncx2_cdf(NAN, l)) && isnan(cv_ncx2_sf(NAN, l)));
    ASSERT_TRUE(isnan(cv_ncx2_pdf(NAN, l)));
    ASSERT_TRUE(cv_ncx2_quantile(0, l) == 0 && cv_ncx2_quantile(1, l) == INFINITY);
    ASSERT_TRUE(cv_ncx2_isf(1, l) == 0 && cv_ncx2_isf(0, l) == INFINITY);
    ASSERT_TRUE(isnan(cv_ncx2_quantile(NAN, l)) && isnan(cv_ncx2_quantile(-0.1, l)));
    ASSERT_TRUE(isnan(cv_ncx2_quantile(1.5, l)) && isnan(cv_ncx2_isf(-1e-300, l)));
  }
  /* NaN and negative lambda (outside the family) give NaN everywhere */
  double bad[] = {NAN, -1e-300, -1};
  for (int i = 0; i < 3; i++) {
    ASSERT_TRUE(isnan(cv_ncx2_cdf(1, bad[i])) && isnan(cv_ncx2_sf(1, bad[i])));
    ASSERT_TRUE(isnan(cv_ncx2_pdf(1, bad[i])) && isnan(cv_ncx2_quantile(0.5, bad[i])));
    ASSERT_TRUE(isnan(cv_ncx2_isf(0.5, bad[i])) && isnan(cv_ncx2_cdf(0, bad[i])));
  }
  /* lambda = +inf: all mass at infinity */
  ASSERT_TRUE(cv_ncx2_cdf(1e300, INFINITY) == 0 && cv_ncx2_sf(1e300, INFINITY) == 1);
  ASSERT_TRUE(cv_ncx2_quantile(1e-9, INFINITY) == INFINITY);
  ASSERT_TRUE(cv_ncx2_quantile(0, INFINITY) == 0);
  /* a root below the double range is 0, not a hang or NaN */
  ASSERT_TRUE(cv_ncx2_quantile(1e-300, 0) == 0);
  ASSERT_TRUE(cv_ncx2_quantile(1e-300, 1) < 1e-300);
  /* subnormal x: the quadrature sees only sqrt(x) */
  ASSERT_TRUE(rel_err(cv_ncx2_cdf(DBL_TRUE_MIN, 0), sqrt(DBL_TRUE_MIN) * 0.79788456080286536) <=
              1e-14);
  /* lambda = 1e10, the top of the documented range: Phi(-u - a) underflows,
   * so the median solves Phi(u - a) = 1/2 and is lambda itself */
  double med = cv_ncx2_quantile(0.5, 1e10);
  ASSERT_TRUE(rel_err(med, 1e10) <= 1e-15);
  ASSERT_TRUE(fabs(cv_ncx2_cdf(med, 1e10) - 0.5) <= 1e-10);
}

/* cdf non-decreasing and sf non-increasing over a dense grid, cdf + sf = 1,
 * across both switches of ncx2.c (sqrt x = 1, 2 sqrt(x lambda) = 1). */
static void test_monotone(void) {
  double lambdas[] = {0, 1e-6, 1e-3, 0.1, 0.24, 1, 3, 10, 100, 1e4, 1e6, 1e8, 1e10};
  long checked = 0;
  for (int i = 0; i < 13; i++) {
    double l = lambdas[i], a = sqrt(l);
    double xs[6000];
    int n = 0;
    for (int k = 0; k < 3400; k++) xs[n++] = (1 + l) * pow(10, -30 + k * 0.01); /* 1e-30..1e4 */
    for (int k = -1000; k <= 1000; k++) { /* the bulk in u, sd 1 */
      double u = a + 0.04 * k;
      if (u > 0) xs[n++] = u * u;
    }
    for (int k = -100; k <= 100; k++) xs[n++] = 1 + k * 1e-12;
    if (l > 0)
      for (int k = -100; k <= 100; k++) xs[n++] = (1 + k * 1e-9) / (4 * l);
    /* insertion sort is fine for a few thousand nearly sorted points */
    for (int p = 1; p < n; p++) {
      double v = xs[p];
      int q = p - 1;
      while (q >= 0 && xs[q] > v) xs[q + 1] = xs[q], q--;
      xs[q + 1] = v;
    }
    double prev_c = 0, prev_s = 1;
    for (int k = 0; k < n; k++) {
      double c = cv_ncx2_cdf(xs[k], l), s = cv_ncx2_sf(xs[k], l);
      if (!(c >= prev_c && s <= prev_s))
        CV_FAIL("not monotone at lambda %g, x %.17g: cdf %.17g after %.17g, sf %.17g after %.17g",
                l, xs[k], c, prev_c, s, prev_s);
      if (!(fabs(c + s - 1) <= 1e-15))
        CV_FAIL("cdf + sf = 1 %+.3g at lambda %g, x %.17g", c + s - 1, l, xs[k]);
      prev_c = c;
      prev_s = s;
      checked++;
    }
  }
  printf("monotone: %ld points\n", checked);
}

/* quantile(cdf(x)) = x on the small side, up to the conditioning of x given
 * the probability: G / (x pdf) is 2 near 0, small in the tails. */
static void test_round_trip(void) {
  double lambdas[] = {0, 1e-6, 1e-3, 0.1, 1, 3, 10, 100, 1e4, 1e6, 1e8, 1e10};
  double worst = 0;
  for (int i = 0; i < 12; i++) {
    double l = lambdas[i], a = sqrt(l);
    for (int k = -60; k <= 60; k++) {
      double x = k < -20 ? (1 + l) * pow(10, k / 4.0) : (a + k * 0.25) * (a + k * 0.25);
      if (!(x > 0)) continue;
      double c = cv_ncx2_cdf(x, l), s = cv_ncx2_sf(x, l);
      double g = fmin(c, s);
      if (g < 1e-290) continue;
      double back = c < s ? cv_ncx2_quantile(c, l) : cv_ncx2_isf(s, l);
      double cond = g / (x * cv_ncx2_pdf(x, l));
      double e = rel_err(back, x);
      if (e / fmax(cond, 1) > worst) worst = e / fmax(cond, 1);
      if (!(e <= 1e-13 * fmax(cond, 1)))
        CV_FAIL("round trip at lambda %g, x %.17g: %.17g (rel err %.3g, cond %.3g)", l, x, back, e,
                cond);
    }
  }
  printf("round trip: worst rel err / max(1, cond) %.2e\n", worst);
}

/* isf keeps the digits of a tiny q that quantile(1 - q) cannot see: sf at
 * isf(q) is q (sf itself is checked against the table above). */
static void test_isf_tiny(void) {
  double lambdas[] = {0, 1e-3, 1, 100, 1e4, 1e8, 1e10};
  double qs[] = {1e-300, 1e-200, 1e-100, 1e-30, 1e-17};
  for (int i = 0; i < 7; i++) {
    for (int k = 0; k < 5; k++) {
      double x = cv_ncx2_isf(qs[k], lambdas[i]);
      double e = rel_err(cv_ncx2_sf(x, lambdas[i]), qs[k]);
      /* rounding x alone moves sf by ulp * x pdf / sf (2e5 ulp for 1e8) */
      double cond = x * cv_ncx2_pdf(x, lambdas[i]) / qs[k];
      if (!(e <= 1e-13 + 4e-16 * cond))
        CV_FAIL("sf(isf(%g, %g)) off by %.3g (x %.17g, cond %.3g)", qs[k], lambdas[i], e, x, cond);
      ASSERT_TRUE(x > cv_ncx2_quantile(1 - 1e-16, lambdas[i]));
    }
  }
}

/* The density integrates to 1: in u = sqrt x the integrand pdf(u^2) 2u =
 * phi(u - a) + phi(u + a) is smooth and even, so the midpoint rule from 0 is
 * spectrally accurate; and it is the cdf's derivative. */
static void test_pdf(void) {
  double lambdas[] = {0, 1e-3, 1, 10, 1e4, 1e8};
  for (int i = 0; i < 6; i++) {
    double l = lambdas[i], a = sqrt(l), h = 0.005;
    double u0 = fmax(0, a - 40), sum = 0;
    int steps = (int)((a + 40 - u0) / h);
    for (int k = 0; k < steps; k++) {
      double u = u0 + (k + 0.5) * h;
      sum += cv_ncx2_pdf(u * u, l) * 2 * u * h;
    }
    if (!(fabs(sum - 1) <= 1e-12)) CV_FAIL("pdf integral at lambda %g: %.17g", l, sum);
    for (double t = -3; t <= 3; t += 1.5) {
      double u = fabs(a + t) + 0.3, x = u * u, dx = 2e-4 * u; /* du = 1e-4 */
      double num = (cv_ncx2_cdf(x + dx, l) - cv_ncx2_cdf(x - dx, l)) / (2 * dx);
      ASSERT_TRUE(rel_err(cv_ncx2_pdf(x, l), num) <= 1e-6);
    }
  }
}

/* --- the mixture --- */

static cv_mixture *make_mixture(const double *s2, const double *lambda, size_t n) {
  cv_mixture *m = NULL;
  cv_error err;
  cv_error_clear(&err);
  int rc = cv_mixture_new(s2, lambda, n, &m, &err);
  if (rc) CV_FAIL("cv_mixture_new failed (%d): %s", rc, err.message);
  ASSERT_TRUE(m != NULL);
  return m;
}

/* The unbinned mixture quantile by bisection in log x to 1e-10. */
static double brute_quantile(const double *s2, const double *lambda, size_t n, double p) {
  double lo = INFINITY, hi = 0;
  for (size_t i = 0; i < n; i++) {
    if (s2[i] == 0) continue;
    double q = s2[i] * cv_ncx2_quantile(p, lambda[i]);
    lo = fmin(lo, q);
    hi = fmax(hi, q);
  }
  double ylo = log(lo) - 1e-6, yhi = log(hi) + 1e-6;
  while (yhi - ylo > 1e-10) {
    double y = 0.5 * (ylo + yhi), x = exp(y), below = 0;
    for (size_t i = 0; i < n; i++) below += s2[i] == 0 ? 1 : cv_ncx2_cdf(x / s2[i], lambda[i]);
    if (below >= p * (double)n) {
      yhi = y;
    } else {
      ylo = y;
    }
  }
  return exp(0.5 * (ylo + yhi));
}

static void test_mixture_mean(void) {
  enum { N = 5000 };
  static double s2[N], lambda[N];
  unsigned long long rng = 7;
  long double exact = 0;
  for (int i = 0; i < N; i++) {
    s2[i] = i % 10 == 0 ? 0 : pow(10, -8 + 10 * lcg_uniform(&rng));
    lambda[i] = i % 7 == 0 ? 0 : expm1(12 * lcg_uniform(&rng));
    exact += (long double)s2[i] * (1 + (long double)lambda[i]);
  }
  cv_mixture *m = make_mixture(s2, lambda, N);
  ASSERT_TRUE(rel_err(cv_mixture_mean(m), (double)(exact / N)) <= 1e-14);
  ASSERT_TRUE(cv_mixture_bins(m) > 100 && cv_mixture_bins(m) < N);
  cv_mixture_free(m);
}

static void test_mixture_single_value(void) {
  enum { N = 1000 };
  static double s2[N], lambda[N];
  for (int i = 0; i < N; i++) s2[i] = 0.37, lambda[i] = 2.5;
  cv_mixture *m = make_mixture(s2, lambda, N);
  ASSERT_EQ(cv_mixture_bins(m), 1);
  ASSERT_TRUE(rel_err(cv_mixture_mean(m), 0.37 * 3.5) <= 1e-15);
  double ps[] = {1e-9, 1e-3, 0.05, 0.5, 0.9, 0.99, 1 - 1e-9};
  for (int i = 0; i < 7; i++) {
    double want = 0.37 * cv_ncx2_quantile(ps[i], 2.5);
    double got = cv_mixture_quantile(m, ps[i]);
    if (!(rel_err(got, want) <= 1e-5))
      CV_FAIL("single-value mixture p %g: %.17g vs %.17g", ps[i], got, want);
    ASSERT_TRUE(fabs(cv_mixture_cdf(m, want) - ps[i]) <= 1e-13);
  }
  cv_mixture_free(m);
}

/* One bright entry among 10^5 faint ones: the top percentile is the bright
 * entry's own distribution, the median stays with the faint ones. */
static void test_mixture_bright_outlier(void) {
  enum { FAINT = 100000, N = FAINT + 1 };
  double *s2 = malloc(N * sizeof *s2), *lambda = malloc(N * sizeof *lambda);
  ASSERT_TRUE(s2 && lambda);
  for (int i = 0; i < FAINT; i++) s2[i] = 1e-6, lambda[i] = 0;
  s2[FAINT] = 1, lambda[FAINT] = 4;
  cv_mixture *m = make_mixture(s2, lambda, N);
  ASSERT_EQ(cv_mixture_bins(m), 2);
  /* above p = 1 - 1/N only the bright entry has mass: 1 - p = 0.5 / N puts
   * the quantile at the bright entry's median */
  double top = cv_mixture_quantile(m, 1 - 0.5 / N);
  ASSERT_TRUE(rel_err(top, cv_ncx2_quantile(0.5, 4)) <= 1e-5);
  double p99999 = cv_mixture_quantile(m, 0.99999);
  double faint_alone = 1e-6 * cv_ncx2_quantile(0.99999, 0);
  printf("bright outlier: p99.999 %.4g (faint entries alone %.4g), p(1-0.5/N) %.4g\n", p99999,
         faint_alone, top);
  ASSERT_TRUE(p99999 > 1.5 * faint_alone);
  double median = cv_mixture_quantile(m, 0.5);
  /* the median shifts by one entry in 10^5 only */
  ASSERT_TRUE(rel_err(median, 1e-6 * cv_ncx2_quantile(0.5, 0)) <= 1e-4);
  ASSERT_TRUE(rel_err(cv_mixture_mean(m), (FAINT * 1e-6 + 5) / N) <= 1e-14);
  cv_mixture_free(m);
  free(s2);
  free(lambda);
}

static void test_mixture_zeros(void) {
  enum { N = 1000 };
  static double s2[N], lambda[N];
  for (int i = 0; i < N; i++) s2[i] = 0, lambda[i] = i % 3;
  cv_mixture *m = make_mixture(s2, lambda, N);
  ASSERT_EQ(cv_mixture_bins(m), 0);
  ASSERT_TRUE(cv_mixture_mean(m) == 0);
  double ps[] = {0, 1e-9, 0.5, 0.99, 1};
  for (int i = 0; i < 5; i++) ASSERT_TRUE(cv_mixture_quantile(m, ps[i]) == 0);
  ASSERT_TRUE(cv_mixture_cdf(m, 0) == 1 && cv_mixture_cdf(m, 1e-300) == 1);
  ASSERT_TRUE(cv_mixture_cdf(m, -1) == 0 && isnan(cv_mixture_cdf(m, NAN)));
  cv_mixture_free(m);

  /* half exact zeros, half central chi^2_1 with scale 2 */
  for (int i = 0; i < N; i++) s2[i] = i % 2 ? 2 : 0, lambda[i] = 0;
  m = make_mixture(s2, lambda, N);
  ASSERT_EQ(cv_mixture_bins(m), 1);
  ASSERT_TRUE(cv_mixture_quantile(m, 0.3) == 0 && cv_mixture_quantile(m, 0.5) == 0);
  ASSERT_TRUE(rel_err(cv_mixture_quantile(m, 0.75), 2 * cv_ncx2_quantile(0.5, 0)) <= 1e-5);
  ASSERT_TRUE(rel_err(cv_mixture_quantile(m, 0.995), 2 * cv_ncx2_quantile(0.99, 0)) <= 1e-5);
  ASSERT_TRUE(cv_mixture_quantile(m, 1) == INFINITY);
  ASSERT_NEAR(cv_mixture_cdf(m, 0), 0.5, 0);
  ASSERT_NEAR(cv_mixture_cdf(m, 3), 0.5 + 0.5 * cv_ncx2_cdf(1.5, 0), 1e-15);
  ASSERT_TRUE(rel_err(cv_mixture_mean(m), 1) <= 1e-15);
  cv_mixture_free(m);
}

/* Binned against the unbinned brute force: 10^4 random entries with s2 over
 * 6 decades and lambda over 0..1e4 (most bins hold one entry), and 10^4
 * entries packed into 20 x 20 bins (25 per bin: the representative's error
 * at its largest). */
static void test_mixture_binned_vs_exact(void) {
  enum { N = 10000 };
  static double s2[N], lambda[N];
  double ps[] = {0.5, 0.9, 0.95, 0.99, 0.01, 0.999};
  for (int dense = 0; dense < 2; dense++) {
    unsigned long long rng = 2024;
    for (int i = 0; i < N; i++) {
      if (dense) {
        s2[i] = exp(0.4 * lcg_uniform(&rng));
        lambda[i] = expm1(0.4 * lcg_uniform(&rng));
      } else {
        s2[i] = pow(10, -3 + 6 * lcg_uniform(&rng));
        double r = lcg_uniform(&rng);
        lambda[i] = r < 0.1 ? 0 : expm1(log1p(1e4) * lcg_uniform(&rng));
      }
    }
    cv_mixture *m = make_mixture(s2, lambda, N);
    printf("binned vs exact (%s, %d entries, %zu bins):", dense ? "25 per bin" : "6 decades", N,
           cv_mixture_bins(m));
    if (dense) ASSERT_TRUE(cv_mixture_bins(m) <= 21 * 21);
    for (int i = 0; i < 6; i++) {
      double want = brute_quantile(s2, lambda, N, ps[i]), got = cv_mixture_quantile(m, ps[i]);
      double e = rel_err(got, want);
      printf(" p%g %.1e", 100 * ps[i], e);
      if (i < 4 && !(e <= 1e-4))
        CV_FAIL("binned p %g: %.17g vs exact %.17g (rel err %.3g)", ps[i], got, want, e);
    }
    printf("\n");
    /* the binned cdf at the exact quantile */
    double x = brute_quantile(s2, lambda, N, 0.9);
    ASSERT_TRUE(fabs(cv_mixture_cdf(m, x) - 0.9) <= 1e-4);
    cv_mixture_free(m);
  }
  /* curve = quantiles; a bad p is reported, the rest still filled */
  cv_mixture *m = make_mixture(s2, lambda, N);
  double bad[] = {0.5, 2, 0.99}, xs[6];
  ASSERT_EQ(cv_mixture_curve(m, bad, 3, xs), CV_EINVAL);
  ASSERT_TRUE(xs[0] == cv_mixture_quantile(m, 0.5) && isnan(xs[1]));
  ASSERT_TRUE(xs[2] == cv_mixture_quantile(m, 0.99));
  ASSERT_OK(cv_mixture_curve(m, ps, 6, xs));
  for (int i = 1; i < 4; i++) ASSERT_TRUE(xs[i] > xs[i - 1]);
  ASSERT_TRUE(xs[4] < xs[0] && xs[5] > xs[3]);
  /* extreme percentiles: finite, ordered, and where the cdf says */
  double extreme[] = {1e-300, 1e-100, 1e-12, 1e-3, 1 - 1e-9, 1 - 1e-15};
  double prev = 0;
  for (int i = 0; i < 6; i++) {
    double x = cv_mixture_quantile(m, extreme[i]);
    if (!(x >= prev && x < INFINITY)) CV_FAIL("mixture quantile(%g) = %.17g", extreme[i], x);
    if (x == 0) { /* allowed only for a root below the double range */
      ASSERT_TRUE(cv_mixture_cdf(m, DBL_TRUE_MIN) >= extreme[i]);
      continue;
    }
    double c = cv_mixture_cdf(m, x);
    /* the cdf near 1 is a sum of values near 1: its 1 - c has ~1e-16 absolute */
    if (extreme[i] < 0.5 ? !(rel_err(c, extreme[i]) <= 1e-4)
                         : !(fabs(c - extreme[i]) <= 1e-2 * (1 - extreme[i]) + 1e-15))
      CV_FAIL("mixture cdf(quantile(%g)) = %.17g", extreme[i], c);
    prev = x;
  }
  cv_mixture_free(m);
}

static void expect_rejected(const double *s2, const double *lambda, size_t n,
                            const char *fragment) {
  cv_mixture *m = (cv_mixture *)&m; /* must be reset to NULL */
  cv_error err;
  cv_error_clear(&err);
  int rc = cv_mixture_new(s2, lambda, n, &m, &err);
  if (rc != CV_EINVAL) CV_FAIL("expected CV_EINVAL for '%s', got %d", fragment, rc);
  ASSERT_TRUE(m == NULL);
  if (!strstr(err.message, fragment))
    CV_FAIL("error message '%s' does not contain '%s'", err.message, fragment);
}

static void test_mixture_rejects(void) {
  double s2[10], lambda[10];
  for (int i = 0; i < 10; i++) s2[i] = 1, lambda[i] = 1;
  s2[7] = -1;
  expect_rejected(s2, lambda, 10, "entry 7: s2");
  s2[7] = NAN;
  expect_rejected(s2, lambda, 10, "entry 7: s2");
  s2[7] = INFINITY;
  expect_rejected(s2, lambda, 10, "entry 7: s2");
  s2[7] = 1;
  lambda[3] = -0.5;
  expect_rejected(s2, lambda, 10, "entry 3: lambda");
  lambda[3] = NAN;
  expect_rejected(s2, lambda, 10, "entry 3: lambda");
  lambda[3] = INFINITY;
  expect_rejected(s2, lambda, 10, "entry 3: lambda");
  lambda[3] = 1;
  expect_rejected(s2, lambda, 0, "count 0");
  expect_rejected(NULL, lambda, 10, "NULL");
}

/* Build time for 10^6 entries and time per percentile, printed only: block-
 * constant lambda (as the kd-tree gives) and, the worst case, every entry
 * with its own random lambda. */
static void time_mixture(void) {
  enum { N = 1000000 };
  double *s2 = malloc(N * sizeof *s2), *lambda = malloc(N * sizeof *lambda);
  ASSERT_TRUE(s2 && lambda);
  for (int scenario = 0; scenario < 2; scenario++) {
    unsigned long long rng = 99;
    double block_lambda = 0;
    for (int i = 0; i < N; i++) {
      if (i % 4096 == 0) block_lambda = expm1(8 * lcg_uniform(&rng));
      double u = lcg_uniform(&rng);
      s2[i] = i % 50 == 0 ? 0 : 1e-4 * exp(3 * sin(i * 1e-3) + u); /* smooth plus noise */
      lambda[i] = scenario == 0 ? block_lambda : expm1(log1p(1e4) * lcg_uniform(&rng));
    }
    double t0 = cv__monotonic_seconds();
    cv_mixture *m = make_mixture(s2, lambda, N);
    double t1 = cv__monotonic_seconds();
    double ps[] = {0.5, 0.9, 0.95, 0.99, 0.999};
    double sink = 0;
    for (int i = 0; i < 5; i++) sink += cv_mixture_quantile(m, ps[i]);
    double t2 = cv__monotonic_seconds();
    ASSERT_TRUE(sink > 0);
    printf("timing (%s lambda): 10^6 entries -> %zu bins, build %.1f ms, %.2f ms per quantile\n",
           scenario == 0 ? "block-constant" : "per-entry random", cv_mixture_bins(m),
           1e3 * (t1 - t0), 1e3 * (t2 - t1) / 5);
    cv_mixture_free(m);
  }
  free(s2);
  free(lambda);
}

int main(void) {
  test_cdf_table();
  test_quantile_table();
  test_edge_cases();
  test_monotone();
  test_round_trip();
  test_isf_tiny();
  test_pdf();
  test_mixture_mean();
  test_mixture_single_value();
  test_mixture_bright_outlier();
  test_mixture_zeros();
  test_mixture_binned_vs_exact();
  test_mixture_rejects();
  time_mixture();
  return 0;
}
