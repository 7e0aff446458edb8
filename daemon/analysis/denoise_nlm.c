/* denoise_nlm.c: the "nlm" denoiser: a joint non-local-means filter on the
 * albedo-demodulated colour with variance-normalised patch distances
 * (Rousselle et al. 2012) times cross-bilateral feature weights on albedo,
 * normal and depth (Rousselle et al. 2013), the features prefiltered at
 * commit (nlm_prefilter.c).
 *
 * D(y) must be smooth in the colour y (METHOD.md 3): everything that depends
 * on y -- the colour distance and its weight -- goes through smooth
 * functions only; max/min/thresholds appear only on quantities fixed at
 * commit (features, variances). The weight of a neighbour q of p is
 *
 *   w = exp(-F(p,q) - (C + sqrt(C^2 + 1)) / 2)
 *
 * with F the feature distance and C the variance-normalised colour distance
 * (a patch term plus a centre-pixel term, see scale_rows). The hyperbola
 * is a smooth max(C, 0): w ~ exp(-C) for dissimilar patches and ~1 for
 * patches equal within their noise (C < 0), with no kink. The output is
 * sum w u_q / sum w, multiplied back by the albedo: linear in y for fixed
 * weights, so textures stay sharp. With zero variance C is a difference over
 * a tiny epsilon, so only identical patches mix: the identity.
 *
 * The work is done in tiles: for each tile and each window offset the
 * per-pixel distance, its separable box sum and the weights live in small
 * stack buffers, so memory is a fixed number of image-sized planes (made at
 * commit) and every output pixel depends only on the input and its tile's
 * fixed geometry: the same bits on any thread count. */

/* Lets GCC if-convert (and so vectorise) the selects in the inner loops; we
 * never enable floating-point traps. Changes no results: values are the same
 * IEEE operations in the same order. No FMA contraction, so the AVX2 and
 * baseline builds of the tile loop (CV__NLM_CLONES) give the same bits. */
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("no-trapping-math", "fp-contract=off")
#endif

#include "denoise_impl.h"
#include "nlm_prefilter.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define MAX_RADIUS 15
#define MAX_PATCH 4
#define MAX_VAR_RADIUS 3
#define TILE_W 64
#define TILE_H 32
#define EXT_W (TILE_W + 2 * MAX_PATCH)
#define EXT_H (TILE_H + 2 * MAX_PATCH)

/* The colour distance's denominator floor: small enough that with zero
 * variance any visible difference gives a zero weight (the identity), large
 * enough to stay a normal float. */
#define COLOR_EPS 1e-20f
/* Variances above this are clamped at commit so sums of them stay finite. */
#define VAR_MAX 1e30f
/* Demodulated colour beyond this saturates (only reachable from colours near
 * FLT_MAX); keeps differences of two such values finite. */
#define COLOR_MAX 1e37f

typedef struct nlm_params {
  int radius;          /* search window radius */
  int patch;           /* patch radius */
  int var_radius;      /* radius of the colour variance's median */
  int feature_radius;  /* window radius of the feature prefilter (0 = none) */
  int feature_patch;   /* patch radius of the feature prefilter */
  double feature_k;    /* strength of the feature prefilter */
  double k;            /* colour strength: patch distances in units of 2 k^2 v */
  double k_center;     /* the same for the centre pixel's own distance */
  double sigma_albedo; /* albedo difference (summed squared over RGB) scale */
  double sigma_normal; /* normal difference scale */
  double sigma_depth;  /* depth difference in units of the local depth gradient */
  double depth_tol;    /* relative depth difference always tolerated */
  double albedo_eps;   /* demodulation: colour / (albedo + albedo_eps) */
} nlm_params;

enum {
  P_M0,
  P_M1,
  P_M2, /* demodulation factor clamp(albedo,0,1) + eps */
  P_CR,
  P_CR0, /* colour distance scales: patch and centre */
  P_A0,
  P_A1,
  P_A2, /* albedo (prefiltered) */
  P_N0,
  P_N1,
  P_N2, /* normal (prefiltered) */
  P_Z,  /* depth (prefiltered) */
  P_RA,
  P_RN, /* 1 / (sigma^2 + V_p): albedo and normal */
  P_CZ,
  P_GZ, /* depth denominator: cz + |offset|^2 gz */
  P_U0,
  P_U1,
  P_U2, /* execute scratch: demodulated colour */
  NUM_PLANES
};

