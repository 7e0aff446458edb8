/* denoise_regression.c: the "regression" denoiser: first-order regression of
 * the albedo-demodulated colour on the features, in the spirit of NFOR
 * (Bitterli et al. 2016), made O(1) per pixel with the multi-channel guided
 * filter (He et al. 2013).
 *
 * Commit (guides only): features f = [albedo RGB, normal XYZ, log depth,
 * screen x, y], the first seven denoised by a feature prefilter
 * (feature_prefilter_regression.c); per-pixel weights w = 1 / (1 + vweight *
 * v~ / mean(v~)) from the demodulated colour variance v~ (fireflies and dark
 * texels count less); and for every (2r+1)^2 window k the weighted feature
 * mean, its mean noise, and the inverse Cholesky factor of Sigma_k + Ridge_k
 * (the ridge: an absolute floor, so near-constant features are ignored
 * rather than fitted to the noise), all in double.
 *
 * Execute: box sums of w y~, w y~ f and w y~^2 give each window's fit
 *   a_k = (Sigma_k + Ridge_k)^-1 cov_k(f, y~),  b_k = mean_k(y~) - a_k . mean_k(f)
 * and its residual variance; every pixel averages the fits of the windows
 * that hold it (the guided filter's second box pass), each weighted by
 * g_k = noise_k / (noise_k + fit_weight P(residual_k - noise_k)) so windows
 * the linear model does not fit lend less, and multiplies back the
 * prefiltered albedo: R = sum_k g_k (b_k + a_k . f) / sum_k g_k (albedo + eps).
 * With fit_weight = 0, R is exactly linear in the colour.
 *
 * Backing off: a filter whose weights depend on the guides alone cannot tell
 * 16 samples from 4096 (scaling the variance scales nothing it could compare
 * it with), so the output out = y + t (R - y) reads the residual r = R - y
 * over the (2 blend_radius + 1)^2 = N window:
 *   t = vt / (vt + backoff (alpha N mean(r)^2 + beta P(mean(r^2) - margin vbar)))
 * vbar the box mean of the variance, vt a weighted geometric mean of the
 * pixel's own variance and its mean over feature-similar pixels (from the
 * prefilter), P a smooth positive part. Every colour-dependent step is
 * smooth (no thresholds, no min/max of colour values), so D is
 * differentiable everywhere; t = 0 exactly where the variance is zero, so a
 * noise-free input comes back unchanged. backoff = 0 gives R alone.
 *
 * Numerics: box sums in double through box_filter_regression.c (exact
 * restarts every few rows and columns, bit-identical on any thread count);
 * features centred on their image means before products are formed; the
 * window records and coefficients are stored in float (a fixed rounding per
 * pixel). Memory: 112 floats per pixel (window records 56, coefficients 31,
 * features 9, the rest per-pixel scalars), kept between commits of one size;
 * the commit's scratch planes live in the coefficient buffer. */
#include "denoise_regression.h"
#include "denoise_impl.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>

#define MAX_FEATURES 9
#define MAX_RADIUS 32
#define SYM(k) ((k) * ((k) + 1) / 2)
/* Box channels of the two execute passes. */
#define NC1(nf) (3 * ((nf) + 1) + 3)
#define NC2(nf) (1 + 3 * ((nf) + 1))

enum { F_ALBEDO = 0, F_NORMAL = 3, F_DEPTH = 6, F_X = 7, F_Y = 8, NF_GUIDE = 7 };

typedef struct params {
  int radius;         /* regression window radius */
  int use_xy;         /* screen position as features */
  double ridge;       /* absolute ridge of albedo, normal and log depth */
  double rel_ridge;   /* ridge as a fraction of a feature's window variance */
  double xy_ridge;    /* ridge of x, y as a fraction of their window variance */
  double albedo_eps;  /* demodulation: colour / (albedo + eps) */
  double vweight;     /* 0: equal sample weights */
  int prefilter;      /* feature prefilter radius, 0 = off */
  double prefilter_k; /* prefilter distance scale */
  double fit_weight;  /* 0: every window counts equally in the second pass */
  double backoff;     /* 0: no back-off, the linear filter */
  int blend_radius;   /* window of the back-off residual statistics */
  double bias_mean;   /* alpha: weight of the squared mean residual */
  double bias_square; /* beta: weight of the excess mean squared residual */
  double margin;      /* mean(r^2) counts as bias only above margin * vbar */
  double softness;    /* width of P in units of vbar */
  double vown;        /* blend variance: vsim^(1 - vown) (v + vown_floor vsim)^vown */
  double vown_floor;
} params;

/* Defaults, measured on the shared scenes at 16 and 256 spp (the report of
 * the change that added this file lists the figures). */
