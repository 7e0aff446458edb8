/* test_tar.c: the strict tar reader and extractor (proto/cv_tar.h).
 *
 * Good archives are the fixtures in tests/data/tar, written by Debian's GNU
 * tar (make_fixtures.sh): GNU format with a long name, pax (--format=posix)
 * and "./" paths. Bad archives are built here header by header, so each
 * holds exactly the one fault it tests. */
#include "cv_tar.h"
#include "cv_render.h"
#include "cv_test.h"
#include "test_util.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

/* ---- writing archives ---- */

typedef struct tarw {
  unsigned char *d;
  size_t len, cap;
} tarw;

static size_t tw_blocks(tarw *t, size_t n) {
  size_t bytes = (n + 511) / 512 * 512, at = t->len;
  if (t->len + bytes > t->cap) {
    t->cap = (t->len + bytes) * 2;
    t->d = realloc(t->d, t->cap);
    ASSERT_TRUE(t->d != NULL);
  }
  memset(t->d + at, 0, bytes);
  t->len += bytes;
  return at;
}

static void octal(unsigned char *f, size_t n, unsigned long long v) {
  char buf[32];
  snprintf(buf, sizeof buf, "%0*llo", (int)(n - 1), v);
  memcpy(f, buf, n - 1);
  f[n - 1] = '\0';
}

static void checksum(unsigned char *h) {
  memset(h + 148, ' ', 8);
  unsigned sum = 0;
  for (int i = 0; i < 512; i++) sum += h[i];
  char buf[8];
  snprintf(buf, sizeof buf, "%06o", sum);
  memcpy(h + 148, buf, 7);
  h[155] = ' ';
}

/* A ustar header (name up to 100 bytes); returns its offset. */
static size_t tw_header(tarw *t, const char *name, char type, size_t size, const char *link) {
  size_t at = tw_blocks(t, 512);
  unsigned char *h = t->d + at;
  memcpy(h, name, strlen(name) < 100 ? strlen(name) : 100);
  octal(h + 100, 8, type == '5' ? 0755 : 0644);
  octal(h + 108, 8, 0);
  octal(h + 116, 8, 0);
  octal(h + 124, 12, size);
  octal(h + 136, 12, 1700000000);
  h[156] = (unsigned char)type;
  if (link) memcpy(h + 157, link, strlen(link));
  memcpy(h + 257,
         "ustar\0"
         "00",
         8);
  checksum(h);
  return at;
}

static void tw_data(tarw *t, const void *p, size_t n) {
  size_t at = tw_blocks(t, n);
  memcpy(t->d + at, p, n);
}

static void tw_file(tarw *t, const char *name, const char *text) {
  tw_header(t, name, '0', strlen(text), NULL);
  if (text[0]) tw_data(t, text, strlen(text));
}

static void tw_dir(tarw *t, const char *name) { tw_header(t, name, '5', 0, NULL); }

/* A pax header of type 'x' or 'g' holding records[0..n) as given. */
static void tw_pax_raw(tarw *t, char type, const char *records, size_t n) {
  tw_header(t, "PaxHeaders/x", type, n, NULL);
  tw_data(t, records, n);
}

/* One pax record "LEN key=value\n" (the length counts itself). */
static size_t pax_record(char *out, const char *key, const char *val, size_t vlen) {
  size_t body = 1 + strlen(key) + 1 + vlen + 1, len = body + 1;
  while (snprintf(NULL, 0, "%zu", len) + body != len) len++;
  int k = sprintf(out, "%zu %s=", len, key);
  memcpy(out + k, val, vlen);
  out[k + vlen] = '\n';
  return len;
}

static void tw_pax(tarw *t, const char *key, const char *val) {
  char rec[2048];
  size_t n = pax_record(rec, key, val, strlen(val));
  tw_pax_raw(t, 'x', rec, n);
}

static void tw_end(tarw *t) { tw_blocks(t, 1024); }

static void tw_free(tarw *t) {
  free(t->d);
  memset(t, 0, sizeof *t);
}

/* ---- checks ---- */

