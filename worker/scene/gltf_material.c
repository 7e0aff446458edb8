/* gltf_material.c: glTF materials -> cv_material (metallic-roughness core,
 * KHR_materials_emissive_strength, _transmission, _ior, _volume, _specular,
 * KHR_texture_transform), and the images they use, decoded once per
 * (image, colour space) through texture.c. */
#include "gltf_internal.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* --- images and textures --- */

/* Decodes images[image] as sRGB or linear into a scene texture. */
static int load_image(cv__gltf *g, int64_t image, int srgb, const char *what, int32_t *out) {
  int32_t *slot = &g->image_map[2 * (size_t)image + (srgb ? 1 : 0)];
  if (*slot >= 0) {
    *out = *slot;
    return CV_OK;
  }
  char name[40];
  snprintf(name, sizeof name, "images[%lld]", (long long)image);
  json_t *obj;
  int rc = cv__gltf_item(g, g->images, (size_t)image, name, &obj);
  if (rc) return rc;
  json_t *uri = json_object_get(obj, "uri");
  int64_t view;
  if ((rc = cv__gltf_get_index(g, obj, "bufferView", g->n_views, name, &view))) return rc;
  cv_texture tex;
  memset(&tex, 0, sizeof tex);
  cv_error e;
  cv_error_clear(&e);
  char label[4096];
  if (uri && json_is_string(uri) && strncmp(json_string_value(uri), "data:", 5) == 0) {
    uint8_t *bytes;
    size_t size;
    if ((rc = cv__gltf_decode_data_uri(g, json_string_value(uri), name, &bytes, &size))) return rc;
    snprintf(label, sizeof label, "%s %s (data: URI)", g->path, name);
    rc = cv__texture_load_memory(&tex, bytes, size, srgb, label, &e);
    free(bytes);
  } else if (uri && json_is_string(uri)) {
    if ((rc = cv__gltf_resolve_uri(g, json_string_value(uri), name, label, sizeof label)))
      return rc;
    rc = cv__texture_load_file(&tex, label, srgb, &e);
  } else if (uri) {
    return cv__gltf_fail(g, CV_EPARSE, "%s: uri is not a string", name);
  } else if (view >= 0) {
    const uint8_t *bytes;
    size_t size;
    if ((rc = cv__gltf_view_bytes(g, view, name, &bytes, &size))) return rc;
    snprintf(label, sizeof label, "%s %s (bufferViews[%lld])", g->path, name, (long long)view);
    rc = cv__texture_load_memory(&tex, bytes, size, srgb, label, &e);
  } else {
    return cv__gltf_fail(g, CV_EPARSE, "%s has neither uri nor bufferView", name);
  }
  if (rc) {
    cv__texture_free(&tex);
    char msg[CV_ERROR_MESSAGE_MAX];
    cv_error_format(&e, msg, sizeof msg);
    return cv__gltf_fail(g, rc, "%s (used by %s): %s", name, what, msg);
  }
  int64_t index = cv__scene_add_texture(g->s, &tex);
  if (index < 0)
    return cv__gltf_fail(g, (int)index, "%s: cannot add texture (%s; at most %u textures)", name,
                         cv_strerror((int)index), CV_SCENE_MAX_TEXTURES);
  *slot = (int32_t)index;
  *out = (int32_t)index;
  return CV_OK;
}

/* KHR_texture_transform: uv' = T(offset) R(rotation) S(scale) uv, rotation
 * counter-clockwise in the glTF (v down) frame, as in the extension's
 * example (offset [0,1], rotation pi/2, scale 0.5 selects the lower-left
 * quadrant rotated clockwise). */
