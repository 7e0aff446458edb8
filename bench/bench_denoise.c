/* bench_denoise.c: how much each built-in denoiser lowers the error of the
 * renderer's images, and how fast it is (`ninja -C build bench-denoise`;
 * bench/README.md describes the method and the last figures).
 *
 * For every shared scene: 128x128 renders at 4, 16, 64 and 256 spp (one
 * sample sequence: [0,4), then [4,16) merged in, and so on), each denoised
 * by every denoiser, against a high-spp reference of an independent seed,
 * cached in BENCH_CACHE under a key hashed from the renderer's sources,
 * the scene's files and the settings, so a stale reference is never used
 * and nobody has to bump a version. Then the speed on a 1024x1024 render,
 * and the project's goals with PASS/MISS. A denoiser that fails is reported
 * and skipped; the benchmark itself never fails on a number. */
#include "cv_denoise.h"
#include "cv_image.h"
#include "cv_render.h"

#include <dirent.h>
#include <errno.h>
#include <float.h>
#include <inttypes.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#ifndef CV_SOURCE_ROOT
#define CV_SOURCE_ROOT "."
#endif
#ifndef CV_BENCH_CACHE_DEFAULT
#define CV_BENCH_CACHE_DEFAULT "build/bench-cache"
#endif
#ifndef CV_BUILDTYPE
#define CV_BUILDTYPE "unknown"
#endif

#define SIDE 128
#define TIMING_SIDE 1024
#define TIMING_SPP 16
#define NOISY_SEED 1
/* Independent of the noisy renders' samples, so the reference's error and
 * theirs are uncorrelated and its variance can simply be subtracted. */
#define REFERENCE_SEED 0x5EED2027u
#define REL_EPS 0.01
#define MAX_DENOISERS 16
#define MAX_SELECT 32

static const uint32_t spps[] = {4, 16, 64, 256};
enum { NUM_SPPS = sizeof spps / sizeof spps[0] };

typedef struct bench_scene {
  const char *name;
  const char *path; /* under the scenes directory, or a built-in scene name */
  int builtin;
  int camera_index;
  int set_view; /* use pos/target/up instead of the scene's camera */
  float pos[3], target[3], up[3];
  float fov;        /* 0: the scene's */
  uint32_t ref_spp; /* 8192, less where a scene is slow */
  int cornell;      /* counts for the 10x goal */
} bench_scene;

/* The OBJ Cornell boxes have no camera: look along -Z at the box centre
 * (y = 1.0 for the original, whose box is 1.99 high; 0.8 for the sphere
 * variant, 1.59 high), as the other Cornell boxes frame it. */
#define VIEW(py, ty) \
  1, {0.0f, py, 3.2f}, {0.0f, ty, 0.0f}, { 0.0f, 1.0f, 0.0f }
#define OWN_VIEW \
  0, {0}, {0}, { 0 }
// clang-format off
static const bench_scene scenes[] = {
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
};
// clang-format on
enum { NUM_SCENES = sizeof scenes / sizeof scenes[0] };

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double load_average(void) {
  double l[1];
  return getloadavg(l, 1) == 1 ? l[0] : -1.0;
}

/* ---- the cache key: FNV-1a over files and settings ---- */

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

/* Adds the file's name (relative to the hashed root) and bytes. */
static int hash_file(hasher *k, const char *path, const char *rel) {
  FILE *f = fopen(path, "rb");
  if (!f) {
    fprintf(stderr, "bench-denoise: cannot read %s: %s\n", path, strerror(errno));
    return -1;
  }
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
  return bad ? -1 : 0;
}

static int compare_names(const void *a, const void *b) {
  return strcmp(*(char *const *)a, *(char *const *)b);
}

/* 1 for the files that make up a renderer build: sources, not an editor's
 * swap file that comes and goes. */
static int is_source(const char *name) {
  size_t n = strlen(name);
  return (n > 2 && (strcmp(name + n - 2, ".c") == 0 || strcmp(name + n - 2, ".h") == 0)) ||
         strcmp(name, "meson.build") == 0;
}

/* Hashes the files under dir (sorted, recursively); sources_only filters
 * with is_source. */
