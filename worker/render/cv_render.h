/* cv_render.h: the converge renderer, a library (converge-worker and the
 * converge CLI link it).
 *
 * Life cycle, in the style of Embree and OIDN: cv_scene_load (parse and
 * validate: worker/scene/; build the light table and the BVH: here) ->
 * cv_render_tile / cv_render_image any number of times, from any threads ->
 * cv_scene_free. The scene's own types and its camera are in cv_scene.h.
 *
 * Determinism: sample s of pixel (x, y) draws all its random numbers from a
 * hash of (seed, x, y, s). Any sample range of any tile is therefore
 * reproducible on any machine and thread count, and samples are independent,
 * so M2 / (n (n-1)) is an unbiased variance of the mean (METHOD.md 1). */
#ifndef CV_RENDER_H
#define CV_RENDER_H

#include "cv_error.h"
#include "cv_moments.h"
#include "cv_scene.h"

#include <stdint.h>

/* Loads `path_or_name`: a built-in scene name ("cornell-box"), an .obj, a
 * .gltf or a .glb. NULL or "" means "cornell-box". On failure returns a
 * negative CV_E code, *out is NULL and err (optional) says what was wrong and
 * where. *out is new: the caller frees it with cv_scene_free. */
int cv_scene_load(const char *path_or_name, const cv_scene_options *opt, cv_scene **out,
                  cv_error *err);

void cv_scene_free(cv_scene *scene);

/* The scene's summary counts (cv_scene.h), for logs and tests. */
void cv_scene_get_info(const cv_scene *scene, cv_scene_info *info);

/* Which light-transport estimator to use. MIS is the production one; the
 * other two exist so tests can check that both halves agree. */
typedef enum cv_light_strategy {
  CV_STRATEGY_MIS = 0,
  CV_STRATEGY_NEE_ONLY,  /* emitters found by BSDF sampling are ignored */
  CV_STRATEGY_BSDF_ONLY, /* no light sampling; delta lights contribute nothing */
} cv_light_strategy;

typedef struct cv_render_settings {
  int width, height; /* full image size */
  uint64_t seed;
  int max_depth;      /* path vertices with scattering, camera hit = 1; default 8 */
  int rr_start_depth; /* Russian roulette from this vertex on; default 3 */
  cv_light_strategy strategy;
  int threads;   /* cv_render_image: 0 = all cores */
  int tile_size; /* cv_render_image: square tile side; default 16 */
} cv_render_settings;

void cv_render_settings_default(cv_render_settings *s);

/* Renders samples [sample_begin, sample_end) of every pixel of `out`'s
 * rectangle (which must lie inside width x height) on the calling thread and
 * adds them to `out` in sample order. Returns 0 or CV_EINVAL. */
int cv_render_tile(const cv_scene *scene, const cv_render_settings *settings, uint32_t sample_begin,
                   uint32_t sample_end, cv_moments *out);

/* Progress callback: tiles done of total; return non-zero to cancel. */
typedef int (*cv_render_progress_cb)(void *user, uint64_t done, uint64_t total);

/* Renders samples [sample_begin, sample_end) of out's rectangle on
 * settings->threads threads, tile by tile; the result is bit-identical to
 * cv_render_tile over the same rectangle. progress may be NULL. Returns 0,
 * CV_EINVAL, CV_ENOMEM, or CV_EINTERNAL if cancelled by the callback. */
int cv_render_image(const cv_scene *scene, const cv_render_settings *settings,
                    uint32_t sample_begin, uint32_t sample_end, cv_moments *out,
                    cv_render_progress_cb progress, void *user);

#endif
