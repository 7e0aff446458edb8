/* bvh.h: the Embree BVH of a scene (one device and one RTCScene per scene;
 * geometry id = mesh index, primitive id = triangle index). */
#ifndef CV_BVH_H
#define CV_BVH_H

#include "scene.h"

typedef struct cv_hit {
  float t;
  uint32_t mesh; /* CV_HIT_NONE when nothing was hit */
  uint32_t prim;
  float u, v; /* barycentrics of vertices 1 and 2 */
  cv_vec3 ng; /* unnormalised geometric normal, Embree's orientation */
} cv_hit;

#define CV_HIT_NONE 0xffffffffu

/* Builds s's BVH with `threads` threads (0 = all). *out is new. */
int cv__bvh_build(const cv_scene *s, int threads, cv_bvh **out, cv_error *err);
void cv__bvh_free(cv_bvh *bvh);

/* The largest origin or direction component Embree accepts (its
 * FLT_LARGE, 1.844e18), a little below it. */
#define CV_RAY_MAX_COORDINATE 1.8e18f

/* Closest hit along org + t dir, t in (tnear, tfar). Returns 1 on a hit, 0
 * on a miss, -1 (hit->mesh = CV_HIT_NONE, nothing traced) for a ray Embree
 * would refuse: a component beyond CV_RAY_MAX_COORDINATE, a zero or
 * non-finite direction, NaN or negative bounds. */
int cv__bvh_intersect(const cv_bvh *bvh, cv_vec3 org, cv_vec3 dir, float tnear, float tfar,
                      cv_hit *hit);

/* Any hit in (tnear, tfar)? 1 yes, 0 no, -1 an invalid ray (as above,
 * nothing traced). */
int cv__bvh_occluded(const cv_bvh *bvh, cv_vec3 org, cv_vec3 dir, float tnear, float tfar);

#endif
