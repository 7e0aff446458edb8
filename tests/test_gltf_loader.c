/* test_gltf_loader.c: the glTF 2.0 loader (worker/scene/scene_gltf.c and
 * gltf_*.c) on the hand-made files of tests/data/gltf (built by
 * make_files.py, which documents every value asserted here) and on the
 * glTF scenes of scenes/ (the project's copies), checked against their
 * SOURCE.md.
 *
 * valid/: loaded with cv__load_gltf into a bare scene, so the loader's own
 * output is inspected before finalisation. invalid/: every file is loaded
 * through cv_scene_load and must fail with the expected code and a message
 * that names the file. A missing scene file fails the test, naming the
 * path it looked for. */
#include "cv_render.h"
#include "cv_test.h"
#include "scene.h"
#include "test_util.h"

#include <dirent.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* tests/data/gltf/<rel>, in a buffer the next call reuses. */
static const char *data_path(const char *rel) {
  static char buf[2048];
  return cv_test_data_path(buf, sizeof buf, "gltf/%s", rel);
}

/* Loads a glTF file into a bare scene (no finalisation); fails the test on error. */
static cv_scene *load_raw(const char *path) { return cv_test_load_raw(cv__load_gltf, path); }

static void assert_vec3(cv_vec3 v, double x, double y, double z, double tol) {
  ASSERT_NEAR(v.x, x, tol);
  ASSERT_NEAR(v.y, y, tol);
  ASSERT_NEAR(v.z, z, tol);
}

static void assert_floats3(const float *v, double x, double y, double z, double tol) {
  ASSERT_NEAR(v[0], x, tol);
  ASSERT_NEAR(v[1], y, tol);
  ASSERT_NEAR(v[2], z, tol);
}

static uint64_t total_triangles(const cv_scene *s) {
  uint64_t n = 0;
  for (uint32_t i = 0; i < s->num_meshes; i++) n += s->meshes[i].num_triangles;
  return n;
}

/* --- valid files --- */

static void test_embedded_quad(void) {
  cv_scene *s = load_raw(data_path("valid/embedded_quad.gltf"));
  ASSERT_EQ(s->num_meshes, 3);
  ASSERT_EQ(s->num_materials, 3); /* two from the file + the glTF default */
  const cv_mesh *q = &s->meshes[0];
  ASSERT_EQ(q->num_vertices, 4);
  ASSERT_EQ(q->num_triangles, 2);
  ASSERT_TRUE(q->normals && q->uvs);
  assert_floats3(&q->positions[6], 1, 1, 0, 0);
  assert_floats3(&q->normals[3], 0, 0, 1, 1e-6);
  ASSERT_NEAR(q->uvs[0], 0.0, 0);
  ASSERT_NEAR(q->uvs[1], 1.0, 0);
  ASSERT_EQ(q->indices[4], 2);
  ASSERT_EQ(q->indices[5], 3);

  const cv_material *m = &s->materials[s->meshes[0].material];
  ASSERT_TRUE(strcmp(m->name, "everything") == 0);
  assert_vec3(m->base_color, 0.5, 0.25, 0.125, 1e-7);
  ASSERT_NEAR(m->metallic, 0.3, 1e-6);
  ASSERT_NEAR(m->roughness, 0.7, 1e-6);
  assert_vec3(m->emission, 4.0, 2.0, 0.0, 1e-6); /* emissiveFactor x emissiveStrength */
  ASSERT_NEAR(m->transmission, 0.6, 1e-6);
  ASSERT_NEAR(m->ior, 1.33, 1e-6);
  ASSERT_EQ(m->thin_walled, 0); /* KHR_materials_volume thicknessFactor 0.5 */
  ASSERT_NEAR(m->specular, 0.25, 1e-6);
  ASSERT_EQ(m->base_color_tex.texture, -1);

  const cv_material *glass = &s->materials[s->meshes[1].material];
  ASSERT_NEAR(glass->transmission, 1.0, 0);
  ASSERT_EQ(glass->thin_walled, 1); /* transmissive without a volume */
  ASSERT_NEAR(glass->ior, 1.5, 1e-6);
  ASSERT_NEAR(glass->specular, 1.0, 0);
  ASSERT_NEAR(glass->metallic, 0.0, 0);
  assert_vec3(glass->base_color, 1, 1, 1, 0);

  const cv_material *def = &s->materials[s->meshes[2].material];
  assert_vec3(def->base_color, 1, 1, 1, 0);
  ASSERT_NEAR(def->metallic, 1.0, 0);
  ASSERT_NEAR(def->roughness, 1.0, 0);
  ASSERT_NEAR(def->specular, 1.0, 0);
  assert_vec3(def->emission, 0, 0, 0, 0);
  ASSERT_EQ(s->has_camera, 0);
  ASSERT_EQ(s->num_lights, 0);
  cv_scene_free(s);
}