/* Commit-time scratch planes. The first 12 live in main planes that are
 * written only after the features are prepared (fewer fresh pages). */
enum {
  T_F0,              /* 7 raw features: albedo RGB, normal XYZ, depth */
  T_FV0 = T_F0 + 7,  /* their variances per channel */
  T_RED = T_FV0 + 7, /* prefilter variance reduction, then the colour variance */
  T_VA,
  T_VN,
  T_VZ, /* the features' remaining variances, summed over channels */
  NUM_TEMP
};
static const int temp_in_main[] = {P_U0, P_U1,  P_U2, P_M0, P_M1, P_M2,
                                   P_CR, P_CR0, P_RA, P_RN, P_CZ, P_GZ};
#define NUM_TEMP_IN_MAIN ((int)(sizeof temp_in_main / sizeof temp_in_main[0]))
#define NUM_TEMP_OWN (NUM_TEMP - NUM_TEMP_IN_MAIN)

typedef struct nlm_state {
  nlm_params prm;
  cv__nlm_geom g;
  size_t plane_size;
  float *buf;
  float *pl[NUM_PLANES];
} nlm_state;

static void *create(void) {
  nlm_state *s = calloc(1, sizeof *s);
  if (!s) return NULL;
  s->prm.radius = 6;
  s->prm.patch = 2;
  s->prm.var_radius = 1;
  s->prm.feature_radius = 2;
  s->prm.feature_patch = 1;
  s->prm.feature_k = 2.0;
  s->prm.k = 0.8;
  s->prm.k_center = 6.0;
  s->prm.sigma_albedo = 0.3;
  s->prm.sigma_normal = 0.3;
  s->prm.sigma_depth = 2.0;
  s->prm.depth_tol = 0.02;
  s->prm.albedo_eps = 0.05;
  return s;
}

static void release_planes(nlm_state *s) {
  free(s->buf);
  s->buf = NULL;
  memset(s->pl, 0, sizeof s->pl);
}

static void destroy(void *state) {
  nlm_state *s = state;
  if (!s) return;
  release_planes(s);
  free(s);
}

static int set_param(void *state, const char *name, double v, cv_error *err) {
  nlm_state *s = state;
  struct {
    const char *name;
    int is_int;
    double lo, hi;
    int *ip;
    double *dp;
  } table[] = {
      {"radius", 1, 1, MAX_RADIUS, &s->prm.radius, NULL},
      {"patch", 1, 0, MAX_PATCH, &s->prm.patch, NULL},
      {"var_radius", 1, 0, MAX_VAR_RADIUS, &s->prm.var_radius, NULL},
      {"feature_radius", 1, 0, MAX_RADIUS, &s->prm.feature_radius, NULL},
      {"feature_patch", 1, 0, MAX_PATCH, &s->prm.feature_patch, NULL},
      {"feature_k", 0, 0.01, 100, NULL, &s->prm.feature_k},
      {"k", 0, 0.01, 100, NULL, &s->prm.k},
      {"k_center", 0, 0.01, 1e4, NULL, &s->prm.k_center},
      {"sigma_albedo", 0, 1e-4, 1e4, NULL, &s->prm.sigma_albedo},
      {"sigma_normal", 0, 1e-4, 1e4, NULL, &s->prm.sigma_normal},
      {"sigma_depth", 0, 1e-4, 1e4, NULL, &s->prm.sigma_depth},
      {"depth_tolerance", 0, 0, 1e4, NULL, &s->prm.depth_tol},
      {"albedo_eps", 0, 1e-4, 1, NULL, &s->prm.albedo_eps},
  };
  for (size_t i = 0; i < sizeof table / sizeof table[0]; i++) {
    if (strcmp(name, table[i].name) != 0) continue;
    if (!(v >= table[i].lo && v <= table[i].hi) || (table[i].is_int && v != floor(v)))
      return cv_error_set(err, CV_EINVAL, NULL, 0,
                          "nlm: parameter '%s' must be %s in [%g, %g], got %g", name,
                          table[i].is_int ? "an integer" : "a number", table[i].lo, table[i].hi, v);
    if (table[i].ip)
      *table[i].ip = (int)v;
    else
      *table[i].dp = v;
    return CV_OK;
  }
  return cv_error_set(
      err, CV_EINVAL, NULL, 0,
      "nlm: unknown parameter '%s' (have: radius, patch, var_radius, feature_radius, "
      "feature_patch, feature_k, k, k_center, sigma_albedo, sigma_normal, sigma_depth, "
      "depth_tolerance, albedo_eps)",
      name);
}

