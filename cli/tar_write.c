/* tar_write.c: a folder's files as a deterministic ustar stream
 * (tar_write.h). */
#include "tar_write.h"

#include "cv_tar.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define BLOCK 512
#define NAME_FIELD 100
#define PREFIX_FIELD 155
#define MAX_FILE_SIZE (1ull << 33) /* 11 octal digits in the size field */

typedef struct file_entry {
  char *path;
  uint64_t size;
} file_entry;

enum phase { PHASE_HEADER, PHASE_DATA, PHASE_PAD, PHASE_END, PHASE_DONE };

struct cv_tar_writer {
  int root; /* the folder, O_DIRECTORY */
  char *dir;
  file_entry *files;
  size_t count, cap;
  uint64_t file_bytes, size;
  /* Where cv_tar_writer_read is: member cur, its phase, bytes of it done. */
  size_t cur;
  enum phase phase;
  uint64_t at;
  int fd;
  unsigned char header[BLOCK];
};

static uint64_t padded(uint64_t n) { return (n + BLOCK - 1) / BLOCK * BLOCK; }

/* Where a path splits into ustar prefix and name: the index of the '/'
 * (prefix = path[0..i), name after it), 0 when the name field holds it
 * whole, or -1 when ustar cannot hold it. The first split that fits, so a
 * path always splits the same way. */
static long ustar_split(const char *path) {
  size_t len = strlen(path);
  if (len <= NAME_FIELD) return 0;
  for (size_t i = 1; i < len && i <= PREFIX_FIELD; i++)
    if (path[i] == '/' && len - i - 1 <= NAME_FIELD && len - i - 1 > 0) return (long)i;
  return -1;
}

static int add_file(cv_tar_writer *w, const char *rel, uint64_t size, cv_error *err) {
  if (w->count >= CV_TAR_WRITE_MAX_FILES)
    return cv_error_set(err, CV_ELIMIT, NULL, 0, "%s: more than %d files (the server's limit)",
                        w->dir, CV_TAR_WRITE_MAX_FILES);
  if (w->count == w->cap) {
    size_t cap = w->cap ? 2 * w->cap : 64;
    file_entry *grown = realloc(w->files, cap * sizeof *grown);
    if (!grown) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
    w->files = grown;
    w->cap = cap;
  }
  char *copy = strdup(rel);
  if (!copy) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  w->files[w->count].path = copy;
  w->files[w->count].size = size;
  w->count++;
  w->file_bytes += size;
  return CV_OK;
}

/* Adds the files under the open folder dfd (taken: closed here), whose
 * path in the archive is rel (rel_len bytes, "" for the top). */