/* The archive is refused with code, and the message holds fragment. */
static void expect_refused(const tarw *t, const cv_tar_limits *lim, int code,
                           const char *fragment) {
  cv_error err;
  cv_error_clear(&err);
  int rc = cv_tar_check(t->d, t->len, lim, &err);
  if (rc != code || !strstr(err.message, fragment))
    CV_FAIL("expected %d with '%s', got %d: '%s'", code, fragment, rc, err.message);
  ASSERT_EQ(err.code, code);
}

static void load_fixture(const char *name, tarw *t) {
  char path[PATH_MAX];
  cv_test_data_path(path, sizeof path, "tar/%s", name);
  t->d = cv_test_read_file(path, &t->len);
  t->cap = t->len;
}

static void same_file(const char *path, const char *want_path) {
  size_t n, m;
  unsigned char *a = cv_test_read_file(path, &n), *b = cv_test_read_file(want_path, &m);
  if (n != m || memcmp(a, b, n) != 0) CV_FAIL("%s differs from %s", path, want_path);
  free(a);
  free(b);
}

/* 1 if dir holds no entries. */
static int folder_empty(const char *dir) {
  char cmd[PATH_MAX + 64];
  cv_test_pathf(cmd, sizeof cmd, "test -z \"$(ls -A '%s')\"", dir);
  return system(cmd) == 0;
}

static void private_mode(const char *path, mode_t want) {
  struct stat st;
  ASSERT_EQ(lstat(path, &st), 0);
  if ((st.st_mode & 0777) & ~want)
    CV_FAIL("%s has mode %o, wider than %o", path, st.st_mode & 0777, want);
}

/* ---- good archives, as GNU tar writes them ---- */

static void test_gnu_obj_folder(const char *tmp) {
  tarw t = {0};
  load_fixture("obj_gnu.tar", &t);
  static const char *const want[] = {
      "box", "box/box.ecs", "box/box.obj", "box/textures",
      "box/textures/"
      "a-texture-name-long-enough-that-its-path-does-not-fit-the-hundred-bytes-of-a-ustar-name-"
      "field.png"};
  cv_tar_reader r;
  cv_tar_member m;
  cv_error err;
  cv_error_clear(&err);
  cv_tar_reader_init(&r, t.d, t.len, NULL);
  size_t n = 0, end_marker = 0;
  int rc;
  while ((rc = cv_tar_next(&r, &m, &err)) == 1) {
    ASSERT_TRUE(n < 5);
    if (strcmp(m.path, want[n]) != 0)
      CV_FAIL("member %zu is '%s', expected '%s'", n, m.path, want[n]);
    ASSERT_EQ(m.index, n + 1);
    ASSERT_EQ(m.kind, (n == 0 || n == 3) ? CV_TAR_DIR : CV_TAR_FILE);
    n++;
    end_marker = r.at;
  }
  ASSERT_EQ(rc, 0);
  ASSERT_EQ(n, 5);
  ASSERT_EQ(r.bytes, 80 + 161 + 75);

  /* Every cut before the end-of-archive block is refused, cleanly. */
  for (size_t cut = 0; cut < end_marker + 512; cut += (cut < 2048 ? 1 : 97)) {
    cv_error e;
    cv_error_clear(&e);
    if (cv_tar_check(t.d, cut, NULL, &e) >= 0) CV_FAIL("archive cut at %zu accepted", cut);
    ASSERT_TRUE(e.message[0] != '\0');
  }

  char entry[CV_TAR_PATH_MAX + 1];
  ASSERT_OK(cv_tar_scene_entry(t.d, t.len, NULL, entry, sizeof entry, &err));
  ASSERT_TRUE(strcmp(entry, "box/box.obj") == 0);

  char dir[PATH_MAX], path[PATH_MAX], src[PATH_MAX];
  cv_test_pathf(dir, sizeof dir, "%s/obj", tmp);
  ASSERT_EQ(mkdir(dir, 0700), 0);
  ASSERT_OK(cv_tar_extract(t.d, t.len, dir, NULL, &err));
  cv_test_pathf(path, sizeof path, "%s/box/box.obj", dir);
  same_file(path, cv_test_data_path(src, sizeof src, "obj/valid/ecs/box.obj"));
  private_mode(path, 0600);
  cv_test_pathf(path, sizeof path, "%s/box/box.ecs", dir);
  same_file(path, cv_test_data_path(src, sizeof src, "obj/valid/ecs/box.ecs"));
  cv_test_pathf(path, sizeof path, "%s/%s", dir, want[4]);
  same_file(path, cv_test_data_path(src, sizeof src, "obj/valid/tex/checker.png"));
  cv_test_pathf(path, sizeof path, "%s/box/textures", dir);
  private_mode(path, 0700);

  /* The extracted folder is a scene: the quad, lit by the .ecs light. */
  cv_test_pathf(path, sizeof path, "%s/box/box.obj", dir);
  cv_scene *s = cv_test_load_scene(path, NULL);
  cv_scene_info info;
  cv_scene_get_info(s, &info);
  ASSERT_EQ(info.triangles, 2);
  ASSERT_EQ(info.punctual_lights, 1);
  cv_scene_free(s);

  /* Extracting again over it refuses the first file that exists. */
  cv_error_clear(&err);
  ASSERT_EQ(cv_tar_extract(t.d, t.len, dir, NULL, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "tar member 2 'box/box.ecs': exists already") != NULL);
  tw_free(&t);
}

