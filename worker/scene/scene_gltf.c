/* scene_gltf.c: the glTF 2.0 loader's entry point: reading the .gltf or .glb
 * container, the JSON document and its checks, and the scene graph, whose
 * mesh instances are flattened to world space and whose KHR_lights_punctual
 * lights and perspective cameras are placed by their nodes' world
 * transforms. Buffers and accessors live in gltf_data.c, materials and
 * textures in gltf_material.c, helpers in gltf_json.c. */
#include "gltf_internal.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#define GLB_MAGIC 0x46546C67u      /* "glTF" */
#define GLB_CHUNK_JSON 0x4E4F534Au /* "JSON" */
#define GLB_CHUNK_BIN 0x004E4942u  /* "BIN\0" */

/* Scene-graph guards: depth bounds the recursion's stack use, visits bound
 * the work a node reachable along many paths could cause. */
#define GLTF_MAX_DEPTH 256
#define GLTF_MAX_NODE_VISITS (1u << 20)
#define GLTF_MAX_CAMERAS 65536u

/* --- container and document --- */

static uint32_t read_u32le(const uint8_t *p) {
  return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

/* Splits a .glb into its JSON chunk and optional BIN chunk (borrowed from
 * g->file). */
static int parse_glb(cv__gltf *g, const uint8_t **json, size_t *json_size) {
  const uint8_t *f = g->file;
  size_t size = g->file_size;
  if (size < 12)
    return cv__gltf_fail(g, CV_EPARSE, "truncated GLB: %zu bytes, the header alone needs 12", size);
  if (read_u32le(f) != GLB_MAGIC)
    return cv__gltf_fail(g, CV_EPARSE, "not a GLB file: bad magic 0x%08x (expected \"glTF\")",
                         read_u32le(f));
  uint32_t version = read_u32le(f + 4), length = read_u32le(f + 8);
  if (version != 2)
    return cv__gltf_fail(g, CV_EUNSUPPORTED, "GLB version %u is not supported (expected 2)",
                         version);
  if (length != size)
    return cv__gltf_fail(g, CV_EPARSE, "GLB header says %u bytes but the file has %zu%s", length,
                         size, length > size ? " (truncated?)" : "");
  size_t offset = 12;
  int chunk = 0;
  *json = NULL;
  while (offset < size) {
    if (size - offset < 8)
      return cv__gltf_fail(g, CV_EPARSE, "GLB chunk %d header at byte %zu is truncated", chunk,
                           offset);
    uint32_t clen = read_u32le(f + offset), ctype = read_u32le(f + offset + 4);
    offset += 8;
    if (clen > size - offset)
      return cv__gltf_fail(g, CV_EPARSE,
                           "GLB chunk %d length %u runs past the end of the file (%zu bytes left)",
                           chunk, clen, size - offset);
    if (chunk == 0) {
      if (ctype != GLB_CHUNK_JSON)
        return cv__gltf_fail(g, CV_EPARSE, "the first GLB chunk is not JSON (type 0x%08x)", ctype);
      *json = f + offset;
      *json_size = clen;
    } else if (ctype == GLB_CHUNK_BIN) {
      if (chunk != 1) return cv__gltf_fail(g, CV_EPARSE, "GLB BIN chunk must be the second chunk");
      g->bin = f + offset;
      g->bin_size = clen;
    } else if (ctype == GLB_CHUNK_JSON) {
      return cv__gltf_fail(g, CV_EPARSE, "GLB has a second JSON chunk");
    } /* other chunk types are skipped, as the spec asks */
    offset += clen;
    chunk++;
  }
  if (!*json) return cv__gltf_fail(g, CV_EPARSE, "GLB has no JSON chunk");
  return CV_OK;
}

static int parse_json(cv__gltf *g, const uint8_t *text, size_t size, int in_glb) {
  json_error_t je;
  while (size > 0 && text[size - 1] == 0) size--; /* some writers pad the chunk with NULs */
  g->root = json_loadb((const char *)text, size, 0, &je);
  if (!g->root) {
    int first = g->err && g->err->code == CV_OK;
    cv_error_set(g->err, CV_EPARSE, g->path, je.line > 0 ? je.line : 0,
                 "JSON error%s at line %d, column %d: %s", in_glb ? " in the GLB JSON chunk" : "",
                 je.line, je.column, je.text);
    if (first) {
      g->err->column = je.column > 0 ? je.column : 0;
      g->err->offset = (long)je.position;
    }
    return CV_EPARSE;
  }
  if (!json_is_object(g->root))
    return cv__gltf_fail(g, CV_EPARSE, "the glTF document is not a JSON object");
  return CV_OK;
}

static int get_array(cv__gltf *g, json_t *obj, const char *key, json_t **arr, size_t *n) {
  *arr = json_object_get(obj, key);
  *n = 0;
  if (!*arr) return CV_OK;
  if (!json_is_array(*arr)) return cv__gltf_fail(g, CV_EPARSE, "'%s' is not an array", key);
  *n = json_array_size(*arr);
  return CV_OK;
}

static const char *const supported_extensions[] = {"KHR_materials_emissive_strength",
                                                   "KHR_materials_transmission",
                                                   "KHR_materials_ior",
                                                   "KHR_materials_volume",
                                                   "KHR_materials_specular",
                                                   "KHR_texture_transform",
                                                   "KHR_lights_punctual",
                                                   "KHR_mesh_quantization"};

static int check_document(cv__gltf *g) {
  json_t *asset = json_object_get(g->root, "asset");
  json_t *version = json_is_object(asset) ? json_object_get(asset, "version") : NULL;
  if (!json_is_string(version))
    return cv__gltf_fail(g, CV_EPARSE, "not a glTF document: asset.version is missing");
  if (strncmp(json_string_value(version), "2.", 2) != 0)
    return cv__gltf_fail(g, CV_EUNSUPPORTED, "glTF version %.16s is not supported (expected 2.x)",
                         json_string_value(version));
  json_t *req = json_object_get(g->root, "extensionsRequired");
  if (req && !json_is_array(req))
    return cv__gltf_fail(g, CV_EPARSE, "extensionsRequired is not an array");
  for (size_t i = 0; i < json_array_size(req); i++) {
    const char *name = json_string_value(json_array_get(req, i));
    if (!name) return cv__gltf_fail(g, CV_EPARSE, "extensionsRequired[%zu] is not a string", i);
    int ok = 0;
    for (size_t k = 0; k < sizeof supported_extensions / sizeof *supported_extensions; k++)
      ok |= strcmp(name, supported_extensions[k]) == 0;
    if (!ok)
      return cv__gltf_fail(g, CV_EUNSUPPORTED,
                           "the file requires extension %.64s, which is not "
                           "supported",
                           name);
  }
  int rc;
  if ((rc = get_array(g, g->root, "buffers", &g->buffers, &g->n_buffers)) ||
      (rc = get_array(g, g->root, "bufferViews", &g->views, &g->n_views)) ||
      (rc = get_array(g, g->root, "accessors", &g->accessors, &g->n_accessors)) ||
      (rc = get_array(g, g->root, "meshes", &g->meshes, &g->n_meshes)) ||
      (rc = get_array(g, g->root, "nodes", &g->nodes, &g->n_nodes)) ||
      (rc = get_array(g, g->root, "materials", &g->materials, &g->n_materials)) ||
      (rc = get_array(g, g->root, "textures", &g->textures, &g->n_textures)) ||
      (rc = get_array(g, g->root, "images", &g->images, &g->n_images)) ||
      (rc = get_array(g, g->root, "samplers", &g->samplers, &g->n_samplers)) ||
      (rc = get_array(g, g->root, "cameras", &g->cameras, &g->n_cameras)))
    return rc;
  json_t *ext = json_object_get(g->root, "extensions");
  json_t *lp = json_is_object(ext) ? json_object_get(ext, "KHR_lights_punctual") : NULL;
  if (lp && (!json_is_object(lp) || (rc = get_array(g, lp, "lights", &g->lights, &g->n_lights))))
    return rc ? rc : cv__gltf_fail(g, CV_EPARSE, "extensions.KHR_lights_punctual is not an object");
  if (g->n_lights > CV_SCENE_MAX_LIGHTS)
    return cv__gltf_fail(g, CV_ELIMIT, "%zu lights exceed the limit of %u", g->n_lights,
                         CV_SCENE_MAX_LIGHTS);
  if (g->n_textures > CV_SCENE_MAX_TEXTURES)
    return cv__gltf_fail(g, CV_ELIMIT, "%zu textures exceed the limit of %u", g->n_textures,
                         CV_SCENE_MAX_TEXTURES);
  g->buf = calloc(g->n_buffers ? g->n_buffers : 1, sizeof *g->buf);
  if (!g->buf) return cv__gltf_fail(g, CV_ENOMEM, "out of memory");
  return CV_OK;
}

/* --- transforms (row-major m[row][col], column vectors) --- */

typedef struct mat4 {
  double m[4][4];
} mat4;

static mat4 mat4_identity(void) {
  mat4 r;
  memset(&r, 0, sizeof r);
  for (int i = 0; i < 4; i++) r.m[i][i] = 1.0;
  return r;
}

static mat4 mat4_mul(const mat4 *a, const mat4 *b) {
  mat4 r;
  for (int i = 0; i < 4; i++)
    for (int j = 0; j < 4; j++) {
      double s = 0.0;
      for (int k = 0; k < 4; k++) s += a->m[i][k] * b->m[k][j];
      r.m[i][j] = s;
    }
  return r;
}

static int node_local_matrix(cv__gltf *g, json_t *node, const char *what, mat4 *out) {
  *out = mat4_identity();
  int rc;
  if (json_object_get(node, "matrix")) {
    double a[16];
    if ((rc = cv__gltf_get_numbers(g, node, "matrix", 16, what, a))) return rc;
    for (int c = 0; c < 4; c++)
      for (int r = 0; r < 4; r++) out->m[r][c] = a[c * 4 + r]; /* glTF is column-major */
    return CV_OK;
  }
  double t[3] = {0, 0, 0}, q[4] = {0, 0, 0, 1}, s[3] = {1, 1, 1};
  if ((rc = cv__gltf_get_numbers(g, node, "translation", 3, what, t)) ||
      (rc = cv__gltf_get_numbers(g, node, "rotation", 4, what, q)) ||
      (rc = cv__gltf_get_numbers(g, node, "scale", 3, what, s)))
    return rc;
  double len = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (!(len > 0.0)) return cv__gltf_fail(g, CV_EPARSE, "%s.rotation is a zero quaternion", what);
  double x = q[0] / len, y = q[1] / len, z = q[2] / len, w = q[3] / len;
  double r[3][3] = {{1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)},
                    {2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)},
                    {2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)}};
  for (int i = 0; i < 3; i++) {
    for (int j = 0; j < 3; j++) out->m[i][j] = r[i][j] * s[j];
    out->m[i][3] = t[i];
  }
  return CV_OK;
}