static void test_hierarchy_trs(void) {
  cv_scene *s = load_raw(data_path("valid/hierarchy_trs.gltf"));
  /* scene 1 = nodes parent(child), mirror, matrix; node 4 is not drawn. */
  ASSERT_EQ(s->num_meshes, 3);
  const double n = 1.0 / sqrt(1.25), r = sqrt(0.5);

  /* child: scale (2,1,1), then parent's 90 degrees about +Z and (1,2,3). */
  const cv_mesh *c = &s->meshes[0];
  assert_floats3(&c->positions[0], 1, 4, 3, 1e-5);
  assert_floats3(&c->positions[3], 0, 2, 3, 1e-5);
  assert_floats3(&c->positions[6], 0, 2, 4, 1e-5);
  /* Normal (1,1,0): inverse transpose of the scale gives (0.5,1,0), rotated (-1,0.5,0). */
  assert_floats3(&c->normals[0], -n, 0.5 * n, 0, 1e-5);
  ASSERT_EQ(c->indices[0], 0);
  ASSERT_EQ(c->indices[1], 1);
  ASSERT_EQ(c->indices[2], 2);

  /* mirror: scale (-1,1,1) flips the winding, the normal stays outward. */
  const cv_mesh *mir = &s->meshes[1];
  assert_floats3(&mir->positions[0], -1, 0, 0, 1e-6);
  assert_floats3(&mir->normals[0], -r, r, 0, 1e-6);
  ASSERT_EQ(mir->indices[0], 0);
  ASSERT_EQ(mir->indices[1], 2);
  ASSERT_EQ(mir->indices[2], 1);
  /* The geometric normal of the flipped triangle agrees with the shading normal. */
  const float *p = mir->positions;
  cv_vec3 a = v3(p[0], p[1], p[2]), b = v3(p[3], p[4], p[5]), cc = v3(p[6], p[7], p[8]);
  cv_vec3 g = v3_cross(v3_sub(cc, a), v3_sub(b, a));
  ASSERT_TRUE(v3_dot(g, v3(mir->normals[0], mir->normals[1], mir->normals[2])) > 0.0f);

  /* matrix: column-major translation (10,0,0). */
  const cv_mesh *mat = &s->meshes[2];
  assert_floats3(&mat->positions[0], 11, 0, 0, 1e-6);
  assert_floats3(&mat->positions[6], 10, 1, 1, 1e-6);
  assert_floats3(&mat->normals[0], r, r, 0, 1e-6);
  cv_scene_free(s);
}