static void test_pax_gltf_folder(const char *tmp) {
  tarw t = {0};
  load_fixture("gltf_posix.tar", &t);
  cv_error err;
  cv_error_clear(&err);
  char entry[CV_TAR_PATH_MAX + 1];
  ASSERT_OK(cv_tar_scene_entry(t.d, t.len, NULL, entry, sizeof entry, &err));
  ASSERT_TRUE(strcmp(entry, "tri/tri.gltf") == 0);
  char dir[PATH_MAX], path[PATH_MAX];
  cv_test_pathf(dir, sizeof dir, "%s/gltf", tmp);
  ASSERT_EQ(mkdir(dir, 0700), 0);
  ASSERT_OK(cv_tar_extract(t.d, t.len, dir, NULL, &err));
  cv_test_pathf(path, sizeof path, "%s/tri/tri.gltf", dir);
  cv_scene *s = cv_test_load_scene(path, NULL);
  cv_scene_info info;
  cv_scene_get_info(s, &info);
  ASSERT_EQ(info.triangles, 1);
  cv_scene_free(s);
  /* Nothing but the archive's own files (no PaxHeaders). */
  char cmd[3 * PATH_MAX];
  cv_test_pathf(
      cmd, sizeof cmd,
      "test \"$(ls -A '%s')\" = tri && test \"$(ls -A '%s/tri' | tr '\\n' ' ')\" = 'tri.bin "
      "tri.gltf '",
      dir, dir);
  ASSERT_EQ(system(cmd), 0);
  tw_free(&t);
}

static void test_dot_paths(void) {
  tarw t = {0};
  load_fixture("gltf_missing_bin.tar", &t);
  cv_tar_reader r;
  cv_tar_member m;
  cv_error err;
  cv_error_clear(&err);
  cv_tar_reader_init(&r, t.d, t.len, NULL);
  /* "./" itself is member 1 and is skipped; "./tri/" is "tri". */
  ASSERT_EQ(cv_tar_next(&r, &m, &err), 1);
  ASSERT_TRUE(strcmp(m.path, "tri") == 0 && m.kind == CV_TAR_DIR && m.index == 2);
  ASSERT_EQ(cv_tar_next(&r, &m, &err), 1);
  ASSERT_TRUE(strcmp(m.path, "tri/tri.gltf") == 0 && m.index == 3 && m.depth == 2);
  ASSERT_EQ(cv_tar_next(&r, &m, &err), 0);
  ASSERT_EQ(cv_tar_next(&r, &m, &err), 0);
  tw_free(&t);
}

/* ---- refusals ---- */