static double det3(const mat4 *a) {
  const double(*m)[4] = a->m;
  return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
         m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
         m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
}

/* M3 * v for a direction; the point version adds the translation. */
static void xform_dir(const mat4 *a, const double v[3], double out[3]) {
  for (int i = 0; i < 3; i++) out[i] = a->m[i][0] * v[0] + a->m[i][1] * v[1] + a->m[i][2] * v[2];
}

static cv_vec3 xform_point(const mat4 *a, double x, double y, double z) {
  return v3((float)(a->m[0][0] * x + a->m[0][1] * y + a->m[0][2] * z + a->m[0][3]),
            (float)(a->m[1][0] * x + a->m[1][1] * y + a->m[1][2] * z + a->m[1][3]),
            (float)(a->m[2][0] * x + a->m[2][1] * y + a->m[2][2] * z + a->m[2][3]));
}

static cv_vec3 xform_unit_dir(const mat4 *a, double x, double y, double z) {
  double v[3] = {x, y, z}, o[3];
  xform_dir(a, v, o);
  double len = sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
  if (!(len > 0.0) || !isfinite(len)) return v3(0.0f, 0.0f, 0.0f);
  return v3((float)(o[0] / len), (float)(o[1] / len), (float)(o[2] / len));
}

/* --- geometry --- */

