/* estimate.c: the error estimator (cv_estimate.h): SURE and the output
 * variance from finite-difference probes through the denoiser, relative
 * normalisation, bias outliers, the kd-tree blocks (kdtree.c), the
 * per pixel-channel chi-squared model and its mixture (cv_mixture.h).
 * METHOD.md 3-5 give the model, 8 the recipe and its constants. */
#include "cv_estimate.h"

#include "cv_mixture.h"
#include "cv_ncx2.h"
#include "estimate_internal.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* What each pixel-channel entry is (cv_estimator.outlier). */
enum { ENTRY_BLOCK = 0, ENTRY_OUTLIER = 1, ENTRY_EXACT = 2 };

typedef struct estimator_params {
  int probes;
  double fd_eps;
  uint64_t seed;
  double rel_eps;
  size_t min_leaf, always_split;
  double split_z;
  int scale_radius;
  /* The z of the outlier and normaliser tests (a Student-t bound at the
   * same tail probability). METHOD 8.2 uses 3; on path-traced images that
   * flags 2-5% of the entries, mostly heavy-tailed noise rather than bias,
   * whose one-pixel SURE then overestimates the error (4.7x on the Cornell
   * box at 16 spp, 1.4x with 10). */
  double outlier_z;
} estimator_params;

static const estimator_params default_params = {
    .probes = 1,
    .fd_eps = 0.1,
    .seed = 0x5EEDu,
    .rel_eps = 0.01,
    .min_leaf = 256,
    .always_split = 4096,
    .split_z = 3.0,
    .scale_radius = 3,
    .outlier_z = 10.0,
};

struct cv_estimator {
  estimator_params p;
  int width, height;
  int have_run;
  /* Per pixel-channel, 3 per pixel. */
  double *rel_sure, *rel_var, *expected;
  unsigned char *outlier;
  float *scale, *lambda;
  float *probe_in, *probe_out;
  double *mix_s2, *mix_lambda; /* mixture inputs */
  float *error_map;            /* per pixel */
  cv__block *blocks;
  size_t num_blocks, num_outliers;
  double relmse, relmse_se, noisy_relmse;
  cv_mixture *mix;
};

int cv_estimator_new(cv_estimator **out, cv_error *err) {
  if (!out) return cv_error_set(err, CV_EINVAL, NULL, 0, "estimator: no output pointer");
  cv_estimator *e = calloc(1, sizeof *e);
  if (!e) return cv_error_set(err, CV_ENOMEM, NULL, 0, "estimator: out of memory");
  e->p = default_params;
  e->relmse = e->relmse_se = e->noisy_relmse = NAN;
  *out = e;
  return CV_OK;
}

static void free_results(cv_estimator *e) {
  cv_mixture_free(e->mix);
  e->mix = NULL;
  free(e->blocks);
  e->blocks = NULL;
  e->num_blocks = e->num_outliers = 0;
  e->have_run = 0;
  e->relmse = e->relmse_se = e->noisy_relmse = NAN;
}

static void free_buffers(cv_estimator *e) {
  free(e->rel_sure);
  free(e->rel_var);
  free(e->expected);
  free(e->outlier);
  free(e->scale);
  free(e->lambda);
  free(e->probe_in);
  free(e->probe_out);
  free(e->mix_s2);
  free(e->mix_lambda);
  free(e->error_map);
  e->rel_sure = e->rel_var = e->expected = e->mix_s2 = e->mix_lambda = NULL;
  e->outlier = NULL;
  e->scale = e->lambda = e->probe_in = e->probe_out = e->error_map = NULL;
  e->width = e->height = 0;
}

void cv_estimator_release(cv_estimator *e) {
  if (!e) return;
  free_results(e);
  free_buffers(e);
  free(e);
}