static const params default_params = {
    .radius = 5,
    .use_xy = 1,
    .ridge = 1e-6,
    .rel_ridge = 1e-5,
    .xy_ridge = 0.1,
    .albedo_eps = 0.01,
    .vweight = 1.0,
    .prefilter = 3,
    .prefilter_k = 2.0,
    .fit_weight = 10.0,
    .backoff = 1.0,
    .blend_radius = 1,
    .bias_mean = 0.05,
    .bias_square = 2.0,
    .margin = 2.0,
    .softness = 0.1,
    .vown = 0.75,
    .vown_floor = 0.3,
};

typedef struct regression {
  params p;
  int width, height, nf; /* nf: 9 with screen position, else 7 */
  int committed;
  size_t win_stride; /* floats per window record: 1/sum(w), noise, mean f (nf), L^-1 (SYM(nf)) */
  float *feat;       /* nf per pixel, centred */
  float *wdemod;     /* 3 per pixel: 1 / (raw albedo + eps) */
  float *wt;         /* per pixel: sample weight w */
  float *mod;        /* 3 per pixel: prefiltered albedo + eps */
  float *win;        /* win_stride per pixel (the window centred there) */
  float *vbar;       /* 3 per pixel: mean colour variance over the blend window */
  float *vown;       /* 3 per pixel: the variance the back-off trusts (see use_variance) */
  float *coef;       /* execute scratch: 1 + 3 (nf + 1) per pixel */
  float *fit;        /* execute scratch: 3 per pixel, R */
} regression;

/* ---- parameters ---- */

static void *create(void) {
  regression *s = calloc(1, sizeof *s);
  if (s) s->p = default_params;
  return s;
}

static void release_buffers(regression *s) {
  free(s->feat);
  free(s->wdemod);
  free(s->wt);
  free(s->mod);
  free(s->win);
  free(s->vbar);
  free(s->vown);
  free(s->coef);
  free(s->fit);
  s->feat = s->wdemod = s->wt = s->mod = s->win = s->vbar = s->vown = s->coef = s->fit = NULL;
  s->committed = 0;
  s->width = s->height = 0;
}

static void destroy(void *state) {
  regression *s = state;
  if (!s) return;
  release_buffers(s);
  free(s);
}

static int set_param(void *state, const char *name, double v, cv_error *err) {
  regression *s = state;
  struct {
    const char *name;
    double lo, hi;
    int integer;
    void *field;
  } table[] = {
      {"radius", 1, MAX_RADIUS, 1, &s->p.radius},
      {"xy", 0, 1, 1, &s->p.use_xy},
      {"ridge", 1e-12, 1e3, 0, &s->p.ridge},
      {"rel_ridge", 0, 1e3, 0, &s->p.rel_ridge},
      {"xy_ridge", 1e-9, 1e6, 0, &s->p.xy_ridge},
      {"albedo_eps", 1e-6, 10, 0, &s->p.albedo_eps},
      {"vweight", 0, 1e6, 0, &s->p.vweight},
      {"prefilter", 0, MAX_RADIUS, 1, &s->p.prefilter},
      {"prefilter_k", 1e-3, 1e3, 0, &s->p.prefilter_k},
      {"backoff", 0, 1e6, 0, &s->p.backoff},
      {"blend_radius", 0, MAX_RADIUS, 1, &s->p.blend_radius},
      {"bias_mean", 0, 1e6, 0, &s->p.bias_mean},
      {"bias_square", 0, 1e6, 0, &s->p.bias_square},
      {"softness", 1e-3, 1e3, 0, &s->p.softness},
      {"vown", 0, 1, 0, &s->p.vown},
      {"vown_floor", 0, 1e3, 0, &s->p.vown_floor},
      {"margin", 0, 1e3, 0, &s->p.margin},
      {"fit_weight", 0, 1e6, 0, &s->p.fit_weight},
  };
  for (size_t i = 0; i < sizeof table / sizeof table[0]; i++) {
    if (strcmp(name, table[i].name) != 0) continue;
    if (v < table[i].lo || v > table[i].hi || (table[i].integer && v != floor(v)))
      return cv_error_set(err, CV_EINVAL, NULL, 0,
                          "regression denoiser: parameter '%s' must be %s in [%g, %g], got %g", name,
                          table[i].integer ? "an integer" : "a number", table[i].lo, table[i].hi, v);
    if (table[i].integer)
      *(int *)table[i].field = (int)v;
    else
      *(double *)table[i].field = v;
    s->committed = 0;
    return CV_OK;
  }
  return cv_error_set(err, CV_EINVAL, NULL, 0,
                      "regression denoiser: unknown parameter '%s' (have: radius, xy, ridge, rel_ridge, "
                      "xy_ridge, albedo_eps, vweight, prefilter, prefilter_k, backoff, blend_radius, "
                      "fit_weight, bias_mean, bias_square, margin, softness, vown, vown_floor)",
                      name);
}

/* ---- small dense algebra ---- */

