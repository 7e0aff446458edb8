/* tar.c: the strict in-memory tar reader, its extractor and the scene rules
 * on archives (cv_tar.h). */
#include "cv_tar.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#define BLOCK 512
#define DEFAULT_MEMBERS 10000
#define DEFAULT_DEPTH 32
/* An extension header's data (pax records, a GNU long name) is read in
 * place; this bounds the work on one, far above any real path. */
#define EXT_MAX 65536
#define REMOVE_DEPTH_MAX 256

/* ---- errors ---- */

/* Sets err to the formatted message with the header's byte offset. */
static int fail_at(cv_error *err, int code, size_t offset, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
static int fail_at(cv_error *err, int code, size_t offset, const char *fmt, ...) {
  char msg[CV_ERROR_MESSAGE_MAX];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(msg, sizeof msg, fmt, ap);
  va_end(ap);
  if (err && err->code == CV_OK) {
    cv_error_set(err, code, NULL, 0, "%s", msg);
    err->offset = (long)offset;
  }
  return code;
}

/* ---- paths ---- */

#define WHY_MAX 96

/* Checks and normalises a member path raw[0..n) into out (CV_TAR_PATH_MAX + 1
 * bytes): a leading "./" is dropped when lead_dot allows it, and one
 * trailing '/' for a folder. Returns NULL with *depth set, or why it is
 * refused (static text, or formatted into why[WHY_MAX]: the worker checks
 * entries and extracts on two threads). An empty result (the archive's
 * "./") is allowed. */
static const char *path_normalise(const char *raw, size_t n, int is_dir, int lead_dot,
                                  const cv_tar_limits *lim, char *out, uint32_t *depth, char *why) {
  *depth = 0;
  out[0] = '\0';
  if (n == 0) return "empty path";
  for (size_t i = 0; i < n; i++) {
    unsigned char c = (unsigned char)raw[i];
    if (c == '\0') return "NUL byte in the path";
    if (c < 0x20 || c == 0x7f) return "control byte in the path";
    if (c == '\\') return "backslash in the path";
  }
  if (raw[0] == '/') return "absolute path";
  if (lead_dot) {
    while (n >= 2 && raw[0] == '.' && raw[1] == '/') {
      raw += 2;
      n -= 2;
      while (n && raw[0] == '/') raw++, n--; /* ".//a" is still the archive's root */
    }
    if (n == 1 && raw[0] == '.') return is_dir ? NULL : "'.' is not a file name";
    if (n == 0) return is_dir ? NULL : "empty path";
  }
  if (is_dir && n > 1 && raw[n - 1] == '/') n--;
  if (n > lim->max_path) {
    snprintf(why, WHY_MAX, "path longer than %u bytes", (unsigned)lim->max_path);
    return why;
  }
  uint32_t d = 0;
  for (size_t i = 0; i <= n;) {
    size_t j = i;
    while (j < n && raw[j] != '/') j++;
    size_t k = j - i;
    if (k == 0) return "empty path component ('//' or a trailing '/')";
    if (k == 2 && raw[i] == '.' && raw[i + 1] == '.')
      return "path climbs out of the archive ('..')";
    if (k == 1 && raw[i] == '.') return "'.' component inside the path";
    d++;
    i = j + 1;
    if (j == n) break;
  }
  if (d > lim->max_depth) {
    snprintf(why, WHY_MAX, "path deeper than %u components", (unsigned)lim->max_depth);
    return why;
  }
  memcpy(out, raw, n);
  out[n] = '\0';
  *depth = d;
  return NULL;
}

/* ---- header fields ---- */

static int is_zero(const unsigned char *p, size_t n) {
  for (size_t i = 0; i < n; i++)
    if (p[i]) return 0;
  return 1;
}

/* An octal numeric field: optional leading spaces, digits, then spaces or
 * NULs. All blank means 0. Returns 0, -1 if malformed, -2 for base-256. */
static int parse_octal(const unsigned char *f, size_t n, uint64_t *out) {
  *out = 0;
  if (f[0] & 0x80) return -2;
  size_t i = 0;
  while (i < n && f[i] == ' ') i++;
  uint64_t v = 0;
  for (; i < n && f[i] >= '0' && f[i] <= '7'; i++) {
    if (v > (UINT64_MAX >> 3)) return -1;
    v = (v << 3) | (uint64_t)(f[i] - '0');
  }
  for (; i < n; i++)
    if (f[i] != ' ' && f[i] != '\0') return -1;
  *out = v;
  return 0;
}

/* A NUL-padded text field's length. */
static size_t field_len(const unsigned char *f, size_t n) {
  size_t k = 0;
  while (k < n && f[k]) k++;
  return k;
}

/* The header checksum, as unsigned bytes (POSIX) and as signed ones (some
 * historic tars); either matching is accepted, as GNU tar does. */
static int checksum_ok(const unsigned char *h) {
  uint64_t want;
  if (parse_octal(h + 148, 8, &want)) return 0;
  long us = 0, ss = 0;
  for (int i = 0; i < BLOCK; i++) {
    unsigned char c = (i >= 148 && i < 156) ? ' ' : h[i];
    us += c;
    ss += (signed char)c;
  }
  return (uint64_t)us == want || (ss >= 0 && (uint64_t)ss == want);
}

/* ---- pax records ---- */

typedef struct pax_state {
  int has_path, has_size;
  char path[CV_TAR_PATH_MAX + 2]; /* one spare byte: the raw length may exceed the limit */
  size_t path_len;
  uint64_t size;
} pax_state;

/* Parses "LEN KEY=VALUE\n" records of data[0..n). global: a 'g' header,
 * which may not set a path or size. Returns 0 or an error with err. */
static int parse_pax(const unsigned char *data, size_t n, int global, pax_state *ps, uint32_t index,
                     size_t offset, cv_error *err) {
  size_t at = 0;
  while (at < n) {
    if (data[at] == '\0' && is_zero(data + at, n - at)) break; /* padding some writers leave */
    size_t len = 0, i = at;
    while (i < n && data[i] >= '0' && data[i] <= '9' && len <= EXT_MAX)
      len = len * 10 + (size_t)(data[i++] - '0');
    if (i == at || i >= n || data[i] != ' ' || len > n - at || len < (i - at) + 4 ||
        data[at + len - 1] != '\n')
      return fail_at(err, CV_EPARSE, offset, "tar member %u: malformed pax header record",
                     (unsigned)index);
    const unsigned char *key = data + i + 1, *end = data + at + len - 1;
    const unsigned char *eq = memchr(key, '=', (size_t)(end - key));
    if (!eq || eq == key)
      return fail_at(err, CV_EPARSE, offset, "tar member %u: malformed pax header record",
                     (unsigned)index);
    size_t klen = (size_t)(eq - key), vlen = (size_t)(end - eq - 1);
    const char *val = (const char *)eq + 1;
#define KEY_IS(s) (klen == sizeof(s) - 1 && memcmp(key, s, klen) == 0)
    if (KEY_IS("path") || KEY_IS("size")) {
      if (global)
        return fail_at(err, CV_EUNSUPPORTED, offset,
                       "tar member %u: a global pax header sets '%.*s' for every member",
                       (unsigned)index, (int)klen, (const char *)key);
      if (KEY_IS("path")) {
        /* Over-long paths are cut here and refused by path_normalise. */
        ps->path_len = vlen < sizeof ps->path - 1 ? vlen : sizeof ps->path - 1;
        memcpy(ps->path, val, ps->path_len);
        ps->path[ps->path_len] = '\0';
        if (memchr(val, '\0', vlen))
          return fail_at(err, CV_EPARSE, offset, "tar member %u: NUL byte in its pax path",
                         (unsigned)index);
        ps->has_path = 1;
      } else {
        uint64_t v = 0;
        size_t k = 0;
        for (; k < vlen && val[k] >= '0' && val[k] <= '9' && v <= UINT64_MAX / 10 - 1; k++)
          v = v * 10 + (uint64_t)(val[k] - '0');
        if (k == 0 || k != vlen)
          return fail_at(err, CV_EPARSE, offset, "tar member %u: bad pax size '%.*s'",
                         (unsigned)index, (int)(vlen > 32 ? 32 : vlen), val);
        ps->size = v;
        ps->has_size = 1;
      }
    } else if (klen >= 11 && memcmp(key, "GNU.sparse.", 11) == 0) {
      return fail_at(err, CV_EUNSUPPORTED, offset,
                     "tar member %u: a sparse file (not supported; archive it without --sparse)",
                     (unsigned)index);
    }
    /* Times, owners, charsets, linkpath (links are refused by type) and
     * vendor records (SCHILY.*, LIBARCHIVE.* extended attributes) do not
     * change where a file goes or what it holds. */
#undef KEY_IS
    at += len;
  }
  return CV_OK;
}

/* ---- the reader ---- */

void cv_tar_reader_init(cv_tar_reader *r, const void *data, size_t len, const cv_tar_limits *lim) {
  memset(r, 0, sizeof *r);
  r->data = data;
  r->len = len;
  if (lim) r->lim = *lim;
  if (!r->lim.max_members) r->lim.max_members = DEFAULT_MEMBERS;
  if (!r->lim.max_depth) r->lim.max_depth = DEFAULT_DEPTH;
  if (!r->lim.max_path || r->lim.max_path > CV_TAR_PATH_MAX) r->lim.max_path = CV_TAR_PATH_MAX;
  if (!r->lim.max_bytes) r->lim.max_bytes = UINT64_MAX;
}

static const char *type_refusal(unsigned char t) {
  switch (t) {
    case '1':
      return "a hard link (links are not accepted)";
    case '2':
      return "a symbolic link (links are not accepted)";
    case '3':
      return "a character device";
    case '4':
      return "a block device";
    case '6':
      return "a FIFO";
    case 'K':
      return "a GNU long link name (links are not accepted)";
    case 'S':
      return "a GNU sparse file (not supported)";
    case 'M':
      return "a multi-volume continuation (not supported)";
    case 'V':
      return "a volume label (not supported)";
    case 'D':
      return "a GNU dump directory (not supported)";
    default:
      return NULL;
  }
}

static int stop(cv_tar_reader *r, int rc) {
  r->done = rc;
  return rc;
}

int cv_tar_next(cv_tar_reader *r, cv_tar_member *m, cv_error *err) {
  if (r->done) {
    if (r->done < 0 && err && err->code == CV_OK)
      return fail_at(err, r->done, r->at, "tar: the archive was refused already");
    return r->done < 0 ? r->done : 0;
  }
  pax_state ps;
  memset(&ps, 0, sizeof ps);
  size_t first = r->at; /* the member's first header, extensions included */
  for (;;) {
    uint32_t index = r->members + 1;
    size_t at = r->at;
    if (r->len - at < BLOCK) {
      if (at == r->len && first == at)
        return stop(r, fail_at(err, CV_EPARSE, at,
                               "tar: the archive ends without its end-of-archive blocks "
                               "(truncated?)"));
      return stop(r, fail_at(err, CV_EPARSE, at, "tar member %u: truncated header at byte %zu",
                             (unsigned)index, at));
    }
    const unsigned char *h = r->data + at;
    if (is_zero(h, BLOCK)) {
      if (first != at)
        return stop(r, fail_at(err, CV_EPARSE, at,
                               "tar member %u: an extended header with no member after it",
                               (unsigned)index));
      /* Tar pads its last record with zeros; anything else after the end
       * marker would be bytes no extractor looks at. */
      if (!is_zero(r->data + at, r->len - at))
        return stop(r, fail_at(err, CV_EPARSE, at,
                               "tar: data after the end-of-archive block at byte %zu", at));
      r->at = r->len;
      r->done = 1;
      return 0;
    }
    if (!checksum_ok(h))
      return stop(r, fail_at(err, CV_EPARSE, at,
                             "tar member %u (header at byte %zu): bad header checksum "
                             "(not a tar archive, or a damaged one)",
                             (unsigned)index, at));
    int posix = memcmp(h + 257,
                       "ustar\0"
                       "00",
                       8) == 0;
    int gnu = memcmp(h + 257, "ustar  \0", 8) == 0;
    if (!posix && !gnu)
      return stop(r, fail_at(err, CV_EUNSUPPORTED, at,
                             "tar member %u (header at byte %zu): not a ustar, pax or GNU tar "
                             "header (an old V7 archive?)",
                             (unsigned)index, at));
    unsigned char type = h[156];
    uint64_t size;
    int prc = parse_octal(h + 124, 12, &size);
    if (prc == -2)
      return stop(r, fail_at(err, CV_ELIMIT, at, "tar member %u: a size over 8 GiB (base-256)",
                             (unsigned)index));
    if (prc)
      return stop(
          r, fail_at(err, CV_EPARSE, at, "tar member %u: malformed size field", (unsigned)index));
    if (ps.has_size && type != 'x' && type != 'g' && type != 'L') size = ps.size;
    size_t left = r->len - at - BLOCK;
    /* The raw name, for messages and for the member path. */
    char raw[CV_TAR_PATH_MAX + 160];
    size_t raw_len;
    if (ps.has_path) {
      raw_len = ps.path_len;
      memcpy(raw, ps.path, raw_len);
    } else {
      size_t nl = field_len(h, 100), pl = posix ? field_len(h + 345, 155) : 0;
      raw_len = 0;
      if (pl) {
        memcpy(raw, h + 345, pl);
        raw[pl] = '/';
        raw_len = pl + 1;
      }
      memcpy(raw + raw_len, h, nl);
      raw_len += nl;
    }
    raw[raw_len] = '\0';
    const char *show = raw_len > 120 ? "(a long path)" : raw;
    if (size > left)
      return stop(r, fail_at(err, CV_EPARSE, at,
                             "tar member %u '%s': its %llu bytes run past the end of the archive "
                             "(%zu left)",
                             (unsigned)index, show, (unsigned long long)size, left));
    size_t padded = (size_t)((size + BLOCK - 1) / BLOCK * BLOCK);
    if (padded > left)
      return stop(
          r, fail_at(err, CV_EPARSE, at, "tar member %u '%s': the archive ends inside its data",
                     (unsigned)index, show));
    const unsigned char *data = h + BLOCK;
    r->at = at + BLOCK + padded;
    if (type == 'x' || type == 'g') {
      if (size > EXT_MAX)
        return stop(
            r, fail_at(err, CV_ELIMIT, at, "tar member %u: a pax header of %llu bytes (limit %d)",
                       (unsigned)index, (unsigned long long)size, EXT_MAX));
      int rc = parse_pax(data, (size_t)size, type == 'g', &ps, index, at, err);
      if (rc) return stop(r, rc);
      if (type == 'g') first = r->at; /* a global header belongs to no member */
      continue;
    }
    if (type == 'L') {
      if (size > EXT_MAX)
        return stop(r, fail_at(err, CV_ELIMIT, at,
                               "tar member %u: a GNU long name of %llu bytes (limit %d)",
                               (unsigned)index, (unsigned long long)size, EXT_MAX));
      size_t nl = field_len(data, (size_t)size);
      ps.path_len = nl < sizeof ps.path - 1 ? nl : sizeof ps.path - 1;
      memcpy(ps.path, data, ps.path_len);
      ps.path[ps.path_len] = '\0';
      ps.has_path = 1;
      continue;
    }
    /* A real member. */
    r->members = index;
    if (index > r->lim.max_members)
      return stop(r, fail_at(err, CV_ELIMIT, at, "tar member %u '%s': more than %u members",
                             (unsigned)index, show, (unsigned)r->lim.max_members));
    const char *why = type_refusal(type);
    int is_dir = type == '5', is_file = type == '0' || type == '\0' || type == '7';
    if (!why && !is_dir && !is_file) why = "an unknown member type";
    if (why)
      return stop(r, fail_at(err, CV_EUNSUPPORTED, at, "tar member %u '%s': %s", (unsigned)index,
                             show, why));
    if (is_dir && size)
      return stop(r, fail_at(err, CV_EPARSE, at, "tar member %u '%s': a folder with %llu bytes",
                             (unsigned)index, show, (unsigned long long)size));
    memset(m, 0, sizeof *m);
    char why_buf[WHY_MAX];
    why = path_normalise(raw, raw_len, is_dir, 1, &r->lim, m->path, &m->depth, why_buf);
    if (why)
      return stop(
          r, fail_at(err, CV_EPARSE, at, "tar member %u '%s': %s", (unsigned)index, show, why));
    if (is_file) {
      if (size > r->lim.max_bytes - r->bytes)
        return stop(r, fail_at(err, CV_ELIMIT, at,
                               "tar member %u '%s': the files come to more than %llu bytes",
                               (unsigned)index, show, (unsigned long long)r->lim.max_bytes));
      r->bytes += size;
    }
    if (!m->path[0]) { /* the archive's own "./" */
      memset(&ps, 0, sizeof ps);
      first = r->at;
      continue;
    }
    m->index = index;
    m->kind = is_dir ? CV_TAR_DIR : CV_TAR_FILE;
    m->size = size;
    m->data = data;
    m->header_offset = first;
    return 1;
  }
}

int cv_tar_check(const void *data, size_t len, const cv_tar_limits *lim, cv_error *err) {
  cv_tar_reader r;
  cv_tar_member m;
  cv_tar_reader_init(&r, data, len, lim);
  int rc;
  while ((rc = cv_tar_next(&r, &m, err)) == 1) continue;
  return rc;
}

/* ---- extraction ---- */

static int write_all(int fd, const unsigned char *p, uint64_t n) {
  while (n) {
    size_t chunk = n > (1u << 30) ? (1u << 30) : (size_t)n;
    ssize_t w = write(fd, p, chunk);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      if (w == 0) errno = ENOSPC;
      return -1;
    }
    p += w;
    n -= (uint64_t)w;
  }
  return 0;
}