static int hash_tree(hasher *k, const char *dir, const char *rel, int sources_only) {
  DIR *d = opendir(dir);
  if (!d) {
    fprintf(stderr, "bench-denoise: cannot list %s: %s\n", dir, strerror(errno));
    return -1;
  }
  char **names = NULL;
  size_t count = 0, cap = 0;
  int rc = 0;
  for (struct dirent *e; (e = readdir(d));) {
    if (e->d_name[0] == '.') continue;
    if (count == cap) {
      cap = cap ? 2 * cap : 64;
      char **grown = realloc(names, cap * sizeof *names);
      if (!grown) {
        rc = -1;
        break;
      }
      names = grown;
    }
    if (!(names[count] = strdup(e->d_name))) {
      rc = -1;
      break;
    }
    count++;
  }
  closedir(d);
  if (count) qsort(names, count, sizeof *names, compare_names);
  for (size_t i = 0; i < count && rc == 0; i++) {
    char path[4096], sub[4096];
    struct stat st;
    snprintf(path, sizeof path, "%s/%s", dir, names[i]);
    snprintf(sub, sizeof sub, "%s/%s", rel, names[i]);
    if (stat(path, &st) != 0) continue;
    if (S_ISDIR(st.st_mode))
      rc = hash_tree(k, path, sub, sources_only);
    else if (S_ISREG(st.st_mode) && (!sources_only || is_source(names[i])))
      rc = hash_file(k, path, sub);
  }
  for (size_t i = 0; i < count; i++) free(names[i]);
  free(names);
  return rc;
}

/* --param DENOISER:NAME=VALUE, for tuning runs: applied to that denoiser
 * after new, before commit. */
typedef struct bench_param {
  char denoiser[64], name[64];
  double value;
} bench_param;
static bench_param params[MAX_SELECT];
static int num_params;

static int parse_param(const char *text) {
  const char *colon = strchr(text, ':'), *eq = strchr(text, '=');
  if (!colon || !eq || eq < colon || num_params >= MAX_SELECT) return -1;
  bench_param *p = &params[num_params];
  size_t dn = (size_t)(colon - text), nn = (size_t)(eq - colon - 1);
  if (dn == 0 || nn == 0 || dn >= sizeof p->denoiser || nn >= sizeof p->name) return -1;
  memcpy(p->denoiser, text, dn);
  p->denoiser[dn] = 0;
  memcpy(p->name, colon + 1, nn);
  p->name[nn] = 0;
  char *end = NULL;
  p->value = strtod(eq + 1, &end);
  if (end == eq + 1 || *end) return -1;
  num_params++;
  return 0;
}

static int apply_params(cv_denoiser *d, const char *name, cv_error *err) {
  for (int i = 0; i < num_params; i++)
    if (strcmp(params[i].denoiser, name) == 0) {
      int rc = cv_denoiser_set_param(d, params[i].name, params[i].value, err);
      if (rc) return rc;
    }
  return 0;
}

/* new + commit + execute; times in seconds. Returns 0, or prints why not. */
static int run_denoiser(const char *name, const cv_film *in, float *out, double *commit_s,
                        double *execute_s, char *why, size_t why_size) {
  cv_denoiser *d = NULL;
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  int rc = cv_denoiser_new(name, &d, &err);
  if (rc) {
    snprintf(why, why_size, "new: %s", cv_error_format(&err, buf, sizeof buf));
    return rc;
  }
  rc = apply_params(d, name, &err);
  if (rc) {
    snprintf(why, why_size, "param: %s", cv_error_format(&err, buf, sizeof buf));
    cv_denoiser_release(d);
    return rc;
  }
  cv_denoise_guides g = cv_denoise_guides_of_film(in);
  double t0 = now();
  rc = cv_denoiser_commit(d, &g, &err);
  double t1 = now();
  if (rc) {
    snprintf(why, why_size, "commit: %s", cv_error_format(&err, buf, sizeof buf));
  } else {
    rc = cv_denoiser_execute(d, in->color, out);
    if (rc) snprintf(why, why_size, "execute: %s", cv_strerror(rc));
  }
  double t2 = now();
  if (commit_s) *commit_s = t1 - t0;
  if (execute_s) *execute_s = t2 - t1;
  cv_denoiser_release(d);
  return rc;
}

/* ---- the reference ---- */

typedef struct reference {
  float *mean;     /* 3/pixel */
  float *variance; /* 3/pixel, variance of the mean */
  uint32_t spp;
} reference;

