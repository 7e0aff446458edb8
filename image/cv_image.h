/* cv_image.h: image files: OpenEXR through the OpenEXRCore C API (named
 * float32 channels, read and write) and the Radiance .hdr environment maps.
 * Shared by the CLI, the daemon and the worker (environment maps). */
#ifndef CV_IMAGE_H
#define CV_IMAGE_H

#include "cv_error.h"
#include "cv_moments.h"

#include <stddef.h>

#define CV_IMAGE_MAX_CHANNELS 64
#define CV_IMAGE_MAX_SIDE 65536

/* A float32 plane per named channel, all width x height, row 0 at the top. */
typedef struct cv_image_channel {
  char name[64];
  float *data; /* owned by the cv_image holding it */
} cv_image_channel;

typedef struct cv_image_attribute {
  char name[64];
  char value[1024]; /* written as an EXR string attribute */
} cv_image_attribute;

typedef struct cv_image {
  int width, height;
  int num_channels;
  cv_image_channel channels[CV_IMAGE_MAX_CHANNELS];
  int num_attributes;
  cv_image_attribute attributes[32];
} cv_image;

/* Empty image of the given size. Returns 0 or CV_EINVAL. */
int cv_image_init(cv_image *img, int width, int height);

/* Adds a zeroed channel and returns its plane (borrowed; owned by img), or
 * NULL on allocation failure, a duplicate name or too many channels. */
float *cv_image_add_channel(cv_image *img, const char *name);

/* The plane of channel `name` (borrowed), NULL if absent. */
float *cv_image_channel_data(const cv_image *img, const char *name);

/* Sets (or replaces) a string attribute. Returns 0, CV_ELIMIT or CV_EINVAL. */
int cv_image_set_attribute(cv_image *img, const char *name, const char *value);

/* The value of string attribute `name` (borrowed), NULL if absent. */
const char *cv_image_attribute_value(const cv_image *img, const char *name);

void cv_image_free(cv_image *img);

/* Writes a scanline EXR, float32 channels, ZIP compression, with img's
 * string attributes. Channels are written in the order EXR requires
 * (sorted by name); readers see them by name. */
int cv_exr_write(const char *path, const cv_image *img, cv_error *err);

/* Reads every channel of a scanline or tiled EXR as float32, and its string
 * attributes. img is new on success (cv_image_free). */
int cv_exr_read(const char *path, cv_image *img, cv_error *err);

/* The renderer's channels from a moment buffer covering the whole image:
 * R,G,B (mean), variance.R/G/B (variance of the mean), albedo.R/G/B,
 * normal.X/Y/Z, depth.Z, spp.Y. img is new on success. */
int cv_image_from_moments(cv_image *img, const cv_moments *m, cv_error *err);

/* Reads a Radiance RGBE (.hdr) file into linear float RGB, 3 floats per
 * pixel, row 0 at the top. *rgb is new (free()). */
int cv_hdr_read(const char *path, int *width, int *height, float **rgb, cv_error *err);

#endif