/* Opens component name of folder fd as a folder, refusing links. */
static int open_folder(int fd, const char *name) {
  return openat(fd, name, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
}

/* Why component name of folder fd (sub: the path so far) is no folder to
 * descend into. Linux answers ENOTDIR, not ELOOP, for a link opened with
 * O_DIRECTORY | O_NOFOLLOW, so the link is looked for. */
static int folder_refusal(const cv_tar_member *m, int fd, const char *name, const char *sub, int e,
                          cv_error *err) {
  struct stat st;
  if (e == ELOOP ||
      (e == ENOTDIR && fstatat(fd, name, &st, AT_SYMLINK_NOFOLLOW) == 0 && S_ISLNK(st.st_mode)))
    return fail_at(err, CV_EINVAL, m->header_offset,
                   "tar member %u '%s': '%s' is a symbolic link in the target folder "
                   "(not followed)",
                   (unsigned)m->index, m->path, sub);
  if (e == ENOTDIR)
    return fail_at(err, CV_EINVAL, m->header_offset,
                   "tar member %u '%s': '%s' is a file, not a folder", (unsigned)m->index, m->path,
                   sub);
  return fail_at(err, CV_EIO, m->header_offset, "tar member %u '%s': cannot open folder '%s': %s",
                 (unsigned)m->index, m->path, sub, strerror(e));
}

/* Creates one member under the folder root, component by component. */
static int extract_member(int root, const cv_tar_member *m, cv_error *err) {
  char path[CV_TAR_PATH_MAX + 1];
  memcpy(path, m->path, sizeof path);
  int fd = root, rc = CV_OK;
  char *name = path;
  for (;;) {
    char *slash = strchr(name, '/');
    int last = slash == NULL;
    if (slash) *slash = '\0';
    if (last && m->kind == CV_TAR_FILE) {
      int out = openat(fd, name, O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0600);
      if (out < 0) {
        rc = errno == EEXIST
                 ? fail_at(err, CV_EINVAL, m->header_offset,
                           "tar member %u '%s': exists already (twice in the archive, or "
                           "present in the target folder)",
                           (unsigned)m->index, m->path)
                 : fail_at(err, CV_EIO, m->header_offset, "tar member %u '%s': cannot create: %s",
                           (unsigned)m->index, m->path, strerror(errno));
      } else {
        int bad = write_all(out, m->data, m->size);
        int saved = errno;
        if (close(out) != 0 && !bad) bad = 1, saved = errno;
        if (bad)
          rc = fail_at(err, CV_EIO, m->header_offset, "tar member %u '%s': cannot write: %s",
                       (unsigned)m->index, m->path, strerror(saved));
      }
      break;
    }
    if (mkdirat(fd, name, 0700) != 0 && errno != EEXIST) {
      rc = fail_at(err, CV_EIO, m->header_offset, "tar member %u '%s': cannot create folder: %s",
                   (unsigned)m->index, m->path, strerror(errno));
      break;
    }
    /* Whether just made or already there, it must be a real folder. */
    int next = open_folder(fd, name);
    if (next < 0) {
      rc = folder_refusal(m, fd, name, path, errno, err);
      break;
    }
    if (fd != root) close(fd);
    fd = next;
    if (last) break;
    *slash = '/';
    name = slash + 1;
  }
  if (fd != root) close(fd);
  return rc;
}

int cv_tar_extract(const void *data, size_t len, const char *dir, const cv_tar_limits *lim,
                   cv_error *err) {
  int rc = cv_tar_check(data, len, lim, err);
  if (rc) return rc;
  int root = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (root < 0)
    return cv_error_set(err, CV_EIO, dir, 0, "cannot open the target folder: %s", strerror(errno));
  cv_tar_reader r;
  cv_tar_member m;
  cv_tar_reader_init(&r, data, len, lim);
  while ((rc = cv_tar_next(&r, &m, err)) == 1) {
    rc = extract_member(root, &m, err);
    if (rc) break;
  }
  /* One sync of the file system instead of one per file: a scene can hold
   * thousands, and the tree is renamed into place only after this. */
  if (!rc && syncfs(root) != 0)
    rc = cv_error_set(err, CV_EIO, dir, 0, "cannot sync: %s", strerror(errno));
  close(root);
  return rc;
}

/* Removes name in folder parent, and everything under it. */
static int remove_at(int parent, const char *name, int depth, const char *top, cv_error *err) {
  if (unlinkat(parent, name, 0) == 0 || errno == ENOENT) return CV_OK;
  if (errno != EISDIR && errno != EPERM)
    return cv_error_set(err, CV_EIO, top, 0, "cannot remove '%s': %s", name, strerror(errno));
  if (depth > REMOVE_DEPTH_MAX)
    return cv_error_set(err, CV_ELIMIT, top, 0, "folders nested deeper than %d", REMOVE_DEPTH_MAX);
  for (int pass = 0; pass < 4; pass++) {
    int fd = open_folder(parent, name);
    if (fd < 0)
      return cv_error_set(err, CV_EIO, top, 0, "cannot open '%s': %s", name, strerror(errno));
    DIR *d = fdopendir(fd);
    if (!d) {
      close(fd);
      return cv_error_set(err, CV_EIO, top, 0, "cannot read '%s': %s", name, strerror(errno));
    }
    int rc = CV_OK;
    struct dirent *e;
    while (!rc && (e = readdir(d)) != NULL) {
      if (strcmp(e->d_name, ".") == 0 || strcmp(e->d_name, "..") == 0) continue;
      rc = remove_at(dirfd(d), e->d_name, depth + 1, top, err);
    }
    closedir(d);
    if (rc) return rc;
    if (unlinkat(parent, name, AT_REMOVEDIR) == 0 || errno == ENOENT) return CV_OK;
    if (errno != ENOTEMPTY && errno != EEXIST) break;
  }
  return cv_error_set(err, CV_EIO, top, 0, "cannot remove folder '%s': %s", name, strerror(errno));
}

int cv_tar_remove_tree(const char *dir, cv_error *err) {
  return remove_at(AT_FDCWD, dir, 0, dir, err);
}

/* ---- scenes ---- */

static int scene_suffix(const char *path) {
  size_t n = strlen(path);
  return (n >= 5 && strcasecmp(path + n - 5, ".gltf") == 0) ||
         (n >= 4 &&
          (strcasecmp(path + n - 4, ".glb") == 0 || strcasecmp(path + n - 4, ".obj") == 0));
}

static int hidden(const char *path) {
  for (const char *p = path; p; p = strchr(p, '/')) {
    if (*p == '/') p++;
    if (*p == '.') return 1;
  }
  return 0;
}

int cv_tar_scene_entry(const void *data, size_t len, const cv_tar_limits *lim, char *entry_out,
                       size_t size, cv_error *err) {
  if (size) entry_out[0] = '\0';
  cv_tar_reader r;
  cv_tar_member m;
  cv_tar_reader_init(&r, data, len, lim);
  char best[CV_TAR_PATH_MAX + 1] = "", names[400] = "";
  uint32_t best_depth = 0, ties = 0;
  int rc;
  while ((rc = cv_tar_next(&r, &m, err)) == 1) {
    if (m.kind != CV_TAR_FILE || !scene_suffix(m.path) || hidden(m.path)) continue;
    if (!best[0] || m.depth < best_depth) {
      memcpy(best, m.path, sizeof best);
      best_depth = m.depth;
      ties = 1;
      snprintf(names, sizeof names, "%s", m.path);
    } else if (m.depth == best_depth) {
      ties++;
      size_t k = strlen(names);
      if (k < sizeof names - 1) snprintf(names + k, sizeof names - k, ", %s", m.path);
    }
  }
  if (rc) return rc;
  if (!best[0])
    return cv_error_set(err, CV_ENOTFOUND, NULL, 0,
                        "the archive has no scene file (.gltf, .glb or .obj)");
  if (ties > 1) {
    if (strlen(names) >= sizeof names - 1) memcpy(names + sizeof names - 5, "...", 4);
    return cv_error_set(err, CV_EINVAL, NULL, 0, "the archive has several scene files %s: %s",
                        best_depth == 1 ? "at the top" : "at its shallowest level", names);
  }
  if (strlen(best) >= size)
    return cv_error_set(err, CV_ELIMIT, NULL, 0, "scene file path '%s' too long", best);
  memcpy(entry_out, best, strlen(best) + 1);
  return CV_OK;
}

int cv_tar_entry_parse(const char *entry, const char **inner, cv_error *err) {
  if (inner) *inner = NULL;
  size_t n = strlen(entry);
  if (!strchr(entry, '/')) {
    /* A single file: its name is a file name in the worker's cache, so it
     * must not hide as (or collide with) a dot file. The rule of version 1,
     * unchanged: coordinators register such files by their names. */
    if (!n || entry[0] == '.')
      return cv_error_set(err, CV_EINVAL, NULL, 0,
                          "scene entry '%.255s' is not a plain file name (none, or a leading '.')",
                          entry);
    return CV_OK;
  }
  size_t k = sizeof CV_TAR_SCENE_PREFIX - 1;
  if (n <= k || memcmp(entry, CV_TAR_SCENE_PREFIX, k) != 0)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "scene entry '%.255s' has a '/' but does not start with '%s'", entry,
                        CV_TAR_SCENE_PREFIX);
  const cv_tar_limits lim = {0, DEFAULT_MEMBERS, DEFAULT_DEPTH, CV_TAR_PATH_MAX};
  char out[CV_TAR_PATH_MAX + 1];
  uint32_t depth;
  char why_buf[WHY_MAX];
  const char *why = path_normalise(entry + k, n - k, 0, 0, &lim, out, &depth, why_buf);
  if (why) return cv_error_set(err, CV_EINVAL, NULL, 0, "scene entry '%.255s': %s", entry, why);
  if (inner) *inner = entry + k;
  return CV_OK;
}
