/* test_obj_loader.c: the OBJ+MTL loader (worker/scene/scene_obj.c): index forms,
 * triangulation, material mapping, generated normals, the .ecs sidecar, the
 * OBJ scenes of scenes/ (the project's copies of real scenes), and every file of
 * tests/data/obj/invalid failing with a message that names the right file and line. */
#include "cv_test.h"
#include "scene.h"
#include "test_util.h"

#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* tests/data/obj/<rel>, loader only (no finalize), so tests see the meshes
 * exactly as built. */
static cv_scene *load_obj(const char *rel) {
  char path[2048];
  return cv_test_load_raw(cv__load_obj, cv_test_data_path(path, sizeof path, "obj/%s", rel));
}

static uint64_t triangles(const cv_scene *s) {
  uint64_t n = 0;
  for (uint32_t i = 0; i < s->num_meshes; i++) n += s->meshes[i].num_triangles;
  return n;
}

static const cv_mesh *mesh_of(const cv_scene *s, const char *material) {
  for (uint32_t i = 0; i < s->num_meshes; i++)
    if (!strcmp(s->materials[s->meshes[i].material].name, material)) return &s->meshes[i];
  CV_FAIL("no mesh with material '%s'", material);
}

static const cv_material *material(const cv_scene *s, const char *name) {
  for (uint32_t i = 0; i < s->num_materials; i++)
    if (!strcmp(s->materials[i].name, name)) return &s->materials[i];
  CV_FAIL("no material '%s'", name);
}

static cv_vec3 corner(const cv_mesh *m, uint32_t tri, int k) {
  uint32_t v = m->indices[tri * 3 + k];
  ASSERT_TRUE(v < m->num_vertices);
  return v3(m->positions[v * 3], m->positions[v * 3 + 1], m->positions[v * 3 + 2]);
}

static void assert_vec(cv_vec3 a, float x, float y, float z, float tol) {
  ASSERT_NEAR(a.x, x, tol);
  ASSERT_NEAR(a.y, y, tol);
  ASSERT_NEAR(a.z, z, tol);
}

static void check_indices(const cv_scene *s) {
  for (uint32_t i = 0; i < s->num_meshes; i++) {
    const cv_mesh *m = &s->meshes[i];
    ASSERT_TRUE(m->material < s->num_materials);
    for (uint64_t k = 0; k < (uint64_t)m->num_triangles * 3; k++)
      ASSERT_TRUE(m->indices[k] < m->num_vertices);
    if (m->normals)
      for (uint32_t v = 0; v < m->num_vertices; v++) {
        const float *n = m->normals + v * 3;
        ASSERT_NEAR(n[0] * n[0] + n[1] * n[1] + n[2] * n[2], 1.0, 1e-4);
      }
  }
}

static void test_quad(void) {
  cv_scene *s = load_obj("valid/quad.obj");
  ASSERT_EQ(s->num_meshes, 1);
  const cv_mesh *m = &s->meshes[0];
  ASSERT_EQ(m->num_triangles, 2);
  ASSERT_EQ(m->num_vertices, 4);
  ASSERT_TRUE(m->normals == NULL); /* planar: generated normals dropped */
  ASSERT_TRUE(m->uvs == NULL);
  /* Fan around the first corner: (1 2 3) (1 3 4). */
  assert_vec(corner(m, 0, 0), 0, 0, 0, 0);
  assert_vec(corner(m, 0, 1), 1, 0, 0, 0);
  assert_vec(corner(m, 0, 2), 1, 1, 0, 0);
  assert_vec(corner(m, 1, 0), 0, 0, 0, 0);
  assert_vec(corner(m, 1, 1), 1, 1, 0, 0);
  assert_vec(corner(m, 1, 2), 0, 1, 0, 0);
  ASSERT_EQ(s->num_materials, 1);
  ASSERT_NEAR(s->materials[0].base_color.x, 0.8, 1e-6); /* the default material */
  ASSERT_EQ(s->has_camera, 0);
  ASSERT_EQ(s->num_lights, 0);
  check_indices(s);
  cv_scene_free(s);
}

