/* test_scene_upload.c: scene uploads on the coordinator
 * (daemon/cv_scene_upload.h), and the same scenes on the worker side: the
 * download into the cache, the extraction of an archive scene, the scene
 * options with a camera override (worker/scene_cache.c).
 *
 * converge-worker's files are not a library, so scene_cache.c is compiled
 * into this test (tests/meson.build adds worker/ to its include path). */
#include "cv_scene_upload.h"
#include "cv_tar.h"
#include "cv_test.h"
#include "test_util.h"

#include "scene_cache.c"

#include <dirent.h>
#include <limits.h>
#include <sodium.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static unsigned char *fixture(const char *rel, size_t *n) {
  char path[PATH_MAX];
  return cv_test_read_file(cv_test_data_path(path, sizeof path, "%s", rel), n);
}

/* The names in dir, sorted, joined by ' ' into out. */
static const char *listing(const char *dir, char *out, size_t size) {
  char cmd[PATH_MAX + 64];
  cv_test_pathf(cmd, sizeof cmd, "ls -A '%s' 2>/dev/null | tr '\\n' ' '", dir);
  FILE *p = popen(cmd, "r");
  ASSERT_TRUE(p != NULL);
  size_t n = fread(out, 1, size - 1, p);
  out[n] = '\0';
  pclose(p);
  return out;
}

static void expect_listing(const char *dir, const char *want) {
  char got[4096];
  listing(dir, got, sizeof got);
  if (strcmp(got, want) != 0) CV_FAIL("%s holds '%s', expected '%s'", dir, got, want);
}

static void expect_same_bytes(const char *path, const void *data, size_t len) {
  size_t n;
  unsigned char *got = cv_test_read_file(path, &n);
  if (n != len || memcmp(got, data, len) != 0) CV_FAIL("%s is not the uploaded bytes", path);
  free(got);
}

/* ---- the coordinator ---- */

static void test_glb(const char *scenes, cv_scene_upload_result *first) {
  size_t len;
  unsigned char *glb = fixture("gltf/valid/binary.glb", &len);
  cv_error err;
  cv_error_clear(&err);
  cv_scene_upload_result r;
  ASSERT_OK(cv_scene_upload_store(scenes, glb, len, "glb", 1 << 20, &r, &err));
  unsigned char want[CV_WIRE_HASH_BYTES];
  crypto_hash_sha256(want, glb, len);
  ASSERT_TRUE(memcmp(r.hash, want, sizeof want) == 0);
  char hex[2 * CV_WIRE_HASH_BYTES + 1];
  sodium_bin2hex(hex, sizeof hex, want, sizeof want);
  ASSERT_TRUE(strcmp(r.hex, hex) == 0);
  ASSERT_EQ(r.bytes, len);
  ASSERT_EQ(r.existed, 0);
  ASSERT_TRUE(strcmp(r.entry, "scene.glb") == 0);
  char path[PATH_MAX];
  cv_test_pathf(path, sizeof path, "%s/%s/scene.glb", scenes, hex);
  ASSERT_TRUE(strcmp(r.blob_path, path) == 0 && strcmp(r.main_path, path) == 0);
  expect_same_bytes(path, glb, len);
  /* The counts are the renderer's own for the file. */
  cv_scene *s = cv_test_load_scene(path, NULL);
  cv_scene_info info;
  cv_scene_get_info(s, &info);
  cv_scene_free(s);
  ASSERT_TRUE(info.triangles > 0);
  ASSERT_EQ(r.info.triangles, info.triangles);
  ASSERT_EQ(r.info.materials, info.materials);
  cv_test_pathf(path, sizeof path, "%s/%s", scenes, hex);
  expect_listing(path, "scene.glb scene.info ");

  /* Again: one scene, nothing rewritten, the same result. */
  struct stat before, after;
  ASSERT_EQ(stat(r.blob_path, &before), 0);
  cv_scene_upload_result again;
  ASSERT_OK(cv_scene_upload_store(scenes, glb, len, "glb", 1 << 20, &again, &err));
  ASSERT_EQ(again.existed, 1);
  ASSERT_TRUE(memcmp(again.hash, r.hash, sizeof r.hash) == 0);
  ASSERT_TRUE(strcmp(again.entry, r.entry) == 0 && strcmp(again.blob_path, r.blob_path) == 0);
  ASSERT_TRUE(memcmp(&again.info, &r.info, sizeof r.info) == 0);
  ASSERT_EQ(stat(again.blob_path, &after), 0);
  ASSERT_EQ(after.st_ino, before.st_ino);
  ASSERT_EQ(after.st_mtim.tv_nsec, before.st_mtim.tv_nsec);
  ASSERT_EQ(after.st_mtim.tv_sec, before.st_mtim.tv_sec);
  char want_list[200];
  cv_test_pathf(want_list, sizeof want_list, "%s ", hex);
  expect_listing(scenes, want_list);

  /* The same bytes claimed as an archive are not a second scene. */
  cv_scene_upload_result other;
  cv_error_clear(&err);
  ASSERT_EQ(cv_scene_upload_store(scenes, glb, len, "tar", 1 << 20, &other, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "stored already as a glb scene") != NULL);
  *first = r;
  free(glb);
}

