/* test_obj_gltf_pair.c: the same scene written as OBJ+MTL(+ECS camera) and as
 * glTF (tests/data/pair, see make_pair.py) must load to equivalent scenes
 * and render to statistically equal images.
 *
 * Both are rendered at 48 x 48 with 64 samples per pixel and different seeds
 * (so the two estimates are independent), and every compared mean (the whole
 * image and six 8 x 8 blocks, per channel) must agree within 4 combined
 * standard errors, each taken from the moment buffers' per-pixel variance of
 * the mean. */
#include "cv_render.h"
#include "cv_test.h"
#include "test_util.h"
#include "vecmath.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define SIZE 48
#define SPP 64
#define BLOCK 8

typedef struct region_stat {
  double mean[3], var[3]; /* mean of pixel means and its variance */
} region_stat;

static region_stat region(const cv_moments *m, int x0, int y0, int w, int h) {
  region_stat r;
  memset(&r, 0, sizeof r);
  double n = (double)w * h;
  for (int y = y0; y < y0 + h; y++)
    for (int x = x0; x < x0 + w; x++) {
      const cv_pixel_moments *p = &m->pixels[(size_t)y * m->width + x];
      for (int c = 0; c < 3; c++) {
        r.mean[c] += p->mean[c] / n;
        r.var[c] += cv_pixel_variance_of_mean(p, c) / (n * n);
      }
    }
  return r;
}

static cv_scene *load(const char *path) {
  cv_scene_options opt;
  cv_scene_options_default(&opt);
  opt.environment = CV_ENV_NONE; /* only the emissive quad lights the room */
  return cv_test_load_scene(path, &opt);
}

static void render(const cv_scene *s, uint64_t seed, cv_moments *m) {
  cv_render_settings st;
  cv_render_settings_default(&st);
  st.width = SIZE;
  st.height = SIZE;
  st.seed = seed;
  ASSERT_OK(cv_moments_init(m, 0, 0, SIZE, SIZE));
  ASSERT_OK(cv_render_image(s, &st, 0, SPP, m, NULL, NULL));
  ASSERT_EQ(cv_moments_rejected(m), 0);
  for (int i = 0; i < SIZE * SIZE; i++) ASSERT_EQ(m->pixels[i].n, SPP);
}

static void compare(const char *what, const region_stat *a, const region_stat *b) {
  static const char *const channel = "RGB";
  for (int c = 0; c < 3; c++) {
    double diff = a->mean[c] - b->mean[c], se = sqrt(a->var[c] + b->var[c]);
    fprintf(stderr, "%-12s %c: obj %.5f gltf %.5f  diff %+.5f  (%.2f se)\n", what, channel[c],
            a->mean[c], b->mean[c], diff, se > 0 ? diff / se : 0.0);
    if (!(fabs(diff) <= 4.0 * se))
      CV_FAIL("%s channel %c: OBJ %.6f vs glTF %.6f differ by %.2f standard errors", what,
              channel[c], a->mean[c], b->mean[c], se > 0 ? fabs(diff) / se : INFINITY);
  }
}

int main(void) {
  char obj_path[1024], gltf_path[1024];
  cv_test_data_path(obj_path, sizeof obj_path, "pair/pair.obj");
  cv_test_data_path(gltf_path, sizeof gltf_path, "pair/pair.gltf");
  cv_scene *obj = load(obj_path), *gltf = load(gltf_path);

  /* Same structure: triangles, emitters, bounds, camera. */
  cv_scene_info io, ig;
  cv_scene_get_info(obj, &io);
  cv_scene_get_info(gltf, &ig);
  ASSERT_EQ(io.triangles, 24);
  ASSERT_EQ(ig.triangles, io.triangles);
  ASSERT_EQ(ig.emissive_triangles, 2);
  ASSERT_EQ(io.emissive_triangles, ig.emissive_triangles);
  ASSERT_EQ(ig.punctual_lights, 0);
  for (int k = 0; k < 3; k++) {
    ASSERT_NEAR(ig.bounds_min[k], io.bounds_min[k], 1e-6);
    ASSERT_NEAR(ig.bounds_max[k], io.bounds_max[k], 1e-6);
  }
  cv_camera co, cg;
  cv_scene_camera(obj, &co);
  cv_scene_camera(gltf, &cg);
  ASSERT_NEAR(cg.vfov_degrees, 45.0, 1e-4);
  ASSERT_NEAR(co.vfov_degrees, cg.vfov_degrees, 1e-4);
  cv_vec3 fo = v3_normalize(v3(co.forward[0], co.forward[1], co.forward[2]));
  cv_vec3 fg = v3_normalize(v3(cg.forward[0], cg.forward[1], cg.forward[2]));
  ASSERT_TRUE(v3_dot(fo, fg) > 0.99999f);
  for (int k = 0; k < 3; k++) ASSERT_NEAR(co.position[k], cg.position[k], 1e-6);

  cv_moments mo, mg;
  render(obj, 1, &mo);
  render(gltf, 2, &mg);

  region_stat ao = region(&mo, 0, 0, SIZE, SIZE), ag = region(&mg, 0, 0, SIZE, SIZE);
  for (int c = 0; c < 3; c++) {
    /* The room is lit and the estimate precise enough to mean something. */
    ASSERT_TRUE(ao.mean[c] > 0.01 && ag.mean[c] > 0.01);
    ASSERT_TRUE(sqrt(ao.var[c]) < 0.05 * ao.mean[c]);
  }
  compare("image", &ao, &ag);
  /* Blocks: left (red) wall, right (green) wall, ceiling with the light,
   * back wall, the box, the floor. */
  static const int blocks[6][2] = {{0, 2}, {5, 2}, {2, 0}, {1, 1}, {3, 3}, {2, 5}};
  for (int b = 0; b < 6; b++) {
    char name[32];
    snprintf(name, sizeof name, "block %d,%d", blocks[b][0], blocks[b][1]);
    region_stat bo = region(&mo, blocks[b][0] * BLOCK, blocks[b][1] * BLOCK, BLOCK, BLOCK);
    region_stat bg = region(&mg, blocks[b][0] * BLOCK, blocks[b][1] * BLOCK, BLOCK, BLOCK);
    compare(name, &bo, &bg);
  }
  /* The left wall is red and the right wall green in both renders. */
  region_stat lo = region(&mo, 0, 2 * BLOCK, BLOCK, BLOCK);
  region_stat ro = region(&mo, 5 * BLOCK, 2 * BLOCK, BLOCK, BLOCK);
  ASSERT_TRUE(lo.mean[0] > 2.0 * lo.mean[1]);
  ASSERT_TRUE(ro.mean[1] > 2.0 * ro.mean[0]);

  cv_moments_free(&mo);
  cv_moments_free(&mg);
  cv_scene_free(obj);
  cv_scene_free(gltf);
  return 0;
}
