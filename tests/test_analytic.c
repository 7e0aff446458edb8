/* test_analytic.c: cases with closed-form answers.
 * 1. A Lambertian plane of albedo rho under a uniform sky of radiance 1
 *    reflects exactly rho (it sees the whole upper hemisphere, nothing else).
 * 2. The same plane lit by a point light of intensity I at height h: each
 *    point has radiance rho/pi * I cos(theta) / r^2, per pixel. */
#include "cv_render.h"
#include "cv_test.h"
#include "scene_fixtures.h"

#define W 24
#define H 24

static cv_scene *plane_scene(float rho, const cv_scene_options *opt, const cv_punctual_light *l) {
  cv_scene *s = cv__scene_new("plane");
  cv_material m;
  cv__material_default(&m);
  m.base_color = v3s(rho);
  uint32_t mi = fixture_add_material(s, &m);
  const float e = 100.0f;
  fixture_add_quad(s, v3(-e, 0, -e), v3(-e, 0, e), v3(e, 0, e), v3(e, 0, -e), mi);
  if (l && cv__scene_add_light(s, l) < 0) CV_FAIL("cannot add light");
  fixture_finalize(s, opt);
  /* Straight down from height 5. */
  fixture_camera(s, v3(0, 5, 0), v3(0, 0, 0), v3(0, 0, -1), 50.0f);
  return s;
}

int main(void) {
  cv_render_settings st;
  cv_render_settings_default(&st);
  st.width = W;
  st.height = H;
  cv_moments out;

  /* 1. Uniform sky. */
  const float rho = 0.6f;
  cv_scene_options opt;
  cv_scene_options_default(&opt);
  opt.environment = CV_ENV_CONSTANT;
  cv_scene *s = plane_scene(rho, &opt, NULL);
  ASSERT_OK(cv_moments_init(&out, 0, 0, W, H));
  ASSERT_OK(cv_render_image(s, &st, 0, 64, &out, NULL, NULL));
  for (int c = 0; c < 3; c++) {
    double mean, se;
    fixture_region_mean(&out, c, 0, 0, W, H, &mean, &se);
    printf("sky: channel %d %.6f +- %.6f (expected %.6f)\n", c, mean, se, rho);
    ASSERT_NEAR(mean, rho, 4.0 * se + 1e-5);
  }
  cv_moments_free(&out);
  cv_scene_free(s);

  /* 2. Point light, no environment: compare every pixel to the formula
   * averaged over the pixel's footprint (8x8 points), within 4 standard
   * errors of the pixel (the only noise is the jitter inside the pixel). */
  const float h = 2.0f, intensity = 10.0f;
  cv_punctual_light light = {.type = CV_LIGHT_POINT,
                             .position = v3(0, h, 0),
                             .direction = v3(0, -1, 0),
                             .intensity = v3s(intensity)};
  opt.environment = CV_ENV_NONE;
  s = plane_scene(rho, &opt, &light);
  ASSERT_OK(cv_moments_init(&out, 0, 0, W, H));
  ASSERT_OK(cv_render_image(s, &st, 0, 64, &out, NULL, NULL));
  const float k = 5.0f * tanf(0.5f * 50.0f * CV_PI / 180.0f);
  double worst = 0.0, worst_sigma = 0.0;
  for (int y = 0; y < H; y++)
    for (int x = 0; x < W; x++) {
      double expected = 0.0;
      for (int j = 0; j < 8; j++)
        for (int i = 0; i < 8; i++) {
          double sx = 2.0 * (x + (i + 0.5) / 8.0) / W - 1.0,
                 sy = 1.0 - 2.0 * (y + (j + 0.5) / 8.0) / H;
          double px = sx * k, pz = -sy * k;
          double r2 = px * px + pz * pz + (double)h * h;
          expected += rho / CV_PI * intensity * (h / sqrt(r2)) / r2 / 64.0;
        }
      const cv_pixel_moments *p = &out.pixels[y * W + x];
      double se = sqrt(cv_pixel_variance_of_mean(p, 1));
      double sigmas = fabs(p->mean[1] - expected) / (se + 1e-3 * expected);
      worst = fmax(worst, fabs(p->mean[1] - expected) / expected);
      worst_sigma = fmax(worst_sigma, sigmas);
    }
  printf("point light: worst per-pixel relative error %.4g, %.2f standard errors\n", worst,
         worst_sigma);
  ASSERT_TRUE(worst_sigma < 4.5);
  ASSERT_TRUE(worst < 0.03);
  cv_moments_free(&out);
  cv_scene_free(s);
  printf("analytic: ok\n");
  return 0;
}
