/* test_tar_write.c: the scene folder's tar as `converge submit` uploads it
 * (cli/tar_write.h): read back with the strict reader (proto/cv_tar.h),
 * identical bytes for the same folder, listed and extracted by the
 * system's tar when there is one, and refusals (symbolic links, FIFOs,
 * paths ustar or the server cannot hold, files changing under it). */
#include "cv_tar.h"
#include "cv_test.h"
#include "test_util.h"
#include "tar_write.h"

#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static char root[64];

/* dir/rel with n bytes of data, its folders made as needed. */
static void put(const char *dir, const char *rel, const void *data, size_t n) {
  char path[1024];
  cv_test_pathf(path, sizeof path, "%s/%s", dir, rel);
  for (char *s = path + strlen(dir) + 1; (s = strchr(s, '/')); s++) {
    *s = '\0';
    if (mkdir(path, 0755) != 0 && errno != EEXIST) CV_FAIL("mkdir %s: %s", path, strerror(errno));
    *s = '/';
  }
  FILE *f = fopen(path, "wb");
  if (!f) CV_FAIL("cannot create %s: %s", path, strerror(errno));
  ASSERT_EQ(fwrite(data, 1, n, f), n);
  ASSERT_EQ(fclose(f), 0);
}

typedef struct expect {
  char path[300];
  unsigned char *data;
  size_t size;
} expect;

static int by_path(const void *a, const void *b) {
  return strcmp(((const expect *)a)->path, ((const expect *)b)->path);
}

static int contains(const char *text, const char *needle) {
  return text && needle && strstr(text, needle) != NULL;
}

static char *slurp(const char *path, size_t *len) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  size_t cap = 4096, n = 0;
  char *buf = malloc(cap + 1);
  size_t k;
  while (buf && (k = fread(buf + n, 1, cap - n, f)) > 0) {
    n += k;
    if (n == cap) buf = realloc(buf, (cap *= 2) + 1);
  }
  fclose(f);
  if (buf) buf[n] = '\0';
  if (len) *len = n;
  return buf;
}

static int tar_on_path(void) { return system("command -v tar >/dev/null 2>&1") == 0; }

/* The archive of dir, whole and streamed in small odd pieces: the same. */
static unsigned char *archive(const char *dir, size_t *len) {
  unsigned char *data;
  cv_error err = {0};
  if (cv_tar_write_folder(dir, &data, len, &err)) CV_FAIL("cv_tar_write_folder: %s", err.message);
  cv_tar_writer *w;
  ASSERT_OK(cv_tar_writer_open(dir, &w, &err));
  ASSERT_EQ(cv_tar_writer_size(w), *len);
  unsigned char *piecewise = malloc(*len + 1);
  size_t at = 0, step = 1;
  for (;;) {
    long long k = cv_tar_writer_read(w, piecewise + at, step, &err);
    if (k < 0) CV_FAIL("cv_tar_writer_read: %s", err.message);
    if (k == 0) break;
    at += (size_t)k;
    ASSERT_TRUE(at <= *len);
    step = step * 3 % 1021 + 1; /* crosses every boundary at some offset */
  }
  ASSERT_EQ(at, *len);
  ASSERT_TRUE(memcmp(piecewise, data, *len) == 0);
  free(piecewise);
  cv_tar_writer_free(w);
  return data;
}