static int texture_transform(cv__gltf *g, json_t *ext, const char *what, cv_texture_ref *ref) {
  if (!json_is_object(ext))
    return cv__gltf_fail(g, CV_EPARSE, "%s: KHR_texture_transform is not an object", what);
  double offset[2] = {0, 0}, scale[2] = {1, 1}, rotation;
  int rc;
  if ((rc = cv__gltf_get_numbers(g, ext, "offset", 2, what, offset)) ||
      (rc = cv__gltf_get_numbers(g, ext, "scale", 2, what, scale)) ||
      (rc = cv__gltf_get_number(g, ext, "rotation", 0.0, what, &rotation)))
    return rc;
  uint64_t texcoord;
  if ((rc = cv__gltf_get_uint(g, ext, "texCoord", 0, 1u << 16, what, &texcoord))) return rc;
  if (texcoord != 0)
    cv__gltf_warn(g, CV_GLTF_WARN_TEXCOORD,
                  "%s: texture coordinate sets other than TEXCOORD_0 are ignored", what);
  double c = cos(rotation), s = sin(rotation);
  ref->uv_transform[0] = (float)(c * scale[0]);
  ref->uv_transform[1] = (float)(s * scale[1]);
  ref->uv_transform[2] = (float)offset[0];
  ref->uv_transform[3] = (float)(-s * scale[0]);
  ref->uv_transform[4] = (float)(c * scale[1]);
  ref->uv_transform[5] = (float)offset[1];
  return CV_OK;
}

/* A textureInfo object -> texture reference (texture none if absent). */
static int texture_ref(cv__gltf *g, json_t *info, int srgb, const char *what, cv_texture_ref *out) {
  *out = cv__texture_ref_none();
  if (!info) return CV_OK;
  if (!json_is_object(info)) return cv__gltf_fail(g, CV_EPARSE, "%s is not an object", what);
  int64_t index;
  int rc = cv__gltf_get_index(g, info, "index", g->n_textures, what, &index);
  if (rc) return rc;
  if (index < 0) return cv__gltf_fail(g, CV_EPARSE, "%s: index is missing", what);
  uint64_t texcoord;
  if ((rc = cv__gltf_get_uint(g, info, "texCoord", 0, 1u << 16, what, &texcoord))) return rc;
  if (texcoord != 0)
    cv__gltf_warn(g, CV_GLTF_WARN_TEXCOORD,
                  "%s: texture coordinate sets other than TEXCOORD_0 are ignored", what);
  json_t *ext = json_object_get(info, "extensions");
  json_t *tt = json_is_object(ext) ? json_object_get(ext, "KHR_texture_transform") : NULL;
  if (tt && (rc = texture_transform(g, tt, what, out))) return rc;

  char tname[40];
  snprintf(tname, sizeof tname, "textures[%lld]", (long long)index);
  json_t *tex;
  if ((rc = cv__gltf_item(g, g->textures, (size_t)index, tname, &tex))) return rc;
  int64_t source, sampler;
  if ((rc = cv__gltf_get_index(g, tex, "source", g->n_images, tname, &source)) ||
      (rc = cv__gltf_get_index(g, tex, "sampler", g->n_samplers, tname, &sampler)))
    return rc;
  if (source < 0) {
    /* KHR_texture_basisu / EXT_texture_webp put their source in extensions. */
    cv__gltf_warn(g, CV_GLTF_WARN_NO_SOURCE,
                  "%s has no PNG/JPEG source (texture extensions are not supported): ignored",
                  tname);
    out->texture = -1;
    return CV_OK;
  }
  /* Samplers: repeat wrapping and bilinear filtering are assumed. */
  return load_image(g, source, srgb, what, &out->texture);
}

static float clamp01(double v) { return (float)(v < 0.0 ? 0.0 : v > 1.0 ? 1.0 : v); }

/* The glTF default material (spec 3.9.6): white, metallic 1, roughness 1. */
static void gltf_default(cv_material *m) {
  cv__material_default(m);
  snprintf(m->name, sizeof m->name, "glTF default");
  m->base_color = v3s(1.0f);
  m->metallic = 1.0f;
  m->roughness = 1.0f;
  m->specular = 1.0f;
  m->ior = 1.5f;
}

static json_t *object_member(json_t *obj, const char *key) {
  json_t *v = json_is_object(obj) ? json_object_get(obj, key) : NULL;
  return json_is_object(v) ? v : NULL;
}