static void test_bad_paths(void) {
  static const struct {
    const char *path, *why;
  } cases[] = {
      {"../etc/passwd", "tar member 1 '../etc/passwd': path climbs out of the archive ('..')"},
      {"/etc/passwd", "tar member 1 '/etc/passwd': absolute path"},
      {"a/../../x", "tar member 1 'a/../../x': path climbs out of the archive ('..')"},
      {"a/..", "climbs out"},
      {"a//b", "empty path component"},
      {"a\\b", "backslash"},
      {"a/./b", "'.' component inside the path"},
      {"a\nb", "control byte"},
      {"x/", "empty path component"}, /* a file named like a folder */
  };
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
    tarw t = {0};
    tw_file(&t, cases[i].path, "x");
    tw_end(&t);
    expect_refused(&t, NULL, CV_EPARSE, cases[i].why);
    tw_free(&t);
  }
  /* The member number counts from 1 over what `tar tf` lists. */
  tarw t = {0};
  tw_dir(&t, "ok/");
  tw_file(&t, "ok/a.obj", "v 0 0 0\n");
  tw_file(&t, "ok/../../evil", "x");
  tw_end(&t);
  expect_refused(&t, NULL, CV_EPARSE, "tar member 3 'ok/../../evil': path climbs out");
  cv_error err;
  cv_error_clear(&err);
  ASSERT_EQ(cv_tar_check(t.d, t.len, NULL, &err), CV_EPARSE);
  ASSERT_EQ(err.offset, 1536); /* its header, after a folder and a file of one block */
  tw_free(&t);

  /* A pax path is checked the same way, NUL included. */
  tw_pax(&t, "path", "../../pax-escape");
  tw_file(&t, "harmless", "x");
  tw_end(&t);
  expect_refused(&t, NULL, CV_EPARSE, "'../../pax-escape': path climbs out");
  tw_free(&t);
  char rec[64];
  size_t n = pax_record(rec, "path", "a\0b", 3);
  tw_pax_raw(&t, 'x', rec, n);
  tw_file(&t, "harmless", "x");
  tw_end(&t);
  expect_refused(&t, NULL, CV_EPARSE, "NUL byte in its pax path");
  tw_free(&t);

  /* Length and depth. */
  char longp[400];
  memset(longp, 'a', sizeof longp - 1);
  longp[sizeof longp - 1] = '\0';
  tw_pax(&t, "path", longp);
  tw_file(&t, "harmless", "x");
  tw_end(&t);
  expect_refused(&t, NULL, CV_EPARSE, "path longer than 245 bytes");
  tw_free(&t);
  tw_file(&t, "a/b/c/d", "x");
  tw_end(&t);
  cv_tar_limits lim = {0};
  lim.max_depth = 3;
  expect_refused(&t, &lim, CV_EPARSE, "path deeper than 3 components");
  lim.max_depth = 4;
  cv_error_clear(&err);
  ASSERT_OK(cv_tar_check(t.d, t.len, &lim, &err));
  tw_free(&t);
}

static void test_bad_types(void) {
  static const struct {
    char type;
    const char *why;
  } cases[] = {
      {'2', "tar member 1 'link': a symbolic link (links are not accepted)"},
      {'1', "tar member 1 'link': a hard link (links are not accepted)"},
      {'3', "a character device"},
      {'4', "a block device"},
      {'6', "a FIFO"},
      {'S', "sparse"},
      {'Z', "an unknown member type"},
  };
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
    tarw t = {0};
    tw_header(&t, "link", cases[i].type, 0, "/etc/passwd");
    tw_end(&t);
    expect_refused(&t, NULL, CV_EUNSUPPORTED, cases[i].why);
    tw_free(&t);
  }
  tarw t = {0};
  tw_pax(&t, "GNU.sparse.map", "0,10");
  tw_file(&t, "a", "x");
  tw_end(&t);
  expect_refused(&t, NULL, CV_EUNSUPPORTED, "sparse file");
  tw_free(&t);
  char rec[64];
  size_t n = pax_record(rec, "path", "everything", 10);
  tw_pax_raw(&t, 'g', rec, n);
  tw_file(&t, "a", "x");
  tw_end(&t);
  expect_refused(&t, NULL, CV_EUNSUPPORTED, "global pax header sets 'path'");
  tw_free(&t);
  /* A V7 header (no ustar magic). */
  size_t at = tw_header(&t, "a", '0', 0, NULL);
  memset(t.d + at + 257, 0, 8);
  checksum(t.d + at);
  tw_end(&t);
  expect_refused(&t, NULL, CV_EUNSUPPORTED, "not a ustar, pax or GNU tar header");
  tw_free(&t);
}

