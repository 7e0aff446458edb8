/* cv_job_spec.h: a render job as users submit it (POST /api/jobs, the
 * command line) and as the daemon's store keeps it: the scene, the render
 * settings, the goal (an error goal with caps, or a fixed sample count),
 * a camera override. Parsing checks every field and refuses unknown ones
 * before anything is stored; the normal form (every field, defaults
 * filled in) is what the store keeps, so a restarted daemon rebuilds the
 * very same job. */
#ifndef CV_JOB_SPEC_H
#define CV_JOB_SPEC_H

#include "cv_error.h"
#include "cv_farm.h"
#include "cv_goal.h"

#include <jansson.h>

#define CV_JOB_SCENE_MAX 64 /* a built-in name or a SHA-256 in hex */

typedef struct cv_job_spec {
  char scene[CV_JOB_SCENE_MAX + 1];
  cv_farm_job_spec farm; /* settings; scene_hash, spp and id are the daemon's to fill */
  cv_goal goal;          /* CV_GOAL_SPP: render goal.max_spp samples */
  int camera_index;
  int has_camera; /* position and target (and up, fov) replace the scene's camera */
  float position[3], target[3], up[3], fov;
  int has_up, has_fov;
  char environment[8]; /* auto, none, sky */
} cv_job_spec;

/* The defaults (cv_farm_job_spec_default), no scene, no goal. */
void cv_job_spec_default(cv_job_spec *spec);

/* A job from its JSON text (len bytes). Fields: scene (required), spp
 * (a fixed count, or with goal the sample cap), goal ("relmse=0.002",
 * "p95=0.01" or {"metric": ...} as cv_goal_parse_json), max_seconds (with
 * a goal), width, height, seed, max_depth, priority, tile, unit_spp,
 * pass_spp, camera {index, position, target, up, fov}, environment.
 * CV_EPARSE / CV_EINVAL with a message that names the field. */
int cv_job_spec_parse(const char *text, size_t len, cv_job_spec *out, cv_error *err);

/* The normal form: every field. New reference, NULL on no memory. */
json_t *cv_job_spec_to_json(const cv_job_spec *spec);

/* The scene options the workers get (PROTOCOL.md): camera index,
 * environment, the camera override. Returns 0 or CV_ELIMIT. */
int cv_job_spec_scene_options(const cv_job_spec *spec, char *out, size_t size, cv_error *err);

#endif