/* Converts an index list of primitive `mode` to a triangle list (new). */
static int to_triangles(cv__gltf *g, int mode, uint32_t *idx, uint32_t n, const char *what,
                        uint32_t **tris, uint32_t *num) {
  *tris = NULL;
  *num = 0;
  if (mode == 4) {
    if (n % 3)
      cv__gltf_warn(g, 0, "%s: %u indices is not a multiple of 3; the rest is ignored", what, n);
    *tris = idx;
    *num = n / 3;
    return CV_OK;
  }
  uint32_t t = n >= 3 ? n - 2 : 0, k = 0;
  uint32_t *out = malloc((size_t)(t ? t : 1) * 3 * sizeof *out);
  if (!out) {
    free(idx);
    return cv__gltf_fail(g, CV_ENOMEM, "%s: out of memory", what);
  }
  for (uint32_t i = 0; i < t; i++) {
    uint32_t a, b, c;
    if (mode == 5) { /* strip: keep the winding of the first triangle */
      a = idx[i];
      b = idx[i + 1 + (i & 1)];
      c = idx[i + 2 - (i & 1)];
    } else { /* fan */
      a = idx[i + 1];
      b = idx[i + 2];
      c = idx[0];
    }
    if (a == b || b == c || a == c) continue; /* strip restarts by repetition */
    out[3 * k] = a;
    out[3 * k + 1] = b;
    out[3 * k + 2] = c;
    k++;
  }
  free(idx);
  *tris = out;
  *num = k;
  return CV_OK;
}

typedef struct prim_arrays {
  float *pos, *nrm, *uv;
  uint32_t *idx;
} prim_arrays;

static void prim_free(prim_arrays *p) {
  free(p->pos);
  free(p->nrm);
  free(p->uv);
  free(p->idx);
  memset(p, 0, sizeof *p);
}

