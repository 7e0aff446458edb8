/* gltf_data.c: the glTF loader's binary data: buffers (external files, data:
 * URIs, the GLB BIN chunk), buffer views and accessors (all six component
 * types, normalized integers, strides, sparse substitution). Every offset,
 * length and count is checked against what holds it, in 64-bit arithmetic
 * that cannot overflow, before a byte is read. */
#include "gltf_internal.h"

#include <ctype.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum {
  GLTF_BYTE = 5120,
  GLTF_UNSIGNED_BYTE = 5121,
  GLTF_SHORT = 5122,
  GLTF_UNSIGNED_SHORT = 5123,
  GLTF_UNSIGNED_INT = 5125,
  GLTF_FLOAT = 5126,
};

/* --- URIs --- */

static int hex_value(int c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

int cv__gltf_resolve_uri(cv__gltf *g, const char *uri, const char *what, char *out,
                         size_t out_size) {
  if (!uri[0]) return cv__gltf_fail(g, CV_EPARSE, "%s: empty uri", what);
  /* A scheme is letters, digits, + - . up to the first ':' (RFC 3986). */
  const char *p = uri;
  while (isalnum((unsigned char)*p) || *p == '+' || *p == '-' || *p == '.') p++;
  if (*p == ':' && p > uri)
    return cv__gltf_fail(g, CV_EUNSUPPORTED,
                         "%s: uri '%.64s' has a scheme; only relative file paths and data: "
                         "URIs are supported",
                         what, uri);
  if (uri[0] == '/' || uri[0] == '\\')
    return cv__gltf_fail(g, CV_EUNSUPPORTED,
                         "%s: uri '%.64s' is an absolute path; glTF files must refer to files "
                         "relative to themselves",
                         what, uri);
  size_t n = 0;
  if (g->dir[0]) {
    int k = snprintf(out, out_size, "%s/", g->dir);
    if (k < 0 || (size_t)k >= out_size)
      return cv__gltf_fail(g, CV_ELIMIT, "%s: path too long", what);
    n = (size_t)k;
  }
  const size_t name_at = n;
  for (const char *q = uri; *q; q++) {
    int c = (unsigned char)*q;
    if (c == '%') {
      int hi = hex_value((unsigned char)q[1]), lo = hi >= 0 ? hex_value((unsigned char)q[2]) : -1;
      if (hi < 0 || lo < 0 || (hi == 0 && lo == 0))
        return cv__gltf_fail(g, CV_EPARSE, "%s: bad percent escape in uri '%.64s'", what, uri);
      c = hi * 16 + lo;
      q += 2;
    }
    if (n + 1 >= out_size) return cv__gltf_fail(g, CV_ELIMIT, "%s: path too long", what);
    out[n++] = (char)c;
  }
  out[n] = '\0';
  /* Judged decoded, so "%2e%2e/" is the ".." it stands for. */
  char label[128];
  snprintf(label, sizeof label, "%s: uri '%.64s'", what, uri);
  return cv__scene_path_confined(g->s, out + name_at, out, g->path, 0, label, g->err);
}

static int base64_value(int c) {
  if (c >= 'A' && c <= 'Z') return c - 'A';
  if (c >= 'a' && c <= 'z') return c - 'a' + 26;
  if (c >= '0' && c <= '9') return c - '0' + 52;
  if (c == '+' || c == '-') return 62;
  if (c == '/' || c == '_') return 63;
  return -1;
}

int cv__gltf_decode_data_uri(cv__gltf *g, const char *uri, const char *what, uint8_t **out,
                             size_t *size) {
  *out = NULL;
  *size = 0;
  const char *comma = strchr(uri, ',');
  if (!comma)
    return cv__gltf_fail(g, CV_EPARSE, "%s: data: URI without a ',' before its payload", what);
  size_t header = (size_t)(comma - uri);
  if (header < 7 || strncmp(comma - 7, ";base64", 7) != 0)
    return cv__gltf_fail(g, CV_EUNSUPPORTED, "%s: data: URI is not base64-encoded", what);
  const char *src = comma + 1;
  size_t len = strlen(src);
  while (len > 0 && src[len - 1] == '=') len--;
  if (len % 4 == 1) return cv__gltf_fail(g, CV_EPARSE, "%s: base64 payload has a bad length", what);
  size_t cap = len / 4 * 3 + 3;
  uint8_t *data = malloc(cap ? cap : 1);
  if (!data) return cv__gltf_fail(g, CV_ENOMEM, "%s: out of memory for a data: URI", what);
  size_t n = 0;
  uint32_t acc = 0;
  int bits = 0;
  for (size_t i = 0; i < len; i++) {
    int v = base64_value((unsigned char)src[i]);
    if (v < 0) {
      free(data);
      return cv__gltf_fail(g, CV_EPARSE, "%s: invalid base64 character at payload offset %zu", what,
                           i);
    }
    acc = (acc << 6) | (uint32_t)v;
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      data[n++] = (uint8_t)(acc >> bits);
    }
  }
  *out = data;
  *size = n;
  return CV_OK;
}

