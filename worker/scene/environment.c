/* environment.c: constant, sky and equirectangular environment lights. */
#include "environment.h"

#include "cv_image.h"

#include <stdlib.h>
#include <string.h>
#include <strings.h>

void cv__environment_free(cv_environment *env) {
  if (!env) return;
  free(env->rgb);
  free(env->row_cdf);
  free(env->col_cdf);
  free(env);
}

/* Direction <-> equirectangular coordinates, u across (phi), v down (theta). */
static void dir_to_uv(cv_vec3 d, float *u, float *v) {
  float phi = atan2f(d.x, -d.z);
  float cos_theta = cv_minf(cv_maxf(d.y, -1.0f), 1.0f);
  *u = 0.5f + phi * (0.5f * CV_INV_PI);
  *v = acosf(cos_theta) * CV_INV_PI;
}

static cv_vec3 uv_to_dir(float u, float v, float *sin_theta) {
  float theta = v * CV_PI, phi = (u - 0.5f) * 2.0f * CV_PI;
  float st = sinf(theta);
  *sin_theta = st;
  return v3(st * sinf(phi), cosf(theta), -st * cosf(phi));
}

/* Builds normalised CDFs over n weights; returns the total weight. */
static double build_cdf(const double *weights, int n, float *cdf) {
  double total = 0.0;
  cdf[0] = 0.0f;
  for (int i = 0; i < n; i++) {
    total += weights[i];
    cdf[i + 1] = (float)total;
  }
  for (int i = 1; i <= n; i++) cdf[i] = total > 0.0 ? (float)(cdf[i] / total) : (float)i / n;
  cdf[n] = 1.0f;
  return total;
}

int cv__environment_from_image(int width, int height, float *rgb, cv_environment **out) {
  *out = NULL;
  if (width <= 0 || height <= 0) {
    free(rgb);
    return CV_EINVAL;
  }
  cv_environment *env = calloc(1, sizeof *env);
  double *weights = calloc((size_t)width, sizeof(double));
  double *row_weights = calloc((size_t)height, sizeof(double));
  if (env) {
    env->width = width;
    env->height = height;
    env->rgb = rgb;
    env->row_cdf = malloc(sizeof(float) * (size_t)(height + 1));
    env->col_cdf = malloc(sizeof(float) * (size_t)height * (size_t)(width + 1));
  }
  if (!env || !weights || !row_weights || !env->row_cdf || !env->col_cdf) {
    free(weights);
    free(row_weights);
    if (env)
      cv__environment_free(env);
    else
      free(rgb);
    return CV_ENOMEM;
  }
  double weighted_sum = 0.0, solid_angle = 0.0;
  for (int y = 0; y < height; y++) {
    float sin_theta = sinf(CV_PI * ((float)y + 0.5f) / (float)height);
    for (int x = 0; x < width; x++) {
      const float *p = &rgb[3 * ((size_t)y * width + x)];
      double lum = v3_luminance(v3(p[0], p[1], p[2]));
      if (!(lum > 0.0)) lum = 0.0;
      weights[x] = lum * sin_theta;
    }
    row_weights[y] = build_cdf(weights, width, &env->col_cdf[(size_t)y * (width + 1)]);
    weighted_sum += row_weights[y];
    solid_angle += sin_theta * width;
  }
  build_cdf(row_weights, height, env->row_cdf);
  env->average_luminance = solid_angle > 0.0 ? weighted_sum / solid_angle : 0.0;
  free(weights);
  free(row_weights);
  *out = env;
  return CV_OK;
}

/* Index i with cdf[i] <= u < cdf[i+1] (cdf has n+1 entries). */
static int search_cdf(const float *cdf, int n, float u) {
  int lo = 0, hi = n - 1;
  while (lo < hi) {
    int mid = (lo + hi + 1) / 2;
    if (cdf[mid] <= u)
      lo = mid;
    else
      hi = mid - 1;
  }
  return lo;
}

static cv_vec3 texel(const cv_environment *env, int x, int y) {
  const float *p = &env->rgb[3 * ((size_t)y * env->width + x)];
  return v3(p[0], p[1], p[2]);
}

cv_vec3 cv__environment_eval(const cv_environment *env, cv_vec3 dir) {
  float u, v;
  dir_to_uv(dir, &u, &v);
  int x = (int)(u * env->width), y = (int)(v * env->height);
  x = x < 0 ? 0 : (x >= env->width ? env->width - 1 : x);
  y = y < 0 ? 0 : (y >= env->height ? env->height - 1 : y);
  return texel(env, x, y);
}