static int walk(cv_tar_writer *w, int dfd, char *rel, size_t rel_len, uint32_t depth,
                cv_error *err) {
  DIR *d = fdopendir(dfd);
  if (!d) {
    close(dfd);
    return cv_error_set(err, CV_EIO, NULL, 0, "%s/%s: cannot read the folder: %s", w->dir, rel,
                        strerror(errno));
  }
  int rc = CV_OK;
  for (;;) {
    errno = 0;
    struct dirent *e = readdir(d);
    if (!e) {
      if (errno)
        rc = cv_error_set(err, CV_EIO, NULL, 0, "%s/%s: cannot read the folder: %s", w->dir, rel,
                          strerror(errno));
      break;
    }
    const char *name = e->d_name;
    if (strcmp(name, ".") == 0 || strcmp(name, "..") == 0) continue;
    size_t nl = strlen(name), len = rel_len + (rel_len ? 1 : 0) + nl;
    char *path = rel; /* rel grows in place by "/name" and is cut back after */
    if (len <= CV_TAR_PATH_MAX) {
      if (rel_len) path[rel_len] = '/';
      memcpy(path + rel_len + (rel_len ? 1 : 0), name, nl + 1);
    }
    if (len > CV_TAR_PATH_MAX) {
      rc = cv_error_set(err, CV_EINVAL, NULL, 0,
                        "%s: '%s%s%s': a path over %d bytes in the folder (the server's limit)",
                        w->dir, rel, rel_len ? "/" : "", name, CV_TAR_PATH_MAX);
    } else if (depth + 1 > CV_TAR_WRITE_MAX_DEPTH) {
      rc = cv_error_set(err, CV_EINVAL, NULL, 0,
                        "%s: '%s': deeper than %d folders (the server's limit)", w->dir, path,
                        CV_TAR_WRITE_MAX_DEPTH);
    } else {
      struct stat st;
      if (fstatat(dirfd(d), name, &st, AT_SYMLINK_NOFOLLOW) != 0) {
        rc = cv_error_set(err, CV_EIO, NULL, 0, "%s/%s: %s", w->dir, path, strerror(errno));
      } else if (S_ISLNK(st.st_mode)) {
        rc = cv_error_set(err, CV_EINVAL, NULL, 0,
                          "%s/%s: a symbolic link: a scene upload takes regular files only "
                          "(put a copy of the file in its place)",
                          w->dir, path);
      } else if (S_ISDIR(st.st_mode)) {
        int sub = openat(dirfd(d), name, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
        if (sub < 0)
          rc = cv_error_set(err, CV_EIO, NULL, 0, "%s/%s: cannot open the folder: %s", w->dir, path,
                            strerror(errno));
        else
          rc = walk(w, sub, path, len, depth + 1, err);
      } else if (!S_ISREG(st.st_mode)) {
        rc = cv_error_set(err, CV_EINVAL, NULL, 0,
                          "%s/%s: not a regular file (a device, FIFO or socket): a scene upload "
                          "takes regular files only",
                          w->dir, path);
      } else if (ustar_split(path) < 0) {
        rc = cv_error_set(err, CV_EINVAL, NULL, 0,
                          "%s/%s: a tar (ustar) header cannot hold this path: its file name "
                          "is over %d bytes or no '/' splits it into %d + %d",
                          w->dir, path, NAME_FIELD, PREFIX_FIELD, NAME_FIELD);
      } else if ((uint64_t)st.st_size >= MAX_FILE_SIZE) {
        rc = cv_error_set(err, CV_EINVAL, NULL, 0, "%s/%s: a file of 8 GiB or more", w->dir, path);
      } else {
        rc = add_file(w, path, (uint64_t)st.st_size, err);
      }
    }
    rel[rel_len] = '\0';
    if (rc) break;
  }
  closedir(d);
  return rc;
}

static int by_path(const void *a, const void *b) {
  return strcmp(((const file_entry *)a)->path, ((const file_entry *)b)->path);
}

int cv_tar_writer_open(const char *dir, cv_tar_writer **out, cv_error *err) {
  *out = NULL;
  cv_tar_writer *w = calloc(1, sizeof *w);
  if (!w || !(w->dir = strdup(dir))) {
    free(w);
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  }
  w->fd = -1;
  w->root = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (w->root < 0) {
    int rc =
        cv_error_set(err, CV_EIO, NULL, 0, "%s: cannot open the folder: %s", dir, strerror(errno));
    cv_tar_writer_free(w);
    return rc;
  }
  int dfd = dup(w->root);
  char rel[CV_TAR_PATH_MAX + 1] = "";
  int rc = dfd < 0 ? cv_error_set(err, CV_EIO, NULL, 0, "%s: %s", dir, strerror(errno))
                   : walk(w, dfd, rel, 0, 0, err);
  if (rc) {
    cv_tar_writer_free(w);
    return rc;
  }
  if (w->count) qsort(w->files, w->count, sizeof *w->files, by_path);
  w->size = 2 * BLOCK; /* the end-of-archive blocks */
  for (size_t i = 0; i < w->count; i++) w->size += BLOCK + padded(w->files[i].size);
  *out = w;
  return CV_OK;
}

uint64_t cv_tar_writer_size(const cv_tar_writer *w) { return w->size; }
size_t cv_tar_writer_files(const cv_tar_writer *w) { return w->count; }
uint64_t cv_tar_writer_file_bytes(const cv_tar_writer *w) { return w->file_bytes; }
const char *cv_tar_writer_path(const cv_tar_writer *w, size_t i) {
  return i < w->count ? w->files[i].path : NULL;
}

static void octal(unsigned char *field, size_t width, uint64_t v) {
  char buf[32];
  snprintf(buf, sizeof buf, "%0*llo", (int)(width - 1), (unsigned long long)v);
  memcpy(field, buf, width - 1);
  field[width - 1] = '\0';
}

static void make_header(unsigned char h[BLOCK], const file_entry *f) {
  memset(h, 0, BLOCK);
  size_t len = strlen(f->path);
  long split = ustar_split(f->path); /* checked when the file was listed */
  if (split > 0) {
    memcpy(h + 345, f->path, (size_t)split);
    memcpy(h, f->path + split + 1, len - (size_t)split - 1);
  } else {
    memcpy(h, f->path, len); /* exactly 100 bytes leaves no NUL: ustar allows it */
  }
  octal(h + 100, 8, 0644);
  octal(h + 108, 8, 0);
  octal(h + 116, 8, 0);
  octal(h + 124, 12, f->size);
  octal(h + 136, 12, 0);
  h[156] = '0';
  memcpy(h + 257, "ustar", 6); /* with its NUL */
  memcpy(h + 263, "00", 2);
  octal(h + 329, 8, 0);
  octal(h + 337, 8, 0);
  memset(h + 148, ' ', 8);
  unsigned sum = 0;
  for (int i = 0; i < BLOCK; i++) sum += h[i];
  char buf[8];
  snprintf(buf, sizeof buf, "%06o", sum & 0777777u);
  memcpy(h + 148, buf, 7); /* six digits, NUL, and the space left there */
}

/* Opens member cur for its data, checking it is still what was listed. */
static int open_member(cv_tar_writer *w, cv_error *err) {
  const file_entry *f = &w->files[w->cur];
  w->fd = openat(w->root, f->path, O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
  struct stat st;
  if (w->fd < 0 || fstat(w->fd, &st) != 0)
    return cv_error_set(err, CV_EIO, NULL, 0, "%s/%s: cannot read: %s", w->dir, f->path,
                        strerror(errno));
  if (!S_ISREG(st.st_mode) || (uint64_t)st.st_size != f->size)
    return cv_error_set(err, CV_EIO, NULL, 0,
                        "%s/%s: changed while it was being uploaded (%llu bytes, now %llu)", w->dir,
                        f->path, (unsigned long long)f->size, (unsigned long long)st.st_size);
  return CV_OK;
}

long long cv_tar_writer_read(cv_tar_writer *w, void *buf, size_t n, cv_error *err) {
  unsigned char *out = buf;
  size_t done = 0;
  while (done < n && w->phase != PHASE_DONE) {
    size_t room = n - done;
    if (w->phase == PHASE_END || w->cur >= w->count) {
      w->phase = PHASE_END;
      uint64_t left = 2 * BLOCK - w->at;
      size_t k = room < left ? room : (size_t)left;
      memset(out + done, 0, k);
      done += k;
      w->at += k;
      if (w->at == 2 * BLOCK) w->phase = PHASE_DONE;
      continue;
    }
    const file_entry *f = &w->files[w->cur];
    if (w->phase == PHASE_HEADER) {
      if (w->at == 0) make_header(w->header, f);
      size_t left = BLOCK - (size_t)w->at, k = room < left ? room : left;
      memcpy(out + done, w->header + w->at, k);
      done += k;
      w->at += k;
      if (w->at == BLOCK) {
        w->phase = PHASE_DATA;
        w->at = 0;
      }
    } else if (w->phase == PHASE_DATA) {
      if (w->at == f->size) {
        if (w->fd >= 0) close(w->fd);
        w->fd = -1;
        w->phase = PHASE_PAD;
        w->at = 0;
        continue;
      }
      if (w->fd < 0) {
        int rc = open_member(w, err);
        if (rc) return rc;
      }
      uint64_t left = f->size - w->at;
      size_t k = room < left ? room : (size_t)left;
      ssize_t got = read(w->fd, out + done, k);
      if (got < 0 && errno == EINTR) continue;
      if (got <= 0)
        return cv_error_set(err, CV_EIO, NULL, 0, "%s/%s: %s", w->dir, f->path,
                            got < 0 ? strerror(errno) : "it shrank while it was being uploaded");
      done += (size_t)got;
      w->at += (uint64_t)got;
    } else { /* PHASE_PAD */
      uint64_t left = padded(f->size) - f->size - w->at;
      size_t k = room < left ? room : (size_t)left;
      memset(out + done, 0, k);
      done += k;
      w->at += k;
      if (w->at == padded(f->size) - f->size) {
        w->cur++;
        w->phase = PHASE_HEADER;
        w->at = 0;
      }
    }
  }
  return (long long)done;
}

void cv_tar_writer_free(cv_tar_writer *w) {
  if (!w) return;
  if (w->fd >= 0) close(w->fd);
  if (w->root >= 0) close(w->root);
  for (size_t i = 0; i < w->count; i++) free(w->files[i].path);
  free(w->files);
  free(w->dir);
  free(w);
}

int cv_tar_write_folder(const char *dir, unsigned char **data, size_t *len, cv_error *err) {
  *data = NULL;
  *len = 0;
  cv_tar_writer *w;
  int rc = cv_tar_writer_open(dir, &w, err);
  if (rc) return rc;
  uint64_t size = cv_tar_writer_size(w);
  unsigned char *buf = size <= SIZE_MAX ? malloc((size_t)size) : NULL;
  if (!buf) rc = cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  size_t at = 0;
  while (!rc && at < size) {
    long long k = cv_tar_writer_read(w, buf + at, (size_t)size - at, err);
    if (k < 0) rc = (int)k;
    if (k == 0) rc = cv_error_set(err, CV_EINTERNAL, NULL, 0, "the archive ended early");
    if (k > 0) at += (size_t)k;
  }
  cv_tar_writer_free(w);
  if (rc) {
    free(buf);
    return rc;
  }
  *data = buf;
  *len = (size_t)size;
  return CV_OK;
}