static inline size_t pidx(const nlm_state *s, int x, int y) { return cv__nlm_idx(&s->g, x, y); }

static float to_float(double v) {
  if (v > FLT_MAX) return FLT_MAX;
  if (v < -FLT_MAX) return -FLT_MAX;
  return (float)v;
}

static float clamp_var(double v) { return v > VAR_MAX ? VAR_MAX : (float)v; }

#define SORT2(a, b)            \
  do {                         \
    float lo_ = a < b ? a : b; \
    b = a < b ? b : a;         \
    a = lo_;                   \
  } while (0)

/* Median of the (2r+1)^2 neighbourhood (r <= border) of pixel (x, y) of
 * a padded plane; for r = 1 a branch-free network (Paeth's median of 9). */
static float median_at(const nlm_state *s, const float *src, int x, int y, int r) {
  if (r == 1) {
    const float *a = src + pidx(s, x - 1, y - 1), *b = a + s->g.pw, *c = b + s->g.pw;
    float p0 = a[0], p1 = a[1], p2 = a[2], p3 = b[0], p4 = b[1], p5 = b[2], p6 = c[0], p7 = c[1],
          p8 = c[2];
    SORT2(p1, p2);
    SORT2(p4, p5);
    SORT2(p7, p8);
    SORT2(p0, p1);
    SORT2(p3, p4);
    SORT2(p6, p7);
    SORT2(p1, p2);
    SORT2(p4, p5);
    SORT2(p7, p8);
    SORT2(p0, p3);
    SORT2(p5, p8);
    SORT2(p4, p7);
    SORT2(p3, p6);
    SORT2(p1, p4);
    SORT2(p2, p5);
    SORT2(p4, p7);
    SORT2(p4, p2);
    SORT2(p6, p4);
    SORT2(p4, p2);
    return p4;
  }
  float win[(2 * MAX_VAR_RADIUS + 1) * (2 * MAX_VAR_RADIUS + 1)];
  int k = 0;
  for (int j = -r; j <= r; j++) {
    const float *row = src + pidx(s, x, y + j);
    for (int i = -r; i <= r; i++) { /* insertion sort, at most 49 values */
      float v = row[i];
      int at = k++;
      for (; at > 0 && win[at - 1] > v; at--) win[at] = win[at - 1];
      win[at] = v;
    }
  }
  return win[k / 2];
}

typedef struct scale_ctx {
  nlm_state *s;
  float *const *tmp;
} scale_ctx;

/* The per-pixel scales of the colour and feature distances, rows [y0, y1).
 *
 * Colour, from the raw demodulated variance summed over channels
 * (tmp[T_RED]). The patch term compares sums over the patch: sum
 * (u_p - u_q)^2 against twice the patch's summed variance (the expected sum
 * for equal means), in units of k^2. As a ratio of sums rather than a sum of
 * ratios, a converged (zero-variance) pixel inside the patch, such as the
 * sky between small objects, adds its small difference instead of vetoing
 * the match; and the summed variance steadies the noisy per-pixel estimates
 * (METHOD.md 8.7). The centre term compares the pixel itself against its
 * own variance, with a looser k_center: it rejects what the patch sum would
 * let through because the patch's variance is large, a dark pixel's
 * neighbour on a bright, noisy emitter. Its variance is the larger of the
 * pixel's own and the median of its neighbourhood, so a pixel whose few
 * samples happened to agree (zero variance by chance) is not frozen, and a
 * firefly keeps its own variance and so accepts its neighbours. With zero
 * variance both terms are differences over a tiny epsilon: the identity.
 *
 * Features: albedo and normal distances in units of sigma^2 plus their
 * remaining variance; depth in units of what a slanted surface changes by
 * over the offset (the local gradient) plus a relative tolerance. */
