/* scene.h: the renderer's in-memory scene, shared by the loaders (OBJ, glTF,
 * built-in), the environment setup (worker/scene/) and the light table, BVH
 * and integrator (worker/render/). Internal to the renderer: users see the
 * opaque cv_scene of cv_scene.h and cv_render.h.
 *
 * Conventions every loader follows:
 * - Geometry is flattened to world space: one cv_mesh per (object, material),
 *   triangles only, right-handed, +Y up (glTF's frame; OBJ is taken as is).
 * - Texture coordinates follow glTF: (0,0) is the top-left texel of the
 *   image. The OBJ loader flips v on load.
 * - Colours (factors, emission) are linear; sRGB textures are decoded at
 *   lookup time through cv_texture.srgb.
 * - Lengths are in scene units; punctual light intensity is radiant intensity
 *   (radiance units x area / sr), so a point light contributes I cos / r^2. */
#ifndef CV_SCENE_H
#define CV_SCENE_H

#include "cv_error.h"
#include "cv_scene.h"
#include "vecmath.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>

/* Hard limits on what a scene file may ask us to allocate. */
#define CV_SCENE_MAX_TRIANGLES (64u * 1024u * 1024u)
#define CV_SCENE_MAX_VERTICES (64u * 1024u * 1024u)
#define CV_SCENE_MAX_MATERIALS 65536u
#define CV_SCENE_MAX_MESHES (1024u * 1024u)
#define CV_SCENE_MAX_TEXTURES 4096u
#define CV_SCENE_MAX_LIGHTS 65536u
#define CV_TEXTURE_MAX_SIDE 16384
#define CV_SCENE_MAX_FILE_BYTES (4ull * 1024u * 1024u * 1024u)
/* The largest coordinate (in scene units, after every transform) of a
 * vertex, a light or a camera. Embree aborts on a ray whose origin has a
 * component beyond 1.8e18; hit points, light distances and the default
 * camera's distance stay far below that, and squares of lengths (1e24)
 * far below float's range, for anything within 1e12 (a million km in
 * millimetres). */
#define CV_SCENE_MAX_COORDINATE 1e12f

/* 1 if every component of p is within +-CV_SCENE_MAX_COORDINATE (0 for NaN). */
static inline int cv__scene_point_in_range(cv_vec3 p) {
  return fabsf(p.x) <= CV_SCENE_MAX_COORDINATE && fabsf(p.y) <= CV_SCENE_MAX_COORDINATE &&
         fabsf(p.z) <= CV_SCENE_MAX_COORDINATE;
}

/* 8-bit RGBA texels, row 0 at the top. srgb: decode RGB through the sRGB
 * curve at lookup (base colour, emission); linear otherwise (normal,
 * metallic-roughness, transmission). Alpha is always linear. */
typedef struct cv_texture {
  int width, height;
  int srgb;
  uint8_t *rgba;    /* owned, width*height*4 */
  float average[4]; /* mean texel after decoding, for light power estimates */
} cv_texture;

/* A material's use of a texture: uv' = (m00 u + m01 v + m02, m10 u + m11 v + m12)
 * (KHR_texture_transform folded into one affine map; identity by default). */
typedef struct cv_texture_ref {
  int32_t texture; /* index into cv_scene.textures, -1 = none */
  float uv_transform[6];
} cv_texture_ref;

/* One material model covers every loader (glTF metallic-roughness with
 * transmission, the OBJ illumination models, Lambertian):
 *   metallic blends a dielectric base toward a conductor with F0 = base_color;
 *   specular scales the dielectric's GGX layer (0 = pure Lambertian);
 *   transmission (0..1) replaces the diffuse base by a dielectric
 *   interface of index ior; thin_walled makes it a sheet (no bending). */
typedef struct cv_material {
  char name[64];
  cv_vec3 base_color;
  cv_texture_ref base_color_tex; /* sRGB RGB multiplies base_color */
  float metallic;
  float roughness;                /* perceptual; GGX alpha = roughness^2 */
  cv_texture_ref metal_rough_tex; /* glTF: G scales roughness, B metallic */
  float specular;
  cv_texture_ref normal_tex; /* tangent-space normal map (glTF convention) */
  float normal_scale;
  cv_vec3 emission;            /* linear radiance, strength folded in */
  cv_texture_ref emission_tex; /* sRGB RGB multiplies emission */
  float transmission;
  cv_texture_ref transmission_tex; /* R scales transmission */
  float ior;
  int thin_walled;
} cv_material;

/* A triangle mesh with one material, in world space. */
typedef struct cv_mesh {
  uint32_t num_vertices;
  uint32_t num_triangles;
  float *positions;  /* 3 per vertex, owned */
  float *normals;    /* 3 per vertex or NULL (then the geometric normal) */
  float *uvs;        /* 2 per vertex or NULL */
  uint32_t *indices; /* 3 per triangle, each < num_vertices */
  uint32_t material; /* index into cv_scene.materials */
  /* Set by cv__scene_build_lights: index of this mesh's first triangle in the
   * emissive-triangle table, or -1 when the material does not emit. */
  int64_t first_emitter;
} cv_mesh;

typedef enum cv_light_type {
  CV_LIGHT_POINT,
  CV_LIGHT_SPOT,
  CV_LIGHT_DIRECTIONAL,
} cv_light_type;

typedef struct cv_punctual_light {
  cv_light_type type;
  cv_vec3 position;           /* point, spot */
  cv_vec3 direction;          /* unit, the way light travels (spot, directional) */
  cv_vec3 intensity;          /* radiant intensity (point, spot) or irradiance (directional) */
  float cos_inner, cos_outer; /* spot cone */
} cv_punctual_light;

