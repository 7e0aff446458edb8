/* scene_cache.c: scenes by hash for converge-worker (cv_worker.h): scene
 * files cached on disk as CACHE/<hex of SHA-256>/<entry> (an archive scene
 * as scene.tar, extracted into files/), their download
 * from SCENE_CHUNK frames (checked against the hash before use), the scene
 * options a unit carries, and the one loaded scene the render thread keeps. */
#include "cv_worker.h"
#include "cv_files.h"
#include "cv_tar.h"

#include <errno.h>
#include <float.h>
#include <fcntl.h>
#include <jansson.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#define HEX_BYTES (2 * CV_WIRE_HASH_BYTES + 1)

static void hash_hex(const unsigned char hash[CV_WIRE_HASH_BYTES], char hex[HEX_BYTES]) {
  sodium_bin2hex(hex, HEX_BYTES, hash, CV_WIRE_HASH_BYTES);
}

int cv__entry_check(const char *entry, cv_error *err) {
  /* The entry becomes a path inside the cache: the one rule the coordinator
   * builds entries by also keeps it from climbing out of it. */
  return cv_tar_entry_parse(entry, NULL, err);
}

/* ---- scene options ---- */

/* A JSON array of exactly 3 finite numbers (finite as floats too) into v. */
static int parse_vec3(const json_t *a, const char *what, float v[3], cv_error *err) {
  if (!json_is_array(a) || json_array_size(a) != 3)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "scene options: %s must be [x, y, z]", what);
  for (size_t i = 0; i < 3; i++) {
    const json_t *x = json_array_get(a, i);
    double d = json_is_number(x) ? json_number_value(x) : NAN;
    if (!isfinite(d) || fabs(d) > FLT_MAX)
      return cv_error_set(err, CV_EINVAL, NULL, 0, "scene options: %s must hold 3 finite numbers",
                          what);
    v[i] = (float)d;
  }
  return CV_OK;
}

static void cross3(const float a[3], const float b[3], float out[3]) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}

static float dot3(const float a[3], const float b[3]) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* "camera": {"position", "target", "up"?, "fov"?}. What can be judged
 * without the scene is judged here, so a bad camera fails its unit before
 * any download; an up left to the scene is checked when applied. */
static int parse_camera(const json_t *o, cv__unit_camera *c, cv_error *err) {
  memset(c, 0, sizeof *c);
  if (!json_is_object(o))
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "scene options: \"camera\" must be an object with \"position\" and "
                        "\"target\"");
  int has_position = 0, has_target = 0, rc = CV_OK;
  const char *key;
  json_t *v;
  json_object_foreach((json_t *)o, key, v) {
    if (strcmp(key, "position") == 0) {
      rc = parse_vec3(v, "\"camera\" \"position\"", c->position, err);
      has_position = 1;
    } else if (strcmp(key, "target") == 0) {
      rc = parse_vec3(v, "\"camera\" \"target\"", c->target, err);
      has_target = 1;
    } else if (strcmp(key, "up") == 0) {
      rc = parse_vec3(v, "\"camera\" \"up\"", c->up, err);
      c->has_up = 1;
    } else if (strcmp(key, "fov") == 0) {
      double d = json_is_number(v) ? json_number_value(v) : NAN;
      if (!(d > 0.0 && d < 180.0))
        rc = cv_error_set(err, CV_EINVAL, NULL, 0,
                          "scene options: \"camera\" \"fov\" must be a number of degrees in "
                          "(0, 180)");
      c->fov = (float)d;
      c->has_fov = 1;
    } else {
      rc = cv_error_set(err, CV_EINVAL, NULL, 0,
                        "scene options: unknown key \"camera\" \"%.64s\" (there are position, "
                        "target, up, fov)",
                        key);
    }
    if (rc) return rc;
  }
  if (!has_position || !has_target)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "scene options: \"camera\" needs both \"position\" and \"target\"");
  float f[3] = {c->target[0] - c->position[0], c->target[1] - c->position[1],
                c->target[2] - c->position[2]};
  if (!(dot3(f, f) > 0.0f) || !isfinite(dot3(f, f)))
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "scene options: \"camera\" \"target\" must differ from its \"position\" "
                        "(finitely)");
  if (c->has_up) {
    float x[3];
    cross3(f, c->up, x);
    if (!(dot3(c->up, c->up) > 0.0f) || !(dot3(x, x) > 1e-12f * dot3(f, f) * dot3(c->up, c->up)))
      return cv_error_set(err, CV_EINVAL, NULL, 0,
                          "scene options: \"camera\" \"up\" must be non-zero and not along the "
                          "view direction (target - position)");
  }
  c->set = 1;
  return CV_OK;
}

