/* scene_upload.c: checking and storing uploaded scenes by their SHA-256
 * (cv_scene_upload.h). */
#include "cv_scene_upload.h"
#include "cv_files.h"
#include "cv_tar.h"

#include <errno.h>
#include <fcntl.h>
#include <sodium.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define GLB_NAME "scene.glb"
#define INFO_NAME "scene.info"
#define FILES_NAME "files"

/* dir/name into buf, or CV_ELIMIT with err. */
static int join(char *buf, size_t size, const char *dir, const char *name, cv_error *err) {
  int n = snprintf(buf, size, "%s/%s", dir, name);
  if (n < 0 || (size_t)n >= size)
    return cv_error_set(err, CV_ELIMIT, dir, 0, "scene folder path too long");
  return CV_OK;
}

/* Writes a new file (O_EXCL) and syncs it. */
static int write_new_file(const char *path, const void *data, size_t len, cv_error *err) {
  int fd = open(path, O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0600);
  if (fd < 0) return cv_error_set(err, CV_EIO, path, 0, "cannot create: %s", strerror(errno));
  const unsigned char *p = data;
  int bad = 0;
  for (size_t at = 0; at < len && !bad;) {
    ssize_t w = write(fd, p + at, len - at > (1u << 30) ? (1u << 30) : len - at);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      if (w == 0) errno = ENOSPC;
      bad = 1;
    } else {
      at += (size_t)w;
    }
  }
  if (!bad && fsync(fd) != 0) bad = 1;
  int saved = errno;
  if (close(fd) != 0 && !bad) bad = 1, saved = errno;
  if (bad) return cv_error_set(err, CV_EIO, path, 0, "cannot write: %s", strerror(saved));
  return CV_OK;
}

static void sync_folder(const char *dir) {
  int fd = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  (void)fsync(fd);
  close(fd);
}

/* ---- scene.info: the counts of a stored scene ---- */

static int write_info(const char *path, const cv_scene_info *i, cv_error *err) {
  char text[600];
  int n =
      snprintf(text, sizeof text,
               "triangles %llu\nmeshes %u\nmaterials %u\ntextures %u\npunctual_lights %u\n"
               "emissive_triangles %llu\nhas_environment %d\n"
               "bounds_min %.9g %.9g %.9g\nbounds_max %.9g %.9g %.9g\n",
               (unsigned long long)i->triangles, i->meshes, i->materials, i->textures,
               i->punctual_lights, (unsigned long long)i->emissive_triangles, i->has_environment,
               (double)i->bounds_min[0], (double)i->bounds_min[1], (double)i->bounds_min[2],
               (double)i->bounds_max[0], (double)i->bounds_max[1], (double)i->bounds_max[2]);
  return write_new_file(path, text, (size_t)n, err);
}

/* Returns 0 if the file holds every count, else -1 (the caller loads the
 * scene instead). */
static int read_info(const char *path, cv_scene_info *i) {
  FILE *f = fopen(path, "r");
  if (!f) return -1;
  unsigned long long tri, emissive;
  memset(i, 0, sizeof *i);
  int got = fscanf(f,
                   "triangles %llu meshes %u materials %u textures %u punctual_lights %u "
                   "emissive_triangles %llu has_environment %d bounds_min %g %g %g "
                   "bounds_max %g %g %g",
                   &tri, &i->meshes, &i->materials, &i->textures, &i->punctual_lights, &emissive,
                   &i->has_environment, &i->bounds_min[0], &i->bounds_min[1], &i->bounds_min[2],
                   &i->bounds_max[0], &i->bounds_max[1], &i->bounds_max[2]);
  fclose(f);
  i->triangles = tri;
  i->emissive_triangles = emissive;
  return got == 13 ? 0 : -1;
}

/* ---- loading ---- */

/* Removes every "prefix" from s: the loader names files by the temporary
 * folder, the uploader knows them by their place in the upload. */
static void drop_prefix(char *s, const char *prefix) {
  size_t k = strlen(prefix);
  for (char *p = strstr(s, prefix); p; p = strstr(p, prefix)) memmove(p, p + k, strlen(p + k) + 1);
}