static void test_texture_transform(void) {
  cv_scene *s = load_raw(data_path("valid/texture_transform.gltf"));
  ASSERT_EQ(s->num_materials, 1);
  /* One image used as sRGB (base colour, emission: shared) and linear (normal). */
  ASSERT_EQ(s->num_textures, 2);
  const cv_material *m = &s->materials[0];
  ASSERT_TRUE(m->base_color_tex.texture >= 0);
  ASSERT_EQ(m->emission_tex.texture, m->base_color_tex.texture);
  ASSERT_TRUE(m->normal_tex.texture >= 0 && m->normal_tex.texture != m->base_color_tex.texture);
  const cv_texture *srgb = &s->textures[m->base_color_tex.texture];
  const cv_texture *lin = &s->textures[m->normal_tex.texture];
  ASSERT_EQ(srgb->srgb, 1);
  ASSERT_EQ(lin->srgb, 0);
  ASSERT_EQ(srgb->width, 2);
  ASSERT_EQ(srgb->height, 2);
  ASSERT_EQ(srgb->rgba[0], 255); /* top-left texel is red */
  ASSERT_EQ(srgb->rgba[1], 0);
  ASSERT_EQ(srgb->rgba[4 + 1], 255); /* top-right green */
  ASSERT_NEAR(m->normal_scale, 0.8, 1e-6);
  /* offset (0.5, 0.25), rotation pi/2, scale (2, 3): T R S. */
  const float *t = m->base_color_tex.uv_transform;
  ASSERT_NEAR(t[0], 0.0, 1e-6);
  ASSERT_NEAR(t[1], 3.0, 1e-6);
  ASSERT_NEAR(t[2], 0.5, 1e-6);
  ASSERT_NEAR(t[3], -2.0, 1e-6);
  ASSERT_NEAR(t[4], 0.0, 1e-6);
  ASSERT_NEAR(t[5], 0.25, 1e-6);
  /* Without the extension: identity. */
  const float *id = m->emission_tex.uv_transform;
  ASSERT_TRUE(id[0] == 1 && id[1] == 0 && id[2] == 0 && id[3] == 0 && id[4] == 1 && id[5] == 0);
  ASSERT_EQ(m->metal_rough_tex.texture, -1);
  assert_vec3(m->emission, 1, 1, 1, 0);
  cv_scene_free(s);
}

static void test_camera_and_lights(void) {
  cv_scene *s = load_raw(data_path("valid/camera_spot.gltf"));
  /* Two perspective instances; the orthographic camera is skipped. */
  ASSERT_EQ(s->num_cameras, 2);
  ASSERT_EQ(s->has_camera, 1);
  const cv_camera *c = &s->camera;
  assert_floats3(c->position, 0, 1, 5, 1e-6);
  assert_floats3(c->forward, -1, 0, 0, 1e-6); /* -Z turned 90 degrees about +Y */
  assert_floats3(c->up, 0, 1, 0, 1e-6);
  ASSERT_NEAR(c->vfov_degrees, 0.5 * 180.0 / M_PI, 1e-4);
  ASSERT_TRUE(memcmp(&s->cameras[0], c, sizeof *c) == 0);
  const cv_camera *c1 = &s->cameras[1];
  assert_floats3(c1->position, 0, 0, 2, 1e-6); /* placed by its parent "rig" */
  assert_floats3(c1->forward, 0, 0, -1, 1e-6);
  ASSERT_NEAR(c1->vfov_degrees, 180.0 / M_PI, 1e-4);

  ASSERT_EQ(s->num_lights, 3);
  const cv_punctual_light *spot = &s->lights[0];
  ASSERT_EQ(spot->type, CV_LIGHT_SPOT);
  assert_vec3(spot->position, 0, 3, 0, 1e-6);
  assert_vec3(spot->direction, 0, -1, 0, 1e-6); /* -Z turned -90 degrees about +X */
  assert_vec3(spot->intensity, 10, 5, 2.5, 1e-6);
  ASSERT_NEAR(spot->cos_inner, cos(0.2), 1e-6);
  ASSERT_NEAR(spot->cos_outer, cos(0.6), 1e-6);
  const cv_punctual_light *point = &s->lights[1];
  ASSERT_EQ(point->type, CV_LIGHT_POINT);
  assert_vec3(point->position, 1, 2, 3, 1e-6);
  assert_vec3(point->intensity, 3, 3, 3, 0);
  const cv_punctual_light *sun = &s->lights[2];
  ASSERT_EQ(sun->type, CV_LIGHT_DIRECTIONAL);
  assert_vec3(sun->direction, 0, 0, -1, 1e-6);
  assert_vec3(sun->intensity, 1, 1, 1, 1e-6);
  cv_scene_free(s);
}