static void test_tar_folders(const char *scenes, cv_scene_upload_result *obj,
                             cv_scene_upload_result *gltf) {
  size_t len;
  unsigned char *tar = fixture("tar/obj_gnu.tar", &len);
  cv_error err;
  cv_error_clear(&err);
  ASSERT_OK(cv_scene_upload_store(scenes, tar, len, "tar", 1 << 20, obj, &err));
  ASSERT_TRUE(strcmp(obj->entry, "scene.tar/box/box.obj") == 0);
  ASSERT_EQ(obj->info.triangles, 2);
  ASSERT_EQ(obj->info.punctual_lights, 1); /* from box.ecs: the sidecar came along */
  char path[PATH_MAX];
  cv_test_pathf(path, sizeof path, "%s/%s/scene.tar", scenes, obj->hex);
  ASSERT_TRUE(strcmp(obj->blob_path, path) == 0);
  expect_same_bytes(path, tar, len);
  cv_test_pathf(path, sizeof path, "%s/%s/files/box/box.obj", scenes, obj->hex);
  ASSERT_TRUE(strcmp(obj->main_path, path) == 0);
  char src[PATH_MAX];
  size_t n;
  unsigned char *want =
      cv_test_read_file(cv_test_data_path(src, sizeof src, "obj/valid/ecs/box.obj"), &n);
  expect_same_bytes(path, want, n);
  free(want);
  cv_test_pathf(path, sizeof path, "%s/%s", scenes, obj->hex);
  expect_listing(path, "files scene.info scene.tar ");
  free(tar);

  tar = fixture("tar/gltf_posix.tar", &len);
  cv_error_clear(&err);
  ASSERT_OK(cv_scene_upload_store(scenes, tar, len, "tar", 1 << 20, gltf, &err));
  ASSERT_TRUE(strcmp(gltf->entry, "scene.tar/tri/tri.gltf") == 0);
  ASSERT_EQ(gltf->info.triangles, 1);
  cv_scene_upload_result again;
  ASSERT_OK(cv_scene_upload_store(scenes, tar, len, "tar", 1 << 20, &again, &err));
  ASSERT_EQ(again.existed, 1);
  ASSERT_TRUE(strcmp(again.entry, gltf->entry) == 0 && again.info.triangles == 1);
  free(tar);
}

/* Nothing but the hash folders of the scenes stored before. */
static void expect_no_leftovers(const char *scenes, const char *want) {
  expect_listing(scenes, want);
  DIR *d = opendir(scenes);
  ASSERT_TRUE(d != NULL);
  struct dirent *e;
  while ((e = readdir(d)) != NULL)
    if (strncmp(e->d_name, ".upload-", 8) == 0) CV_FAIL("temporary folder %s left", e->d_name);
  closedir(d);
}