int cv_estimator_set_param(cv_estimator *e, const char *name, double v, cv_error *err) {
  if (!e || !name) return cv_error_set(err, CV_EINVAL, NULL, 0, "estimator: no estimator or name");
  static const struct {
    const char *name;
    double lo, hi;
    int integer;
  } table[] = {
      {"probes", 1, 64, 1},    {"fd_eps", 1e-4, 0.3, 0},   {"seed", 0, 1.8e19, 1},
      {"rel_eps", 1e-6, 1, 0}, {"min_leaf", 16, 1e6, 1},   {"always_split", 16, 1e9, 1},
      {"split_z", 0, 100, 0},  {"scale_radius", 0, 16, 1}, {"outlier_z", 1, 100, 0},
  };
  for (size_t i = 0; i < sizeof table / sizeof table[0]; i++) {
    if (strcmp(name, table[i].name) != 0) continue;
    if (!(v >= table[i].lo && v <= table[i].hi) || (table[i].integer && v != floor(v)))
      return cv_error_set(err, CV_EINVAL, NULL, 0,
                          "estimator: parameter %s = %g is out of range (%s%g..%g)", name, v,
                          table[i].integer ? "a whole number " : "", table[i].lo, table[i].hi);
    switch (i) {
      case 0:
        e->p.probes = (int)v;
        break;
      case 1:
        e->p.fd_eps = v;
        break;
      case 2:
        e->p.seed = (uint64_t)v;
        break;
      case 3:
        e->p.rel_eps = v;
        break;
      case 4:
        e->p.min_leaf = (size_t)v;
        break;
      case 5:
        e->p.always_split = (size_t)v;
        break;
      case 6:
        e->p.split_z = v;
        break;
      case 7:
        e->p.scale_radius = (int)v;
        break;
      default:
        e->p.outlier_z = v;
        break;
    }
    return CV_OK;
  }
  return cv_error_set(err, CV_EINVAL, NULL, 0,
                      "estimator: unknown parameter '%s' (probes, fd_eps, seed, rel_eps, "
                      "min_leaf, always_split, split_z, scale_radius, outlier_z)",
                      name);
}

static int ensure_buffers(cv_estimator *e, int width, int height) {
  if (e->width == width && e->height == height && e->rel_sure) return CV_OK;
  free_buffers(e);
  size_t n = (size_t)width * (size_t)height, m = 3 * n;
  e->rel_sure = malloc(m * sizeof *e->rel_sure);
  e->rel_var = malloc(m * sizeof *e->rel_var);
  e->expected = malloc(m * sizeof *e->expected);
  e->outlier = malloc(m);
  e->scale = malloc(m * sizeof *e->scale);
  e->lambda = malloc(m * sizeof *e->lambda);
  e->probe_in = malloc(m * sizeof *e->probe_in);
  e->probe_out = malloc(m * sizeof *e->probe_out);
  e->mix_s2 = malloc(m * sizeof *e->mix_s2);
  e->mix_lambda = malloc(m * sizeof *e->mix_lambda);
  e->error_map = malloc(n * sizeof *e->error_map);
  if (!e->rel_sure || !e->rel_var || !e->expected || !e->outlier || !e->scale || !e->lambda ||
      !e->probe_in || !e->probe_out || !e->mix_s2 || !e->mix_lambda || !e->error_map) {
    free_buffers(e);
    return CV_ENOMEM;
  }
  e->width = width;
  e->height = height;
  return CV_OK;
}

/* ---- probes ---- */

/* A +-1 (Rademacher) sign per pixel-channel and probe, from a hash of its
 * index: the same probe on any thread count and for any pass split. +-1
 * rather than Gaussian: b^2 = 1 exactly, so the variance estimate Delta^2
 * has no extra noise from b, and the divergence estimate has the smallest
 * variance of all probe distributions (Hutchinson). */
static double probe_sign(uint64_t seed, int probe, size_t j) {
  uint64_t z =
      seed ^ ((uint64_t)probe * 0x9E3779B97F4A7C15ull) ^ ((uint64_t)j * 0xD1B54A32D192ED03ull);
  z ^= z >> 30;
  z *= 0xBF58476D1CE4E5B9ull;
  z ^= z >> 27;
  z *= 0x94D049BB133111EBull;
  z ^= z >> 31;
  return (z >> 63) ? 1.0 : -1.0;
}