/* --- buffers and views --- */

static int buffer_get(cv__gltf *g, int64_t index, const char *what, const uint8_t **data,
                      size_t *size) {
  char name[48];
  snprintf(name, sizeof name, "buffers[%lld]", (long long)index);
  cv__gltf_buffer *b = &g->buf[index];
  if (b->loaded) {
    *data = b->data;
    *size = b->size;
    return CV_OK;
  }
  json_t *obj;
  int rc = cv__gltf_item(g, g->buffers, (size_t)index, name, &obj);
  if (rc) return rc;
  uint64_t length;
  if ((rc = cv__gltf_get_uint(g, obj, "byteLength", UINT64_MAX, CV_SCENE_MAX_FILE_BYTES, name,
                              &length)))
    return rc;
  if (length == UINT64_MAX || length == 0)
    return cv__gltf_fail(g, CV_EPARSE, "%s: byteLength is missing or zero", name);
  json_t *uri = json_object_get(obj, "uri");
  size_t have = 0;
  if (!uri) {
    if (index != 0 || !g->bin)
      return cv__gltf_fail(g, CV_EPARSE, "%s (used by %s) has no uri and is not the GLB BIN chunk",
                           name, what);
    b->data = g->bin;
    have = g->bin_size;
  } else if (!json_is_string(uri)) {
    return cv__gltf_fail(g, CV_EPARSE, "%s: uri is not a string", name);
  } else if (strncmp(json_string_value(uri), "data:", 5) == 0) {
    if ((rc = cv__gltf_decode_data_uri(g, json_string_value(uri), name, &b->owned, &have)))
      return rc;
    b->data = b->owned;
  } else {
    char file[4096];
    if ((rc = cv__gltf_resolve_uri(g, json_string_value(uri), name, file, sizeof file))) return rc;
    if ((rc = cv__gltf_read_file(g, file, CV_SCENE_MAX_FILE_BYTES, name, &b->owned, &have)))
      return rc;
    b->data = b->owned;
  }
  if (have < length)
    return cv__gltf_fail(g, CV_EPARSE, "%s: byteLength is %llu but only %zu bytes are there", name,
                         (unsigned long long)length, have);
  b->size = (size_t)length;
  b->loaded = 1;
  *data = b->data;
  *size = b->size;
  return CV_OK;
}

