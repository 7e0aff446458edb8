/* scene_fixtures.c: see scene_fixtures.h. */
#include "scene_fixtures.h"

#include "prepare.h"

#include <stdio.h>
#include <stdlib.h>

static void die(const char *what) {
  fprintf(stderr, "fixture: %s\n", what);
  exit(1);
}

uint32_t fixture_add_material(cv_scene *s, const cv_material *m) {
  int64_t i = cv__scene_add_material(s, m);
  if (i < 0) die("cannot add material");
  return (uint32_t)i;
}

static cv_mesh new_mesh(uint32_t vertices, uint32_t triangles, uint32_t material) {
  cv_mesh mesh = {0};
  mesh.num_vertices = vertices;
  mesh.num_triangles = triangles;
  mesh.positions = calloc(3 * (size_t)vertices, sizeof(float));
  mesh.indices = calloc(3 * (size_t)triangles, sizeof(uint32_t));
  mesh.material = material;
  if (!mesh.positions || !mesh.indices) die("out of memory");
  return mesh;
}

void fixture_add_sphere(cv_scene *s, cv_vec3 c, float r, int rings, uint32_t material) {
  int segments = 2 * rings;
  uint32_t nv = (uint32_t)((rings + 1) * (segments + 1));
  uint32_t nt = (uint32_t)(2 * rings * segments);
  cv_mesh mesh = new_mesh(nv, nt, material);
  uint32_t v = 0;
  for (int i = 0; i <= rings; i++) {
    float theta = CV_PI * (float)i / (float)rings;
    for (int j = 0; j <= segments; j++, v++) {
      float phi = 2.0f * CV_PI * (float)j / (float)segments;
      mesh.positions[3 * v] = c.x + r * sinf(theta) * cosf(phi);
      mesh.positions[3 * v + 1] = c.y + r * cosf(theta);
      mesh.positions[3 * v + 2] = c.z + r * sinf(theta) * sinf(phi);
    }
  }
  uint32_t t = 0;
  for (int i = 0; i < rings; i++) {
    for (int j = 0; j < segments; j++) {
      uint32_t a = (uint32_t)(i * (segments + 1) + j), b = a + (uint32_t)segments + 1;
      /* Counter-clockwise seen from outside. */
      uint32_t tri[6] = {a, a + 1, b, a + 1, b + 1, b};
      for (int k = 0; k < 6; k++) mesh.indices[3 * t + k] = tri[k];
      t += 2;
    }
  }
  if (cv__scene_add_mesh(s, &mesh) < 0) die("cannot add sphere");
}

void fixture_add_quad(cv_scene *s, cv_vec3 a, cv_vec3 b, cv_vec3 c, cv_vec3 d, uint32_t material) {
  cv_mesh mesh = new_mesh(4, 2, material);
  cv_vec3 p[4] = {a, b, c, d};
  for (int i = 0; i < 4; i++) {
    mesh.positions[3 * i] = p[i].x;
    mesh.positions[3 * i + 1] = p[i].y;
    mesh.positions[3 * i + 2] = p[i].z;
  }
  uint32_t tri[6] = {0, 1, 2, 0, 2, 3};
  for (int k = 0; k < 6; k++) mesh.indices[k] = tri[k];
  if (cv__scene_add_mesh(s, &mesh) < 0) die("cannot add quad");
}

void fixture_finalize(cv_scene *s, const cv_scene_options *opt) {
  cv_error err = {0};
  if (cv__scene_finalize(s, opt, &err) || cv__scene_prepare(s, opt ? opt->embree_threads : 0, &err))
    die(err.message);
}

void fixture_camera(cv_scene *s, cv_vec3 pos, cv_vec3 target, cv_vec3 up, float vfov) {
  cv_camera cam = {{pos.x, pos.y, pos.z},
                   {target.x - pos.x, target.y - pos.y, target.z - pos.z},
                   {up.x, up.y, up.z},
                   vfov};
  cv_error err = {0};
  if (cv_scene_set_camera(s, &cam, &err)) die(err.message);
}

void fixture_region_mean(const cv_moments *m, int c, int x0, int y0, int x1, int y1, double *mean,
                         double *stderr_out) {
  double sum = 0.0, var = 0.0;
  long count = 0;
  for (int y = y0; y < y1; y++)
    for (int x = x0; x < x1; x++) {
      const cv_pixel_moments *p = &m->pixels[(size_t)(y - m->y0) * m->width + (x - m->x0)];
      sum += p->mean[c];
      var += cv_pixel_variance_of_mean(p, c);
      count++;
    }
  *mean = count ? sum / count : 0.0;
  *stderr_out = count ? sqrt(var) / count : 0.0;
}