/* Accumulates, over the probes, v * dD_j/dy_j (as sqrt(v) b Delta: no
 * division by sqrt(v), so v = 0 is safe, METHOD 8.1) into vdiv and the
 * output variance Delta^2 into var. */
static int run_probes(cv_estimator *e, const cv_film *film, cv_denoiser *d, const float *denoised,
                      double *vdiv, double *var) {
  size_t m = 3 * cv_film_pixels(film);
  const float *y = film->color, *v = film->variance;
  double eps = e->p.fd_eps;
  memset(vdiv, 0, m * sizeof *vdiv);
  memset(var, 0, m * sizeof *var);
  for (int k = 0; k < e->p.probes; k++) {
    for (size_t j = 0; j < m; j++) {
      double b = probe_sign(e->p.seed, k, j);
      e->probe_in[j] = (float)((double)y[j] + eps * sqrt((double)v[j]) * b);
    }
    int rc = cv_denoiser_execute(d, e->probe_in, e->probe_out);
    if (rc) return rc;
    for (size_t j = 0; j < m; j++) {
      double b = probe_sign(e->p.seed, k, j);
      double delta = ((double)e->probe_out[j] - (double)denoised[j]) / eps;
      vdiv[j] += sqrt((double)v[j]) * b * delta;
      var[j] += delta * delta;
    }
  }
  double inv = 1.0 / (double)e->p.probes;
  for (size_t j = 0; j < m; j++) {
    vdiv[j] *= inv;
    var[j] *= inv;
  }
  return CV_OK;
}

/* ---- per pixel-channel relative estimates ---- */

/* 1 if a neighbour (3x3, same channel) of entry j is a zero the analysis
 * did not believe (measured variance 0, noise level above 0): the entry
 * lives where most samples are 0 and light is found by a few rare hits (a
 * room lit through a gap). There a y far above d is the luck of a few
 * hits, not a highlight the denoiser darkened, and it is those entries'
 * SURE that balances their zero neighbours': bounding it made the gap
 * room's estimate 10x low. */
static int among_luck_zeros(const cv_film *film, const float *noise, size_t j) {
  if (!noise) return 0;
  size_t i = j / 3, c = j % 3, w = (size_t)film->width, h = (size_t)film->height;
  size_t x = i % w, y = i / w;
  for (size_t v = y > 0 ? y - 1 : 0; v <= y + 1 && v < h; v++)
    for (size_t u = x > 0 ? x - 1 : 0; u <= x + 1 && u < w; u++) {
      size_t k = 3 * (v * w + u) + c;
      if (film->variance[k] == 0.0f && noise[k] > 0.0f) return 1;
    }
  return 0;
}

/* Two-sided "3 sigma" Student-t quantile (p = Phi(3)) for dof degrees of
 * freedom: the bound beyond which a difference from the noisy mean is
 * bias, not noise (9.2 at 4 spp, 3.6 at 16, 3.1 at 64; METHOD 8.2). Exact
 * for 1 and 2 degrees of freedom, the Cornish-Fisher series beyond (within
 * 2% at 3, far closer above). */
static double t_three_sigma(uint32_t spp, double z) {
  const double p = 1.0 - 0.5 * erfc(z / M_SQRT2);
  if (spp == 0) return z; /* unknown count: the normal bound */
  if (spp < 2) return INFINITY;
  double nu = (double)(spp - 1);
  if (spp == 2) return tan(M_PI * (p - 0.5));
  if (spp == 3) return (2.0 * p - 1.0) / sqrt(2.0 * p * (1.0 - p));
  double z2 = z * z, z3 = z2 * z, z5 = z3 * z2, z7 = z5 * z2, z9 = z7 * z2;
  double g1 = (z3 + z) / 4.0;
  double g2 = (5.0 * z5 + 16.0 * z3 + 3.0 * z) / 96.0;
  double g3 = (3.0 * z7 + 19.0 * z5 + 17.0 * z3 - 15.0 * z) / 384.0;
  double g4 = (79.0 * z9 + 776.0 * z7 + 1482.0 * z5 - 1920.0 * z3 - 945.0 * z) / 92160.0;
  return z + g1 / nu + g2 / (nu * nu) + g3 / (nu * nu * nu) + g4 / (nu * nu * nu * nu);
}