static void test_polygons(void) {
  cv_scene *s = load_obj("valid/pentagon.obj");
  ASSERT_EQ(triangles(s), 3 + 4);
  ASSERT_EQ(s->meshes[0].num_vertices, 11);
  assert_vec(corner(&s->meshes[0], 6, 2), -1, 1, 1, 0); /* hexagon's last fan triangle */
  check_indices(s);
  cv_scene_free(s);
}

static void test_negative_indices(void) {
  cv_scene *s = load_obj("valid/negative.obj");
  ASSERT_EQ(s->num_meshes, 1);
  const cv_mesh *m = &s->meshes[0];
  ASSERT_EQ(m->num_triangles, 4);
  assert_vec(corner(m, 0, 0), 0, 0, 0, 0);
  assert_vec(corner(m, 0, 2), 0, 1, 0, 0);
  /* f -4 -3 -1 -2 after 7 vertices: 4 5 7 6. */
  assert_vec(corner(m, 1, 0), 5, 0, 0, 0);
  assert_vec(corner(m, 1, 1), 6, 0, 0, 0);
  assert_vec(corner(m, 1, 2), 6, 1, 0, 0);
  assert_vec(corner(m, 2, 2), 5, 1, 0, 0);
  assert_vec(corner(m, 3, 0), 6, 0, 0, 0);
  /* Only one face has vn: the mesh gets no normals; it has uvs. */
  ASSERT_TRUE(m->normals == NULL);
  ASSERT_TRUE(m->uvs != NULL);
  uint32_t v = m->indices[3 * 3 + 2]; /* vt 1 1 */
  ASSERT_NEAR(m->uvs[v * 2], 1.0, 0);
  ASSERT_NEAR(m->uvs[v * 2 + 1], 0.0, 0);
  check_indices(s);
  cv_scene_free(s);
}

static void test_face_before_group(void) {
  cv_scene *s = load_obj("valid/face_before_group.obj");
  ASSERT_EQ(triangles(s), 4);
  ASSERT_EQ(s->num_meshes, 2);
  ASSERT_EQ(mesh_of(s, "red")->num_triangles, 3);
  ASSERT_EQ(mesh_of(s, "blue")->num_triangles, 1);
  assert_vec(material(s, "red")->base_color, 1, 0, 0, 0);
  assert_vec(material(s, "blue")->base_color, 0, 0, 1, 0);
  ASSERT_NEAR(material(s, "red")->specular, 0, 0);
  ASSERT_NEAR(material(s, "red")->roughness, 1, 0);
  check_indices(s);
  cv_scene_free(s);
}

static void test_index_forms(void) {
  cv_scene *s = load_obj("valid/index_forms.obj");
  ASSERT_EQ(s->num_meshes, 5);
  const cv_mesh *m = mesh_of(s, "v_only");
  ASSERT_TRUE(m->uvs == NULL && m->normals == NULL);
  m = mesh_of(s, "v_vt");
  ASSERT_TRUE(m->uvs != NULL && m->normals == NULL);
  uint32_t v = m->indices[0];
  ASSERT_NEAR(m->uvs[v * 2], 0.25, 0);
  ASSERT_NEAR(m->uvs[v * 2 + 1], 0.25, 0); /* 1 - 0.75: v flipped */
  v = m->indices[1];
  ASSERT_NEAR(m->uvs[v * 2 + 1], 0.5, 0);
  m = mesh_of(s, "v_vn");
  ASSERT_TRUE(m->uvs == NULL && m->normals != NULL);
  ASSERT_EQ(m->num_vertices, 3);
  assert_vec(v3(m->normals[0], m->normals[1], m->normals[2]), 0, 0, 1, 1e-6); /* normalised */
  m = mesh_of(s, "v_vt_vn");
  ASSERT_TRUE(m->uvs != NULL && m->normals != NULL);
  m = mesh_of(s, "mixed_vn");
  ASSERT_EQ(m->num_triangles, 2);
  ASSERT_TRUE(m->normals == NULL);
  ASSERT_EQ(m->num_vertices, 3); /* vn ignored, so the two faces share vertices */
  check_indices(s);
  cv_scene_free(s);
}

