/* scene_cache.c: scenes by hash for converge-worker (cv_worker.h): scene
 * files cached on disk as CACHE/<hex of SHA-256>/<entry>, their download
 * from SCENE_CHUNK frames (checked against the hash before use), the scene
 * options a unit carries, and the one loaded scene the render thread keeps. */
#include "cv_worker.h"
#include "cv_files.h"

#include <errno.h>
#include <fcntl.h>
#include <jansson.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#define HEX_BYTES (2 * CV_WIRE_HASH_BYTES + 1)

static void hash_hex(const unsigned char hash[CV_WIRE_HASH_BYTES], char hex[HEX_BYTES]) {
  sodium_bin2hex(hex, HEX_BYTES, hash, CV_WIRE_HASH_BYTES);
}

int cv__entry_check(const char *entry, cv_error *err) {
  /* The entry becomes a file name inside the cache: it must not climb out of
   * it, nor hide as (or collide with) a dot file. */
  if (!entry[0] || entry[0] == '.' || strchr(entry, '/'))
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "scene entry '%.255s' is not a plain file name (no '/', no leading '.')",
                        entry);
  return CV_OK;
}

/* ---- scene options ---- */

int cv__unit_options_parse(const char *json, cv__unit_options *out, cv_error *err) {
  out->camera_index = 0;
  out->environment = CV_ENV_AUTO;
  if (json[strspn(json, " \t\r\n")] == '\0') return CV_OK;
  json_error_t je;
  json_t *root = json_loads(json, JSON_REJECT_DUPLICATES, &je);
  if (!root)
    return cv_error_set(err, CV_EPARSE, NULL, 0, "scene options: %s (line %d, column %d)", je.text,
                        je.line, je.column);
  int rc = CV_OK;
  const char *key;
  json_t *v;
  if (!json_is_object(root)) {
    rc = cv_error_set(err, CV_EINVAL, NULL, 0, "scene options: not a JSON object");
    goto done;
  }
  json_object_foreach(root, key, v) {
    if (strcmp(key, "camera_index") == 0) {
      if (!json_is_integer(v) || json_integer_value(v) < 0 || json_integer_value(v) > INT_MAX) {
        rc = cv_error_set(err, CV_EINVAL, NULL, 0,
                          "scene options: \"camera_index\" must be an integer >= 0");
        goto done;
      }
      out->camera_index = (int)json_integer_value(v);
    } else if (strcmp(key, "environment") == 0) {
      const char *s = json_is_string(v) ? json_string_value(v) : "";
      if (strcmp(s, "auto") == 0)
        out->environment = CV_ENV_AUTO;
      else if (strcmp(s, "none") == 0)
        out->environment = CV_ENV_NONE;
      else if (strcmp(s, "sky") == 0)
        out->environment = CV_ENV_SKY;
      else {
        rc = cv_error_set(err, CV_EINVAL, NULL, 0,
                          "scene options: \"environment\" must be \"auto\", \"none\" or \"sky\"");
        goto done;
      }
    } else {
      rc = cv_error_set(err, CV_EINVAL, NULL, 0, "scene options: unknown key \"%.64s\"", key);
      goto done;
    }
  }
done:
  json_decref(root);
  return rc;
}

/* ---- files ---- */

/* mkdir -p, private: the cache holds the farm's scenes. */
static int make_dirs(const char *path, cv_error *err) {
  char buf[PATH_MAX];
  if (snprintf(buf, sizeof buf, "%s", path) >= (int)sizeof buf)
    return cv_error_set(err, CV_ELIMIT, path, 0, "path too long");
  for (char *p = buf + 1;; p++) {
    if (*p != '/' && *p != '\0') continue;
    char c = *p;
    *p = '\0';
    if (mkdir(buf, 0700) != 0 && errno != EEXIST)
      return cv_error_set(err, CV_EIO, buf, 0, "cannot create directory: %s", strerror(errno));
    *p = c;
    if (c == '\0') break;
  }
  struct stat st;
  if (stat(buf, &st) != 0 || !S_ISDIR(st.st_mode))
    return cv_error_set(err, CV_EIO, path, 0, "not a directory");
  return CV_OK;
}

int cv__cache_init(cv__scene_cache *c, const char *dir, cv_error *err) {
  memset(c, 0, sizeof *c);
  c->fd = -1;
  int rc = make_dirs(dir, err);
  if (rc) return rc;
  c->dir = strdup(dir);
  if (!c->dir) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  return CV_OK;
}

void cv__cache_free(cv__scene_cache *c) {
  cv__cache_abort(c);
  free(c->dir);
  c->dir = NULL;
}