/* Probability density in (u, v) of the piecewise-constant distribution. */
static float uv_pdf(const cv_environment *env, int x, int y) {
  float row_p = env->row_cdf[y + 1] - env->row_cdf[y];
  const float *cc = &env->col_cdf[(size_t)y * (env->width + 1)];
  float col_p = cc[x + 1] - cc[x];
  return row_p * col_p * (float)env->width * (float)env->height;
}

cv_vec3 cv__environment_sample(const cv_environment *env, float u1, float u2, cv_vec3 *dir,
                               float *pdf) {
  int y = search_cdf(env->row_cdf, env->height, u2);
  const float *cc = &env->col_cdf[(size_t)y * (env->width + 1)];
  int x = search_cdf(cc, env->width, u1);
  /* Continuous position inside the chosen texel. */
  float row_w = env->row_cdf[y + 1] - env->row_cdf[y];
  float col_w = cc[x + 1] - cc[x];
  float fy = row_w > 0.0f ? (u2 - env->row_cdf[y]) / row_w : 0.5f;
  float fx = col_w > 0.0f ? (u1 - cc[x]) / col_w : 0.5f;
  fx = cv_minf(cv_maxf(fx, 0.0f), 0.99999f);
  fy = cv_minf(cv_maxf(fy, 0.0f), 0.99999f);
  float u = ((float)x + fx) / env->width, v = ((float)y + fy) / env->height;
  float sin_theta;
  *dir = uv_to_dir(u, v, &sin_theta);
  float p = uv_pdf(env, x, y);
  *pdf = (sin_theta > 1e-7f && p > 0.0f) ? p / (2.0f * CV_PI * CV_PI * sin_theta) : 0.0f;
  return texel(env, x, y);
}

float cv__environment_pdf(const cv_environment *env, cv_vec3 dir) {
  float u, v;
  dir_to_uv(dir, &u, &v);
  int x = (int)(u * env->width), y = (int)(v * env->height);
  x = x < 0 ? 0 : (x >= env->width ? env->width - 1 : x);
  y = y < 0 ? 0 : (y >= env->height ? env->height - 1 : y);
  float sin_theta = sqrtf(cv_maxf(0.0f, 1.0f - dir.y * dir.y));
  if (sin_theta <= 1e-7f) return 0.0f;
  return uv_pdf(env, x, y) / (2.0f * CV_PI * CV_PI * sin_theta);
}

/* The default sky: a bright, slightly blue zenith fading to a white horizon,
 * over a neutral grey ground, about 1 in radiance; smooth, so it lights
 * every shared scene without hot spots. */
static float *make_default_sky(int width, int height) {
  float *rgb = malloc(sizeof(float) * 3 * (size_t)width * height);
  if (!rgb) return NULL;
  const cv_vec3 zenith = v3(0.45f, 0.65f, 1.0f), horizon = v3(1.0f, 1.0f, 1.0f),
                ground = v3(0.35f, 0.33f, 0.31f);
  for (int y = 0; y < height; y++) {
    float elevation = 1.0f - 2.0f * ((float)y + 0.5f) / (float)height; /* cos(theta) */
    cv_vec3 c = elevation >= 0.0f ? v3_lerp(horizon, zenith, sqrtf(elevation))
                                  : v3_lerp(horizon, ground, cv_minf(1.0f, -elevation * 8.0f));
    for (int x = 0; x < width; x++) memcpy(&rgb[3 * ((size_t)y * width + x)], &c, sizeof c);
  }
  return rgb;
}

/* Does the scene light itself? Punctual lights do; emissive surfaces do when
 * they emit at least 1% of what the default sky (radiance ~1) would pour
 * onto the scene's bounding sphere: a model whose emissive texture only
 * marks small details (ToyCar's lamps) still gets the sky. */
