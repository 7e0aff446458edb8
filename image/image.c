/* image.c: the cv_image container (named float32 planes and string
 * attributes) and the renderer's channel layout built from a moment buffer. */
#include "cv_image.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define CV_IMAGE_MAX_ATTRIBUTES \
  ((int)(sizeof(((cv_image *)0)->attributes) / sizeof(((cv_image *)0)->attributes[0])))

int cv_image_init(cv_image *img, int width, int height) {
  if (!img) return CV_EINVAL;
  memset(img, 0, sizeof *img);
  if (width <= 0 || height <= 0 || width > CV_IMAGE_MAX_SIDE || height > CV_IMAGE_MAX_SIDE)
    return CV_EINVAL;
  img->width = width;
  img->height = height;
  return CV_OK;
}

float *cv_image_add_channel(cv_image *img, const char *name) {
  if (!img || !name || !name[0] || strlen(name) >= sizeof img->channels[0].name) return NULL;
  if (img->width <= 0 || img->height <= 0) return NULL;
  if (img->num_channels >= CV_IMAGE_MAX_CHANNELS) return NULL;
  if (cv_image_channel_data(img, name)) return NULL;
  float *data = calloc((size_t)img->width * (size_t)img->height, sizeof *data);
  if (!data) return NULL;
  cv_image_channel *ch = &img->channels[img->num_channels++];
  snprintf(ch->name, sizeof ch->name, "%s", name);
  ch->data = data;
  return data;
}

float *cv_image_channel_data(const cv_image *img, const char *name) {
  if (!img || !name) return NULL;
  for (int i = 0; i < img->num_channels; i++)
    if (strcmp(img->channels[i].name, name) == 0) return img->channels[i].data;
  return NULL;
}

int cv_image_set_attribute(cv_image *img, const char *name, const char *value) {
  if (!img || !name || !name[0] || !value) return CV_EINVAL;
  if (strlen(name) >= sizeof img->attributes[0].name ||
      strlen(value) >= sizeof img->attributes[0].value)
    return CV_ELIMIT;
  cv_image_attribute *a = NULL;
  for (int i = 0; i < img->num_attributes; i++)
    if (strcmp(img->attributes[i].name, name) == 0) a = &img->attributes[i];
  if (!a) {
    if (img->num_attributes >= CV_IMAGE_MAX_ATTRIBUTES) return CV_ELIMIT;
    a = &img->attributes[img->num_attributes++];
    snprintf(a->name, sizeof a->name, "%s", name);
  }
  snprintf(a->value, sizeof a->value, "%s", value);
  return CV_OK;
}

const char *cv_image_attribute_value(const cv_image *img, const char *name) {
  if (!img || !name) return NULL;
  for (int i = 0; i < img->num_attributes; i++)
    if (strcmp(img->attributes[i].name, name) == 0) return img->attributes[i].value;
  return NULL;
}

void cv_image_free(cv_image *img) {
  if (!img) return;
  for (int i = 0; i < img->num_channels && i < CV_IMAGE_MAX_CHANNELS; i++)
    free(img->channels[i].data);
  /* Zeroed, so a second free or a re-init is harmless. */
  memset(img, 0, sizeof *img);
}

/* EXR has no double channels; a double that overflows float must stay finite
 * so that readers' statistics (and our estimator) never see Inf. NaN cannot
 * come from accepted samples; should one appear it is written as 0. */
static float saturate_float(double v) {
  if (isnan(v)) return 0.0f;
  if (v > FLT_MAX) return FLT_MAX;
  if (v < -FLT_MAX) return -FLT_MAX;
  return (float)v;
}

int cv_image_from_moments(cv_image *img, const cv_moments *m, cv_error *err) {
  if (img) memset(img, 0, sizeof *img);
  if (!img || !m || !m->pixels)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "image from moments: no moment buffer");
  if (m->x0 != 0 || m->y0 != 0)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "image from moments: buffer starts at (%d, %d), not at (0, 0)", m->x0,
                        m->y0);
  if (cv_image_init(img, m->width, m->height) != CV_OK)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "image from moments: bad size %dx%d", m->width,
                        m->height);

  /* Channel name -> where its value comes from. */
  enum { MEAN, VARIANCE, FEATURE, COUNT };
  static const struct {
    const char *name;
    int kind, index;
  } layout[] = {
      {"R", MEAN, 0},
      {"G", MEAN, 1},
      {"B", MEAN, 2},
      {"variance.R", VARIANCE, 0},
      {"variance.G", VARIANCE, 1},
      {"variance.B", VARIANCE, 2},
      {"albedo.R", FEATURE, CV_FEATURE_ALBEDO + 0},
      {"albedo.G", FEATURE, CV_FEATURE_ALBEDO + 1},
      {"albedo.B", FEATURE, CV_FEATURE_ALBEDO + 2},
      {"normal.X", FEATURE, CV_FEATURE_NORMAL + 0},
      {"normal.Y", FEATURE, CV_FEATURE_NORMAL + 1},
      {"normal.Z", FEATURE, CV_FEATURE_NORMAL + 2},
      {"depth.Z", FEATURE, CV_FEATURE_DEPTH},
      {"spp.Y", COUNT, 0},
  };
  size_t count = (size_t)m->width * (size_t)m->height;
  for (size_t c = 0; c < sizeof layout / sizeof layout[0]; c++) {
    float *plane = cv_image_add_channel(img, layout[c].name);
    if (!plane) {
      cv_image_free(img);
      return cv_error_set(err, CV_ENOMEM, NULL, 0,
                          "image from moments: no memory for channel %s (%dx%d)", layout[c].name,
                          m->width, m->height);
    }
    int k = layout[c].index;
    for (size_t i = 0; i < count; i++) {
      const cv_pixel_moments *p = &m->pixels[i];
      double v = 0.0;
      switch (layout[c].kind) {
        case MEAN:
          v = p->mean[k];
          break;
        case VARIANCE:
          v = cv_pixel_variance_of_mean(p, k);
          break;
        case FEATURE:
          v = p->feature_mean[k];
          break;
        default:
          v = (double)p->n;
          break;
      }
      plane[i] = saturate_float(v);
    }
  }
  return CV_OK;
}
