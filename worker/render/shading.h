/* shading.h: what the integrator knows about a surface point: position,
 * normals, texture coordinates, and the material with its textures applied. */
#ifndef CV_SHADING_H
#define CV_SHADING_H

#include "bvh.h"
#include "scene.h"

typedef struct cv_surface {
  cv_vec3 p;
  cv_vec3 ng; /* unit geometric normal; outward by the mesh's normals or winding */
  cv_vec3 ns; /* unit shading normal (interpolated, normal-mapped), same side as ng */
  float uv[2];
  const cv_material *material;
  /* Material parameters after texture lookup. */
  cv_vec3 base_color;
  float metallic, roughness, transmission;
  cv_vec3 emission;
} cv_surface;

/* Fills surf for a hit on s. */
void cv__surface_from_hit(const cv_scene *s, const cv_hit *hit, cv_surface *surf);

/* Emitted radiance of mesh `mesh` at barycentrics (b1, b2) of triangle prim
 * (emission factor x emission texture); emitters are two-sided. */
cv_vec3 cv__surface_emission(const cv_scene *s, uint32_t mesh, uint32_t prim, float b1, float b2);

/* Position and unit geometric normal of a triangle point. */
void cv__triangle_point(const cv_mesh *mesh, uint32_t prim, float b1, float b2, cv_vec3 *p,
                        cv_vec3 *ng, float *area);

#endif
