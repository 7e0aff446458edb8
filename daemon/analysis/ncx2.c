/* ncx2.c: cdf, survival function, density and quantiles of chi'^2_1(lambda).
 *
 * Everything works in u = sqrt(x), a = sqrt(lambda), where
 *   cdf = P(-u <= Z + a <= u) = Phi(u - a) - Phi(-u - a),
 *   sf  = Q(u - a) + Q(u + a),                 Q = 1 - Phi,
 *   d cdf / du = phi(u - a) + phi(u + a).
 * Two cancellations are avoided throughout:
 *   - u - a is formed as (x - lambda) / (u + a): x and lambda are exact
 *     inputs, while sqrt(x) - sqrt(lambda) would carry the rounding of both
 *     square roots into erfc, where it is amplified by 2 (u - a)^2 in the
 *     tails (for lambda = 1e8 that alone costs more than 1e-12);
 *   - the cdf is written as a sum of two positive erf terms when u >= a and
 *     as a difference of two upper tails only when u < a, where the second
 *     tail is smaller than the first by about exp(-2 u a). When that factor
 *     is close to 1 (2 u a < 1) and u < 1, the difference would cancel, so
 *     the cdf is instead the integral of the density over [0, u] by 16-point
 *     Gauss-Legendre (the integrand is smooth and nearly polynomial there). */
#include "cv_ncx2.h"

#include <math.h>

#define INV_SQRT_2PI 0.398942280401432677939946059934381868
#define SQRT1_2 0.707106781186547524400844362104849039

/* Nodes in (0,1) and weights of the 16-point Gauss-Legendre rule on [-1,1]
 * (symmetric pairs), computed with mpmath to 21 digits. */
static const double gl_node[8] = {
    0.0950125098376374401853, 0.28160355077925891323,  0.458016777657227386342,
    0.617876244402643748447,  0.755404408355003033895, 0.86563120238783174388,
    0.944575023073232576078,  0.989400934991649932596,
};
static const double gl_weight[8] = {
    0.189450610455068496285,  0.182603415044923588867,  0.169156519395002538189,
    0.149595988816576732082,  0.124628971255533872052,  0.0951585116824927848099,
    0.0622535239386478928628, 0.0271524594117540948518,
};

/* cdf for u < 1, u a < 1/2: exp(-lambda/2) / sqrt(2 pi) times the integral of
 * exp(-t^2/2) 2 cosh(a t) over [0, u]. exp(-lambda/2) is factored out so the
 * exponent is exact (lambda is an input); whenever the result is >= 1e-300
 * that factor is still a normal number. */
static double cdf_quadrature(double u, double a, double lambda) {
  double h = 0.5 * u, sum = 0;
  for (int i = 0; i < 8; i++) {
    double t1 = h * (1 - gl_node[i]), t2 = h * (1 + gl_node[i]);
    /* 2 cosh(a t) exp(-t^2/2) as two exps: cheaper than exp and cosh */
    double f1 = exp(t1 * (a - 0.5 * t1)) + exp(-t1 * (a + 0.5 * t1));
    double f2 = exp(t2 * (a - 0.5 * t2)) + exp(-t2 * (a + 0.5 * t2));
    sum += gl_weight[i] * (f1 + f2);
  }
  return exp(-0.5 * lambda) * INV_SQRT_2PI * h * sum;
}

/* The far tail Q(u + a) is at most exp(-2 u a) times the near one (Q(a - u)
 * below the centre, Q(u - a) above it, or >= 1/2): past this it is below a
 * twentieth of an ulp and is not computed (the mixture's hot loop). */
#define FAR_TAIL_NEGLIGIBLE 40.0

/* x > 0 finite, lambda >= 0 finite. */
static double cdf_core(double x, double lambda) {
  double u = sqrt(x), a = sqrt(lambda);
  if (u < 1 && 2 * u * a < 1) return cdf_quadrature(u, a, lambda);
  double s = u + a, d = (x - lambda) / s; /* d = u - a */
  if (d >= 0) return 0.5 * (erf(d * SQRT1_2) + erf(s * SQRT1_2));
  double near = erfc(-d * SQRT1_2);
  return 0.5 * (2 * u * a > FAR_TAIL_NEGLIGIBLE ? near : near - erfc(s * SQRT1_2));
}

