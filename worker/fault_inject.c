/* fault_inject.c: the non-finite-sample test hook (fault_inject.h). */
#include "fault_inject.h"

#include <math.h>

/* Adds bad sample j to p: NaN, +Inf or -Inf by turns, in one colour channel
 * or feature after another (the rejection checks both). */
static void add_bad_sample(cv_pixel_moments *p, uint64_t j) {
  double values[3 + CV_FEATURE_COUNT];
  for (int i = 0; i < 3 + CV_FEATURE_COUNT; i++) values[i] = 0.5;
  static const double bad[3] = {NAN, INFINITY, -INFINITY};
  values[(j / 3) % (3 + CV_FEATURE_COUNT)] = bad[j % 3];
  cv_pixel_add_sample(p, values, values + 3);
}

int cv__inject_nonfinite(const cv_scene *scene, const cv_render_settings *settings, uint32_t s0,
                         uint32_t s1, cv_moments *m, int n) {
  uint64_t pixels = (uint64_t)m->width * (uint64_t)m->height, range = s1 - s0;
  uint64_t room = range > 1 ? pixels * (range - 1) : 0;
  uint64_t total = 3 * (uint64_t)n < room ? 3 * (uint64_t)n : room;
  for (uint64_t p = 0; p < pixels && p < total; p++) {
    uint32_t bad = (uint32_t)(total / pixels + (p < total % pixels));
    cv_moments one;
    int rc = cv_moments_init(&one, m->x0 + (int)(p % (uint64_t)m->width),
                             m->y0 + (int)(p / (uint64_t)m->width), 1, 1);
    if (rc) return rc;
    for (uint32_t k = 0; k < bad; k++) add_bad_sample(&one.pixels[0], p + k * pixels);
    rc = cv_render_tile(scene, settings, s0 + bad, s1, &one);
    if (rc == CV_OK) m->pixels[p] = one.pixels[0];
    cv_moments_free(&one);
    if (rc) return rc;
  }
  return (int)total;
}
