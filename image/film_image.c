/* film_image.c: the renderer's EXR channel layout, both ways: a film (and
 * what the render adds to it) to named planes, and named planes back to a
 * film (cv_image.h). One table names every channel, so writer and reader
 * cannot drift apart. */
#include "cv_image.h"

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

enum { REQUIRED, FEATURE_VARIANCE };

/* A channel: its name, the film buffer it lives in (as an offset into
 * cv_film), that buffer's floats per pixel and the component. */
typedef struct channel_def {
  const char *name;
  size_t buffer;
  int stride, component, group;
} channel_def;

#define CH(name, field, stride, c, group) \
  { name, offsetof(cv_film, field), stride, c, group }
static const channel_def film_channels[] = {
    CH("variance.R", variance, 3, 0, REQUIRED),
    CH("variance.G", variance, 3, 1, REQUIRED),
    CH("variance.B", variance, 3, 2, REQUIRED),
    CH("albedo.R", albedo, 3, 0, REQUIRED),
    CH("albedo.G", albedo, 3, 1, REQUIRED),
    CH("albedo.B", albedo, 3, 2, REQUIRED),
    CH("normal.X", normal, 3, 0, REQUIRED),
    CH("normal.Y", normal, 3, 1, REQUIRED),
    CH("normal.Z", normal, 3, 2, REQUIRED),
    CH("depth.Z", depth, 1, 0, REQUIRED),
    CH("albedoVariance.R", albedo_variance, 3, 0, FEATURE_VARIANCE),
    CH("albedoVariance.G", albedo_variance, 3, 1, FEATURE_VARIANCE),
    CH("albedoVariance.B", albedo_variance, 3, 2, FEATURE_VARIANCE),
    CH("normalVariance.X", normal_variance, 3, 0, FEATURE_VARIANCE),
    CH("normalVariance.Y", normal_variance, 3, 1, FEATURE_VARIANCE),
    CH("normalVariance.Z", normal_variance, 3, 2, FEATURE_VARIANCE),
    CH("depthVariance.Z", depth_variance, 1, 0, FEATURE_VARIANCE),
};
#undef CH
enum { NUM_FILM_CHANNELS = sizeof film_channels / sizeof film_channels[0] };

static const char *const rgb_names[3] = {"R", "G", "B"};
static const char *const noisy_names[3] = {"noisy.R", "noisy.G", "noisy.B"};

static float *buffer_of(const cv_film *f, const channel_def *d) {
  return *(float *const *)((const char *)f + d->buffer);
}

/* Copies component c of an interleaved buffer into a plane, or back. */
static void deinterleave(float *plane, const float *buf, int stride, int c, size_t n) {
  for (size_t i = 0; i < n; i++) plane[i] = buf[i * (size_t)stride + (size_t)c];
}
static void interleave(float *buf, const float *plane, int stride, int c, size_t n) {
  for (size_t i = 0; i < n; i++) buf[i * (size_t)stride + (size_t)c] = plane[i];
}

static int add_plane(cv_image *img, const char *name, const float *buf, int stride, int c,
                     cv_error *err) {
  float *plane = cv_image_add_channel(img, name);
  if (!plane)
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "image: cannot add channel %s (%dx%d)", name,
                        img->width, img->height);
  deinterleave(plane, buf, stride, c, (size_t)img->width * (size_t)img->height);
  return CV_OK;
}

int cv_image_from_film(cv_image *img, const cv_film *f, const cv_film_outputs *outputs,
                       cv_error *err) {
  if (img) memset(img, 0, sizeof *img);
  if (!img || !f || !f->color)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "image from film: no film");
  if (cv_image_init(img, f->width, f->height) != CV_OK)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "image from film: bad size %dx%d", f->width,
                        f->height);
  const float *denoised = outputs ? outputs->denoised : NULL;
  const float *error = outputs ? outputs->error : NULL;
  size_t n = cv_film_pixels(f);
  int rc = CV_OK;
  for (int c = 0; c < 3 && rc == CV_OK; c++)
    rc = add_plane(img, rgb_names[c], denoised ? denoised : f->color, 3, c, err);
  for (int c = 0; c < 3 && rc == CV_OK && denoised; c++)
    rc = add_plane(img, noisy_names[c], f->color, 3, c, err);
  for (int k = 0; k < NUM_FILM_CHANNELS && rc == CV_OK; k++) {
    const channel_def *d = &film_channels[k];
    const float *buf = buffer_of(f, d);
    if (buf) rc = add_plane(img, d->name, buf, d->stride, d->component, err);
  }
  if (rc == CV_OK && f->spp) {
    float *plane = cv_image_add_channel(img, "spp.Y");
    if (!plane)
      rc = cv_error_set(err, CV_ENOMEM, NULL, 0, "image: cannot add channel spp.Y");
    else
      for (size_t i = 0; i < n; i++) plane[i] = (float)f->spp[i];
  }
  if (rc == CV_OK && error) rc = add_plane(img, "error.Y", error, 1, 0, err);
  if (rc) cv_image_free(img);
  return rc;
}