static void scale_rows(void *ctx, int y0, int y1) {
  const scale_ctx *e = ctx;
  nlm_state *s = e->s;
  float *const *tmp = e->tmp;
  const nlm_params *p = &s->prm;
  const int P = p->patch, w = s->g.width;
  const double k2 = 2.0 * p->k * p->k, kc2 = 2.0 * p->k_center * p->k_center;
  const double sa2 = p->sigma_albedo * p->sigma_albedo, sn2 = p->sigma_normal * p->sigma_normal,
               sz2 = p->sigma_depth * p->sigma_depth, tol2 = p->depth_tol * p->depth_tol;
  const float *vsum = tmp[T_RED], *z = s->pl[P_Z];
  const size_t pw = (size_t)s->g.pw;
  for (int y = y0; y < y1; y++)
    for (int x = 0; x < w; x++) {
      size_t q = pidx(s, x, y);
      double vp = 0;
      for (int j = -P; j <= P; j++) {
        const float *row = vsum + pidx(s, x, y + j);
        for (int i = -P; i <= P; i++) vp += row[i];
      }
      double raw = vsum[q], med = median_at(s, vsum, x, y, p->var_radius),
             own = raw > med ? raw : med;
      /* Scales stay above FLT_MIN, so an infinite distance times a scale
       * is never 0 * inf. */
      double rp = 1.0 / (COLOR_EPS + k2 * vp), r0 = 1.0 / (COLOR_EPS + kc2 * own);
      s->pl[P_CR][q] = (float)(rp < 1e-37 ? 1e-37 : rp);
      s->pl[P_CR0][q] = (float)(r0 < 1e-37 ? 1e-37 : r0);

      s->pl[P_RA][q] = to_float(1.0 / (sa2 + tmp[T_VA][q]));
      s->pl[P_RN][q] = to_float(1.0 / (sn2 + tmp[T_VN][q]));
      /* The smaller one-sided difference per axis, so a silhouette does
       * not count as a gradient. */
      double zc = z[q];
      double gx0 = zc - z[q - 1], gx1 = z[q + 1] - zc;
      double gy0 = zc - z[q - pw], gy1 = z[q + pw] - zc;
      double gx = fabs(gx0) < fabs(gx1) ? gx0 : gx1, gy = fabs(gy0) < fabs(gy1) ? gy0 : gy1;
      /* Bounded so that cz + |offset|^2 gz stays finite: an infinite depth
       * difference over it is then infinite, never inf / inf. */
      double cz = sz2 * tol2 * zc * zc + tmp[T_VZ][q], gz = sz2 * (gx * gx + gy * gy);
      s->pl[P_CZ][q] = (float)(cz < 1e-30 ? 1e-30 : cz > 1e30 ? 1e30 : cz);
      s->pl[P_GZ][q] = (float)(gz > 1e30 ? 1e30 : gz);
    }
}

typedef struct commit_ctx {
  nlm_state *s;
  const cv_denoise_guides *gd;
  float *const *tmp;
  int prefiltered; /* tmp[T_RED] holds the prefilter's variance reduction */
} commit_ctx;

static const int feature_first[3] = {0, 3, 6}, feature_count[3] = {3, 3, 1};

/* Rows [y0, y1) of the raw features and their per-channel variances into
 * the scratch planes, and the variances summed per feature (T_VA..T_VZ). */