typedef struct cv_light_table cv_light_table; /* lights.c */
typedef struct cv_environment cv_environment; /* environment.c */
typedef struct cv_bvh cv_bvh;                 /* bvh.c */

struct cv_scene {
  char source[256];
  cv_mesh *meshes;
  uint32_t num_meshes, cap_meshes;
  cv_material *materials;
  uint32_t num_materials, cap_materials;
  cv_texture *textures;
  uint32_t num_textures, cap_textures;
  cv_punctual_light *lights;
  uint32_t num_lights, cap_lights;
  int has_camera;
  cv_camera camera;   /* from the file (or chosen by finalize), if has_camera */
  cv_camera *cameras; /* every camera a file defines (glTF), owned; may be NULL */
  uint32_t num_cameras;
  cv_environment *environment; /* NULL = black */
  int loader_has_environment;  /* set by a loader that filled environment */
  /* Borrowed, set by cv_scene_load only while the loader runs: the real path
   * of cv_scene_options.confine_dir; NULL = no limit. */
  const char *confine;

  /* Computed by cv__scene_finalize. */
  cv_vec3 bounds_min, bounds_max;
  /* Built and freed by the renderer (render/prepare.c), NULL until then. */
  cv_light_table *light_table;
  cv_bvh *bvh;
};

/* --- building a scene (scene.c) --- */

/* A material with neutral defaults: white 0.8 Lambertian, no textures,
 * ior 1.5, normal_scale 1. */
void cv__material_default(cv_material *m);

/* A texture reference to no texture, identity transform. */
cv_texture_ref cv__texture_ref_none(void);

/* Appends a copy of *m; returns its index (>= 0) or a negative CV_E code. */
int64_t cv__scene_add_material(cv_scene *s, const cv_material *m);

/* Appends a mesh and takes ownership of its arrays (also on failure, when
 * they are freed). Returns its index or a negative CV_E code. */
int64_t cv__scene_add_mesh(cv_scene *s, cv_mesh *mesh);

/* Appends a texture and takes ownership of its texels (also on failure).
 * Returns its index or a negative CV_E code. */
int64_t cv__scene_add_texture(cv_scene *s, cv_texture *tex);

/* Appends a punctual light; returns its index or a negative CV_E code. */
int64_t cv__scene_add_light(cv_scene *s, const cv_punctual_light *light);

/* A new, empty scene; NULL on allocation failure. */
cv_scene *cv__scene_new(const char *source);

/* Validates the loaded scene (indices in range, finite vertices), computes
 * bounds, adds the default camera and environment where needed. */
int cv__scene_finalize(cv_scene *s, const cv_scene_options *opt, cv_error *err);

/* Reads `path_or_name` (a built-in name, .obj, .gltf or .glb; NULL or ""
 * is "cornell-box") with the loader its type calls for, confined as opt
 * says, and finalises it: a valid scene description without light table or
 * BVH (cv_scene_load in render/prepare.c adds those). On failure *out is
 * NULL and err says what was wrong and where. */
int cv__scene_read(const char *path_or_name, const cv_scene_options *opt, cv_scene **out,
                   cv_error *err);

/* Frees what the scene description owns (meshes, materials, textures,
 * lights, cameras, environment) and s itself; the light table and BVH must
 * already be freed (cv_scene_free does both). NULL is a no-op. */
void cv__scene_free_data(cv_scene *s);

/* The one gate before a loader opens a file the scene names, when s->confine
 * is set (otherwise it returns 0 at once). name is the file as the scene
 * writes it ('\' turned into '/', percent escapes decoded; NULL for a path
 * the scene does not spell, such as the scene file itself): an absolute name
 * or one with a '..' component is refused. path is where the loader will
 * open it: its real location, through every symbolic link, must lie inside
 * s->confine, and a symbolic link that leads nowhere is refused alike (so
 * the answer says nothing about files outside). A plain missing file passes:
 * the loader's own open reports it. Refusals are CV_EINVAL with err at
 * source:line saying "<what> is outside the scene's folder (why)"; what
 * names the reference as written ("map_Kd texture '../x.png'"). */
int cv__scene_path_confined(const cv_scene *s, const char *name, const char *path,
                            const char *source, int line, const char *what, cv_error *err);

/* --- loaders (one file each) --- */

/* OBJ+MTL (scene_obj.c). Reads a sibling .ecs file (Embree's tutorial scene
 * options: -vp/-vi/-vu/-fov camera, -pointlight) when one sits beside it. */
int cv__load_obj(cv_scene *s, const char *path, cv_error *err);

/* glTF 2.0, .gltf with its files or .glb (scene_gltf.c). */
int cv__load_gltf(cv_scene *s, const char *path, cv_error *err);

/* The built-in scene called `name` (scene_builtin.c); CV_ENOTFOUND if none. */
int cv__load_builtin(cv_scene *s, const char *name, cv_error *err);

/* --- textures (texture.c) --- */

/* Decodes a PNG or JPEG file into tex (8-bit RGBA; grey and RGB expanded,
 * 16-bit reduced). Fails with a clear message for unreadable or oversized
 * images. */
int cv__texture_load_file(cv_texture *tex, const char *path, int srgb, cv_error *err);

/* The same from bytes in memory (GLB buffer views, data: URIs); label names
 * the image in messages. */
int cv__texture_load_memory(cv_texture *tex, const uint8_t *data, size_t size, int srgb,
                            const char *label, cv_error *err);

/* Bilinear, wrapping lookup at glTF uv through ref's transform; returns
 * decoded RGBA (linear). */
void cv__texture_sample(const cv_texture *tex, const cv_texture_ref *ref, float u, float v,
                        float out_rgba[4]);

/* Fills tex->average (decoded); called by cv__scene_add_texture. */
void cv__texture_compute_average(cv_texture *tex);

void cv__texture_free(cv_texture *tex);

#endif
