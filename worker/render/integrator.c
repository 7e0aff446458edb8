/* integrator.c: unidirectional path tracing with next-event estimation,
 * multiple importance sampling (power heuristic) and Russian roulette. */
#include "integrator.h"

#include "bsdf.h"
#include "bvh.h"
#include "environment.h"
#include "lights.h"
#include "sampler.h"
#include "shading.h"

void cv__render_context_init(cv_render_context *ctx, const cv_scene *scene,
                             const cv_render_settings *settings) {
  ctx->scene = scene;
  ctx->settings = settings;
  const cv_camera *c = &scene->camera;
  ctx->cam_pos = v3(c->position[0], c->position[1], c->position[2]);
  cv_vec3 f = v3_normalize(v3(c->forward[0], c->forward[1], c->forward[2]));
  cv_vec3 up = v3_normalize(v3(c->up[0], c->up[1], c->up[2]));
  cv_vec3 right = v3_normalize(v3_cross(f, up));
  up = v3_cross(right, f);
  float tan_half = tanf(0.5f * c->vfov_degrees * CV_PI / 180.0f);
  float aspect = (float)settings->width / (float)settings->height;
  ctx->cam_forward = f;
  ctx->cam_right = v3_scale(right, tan_half * aspect);
  ctx->cam_up = v3_scale(up, tan_half);
  cv_vec3 center = v3_scale(v3_add(scene->bounds_min, scene->bounds_max), 0.5f);
  float radius = 0.5f * v3_length(v3_sub(scene->bounds_max, scene->bounds_min));
  float extent =
      cv_maxf(v3_max_component(v3_max(v3_neg(scene->bounds_min), scene->bounds_max)), 0.0f);
  /* Float spacing grows with |p| and the scene's own scale sets how close
   * surfaces may be: offset by a small fraction of both. */
  ctx->ray_epsilon = cv_maxf(1e-5f * (radius + extent), 1e-9f);
  ctx->far_depth = 2.0f * (v3_length(v3_sub(center, ctx->cam_pos)) + radius);
}

static float power_heuristic(float a, float b) {
  float a2 = a * a, b2 = b * b;
  return a2 + b2 > 0.0f ? a2 / (a2 + b2) : 0.0f;
}

static cv_vec3 offset_origin(const cv_render_context *ctx, cv_vec3 p, cv_vec3 ng, cv_vec3 dir) {
  float side = v3_dot(dir, ng) >= 0.0f ? 1.0f : -1.0f;
  return v3_add(p, v3_scale(ng, side * ctx->ray_epsilon));
}

/* Light sampling at a smooth surface point, MIS-weighted against BSDF
 * sampling unless the light is a delta or the strategy says otherwise. */
static cv_vec3 next_event(const cv_render_context *ctx, const cv_surface *surf, const cv_bsdf *b,
                          cv_vec3 wo, cv_sampler *rng) {
  cv_light_sample ls;
  float us = cv__sampler_next(rng), u1 = cv__sampler_next(rng), u2 = cv__sampler_next(rng);
  if (!cv__light_sample(ctx->scene, surf->p, us, u1, u2, &ls)) return v3s(0.0f);
  if (v3_dot(ls.wi, b->ng) <= 0.0f) return v3s(0.0f);
  float bsdf_pdf;
  cv_vec3 f = cv__bsdf_eval(b, wo, ls.wi, &bsdf_pdf);
  if (v3_is_zero(f)) return v3s(0.0f);
  cv_vec3 org = offset_origin(ctx, surf->p, b->ng, ls.wi);
  float tfar = isfinite(ls.distance) ? ls.distance - 2.0f * ctx->ray_epsilon : INFINITY;
  if (tfar <= 0.0f) return v3s(0.0f);
  int occluded = cv__bvh_occluded(ctx->scene->bvh, org, ls.wi, 0.0f, tfar);
  if (occluded < 0) return v3s(NAN); /* an invalid ray: the sample is rejected */
  if (occluded) return v3s(0.0f);
  float w = (ls.is_delta || ctx->settings->strategy == CV_STRATEGY_NEE_ONLY)
                ? 1.0f
                : power_heuristic(ls.pdf, bsdf_pdf);
  return v3_scale(v3_mul(f, ls.radiance), w / ls.pdf);
}

