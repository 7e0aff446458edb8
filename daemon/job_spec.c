/* job_spec.c: a job's JSON in and out (cv_job_spec.h). */
#include "cv_job_spec.h"

#include "cv_wire.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#define MAX_SECONDS_LIMIT (366.0 * 86400.0)

void cv_job_spec_default(cv_job_spec *spec) {
  memset(spec, 0, sizeof *spec);
  cv_farm_job_spec_default(&spec->farm);
  snprintf(spec->environment, sizeof spec->environment, "auto");
}

/* A whole number field in [lo, hi], left as it is when absent. */
static int int_field(json_t *o, const char *key, long long lo, long long hi, long long *value,
                     cv_error *err) {
  json_t *v = json_object_get(o, key);
  if (!v) return CV_OK;
  if (!json_is_integer(v) || json_integer_value(v) < lo || json_integer_value(v) > hi)
    return cv_error_set(err, CV_EINVAL, "job", 0, "'%s' must be a whole number from %lld to %lld",
                        key, lo, hi);
  *value = json_integer_value(v);
  return CV_OK;
}

/* [x, y, z] of finite numbers. Checked as the float that is kept, not
 * only as the double given: the normal form prints the float, and it must
 * parse again to the same (1e30 is 1.0000000150e30 as a float, over a
 * bound of 1e30 in double). The double is checked against FLT_MAX first: a
 * conversion out of float's range is undefined. */
static int vec3_field(json_t *o, const char *key, float out[3], int *present, cv_error *err) {
  json_t *v = json_object_get(o, key);
  if (!v) return CV_OK;
  if (!json_is_array(v) || json_array_size(v) != 3)
    return cv_error_set(err, CV_EINVAL, "job", 0, "'camera.%s' must be [x, y, z]", key);
  for (size_t i = 0; i < 3; i++) {
    json_t *e = json_array_get(v, i);
    double d = json_is_number(e) ? json_number_value(e) : NAN;
    if (!isfinite(d) || fabs(d) > FLT_MAX || fabsf((float)d) > 1e30f)
      return cv_error_set(err, CV_EINVAL, "job", 0, "'camera.%s' must hold 3 finite numbers", key);
    out[i] = (float)d;
  }
  if (present) *present = 1;
  return CV_OK;
}

static int only_known(json_t *o, const char *what, const char *const *known, size_t count,
                      cv_error *err) {
  const char *key;
  json_t *v;
  json_object_foreach(o, key, v) {
    int ok = 0;
    for (size_t i = 0; i < count; i++) ok |= strcmp(key, known[i]) == 0;
    if (!ok) return cv_error_set(err, CV_EINVAL, "job", 0, "unknown field '%s%.100s'", what, key);
  }
  return CV_OK;
}

static int parse_camera(json_t *c, cv_job_spec *s, cv_error *err) {
  static const char *const known[] = {"index", "position", "target", "up", "fov"};
  if (!json_is_object(c))
    return cv_error_set(err, CV_EINVAL, "job", 0, "'camera' must be an object");
  int rc = only_known(c, "camera.", known, sizeof known / sizeof known[0], err);
  long long index = 0;
  int has_position = 0, has_target = 0;
  if (!rc) rc = int_field(c, "index", 0, 1 << 20, &index, err);
  if (!rc) rc = vec3_field(c, "position", s->position, &has_position, err);
  if (!rc) rc = vec3_field(c, "target", s->target, &has_target, err);
  if (!rc) rc = vec3_field(c, "up", s->up, &s->has_up, err);
  json_t *fov = json_object_get(c, "fov");
  if (!rc && fov) {
    double d = json_is_number(fov) ? json_number_value(fov) : NAN;
    /* As the float kept, too: 1e-50 would be 0 and 179.999999 180. */
    if (!(d > 0.0 && d < 180.0 && (float)d > 0.0f && (float)d < 180.0f))
      rc = cv_error_set(err, CV_EINVAL, "job", 0, "'camera.fov' must be in (0, 180) degrees");
    else
      s->fov = (float)d;
    s->has_fov = 1;
  }
  if (rc) return rc;
  s->camera_index = (int)index;
  if (has_position != has_target || ((s->has_up || s->has_fov) && !has_position))
    return cv_error_set(err, CV_EINVAL, "job", 0,
                        "a camera override needs both 'position' and 'target' ('up' and 'fov' "
                        "are optional)");
  s->has_camera = has_position;
  if (s->has_camera) {
    float d[3] = {s->target[0] - s->position[0], s->target[1] - s->position[1],
                  s->target[2] - s->position[2]};
    if (d[0] == 0.0f && d[1] == 0.0f && d[2] == 0.0f)
      return cv_error_set(err, CV_EINVAL, "job", 0, "'camera.target' equals 'camera.position'");
  }
  return CV_OK;
}

