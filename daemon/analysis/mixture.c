/* mixture.c: the image's RelSE distribution as a binned mixture of scaled
 * chi'^2_1 variables (cv_mixture.h), its cdf and its percentiles.
 *
 * Binning: a percentile solve evaluates the mixture cdf several times, and
 * an image has millions of entries but few distinct (s2, lambda) up to 2%:
 * lambda is constant per kd-tree block and s2 varies smoothly. METHOD.md 8
 * measured bins of 0.02 in (ln s2, ln(1 + lambda)) at 3-170x faster for
 * <= 4e-5 error; the representative is the mean of the logs inside the bin,
 * so the first-order error of replacing an entry by it cancels. Random
 * subsampling instead would lose the tails, which are what the stopping
 * criterion asks about.
 *
 * Each cdf evaluation costs one chi'^2_1 cdf per bin, so the solve also
 * keeps a coarse copy of the bins (8x the width on each axis, built from the
 * fine bins): the percentile of the coarse mixture, within ~1e-2 of the
 * answer, seeds the solve on the fine bins, which then needs a handful of
 * evaluations instead of the 20-30 a bracket spanning all the bins' scales
 * takes. */
#include "cv_mixture.h"
#include "cv_ncx2.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#define FINE_PER_UNIT 50.0 /* 1 / fine bin width (0.02) */
#define COARSE_FACTOR 8.0  /* coarse bin width / fine bin width */
#define COARSE_MIN_BINS 256
#define REL_TOL 1e-6
#define COARSE_REL_TOL 1e-3
#define SEED_STEP 0.02 /* first step in ln x away from the coarse answer */
#define EMPTY_KEY UINT64_MAX

typedef struct bin_set {
  size_t count;
  double *s2;     /* representative scale (> 0) */
  double *lambda; /* representative noncentrality */
  double *weight; /* number of entries */
} bin_set;

struct cv_mixture {
  size_t count; /* all entries */
  size_t zeros; /* entries with s2 == 0 */
  double mean;
  bin_set fine, coarse; /* coarse.count == 0: too few fine bins to bother */
  double *storage;      /* the bin sets' arrays */
};

/* Build-time hash table of bins: open addressing, load <= 1/2, the slot
 * from the top bits of a multiplicative hash (the low bits of a product
 * depend only on the low bits of the key, i.e. on one of the two axes). */
typedef struct bin_slot {
  uint64_t key;
  int32_t i, j;             /* bin indices on the ln s2 and ln(1 + lambda) axes */
  double n, sum_ls, sum_ll; /* entries, sums of their ln s2 and ln(1 + lambda) */
} bin_slot;

typedef struct bin_table {
  bin_slot *slot;
  size_t cap, used;
  int bits; /* cap = 2^bits */
} bin_table;

static int table_init(bin_table *t, int bits) {
  t->cap = (size_t)1 << bits;
  t->slot = malloc(t->cap * sizeof *t->slot);
  if (!t->slot) return CV_ENOMEM;
  for (size_t k = 0; k < t->cap; k++) t->slot[k].key = EMPTY_KEY;
  t->used = 0;
  t->bits = bits;
  return CV_OK;
}

static bin_slot *table_find(const bin_table *t, uint64_t key) {
  size_t k = (size_t)((key * 0x9E3779B97F4A7C15ull) >> (64 - t->bits));
  while (t->slot[k].key != EMPTY_KEY && t->slot[k].key != key) k = (k + 1) & (t->cap - 1);
  return &t->slot[k];
}

/* Adds n entries with the given sums of logs to bin (i, j). */
static int table_add(bin_table *t, int32_t i, int32_t j, double n, double sum_ls, double sum_ll) {
  /* j >= 0, so no key equals EMPTY_KEY */
  uint64_t key = (uint64_t)(uint32_t)i << 32 | (uint32_t)j;
  bin_slot *b = table_find(t, key);
  if (b->key == EMPTY_KEY) {
    if (2 * (t->used + 1) > t->cap) {
      bin_table bigger;
      if (table_init(&bigger, t->bits + 1)) return CV_ENOMEM;
      for (size_t k = 0; k < t->cap; k++)
        if (t->slot[k].key != EMPTY_KEY) *table_find(&bigger, t->slot[k].key) = t->slot[k];
      bigger.used = t->used;
      free(t->slot);
      *t = bigger;
      b = table_find(t, key);
    }
    *b = (bin_slot){key, i, j, 0, 0, 0};
    t->used++;
  }
  b->n += n;
  b->sum_ls += sum_ls;
  b->sum_ll += sum_ll;
  return CV_OK;
}

