/* scene.c: the scene description's life cycle: construction helpers for
 * the loaders, validation and finalisation (bounds, default camera and
 * environment), reading by file type, confinement of the files a scene
 * names, and release. The renderer's structures built on top (light table,
 * BVH) are render/prepare.c's. */
#include "scene.h"

#include "environment.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>

void cv__material_default(cv_material *m) {
  memset(m, 0, sizeof *m);
  snprintf(m->name, sizeof m->name, "default");
  m->base_color = v3s(0.8f);
  m->base_color_tex = cv__texture_ref_none();
  m->metallic = 0.0f;
  m->roughness = 1.0f;
  m->metal_rough_tex = cv__texture_ref_none();
  m->specular = 0.0f;
  m->normal_tex = cv__texture_ref_none();
  m->normal_scale = 1.0f;
  m->emission_tex = cv__texture_ref_none();
  m->transmission_tex = cv__texture_ref_none();
  m->ior = 1.5f;
}

cv_texture_ref cv__texture_ref_none(void) {
  cv_texture_ref r = {.texture = -1, .uv_transform = {1, 0, 0, 0, 1, 0}};
  return r;
}

/* Grows *array (of elem_size items, *cap slots) to hold one more item. */
static int grow(void **array, uint32_t *cap, uint32_t count, size_t elem_size, uint32_t limit) {
  if (count >= limit) return CV_ELIMIT;
  if (count < *cap) return CV_OK;
  uint32_t new_cap = *cap ? *cap * 2 : 8;
  if (new_cap > limit) new_cap = limit;
  void *p = realloc(*array, (size_t)new_cap * elem_size);
  if (!p) return CV_ENOMEM;
  *array = p;
  *cap = new_cap;
  return CV_OK;
}

int64_t cv__scene_add_material(cv_scene *s, const cv_material *m) {
  int rc = grow((void **)&s->materials, &s->cap_materials, s->num_materials, sizeof *m,
                CV_SCENE_MAX_MATERIALS);
  if (rc) return rc;
  s->materials[s->num_materials] = *m;
  return s->num_materials++;
}

static void mesh_free(cv_mesh *mesh) {
  free(mesh->positions);
  free(mesh->normals);
  free(mesh->uvs);
  free(mesh->indices);
  memset(mesh, 0, sizeof *mesh);
}

int64_t cv__scene_add_mesh(cv_scene *s, cv_mesh *mesh) {
  int rc =
      grow((void **)&s->meshes, &s->cap_meshes, s->num_meshes, sizeof *mesh, CV_SCENE_MAX_MESHES);
  if (rc) {
    mesh_free(mesh);
    return rc;
  }
  mesh->first_emitter = -1;
  s->meshes[s->num_meshes] = *mesh;
  memset(mesh, 0, sizeof *mesh);
  return s->num_meshes++;
}

int64_t cv__scene_add_texture(cv_scene *s, cv_texture *tex) {
  int rc = grow((void **)&s->textures, &s->cap_textures, s->num_textures, sizeof *tex,
                CV_SCENE_MAX_TEXTURES);
  if (rc) {
    cv__texture_free(tex);
    return rc;
  }
  cv__texture_compute_average(tex);
  s->textures[s->num_textures] = *tex;
  memset(tex, 0, sizeof *tex);
  return s->num_textures++;
}

int64_t cv__scene_add_light(cv_scene *s, const cv_punctual_light *light) {
  int rc =
      grow((void **)&s->lights, &s->cap_lights, s->num_lights, sizeof *light, CV_SCENE_MAX_LIGHTS);
  if (rc) return rc;
  s->lights[s->num_lights] = *light;
  return s->num_lights++;
}

cv_scene *cv__scene_new(const char *source) {
  cv_scene *s = calloc(1, sizeof *s);
  if (!s) return NULL;
  snprintf(s->source, sizeof s->source, "%s", source ? source : "");
  return s;
}

