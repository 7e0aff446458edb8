/* test_furnace.c: white-furnace tests. A convex object in a uniform
 * environment of radiance 1 must look exactly like albedo x 1: a Lambertian
 * sphere of albedo 1 and 0.5, a perfect mirror, and a glass sphere (a
 * lossless dielectric returns every photon). Background pixels are exactly 1. */
#include "cv_image.h"
#include "cv_render.h"
#include "cv_test.h"
#include "scene_fixtures.h"

#include <stdio.h>
#include <unistd.h>

#define W 32
#define H 32
#define SPP 64

/* Renders a sphere with material m in a constant environment and checks the
 * sphere's pixels against `expected` within 4 standard errors (+ tol). */
static void furnace_env(const char *label, const cv_material *m, const cv_scene_options *opt,
                        double env, double expected, double tol) {
  cv_scene *s = cv__scene_new(label);
  uint32_t mi = fixture_add_material(s, m);
  fixture_add_sphere(s, v3(0, 0, 0), 1.0f, 24, mi);
  fixture_finalize(s, opt);
  fixture_camera(s, v3(0, 0, 4), v3(0, 0, 0), v3(0, 1, 0), 40.0f);
  cv_render_settings st;
  cv_render_settings_default(&st);
  st.width = W;
  st.height = H;
  st.max_depth = 64;
  st.rr_start_depth = 64; /* no roulette: its noise would only widen the bars */
  cv_moments out;
  ASSERT_OK(cv_moments_init(&out, 0, 0, W, H));
  ASSERT_OK(cv_render_image(s, &st, 0, SPP, &out, NULL, NULL));
  /* The sphere spans about +-14 pixels around the centre: take the middle 12x12. */
  for (int c = 0; c < 3; c++) {
    double mean, se;
    fixture_region_mean(&out, c, 10, 10, 22, 22, &mean, &se);
    printf("%s channel %d: %.6f +- %.6f (expected %.6f)\n", label, c, mean, se, expected);
    ASSERT_NEAR(mean, expected, 4.0 * se + tol);
    /* Corner pixels see only the environment. */
    ASSERT_NEAR(out.pixels[0].mean[c], env, 1e-6 * env);
  }
  cv_moments_free(&out);
  cv_scene_free(s);
}

static void furnace(const char *label, const cv_material *m, double expected, double tol) {
  cv_scene_options opt;
  cv_scene_options_default(&opt);
  opt.environment = CV_ENV_CONSTANT;
  furnace_env(label, m, &opt, 1.0, expected, tol);
}

/* The same furnace through an equirectangular .hdr map of constant
 * radiance: exercises map loading and its importance sampling. */
static void furnace_map(const cv_material *m, double albedo) {
  char path[] = "/tmp/cv_furnace_XXXXXX.hdr";
  int fd = mkstemps(path, 4);
  ASSERT_TRUE(fd >= 0);
  FILE *f = fdopen(fd, "wb");
  ASSERT_TRUE(f != NULL);
  const int w = 16, h = 8;
  fprintf(f, "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y %d +X %d\n", h, w);
  for (int i = 0; i < w * h; i++) fputc(128, f), fputc(128, f), fputc(128, f), fputc(130, f);
  fclose(f);
  int rw, rh;
  float *rgb;
  cv_error err = {0};
  ASSERT_OK(cv_hdr_read(path, &rw, &rh, &rgb, &err));
  double radiance = rgb[0];
  free(rgb);
  cv_scene_options opt;
  cv_scene_options_default(&opt);
  opt.environment = CV_ENV_MAP;
  opt.env_path = path;
  furnace_env("lambert in .hdr map", m, &opt, radiance, albedo * radiance, 1e-4 * radiance);
  unlink(path);
}

int main(void) {
  cv_material m;
  cv__material_default(&m);
  m.base_color = v3s(1.0f);
  furnace("lambert albedo 1", &m, 1.0, 1e-4);
  m.base_color = v3s(0.5f);
  furnace("lambert albedo 0.5", &m, 0.5, 1e-4);
  furnace_map(&m, 0.5);

  cv__material_default(&m);
  m.base_color = v3s(1.0f);
  m.metallic = 1.0f;
  m.roughness = 0.0f;
  furnace("mirror", &m, 1.0, 1e-4);

  cv__material_default(&m);
  m.base_color = v3s(1.0f);
  m.transmission = 1.0f;
  m.ior = 1.5f;
  furnace("glass", &m, 1.0, 2e-3);
  m.thin_walled = 1;
  furnace("thin glass", &m, 1.0, 2e-3);
  printf("furnace: ok\n");
  return 0;
}