int cv_image_from_moments(cv_image *img, const cv_moments *m, cv_error *err) {
  if (img) memset(img, 0, sizeof *img);
  cv_film f;
  int rc = cv_film_from_moments(&f, m, err);
  if (rc == CV_OK) rc = cv_image_from_film(img, &f, NULL, err);
  cv_film_free(&f);
  return rc;
}

/* ---- reading ---- */

static int missing(cv_error *err, const char *label, const char *name) {
  return cv_error_set(err, CV_EPARSE, label, 0,
                      "no channel '%s' (the renderer's channels are needed: R,G,B or "
                      "noisy.R/G/B, variance.R/G/B, albedo.R/G/B, normal.X/Y/Z, depth.Z)",
                      name);
}

/* Every value of the plane finite (and >= 0 for a variance); else says where. */
static int check_plane(const cv_image *img, const char *name, const float *plane, int variance,
                       const char *label, cv_error *err) {
  size_t n = (size_t)img->width * (size_t)img->height;
  for (size_t i = 0; i < n; i++) {
    float v = plane[i];
    if (isfinite(v) && (!variance || v >= 0.0f)) continue;
    return cv_error_set(err, CV_EPARSE, label, 0, "channel %s is %s at pixel (%zu, %zu): %g", name,
                        !isfinite(v) ? "not finite" : "a negative variance", i % (size_t)img->width,
                        i / (size_t)img->width, (double)v);
  }
  return CV_OK;
}

int cv_film_from_image(cv_film *f, const cv_image *img, const char *label, cv_error *err) {
  if (f) memset(f, 0, sizeof *f);
  if (!f || !img || img->width <= 0 || img->height <= 0)
    return cv_error_set(err, CV_EINVAL, label, 0, "film from image: no image");
  int has_noisy = 0, has_feature_variance = 1;
  for (int c = 0; c < 3; c++) has_noisy |= cv_image_channel_data(img, noisy_names[c]) != NULL;
  for (int k = 0; k < NUM_FILM_CHANNELS; k++)
    if (film_channels[k].group == FEATURE_VARIANCE)
      has_feature_variance &= cv_image_channel_data(img, film_channels[k].name) != NULL;
  const char *const *color_names = has_noisy ? noisy_names : rgb_names;
  /* All channels looked up before anything is allocated. */
  for (int c = 0; c < 3; c++)
    if (!cv_image_channel_data(img, color_names[c])) return missing(err, label, color_names[c]);
  for (int k = 0; k < NUM_FILM_CHANNELS; k++)
    if (film_channels[k].group == REQUIRED && !cv_image_channel_data(img, film_channels[k].name))
      return missing(err, label, film_channels[k].name);

  int rc = cv_film_init(f, img->width, img->height, has_feature_variance, err);
  if (rc) return rc;
  size_t n = cv_film_pixels(f);
  for (int c = 0; c < 3 && rc == CV_OK; c++) {
    const float *plane = cv_image_channel_data(img, color_names[c]);
    rc = check_plane(img, color_names[c], plane, 0, label, err);
    if (rc == CV_OK) interleave(f->color, plane, 3, c, n);
  }
  for (int k = 0; k < NUM_FILM_CHANNELS && rc == CV_OK; k++) {
    const channel_def *d = &film_channels[k];
    float *buf = buffer_of(f, d);
    if (!buf) continue;
    const float *plane = cv_image_channel_data(img, d->name);
    int variance = d->buffer == offsetof(cv_film, variance) || d->group == FEATURE_VARIANCE;
    rc = check_plane(img, d->name, plane, variance, label, err);
    if (rc == CV_OK) interleave(buf, plane, d->stride, d->component, n);
  }
  const float *spp = cv_image_channel_data(img, "spp.Y");
  for (size_t i = 0; spp && rc == CV_OK && i < n; i++) {
    /* A count: a float that is not a whole number in range means a file
     * this reader misunderstands, so it is refused rather than rounded. */
    if (!(spp[i] >= 0.0f && spp[i] <= 4294967040.0f && spp[i] == floorf(spp[i])))
      rc = cv_error_set(err, CV_EPARSE, label, 0,
                        "channel spp.Y is not a sample count at pixel (%zu, %zu): %g",
                        i % (size_t)img->width, i / (size_t)img->width, (double)spp[i]);
    else
      f->spp[i] = (uint32_t)spp[i];
  }
  if (rc) cv_film_free(f);
  return rc;
}
