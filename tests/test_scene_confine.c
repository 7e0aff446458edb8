/* test_scene_confine.c: cv_scene_options.confine_dir, which keeps a scene
 * from the network inside its own folder: OBJ material libraries, MTL
 * textures, the Embree .ecs side file, glTF buffers and images, and the
 * scene file itself. Every file a refused scene names really exists outside
 * (ROOT/), and each refused scene loads without confine_dir, so a refusal is
 * the confinement's and not a missing file's.
 *
 * Layout: ROOT/ holds the files outside; ROOT/scene/ is the confine folder.
 * The rule refuses every '..' component, even one that would stay inside
 * ("sub/../a.png"). */
#include "cv_test.h"
#include "test_util.h"

#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define OUTSIDE "is outside the scene's folder"

static char root[PATH_MAX], scene_dir[PATH_MAX];

/* ROOT/<fmt ...> into out. */
static const char *at(char *out, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static const char *at(char *out, const char *fmt, ...) {
  char rel[PATH_MAX];
  va_list ap;
  va_start(ap, fmt);
  int n = vsnprintf(rel, sizeof rel, fmt, ap);
  va_end(ap);
  int m = snprintf(out, PATH_MAX, "%s/%s", root, rel);
  if (n < 0 || (size_t)n >= sizeof rel || m < 0 || m >= PATH_MAX) CV_FAIL("path too long");
  return out;
}

static void put(const char *rel, const char *text) {
  char path[PATH_MAX];
  cv_test_write_file(at(path, "%s", rel), text, strlen(text));
}

static void put_dir(const char *rel) {
  char path[PATH_MAX];
  if (mkdir(at(path, "%s", rel), 0700) != 0) CV_FAIL("mkdir %s failed", path);
}

static void put_link(const char *rel, const char *target) {
  char path[PATH_MAX];
  if (symlink(target, at(path, "%s", rel)) != 0) CV_FAIL("symlink %s failed", path);
}

static void put_png(const char *rel) {
  char src[PATH_MAX], dst[PATH_MAX];
  size_t n;
  unsigned char *png =
      cv_test_read_file(cv_test_data_path(src, sizeof src, "obj/valid/tex/checker.png"), &n);
  cv_test_write_file(at(dst, "%s", rel), png, n);
  free(png);
}

/* One triangle (0,0,0) (1,0,0) (0,1,0): 9 little-endian floats. */
static void put_bin(const char *rel) {
  float v[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  char path[PATH_MAX];
  cv_test_write_file(at(path, "%s", rel), v, sizeof v);
}
#define TRIANGLE_BASE64 "AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA"

/* A one-triangle OBJ using material m of library mtllib (NULL: neither). */
static void put_obj(const char *rel, const char *mtllib) {
  char text[PATH_MAX + 256];
  snprintf(text, sizeof text, "%s%s%sv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n%s",
           mtllib ? "mtllib " : "", mtllib ? mtllib : "", mtllib ? "\nusemtl m\n" : "",
           "f 1/1 2/2 3/3\n");
  put(rel, text);
}

/* Material m with map_Kd on line 3; map NULL: none. */
static void put_mtl(const char *rel, const char *map) {
  char text[PATH_MAX + 64];
  snprintf(text, sizeof text, "newmtl m\nKd 0.25 0.5 0.75\n%s%s\n", map ? "map_Kd " : "",
           map ? map : "");
  put(rel, text);
}

/* A one-triangle glTF whose buffer is buffer_uri; image_uri non-NULL adds
 * a material with that base colour image. */
static void put_gltf(const char *rel, const char *buffer_uri, const char *image_uri) {
  char text[3 * PATH_MAX], image[PATH_MAX + 256] = "";
  if (image_uri)
    snprintf(image, sizeof image,
             ",\"materials\":[{\"pbrMetallicRoughness\":{\"baseColorTexture\":{\"index\":0}}}],"
             "\"textures\":[{\"source\":0}],\"images\":[{\"uri\":\"%s\"}]",
             image_uri);
  snprintf(text, sizeof text,
           "{\"asset\":{\"version\":\"2.0\"},"
           "\"buffers\":[{\"uri\":\"%s\",\"byteLength\":36}],"
           "\"bufferViews\":[{\"buffer\":0,\"byteLength\":36}],"
           "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":3,"
           "\"type\":\"VEC3\",\"min\":[0,0,0],\"max\":[1,1,0]}],"
           "\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0}%s}]}],"
           "\"nodes\":[{\"mesh\":0}],\"scenes\":[{\"nodes\":[0]}],\"scene\":0%s}\n",
           buffer_uri, image_uri ? ",\"material\":0" : "", image);
  put(rel, text);
}

/* Loads ROOT/rel, confined to ROOT/scene or not (confine: the folder). */
static int load_in(const char *rel, const char *confine, cv_scene **out, cv_error *err) {
  char path[PATH_MAX];
  cv_scene_options opt;
  cv_scene_options_default(&opt);
  opt.confine_dir = confine;
  cv_error_clear(err);
  return cv_scene_load(at(path, "%s", rel), &opt, out, err);
}

/* ROOT/rel loads without confinement (so what it names is there), and with
 * it is refused with CV_EINVAL: the message holds names (as the formatted
 * error shows it) and fragment. Returns the unconfined scene's info. */
static cv_scene_info expect_refused(const char *rel, const char *names, const char *fragment) {
  cv_scene *s = NULL;
  cv_error err;
  int rc = load_in(rel, NULL, &s, &err);
  if (rc) CV_FAIL("%s: does not load without confinement: %s", rel, err.message);
  cv_scene_info info;
  cv_scene_get_info(s, &info);
  cv_scene_free(s);
  rc = load_in(rel, scene_dir, &s, &err);
  ASSERT_TRUE(s == NULL);
  char msg[1024];
  cv_test_expect_error(rel, rc, &err, CV_EINVAL, names, OUTSIDE, msg, sizeof msg);
  if (fragment && !strstr(msg, fragment)) CV_FAIL("%s: '%s' lacks '%s'", rel, msg, fragment);
  return info;
}

/* ROOT/rel loads with confinement. */
static cv_scene_info expect_loads(const char *rel) {
  cv_scene *s = NULL;
  cv_error err;
  int rc = load_in(rel, scene_dir, &s, &err);
  if (rc) CV_FAIL("%s: does not load with confinement: %s", rel, err.message);
  cv_scene_info info;
  cv_scene_get_info(s, &info);
  cv_scene_free(s);
  return info;
}

static void setup(void) {
  cv_test_make_tmpdir(root, sizeof root, "cv_confine");
  at(scene_dir, "scene");
  put_dir("scene");
  put_mtl("outside.mtl", NULL);
  put_png("x.png");
  put_bin("x.bin");
  put("outside.ecs", "-vp 0 0 5 -vi 0 0 0 -fov 40\n");
  put_obj("outside.obj", NULL);
  put_dir("scene/textures");
  put_png("scene/textures/a.png");
  put_png("scene/a.png");
  put_dir("scene/data");
  put_bin("scene/data/in.bin");
}

static void test_obj_mtllib(void) {
  char path[PATH_MAX], line[PATH_MAX + 16];
  put_obj("scene/up.obj", "../outside.mtl");
  cv_scene_info info =
      expect_refused("scene/up.obj", "up.obj:1", "material library '../outside.mtl'");
  ASSERT_EQ(info.materials, 1);

  snprintf(line, sizeof line, "%s", at(path, "outside.mtl"));
  put_obj("scene/abs.obj", line);
  expect_refused("scene/abs.obj", "abs.obj:1", "(an absolute path)");

  put_link("scene/link.mtl", "../outside.mtl");
  put_obj("scene/link.obj", "link.mtl");
  expect_refused("scene/link.obj", "link.obj:1", "material library 'link.mtl'");

  /* A folder link: the file behind it is outside too. */
  put_link("scene/up_dir", "..");
  put_obj("scene/dirlink.obj", "up_dir/outside.mtl");
  expect_refused("scene/dirlink.obj", "dirlink.obj:1", "(after following symbolic links)");

  /* A link to nothing gets the link-out answer, not "missing": the reply
   * must not tell whether a file outside exists. */
  put_link("scene/dangle.mtl", "../no_such.mtl");
  put_obj("scene/dangle.obj", "dangle.mtl");
  cv_scene *s = NULL;
  cv_error err;
  int rc = load_in("scene/dangle.obj", scene_dir, &s, &err);
  cv_test_expect_error("dangling link", rc, &err, CV_EINVAL, "dangle.obj:1",
                       OUTSIDE " (after following symbolic links)", NULL, 0);
  rc = load_in("scene/link.obj", scene_dir, &s, &err);
  cv_test_expect_error("link out", rc, &err, CV_EINVAL, "link.obj:1",
                       OUTSIDE " (after following symbolic links)", NULL, 0);
}

static void test_mtl_textures(void) {
  put_mtl("scene/up.mtl", "../x.png");
  put_obj("scene/tex_up.obj", "up.mtl");
  cv_scene_info info =
      expect_refused("scene/tex_up.obj", "up.mtl:3", "map_Kd texture '../x.png' " OUTSIDE);
  ASSERT_EQ(info.textures, 1);

  put_mtl("scene/win.mtl", "..\\x.png"); /* Windows separators are read as '/' */
  put_obj("scene/tex_win.obj", "win.mtl");
  expect_refused("scene/tex_win.obj", "win.mtl:3", "'..' is not allowed");

  /* '..' staying inside is refused as well: the rule has no exceptions. */
  put_dir("scene/sub");
  put_mtl("scene/inside_up.mtl", "sub/../a.png");
  put_obj("scene/tex_inside_up.obj", "inside_up.mtl");
  expect_refused("scene/tex_inside_up.obj", "inside_up.mtl:3", "'..' is not allowed");

  put_link("scene/tex_link.png", "../x.png");
  put_mtl("scene/link.mtl2", "tex_link.png");
  put_obj("scene/tex_link.obj", "link.mtl2");
  expect_refused("scene/tex_link.obj", "link.mtl2:3", "map_Kd texture 'tex_link.png'");

  /* Legitimate: subfolders, a library in a subfolder naming files relative
   * to itself, and a link that stays inside. */
  put_mtl("scene/ok.mtl", "textures/a.png");
  put_obj("scene/ok.obj", "ok.mtl");
  ASSERT_EQ(expect_loads("scene/ok.obj").textures, 1);
  put_dir("scene/mats");
  put_dir("scene/mats/textures");
  put_png("scene/mats/textures/b.png");
  put_mtl("scene/mats/deep.mtl", "textures/b.png");
  put_obj("scene/deep.obj", "mats/deep.mtl");
  ASSERT_EQ(expect_loads("scene/deep.obj").textures, 1);
  put_link("scene/alias.png", "textures/a.png");
  put_mtl("scene/alias.mtl", "alias.png");
  put_obj("scene/alias.obj", "alias.mtl");
  ASSERT_EQ(expect_loads("scene/alias.obj").textures, 1);

  /* A missing file inside is the loader's own error, not a refusal. */
  put_mtl("scene/missing.mtl", "textures/none.png");
  put_obj("scene/missing.obj", "missing.mtl");
  cv_scene *s = NULL;
  cv_error err;
  int rc = load_in("scene/missing.obj", scene_dir, &s, &err);
  cv_test_expect_error("missing texture", rc, &err, CV_EIO, "missing.mtl:3", "none.png", NULL, 0);
}

static void test_ecs(void) {
  put_obj("scene/e.obj", NULL);
  put_link("scene/e.ecs", "../outside.ecs");
  cv_scene *s = NULL;
  cv_error err;
  ASSERT_OK(load_in("scene/e.obj", NULL, &s, &err));
  cv_camera cam;
  cv_scene_camera(s, &cam);
  ASSERT_NEAR(cam.vfov_degrees, 40.0, 1e-6); /* the outside file was read */
  cv_scene_free(s);
  expect_refused("scene/e.obj", "e.ecs", "the Embree side file " OUTSIDE);
}

static void test_scene_file(void) {
  cv_scene *s = NULL;
  cv_error err;
  int rc = load_in("outside.obj", scene_dir, &s, &err);
  cv_test_expect_error("scene file outside", rc, &err, CV_EINVAL, "outside.obj",
                       "the scene file " OUTSIDE, NULL, 0);
  rc = load_in("scene/../outside.obj", scene_dir, &s, &err);
  cv_test_expect_error("scene file via ..", rc, &err, CV_EINVAL, "outside.obj", OUTSIDE, NULL, 0);
  put_link("scene/main.obj", "../outside.obj");
  expect_refused("scene/main.obj", "main.obj", "the scene file " OUTSIDE);

  /* The folder itself may be reached through a link. */
  char link[PATH_MAX];
  put_link("scene_link", "scene");
  put_obj("scene/plain.obj", NULL);
  ASSERT_OK(load_in("scene_link/plain.obj", at(link, "scene_link"), &s, &err));
  cv_scene_free(s);
  ASSERT_OK(load_in("scene/plain.obj", at(link, "scene_link"), &s, &err));
  cv_scene_free(s);

  /* Built-in scenes read no files; a missing folder is an error. */
  cv_scene_options opt;
  cv_scene_options_default(&opt);
  ASSERT_TRUE(opt.confine_dir == NULL);
  opt.confine_dir = scene_dir;
  cv_error_clear(&err);
  ASSERT_OK(cv_scene_load("cornell-box", &opt, &s, &err));
  cv_scene_free(s);
  char missing[PATH_MAX];
  opt.confine_dir = at(missing, "no_such_folder");
  cv_error_clear(&err);
  rc = cv_scene_load(at(link, "scene/plain.obj"), &opt, &s, &err);
  cv_test_expect_error("missing confine folder", rc, &err, CV_EIO, "no_such_folder", NULL, NULL, 0);
}

static void test_gltf_buffers(void) {
  put_gltf("scene/up.gltf", "../x.bin", NULL);
  expect_refused("scene/up.gltf", "up.gltf", "buffers[0]: uri '../x.bin' " OUTSIDE);
  put_gltf("scene/pct.gltf", "%2e%2e/x.bin", NULL);
  expect_refused("scene/pct.gltf", "pct.gltf", "uri '%2e%2e/x.bin' " OUTSIDE " ('..' is not");
  put_gltf("scene/pct2.gltf", "data/%2E%2E/%2e%2E/x.bin", NULL);
  expect_refused("scene/pct2.gltf", "pct2.gltf", "'..' is not allowed");
  put_link("scene/link.bin", "../x.bin");
  put_gltf("scene/link.gltf", "link.bin", NULL);
  expect_refused("scene/link.gltf", "link.gltf", "(after following symbolic links)");

  /* Absolute paths and URI schemes are refused with or without
   * confinement (a glTF rule of the loader's own). */
  char abs[PATH_MAX], uri[PATH_MAX + 8];
  const char *refused_always[2] = {at(abs, "x.bin"), "file:///etc/passwd"};
  for (int i = 0; i < 2; i++) {
    put_gltf("scene/always.gltf", refused_always[i], NULL);
    for (int confined = 0; confined < 2; confined++) {
      cv_scene *s = NULL;
      cv_error err;
      int rc = load_in("scene/always.gltf", confined ? scene_dir : NULL, &s, &err);
      cv_test_expect_error(refused_always[i], rc, &err, CV_EUNSUPPORTED, "always.gltf",
                           i ? "has a scheme" : "is an absolute path", NULL, 0);
    }
  }
  /* ... but spelled with "%2F" it is only caught by confinement. */
  snprintf(uri, sizeof uri, "%%2F%s", abs + 1);
  put_gltf("scene/pct_abs.gltf", uri, NULL);
  cv_scene *s = NULL;
  cv_error err;
  int rc = load_in("scene/pct_abs.gltf", scene_dir, &s, &err);
  cv_test_expect_error("%2F", rc, &err, CV_EINVAL, "pct_abs.gltf", OUTSIDE " (an absolute path)",
                       NULL, 0);

  put_gltf("scene/ok.gltf", "data/in.bin", NULL);
  ASSERT_EQ(expect_loads("scene/ok.gltf").triangles, 1);
  put_gltf("scene/ok_pct.gltf", "data/in%2Ebin", NULL);
  ASSERT_EQ(expect_loads("scene/ok_pct.gltf").triangles, 1);
  put_gltf("scene/data_uri.gltf", "data:application/octet-stream;base64," TRIANGLE_BASE64, NULL);
  ASSERT_EQ(expect_loads("scene/data_uri.gltf").triangles, 1);
}

static void test_gltf_images(void) {
  put_gltf("scene/img_up.gltf", "data/in.bin", "../x.png");
  cv_scene_info info =
      expect_refused("scene/img_up.gltf", "img_up.gltf", "images[0]: uri '../x.png' " OUTSIDE);
  ASSERT_EQ(info.textures, 1);
  put_link("scene/img_link.png", "../x.png");
  put_gltf("scene/img_link.gltf", "data/in.bin", "img_link.png");
  expect_refused("scene/img_link.gltf", "img_link.gltf", "images[0]: uri 'img_link.png'");
  put_gltf("scene/img_ok.gltf", "data/in.bin", "textures/a.png");
  ASSERT_EQ(expect_loads("scene/img_ok.gltf").textures, 1);
}

int main(void) {
  setup();
  test_obj_mtllib();
  test_mtl_textures();
  test_ecs();
  test_scene_file();
  test_gltf_buffers();
  test_gltf_images();
  cv_test_remove_tree(root);
  printf("test_scene_confine: ok\n");
  return 0;
}