/* Flattens primitive `what` of a mesh to world space by `world` and adds it. */
static int add_primitive(cv__gltf *g, json_t *prim, const char *what, const mat4 *world,
                         double det) {
  if (!json_is_object(prim)) return cv__gltf_fail(g, CV_EPARSE, "%s is not an object", what);
  uint64_t mode;
  int rc = cv__gltf_get_uint(g, prim, "mode", 4, 6, what, &mode);
  if (rc) return rc;
  if (mode < 4) {
    cv__gltf_warn(g, CV_GLTF_WARN_MODE, "%s: mode %llu (points or lines) is skipped", what,
                  (unsigned long long)mode);
    return CV_OK;
  }
  json_t *attr = json_object_get(prim, "attributes");
  if (!json_is_object(attr)) return cv__gltf_fail(g, CV_EPARSE, "%s has no attributes", what);
  int64_t a_pos, a_nrm, a_uv, a_idx, material;
  if ((rc = cv__gltf_get_index(g, attr, "POSITION", g->n_accessors, what, &a_pos)) ||
      (rc = cv__gltf_get_index(g, attr, "NORMAL", g->n_accessors, what, &a_nrm)) ||
      (rc = cv__gltf_get_index(g, attr, "TEXCOORD_0", g->n_accessors, what, &a_uv)) ||
      (rc = cv__gltf_get_index(g, prim, "indices", g->n_accessors, what, &a_idx)) ||
      (rc = cv__gltf_get_index(g, prim, "material", g->n_materials, what, &material)))
    return rc;
  if (a_pos < 0) return cv__gltf_fail(g, CV_EPARSE, "%s has no POSITION attribute", what);

  char sub[128];
  prim_arrays p = {0};
  uint32_t n, cnt, n_idx, n_tri;
  snprintf(sub, sizeof sub, "%s POSITION", what);
  if ((rc = cv__gltf_accessor_floats(g, a_pos, 3, sub, &p.pos, &n))) return rc;
  if (a_nrm >= 0) {
    snprintf(sub, sizeof sub, "%s NORMAL", what);
    if ((rc = cv__gltf_accessor_floats(g, a_nrm, 3, sub, &p.nrm, &cnt))) goto fail;
    if (cnt != n) {
      rc = cv__gltf_fail(g, CV_EPARSE, "%s: NORMAL has %u elements, POSITION %u", what, cnt, n);
      goto fail;
    }
  }
  if (a_uv >= 0) {
    snprintf(sub, sizeof sub, "%s TEXCOORD_0", what);
    if ((rc = cv__gltf_accessor_floats(g, a_uv, 2, sub, &p.uv, &cnt))) goto fail;
    if (cnt != n) {
      rc = cv__gltf_fail(g, CV_EPARSE, "%s: TEXCOORD_0 has %u elements, POSITION %u", what, cnt, n);
      goto fail;
    }
  }
  if (a_idx >= 0) {
    snprintf(sub, sizeof sub, "%s indices", what);
    if ((rc = cv__gltf_accessor_indices(g, a_idx, sub, &p.idx, &n_idx))) goto fail;
  } else {
    n_idx = n;
    p.idx = malloc((size_t)n * sizeof *p.idx);
    if (!p.idx) {
      rc = cv__gltf_fail(g, CV_ENOMEM, "%s: out of memory", what);
      goto fail;
    }
    for (uint32_t i = 0; i < n; i++) p.idx[i] = i;
  }
  uint32_t *tris;
  rc = to_triangles(g, (int)mode, p.idx, n_idx, what, &tris, &n_tri);
  p.idx = tris;
  if (rc) goto fail;
  for (uint64_t k = 0; k < 3ull * n_tri; k++)
    if (p.idx[k] >= n) {
      rc = cv__gltf_fail(g, CV_EPARSE, "%s: vertex index %u out of range (%u vertices)", what,
                         p.idx[k], n);
      goto fail;
    }
  if (n_tri == 0) {
    prim_free(&p);
    return CV_OK;
  }
  if (g->total_triangles + n_tri > CV_SCENE_MAX_TRIANGLES ||
      g->total_vertices + n > CV_SCENE_MAX_VERTICES) {
    rc = cv__gltf_fail(g, CV_ELIMIT, "%s: the flattened scene exceeds %u triangles or %u vertices",
                       what, CV_SCENE_MAX_TRIANGLES, CV_SCENE_MAX_VERTICES);
    goto fail;
  }

  /* Positions by the world matrix; normals by its inverse transpose, which
   * up to the factor 1/det is the cofactor matrix. */
  for (uint32_t v = 0; v < n; v++) {
    float *q = &p.pos[3 * (size_t)v];
    if (!isfinite(q[0]) || !isfinite(q[1]) || !isfinite(q[2])) {
      rc = cv__gltf_fail(g, CV_EPARSE, "%s: POSITION %u is not finite (%g, %g, %g)", what, v, q[0],
                         q[1], q[2]);
      goto fail;
    }
    cv_vec3 w = xform_point(world, q[0], q[1], q[2]);
    if (!cv__scene_point_in_range(w)) {
      rc = cv__gltf_fail(g, CV_EPARSE,
                         "%s: POSITION %u is at (%g, %g, %g) after the node transform: not finite "
                         "or beyond +-%g scene units",
                         what, v, (double)w.x, (double)w.y, (double)w.z,
                         (double)CV_SCENE_MAX_COORDINATE);
      goto fail;
    }
    q[0] = w.x, q[1] = w.y, q[2] = w.z;
  }
  if (p.nrm) {
    const double(*m)[4] = world->m;
    double sgn = det < 0 ? -1.0 : 1.0, c[3][3];
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) {
        int i1 = (i + 1) % 3, i2 = (i + 2) % 3, j1 = (j + 1) % 3, j2 = (j + 2) % 3;
        c[i][j] = sgn * (m[i1][j1] * m[i2][j2] - m[i1][j2] * m[i2][j1]);
      }
    for (uint32_t v = 0; v < n; v++) {
      float *q = &p.nrm[3 * (size_t)v];
      double o[3], len = 0.0;
      for (int i = 0; i < 3; i++) {
        o[i] = c[i][0] * q[0] + c[i][1] * q[1] + c[i][2] * q[2];
        len += o[i] * o[i];
      }
      len = sqrt(len);
      if (!(len > 0.0) || !isfinite(len)) {
        cv__gltf_warn(g, CV_GLTF_WARN_NORMALS,
                      "%s: zero or non-finite normal %u: the mesh's "
                      "normals are dropped (geometric normals used)",
                      what, v);
        free(p.nrm);
        p.nrm = NULL;
        break;
      }
      for (int i = 0; i < 3; i++) q[i] = (float)(o[i] / len);
    }
  }
  if (p.uv)
    for (uint64_t k = 0; k < 2ull * n; k++)
      if (!isfinite(p.uv[k])) {
        rc = cv__gltf_fail(g, CV_EPARSE, "%s: TEXCOORD_0 %llu is not finite", what,
                           (unsigned long long)(k / 2));
        goto fail;
      }
  if (det < 0) /* a mirroring transform turns counter-clockwise into clockwise */
    for (uint32_t t = 0; t < n_tri; t++) {
      uint32_t tmp = p.idx[3 * (size_t)t + 1];
      p.idx[3 * (size_t)t + 1] = p.idx[3 * (size_t)t + 2];
      p.idx[3 * (size_t)t + 2] = tmp;
    }
  uint32_t mat;
  if ((rc = cv__gltf_material(g, material, &mat))) goto fail;
  cv_mesh mesh = {.num_vertices = n,
                  .num_triangles = n_tri,
                  .positions = p.pos,
                  .normals = p.nrm,
                  .uvs = p.uv,
                  .indices = p.idx,
                  .material = mat};
  memset(&p, 0, sizeof p);
  int64_t added = cv__scene_add_mesh(g->s, &mesh);
  if (added < 0) return cv__gltf_fail(g, (int)added, "%s: cannot add mesh", what);
  g->total_triangles += n_tri;
  g->total_vertices += n;
  return CV_OK;