static void test_binary_glb(void) {
  cv_scene *s = load_raw(data_path("valid/binary.glb"));
  ASSERT_EQ(s->num_meshes, 3);
  /* Strip 0 1 2 3 -> (0 1 2), (1 3 2), same winding. */
  const cv_mesh *strip = &s->meshes[0];
  ASSERT_EQ(strip->num_triangles, 2);
  const uint32_t want_strip[6] = {0, 1, 2, 1, 3, 2};
  for (int i = 0; i < 6; i++) ASSERT_EQ(strip->indices[i], want_strip[i]);
  /* Interleaved (stride 20) positions and normalized ushort uvs. */
  assert_floats3(&strip->positions[3], 1, 0, 0, 0);
  ASSERT_TRUE(strip->uvs != NULL && strip->normals == NULL);
  ASSERT_NEAR(strip->uvs[2], 1.0, 0);
  ASSERT_NEAR(strip->uvs[3], 0.0, 0);
  ASSERT_NEAR(strip->uvs[7], 1.0, 0);
  /* The PNG stored in a buffer view. */
  const cv_material *m = &s->materials[strip->material];
  ASSERT_TRUE(m->base_color_tex.texture >= 0);
  ASSERT_EQ(s->textures[m->base_color_tex.texture].width, 2);
  /* Fan 0 1 3 2 -> (1 3 0), (3 2 0). */
  const cv_mesh *fan = &s->meshes[1];
  const uint32_t want_fan[6] = {1, 3, 0, 3, 2, 0};
  ASSERT_EQ(fan->num_triangles, 2);
  for (int i = 0; i < 6; i++) ASSERT_EQ(fan->indices[i], want_fan[i]);
  /* Sparse accessor: vertex 3 moved to (2, 2, 0), the others as in the view. */
  const cv_mesh *sp = &s->meshes[2];
  assert_floats3(&sp->positions[9], 2, 2, 0, 0);
  assert_floats3(&sp->positions[3], 1, 0, 0, 0);
  assert_floats3(&strip->positions[9], 1, 1, 0, 0);
  cv_scene_free(s);
}

static void test_no_scene(void) {
  cv_scene *s = load_raw(data_path("valid/no_scene.gltf"));
  /* Roots are nodes 0 (with child 1) and 2; the points primitive is skipped. */
  ASSERT_EQ(s->num_meshes, 2);
  for (uint32_t i = 0; i < 2; i++) {
    ASSERT_EQ(s->meshes[i].num_vertices, 6);
    ASSERT_EQ(s->meshes[i].num_triangles, 2);
    ASSERT_EQ(s->meshes[i].indices[5], 5);
  }
  ASSERT_NEAR(s->meshes[0].positions[2], 5.0, 0); /* node 1's translation */
  ASSERT_NEAR(s->meshes[1].positions[2], 0.0, 0);
  cv_scene_free(s);
}

/* --- invalid files --- */

typedef struct bad_case {
  const char *file;
  int code;
  const char *fragment; /* the message must contain it */
} bad_case;