/* Fills rel_sure, rel_var, outlier from the probes' vdiv and var (which
 * arrive in rel_sure and rel_var and are overwritten). */
static void relative_entries(cv_estimator *e, const cv_film *film, const float *noise,
                             const float *denoised) {
  size_t n = cv_film_pixels(film);
  double eps = e->p.rel_eps, noisy = 0.0;
  size_t outliers = 0;
  uint32_t last_spp = UINT32_MAX;
  double t2 = 0.0;
  for (size_t i = 0; i < n; i++) {
    uint32_t spp = film->spp ? film->spp[i] : 0;
    if (spp != last_spp) {
      double t = t_three_sigma(spp, e->p.outlier_z);
      t2 = t * t;
      last_spp = spp;
    }
    for (int c = 0; c < 3; c++) {
      size_t j = 3 * i + (size_t)c;
      double y = film->color[j], v = film->variance[j], d = denoised[j];
      /* The noise level the tests below compare against: the measured
       * variance, or where its zero was luck the neighbourhood's. SURE
       * itself keeps the measured one: it is unbiased, and adding the
       * borrowed ones would count the neighbourhood's variance twice. */
      double vt = noise ? noise[j] : v;
      double vdiv = e->rel_sure[j], var = e->rel_var[j];
      double diff2 = (d - y) * (d - y);
      /* d stands in for the unknown mean, except where it is far outside
       * y's own noise: next to bright edges d^2 alone underestimates the
       * error several times (METHOD 8.2). */
      double norm = (diff2 > t2 * vt ? y * y : d * d) + eps;
      double sure = diff2 - v + 2.0 * vdiv;
      if (vt == 0.0 && spp != 1) {
        /* No variance over two or more samples, and the caller trusts it
         * (cv_analysis passes the zeros it cannot trust with their
         * neighbourhood's variance as `noise`: variance_trust.h): y is the
         * converged value (empty background, a constant environment, a
         * channel the surface does not reflect), so d's error is known
         * exactly, and it stays out of the blocks, whose variance it would
         * otherwise be filtered into. */
        e->rel_sure[j] = diff2 / (y * y + eps);
        e->rel_var[j] = 0.0;
        e->outlier[j] = ENTRY_EXACT;
        continue;
      }
      e->rel_sure[j] = sure / norm;
      e->rel_var[j] = var / norm;
      if (d > 0.0 && y - sqrt(vt) >= 0.5 * d && !among_luck_zeros(film, noise, j)) {
        /* y a standard error above d / 2 says mu >= d / 2, and then
         * (d - mu)^2 <= mu^2: the RelSE is at most 1. Where the denoiser
         * has darkened a bright, heavy-tailed pixel (a thin highlight,
         * a light's anti-aliased edge), SURE over d^2 alone reads tens or
         * hundreds, and a handful of such entries set a whole block's
         * mean (the lamp 3x, Cornell boxes 1.5-2.8x over at 16 spp).
         * Not among zeros that were luck: see among_luck_zeros. */
        if (e->rel_sure[j] > 1.0) e->rel_sure[j] = 1.0;
        if (e->rel_var[j] > 1.0) e->rel_var[j] = 1.0;
      }
      e->outlier[j] = diff2 > t2 * (vt + var) ? ENTRY_OUTLIER : ENTRY_BLOCK;
      outliers += e->outlier[j] == ENTRY_OUTLIER;
      noisy += v / (y * y + eps);
    }
  }
  e->num_outliers = outliers;
  e->noisy_relmse = noisy / (double)(3 * n);
}