fail:
  prim_free(&p);
  return rc;
}

static int add_mesh_instance(cv__gltf *g, int64_t mesh, const mat4 *world) {
  char what[96];
  snprintf(what, sizeof what, "meshes[%lld]", (long long)mesh);
  json_t *obj;
  int rc = cv__gltf_item(g, g->meshes, (size_t)mesh, what, &obj);
  if (rc) return rc;
  json_t *prims = json_object_get(obj, "primitives");
  if (!json_is_array(prims)) return cv__gltf_fail(g, CV_EPARSE, "%s has no primitives", what);
  double det = det3(world);
  if (!(fabs(det) > 0.0) || !isfinite(det)) {
    cv__gltf_warn(g, 0, "%s: instance with a singular node transform skipped", what);
    return CV_OK;
  }
  for (size_t i = 0; i < json_array_size(prims); i++) {
    snprintf(what, sizeof what, "meshes[%lld].primitives[%zu]", (long long)mesh, i);
    if ((rc = add_primitive(g, json_array_get(prims, i), what, world, det))) return rc;
  }
  return CV_OK;
}

/* --- lights and cameras --- */

static int add_light(cv__gltf *g, int64_t index, const mat4 *world) {
  char what[64];
  snprintf(what, sizeof what, "KHR_lights_punctual.lights[%lld]", (long long)index);
  json_t *obj;
  int rc = cv__gltf_item(g, g->lights, (size_t)index, what, &obj);
  if (rc) return rc;
  double color[3] = {1, 1, 1}, intensity;
  if ((rc = cv__gltf_get_numbers(g, obj, "color", 3, what, color)) ||
      (rc = cv__gltf_get_number(g, obj, "intensity", 1.0, what, &intensity)))
    return rc;
  if (intensity < 0 || color[0] < 0 || color[1] < 0 || color[2] < 0)
    return cv__gltf_fail(g, CV_EPARSE, "%s: negative colour or intensity", what);
  const char *type = json_string_value(json_object_get(obj, "type"));
  if (!type) return cv__gltf_fail(g, CV_EPARSE, "%s.type is missing", what);
  cv_punctual_light l;
  memset(&l, 0, sizeof l);
  /* Units as in the file: candela -> radiant intensity, lux -> irradiance. */
  l.intensity = v3((float)(color[0] * intensity), (float)(color[1] * intensity),
                   (float)(color[2] * intensity));
  l.position = xform_point(world, 0, 0, 0);
  l.direction = xform_unit_dir(world, 0, 0, -1); /* lights shine down local -Z */
  if (!v3_is_finite(l.intensity))
    return cv__gltf_fail(g, CV_EPARSE, "%s: colour x intensity overflows a float", what);
  if (!cv__scene_point_in_range(l.position))
    return cv__gltf_fail(g, CV_EPARSE,
                         "%s: its node places it at (%g, %g, %g): not finite or beyond +-%g scene "
                         "units",
                         what, (double)l.position.x, (double)l.position.y, (double)l.position.z,
                         (double)CV_SCENE_MAX_COORDINATE);
  if (!strcmp(type, "point")) {
    l.type = CV_LIGHT_POINT;
  } else if (!strcmp(type, "directional")) {
    l.type = CV_LIGHT_DIRECTIONAL;
  } else if (!strcmp(type, "spot")) {
    l.type = CV_LIGHT_SPOT;
    json_t *spot = json_object_get(obj, "spot");
    if (spot && !json_is_object(spot))
      return cv__gltf_fail(g, CV_EPARSE, "%s.spot is not an object", what);
    double inner = 0.0, outer = CV_PI / 4.0;
    if (spot && ((rc = cv__gltf_get_number(g, spot, "innerConeAngle", 0.0, what, &inner)) ||
                 (rc = cv__gltf_get_number(g, spot, "outerConeAngle", CV_PI / 4.0, what, &outer))))
      return rc;
    if (inner < 0 || outer > CV_PI / 2.0 + 1e-6 || inner >= outer)
      return cv__gltf_fail(g, CV_EPARSE,
                           "%s: cone angles must satisfy 0 <= inner (%g) < outer "
                           "(%g) <= pi/2",
                           what, inner, outer);
    l.cos_inner = (float)cos(inner);
    l.cos_outer = (float)cos(outer);
  } else {
    return cv__gltf_fail(g, CV_EPARSE, "%s: unknown light type '%.32s'", what, type);
  }
  if (l.type != CV_LIGHT_POINT && v3_is_zero(l.direction)) {
    cv__gltf_warn(g, CV_GLTF_WARN_LIGHT, "%s: singular node transform, light skipped", what);
    return CV_OK;
  }
  if (l.type == CV_LIGHT_POINT) l.direction = v3(0, 0, -1);
  if (!v3_is_finite(l.position) || !v3_is_finite(l.intensity))
    return cv__gltf_fail(g, CV_EPARSE, "%s: light is not finite", what);
  int64_t added = cv__scene_add_light(g->s, &l);
  if (added < 0) return cv__gltf_fail(g, (int)added, "%s: cannot add light", what);
  return CV_OK;
}