int cv__cache_path(const char *dir, const unsigned char hash[CV_WIRE_HASH_BYTES], const char *entry,
                   char *buf, size_t size) {
  char hex[HEX_BYTES];
  hash_hex(hash, hex);
  int n = snprintf(buf, size, "%s/%s/%s", dir, hex, entry);
  return n < 0 || (size_t)n >= size ? CV_ELIMIT : CV_OK;
}

int cv__cache_has(const cv__scene_cache *c, const unsigned char hash[CV_WIRE_HASH_BYTES],
                  const char *entry, uint64_t bytes) {
  char path[PATH_MAX];
  struct stat st;
  /* Files are renamed into place only after their hash was checked, so the
   * size is the only thing left to go wrong (someone truncating the cache). */
  return cv__cache_path(c->dir, hash, entry, path, sizeof path) == CV_OK && stat(path, &st) == 0 &&
         S_ISREG(st.st_mode) && (uint64_t)st.st_size == bytes;
}

void cv__cache_abort(cv__scene_cache *c) {
  if (c->fd >= 0) close(c->fd);
  c->fd = -1;
  if (c->downloading && c->part_path) unlink(c->part_path);
  free(c->part_path);
  free(c->final_path);
  c->part_path = c->final_path = NULL;
  c->downloading = 0;
}

int cv__cache_begin(cv__scene_cache *c, const unsigned char hash[CV_WIRE_HASH_BYTES],
                    const char *entry, uint64_t total, cv_error *err) {
  cv__cache_abort(c);
  char path[PATH_MAX], hexdir[PATH_MAX], hex[HEX_BYTES];
  hash_hex(hash, hex);
  if (snprintf(hexdir, sizeof hexdir, "%s/%s", c->dir, hex) >= (int)sizeof hexdir ||
      cv__cache_path(c->dir, hash, entry, path, sizeof path - 8))
    return cv_error_set(err, CV_ELIMIT, c->dir, 0, "scene cache path too long");
  if (mkdir(hexdir, 0700) != 0 && errno != EEXIST)
    return cv_error_set(err, CV_EIO, hexdir, 0, "cannot create directory: %s", strerror(errno));
  c->final_path = strdup(path);
  size_t n = strlen(path) + sizeof ".part";
  c->part_path = malloc(n);
  if (!c->final_path || !c->part_path) {
    cv__cache_abort(c);
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  }
  snprintf(c->part_path, n, "%s.part", path);
  c->fd = open(c->part_path, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (c->fd < 0) {
    int rc = cv_error_set(err, CV_EIO, c->part_path, 0, "cannot create: %s", strerror(errno));
    cv__cache_abort(c);
    return rc;
  }
  c->downloading = 1;
  memcpy(c->hash, hash, CV_WIRE_HASH_BYTES);
  c->total = total;
  c->received = 0;
  crypto_hash_sha256_init(&c->sha);
  return CV_OK;
}

static int finish(cv__scene_cache *c, cv_error *err) {
  unsigned char got[CV_WIRE_HASH_BYTES];
  crypto_hash_sha256_final(&c->sha, got);
  int rc = CV_OK;
  if (memcmp(got, c->hash, CV_WIRE_HASH_BYTES) != 0) {
    char want_hex[HEX_BYTES], got_hex[HEX_BYTES];
    hash_hex(c->hash, want_hex);
    hash_hex(got, got_hex);
    rc = cv_error_set(err, CV_EPARSE, NULL, 0,
                      "scene %s: its %llu bytes received have the SHA-256 %s", want_hex,
                      (unsigned long long)c->total, got_hex);
  } else {
    int bad = fsync(c->fd) != 0;
    int saved = errno;
    if (close(c->fd) != 0 && !bad) {
      bad = 1;
      saved = errno;
    }
    c->fd = -1;
    if (bad)
      rc = cv_error_set(err, CV_EIO, c->part_path, 0, "cannot write: %s", strerror(saved));
    else if (rename(c->part_path, c->final_path) != 0)
      rc = cv_error_set(err, CV_EIO, c->final_path, 0, "cannot rename into place: %s",
                        strerror(errno));
    else {
      cv_sync_parent_folder(c->final_path);
      c->downloading = 0; /* nothing left to unlink */
    }
  }
  cv__cache_abort(c);
  return rc;
}

int cv__cache_chunk(cv__scene_cache *c, const cv_msg_scene_chunk *chunk, int *done, cv_error *err) {
  *done = 0;
  if (!c->downloading)
    return cv_error_set(err, CV_EPARSE, NULL, 0, "SCENE_CHUNK for no scene being received");
  int rc = CV_OK;
  if (memcmp(chunk->hash, c->hash, CV_WIRE_HASH_BYTES) != 0)
    rc = cv_error_set(err, CV_EPARSE, NULL, 0,
                      "SCENE_CHUNK for another scene than the one requested");
  else if (chunk->total != c->total)
    rc = cv_error_set(err, CV_EPARSE, NULL, 0,
                      "SCENE_CHUNK gives the scene %llu bytes, its unit %llu",
                      (unsigned long long)chunk->total, (unsigned long long)c->total);
  else if (chunk->offset != c->received)
    rc = cv_error_set(err, CV_EPARSE, NULL, 0,
                      "SCENE_CHUNK at offset %llu, expected %llu (chunks come in offset order)",
                      (unsigned long long)chunk->offset, (unsigned long long)c->received);
  if (rc) {
    cv__cache_abort(c);
    return rc;
  }
  for (uint32_t at = 0; at < chunk->length;) {
    ssize_t n = write(c->fd, chunk->data + at, chunk->length - at);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      rc = cv_error_set(err, CV_EIO, c->part_path, 0, "cannot write: %s",
                        n < 0 ? strerror(errno) : "no space");
      cv__cache_abort(c);
      return rc;
    }
    at += (uint32_t)n;
  }
  crypto_hash_sha256_update(&c->sha, chunk->data, chunk->length);
  c->received += chunk->length;
  if (c->received < c->total) return CV_OK;
  rc = finish(c, err);
  if (!rc) *done = 1;
  return rc;
}