/* A buffer view's bytes and stride (0 = tightly packed). */
static int view_get(cv__gltf *g, int64_t view, const char *what, const uint8_t **data, size_t *size,
                    size_t *stride) {
  char name[48];
  snprintf(name, sizeof name, "bufferViews[%lld]", (long long)view);
  json_t *obj;
  int rc = cv__gltf_item(g, g->views, (size_t)view, name, &obj);
  if (rc) return rc;
  int64_t buffer;
  uint64_t offset, length, stride64;
  if ((rc = cv__gltf_get_index(g, obj, "buffer", g->n_buffers, name, &buffer))) return rc;
  if (buffer < 0) return cv__gltf_fail(g, CV_EPARSE, "%s: buffer is missing", name);
  if ((rc = cv__gltf_get_uint(g, obj, "byteOffset", 0, CV_SCENE_MAX_FILE_BYTES, name, &offset)) ||
      (rc = cv__gltf_get_uint(g, obj, "byteLength", 0, CV_SCENE_MAX_FILE_BYTES, name, &length)) ||
      (rc = cv__gltf_get_uint(g, obj, "byteStride", 0, 252, name, &stride64)))
    return rc;
  if (length == 0) return cv__gltf_fail(g, CV_EPARSE, "%s: byteLength is missing or zero", name);
  if (stride64 != 0 && stride64 < 4)
    return cv__gltf_fail(g, CV_EPARSE, "%s: byteStride %llu is below 4", name,
                         (unsigned long long)stride64);
  const uint8_t *bytes;
  size_t bsize;
  if ((rc = buffer_get(g, buffer, what, &bytes, &bsize))) return rc;
  if (offset > bsize || length > bsize - offset)
    return cv__gltf_fail(g, CV_EPARSE,
                         "%s (used by %s): bytes %llu..%llu run past the end of buffers[%lld] "
                         "(%zu bytes)",
                         name, what, (unsigned long long)offset,
                         (unsigned long long)(offset + length), (long long)buffer, bsize);
  *data = bytes + offset;
  *size = (size_t)length;
  *stride = (size_t)stride64;
  return CV_OK;
}

int cv__gltf_view_bytes(cv__gltf *g, int64_t view, const char *what, const uint8_t **data,
                        size_t *size) {
  size_t stride;
  return view_get(g, view, what, data, size, &stride);
}

/* --- accessors --- */

typedef struct acc_info {
  char name[40];
  uint32_t count;
  int comp_type, comp_size, ncomp, normalized;
  size_t elem_size;
  const uint8_t *base; /* first element, NULL = all zeros (no bufferView) */
  size_t stride;
  json_t *sparse;
} acc_info;

static int component_size(int type) {
  switch (type) {
    case GLTF_BYTE:
    case GLTF_UNSIGNED_BYTE:
      return 1;
    case GLTF_SHORT:
    case GLTF_UNSIGNED_SHORT:
      return 2;
    case GLTF_UNSIGNED_INT:
    case GLTF_FLOAT:
      return 4;
    default:
      return 0;
  }
}

static int type_components(const char *type) {
  static const struct {
    const char *name;
    int n;
  } types[] = {{"SCALAR", 1}, {"VEC2", 2}, {"VEC3", 3}, {"VEC4", 4},
               {"MAT2", 4},   {"MAT3", 9}, {"MAT4", 16}};
  for (size_t i = 0; i < sizeof types / sizeof types[0]; i++)
    if (strcmp(type, types[i].name) == 0) return types[i].n;
  return 0;
}

/* Checks that `count` elements of elem_size bytes, stride apart, starting at
 * offset fit in size bytes. */
static int span_fits(uint64_t offset, uint64_t count, uint64_t stride, uint64_t elem_size,
                     uint64_t size) {
  if (count == 0) return offset <= size;
  /* count < 2^32 and stride, elem_size <= 256, so this cannot overflow. */
  uint64_t need = (count - 1) * stride + elem_size;
  return offset <= size && need <= size - offset;
}