static double sf_core(double x, double lambda) {
  double u = sqrt(x), a = sqrt(lambda);
  double s = u + a, d = (x - lambda) / s;
  double near = erfc(d * SQRT1_2);
  return 0.5 * (2 * u * a > FAR_TAIL_NEGLIGIBLE ? near : near + erfc(s * SQRT1_2));
}

/* phi(u - a) + phi(u + a) = phi(u - a) (1 + exp(-2 u a)): d cdf / du. */
static double density_u(double x, double u, double a, double lambda) {
  double d = (x - lambda) / (u + a);
  return INV_SQRT_2PI * exp(-0.5 * d * d) * (1 + exp(-2 * u * a));
}

/* Shared argument screening: returns 1 and sets *out when the answer does
 * not need the formulas (NaN, lambda < 0 or infinite, x outside (0, inf)). */
static int special_case(double x, double lambda, double below, double above, double inf_lambda,
                        double *out) {
  if (isnan(x) || isnan(lambda) || lambda < 0) {
    *out = NAN;
  } else if (x <= 0) {
    *out = below;
  } else if (x == INFINITY) {
    *out = above;
  } else if (lambda == INFINITY) {
    *out = inf_lambda;
  } else {
    return 0;
  }
  return 1;
}

double cv_ncx2_cdf(double x, double lambda) {
  double r;
  if (special_case(x, lambda, 0, 1, 0, &r)) return r;
  return cdf_core(x, lambda);
}

double cv_ncx2_sf(double x, double lambda) {
  double r;
  if (special_case(x, lambda, 1, 0, 1, &r)) return r;
  return sf_core(x, lambda);
}

double cv_ncx2_pdf(double x, double lambda) {
  double r;
  if (special_case(x, lambda, 0, 0, 0, &r)) {
    if (x == 0 && lambda < INFINITY) return INFINITY;
    return r;
  }
  double u = sqrt(x);
  return density_u(x, u, sqrt(lambda), lambda) / (2 * u);
}

/* The standard normal quantile, Wichura's AS 241 (PPND16, ~1e-16 relative),
 * split so that callers pass the probability whose digits they have. Each
 * branch is a ratio of degree-7 polynomials, coefficients lowest first. */
static const double as241_central[2][8] = {
    {3.3871328727963666080, 133.14166789178437745, 1971.5909503065514427, 13731.693765509461125,
     45921.953931549871457, 67265.770927008700853, 33430.575583588128105, 2509.0809287301226727},
    {1.0, 42.313330701600911252, 687.18700749205790830, 5394.1960214247511077,
     21213.794301586595867, 39307.895800092710610, 28729.085735721942674, 5226.4952788528545610},
};
static const double as241_near_tail[2][8] = {
    {1.42343711074968357734, 4.63033784615654529590, 5.76949722146069140550, 3.64784832476320460504,
     1.27045825245236838258, 2.41780725177450611770e-1, 2.27238449892691845833e-2,
     7.74545014278341407640e-4},
    {1.0, 2.05319162663775882187, 1.67638483018380384940, 6.89767334985100004550e-1,
     1.48103976427480074590e-1, 1.51986665636164571966e-2, 5.47593808499534494600e-4,
     1.05075007164441684324e-9},
};
static const double as241_far_tail[2][8] = {
    {6.65790464350110377720, 5.46378491116411436990, 1.78482653991729133580,
     2.96560571828504891230e-1, 2.65321895265761230930e-2, 1.24266094738807843860e-3,
     2.71155556874348757815e-5, 2.01033439929228813265e-7},
    {1.0, 5.99832206555887937690e-1, 1.36929880922735805310e-1, 1.48753612908506148525e-2,
     7.86869131145613259100e-4, 1.84631831751005468180e-5, 1.42151175831644588870e-7,
     2.04426310338993978564e-15},
};

static double rational7(const double c[2][8], double r) {
  double num = c[0][7], den = c[1][7];
  for (int k = 6; k >= 0; k--) {
    num = num * r + c[0][k];
    den = den * r + c[1][k];
  }
  return num / den;
}

/* Phi^-1(0.5 + h) for |h| <= 0.425. */
static double ndtri_mid(double h) { return h * rational7(as241_central, 0.180625 - h * h); }