static void test_bad_structure(void) {
  tarw t = {0};
  /* A size that runs past the end. */
  tw_header(&t, "big.bin", '0', 5000, NULL);
  tw_data(&t, "x", 1);
  expect_refused(&t, NULL, CV_EPARSE, "tar member 1 'big.bin': its 5000 bytes run past the end");
  tw_free(&t);

  /* A damaged header. */
  size_t at = tw_header(&t, "a.obj", '0', 1, NULL);
  tw_data(&t, "x", 1);
  tw_end(&t);
  t.d[at + 3] ^= 1;
  expect_refused(&t, NULL, CV_EPARSE, "tar member 1 (header at byte 0): bad header checksum");
  t.d[at + 3] ^= 1;
  cv_error err;
  cv_error_clear(&err);
  ASSERT_OK(cv_tar_check(t.d, t.len, NULL, &err));
  /* Not the archive's own end: missing, or followed by more. */
  tarw cut = {t.d, t.len - 1024, t.cap};
  expect_refused(&cut, NULL, CV_EPARSE, "without its end-of-archive blocks");
  t.d[t.len - 1] = 1;
  expect_refused(&t, NULL, CV_EPARSE, "data after the end-of-archive block");
  tw_free(&t);

  /* Not a tar at all. */
  tw_blocks(&t, 1024);
  memcpy(t.d, "glTF", 4);
  expect_refused(&t, NULL, CV_EPARSE, "bad header checksum");
  tw_free(&t);

  /* A folder with data, an extension header with nothing after it. */
  tw_header(&t, "dir/", '5', 1, NULL);
  tw_data(&t, "x", 1);
  tw_end(&t);
  expect_refused(&t, NULL, CV_EPARSE, "a folder with 1 bytes");
  tw_free(&t);
  tw_pax(&t, "path", "a");
  tw_end(&t);
  expect_refused(&t, NULL, CV_EPARSE, "an extended header with no member after it");
  tw_free(&t);
}

static void test_limits(void) {
  /* The default member limit, 10000. */
  tarw t = {0};
  char name[32];
  for (int i = 0; i < 10001; i++) {
    snprintf(name, sizeof name, "f%05d", i);
    tw_header(&t, name, '0', 0, NULL);
  }
  tw_end(&t);
  expect_refused(&t, NULL, CV_ELIMIT, "tar member 10001 'f10000': more than 10000 members");
  cv_tar_limits lim = {0};
  lim.max_members = 10001;
  cv_error err;
  cv_error_clear(&err);
  ASSERT_OK(cv_tar_check(t.d, t.len, &lim, &err));
  tw_free(&t);

  /* The caller's byte limit, over the sum of the files. */
  char sixty[61];
  memset(sixty, 'v', 60);
  sixty[60] = '\0';
  tw_file(&t, "a.obj", sixty);
  tw_file(&t, "b.bin", sixty);
  tw_end(&t);
  lim.max_members = 0;
  lim.max_bytes = 100;
  expect_refused(&t, &lim, CV_ELIMIT,
                 "tar member 2 'b.bin': the files come to more than 100 bytes");
  lim.max_bytes = 120;
  cv_error_clear(&err);
  ASSERT_OK(cv_tar_check(t.d, t.len, &lim, &err));
  tw_free(&t);
}

/* ---- the scene file ---- */

static void expect_entry(const tarw *t, int code, const char *want) {
  cv_error err;
  cv_error_clear(&err);
  char entry[CV_TAR_PATH_MAX + 1];
  int rc = cv_tar_scene_entry(t->d, t->len, NULL, entry, sizeof entry, &err);
  if (rc != code) CV_FAIL("scene entry: %d (%s), expected %d", rc, err.message, code);
  const char *got = rc ? err.message : entry;
  if (rc ? !strstr(got, want) : strcmp(got, want) != 0)
    CV_FAIL("scene entry: got '%s', expected '%s'", got, want);
}