static void reference_free(reference *r) {
  free(r->mean);
  free(r->variance);
  memset(r, 0, sizeof *r);
}

static int interleave(const cv_image *img, const char *const names[3], float **out) {
  size_t n = (size_t)img->width * (size_t)img->height;
  const float *p[3];
  for (int c = 0; c < 3; c++)
    if (!(p[c] = cv_image_channel_data(img, names[c]))) return CV_EPARSE;
  float *buf = malloc(3 * n * sizeof *buf);
  if (!buf) return CV_ENOMEM;
  for (size_t i = 0; i < n; i++)
    for (int c = 0; c < 3; c++) buf[3 * i + c] = p[c][i];
  *out = buf;
  return CV_OK;
}

/* Reads a cached reference; 0 if it is there, of this key and size. */
static int reference_load(const char *path, const char *key, reference *r) {
  static const char *const mean_names[3] = {"R", "G", "B"};
  static const char *const var_names[3] = {"variance.R", "variance.G", "variance.B"};
  memset(r, 0, sizeof *r);
  if (access(path, R_OK) != 0) return CV_ENOTFOUND;
  cv_image img;
  cv_error err = {0};
  if (cv_exr_read(path, &img, &err)) {
    fprintf(stderr, "bench-denoise: ignoring unreadable cache file %s: %s\n", path, err.message);
    return CV_EIO;
  }
  const char *stored = cv_image_attribute_value(&img, "converge:bench_key");
  const char *spp = cv_image_attribute_value(&img, "converge:spp");
  int rc = CV_EPARSE;
  if (stored && strcmp(stored, key) == 0 && spp && img.width == SIDE && img.height == SIDE &&
      interleave(&img, mean_names, &r->mean) == CV_OK &&
      interleave(&img, var_names, &r->variance) == CV_OK) {
    r->spp = (uint32_t)strtoul(spp, NULL, 10);
    rc = CV_OK;
  }
  cv_image_free(&img);
  if (rc) {
    fprintf(stderr, "bench-denoise: ignoring cache file %s (not this key's)\n", path);
    reference_free(r);
  }
  return rc;
}

/* Progress on a terminal only: a reference takes a minute or more. */
typedef struct progress {
  const char *label;
  double start, last;
} progress;

static int progress_cb(void *user, uint64_t done, uint64_t total) {
  progress *p = user;
  double t = now();
  if (t - p->last < 1.0 && done < total) return 0;
  p->last = t;
  double eta = done ? (t - p->start) * (double)(total - done) / (double)done : 0.0;
  fprintf(stderr, "\r  %s: %3.0f%%, %.0f s left   ", p->label, 100.0 * (double)done / (double)total,
          eta);
  if (done == total) fprintf(stderr, "\r%60s\r", "");
  return 0;
}

static int mkdir_p(const char *dir) {
  char path[4096];
  snprintf(path, sizeof path, "%s", dir);
  for (char *p = path + 1; *p; p++)
    if (*p == '/') {
      *p = '\0';
      if (mkdir(path, 0777) != 0 && errno != EEXIST) return -1;
      *p = '/';
    }
  return mkdir(path, 0777) != 0 && errno != EEXIST ? -1 : 0;
}