/* For LANES SPD matrices a[i][j][lane] (n x n) finds L^-1, L the lower
 * Cholesky factor (a = L L^T, so a^-1 = L^-T L^-1), packed by rows into
 * li[lane] (SYM(n) floats each). The lanes are independent factorisations
 * side by side: one alone is a chain of dependent square roots and
 * divisions, several interleave. ok[lane] = 0 where a pivot is not positive. */
#define LANES 4
static inline void cholesky_inverse_factor(double a[MAX_FEATURES][MAX_FEATURES][LANES], int n,
                                           float *li_out[LANES], int ok[LANES]) {
  double l[MAX_FEATURES][MAX_FEATURES][LANES], li[MAX_FEATURES][MAX_FEATURES][LANES];
  for (int q = 0; q < LANES; q++) ok[q] = 1;
  for (int j = 0; j < n; j++) {
    double d[LANES], inv[LANES];
    for (int q = 0; q < LANES; q++) d[q] = a[j][j][q];
    for (int k = 0; k < j; k++)
      for (int q = 0; q < LANES; q++) d[q] -= l[j][k][q] * l[j][k][q];
    for (int q = 0; q < LANES; q++) {
      if (!(d[q] > 0.0)) {
        ok[q] = 0;
        d[q] = 1.0; /* keeps the lane finite; its result is discarded */
      }
      double ljj = sqrt(d[q]);
      inv[q] = 1.0 / ljj;
      l[j][j][q] = ljj;
      li[j][j][q] = inv[q];
    }
    for (int i = j + 1; i < n; i++) {
      double t[LANES];
      for (int q = 0; q < LANES; q++) t[q] = a[i][j][q];
      for (int k = 0; k < j; k++)
        for (int q = 0; q < LANES; q++) t[q] -= l[i][k][q] * l[j][k][q];
      for (int q = 0; q < LANES; q++) l[i][j][q] = t[q] * inv[q];
    }
  }
  for (int j = 0; j < n; j++)
    for (int i = j + 1; i < n; i++) {
      double t[LANES] = {0};
      for (int k = j; k < i; k++)
        for (int q = 0; q < LANES; q++) t[q] -= l[i][k][q] * li[k][j][q];
      for (int q = 0; q < LANES; q++) li[i][j][q] = t[q] * li[i][i][q];
    }
  for (int q = 0; q < LANES; q++) {
    if (!li_out[q]) continue;
    float *o = li_out[q];
    for (int i = 0; i < n; i++)
      for (int j = 0; j <= i; j++) *o++ = (float)li[i][j][q];
  }
}

/* ---- commit ---- */

typedef struct commit_ctx {
  regression *s;
  const cv_denoise_guides *g;
  double depth_floor;        /* log depth of tiny or negative depths */
  double xy_scale;           /* screen position units per pixel */
  double mean[MAX_FEATURES]; /* image means, subtracted from the features */
  double *row_sums;          /* per row: NF_GUIDE sums (for the means) */
  float *raw;                /* NF_GUIDE planes: raw features */
  float *gvar;               /* 3 planes: summed variance of albedo, normal, log depth */
  float *filt;               /* NF_GUIDE planes: prefiltered features */
  float *vcol;               /* 3 planes: colour variance */
  float *vsim;               /* 3 planes: colour variance averaged over feature-similar pixels */
  float *vt;                 /* per pixel: demodulated variance */
  int nch;                   /* channels of the moment pass */
} commit_ctx;

static double log_depth(const commit_ctx *c, float z) {
  return log(z > c->depth_floor ? (double)z : c->depth_floor);
}

/* Raw features into planes, their variances summed per group, row sums. */
static void fill_raw(void *arg, int y0, int y1) {
  commit_ctx *c = arg;
  const cv_denoise_guides *g = c->g;
  int w = g->width;
  size_t n = (size_t)w * (size_t)g->height;
  for (int y = y0; y < y1; y++) {
    double *sum = c->row_sums + (size_t)y * NF_GUIDE;
    for (int k = 0; k < NF_GUIDE; k++) sum[k] = 0.0;
    for (int x = 0; x < w; x++) {
      size_t i = (size_t)y * w + x;
      double f[NF_GUIDE], va = 0.0, vn = 0.0, vz = 0.0;
      for (int k = 0; k < 3; k++) {
        f[F_ALBEDO + k] = g->albedo[i * 3 + k];
        f[F_NORMAL + k] = g->normal[i * 3 + k];
        if (g->albedo_variance) va += g->albedo_variance[i * 3 + k];
        if (g->normal_variance) vn += g->normal_variance[i * 3 + k];
      }
      f[F_DEPTH] = log_depth(c, g->depth[i]);
      if (g->depth_variance) {
        double z = exp(f[F_DEPTH]); /* var(log z) ~ var(z) / z^2 */
        vz = g->depth_variance[i] / (z * z);
      }
      for (int k = 0; k < NF_GUIDE; k++) {
        c->raw[k * n + i] = (float)f[k];
        sum[k] += f[k];
      }
      c->gvar[0 * n + i] = (float)va;
      c->gvar[1 * n + i] = (float)vn;
      c->gvar[2 * n + i] = (float)vz;
      for (int k = 0; k < 3; k++) c->vcol[k * n + i] = g->variance[i * 3 + k];
    }
  }
}