static void test_scene_entry(void) {
  tarw t = {0};
  tw_file(&t, "a.obj", "");
  tw_file(&t, "b.gltf", "");
  tw_file(&t, "textures/c.png", "");
  tw_end(&t);
  expect_entry(&t, CV_EINVAL, "the archive has several scene files at the top: a.obj, b.gltf");
  tw_free(&t);

  tw_file(&t, "readme.txt", "");
  tw_file(&t, "tex/a.png", "");
  tw_end(&t);
  expect_entry(&t, CV_ENOTFOUND, "the archive has no scene file (.gltf, .glb or .obj)");
  tw_free(&t);

  /* The shallowest wins; hidden companions and folders named like scenes
   * do not count; the suffix is case-blind. */
  tw_file(&t, "kitchen/parts/handle.obj", "");
  tw_dir(&t, "fake.gltf/");
  tw_file(&t, "kitchen/._Kitchen.GLTF", "");
  tw_file(&t, "kitchen/Kitchen.GLTF", "");
  tw_file(&t, ".hidden/x.obj", "");
  tw_end(&t);
  expect_entry(&t, 0, "kitchen/Kitchen.GLTF");
  tw_free(&t);

  tw_file(&t, "k/a.glb", "");
  tw_file(&t, "k/b.obj", "");
  tw_end(&t);
  expect_entry(&t, CV_EINVAL, "several scene files at its shallowest level: k/a.glb, k/b.obj");
  tw_free(&t);

  /* A refused archive is refused here too. */
  tw_file(&t, "a.obj", "");
  tw_header(&t, "l.obj", '2', 0, "/etc/passwd");
  tw_end(&t);
  expect_entry(&t, CV_EUNSUPPORTED, "tar member 2 'l.obj': a symbolic link");
  tw_free(&t);
}

static void test_entry_parse(void) {
  static const char *const good_single[] = {"scene.glb", "cornell-box.builtin", "a b.obj"};
  cv_error err;
  for (size_t i = 0; i < sizeof good_single / sizeof good_single[0]; i++) {
    const char *inner = "x";
    cv_error_clear(&err);
    ASSERT_OK(cv_tar_entry_parse(good_single[i], &inner, &err));
    ASSERT_TRUE(inner == NULL);
  }
  const char *inner = NULL;
  ASSERT_OK(cv_tar_entry_parse("scene.tar/kitchen/kitchen.gltf", &inner, &err));
  ASSERT_TRUE(inner && strcmp(inner, "kitchen/kitchen.gltf") == 0);
  ASSERT_OK(cv_tar_entry_parse("scene.tar/box.obj", &inner, &err));
  ASSERT_TRUE(inner && strcmp(inner, "box.obj") == 0);
  static const char *const bad[] = {
      "",
      ".hidden.obj",
      "scene.tar/",
      "scene.tar/../x.obj",
      "scene.tar/a/../../x.obj",
      "scene.tar//a.obj",
      "scene.tar/./a.obj",
      "scene.tar/a/",
      "other.tar/a.obj",
      "a/b.obj",
      "/etc/passwd",
      "scene.tar/a\\b.obj",
      "scene.tar/a\tb.obj",
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    cv_error_clear(&err);
    if (cv_tar_entry_parse(bad[i], &inner, &err) != CV_EINVAL)
      CV_FAIL("entry '%s' accepted", bad[i]);
    ASSERT_TRUE(err.message[0] != '\0');
  }
  char longp[300] = CV_TAR_SCENE_PREFIX;
  memset(longp + 10, 'a', 246);
  longp[256] = '\0';
  ASSERT_EQ(cv_tar_entry_parse(longp, &inner, NULL), CV_EINVAL);
  longp[255] = '\0';
  ASSERT_OK(cv_tar_entry_parse(longp, &inner, NULL));
}

/* ---- extraction stays inside its folder ---- */