/* The features' random numbers: the colour's seed with this salt, so the
 * two streams of a sample are independent. */
#define FEATURE_STREAM 0x9E3779B97F4A7C15ull

/* A camera ray through pixel (x, y), jittered by the next two numbers. */
static cv_vec3 camera_direction(const cv_render_context *ctx, uint32_t x, uint32_t y,
                                cv_sampler *rng) {
  const cv_render_settings *settings = ctx->settings;
  float jx = cv__sampler_next(rng), jy = cv__sampler_next(rng);
  float sx = 2.0f * ((float)x + jx) / (float)settings->width - 1.0f;
  float sy = 1.0f - 2.0f * ((float)y + jy) / (float)settings->height;
  return v3_normalize(
      v3_add(ctx->cam_forward, v3_add(v3_scale(ctx->cam_right, sx), v3_scale(ctx->cam_up, sy))));
}

/* The denoiser's features of one sample: albedo, shading normal and path
 * length at the first non-delta hit (through mirrors and smooth glass),
 * the environment's clamped radiance where the ray escapes.
 *
 * They are traced along their own camera ray, with their own jitter and
 * random numbers, not along the colour path: features taken from the
 * colour's own samples are correlated with its noise (at an edge or on a
 * texture, the samples that hit the bright side raise both), and the error
 * estimator, which holds the features fixed (METHOD.md 3), then misses the
 * error that correlation hides -- measured 2-5x too low on the toy car and
 * the bunny, right with features from an independent render. One extra
 * primary ray (plus its delta bounces) per sample buys an estimate that
 * can be trusted. */
static void trace_features(const cv_render_context *ctx, uint32_t x, uint32_t y, uint32_t sample,
                           double features[CV_FEATURE_COUNT]) {
  const cv_scene *scene = ctx->scene;
  const cv_render_settings *settings = ctx->settings;
  cv_sampler rng;
  cv__sampler_init(&rng, settings->seed ^ FEATURE_STREAM, x, y, sample);
  cv_vec3 dir = camera_direction(ctx, x, y, &rng), org = ctx->cam_pos;
  cv_vec3 throughput = v3s(1.0f), albedo = v3s(0.0f), normal = v3s(0.0f);
  float depth = 0.0f, path_length = 0.0f;
  for (int d = 1; d <= settings->max_depth; d++) {
    cv_hit hit;
    int found = cv__bvh_intersect(scene->bvh, org, dir, 0.0f, INFINITY, &hit);
    if (found < 0) { /* an invalid ray: the sample is rejected */
      albedo = normal = v3s(NAN);
      break;
    }
    if (!found) {
      cv_vec3 le = scene->environment ? cv__environment_eval(scene->environment, dir) : v3s(0.0f);
      albedo = v3_mul(throughput, v3_min(le, v3s(1.0f)));
      normal = v3_neg(dir);
      depth = ctx->far_depth;
      break;
    }
    cv_surface surf;
    cv__surface_from_hit(scene, &hit, &surf);
    path_length += hit.t;
    cv_vec3 wo = v3_neg(dir);
    cv_bsdf bsdf;
    cv__bsdf_init(&bsdf, &surf, wo);
    depth = path_length;
    if (cv__bsdf_has_smooth_lobes(&bsdf) || d == settings->max_depth) {
      albedo = v3_mul(throughput, bsdf.albedo);
      normal = bsdf.frame.n;
      break;
    }
    cv_bsdf_sample bs;
    float ul = cv__sampler_next(&rng), u1 = cv__sampler_next(&rng), u2 = cv__sampler_next(&rng);
    if (!cv__bsdf_sample(&bsdf, wo, ul, u1, u2, &bs)) break;
    throughput = v3_mul(throughput, bs.weight);
    if (!v3_is_finite(throughput) || v3_is_zero(throughput)) break;
    org = offset_origin(ctx, surf.p, surf.ng, bs.wi);
    dir = bs.wi;
  }
  features[CV_FEATURE_ALBEDO + 0] = albedo.x;
  features[CV_FEATURE_ALBEDO + 1] = albedo.y;
  features[CV_FEATURE_ALBEDO + 2] = albedo.z;
  features[CV_FEATURE_NORMAL + 0] = normal.x;
  features[CV_FEATURE_NORMAL + 1] = normal.y;
  features[CV_FEATURE_NORMAL + 2] = normal.z;
  features[CV_FEATURE_DEPTH] = depth;
}