/* Per-pixel state: centred features, (de)modulation, demodulated variance. */
static void fill_pixels(void *arg, int y0, int y1) {
  commit_ctx *c = arg;
  regression *s = c->s;
  const cv_denoise_guides *g = c->g;
  int w = g->width, nf = s->nf;
  size_t n = (size_t)w * (size_t)g->height;
  for (int y = y0; y < y1; y++)
    for (int x = 0; x < w; x++) {
      size_t i = (size_t)y * w + x;
      float *fo = s->feat + i * nf;
      for (int k = 0; k < NF_GUIDE; k++) fo[k] = (float)(c->filt[k * n + i] - c->mean[k]);
      if (nf > NF_GUIDE) {
        fo[F_X] = (float)((x + 0.5) * c->xy_scale - c->mean[F_X]);
        fo[F_Y] = (float)((y + 0.5) * c->xy_scale - c->mean[F_Y]);
      }
      double vt = 0.0;
      for (int k = 0; k < 3; k++) {
        /* Demodulate by the pixel's own albedo: behind glass its noise is
         * the colour's and cancels. Modulate back by the prefiltered one. */
        double m = fmax(g->albedo[i * 3 + k], 0.0) + s->p.albedo_eps;
        double mh = fmax(c->filt[(F_ALBEDO + k) * n + i], 0.0) + s->p.albedo_eps;
        s->mod[i * 3 + k] = (float)mh;
        s->wdemod[i * 3 + k] = (float)(1.0 / m);
        vt += g->variance[i * 3 + k] / (m * m);
      }
      c->vt[i] = (float)(vt / 3.0);
    }
}

/* Box pass A: local mean of the demodulated variance. */
static void gen_vt(void *arg, int y, double *row) {
  commit_ctx *c = arg;
  const float *v = c->vt + (size_t)y * c->g->width;
  for (int x = 0; x < c->g->width; x++) row[x] = v[x];
}

static void use_vt(void *arg, int y, const double *sums) {
  commit_ctx *c = arg;
  regression *s = c->s;
  int w = c->g->width, h = c->g->height;
  for (int x = 0; x < w; x++) {
    size_t i = (size_t)y * w + x;
    double local = sums[x] / cv__rbox_count(x, y, w, h, s->p.radius);
    /* In (0, 1]; uniform where the whole window is noise-free. */
    double ratio = local > 0.0 ? c->vt[i] / local : 0.0;
    s->wt[i] = (float)(1.0 / (1.0 + s->p.vweight * ratio));
  }
}

/* Box pass B: weighted feature moments: w, w v~, w f (nf), w f f^T (SYM(nf)). */
static void gen_moments(void *arg, int y, double *row) {
  commit_ctx *c = arg;
  regression *s = c->s;
  int w = c->g->width, nf = s->nf, nch = c->nch;
  for (int x = 0; x < w; x++) {
    size_t i = (size_t)y * w + x;
    double *o = row + (size_t)x * nch, wt = s->wt[i], f[MAX_FEATURES];
    for (int k = 0; k < nf; k++) f[k] = s->feat[i * nf + k];
    *o++ = wt;
    *o++ = wt * c->vt[i];
    for (int k = 0; k < nf; k++) *o++ = wt * f[k];
    for (int k = 0; k < nf; k++) {
      double wf = wt * f[k];
      for (int l = k; l < nf; l++) *o++ = wf * f[l];
    }
  }
}

