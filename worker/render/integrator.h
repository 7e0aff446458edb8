/* integrator.h: one path-traced sample of one pixel. */
#ifndef CV_INTEGRATOR_H
#define CV_INTEGRATOR_H

#include "cv_render.h"
#include "scene.h"

/* Per-render constants derived from the scene and settings once per tile. */
typedef struct cv_render_context {
  const cv_scene *scene;
  const cv_render_settings *settings;
  cv_vec3 cam_pos, cam_forward, cam_right, cam_up; /* right/up scaled by the fov */
  float ray_epsilon; /* self-intersection offset, relative to the scene's size */
  float far_depth;   /* depth feature of a pixel that sees no surface */
} cv_render_context;

void cv__render_context_init(cv_render_context *ctx, const cv_scene *scene,
                             const cv_render_settings *settings);

/* Radiance (rgb) and denoiser features of sample `sample` of pixel (x, y). */
void cv__trace_sample(const cv_render_context *ctx, uint32_t x, uint32_t y, uint32_t sample,
                      double rgb[3], double features[CV_FEATURE_COUNT]);

#endif