static int material_extensions(cv__gltf *g, json_t *ext, const char *what, cv_material *m,
                               float *strength, double *thickness) {
  json_t *e;
  int rc;
  char sub[96];
  if ((e = object_member(ext, "KHR_materials_emissive_strength"))) {
    double v;
    if ((rc = cv__gltf_get_number(g, e, "emissiveStrength", 1.0, what, &v))) return rc;
    *strength = (float)(v > 0.0 ? v : 0.0);
  }
  if ((e = object_member(ext, "KHR_materials_transmission"))) {
    double v;
    if ((rc = cv__gltf_get_number(g, e, "transmissionFactor", 0.0, what, &v))) return rc;
    m->transmission = clamp01(v);
    snprintf(sub, sizeof sub, "%s.transmissionTexture", what);
    if ((rc = texture_ref(g, json_object_get(e, "transmissionTexture"), 0, sub,
                          &m->transmission_tex)))
      return rc;
  }
  if ((e = object_member(ext, "KHR_materials_ior"))) {
    double v;
    if ((rc = cv__gltf_get_number(g, e, "ior", 1.5, what, &v))) return rc;
    if (v < 1.0) {
      cv__gltf_warn(g, CV_GLTF_WARN_IOR, "%s: ior %g below 1 is not supported: using 1.5", what, v);
      v = 1.5;
    }
    m->ior = (float)v;
  }
  if ((e = object_member(ext, "KHR_materials_volume"))) {
    if ((rc = cv__gltf_get_number(g, e, "thicknessFactor", 0.0, what, thickness))) return rc;
  }
  if ((e = object_member(ext, "KHR_materials_specular"))) {
    double v, colour[3] = {1, 1, 1};
    if ((rc = cv__gltf_get_number(g, e, "specularFactor", 1.0, what, &v)) ||
        (rc = cv__gltf_get_numbers(g, e, "specularColorFactor", 3, what, colour)))
      return rc;
    m->specular = clamp01(v);
    if (json_object_get(e, "specularTexture") || json_object_get(e, "specularColorTexture") ||
        colour[0] != 1.0 || colour[1] != 1.0 || colour[2] != 1.0)
      cv__gltf_warn(g, CV_GLTF_WARN_SPECULAR_TEX,
                    "%s: KHR_materials_specular textures and colour are ignored (only "
                    "specularFactor is used)",
                    what);
  }
  if (object_member(ext, "KHR_materials_clearcoat"))
    cv__gltf_warn(g, CV_GLTF_WARN_CLEARCOAT, "%s: KHR_materials_clearcoat is ignored", what);
  if (object_member(ext, "KHR_materials_sheen"))
    cv__gltf_warn(g, CV_GLTF_WARN_SHEEN, "%s: KHR_materials_sheen is ignored", what);
  const char *key;
  json_t *value;
  json_object_foreach(ext, key, value) {
    static const char *known[] = {"KHR_materials_emissive_strength",
                                  "KHR_materials_transmission",
                                  "KHR_materials_ior",
                                  "KHR_materials_volume",
                                  "KHR_materials_specular",
                                  "KHR_materials_clearcoat",
                                  "KHR_materials_sheen"};
    int found = 0;
    for (size_t k = 0; k < sizeof known / sizeof known[0]; k++) found |= !strcmp(key, known[k]);
    if (!found)
      cv__gltf_warn(g, CV_GLTF_WARN_OTHER_EXT, "%s: material extension %s is ignored", what, key);
  }
  return CV_OK;
}

