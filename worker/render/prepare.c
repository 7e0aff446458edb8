/* prepare.c: a scene as the renderer takes it: the description read and
 * validated by worker/scene/ (cv__scene_read), then the light table and the
 * Embree BVH built on it; and the release of both. The public cv_scene_load
 * and cv_scene_free of cv_render.h. */
#include "cv_render.h"
#include "prepare.h"

#include "bvh.h"
#include "lights.h"

#include <string.h>

int cv__scene_prepare(cv_scene *s, int embree_threads, cv_error *err) {
  /* The light table reads the environment the description chose, so it
   * comes after finalisation; the BVH only needs the meshes. */
  int rc = cv__light_table_build(s, &s->light_table, err);
  return rc ? rc : cv__bvh_build(s, embree_threads, &s->bvh, err);
}

int cv_scene_load(const char *path_or_name, const cv_scene_options *opt, cv_scene **out,
                  cv_error *err) {
  *out = NULL;
  cv_scene *s = NULL;
  int rc = cv__scene_read(path_or_name, opt, &s, err);
  if (rc) return rc;
  rc = cv__scene_prepare(s, opt ? opt->embree_threads : 0, err);
  if (rc) {
    cv_scene_free(s);
    return rc;
  }
  *out = s;
  return CV_OK;
}

void cv_scene_free(cv_scene *s) {
  if (!s) return;
  cv__bvh_free(s->bvh);
  cv__light_table_free(s->light_table);
  s->bvh = NULL;
  s->light_table = NULL;
  cv__scene_free_data(s);
}

void cv_scene_get_info(const cv_scene *s, cv_scene_info *info) {
  memset(info, 0, sizeof *info);
  for (uint32_t i = 0; i < s->num_meshes; i++) info->triangles += s->meshes[i].num_triangles;
  info->meshes = s->num_meshes;
  info->materials = s->num_materials;
  info->textures = s->num_textures;
  info->punctual_lights = s->num_lights;
  info->emissive_triangles = cv__light_table_emissive_triangles(s->light_table);
  info->has_environment = s->environment != NULL;
  info->bounds_min[0] = s->bounds_min.x;
  info->bounds_min[1] = s->bounds_min.y;
  info->bounds_min[2] = s->bounds_min.z;
  info->bounds_max[0] = s->bounds_max.x;
  info->bounds_max[1] = s->bounds_max.y;
  info->bounds_max[2] = s->bounds_max.z;
}