static int parse_goal(json_t *g, cv_goal *goal, cv_error *err) {
  if (json_is_string(g)) return cv_goal_parse(json_string_value(g), goal, err);
  if (!json_is_object(g))
    return cv_error_set(err, CV_EINVAL, "job", 0,
                        "'goal' must be \"relmse=X\", \"pNN=X\" or {\"metric\": ...}");
  char *text = json_dumps(g, JSON_COMPACT);
  if (!text) return cv_error_set(err, CV_ENOMEM, "job", 0, "out of memory");
  int rc = cv_goal_parse_json(text, goal, err);
  free(text);
  return rc;
}

int cv_job_spec_parse(const char *text, size_t len, cv_job_spec *out, cv_error *err) {
  static const char *const known[] = {"scene",    "spp",      "goal",      "max_seconds", "width",
                                      "height",   "seed",     "max_depth", "priority",    "tile",
                                      "unit_spp", "pass_spp", "camera",    "environment"};
  json_error_t jerr;
  json_t *o = json_loadb(text ? text : "", len, JSON_REJECT_DUPLICATES, &jerr);
  if (!o)
    return cv_error_set(err, CV_EPARSE, "job", jerr.line,
                        "the job is not valid JSON: %s (column %d)", jerr.text, jerr.column);
  cv_job_spec s;
  cv_job_spec_default(&s);
  int rc = json_is_object(o)
               ? CV_OK
               : cv_error_set(err, CV_EPARSE, "job", 0, "the job must be a JSON object");
  if (!rc) rc = only_known(o, "", known, sizeof known / sizeof known[0], err);
  json_t *scene = json_object_get(o, "scene");
  if (!rc && (!json_is_string(scene) || !json_string_length(scene) ||
              json_string_length(scene) > CV_JOB_SCENE_MAX))
    rc = cv_error_set(err, CV_EINVAL, "job", 0,
                      "'scene' (a built-in scene name or an uploaded scene's SHA-256) is required");
  if (!rc) snprintf(s.scene, sizeof s.scene, "%s", json_string_value(scene));
  long long spp = 0, w = s.farm.width, h = s.farm.height, seed = (long long)s.farm.seed;
  long long depth = s.farm.max_depth, prio = s.farm.priority, tile = s.farm.tile;
  long long unit = s.farm.unit_spp, pass = s.farm.pass_spp;
  if (!rc)
    rc = int_field(o, "spp", 1, CV_WIRE_MAX_SPP, &spp, err) ||
                 int_field(o, "width", 1, CV_WIRE_MAX_IMAGE_SIDE, &w, err) ||
                 int_field(o, "height", 1, CV_WIRE_MAX_IMAGE_SIDE, &h, err) ||
                 int_field(o, "seed", 0, 0x7FFFFFFF, &seed, err) ||
                 int_field(o, "max_depth", 1, 1024, &depth, err) ||
                 int_field(o, "priority", -100, 100, &prio, err) ||
                 int_field(o, "tile", 8, 256, &tile, err) ||
                 int_field(o, "unit_spp", 1, 4096, &unit, err) ||
                 int_field(o, "pass_spp", 1, CV_WIRE_MAX_SPP, &pass, err)
             ? CV_EINVAL
             : CV_OK;
  json_t *goal = json_object_get(o, "goal");
  if (json_is_null(goal)) goal = NULL; /* the normal form of a fixed sample count */
  if (!rc && goal) {
    rc = parse_goal(goal, &s.goal, err);
    /* One cap each: the goal's own or the job's, not two that disagree. */
    if (!rc && s.goal.max_spp && spp)
      rc =
          cv_error_set(err, CV_EINVAL, "job", 0, "give the sample cap once: 'spp' or goal.max_spp");
    if (!rc && spp) s.goal.max_spp = (uint32_t)spp;
    if (!rc && !s.goal.max_spp) s.goal.max_spp = CV_WIRE_MAX_SPP;
  } else if (!rc) {
    if (!spp) rc = cv_error_set(err, CV_EINVAL, "job", 0, "'spp' or 'goal' is required");
    s.goal.metric = CV_GOAL_SPP;
    s.goal.max_spp = (uint32_t)spp;
  }
  json_t *secs = json_object_get(o, "max_seconds");
  if (!rc && secs) {
    double d = json_is_number(secs) ? json_number_value(secs) : NAN;
    if (!goal)
      rc = cv_error_set(err, CV_EINVAL, "job", 0, "'max_seconds' needs a 'goal'");
    else if (!(d > 0.0 && d <= MAX_SECONDS_LIMIT))
      rc = cv_error_set(err, CV_EINVAL, "job", 0, "'max_seconds' must be in (0, %.0f]",
                        MAX_SECONDS_LIMIT);
    else if (s.goal.max_seconds > 0.0)
      rc = cv_error_set(err, CV_EINVAL, "job", 0,
                        "give the time cap once: 'max_seconds' or goal.max_seconds");
    else
      s.goal.max_seconds = d;
  }
  json_t *cam = json_object_get(o, "camera");
  if (!rc && cam) rc = parse_camera(cam, &s, err);
  json_t *env = json_object_get(o, "environment");
  if (!rc && env) {
    const char *e = json_string_value(env);
    if (!e || (strcmp(e, "auto") && strcmp(e, "none") && strcmp(e, "sky")))
      rc = cv_error_set(err, CV_EINVAL, "job", 0, "'environment' must be auto, none or sky");
    else
      snprintf(s.environment, sizeof s.environment, "%s", e);
  }
  if (!rc) rc = cv_goal_validate(&s.goal, err);
  json_decref(o);
  if (rc) return rc;
  s.farm.width = (uint32_t)w;
  s.farm.height = (uint32_t)h;
  s.farm.seed = (uint64_t)seed;
  s.farm.max_depth = (uint16_t)depth;
  s.farm.priority = (int)prio;
  s.farm.tile = (uint32_t)tile;
  s.farm.unit_spp = (uint32_t)unit;
  s.farm.pass_spp = (uint32_t)pass;
  *out = s;
  return CV_OK;
}