/* ---- the chi-squared model ---- */

/* From a total E = E[RelSE] and a variance estimate V: the variance part V'
 * and lambda = bias^2 / V' (METHOD 8.5). SURE sets the total; the variance
 * only splits it. A total with no variance at all is a deterministic error:
 * V' is made a vanishing part of it instead (lambda is never capped). */
static void split_total(double total, double var, double *vprime, double *lambda) {
  if (!(total > 0.0)) {
    *vprime = 0.0;
    *lambda = 0.0;
    return;
  }
  double vp = var < total ? var : total;
  if (!(vp > total * 1e-12)) vp = total * 1e-12;
  *vprime = vp;
  *lambda = (total - vp) / vp;
}

static double block_total(double mean_sure, double mean_var) {
  double floor = 0.25 * mean_var;
  return mean_sure > floor ? mean_sure : floor;
}

/* Per-pixel scales inside one block: a (2r+1)^2 box mean of the relative
 * variance over the block's non-outlier entries of that channel, rescaled
 * so the block's mean is V' (METHOD 8.6). Writes scale and lambda for the
 * block's non-outlier entries. sat: (bw+1)(bh+1) * 2 doubles of scratch. */
static void scale_block(cv_estimator *e, const cv__block *b, double vprime, double lambda,
                        double *sat) {
  int bw = b->x1 - b->x0, bh = b->y1 - b->y0, r = e->p.scale_radius;
  size_t sw = (size_t)bw + 1;
  for (int c = 0; c < 3; c++) {
    double *s = sat, *cnt = sat + sw * ((size_t)bh + 1);
    for (size_t x = 0; x < sw; x++) s[x] = cnt[x] = 0.0;
    for (int y = 0; y < bh; y++) {
      double rs = 0.0, rc = 0.0;
      s[(size_t)(y + 1) * sw] = cnt[(size_t)(y + 1) * sw] = 0.0;
      for (int x = 0; x < bw; x++) {
        size_t j = 3 * ((size_t)(b->y0 + y) * (size_t)e->width + (size_t)(b->x0 + x)) + (size_t)c;
        if (!e->outlier[j]) {
          rs += e->rel_var[j];
          rc += 1.0;
        }
        size_t at = (size_t)(y + 1) * sw + (size_t)(x + 1);
        s[at] = s[at - sw] + rs;
        cnt[at] = cnt[at - sw] + rc;
      }
    }
    /* First the raw box means (kept in mix_s2), then their block mean. */
    double total = 0.0, count = 0.0;
    for (int y = 0; y < bh; y++) {
      int ya = y - r < 0 ? 0 : y - r, yb = y + r + 1 > bh ? bh : y + r + 1;
      for (int x = 0; x < bw; x++) {
        size_t j = 3 * ((size_t)(b->y0 + y) * (size_t)e->width + (size_t)(b->x0 + x)) + (size_t)c;
        if (e->outlier[j]) continue;
        int xa = x - r < 0 ? 0 : x - r, xb = x + r + 1 > bw ? bw : x + r + 1;
        size_t a00 = (size_t)ya * sw + (size_t)xa, a01 = (size_t)ya * sw + (size_t)xb;
        size_t a10 = (size_t)yb * sw + (size_t)xa, a11 = (size_t)yb * sw + (size_t)xb;
        double k = cnt[a11] - cnt[a01] - cnt[a10] + cnt[a00];
        double v = s[a11] - s[a01] - s[a10] + s[a00];
        double box = k > 0.0 && v > 0.0 ? v / k : 0.0;
        e->mix_s2[j] = box;
        total += box;
        count += 1.0;
      }
    }
    /* Guarded: a block whose channel has no variance anywhere gets V'. */
    double mean = count > 0.0 ? total / count : 0.0;
    for (int y = 0; y < bh; y++)
      for (int x = 0; x < bw; x++) {
        size_t j = 3 * ((size_t)(b->y0 + y) * (size_t)e->width + (size_t)(b->x0 + x)) + (size_t)c;
        if (e->outlier[j]) continue;
        double s2 = mean > 0.0 ? e->mix_s2[j] * (vprime / mean) : vprime;
        e->scale[j] = (float)s2;
        e->lambda[j] = (float)lambda;
      }
  }
}