int cv__unit_options_parse(const char *json, cv__unit_options *out, cv_error *err) {
  memset(out, 0, sizeof *out);
  out->camera_index = 0;
  out->environment = CV_ENV_AUTO;
  out->env_color[0] = out->env_color[1] = out->env_color[2] = 1.0f;
  if (json[strspn(json, " \t\r\n")] == '\0') return CV_OK;
  json_error_t je;
  json_t *root = json_loads(json, JSON_REJECT_DUPLICATES, &je);
  if (!root)
    return cv_error_set(err, CV_EPARSE, NULL, 0, "scene options: %s (line %d, column %d)", je.text,
                        je.line, je.column);
  int rc = CV_OK, has_color = 0;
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
      else if (strcmp(s, "constant") == 0)
        out->environment = CV_ENV_CONSTANT;
      else {
        rc = cv_error_set(err, CV_EINVAL, NULL, 0,
                          "scene options: \"environment\" must be \"auto\", \"none\", \"sky\" or "
                          "\"constant\"");
        goto done;
      }
    } else if (strcmp(key, "env_color") == 0) {
      rc = parse_vec3(v, "\"env_color\"", out->env_color, err);
      if (!rc && (out->env_color[0] < 0 || out->env_color[1] < 0 || out->env_color[2] < 0))
        rc = cv_error_set(err, CV_EINVAL, NULL, 0, "scene options: \"env_color\" must be >= 0");
      if (rc) goto done;
      has_color = 1;
    } else if (strcmp(key, "camera") == 0) {
      rc = parse_camera(v, &out->camera, err);
      if (rc) goto done;
    } else {
      rc = cv_error_set(err, CV_EINVAL, NULL, 0, "scene options: unknown key \"%.64s\"", key);
      goto done;
    }
  }
  if (has_color && out->environment != CV_ENV_CONSTANT)
    rc = cv_error_set(err, CV_EINVAL, NULL, 0,
                      "scene options: \"env_color\" needs \"environment\": \"constant\"");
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
  /* Every entry of an archive scene shares the one blob of its bytes. */
  const char *name = strchr(entry, '/') ? CV_TAR_SCENE_ARCHIVE : entry;
  int n = snprintf(buf, size, "%s/%s/%s", dir, hex, name);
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

/* ---- archive scenes ---- */

/* Extracts the blob (mapped read-only: archive scenes run to 2 GiB) into a
 * fresh folder beside files and renames it to files when whole. */
static int extract_blob(const char *blob, const char *files, cv_error *err) {
  int fd = open(blob, O_RDONLY | O_CLOEXEC);
  if (fd < 0) return cv_error_set(err, CV_EIO, blob, 0, "cannot open: %s", strerror(errno));
  struct stat st;
  if (fstat(fd, &st) != 0 || st.st_size <= 0 || (uint64_t)st.st_size > CV_WIRE_MAX_SCENE) {
    close(fd);
    return cv_error_set(err, CV_EIO, blob, 0, "not a scene archive of 1 to %llu bytes",
                        (unsigned long long)CV_WIRE_MAX_SCENE);
  }
  size_t len = (size_t)st.st_size;
  void *map = mmap(NULL, len, PROT_READ, MAP_PRIVATE, fd, 0);
  int saved = errno;
  close(fd);
  if (map == MAP_FAILED)
    return cv_error_set(err, CV_EIO, blob, 0, "cannot map: %s", strerror(saved));
  char tmp[PATH_MAX];
  int rc = CV_OK;
  if (snprintf(tmp, sizeof tmp, "%s.tmp-XXXXXX", files) >= (int)sizeof tmp)
    rc = cv_error_set(err, CV_ELIMIT, files, 0, "scene cache path too long");
  else if (!mkdtemp(tmp))
    rc = cv_error_set(err, CV_EIO, files, 0, "cannot create a folder beside it: %s",
                      strerror(errno));
  if (rc) {
    munmap(map, len);
    return rc;
  }
  /* The same limits as the coordinator's upload, which checked this very
   * archive: only a damaged cache fails here. */
  cv_tar_limits lim = {0};
  lim.max_bytes = CV_WIRE_MAX_SCENE;
  rc = cv_tar_extract(map, len, tmp, &lim, err);
  munmap(map, len);
  if (!rc) {
    if (rename(tmp, files) == 0) {
      cv_sync_parent_folder(files);
      return CV_OK;
    }
    /* Another worker sharing this cache finished first: its tree is as good. */
    if (errno != EEXIST && errno != ENOTEMPTY)
      rc = cv_error_set(err, CV_EIO, files, 0, "cannot rename into place: %s", strerror(errno));
  }
  cv_tar_remove_tree(tmp, NULL);
  return rc;
}

