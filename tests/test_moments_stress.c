/* test_moments_stress.c: the numerical stability of the moment buffers
 * (proto/cv_moments.h) at the counts and values a long job reaches.
 *
 *  - A constant pixel over 1e9 samples (1e7 real Welford adds, then merges
 *    of equal buffers up to 1e9 counts): the mean is the constant to the
 *    bit and M2 exactly 0, never negative, after every step.
 *  - 1e6 one-sample buffers merged in order and in a random order, against
 *    a long-double two-pass reference, within the bound below.
 *  - Properties on thousands of random sample sets (fixed-seed PRNG):
 *    merge == sequential adds, (a+b)+c == a+(b+c) within the same bound,
 *    counts and rejected counts exact, M2 >= 0 always.
 *
 * The bound (README.md, Tests). With u = 2^-53 the unit roundoff, Chan,
 * Golub and LeVeque (1983) bound the relative error of M2 computed by an
 * updating algorithm (Welford's add, and a merge of one-sample buffers is
 * exactly that update) by about n u kappa, where kappa = sqrt(1 + n
 * mean^2 / M2) is the condition number of the data; a pairwise merge of
 * arbitrary pieces is a tree of such updates, never worse. The mean of n
 * updates drifts by at most n u max|x| to first order. We allow twice
 * that: |M2 - ref| <= 2 n u kappa M2_ref and |mean - ref| <= 2 n u
 * max|x|. These are worst-case bounds, far from the typical (random-walk)
 * error; the test prints how much of the bound it used, so a regression
 * shows long before it fails. */
#include "cv_film.h"
#include "cv_moments.h"
#include "cv_test.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define U_ROUND (DBL_EPSILON / 2.0)
#define NCH (3 + CV_FEATURE_COUNT)