/* Representatives of the table's bins into set (arrays already placed). */
static void table_to_set(const bin_table *t, bin_set *set) {
  size_t k = 0;
  for (size_t s = 0; s < t->cap; s++) {
    const bin_slot *b = &t->slot[s];
    if (b->key == EMPTY_KEY) continue;
    set->s2[k] = exp(b->sum_ls / b->n);
    set->lambda[k] = expm1(b->sum_ll / b->n);
    set->weight[k] = b->n;
    k++;
  }
  set->count = k;
}

static int bad_value(double v) { return !(v >= 0 && v < INFINITY); }

/* Bins the entries into *fine; counts zeros and sums the exact mean. */
static int bin_entries(const double *s2, const double *lambda, size_t count, bin_table *fine,
                       size_t *zeros, double *mean, cv_error *err) {
  double sum = 0, comp = 0; /* Neumaier: the entries span many decades */
  *zeros = 0;
  for (size_t k = 0; k < count; k++) {
    double s = s2[k], l = lambda[k];
    if (bad_value(s) || bad_value(l))
      return cv_error_set(err, CV_EINVAL, NULL, 0,
                          "mixture entry %zu: %s = %g is not a finite non-negative number", k,
                          bad_value(s) ? "s2" : "lambda", bad_value(s) ? s : l);
    double v = s * (1 + l), next = sum + v;
    comp += fabs(sum) >= fabs(v) ? (sum - next) + v : (v - next) + sum;
    sum = next;
    if (s == 0) {
      ++*zeros;
      continue;
    }
    /* ln s2 in [-745, 710] and ln(1 + lambda) in [0, 710]: indices fit int32 */
    double ls = log(s), ll = log1p(l);
    int32_t i = (int32_t)floor(ls * FINE_PER_UNIT), j = (int32_t)floor(ll * FINE_PER_UNIT);
    if (table_add(fine, i, j, 1, ls, ll))
      return cv_error_set(err, CV_ENOMEM, NULL, 0, "mixture: out of memory");
  }
  *mean = (sum + comp) / (double)count;
  return CV_OK;
}

int cv_mixture_new(const double *s2, const double *lambda, size_t count, cv_mixture **out,
                   cv_error *err) {
  if (!out) return cv_error_set(err, CV_EINVAL, NULL, 0, "mixture: no output pointer");
  *out = NULL;
  if (count == 0) return cv_error_set(err, CV_EINVAL, NULL, 0, "mixture: no entries (count 0)");
  if (!s2 || !lambda) return cv_error_set(err, CV_EINVAL, NULL, 0, "mixture: s2 or lambda is NULL");
  bin_table fine = {0}, coarse = {0};
  cv_mixture *m = calloc(1, sizeof *m);
  int rc = m ? table_init(&fine, 10) : CV_ENOMEM;
  if (rc == CV_OK) rc = bin_entries(s2, lambda, count, &fine, &m->zeros, &m->mean, err);
  if (rc == CV_OK && fine.used >= COARSE_MIN_BINS) {
    rc = table_init(&coarse, 8);
    for (size_t k = 0; rc == CV_OK && k < fine.cap; k++) {
      const bin_slot *b = &fine.slot[k];
      if (b->key == EMPTY_KEY) continue;
      /* a coarse bin's sums are its fine bins' sums: its representative is
       * the mean of the logs of all its entries */
      rc = table_add(&coarse, (int32_t)floor(b->i / COARSE_FACTOR),
                     (int32_t)floor(b->j / COARSE_FACTOR), b->n, b->sum_ls, b->sum_ll);
    }
  }
  size_t total = fine.used + coarse.used;
  if (rc == CV_OK) {
    m->storage = malloc((3 * total + 1) * sizeof *m->storage);
    if (!m->storage) rc = CV_ENOMEM;
  }
  if (rc == CV_OK) {
    double *p = m->storage;
    m->fine = (bin_set){0, p, p + fine.used, p + 2 * fine.used};
    p += 3 * fine.used;
    m->coarse = (bin_set){0, p, p + coarse.used, p + 2 * coarse.used};
    table_to_set(&fine, &m->fine);
    if (coarse.slot) table_to_set(&coarse, &m->coarse);
    m->count = count;
  }
  free(fine.slot);
  free(coarse.slot);
  if (rc != CV_OK) {
    cv_mixture_free(m);
    if (rc == CV_ENOMEM) cv_error_set(err, CV_ENOMEM, NULL, 0, "mixture: out of memory");
    return rc;
  }
  *out = m;
  return CV_OK;
}