static json_t *vec3(const float v[3]) {
  return json_pack("[f, f, f]", (double)v[0], (double)v[1], (double)v[2]);
}

static json_t *goal_json(const cv_goal *g) {
  if (g->metric == CV_GOAL_SPP) return json_null();
  json_t *o = json_pack("{s:s, s:f}", "metric",
                        g->metric == CV_GOAL_RELMSE ? "relmse" : "percentile", "max", g->max);
  if (o && g->metric == CV_GOAL_PERCENTILE) json_object_set_new(o, "p", json_real(g->p));
  if (o && g->max_seconds > 0.0) json_object_set_new(o, "max_seconds", json_real(g->max_seconds));
  return o;
}

json_t *cv_job_spec_to_json(const cv_job_spec *s) {
  json_t *cam = json_pack("{s:i}", "index", s->camera_index);
  if (cam && s->has_camera) {
    json_object_set_new(cam, "position", vec3(s->position));
    json_object_set_new(cam, "target", vec3(s->target));
    if (s->has_up) json_object_set_new(cam, "up", vec3(s->up));
    if (s->has_fov) json_object_set_new(cam, "fov", json_real((double)s->fov));
  }
  return json_pack("{s:s, s:i, s:o, s:i, s:i, s:I, s:i, s:i, s:i, s:i, s:i, s:o, s:s}", "scene",
                   s->scene, "spp", (int)s->goal.max_spp, "goal", goal_json(&s->goal), "width",
                   (int)s->farm.width, "height", (int)s->farm.height, "seed",
                   (json_int_t)s->farm.seed, "max_depth", (int)s->farm.max_depth, "priority",
                   s->farm.priority, "tile", (int)s->farm.tile, "unit_spp", (int)s->farm.unit_spp,
                   "pass_spp", (int)s->farm.pass_spp, "camera", cam, "environment", s->environment);
}

int cv_job_spec_scene_options(const cv_job_spec *s, char *out, size_t size, cv_error *err) {
  json_t *o =
      json_pack("{s:i, s:s}", "camera_index", s->camera_index, "environment", s->environment);
  if (o && s->has_camera) {
    json_t *cam = json_pack("{s:o, s:o}", "position", vec3(s->position), "target", vec3(s->target));
    if (cam && s->has_up) json_object_set_new(cam, "up", vec3(s->up));
    if (cam && s->has_fov) json_object_set_new(cam, "fov", json_real((double)s->fov));
    json_object_set_new(o, "camera", cam);
  }
  char *text = o ? json_dumps(o, JSON_COMPACT | JSON_SORT_KEYS) : NULL;
  json_decref(o);
  if (!text) return cv_error_set(err, CV_ENOMEM, "job", 0, "out of memory");
  int rc = strlen(text) < size ? CV_OK
                               : cv_error_set(err, CV_ELIMIT, "job", 0, "scene options too long");
  if (!rc) snprintf(out, size, "%s", text);
  free(text);
  return rc;
}