static void test_continuation_crlf(void) {
  cv_scene *s = load_obj("valid/continuation.obj");
  ASSERT_EQ(triangles(s), 3);
  assert_vec(corner(&s->meshes[0], 2, 2), 0, 0, 5, 0); /* colour extras ignored */
  cv_scene_free(s);
}

static void test_generated_normals(void) {
  cv_scene *s = load_obj("valid/cube.obj");
  ASSERT_EQ(triangles(s), 12);
  ASSERT_EQ(s->meshes[0].num_vertices, 8);
  ASSERT_TRUE(s->meshes[0].normals == NULL); /* 90 degree creases stay sharp */
  cv_scene_free(s);

  s = load_obj("valid/tent.obj");
  const cv_mesh *m = &s->meshes[0];
  ASSERT_TRUE(m->normals != NULL);
  ASSERT_EQ(m->num_vertices, 4);
  for (uint32_t k = 0; k < 6; k++) {
    uint32_t v = m->indices[k];
    cv_vec3 p = corner(m, k / 3, k % 3),
            n = v3(m->normals[v * 3], m->normals[v * 3 + 1], m->normals[v * 3 + 2]);
    if (p.x == 0)
      assert_vec(n, 0, 1, 0, 1e-5); /* on the fold: averaged */
    else if (p.x > 0)
      assert_vec(n, -0.258819f, 0.965926f, 0, 1e-5);
    else
      assert_vec(n, 0.258819f, 0.965926f, 0, 1e-5);
  }
  check_indices(s);
  cv_scene_free(s);
}

static void test_materials(void) {
  cv_scene *s = load_obj("valid/materials.obj");
  ASSERT_EQ(s->num_meshes, 8);
  const cv_material *m = material(s, "lambert");
  assert_vec(m->base_color, 0.5f, 0.25f, 0.125f, 0);
  ASSERT_NEAR(m->metallic, 0, 0);
  ASSERT_NEAR(m->specular, 0, 0);
  ASSERT_NEAR(m->roughness, 1, 0);
  ASSERT_NEAR(m->transmission, 0, 0);
  ASSERT_TRUE(v3_is_zero(m->emission));
  ASSERT_EQ(m->base_color_tex.texture, -1);

  m = material(s, "mirror");
  ASSERT_NEAR(m->metallic, 1, 0);
  ASSERT_NEAR(m->roughness, 0, 0);
  assert_vec(m->base_color, 0.9f, 0.8f, 0.7f, 0);

  m = material(s, "glass");
  ASSERT_NEAR(m->transmission, 1, 0);
  ASSERT_NEAR(m->ior, 1.33, 1e-6);
  assert_vec(m->base_color, 1, 1, 1, 0); /* Tf 0.1 ignored: clear glass */
  ASSERT_EQ(m->thin_walled, 0);
  ASSERT_NEAR(m->metallic, 0, 0);

  m = material(s, "glossy");
  ASSERT_NEAR(m->specular, 1, 0);
  ASSERT_NEAR(m->roughness, sqrt(sqrt(2.0 / 100.0)), 1e-6);
  assert_vec(m->base_color, 0.2f, 0.3f, 0.4f, 0);

  m = material(s, "emissive");
  assert_vec(m->emission, 1, 2, 3, 0);

  /* checker.png (sRGB) is shared by map_Kd, map_Ke and the second material;
   * normal.png is linear; map_Bump and bump files are never opened. */
  ASSERT_EQ(s->num_textures, 2);
  m = material(s, "textured");
  assert_vec(m->base_color, 1, 1, 1, 0);
  ASSERT_TRUE(m->base_color_tex.texture >= 0);
  const cv_texture *checker = &s->textures[m->base_color_tex.texture];
  ASSERT_EQ(checker->srgb, 1);
  ASSERT_EQ(checker->width, 2);
  ASSERT_EQ(checker->rgba[0], 255); /* top-left red */
  ASSERT_EQ(checker->rgba[1], 0);
  /* -s 2 2 -o 0.5 0.25 in flipped v: u' = 2u + 0.5, v' = 2v + (1 - 2 - 0.25). */
  const float *t = m->base_color_tex.uv_transform;
  ASSERT_NEAR(t[0], 2, 0);
  ASSERT_NEAR(t[1], 0, 0);
  ASSERT_NEAR(t[2], 0.5, 0);
  ASSERT_NEAR(t[3], 0, 0);
  ASSERT_NEAR(t[4], 2, 0);
  ASSERT_NEAR(t[5], -1.25, 1e-6);
  ASSERT_EQ(m->emission_tex.texture, m->base_color_tex.texture);
  assert_vec(m->emission, 1, 1, 1, 0);
  ASSERT_TRUE(m->normal_tex.texture >= 0);
  ASSERT_EQ(s->textures[m->normal_tex.texture].srgb, 0);
  ASSERT_NEAR(m->normal_scale, 0.5, 0);
  ASSERT_NEAR(m->normal_tex.uv_transform[5], 0, 0); /* identity without -s/-o */
  m = material(s, "textured_again");                /* Kd with one value; a Windows path */
  assert_vec(m->base_color, 0.5f, 0.5f, 0.5f, 0);
  ASSERT_EQ(m->base_color_tex.texture, material(s, "textured")->base_color_tex.texture);

  m = material(s, "not_defined_anywhere"); /* a warning, and the default */
  assert_vec(m->base_color, 0.8f, 0.8f, 0.8f, 1e-6);
  check_indices(s);
  cv_scene_free(s);
}

