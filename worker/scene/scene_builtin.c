/* scene_builtin.c: scenes compiled into the renderer, so a first render needs
 * no files. "cornell-box" is the Cornell University measurement data (mm),
 * with the original camera and its ceiling area light. */
#include "scene.h"

#include <stdlib.h>
#include <string.h>

typedef struct quad {
  float v[4][3];
} quad;

static const quad white_quads[] = {
    /* floor, ceiling, back wall */
    {{{552.8f, 0, 0}, {0, 0, 0}, {0, 0, 559.2f}, {549.6f, 0, 559.2f}}},
    {{{556, 548.8f, 0}, {556, 548.8f, 559.2f}, {0, 548.8f, 559.2f}, {0, 548.8f, 0}}},
    {{{549.6f, 0, 559.2f}, {0, 0, 559.2f}, {0, 548.8f, 559.2f}, {556, 548.8f, 559.2f}}},
    /* short block */
    {{{130, 165, 65}, {82, 165, 225}, {240, 165, 272}, {290, 165, 114}}},
    {{{290, 0, 114}, {290, 165, 114}, {240, 165, 272}, {240, 0, 272}}},
    {{{130, 0, 65}, {130, 165, 65}, {290, 165, 114}, {290, 0, 114}}},
    {{{82, 0, 225}, {82, 165, 225}, {130, 165, 65}, {130, 0, 65}}},
    {{{240, 0, 272}, {240, 165, 272}, {82, 165, 225}, {82, 0, 225}}},
    /* tall block */
    {{{423, 330, 247}, {265, 330, 296}, {314, 330, 456}, {472, 330, 406}}},
    {{{423, 0, 247}, {423, 330, 247}, {472, 330, 406}, {472, 0, 406}}},
    {{{472, 0, 406}, {472, 330, 406}, {314, 330, 456}, {314, 0, 456}}},
    {{{314, 0, 456}, {314, 330, 456}, {265, 330, 296}, {265, 0, 296}}},
    {{{265, 0, 296}, {265, 330, 296}, {423, 330, 247}, {423, 0, 247}}},
};
static const quad red_quads[] = {
    {{{552.8f, 0, 0}, {549.6f, 0, 559.2f}, {556, 548.8f, 559.2f}, {556, 548.8f, 0}}},
};
static const quad green_quads[] = {
    {{{0, 0, 559.2f}, {0, 0, 0}, {0, 548.8f, 0}, {0, 548.8f, 559.2f}}},
};
static const quad light_quads[] = {
    {{{343, 548.7f, 227}, {343, 548.7f, 332}, {213, 548.7f, 332}, {213, 548.7f, 227}}},
};

static int add_quads(cv_scene *s, const quad *quads, uint32_t count, const char *name,
                     cv_vec3 color, cv_vec3 emission, cv_error *err) {
  cv_material m;
  cv__material_default(&m);
  snprintf(m.name, sizeof m.name, "%s", name);
  m.base_color = color;
  m.emission = emission;
  int64_t mi = cv__scene_add_material(s, &m);
  if (mi < 0) return cv_error_set(err, (int)mi, s->source, 0, "cannot add material");
  cv_mesh mesh = {0};
  mesh.num_vertices = 4 * count;
  mesh.num_triangles = 2 * count;
  mesh.positions = malloc(sizeof(float) * 3 * mesh.num_vertices);
  mesh.indices = malloc(sizeof(uint32_t) * 3 * mesh.num_triangles);
  mesh.material = (uint32_t)mi;
  if (!mesh.positions || !mesh.indices) {
    free(mesh.positions);
    free(mesh.indices);
    return cv_error_set(err, CV_ENOMEM, s->source, 0, "out of memory");
  }
  for (uint32_t q = 0; q < count; q++) {
    memcpy(&mesh.positions[12 * q], quads[q].v, sizeof quads[q].v);
    uint32_t b = 4 * q;
    uint32_t tri[6] = {b, b + 1, b + 2, b, b + 2, b + 3};
    memcpy(&mesh.indices[6 * q], tri, sizeof tri);
  }
  int64_t rc = cv__scene_add_mesh(s, &mesh);
  return rc < 0 ? cv_error_set(err, (int)rc, s->source, 0, "cannot add mesh") : CV_OK;
}

#define COUNT(a) ((uint32_t)(sizeof(a) / sizeof((a)[0])))

static int load_cornell_box(cv_scene *s, cv_error *err) {
  const cv_vec3 none = v3s(0.0f);
  int rc;
  if ((rc = add_quads(s, white_quads, COUNT(white_quads), "white", v3(0.725f, 0.71f, 0.68f), none,
                      err)) ||
      (rc =
           add_quads(s, red_quads, COUNT(red_quads), "red", v3(0.63f, 0.065f, 0.05f), none, err)) ||
      (rc = add_quads(s, green_quads, COUNT(green_quads), "green", v3(0.14f, 0.45f, 0.091f), none,
                      err)) ||
      (rc = add_quads(s, light_quads, COUNT(light_quads), "light", v3(0.78f, 0.78f, 0.78f),
                      v3(17.0f, 12.0f, 4.0f), err)))
    return rc;
  s->has_camera = 1;
  s->camera = (cv_camera){{278.0f, 273.0f, -800.0f}, {0.0f, 0.0f, 1.0f}, {0.0f, 1.0f, 0.0f}, 39.3f};
  return CV_OK;
}

int cv__load_builtin(cv_scene *s, const char *name, cv_error *err) {
  if (strcmp(name, "cornell-box") == 0) return load_cornell_box(s, err);
  return cv_error_set(err, CV_ENOTFOUND, name, 0,
                      "no such file or built-in scene (built-in scenes: cornell-box)");
}