static void use_moments(void *arg, int y, const double *sums) {
  commit_ctx *c = arg;
  regression *s = c->s;
  int w = c->g->width, nf = s->nf, nch = c->nch;
  for (int x0 = 0; x0 < w; x0 += LANES) {
    double a[MAX_FEATURES][MAX_FEATURES][LANES];
    float *li[LANES];
    int ok[LANES];
    for (int q = 0; q < LANES; q++) {
      int x = x0 + q < w ? x0 + q : w - 1; /* the last group repeats a pixel */
      const double *sm = sums + (size_t)x * nch;
      float *rec = s->win + ((size_t)y * w + x) * s->win_stride;
      li[q] = x0 + q < w ? rec + 2 + nf : NULL;
      double mean[MAX_FEATURES];
      double inv = 1.0 / sm[0]; /* > 0: every weight is in (0, 1] */
      for (int k = 0; k < nf; k++) mean[k] = sm[2 + k] * inv;
      const double *pp = sm + 2 + nf;
      for (int k = 0; k < nf; k++)
        for (int l = k; l < nf; l++) {
          double cov = *pp++ * inv - mean[k] * mean[l];
          a[k][l][q] = a[l][k][q] = cov;
        }
      /* The ridge: features nearly constant in the window (below the
       * absolute floor) are ignored instead of fitted to the noise. */
      for (int k = 0; k < nf; k++) {
        double var = a[k][k][q] > 0.0 ? a[k][k][q] : 0.0;
        double ridge = k >= F_X ? s->p.xy_ridge * var + 1e-12 : s->p.rel_ridge * var + s->p.ridge;
        a[k][k][q] = var + ridge;
      }
      rec[0] = (float)inv;
      rec[1] = (float)(sm[1] * inv);
      for (int k = 0; k < nf; k++) rec[2 + k] = (float)mean[k];
    }
    /* Constant sizes let the compiler unroll the small loops. */
    if (nf == 9)
      cholesky_inverse_factor(a, 9, li, ok);
    else
      cholesky_inverse_factor(a, NF_GUIDE, li, ok);
    /* Only rounding could make a pivot fail (the ridge is positive): then
     * the fit falls back to the window mean. */
    for (int q = 0; q < LANES; q++)
      if (li[q] && !ok[q])
        for (int k = 0; k < SYM(nf); k++) li[q][k] = 0.0f;
  }
}

/* Box pass C: local mean of the colour variance, for the back-off. */
static void gen_variance(void *arg, int y, double *row) {
  commit_ctx *c = arg;
  int w = c->g->width;
  const float *v = c->g->variance + (size_t)y * w * 3;
  for (int i = 0; i < w * 3; i++) row[i] = v[i];
}

/* vbar: the box mean of the variance, the noise level of the residual
 * statistics over the same window. vown, the variance the blend weighs the
 * bias against: vsim^(1 - vown) (v + vown_floor vsim)^vown, a geometric mean
 * of the pixel's own variance v and its mean over feature-similar pixels
 * (vsim). A plain local mean hands a background
 * pixel beside a bright highlight the highlight's noise, so it would take a
 * poor fit; the own value alone is noisy and, at low sample counts,
 * correlated with the colour. */
static void use_variance(void *arg, int y, const double *sums) {
  commit_ctx *c = arg;
  regression *s = c->s;
  int w = c->g->width, h = c->g->height;
  double lam = s->p.vown;
  for (int x = 0; x < w; x++) {
    double inv = 1.0 / cv__rbox_count(x, y, w, h, s->p.blend_radius);
    for (int k = 0; k < 3; k++) {
      size_t i = ((size_t)y * w + x) * 3 + k;
      double vb = sums[(size_t)x * 3 + k] * inv, vo = c->g->variance[i];
      double vs = c->vsim[(size_t)k * w * h + (size_t)y * w + x];
      s->vbar[i] = (float)vb;
      /* A floor on the own value: at 16 samples a dark pixel often saw no
       * light at all (v = 0, y = 0) though its neighbours did. */
      vo += s->p.vown_floor * vs;
      /* The default exponents without pow (two calls per value are most of
       * this pass's time). */
      double vt = lam == 0.75  ? sqrt(sqrt(vs * vo) * vo)
                  : lam == 0.5 ? sqrt(vs * vo)
                               : pow(vs, 1.0 - lam) * pow(vo, lam);
      s->vown[i] = (float)(vs > 0.0 ? vt : 0.0);
    }
  }
}

/* A per-pixel buffer. Large ones are aligned to 2 MB and offered to the
 * kernel for transparent huge pages: a fresh megapixel of state is ~120k
 * small pages, and faulting them in took longer than the whole filter. */
static void *plane_alloc(size_t bytes) {
#ifdef MADV_HUGEPAGE
  const size_t huge = (size_t)2 << 20;
  if (bytes >= huge) {
    void *p = NULL;
    size_t rounded = (bytes + huge - 1) / huge * huge;
    if (posix_memalign(&p, huge, rounded) != 0) return NULL;
    madvise(p, rounded, MADV_HUGEPAGE); /* advice only: failure is harmless */
    return p;
  }
#endif
  return malloc(bytes);
}

/* (Re)allocates the per-pixel state; kept when the size is unchanged. */
static int alloc_state(regression *s, int w, int h, int nf) {
  if (s->feat && s->width == w && s->height == h && s->nf == nf) return CV_OK;
  release_buffers(s);
  size_t n = (size_t)w * (size_t)h, stride = 2 + (size_t)nf + SYM(nf), coef = 1 + 3 * ((size_t)nf + 1);
  if (n > SIZE_MAX / sizeof(float) / (stride + coef + 16)) return CV_ENOMEM;
  s->feat = plane_alloc(sizeof(float) * n * nf);
  s->wdemod = plane_alloc(sizeof(float) * n * 3);
  s->wt = plane_alloc(sizeof(float) * n);
  s->mod = plane_alloc(sizeof(float) * n * 3);
  s->win = plane_alloc(sizeof(float) * n * stride);
  s->vbar = plane_alloc(sizeof(float) * n * 3);
  s->vown = plane_alloc(sizeof(float) * n * 3);
  s->coef = plane_alloc(sizeof(float) * n * coef);
  s->fit = plane_alloc(sizeof(float) * n * 3);
  if (!s->feat || !s->wdemod || !s->wt || !s->mod || !s->win || !s->vbar || !s->vown || !s->coef || !s->fit) {
    release_buffers(s);
    return CV_ENOMEM;
  }
  s->width = w;
  s->height = h;
  s->nf = nf;
  s->win_stride = stride;
  return CV_OK;
}

