/* cv_scene.h: the scene as the renderer's users describe and inspect it:
 * the opaque cv_scene, its camera, the environment choice and the load
 * options (worker/scene/, which parses and validates scene files). Loading
 * and freeing a scene are in cv_render.h: a loaded scene is also prepared
 * for tracing (light table, BVH), which is the renderer's part. */
#ifndef CV_SCENE_PUBLIC_H
#define CV_SCENE_PUBLIC_H

#include "cv_error.h"

#include <stdint.h>

typedef struct cv_scene cv_scene;

/* Pinhole camera. forward and up need not be unit or orthogonal: they are
 * orthonormalised at render time. vfov_degrees is the vertical field of view. */
typedef struct cv_camera {
  float position[3];
  float forward[3];
  float up[3];
  float vfov_degrees;
} cv_camera;

typedef enum cv_environment_kind {
  CV_ENV_AUTO,     /* the file's own, else the default sky if the scene has no light */
  CV_ENV_NONE,     /* black */
  CV_ENV_CONSTANT, /* uniform radiance env_color in every direction */
  CV_ENV_SKY,      /* the default sky, even if the scene has lights */
  CV_ENV_MAP,      /* equirectangular image env_path (.hdr or .exr), scaled by env_color */
} cv_environment_kind;

typedef struct cv_scene_options {
  int camera_index; /* which camera of a file with several (glTF); 0 = first */
  cv_environment_kind environment;
  float env_color[3];   /* CV_ENV_CONSTANT radiance or CV_ENV_MAP scale; default 1 */
  const char *env_path; /* borrowed, for CV_ENV_MAP */
  int embree_threads;   /* threads for the BVH build; 0 = all cores */
  /* Borrowed. Non-NULL: the scene file and every file it names must resolve
   * inside this folder (no absolute names, no '..' component, no symbolic
   * link leading out), else CV_EINVAL; for scenes from the network. NULL =
   * no limit (local renders of the user's own files). env_path is exempt:
   * the caller chose it, not the scene. */
  const char *confine_dir;
} cv_scene_options;

/* Defaults: first camera, auto environment, scale 1, no confinement. */
void cv_scene_options_default(cv_scene_options *opt);

/* The camera the scene will be rendered with (the file's, or a default that
 * frames the scene's bounds from +Z). */
void cv_scene_camera(const cv_scene *scene, cv_camera *out);

/* Replaces the camera. Not while a render of this scene runs. Returns 0, or
 * CV_EINVAL (with err) for a degenerate camera: zero forward, up parallel to
 * forward, non-finite values, field of view outside (0, 180) degrees. */
int cv_scene_set_camera(cv_scene *scene, const cv_camera *camera, cv_error *err);

/* Summary counts, for logs and tests. */
typedef struct cv_scene_info {
  uint64_t triangles;
  uint32_t meshes, materials, textures;
  uint32_t punctual_lights;
  uint64_t emissive_triangles;
  int has_environment;
  float bounds_min[3], bounds_max[3];
} cv_scene_info;

#endif