static int reference_render(const cv_scene *scene, const bench_scene *bs,
                            const cv_render_settings *base, const char *path, const char *key,
                            reference *r) {
  static int told;
  if (!told++)
    fprintf(stderr,
            "bench-denoise: %s is not cached: rendering the missing references (about 5-10 "
            "minutes for all scenes on 2 idle cores; later runs reuse them)\n",
            path);
  cv_render_settings st = *base;
  st.seed = REFERENCE_SEED;
  cv_moments m;
  if (cv_moments_init(&m, 0, 0, SIDE, SIDE)) return CV_ENOMEM;
  fprintf(stderr, "bench-denoise: rendering the %s reference, %u spp ...\n", bs->name, bs->ref_spp);
  progress p = {bs->name, now(), 0.0};
  double t0 = now();
  int rc = cv_render_image(scene, &st, 0, bs->ref_spp, &m, isatty(2) ? progress_cb : NULL, &p);
  if (rc) {
    fprintf(stderr, "bench-denoise: %s: reference render failed: %s\n", bs->name, cv_strerror(rc));
    cv_moments_free(&m);
    return rc;
  }
  fprintf(stderr, "bench-denoise: %s reference: %.1f s\n", bs->name, now() - t0);
  cv_image img;
  cv_error err = {0};
  rc = cv_image_from_moments(&img, &m, &err);
  cv_moments_free(&m);
  if (rc) {
    fprintf(stderr, "bench-denoise: %s: %s\n", bs->name, err.message);
    return rc;
  }
  char spp[32];
  snprintf(spp, sizeof spp, "%u", bs->ref_spp);
  cv_image_set_attribute(&img, "converge:bench_key", key);
  cv_image_set_attribute(&img, "converge:spp", spp);
  cv_image_set_attribute(&img, "converge:scene", bs->path);
  rc = cv_exr_write(path, &img, &err);
  if (rc) {
    char buf[CV_ERROR_MESSAGE_MAX + 300];
    fprintf(stderr, "bench-denoise: cannot cache the reference: %s\n",
            cv_error_format(&err, buf, sizeof buf));
  }
  cv_image_free(&img);
  /* The figures use the reference as written (float), cached or not. */
  return reference_load(path, key, r) == CV_OK ? CV_OK : CV_EIO;
}

/* ---- error figures ---- */

typedef struct rel_mse {
  double raw;       /* mean over pixel-channels of (x - ref)^2 / (ref^2 + eps) */
  double corrected; /* the same with the reference's variance subtracted */
} rel_mse;

static rel_mse relative_mse(const float *x, const reference *r, size_t count) {
  double raw = 0.0, corr = 0.0;
  for (size_t i = 0; i < count; i++) {
    double ref = r->mean[i], d = (double)x[i] - ref, norm = ref * ref + REL_EPS;
    raw += d * d / norm;
    corr += (d * d - (double)r->variance[i]) / norm;
  }
  rel_mse e = {raw / (double)count, corr / (double)count};
  return e;
}

/* ---- results and goals ---- */

typedef struct result {
  int ran;        /* 1 if the denoiser produced an image */
  double ratio;   /* noisy / denoised corrected relMSE */
  double den_rel; /* denoised corrected relMSE */
} result;

static const char *denoisers[MAX_DENOISERS];
static int num_denoisers;
static result results[NUM_SCENES][NUM_SPPS][MAX_DENOISERS];
static int scene_ran[NUM_SCENES];

static void print_ratio(double noisy, double den, char *buf, size_t size) {
  if (den > 0.0)
    snprintf(buf, size, "%8.2fx", noisy / den);
  else
    snprintf(buf, size, "%9s", "ref-noise");
}

