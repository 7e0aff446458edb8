/* test_strategies.c: light sampling alone, BSDF sampling alone and their
 * MIS combination are three unbiased estimators of the same image, so
 * they must agree within their error bars: on the Cornell box (small area
 * light, diffuse) and on glossy and metallic spheres under the
 * non-uniform default sky (GGX sampling and environment importance
 * sampling). A wrong pdf anywhere shows up as a disagreement. */
#include "cv_render.h"
#include "cv_test.h"
#include "scene_fixtures.h"

#define W 24
#define H 24

static void render(const cv_scene *s, cv_light_strategy strategy, uint32_t spp, cv_moments *out) {
  cv_render_settings st;
  cv_render_settings_default(&st);
  st.width = W;
  st.height = H;
  st.strategy = strategy;
  st.seed = 100 + (uint64_t)strategy;
  ASSERT_OK(cv_moments_init(out, 0, 0, W, H));
  ASSERT_OK(cv_render_image(s, &st, 0, spp, out, NULL, NULL));
}

/* Compares the whole image and its four quadrants, per channel. */
static void compare(const char *label, const cv_scene *s, uint32_t spp) {
  cv_moments m[3];
  const char *names[3] = {"mis", "nee", "bsdf"};
  for (int k = 0; k < 3; k++) render(s, (cv_light_strategy)k, spp, &m[k]);
  const int regions[5][4] = {{0, 0, W, H},
                             {0, 0, W / 2, H / 2},
                             {W / 2, 0, W, H / 2},
                             {0, H / 2, W / 2, H},
                             {W / 2, H / 2, W, H}};
  for (int r = 0; r < 5; r++)
    for (int c = 0; c < 3; c++) {
      double mean[3], se[3];
      for (int k = 0; k < 3; k++)
        fixture_region_mean(&m[k], c, regions[r][0], regions[r][1], regions[r][2], regions[r][3],
                            &mean[k], &se[k]);
      if (r == 0)
        printf("%s ch%d: mis %.5f+-%.5f nee %.5f+-%.5f bsdf %.5f+-%.5f\n", label, c, mean[0], se[0],
               mean[1], se[1], mean[2], se[2]);
      for (int a = 0; a < 3; a++)
        for (int b = a + 1; b < 3; b++) {
          double bar = 4.5 * sqrt(se[a] * se[a] + se[b] * se[b]) + 1e-6;
          if (fabs(mean[a] - mean[b]) > bar)
            CV_FAIL("%s region %d channel %d: %s %.6f vs %s %.6f differ by more than %.6f", label,
                    r, c, names[a], mean[a], names[b], mean[b], bar);
        }
    }
  for (int k = 0; k < 3; k++) cv_moments_free(&m[k]);
}

static cv_scene *spheres_under_sky(void) {
  cv_scene *s = cv__scene_new("spheres");
  cv_material glossy, metal, floor;
  cv__material_default(&glossy);
  glossy.base_color = v3(0.7f, 0.3f, 0.2f);
  glossy.specular = 1.0f;
  glossy.roughness = 0.35f;
  cv__material_default(&metal);
  metal.base_color = v3(0.9f, 0.8f, 0.5f);
  metal.metallic = 1.0f;
  metal.roughness = 0.5f;
  cv__material_default(&floor);
  floor.base_color = v3s(0.5f);
  fixture_add_sphere(s, v3(-1.1f, 1, 0), 1.0f, 16, fixture_add_material(s, &glossy));
  fixture_add_sphere(s, v3(1.1f, 1, 0), 1.0f, 16, fixture_add_material(s, &metal));
  fixture_add_quad(s, v3(-4, 0, -4), v3(-4, 0, 4), v3(4, 0, 4), v3(4, 0, -4),
                   fixture_add_material(s, &floor));
  cv_scene_options opt;
  cv_scene_options_default(&opt);
  opt.environment = CV_ENV_SKY;
  fixture_finalize(s, &opt);
  fixture_camera(s, v3(0, 2.5f, 6), v3(0, 0.8f, 0), v3(0, 1, 0), 40.0f);
  return s;
}

int main(void) {
  cv_scene *box = NULL;
  cv_error err = {0};
  ASSERT_OK(cv_scene_load("cornell-box", NULL, &box, &err));
  compare("cornell-box", box, 256);
  cv_scene_free(box);

  cv_scene *spheres = spheres_under_sky();
  compare("spheres", spheres, 128);
  cv_scene_free(spheres);
  printf("strategies: ok\n");
  return 0;
}