static const bad_case bad_cases[] = {
    {"truncated.glb", CV_EPARSE, "truncated"},
    {"tiny.glb", CV_EPARSE, "truncated"},
    {"bad_magic.glb", CV_EPARSE, "magic"},
    {"bad_version.glb", CV_EUNSUPPORTED, "version 1"},
    {"chunk_past_eof.glb", CV_EPARSE, "past the end of the file"},
    {"bin_chunk_short.glb", CV_EPARSE, "byteLength is 4096"},
    {"accessor_past_buffer.gltf", CV_EPARSE, "accessors[0]"},
    {"accessor_offset_past_view.gltf", CV_EPARSE, "byteOffset 32"},
    {"view_past_buffer.gltf", CV_EPARSE, "bufferViews[1]"},
    {"index_out_of_range.gltf", CV_EPARSE, "vertex index 7"},
    {"accessor_index_out_of_range.gltf", CV_EPARSE, "POSITION = 99"},
    {"material_index_out_of_range.gltf", CV_EPARSE, "material = 3"},
    {"node_mesh_out_of_range.gltf", CV_EPARSE, "mesh = 5"},
    {"scene_index_out_of_range.gltf", CV_EPARSE, "scene = 2"},
    {"light_index_out_of_range.gltf", CV_EPARSE, "light = 0"},
    {"texture_index_out_of_range.gltf", CV_EPARSE, "index = 4"},
    {"absurd_count.gltf", CV_EPARSE, "4000000000"},
    {"huge_count.gltf", CV_ELIMIT, "count"},
    {"zeros_count_over_limit.gltf", CV_ELIMIT, "limit"},
    {"nan_position.gltf", CV_EPARSE, "not finite"},
    {"inf_position.gltf", CV_EPARSE, "not finite"},
    {"missing_bin.gltf", CV_EIO, "nothere.bin"},
    {"buffer_file_short.gltf", CV_EPARSE, "only 10 bytes"},
    {"missing_image.gltf", CV_EIO, "nothere.png"},
    {"unreadable_image.gltf", 0, "garbage.png"}, /* code chosen by texture.c */
    {"absolute_uri.gltf", CV_EUNSUPPORTED, "absolute"},
    {"remote_uri.gltf", CV_EUNSUPPORTED, "scheme"},
    {"bad_base64.gltf", CV_EPARSE, "base64"},
    {"stride_too_small.gltf", CV_EPARSE, "byteStride"},
    {"bad_component_type.gltf", CV_EPARSE, "componentType"},
    {"wrong_position_type.gltf", CV_EPARSE, "components"},
    {"no_position.gltf", CV_EPARSE, "POSITION"},
    {"required_extension.gltf", CV_EUNSUPPORTED, "KHR_draco_mesh_compression"},
    {"version_1.gltf", CV_EUNSUPPORTED, "version"},
    {"cyclic_nodes.gltf", CV_EPARSE, "cycle"},
    {"self_child.gltf", CV_EPARSE, "cycle"},
    {"deep_nodes.gltf", CV_ELIMIT, "deeper"},
    {"zero_quaternion.gltf", CV_EPARSE, "quaternion"},
    {"bad_sparse.gltf", CV_ELIMIT, "sparse"},
    {"sparse_index_out_of_range.gltf", CV_EPARSE, "sparse"},
    {"spot_cone_bad.gltf", CV_EPARSE, "cone"},
    {"camera_bad_yfov.gltf", CV_EPARSE, "yfov"},
    {"sampler_index_out_of_range.gltf", CV_EPARSE, "sampler = 2"},
    {"image_index_out_of_range.gltf", CV_EPARSE, "source = 1"},
    {"camera_index_out_of_range.gltf", CV_EPARSE, "camera = 0"},
    {"buffer_index_out_of_range.gltf", CV_EPARSE, "buffer = 1"},
    {"view_index_out_of_range.gltf", CV_EPARSE, "bufferView = 9"},
    {"child_index_out_of_range.gltf", CV_EPARSE, "children[0]"},
    {"no_meshes.gltf", CV_EPARSE, "no triangle"},
    {"json_syntax.gltf", CV_EPARSE, "JSON"},
    {"not_object.gltf", CV_EPARSE, "not a JSON object"},
    {"empty.gltf", CV_EPARSE, "JSON"},
};

static int has_ext(const char *name, const char *ext) {
  size_t n = strlen(name), k = strlen(ext);
  return n > k && strcmp(name + n - k, ext) == 0;
}

static void check_bad(const bad_case *c) {
  char path[2048];
  cv_test_data_path(path, sizeof path, "gltf/invalid/%s", c->file);
  cv_scene *s = (cv_scene *)1;
  cv_error err;
  cv_error_clear(&err);
  int rc = cv_scene_load(path, NULL, &s, &err);
  cv_test_expect_error(c->file, rc, &err, c->code, c->file, c->fragment, NULL, 0);
  ASSERT_TRUE(s == NULL);
}

