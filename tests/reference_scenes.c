/* reference_scenes.c: the reference scenes' table, the reference key, and
 * the committed / cached / rendered references (reference_scenes.h), for the
 * accuracy tests and bench/bench_denoise.c alike. */
#include "reference_scenes.h"

#include "cv_film.h"
#include "cv_image.h"
#include "cv_monotonic.h"

#include <dirent.h>
#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#define SIDE CV_REFERENCE_SIDE
#define PATH_SIZE CV_REFERENCE_PATH_MAX
#define KEY_ATTRIBUTE "converge:reference_key"
/* Bump when the meaning of a reference changes in a way the hashed inputs
 * do not show (what is stored, how the key is made). The text is hashed, so
 * it keeps its old wording: changing it would stale every committed
 * reference. */
#define KEY_VERSION "converge test reference v1"

/* The renderer's sources the key hashes, relative to the source root (the
 * relative name is hashed too, so a key is the same in every checkout). A
 * change to any of these files stales every reference; a file outside them
 * does not, so list only what decides an image.
 *
 * The renderer is worker/scene/ (the loaders) and worker/render/ (the
 * path tracer); the worker process in worker/ itself changes no image, so
 * it is left out.
 * Rows are hashed in this order. */
typedef struct key_source {
  const char *path;
  int is_dir;    /* else one file */
  int recursive; /* directories: their subdirectories too */
  int c_only;    /* directories: only the .c and .h files */
} key_source;
static const key_source key_sources[] = {
    {"worker/scene", 1, 1, 1},
    {"worker/render", 1, 1, 1},
    /* Only the moments of proto/: the rest is protocol code that grows
     * without changing an image. */
    {"proto/cv_moments.h", 0, 0, 0},
    {"proto/moments.c", 0, 0, 0},
};
enum { NUM_KEY_SOURCES = sizeof key_sources / sizeof key_sources[0] };

/* The OBJ Cornell boxes have no camera: look along -Z at the box centre
 * (y = 1.0 for the original, whose box is 1.99 high; 0.8 for the sphere
 * variant, 1.59 high), as the other Cornell boxes frame it. */
#define VIEW(py, ty) \
  1, {0.0f, py, 3.2f}, {0.0f, ty, 0.0f}, { 0.0f, 1.0f, 0.0f }
#define OWN_VIEW \
  0, {0}, {0}, { 0 }
// clang-format off
static const cv_ref_scene scenes[] = {
    /* name, path, builtin, camera index, view, fov, reference spp, cornell */
    {"cornell-box", "cornell-box", 1, 0, OWN_VIEW, 0.0f, 8192, 1},
    {"cornell-original", "cornell-original/CornellBox-Original.obj", 0, 0, VIEW(1.0f, 1.0f), 39.3f, 8192, 1},
    {"cornell-sphere", "cornell-sphere/CornellBox-Sphere.obj", 0, 0, VIEW(0.8f, 0.8f), 39.3f, 4096, 1},
    {"embree-cornell-box", "embree-cornell-box/cornell_box.obj", 0, 0, OWN_VIEW, 39.3f, 4096, 1},
    {"cornell-box-emissive-gltf", "cornell-box-emissive-gltf/CornellBox.glb", 0, 0, OWN_VIEW, 0.0f, 8192, 1},
    {"toy-car", "toy-car/glTF/ToyCar.gltf", 0, 2, OWN_VIEW, 0.0f, 4096, 0},
    {"lights-punctual-lamp", "lights-punctual-lamp/glTF/LightsPunctualLamp.gltf", 0, 0, OWN_VIEW, 0.0f, 8192, 0},
    {"metal-rough-spheres", "metal-rough-spheres/MetalRoughSpheresNoTextures.glb", 0, 0, OWN_VIEW, 0.0f, 8192, 0},
    {"stanford-bunny", "stanford-bunny/stanford-bunny.obj", 0, 0, OWN_VIEW, 0.0f, 8192, 0},
    /* Ours (scenes/gap-room): lit only through a ceiling gap, so most pixels
     * are still 0 at 64 spp; 16384 spp because its paths find light rarely. */
    {"gap-room", "gap-room/gap-room.gltf", 0, 0, OWN_VIEW, 0.0f, 16384, 0},
};
// clang-format on
enum { NUM_SCENES = sizeof scenes / sizeof scenes[0] };