static void test_refusals(const char *scenes) {
  char before[4096];
  listing(scenes, before, sizeof before);
  cv_error err;
  cv_scene_upload_result r;

  /* An archive that is fine, of a glTF whose .bin is missing. */
  size_t len;
  unsigned char *tar = fixture("tar/gltf_missing_bin.tar", &len);
  cv_error_clear(&err);
  int rc = cv_scene_upload_store(scenes, tar, len, "tar", 1 << 20, &r, &err);
  ASSERT_TRUE(rc < 0);
  char text[1200];
  cv_error_format(&err, text, sizeof text);
  if (!strstr(text, "tri.bin") || strstr(text, ".upload-") || strstr(text, scenes))
    CV_FAIL("missing .bin: '%s' should name tri.bin and no temporary path", text);
  ASSERT_TRUE(r.entry[0] == '\0');
  expect_no_leftovers(scenes, before);
  free(tar);

  /* A damaged glb, and garbage as an archive. */
  unsigned char *glb = fixture("gltf/invalid/truncated.glb", &len);
  cv_error_clear(&err);
  ASSERT_TRUE(cv_scene_upload_store(scenes, glb, len, "glb", 1 << 20, &r, &err) < 0);
  ASSERT_TRUE(err.message[0] && !strstr(err.message, ".upload-") &&
              !strstr(err.source, ".upload-"));
  expect_no_leftovers(scenes, before);
  cv_error_clear(&err);
  ASSERT_EQ(cv_scene_upload_store(scenes, glb, len, "tar", 1 << 20, &r, &err), CV_EPARSE);
  if (!strstr(err.message, "bad header checksum") && !strstr(err.message, "truncated header"))
    CV_FAIL("a glb as a tar: '%s'", err.message);
  expect_no_leftovers(scenes, before);

  /* Over the size limit; an unknown kind; nothing. */
  cv_error_clear(&err);
  ASSERT_EQ(cv_scene_upload_store(scenes, glb, len, "glb", len - 1, &r, &err), CV_ELIMIT);
  ASSERT_TRUE(strstr(err.message, "the limit is") != NULL);
  cv_error_clear(&err);
  ASSERT_EQ(cv_scene_upload_store(scenes, glb, len, "zip", 1 << 20, &r, &err), CV_EINVAL);
  cv_error_clear(&err);
  ASSERT_EQ(cv_scene_upload_store(scenes, glb, 0, "glb", 1 << 20, &r, &err), CV_EINVAL);
  expect_no_leftovers(scenes, before);
  free(glb);
}

/* ---- the worker ---- */

/* Receives data as the worker does, in SCENE_CHUNKs of up to chunk bytes. */
static void download(cv__scene_cache *c, const unsigned char hash[CV_WIRE_HASH_BYTES],
                     const char *entry, const unsigned char *data, size_t len, size_t chunk) {
  cv_error err;
  cv_error_clear(&err);
  ASSERT_OK(cv__cache_begin(c, hash, entry, len, &err));
  int done = 0;
  for (size_t at = 0; at < len; at += chunk) {
    cv_msg_scene_chunk m;
    memcpy(m.hash, hash, CV_WIRE_HASH_BYTES);
    m.total = len;
    m.offset = at;
    m.length = (uint32_t)(len - at < chunk ? len - at : chunk);
    m.data = data + at;
    ASSERT_EQ(done, 0);
    ASSERT_OK(cv__cache_chunk(c, &m, &done, &err));
  }
  ASSERT_EQ(done, 1);
  ASSERT_TRUE(cv__cache_has(c, hash, entry, len));
}