static void load_rows(void *ctx, int y0, int y1) {
  const commit_ctx *e = ctx;
  const nlm_state *s = e->s;
  const cv_denoise_guides *gd = e->gd;
  const float *src[3] = {gd->albedo, gd->normal, gd->depth};
  const float *srcv[3] = {gd->albedo_variance, gd->normal_variance, gd->depth_variance};
  const int w = s->g.width;
  for (int y = y0; y < y1; y++)
    for (int x = 0; x < w; x++) {
      size_t i = (size_t)y * (size_t)w + (size_t)x, q = pidx(s, x, y);
      for (int f = 0; f < 3; f++) {
        double sum = 0;
        for (int c = 0; c < feature_count[f]; c++) {
          size_t k = (size_t)feature_count[f] * i + (size_t)c;
          float v = srcv[f] ? clamp_var(srcv[f][k]) : 0.0f;
          e->tmp[T_F0 + feature_first[f] + c][q] = src[f][k];
          e->tmp[T_FV0 + feature_first[f] + c][q] = v;
          sum += v;
        }
        e->tmp[T_VA + f][q] = clamp_var(sum);
      }
    }
}

/* Rows [y0, y1): the features' remaining variance V sum w^2 / (sum w)^2;
 * the demodulation factor from the (prefiltered) albedo; the raw
 * demodulated colour variance summed over channels, into T_RED (after its
 * pixel's reduction has been read). */
static void demod_rows(void *ctx, int y0, int y1) {
  const commit_ctx *e = ctx;
  nlm_state *s = e->s;
  float *const *tmp = e->tmp;
  const float aeps = (float)s->prm.albedo_eps;
  const int w = s->g.width;
  for (int y = y0; y < y1; y++)
    for (int x = 0; x < w; x++) {
      size_t i = (size_t)y * (size_t)w + (size_t)x, q = pidx(s, x, y);
      if (e->prefiltered)
        for (int f = 0; f < 3; f++) tmp[T_VA + f][q] *= tmp[T_RED][q];
      double sum = 0;
      for (int c = 0; c < 3; c++) {
        float a = s->pl[P_A0 + c][q];
        float m = (a < 0 ? 0 : a > 1 ? 1 : a) + aeps;
        s->pl[P_M0 + c][q] = m;
        sum += (double)e->gd->variance[3 * i + c] / ((double)m * m);
      }
      tmp[T_RED][q] = clamp_var(sum);
    }
}

/* The features the filter uses (P_A0..P_Z), prefiltered where the guides
 * give their variance. */
static int prepare_features(nlm_state *s, commit_ctx *e, int threads) {
  const cv_denoise_guides *gd = e->gd;
  float *const *tmp = e->tmp;
  int rc = cv__parallel_rows(s->g.height, threads, load_rows, e);
  if (rc) return rc;
  for (int i = 0; i < 7; i++) {
    cv__nlm_pad(&s->g, tmp[T_F0 + i]);
    cv__nlm_pad(&s->g, tmp[T_FV0 + i]);
  }
  /* Only channels with a variance take part: one without would veto every
   * neighbour that differs in it. */
  const float *srcv[3] = {gd->albedo_variance, gd->normal_variance, gd->depth_variance};
  const float *val[7];
  float *var[7], *out[7];
  int nch = 0;
  for (int f = 0; f < 3; f++)
    for (int c = 0; c < feature_count[f]; c++) {
      int j = feature_first[f] + c;
      if (srcv[f] && s->prm.feature_radius > 0) {
        val[nch] = tmp[T_F0 + j];
        var[nch] = tmp[T_FV0 + j];
        out[nch++] = s->pl[P_A0 + j];
      } else {
        memcpy(s->pl[P_A0 + j], tmp[T_F0 + j], sizeof(float) * s->plane_size);
      }
    }
  e->prefiltered = nch > 0;
  if (nch == 0) return CV_OK;
  return cv__nlm_prefilter(&s->g, nch, val, var, out, tmp[T_RED], s->prm.feature_radius,
                           s->prm.feature_patch, s->prm.feature_k, threads);
}