static void test_round_trip(void) {
  char dir[128];
  cv_test_pathf(dir, sizeof dir, "%s/scene", root);
  ASSERT_OK(mkdir(dir, 0755));
  static expect files[16];
  size_t n = 0;
  const char *long_dir =
      "textures_for_a_scene_with_a_rather_long_folder_name_that_keeps_going_on_and_on/"
      "second_level_of_folders_also_long";
  char long_path[300];
  cv_test_pathf(long_path, sizeof long_path, "%s/bricks_diffuse.png", long_dir);
  ASSERT_TRUE(strlen(long_path) > 100);
  char name100[101];
  memset(name100, 'n', 100);
  name100[100] = '\0';
  const char *names[] = {"scene.obj",         "scene.mtl",    "empty.txt", "exact512.bin",
                         "a/b/c/deep.txt",    ".hidden",      long_path,   name100,
                         "textures/wood.jpg", "a/sibling.txt"};
  const size_t sizes[] = {700, 90, 0, 512, 13, 5, 3000, 1, 1025, 511};
  srand(7);
  for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
    expect *e = &files[n++];
    cv_test_pathf(e->path, sizeof e->path, "%s", names[i]);
    e->size = sizes[i];
    e->data = malloc(e->size + 1);
    for (size_t b = 0; b < e->size; b++) e->data[b] = (unsigned char)rand();
    put(dir, e->path, e->data, e->size);
  }
  qsort(files, n, sizeof files[0], by_path);

  size_t len;
  unsigned char *data = archive(dir, &len);
  ASSERT_EQ(len % 512, 0);
  cv_tar_writer *w;
  cv_error err = {0};
  ASSERT_OK(cv_tar_writer_open(dir, &w, &err));
  ASSERT_EQ(cv_tar_writer_files(w), n);
  uint64_t bytes = 0;
  for (size_t i = 0; i < n; i++) {
    bytes += files[i].size;
    if (strcmp(cv_tar_writer_path(w, i), files[i].path) != 0)
      CV_FAIL("file %zu is '%s', expected '%s'", i, cv_tar_writer_path(w, i), files[i].path);
  }
  ASSERT_EQ(cv_tar_writer_file_bytes(w), bytes);
  cv_tar_writer_free(w);

  /* Every member, in order, with its bytes; nothing else. */
  cv_tar_reader r;
  cv_tar_reader_init(&r, data, len, NULL);
  cv_tar_member m;
  size_t i = 0;
  int rc;
  while ((rc = cv_tar_next(&r, &m, &err)) == 1) {
    if (i >= n) CV_FAIL("an extra member '%s'", m.path);
    ASSERT_EQ(m.kind, CV_TAR_FILE);
    if (strcmp(m.path, files[i].path) != 0)
      CV_FAIL("member %zu is '%s', expected '%s'", i + 1, m.path, files[i].path);
    ASSERT_EQ(m.size, files[i].size);
    ASSERT_TRUE(files[i].size == 0 || memcmp(m.data, files[i].data, files[i].size) == 0);
    i++;
  }
  if (rc < 0) CV_FAIL("cv_tar_next: %s", err.message);
  ASSERT_EQ(i, n);
  char entry[CV_TAR_PATH_MAX + 1];
  ASSERT_OK(cv_tar_scene_entry(data, len, NULL, entry, sizeof entry, &err));
  ASSERT_TRUE(strcmp(entry, "scene.obj") == 0);

  /* Every header as the description says: mode 0644, owners 0, mtime 0, ustar. */
  for (size_t at = 0, k = 0; k < n; k++) {
    const unsigned char *h = data + at;
    ASSERT_TRUE(memcmp(h + 100, "0000644", 8) == 0);
    ASSERT_TRUE(memcmp(h + 108, "0000000", 8) == 0 && memcmp(h + 116, "0000000", 8) == 0);
    ASSERT_TRUE(memcmp(h + 136, "00000000000", 12) == 0);
    ASSERT_TRUE(memcmp(h + 257,
                       "ustar\0"
                       "00",
                       8) == 0);
    ASSERT_EQ(h[156], '0');
    at += 512 + (files[k].size + 511) / 512 * 512;
  }

  /* The same folder again, after its times and modes changed: the same bytes. */
  char p[1024];
  ASSERT_OK(chmod(cv_test_pathf(p, sizeof p, "%s/scene.obj", dir), 0600));
  struct timespec times[2] = {{12345, 0}, {67890, 0}};
  ASSERT_OK(utimensat(AT_FDCWD, cv_test_pathf(p, sizeof p, "%s/a/b/c/deep.txt", dir), times, 0));
  size_t len2;
  unsigned char *again = archive(dir, &len2);
  ASSERT_EQ(len2, len);
  ASSERT_TRUE(memcmp(again, data, len) == 0);
  free(again);

  /* The system's tar lists it cleanly and extracts the same files. */
  if (tar_on_path()) {
    char file[128], out[128], errs[128], dest[128], cmd[1024];
    cv_test_pathf(file, sizeof file, "%s/scene.tar", root);
    cv_test_pathf(out, sizeof out, "%s/tar.out", root);
    cv_test_pathf(errs, sizeof errs, "%s/tar.err", root);
    cv_test_pathf(dest, sizeof dest, "%s/extracted", root);
    FILE *f = fopen(file, "wb");
    ASSERT_TRUE(f && fwrite(data, 1, len, f) == len && fclose(f) == 0);
    ASSERT_OK(mkdir(dest, 0755));
    cv_test_pathf(cmd, sizeof cmd, "tar -tvf '%s' >'%s' 2>'%s' && tar -xf '%s' -C '%s' 2>>'%s'",
                  file, out, errs, file, dest, errs);
    int status = system(cmd);
    char *listing = slurp(out, NULL), *complaints = slurp(errs, NULL);
    if (status != 0 || !complaints || complaints[0])
      CV_FAIL("tar: status %d, stderr: %s", status, complaints ? complaints : "?");
    for (size_t k = 0; k < n; k++) {
      if (!contains(listing, files[k].path))
        CV_FAIL("tar -tvf does not list '%s':\n%s", files[k].path, listing);
      size_t got_len;
      char *got = slurp(cv_test_pathf(p, sizeof p, "%s/%s", dest, files[k].path), &got_len);
      if (!got || got_len != files[k].size || memcmp(got, files[k].data, got_len) != 0)
        CV_FAIL("tar -xf gave a different '%s'", files[k].path);
      free(got);
    }
    ASSERT_TRUE(contains(listing, "-rw-r--r-- 0/0"));
    free(listing);
    free(complaints);
  } else {
    fprintf(stderr, "note: no tar on PATH, the system tar check is skipped\n");
  }
  free(data);
  for (size_t k = 0; k < n; k++) free(files[k].data);
}