void cv__scene_free_data(cv_scene *s) {
  if (!s) return;
  cv__environment_free(s->environment);
  for (uint32_t i = 0; i < s->num_meshes; i++) mesh_free(&s->meshes[i]);
  for (uint32_t i = 0; i < s->num_textures; i++) cv__texture_free(&s->textures[i]);
  free(s->meshes);
  free(s->materials);
  free(s->textures);
  free(s->lights);
  free(s->cameras);
  free(s);
}

void cv_scene_options_default(cv_scene_options *opt) {
  memset(opt, 0, sizeof *opt);
  opt->environment = CV_ENV_AUTO;
  opt->env_color[0] = opt->env_color[1] = opt->env_color[2] = 1.0f;
}

static int texture_ref_valid(const cv_scene *s, const cv_texture_ref *r) {
  return r->texture == -1 || (r->texture >= 0 && (uint32_t)r->texture < s->num_textures);
}

/* Finite throughout, and placed where rays from it stay valid. Orientation
 * is camera_valid's question. */
static int camera_in_range(const cv_camera *c) {
  cv_vec3 f = v3(c->forward[0], c->forward[1], c->forward[2]);
  cv_vec3 u = v3(c->up[0], c->up[1], c->up[2]);
  return cv__scene_point_in_range(v3(c->position[0], c->position[1], c->position[2])) &&
         v3_is_finite(f) && v3_is_finite(u) && isfinite(c->vfov_degrees);
}

/* Loaders check their input, but the scene is the renderer's contract: check
 * again here so no loader bug can send the integrator out of bounds, and no
 * value a file holds can make a ray Embree refuses (it aborts). */
