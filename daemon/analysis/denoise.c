/* denoise.c: the denoiser registry, life cycle and input validation shared
 * by every implementation. */
#include "denoise_impl.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* The first is the default. regression, because the error estimator is
 * more often right with it: on the nine shared scenes at 64 and 256 spp,
 * estimated/true mean relMSE within [0.8, 1.25] in 10 of 18 cases (nlm: 8)
 * and p90/p95/p99 within [0.75, 1.5] in 33 of 54 (nlm: 17), measured by
 * tests/test_estimate_accuracy.c. nlm's output depends on the colour so
 * strongly that SURE, exact only for Gaussian noise, goes 25-60% low on
 * the heavy-tailed noise of path tracing (Cornell boxes). nlm denoises some scenes better
 * (bench/README.md) and stays available by name. */
static const cv__denoiser_impl *const implementations[] = {
    &cv__denoiser_regression,
    &cv__denoiser_nlm,
};
#define NUM_IMPLEMENTATIONS (sizeof implementations / sizeof implementations[0])

static const char *const names[] = {"regression", "nlm", NULL};

struct cv_denoiser {
  const cv__denoiser_impl *impl;
  void *state;
  int threads;
  int committed;
  int width, height;
};

const char *const *cv_denoiser_names(void) { return names; }

int cv_denoiser_new(const char *name, cv_denoiser **out, cv_error *err) {
  *out = NULL;
  const cv__denoiser_impl *impl = NULL;
  for (size_t i = 0; i < NUM_IMPLEMENTATIONS; i++)
    if (!name || strcmp(name, implementations[i]->name) == 0) {
      impl = implementations[i];
      break;
    }
  if (!impl)
    return cv_error_set(err, CV_ENOTFOUND, NULL, 0,
                        "no denoiser called '%s' (have: nlm, regression)", name);
  cv_denoiser *d = calloc(1, sizeof *d);
  if (!d) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  d->impl = impl;
  d->state = impl->create();
  if (!d->state) {
    free(d);
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  }
  *out = d;
  return CV_OK;
}

const char *cv_denoiser_name(const cv_denoiser *d) { return d->impl->name; }

void cv_denoiser_set_threads(cv_denoiser *d, int threads) {
  d->threads = threads < 0 ? 0 : threads;
}

int cv_denoiser_set_param(cv_denoiser *d, const char *name, double value, cv_error *err) {
  if (!name || !isfinite(value))
    return cv_error_set(err, CV_EINVAL, NULL, 0, "denoiser parameter '%s' must be a finite number",
                        name ? name : "(null)");
  d->committed = 0;
  return d->impl->set_param(d->state, name, value, err);
}

/* 1 if all n floats are finite (and, if nonneg, >= 0). */
static int all_finite(const float *p, size_t n, int nonneg) {
  for (size_t i = 0; i < n; i++)
    if (!isfinite(p[i]) || (nonneg && p[i] < 0.0f)) return 0;
  return 1;
}

#define CV_DENOISE_MAX_SIDE 65536

int cv_denoiser_commit(cv_denoiser *d, const cv_denoise_guides *g, cv_error *err) {
  d->committed = 0;
  if (!g || g->width <= 0 || g->height <= 0 || g->width > CV_DENOISE_MAX_SIDE ||
      g->height > CV_DENOISE_MAX_SIDE)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "denoiser: image size %dx%d out of range",
                        g ? g->width : 0, g ? g->height : 0);
  if (!g->variance || !g->albedo || !g->normal || !g->depth)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "denoiser: variance, albedo, normal and depth guides are required");
  size_t n = (size_t)g->width * (size_t)g->height;
  struct {
    const char *name;
    const float *data;
    size_t per_pixel;
    int nonneg;
  } checks[] = {
      {"variance", g->variance, 3, 1},
      {"albedo", g->albedo, 3, 0},
      {"normal", g->normal, 3, 0},
      {"depth", g->depth, 1, 0},
      {"albedo variance", g->albedo_variance, 3, 1},
      {"normal variance", g->normal_variance, 3, 1},
      {"depth variance", g->depth_variance, 1, 1},
  };
  for (size_t i = 0; i < sizeof checks / sizeof checks[0]; i++)
    if (checks[i].data && !all_finite(checks[i].data, n * checks[i].per_pixel, checks[i].nonneg))
      return cv_error_set(err, CV_EINVAL, NULL, 0, "denoiser: the %s guide has a %s value",
                          checks[i].name,
                          checks[i].nonneg ? "non-finite or negative" : "non-finite");
  int rc = d->impl->commit(d->state, g, cv__thread_count(d->threads), err);
  if (rc) return rc;
  d->width = g->width;
  d->height = g->height;
  d->committed = 1;
  return CV_OK;
}

int cv_denoiser_execute(cv_denoiser *d, const float *color, float *out) {
  if (!d->committed || !color || !out || color == out) return CV_EINVAL;
  size_t n = (size_t)d->width * (size_t)d->height * 3;
  if (!all_finite(color, n, 0)) return CV_EINVAL;
  return d->impl->execute(d->state, color, out, cv__thread_count(d->threads));
}

void cv_denoiser_release(cv_denoiser *d) {
  if (!d) return;
  d->impl->destroy(d->state);
  free(d);
}

cv_denoise_guides cv_denoise_guides_of_film(const cv_film *f) {
  cv_denoise_guides g = {
      .width = f->width,
      .height = f->height,
      .variance = f->variance,
      .albedo = f->albedo,
      .normal = f->normal,
      .depth = f->depth,
      .albedo_variance = f->albedo_variance,
      .normal_variance = f->normal_variance,
      .depth_variance = f->depth_variance,
  };
  return g;
}
