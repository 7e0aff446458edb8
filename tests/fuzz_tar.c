/* fuzz_tar.c: libFuzzer target for the strict tar reader (proto/cv_tar.h)
 * on what reaches the daemon as an uploaded scene archive (POST
 * /api/scenes, application/x-tar). The input is the archive. It is walked
 * member by member with the limits the daemon uses for uploads, and again
 * with tight limits; nothing is extracted (a write per input would make the
 * run a file-system benchmark). A finding is a crash, a sanitizer report,
 * or a broken promise of cv_tar.h:
 *  - an accepted member has a relative path with no "..", no "." or empty
 *    component, no backslash or control byte, within the length and depth
 *    limits, and its data lies inside the input, after its header;
 *  - cv_tar_check and a walk with cv_tar_next agree (same code), an error
 *    names itself in err, and a stopped reader stays stopped;
 *  - an archive accepted under the tight limits is accepted under the
 *    daemon's, with the same members;
 *  - cv_tar_scene_entry refuses what the reader refuses, and a scene entry
 *    it gives names an accepted file and parses back with
 *    cv_tar_entry_parse as "scene.tar/PATH".
 * Built only with -Dfuzzers=true (clang); tests/run_fuzzer.sh runs it for a
 * bounded time on the kept corpus tests/data/fuzz/tar. */
#include "cv_tar.h"
#include "cv_wire.h"

#include <stdint.h>
#include <stdio.h>
#include <string.h>

/* The daemon's upload limits (daemon/scene_upload.c builds them in place,
 * not exported): the file bytes capped by the upload size, which defaults
 * to CV_HTTP_DEFAULT_MAX_UPLOAD (512 MiB, daemon/cv_http_api.h) and never
 * passes CV_WIRE_MAX_SCENE; members, depth and path length the defaults. */
static const cv_tar_limits upload_limits = {512ull << 20, 0, 0, 0};
/* Small enough that corpus-sized archives reach every limit. */
static const cv_tar_limits tight_limits = {1000, 4, 3, 40};

#define CHECK(c)                \
  do {                          \
    if (!(c)) __builtin_trap(); \
  } while (0)

/* The reader's defaults for a 0 field (cv_tar.h). */
static cv_tar_limits effective(const cv_tar_limits *lim) {
  cv_tar_limits e = *lim;
  if (!e.max_members) e.max_members = 10000;
  if (!e.max_depth) e.max_depth = 32;
  if (!e.max_path || e.max_path > CV_TAR_PATH_MAX) e.max_path = CV_TAR_PATH_MAX;
  if (!e.max_bytes) e.max_bytes = UINT64_MAX;
  return e;
}

static void check_path(const cv_tar_member *m, const cv_tar_limits *lim) {
  size_t n = strnlen(m->path, sizeof m->path);
  CHECK(n > 0 && n < sizeof m->path && n <= lim->max_path);
  CHECK(m->path[0] != '/');
  uint32_t depth = 0;
  for (size_t i = 0; i <= n;) {
    size_t j = i;
    while (j < n && m->path[j] != '/') j++;
    size_t k = j - i;
    CHECK(k > 0);                                                   /* no empty component */
    CHECK(!(k == 2 && m->path[i] == '.' && m->path[i + 1] == '.')); /* no ".." */
    CHECK(!(k == 1 && m->path[i] == '.'));                          /* no "." */
    for (size_t c = i; c < j; c++) {
      unsigned char b = (unsigned char)m->path[c];
      CHECK(b >= 0x20 && b != 0x7f && b != '\\');
    }
    depth++;
    i = j + 1;
  }
  CHECK(depth == m->depth && depth <= lim->max_depth);
}

/* Walks the archive with lim, checking each member; returns cv_tar_next's
 * final code and the number of members. */
static int walk(const uint8_t *data, size_t size, const cv_tar_limits *lim, uint32_t *count) {
  cv_tar_limits e = effective(lim);
  cv_tar_reader r;
  cv_tar_member m;
  cv_error err = {0};
  cv_tar_reader_init(&r, data, size, lim);
  uint32_t n = 0, last_index = 0;
  uint64_t bytes = 0;
  size_t last_data_end = 0;
  int rc;
  while ((rc = cv_tar_next(&r, &m, &err)) == 1) {
    n++;
    CHECK(n <= e.max_members);
    CHECK(m.index > last_index && m.index <= e.max_members);
    last_index = m.index;
    CHECK(m.kind == CV_TAR_FILE || m.kind == CV_TAR_DIR);
    check_path(&m, &e);
    CHECK(m.kind == CV_TAR_FILE || m.size == 0);
    /* Its data: inside the input, after its own header (header_offset is
     * where its first extension header starts), after the member before. */
    CHECK(m.header_offset + 512 <= size);
    CHECK(m.data >= data + m.header_offset + 512 && m.data <= data + size);
    CHECK(m.size <= (uint64_t)(data + size - m.data));
    size_t start = (size_t)(m.data - data);
    CHECK(start >= last_data_end && m.header_offset >= last_data_end);
    last_data_end = start + (size_t)m.size;
    if (m.size) { /* touch the bytes, so ASan sees a read outside the input */
      volatile unsigned char sink = m.data[0] ^ m.data[m.size - 1];
      (void)sink;
    }
    if (m.kind == CV_TAR_FILE) bytes += m.size;
    CHECK(bytes <= e.max_bytes);
  }
  CHECK(rc <= 0);
  if (rc < 0) CHECK(err.code == rc && err.message[0]);
  /* Stopped stays stopped, with the same answer. */
  cv_error again = {0};
  CHECK(cv_tar_next(&r, &m, &again) == rc);
  if (rc < 0) CHECK(again.code == rc);
  *count = n;
  return rc;
}

