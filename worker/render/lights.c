/* lights.c: the power-proportional light table and light sampling. */
#include "lights.h"

#include "environment.h"
#include "shading.h"

#include <stdlib.h>
#include <string.h>

typedef enum entry_kind { ENTRY_PUNCTUAL, ENTRY_TRIANGLE, ENTRY_ENVIRONMENT } entry_kind;

typedef struct light_entry {
  uint32_t kind;
  uint32_t mesh;  /* ENTRY_TRIANGLE */
  uint32_t index; /* punctual light index or triangle index */
  float area;     /* ENTRY_TRIANGLE */
} light_entry;

struct cv_light_table {
  uint32_t count;
  light_entry *entries;
  float *cdf; /* count+1 */
  float *pmf; /* count */
  uint64_t emissive_triangles;
  uint32_t first_triangle_entry; /* triangle entries follow the punctual ones */
  int64_t environment_entry;     /* -1 if none */
  float scene_radius;
};

void cv__light_table_free(cv_light_table *t) {
  if (!t) return;
  free(t->entries);
  free(t->cdf);
  free(t->pmf);
  free(t);
}

uint64_t cv__light_table_emissive_triangles(const cv_light_table *t) {
  return t ? t->emissive_triangles : 0;
}

int cv__light_table_has_lights(const cv_light_table *t) { return t && t->count > 0; }

static float emission_luminance(const cv_scene *s, const cv_material *m) {
  cv_vec3 e = m->emission;
  if (m->emission_tex.texture >= 0) {
    const float *avg = s->textures[m->emission_tex.texture].average;
    e = v3_mul(e, v3(avg[0], avg[1], avg[2]));
  }
  return v3_luminance(e);
}

int cv__light_table_build(cv_scene *s, cv_light_table **out, cv_error *err) {
  *out = NULL;
  cv_light_table *t = calloc(1, sizeof *t);
  if (!t) return cv_error_set(err, CV_ENOMEM, s->source, 0, "out of memory");
  t->environment_entry = -1;
  t->scene_radius = 0.5f * v3_length(v3_sub(s->bounds_max, s->bounds_min));
  uint64_t max_entries = s->num_lights + (s->environment ? 1 : 0);
  for (uint32_t i = 0; i < s->num_meshes; i++) {
    cv_mesh *mesh = &s->meshes[i];
    const cv_material *m = &s->materials[mesh->material];
    mesh->first_emitter = -1;
    if (emission_luminance(s, m) > 0.0f) {
      mesh->first_emitter = (int64_t)t->emissive_triangles;
      t->emissive_triangles += mesh->num_triangles;
    }
  }
  max_entries += t->emissive_triangles;
  t->entries = malloc(sizeof *t->entries * (max_entries ? max_entries : 1));
  double *power = malloc(sizeof *power * (max_entries ? max_entries : 1));
  if (!t->entries || !power) {
    free(power);
    cv__light_table_free(t);
    return cv_error_set(err, CV_ENOMEM, s->source, 0, "out of memory");
  }
  uint32_t n = 0;
  const double r = t->scene_radius > 0.0f ? t->scene_radius : 1.0;
  for (uint32_t i = 0; i < s->num_lights; i++) {
    const cv_punctual_light *l = &s->lights[i];
    double lum = v3_luminance(l->intensity);
    double p = l->type == CV_LIGHT_DIRECTIONAL ? lum * CV_PI * r * r : 4.0 * CV_PI * lum;
    if (p > 0.0) {
      t->entries[n] = (light_entry){ENTRY_PUNCTUAL, 0, i, 0.0f};
      power[n++] = p;
    }
  }
  t->first_triangle_entry = n;
  for (uint32_t i = 0; i < s->num_meshes; i++) {
    const cv_mesh *mesh = &s->meshes[i];
    if (mesh->first_emitter < 0) continue;
    double lum = emission_luminance(s, &s->materials[mesh->material]);
    for (uint32_t k = 0; k < mesh->num_triangles; k++) {
      cv_vec3 p, ng;
      float area;
      cv__triangle_point(mesh, k, 0.3f, 0.3f, &p, &ng, &area);
      /* Two-sided emitter: pi L A per side. Zero-area triangles stay in the
       * table (the mesh's emitter indices must stay contiguous) with p = 0. */
      t->entries[n] = (light_entry){ENTRY_TRIANGLE, i, k, area};
      power[n++] = 2.0 * CV_PI * lum * area;
    }
  }
  if (s->environment && s->environment->average_luminance > 0.0) {
    t->environment_entry = n;
    t->entries[n] = (light_entry){ENTRY_ENVIRONMENT, 0, 0, 0.0f};
    power[n++] = CV_PI * s->environment->average_luminance * 4.0 * CV_PI * r * r;
  }
  t->count = n;
  t->cdf = malloc(sizeof(float) * (n + 1));
  t->pmf = malloc(sizeof(float) * (n ? n : 1));
  if (!t->cdf || !t->pmf) {
    free(power);
    cv__light_table_free(t);
    return cv_error_set(err, CV_ENOMEM, s->source, 0, "out of memory");
  }
  double total = 0.0;
  for (uint32_t i = 0; i < n; i++) total += power[i];
  if (!(total > 0.0)) t->count = n = 0;
  double acc = 0.0;
  t->cdf[0] = 0.0f;
  for (uint32_t i = 0; i < n; i++) {
    t->pmf[i] = (float)(power[i] / total);
    acc += power[i];
    t->cdf[i + 1] = (float)(acc / total);
  }
  if (n) t->cdf[n] = 1.0f;
  free(power);
  *out = t;
  return CV_OK;
}