/* The model of one outlier entry from its own SURE and variance, or of an
 * exact one from its known error (no variance: deterministic). */
static void outlier_model(cv_estimator *e, size_t j) {
  double total =
      e->outlier[j] == ENTRY_EXACT ? e->rel_sure[j] : block_total(e->rel_sure[j], e->rel_var[j]);
  double vp, lambda;
  split_total(total, e->rel_var[j], &vp, &lambda);
  e->scale[j] = (float)vp;
  e->lambda[j] = (float)lambda;
}

/* A block's model with its total moved by `shift` standard errors: the
 * variance part before (vp0) and after (vp), and the new lambda. */
typedef struct block_shift {
  double vp0, vp, lambda;
} block_shift;

static block_shift shift_block(const cv__block *b, double shift) {
  block_shift s;
  double total = block_total(b->mean_sure, b->mean_var), l0;
  split_total(total, b->mean_var, &s.vp0, &l0);
  double shifted = total + shift * b->se_sure;
  split_total(shifted > 0.0 ? shifted : 0.0, b->mean_var, &s.vp, &s.lambda);
  return s;
}

/* An entry's scale after its block moved (scale_block keeps the block's
 * per-pixel shape: every scale moves by the same factor). */
static double shifted_scale(const block_shift *s, double scale) {
  return s->vp0 > 0.0 ? scale * (s->vp / s->vp0) : s->vp;
}

/* P(RelSE_j <= q) for an entry of scale s2 (0: exactly 0) and lambda. */
static double entry_cdf(double s2, double lambda, double q) {
  if (!(s2 > 0.0)) return q >= 0.0 ? 1.0 : 0.0;
  return cv_ncx2_cdf(q / s2, lambda);
}

static int build_mixture(cv_estimator *e, cv_error *err) {
  size_t m = 3 * (size_t)e->width * (size_t)e->height;
  for (size_t j = 0; j < m; j++) {
    e->mix_s2[j] = e->scale[j];
    e->mix_lambda[j] = e->lambda[j];
  }
  return cv_mixture_new(e->mix_s2, e->mix_lambda, m, &e->mix, err);
}

/* How far one block's uncertainty moves the mixture's cdf at q: half the
 * difference of its entries' cdf with the block's total one standard error
 * up and one down, over all m entries. Measured on at most SE_SAMPLES of
 * the block's entries, spread over its pixels and channels (it only sets
 * a standard error). */
#define SE_SAMPLES 96
static double block_cdf_shift(const cv_estimator *e, const cv__block *b, double q, size_t m) {
  block_shift up = shift_block(b, 1.0), down = shift_block(b, -1.0);
  size_t bw = (size_t)(b->x1 - b->x0), entries = 3 * bw * (size_t)(b->y1 - b->y0);
  size_t stride = entries / SE_SAMPLES;
  if (stride < 1) stride = 1;
  while (stride > 1 && stride % 3 == 0) stride++; /* every channel, not one */
  double sum = 0.0;
  size_t seen = 0;
  for (size_t k = 0; k < entries; k += stride) {
    size_t i = k / 3, c = k % 3;
    size_t j = 3 * (((size_t)b->y0 + i / bw) * (size_t)e->width + (size_t)b->x0 + i % bw) + c;
    if (e->outlier[j]) continue;
    sum += entry_cdf(shifted_scale(&up, e->scale[j]), up.lambda, q) -
           entry_cdf(shifted_scale(&down, e->scale[j]), down.lambda, q);
    seen++;
  }
  return seen ? 0.5 * sum / (double)seen * (double)b->count / (double)m : 0.0;
}