/* Both readers give the same members, in order. */
static void same_members(const uint8_t *data, size_t size) {
  cv_tar_reader a, b;
  cv_tar_member ma, mb;
  cv_tar_reader_init(&a, data, size, &tight_limits);
  cv_tar_reader_init(&b, data, size, &upload_limits);
  int ra, rb;
  do {
    ra = cv_tar_next(&a, &ma, NULL);
    rb = cv_tar_next(&b, &mb, NULL);
    CHECK(ra == rb);
    if (ra == 1)
      CHECK(ma.index == mb.index && ma.kind == mb.kind && ma.size == mb.size &&
            ma.data == mb.data && strcmp(ma.path, mb.path) == 0);
  } while (ra == 1);
}

/* A member of that path and kind is in the archive. */
static int has_file(const uint8_t *data, size_t size, const char *path) {
  cv_tar_reader r;
  cv_tar_member m;
  cv_tar_reader_init(&r, data, size, &upload_limits);
  while (cv_tar_next(&r, &m, NULL) == 1)
    if (m.kind == CV_TAR_FILE && strcmp(m.path, path) == 0) return 1;
  return 0;
}

static void check_scene_entry(const uint8_t *data, size_t size, int walk_rc) {
  char entry[CV_TAR_PATH_MAX + 1];
  cv_error err = {0};
  int rc = cv_tar_scene_entry(data, size, &upload_limits, entry, sizeof entry, &err);
  if (walk_rc) {
    CHECK(rc == walk_rc);
    return;
  }
  if (rc) {
    CHECK(rc == CV_ENOTFOUND || rc == CV_EINVAL);
    CHECK(err.code == rc && err.message[0]);
    return;
  }
  CHECK(entry[0] && has_file(data, size, entry));
  /* What the daemon puts on the wire (scene_upload.c fill_paths). */
  char wire[CV_WIRE_ENTRY_MAX + 2];
  int n = snprintf(wire, sizeof wire, "%s%s", CV_TAR_SCENE_PREFIX, entry);
  CHECK(n > 0 && n <= CV_WIRE_ENTRY_MAX);
  const char *inner = NULL;
  CHECK(cv_tar_entry_parse(wire, &inner, NULL) == CV_OK);
  CHECK(inner && strcmp(inner, entry) == 0);
}

/* The input's first bytes as a scene entry from the wire: an accepted
 * archive entry's inner path obeys the member path rules too. */
static void check_entry_text(const uint8_t *data, size_t size) {
  char text[CV_WIRE_ENTRY_MAX + 1];
  size_t n = size < CV_WIRE_ENTRY_MAX ? size : CV_WIRE_ENTRY_MAX;
  memcpy(text, data, n);
  text[n] = '\0';
  const char *inner = NULL;
  if (cv_tar_entry_parse(text, &inner, NULL) != CV_OK || !inner) return;
  CHECK(strncmp(text, CV_TAR_SCENE_PREFIX, sizeof CV_TAR_SCENE_PREFIX - 1) == 0);
  CHECK(inner == text + sizeof CV_TAR_SCENE_PREFIX - 1);
  cv_tar_member m;
  memset(&m, 0, sizeof m);
  size_t k = strlen(inner);
  CHECK(k < sizeof m.path);
  memcpy(m.path, inner, k + 1);
  m.depth = 1;
  for (size_t i = 0; i < k; i++) m.depth += inner[i] == '/';
  cv_tar_limits e = effective(&upload_limits);
  check_path(&m, &e);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  uint32_t count = 0, tight_count = 0;
  int rc = walk(data, size, &upload_limits, &count);
  cv_error err = {0};
  CHECK(cv_tar_check(data, size, &upload_limits, &err) == rc);
  CHECK(err.code == rc);
  int tight = walk(data, size, &tight_limits, &tight_count);
  CHECK(cv_tar_check(data, size, &tight_limits, NULL) == tight);
  if (tight == 0) {
    CHECK(rc == 0 && tight_count == count);
    same_members(data, size);
  }
  check_scene_entry(data, size, rc);
  check_entry_text(data, size);
  return 0;
}
