/* bsdf.c: Lambert, GGX (visible-normal sampling, Heitz 2018) and smooth
 * dielectric lobes. */
#include "bsdf.h"

#define SPEC_DELTA_ROUGHNESS 0.03f
#define MIN_ALPHA 1e-3f

float cv__fresnel_dielectric(float cos_i, float eta) {
  cos_i = cv_minf(cv_maxf(cos_i, 0.0f), 1.0f);
  float sin2_t = (1.0f - cos_i * cos_i) / (eta * eta);
  if (sin2_t >= 1.0f) return 1.0f;
  float cos_t = sqrtf(1.0f - sin2_t);
  float rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
  float rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
  return 0.5f * (rs * rs + rp * rp);
}

static float schlick_weight(float cos_theta) {
  float m = cv_minf(cv_maxf(1.0f - cos_theta, 0.0f), 1.0f);
  float m2 = m * m;
  return m2 * m2 * m;
}

/* Fresnel of the specular lobe: the conductor part plus the dielectric layer. */
static cv_vec3 spec_fresnel(const cv_bsdf *b, float cos_theta) {
  float w = schlick_weight(cos_theta);
  cv_vec3 metal = v3_add(b->f0_metal, v3_scale(v3_sub(v3s(b->metallic), b->f0_metal), w));
  float dielectric = b->layer_weight * (b->f0_dielectric + (1.0f - b->f0_dielectric) * w);
  return v3_add(metal, v3s(dielectric));
}

void cv__bsdf_init(cv_bsdf *b, const cv_surface *surf, cv_vec3 wo) {
  const cv_material *m = surf->material;
  cv_vec3 ng = surf->ng, ns = surf->ns;
  int outside = v3_dot(wo, ng) >= 0.0f;
  /* Every surface is two-sided: face the frame toward the viewer. The
   * interface of a transmissive material remembers which side it is on. */
  if (!outside) {
    ng = v3_neg(ng);
    ns = v3_neg(ns);
  }
  if (v3_dot(ns, wo) <= 1e-4f) ns = ng; /* shading normal facing away: fall back */
  b->frame = frame_from_normal(ns);
  b->ng = ng;
  float metal = surf->metallic, t = surf->transmission;
  b->metallic = metal;
  b->trans_weight = (1.0f - metal) * t;
  b->spec_delta = surf->roughness < SPEC_DELTA_ROUGHNESS;
  if (metal == 0.0f && t == 0.0f && m->specular == 0.0f) {
    /* Pure Lambertian, the most common case: no Fresnel to weigh. */
    b->lambert_only = 1;
    b->diffuse = surf->base_color;
    b->p_diffuse = 1.0f;
    b->p_spec = b->p_trans = 0.0f;
    b->albedo = v3_min(surf->base_color, v3s(1.0f));
    return;
  }
  b->lambert_only = 0;
  b->f0_metal = v3_scale(surf->base_color, metal);
  float ior = m->ior > 1.0f ? m->ior : 1.5f;
  float f0 = (ior - 1.0f) / (ior + 1.0f);
  b->f0_dielectric = f0 * f0;
  b->layer_weight = (1.0f - metal) * (1.0f - t) * m->specular;
  b->alpha = cv_maxf(surf->roughness * surf->roughness, MIN_ALPHA);
  b->trans_tint = surf->base_color;
  b->thin = m->thin_walled;
  /* A thin sheet has the same interface from both sides. */
  b->eta = (outside || b->thin) ? ior : 1.0f / ior;

  float cos_o = cv_maxf(v3_dot(wo, ns), 0.0f);
  float layer_f =
      b->layer_weight * (b->f0_dielectric + (1.0f - b->f0_dielectric) * schlick_weight(cos_o));
  b->diffuse = v3_scale(surf->base_color, (1.0f - metal) * (1.0f - t) * (1.0f - layer_f));
  cv_vec3 fo = spec_fresnel(b, cos_o);
  float w_spec = v3_luminance(fo);
  float w_diff = v3_luminance(b->diffuse);
  float w_trans = b->trans_weight;
  float total = w_spec + w_diff + w_trans;
  if (total > 0.0f) {
    b->p_spec = w_spec / total;
    b->p_diffuse = w_diff / total;
    b->p_trans = w_trans / total;
  } else {
    b->p_spec = b->p_diffuse = b->p_trans = 0.0f;
  }
  b->albedo = v3_min(v3_add(v3_add(b->diffuse, fo), v3_scale(surf->base_color, b->trans_weight)),
                     v3s(1.0f));
}