static void test_worker_archive(const char *tmp, const cv_scene_upload_result *obj) {
  char cache_dir[PATH_MAX], path[PATH_MAX];
  cv_test_pathf(cache_dir, sizeof cache_dir, "%s/cache", tmp);
  cv__scene_cache cache;
  cv_error err;
  cv_error_clear(&err);
  ASSERT_OK(cv__cache_init(&cache, cache_dir, &err));
  ASSERT_OK(cv__entry_check(obj->entry, &err));
  size_t len;
  unsigned char *tar = cv_test_read_file(obj->blob_path, &len);
  ASSERT_TRUE(!cv__cache_has(&cache, obj->hash, obj->entry, len));
  download(&cache, obj->hash, obj->entry, tar, len, 4096);
  ASSERT_OK(cv__cache_path(cache_dir, obj->hash, obj->entry, path, sizeof path));
  char want[PATH_MAX];
  cv_test_pathf(want, sizeof want, "%s/%s/scene.tar", cache_dir, obj->hex);
  ASSERT_TRUE(strcmp(path, want) == 0);

  /* Bytes that are not the scene's are refused at the last chunk. */
  unsigned char *bad = malloc(len);
  memcpy(bad, tar, len);
  bad[len / 2] ^= 1;
  cv_msg_scene_chunk m = {{0}, len, 0, (uint32_t)len, bad};
  memcpy(m.hash, obj->hash, CV_WIRE_HASH_BYTES);
  int done = 0;
  ASSERT_OK(cv__cache_begin(&cache, obj->hash, "scene.tar/other.obj", len, &err));
  ASSERT_EQ(cv__cache_chunk(&cache, &m, &done, &err), CV_EPARSE);
  ASSERT_TRUE(strstr(err.message, "have the SHA-256") != NULL);
  free(bad);

  /* The render thread extracts once and loads the entry inside. */
  cv__unit_options opt;
  cv_error_clear(&err);
  ASSERT_OK(cv__unit_options_parse("", &opt, &err));
  cv__loaded_scene ls;
  memset(&ls, 0, sizeof ls);
  const cv_scene *scene = NULL;
  ASSERT_OK(cv__loaded_scene_get(&ls, cache_dir, obj->hash, obj->entry, &opt, 1, &scene, &err));
  cv_scene_info info;
  cv_scene_get_info(scene, &info);
  ASSERT_EQ(info.triangles, 2);
  ASSERT_EQ(info.punctual_lights, 1);
  char hexdir[PATH_MAX];
  cv_test_pathf(hexdir, sizeof hexdir, "%s/%s", cache_dir, obj->hex);
  expect_listing(hexdir, "files scene.tar ");
  cv_test_pathf(path, sizeof path, "%s/files/box/box.obj", hexdir);
  ASSERT_TRUE(cv_test_file_exists(path));
  const cv_scene *again = NULL;
  ASSERT_OK(cv__loaded_scene_get(&ls, cache_dir, obj->hash, obj->entry, &opt, 1, &again, &err));
  ASSERT_TRUE(again == scene);

  /* The camera override: on the loaded scene, without a reload. */
  cv_camera own;
  cv_scene_camera(scene, &own);
  ASSERT_OK(cv__unit_options_parse(
      "{\"camera\": {\"position\": [0.5, 1, -3], \"target\": [0.5, 0, 2], \"fov\": 30}}", &opt,
      &err));
  ASSERT_OK(cv__loaded_scene_get(&ls, cache_dir, obj->hash, obj->entry, &opt, 1, &again, &err));
  ASSERT_TRUE(again == scene);
  cv_camera cam;
  cv_scene_camera(scene, &cam);
  ASSERT_NEAR(cam.position[2], -3, 0);
  ASSERT_NEAR(cam.forward[0], 0, 0);
  ASSERT_NEAR(cam.forward[1], -1, 0);
  ASSERT_NEAR(cam.forward[2], 5, 0);
  ASSERT_NEAR(cam.vfov_degrees, 30, 0);
  for (int i = 0; i < 3; i++) ASSERT_NEAR(cam.up[i], own.up[i], 0); /* the scene's up */
  /* Looking along the scene's up is this unit's error; the scene stays. */
  ASSERT_OK(cv__unit_options_parse(
      "{\"camera\": {\"position\": [0.5, 5, 0.5], \"target\": [0.5, 0, 0.5]}}", &opt, &err));
  cv_error_clear(&err);
  ASSERT_EQ(cv__loaded_scene_get(&ls, cache_dir, obj->hash, obj->entry, &opt, 1, &again, &err),
            CV__SCENE_CAMERA_FAILED);
  ASSERT_TRUE(again == NULL && strstr(err.message, "give an \"up\"") != NULL);
  ASSERT_OK(cv__unit_options_parse(
      "{\"camera\": {\"position\": [0.5, 5, 0.5], \"target\": [0.5, 0, 0.5], \"up\": [0, 0, 1]}}",
      &opt, &err));
  ASSERT_OK(cv__loaded_scene_get(&ls, cache_dir, obj->hash, obj->entry, &opt, 1, &again, &err));
  ASSERT_TRUE(again == scene);
  /* No override: the scene's own camera again. */
  ASSERT_OK(cv__unit_options_parse("{}", &opt, &err));
  ASSERT_OK(cv__loaded_scene_get(&ls, cache_dir, obj->hash, obj->entry, &opt, 1, &again, &err));
  cv_scene_camera(scene, &cam);
  ASSERT_TRUE(memcmp(&cam, &own, sizeof cam) == 0);
  /* Another environment is another load. */
  ASSERT_OK(cv__unit_options_parse("{\"environment\": \"constant\", \"env_color\": [0.5, 0.5, 1]}",
                                   &opt, &err));
  ASSERT_OK(cv__loaded_scene_get(&ls, cache_dir, obj->hash, obj->entry, &opt, 1, &again, &err));
  cv_scene_get_info(again, &info);
  ASSERT_EQ(info.has_environment, 1);
  cv__loaded_scene_free(&ls);
  cv__cache_free(&cache);
  free(tar);
}