static int commit(void *state, const cv_denoise_guides *gd, int threads, cv_error *err) {
  nlm_state *s = state;
  const nlm_params *p = &s->prm;
  int border = p->radius + p->patch;
  if (border < p->feature_radius + p->feature_patch) border = p->feature_radius + p->feature_patch;
  if (border < p->var_radius) border = p->var_radius;
  if (border < 1) border = 1;
  cv__nlm_geom g = {gd->width, gd->height, border, gd->width + 2 * border, gd->height + 2 * border};
  size_t plane_size = (size_t)g.pw * (size_t)g.ph;
  if (plane_size > SIZE_MAX / sizeof(float) / (NUM_PLANES + NUM_TEMP_OWN))
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "nlm: image too large");
  /* The planes are kept from the last commit of the same geometry: a
   * render re-commits every pass, and fresh pages cost more than the work. */
  if (s->buf && (plane_size != s->plane_size || memcmp(&g, &s->g, sizeof g) != 0))
    release_planes(s);
  s->g = g;
  s->plane_size = plane_size;
  if (!s->buf) s->buf = malloc(s->plane_size * sizeof(float) * NUM_PLANES);
  float *tbuf = malloc(s->plane_size * sizeof(float) * NUM_TEMP_OWN);
  if (!s->buf || !tbuf) {
    free(tbuf);
    release_planes(s);
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "nlm: out of memory for %dx%d", g.width, g.height);
  }
  for (int i = 0; i < NUM_PLANES; i++) s->pl[i] = s->buf + (size_t)i * s->plane_size;
  float *tmp[NUM_TEMP];
  for (int i = 0; i < NUM_TEMP; i++)
    tmp[i] = i < NUM_TEMP_IN_MAIN ? s->pl[temp_in_main[i]]
                                  : tbuf + (size_t)(i - NUM_TEMP_IN_MAIN) * s->plane_size;

  commit_ctx cc = {s, gd, tmp, 0};
  int rc = prepare_features(s, &cc, threads);
  if (rc == CV_OK) rc = cv__parallel_rows(g.height, threads, demod_rows, &cc);
  if (rc) {
    free(tbuf);
    release_planes(s);
    return cv_error_set(err, rc, NULL, 0, "nlm: out of memory preparing the features");
  }
  for (int c = 0; c < 3; c++) cv__nlm_pad(&s->g, s->pl[P_M0 + c]);
  cv__nlm_pad(&s->g, tmp[T_RED]);
  scale_ctx sc = {s, tmp};
  rc = cv__parallel_rows(g.height, threads, scale_rows, &sc);
  free(tbuf);
  if (rc) {
    release_planes(s);
    return cv_error_set(err, rc, NULL, 0, "nlm: cannot start threads");
  }
  int planes[] = {P_CR, P_CR0, P_RA, P_RN, P_CZ, P_GZ};
  for (size_t i = 0; i < sizeof planes / sizeof planes[0]; i++)
    cv__nlm_pad(&s->g, s->pl[planes[i]]);
  return CV_OK;
}

typedef struct exec_ctx {
  const nlm_state *s;
  float *out;
  int tiles_x, tiles_y;
} exec_ctx;

/* One tile: for every window offset, the squared colour differences over
 * the tile plus the patch margin, their separable patch sums, the weights
 * and the double accumulators, all in stack buffers (about 90 KB). */
