/* test_rays.c: rays are checked where they are made (worker/render/bvh.c).
 * Embree aborts the process on a ray it finds invalid (a component beyond
 * 1.8e18, NaN); such a ray is never traced, the call says so (-1), and a
 * render whose rays are all such rays rejects its samples (counted) instead
 * of crashing. The loaders keep real scenes far inside these bounds
 * (test_hostile.sh); this is the last line. */
#include "bvh.h"
#include "cv_render.h"
#include "cv_test.h"
#include "scene.h"

#include <math.h>
#include <string.h>

static void expect_refused(const cv_scene *s, cv_vec3 org, cv_vec3 dir, float tnear, float tfar,
                           const char *what) {
  cv_hit hit;
  hit.mesh = 7;
  if (cv__bvh_intersect(s->bvh, org, dir, tnear, tfar, &hit) != -1 || hit.mesh != CV_HIT_NONE)
    CV_FAIL("intersect traced %s", what);
  if (cv__bvh_occluded(s->bvh, org, dir, tnear, tfar) != -1) CV_FAIL("occluded traced %s", what);
}

int main(void) {
  cv_scene *scene = NULL;
  cv_error err = {0};
  ASSERT_OK(cv_scene_load("cornell-box", NULL, &scene, &err));
  cv_camera cam;
  cv_scene_camera(scene, &cam);
  cv_vec3 org = v3(cam.position[0], cam.position[1], cam.position[2]);
  cv_vec3 dir = v3_normalize(v3(cam.forward[0], cam.forward[1], cam.forward[2]));

  /* Valid rays are traced: the box is in front of its camera. */
  cv_hit hit;
  ASSERT_EQ(cv__bvh_intersect(scene->bvh, org, dir, 0.0f, INFINITY, &hit), 1);
  ASSERT_TRUE(hit.t > 0.0f);
  ASSERT_EQ(cv__bvh_occluded(scene->bvh, org, dir, 0.0f, INFINITY), 1);
  ASSERT_EQ(cv__bvh_occluded(scene->bvh, org, dir, 0.0f, 1e-6f), 0);
  /* At the bound itself, still traced (and missing). */
  ASSERT_EQ(cv__bvh_intersect(scene->bvh, v3(1e18f, 0, 0), v3(1, 0, 0), 0.0f, INFINITY, &hit), 0);

  /* What Embree would abort on, or what makes no ray at all. */
  expect_refused(scene, v3(2e18f, 0, 0), dir, 0.0f, INFINITY, "an origin at 2e18");
  expect_refused(scene, v3(0, -INFINITY, 0), dir, 0.0f, INFINITY, "an infinite origin");
  expect_refused(scene, v3(0, 0, NAN), dir, 0.0f, INFINITY, "a NaN origin");
  expect_refused(scene, org, v3(0, 0, 3e18f), 0.0f, INFINITY, "a direction of 3e18");
  expect_refused(scene, org, v3(NAN, 0, 1), 0.0f, INFINITY, "a NaN direction");
  expect_refused(scene, org, v3s(0.0f), 0.0f, INFINITY, "a zero direction");
  expect_refused(scene, org, dir, -1.0f, INFINITY, "a negative tnear");
  expect_refused(scene, org, dir, NAN, INFINITY, "a NaN tnear");
  expect_refused(scene, org, dir, 2.0f, 1.0f, "tfar below tnear");
  expect_refused(scene, org, dir, 0.0f, NAN, "a NaN tfar");

  /* A camera beyond the scene's range is refused where it is set... */
  cv_camera far = cam;
  far.position[0] = 2e18f;
  ASSERT_EQ(cv_scene_set_camera(scene, &far, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "beyond") != NULL);
  /* ...and one put there behind the API's back makes only invalid camera
   * rays: every sample is rejected and counted, the process lives. */
  scene->camera = far;
  cv_render_settings st;
  cv_render_settings_default(&st);
  st.width = 8;
  st.height = 8;
  cv_moments m;
  ASSERT_OK(cv_moments_init(&m, 0, 0, 8, 8));
  ASSERT_OK(cv_render_tile(scene, &st, 0, 4, &m));
  for (int i = 0; i < 64; i++) {
    ASSERT_EQ(m.pixels[i].n, 0);
    ASSERT_EQ(m.pixels[i].rejected, 4);
  }
  cv_moments_free(&m);
  cv_scene_free(scene);
  printf("test_rays: ok\n");
  return 0;
}