const cv_ref_scene *cv_ref_scenes(size_t *count) {
  if (count) *count = NUM_SCENES;
  return scenes;
}

const cv_ref_scene *cv_ref_scene_find(const char *name) {
  for (size_t i = 0; name && i < NUM_SCENES; i++)
    if (strcmp(scenes[i].name, name) == 0) return &scenes[i];
  return NULL;
}

/* ---- where things are ---- */

static int join(char *out, size_t size, cv_error *err, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
static int join(char *out, size_t size, cv_error *err, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  int n = vsnprintf(out, size, fmt, ap);
  va_end(ap);
  if (n < 0 || (size_t)n >= size)
    return cv_error_set(err, CV_ELIMIT, NULL, 0, "reference: path too long (%s...)", out);
  return CV_OK;
}

int cv_ref_paths_init(cv_ref_paths *p, const char *source_root, const char *scenes_dir,
                      const char *committed_dir, const char *cache_dir, cv_error *err) {
  memset(p, 0, sizeof *p);
  int rc = join(p->source_root, sizeof p->source_root, err, "%s", source_root);
  if (rc == CV_OK)
    rc = scenes_dir && scenes_dir[0]
             ? join(p->scenes_dir, sizeof p->scenes_dir, err, "%s", scenes_dir)
             : join(p->scenes_dir, sizeof p->scenes_dir, err, "%s/scenes", source_root);
  if (rc == CV_OK)
    rc = join(p->committed_dir, sizeof p->committed_dir, err, "%s",
              committed_dir ? committed_dir : "");
  if (rc == CV_OK) rc = join(p->cache_dir, sizeof p->cache_dir, err, "%s", cache_dir);
  return rc;
}

int cv_ref_paths_from_test_env(cv_ref_paths *p, const char *cache_dir, cv_error *err) {
  const char *data = getenv("CV_TEST_DATA");
  if (!data || !data[0]) data = "tests/data";
  char root[PATH_SIZE], committed[PATH_SIZE];
  int rc = join(root, sizeof root, err, "%s/../..", data);
  if (rc == CV_OK) rc = join(committed, sizeof committed, err, "%s/references", data);
  return rc ? rc : cv_ref_paths_init(p, root, getenv("CV_SCENES"), committed, cache_dir, err);
}

static int committed_path(const cv_ref_paths *p, const cv_ref_scene *rs, char *out, size_t size,
                          cv_error *err) {
  return join(out, size, err, "%s/%s.exr", p->committed_dir, rs->name);
}

static int scene_file(const cv_ref_paths *p, const cv_ref_scene *rs, char *out, size_t size,
                      cv_error *err) {
  if (rs->builtin) return join(out, size, err, "%s", rs->path);
  return join(out, size, err, "%s/%s", p->scenes_dir, rs->path);
}

static int mkdir_p(const char *dir, cv_error *err) {
  char path[PATH_SIZE];
  int rc = join(path, sizeof path, err, "%s", dir);
  if (rc) return rc;
  for (char *s = path + 1; *s; s++)
    if (*s == '/') {
      *s = '\0';
      if (mkdir(path, 0777) != 0 && errno != EEXIST) break;
      *s = '/';
    }
  if (mkdir(dir, 0777) != 0 && errno != EEXIST)
    return cv_error_set(err, CV_EIO, dir, 0, "cannot create the directory: %s", strerror(errno));
  return CV_OK;
}

/* ---- the scene ---- */

int cv_ref_scene_load(const cv_ref_paths *p, const cv_ref_scene *rs, cv_scene **out,
                      cv_render_settings *settings, cv_error *err) {
  *out = NULL;
  char path[PATH_SIZE];
  int rc = scene_file(p, rs, path, sizeof path, err);
  if (rc) return rc;
  if (!rs->builtin && access(path, R_OK) != 0)
    return cv_error_set(err, CV_ENOTFOUND, path, 0, "scene file not found (scenes directory %s)",
                        p->scenes_dir);
  cv_scene_options opt;
  cv_scene_options_default(&opt);
  opt.camera_index = rs->camera_index;
  cv_scene *scene = NULL;
  rc = cv_scene_load(path, &opt, &scene, err);
  if (rc) return rc;
  cv_camera cam;
  cv_scene_camera(scene, &cam);
  if (rs->set_view) {
    memcpy(cam.position, rs->pos, sizeof cam.position);
    for (int i = 0; i < 3; i++) cam.forward[i] = rs->target[i] - rs->pos[i];
    memcpy(cam.up, rs->up, sizeof cam.up);
  }
  if (rs->fov > 0.0f) cam.vfov_degrees = rs->fov;
  rc = cv_scene_set_camera(scene, &cam, err);
  if (rc) {
    cv_scene_free(scene);
    return rc;
  }
  cv_render_settings_default(settings);
  settings->width = SIDE;
  settings->height = SIDE;
  settings->seed = CV_REFERENCE_SEED;
  settings->threads = 0;
  *out = scene;
  return CV_OK;
}

/* ---- the key: FNV-1a over files and settings ---- */

typedef struct hasher {
  uint64_t h;
} hasher;

static void hash_bytes(hasher *k, const void *data, size_t n) {
  const unsigned char *p = data;
  for (size_t i = 0; i < n; i++) {
    k->h ^= p[i];
    k->h *= 0x100000001B3ull;
  }
}

static void hash_string(hasher *k, const char *s) { hash_bytes(k, s, strlen(s) + 1); }

/* Adds the file's name relative to its hashed root (so the key is the same
 * in every checkout) and its bytes. */
static int hash_file(hasher *k, const char *path, const char *rel, cv_error *err) {
  FILE *f = fopen(path, "rb");
  if (!f) return cv_error_set(err, CV_EIO, path, 0, "reference key: %s", strerror(errno));
  hash_string(k, rel);
  unsigned char buf[1 << 16];
  size_t n;
  uint64_t total = 0;
  while ((n = fread(buf, 1, sizeof buf, f)) > 0) {
    hash_bytes(k, buf, n);
    total += n;
  }
  int bad = ferror(f);
  fclose(f);
  hash_bytes(k, &total, sizeof total);
  return bad ? cv_error_set(err, CV_EIO, path, 0, "reference key: read error") : CV_OK;
}

static int compare_names(const void *a, const void *b) {
  return strcmp(*(char *const *)a, *(char *const *)b);
}

static int is_c_source(const char *name) {
  size_t n = strlen(name);
  return n > 2 && (strcmp(name + n - 2, ".c") == 0 || strcmp(name + n - 2, ".h") == 0);
}

/* Hashes the regular files of dir in name order, below it too if
 * recursive; c_only keeps .c and .h files. Dot files (editor swap files,
 * .git) are not part of anything. */
static int hash_dir(hasher *k, const char *dir, const char *rel, int recursive, int c_only,
                    cv_error *err) {
  DIR *d = opendir(dir);
  if (!d) return cv_error_set(err, CV_EIO, dir, 0, "reference key: %s", strerror(errno));
  char **names = NULL;
  size_t count = 0, cap = 0;
  int rc = CV_OK;
  for (struct dirent *e; (e = readdir(d));) {
    if (e->d_name[0] == '.') continue;
    if (count == cap) {
      cap = cap ? 2 * cap : 64;
      char **grown = realloc(names, cap * sizeof *names);
      if (!grown) {
        rc = CV_ENOMEM;
        break;
      }
      names = grown;
    }
    if (!(names[count] = strdup(e->d_name))) {
      rc = CV_ENOMEM;
      break;
    }
    count++;
  }
  closedir(d);
  if (rc) cv_error_set(err, rc, dir, 0, "reference key: out of memory");
  if (count) qsort(names, count, sizeof *names, compare_names);
  for (size_t i = 0; i < count && rc == CV_OK; i++) {
    char path[PATH_SIZE], sub[PATH_SIZE];
    struct stat st;
    if ((rc = join(path, sizeof path, err, "%s/%s", dir, names[i])) ||
        (rc = join(sub, sizeof sub, err, "%s/%s", rel, names[i])))
      break;
    if (stat(path, &st) != 0) continue;
    if (S_ISDIR(st.st_mode) && recursive)
      rc = hash_dir(k, path, sub, recursive, c_only, err);
    else if (S_ISREG(st.st_mode) && (!c_only || is_c_source(names[i])))
      rc = hash_file(k, path, sub, err);
  }
  for (size_t i = 0; i < count; i++) free(names[i]);
  free(names);
  return rc;
}

/* Everything that decides a reference's pixels besides the sources. The
 * spp is rs's, so a copy of an entry with another ref_spp has its own key. */
static int settings_text(const cv_ref_scene *rs, const cv_scene *scene,
                         const cv_render_settings *st, char *out, size_t size, cv_error *err) {
  cv_camera cam;
  cv_scene_camera(scene, &cam);
  return join(out, size, err,
              KEY_VERSION
              "|%s|%s|camera index %d|%dx%d|spp %u|seed %#x|depth %d rr %d strategy %d|"
              "camera %a %a %a / %a %a %a / %a %a %a / %a",
              rs->name, rs->path, rs->camera_index, st->width, st->height, rs->ref_spp,
              (unsigned)CV_REFERENCE_SEED, st->max_depth, st->rr_start_depth, (int)st->strategy,
              cam.position[0], cam.position[1], cam.position[2], cam.forward[0], cam.forward[1],
              cam.forward[2], cam.up[0], cam.up[1], cam.up[2], cam.vfov_degrees);
}

/* What the key hashes, in words, from key_sources (for an attribute of the
 * files written, so it stays true when the table changes). */
static void key_inputs_text(char *out, size_t size) {
  size_t used = (size_t)snprintf(out, size, "FNV-1a of the settings");
  for (size_t i = 0; i < NUM_KEY_SOURCES && used < size; i++) {
    const key_source *ks = &key_sources[i];
    used += (size_t)snprintf(out + used, size - used, ", %s%s%s", ks->path,
                             ks->is_dir && ks->recursive ? "/**" : "",
                             !ks->is_dir  ? ""
                             : ks->c_only ? "/*.c|h"
                                          : "/*");
  }
  if (used < size)
    snprintf(out + used, size - used, ", the scene file's directory; tests/reference_scenes.c");
}

int cv_reference_key(const cv_ref_paths *p, const cv_ref_scene *rs, const cv_scene *scene,
                     const cv_render_settings *settings, char key[CV_REFERENCE_KEY_SIZE],
                     cv_error *err) {
  hasher k = {0xCBF29CE484222325ull};
  char text[1024], path[PATH_SIZE];
  int rc = settings_text(rs, scene, settings, text, sizeof text, err);
  if (rc) return rc;
  hash_string(&k, text);
  for (size_t i = 0; i < NUM_KEY_SOURCES; i++) {
    const key_source *ks = &key_sources[i];
    if ((rc = join(path, sizeof path, err, "%s/%s", p->source_root, ks->path)) ||
        (rc = ks->is_dir ? hash_dir(&k, path, ks->path, ks->recursive, ks->c_only, err)
                         : hash_file(&k, path, ks->path, err)))
      return rc;
  }
  if (!rs->builtin) {
    /* The whole directory of the scene file: materials, buffers, textures. */
    if ((rc = scene_file(p, rs, path, sizeof path, err))) return rc;
    char *slash = strrchr(path, '/');
    if (slash) *slash = '\0';
    if ((rc = hash_dir(&k, path, "scene", 1, 0, err))) return rc;
  }
  snprintf(key, CV_REFERENCE_KEY_SIZE, "%016" PRIx64, k.h);
  return CV_OK;
}

/* ---- reading and writing ---- */

void cv_reference_free(cv_reference *r) {
  if (!r) return;
  free(r->mean);
  free(r->variance);
  memset(r, 0, sizeof *r);
}

static const char *const mean_names[3] = {"R", "G", "B"};
static const char *const var_names[3] = {"variance.R", "variance.G", "variance.B"};

static int interleave(const cv_image *img, const char *const names[3], int non_negative,
                      float **out) {
  size_t n = (size_t)img->width * (size_t)img->height;
  const float *p[3];
  for (int c = 0; c < 3; c++)
    if (!(p[c] = cv_image_channel_data(img, names[c]))) return CV_EPARSE;
  float *buf = malloc(3 * n * sizeof *buf);
  if (!buf) return CV_ENOMEM;
  for (size_t i = 0; i < n; i++)
    for (int c = 0; c < 3; c++) {
      float v = p[c][i];
      if (!isfinite(v) || (non_negative && v < 0.0f)) {
        free(buf);
        return CV_EPARSE;
      }
      buf[3 * i + c] = v;
    }
  *out = buf;
  return CV_OK;
}

/* Reads the reference at path into r if it is there and of this key:
 * CV_OK; CV_ENOTFOUND, err untouched, if absent or of another key (stored
 * key, or "" if none, in stored_key): not an error, the caller goes on to
 * the next place; another code, with err, if the file is broken. */
static int reference_read(const char *path, const char *key, int width, int height, cv_reference *r,
                          char stored_key[CV_REFERENCE_KEY_SIZE], cv_error *err) {
  memset(r, 0, sizeof *r);
  if (stored_key) stored_key[0] = '\0';
  if (access(path, F_OK) != 0) return CV_ENOTFOUND;
  cv_image img;
  int rc = cv_exr_read(path, &img, err);
  if (rc) return rc;
  const char *stored = cv_image_attribute_value(&img, KEY_ATTRIBUTE);
  const char *spp = cv_image_attribute_value(&img, "converge:spp");
  if (stored && stored_key) snprintf(stored_key, CV_REFERENCE_KEY_SIZE, "%s", stored);
  if (!stored || strcmp(stored, key) != 0) {
    cv_image_free(&img);
    return CV_ENOTFOUND;
  }
  rc = CV_EPARSE;
  if (spp && img.width == width && img.height == height &&
      interleave(&img, mean_names, 0, &r->mean) == CV_OK &&
      interleave(&img, var_names, 1, &r->variance) == CV_OK) {
    r->width = img.width;
    r->height = img.height;
    r->spp = (uint32_t)strtoul(spp, NULL, 10);
    snprintf(r->key, sizeof r->key, "%s", key);
    rc = CV_OK;
  }
  cv_image_free(&img);
  if (rc) {
    cv_reference_free(r);
    return cv_error_set(err, rc, path, 0,
                        "reference of key %s is not %dx%d with finite R,G,B and variance.R/G/B "
                        "and converge:spp",
                        key, width, height);
  }
  return CV_OK;
}

/* Progress on a terminal only: a reference takes a minute or more. */
typedef struct progress {
  const char *label;
  double start, last;
} progress;

static int progress_cb(void *user, uint64_t done, uint64_t total) {
  progress *p = user;
  double t = cv__monotonic_seconds();
  if (t - p->last < 1.0 && done < total) return 0;
  p->last = t;
  double eta = done ? (t - p->start) * (double)(total - done) / (double)done : 0.0;
  fprintf(stderr, "\r  %s: %3.0f%%, %.0f s left   ", p->label, 100.0 * (double)done / (double)total,
          eta);
  if (done == total) fprintf(stderr, "\r%70s\r", "");
  return 0;
}

/* Renders rs's reference on all cores and writes it to path (through a
 * temporary file, so an interrupted render leaves no half file). Only R,G,B
 * and variance.R/G/B: what the readers use (the mean, and its variance for
 * taking the reference's own noise out of their errors), and small enough
 * to commit. */
static int reference_render(const cv_ref_scene *rs, const cv_scene *scene,
                            const cv_render_settings *base, const char *path, const char *key,
                            double *seconds, cv_error *err) {
  cv_render_settings st = *base;
  st.seed = CV_REFERENCE_SEED;
  st.threads = 0;
  cv_moments m;
  int rc = cv_moments_init(&m, 0, 0, st.width, st.height);
  if (rc) return cv_error_set(err, rc, rs->name, 0, "reference: out of memory");
  progress p = {rs->name, cv__monotonic_seconds(), 0.0};
  double t0 = cv__monotonic_seconds();
  rc = cv_render_image(scene, &st, 0, rs->ref_spp, &m, isatty(2) ? progress_cb : NULL, &p);
  if (seconds) *seconds = cv__monotonic_seconds() - t0;
  if (rc) {
    cv_moments_free(&m);
    return cv_error_set(err, rc, rs->name, 0, "reference render failed: %s", cv_strerror(rc));
  }
  cv_film film;
  rc = cv_film_from_moments(&film, &m, err);
  cv_moments_free(&m);
  if (rc) return rc;
  cv_image img;
  rc = cv_image_init(&img, st.width, st.height);
  for (int c = 0; c < 3 && rc == CV_OK; c++) {
    float *mean = cv_image_add_channel(&img, mean_names[c]);
    float *var = cv_image_add_channel(&img, var_names[c]);
    if (!mean || !var) {
      rc = CV_ENOMEM;
      break;
    }
    for (size_t i = 0; i < (size_t)st.width * (size_t)st.height; i++) {
      mean[i] = film.color[3 * i + c];
      var[i] = film.variance[3 * i + c];
    }
  }
  cv_film_free(&film);
  if (rc) cv_error_set(err, rc, rs->name, 0, "reference: out of memory");
  char spp[32], seed[32], text[1024], inputs[512];
  snprintf(spp, sizeof spp, "%u", rs->ref_spp);
  snprintf(seed, sizeof seed, "%#x", (unsigned)CV_REFERENCE_SEED);
  key_inputs_text(inputs, sizeof inputs);
  if (rc == CV_OK) rc = settings_text(rs, scene, &st, text, sizeof text, err);
  if (rc == CV_OK && ((rc = cv_image_set_attribute(&img, KEY_ATTRIBUTE, key)) ||
                      (rc = cv_image_set_attribute(&img, "converge:spp", spp)) ||
                      (rc = cv_image_set_attribute(&img, "converge:seed", seed)) ||
                      (rc = cv_image_set_attribute(&img, "converge:scene", rs->path)) ||
                      (rc = cv_image_set_attribute(&img, "converge:reference_settings", text)) ||
                      (rc = cv_image_set_attribute(&img, "converge:reference_key_inputs", inputs))))
    cv_error_set(err, rc, rs->name, 0, "reference: cannot set an EXR attribute");
  char tmp[PATH_SIZE];
  if (rc == CV_OK) rc = join(tmp, sizeof tmp, err, "%s.tmp-%ld.exr", path, (long)getpid());
  if (rc == CV_OK) {
    if ((rc = cv_exr_write(tmp, &img, err)) == CV_OK && rename(tmp, path) != 0)
      rc = cv_error_set(err, CV_EIO, path, 0, "cannot rename %s: %s", tmp, strerror(errno));
    if (rc) remove(tmp);
  }
  cv_image_free(&img);
  return rc;
}

/* ---- the lookup ---- */

const char *cv_reference_origin_name(cv_reference_origin o) {
  switch (o) {
    case CV_REFERENCE_COMMITTED:
      return "committed";
    case CV_REFERENCE_CACHED:
      return "cached";
    case CV_REFERENCE_RENDERED:
      return "rendered now";
  }
  return "?";
}

int cv_reference_get(const cv_ref_paths *p, const cv_ref_scene *rs, const cv_scene *scene,
                     const cv_render_settings *settings, cv_reference *out, cv_error *err) {
  memset(out, 0, sizeof *out);
  char key[CV_REFERENCE_KEY_SIZE], committed[PATH_SIZE] = "", cached[PATH_SIZE];
  char committed_key[CV_REFERENCE_KEY_SIZE] = "";
  int rc = cv_reference_key(p, rs, scene, settings, key, err);
  if (rc || (rc = join(cached, sizeof cached, err, "%s/%s-%s.exr", p->cache_dir, rs->name, key)))
    return rc;
  if (p->committed_dir[0]) {
    if ((rc = committed_path(p, rs, committed, sizeof committed, err))) return rc;
    rc = reference_read(committed, key, settings->width, settings->height, out, committed_key, err);
    if (rc != CV_ENOTFOUND) {
      out->origin = CV_REFERENCE_COMMITTED;
      return rc;
    }
  }
  rc = reference_read(cached, key, settings->width, settings->height, out, NULL, err);
  if (rc == CV_OK) {
    out->origin = CV_REFERENCE_CACHED;
    return rc;
  }
  if (rc != CV_ENOTFOUND) {
    /* The cache is disposable: a broken entry is rendered again. */
    char buf[CV_ERROR_MESSAGE_MAX + 300];
    fprintf(stderr, "reference: ignoring a broken cache file: %s\n",
            cv_error_format(err, buf, sizeof buf));
    cv_error_clear(err);
  }
  if (p->never_render)
    return cv_error_set(err, CV_ENOTFOUND, committed[0] ? committed : cached, 0,
                        "no fresh reference for %s of key %s (not rendering one here: run "
                        "scripts/update-references.sh %s and commit it)",
                        rs->name, key, rs->name);
  if (!committed[0]) {
    fprintf(stderr,
            "\n*** NOTE: no reference for %s of key %s in the cache: rendering %u spp into %s "
            "(slow; later runs reuse it) ***\n",
            rs->name, key, rs->ref_spp, cached);
  } else {
    char why[PATH_SIZE + 200];
    if (access(committed, F_OK) != 0)
      snprintf(why, sizeof why, "missing (no %s)", committed);
    else
      snprintf(why, sizeof why, "stale (%s has key %s, the sources and settings give %s)",
               committed, committed_key[0] ? committed_key : "none", key);
    fprintf(stderr,
            "\n*** NOTE: the committed reference for %s is %s: rendering %u spp into %s (slow; run "
            "scripts/update-references.sh to commit fresh ones) ***\n",
            rs->name, why, rs->ref_spp, cached);
  }
  if ((rc = mkdir_p(p->cache_dir, err))) return rc;
  double seconds = 0.0;
  if ((rc = reference_render(rs, scene, settings, cached, key, &seconds, err))) return rc;
  fprintf(stderr, "*** %s reference rendered in %.1f s ***\n", rs->name, seconds);
  rc = reference_read(cached, key, settings->width, settings->height, out, NULL, err);
  if (rc == CV_ENOTFOUND) rc = cv_error_set(err, CV_EIO, cached, 0, "reference vanished");
  out->origin = CV_REFERENCE_RENDERED;
  return rc;
}

int cv_reference_update(const cv_ref_paths *p, const cv_ref_scene *rs, int force, int *changed,
                        cv_error *err) {
  if (changed) *changed = 0;
  if (!p->committed_dir[0])
    return cv_error_set(err, CV_EINVAL, rs->name, 0, "no committed references directory given");
  cv_scene *scene = NULL;
  cv_render_settings st;
  int rc = cv_ref_scene_load(p, rs, &scene, &st, err);
  if (rc) return rc;
  char key[CV_REFERENCE_KEY_SIZE], stored[CV_REFERENCE_KEY_SIZE], path[PATH_SIZE];
  cv_reference r;
  if ((rc = cv_reference_key(p, rs, scene, &st, key, err)) ||
      (rc = committed_path(p, rs, path, sizeof path, err))) {
    cv_scene_free(scene);
    return rc;
  }
  rc = reference_read(path, key, st.width, st.height, &r, stored, err);
  cv_reference_free(&r);
  int up_to_date = rc == CV_OK;
  if (up_to_date && !force) {
    printf("%-26s up to date (key %s)\n", rs->name, key);
    cv_scene_free(scene);
    return CV_OK;
  }
  if (rc != CV_OK && rc != CV_ENOTFOUND) {
    char buf[CV_ERROR_MESSAGE_MAX + 300];
    printf("%-26s replacing a broken file: %s\n", rs->name, cv_error_format(err, buf, sizeof buf));
    cv_error_clear(err);
  }
  if ((rc = mkdir_p(p->committed_dir, err))) {
    cv_scene_free(scene);
    return rc;
  }
  printf("%-26s %s (key %s -> %s): rendering %u spp ...\n", rs->name,
         up_to_date ? "forced" : "stale", stored[0] ? stored : "none", key, rs->ref_spp);
  fflush(stdout);
  double seconds = 0.0;
  rc = reference_render(rs, scene, &st, path, key, &seconds, err);
  cv_scene_free(scene);
  if (rc) return rc;
  struct stat sb;
  long long bytes = stat(path, &sb) == 0 ? (long long)sb.st_size : -1;
  printf("%-26s wrote %s (%.1f s, %lld bytes)\n", rs->name, path, seconds, bytes);
  if (changed) *changed = 1;
  return CV_OK;
}
