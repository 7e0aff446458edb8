/* bsdf.h: the scattering model behind cv_material at one surface point.
 *
 * Lobes: a Lambertian base, one GGX specular lobe (conductor Fresnel from
 * metallic, dielectric layer from specular; a perfect mirror below roughness
 * 0.03) and a smooth dielectric interface for transmission (refracting, or a
 * thin sheet). Non-delta lobes are sampled by lobe choice and evaluated as a
 * whole (one-sample MIS over lobes), so cv__bsdf_eval and the pdf of
 * cv__bsdf_sample agree for next-event MIS. */
#ifndef CV_BSDF_H
#define CV_BSDF_H

#include "shading.h"

typedef struct cv_bsdf {
  cv_frame frame;   /* shading frame, n facing the outgoing direction */
  cv_vec3 ng;       /* geometric normal on the same side */
  cv_vec3 diffuse;  /* albedo of the Lambertian lobe, weights applied */
  cv_vec3 f0_metal; /* metallic * base colour */
  float metallic;
  float f0_dielectric; /* F0 of the dielectric specular layer */
  float layer_weight;  /* (1-metallic)(1-transmission) specular */
  float alpha;         /* GGX alpha */
  int spec_delta;
  int lambert_only;   /* only the Lambertian lobe: the fast paths apply */
  float trans_weight; /* (1-metallic) transmission */
  cv_vec3 trans_tint;
  float eta; /* n_transmitted / n_incident for the interface */
  int thin;
  float p_diffuse, p_spec, p_trans;
  cv_vec3 albedo; /* feature for the denoiser */
} cv_bsdf;

typedef struct cv_bsdf_sample {
  cv_vec3 wi;     /* world direction */
  cv_vec3 weight; /* f |cos| / pdf */
  float pdf;      /* solid-angle pdf (non-delta); 0 for delta samples */
  int is_delta;
} cv_bsdf_sample;

/* Sets up the BSDF of surf seen from world direction wo (pointing away from
 * the surface). */
void cv__bsdf_init(cv_bsdf *b, const cv_surface *surf, cv_vec3 wo);

/* 1 if any lobe is not a delta (so light sampling can help). */
int cv__bsdf_has_smooth_lobes(const cv_bsdf *b);

/* f(wo, wi) |cos wi| over the non-delta lobes, and their combined pdf. */
cv_vec3 cv__bsdf_eval(const cv_bsdf *b, cv_vec3 wo, cv_vec3 wi, float *pdf);

/* Samples wi. Returns 0 if the sample carries no energy. */
int cv__bsdf_sample(const cv_bsdf *b, cv_vec3 wo, float u_lobe, float u1, float u2,
                    cv_bsdf_sample *out);

/* Exact unpolarised Fresnel reflectance of a dielectric interface, for
 * cos_i > 0 on the incident side and relative index eta = n_t / n_i. */
float cv__fresnel_dielectric(float cos_i, float eta);

#endif