static int validate(cv_scene *s, cv_error *err) {
  uint64_t triangles = 0;
  for (uint32_t i = 0; i < s->num_materials; i++) {
    cv_material *m = &s->materials[i];
    /* The shading code relies on factors in [0, 1] (textures only scale
     * them down), so clamp here once instead of at every hit. */
    m->metallic = cv_clampf(isfinite(m->metallic) ? m->metallic : 0.0f, 0.0f, 1.0f);
    m->roughness = cv_clampf(isfinite(m->roughness) ? m->roughness : 1.0f, 0.0f, 1.0f);
    m->transmission = cv_clampf(isfinite(m->transmission) ? m->transmission : 0.0f, 0.0f, 1.0f);
    m->specular = cv_clampf(isfinite(m->specular) ? m->specular : 0.0f, 0.0f, 1.0f);
    if (!texture_ref_valid(s, &m->base_color_tex) || !texture_ref_valid(s, &m->metal_rough_tex) ||
        !texture_ref_valid(s, &m->normal_tex) || !texture_ref_valid(s, &m->emission_tex) ||
        !texture_ref_valid(s, &m->transmission_tex))
      return cv_error_set(err, CV_EPARSE, s->source, 0, "material '%s' uses a missing texture",
                          m->name);
    if (!v3_is_finite(m->base_color) || !v3_is_finite(m->emission) || !isfinite(m->ior) ||
        m->emission.x < 0 || m->emission.y < 0 || m->emission.z < 0)
      return cv_error_set(err, CV_EPARSE, s->source, 0,
                          "material '%s' has a non-finite or negative colour", m->name);
  }
  for (uint32_t i = 0; i < s->num_meshes; i++) {
    const cv_mesh *mesh = &s->meshes[i];
    if (mesh->material >= s->num_materials)
      return cv_error_set(err, CV_EPARSE, s->source, 0, "mesh %u uses missing material %u", i,
                          mesh->material);
    for (uint64_t k = 0; k < (uint64_t)mesh->num_triangles * 3; k++)
      if (mesh->indices[k] >= mesh->num_vertices)
        return cv_error_set(err, CV_EPARSE, s->source, 0,
                            "mesh %u: vertex index %u out of range (%u vertices)", i,
                            mesh->indices[k], mesh->num_vertices);
    const char *material = s->materials[mesh->material].name;
    for (uint32_t v = 0; v < mesh->num_vertices; v++) {
      const float *p = &mesh->positions[3 * (size_t)v];
      if (!cv__scene_point_in_range(v3(p[0], p[1], p[2])))
        return cv_error_set(err, CV_EPARSE, s->source, 0,
                            "mesh %u (material '%s'): vertex %u at (%g, %g, %g) is not finite or "
                            "beyond +-%g scene units",
                            i, material, v, p[0], p[1], p[2], (double)CV_SCENE_MAX_COORDINATE);
    }
    /* A non-finite normal or texture coordinate would turn into a NaN ray
     * direction or texel index at the first hit. */
    for (uint64_t k = 0; mesh->normals && k < (uint64_t)mesh->num_vertices * 3; k++)
      if (!isfinite(mesh->normals[k]))
        return cv_error_set(err, CV_EPARSE, s->source, 0,
                            "mesh %u (material '%s'): the normal of vertex %llu is not finite", i,
                            material, (unsigned long long)(k / 3));
    for (uint64_t k = 0; mesh->uvs && k < (uint64_t)mesh->num_vertices * 2; k++)
      if (!isfinite(mesh->uvs[k]))
        return cv_error_set(err, CV_EPARSE, s->source, 0,
                            "mesh %u (material '%s'): the texture coordinate of vertex %llu is not "
                            "finite",
                            i, material, (unsigned long long)(k / 2));
    triangles += mesh->num_triangles;
  }
  if (triangles > CV_SCENE_MAX_TRIANGLES)
    return cv_error_set(err, CV_ELIMIT, s->source, 0, "%llu triangles exceed the limit of %u",
                        (unsigned long long)triangles, CV_SCENE_MAX_TRIANGLES);
  for (uint32_t i = 0; i < s->num_lights; i++) {
    const cv_punctual_light *l = &s->lights[i];
    if (!cv__scene_point_in_range(l->position))
      return cv_error_set(err, CV_EPARSE, s->source, 0,
                          "light %u at (%g, %g, %g) is not finite or beyond +-%g scene units", i,
                          (double)l->position.x, (double)l->position.y, (double)l->position.z,
                          (double)CV_SCENE_MAX_COORDINATE);
    if (!v3_is_finite(l->intensity) || l->intensity.x < 0 || l->intensity.y < 0 ||
        l->intensity.z < 0)
      return cv_error_set(err, CV_EPARSE, s->source, 0,
                          "light %u has a non-finite or negative intensity", i);
    /* Spot and directional lights shine along direction: it must be a
     * direction (the loaders normalise it; a zero one stays zero or NaN). */
    if (l->type != CV_LIGHT_POINT &&
        (!v3_is_finite(l->direction) || !(v3_length(l->direction) > 0.5f)))
      return cv_error_set(err, CV_EPARSE, s->source, 0,
                          "light %u has a zero or non-finite direction", i);
  }
  for (uint32_t i = 0; i < s->num_cameras; i++)
    if (!camera_in_range(&s->cameras[i]))
      return cv_error_set(err, CV_EPARSE, s->source, 0,
                          "camera %u: a non-finite value, or a position beyond +-%g scene units", i,
                          (double)CV_SCENE_MAX_COORDINATE);
  if (s->has_camera && !camera_in_range(&s->camera))
    return cv_error_set(err, CV_EPARSE, s->source, 0,
                        "the scene's camera has a non-finite value, or a position beyond +-%g "
                        "scene units",
                        (double)CV_SCENE_MAX_COORDINATE);
  if (triangles == 0)
    return cv_error_set(err, CV_EPARSE, s->source, 0, "the scene has no triangles");
  return CV_OK;
}

static void compute_bounds(cv_scene *s) {
  cv_vec3 lo = v3s(INFINITY), hi = v3s(-INFINITY);
  for (uint32_t i = 0; i < s->num_meshes; i++) {
    const cv_mesh *mesh = &s->meshes[i];
    for (uint32_t v = 0; v < mesh->num_vertices; v++) {
      const float *p = &mesh->positions[3 * (size_t)v];
      lo = v3_min(lo, v3(p[0], p[1], p[2]));
      hi = v3_max(hi, v3(p[0], p[1], p[2]));
    }
  }
  s->bounds_min = lo;
  s->bounds_max = hi;
}