static void test_extract_confined(const char *tmp) {
  char dir[PATH_MAX], outside[PATH_MAX], path[PATH_MAX];
  cv_test_pathf(dir, sizeof dir, "%s/target", tmp);
  cv_test_pathf(outside, sizeof outside, "%s/outside", tmp);
  ASSERT_EQ(mkdir(dir, 0700), 0);
  ASSERT_EQ(mkdir(outside, 0700), 0);
  /* Links planted in the target folder before extraction. */
  cv_test_pathf(path, sizeof path, "%s/evil", dir);
  ASSERT_EQ(symlink(outside, path), 0);
  cv_test_pathf(path, sizeof path, "%s/dangling.obj", dir);
  char dangling[PATH_MAX + 16];
  cv_test_pathf(dangling, sizeof dangling, "%s/created.obj", outside);
  ASSERT_EQ(symlink(dangling, path), 0);

  cv_error err;
  tarw t = {0};
  tw_file(&t, "evil/passwd", "root::0:0::/:/bin/sh\n");
  tw_end(&t);
  cv_error_clear(&err);
  ASSERT_EQ(cv_tar_extract(t.d, t.len, dir, NULL, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message,
                     "tar member 1 'evil/passwd': 'evil' is a symbolic link in the "
                     "target folder (not followed)") != NULL);
  tw_free(&t);
  tw_dir(&t, "evil/");
  tw_end(&t);
  cv_error_clear(&err);
  ASSERT_EQ(cv_tar_extract(t.d, t.len, dir, NULL, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "symbolic link") != NULL);
  tw_free(&t);
  tw_file(&t, "dangling.obj", "v 0 0 0\n");
  tw_end(&t);
  cv_error_clear(&err);
  ASSERT_EQ(cv_tar_extract(t.d, t.len, dir, NULL, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "exists already") != NULL);
  tw_free(&t);
  ASSERT_TRUE(folder_empty(outside));

  /* A path given twice, a file used as a folder. */
  char sub[PATH_MAX];
  cv_test_pathf(sub, sizeof sub, "%s/twice", tmp);
  ASSERT_EQ(mkdir(sub, 0700), 0);
  tw_file(&t, "a.obj", "v 0 0 0\n");
  tw_file(&t, "a.obj", "v 1 1 1\n");
  tw_end(&t);
  cv_error_clear(&err);
  ASSERT_EQ(cv_tar_extract(t.d, t.len, sub, NULL, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "tar member 2 'a.obj': exists already") != NULL);
  tw_free(&t);
  cv_test_pathf(sub, sizeof sub, "%s/fileasdir", tmp);
  ASSERT_EQ(mkdir(sub, 0700), 0);
  tw_file(&t, "a", "x");
  tw_file(&t, "a/b", "x");
  tw_end(&t);
  cv_error_clear(&err);
  ASSERT_EQ(cv_tar_extract(t.d, t.len, sub, NULL, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "tar member 2 'a/b': 'a' is a file, not a folder") != NULL);
  tw_free(&t);

  /* A bad member anywhere writes nothing at all. */
  cv_test_pathf(sub, sizeof sub, "%s/nothing", tmp);
  ASSERT_EQ(mkdir(sub, 0700), 0);
  tw_dir(&t, "scene/");
  tw_file(&t, "scene/a.obj", "v 0 0 0\n");
  tw_file(&t, "../escape", "x");
  tw_end(&t);
  cv_error_clear(&err);
  ASSERT_EQ(cv_tar_extract(t.d, t.len, sub, NULL, &err), CV_EPARSE);
  ASSERT_TRUE(folder_empty(sub));
  cv_test_pathf(path, sizeof path, "%s/escape", tmp);
  ASSERT_TRUE(access(path, F_OK) != 0);
  tw_free(&t);

  /* Removing a tree removes links, never what they point to. */
  cv_test_pathf(path, sizeof path, "%s/keep", outside);
  cv_test_write_file(path, "k", 1);
  cv_error_clear(&err);
  ASSERT_OK(cv_tar_remove_tree(dir, &err));
  ASSERT_TRUE(access(dir, F_OK) != 0);
  ASSERT_TRUE(access(path, F_OK) == 0);
  ASSERT_OK(cv_tar_remove_tree(dir, &err)); /* gone already: fine */
}

int main(void) {
  char tmp[PATH_MAX];
  cv_test_make_tmpdir(tmp, sizeof tmp, "test_tar");
  test_gnu_obj_folder(tmp);
  test_pax_gltf_folder(tmp);
  test_dot_paths();
  test_bad_paths();
  test_bad_types();
  test_bad_structure();
  test_limits();
  test_scene_entry();
  test_entry_parse();
  test_extract_confined(tmp);
  cv_test_remove_tree(tmp);
  printf("test_tar: all passed\n");
  return 0;
}