static int accessor_info(cv__gltf *g, int64_t index, const char *what, acc_info *a) {
  memset(a, 0, sizeof *a);
  snprintf(a->name, sizeof a->name, "accessors[%lld]", (long long)index);
  json_t *obj;
  int rc = cv__gltf_item(g, g->accessors, (size_t)index, a->name, &obj);
  if (rc) return rc;
  uint64_t count, comp_type, offset;
  if ((rc = cv__gltf_get_uint(g, obj, "count", 0, UINT32_MAX, a->name, &count)) ||
      (rc = cv__gltf_get_uint(g, obj, "componentType", 0, 100000, a->name, &comp_type)) ||
      (rc = cv__gltf_get_uint(g, obj, "byteOffset", 0, CV_SCENE_MAX_FILE_BYTES, a->name, &offset)))
    return rc;
  if (count == 0) return cv__gltf_fail(g, CV_EPARSE, "%s: count is missing or zero", a->name);
  a->count = (uint32_t)count;
  a->comp_type = (int)comp_type;
  a->comp_size = component_size(a->comp_type);
  if (!a->comp_size)
    return cv__gltf_fail(g, CV_EPARSE, "%s: unknown componentType %d", a->name, a->comp_type);
  json_t *type = json_object_get(obj, "type");
  a->ncomp = json_is_string(type) ? type_components(json_string_value(type)) : 0;
  if (!a->ncomp) return cv__gltf_fail(g, CV_EPARSE, "%s: type is missing or unknown", a->name);
  if (strncmp(json_string_value(type), "MAT", 3) == 0)
    return cv__gltf_fail(g, CV_EUNSUPPORTED,
                         "%s (used by %s): matrix accessors are not used by "
                         "geometry",
                         a->name, what);
  json_t *norm = json_object_get(obj, "normalized");
  if (norm && !json_is_boolean(norm))
    return cv__gltf_fail(g, CV_EPARSE, "%s: normalized is not a boolean", a->name);
  a->normalized = norm && json_is_true(norm);
  if (a->normalized && (a->comp_type == GLTF_FLOAT || a->comp_type == GLTF_UNSIGNED_INT))
    return cv__gltf_fail(g, CV_EPARSE,
                         "%s: normalized is only allowed for 8- and 16-bit "
                         "components",
                         a->name);
  a->elem_size = (size_t)a->comp_size * (size_t)a->ncomp;
  int64_t view;
  if ((rc = cv__gltf_get_index(g, obj, "bufferView", g->n_views, a->name, &view))) return rc;
  if (view >= 0) {
    const uint8_t *data;
    size_t size, stride;
    if ((rc = view_get(g, view, a->name, &data, &size, &stride))) return rc;
    if (stride && stride < a->elem_size)
      return cv__gltf_fail(g, CV_EPARSE,
                           "%s: bufferViews[%lld] byteStride %zu is smaller than "
                           "an element (%zu bytes)",
                           a->name, (long long)view, stride, a->elem_size);
    a->stride = stride ? stride : a->elem_size;
    if (!span_fits(offset, count, a->stride, a->elem_size, size))
      return cv__gltf_fail(g, CV_EPARSE,
                           "%s (used by %s): byteOffset %llu + %llu elements of %zu bytes "
                           "(stride %zu) run past the end of bufferViews[%lld] (%zu bytes)",
                           a->name, what, (unsigned long long)offset, (unsigned long long)count,
                           a->elem_size, a->stride, (long long)view, size);
    a->base = data + offset;
  } else if (offset) {
    return cv__gltf_fail(g, CV_EPARSE, "%s: byteOffset without a bufferView", a->name);
  }
  a->sparse = json_object_get(obj, "sparse");
  if (!a->base && !a->sparse)
    cv__gltf_warn(g, 0, "%s has neither bufferView nor sparse: all zeros", a->name);
  return CV_OK;
}

int cv__gltf_accessor_count(cv__gltf *g, int64_t acc, const char *what, uint32_t *count) {
  acc_info a;
  int rc = accessor_info(g, acc, what, &a);
  if (rc) return rc;
  *count = a.count;
  return CV_OK;
}