/* ---- the loaded scene ---- */

void cv__loaded_scene_free(cv__loaded_scene *ls) {
  cv_scene_free(ls->scene);
  memset(ls, 0, sizeof *ls);
}

static int has_suffix(const char *s, const char *suffix) {
  size_t n = strlen(s), k = strlen(suffix);
  return n >= k && strcasecmp(s + n - k, suffix) == 0;
}

/* The name in a NAME.builtin file: its text, without one trailing newline.
 * Only a bare name is accepted: cv_scene_load would open anything with a
 * '/' or '.' as a file. */
static int read_builtin_name(const char *path, char *name, size_t size, cv_error *err) {
  FILE *f = fopen(path, "rb");
  if (!f) return cv_error_set(err, CV_EIO, NULL, 0, "cannot open: %s", strerror(errno));
  size_t n = fread(name, 1, size, f);
  fclose(f);
  if (n == size) return cv_error_set(err, CV_EPARSE, NULL, 0, "not a built-in scene name");
  name[n] = '\0';
  if (n && name[n - 1] == '\n') name[--n] = '\0';
  if (n && name[n - 1] == '\r') name[--n] = '\0';
  int ok = n > 0;
  for (size_t i = 0; i < n; i++)
    ok &= name[i] > ' ' && name[i] < 0x7f && name[i] != '/' && name[i] != '.';
  if (!ok) return cv_error_set(err, CV_EPARSE, NULL, 0, "not a built-in scene name");
  return CV_OK;
}

int cv__loaded_scene_get(cv__loaded_scene *ls, const char *cache_dir,
                         const unsigned char hash[CV_WIRE_HASH_BYTES], const char *entry,
                         const cv__unit_options *options, int threads, const cv_scene **out,
                         cv_error *err) {
  *out = NULL;
  if (ls->valid && memcmp(ls->hash, hash, CV_WIRE_HASH_BYTES) == 0 &&
      strcmp(ls->entry, entry) == 0 && ls->options.camera_index == options->camera_index &&
      ls->options.environment == options->environment) {
    if (ls->scene) {
      *out = ls->scene;
      return CV_OK;
    }
    if (err) *err = ls->failure;
    return ls->failure.code;
  }
  /* Free the old scene first: two large scenes need not fit at once. */
  cv__loaded_scene_free(ls);
  ls->valid = 1;
  memcpy(ls->hash, hash, CV_WIRE_HASH_BYTES);
  snprintf(ls->entry, sizeof ls->entry, "%s", entry);
  ls->options = *options;
  cv_error_clear(&ls->failure);

  char path[PATH_MAX];
  int rc = cv__cache_path(cache_dir, hash, entry, path, sizeof path);
  cv_scene_options so;
  cv_scene_options_default(&so);
  so.camera_index = options->camera_index;
  so.environment = options->environment;
  so.embree_threads = threads;
  if (rc) {
    cv_error_set(&ls->failure, rc, NULL, 0, "scene cache path too long");
  } else if (has_suffix(entry, ".builtin")) {
    char name[128];
    rc = read_builtin_name(path, name, sizeof name, &ls->failure);
    if (!rc) rc = cv_scene_load(name, &so, &ls->scene, &ls->failure);
  } else {
    rc = cv_scene_load(path, &so, &ls->scene, &ls->failure);
  }
  if (rc) {
    /* The coordinator knows the scene by its entry, not by our cache path. */
    snprintf(ls->failure.source, sizeof ls->failure.source, "%s", entry);
    ls->failure.code = rc;
    if (err) *err = ls->failure;
    return rc;
  }
  *out = ls->scene;
  return CV_OK;
}