/* dir's refusal: code and words of the message. */
static void expect_refusal(const char *dir, int code, const char *words, const char *path) {
  cv_tar_writer *w = NULL;
  cv_error err = {0};
  int rc = cv_tar_writer_open(dir, &w, &err);
  if (rc != code) CV_FAIL("%s: returned %d (%s), expected %d", dir, rc, err.message, code);
  ASSERT_TRUE(w == NULL);
  if (!contains(err.message, words) || !contains(err.message, path))
    CV_FAIL("%s: message '%s' lacks '%s' or '%s'", dir, err.message, words, path);
}

static void test_refusals(void) {
  char dir[128], p[1024];
  /* A symbolic link, even to a file inside. */
  cv_test_pathf(dir, sizeof dir, "%s/linked", root);
  ASSERT_OK(mkdir(dir, 0755));
  put(dir, "scene.obj", "v 0 0 0\n", 8);
  ASSERT_OK(mkdir(cv_test_pathf(p, sizeof p, "%s/sub", dir), 0755));
  ASSERT_OK(symlink("../scene.obj", cv_test_pathf(p, sizeof p, "%s/sub/alias.obj", dir)));
  expect_refusal(dir, CV_EINVAL, "symbolic link", "sub/alias.obj");

  /* A FIFO. */
  cv_test_pathf(dir, sizeof dir, "%s/fifo", root);
  ASSERT_OK(mkdir(dir, 0755));
  ASSERT_OK(mkfifo(cv_test_pathf(p, sizeof p, "%s/pipe", dir), 0644));
  expect_refusal(dir, CV_EINVAL, "not a regular file", "pipe");

  /* A file name of 101 bytes: no ustar split holds it. */
  cv_test_pathf(dir, sizeof dir, "%s/longname", root);
  ASSERT_OK(mkdir(dir, 0755));
  char name[102];
  memset(name, 'x', 101);
  name[101] = '\0';
  put(dir, name, "x", 1);
  expect_refusal(dir, CV_EINVAL, "ustar", name);

  /* A path over CV_TAR_PATH_MAX bytes. */
  cv_test_pathf(dir, sizeof dir, "%s/longpath", root);
  ASSERT_OK(mkdir(dir, 0755));
  char rel[400] = "";
  for (int k = 0; k < 5; k++) strcat(rel, "folder_of_fifty_bytes_with_a_long_name_0123456789/");
  strcat(rel, "f.txt");
  ASSERT_TRUE(strlen(rel) > CV_TAR_PATH_MAX);
  put(dir, rel, "y", 1);
  expect_refusal(dir, CV_EINVAL, "bytes", "folder_of_fifty");

  /* Deeper than the server takes. */
  cv_test_pathf(dir, sizeof dir, "%s/deep", root);
  ASSERT_OK(mkdir(dir, 0755));
  char deep[200] = "";
  for (int k = 0; k < CV_TAR_WRITE_MAX_DEPTH; k++) strcat(deep, "d/");
  strcat(deep, "f");
  put(dir, deep, "z", 1);
  expect_refusal(dir, CV_EINVAL, "deeper", "d/d/d");

  /* A file that grows after it was listed. */
  cv_test_pathf(dir, sizeof dir, "%s/growing", root);
  ASSERT_OK(mkdir(dir, 0755));
  put(dir, "scene.obj", "v 0 0 0\n", 8);
  cv_tar_writer *w;
  cv_error err = {0};
  ASSERT_OK(cv_tar_writer_open(dir, &w, &err));
  put(dir, "scene.obj", "v 0 0 0\nv 1 1 1\n", 16);
  unsigned char buf[4096];
  long long k = cv_tar_writer_read(w, buf, sizeof buf, &err);
  ASSERT_EQ(k, CV_EIO);
  if (!contains(err.message, "changed")) CV_FAIL("message: %s", err.message);
  cv_tar_writer_free(w);

  /* An empty folder: the end blocks only. */
  cv_test_pathf(dir, sizeof dir, "%s/empty", root);
  ASSERT_OK(mkdir(dir, 0755));
  unsigned char *data;
  size_t len;
  ASSERT_OK(cv_tar_write_folder(dir, &data, &len, &err));
  ASSERT_EQ(len, 1024);
  for (size_t i = 0; i < len; i++) ASSERT_EQ(data[i], 0);
  free(data);

  /* Not a folder at all. */
  expect_refusal(cv_test_pathf(p, sizeof p, "%s/missing", root), CV_EIO, "cannot open", "missing");
}

int main(void) {
  const char *tmp = getenv("TMPDIR");
  cv_test_pathf(root, sizeof root, "%s/cv_tar_write_XXXXXX",
                tmp && strlen(tmp) < 30 ? tmp : "/tmp");
  if (!mkdtemp(root)) CV_FAIL("mkdtemp: %s", strerror(errno));
  test_round_trip();
  test_refusals();
  cv_error err = {0};
  ASSERT_OK(cv_tar_remove_tree(root, &err));
  printf("test_tar_write: all passed\n");
  return 0;
}