/* A broken archive scene fails its load, named by its place in the archive;
 * the extracted tree is kept (it is the archive's, whole). */
static void test_worker_broken(const char *tmp) {
  char cache_dir[PATH_MAX];
  cv_test_pathf(cache_dir, sizeof cache_dir, "%s/cache2", tmp);
  cv__scene_cache cache;
  cv_error err;
  cv_error_clear(&err);
  ASSERT_OK(cv__cache_init(&cache, cache_dir, &err));
  size_t len;
  unsigned char *tar = fixture("tar/gltf_missing_bin.tar", &len);
  unsigned char hash[CV_WIRE_HASH_BYTES];
  crypto_hash_sha256(hash, tar, len);
  const char *entry = "scene.tar/tri/tri.gltf";
  download(&cache, hash, entry, tar, len, 1000);
  cv__unit_options opt;
  ASSERT_OK(cv__unit_options_parse("", &opt, &err));
  cv__loaded_scene ls;
  memset(&ls, 0, sizeof ls);
  const cv_scene *scene = NULL;
  int rc = cv__loaded_scene_get(&ls, cache_dir, hash, entry, &opt, 1, &scene, &err);
  ASSERT_TRUE(rc < 0 && scene == NULL);
  if (strcmp(err.source, "scene.tar/tri/tri.gltf") != 0)
    CV_FAIL("failure named '%s', expected scene.tar/tri/tri.gltf", err.source);
  /* Remembered: the same key fails at once, with the same message. */
  cv_error again;
  cv_error_clear(&again);
  ASSERT_EQ(cv__loaded_scene_get(&ls, cache_dir, hash, entry, &opt, 1, &scene, &again), rc);
  ASSERT_TRUE(strcmp(again.message, err.message) == 0);
  /* An entry that is not in the archive. */
  cv__loaded_scene_free(&ls);
  cv_error_clear(&err);
  ASSERT_TRUE(
      cv__loaded_scene_get(&ls, cache_dir, hash, "scene.tar/none.obj", &opt, 1, &scene, &err) < 0);
  cv__loaded_scene_free(&ls);
  cv__cache_free(&cache);
  free(tar);
}

static void expect_options_refused(const char *json, const char *fragment) {
  cv__unit_options o;
  cv_error err;
  cv_error_clear(&err);
  int rc = cv__unit_options_parse(json, &o, &err);
  if (rc >= 0 || !strstr(err.message, fragment))
    CV_FAIL("options %s: %d '%s', expected '%s'", json, rc, err.message, fragment);
}