/* Renders, denoises and prints one scene. */
static void bench_one(int si, const char *scenes_dir, const char *cache_dir, const char *src_root,
                      uint32_t ref_spp) {
  bench_scene scene_copy = scenes[si];
  if (ref_spp) scene_copy.ref_spp = ref_spp;
  const bench_scene *bs = &scene_copy;
  char path[4096];
  int len = bs->builtin ? snprintf(path, sizeof path, "%s", bs->path)
                        : snprintf(path, sizeof path, "%s/%s", scenes_dir, bs->path);
  if (len < 0 || (size_t)len >= sizeof path) {
    fprintf(stderr, "bench_denoise: scene path too long: %s/%s\n", scenes_dir, bs->path);
    return;
  }
  cv_scene_options opt;
  cv_scene_options_default(&opt);
  opt.camera_index = bs->camera_index;
  cv_scene *scene = NULL;
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  if (cv_scene_load(path, &opt, &scene, &err)) {
    printf("%-26s cannot load: %s\n", bs->name, cv_error_format(&err, buf, sizeof buf));
    return;
  }
  cv_camera cam;
  cv_scene_camera(scene, &cam);
  if (bs->set_view) {
    memcpy(cam.position, bs->pos, sizeof cam.position);
    for (int i = 0; i < 3; i++) cam.forward[i] = bs->target[i] - bs->pos[i];
    memcpy(cam.up, bs->up, sizeof cam.up);
  }
  if (bs->fov > 0.0f) cam.vfov_degrees = bs->fov;
  if (cv_scene_set_camera(scene, &cam, &err)) {
    printf("%-26s bad camera: %s\n", bs->name, err.message);
    cv_scene_free(scene);
    return;
  }
  cv_render_settings st;
  cv_render_settings_default(&st);
  st.width = SIDE;
  st.height = SIDE;
  st.seed = NOISY_SEED;

  /* The key: renderer sources, the scene's files, every setting. */
  hasher k = {0xCBF29CE484222325ull};
  char settings[1024];
  snprintf(settings, sizeof settings,
           "bench_denoise reference v1|%s|%dx%d|spp %u|seed %u|depth %d rr %d strategy %d|"
           "camera %a %a %a / %a %a %a / %a %a %a / %a|env %d",
           bs->path, SIDE, SIDE, bs->ref_spp, (unsigned)REFERENCE_SEED, st.max_depth,
           st.rr_start_depth, (int)st.strategy, cam.position[0], cam.position[1], cam.position[2],
           cam.forward[0], cam.forward[1], cam.forward[2], cam.up[0], cam.up[1], cam.up[2],
           cam.vfov_degrees, (int)opt.environment);
  hash_string(&k, settings);
  char dir[4096];
  int rc = 0;
  static const char *const renderer_dirs[] = {"worker", "proto"};
  for (size_t i = 0; i < 2 && rc == 0; i++) {
    snprintf(dir, sizeof dir, "%s/%s", src_root, renderer_dirs[i]);
    rc = hash_tree(&k, dir, renderer_dirs[i], 1);
  }
  if (rc == 0 && !bs->builtin) {
    snprintf(dir, sizeof dir, "%s", path);
    char *slash = strrchr(dir, '/');
    if (slash) *slash = '\0';
    rc = hash_tree(&k, dir, "scene", 0);
  }
  if (rc) {
    printf("%-26s cannot compute the cache key (see stderr)\n", bs->name);
    cv_scene_free(scene);
    return;
  }
  char key[32], cache_path[4096];
  snprintf(key, sizeof key, "%016" PRIx64, k.h);
  snprintf(cache_path, sizeof cache_path, "%s/%s-%uspp-%s.exr", cache_dir, bs->name, bs->ref_spp,
           key);
  reference ref;
  if (reference_load(cache_path, key, &ref) != CV_OK &&
      reference_render(scene, bs, &st, cache_path, key, &ref) != CV_OK) {
    printf("%-26s no reference (see stderr)\n", bs->name);
    cv_scene_free(scene);
    return;
  }

  size_t count = (size_t)SIDE * SIDE * 3;
  double ref_noise = 0.0;
  for (size_t i = 0; i < count; i++)
    ref_noise += ref.variance[i] / ((double)ref.mean[i] * ref.mean[i] + REL_EPS);
  ref_noise /= (double)count;
  printf("\n%s (reference %u spp, its own relMSE %.2e; cache key %s)\n", bs->name, ref.spp,
         ref_noise, key);
  printf("  %5s %11s %11s  %-12s %11s %11s %9s %8s\n", "spp", "noisy raw", "noisy corr", "denoiser",
         "den raw", "den corr", "ratio", "ms");

  cv_moments m, part;
  float *out = malloc(count * sizeof *out);
  if (!out || cv_moments_init(&m, 0, 0, SIDE, SIDE)) {
    printf("  out of memory\n");
    free(out);
    reference_free(&ref);
    cv_scene_free(scene);
    return;
  }
  uint32_t done = 0;
  for (int s = 0; s < NUM_SPPS; s++) {
    /* Samples [done, spps[s]) merged in: the same sample sequence as one
     * render of [0, spps[s]). */
    if (cv_moments_init(&part, 0, 0, SIDE, SIDE) ||
        cv_render_image(scene, &st, done, spps[s], &part, NULL, NULL) ||
        cv_moments_merge(&m, &part)) {
      printf("  %5u render failed\n", spps[s]);
      cv_moments_free(&part);
      break;
    }
    cv_moments_free(&part);
    done = spps[s];
    cv_film in;
    if (cv_film_from_moments(&in, &m, NULL)) {
      printf("  %5u out of memory\n", spps[s]);
      break;
    }
    rel_mse noisy = relative_mse(in.color, &ref, count);
    for (int d = 0; d < num_denoisers; d++) {
      char why[CV_ERROR_MESSAGE_MAX + 400];
      double tc = 0.0, te = 0.0;
      rc = run_denoiser(denoisers[d], &in, out, &tc, &te, why, sizeof why);
      if (rc) {
        printf("  %5u %11.4e %11.4e  %-12s FAILED: %s\n", spps[s], noisy.raw, noisy.corrected,
               denoisers[d], why);
        continue;
      }
      rel_mse den = relative_mse(out, &ref, count);
      char ratio[32];
      print_ratio(noisy.corrected, den.corrected, ratio, sizeof ratio);
      printf("  %5u %11.4e %11.4e  %-12s %11.4e %11.4e %s %8.1f\n", spps[s], noisy.raw,
             noisy.corrected, denoisers[d], den.raw, den.corrected, ratio, (tc + te) * 1e3);
      result *r = &results[si][s][d];
      r->ran = 1;
      r->den_rel = den.corrected;
      r->ratio = den.corrected > 0.0 ? noisy.corrected / den.corrected : INFINITY;
    }
    cv_film_free(&in);
    fflush(stdout);
  }
  scene_ran[si] = done == spps[NUM_SPPS - 1];
  cv_moments_free(&m);
  free(out);
  reference_free(&ref);
  cv_scene_free(scene);
}