/* The same for one outlier entry, whose total is taken as uncertain by
 * 100% of itself (as in relmse_se): between 0 and twice its value. */
static double outlier_cdf_shift(const cv_estimator *e, size_t j, double q, size_t m) {
  double total = block_total(e->rel_sure[j], e->rel_var[j]), vp, lambda;
  split_total(2.0 * total, e->rel_var[j], &vp, &lambda);
  return 0.5 * (entry_cdf(vp, lambda, q) - 1.0) / (double)m;
}

/* The standard error of the quantile q by the delta method, with the
 * blocks and the outliers uncertain independently of each other, as the
 * mean's standard error has them: Var F(q) = sum of the squared cdf
 * shifts, se(q) = sqrt(Var F(q)) / f(q), the density f from a central
 * difference of the mixture's cdf. Moving every block at once instead (the
 * range of two shifted mixtures, before) treats their errors as one: at 64
 * spp it was 2-4x the spread of the p95 estimate over seeds, and so was
 * the stop rule's margin (bench-time-vs-error: p95 goals stopped at 2-13x
 * the oracle's samples, now 1.3-3.8x). */
static double percentile_se(const cv_estimator *e, double q) {
  if (!(q > 0.0) || !isfinite(q)) return 0.0;
  size_t m = 3 * (size_t)e->width * (size_t)e->height;
  double var = 0.0;
  for (size_t k = 0; k < e->num_blocks; k++) {
    double a = block_cdf_shift(e, &e->blocks[k], q, m);
    var += a * a;
  }
  if (e->num_outliers)
    for (size_t j = 0; j < m; j++)
      if (e->outlier[j] == ENTRY_OUTLIER) {
        double a = outlier_cdf_shift(e, j, q, m);
        var += a * a;
      }
  /* The binned mixture's density can be flat over a narrow step: widen it
   * until the cdf moves. */
  for (double h = 0.05; h < 0.9; h *= 2.0) {
    double f = (cv_mixture_cdf(e->mix, q * (1.0 + h)) - cv_mixture_cdf(e->mix, q * (1.0 - h))) /
               (2.0 * h * q);
    if (f > 0.0) return sqrt(var) / f;
  }
  return q; /* no density to be found near q: as uncertain as itself */
}

