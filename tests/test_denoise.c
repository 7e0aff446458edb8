/* test_denoise.c: the properties every registered denoiser must have (the
 * contract of daemon/analysis/cv_denoise.h and METHOD.md 3), checked on small
 * synthetic images built here (no rendering), for every name in
 * cv_denoiser_names():
 *   constant     a constant colour stays constant, whatever the variance
 *   zero-var     zero colour variance returns the input
 *   edge         a sharp albedo edge stays sharp, without ringing
 *   finite       no NaN/Inf out for zeros, 1e8 values and fireflies
 *   threads      1, 2 and 3 threads give identical bits; so does a rerun
 *   recommit     a denoiser committed again at another size forgets the old one
 *   probe        the finite-difference divergence of METHOD.md 3 agrees over eps
 *   validation   bad guides, sizes, colours and parameters are rejected
 * Every check runs for every denoiser, and each failure names both, so one
 * run says what is left to fix.
 *
 * `test_denoise NAME...` checks only the named denoisers. `test_denoise
 * --self-check` runs the checks on four local filters instead, to show the
 * checks can pass and can fail: a cross-bilateral and the identity must
 * pass them all, a 3x3 box blur must fail zero-var and edge, and an
 * unguarded albedo demodulation (0/0 on black) zero-var, finite, probe and
 * threads. */
#include "cv_denoise.h"
#include "cv_monotonic.h"
#include "cv_test.h"

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* ---- synthetic images ---- */

typedef struct test_image {
  int w, h;
  float *color, *variance, *albedo, *normal, *depth;
  float *albedo_var, *normal_var, *depth_var; /* NULL unless asked for */
} test_image;

static float *alloc_floats(size_t n) {
  float *p = calloc(n ? n : 1, sizeof *p);
  if (!p) CV_FAIL("out of memory (%zu floats)", n);
  return p;
}

static test_image image_new(int w, int h, int feature_variances) {
  size_t n = (size_t)w * (size_t)h;
  test_image im = {.w = w, .h = h};
  im.color = alloc_floats(3 * n);
  im.variance = alloc_floats(3 * n);
  im.albedo = alloc_floats(3 * n);
  im.normal = alloc_floats(3 * n);
  im.depth = alloc_floats(n);
  if (feature_variances) {
    im.albedo_var = alloc_floats(3 * n);
    im.normal_var = alloc_floats(3 * n);
    im.depth_var = alloc_floats(n);
  }
  return im;
}

static void image_free(test_image *im) {
  free(im->color);
  free(im->variance);
  free(im->albedo);
  free(im->normal);
  free(im->depth);
  free(im->albedo_var);
  free(im->normal_var);
  free(im->depth_var);
  memset(im, 0, sizeof *im);
}

static size_t image_floats(const test_image *im) { return (size_t)im->w * (size_t)im->h * 3; }

static cv_denoise_guides guides_of(const test_image *im) {
  cv_denoise_guides g = {
      .width = im->w,
      .height = im->h,
      .variance = im->variance,
      .albedo = im->albedo,
      .normal = im->normal,
      .depth = im->depth,
      .albedo_variance = im->albedo_var,
      .normal_variance = im->normal_var,
      .depth_variance = im->depth_var,
  };
  return g;
}