CV__NLM_CLONES static void filter_tile(const exec_ctx *e, int tile) {
  const nlm_state *s = e->s;
  const int R = s->prm.radius, P = s->prm.patch, W = s->g.width, H = s->g.height;
  const int tx0 = (tile % e->tiles_x) * TILE_W, ty0 = (tile / e->tiles_x) * TILE_H;
  const int tw = tx0 + TILE_W <= W ? TILE_W : W - tx0, th = ty0 + TILE_H <= H ? TILE_H : H - ty0;
  const int ew = tw + 2 * P, eh = th + 2 * P, pn = 2 * P + 1;
  const ptrdiff_t pw = s->g.pw;

  float dist[EXT_H * EXT_W];
  float hsum[EXT_H * TILE_W];
  float csum[TILE_W];
  double acc_w[TILE_H * TILE_W], acc_u[3][TILE_H * TILE_W];
  memset(acc_w, 0, sizeof acc_w);
  memset(acc_u, 0, sizeof acc_u);

  const float *U0 = s->pl[P_U0], *U1 = s->pl[P_U1], *U2 = s->pl[P_U2];
  const float *CR = s->pl[P_CR], *CR0 = s->pl[P_CR0];
  /* C = (S - 2V) / (eps + 2 k^2 V) = r (S + 2 eps / 2k^2) - 1 / k^2 with
   * r = 1 / (eps + 2 k^2 V): the subtracted expectation needs no plane. */
  const float k2 = (float)(2.0 * s->prm.k * s->prm.k),
              kc2 = (float)(2.0 * s->prm.k_center * s->prm.k_center);
  const float e1 = 2.0f * COLOR_EPS / k2, e0 = 2.0f * COLOR_EPS / kc2, ck = 2.0f / k2 + 2.0f / kc2;
  const float *A0 = s->pl[P_A0], *A1 = s->pl[P_A1], *A2 = s->pl[P_A2];
  const float *N0 = s->pl[P_N0], *N1 = s->pl[P_N1], *N2 = s->pl[P_N2];
  const float *Z = s->pl[P_Z];
  const float *RA = s->pl[P_RA], *RN = s->pl[P_RN], *CZ = s->pl[P_CZ], *GZ = s->pl[P_GZ];

  for (int dy = -R; dy <= R; dy++)
    for (int dx = -R; dx <= R; dx++) {
      const ptrdiff_t qo = dy * pw + dx;
      const float o2 = (float)(dx * dx + dy * dy);
      /* Per-pixel colour distance over the tile plus the patch margin. */
      for (int yy = 0; yy < eh; yy++) {
        size_t b = pidx(s, tx0 - P, ty0 - P + yy);
        const float *restrict up0 = U0 + b, *restrict up1 = U1 + b, *restrict up2 = U2 + b;
        const float *restrict uq0 = U0 + b + qo, *restrict uq1 = U1 + b + qo,
                              *restrict uq2 = U2 + b + qo;
        float *restrict d = dist + yy * EXT_W;
        for (int x = 0; x < ew; x++) {
          float t0 = up0[x] - uq0[x], t1 = up1[x] - uq1[x], t2 = up2[x] - uq2[x];
          d[x] = t0 * t0 + t1 * t1 + t2 * t2;
        }
      }
      cv__nlm_horizontal_sums(dist, EXT_W, hsum, TILE_W, eh, tw, pn);
      /* Vertical patch sums, weights, accumulation. */
      for (int ty = 0; ty < th; ty++) {
        int y = ty0 + ty;
        if (y + dy < 0 || y + dy >= H) continue;
        int xa = tx0 > -dx ? tx0 : -dx, xb = tx0 + tw < W - dx ? tx0 + tw : W - dx;
        if (xa >= xb) continue;
        size_t b = pidx(s, xa, y);
        int i0 = xa - tx0, n = xb - xa;
        const float *restrict hs = hsum + ty * TILE_W + i0;
        const float *restrict uq0 = U0 + b + qo, *restrict uq1 = U1 + b + qo,
                              *restrict uq2 = U2 + b + qo;
        const float *restrict ap0 = A0 + b, *restrict ap1 = A1 + b, *restrict ap2 = A2 + b;
        const float *restrict aq0 = A0 + b + qo, *restrict aq1 = A1 + b + qo,
                              *restrict aq2 = A2 + b + qo;
        const float *restrict np0 = N0 + b, *restrict np1 = N1 + b, *restrict np2 = N2 + b;
        const float *restrict nq0 = N0 + b + qo, *restrict nq1 = N1 + b + qo,
                              *restrict nq2 = N2 + b + qo;
        const float *restrict zp = Z + b, *restrict zq = Z + b + qo;
        const float *restrict ra = RA + b, *restrict rn = RN + b, *restrict cz = CZ + b,
                              *restrict gz = GZ + b;
        double *restrict aw = acc_w + ty * TILE_W + i0;
        double *restrict au0 = acc_u[0] + ty * TILE_W + i0,
                         *restrict au1 = acc_u[1] + ty * TILE_W + i0,
                         *restrict au2 = acc_u[2] + ty * TILE_W + i0;
        for (int x = 0; x < n; x++) csum[x] = hs[x];
        for (int j = 1; j < pn; j++)
          for (int x = 0; x < n; x++) csum[x] += hs[x + j * TILE_W];
        const float *restrict dc = dist + (ty + P) * EXT_W + P + i0;
        const float *restrict cr = CR + b, *restrict cr0 = CR0 + b;
        for (int x = 0; x < n; x++) {
          float C = (csum[x] + e1) * cr[x] + (dc[x] + e0) * cr0[x] - ck;
          float t0 = ap0[x] - aq0[x], t1 = ap1[x] - aq1[x], t2 = ap2[x] - aq2[x];
          float fa = (t0 * t0 + t1 * t1 + t2 * t2) * ra[x];
          t0 = np0[x] - nq0[x];
          t1 = np1[x] - nq1[x];
          t2 = np2[x] - nq2[x];
          float fn = (t0 * t0 + t1 * t1 + t2 * t2) * rn[x];
          t0 = zp[x] - zq[x];
          float fz = t0 * t0 / (cz[x] + o2 * gz[x]);
          /* Smooth max(C, 0): (C + sqrt(C^2 + 1)) / 2. */
          float wgt = cv__nlm_exp_neg(-(fa + fn + fz) - 0.5f * (C + sqrtf(C * C + 1.0f)));
          aw[x] += wgt;
          au0[x] += (double)wgt * uq0[x];
          au1[x] += (double)wgt * uq1[x];
          au2[x] += (double)wgt * uq2[x];
        }
      }
    }
  /* The centre's own weight is >= exp(-1/2) (C <= 0, F = 0), so acc_w > 0. */
  const float *M0 = s->pl[P_M0], *M1 = s->pl[P_M1], *M2 = s->pl[P_M2];
  for (int ty = 0; ty < th; ty++)
    for (int tx = 0; tx < tw; tx++) {
      int i = ty * TILE_W + tx;
      size_t q = pidx(s, tx0 + tx, ty0 + ty);
      float *o = e->out + 3 * ((size_t)(ty0 + ty) * (size_t)W + (size_t)(tx0 + tx));
      double inv = 1.0 / acc_w[i];
      o[0] = to_float(M0[q] * acc_u[0][i] * inv);
      o[1] = to_float(M1[q] * acc_u[1][i] * inv);
      o[2] = to_float(M2[q] * acc_u[2][i] * inv);
    }
}

