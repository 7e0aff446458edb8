/* test_determinism.c: a work unit is a pure function of (scene, seed, tile,
 * sample range): the same bits on a rerun and across thread counts, and a
 * range split in two and merged agrees with the whole range. */
#include "cv_render.h"
#include "cv_test.h"

#include <string.h>

#define W 32
#define H 24

static void render(const cv_scene *scene, int threads, uint32_t s0, uint32_t s1, int x0, int y0,
                   int w, int h, cv_moments *out) {
  cv_render_settings st;
  cv_render_settings_default(&st);
  st.width = W;
  st.height = H;
  st.seed = 7;
  st.threads = threads;
  st.tile_size = 8;
  ASSERT_OK(cv_moments_init(out, x0, y0, w, h));
  if (threads == 1)
    ASSERT_OK(cv_render_tile(scene, &st, s0, s1, out));
  else
    ASSERT_OK(cv_render_image(scene, &st, s0, s1, out, NULL, NULL));
}

static double rel_diff(double a, double b) {
  double scale = fmax(fabs(a), fabs(b));
  return scale > 0.0 ? fabs(a - b) / scale : 0.0;
}

int main(void) {
  cv_scene *scene = NULL;
  cv_error err = {0};
  ASSERT_OK(cv_scene_load("cornell-box", NULL, &scene, &err));

  /* Same unit twice, and on 1 vs 2 threads: identical bits. */
  cv_moments a, b, c;
  render(scene, 1, 0, 64, 0, 0, W, H, &a);
  render(scene, 1, 0, 64, 0, 0, W, H, &b);
  render(scene, 2, 0, 64, 0, 0, W, H, &c);
  size_t bytes = sizeof(cv_pixel_moments) * W * H;
  ASSERT_TRUE(memcmp(a.pixels, b.pixels, bytes) == 0);
  ASSERT_TRUE(memcmp(a.pixels, c.pixels, bytes) == 0);

  /* A tile rendered on its own equals the same pixels of the full image. */
  cv_moments tile;
  render(scene, 1, 0, 64, 8, 4, 10, 6, &tile);
  for (int y = 0; y < 6; y++)
    ASSERT_TRUE(memcmp(&tile.pixels[y * 10], &a.pixels[(4 + y) * W + 8],
                       10 * sizeof(cv_pixel_moments)) == 0);

  /* [0,64) against [0,32) + [32,64) merged: 1e-12 relative. */
  cv_moments lo, hi;
  render(scene, 2, 0, 32, 0, 0, W, H, &lo);
  render(scene, 2, 32, 64, 0, 0, W, H, &hi);
  ASSERT_OK(cv_moments_merge(&lo, &hi));
  double worst_mean = 0.0, worst_m2 = 0.0;
  for (int i = 0; i < W * H; i++) {
    ASSERT_EQ(lo.pixels[i].n, a.pixels[i].n);
    for (int ch = 0; ch < 3; ch++) {
      worst_mean = fmax(worst_mean, rel_diff(lo.pixels[i].mean[ch], a.pixels[i].mean[ch]));
      worst_m2 = fmax(worst_m2, rel_diff(lo.pixels[i].m2[ch], a.pixels[i].m2[ch]));
    }
    for (int f = 0; f < CV_FEATURE_COUNT; f++)
      worst_mean =
          fmax(worst_mean, rel_diff(lo.pixels[i].feature_mean[f], a.pixels[i].feature_mean[f]));
  }
  printf("split-merge worst relative difference: mean %.3g, M2 %.3g\n", worst_mean, worst_m2);
  ASSERT_TRUE(worst_mean <= 1e-12);
  ASSERT_TRUE(worst_m2 <= 1e-12);

  /* A different seed gives a different image (the seed is really used). */
  cv_render_settings st;
  cv_render_settings_default(&st);
  st.width = W;
  st.height = H;
  st.seed = 8;
  cv_moments d;
  ASSERT_OK(cv_moments_init(&d, 0, 0, W, H));
  ASSERT_OK(cv_render_tile(scene, &st, 0, 64, &d));
  ASSERT_TRUE(memcmp(a.pixels, d.pixels, bytes) != 0);

  /* Units outside the image are refused. */
  cv_moments bad;
  ASSERT_OK(cv_moments_init(&bad, W - 4, 0, 8, 8));
  ASSERT_TRUE(cv_render_tile(scene, &st, 0, 1, &bad) < 0);

  cv_moments *all[] = {&a, &b, &c, &tile, &lo, &hi, &d, &bad};
  for (size_t i = 0; i < sizeof all / sizeof all[0]; i++) cv_moments_free(all[i]);
  cv_scene_free(scene);
  printf("determinism: ok\n");
  return 0;
}
