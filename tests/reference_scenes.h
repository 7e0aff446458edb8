/* reference_scenes.h: the ten reference scenes and their high-spp
 * references, shared by the accuracy tests (tests/test_estimate_accuracy.c,
 * tests/test_stopping.c) and the denoiser benchmark (bench/bench_denoise.c),
 * so both measure against the same images: one scene table (file, camera,
 * 128x128, the renderer's default settings, reference spp), one reference
 * key, one lookup.
 *
 * A reference is valid for one key: an FNV-1a hash of the renderer's own
 * sources (the table key_sources in reference_scenes.c: today the .c and .h
 * files of worker/, proto/cv_moments.h and proto/moments.c), every file under
 * the scene file's directory, and the settings (scene, size, spp, seed,
 * depth, Russian roulette, strategy, the exact camera). The scene options
 * besides the camera index are cv_scene_options_default's, which live in the
 * hashed sources, so they need no entry of their own. A reference is looked
 * up, in order, in the committed <committed_dir>/<scene>.exr (so a clean
 * clone renders nothing), in the cache <cache_dir>/<scene>-<key>.exr, and
 * else rendered into that cache with a loud note: a stale reference is never
 * used. scripts/update-references.sh rewrites the committed ones.
 *
 * Where things are is the caller's: a cv_ref_paths, filled explicitly
 * (cv_ref_paths_init, the benchmark) or from the test environment
 * (cv_ref_paths_from_test_env); nothing else reads the environment. */
#ifndef CV_REFERENCE_SCENES_H
#define CV_REFERENCE_SCENES_H

#include "cv_error.h"
#include "cv_render.h"

#include <stddef.h>
#include <stdint.h>

#define CV_REFERENCE_SIDE 128
/* Independent of the measured renders' samples (seeds 0..2^31 by
 * convention there), so the reference's error and theirs are uncorrelated
 * and its variance can simply be subtracted. */
#define CV_REFERENCE_SEED 0x5EED2027u
#define CV_REFERENCE_KEY_SIZE 17 /* 16 hex digits and a NUL */
#define CV_REFERENCE_PATH_MAX 4096

typedef struct cv_ref_scene {
  const char *name;
  const char *path; /* under the scenes directory, or a built-in scene name */
  int builtin;
  int camera_index;
  int set_view; /* use pos/target/up instead of the scene's camera */
  float pos[3], target[3], up[3];
  float fov;        /* 0: the scene's */
  uint32_t ref_spp; /* 8192, 4096 where a scene is slow */
  int cornell;      /* a Cornell box (bench-denoise's 10x goal counts these) */
} cv_ref_scene;

/* The table (static, borrowed) and its length. A caller may pass a copy of
 * an entry with another ref_spp: the key covers it, so it gets its own cache
 * entry. */
const cv_ref_scene *cv_ref_scenes(size_t *count);

/* The entry called name, NULL if none. */
const cv_ref_scene *cv_ref_scene_find(const char *name);

/* Where the sources, scenes and references are. "" for committed_dir: no
 * committed references (only the cache). */
typedef struct cv_ref_paths {
  char source_root[CV_REFERENCE_PATH_MAX];   /* the checkout whose sources are hashed */
  char scenes_dir[CV_REFERENCE_PATH_MAX];    /* the scene files */
  char committed_dir[CV_REFERENCE_PATH_MAX]; /* tests/data/references, or "" */
  char cache_dir[CV_REFERENCE_PATH_MAX];     /* created when a reference is rendered */
  /* 1: a reference that is neither committed-fresh nor cached is an error
   * (CV_ENOTFOUND, saying how to update it) instead of a long render; the
   * default test run sets it, so a stale reference fails in a second. */
  int never_render;
} cv_ref_paths;

/* Fills p. scenes_dir NULL or "": <source_root>/scenes; committed_dir NULL:
 * none. CV_ELIMIT (with err) if a path is too long. */
int cv_ref_paths_init(cv_ref_paths *p, const char *source_root, const char *scenes_dir,
                      const char *committed_dir, const char *cache_dir, cv_error *err);

/* The tests' paths (tests/meson.build sets the variables): CV_TEST_DATA
 * (default tests/data) holds references/, and the source root is two levels
 * up from it; CV_SCENES (default <source root>/scenes); cache_dir as given. */
int cv_ref_paths_from_test_env(cv_ref_paths *p, const char *cache_dir, cv_error *err);

/* Loads the scene with its reference camera and fills settings with the
 * size and default settings the references use (seed: the reference seed;
 * the caller sets its own for its renders). *out is new (cv_scene_free).
 * CV_ENOTFOUND (with err) when the scene's file is not there. */
int cv_ref_scene_load(const cv_ref_paths *p, const cv_ref_scene *rs, cv_scene **out,
                      cv_render_settings *settings, cv_error *err);

/* The reference key of rs rendered with scene (its camera) and settings
 * (seed and spp replaced by the reference's) into key. */
int cv_reference_key(const cv_ref_paths *p, const cv_ref_scene *rs, const cv_scene *scene,
                     const cv_render_settings *settings, char key[CV_REFERENCE_KEY_SIZE],
                     cv_error *err);

typedef enum cv_reference_origin {
  CV_REFERENCE_COMMITTED, /* committed_dir */
  CV_REFERENCE_CACHED,    /* cache_dir */
  CV_REFERENCE_RENDERED,  /* rendered now, written to cache_dir */
} cv_reference_origin;

/* "committed", "cached" or "rendered now" (static). */
const char *cv_reference_origin_name(cv_reference_origin o);

typedef struct cv_reference {
  int width, height;
  uint32_t spp;
  float *mean;     /* 3/pixel, new */
  float *variance; /* 3/pixel variance of the mean (the reference's own noise), new */
  char key[CV_REFERENCE_KEY_SIZE];
  cv_reference_origin origin;
} cv_reference;

/* The valid reference of rs (scene and settings as cv_ref_scene_load gave
 * them), from the committed file, the cache, or rendered into the cache on
 * all cores (slow; says so on stderr). out is new (cv_reference_free). A
 * caller may change settings' width and height (bench/time_vs_error.c's
 * --size): the key covers the size, so such a reference is rendered into
 * the cache at that size (the committed ones are all 128x128). */
int cv_reference_get(const cv_ref_paths *p, const cv_ref_scene *rs, const cv_scene *scene,
                     const cv_render_settings *settings, cv_reference *out, cv_error *err);

void cv_reference_free(cv_reference *r);

/* For scripts/update-references.sh: re-renders the committed reference of
 * rs when its key is stale or missing (always if force) and prints on
 * stdout what it did. *changed (may be NULL) is set to 1 if it wrote.
 * CV_EINVAL if p has no committed_dir. */
int cv_reference_update(const cv_ref_paths *p, const cv_ref_scene *rs, int force, int *changed,
                        cv_error *err);

#endif
