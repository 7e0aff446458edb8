/* exr_fixture.c: writes a 4x2 EXR of known values in the renderer's channel
 * layout (cv_image_from_moments + cv_exr_write) to argv[1], so that
 * test_exr_readers.sh can check what external readers see without a render.
 *
 * Pixel i = x + 4 y (0..7) holds n = i + 2 samples and
 *   R = 0.25 i           G = 1 - 0.125 i     B = 0.5 + 0.5 (i mod 2)
 *   variance.R = 0.0625 i   variance.G = 0.03125 (7 - i)   variance.B = 1
 *   albedo = (0.125 i, 0.5, 0.25)   normal = i < 4 ? (1,0,0) : (0,0,-1)
 *   depth.Z = 1 + i      spp.Y = n
 *   albedoVariance = (0.25 i, 0, 0.5)   normalVariance = (0.125, 0, 0.0625 (i mod 2))
 *   depthVariance.Z = 0.5 i
 * All exact in float, so the readers' min, max and average are exact too. */
#include "cv_image.h"

#include <stdio.h>

int main(int argc, char **argv) {
  if (argc != 2) {
    fprintf(stderr, "usage: exr_fixture OUT.exr\n");
    return 2;
  }
  cv_moments m;
  if (cv_moments_init(&m, 0, 0, 4, 2) != CV_OK) return 1;
  for (int i = 0; i < 8; i++) {
    cv_pixel_moments *p = &m.pixels[i];
    p->n = (uint32_t)(i + 2);
    double nn = (double)p->n * (double)(p->n - 1);
    double var[3] = {0.0625 * i, 0.03125 * (7 - i), 1.0};
    p->mean[0] = 0.25 * i;
    p->mean[1] = 1.0 - 0.125 * i;
    p->mean[2] = 0.5 + 0.5 * (i % 2);
    /* variance of the mean = M2 / (n (n-1)); these products are exact. */
    for (int c = 0; c < 3; c++) p->m2[c] = var[c] * nn;
    p->feature_mean[CV_FEATURE_ALBEDO + 0] = 0.125 * i;
    p->feature_mean[CV_FEATURE_ALBEDO + 1] = 0.5;
    p->feature_mean[CV_FEATURE_ALBEDO + 2] = 0.25;
    p->feature_mean[CV_FEATURE_NORMAL + 0] = i < 4 ? 1.0 : 0.0;
    p->feature_mean[CV_FEATURE_NORMAL + 1] = 0.0;
    p->feature_mean[CV_FEATURE_NORMAL + 2] = i < 4 ? 0.0 : -1.0;
    p->feature_mean[CV_FEATURE_DEPTH] = 1.0 + i;
    /* Feature variances of the mean, stored as M2 = variance n (n-1) (exact). */
    double fvar[CV_FEATURE_COUNT] = {0.25 * i, 0.0, 0.5, 0.125, 0.0, 0.0625 * (i % 2), 0.5 * i};
    for (int k = 0; k < CV_FEATURE_COUNT; k++) p->feature_m2[k] = fvar[k] * nn;
  }
  cv_image img;
  cv_error err = {0};
  char msg[1024];
  int rc = cv_image_from_moments(&img, &m, &err);
  cv_moments_free(&m);
  if (rc == CV_OK) rc = cv_image_set_attribute(&img, "converge.fixture", "exr_fixture");
  if (rc == CV_OK) rc = cv_exr_write(argv[1], &img, &err);
  cv_image_free(&img);
  if (rc != CV_OK) {
    fprintf(stderr, "exr_fixture: %s\n", cv_error_format(&err, msg, sizeof msg));
    return 1;
  }
  return 0;
}