static double read_component(const uint8_t *p, int type, int normalized) {
  switch (type) {
    case GLTF_BYTE: {
      int8_t v = (int8_t)p[0];
      return normalized ? fmax(v / 127.0, -1.0) : v;
    }
    case GLTF_UNSIGNED_BYTE:
      return normalized ? p[0] / 255.0 : p[0];
    case GLTF_SHORT: {
      int16_t v;
      memcpy(&v, p, 2);
      return normalized ? fmax(v / 32767.0, -1.0) : v;
    }
    case GLTF_UNSIGNED_SHORT: {
      uint16_t v;
      memcpy(&v, p, 2);
      return normalized ? v / 65535.0 : v;
    }
    case GLTF_UNSIGNED_INT: {
      uint32_t v;
      memcpy(&v, p, 4);
      return v;
    }
    default: {
      float v;
      memcpy(&v, p, 4);
      return v;
    }
  }
}

/* Writes element bytes `src` (ncomp components) to float or uint32 output. */
static void store_element(const acc_info *a, const uint8_t *src, void *out, size_t i,
                          int as_index) {
  if (as_index) {
    ((uint32_t *)out)[i] = (uint32_t)read_component(src, a->comp_type, 0);
    return;
  }
  float *dst = (float *)out + i * (size_t)a->ncomp;
  if (a->comp_type == GLTF_FLOAT) {
    memcpy(dst, src, (size_t)a->ncomp * 4);
    return;
  }
  for (int c = 0; c < a->ncomp; c++)
    dst[c] =
        (float)read_component(src + (size_t)c * (size_t)a->comp_size, a->comp_type, a->normalized);
}

static int apply_sparse(cv__gltf *g, const acc_info *a, void *out, int as_index) {
  json_t *sp = a->sparse;
  char name[64];
  snprintf(name, sizeof name, "%s.sparse", a->name);
  if (!json_is_object(sp)) return cv__gltf_fail(g, CV_EPARSE, "%s is not an object", name);
  uint64_t count;
  int rc = cv__gltf_get_uint(g, sp, "count", 0, a->count, name, &count);
  if (rc) return rc;
  if (count == 0) return cv__gltf_fail(g, CV_EPARSE, "%s: count is missing or zero", name);
  json_t *ji = json_object_get(sp, "indices"), *jv = json_object_get(sp, "values");
  if (!json_is_object(ji) || !json_is_object(jv))
    return cv__gltf_fail(g, CV_EPARSE, "%s: indices or values missing", name);
  int64_t iview, vview;
  uint64_t ioff, voff, itype;
  if ((rc = cv__gltf_get_index(g, ji, "bufferView", g->n_views, name, &iview)) ||
      (rc = cv__gltf_get_index(g, jv, "bufferView", g->n_views, name, &vview)) ||
      (rc = cv__gltf_get_uint(g, ji, "byteOffset", 0, CV_SCENE_MAX_FILE_BYTES, name, &ioff)) ||
      (rc = cv__gltf_get_uint(g, jv, "byteOffset", 0, CV_SCENE_MAX_FILE_BYTES, name, &voff)) ||
      (rc = cv__gltf_get_uint(g, ji, "componentType", 0, 100000, name, &itype)))
    return rc;
  if (iview < 0 || vview < 0)
    return cv__gltf_fail(g, CV_EPARSE, "%s: indices or values have no bufferView", name);
  if (itype != GLTF_UNSIGNED_BYTE && itype != GLTF_UNSIGNED_SHORT && itype != GLTF_UNSIGNED_INT)
    return cv__gltf_fail(g, CV_EPARSE, "%s: indices componentType %llu is not unsigned", name,
                         (unsigned long long)itype);
  int isize = component_size((int)itype);
  const uint8_t *idata, *vdata;
  size_t isz, vsz, stride;
  if ((rc = view_get(g, iview, name, &idata, &isz, &stride)) ||
      (rc = view_get(g, vview, name, &vdata, &vsz, &stride)))
    return rc;
  if (!span_fits(ioff, count, (uint64_t)isize, (uint64_t)isize, isz) ||
      !span_fits(voff, count, a->elem_size, a->elem_size, vsz))
    return cv__gltf_fail(g, CV_EPARSE, "%s: %llu indices or values run past their bufferView", name,
                         (unsigned long long)count);
  for (uint64_t k = 0; k < count; k++) {
    uint32_t target = (uint32_t)read_component(idata + ioff + k * (uint64_t)isize, (int)itype, 0);
    if (target >= a->count)
      return cv__gltf_fail(g, CV_EPARSE, "%s: index %u out of range (count %u)", name, target,
                           a->count);
    store_element(a, vdata + voff + k * a->elem_size, out, target, as_index);
  }
  return CV_OK;
}

