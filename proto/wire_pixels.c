/* wire_pixels.c: moment pixels on the wire (cv_wire.h), 88 bytes a pixel
 * instead of the 168 of the in-memory double moments. Counts travel
 * exactly; means and M2 as float32, whose rounding (~6e-8 relative) is
 * orders of magnitude below the Monte Carlo noise of any unit; the
 * coordinator merges them in double. The conversion is deterministic, so
 * merged images stay bit-identical whatever worker rendered a unit. */
#include "cv_wire.h"
#include "wire_bytes.h"

#include <float.h>
#include <math.h>

/* A double as float32, saturated: a finite sample beyond float range (a
 * firefly of 1e20 has an M2 of 1e40) must not become an Inf, which the
 * coordinator refuses -- the unit would be refused from every worker that
 * renders it. The film saturates the same way (cv_film.h). */
static float saturate(double v) {
  if (v > FLT_MAX) return FLT_MAX;
  if (v < -FLT_MAX) return -FLT_MAX;
  return (float)v;
}

void cv_wire_pixels_pack(const cv_moments *m, unsigned char *out) {
  size_t n = (size_t)m->width * (size_t)m->height;
  cv_wire_buf b = {out, 0, n * CV_WIRE_PIXEL_BYTES};
  for (size_t i = 0; i < n; i++) {
    const cv_pixel_moments *p = &m->pixels[i];
    cv__ww_uint(&b, p->n, 4);
    cv__ww_uint(&b, p->rejected, 4);
    for (int c = 0; c < 3; c++) cv__ww_f32(&b, saturate(p->mean[c]));
    for (int c = 0; c < 3; c++) cv__ww_f32(&b, saturate(p->m2[c]));
    for (int k = 0; k < CV_FEATURE_COUNT; k++) cv__ww_f32(&b, saturate(p->feature_mean[k]));
    for (int k = 0; k < CV_FEATURE_COUNT; k++) cv__ww_f32(&b, saturate(p->feature_m2[k]));
  }
}

int cv_wire_pixels_unpack(const unsigned char *pixels, cv_moments *m, cv_error *err) {
  size_t n = (size_t)m->width * (size_t)m->height;
  cv__wr r = {pixels, n * CV_WIRE_PIXEL_BYTES, 0, NULL};
  for (size_t i = 0; i < n; i++) {
    cv_pixel_moments *p = &m->pixels[i];
    p->n = (uint32_t)cv__wr_uint(&r, 4, "n");
    p->rejected = (uint32_t)cv__wr_uint(&r, 4, "rejected");
    double v[6 + 2 * CV_FEATURE_COUNT];
    int bad = 0;
    for (size_t k = 0; k < sizeof v / sizeof v[0]; k++) {
      v[k] = (double)cv__wr_f32(&r, "moments");
      bad |= !isfinite(v[k]);
    }
    for (int c = 0; c < 3; c++) {
      p->mean[c] = v[c];
      p->m2[c] = v[3 + c];
      bad |= p->m2[c] < 0.0;
    }
    for (int k = 0; k < CV_FEATURE_COUNT; k++) {
      p->feature_mean[k] = v[6 + k];
      p->feature_m2[k] = v[6 + CV_FEATURE_COUNT + k];
      bad |= p->feature_m2[k] < 0.0;
    }
    /* An empty pixel has nothing to spread: its moments must be zero. */
    if (p->n == 0)
      for (size_t k = 0; k < sizeof v / sizeof v[0]; k++) bad |= v[k] != 0.0;
    if (bad)
      return cv_error_set(err, CV_EPARSE, "UNIT_RESULT", 0,
                          "pixel %zu (%zu, %zu of the tile): non-finite or negative moments, or "
                          "moments with no samples",
                          i, i % (size_t)m->width, i / (size_t)m->width);
  }
  return CV_OK;
}
