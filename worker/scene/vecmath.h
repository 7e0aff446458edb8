/* vecmath.h: small 3-vector and frame helpers for the renderer (header-only,
 * all static inline so the integrator's hot loop has no calls). */
#ifndef CV_VECMATH_H
#define CV_VECMATH_H

#include <math.h>

#define CV_PI 3.14159265358979323846f
#define CV_INV_PI 0.31830988618379067154f

/* fminf/fmaxf honour NaN rules that cost a libm call per use; these are
 * plain compares (a NaN argument yields b). */
static inline float cv_minf(float a, float b) { return a < b ? a : b; }
static inline float cv_maxf(float a, float b) { return a > b ? a : b; }
static inline float cv_clampf(float x, float lo, float hi) { return cv_minf(cv_maxf(x, lo), hi); }

typedef struct cv_vec3 {
  float x, y, z;
} cv_vec3;

static inline cv_vec3 v3(float x, float y, float z) { return (cv_vec3){x, y, z}; }
static inline cv_vec3 v3s(float s) { return (cv_vec3){s, s, s}; }
static inline cv_vec3 v3_add(cv_vec3 a, cv_vec3 b) { return v3(a.x + b.x, a.y + b.y, a.z + b.z); }
static inline cv_vec3 v3_sub(cv_vec3 a, cv_vec3 b) { return v3(a.x - b.x, a.y - b.y, a.z - b.z); }
static inline cv_vec3 v3_mul(cv_vec3 a, cv_vec3 b) { return v3(a.x * b.x, a.y * b.y, a.z * b.z); }
static inline cv_vec3 v3_scale(cv_vec3 a, float s) { return v3(a.x * s, a.y * s, a.z * s); }
static inline cv_vec3 v3_neg(cv_vec3 a) { return v3(-a.x, -a.y, -a.z); }
static inline float v3_dot(cv_vec3 a, cv_vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static inline cv_vec3 v3_cross(cv_vec3 a, cv_vec3 b) {
  return v3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
static inline float v3_length(cv_vec3 a) { return sqrtf(v3_dot(a, a)); }
static inline cv_vec3 v3_normalize(cv_vec3 a) {
  float len = v3_length(a);
  return len > 0.0f ? v3_scale(a, 1.0f / len) : v3(0.0f, 0.0f, 1.0f);
}
static inline cv_vec3 v3_lerp(cv_vec3 a, cv_vec3 b, float t) {
  return v3_add(v3_scale(a, 1.0f - t), v3_scale(b, t));
}
static inline cv_vec3 v3_min(cv_vec3 a, cv_vec3 b) {
  return v3(cv_minf(a.x, b.x), cv_minf(a.y, b.y), cv_minf(a.z, b.z));
}
static inline cv_vec3 v3_max(cv_vec3 a, cv_vec3 b) {
  return v3(cv_maxf(a.x, b.x), cv_maxf(a.y, b.y), cv_maxf(a.z, b.z));
}
static inline float v3_max_component(cv_vec3 a) { return cv_maxf(a.x, cv_maxf(a.y, a.z)); }
static inline float v3_luminance(cv_vec3 a) {
  return 0.2126f * a.x + 0.7152f * a.y + 0.0722f * a.z;
}
static inline int v3_is_zero(cv_vec3 a) { return a.x == 0.0f && a.y == 0.0f && a.z == 0.0f; }
static inline int v3_is_finite(cv_vec3 a) {
  return isfinite(a.x) && isfinite(a.y) && isfinite(a.z);
}

/* An orthonormal frame around n (Duff et al. 2017, branchless). */
typedef struct cv_frame {
  cv_vec3 t, b, n;
} cv_frame;

static inline cv_frame frame_from_normal(cv_vec3 n) {
  float sign = copysignf(1.0f, n.z);
  float a = -1.0f / (sign + n.z);
  float b = n.x * n.y * a;
  cv_frame f;
  f.t = v3(1.0f + sign * n.x * n.x * a, sign * b, -sign * n.x);
  f.b = v3(b, sign + n.y * n.y * a, -n.y);
  f.n = n;
  return f;
}
static inline cv_vec3 frame_to_local(const cv_frame *f, cv_vec3 v) {
  return v3(v3_dot(v, f->t), v3_dot(v, f->b), v3_dot(v, f->n));
}
static inline cv_vec3 frame_to_world(const cv_frame *f, cv_vec3 v) {
  return v3_add(v3_add(v3_scale(f->t, v.x), v3_scale(f->b, v.y)), v3_scale(f->n, v.z));
}

#endif