/* ms per megapixel of new + commit + execute on a 1024x1024 Cornell box
 * (the best of 3 runs, so the figure is the denoiser's, not the other
 * processes'). Fills ms_per_mp[d] (NAN when it failed). */
static void bench_speed(double ms_per_mp[MAX_DENOISERS]) {
  for (int d = 0; d < num_denoisers; d++) ms_per_mp[d] = NAN;
  cv_scene *scene = NULL;
  cv_error err = {0};
  if (cv_scene_load("cornell-box", NULL, &scene, &err)) {
    printf("speed: cannot load the cornell box: %s\n", err.message);
    return;
  }
  cv_render_settings st;
  cv_render_settings_default(&st);
  st.width = st.height = TIMING_SIDE;
  cv_moments m;
  if (cv_moments_init(&m, 0, 0, TIMING_SIDE, TIMING_SIDE)) {
    cv_scene_free(scene);
    return;
  }
  fprintf(stderr, "bench-denoise: rendering the %dx%d speed image, %d spp ...\n", TIMING_SIDE,
          TIMING_SIDE, TIMING_SPP);
  double t0 = now();
  int rc = cv_render_image(scene, &st, 0, TIMING_SPP, &m, NULL, NULL);
  double render_s = now() - t0;
  cv_scene_free(scene);
  cv_film in;
  if (rc || cv_film_from_moments(&in, &m, NULL)) {
    printf("speed: the %dx%d render failed\n", TIMING_SIDE, TIMING_SIDE);
    cv_moments_free(&m);
    return;
  }
  cv_moments_free(&m);
  float *out = malloc((size_t)TIMING_SIDE * TIMING_SIDE * 3 * sizeof *out);
  double mp = (double)TIMING_SIDE * TIMING_SIDE * 1e-6;
  printf("\nspeed: cornell-box %dx%d, %d spp (rendered in %.1f s), best of 3, load %.2f\n",
         TIMING_SIDE, TIMING_SIDE, TIMING_SPP, render_s, load_average());
  printf("  %-12s %10s %10s %10s %12s\n", "denoiser", "commit ms", "execute ms", "total ms",
         "total ms/MP");
  for (int d = 0; d < num_denoisers && out; d++) {
    double best_c = INFINITY, best_e = INFINITY;
    char why[CV_ERROR_MESSAGE_MAX + 400];
    for (int round = 0; round < 3; round++) {
      double tc, te;
      if (run_denoiser(denoisers[d], &in, out, &tc, &te, why, sizeof why)) {
        best_c = NAN;
        break;
      }
      best_c = fmin(best_c, tc);
      best_e = fmin(best_e, te);
    }
    if (isnan(best_c)) {
      printf("  %-12s FAILED: %s\n", denoisers[d], why);
      continue;
    }
    ms_per_mp[d] = (best_c + best_e) * 1e3 / mp;
    printf("  %-12s %10.1f %10.1f %10.1f %12.1f\n", denoisers[d], best_c * 1e3, best_e * 1e3,
           (best_c + best_e) * 1e3, ms_per_mp[d]);
  }
  free(out);
  cv_film_free(&in);
}

