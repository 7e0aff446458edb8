/* scene_fixtures.h: scenes built in code for renderer tests, through the
 * same internal builder the loaders use (worker/scene/scene.h). */
#ifndef CV_SCENE_FIXTURES_H
#define CV_SCENE_FIXTURES_H

#include "cv_moments.h"
#include "scene.h"

/* Adds a UV sphere (flat facets, outward winding) with material `material`. */
void fixture_add_sphere(cv_scene *s, cv_vec3 center, float radius, int rings, uint32_t material);

/* Adds the quad a, b, c, d (two triangles) with material `material`. */
void fixture_add_quad(cv_scene *s, cv_vec3 a, cv_vec3 b, cv_vec3 c, cv_vec3 d, uint32_t material);

/* Adds a material and returns its index (aborts on failure). */
uint32_t fixture_add_material(cv_scene *s, const cv_material *m);

/* Finalises s and prepares it for rendering (light table, BVH), as
 * cv_scene_load does; aborts with the error message on failure. */
void fixture_finalize(cv_scene *s, const cv_scene_options *opt);

/* Sets a pinhole camera. */
void fixture_camera(cv_scene *s, cv_vec3 pos, cv_vec3 target, cv_vec3 up, float vfov);

/* Mean of channel c over the pixels of m in [x0,x1) x [y0,y1), and its
 * standard error from the per-pixel variances of the mean. */
void fixture_region_mean(const cv_moments *m, int c, int x0, int y0, int x1, int y1, double *mean,
                         double *stderr_out);

#endif