int cv__cache_scene_file(const char *dir, const unsigned char hash[CV_WIRE_HASH_BYTES],
                         const char *entry, char *path, size_t size, cv_error *err) {
  const char *inner = NULL;
  int rc = cv_tar_entry_parse(entry, &inner, err);
  if (rc) return rc;
  char blob[PATH_MAX], files[PATH_MAX], hex[HEX_BYTES];
  if (cv__cache_path(dir, hash, entry, blob, sizeof blob))
    return cv_error_set(err, CV_ELIMIT, dir, 0, "scene cache path too long");
  if (!inner) {
    if (snprintf(path, size, "%s", blob) >= (int)size)
      return cv_error_set(err, CV_ELIMIT, dir, 0, "scene cache path too long");
    return CV_OK;
  }
  hash_hex(hash, hex);
  int n = snprintf(files, sizeof files, "%s/%s/files", dir, hex);
  int m = snprintf(path, size, "%s/%s", files, inner);
  if (n >= (int)sizeof files || m < 0 || (size_t)m >= size)
    return cv_error_set(err, CV_ELIMIT, dir, 0, "scene cache path too long");
  struct stat st;
  if (lstat(files, &st) == 0) {
    /* files/ is renamed into place only once whole. */
    if (S_ISDIR(st.st_mode)) return CV_OK;
    return cv_error_set(err, CV_EIO, files, 0, "not a folder");
  }
  return extract_blob(blob, files, err);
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

static int same_load(const cv__loaded_scene *ls, const unsigned char hash[CV_WIRE_HASH_BYTES],
                     const char *entry, const cv__unit_options *o) {
  return ls->valid && memcmp(ls->hash, hash, CV_WIRE_HASH_BYTES) == 0 &&
         strcmp(ls->entry, entry) == 0 && ls->options.camera_index == o->camera_index &&
         ls->options.environment == o->environment &&
         memcmp(ls->options.env_color, o->env_color, sizeof o->env_color) == 0;
}

static int same_camera(const cv__unit_camera *a, const cv__unit_camera *b) {
  if (a->set != b->set) return 0;
  if (!a->set) return 1;
  return memcmp(a->position, b->position, sizeof a->position) == 0 &&
         memcmp(a->target, b->target, sizeof a->target) == 0 && a->has_up == b->has_up &&
         (!a->has_up || memcmp(a->up, b->up, sizeof a->up) == 0) && a->has_fov == b->has_fov &&
         (!a->has_fov || a->fov == b->fov);
}

/* Gives the loaded scene the unit's camera: its own, or the override on
 * top of its own (position, forward = target - position, up, fov). */
static int apply_camera(cv__loaded_scene *ls, const cv__unit_camera *c, cv_error *err) {
  if (same_camera(&ls->options.camera, c)) return CV_OK;
  cv_camera cam = ls->file_camera;
  if (c->set) {
    for (int i = 0; i < 3; i++) {
      cam.position[i] = c->position[i];
      cam.forward[i] = c->target[i] - c->position[i];
      if (c->has_up) cam.up[i] = c->up[i];
    }
    if (c->has_fov) cam.vfov_degrees = c->fov;
  }
  cv_error e = {0};
  if (cv_scene_set_camera(ls->scene, &cam, &e)) {
    /* parse_camera judged everything but the scene's own up. */
    if (c->set && !c->has_up)
      cv_error_set(err, CV_EINVAL, NULL, 0,
                   "scene options: \"camera\" looks along the scene camera's up [%g, %g, %g]; "
                   "give an \"up\"",
                   (double)cam.up[0], (double)cam.up[1], (double)cam.up[2]);
    else
      cv_error_set(err, CV_EINVAL, NULL, 0, "scene options: \"camera\": %s", e.message);
    return CV__SCENE_CAMERA_FAILED;
  }
  ls->options.camera = *c;
  return CV_OK;
}

/* The loader names files by their cache path; the coordinator knows them
 * by the entry, or inside an archive by "scene.tar/PATH". */
static void name_failure(cv_error *e, const char *cache_dir,
                         const unsigned char hash[CV_WIRE_HASH_BYTES], const char *entry) {
  char files[PATH_MAX], hex[HEX_BYTES], source[sizeof e->source];
  hash_hex(hash, hex);
  int n = snprintf(files, sizeof files, "%s/%s/files/", cache_dir, hex);
  if (strchr(entry, '/') && n > 0 && n < (int)sizeof files &&
      strncmp(e->source, files, (size_t)n) == 0) {
    snprintf(source, sizeof source, "%s%s", CV_TAR_SCENE_PREFIX, e->source + n);
    memcpy(e->source, source, sizeof source);
  } else {
    snprintf(e->source, sizeof e->source, "%s", entry);
  }
}

int cv__loaded_scene_get(cv__loaded_scene *ls, const char *cache_dir,
                         const unsigned char hash[CV_WIRE_HASH_BYTES], const char *entry,
                         const cv__unit_options *options, int threads, const cv_scene **out,
                         cv_error *err) {
  *out = NULL;
  if (same_load(ls, hash, entry, options)) {
    if (!ls->scene) {
      if (err) *err = ls->failure;
      return ls->failure.code;
    }
  } else {
    /* Free the old scene first: two large scenes need not fit at once. */
    cv__loaded_scene_free(ls);
    ls->valid = 1;
    memcpy(ls->hash, hash, CV_WIRE_HASH_BYTES);
    snprintf(ls->entry, sizeof ls->entry, "%s", entry);
    ls->options = *options;
    memset(&ls->options.camera, 0, sizeof ls->options.camera); /* the scene's own, once loaded */
    cv_error_clear(&ls->failure);

    char path[PATH_MAX];
    cv_scene_options so;
    cv_scene_options_default(&so);
    so.camera_index = options->camera_index;
    so.environment = options->environment;
    memcpy(so.env_color, options->env_color, sizeof so.env_color);
    so.embree_threads = threads;
    int rc;
    if (has_suffix(entry, ".builtin") && !strchr(entry, '/')) {
      rc = cv__cache_path(cache_dir, hash, entry, path, sizeof path);
      if (rc) cv_error_set(&ls->failure, rc, NULL, 0, "scene cache path too long");
      char name[128];
      if (!rc) rc = read_builtin_name(path, name, sizeof name, &ls->failure);
      if (!rc) rc = cv_scene_load(name, &so, &ls->scene, &ls->failure);
    } else {
      /* A scene from the farm may read nothing outside its own files. */
      char confine[PATH_MAX], hex[HEX_BYTES];
      hash_hex(hash, hex);
      int n = snprintf(confine, sizeof confine, "%s/%s%s", cache_dir, hex,
                       strchr(entry, '/') ? "/files" : "");
      so.confine_dir = confine;
      rc = n < 0 || (size_t)n >= sizeof confine
               ? cv_error_set(&ls->failure, CV_ELIMIT, NULL, 0, "scene cache path too long")
               : cv__cache_scene_file(cache_dir, hash, entry, path, sizeof path, &ls->failure);
      if (!rc) rc = cv_scene_load(path, &so, &ls->scene, &ls->failure);
    }
    if (rc) {
      name_failure(&ls->failure, cache_dir, hash, entry);
      ls->failure.code = rc;
      if (err) *err = ls->failure;
      return rc;
    }
    cv_scene_camera(ls->scene, &ls->file_camera);
  }
  int rc = apply_camera(ls, &options->camera, err);
  if (rc) return rc;
  *out = ls->scene;
  return CV_OK;
}