/* Frames the bounding sphere from +Z (glTF's "front"), looking down -Z. */
static void default_camera(const cv_scene *s, cv_camera *c) {
  cv_vec3 center = v3_scale(v3_add(s->bounds_min, s->bounds_max), 0.5f);
  float radius = 0.5f * v3_length(v3_sub(s->bounds_max, s->bounds_min));
  if (!(radius > 0.0f)) radius = 1.0f;
  const float vfov = 39.3f;
  float distance = radius / sinf(0.5f * vfov * CV_PI / 180.0f);
  c->position[0] = center.x;
  c->position[1] = center.y;
  c->position[2] = center.z + distance;
  c->forward[0] = 0.0f;
  c->forward[1] = 0.0f;
  c->forward[2] = -1.0f;
  c->up[0] = 0.0f;
  c->up[1] = 1.0f;
  c->up[2] = 0.0f;
  c->vfov_degrees = vfov;
}

static int camera_valid(const cv_camera *c) {
  cv_vec3 f = v3(c->forward[0], c->forward[1], c->forward[2]);
  cv_vec3 u = v3(c->up[0], c->up[1], c->up[2]);
  cv_vec3 p = v3(c->position[0], c->position[1], c->position[2]);
  return cv__scene_point_in_range(p) && v3_is_finite(f) && v3_is_finite(u) && v3_length(f) > 0.0f &&
         v3_length(v3_cross(v3_normalize(f), v3_normalize(u))) > 1e-4f && c->vfov_degrees > 0.0f &&
         c->vfov_degrees < 180.0f;
}

static int choose_camera(cv_scene *s, const cv_scene_options *opt, cv_error *err) {
  if (opt->camera_index < 0 ||
      (opt->camera_index > 0 && (uint32_t)opt->camera_index >= s->num_cameras))
    return cv_error_set(err, CV_EINVAL, s->source, 0, "camera %d requested, the scene has %u",
                        opt->camera_index, s->num_cameras);
  if (s->num_cameras > 0) {
    s->camera = s->cameras[opt->camera_index];
    s->has_camera = 1;
  }
  if (!s->has_camera || !camera_valid(&s->camera)) {
    default_camera(s, &s->camera);
    s->has_camera = 1;
  }
  return CV_OK;
}

int cv__scene_finalize(cv_scene *s, const cv_scene_options *opt, cv_error *err) {
  int rc = validate(s, err);
  if (rc) return rc;
  compute_bounds(s);
  if ((rc = choose_camera(s, opt, err))) return rc;
  return cv__environment_setup(s, opt, err);
}

/* --- confinement (cv_scene_options.confine_dir) --- */

/* Why a name as written may not be followed, NULL if it may. */
static const char *name_problem(const char *name) {
  if (name[0] == '/') return "an absolute path";
  for (const char *p = name; *p;) {
    size_t k = strcspn(p, "/");
    /* Any '..', even one that would stay inside: a rule with no
     * arithmetic on paths has no corner cases. */
    if (k == 2 && p[0] == '.' && p[1] == '.') return "'..' is not allowed";
    p += k;
    if (*p) p++;
  }
  return NULL;
}

static int is_inside(const char *real, const char *root) {
  size_t n = strlen(root);
  if (n == 1 && root[0] == '/') return 1;
  return strncmp(real, root, n) == 0 && (real[n] == '\0' || real[n] == '/');
}

/* Where path really is: 1 inside root, 0 outside or behind a symbolic link
 * that leads nowhere, 2 missing below a folder inside root. A missing path
 * is judged by its deepest existing folder and the component below it, so a
 * dangling link gives the same answer as one to a file outside. */
