/* shading.c: surface interactions: interpolation, normal mapping, texture
 * lookups of the material parameters. */
#include "shading.h"

static cv_vec3 vertex3(const float *a, uint32_t i) {
  return v3(a[3 * (size_t)i], a[3 * (size_t)i + 1], a[3 * (size_t)i + 2]);
}

void cv__triangle_point(const cv_mesh *mesh, uint32_t prim, float b1, float b2, cv_vec3 *p,
                        cv_vec3 *ng, float *area) {
  const uint32_t *idx = &mesh->indices[3 * (size_t)prim];
  cv_vec3 p0 = vertex3(mesh->positions, idx[0]), p1 = vertex3(mesh->positions, idx[1]),
          p2 = vertex3(mesh->positions, idx[2]);
  float b0 = 1.0f - b1 - b2;
  *p = v3_add(v3_add(v3_scale(p0, b0), v3_scale(p1, b1)), v3_scale(p2, b2));
  cv_vec3 n = v3_cross(v3_sub(p1, p0), v3_sub(p2, p0));
  float len = v3_length(n);
  if (area) *area = 0.5f * len;
  *ng = len > 0.0f ? v3_scale(n, 1.0f / len) : v3(0.0f, 0.0f, 1.0f);
}

static void interpolate_uv(const cv_mesh *mesh, uint32_t prim, float b1, float b2, float uv[2]) {
  if (!mesh->uvs) {
    uv[0] = uv[1] = 0.0f;
    return;
  }
  const uint32_t *idx = &mesh->indices[3 * (size_t)prim];
  float b0 = 1.0f - b1 - b2;
  for (int k = 0; k < 2; k++)
    uv[k] = b0 * mesh->uvs[2 * (size_t)idx[0] + k] + b1 * mesh->uvs[2 * (size_t)idx[1] + k] +
            b2 * mesh->uvs[2 * (size_t)idx[2] + k];
}

static cv_vec3 sample_rgb(const cv_scene *s, const cv_texture_ref *ref, const float uv[2],
                          float *alpha_out) {
  float rgba[4];
  cv__texture_sample(&s->textures[ref->texture], ref, uv[0], uv[1], rgba);
  if (alpha_out) *alpha_out = rgba[3];
  return v3(rgba[0], rgba[1], rgba[2]);
}

cv_vec3 cv__surface_emission(const cv_scene *s, uint32_t mesh_index, uint32_t prim, float b1,
                             float b2) {
  const cv_mesh *mesh = &s->meshes[mesh_index];
  const cv_material *m = &s->materials[mesh->material];
  if (v3_is_zero(m->emission)) return v3s(0.0f);
  if (m->emission_tex.texture < 0) return m->emission;
  float uv[2];
  interpolate_uv(mesh, prim, b1, b2, uv);
  return v3_mul(m->emission, sample_rgb(s, &m->emission_tex, uv, NULL));
}

/* Tangent frame from the triangle's uv parametrisation, for normal maps. */
static int triangle_tangent(const cv_mesh *mesh, uint32_t prim, cv_vec3 n, cv_vec3 *t, cv_vec3 *b) {
  const uint32_t *idx = &mesh->indices[3 * (size_t)prim];
  cv_vec3 p0 = vertex3(mesh->positions, idx[0]), p1 = vertex3(mesh->positions, idx[1]),
          p2 = vertex3(mesh->positions, idx[2]);
  const float *uv0 = &mesh->uvs[2 * (size_t)idx[0]], *uv1 = &mesh->uvs[2 * (size_t)idx[1]],
              *uv2 = &mesh->uvs[2 * (size_t)idx[2]];
  float du1 = uv1[0] - uv0[0], dv1 = uv1[1] - uv0[1];
  float du2 = uv2[0] - uv0[0], dv2 = uv2[1] - uv0[1];
  float det = du1 * dv2 - du2 * dv1;
  if (fabsf(det) < 1e-20f) return 0;
  float inv = 1.0f / det;
  cv_vec3 e1 = v3_sub(p1, p0), e2 = v3_sub(p2, p0);
  cv_vec3 dpdu = v3_scale(v3_sub(v3_scale(e1, dv2), v3_scale(e2, dv1)), inv);
  cv_vec3 dpdv = v3_scale(v3_sub(v3_scale(e2, du1), v3_scale(e1, du2)), inv);
  /* Gram-Schmidt against the shading normal. */
  cv_vec3 tt = v3_sub(dpdu, v3_scale(n, v3_dot(n, dpdu)));
  if (v3_length(tt) < 1e-20f) return 0;
  *t = v3_normalize(tt);
  /* glTF's v runs down the image, so its bitangent is -dp/dv; keep the
   * handedness of the parametrisation. */
  float handed = v3_dot(v3_cross(n, *t), dpdv) < 0.0f ? 1.0f : -1.0f;
  *b = v3_scale(v3_cross(n, *t), handed);
  return 1;
}