static int load_info(const char *main_path, const char *folder, int is_tar, cv_scene_info *info,
                     cv_error *err) {
  /* An upload is anyone's: it may read nothing outside what it brought. */
  char files[CV_SCENE_UPLOAD_PATH_MAX];
  int rc = is_tar ? join(files, sizeof files, folder, FILES_NAME, err) : CV_OK;
  if (rc) return rc;
  cv_scene_options so;
  cv_scene_options_default(&so);
  so.confine_dir = is_tar ? files : folder;
  cv_scene *scene = NULL;
  rc = cv_scene_load(main_path, &so, &scene, err);
  if (rc) {
    if (err) {
      char prefix[CV_SCENE_UPLOAD_PATH_MAX + 16];
      snprintf(prefix, sizeof prefix, "%s/" FILES_NAME "/", folder);
      drop_prefix(err->source, prefix);
      drop_prefix(err->message, prefix);
      snprintf(prefix, sizeof prefix, "%s/", folder);
      drop_prefix(err->source, prefix);
      drop_prefix(err->message, prefix);
    }
    return rc;
  }
  cv_scene_get_info(scene, info);
  cv_scene_free(scene);
  return CV_OK;
}

/* The result's paths for a scene in folder; entry_path: the scene file's
 * path in the archive (tar only). */
static int fill_paths(cv_scene_upload_result *out, const char *folder, int is_tar,
                      const char *entry_path, cv_error *err) {
  int rc = join(out->blob_path, sizeof out->blob_path, folder,
                is_tar ? CV_TAR_SCENE_ARCHIVE : GLB_NAME, err);
  if (rc) return rc;
  if (!is_tar) {
    snprintf(out->main_path, sizeof out->main_path, "%s", out->blob_path);
    snprintf(out->entry, sizeof out->entry, "%s", GLB_NAME);
    return CV_OK;
  }
  int n =
      snprintf(out->main_path, sizeof out->main_path, "%s/" FILES_NAME "/%s", folder, entry_path);
  if (n < 0 || (size_t)n >= sizeof out->main_path)
    return cv_error_set(err, CV_ELIMIT, folder, 0, "scene folder path too long");
  /* CV_TAR_PATH_MAX leaves room for the prefix. */
  snprintf(out->entry, sizeof out->entry, "%s%s", CV_TAR_SCENE_PREFIX, entry_path);
  return CV_OK;
}

/* The scene stored already in final: same bytes, so only its kind and
 * presence are checked. */
static int existing(const char *final, const void *data, size_t len, int is_tar,
                    const cv_tar_limits *lim, cv_scene_upload_result *out, cv_error *err) {
  char path[CV_SCENE_UPLOAD_PATH_MAX], entry_path[CV_TAR_PATH_MAX + 1] = "";
  struct stat st;
  int rc = join(path, sizeof path, final, is_tar ? GLB_NAME : CV_TAR_SCENE_ARCHIVE, err);
  if (rc) return rc;
  if (lstat(path, &st) == 0)
    return cv_error_set(err, CV_EINVAL, out->hex, 0,
                        "these bytes are stored already as a %s scene, not a %s one",
                        is_tar ? "glb" : "tar", is_tar ? "tar" : "glb");
  /* An archive that is stored passed these checks when it came. */
  if (is_tar) rc = cv_tar_scene_entry(data, len, lim, entry_path, sizeof entry_path, err);
  if (!rc) rc = fill_paths(out, final, is_tar, entry_path, err);
  if (rc) return rc;
  if (lstat(out->blob_path, &st) != 0 || !S_ISREG(st.st_mode) || (uint64_t)st.st_size != len)
    return cv_error_set(err, CV_EIO, out->blob_path, 0,
                        "the stored scene is damaged (missing, or not %zu bytes)", len);
  rc = join(path, sizeof path, final, INFO_NAME, err);
  if (!rc && read_info(path, &out->info) != 0)
    rc = load_info(out->main_path, final, is_tar, &out->info, err);
  if (rc) return rc;
  out->existed = 1;
  return CV_OK;
}