double cv_mixture_mean(const cv_mixture *m) { return m->mean; }

size_t cv_mixture_bins(const cv_mixture *m) { return m->fine.count; }

void cv_mixture_free(cv_mixture *m) {
  if (!m) return;
  free(m->storage);
  free(m);
}

/* Entry-weighted sums over a bin set of the cdf (or sf) at x > 0. */
static double sum_cdf(const bin_set *b, double x) {
  double acc = 0;
  for (size_t k = 0; k < b->count; k++)
    acc += b->weight[k] * cv_ncx2_cdf(x / b->s2[k], b->lambda[k]);
  return acc;
}

static double sum_sf(const bin_set *b, double x) {
  double acc = 0;
  for (size_t k = 0; k < b->count; k++)
    acc += b->weight[k] * cv_ncx2_sf(x / b->s2[k], b->lambda[k]);
  return acc;
}

double cv_mixture_cdf(const cv_mixture *m, double x) {
  if (isnan(x)) return NAN;
  if (x < 0) return 0;
  double below = (double)m->zeros;
  if (x > 0) below += sum_cdf(&m->fine, x);
  return below / (double)m->count;
}

/* The solve is on a residual that increases with y = ln x and whose small
 * side keeps its digits: (nonzero entries below x) - target for p <= 1/2,
 * target - (entries above x) for p > 1/2, in units of entries. A coarse set
 * holds the same entries, so the same target serves both. */
typedef struct target {
  int upper;
  double value;
} target;

static double residual(const bin_set *b, const target *t, double y) {
  double x = exp(y);
  return t->upper ? t->value - sum_sf(b, x) : sum_cdf(b, x) - t->value;
}

/* [*ylo, *yhi] in ln x from the bins' own quantile bounds at the nonzero
 * entries' probability t (cdf side, or sf side if upper): each bin's cdf is
 * at most that probability at the smallest bin's lower bound and at least it
 * at the largest upper bound, so the mixture's is too. */
static void bracket(const bin_set *b, double t, int upper, double *ylo, double *yhi) {
  if (t > 0.5) { /* the bounds want the small side */
    t = 1 - t;
    upper = !upper;
  }
  double z, uc;
  cv__ncx2_sqrt_quantile_bounds(t, upper, &z, &uc);
  double lo = INFINITY, hi = 0;
  for (size_t k = 0; k < b->count; k++) {
    double a = sqrt(b->lambda[k]), ul = fmax(a + z, uc), uh = a + uc;
    lo = fmin(lo, b->s2[k] * ul * ul);
    hi = fmax(hi, b->s2[k] * uh * uh);
  }
  /* the bounds are rounded; a root below the double range is found at
   * DBL_TRUE_MIN, and the caller turns that into 0 */
  *ylo = log(fmax(lo * (1 - 1e-9), DBL_TRUE_MIN));
  *yhi = log(fmin(fmax(hi * (1 + 1e-9), DBL_TRUE_MIN), DBL_MAX));
}

/* Regula falsi in y with the Illinois fix (a stale end's residual is
 * halved), and bisection whenever two steps have not halved the bracket:
 * the cdf is smooth and monotone in ln x, so this needs far fewer
 * evaluations than bisection and never more than about twice as many. A
 * point is kept half a tolerance inside the ends, so that once the estimate
 * is that close the next evaluation closes the bracket. ra <= 0 <= rb. */