int cv__bsdf_has_smooth_lobes(const cv_bsdf *b) {
  return b->p_diffuse > 0.0f || (b->p_spec > 0.0f && !b->spec_delta);
}

static float ggx_d(float alpha, cv_vec3 h) {
  float a2 = alpha * alpha;
  float d = h.z * h.z * (a2 - 1.0f) + 1.0f;
  return a2 / (CV_PI * d * d);
}

static float ggx_lambda(float alpha, cv_vec3 w) {
  float cos2 = w.z * w.z;
  if (cos2 <= 0.0f) return 0.0f;
  float tan2 = cv_maxf(1.0f - cos2, 0.0f) / cos2;
  return 0.5f * (-1.0f + sqrtf(1.0f + alpha * alpha * tan2));
}

/* Non-delta f |cos wi| and pdf in the local frame. */
static cv_vec3 eval_local(const cv_bsdf *b, cv_vec3 wo, cv_vec3 wi, float *pdf) {
  *pdf = 0.0f;
  if (wo.z <= 0.0f || wi.z <= 0.0f) return v3s(0.0f);
  cv_vec3 f = v3_scale(b->diffuse, CV_INV_PI * wi.z);
  float p = b->p_diffuse * wi.z * CV_INV_PI;
  if (!b->spec_delta && b->p_spec > 0.0f) {
    cv_vec3 h = v3_normalize(v3_add(wo, wi));
    float d = ggx_d(b->alpha, h);
    float lo = ggx_lambda(b->alpha, wo), li = ggx_lambda(b->alpha, wi);
    float g2 = 1.0f / (1.0f + lo + li), g1 = 1.0f / (1.0f + lo);
    cv_vec3 fr = spec_fresnel(b, cv_maxf(v3_dot(wo, h), 0.0f));
    f = v3_add(f, v3_scale(fr, d * g2 / (4.0f * wo.z)));
    p += b->p_spec * g1 * d / (4.0f * wo.z);
  }
  *pdf = p;
  return f;
}

cv_vec3 cv__bsdf_eval(const cv_bsdf *b, cv_vec3 wo, cv_vec3 wi, float *pdf) {
  if (b->lambert_only) {
    /* Only the cosines matter: skip the change of frame. */
    float cos_o = v3_dot(wo, b->frame.n), cos_i = v3_dot(wi, b->frame.n);
    if (cos_o <= 0.0f || cos_i <= 0.0f) {
      *pdf = 0.0f;
      return v3s(0.0f);
    }
    *pdf = cos_i * CV_INV_PI;
    return v3_scale(b->diffuse, cos_i * CV_INV_PI);
  }
  return eval_local(b, frame_to_local(&b->frame, wo), frame_to_local(&b->frame, wi), pdf);
}

/* Heitz 2018: sample a GGX normal visible from wo. */
static cv_vec3 sample_ggx_vndf(float alpha, cv_vec3 wo, float u1, float u2) {
  cv_vec3 vh = v3_normalize(v3(alpha * wo.x, alpha * wo.y, wo.z));
  float lensq = vh.x * vh.x + vh.y * vh.y;
  cv_vec3 t1 = lensq > 0.0f ? v3_scale(v3(-vh.y, vh.x, 0.0f), 1.0f / sqrtf(lensq)) : v3(1, 0, 0);
  cv_vec3 t2 = v3_cross(vh, t1);
  float r = sqrtf(u1), phi = 2.0f * CV_PI * u2;
  float p1 = r * cosf(phi), p2 = r * sinf(phi);
  float s = 0.5f * (1.0f + vh.z);
  p2 = (1.0f - s) * sqrtf(cv_maxf(0.0f, 1.0f - p1 * p1)) + s * p2;
  cv_vec3 nh = v3_add(v3_add(v3_scale(t1, p1), v3_scale(t2, p2)),
                      v3_scale(vh, sqrtf(cv_maxf(0.0f, 1.0f - p1 * p1 - p2 * p2))));
  return v3_normalize(v3(alpha * nh.x, alpha * nh.y, cv_maxf(1e-6f, nh.z)));
}