void cv__surface_from_hit(const cv_scene *s, const cv_hit *hit, cv_surface *surf) {
  const cv_mesh *mesh = &s->meshes[hit->mesh];
  const cv_material *m = &s->materials[mesh->material];
  const uint32_t *idx = &mesh->indices[3 * (size_t)hit->prim];
  float b0 = 1.0f - hit->u - hit->v;
  surf->p = v3_add(v3_add(v3_scale(vertex3(mesh->positions, idx[0]), b0),
                          v3_scale(vertex3(mesh->positions, idx[1]), hit->u)),
                   v3_scale(vertex3(mesh->positions, idx[2]), hit->v));
  /* Embree's Ng is cross(v1 - v0, v2 - v0): counter-clockwise is the front. */
  cv_vec3 ng = v3_normalize(hit->ng);
  cv_vec3 ns = ng;
  if (mesh->normals) {
    cv_vec3 n = v3_add(v3_add(v3_scale(vertex3(mesh->normals, idx[0]), b0),
                              v3_scale(vertex3(mesh->normals, idx[1]), hit->u)),
                       v3_scale(vertex3(mesh->normals, idx[2]), hit->v));
    if (v3_length(n) > 1e-12f && v3_is_finite(n)) {
      ns = v3_normalize(n);
      /* The vertex normals say which side is out; the winding may disagree. */
      if (v3_dot(ns, ng) < 0.0f) ng = v3_neg(ng);
    }
  }
  surf->material = m;
  surf->base_color = m->base_color;
  surf->metallic = m->metallic;
  surf->roughness = m->roughness;
  surf->transmission = m->transmission;
  surf->emission = m->emission;
  surf->uv[0] = surf->uv[1] = 0.0f;
  int textured = m->base_color_tex.texture >= 0 || m->metal_rough_tex.texture >= 0 ||
                 m->transmission_tex.texture >= 0 || m->emission_tex.texture >= 0 ||
                 m->normal_tex.texture >= 0;
  /* Factors are clamped to [0, 1] once, at finalize; texels are in [0, 1]
   * too, so their products need no clamping here. */
  if (textured && mesh->uvs) {
    interpolate_uv(mesh, hit->prim, hit->u, hit->v, surf->uv);
    if (m->base_color_tex.texture >= 0)
      surf->base_color =
          v3_mul(surf->base_color, sample_rgb(s, &m->base_color_tex, surf->uv, NULL));
    if (m->metal_rough_tex.texture >= 0) {
      cv_vec3 mr = sample_rgb(s, &m->metal_rough_tex, surf->uv, NULL);
      surf->roughness *= mr.y;
      surf->metallic *= mr.z;
    }
    if (m->transmission_tex.texture >= 0)
      surf->transmission *= sample_rgb(s, &m->transmission_tex, surf->uv, NULL).x;
    if (m->emission_tex.texture >= 0 && !v3_is_zero(m->emission))
      surf->emission = v3_mul(surf->emission, sample_rgb(s, &m->emission_tex, surf->uv, NULL));
    if (m->normal_tex.texture >= 0) {
      cv_vec3 t, b;
      if (triangle_tangent(mesh, hit->prim, ns, &t, &b)) {
        cv_vec3 tn = sample_rgb(s, &m->normal_tex, surf->uv, NULL);
        tn = v3(2.0f * tn.x - 1.0f, 2.0f * tn.y - 1.0f, 2.0f * tn.z - 1.0f);
        tn.x *= m->normal_scale;
        tn.y *= m->normal_scale;
        cv_vec3 mapped = v3_add(v3_add(v3_scale(t, tn.x), v3_scale(b, tn.y)), v3_scale(ns, tn.z));
        if (v3_length(mapped) > 1e-12f && v3_is_finite(mapped)) ns = v3_normalize(mapped);
      }
    }
  }
  surf->ng = ng;
  surf->ns = ns;
}
