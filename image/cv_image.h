/* cv_image.h: image files: OpenEXR through the OpenEXRCore C API (named
 * float32 channels, read and write) and the Radiance .hdr environment maps.
 * Shared by the CLI, the daemon and the worker (environment maps). */
#ifndef CV_IMAGE_H
#define CV_IMAGE_H

#include "cv_error.h"
#include "cv_film.h"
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

/* What a render adds beside a film's channels. */
typedef struct cv_film_outputs {
  const float *denoised; /* 3/pixel, or NULL: R,G,B become the denoised colour
                            and the noisy mean moves to noisy.R/G/B */
  const float *error;    /* 1/pixel, or NULL: error.Y, the estimated expected
                            relative squared error of R,G,B */
} cv_film_outputs;

/* The renderer's EXR channels of a film: R,G,B, variance.R/G/B (variance of
 * the mean of the noisy colour), albedo.R/G/B, normal.X/Y/Z, depth.Z,
 * albedoVariance.R/G/B, normalVariance.X/Y/Z, depthVariance.Z (when the
 * film has them), spp.Y, and noisy.R/G/B and error.Y from outputs (NULL:
 * none). img is new on success. */
int cv_image_from_film(cv_image *img, const cv_film *f, const cv_film_outputs *outputs,
                       cv_error *err);

/* The same for a moment buffer covering the whole image (a film made and
 * dropped on the way). img is new on success. */
int cv_image_from_moments(cv_image *img, const cv_moments *m, cv_error *err);

/* A new film from an image with the renderer's channels: the noisy colour
 * from noisy.R/G/B when present (a denoised file), else R,G,B; variance,
 * albedo, normal and depth required; the feature variances used when all
 * seven are present; spp.Y optional (0 = unknown). A non-finite colour, a
 * negative or non-finite variance is CV_EPARSE naming the channel and the
 * pixel; label names the file in messages (may be NULL). */
int cv_film_from_image(cv_film *f, const cv_image *img, const char *label, cv_error *err);

/* Writes linear RGB (3 floats per pixel, row 0 at the top) as an 8-bit
 * sRGB PNG: scaled by 2^exposure, clamped to [0, 1] (no tone curve: a
 * preview that shows the render as a display would), encoded with the
 * sRGB transfer function. Written to a temporary file and renamed. */
int cv_png_write_srgb(const char *path, int width, int height, const float *rgb, float exposure,
                      cv_error *err);

/* Reads a Radiance RGBE (.hdr) file into linear float RGB, 3 floats per
 * pixel, row 0 at the top. *rgb is new (free()). */
int cv_hdr_read(const char *path, int *width, int *height, float **rgb, cv_error *err);

#endif