static void filter_tiles(void *ctx, int t0, int t1) {
  const exec_ctx *e = ctx;
  for (int t = t0; t < t1; t++) filter_tile(e, t);
}

static int execute(void *state, const float *color, float *out, int threads) {
  nlm_state *s = state;
  if (!s->buf) return CV_EINVAL;
  const int w = s->g.width, h = s->g.height;
  for (int c = 0; c < 3; c++) {
    float *u = s->pl[P_U0 + c];
    const float *m = s->pl[P_M0 + c];
    for (int y = 0; y < h; y++)
      for (int x = 0; x < w; x++) {
        size_t q = pidx(s, x, y);
        float v = color[3 * ((size_t)y * (size_t)w + (size_t)x) + c] / m[q];
        u[q] = v > COLOR_MAX ? COLOR_MAX : v < -COLOR_MAX ? -COLOR_MAX : v;
      }
    cv__nlm_pad(&s->g, u);
  }
  exec_ctx e = {s, out, (w + TILE_W - 1) / TILE_W, (h + TILE_H - 1) / TILE_H};
  return cv__parallel_rows(e.tiles_x * e.tiles_y, threads, filter_tiles, &e);
}

const cv__denoiser_impl cv__denoiser_nlm = {"nlm", create, set_param, commit, execute, destroy};