static int scene_lights_itself(const cv_scene *s) {
  if (s->num_lights > 0) return 1;
  double emitted = 0.0;
  for (uint32_t i = 0; i < s->num_meshes; i++) {
    const cv_mesh *mesh = &s->meshes[i];
    const cv_material *m = &s->materials[mesh->material];
    if (v3_is_zero(m->emission)) continue;
    cv_vec3 e = m->emission;
    if (m->emission_tex.texture >= 0) {
      const float *avg = s->textures[m->emission_tex.texture].average;
      e = v3_mul(e, v3(avg[0], avg[1], avg[2]));
    }
    double area = 0.0;
    for (uint32_t k = 0; k < mesh->num_triangles; k++) {
      const uint32_t *idx = &mesh->indices[3 * (size_t)k];
      const float *a = &mesh->positions[3 * (size_t)idx[0]],
                  *b = &mesh->positions[3 * (size_t)idx[1]],
                  *c = &mesh->positions[3 * (size_t)idx[2]];
      cv_vec3 n = v3_cross(v3(b[0] - a[0], b[1] - a[1], b[2] - a[2]),
                           v3(c[0] - a[0], c[1] - a[1], c[2] - a[2]));
      area += 0.5 * v3_length(n);
    }
    emitted += 2.0 * CV_PI * v3_luminance(e) * area;
  }
  double r = 0.5 * v3_length(v3_sub(s->bounds_max, s->bounds_min));
  double sky = CV_PI * 4.0 * CV_PI * r * r;
  return emitted > 0.01 * sky;
}

static int has_suffix(const char *s, const char *suffix) {
  size_t n = strlen(s), k = strlen(suffix);
  return n >= k && strcasecmp(s + n - k, suffix) == 0;
}

/* Loads an equirectangular map file as linear RGB. */
static int load_map(const char *path, int *w, int *h, float **rgb, cv_error *err) {
  if (has_suffix(path, ".hdr")) return cv_hdr_read(path, w, h, rgb, err);
  if (!has_suffix(path, ".exr"))
    return cv_error_set(err, CV_EUNSUPPORTED, path, 0,
                        "environment maps must be .hdr or .exr files");
  cv_image img;
  int rc = cv_exr_read(path, &img, err);
  if (rc) return rc;
  const float *r = cv_image_channel_data(&img, "R"), *g = cv_image_channel_data(&img, "G"),
              *b = cv_image_channel_data(&img, "B");
  if (!r || !g || !b) {
    cv_image_free(&img);
    return cv_error_set(err, CV_EPARSE, path, 0, "environment map has no R, G, B channels");
  }
  size_t n = (size_t)img.width * img.height;
  *rgb = malloc(sizeof(float) * 3 * n);
  if (!*rgb) {
    cv_image_free(&img);
    return cv_error_set(err, CV_ENOMEM, path, 0, "out of memory");
  }
  for (size_t i = 0; i < n; i++) {
    (*rgb)[3 * i] = r[i];
    (*rgb)[3 * i + 1] = g[i];
    (*rgb)[3 * i + 2] = b[i];
  }
  *w = img.width;
  *h = img.height;
  cv_image_free(&img);
  return CV_OK;
}

int cv__environment_setup(cv_scene *s, const cv_scene_options *opt, cv_error *err) {
  cv_environment_kind kind = opt->environment;
  if (kind == CV_ENV_AUTO) {
    if (s->environment) return CV_OK;
    kind = scene_lights_itself(s) ? CV_ENV_NONE : CV_ENV_SKY;
  }
  cv__environment_free(s->environment);
  s->environment = NULL;
  cv_vec3 scale = v3(opt->env_color[0], opt->env_color[1], opt->env_color[2]);
  if (!v3_is_finite(scale) || scale.x < 0 || scale.y < 0 || scale.z < 0)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "environment colour must be finite and >= 0");
  int w = 1, h = 1;
  float *rgb = NULL;
  switch (kind) {
    case CV_ENV_NONE:
      return CV_OK;
    case CV_ENV_CONSTANT:
      rgb = malloc(3 * sizeof(float));
      if (rgb) memcpy(rgb, &scale, sizeof scale);
      break;
    case CV_ENV_SKY:
      w = 64;
      h = 32;
      rgb = make_default_sky(w, h);
      break;
    case CV_ENV_MAP: {
      if (!opt->env_path) return cv_error_set(err, CV_EINVAL, NULL, 0, "no environment map given");
      int rc = load_map(opt->env_path, &w, &h, &rgb, err);
      if (rc) return rc;
      for (size_t i = 0; i < (size_t)w * h; i++) {
        rgb[3 * i] *= scale.x;
        rgb[3 * i + 1] *= scale.y;
        rgb[3 * i + 2] *= scale.z;
        for (int c = 0; c < 3; c++)
          if (!(rgb[3 * i + c] >= 0.0f) || !isfinite(rgb[3 * i + c])) rgb[3 * i + c] = 0.0f;
      }
      break;
    }
    default:
      return cv_error_set(err, CV_EINVAL, NULL, 0, "unknown environment kind %d", kind);
  }
  if (!rgb) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  if (cv__environment_from_image(w, h, rgb, &s->environment))
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  return CV_OK;
}