static int add_camera(cv__gltf *g, int64_t index, const mat4 *world) {
  char what[40];
  snprintf(what, sizeof what, "cameras[%lld]", (long long)index);
  json_t *obj;
  int rc = cv__gltf_item(g, g->cameras, (size_t)index, what, &obj);
  if (rc) return rc;
  const char *type = json_string_value(json_object_get(obj, "type"));
  json_t *persp = json_object_get(obj, "perspective");
  if (!type || strcmp(type, "perspective") != 0 || !json_is_object(persp)) {
    cv__gltf_warn(g, CV_GLTF_WARN_ORTHO, "%s: only perspective cameras are supported; skipped",
                  what);
    return CV_OK;
  }
  double yfov;
  if ((rc = cv__gltf_get_number(g, persp, "yfov", 0.0, what, &yfov))) return rc;
  if (!(yfov > 0.0 && yfov < CV_PI))
    return cv__gltf_fail(g, CV_EPARSE, "%s.perspective.yfov %g is not in (0, pi)", what, yfov);
  cv_vec3 pos = xform_point(world, 0, 0, 0), fwd = xform_unit_dir(world, 0, 0, -1),
          up = xform_unit_dir(world, 0, 1, 0);
  if (!cv__scene_point_in_range(pos))
    return cv__gltf_fail(g, CV_EPARSE,
                         "%s: its node places it at (%g, %g, %g): not finite or beyond +-%g scene "
                         "units",
                         what, (double)pos.x, (double)pos.y, (double)pos.z,
                         (double)CV_SCENE_MAX_COORDINATE);
  if (v3_is_zero(fwd) || v3_is_zero(up)) {
    cv__gltf_warn(g, 0, "%s: singular node transform, camera skipped", what);
    return CV_OK;
  }
  cv_scene *s = g->s;
  if (s->num_cameras >= GLTF_MAX_CAMERAS)
    return cv__gltf_fail(g, CV_ELIMIT, "more than %u camera instances", GLTF_MAX_CAMERAS);
  if (s->num_cameras == g->camera_cap) {
    size_t cap = g->camera_cap ? 2 * g->camera_cap : 8;
    cv_camera *p = realloc(s->cameras, cap * sizeof *p);
    if (!p) return cv__gltf_fail(g, CV_ENOMEM, "out of memory for cameras");
    s->cameras = p;
    g->camera_cap = cap;
  }
  cv_camera c = {.position = {pos.x, pos.y, pos.z},
                 .forward = {fwd.x, fwd.y, fwd.z},
                 .up = {up.x, up.y, up.z},
                 .vfov_degrees = (float)(yfov * 180.0 / CV_PI)};
  s->cameras[s->num_cameras++] = c;
  if (!s->has_camera) {
    s->camera = c;
    s->has_camera = 1;
  }
  return CV_OK;
}