/* Feature groups of the prefilter (albedo, normal, log depth) and their
 * distance floors: differences below ~sqrt(floor) in clean features are
 * smoothed, larger ones are edges. */
static const double prefilter_floor[3] = {1e-4, 1e-3, 1e-4};

static int commit(void *state, const cv_denoise_guides *g, int threads, cv_error *err) {
  regression *s = state;
  s->committed = 0;
  int w = g->width, h = g->height, nf = s->p.use_xy ? 9 : NF_GUIDE;
  size_t n = (size_t)w * (size_t)h;
  int rc = alloc_state(s, w, h, nf);
  if (rc) return cv_error_set(err, rc, NULL, 0, "regression denoiser: out of memory for %dx%d", w, h);
  commit_ctx c = {.s = s, .g = g, .nch = 2 + nf + SYM(nf)};
  cv__rbox_pool pool = {0};
  rc = CV_ENOMEM;
  c.row_sums = malloc(sizeof(double) * (size_t)h * NF_GUIDE);
  if (!c.row_sums) goto done;
  /* The commit's planes (23 per pixel) live in the execute scratch (at
   * least 25 per pixel): no allocation, no fresh pages, per commit. */
  c.raw = s->coef;
  c.filt = c.raw + n * NF_GUIDE;
  c.gvar = c.filt + n * NF_GUIDE;
  c.vsim = c.gvar + n * 3;
  c.vcol = c.vsim + n * 3;
  c.vt = c.vcol; /* vcol is not needed after the prefilter */
  if (cv__rbox_pool_init(&pool, cv__thread_count(threads), cv__rbox_scratch(w, c.nch)) != 0) goto done;

  /* Log depth needs a positive floor: a millionth of the deepest pixel. */
  float zmax = 0.0f;
  for (size_t i = 0; i < n; i++)
    if (fabsf(g->depth[i]) > zmax) zmax = fabsf(g->depth[i]);
  c.depth_floor = 1e-6 * (double)zmax + 1e-30;
  /* x, y in units of the window radius: their window variance is ~1/3 at
   * any radius, so xy_ridge means the same at every radius. */
  c.xy_scale = 1.0 / s->p.radius;

  if ((rc = cv__parallel_rows(h, threads, fill_raw, &c)) != 0) goto done;
  for (int k = 0; k < NF_GUIDE; k++) {
    double t = 0.0;
    for (int y = 0; y < h; y++) t += c.row_sums[(size_t)y * NF_GUIDE + k];
    c.mean[k] = t / (double)n;
  }
  c.mean[F_X] = 0.5 * w * c.xy_scale;
  c.mean[F_Y] = 0.5 * h * c.xy_scale;

  if (s->p.prefilter > 0) {
    cv__prefilter pf = {
        .width = w,
        .height = h,
        .radius = s->p.prefilter,
        .k = s->p.prefilter_k,
        .group_first = {F_ALBEDO, F_NORMAL, F_DEPTH},
        .group_size = {3, 3, 1},
    };
    pf.planes = NF_GUIDE + 3;
    for (int k = 0; k < NF_GUIDE; k++) {
      pf.feat[k] = pf.in[k] = c.raw + k * n;
      pf.out[k] = c.filt + k * n;
    }
    for (int k = 0; k < 3; k++) {
      pf.in[NF_GUIDE + k] = c.vcol + k * n;
      pf.out[NF_GUIDE + k] = c.vsim + k * n;
    }
    for (int q = 0; q < 3; q++) {
      pf.var[q] = c.gvar + q * n;
      pf.group_floor[q] = prefilter_floor[q];
    }
    if ((rc = cv__prefilter_run(&pf, threads)) != 0) goto done;
  } else {
    memcpy(c.filt, c.raw, sizeof(float) * n * NF_GUIDE);
    memcpy(c.vsim, c.vcol, sizeof(float) * n * 3);
  }
  if ((rc = cv__parallel_rows(h, threads, fill_pixels, &c)) != 0) goto done;

  cv__rbox_pass pa = {w, h, s->p.radius, 1, gen_vt, use_vt, &c, &pool};
  if ((rc = cv__rbox_run(&pa, threads)) != 0) goto done;
  cv__rbox_pass pb = {w, h, s->p.radius, c.nch, gen_moments, use_moments, &c, &pool};
  if ((rc = cv__rbox_run(&pb, threads)) != 0) goto done;
  cv__rbox_pass pc = {w, h, s->p.blend_radius, 3, gen_variance, use_variance, &c, &pool};
  if ((rc = cv__rbox_run(&pc, threads)) != 0) goto done;
  s->committed = 1;
  rc = CV_OK;
done:
  cv__rbox_pool_free(&pool);
  free(c.row_sums);
  if (rc) return cv_error_set(err, rc, NULL, 0, "regression denoiser: out of memory");
  return CV_OK;
}

