/* lights.h: every light of a scene in one table (punctual lights, emissive
 * triangles, the environment), sampled in proportion to estimated power. */
#ifndef CV_LIGHTS_H
#define CV_LIGHTS_H

#include "scene.h"

typedef struct cv_light_sample {
  cv_vec3 wi;       /* unit direction from the shading point to the light */
  float distance;   /* to the light point; INFINITY for environment/directional */
  cv_vec3 radiance; /* incident radiance (area, environment) or I/r^2 (punctual) */
  float pdf;        /* solid-angle density incl. selection; selection only if delta */
  int is_delta;
} cv_light_sample;

/* Builds *out for s (after the environment is set up). */
int cv__light_table_build(cv_scene *s, cv_light_table **out, cv_error *err);
void cv__light_table_free(cv_light_table *t);
uint64_t cv__light_table_emissive_triangles(const cv_light_table *t);

/* 1 if the table has any light at all. */
int cv__light_table_has_lights(const cv_light_table *t);

/* Samples a light as seen from p. Returns 0 when no light could be sampled
 * (empty table, or the sample carries no energy). */
int cv__light_sample(const cv_scene *s, cv_vec3 p, float u_select, float u1, float u2,
                     cv_light_sample *out);

/* Solid-angle density with which cv__light_sample, from p, would pick the
 * point light_p (normal light_ng) on triangle prim of mesh. */
float cv__light_pdf_triangle(const cv_scene *s, uint32_t mesh, uint32_t prim, cv_vec3 p,
                             cv_vec3 light_p, cv_vec3 light_ng);

/* Solid-angle density of sampling the environment in direction dir. */
float cv__light_pdf_environment(const cv_scene *s, cv_vec3 dir);

#endif