/* --- scene graph --- */

typedef struct walk {
  uint8_t *on_path; /* n_nodes flags: node is an ancestor of the current one */
  uint32_t visits;
} walk;

static int visit_node(cv__gltf *g, walk *w, int64_t index, const mat4 *parent, int depth) {
  char what[40];
  snprintf(what, sizeof what, "nodes[%lld]", (long long)index);
  if (w->on_path[index])
    return cv__gltf_fail(g, CV_EPARSE, "%s is its own ancestor (the node graph has a cycle)", what);
  if (depth >= GLTF_MAX_DEPTH)
    return cv__gltf_fail(g, CV_ELIMIT, "%s: node hierarchy deeper than %d", what, GLTF_MAX_DEPTH);
  if (++w->visits > GLTF_MAX_NODE_VISITS)
    return cv__gltf_fail(g, CV_ELIMIT,
                         "more than %u node instances (nodes shared by many "
                         "parents?)",
                         GLTF_MAX_NODE_VISITS);
  json_t *node;
  int rc = cv__gltf_item(g, g->nodes, (size_t)index, what, &node);
  if (rc) return rc;
  mat4 local, world;
  if ((rc = node_local_matrix(g, node, what, &local))) return rc;
  world = mat4_mul(parent, &local);
  int64_t mesh, camera, light = -1;
  if ((rc = cv__gltf_get_index(g, node, "mesh", g->n_meshes, what, &mesh)) ||
      (rc = cv__gltf_get_index(g, node, "camera", g->n_cameras, what, &camera)))
    return rc;
  json_t *ext = json_object_get(node, "extensions");
  json_t *lp = json_is_object(ext) ? json_object_get(ext, "KHR_lights_punctual") : NULL;
  if (json_is_object(lp)) {
    char sub[96];
    snprintf(sub, sizeof sub, "%s.extensions.KHR_lights_punctual", what);
    if ((rc = cv__gltf_get_index(g, lp, "light", g->n_lights, sub, &light))) return rc;
  }
  if (mesh >= 0 && (rc = add_mesh_instance(g, mesh, &world))) return rc;
  if (camera >= 0 && (rc = add_camera(g, camera, &world))) return rc;
  if (light >= 0 && (rc = add_light(g, light, &world))) return rc;
  json_t *children = json_object_get(node, "children");
  if (children && !json_is_array(children))
    return cv__gltf_fail(g, CV_EPARSE, "%s.children is not an array", what);
  w->on_path[index] = 1;
  for (size_t i = 0; i < json_array_size(children); i++) {
    long long c;
    if (!cv__gltf_integral(json_array_get(children, i), &c) || c < 0 || (size_t)c >= g->n_nodes) {
      rc = cv__gltf_fail(g, CV_EPARSE, "%s.children[%zu] is not a node index (%zu nodes)", what, i,
                         g->n_nodes);
      break;
    }
    if ((rc = visit_node(g, w, c, &world, depth + 1))) break;
  }
  w->on_path[index] = 0;
  return rc;
}

