/* reference_scenes.h: the shared scenes the accuracy tests render, as the
 * tests see them (file, camera, 128x128, the renderer's default settings),
 * and their high-spp references.
 *
 * A reference is valid for one key: an FNV-1a hash of the renderer's own
 * sources (the .c and .h files of worker/, proto/cv_moments.h and
 * proto/moments.c; not the rest of proto/, protocol code that does not
 * change an image), every file under the scene file's directory, and the settings (size, spp, seed,
 * camera, depth, strategy, environment). It is looked up, in order, in the
 * committed tests/data/references/<scene>.exr (so a clean clone renders
 * nothing), in a build-dir cache <cache>/<scene>-<key>.exr, and else
 * rendered into that cache with a loud note: a stale reference is never
 * used. scripts/update-references.sh rewrites the committed ones.
 *
 * Paths come from the test environment (tests/meson.build): CV_TEST_DATA
 * (the committed references; the source root is two levels up) and
 * CV_SCENES (the scene files; the project's scenes/ by default). */
#ifndef CV_REFERENCE_SCENES_H
#define CV_REFERENCE_SCENES_H

#include "cv_error.h"
#include "cv_render.h"

#include <stddef.h>
#include <stdint.h>

#define CV_TEST_REFERENCE_SIDE 128
/* Independent of the test renders' samples (seeds 0..2^31 by convention
 * there), so the reference's error and theirs are uncorrelated and its
 * variance can simply be subtracted. */
#define CV_TEST_REFERENCE_SEED 0x5EED2027u
#define CV_TEST_REFERENCE_KEY_SIZE 17 /* 16 hex digits and a NUL */

typedef struct cv_test_ref_scene {
  const char *name;
  const char *path; /* under CV_SCENES, or a built-in scene name */
  int builtin;
  int camera_index;
  int set_view; /* use pos/target/up instead of the scene's camera */
  float pos[3], target[3], up[3];
  float fov;        /* 0: the scene's */
  uint32_t ref_spp; /* 8192, 4096 where a scene is slow */
} cv_test_ref_scene;

/* The table (static, borrowed) and its length. */
const cv_test_ref_scene *cv_test_ref_scenes(size_t *count);

/* The entry called name, NULL if none. */
const cv_test_ref_scene *cv_test_ref_scene_find(const char *name);

/* Loads the scene with its test camera and fills settings with the size
 * and default settings the references use (seed: the reference seed; the
 * caller sets its own). *out is new (cv_scene_free). CV_ENOTFOUND (with
 * err) when the scene's file is not there. */
int cv_test_ref_scene_load(const cv_test_ref_scene *rs, cv_scene **out,
                           cv_render_settings *settings, cv_error *err);

/* The reference key of rs rendered with scene (its camera) and settings
 * (seed and spp replaced by the reference's) into key. */
int cv_test_reference_key(const cv_test_ref_scene *rs, const cv_scene *scene,
                          const cv_render_settings *settings, char key[CV_TEST_REFERENCE_KEY_SIZE],
                          cv_error *err);

typedef enum cv_test_reference_origin {
  CV_TEST_REFERENCE_COMMITTED, /* tests/data/references */
  CV_TEST_REFERENCE_CACHED,    /* the build-dir cache */
  CV_TEST_REFERENCE_RENDERED,  /* rendered now, written to the cache */
} cv_test_reference_origin;

typedef struct cv_test_reference {
  int width, height;
  uint32_t spp;
  float *mean;     /* 3/pixel, new */
  float *variance; /* 3/pixel variance of the mean, new */
  char key[CV_TEST_REFERENCE_KEY_SIZE];
  cv_test_reference_origin origin;
} cv_test_reference;

/* The valid reference of rs (scene and settings as cv_test_ref_scene_load
 * gave them), from the committed file, cache_dir, or rendered into
 * cache_dir on all cores (slow; says so on stderr). out is new
 * (cv_test_reference_free). */
int cv_test_reference_get(const cv_test_ref_scene *rs, const cv_scene *scene,
                          const cv_render_settings *settings, const char *cache_dir,
                          cv_test_reference *out, cv_error *err);

void cv_test_reference_free(cv_test_reference *r);

/* For scripts/update-references.sh: re-renders the committed reference of
 * rs when its key is stale or missing (always if force) and prints on
 * stdout what it did. *changed (may be NULL) is set to 1 if it wrote. */
int cv_test_reference_update(const cv_test_ref_scene *rs, int force, int *changed, cv_error *err);

#endif
