/* test_bsdf.c: the BSDF's sampling agrees with its evaluation: the pdf a
 * sample reports is the pdf eval reports for that direction, the pdf
 * integrates to the probability of the smooth lobes, and the mean sample
 * weight equals the directional albedo integrated by uniform sampling.
 * Also Fresnel against closed forms. */
#include "bsdf.h"
#include "cv_test.h"
#include "sampler.h"

#define N 400000

static cv_surface make_surface(const cv_material *m) {
  cv_surface s;
  s.p = v3s(0.0f);
  s.ng = s.ns = v3(0, 0, 1);
  s.uv[0] = s.uv[1] = 0.0f;
  s.material = m;
  s.base_color = m->base_color;
  s.metallic = m->metallic;
  s.roughness = m->roughness;
  s.transmission = m->transmission;
  s.emission = m->emission;
  return s;
}

static void check(const char *label, const cv_material *m, float cos_o) {
  cv_surface surf = make_surface(m);
  cv_vec3 wo = v3(sqrtf(1.0f - cos_o * cos_o), 0.0f, cos_o);
  cv_bsdf b;
  cv__bsdf_init(&b, &surf, wo);
  cv_sampler rng;
  cv__sampler_init(&rng, 1, 2, 3, 4);
  double sampled = 0.0, pdf_integral = 0.0, albedo_uniform = 0.0;
  double worst_pdf_mismatch = 0.0;
  for (int i = 0; i < N; i++) {
    cv_bsdf_sample bs;
    float ul = cv__sampler_next(&rng), u1 = cv__sampler_next(&rng), u2 = cv__sampler_next(&rng);
    if (cv__bsdf_sample(&b, wo, ul, u1, u2, &bs) && !bs.is_delta) {
      sampled += v3_luminance(bs.weight);
      float pdf;
      cv__bsdf_eval(&b, wo, bs.wi, &pdf);
      worst_pdf_mismatch = fmax(worst_pdf_mismatch, fabs(pdf - bs.pdf) / fmax(pdf, 1e-6));
    }
    /* Uniform hemisphere direction. */
    float z = cv__sampler_next(&rng), phi = 2.0f * CV_PI * cv__sampler_next(&rng);
    float r = sqrtf(fmaxf(0.0f, 1.0f - z * z));
    cv_vec3 wi = v3(r * cosf(phi), r * sinf(phi), z);
    float pdf;
    cv_vec3 f = cv__bsdf_eval(&b, wo, wi, &pdf);
    albedo_uniform += v3_luminance(f) * 2.0 * CV_PI;
    pdf_integral += pdf * 2.0 * CV_PI;
  }
  sampled /= N;
  albedo_uniform /= N;
  pdf_integral /= N;
  double smooth_p = b.p_diffuse + b.p_spec;
  printf(
      "%-22s albedo: sampled %.4f uniform %.4f | pdf integral %.4f (smooth lobes %.4f) | "
      "pdf mismatch %.2g\n",
      label, sampled, albedo_uniform, pdf_integral, smooth_p, worst_pdf_mismatch);
  ASSERT_TRUE(worst_pdf_mismatch < 1e-3);
  ASSERT_TRUE(pdf_integral <= smooth_p * 1.02 + 1e-3);
  /* Rough GGX reflects part of its visible normals below the horizon (those
   * samples are dropped, which is unbiased), so the integral may be lower. */
  ASSERT_TRUE(pdf_integral >= smooth_p * (m->roughness > 0.5f ? 0.4 : 0.85));
  ASSERT_NEAR(sampled, albedo_uniform, 0.03 * albedo_uniform + 2e-3);
  ASSERT_TRUE(albedo_uniform <= 1.0 + 0.02);
}

int main(void) {
  ASSERT_NEAR(cv__fresnel_dielectric(1.0f, 1.5f), 0.04, 1e-6);
  ASSERT_NEAR(cv__fresnel_dielectric(0.1f, 1.0f / 1.5f), 1.0, 0.0); /* total internal reflection */
  ASSERT_NEAR(cv__fresnel_dielectric(0.0f, 1.5f), 1.0, 1e-6);       /* grazing */

  cv_material m;
  cv__material_default(&m);
  m.base_color = v3s(0.8f);
  check("lambert", &m, 0.7f);
  m.specular = 1.0f;
  m.roughness = 0.4f;
  check("plastic r=0.4", &m, 0.7f);
  m.metallic = 1.0f;
  m.roughness = 0.2f;
  check("metal r=0.2", &m, 0.9f);
  m.roughness = 0.6f;
  check("metal r=0.6 grazing", &m, 0.3f);
  m.roughness = 1.0f;
  check("metal r=1", &m, 0.8f);
  printf("bsdf: ok\n");
  return 0;
}