static uint32_t pick_entry(const cv_light_table *t, float u) {
  uint32_t lo = 0, hi = t->count - 1;
  while (lo < hi) {
    uint32_t mid = (lo + hi + 1) / 2;
    if (t->cdf[mid] <= u)
      lo = mid;
    else
      hi = mid - 1;
  }
  /* Skip zero-probability entries that share a CDF value. */
  while (t->pmf[lo] <= 0.0f && lo + 1 < t->count) lo++;
  return lo;
}

static int sample_punctual(const cv_punctual_light *l, cv_vec3 p, cv_light_sample *out) {
  if (l->type == CV_LIGHT_DIRECTIONAL) {
    out->wi = v3_neg(l->direction);
    out->distance = INFINITY;
    out->radiance = l->intensity;
    return 1;
  }
  cv_vec3 d = v3_sub(l->position, p);
  float dist2 = v3_dot(d, d);
  if (!(dist2 > 0.0f)) return 0;
  float dist = sqrtf(dist2);
  out->wi = v3_scale(d, 1.0f / dist);
  out->distance = dist;
  float falloff = 1.0f;
  if (l->type == CV_LIGHT_SPOT) {
    float cos_angle = v3_dot(v3_neg(out->wi), l->direction);
    if (cos_angle <= l->cos_outer) return 0;
    if (cos_angle < l->cos_inner) {
      float x = (cos_angle - l->cos_outer) / cv_maxf(l->cos_inner - l->cos_outer, 1e-6f);
      falloff = x * x;
    }
  }
  out->radiance = v3_scale(l->intensity, falloff / dist2);
  return 1;
}

/* Uniform point on a triangle (square-root parametrisation). */
static void sample_triangle_barycentrics(float u1, float u2, float *b1, float *b2) {
  float su = sqrtf(u1);
  *b1 = 1.0f - su;
  *b2 = u2 * su;
}

int cv__light_sample(const cv_scene *s, cv_vec3 p, float u_select, float u1, float u2,
                     cv_light_sample *out) {
  const cv_light_table *t = s->light_table;
  if (!t || t->count == 0) return 0;
  uint32_t i = pick_entry(t, u_select);
  const light_entry *e = &t->entries[i];
  float select = t->pmf[i];
  if (!(select > 0.0f)) return 0;
  out->is_delta = 0;
  switch (e->kind) {
    case ENTRY_PUNCTUAL:
      out->is_delta = 1;
      out->pdf = select;
      return sample_punctual(&s->lights[e->index], p, out);
    case ENTRY_TRIANGLE: {
      float b1, b2, area;
      sample_triangle_barycentrics(u1, u2, &b1, &b2);
      cv_vec3 lp, ln;
      cv__triangle_point(&s->meshes[e->mesh], e->index, b1, b2, &lp, &ln, &area);
      cv_vec3 d = v3_sub(lp, p);
      float dist2 = v3_dot(d, d);
      if (!(dist2 > 0.0f) || !(area > 0.0f)) return 0;
      float dist = sqrtf(dist2);
      out->wi = v3_scale(d, 1.0f / dist);
      float cos_light = fabsf(v3_dot(ln, out->wi));
      if (cos_light < 1e-7f) return 0;
      out->distance = dist;
      out->pdf = select * dist2 / (cos_light * area);
      out->radiance = cv__surface_emission(s, e->mesh, e->index, b1, b2);
      return !v3_is_zero(out->radiance);
    }
    case ENTRY_ENVIRONMENT: {
      float pdf;
      out->radiance = cv__environment_sample(s->environment, u1, u2, &out->wi, &pdf);
      if (!(pdf > 0.0f)) return 0;
      out->distance = INFINITY;
      out->pdf = select * pdf;
      return 1;
    }
    default:
      return 0;
  }
}

float cv__light_pdf_triangle(const cv_scene *s, uint32_t mesh, uint32_t prim, cv_vec3 p,
                             cv_vec3 light_p, cv_vec3 light_ng) {
  const cv_light_table *t = s->light_table;
  const cv_mesh *m = &s->meshes[mesh];
  if (!t || t->count == 0 || m->first_emitter < 0) return 0.0f;
  uint64_t i = t->first_triangle_entry + (uint64_t)m->first_emitter + prim;
  if (i >= t->count) return 0.0f;
  const light_entry *e = &t->entries[i];
  if (!(e->area > 0.0f)) return 0.0f;
  cv_vec3 d = v3_sub(light_p, p);
  float dist2 = v3_dot(d, d);
  float cos_light = fabsf(v3_dot(light_ng, v3_normalize(d)));
  if (cos_light < 1e-7f) return 0.0f;
  return t->pmf[i] * dist2 / (cos_light * e->area);
}

float cv__light_pdf_environment(const cv_scene *s, cv_vec3 dir) {
  const cv_light_table *t = s->light_table;
  if (!t || t->environment_entry < 0 || t->count == 0) return 0.0f;
  return t->pmf[t->environment_entry] * cv__environment_pdf(s->environment, dir);
}