static double solve_bracketed(const bin_set *b, const target *t, double ya, double ra, double yb,
                              double rb, double tol) {
  double width1 = INFINITY, width2 = INFINITY;
  int side = 0;
  while (yb - ya > tol && ra < 0 && rb > 0) {
    double width = yb - ya, y;
    if (width > 0.5 * width2) {
      y = 0.5 * (ya + yb);
    } else {
      y = ya - ra * width / (rb - ra);
      y = fmin(fmax(y, ya + 0.5 * tol), yb - 0.5 * tol);
    }
    width2 = width1;
    width1 = width;
    double r = residual(b, t, y);
    if (r == 0) return y;
    if (r < 0) {
      ya = y;
      ra = r;
      if (side < 0) rb *= 0.5;
      side = -1;
    } else {
      yb = y;
      rb = r;
      if (side > 0) ra *= 0.5;
      side = 1;
    }
  }
  if (ra >= 0) return ya; /* only by rounding at a bracket's end */
  if (rb <= 0) return yb;
  return 0.5 * (ya + yb);
}

/* The solve on the fine bins from a seed y0 inside [ylo, yhi]: steps away
 * from the seed, growing 4x, until the residual changes sign (or the bound
 * is reached), then solve_bracketed. */
static double solve_from_seed(const bin_set *b, const target *t, double y0, double ylo, double yhi,
                              double tol) {
  double r0 = residual(b, t, y0);
  if (r0 == 0) return y0;
  double dir = r0 < 0 ? 1 : -1, bound = r0 < 0 ? yhi : ylo, near = y0, r_near = r0;
  double far, r_far;
  for (double step = SEED_STEP;; step *= 4) {
    double y = y0 + dir * step;
    if (dir * (y - bound) >= 0) {
      far = bound;
      r_far = residual(b, t, bound);
      break;
    }
    double r = residual(b, t, y);
    if ((r < 0) != (r0 < 0) || r == 0) {
      far = y;
      r_far = r;
      break;
    }
    near = y;
    r_near = r;
  }
  return r0 < 0 ? solve_bracketed(b, t, near, r_near, far, r_far, tol)
                : solve_bracketed(b, t, far, r_far, near, r_near, tol);
}

double cv_mixture_quantile(const cv_mixture *m, double p) {
  if (!(p >= 0 && p <= 1)) return NAN;
  double n = (double)m->count, zeros = (double)m->zeros, nonzero = n - zeros;
  if (p * n <= zeros || m->fine.count == 0) return 0; /* the point mass at 0 covers p */
  if (p == 1) return INFINITY;
  /* 1 - p is exact for p > 1/2 */
  target t = {p > 0.5, p > 0.5 ? (1 - p) * n : p * n - zeros};
  double prob = fmin(fmax(t.value / nonzero, DBL_TRUE_MIN), 1);
  double ylo, yhi;
  bracket(&m->fine, prob, t.upper, &ylo, &yhi);
  double tol = log1p(REL_TOL), y;
  if (m->coarse.count == 0) {
    y = solve_bracketed(&m->fine, &t, ylo, residual(&m->fine, &t, ylo), yhi,
                        residual(&m->fine, &t, yhi), tol);
  } else {
    double cylo, cyhi;
    bracket(&m->coarse, prob, t.upper, &cylo, &cyhi);
    double seed = solve_bracketed(&m->coarse, &t, cylo, residual(&m->coarse, &t, cylo), cyhi,
                                  residual(&m->coarse, &t, cyhi), log1p(COARSE_REL_TOL));
    y = solve_from_seed(&m->fine, &t, fmin(fmax(seed, ylo), yhi), ylo, yhi, tol);
  }
  double x = exp(y);
  return x <= DBL_TRUE_MIN ? 0 : x; /* the root underflows */
}

int cv_mixture_curve(const cv_mixture *m, const double *p, size_t count, double *x_out) {
  int rc = CV_OK;
  for (size_t k = 0; k < count; k++) {
    x_out[k] = cv_mixture_quantile(m, p[k]);
    if (!(p[k] >= 0 && p[k] <= 1)) rc = CV_EINVAL;
  }
  return rc;
}
