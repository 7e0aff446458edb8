/* image.c: the cv_image container (named float32 planes and string
 * attributes). */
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
