/* test_util.c: the shared test helpers declared in test_util.h. */
#include "test_util.h"

#include "cv_test.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void cv_test_write_file(const char *path, const void *data, size_t n) {
  FILE *f = fopen(path, "wb");
  if (!f) CV_FAIL("cannot create %s", path);
  if (fwrite(data, 1, n, f) != n) CV_FAIL("cannot write %zu bytes to %s", n, path);
  if (fclose(f) != 0) CV_FAIL("cannot close %s", path);
}

unsigned char *cv_test_read_file(const char *path, size_t *n) {
  FILE *f = fopen(path, "rb");
  if (!f) CV_FAIL("cannot open %s", path);
  ASSERT_EQ(fseek(f, 0, SEEK_END), 0);
  long size = ftell(f);
  if (size < 0) CV_FAIL("cannot tell the size of %s", path);
  ASSERT_EQ(fseek(f, 0, SEEK_SET), 0);
  unsigned char *buf = malloc((size_t)size + 1);
  ASSERT_TRUE(buf != NULL);
  if (fread(buf, 1, (size_t)size, f) != (size_t)size) CV_FAIL("cannot read %s", path);
  fclose(f);
  buf[size] = 0;
  *n = (size_t)size;
  return buf;
}

int cv_test_file_exists(const char *path) {
  FILE *f = fopen(path, "rb");
  if (!f) return 0;
  fclose(f);
  return 1;
}

void cv_test_make_tmpdir(char *out, size_t size, const char *prefix) {
  const char *base = getenv("TMPDIR");
  int k = snprintf(out, size, "%s/%s_XXXXXX", base && base[0] ? base : "/tmp", prefix);
  if (k < 0 || (size_t)k >= size) CV_FAIL("temporary directory path too long");
  if (!mkdtemp(out)) CV_FAIL("cannot create the temporary directory %s", out);
}

void cv_test_remove_tree(const char *dir) {
  char cmd[1200];
  if (strchr(dir, '\'')) CV_FAIL("cannot quote %s for rm", dir);
  int k = snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  if (k < 0 || (size_t)k >= sizeof cmd) CV_FAIL("path too long to remove: %s", dir);
  ASSERT_EQ(system(cmd), 0);
}

const char *cv_test_data_path(char *out, size_t size, const char *fmt, ...) {
  const char *data = getenv("CV_TEST_DATA");
  int k = snprintf(out, size, "%s/", data ? data : "tests/data");
  if (k < 0 || (size_t)k >= size) CV_FAIL("test data path too long");
  va_list ap;
  va_start(ap, fmt);
  int m = vsnprintf(out + k, size - (size_t)k, fmt, ap);
  va_end(ap);
  if (m < 0 || (size_t)m >= size - (size_t)k) CV_FAIL("test data path too long: %s...", out);
  return out;
}

const char *cv_test_scene_path(char *out, size_t size, const char *rel) {
  const char *scenes = getenv("CV_SCENES");
  if (!scenes || !scenes[0]) CV_FAIL("CV_SCENES is not set (tests/meson.build sets it)");
  int k = snprintf(out, size, "%s/%s", scenes, rel);
  if (k < 0 || (size_t)k >= size) CV_FAIL("scene path too long: %s/%s", scenes, rel);
  if (!cv_test_file_exists(out)) CV_FAIL("scene file not found: %s", out);
  return out;
}

cv_scene *cv_test_load_raw(cv_test_loader load, const char *path) {
  cv_scene *s = cv__scene_new(path);
  ASSERT_TRUE(s != NULL);
  cv_error err;
  cv_error_clear(&err);
  int rc = load(s, path, &err);
  if (rc) {
    char msg[1024];
    CV_FAIL("loading %s failed (%d): %s", path, rc, cv_error_format(&err, msg, sizeof msg));
  }
  return s;
}

cv_scene *cv_test_load_scene(const char *path, const cv_scene_options *opt) {
  cv_scene *s = NULL;
  cv_error err;
  cv_error_clear(&err);
  int rc = cv_scene_load(path, opt, &s, &err);
  if (rc) {
    char msg[1024];
    CV_FAIL("cannot load %s (%d): %s", path, rc, cv_error_format(&err, msg, sizeof msg));
  }
  ASSERT_TRUE(s != NULL);
  return s;
}

void cv_test_expect_error(const char *what, int rc, const cv_error *err, int code,
                          const char *names, const char *fragment, char *msg, size_t msg_size) {
  char buf[1024];
  cv_error_format(err, buf, sizeof buf);
  if (msg && msg_size) snprintf(msg, msg_size, "%s", buf);
  if (rc >= 0) CV_FAIL("%s: succeeded (%d), expected an error", what, rc);
  if (err->code != rc)
    CV_FAIL("%s: returned %d but the error says %d: %s", what, rc, err->code, buf);
  if (code && rc != code) CV_FAIL("%s: code %d, expected %d: %s", what, rc, code, buf);
  if (!err->message[0]) CV_FAIL("%s: empty error message", what);
  if (names && !strstr(buf, names)) CV_FAIL("%s: error does not name %s: %s", what, names, buf);
  if (fragment && !strstr(err->message, fragment))
    CV_FAIL("%s: message lacks '%s': %s", what, fragment, buf);
}

const char *cv_test_pathf(char *out, size_t size, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  int n = vsnprintf(out, size, fmt, ap);
  va_end(ap);
  if (n < 0 || (size_t)n >= size) CV_FAIL("path too long: %s...", out);
  return out;
}

double cv_test_uniform(uint64_t *state) {
  uint64_t z = (*state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  return (double)(z >> 11) * 0x1p-53;
}