/* Worst ratio over the scenes that count, at spp index s; *which = its
 * scene; returns NAN if the denoiser has no result for one of them. */
static double worst_ratio(int d, int s, int cornell_only, int *which, int *missing) {
  double worst = INFINITY;
  *which = -1;
  *missing = 0;
  for (int si = 0; si < NUM_SCENES; si++) {
    if (cornell_only && !scenes[si].cornell) continue;
    if (!scene_ran[si]) continue;
    const result *r = &results[si][s][d];
    if (!r->ran) {
      (*missing)++;
      continue;
    }
    if (r->ratio < worst) {
      worst = r->ratio;
      *which = si;
    }
  }
  return worst;
}

static void print_goal(const char *what, double value, int pass, int which, int missing,
                       const char *unit) {
  char where[64] = "";
  if (which >= 0) snprintf(where, sizeof where, " (worst: %s)", scenes[which].name);
  if (missing)
    printf("    %-44s MISS  %d run(s) failed\n", what, missing);
  else if (isinf(value) && which < 0)
    printf("    %-44s MISS  no scene ran\n", what);
  else
    printf("    %-44s %s  %.*f%s%s\n", what, pass ? "PASS" : "MISS", value < 10.0 ? 3 : 1, value,
           unit, where);
}

static void usage(FILE *f) {
  fprintf(f,
          "usage: bench_denoise [--scene NAME]... [--denoiser NAME]... [--cache DIR]\n"
          "                     [--scenes DIR] [--ref-spp N] [--no-speed]\n"
          "                     [--param DENOISER:NAME=VALUE]...\n"
          "--ref-spp N overrides every scene's reference spp (quick looks; own cache entry).\n"
          "Environment: BENCH_CACHE (reference cache, default %s),\n"
          "CV_SCENES (default %s/scenes).\n",
          CV_BENCH_CACHE_DEFAULT, CV_SOURCE_ROOT);
}