/* ---- execute ---- */

/* Smooth positive part of x, of width `width` (>= 0). */
static double soft_pos(double x, double width) { return 0.5 * (x + sqrt(x * x + width * width)); }

typedef struct exec_ctx {
  regression *s;
  const float *color;
  float *out;
} exec_ctx;

/* Pass 1 input: w y~ (3), w y~ f (3 per feature; index 3 + 3k + c) and
 * w y~^2 (3, at the end). */
static void gen_colour(void *arg, int y, double *row) {
  exec_ctx *e = arg;
  regression *s = e->s;
  int w = s->width, nf = s->nf, nch = NC1(nf);
  for (int x = 0; x < w; x++) {
    size_t i = (size_t)y * w + x;
    double *o = row + (size_t)x * nch, q[3];
    const float *f = s->feat + i * nf;
    for (int c = 0; c < 3; c++) {
      double yd = (double)e->color[i * 3 + c] * s->wdemod[i * 3 + c];
      o[c] = q[c] = yd * s->wt[i];
      o[nch - 3 + c] = q[c] * yd;
    }
    for (int k = 0; k < nf; k++)
      for (int c = 0; c < 3; c++) o[3 + 3 * k + c] = q[c] * f[k];
  }
}

/* Pass 1 output: each window's confidence g and g times its coefficients
 * b (3) and a (3 per feature). */
static void use_colour(void *arg, int y, const double *sums) {
  exec_ctx *e = arg;
  regression *s = e->s;
  int w = s->width, nf = s->nf, nch = NC1(nf);
  for (int x = 0; x < w; x++) {
    size_t i = (size_t)y * w + x;
    const double *sm = sums + (size_t)x * nch;
    const float *rec = s->win + i * s->win_stride, *fm = rec + 2, *li = rec + 2 + nf;
    double inv = rec[0], mean[3], cov[MAX_FEATURES][3], a[MAX_FEATURES][3] = {{0}};
    for (int c = 0; c < 3; c++) mean[c] = sm[c] * inv;
    for (int k = 0; k < nf; k++)
      for (int c = 0; c < 3; c++) cov[k][c] = sm[3 + 3 * k + c] * inv - fm[k] * mean[c];
    /* a = L^-T (L^-1 cov), L^-1 packed by rows. */
    const float *row = li;
    for (int k = 0; k < nf; k++) {
      double z0 = 0.0, z1 = 0.0, z2 = 0.0;
      for (int j = 0; j <= k; j++) {
        z0 += row[j] * cov[j][0];
        z1 += row[j] * cov[j][1];
        z2 += row[j] * cov[j][2];
      }
      for (int j = 0; j <= k; j++) {
        a[j][0] += row[j] * z0;
        a[j][1] += row[j] * z1;
        a[j][2] += row[j] * z2;
      }
      row += k + 1;
    }
    /* Confidence: the fit's residual variance against the window's noise
     * (both demodulated, pooled over RGB). Windows the linear model does
     * not fit (across objects, highlights) lend less to their pixels. */
    double resid = 0.0;
    for (int c = 0; c < 3; c++) {
      double r = sm[nch - 3 + c] * inv - mean[c] * mean[c];
      for (int k = 0; k < nf; k++) r -= a[k][c] * cov[k][c];
      resid += r;
    }
    double noise = 3.0 * rec[1] + 1e-30, g = 1.0;
    if (s->p.fit_weight > 0.0)
      g = noise / (noise + s->p.fit_weight * soft_pos(resid - noise, 0.5 * noise)) + 1e-6;
    float *o = s->coef + i * (size_t)NC2(nf);
    o[0] = (float)g;
    for (int c = 0; c < 3; c++) {
      double b = mean[c];
      for (int k = 0; k < nf; k++) b -= a[k][c] * fm[k];
      o[1 + c] = (float)(g * b);
    }
    for (int k = 0; k < nf; k++)
      for (int c = 0; c < 3; c++) o[4 + 3 * k + c] = (float)(g * a[k][c]);
  }
}

static void gen_coef(void *arg, int y, double *row) {
  exec_ctx *e = arg;
  regression *s = e->s;
  size_t n = (size_t)s->width * NC2(s->nf);
  const float *c = s->coef + (size_t)y * n;
  for (size_t i = 0; i < n; i++) row[i] = c[i];
}