/* Walks the default scene (or scene 0, or every parentless node). */
static int walk_scene(cv__gltf *g) {
  json_t *scenes;
  size_t n_scenes;
  int64_t scene;
  int rc;
  if ((rc = get_array(g, g->root, "scenes", &scenes, &n_scenes)) ||
      (rc = cv__gltf_get_index(g, g->root, "scene", n_scenes, "the document", &scene)))
    return rc;
  if (scene < 0 && n_scenes > 0) scene = 0;
  walk w = {calloc(g->n_nodes ? g->n_nodes : 1, 1), 0};
  if (!w.on_path) return cv__gltf_fail(g, CV_ENOMEM, "out of memory");
  mat4 identity = mat4_identity();
  if (scene >= 0) {
    char what[40];
    snprintf(what, sizeof what, "scenes[%lld]", (long long)scene);
    json_t *obj, *roots;
    if ((rc = cv__gltf_item(g, scenes, (size_t)scene, what, &obj))) goto done;
    roots = json_object_get(obj, "nodes");
    if (roots && !json_is_array(roots)) {
      rc = cv__gltf_fail(g, CV_EPARSE, "%s.nodes is not an array", what);
      goto done;
    }
    for (size_t i = 0; i < json_array_size(roots); i++) {
      long long c;
      if (!cv__gltf_integral(json_array_get(roots, i), &c) || c < 0 || (size_t)c >= g->n_nodes) {
        rc = cv__gltf_fail(g, CV_EPARSE, "%s.nodes[%zu] is not a node index (%zu nodes)", what, i,
                           g->n_nodes);
        goto done;
      }
      if ((rc = visit_node(g, &w, c, &identity, 0))) goto done;
    }
  } else {
    /* No scenes: every node that is nobody's child is a root. */
    uint8_t *is_child = calloc(g->n_nodes ? g->n_nodes : 1, 1);
    if (!is_child) {
      rc = cv__gltf_fail(g, CV_ENOMEM, "out of memory");
      goto done;
    }
    for (size_t i = 0; i < g->n_nodes; i++) {
      json_t *ch = json_object_get(json_array_get(g->nodes, i), "children");
      for (size_t k = 0; k < json_array_size(ch); k++) {
        long long c;
        if (cv__gltf_integral(json_array_get(ch, k), &c) && c >= 0 && (size_t)c < g->n_nodes)
          is_child[c] = 1;
      }
    }
    for (size_t i = 0; i < g->n_nodes && !rc; i++)
      if (!is_child[i]) rc = visit_node(g, &w, (int64_t)i, &identity, 0);
    free(is_child);
  }
done:
  free(w.on_path);
  return rc;
}

/* --- entry point --- */

static int has_suffix(const char *s, const char *suffix) {
  size_t n = strlen(s), k = strlen(suffix);
  return n >= k && strcasecmp(s + n - k, suffix) == 0;
}

int cv__load_gltf(cv_scene *s, const char *path, cv_error *err) {
  cv__gltf g;
  memset(&g, 0, sizeof g);
  g.s = s;
  g.err = err;
  g.path = path;
  g.default_material = -1;
  const char *slash = strrchr(path, '/');
  if (slash) {
    size_t len = slash > path ? (size_t)(slash - path) : 1; /* keep "/" for the root */
    if (len >= sizeof g.dir) return cv__gltf_fail(&g, CV_ELIMIT, "path too long");
    memcpy(g.dir, path, len);
    g.dir[len] = '\0';
  }
  int rc = cv__gltf_read_file(&g, path, CV_SCENE_MAX_FILE_BYTES, NULL, &g.file, &g.file_size);
  if (rc) return rc;
  int glb = has_suffix(path, ".glb") || (g.file_size >= 4 && read_u32le(g.file) == GLB_MAGIC);
  if (glb) {
    const uint8_t *json = NULL;
    size_t json_size = 0;
    if (!(rc = parse_glb(&g, &json, &json_size))) rc = parse_json(&g, json, json_size, 1);
  } else {
    rc = parse_json(&g, g.file, g.file_size, 0);
    free(g.file); /* the JSON text is no longer needed */
    g.file = NULL;
  }
  if (!rc) rc = check_document(&g);
  if (!rc) rc = cv__gltf_load_materials(&g);
  if (!rc) rc = walk_scene(&g);
  if (!rc && s->num_meshes == 0)
    rc = cv__gltf_fail(&g, CV_EPARSE, "the scene has no triangle meshes");
  cv__gltf_buffers_free(&g);
  free(g.material_map);
  free(g.image_map);
  free(g.file);
  json_decref(g.root);
  return rc;
}