static void test_ecs(void) {
  cv_scene *s = load_obj("valid/ecs/box.obj");
  ASSERT_EQ(triangles(s), 2);
  ASSERT_EQ(s->has_camera, 1);
  assert_vec(v3(s->camera.position[0], s->camera.position[1], s->camera.position[2]), 0.5f, 1, -3,
             0);
  assert_vec(v3(s->camera.forward[0], s->camera.forward[1], s->camera.forward[2]), 0, -1, 3.5f,
             1e-6);
  assert_vec(v3(s->camera.up[0], s->camera.up[1], s->camera.up[2]), 0, 1, 0, 0);
  ASSERT_NEAR(s->camera.vfov_degrees, 45, 0);
  ASSERT_EQ(s->num_lights, 1); /* -ambientlight and -size are not point lights */
  ASSERT_EQ(s->lights[0].type, CV_LIGHT_POINT);
  assert_vec(s->lights[0].position, 0.5f, 2, 0.5f, 0);
  assert_vec(s->lights[0].intensity, 10, 20, 30, 0);
  cv_scene_free(s);
}

/* --- invalid inputs -------------------------------------------------------- */

typedef struct invalid_case {
  const char *file; /* in obj/invalid */
  int code;
  const char *source;  /* file the error must name; NULL = the OBJ itself */
  int line;            /* expected line, 0 = none */
  const char *message; /* substring of the message */
} invalid_case;