/* splitmix64: a fixed sequence per seed, the same on every platform. */
static uint64_t rng_next(uint64_t *s) {
  uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
static double rng_uniform(uint64_t *s) { return (double)(rng_next(s) >> 11) * 0x1.0p-53; }
static double rng_gauss(uint64_t *s) {
  double u = 1.0 - rng_uniform(s), v = rng_uniform(s);
  return sqrt(-2.0 * log(u)) * cos(6.283185307179586 * v);
}

static void set3(float *p, double a, double b, double c) {
  p[0] = (float)a;
  p[1] = (float)b;
  p[2] = (float)c;
}

/* A render-like image: three surfaces (a wall with a checker texture and
 * fine stripes, a flat wall with a near-black patch, a curved floor), a
 * depth step, an emitter, a black patch, smooth shading with a shadow edge
 * the features do not show, and positive, heteroscedastic, heavy-tailed
 * (lognormal) noise of relative size `noise`, with a variance that is itself
 * noisy, like a 16-spp estimate. With feature variances if the image has
 * them. */
static void fill_render_like(test_image *im, uint64_t seed, double noise) {
  uint64_t rng = seed;
  int w = im->w, h = im->h;
  for (int y = 0; y < h; y++)
    for (int x = 0; x < w; x++) {
      size_t i = (size_t)y * (size_t)w + (size_t)x;
      double u = (double)x / (w - 1), v = (double)y / (h - 1);
      float *a = im->albedo + 3 * i, *nrm = im->normal + 3 * i;
      double depth;
      if (v > 0.7) { /* floor, curving up */
        double t = (v - 0.7) / 0.3;
        set3(nrm, 0.0, 0.6 + 0.4 * t, 0.8 - 0.4 * t);
        depth = 6.0 - 4.0 * t;
      } else {
        set3(nrm, 0.0, 0.0, 1.0);
        depth = 6.0 + 0.5 * u;
      }
      if (u > 0.75 && v < 0.7) { /* an object in front */
        set3(nrm, 0.7 * (u - 0.87) / 0.12, 0.0, 0.7);
        depth = 2.5;
      }
      im->depth[i] = (float)depth;
      if (u < 0.5) {
        double stripe = 0.1 * sin(1.3 * x);
        if (((x / 4) + (y / 4)) & 1)
          set3(a, 0.8 + stripe, 0.5, 0.3);
        else
          set3(a, 0.3, 0.6 + stripe, 0.7);
      } else {
        set3(a, 0.6, 0.6, 0.6);
        if (u > 0.55 && u < 0.7 && v > 0.2 && v < 0.4) set3(a, 0.02, 0.02, 0.02);
      }
      double shade = 0.2 + 1.3 * u * (1.0 - 0.5 * v);
      double dx = u - 0.3, dy = v - 0.8;
      if (dx * dx + dy * dy < 0.15 * 0.15) shade *= 0.3;
      if (u > 0.1 && u < 0.2 && v > 0.05 && v < 0.12) shade = 20.0; /* emitter */
      int black = u > 0.8 && v > 0.8 && v < 0.95;
      if (black) set3(a, 0.0, 0.0, 0.0);
      double s2 = noise * noise;
      for (int c = 0; c < 3; c++) {
        double mean = a[c] * shade;
        double y_c = mean * exp(noise * rng_gauss(&rng) - 0.5 * s2);
        double var = mean * mean * expm1(s2);
        double var_noise = exp(0.35 * rng_gauss(&rng) - 0.5 * 0.35 * 0.35);
        im->color[3 * i + c] = (float)y_c;
        im->variance[3 * i + c] = (float)(var * var_noise);
      }
      if (im->albedo_var) {
        int texture_edge = u < 0.5 && (x % 4 == 0 || y % 4 == 0);
        for (int c = 0; c < 3; c++) {
          im->albedo_var[3 * i + c] = texture_edge ? 2e-3f : 1e-5f;
          im->normal_var[3 * i + c] = fabs(u - 0.75) < 0.03 ? 0.02f : 0.0f;
        }
        im->depth_var[i] = fabs(u - 0.75) < 0.03 ? 0.5f : 0.0f;
      }
    }
}

/* ---- what a check runs: a registered denoiser or a local filter ---- */

typedef void (*local_filter)(const test_image *guides, const float *color, float *out);

typedef struct subject {
  const char *name;
  local_filter local; /* NULL: the registered denoiser called name */
} subject;

typedef struct runner {
  const subject *s;
  cv_denoiser *d;
  const test_image *guides; /* local filters: the committed guides (borrowed) */
  char why[CV_ERROR_MESSAGE_MAX + 64];
} runner;

static int runner_open(runner *r, const subject *s, int threads) {
  memset(r, 0, sizeof *r);
  r->s = s;
  if (s->local) return 0;
  cv_error err = {0};
  int rc = cv_denoiser_new(s->name, &r->d, &err);
  if (rc) {
    snprintf(r->why, sizeof r->why, "cv_denoiser_new: %s (%d)", err.message, rc);
    return rc;
  }
  cv_denoiser_set_threads(r->d, threads);
  return 0;
}

static int runner_commit(runner *r, const test_image *im) {
  r->guides = im;
  if (r->s->local) return 0;
  cv_denoise_guides g = guides_of(im);
  cv_error err = {0};
  int rc = cv_denoiser_commit(r->d, &g, &err);
  if (rc) snprintf(r->why, sizeof r->why, "commit %dx%d: %s (%d)", im->w, im->h, err.message, rc);
  return rc;
}

/* out is poisoned first, so a pixel the denoiser never writes shows up. */
static int runner_execute(runner *r, const float *color, float *out) {
  size_t n = image_floats(r->guides);
  for (size_t i = 0; i < n; i++) out[i] = NAN;
  if (r->s->local) {
    r->s->local(r->guides, color, out);
    return 0;
  }
  int rc = cv_denoiser_execute(r->d, color, out);
  if (rc) snprintf(r->why, sizeof r->why, "execute: %s (%d)", cv_strerror(rc), rc);
  return rc;
}

static void runner_close(runner *r) {
  cv_denoiser_release(r->d);
  r->d = NULL;
}

/* The whole life cycle once: new, commit im, execute color. */
static int denoise_once(const subject *s, int threads, const test_image *im, const float *color,
                        float *out, char *why, size_t why_size) {
  runner r;
  int rc = runner_open(&r, s, threads);
  if (!rc) rc = runner_commit(&r, im);
  if (!rc) rc = runner_execute(&r, color, out);
  if (rc) snprintf(why, why_size, "%s", r.why);
  runner_close(&r);
  return rc;
}

/* ---- failure reporting ---- */

static const char *current_subject = "", *current_check = "";

static void report_failure(int line, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void report_failure(int line, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  fprintf(stderr, "FAIL [%s] %s (test_denoise.c:%d): ", current_subject, current_check, line);
  vfprintf(stderr, fmt, ap);
  fputc('\n', stderr);
  va_end(ap);
}

/* In a check function: on failure report, then clean up at `done`. */
#define CHECK(cond, ...)                     \
  do {                                       \
    if (!(cond)) {                           \
      report_failure(__LINE__, __VA_ARGS__); \
      goto done;                             \
    }                                        \
  } while (0)

#define WHY_SIZE (CV_ERROR_MESSAGE_MAX + 64)

/* Index of the first non-finite value, or -1. */
static long first_non_finite(const float *p, size_t n) {
  for (size_t i = 0; i < n; i++)
    if (!isfinite(p[i])) return (long)i;
  return -1;
}

/* ---- the checks; each returns 1 on pass ---- */

static int check_constant(const subject *s) {
  int ok = 0;
  char why[WHY_SIZE];
  test_image im = image_new(40, 33, 0);
  float *out = alloc_floats(image_floats(&im));
  static const double levels[2][3] = {{0.5, 0.3, 0.2}, {40.0, 1e-3, 7.0}};
  for (int l = 0; l < 2; l++) {
    fill_render_like(&im, 11 + (uint64_t)l, 0.5); /* for its normals and depth */
    uint64_t rng = 99;
    size_t n = (size_t)im.w * (size_t)im.h;
    for (size_t i = 0; i < n; i++) {
      set3(im.albedo + 3 * i, 0.7, 0.6, 0.5);
      for (int c = 0; c < 3; c++) {
        im.color[3 * i + c] = (float)levels[l][c];
        /* any variance: zero, tiny, typical and huge, pixel by pixel */
        double r = rng_uniform(&rng);
        im.variance[3 * i + c] =
            r < 0.1 ? 0.0f : (float)(levels[l][c] * levels[l][c] * pow(10.0, 8.0 * r - 6.0));
      }
    }
    CHECK(denoise_once(s, 0, &im, im.color, out, why, sizeof why) == 0, "%s", why);
    for (size_t i = 0; i < 3 * n; i++) {
      double c = levels[l][i % 3];
      CHECK(fabs(out[i] - c) <= 1e-5 * c,
            "level %d: pixel (%zu, %zu) channel %zu is %.9g, input constant %.9g (relative "
            "error %.3g > 1e-5)",
            l, (i / 3) % (size_t)im.w, (i / 3) / (size_t)im.w, i % 3, out[i], c,
            fabs(out[i] - c) / c);
    }
  }
  ok = 1;
done:
  free(out);
  image_free(&im);
  return ok;
}

static int check_zero_variance(const subject *s) {
  int ok = 0;
  char why[WHY_SIZE];
  test_image im = image_new(61, 47, 1);
  fill_render_like(&im, 5, 0.6);
  memset(im.variance, 0, image_floats(&im) * sizeof *im.variance);
  float *out = alloc_floats(image_floats(&im));
  CHECK(denoise_once(s, 0, &im, im.color, out, why, sizeof why) == 0, "%s", why);
  double worst = 0.0;
  size_t worst_i = 0;
  for (size_t i = 0; i < image_floats(&im); i++) {
    double y = im.color[i], e = fabs(out[i] - y) / (fabs(y) + 1e-6);
    if (!(e <= worst)) worst = e, worst_i = i;
  }
  CHECK(worst <= 1e-5,
        "with zero variance pixel (%zu, %zu) channel %zu changed from %.9g to %.9g (relative "
        "%.3g > 1e-5)",
        (worst_i / 3) % (size_t)im.w, (worst_i / 3) / (size_t)im.w, worst_i % 3, im.color[worst_i],
        out[worst_i], worst);
  ok = 1;
done:
  free(out);
  image_free(&im);
  return ok;
}

static int check_edge(const subject *s) {
  int ok = 0;
  char why[WHY_SIZE];
  enum { W = 64, H = 128 };
  static const double left[3] = {0.8, 0.6, 0.4}, right[3] = {0.2, 0.3, 0.1};
  test_image im = image_new(W, H, 0);
  float *out = alloc_floats(image_floats(&im));
  uint64_t rng = 2024;
  const double noise = 0.2;
  for (int y = 0; y < H; y++)
    for (int x = 0; x < W; x++) {
      size_t i = (size_t)y * W + (size_t)x;
      const double *a = x < W / 2 ? left : right;
      set3(im.albedo + 3 * i, a[0], a[1], a[2]);
      set3(im.normal + 3 * i, 0.0, 0.0, 1.0);
      im.depth[i] = 3.0f;
      for (int c = 0; c < 3; c++) { /* colour = albedo x unit irradiance, plus noise */
        im.color[3 * i + c] = (float)(a[c] * exp(noise * rng_gauss(&rng) - 0.5 * noise * noise));
        im.variance[3 * i + c] = (float)(a[c] * a[c] * expm1(noise * noise));
      }
    }
  CHECK(denoise_once(s, 0, &im, im.color, out, why, sizeof why) == 0, "%s", why);
  double col[W][3] = {{0}};
  for (int y = 0; y < H; y++)
    for (int x = 0; x < W; x++)
      for (int c = 0; c < 3; c++) col[x][c] += out[((size_t)y * W + (size_t)x) * 3 + c] / H;
  for (int c = 0; c < 3; c++) {
    double step = left[c] - right[c];
    double near_left = 0.5 * (col[W / 2 - 2][c] + col[W / 2 - 1][c]);
    double near_right = 0.5 * (col[W / 2][c] + col[W / 2 + 1][c]);
    double contrast = near_left - near_right;
    CHECK(fabs(contrast - step) <= 0.1 * step,
          "channel %d: the step across the albedo edge is %.4f (2 columns each side), the "
          "image's is %.4f: blurred or sharpened by %.1f%% (> 10%%)",
          c, contrast, step, 100.0 * fabs(contrast - step) / step);
    /* Overshoot past either level is ringing; the input's own noise in a
     * column mean (3 standard errors) is not, whatever the denoiser left. */
    for (int x = 0; x < W; x++) {
      double level = x < W / 2 ? left[c] : right[c];
      double slack = 0.05 * step + 3.0 * level * sqrt(expm1(noise * noise) / H);
      CHECK(col[x][c] <= left[c] + slack && col[x][c] >= right[c] - slack,
            "channel %d: column %d averages %.4f, outside [%.4f, %.4f] by more than %.4f (5%% "
            "of the step + 3 standard errors of the noise): ringing",
            c, x, col[x][c], right[c], left[c], slack);
    }
  }
  ok = 1;
done:
  free(out);
  image_free(&im);
  return ok;
}

static int check_finite(const subject *s) {
  int ok = 0;
  char why[WHY_SIZE];
  enum { W = 37, H = 29 };
  static const char *const cases[] = {
      "all zero (colour, variance and every guide)", "zero colour with variance",
      "1e8 colour, 1e16 variance and 1e8 depth", "fireflies of 1e6 in a field of 0.1"};
  enum { NUM_CASES = 4 };
  test_image im = image_new(W, H, 0);
  float *out = alloc_floats(image_floats(&im));
  for (int k = 0; k < NUM_CASES; k++) {
    fill_render_like(&im, 77 + (uint64_t)k, 0.5);
    size_t n = (size_t)W * H;
    uint64_t rng = 500 + (uint64_t)k;
    for (size_t i = 0; i < n; i++) {
      float *y = im.color + 3 * i, *v = im.variance + 3 * i;
      switch (k) {
        case 0:
          set3(y, 0, 0, 0);
          set3(v, 0, 0, 0);
          set3(im.albedo + 3 * i, 0, 0, 0);
          set3(im.normal + 3 * i, 0, 0, 0);
          im.depth[i] = 0.0f;
          break;
        case 1:
          set3(y, 0, 0, 0);
          set3(v, 0.01, 0.02, 0.03);
          break;
        case 2:
          if (i % (size_t)W < (size_t)W / 2) {
            set3(y, 1e8, 1e8, 1e8);
            set3(v, 1e16, 1e16, 1e16);
          }
          if (i / (size_t)W < (size_t)H / 3) im.depth[i] = 1e8f;
          if (i % 7 == 0) set3(im.albedo + 3 * i, 1e8, 0, 1e8);
          break;
        default:
          set3(y, 0.1, 0.1, 0.1);
          set3(v, 1e-3, 1e-3, 1e-3);
          if (rng_uniform(&rng) < 0.02) {
            set3(y, 1e6, 1e6 * (i & 1), 1e6);
            /* half of them with the variance a firefly gives, half with none
             * (a single sample has no variance estimate) */
            double fv = (i & 2) ? 0.0 : 1e12 / 16.0;
            set3(v, fv, fv, fv);
          }
          break;
      }
    }
    CHECK(denoise_once(s, 0, &im, im.color, out, why, sizeof why) == 0, "%s: %s", cases[k], why);
    long bad = first_non_finite(out, image_floats(&im));
    CHECK(bad < 0, "%s: output pixel (%ld, %ld) channel %ld is %g", cases[k], (bad / 3) % W,
          (bad / 3) / W, bad % 3, bad >= 0 ? out[bad] : 0.0f);
  }
  ok = 1;
done:
  free(out);
  image_free(&im);
  return ok;
}

static int check_threads(const subject *s) {
  int ok = 0;
  char why[WHY_SIZE];
  test_image im = image_new(61, 47, 1);
  fill_render_like(&im, 3, 0.5);
  size_t n = image_floats(&im);
  float *ref = alloc_floats(n), *out = alloc_floats(n);
  runner r;
  CHECK(runner_open(&r, s, 1) == 0, "%s", r.why);
  CHECK(runner_commit(&r, &im) == 0, "1 thread: %s", r.why);
  CHECK(runner_execute(&r, im.color, ref) == 0, "1 thread: %s", r.why);
  CHECK(runner_execute(&r, im.color, out) == 0, "1 thread, again: %s", r.why);
  CHECK(memcmp(ref, out, n * sizeof *out) == 0,
        "a second execute with the same input gave different bits");
  CHECK(first_non_finite(ref, n) < 0, "non-finite output on a render-like image");
  for (int threads = 2; threads <= 3; threads++) {
    runner_close(&r);
    CHECK(denoise_once(s, threads, &im, im.color, out, why, sizeof why) == 0, "%d threads: %s",
          threads, why);
    size_t i = 0;
    while (i < n && memcmp(&ref[i], &out[i], sizeof *out) == 0) i++;
    CHECK(i == n, "%d threads differ from 1 thread at pixel (%zu, %zu) channel %zu: %.9g vs %.9g",
          threads, (i / 3) % (size_t)im.w, (i / 3) / (size_t)im.w, i % 3, out[i], ref[i]);
  }
  ok = 1;
done:
  runner_close(&r);
  free(ref);
  free(out);
  image_free(&im);
  return ok;
}

static int check_recommit(const subject *s) {
  int ok = 0;
  char why[WHY_SIZE];
  test_image big = image_new(48, 40, 1), small = image_new(23, 31, 0);
  fill_render_like(&big, 8, 0.5);
  fill_render_like(&small, 9, 0.4);
  float *out_big = alloc_floats(image_floats(&big));
  float *out = alloc_floats(image_floats(&small)), *fresh = alloc_floats(image_floats(&small));
  runner r;
  CHECK(runner_open(&r, s, 0) == 0, "%s", r.why);
  CHECK(runner_commit(&r, &big) == 0, "%s", r.why);
  CHECK(runner_execute(&r, big.color, out_big) == 0, "%s", r.why);
  CHECK(runner_commit(&r, &small) == 0, "second commit: %s", r.why);
  CHECK(runner_execute(&r, small.color, out) == 0, "after the second commit: %s", r.why);
  CHECK(denoise_once(s, 0, &small, small.color, fresh, why, sizeof why) == 0, "%s", why);
  CHECK(memcmp(out, fresh, image_floats(&small) * sizeof *out) == 0,
        "committed 48x40 then 23x31: the 23x31 result differs from a fresh denoiser's");
  ok = 1;
done:
  runner_close(&r);
  free(out_big);
  free(out);
  free(fresh);
  image_free(&big);
  image_free(&small);
  return ok;
}

/* METHOD.md 3: b = +-1 per pixel-channel, delta = eps sqrt(v) b,
 * Delta = (D(y + delta) - D(y)) / eps, divergence = mean of b Delta / sqrt(v)
 * over pixel-channels with v > 0. A denoiser smooth in y gives the same
 * value for eps from 0.001 to 0.1. */
static int check_probe(const subject *s) {
  int ok = 0;
  enum { W = 64, H = 64 };
  static const double eps[3] = {0.001, 0.01, 0.1};
  test_image im = image_new(W, H, 1);
  fill_render_like(&im, 17, 0.5);
  size_t n = image_floats(&im);
  float *base = alloc_floats(n), *probe = alloc_floats(n), *out = alloc_floats(n);
  signed char *b = malloc(n);
  if (!b) CV_FAIL("out of memory");
  uint64_t rng = 4242;
  for (size_t i = 0; i < n; i++) b[i] = (rng_next(&rng) >> 63) ? 1 : -1;
  double div[3];
  runner r;
  CHECK(runner_open(&r, s, 0) == 0, "%s", r.why);
  CHECK(runner_commit(&r, &im) == 0, "%s", r.why);
  CHECK(runner_execute(&r, im.color, base) == 0, "%s", r.why);
  for (int e = 0; e < 3; e++) {
    for (size_t i = 0; i < n; i++)
      probe[i] = (float)(im.color[i] + eps[e] * sqrt((double)im.variance[i]) * b[i]);
    CHECK(runner_execute(&r, probe, out) == 0, "eps %g: %s", eps[e], r.why);
    double sum = 0.0;
    size_t count = 0;
    for (size_t i = 0; i < n; i++)
      if (im.variance[i] > 0.0f) {
        double delta = ((double)out[i] - base[i]) / eps[e];
        sum += b[i] * delta / sqrt((double)im.variance[i]);
        count++;
      }
    div[e] = count ? sum / (double)count : 0.0;
    CHECK(isfinite(div[e]), "eps %g: the divergence is %g", eps[e], div[e]);
  }
  printf("[%s] probe: mean divergence %.5f (eps 0.001), %.5f (0.01), %.5f (0.1)\n", s->name, div[0],
         div[1], div[2]);
  for (int e = 0; e < 3; e += 2)
    CHECK(fabs(div[e] - div[1]) <= 0.1 * fabs(div[1]),
          "mean divergence %.5f at eps %g vs %.5f at eps 0.01: differs by %.1f%% (> 10%%): "
          "not smooth in the colour?",
          div[e], eps[e], div[1], 100.0 * fabs(div[e] - div[1]) / fmax(fabs(div[1]), 1e-300));
  ok = 1;
done:
  runner_close(&r);
  free(base);
  free(probe);
  free(out);
  free(b);
  image_free(&im);
  return ok;
}

/* Expects rc != 0 with a message containing `needle` (NULL: any message). */
static int rejected(int rc, const cv_error *err, const char *needle) {
  return rc < 0 && err->message[0] != '\0' && (!needle || strstr(err->message, needle));
}

static int check_validation(const subject *s) {
  int ok = 0;
  test_image im = image_new(20, 14, 1);
  fill_render_like(&im, 21, 0.5);
  size_t n = image_floats(&im);
  float *out = alloc_floats(n), *bad_color = alloc_floats(n);
  cv_denoiser *d = NULL;
  cv_error err = {0};
  int rc = cv_denoiser_new(s->name, &d, &err);
  CHECK(rc == 0, "cv_denoiser_new: %s", err.message);
  CHECK(strcmp(cv_denoiser_name(d), s->name) == 0, "cv_denoiser_name says '%s'",
        cv_denoiser_name(d));
  CHECK(cv_denoiser_execute(d, im.color, out) == CV_EINVAL, "execute before any commit ran");

  struct {
    const char *what, *needle;
    float *plane;
    size_t index;
    float value;
  } poison[] = {
      {"a NaN albedo", "albedo", im.albedo, 5, NAN},
      {"an infinite depth", "depth", im.depth, 17, INFINITY},
      {"a NaN normal", "normal", im.normal, n - 1, NAN},
      {"a negative variance", "variance", im.variance, 40, -1.0f},
      {"a NaN normal variance", "normal variance", im.normal_var, 3, NAN},
  };
  for (size_t k = 0; k < sizeof poison / sizeof poison[0]; k++) {
    float saved = poison[k].plane[poison[k].index];
    poison[k].plane[poison[k].index] = poison[k].value;
    cv_denoise_guides g = guides_of(&im);
    cv_error_clear(&err);
    rc = cv_denoiser_commit(d, &g, &err);
    poison[k].plane[poison[k].index] = saved;
    CHECK(rejected(rc, &err, poison[k].needle),
          "commit with %s: rc %d, message '%s' (expected an error naming the %s guide)",
          poison[k].what, rc, err.message, poison[k].needle);
    CHECK(cv_denoiser_execute(d, im.color, out) == CV_EINVAL,
          "execute after a rejected commit (%s) ran", poison[k].what);
  }
  static const int sizes[][2] = {{0, 14}, {20, -3}, {70000, 1}};
  for (size_t k = 0; k < sizeof sizes / sizeof sizes[0]; k++) {
    cv_denoise_guides g = guides_of(&im);
    g.width = sizes[k][0];
    g.height = sizes[k][1];
    cv_error_clear(&err);
    rc = cv_denoiser_commit(d, &g, &err);
    CHECK(rejected(rc, &err, "size"), "commit at %dx%d: rc %d, message '%s'", g.width, g.height, rc,
          err.message);
  }
  {
    cv_denoise_guides g = guides_of(&im);
    g.albedo = NULL;
    cv_error_clear(&err);
    rc = cv_denoiser_commit(d, &g, &err);
    CHECK(rejected(rc, &err, "required"), "commit without albedo: rc %d, message '%s'", rc,
          err.message);
    cv_error_clear(&err);
    rc = cv_denoiser_commit(d, NULL, &err);
    CHECK(rejected(rc, &err, NULL), "commit(NULL guides): rc %d, message '%s'", rc, err.message);
  }
  cv_error_clear(&err);
  rc = cv_denoiser_set_param(d, "no-such-parameter", 1.0, &err);
  CHECK(rejected(rc, &err, "no-such-parameter"),
        "set_param of an unknown name: rc %d, message '%s'", rc, err.message);
  cv_error_clear(&err);
  rc = cv_denoiser_set_param(d, "no-such-parameter", NAN, &err);
  CHECK(rejected(rc, &err, NULL), "set_param NaN: rc %d, message '%s'", rc, err.message);

  /* A good commit, then colours that must be refused. */
  cv_denoise_guides g = guides_of(&im);
  cv_error_clear(&err);
  rc = cv_denoiser_commit(d, &g, &err);
  CHECK(rc == 0, "commit of a valid %dx%d image: %s", im.w, im.h, err.message);
  memcpy(bad_color, im.color, n * sizeof *bad_color);
  bad_color[7] = NAN;
  CHECK(cv_denoiser_execute(d, bad_color, out) == CV_EINVAL, "execute accepted a NaN colour");
  bad_color[7] = INFINITY;
  CHECK(cv_denoiser_execute(d, bad_color, out) == CV_EINVAL, "execute accepted an Inf colour");
  CHECK(cv_denoiser_execute(d, im.color, im.color) == CV_EINVAL,
        "execute accepted out == color (aliasing)");
  CHECK(cv_denoiser_execute(d, im.color, out) == 0, "execute of a valid colour failed");
  ok = 1;
done:
  cv_denoiser_release(d);
  free(out);
  free(bad_color);
  image_free(&im);
  return ok;
}

/* ---- local filters for --self-check (never registered) ---- */

/* Cross-bilateral on albedo, normal and depth, radius 3; each channel mixes
 * in its neighbours by v/(v + 1e-4), so zero variance keeps the input, and
 * it is linear in y (the probe is exact). */
static void local_bilateral(const test_image *g, const float *color, float *out) {
  int w = g->w, h = g->h;
  for (int y = 0; y < h; y++)
    for (int x = 0; x < w; x++) {
      size_t i = (size_t)y * (size_t)w + (size_t)x;
      double sum[3] = {0}, wsum = 0.0;
      for (int dy = -3; dy <= 3; dy++)
        for (int dx = -3; dx <= 3; dx++) {
          int xx = x + dx, yy = y + dy;
          if ((dx == 0 && dy == 0) || xx < 0 || yy < 0 || xx >= w || yy >= h) continue;
          size_t j = (size_t)yy * (size_t)w + (size_t)xx;
          double d = (dx * dx + dy * dy) / 8.0;
          for (int c = 0; c < 3; c++) {
            double da = (double)g->albedo[3 * i + c] - g->albedo[3 * j + c];
            double dn = (double)g->normal[3 * i + c] - g->normal[3 * j + c];
            d += da * da / 0.005 + dn * dn / 0.1;
          }
          double dz = (double)g->depth[i] - g->depth[j];
          d += dz * dz / 0.1;
          double wt = exp(-d);
          wsum += wt;
          for (int c = 0; c < 3; c++) sum[c] += wt * color[3 * j + c];
        }
      for (int c = 0; c < 3; c++) {
        double v = g->variance[3 * i + c], m = v / (v + 1e-4);
        out[3 * i + c] = (float)((color[3 * i + c] + m * sum[c]) / (1.0 + m * wsum));
      }
    }
}

static void local_identity(const test_image *g, const float *color, float *out) {
  memcpy(out, color, image_floats(g) * sizeof *out);
}

static void local_box(const test_image *g, const float *color, float *out) {
  int w = g->w, h = g->h;
  for (int y = 0; y < h; y++)
    for (int x = 0; x < w; x++)
      for (int c = 0; c < 3; c++) {
        double sum = 0.0;
        int count = 0;
        for (int yy = y - 1; yy <= y + 1; yy++)
          for (int xx = x - 1; xx <= x + 1; xx++)
            if (xx >= 0 && yy >= 0 && xx < w && yy < h) {
              sum += color[((size_t)yy * (size_t)w + (size_t)xx) * 3 + c];
              count++;
            }
        out[((size_t)y * (size_t)w + (size_t)x) * 3 + c] = (float)(sum / count);
      }
}

/* The box blur of colour / albedo, times albedo, with no guard for a zero
 * albedo: texture-preserving, but 0/0 on black pixels. */
static void local_naive_demodulate(const test_image *g, const float *color, float *out) {
  size_t n = image_floats(g);
  float *ratio = calloc(n ? n : 1, sizeof *ratio);
  if (!ratio) CV_FAIL("out of memory");
  for (size_t i = 0; i < n; i++) ratio[i] = color[i] / g->albedo[i];
  local_box(g, ratio, out);
  for (size_t i = 0; i < n; i++) out[i] *= g->albedo[i];
  free(ratio);
}

/* ---- driver ---- */

typedef struct check {
  const char *name;
  int (*run)(const subject *s);
  int registered_only; /* tests the registry's validation, not a filter */
} check;

static const check checks[] = {
    {"constant", check_constant, 0}, {"zero-var", check_zero_variance, 0},
    {"edge", check_edge, 0},         {"finite", check_finite, 0},
    {"threads", check_threads, 0},   {"recommit", check_recommit, 0},
    {"probe", check_probe, 0},       {"validation", check_validation, 1},
};
enum { NUM_CHECKS = sizeof checks / sizeof checks[0] };

/* Runs every check on s; sets passed[k]; returns the number failed. */
static int run_subject(const subject *s, int passed[NUM_CHECKS]) {
  current_subject = s->name;
  int failed = 0;
  double t0 = cv__monotonic_seconds();
  char failed_names[256] = "";
  for (int k = 0; k < NUM_CHECKS; k++) {
    current_check = checks[k].name;
    if (checks[k].registered_only && s->local) {
      passed[k] = 1;
      continue;
    }
    passed[k] = checks[k].run(s);
    if (!passed[k]) {
      failed++;
      size_t len = strlen(failed_names);
      snprintf(failed_names + len, sizeof failed_names - len, " %s", checks[k].name);
    }
  }
  double t = cv__monotonic_seconds() - t0;
  if (failed)
    printf("denoiser %s: FAILED %d of %d checks:%s (%.2f s)\n", s->name, failed, NUM_CHECKS,
           failed_names, t);
  else
    printf("denoiser %s: all %d checks passed (%.2f s)\n", s->name, NUM_CHECKS, t);
  fflush(stdout);
  return failed;
}

/* The local filters must pass or fail exactly as expected. */
static int self_check(void) {
  static const struct {
    subject s;
    const char *expected_failures; /* " name name" */
  } cases[] = {
      {{"local-bilateral", local_bilateral}, ""},
      {{"local-identity", local_identity}, ""},
      {{"local-box", local_box}, " zero-var edge"},
      {{"local-naive-demodulate", local_naive_demodulate}, " zero-var finite threads probe"},
  };
  int wrong = 0;
  for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
    int passed[NUM_CHECKS];
    run_subject(&cases[c].s, passed);
    char got[256] = "";
    for (int k = 0; k < NUM_CHECKS; k++)
      if (!passed[k]) {
        size_t len = strlen(got);
        snprintf(got + len, sizeof got - len, " %s", checks[k].name);
      }
    if (strcmp(got, cases[c].expected_failures) != 0) {
      printf("self-check: %s failed [%s], expected [%s]\n", cases[c].s.name, got,
             cases[c].expected_failures);
      wrong++;
    }
  }
  printf("self-check: %s\n", wrong ? "the checks do not behave as expected" : "as expected");
  return wrong ? 1 : 0;
}

int main(int argc, char **argv) {
  if (argc > 1 && strcmp(argv[1], "--self-check") == 0) return self_check();
  const char *const *names = cv_denoiser_names();
  ASSERT_TRUE(names && names[0]);
  int failed_denoisers = 0, ran = 0;
  for (const char *const *name = names; *name; name++) {
    int wanted = argc <= 1;
    for (int a = 1; a < argc; a++) wanted |= strcmp(argv[a], *name) == 0;
    if (!wanted) continue;
    subject s = {*name, NULL};
    int passed[NUM_CHECKS];
    if (run_subject(&s, passed)) failed_denoisers++;
    ran++;
  }
  if (ran == 0) CV_FAIL("no registered denoiser matches the names given");
  printf("%d of %d denoisers failed\n", failed_denoisers, ran);
  return failed_denoisers ? 1 : 0;
}