static int load_material(cv__gltf *g, size_t index, cv_material *m) {
  char what[40], sub[96];
  snprintf(what, sizeof what, "materials[%zu]", index);
  json_t *obj;
  int rc = cv__gltf_item(g, g->materials, index, what, &obj);
  if (rc) return rc;
  gltf_default(m);
  json_t *name = json_object_get(obj, "name");
  snprintf(m->name, sizeof m->name, "%s", json_is_string(name) ? json_string_value(name) : what);

  json_t *pbr = json_object_get(obj, "pbrMetallicRoughness");
  if (pbr && !json_is_object(pbr))
    return cv__gltf_fail(g, CV_EPARSE, "%s: pbrMetallicRoughness is not an object", what);
  if (pbr) {
    double base[4] = {1, 1, 1, 1}, metallic, roughness;
    if ((rc = cv__gltf_get_numbers(g, pbr, "baseColorFactor", 4, what, base)) ||
        (rc = cv__gltf_get_number(g, pbr, "metallicFactor", 1.0, what, &metallic)) ||
        (rc = cv__gltf_get_number(g, pbr, "roughnessFactor", 1.0, what, &roughness)))
      return rc;
    m->base_color = v3(clamp01(base[0]), clamp01(base[1]), clamp01(base[2]));
    m->metallic = clamp01(metallic);
    m->roughness = clamp01(roughness);
    snprintf(sub, sizeof sub, "%s.baseColorTexture", what);
    if ((rc = texture_ref(g, json_object_get(pbr, "baseColorTexture"), 1, sub, &m->base_color_tex)))
      return rc;
    snprintf(sub, sizeof sub, "%s.metallicRoughnessTexture", what);
    if ((rc = texture_ref(g, json_object_get(pbr, "metallicRoughnessTexture"), 0, sub,
                          &m->metal_rough_tex)))
      return rc;
  }
  json_t *normal = json_object_get(obj, "normalTexture");
  snprintf(sub, sizeof sub, "%s.normalTexture", what);
  if ((rc = texture_ref(g, normal, 0, sub, &m->normal_tex))) return rc;
  if (normal) {
    double scale;
    if ((rc = cv__gltf_get_number(g, normal, "scale", 1.0, sub, &scale))) return rc;
    m->normal_scale = (float)scale;
  }
  double emissive[3] = {0, 0, 0};
  if ((rc = cv__gltf_get_numbers(g, obj, "emissiveFactor", 3, what, emissive))) return rc;
  snprintf(sub, sizeof sub, "%s.emissiveTexture", what);
  if ((rc = texture_ref(g, json_object_get(obj, "emissiveTexture"), 1, sub, &m->emission_tex)))
    return rc;
  /* occlusionTexture is ignored: a path tracer computes its own occlusion. */
  json_t *alpha = json_object_get(obj, "alphaMode");
  if (json_is_string(alpha) && strcmp(json_string_value(alpha), "OPAQUE") != 0)
    cv__gltf_warn(g, CV_GLTF_WARN_ALPHA, "%s: alphaMode %s is ignored (rendered opaque)", what,
                  json_string_value(alpha));

  float strength = 1.0f;
  double thickness = 0.0;
  json_t *ext = json_object_get(obj, "extensions");
  if (json_is_object(ext) && (rc = material_extensions(g, ext, what, m, &strength, &thickness)))
    return rc;
  m->emission =
      v3((float)fmax(emissive[0], 0.0) * strength, (float)fmax(emissive[1], 0.0) * strength,
         (float)fmax(emissive[2], 0.0) * strength);
  /* KHR_materials_volume: without a thickness the surface is infinitely thin. */
  m->thin_walled = (m->transmission > 0.0f && !(thickness > 0.0)) ? 1 : 0;
  return CV_OK;
}

int cv__gltf_load_materials(cv__gltf *g) {
  if (g->n_materials > CV_SCENE_MAX_MATERIALS)
    return cv__gltf_fail(g, CV_ELIMIT, "%zu materials exceed the limit of %u", g->n_materials,
                         CV_SCENE_MAX_MATERIALS);
  if (g->n_images > CV_SCENE_MAX_TEXTURES)
    return cv__gltf_fail(g, CV_ELIMIT, "%zu images exceed the limit of %u", g->n_images,
                         CV_SCENE_MAX_TEXTURES);
  g->material_map = calloc(g->n_materials ? g->n_materials : 1, sizeof *g->material_map);
  g->image_map = malloc((g->n_images ? g->n_images : 1) * 2 * sizeof *g->image_map);
  if (!g->material_map || !g->image_map) return cv__gltf_fail(g, CV_ENOMEM, "out of memory");
  for (size_t i = 0; i < 2 * g->n_images; i++) g->image_map[i] = -1;
  for (size_t i = 0; i < g->n_materials; i++) {
    cv_material m;
    int rc = load_material(g, i, &m);
    if (rc) return rc;
    int64_t index = cv__scene_add_material(g->s, &m);
    if (index < 0) return cv__gltf_fail(g, (int)index, "materials[%zu]: cannot add", i);
    g->material_map[i] = (uint32_t)index;
  }
  return CV_OK;
}

int cv__gltf_material(cv__gltf *g, int64_t index, uint32_t *out) {
  if (index >= 0) {
    *out = g->material_map[index];
    return CV_OK;
  }
  if (g->default_material < 0) {
    cv_material m;
    gltf_default(&m);
    int64_t i = cv__scene_add_material(g->s, &m);
    if (i < 0) return cv__gltf_fail(g, (int)i, "cannot add the default material");
    g->default_material = i;
  }
  *out = (uint32_t)g->default_material;
  return CV_OK;
}