static void test_invalid(void) {
  size_t n = sizeof bad_cases / sizeof bad_cases[0];
  for (size_t i = 0; i < n; i++) check_bad(&bad_cases[i]);
  /* Every .gltf/.glb in invalid/ has an entry, so none goes unchecked. */
  char dir[2048];
  cv_test_data_path(dir, sizeof dir, "gltf/invalid");
  DIR *d = opendir(dir);
  ASSERT_TRUE(d != NULL);
  struct dirent *e;
  size_t seen = 0;
  while ((e = readdir(d))) {
    if (!has_ext(e->d_name, ".gltf") && !has_ext(e->d_name, ".glb")) continue;
    int found = 0;
    for (size_t i = 0; i < n; i++) found |= strcmp(bad_cases[i].file, e->d_name) == 0;
    if (!found) CV_FAIL("invalid/%s has no expected error in bad_cases", e->d_name);
    seen++;
  }
  closedir(d);
  ASSERT_EQ(seen, n);

  /* JSON errors carry jansson's line and column. */
  cv_test_data_path(dir, sizeof dir, "gltf/invalid/json_syntax.gltf");
  cv_scene *s;
  cv_error err;
  cv_error_clear(&err);
  ASSERT_EQ(cv_scene_load(dir, NULL, &s, &err), CV_EPARSE);
  ASSERT_EQ(err.line, 4);
  ASSERT_EQ(err.column, 10);

  /* A missing scene file is named. */
  cv_test_data_path(dir, sizeof dir, "gltf/invalid/does_not_exist.glb");
  cv_error_clear(&err);
  ASSERT_EQ(cv_scene_load(dir, NULL, &s, &err), CV_EIO);
  ASSERT_TRUE(strstr(err.source, "does_not_exist.glb") != NULL);
}

/* Every truncation and every single-byte corruption of binary.glb must load
 * or fail cleanly (the sanitizer build turns any bad read into a failure). */
static void test_mutations(void) {
  size_t n = 0;
  unsigned char *orig = cv_test_read_file(data_path("valid/binary.glb"), &n);
  static uint8_t work[1 << 16];
  ASSERT_TRUE(n > 100 && n < sizeof work);
  char tmp[] = "/tmp/cv_gltf_mutant_XXXXXX";
  int fd = mkstemp(tmp);
  ASSERT_TRUE(fd >= 0);
  close(fd);
  char path[64];
  snprintf(path, sizeof path, "%s.glb", tmp);
  int failures = 0, loads = 0;
  for (size_t k = 0; k < 2 * n; k++) {
    size_t len = n;
    memcpy(work, orig, n);
    if (k < n)
      len = k; /* truncated */
    else
      work[k - n] ^= (uint8_t)(0x5a + k); /* one byte changed */
    cv_test_write_file(path, work, len);
    cv_scene *s = cv__scene_new(path);
    ASSERT_TRUE(s != NULL);
    cv_error err;
    cv_error_clear(&err);
    int rc = cv__load_gltf(s, path, &err);
    if (rc) {
      ASSERT_TRUE(rc < 0 && err.code == rc && err.message[0]);
      failures++;
    } else {
      loads++;
    }
    cv_scene_free(s);
  }
  remove(path);
  remove(tmp);
  free(orig);
  ASSERT_EQ(failures + loads, (int)(2 * n));
  ASSERT_TRUE(failures >= (int)n); /* every truncation fails: the header holds the length */
}

/* --- the real scenes of scenes/ --- */

/* SOURCE.md must state `text` (the count the test expects). */
static void source_states(const char *scene, const char *text) {
  char rel[512], path[2048];
  snprintf(rel, sizeof rel, "%s/SOURCE.md", scene);
  cv_test_scene_path(path, sizeof path, rel);
  size_t n = 0;
  char *buf = (char *)cv_test_read_file(path, &n); /* NUL-terminated */
  if (!strstr(buf, text)) CV_FAIL("%s does not state '%s'", path, text);
  free(buf);
}