/* splitmix64: a fixed seed gives the same cases on every run. */
static uint64_t rng_state = 20261220;
static uint64_t next_u64(void) {
  uint64_t z = (rng_state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
static double uniform(void) { return (double)(next_u64() >> 11) * 0x1p-53; }
static size_t below(size_t n) { return (size_t)(next_u64() % n); }

/* Channel k of a pixel: colour 0..2, then the features. */
static double mean_of(const cv_pixel_moments *p, int k) {
  return k < 3 ? p->mean[k] : p->feature_mean[k - 3];
}
static double m2_of(const cv_pixel_moments *p, int k) {
  return k < 3 ? p->m2[k] : p->feature_m2[k - 3];
}

static void add_all(cv_pixel_moments *p, double x[NCH]) { (void)cv_pixel_add_sample(p, x, x + 3); }

/* ---- a constant pixel over 1e9 samples ---- */

static void expect_constant(const cv_pixel_moments *p, const double v[NCH], uint32_t n,
                            const char *when) {
  if (p->n != n) CV_FAIL("%s: n %u, expected %u", when, p->n, n);
  for (int k = 0; k < NCH; k++) {
    if (mean_of(p, k) != v[k])
      CV_FAIL("%s: channel %d mean %.17g, expected exactly %.17g", when, k, mean_of(p, k), v[k]);
    if (m2_of(p, k) != 0.0)
      CV_FAIL("%s: channel %d M2 %.17g, expected exactly 0", when, k, m2_of(p, k));
  }
}

static void test_constant_billion(void) {
  /* Values whose decimal forms are not binary fractions, one with a large
   * offset, one tiny, one negative: none may drift. */
  const double v[NCH] = {0.1, 1e6 + 0.1, 3e-7, -12345.678, 0.7, 0.7, 1.0 / 3.0, 0.0, 1.0, 42.125};
  cv_pixel_moments p;
  memset(&p, 0, sizeof p);
  double x[NCH];
  const uint32_t adds = 10000000;
  for (uint32_t i = 1; i <= adds; i++) {
    memcpy(x, v, sizeof x);
    add_all(&p, x);
    /* Checking every add would cost more than the adds; powers of two and
     * the end see any drift, which only grows. */
    if ((i & (i - 1)) == 0) expect_constant(&p, v, i, "Welford adds");
  }
  expect_constant(&p, v, adds, "1e7 Welford adds");
  ASSERT_TRUE(cv_pixel_variance_of_mean(&p, 0) == 0.0);

  /* 1e9 = 1e7 x 100: merge doublings of the 1e7 buffer by the binary digits
   * of 100 (equal buffers, then unequal ones), and separately 99 merges of
   * the 1e7 buffer into a growing one (the farm's pattern: a frame takes
   * unit after unit). */
  cv_pixel_moments power = p, total;
  memset(&total, 0, sizeof total);
  uint32_t n_power = adds, n_total = 0;
  for (unsigned bits = 100; bits; bits >>= 1) {
    if (bits & 1) {
      cv_pixel_merge(&total, &power);
      n_total += n_power;
      expect_constant(&total, v, n_total, "merge of doublings");
    }
    cv_pixel_moments copy = power;
    if (bits > 1) {
      cv_pixel_merge(&power, &copy);
      n_power *= 2;
      expect_constant(&power, v, n_power, "doubling");
    }
  }
  expect_constant(&total, v, 1000000000u, "1e9 by doublings");
  cv_pixel_moments grow = p;
  for (int k = 1; k < 100; k++) {
    cv_pixel_merge(&grow, &p);
    expect_constant(&grow, v, adds * (uint32_t)(k + 1), "growing merge");
  }
  expect_constant(&grow, v, 1000000000u, "1e9 by growing merges");

  /* What the estimator reads: a variance of exactly 0, not a tiny negative
   * that a float film would carry on. */
  cv_moments m;
  ASSERT_OK(cv_moments_init(&m, 0, 0, 1, 1));
  m.pixels[0] = total;
  cv_film f;
  ASSERT_OK(cv_film_from_moments(&f, &m, NULL));
  for (int c = 0; c < 3; c++) {
    ASSERT_TRUE(f.variance[c] == 0.0f);
    ASSERT_TRUE(f.color[c] == (float)v[c]);
  }
  ASSERT_EQ(f.spp[0], 1000000000u);
  cv_film_free(&f);
  cv_moments_free(&m);
}

/* ---- 1e6 unit merges against a long-double two-pass reference ---- */

typedef struct reference {
  long double mean, m2;
  double max_abs;
} reference;

static reference two_pass(const double *x, size_t n) {
  reference r = {0, 0, 0};
  for (size_t i = 0; i < n; i++) {
    r.mean += x[i];
    if (fabs(x[i]) > r.max_abs) r.max_abs = fabs(x[i]);
  }
  r.mean /= (long double)n;
  for (size_t i = 0; i < n; i++) r.m2 += (x[i] - r.mean) * (x[i] - r.mean);
  return r;
}

/* The bound of the file comment; returns the share of it used (<= 1). */
static double check_bound(const char *what, double n, double mean, double m2, const reference *r) {
  double kappa = sqrt(1.0 + (double)(n * r->mean * r->mean / r->m2));
  double m2_bound = 2.0 * n * U_ROUND * kappa * (double)r->m2;
  double mean_bound = 2.0 * n * U_ROUND * r->max_abs;
  double m2_err = fabs((double)(m2 - r->m2)), mean_err = fabs((double)(mean - r->mean));
  if (!(m2 >= 0.0)) CV_FAIL("%s: negative M2 %.17g", what, m2);
  if (!(m2_err <= m2_bound))
    CV_FAIL("%s: M2 %.17g vs reference %.17Lg: error %.3g over the bound %.3g (kappa %.3g)", what,
            m2, r->m2, m2_err, m2_bound, kappa);
  if (!(mean_err <= mean_bound))
    CV_FAIL("%s: mean %.17g vs reference %.17Lg: error %.3g over the bound %.3g", what, mean,
            r->mean, mean_err, mean_bound);
  double used = m2_err / m2_bound;
  return mean_err / mean_bound > used ? mean_err / mean_bound : used;
}

static void test_unit_merges(void) {
  enum { N = 1000000 };
  double *x = malloc(N * sizeof *x);
  uint32_t *order = malloc(N * sizeof *order);
  ASSERT_TRUE(x && order);
  /* Three kinds of pixel: plain noise, noise on a large offset (kappa
   * ~3.5e3) and a heavy tail of rare bright samples. */
  for (int kind = 0; kind < 3; kind++) {
    for (size_t i = 0; i < N; i++) {
      double u = uniform();
      x[i] = kind == 0 ? u : kind == 1 ? 1e3 + u : (u < 1e-3 ? 1e4 * uniform() : 0.01 * u);
      order[i] = (uint32_t)i;
    }
    for (size_t i = N - 1; i > 0; i--) {
      size_t j = below(i + 1);
      uint32_t t = order[i];
      order[i] = order[j];
      order[j] = t;
    }
    reference r = two_pass(x, N);
    cv_pixel_moments in_order, shuffled;
    memset(&in_order, 0, sizeof in_order);
    memset(&shuffled, 0, sizeof shuffled);
    double zero[CV_FEATURE_COUNT] = {0};
    for (size_t i = 0; i < N; i++) {
      cv_pixel_moments a, b;
      memset(&a, 0, sizeof a);
      memset(&b, 0, sizeof b);
      double ra[3] = {x[i], x[i], x[i]}, rb[3] = {x[order[i]], x[order[i]], x[order[i]]};
      ASSERT_EQ(cv_pixel_add_sample(&a, ra, zero), 1);
      ASSERT_EQ(cv_pixel_add_sample(&b, rb, zero), 1);
      cv_pixel_merge(&in_order, &a);
      cv_pixel_merge(&shuffled, &b);
      if (!(in_order.m2[0] >= 0.0 && shuffled.m2[0] >= 0.0))
        CV_FAIL("kind %d: negative M2 after %zu merges", kind, i + 1);
    }
    ASSERT_EQ(in_order.n, N);
    ASSERT_EQ(shuffled.n, N);
    char what[64];
    snprintf(what, sizeof what, "kind %d in order", kind);
    double used = check_bound(what, N, in_order.mean[0], in_order.m2[0], &r);
    snprintf(what, sizeof what, "kind %d shuffled", kind);
    double used2 = check_bound(what, N, shuffled.mean[0], shuffled.m2[0], &r);
    /* Two results within the bound of the truth are within twice it of each
     * other; asserted separately so a failure says which order drifted. */
    double kappa = sqrt(1.0 + (double)(N * r.mean * r.mean / r.m2));
    ASSERT_TRUE(fabs(in_order.m2[0] - shuffled.m2[0]) <= 4.0 * N * U_ROUND * kappa * (double)r.m2);
    printf(
        "1e6 unit merges, kind %d: kappa %.3g, %.2g / %.2g of the bound used (in order / "
        "shuffled)\n",
        kind, kappa, used, used2);
  }
  free(x);
  free(order);
}

/* ---- properties on random sample sets ---- */

/* One random sample set: a scale over 16 decades, an offset up to 1e4
 * times the scale (ill-conditioned), sometimes all equal, sometimes with
 * NaN or Inf samples that must be rejected. */
static size_t random_set(double (*x)[NCH], int *finite, size_t max) {
  size_t n = 1 + below(max);
  double scale = pow(10.0, -8.0 + 16.0 * uniform());
  double offset = below(2) ? 0.0 : scale * pow(10.0, 4.0 * uniform()) * (below(2) ? 1 : -1);
  int constant = below(8) == 0;
  for (size_t i = 0; i < n; i++) {
    for (int k = 0; k < NCH; k++)
      x[i][k] = constant ? offset + scale : offset + scale * (uniform() - 0.25) * (1.0 + k);
    finite[i] = 1;
    if (below(20) == 0) {
      x[i][below(NCH)] = below(2) ? NAN : (below(2) ? INFINITY : -INFINITY);
      finite[i] = 0;
    }
  }
  return n;
}

static void test_properties(void) {
  enum { CASES = 5000, MAX_N = 96 };
  static double x[MAX_N][NCH];
  static int finite[MAX_N], group[MAX_N];
  double worst = 0.0;
  for (int t = 0; t < CASES; t++) {
    size_t n = random_set(x, finite, MAX_N);
    cv_pixel_moments seq, part[3];
    memset(&seq, 0, sizeof seq);
    memset(part, 0, sizeof part);
    uint32_t accepted = 0, rejected = 0;
    for (size_t i = 0; i < n; i++) {
      group[i] = (int)below(3);
      int ok = cv_pixel_add_sample(&seq, x[i], x[i] + 3);
      ASSERT_EQ(ok, finite[i]);
      (void)cv_pixel_add_sample(&part[group[i]], x[i], x[i] + 3);
      accepted += (uint32_t)finite[i];
      rejected += (uint32_t)!finite[i];
    }
    cv_pixel_moments left = part[0], bc;
    cv_pixel_merge(&left, &part[1]);
    cv_pixel_merge(&left, &part[2]); /* (a+b)+c */
    bc = part[1];
    cv_pixel_merge(&bc, &part[2]);
    cv_pixel_moments assoc = part[0];
    cv_pixel_merge(&assoc, &bc); /* a+(b+c) */
    const cv_pixel_moments *all[] = {&seq, &left, &assoc};
    for (int r = 0; r < 3; r++) {
      if (all[r]->n != accepted || all[r]->rejected != rejected)
        CV_FAIL("case %d (%d): n %u rejected %u, expected %u and %u", t, r, all[r]->n,
                all[r]->rejected, accepted, rejected);
    }
    if (!accepted) continue;
    static double col[MAX_N];
    for (int k = 0; k < NCH; k++) {
      size_t m = 0;
      for (size_t i = 0; i < n; i++)
        if (finite[i]) col[m++] = x[i][k];
      reference ref = two_pass(col, m);
      for (int r = 0; r < 3; r++) {
        char what[96];
        snprintf(what, sizeof what, "case %d channel %d (%s, n %zu)", t, k,
                 r == 0   ? "sequential"
                 : r == 1 ? "(a+b)+c"
                          : "a+(b+c)",
                 m);
        if (ref.m2 == 0.0L) {
          /* All equal: every order must give 0 and the value, exactly. */
          if (m2_of(all[r], k) != 0.0 || mean_of(all[r], k) != col[0])
            CV_FAIL("%s: constant data gave mean %.17g M2 %.17g", what, mean_of(all[r], k),
                    m2_of(all[r], k));
          continue;
        }
        double used = check_bound(what, (double)m, mean_of(all[r], k), m2_of(all[r], k), &ref);
        if (used > worst) worst = used;
        /* And directly: the merges against the sequential adds, each
         * within the bound of the truth, so within twice it of each other. */
        double kappa = sqrt(1.0 + (double)(m * ref.mean * ref.mean / ref.m2));
        if (r > 0 && !(fabs(m2_of(all[r], k) - m2_of(&seq, k)) <=
                       4.0 * (double)m * U_ROUND * kappa * (double)ref.m2))
          CV_FAIL("%s: M2 %.17g vs sequential %.17g", what, m2_of(all[r], k), m2_of(&seq, k));
      }
    }
  }
  printf("properties: %d random sets, at most %.2g of the bound used\n", CASES, worst);
}

int main(void) {
  test_constant_billion();
  test_unit_merges();
  test_properties();
  printf("moments stress: ok\n");
  return 0;
}
