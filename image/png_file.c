/* png_file.c: the tone-mapped sRGB preview of a render (cv_image.h),
 * through libpng with its errors caught by setjmp so a failed write is a
 * returned error, never libpng's default abort. */
#include "cv_files.h"
#include "cv_image.h"

#include <errno.h>
#include <math.h>
#include <png.h>
#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* The sRGB transfer function of a linear value in [0, 1]. */
static double srgb_encode(double v) {
  return v <= 0.0031308 ? 12.92 * v : 1.055 * pow(v, 1.0 / 2.4) - 0.055;
}

/* A linear radiance to an 8-bit sRGB code: exposure, clamp, encode, round.
 * Non-finite values (none should reach here) show as black, not garbage. */
static png_byte to_srgb8(float linear, double scale) {
  double v = (double)linear * scale;
  if (!(v > 0.0)) return 0;
  if (v >= 1.0) return 255;
  return (png_byte)lround(255.0 * srgb_encode(v));
}

typedef struct png_failure {
  jmp_buf jump;
  char message[200];
} png_failure;

static void on_png_error(png_structp png, png_const_charp message) {
  png_failure *f = png_get_error_ptr(png);
  snprintf(f->message, sizeof f->message, "%s", message);
  longjmp(f->jump, 1);
}

static void on_png_warning(png_structp png, png_const_charp message) {
  (void)png;
  (void)message;
}

/* Everything that must outlive a longjmp out of libpng: not on the stack
 * of the function that calls setjmp. */
typedef struct png_job {
  FILE *fp;
  png_structp png;
  png_infop info;
  png_byte *row;
} png_job;

static int write_rows(png_job *job, png_failure *failure, int width, int height, const float *rgb,
                      double scale) {
  if (setjmp(failure->jump)) return -1;
  png_init_io(job->png, job->fp);
  png_set_IHDR(job->png, job->info, (png_uint_32)width, (png_uint_32)height, 8, PNG_COLOR_TYPE_RGB,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_sRGB_gAMA_and_cHRM(job->png, job->info, PNG_sRGB_INTENT_PERCEPTUAL);
  png_write_info(job->png, job->info);
  for (int y = 0; y < height; y++) {
    const float *src = rgb + (size_t)y * (size_t)width * 3;
    for (size_t i = 0; i < (size_t)width * 3; i++) job->row[i] = to_srgb8(src[i], scale);
    png_write_row(job->png, job->row);
  }
  png_write_end(job->png, job->info);
  return 0;
}

int cv_png_write_srgb(const char *path, int width, int height, const float *rgb, float exposure,
                      cv_error *err) {
  if (width <= 0 || height <= 0 || !rgb || !(fabsf(exposure) <= 32.0f))
    return cv_error_set(err, CV_EINVAL, path, 0, "PNG preview: bad size %dx%d or exposure", width,
                        height);
  size_t len = strlen(path);
  char *tmp = malloc(len + 16);
  if (!tmp) return cv_error_set(err, CV_ENOMEM, path, 0, "PNG preview: out of memory");
  /* A temporary file beside the target, renamed over it once whole: a
   * reader (the HTTP API, the dashboard) never sees half a preview. */
  memcpy(tmp, path, len);
  memcpy(tmp + len, ".tmp.XXXXXX", 12);
  int fd = mkstemp(tmp);
  if (fd < 0) {
    int rc = cv_error_set(err, CV_EIO, path, 0, "PNG preview: cannot create: %s", strerror(errno));
    free(tmp);
    return rc;
  }
  png_job job = {fdopen(fd, "wb"), NULL, NULL, malloc((size_t)width * 3)};
  png_failure failure = {.message = ""};
  int rc = CV_OK;
  if (!job.fp || !job.row) {
    rc = cv_error_set(err, CV_ENOMEM, path, 0, "PNG preview: out of memory");
  } else {
    job.png =
        png_create_write_struct(PNG_LIBPNG_VER_STRING, &failure, on_png_error, on_png_warning);
    job.info = job.png ? png_create_info_struct(job.png) : NULL;
    if (!job.info)
      rc = cv_error_set(err, CV_ENOMEM, path, 0, "PNG preview: libpng out of memory");
    else if (write_rows(&job, &failure, width, height, rgb, exp2((double)exposure)))
      rc = cv_error_set(err, CV_EIO, path, 0, "PNG preview: %s", failure.message);
  }
  if (job.png) png_destroy_write_struct(&job.png, &job.info);
  free(job.row);
  if (job.fp) {
    if (rc == CV_OK && (fflush(job.fp) != 0 || fsync(fileno(job.fp)) != 0))
      rc = cv_error_set(err, CV_EIO, path, 0, "PNG preview: cannot write: %s", strerror(errno));
    if (fclose(job.fp) != 0 && rc == CV_OK)
      rc = cv_error_set(err, CV_EIO, path, 0, "PNG preview: cannot write: %s", strerror(errno));
  } else {
    close(fd);
  }
  if (rc == CV_OK && rename(tmp, path) != 0)
    rc = cv_error_set(err, CV_EIO, path, 0, "PNG preview: cannot rename into place: %s",
                      strerror(errno));
  if (rc)
    remove(tmp);
  else
    cv_sync_parent_folder(path);
  free(tmp);
  return rc;
}