static const invalid_case k_invalid[] = {
    {"truncated_face.obj", CV_EPARSE, NULL, 7, "expected a normal index"},
    {"truncated_face_short.obj", CV_EPARSE, NULL, 5, "at least 3"},
    {"truncated_vertex.obj", CV_EPARSE, NULL, 4, "needs 3 coordinates"},
    {"index_out_of_range.obj", CV_EPARSE, NULL, 6, "vertex index 5 is out of range"},
    {"index_absurd.obj", CV_EPARSE, NULL, 4, "99999999999 is out of range"},
    {"index_huge_overflow.obj", CV_EPARSE, NULL, 4, "out of range"},
    {"index_zero.obj", CV_EPARSE, NULL, 4, "index 0 is invalid"},
    {"relative_out_of_range.obj", CV_EPARSE, NULL, 4, "relative vertex index -4"},
    {"vt_out_of_range.obj", CV_EPARSE, NULL, 5, "texture coordinate index 2 is out of range"},
    {"vn_missing.obj", CV_EPARSE, NULL, 4, "normal index 1 is out of range"},
    {"nan_vertex.obj", CV_EPARSE, NULL, 2, "not a finite number"},
    {"inf_vertex.obj", CV_EPARSE, NULL, 3, "not a finite number"},
    {"nan_normal.obj", CV_EPARSE, NULL, 4, "not a finite number"},
    {"bad_number.obj", CV_EPARSE, NULL, 2, "'zero' is not a number"},
    {"bad_face_token.obj", CV_EPARSE, NULL, 4, "found 'three'"},
    {"bad_face_slashes.obj", CV_EPARSE, NULL, 4, "malformed vertex '1/1/1/1'"},
    {"no_faces.obj", CV_EPARSE, NULL, 0, "no faces"},
    {"empty_after_vertex.obj", CV_EPARSE, NULL, 0, "no faces"},
    {"empty.obj", CV_EPARSE, NULL, 0, "no faces"},
    {"binary.obj", CV_EPARSE, NULL, 2, "NUL byte"},
    {"missing_mtl.obj", CV_EIO, NULL, 1, "this_library_does_not_exist.mtl"},
    {"missing_texture.obj", CV_EIO, "missing_texture.mtl", 3, "no_such_texture.png"},
    {"corrupt_texture.obj", CV_EPARSE, "corrupt_texture.mtl", 2, "corrupt.png"},
    {"bad_mtl_color.obj", CV_EPARSE, "bad_mtl_color.mtl", 5, "not a finite number"},
    {"bad_illum.obj", CV_EPARSE, "bad_illum.mtl", 2, "illum 42"},
    {"texture_no_name.obj", CV_EPARSE, "texture_no_name.mtl", 2, "missing texture file name"},
    {"bad_ecs.obj", CV_EPARSE, "bad_ecs.ecs", 2, "-vp needs 3 numbers"},
    {"bad_ecs_number.obj", CV_EPARSE, "bad_ecs_number.ecs", 2, "'zero' is not a number"},
};
#define NUM_INVALID (sizeof k_invalid / sizeof k_invalid[0])

static void expect_failure(const char *path, int code, const char *source, int line,
                           const char *message) {
  cv_scene *s = cv__scene_new(path);
  ASSERT_TRUE(s != NULL);
  cv_error err;
  cv_error_clear(&err);
  int rc = cv__load_obj(s, path, &err);
  cv_scene_free(s);
  char buf[1024];
  const char *base = strrchr(source, '/') ? strrchr(source, '/') + 1 : source;
  cv_test_expect_error(path, rc, &err, code, base, message, buf, sizeof buf);
  if (strcmp(err.source, source) && !strstr(err.source, base))
    CV_FAIL("%s: error source is %s, expected %s", path, err.source, source);
  if (line && err.line != line)
    CV_FAIL("%s: error at line %d, expected %d: %s", path, err.line, line, buf);
}

static void test_invalid_folder(void) {
  char dir[2048];
  cv_test_data_path(dir, sizeof dir, "obj/invalid");
  for (size_t i = 0; i < NUM_INVALID; i++) {
    char path[4096], source[4096];
    snprintf(path, sizeof path, "%s/%s", dir, k_invalid[i].file);
    snprintf(source, sizeof source, "%s/%s", dir,
             k_invalid[i].source ? k_invalid[i].source : k_invalid[i].file);
    expect_failure(path, k_invalid[i].code, source, k_invalid[i].line, k_invalid[i].message);
  }
  /* Every .obj in the folder has an expectation above. */
  DIR *d = opendir(dir);
  ASSERT_TRUE(d != NULL);
  struct dirent *e;
  int files = 0;
  while ((e = readdir(d))) {
    size_t n = strlen(e->d_name);
    if (n < 4 || strcmp(e->d_name + n - 4, ".obj")) continue;
    files++;
    int found = 0;
    for (size_t i = 0; i < NUM_INVALID && !found; i++)
      found = !strcmp(k_invalid[i].file, e->d_name);
    if (!found) {
      closedir(d);
      CV_FAIL("%s/%s has no expected error in k_invalid", dir, e->d_name);
    }
  }
  closedir(d);
  ASSERT_EQ(files, NUM_INVALID);

  char path[4096];
  snprintf(path, sizeof path, "%s/no_such_file.obj", dir);
  expect_failure(path, CV_EIO, path, 0, "cannot open");
  expect_failure(dir, CV_EIO, dir, 0, "cannot open"); /* a directory */
}

/* --- the real scenes of scenes/, through the whole cv_scene_load pipeline ----------- */

