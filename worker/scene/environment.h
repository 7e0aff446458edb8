/* environment.h: light arriving from infinitely far away: a constant colour
 * or an equirectangular map (+Y up; the map's centre looks down -Z), with
 * importance sampling proportional to luminance x solid angle. */
#ifndef CV_ENVIRONMENT_H
#define CV_ENVIRONMENT_H

#include "scene.h"

struct cv_environment {
  int width, height;        /* 1 x 1 for a constant environment */
  float *rgb;               /* width*height*3 linear radiance, owned */
  float *row_cdf;           /* height+1: marginal CDF over rows */
  float *col_cdf;           /* height*(width+1): conditional CDFs per row */
  double average_luminance; /* mean over the sphere (solid-angle weighted) */
};

/* Sets s->environment from the options: CV_ENV_AUTO keeps a loader's
 * environment, else adds the default sky when the scene does not light
 * itself (no punctual lights; emissive surfaces emitting under 1% of what
 * the sky would). */
int cv__environment_setup(cv_scene *s, const cv_scene_options *opt, cv_error *err);

/* Builds an environment from an equirectangular image; takes rgb. */
int cv__environment_from_image(int width, int height, float *rgb, cv_environment **out);

void cv__environment_free(cv_environment *env);

/* Radiance arriving along -dir (i.e. seen when looking in direction dir). */
cv_vec3 cv__environment_eval(const cv_environment *env, cv_vec3 dir);

/* Samples a direction; returns its radiance, sets *dir and the solid-angle
 * *pdf (0 when the map is black there). */
cv_vec3 cv__environment_sample(const cv_environment *env, float u1, float u2, cv_vec3 *dir,
                               float *pdf);

/* Solid-angle density of cv__environment_sample for dir. */
float cv__environment_pdf(const cv_environment *env, cv_vec3 dir);

#endif