int main(int argc, char **argv) {
  const char *cache_dir = getenv("BENCH_CACHE");
  const char *scenes_dir = getenv("CV_SCENES");
  const char *pick_scenes[MAX_SELECT], *pick_denoisers[MAX_SELECT];
  int num_pick_scenes = 0, num_pick_denoisers = 0, speed = 1;
  uint32_t ref_spp = 0;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    const char *v = i + 1 < argc ? argv[i + 1] : NULL;
    if (strcmp(a, "--scene") == 0 && v && num_pick_scenes < MAX_SELECT)
      pick_scenes[num_pick_scenes++] = argv[++i];
    else if (strcmp(a, "--denoiser") == 0 && v && num_pick_denoisers < MAX_SELECT)
      pick_denoisers[num_pick_denoisers++] = argv[++i];
    else if (strcmp(a, "--cache") == 0 && v)
      cache_dir = argv[++i];
    else if (strcmp(a, "--scenes") == 0 && v)
      scenes_dir = argv[++i];
    else if (strcmp(a, "--ref-spp") == 0 && v && atol(v) >= 2 && atol(v) <= (1L << 24))
      ref_spp = (uint32_t)atol(argv[++i]);
    else if (strcmp(a, "--no-speed") == 0)
      speed = 0;
    else if (strcmp(a, "--param") == 0 && v && parse_param(v) == 0)
      i++;
    else if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
      usage(stdout);
      return 0;
    } else {
      fprintf(stderr, "bench_denoise: bad argument '%s'\n", a);
      usage(stderr);
      return 2;
    }
  }
  if (!cache_dir || !cache_dir[0]) cache_dir = CV_BENCH_CACHE_DEFAULT;
  char default_scenes[4096];
  if (!scenes_dir || !scenes_dir[0]) {
    snprintf(default_scenes, sizeof default_scenes, "%s/scenes", CV_SOURCE_ROOT);
    scenes_dir = default_scenes;
  }
  char real_scenes[PATH_MAX];
  if (realpath(scenes_dir, real_scenes)) scenes_dir = real_scenes;
  for (const char *const *n = cv_denoiser_names(); *n && num_denoisers < MAX_DENOISERS; n++) {
    int wanted = num_pick_denoisers == 0;
    for (int i = 0; i < num_pick_denoisers; i++) wanted |= strcmp(pick_denoisers[i], *n) == 0;
    if (wanted) denoisers[num_denoisers++] = *n;
  }
  int wanted_scene[NUM_SCENES];
  for (int si = 0; si < NUM_SCENES; si++) {
    wanted_scene[si] = num_pick_scenes == 0;
    for (int i = 0; i < num_pick_scenes; i++)
      wanted_scene[si] |= strcmp(pick_scenes[i], scenes[si].name) == 0;
  }
  for (int i = 0; i < num_pick_scenes; i++) {
    int known = 0;
    for (int si = 0; si < NUM_SCENES; si++) known |= strcmp(pick_scenes[i], scenes[si].name) == 0;
    if (!known) {
      fprintf(stderr, "bench_denoise: no scene called '%s' (have:", pick_scenes[i]);
      for (int si = 0; si < NUM_SCENES; si++) fprintf(stderr, " %s", scenes[si].name);
      fprintf(stderr, ")\n");
      return 2;
    }
  }
  for (int i = 0; i < num_pick_denoisers; i++) {
    int known = 0;
    for (int d = 0; d < num_denoisers; d++) known |= strcmp(pick_denoisers[i], denoisers[d]) == 0;
    if (!known) {
      fprintf(stderr, "bench_denoise: no denoiser called '%s'\n", pick_denoisers[i]);
      return 2;
    }
  }
  if (mkdir_p(cache_dir) != 0) {
    fprintf(stderr, "bench_denoise: cannot create the cache directory %s: %s\n", cache_dir,
            strerror(errno));
    return 1;
  }

  time_t t = time(NULL);
  char date[64];
  strftime(date, sizeof date, "%Y-%m-%d %H:%M UTC", gmtime(&t));
  printf("converge denoiser benchmark, %s, %ld cores, %s build, load %.2f\n", date,
         sysconf(_SC_NPROCESSORS_ONLN), CV_BUILDTYPE, load_average());
  printf("images %dx%d at", SIDE, SIDE);
  for (int s = 0; s < NUM_SPPS; s++) printf(" %u", spps[s]);
  printf(" spp (seed %d), references of seed %#x; denoisers:", NOISY_SEED,
         (unsigned)REFERENCE_SEED);
  for (int d = 0; d < num_denoisers; d++) printf(" %s", denoisers[d]);
  printf(
      "\nrelMSE = mean over pixel-channels of (x - ref)^2 / (ref^2 + %.2g); \"corr\" subtracts\n"
      "the reference's variance of the mean from each squared error (its own noise);\n"
      "ratio = noisy corr / denoised corr; ms = commit + execute at %dx%d\n",
      REL_EPS, SIDE, SIDE);
  printf("scenes: %s; cache: %s\n", scenes_dir, cache_dir);
  fflush(stdout);

  for (int si = 0; si < NUM_SCENES; si++)
    if (wanted_scene[si]) bench_one(si, scenes_dir, cache_dir, CV_SOURCE_ROOT, ref_spp);

  double ms_per_mp[MAX_DENOISERS];
  for (int d = 0; d < MAX_DENOISERS; d++) ms_per_mp[d] = NAN;
  if (speed) bench_speed(ms_per_mp);

  int s16 = 1, s256 = 3;
  printf("\ngoals (relMSE corrected for the reference's noise):\n");
  for (int d = 0; d < num_denoisers; d++) {
    printf("  %s\n", denoisers[d]);
    int which, missing;
    double v = worst_ratio(d, s16, 1, &which, &missing);
    print_goal(">= 10x at 16 spp on the Cornell boxes", v, v >= 10.0, which, missing, "x");
    v = worst_ratio(d, s16, 0, &which, &missing);
    print_goal(">= 3x at 16 spp on every scene", v, v >= 3.0, which, missing, "x");
    v = worst_ratio(d, s256, 0, &which, &missing);
    print_goal("denoised <= noisy at 256 spp (ratio >= 1)", v, v >= 1.0, which, missing, "x");
    if (!speed)
      printf("    %-44s not measured (--no-speed)\n", "< 1000 ms/MP");
    else if (isnan(ms_per_mp[d]))
      printf("    %-44s MISS  failed\n", "< 1000 ms/MP");
    else
      printf("    %-44s %s  %.0f ms/MP\n", "< 1000 ms/MP", ms_per_mp[d] < 1000.0 ? "PASS" : "MISS",
             ms_per_mp[d]);
  }
  return 0;
}