/* Pass 2 output: the confidence-weighted mean fit of the windows holding
 * the pixel, remodulated. */
static void use_coef(void *arg, int y, const double *sums) {
  exec_ctx *e = arg;
  regression *s = e->s;
  int w = s->width, nf = s->nf, nch = NC2(nf);
  for (int x = 0; x < w; x++) {
    size_t i = (size_t)y * w + x;
    const double *sm = sums + (size_t)x * nch;
    const float *f = s->feat + i * nf;
    double inv = 1.0 / sm[0]; /* > 0: every confidence is in (0, 1] */
    for (int c = 0; c < 3; c++) {
      double r = sm[1 + c];
      for (int k = 0; k < nf; k++) r += sm[4 + 3 * k + c] * f[k];
      s->fit[i * 3 + c] = (float)(r * inv * s->mod[i * 3 + c]);
    }
  }
}

/* Pass 3 input: residual of the fit and its square (r[3], r^2[3]). */
static void gen_residual(void *arg, int y, double *row) {
  exec_ctx *e = arg;
  regression *s = e->s;
  size_t off = (size_t)y * s->width * 3;
  for (int x = 0; x < s->width; x++)
    for (int c = 0; c < 3; c++) {
      double d = (double)s->fit[off + 3 * x + c] - e->color[off + 3 * x + c];
      row[6 * x + c] = d;
      row[6 * x + 3 + c] = d * d;
    }
}

/* Pass 3 output: out = y + t (R - y). */
static void use_residual(void *arg, int y, const double *sums) {
  exec_ctx *e = arg;
  regression *s = e->s;
  int w = s->width, h = s->height;
  double kb = s->p.backoff, alpha = s->p.bias_mean, beta = s->p.bias_square, soft = s->p.softness;
  double margin = s->p.margin;
  for (int x = 0; x < w; x++) {
    double count = cv__rbox_count(x, y, w, h, s->p.blend_radius), inv = 1.0 / count;
    for (int c = 0; c < 3; c++) {
      size_t i = ((size_t)y * w + x) * 3 + c;
      double vb = s->vbar[i], vo = s->vown[i];
      double yv = e->color[i], ri = (double)s->fit[i] - yv;
      double mr = sums[(size_t)x * 6 + c] * inv, mr2 = sums[(size_t)x * 6 + 3 + c] * inv;
      /* Two bias estimates: the squared mean residual (noise averages out
       * of it, ~vbar/N; misses bias that changes sign within the window)
       * and the mean squared residual in excess of the noise (catches that,
       * but is noisier). Neither subtracts at a kink: alpha N mr^2 is a
       * plain polynomial, P is smooth. */
      double bias2 = alpha * count * mr * mr + beta * soft_pos(mr2 - margin * vb, soft * vb);
      double den = vo + kb * bias2;
      double t = den > 0.0 ? vo / den : 0.0;
      double o = yv + t * ri;
      /* Only a colour near FLT_MAX can overflow the float coefficients;
       * then the pixel keeps its input rather than turn into Inf or NaN. */
      e->out[i] = isfinite(o) && fabs(o) <= FLT_MAX ? (float)o : (float)yv;
    }
  }
}

static void copy_fit(void *arg, int y0, int y1) {
  exec_ctx *e = arg;
  size_t a = (size_t)y0 * e->s->width * 3, b = (size_t)y1 * e->s->width * 3;
  for (size_t i = a; i < b; i++) e->out[i] = isfinite(e->s->fit[i]) ? e->s->fit[i] : e->color[i];
}

static int execute(void *state, const float *color, float *out, int threads) {
  regression *s = state;
  if (!s->committed) return CV_EINVAL;
  int w = s->width, h = s->height, nf = s->nf;
  cv__rbox_pool pool;
  if (cv__rbox_pool_init(&pool, cv__thread_count(threads), cv__rbox_scratch(w, NC1(nf))) != 0) return CV_ENOMEM;
  exec_ctx e = {s, color, out};
  cv__rbox_pass p1 = {w, h, s->p.radius, NC1(nf), gen_colour, use_colour, &e, &pool};
  cv__rbox_pass p2 = {w, h, s->p.radius, NC2(nf), gen_coef, use_coef, &e, &pool};
  cv__rbox_pass p3 = {w, h, s->p.blend_radius, 6, gen_residual, use_residual, &e, &pool};
  int rc = cv__rbox_run(&p1, threads);
  if (!rc) rc = cv__rbox_run(&p2, threads);
  if (!rc) rc = s->p.backoff > 0.0 ? cv__rbox_run(&p3, threads) : cv__parallel_rows(h, threads, copy_fit, &e);
  cv__rbox_pool_free(&pool);
  return rc;
}

const cv__denoiser_impl cv__denoiser_regression = {"regression", create, set_param, commit, execute, destroy};