static void test_options(void) {
  cv__unit_options o;
  cv_error err;
  cv_error_clear(&err);
  ASSERT_OK(cv__unit_options_parse(
      "{\"camera_index\": 1, \"environment\": \"sky\", \"camera\": {\"position\": [1, 2, 3], "
      "\"target\": [1, 2, 4], \"up\": [0, 1, 0], \"fov\": 45.5}}",
      &o, &err));
  ASSERT_EQ(o.camera_index, 1);
  ASSERT_EQ(o.environment, CV_ENV_SKY);
  ASSERT_TRUE(o.camera.set && o.camera.has_up && o.camera.has_fov);
  ASSERT_NEAR(o.camera.position[1], 2, 0);
  ASSERT_NEAR(o.camera.target[2], 4, 0);
  ASSERT_NEAR(o.camera.fov, 45.5, 0);
  ASSERT_OK(cv__unit_options_parse(
      "{\"camera\": {\"position\": [0, 0, 0], \"target\": [0, 0, -1]}}", &o, &err));
  ASSERT_TRUE(o.camera.set && !o.camera.has_up && !o.camera.has_fov);
  ASSERT_OK(cv__unit_options_parse("{\"environment\": \"constant\"}", &o, &err));
  ASSERT_EQ(o.environment, CV_ENV_CONSTANT);
  ASSERT_NEAR(o.env_color[0], 1, 0);
  ASSERT_OK(cv__unit_options_parse("", &o, &err));
  ASSERT_TRUE(!o.camera.set && o.environment == CV_ENV_AUTO);

  expect_options_refused("{\"camera\": [1, 2, 3]}", "\"camera\" must be an object");
  expect_options_refused("{\"camera\": {\"position\": [1, 2], \"target\": [0, 0, 0]}}",
                         "\"position\" must be [x, y, z]");
  expect_options_refused("{\"camera\": {\"position\": [1, 2, 3, 4], \"target\": [0, 0, 0]}}",
                         "\"position\" must be [x, y, z]");
  expect_options_refused("{\"camera\": {\"position\": [1, 2, \"3\"], \"target\": [0, 0, 0]}}",
                         "must hold 3 finite numbers");
  expect_options_refused("{\"camera\": {\"position\": [1e39, 2, 3], \"target\": [0, 0, 0]}}",
                         "must hold 3 finite numbers");
  expect_options_refused("{\"camera\": {\"position\": [1, 2, 3]}}",
                         "needs both \"position\" and \"target\"");
  expect_options_refused("{\"camera\": {\"position\": [1, 2, 3], \"target\": [1, 2, 3]}}",
                         "\"target\" must differ from its \"position\"");
  expect_options_refused(
      "{\"camera\": {\"position\": [0, 0, 0], \"target\": [0, 1, 0], \"up\": [0, 2, 0]}}",
      "\"up\" must be non-zero and not along the view direction");
  expect_options_refused(
      "{\"camera\": {\"position\": [0, 0, 0], \"target\": [0, 0, 1], \"up\": [0, 0, 0]}}",
      "\"up\" must be non-zero");
  expect_options_refused(
      "{\"camera\": {\"position\": [0, 0, 0], \"target\": [0, 0, 1], \"fov\": 180}}",
      "\"fov\" must be a number of degrees in (0, 180)");
  expect_options_refused(
      "{\"camera\": {\"position\": [0, 0, 0], \"target\": [0, 0, 1], \"fov\": \"wide\"}}",
      "\"fov\" must be");
  expect_options_refused(
      "{\"camera\": {\"position\": [0, 0, 0], \"target\": [0, 0, 1], \"zoom\": 2}}",
      "unknown key \"camera\" \"zoom\"");
  expect_options_refused("{\"env_color\": [1, 1, 1]}", "needs \"environment\": \"constant\"");
  expect_options_refused("{\"environment\": \"constant\", \"env_color\": [1, -1, 1]}",
                         "\"env_color\" must be >= 0");
  expect_options_refused("{\"environment\": \"map\"}", "\"environment\" must be");
  expect_options_refused("{\"lens\": 1}", "unknown key \"lens\"");
  expect_options_refused("[1]", "not a JSON object");

  /* Entries, as the worker checks them on UNIT_ASSIGN. */
  ASSERT_OK(cv__entry_check("scene.glb", &err));
  ASSERT_OK(cv__entry_check("cornell-box.builtin", &err));
  ASSERT_OK(cv__entry_check("scene.tar/kitchen/kitchen.gltf", &err));
  static const char *const bad[] = {"scene.tar/../../x.obj", "a/b.obj", ".x.obj",
                                    "scene.tar/a//b.obj", ""};
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    cv_error_clear(&err);
    if (cv__entry_check(bad[i], &err) != CV_EINVAL) CV_FAIL("entry '%s' accepted", bad[i]);
  }
}

int main(void) {
  if (sodium_init() < 0) CV_FAIL("sodium_init failed");
  char tmp[PATH_MAX], scenes[PATH_MAX];
  cv_test_make_tmpdir(tmp, sizeof tmp, "test_scene_upload");
  cv_test_pathf(scenes, sizeof scenes, "%s/scenes", tmp);
  cv_scene_upload_result glb, obj, gltf;
  test_glb(scenes, &glb);
  test_tar_folders(scenes, &obj, &gltf);
  test_refusals(scenes);
  test_worker_archive(tmp, &obj);
  test_worker_broken(tmp);
  test_options();
  cv_test_remove_tree(tmp);
  printf("test_scene_upload: all passed\n");
  return 0;
}