/* Phi^-1(t) for 0 < t <= 0.5 (so the result is <= 0). */
static double ndtri_lower(double t) {
  if (t >= 0.075) return ndtri_mid(t - 0.5);
  double r = sqrt(-log(t));
  return r <= 5 ? -rational7(as241_near_tail, r - 1.6) : -rational7(as241_far_tail, r - 5);
}

void cv__ncx2_sqrt_quantile_bounds(double t, int upper, double *z, double *uc) {
  *z = upper ? -ndtri_lower(t) : ndtri_lower(t);
  *uc = upper ? -ndtri_lower(0.5 * t) : ndtri_mid(0.5 * t);
}

/* Solves for u = sqrt(x) where the small-side probability is t (0 < t <= 0.5,
 * exact): cdf(u^2) = t (upper == 0) or sf(u^2) = t (upper == 1).
 *
 * Bracket, from P(Z + a in [-u, u]) being at most P(Z <= u - a) and at most
 * P(|Z| <= u) (the centred interval holds the most mass), and sf at most
 * 2 Q(u - a):  max(a + z_p, u_c) <= u <= a + u_c, with z_p = Phi^-1(p) and
 * u_c the quantile of |Z|. The lower end is nearly exact for large a, both
 * ends are exact for a = 0.
 *
 * Newton steps from the lower end on log G against log u, G the small side:
 * in the Gaussian tails log G is nearly quadratic in u (and log u ~ u there
 * on the scale of a step), while near x = 0 the cdf is ~ c u, linear in log
 * u, where Newton in u would crawl. A step that leaves the bracket is
 * replaced by bisection in log u. */
static double quantile_u(double t, int upper, double lambda) {
  double a = sqrt(lambda), z, uc;
  cv__ncx2_sqrt_quantile_bounds(t, upper, &z, &uc);
  double u = fmax(a + z, uc), hi = a + uc;
  if (!(uc > 0)) return uc; /* t so small that the root underflows (or NaN) */
  /* The bounds carry the rounding of the normal quantile, and a + z_p can be
   * a small difference: widen them so the root is certainly inside. */
  double lo = fmax(uc * (1 - 1e-12), a + z - 1e-12 * (a + fabs(z)));
  hi = hi * (1 + 1e-12);
  for (int iter = 0; iter < 100; iter++) {
    double x = u * u, g;
    if (upper) {
      g = x > 0 ? sf_core(x, lambda) : 1;
    } else {
      /* x = u^2 may underflow for a tiny root; the quadrature needs only u */
      g = x > 0 ? cdf_core(x, lambda) : cdf_quadrature(u, a, lambda);
    }
    double ratio = g / t;
    double l = (ratio > 0 && ratio < INFINITY) ? log(ratio) : log(g) - log(t);
    if (l == 0) return u;
    /* the residual cdf - t, or t - sf, increases with u */
    if ((l > 0) != (upper != 0)) {
      hi = u;
    } else {
      lo = u;
    }
    double slope = u * density_u(x, u, a, lambda) / g; /* |d log G / d log u| */
    double step = upper ? l / slope : -l / slope;
    /* Newton converges quadratically: once a step is this small, the error
     * left after it is ~step^2. Tested before the bracket, since a last step
     * below half an ulp leaves u on the bracket end it just set. */
    if (fabs(step) <= 0x1p-40) return fmin(fmax(u + u * step, lo), hi);
    double next = u * exp(step);
    if (!(next > lo && next < hi)) { /* also catches a NaN step */
      next = lo > 0 ? exp(0.5 * (log(lo) + log(hi))) : 0.5 * hi;
      if (!(next > lo && next < hi)) return next; /* the bracket has closed */
    }
    u = next;
  }
  return u;
}

static double quantile_common(double t, int upper, double lambda) {
  if (isnan(t) || isnan(lambda) || lambda < 0) return NAN;
  if (t == 0) return upper ? INFINITY : 0;
  if (lambda == INFINITY) return INFINITY;
  double u = quantile_u(t, upper, lambda);
  return u * u;
}

double cv_ncx2_quantile(double p, double lambda) {
  if (!(p >= 0 && p <= 1)) return NAN;
  return p <= 0.5 ? quantile_common(p, 0, lambda) : quantile_common(1 - p, 1, lambda);
}

double cv_ncx2_isf(double q, double lambda) {
  if (!(q >= 0 && q <= 1)) return NAN;
  return q <= 0.5 ? quantile_common(q, 1, lambda) : quantile_common(1 - q, 0, lambda);
}