void cv__trace_sample(const cv_render_context *ctx, uint32_t x, uint32_t y, uint32_t sample,
                      double rgb[3], double features[CV_FEATURE_COUNT]) {
  const cv_scene *scene = ctx->scene;
  const cv_render_settings *settings = ctx->settings;
  cv_sampler rng;
  cv__sampler_init(&rng, settings->seed, x, y, sample);
  cv_vec3 dir = camera_direction(ctx, x, y, &rng);
  cv_vec3 org = ctx->cam_pos;

  cv_vec3 radiance = v3s(0.0f), beta = v3s(1.0f);
  int specular_bounce = 1; /* the camera ray counts as one: emitters seen directly are exact */
  float prev_pdf = 0.0f;
  cv_vec3 prev_p = org;
  const cv_light_strategy strategy = settings->strategy;

  for (int depth = 1; depth <= settings->max_depth; depth++) {
    cv_hit hit;
    int found = cv__bvh_intersect(scene->bvh, org, dir, 0.0f, INFINITY, &hit);
    if (found < 0) {
      /* A ray Embree would refuse (degenerate input or a numerical
       * accident): not traced; the non-finite value makes the moments
       * reject the whole sample and count it (converge:rejected_samples). */
      radiance = v3s(NAN);
      break;
    }
    if (!found) {
      cv_vec3 le = scene->environment ? cv__environment_eval(scene->environment, dir) : v3s(0.0f);
      if (!v3_is_zero(le)) {
        float w = 1.0f;
        if (!specular_bounce) {
          if (strategy == CV_STRATEGY_NEE_ONLY)
            w = 0.0f;
          else if (strategy == CV_STRATEGY_MIS)
            w = power_heuristic(prev_pdf, cv__light_pdf_environment(scene, dir));
        }
        radiance = v3_add(radiance, v3_scale(v3_mul(beta, le), w));
      }
      break;
    }
    cv_surface surf;
    cv__surface_from_hit(scene, &hit, &surf);

    if (!v3_is_zero(surf.emission)) {
      float w = 1.0f;
      if (!specular_bounce) {
        if (strategy == CV_STRATEGY_NEE_ONLY)
          w = 0.0f;
        else if (strategy == CV_STRATEGY_MIS)
          w = power_heuristic(
              prev_pdf, cv__light_pdf_triangle(scene, hit.mesh, hit.prim, prev_p, surf.p, surf.ng));
      }
      radiance = v3_add(radiance, v3_scale(v3_mul(beta, surf.emission), w));
    }

    cv_vec3 wo = v3_neg(dir);
    cv_bsdf bsdf;
    cv__bsdf_init(&bsdf, &surf, wo);
    int smooth = cv__bsdf_has_smooth_lobes(&bsdf);
    if (smooth && strategy != CV_STRATEGY_BSDF_ONLY)
      radiance = v3_add(radiance, v3_mul(beta, next_event(ctx, &surf, &bsdf, wo, &rng)));
    if (depth == settings->max_depth) break;

    cv_bsdf_sample bs;
    float ul = cv__sampler_next(&rng), u1 = cv__sampler_next(&rng), u2 = cv__sampler_next(&rng);
    if (!cv__bsdf_sample(&bsdf, wo, ul, u1, u2, &bs)) break;
    beta = v3_mul(beta, bs.weight);
    specular_bounce = bs.is_delta;
    prev_pdf = bs.pdf;
    prev_p = surf.p;
    if (depth >= settings->rr_start_depth) {
      float q = cv_minf(v3_max_component(beta), 0.95f);
      if (!(cv__sampler_next(&rng) < q)) break;
      beta = v3_scale(beta, 1.0f / q);
    }
    if (!v3_is_finite(beta) || v3_is_zero(beta)) break;
    org = offset_origin(ctx, surf.p, surf.ng, bs.wi);
    dir = bs.wi;
  }
  rgb[0] = radiance.x;
  rgb[1] = radiance.y;
  rgb[2] = radiance.z;
  trace_features(ctx, x, y, sample, features);
}