static int sample_transmission(const cv_bsdf *b, cv_vec3 wo, float u, cv_bsdf_sample *out) {
  float fresnel = cv__fresnel_dielectric(wo.z, b->eta);
  float lobe = b->trans_weight / b->p_trans;
  out->is_delta = 1;
  out->pdf = 0.0f;
  if (b->thin) {
    /* A sheet reflects R + T^2 R / (1 - R^2) = 2R / (1+R) in total. */
    float r = 2.0f * fresnel / (1.0f + fresnel);
    if (u < r) {
      out->wi = v3(-wo.x, -wo.y, wo.z);
      out->weight = v3s(lobe);
    } else {
      out->wi = v3_neg(wo);
      out->weight = v3_scale(b->trans_tint, lobe);
    }
    return 1;
  }
  if (u < fresnel) {
    out->wi = v3(-wo.x, -wo.y, wo.z);
    out->weight = v3s(lobe);
    return 1;
  }
  float eta = b->eta;
  float sin2_t = (1.0f - wo.z * wo.z) / (eta * eta);
  float cos_t = sqrtf(cv_maxf(0.0f, 1.0f - sin2_t));
  out->wi = v3_normalize(v3(-wo.x / eta, -wo.y / eta, -cos_t));
  /* Radiance is compressed by (n_i/n_t)^2 when it crosses into the denser medium. */
  out->weight = v3_scale(b->trans_tint, lobe / (eta * eta));
  return 1;
}

int cv__bsdf_sample(const cv_bsdf *b, cv_vec3 wo_world, float u_lobe, float u1, float u2,
                    cv_bsdf_sample *out) {
  cv_vec3 wi;
  if (b->lambert_only) {
    if (v3_dot(wo_world, b->frame.n) <= 0.0f) return 0;
    /* Cosine sampling of a Lambertian: f cos / pdf is the albedo itself. */
    float r = sqrtf(u1), phi = 2.0f * CV_PI * u2;
    wi = v3(r * cosf(phi), r * sinf(phi), sqrtf(cv_maxf(0.0f, 1.0f - u1)));
    if (wi.z <= 0.0f) return 0;
    out->wi = frame_to_world(&b->frame, wi);
    out->weight = b->diffuse;
    out->pdf = wi.z * CV_INV_PI;
    out->is_delta = 0;
    return 1;
  }
  cv_vec3 wo = frame_to_local(&b->frame, wo_world);
  if (wo.z <= 0.0f) return 0;
  if (u_lobe < b->p_trans) {
    if (!sample_transmission(b, wo, u1, out)) return 0;
    out->wi = frame_to_world(&b->frame, out->wi);
    return 1;
  }
  u_lobe -= b->p_trans;
  if (u_lobe < b->p_spec) {
    if (b->spec_delta) {
      out->wi = frame_to_world(&b->frame, v3(-wo.x, -wo.y, wo.z));
      out->weight = v3_scale(spec_fresnel(b, wo.z), 1.0f / b->p_spec);
      out->pdf = 0.0f;
      out->is_delta = 1;
      return 1;
    }
    cv_vec3 h = sample_ggx_vndf(b->alpha, wo, u1, u2);
    wi = v3_sub(v3_scale(h, 2.0f * v3_dot(wo, h)), wo);
  } else if (b->p_diffuse > 0.0f) {
    float r = sqrtf(u1), phi = 2.0f * CV_PI * u2;
    wi = v3(r * cosf(phi), r * sinf(phi), sqrtf(cv_maxf(0.0f, 1.0f - u1)));
  } else {
    return 0;
  }
  if (wi.z <= 0.0f) return 0;
  float pdf;
  cv_vec3 f = eval_local(b, wo, wi, &pdf);
  if (!(pdf > 0.0f)) return 0;
  out->wi = frame_to_world(&b->frame, wi);
  out->weight = v3_scale(f, 1.0f / pdf);
  out->pdf = pdf;
  out->is_delta = 0;
  return 1;
}
