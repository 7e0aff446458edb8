/* prepare.h: what the renderer builds on a finalised scene description
 * before it can trace it (prepare.c). Internal to the renderer; tests that
 * build scenes in code call it as cv_scene_load does. */
#ifndef CV_PREPARE_H
#define CV_PREPARE_H

#include "scene.h"

/* Builds s's light table (from its emitters, punctual lights and the
 * environment cv__scene_finalize chose) and its Embree BVH on
 * embree_threads threads (0 = all cores). On failure the parts built so far
 * stay in s for cv_scene_free. */
int cv__scene_prepare(cv_scene *s, int embree_threads, cv_error *err);

#endif