int cv_estimator_run(cv_estimator *e, const cv_film *film, const float *noise, cv_denoiser *d,
                     const float *denoised, cv_error *err) {
  if (!e || !film || !film->color || !film->variance || !d || !denoised)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "estimator: missing film, denoiser or image");
  free_results(e);
  if (ensure_buffers(e, film->width, film->height))
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "estimator: no memory for %dx%d pixels",
                        film->width, film->height);
  size_t n = cv_film_pixels(film), m = 3 * n;
  for (size_t j = 0; j < m; j++)
    if (!isfinite(denoised[j]) || !isfinite(film->color[j]) || !(film->variance[j] >= 0.0f) ||
        !isfinite(film->variance[j]) || (noise && !(noise[j] >= 0.0f && isfinite(noise[j]))))
      return cv_error_set(err, CV_EINVAL, NULL, 0,
                          "estimator: pixel (%zu, %zu) channel %zu is not finite (or has a "
                          "negative variance)",
                          (j / 3) % (size_t)film->width, (j / 3) / (size_t)film->width, j % 3);

  int rc = run_probes(e, film, d, denoised, e->rel_sure, e->rel_var);
  if (rc)
    return cv_error_set(err, rc, NULL, 0, "estimator: the %s denoiser failed on a probe: %s",
                        cv_denoiser_name(d), cv_strerror(rc));
  relative_entries(e, film, noise, denoised);

  cv__entries entries = {film->width, film->height, e->rel_sure, e->rel_var, e->outlier};
  cv__kdtree_params tp = {e->p.min_leaf, e->p.always_split, e->p.split_z};
  if (cv__kdtree_blocks(&entries, &tp, &e->blocks, &e->num_blocks))
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "estimator: no memory for the kd-tree");

  size_t sat_size = 0;
  double *sat = NULL;
  double se2_sum = 0.0;
  for (size_t k = 0; k < e->num_blocks; k++) {
    const cv__block *b = &e->blocks[k];
    size_t need = 2 * ((size_t)(b->x1 - b->x0) + 1) * ((size_t)(b->y1 - b->y0) + 1);
    if (need > sat_size) {
      double *grown = realloc(sat, need * sizeof *sat);
      if (!grown) {
        free(sat);
        free_results(e);
        return cv_error_set(err, CV_ENOMEM, NULL, 0, "estimator: no memory for a block");
      }
      sat = grown;
      sat_size = need;
    }
    double vp, lambda;
    split_total(block_total(b->mean_sure, b->mean_var), b->mean_var, &vp, &lambda);
    scale_block(e, b, vp, lambda, sat);
    double entries_se = (double)b->count * b->se_sure;
    se2_sum += entries_se * entries_se;
  }
  free(sat);

  double total = 0.0;
  for (size_t j = 0; j < m; j++) {
    if (e->outlier[j]) {
      outlier_model(e, j);
      /* One pixel's SURE is its own only sample: its uncertainty is taken
       * as 100% of its value. An exact entry's error is known. */
      double own = (double)e->scale[j] * (1.0 + (double)e->lambda[j]);
      if (e->outlier[j] == ENTRY_OUTLIER) se2_sum += own * own;
    }
    e->expected[j] = (double)e->scale[j] * (1.0 + (double)e->lambda[j]);
    total += e->expected[j];
  }
  for (size_t i = 0; i < n; i++)
    e->error_map[i] =
        (float)((e->expected[3 * i] + e->expected[3 * i + 1] + e->expected[3 * i + 2]) / 3.0);
  e->relmse = total / (double)m;
  e->relmse_se = sqrt(se2_sum) / (double)m;

  rc = build_mixture(e, err);
  if (rc) {
    free_results(e);
    return rc;
  }
  e->have_run = 1;
  return CV_OK;
}

double cv_estimator_relmse(const cv_estimator *e, double *se) {
  if (se) *se = e && e->have_run ? e->relmse_se : NAN;
  return e && e->have_run ? e->relmse : NAN;
}

double cv_estimator_percentile(const cv_estimator *e, double p, double *se) {
  if (se) *se = NAN;
  if (!e || !e->have_run || !(p > 0.0 && p < 1.0)) return NAN;
  double q = cv_mixture_quantile(e->mix, p);
  if (se) *se = percentile_se(e, q);
  return q;
}

int cv_estimator_curve(const cv_estimator *e, const double *p, size_t count, double *x_out) {
  if (!e || !e->have_run || (count && (!p || !x_out))) return CV_EINVAL;
  for (size_t i = 0; i < count; i++)
    if (!(p[i] > 0.0 && p[i] < 1.0)) return CV_EINVAL;
  return cv_mixture_curve(e->mix, p, count, x_out);
}

const float *cv_estimator_error_map(const cv_estimator *e) {
  return e && e->have_run ? e->error_map : NULL;
}
const float *cv_estimator_scale(const cv_estimator *e) {
  return e && e->have_run ? e->scale : NULL;
}
const float *cv_estimator_lambda(const cv_estimator *e) {
  return e && e->have_run ? e->lambda : NULL;
}
size_t cv_estimator_blocks(const cv_estimator *e) { return e && e->have_run ? e->num_blocks : 0; }
size_t cv_estimator_outliers(const cv_estimator *e) {
  return e && e->have_run ? e->num_outliers : 0;
}
double cv_estimator_noisy_relmse(const cv_estimator *e) {
  return e && e->have_run ? e->noisy_relmse : NAN;
}