static int accessor_decode(cv__gltf *g, int64_t acc, int ncomp, int as_index, const char *what,
                           void **out, uint32_t *count) {
  *out = NULL;
  *count = 0;
  acc_info a;
  int rc = accessor_info(g, acc, what, &a);
  if (rc) return rc;
  if (as_index) {
    if (a.ncomp != 1 || a.normalized ||
        (a.comp_type != GLTF_UNSIGNED_BYTE && a.comp_type != GLTF_UNSIGNED_SHORT &&
         a.comp_type != GLTF_UNSIGNED_INT))
      return cv__gltf_fail(g, CV_EPARSE, "%s (%s) must be SCALAR unsigned integers", a.name, what);
    if (a.count > 3ull * CV_SCENE_MAX_TRIANGLES)
      return cv__gltf_fail(g, CV_ELIMIT, "%s (%s): %u indices exceed the limit of %llu", a.name,
                           what, a.count, 3ull * CV_SCENE_MAX_TRIANGLES);
  } else {
    if (a.ncomp != ncomp)
      return cv__gltf_fail(g, CV_EPARSE, "%s (%s) has %d components, expected %d", a.name, what,
                           a.ncomp, ncomp);
    if (a.count > CV_SCENE_MAX_VERTICES)
      return cv__gltf_fail(g, CV_ELIMIT, "%s (%s): %u elements exceed the vertex limit of %u",
                           a.name, what, a.count, CV_SCENE_MAX_VERTICES);
  }
  size_t elem_out = as_index ? 4 : (size_t)ncomp * 4;
  void *data = calloc(a.count, elem_out);
  if (!data)
    return cv__gltf_fail(g, CV_ENOMEM, "%s: out of memory for %u elements", a.name, a.count);
  if (a.base) {
    if (!as_index && a.comp_type == GLTF_FLOAT && a.stride == a.elem_size)
      memcpy(data, a.base, (size_t)a.count * a.elem_size);
    else
      for (size_t i = 0; i < a.count; i++)
        store_element(&a, a.base + i * a.stride, data, i, as_index);
  }
  if (a.sparse && (rc = apply_sparse(g, &a, data, as_index))) {
    free(data);
    return rc;
  }
  *out = data;
  *count = a.count;
  return CV_OK;
}

int cv__gltf_accessor_floats(cv__gltf *g, int64_t acc, int ncomp, const char *what, float **out,
                             uint32_t *count) {
  void *p;
  int rc = accessor_decode(g, acc, ncomp, 0, what, &p, count);
  *out = p;
  return rc;
}

int cv__gltf_accessor_indices(cv__gltf *g, int64_t acc, const char *what, uint32_t **out,
                              uint32_t *count) {
  void *p;
  int rc = accessor_decode(g, acc, 1, 1, what, &p, count);
  *out = p;
  return rc;
}

void cv__gltf_buffers_free(cv__gltf *g) {
  if (!g->buf) return;
  for (size_t i = 0; i < g->n_buffers; i++) free(g->buf[i].owned);
  free(g->buf);
  g->buf = NULL;
}