static cv_scene *load_shared(const char *rel, uint64_t want_triangles) {
  char path[4096];
  cv_test_scene_path(path, sizeof path, rel);
  cv_scene_options opt;
  cv_scene_options_default(&opt);
  opt.embree_threads = 1;
  cv_scene *s = cv_test_load_scene(path, &opt);
  cv_scene_info info;
  cv_scene_get_info(s, &info);
  if (info.triangles != want_triangles)
    CV_FAIL("%s: %llu triangles, SOURCE.md says %llu", rel, (unsigned long long)info.triangles,
            (unsigned long long)want_triangles);
  check_indices(s);
  return s;
}

static void test_shared_scenes(void) {
  cv_scene *s = load_shared("cornell-original/CornellBox-Original.obj", 36);
  ASSERT_EQ(s->num_materials, 8);
  const cv_material *light = material(s, "light");
  assert_vec(light->emission, 17, 12, 4, 0);
  int emitters = 0;
  for (uint32_t i = 0; i < s->num_materials; i++) emitters += !v3_is_zero(s->materials[i].emission);
  ASSERT_EQ(emitters, 1);
  ASSERT_EQ(mesh_of(s, "light")->num_triangles, 2);
  ASSERT_EQ(mesh_of(s, "shortBox")->num_triangles, 12); /* faces before `g shortBox` */
  assert_vec(material(s, "leftWall")->base_color, 0.63f, 0.065f, 0.05f, 0);
  cv_scene_info info;
  cv_scene_get_info(s, &info);
  ASSERT_EQ(info.emissive_triangles, 2);
  cv_scene_free(s);

  s = load_shared("cornell-sphere/CornellBox-Sphere.obj", 2188);
  const cv_material *m = material(s, "leftSphere");
  ASSERT_NEAR(m->metallic, 1, 0);
  assert_vec(m->base_color, 0.95f, 0.95f, 0.95f, 0);
  m = material(s, "rightSphere");
  ASSERT_NEAR(m->transmission, 1, 0);
  ASSERT_NEAR(m->ior, 2.5, 1e-6);
  assert_vec(material(s, "light")->emission, 10, 10, 10, 0);
  ASSERT_TRUE(mesh_of(s, "leftSphere")->normals != NULL); /* from the file's vn */
  ASSERT_TRUE(mesh_of(s, "leftSphere")->uvs != NULL);
  cv_scene_free(s);

  s = load_shared("embree-cornell-box/cornell_box.obj", 34);
  ASSERT_EQ(s->num_lights, 1);
  assert_vec(s->lights[0].position, 213, 300, 227, 0);
  assert_vec(s->lights[0].intensity, 100000, 100000, 100000, 0);
  cv_camera cam;
  cv_scene_camera(s, &cam);
  assert_vec(v3(cam.position[0], cam.position[1], cam.position[2]), 278, 273, -800, 0);
  assert_vec(v3(cam.forward[0], cam.forward[1], cam.forward[2]), 0, 0, 800, 0);
  ASSERT_NEAR(cam.vfov_degrees, 37, 0);
  cv_scene_get_info(s, &info);
  ASSERT_EQ(info.emissive_triangles, 0);
  cv_scene_free(s);

  s = load_shared("stanford-bunny/stanford-bunny.obj", 69451);
  ASSERT_EQ(s->num_meshes, 1);
  ASSERT_TRUE(s->meshes[0].normals != NULL);       /* generated: the file has no vn */
  ASSERT_TRUE(s->meshes[0].num_vertices >= 34834); /* vertices faces use */
  printf("bunny: %u vertices after normal generation\n", s->meshes[0].num_vertices);
  ASSERT_TRUE(s->meshes[0].num_vertices < 38000); /* few crease splits */
  cv_scene_free(s);
}

int main(void) {
  if (!getenv("CV_TEST_DATA")) CV_SKIP("CV_TEST_DATA is not set");
  test_quad();
  test_polygons();
  test_negative_indices();
  test_face_before_group();
  test_index_forms();
  test_continuation_crlf();
  test_generated_normals();
  test_materials();
  test_ecs();
  test_invalid_folder();
  test_shared_scenes();
  printf("test_obj_loader: ok\n");
  return 0;
}