static int locate(const char *path, const char *root) {
  char real[PATH_MAX], buf[PATH_MAX];
  if (realpath(path, real)) return is_inside(real, root);
  size_t n = strlen(path);
  if (n >= sizeof buf) return 0;
  memcpy(buf, path, n + 1);
  for (;;) {
    char *slash = strrchr(buf, '/');
    char child[PATH_MAX];
    snprintf(child, sizeof child, "%s", buf);
    const char *parent = ".";
    if (slash == buf)
      parent = "/";
    else if (slash) {
      *slash = '\0';
      parent = buf;
    }
    if (realpath(parent, real)) {
      if (!is_inside(real, root)) return 0;
      struct stat st;
      return lstat(child, &st) == 0 && S_ISLNK(st.st_mode) ? 0 : 2;
    }
    if (!slash || slash == buf) return 0; /* the current or root folder failed */
  }
}

int cv__scene_path_confined(const cv_scene *s, const char *name, const char *path,
                            const char *source, int line, const char *what, cv_error *err) {
  if (!s->confine) return CV_OK;
  const char *why = name ? name_problem(name) : NULL;
  if (!why && !locate(path, s->confine)) why = "after following symbolic links";
  if (why)
    return cv_error_set(err, CV_EINVAL, source, line, "%s is outside the scene's folder (%s)", what,
                        why);
  return CV_OK;
}

static int has_suffix(const char *s, const char *suffix) {
  size_t n = strlen(s), k = strlen(suffix);
  return n >= k && strcasecmp(s + n - k, suffix) == 0;
}

int cv__scene_read(const char *path_or_name, const cv_scene_options *opt, cv_scene **out,
                   cv_error *err) {
  *out = NULL;
  cv_scene_options defaults;
  if (!opt) {
    cv_scene_options_default(&defaults);
    opt = &defaults;
  }
  const char *what = (path_or_name && *path_or_name) ? path_or_name : "cornell-box";
  cv_scene *s = cv__scene_new(what);
  if (!s) return cv_error_set(err, CV_ENOMEM, what, 0, "out of memory");
  int rc = CV_OK;
  char confine[PATH_MAX];
  if (opt->confine_dir) {
    if (realpath(opt->confine_dir, confine))
      s->confine = confine;
    else
      rc = cv_error_set(err, CV_EIO, opt->confine_dir, 0, "cannot resolve the scene's folder: %s",
                        strerror(errno));
  }
  int is_obj = has_suffix(what, ".obj");
  int is_gltf = has_suffix(what, ".gltf") || has_suffix(what, ".glb");
  if (!rc && (is_obj || is_gltf))
    rc = cv__scene_path_confined(s, NULL, what, what, 0, "the scene file", err);
  if (rc) {
    /* refused, or the folder unresolvable: nothing is opened */
  } else if (is_obj) {
    rc = cv__load_obj(s, what, err);
  } else if (is_gltf) {
    rc = cv__load_gltf(s, what, err);
  } else if (strchr(what, '/') || strchr(what, '.')) {
    rc = cv_error_set(err, CV_EUNSUPPORTED, what, 0,
                      "unknown scene type (expected .obj, .gltf, .glb or a built-in name)");
  } else {
    rc = cv__load_builtin(s, what, err);
  }
  s->confine = NULL; /* the loader is done with files; confine is on the stack */
  if (rc == CV_OK) rc = cv__scene_finalize(s, opt, err);
  if (rc) {
    cv__scene_free_data(s);
    return rc;
  }
  *out = s;
  return CV_OK;
}

void cv_scene_camera(const cv_scene *s, cv_camera *out) { *out = s->camera; }

int cv_scene_set_camera(cv_scene *s, const cv_camera *camera, cv_error *err) {
  if (!camera_valid(camera))
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "degenerate camera (zero or non-finite forward, up parallel to forward, "
                        "a position beyond +-%g scene units, or field of view outside (0, 180) "
                        "degrees)",
                        (double)CV_SCENE_MAX_COORDINATE);
  s->camera = *camera;
  s->has_camera = 1;
  return CV_OK;
}
