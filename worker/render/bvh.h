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

/* Closest hit along org + t dir, t in (tnear, tfar). Returns 1 on a hit. */
int cv__bvh_intersect(const cv_bvh *bvh, cv_vec3 org, cv_vec3 dir, float tnear, float tfar,
                      cv_hit *hit);

/* Any hit in (tnear, tfar)? */
int cv__bvh_occluded(const cv_bvh *bvh, cv_vec3 org, cv_vec3 dir, float tnear, float tfar);

#endif
