/* gltf_internal.h: the glTF loader's shared state and helpers, internal to
 * scene_gltf.c (container, scene graph, geometry), gltf_json.c (helpers),
 * gltf_data.c (buffers, buffer views, accessors, URIs) and gltf_material.c
 * (materials, textures).
 *
 * Every JSON value is borrowed from the parsed document (g->root); every
 * index read from it is range-checked by cv__gltf_get_index before use. */
#ifndef CV_GLTF_INTERNAL_H
#define CV_GLTF_INTERNAL_H

#include "scene.h"

#include <jansson.h>
#include <stddef.h>
#include <stdint.h>

/* A loaded buffer: data is owned (external file, data: URI) or borrowed from
 * the GLB's BIN chunk. size is the usable length (the declared byteLength). */
typedef struct cv__gltf_buffer {
  int loaded;
  uint8_t *owned;
  const uint8_t *data;
  size_t size;
} cv__gltf_buffer;

/* Warnings printed once per load. */
enum {
  CV_GLTF_WARN_CLEARCOAT = 1u << 0,
  CV_GLTF_WARN_SHEEN = 1u << 1,
  CV_GLTF_WARN_ALPHA = 1u << 2,
  CV_GLTF_WARN_TEXCOORD = 1u << 3,
  CV_GLTF_WARN_MODE = 1u << 4,
  CV_GLTF_WARN_SPECULAR_TEX = 1u << 5,
  CV_GLTF_WARN_ORTHO = 1u << 6,
  CV_GLTF_WARN_NO_SOURCE = 1u << 7,
  CV_GLTF_WARN_NORMALS = 1u << 8,
  CV_GLTF_WARN_OTHER_EXT = 1u << 9,
  CV_GLTF_WARN_IOR = 1u << 10,
  CV_GLTF_WARN_LIGHT = 1u << 11,
};

typedef struct cv__gltf {
  cv_scene *s;      /* borrowed: the scene being filled */
  cv_error *err;    /* borrowed, may be NULL */
  const char *path; /* borrowed: the .gltf/.glb, named in every message */
  char dir[4096];   /* directory of path, "" for the current one */
  json_t *root;     /* owned */
  uint8_t *file;    /* owned: the whole .glb (NULL for .gltf once parsed) */
  size_t file_size;
  const uint8_t *bin; /* borrowed from file: the GLB BIN chunk, NULL if none */
  size_t bin_size;

  /* Top-level arrays (borrowed; NULL when absent) and their sizes. */
  json_t *buffers, *views, *accessors, *meshes, *nodes, *materials, *textures, *images, *samplers,
      *cameras, *lights;
  size_t n_buffers, n_views, n_accessors, n_meshes, n_nodes, n_materials, n_textures, n_images,
      n_samplers, n_cameras, n_lights;

  cv__gltf_buffer *buf;     /* owned, n_buffers slots, loaded on first use */
  uint32_t *material_map;   /* owned: glTF material -> scene material */
  int64_t default_material; /* scene index of the glTF default material, -1 until needed */
  int32_t *image_map;       /* owned: 2 * image + srgb -> scene texture, -1 until loaded */
  uint64_t total_triangles, total_vertices;
  size_t camera_cap;
  unsigned warned;
} cv__gltf;

/* --- helpers (gltf_json.c) --- */

/* Records a parse-class error against g->path; returns code. */
int cv__gltf_fail(cv__gltf *g, int code, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* Prints "path: warning: ..." to stderr once per bit (bit 0 = always). */
void cv__gltf_warn(cv__gltf *g, unsigned once_bit, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* An integral JSON number (an integer, or a real without fraction). */
int cv__gltf_integral(json_t *v, long long *out);

/* Reads optional index `key` of obj into *out (-1 when absent): it must be an
 * integer in [0, limit). what names obj in messages ("meshes[2]"). */
int cv__gltf_get_index(cv__gltf *g, json_t *obj, const char *key, size_t limit, const char *what,
                       int64_t *out);

/* Reads optional non-negative integer `key` (default def) bounded by max. */
int cv__gltf_get_uint(cv__gltf *g, json_t *obj, const char *key, uint64_t def, uint64_t max,
                      const char *what, uint64_t *out);

/* Reads optional finite number `key` (default def). */
int cv__gltf_get_number(cv__gltf *g, json_t *obj, const char *key, double def, const char *what,
                        double *out);

/* Reads optional array `key` of exactly n finite numbers; out keeps its
 * defaults when absent. */
int cv__gltf_get_numbers(cv__gltf *g, json_t *obj, const char *key, size_t n, const char *what,
                         double *out);

/* The object at index i of arr (i already range-checked), or an error if
 * it is not an object. */
int cv__gltf_item(cv__gltf *g, json_t *arr, size_t i, const char *what, json_t **out);

/* Reads a whole file into a new buffer, bounded by max_bytes; *size is its
 * length. Messages name `label` (the referring glTF part) and the file. */
int cv__gltf_read_file(cv__gltf *g, const char *file, uint64_t max_bytes, const char *label,
                       uint8_t **out, size_t *size);

/* --- buffers and accessors (gltf_data.c) --- */

/* Resolves uri (a relative path, percent-decoded) against g->dir into out.
 * Absolute paths and URI schemes other than data: are refused, and with
 * g->s->confine set, files outside it (cv__scene_path_confined). */
int cv__gltf_resolve_uri(cv__gltf *g, const char *uri, const char *what, char *out,
                         size_t out_size);

/* Decodes a data: URI with base64 payload into a new buffer. */
int cv__gltf_decode_data_uri(cv__gltf *g, const char *uri, const char *what, uint8_t **out,
                             size_t *size);

/* Bytes of buffer view `view` (borrowed). */
int cv__gltf_view_bytes(cv__gltf *g, int64_t view, const char *what, const uint8_t **data,
                        size_t *size);

/* Decodes accessor `acc` (SCALAR..VEC4, any component type, sparse applied)
 * into a new float array of count * ncomp values; its type must have ncomp
 * components. Normalized integers map to [0,1] / [-1,1]. */
int cv__gltf_accessor_floats(cv__gltf *g, int64_t acc, int ncomp, const char *what, float **out,
                             uint32_t *count);

/* Decodes a SCALAR unsigned-integer accessor (indices) into a new array. */
int cv__gltf_accessor_indices(cv__gltf *g, int64_t acc, const char *what, uint32_t **out,
                              uint32_t *count);

/* Count of accessor `acc`, checked. */
int cv__gltf_accessor_count(cv__gltf *g, int64_t acc, const char *what, uint32_t *count);

void cv__gltf_buffers_free(cv__gltf *g);

/* --- materials (gltf_material.c) --- */

/* Converts every glTF material into a scene material (g->material_map). */
int cv__gltf_load_materials(cv__gltf *g);

/* Scene index of glTF material `index` (-1 = the glTF default material). */
int cv__gltf_material(cv__gltf *g, int64_t index, uint32_t *out);

#endif