int cv_scene_upload_store(const char *scenes_dir, const void *data, size_t len, const char *kind,
                          uint64_t max_bytes, cv_scene_upload_result *out, cv_error *err) {
  memset(out, 0, sizeof *out);
  int is_tar = kind && strcmp(kind, "tar") == 0;
  if (!kind || (!is_tar && strcmp(kind, "glb") != 0))
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "scene upload of kind '%s': expected glb (model/gltf-binary) or tar "
                        "(application/x-tar)",
                        kind ? kind : "(none)");
  uint64_t limit = max_bytes && max_bytes < CV_WIRE_MAX_SCENE ? max_bytes : CV_WIRE_MAX_SCENE;
  if (len == 0) return cv_error_set(err, CV_EINVAL, NULL, 0, "empty scene upload");
  if ((uint64_t)len > limit)
    return cv_error_set(err, CV_ELIMIT, NULL, 0, "scene upload of %zu bytes: the limit is %llu",
                        len, (unsigned long long)limit);
  if (sodium_init() < 0) return cv_error_set(err, CV_EINTERNAL, NULL, 0, "libsodium failed");
  crypto_hash_sha256(out->hash, data, len);
  sodium_bin2hex(out->hex, sizeof out->hex, out->hash, sizeof out->hash);
  out->bytes = len;
  cv_tar_limits lim = {0};
  lim.max_bytes = limit;

  if (mkdir(scenes_dir, 0700) != 0 && errno != EEXIST)
    return cv_error_set(err, CV_EIO, scenes_dir, 0, "cannot create: %s", strerror(errno));
  char final[CV_SCENE_UPLOAD_PATH_MAX], tmp[CV_SCENE_UPLOAD_PATH_MAX];
  int rc = join(final, sizeof final, scenes_dir, out->hex, err);
  if (!rc) rc = join(tmp, sizeof tmp, scenes_dir, ".upload-XXXXXX", err);
  if (rc) return rc;
  struct stat st;
  if (lstat(final, &st) == 0) {
    if (!S_ISDIR(st.st_mode)) return cv_error_set(err, CV_EIO, final, 0, "not a folder");
    return existing(final, data, len, is_tar, &lim, out, err);
  }

  /* A tar is judged before anything is written; a glb by its load. */
  char entry_path[CV_TAR_PATH_MAX + 1] = "";
  if (is_tar) {
    rc = cv_tar_scene_entry(data, len, &lim, entry_path, sizeof entry_path, err);
    if (rc) return rc;
  }
  if (!mkdtemp(tmp))
    return cv_error_set(err, CV_EIO, scenes_dir, 0, "cannot create a temporary folder: %s",
                        strerror(errno));
  char path[CV_SCENE_UPLOAD_PATH_MAX];
  rc = join(path, sizeof path, tmp, is_tar ? CV_TAR_SCENE_ARCHIVE : GLB_NAME, err);
  if (!rc) rc = write_new_file(path, data, len, err);
  if (!rc && is_tar) {
    rc = join(path, sizeof path, tmp, FILES_NAME, err);
    if (!rc && mkdir(path, 0700) != 0)
      rc = cv_error_set(err, CV_EIO, path, 0, "cannot create: %s", strerror(errno));
    if (!rc) rc = cv_tar_extract(data, len, path, &lim, err);
  }
  if (!rc) rc = fill_paths(out, tmp, is_tar, entry_path, err);
  if (!rc) rc = load_info(out->main_path, tmp, is_tar, &out->info, err);
  if (!rc) rc = join(path, sizeof path, tmp, INFO_NAME, err);
  if (!rc) rc = write_info(path, &out->info, err);
  if (!rc) {
    sync_folder(tmp);
    if (rename(tmp, final) == 0) {
      cv_sync_parent_folder(final);
      return fill_paths(out, final, is_tar, entry_path, err);
    }
    if (errno != EEXIST && errno != ENOTEMPTY)
      rc = cv_error_set(err, CV_EIO, final, 0, "cannot rename into place: %s", strerror(errno));
  }
  cv_error ignored = {0};
  cv_tar_remove_tree(tmp, &ignored);
  if (rc) {
    cv_scene_info none = {0};
    out->info = none;
    out->blob_path[0] = out->main_path[0] = out->entry[0] = '\0';
    return rc;
  }
  /* The same bytes were stored meanwhile (another upload won the rename). */
  return existing(final, data, len, is_tar, &lim, out, err);
}