static void test_shared_scenes(void) {
  char path[2048];
  cv_test_scene_path(path, sizeof path, "cornell-box-emissive-gltf/CornellBox.glb");

  /* Bevy's Cornell box: emitter radiance = emissiveFactor 1 x strength 100. */
  source_states("cornell-box-emissive-gltf", "36 triangles");
  cv_scene *s = load_raw(path);
  ASSERT_EQ(total_triangles(s), 36);
  ASSERT_EQ(s->num_materials, 5);
  int emitters = 0;
  for (uint32_t i = 0; i < s->num_materials; i++)
    if (!v3_is_zero(s->materials[i].emission)) {
      assert_vec3(s->materials[i].emission, 100, 100, 100, 1e-4);
      ASSERT_TRUE(strcmp(s->materials[i].name, "Emitter_Light_temp") == 0);
      emitters++;
    }
  ASSERT_EQ(emitters, 1);
  ASSERT_EQ(s->has_camera, 0);
  cv_scene_free(s);

  /* ToyCar: 8 cameras, textures, a thin transmissive glass. */
  source_states("toy-car", "108,936 triangles");
  source_states("toy-car", "8 perspective cameras");
  cv_test_scene_path(path, sizeof path, "toy-car/glTF/ToyCar.gltf");
  s = load_raw(path);
  ASSERT_EQ(total_triangles(s), 108936);
  ASSERT_EQ(s->num_cameras, 8);
  ASSERT_EQ(s->num_materials, 3);
  ASSERT_TRUE(s->num_textures >= 4);
  int glass = 0;
  for (uint32_t i = 0; i < s->num_materials; i++)
    if (s->materials[i].transmission == 1.0f) glass += s->materials[i].thin_walled;
  ASSERT_EQ(glass, 1);
  cv_camera cam2 = s->cameras[1];
  cv_scene_free(s);
  /* The full pipeline picks camera_index from the file's cameras. */
  cv_scene_options opt;
  cv_scene_options_default(&opt);
  opt.camera_index = 1;
  opt.environment = CV_ENV_NONE;
  cv_error err;
  cv_error_clear(&err);
  ASSERT_OK(cv_scene_load(path, &opt, &s, &err));
  cv_camera got;
  cv_scene_camera(s, &got);
  assert_floats3(got.position, cam2.position[0], cam2.position[1], cam2.position[2], 0);
  ASSERT_NEAR(got.vfov_degrees, 0.41 * 180.0 / M_PI, 1e-4);
  cv_scene_free(s);

  /* LightsPunctualLamp: 5 point lights, intensities 1.5 15 80 80 180 cd. */
  source_states("lights-punctual-lamp", "6,000 triangles");
  source_states("lights-punctual-lamp", "5 KHR_lights_punctual point lights");
  cv_test_scene_path(path, sizeof path, "lights-punctual-lamp/glTF/LightsPunctualLamp.gltf");
  s = load_raw(path);
  ASSERT_EQ(total_triangles(s), 6000);
  ASSERT_EQ(s->num_lights, 5);
  const double max_component[5] = {15, 1.5, 80 * 0.5906190276145935, 80 * 0.5906190276145935, 180};
  for (int i = 0; i < 5; i++) {
    ASSERT_EQ(s->lights[i].type, CV_LIGHT_POINT);
    ASSERT_NEAR(v3_max_component(s->lights[i].intensity), max_component[i], 1e-3);
  }
  assert_vec3(s->lights[0].position, 0.04622355476021767, 0.9077973365783693, 0.006696629337966442,
              1e-6);
  cv_scene_free(s);

  /* MetalRoughSpheres: ~100 instances of one sphere, 1,040,409 triangles
   * flattened, then validated and BVH-built. (How fast is a benchmark's
   * question, not this test's.) */
  source_states("metal-rough-spheres", "1,040,409");
  cv_test_scene_path(path, sizeof path, "metal-rough-spheres/MetalRoughSpheresNoTextures.glb");
  s = load_raw(path);
  ASSERT_EQ(total_triangles(s), 1040409);
  cv_scene_free(s);
  cv_error_clear(&err);
  cv_scene_options_default(&opt);
  ASSERT_OK(cv_scene_load(path, &opt, &s, &err));
  cv_scene_info info;
  cv_scene_get_info(s, &info);
  ASSERT_EQ(info.triangles, 1040409);
  cv_scene_free(s);
}

int main(void) {
  test_embedded_quad();
  test_hierarchy_trs();
  test_texture_transform();
  test_camera_and_lights();
  test_binary_glb();
  test_no_scene();
  test_invalid();
  test_mutations();
  test_shared_scenes();
  return 0;
}
