/* scene_ecs.c: Embree's .ecs sidecar for OBJ scenes (camera and point
 * lights for the tutorial scenes). */
#include "obj_internal.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define ECS_MAX_BYTES (1u << 20)

/* --- .ecs sidecar -------------------------------------------------------- */

/* Embree reads a .ecs file as more command-line words, so options and their
 * arguments may span lines. Tokens are copied out; the buffer is untouched. */
typedef struct ecs_reader {
  const char *p;
  int line;     /* line of the read position */
  int tok_line; /* line of the last token */
  char tok[128];
} ecs_reader;

static int ecs_space(char c) { return cv__obj_is_space(c) || c == '\n' || c == '\r'; }

/* The next token in r->tok, or NULL at the end. */
static const char *ecs_token(ecs_reader *r) {
  for (;;) {
    while (ecs_space(*r->p)) {
      if (*r->p == '\n') r->line++;
      r->p++;
    }
    if (*r->p != '#') break;
    while (*r->p && *r->p != '\n') r->p++;
  }
  if (!*r->p) return NULL;
  const char *s = r->p;
  while (*r->p && !ecs_space(*r->p)) r->p++;
  size_t n = (size_t)(r->p - s);
  if (n >= sizeof r->tok) n = sizeof r->tok - 1; /* too long to be a number or option */
  memcpy(r->tok, s, n);
  r->tok[n] = 0;
  r->tok_line = r->line;
  return r->tok;
}

static int ecs_numbers(ecs_reader *r, const char *path, const char *opt, int n, float *out,
                       cv_error *err) {
  int line = r->tok_line;
  for (int i = 0; i < n; i++) {
    const char *tok = ecs_token(r);
    if (!tok)
      return cv_error_set(err, CV_EPARSE, path, line, "%s needs %d numbers, got %d", opt, n, i);
    int rc = cv__obj_parse_float(tok, &out[i], path, r->tok_line, opt, err);
    if (rc) return rc;
  }
  return 0;
}

/* Reads path.ecs beside the OBJ, if there is one (Embree tutorial options). */
int cv__ecs_load(cv_scene *s, const char *obj_path, cv_error *err) {
  size_t n = strlen(obj_path);
  const char *slash = strrchr(obj_path, '/');
  const char *dot = strrchr(obj_path, '.');
  size_t stem = dot && (!slash || dot > slash) ? (size_t)(dot - obj_path) : n;
  char *path = malloc(stem + 5);
  if (!path) return cv_error_set(err, CV_ENOMEM, obj_path, 0, "out of memory");
  memcpy(path, obj_path, stem);
  memcpy(path + stem, ".ecs", 5);
  int crc = cv__scene_path_confined(s, NULL, path, path, 0, "the Embree side file", err);
  if (crc) {
    free(path);
    return crc;
  }
  FILE *f = fopen(path, "rb");
  if (!f) {
    int e = errno;
    int rc = e == ENOENT || e == ENOTDIR
                 ? 0
                 : cv_error_set(err, CV_EIO, path, 0, "cannot open: %s", strerror(e));
    free(path);
    return rc;
  }
  char *buf = malloc(ECS_MAX_BYTES + 1);
  size_t got = buf ? fread(buf, 1, ECS_MAX_BYTES + 1, f) : 0;
  int read_error = ferror(f);
  fclose(f);
  int rc = 0;
  if (!buf)
    rc = cv_error_set(err, CV_ENOMEM, path, 0, "out of memory");
  else if (read_error)
    rc = cv_error_set(err, CV_EIO, path, 0, "read error");
  else if (got > ECS_MAX_BYTES)
    rc = cv_error_set(err, CV_ELIMIT, path, 0, "larger than %u bytes", ECS_MAX_BYTES);
  else if (memchr(buf, 0, got))
    rc = cv_error_set(err, CV_EPARSE, path, 0, "NUL byte in the file: not a text file");
  if (rc) {
    free(buf);
    free(path);
    return rc;
  }
  buf[got] = 0;
  ecs_reader r = {.p = buf, .line = 1};
  /* Embree's default camera, for options the file leaves out. */
  float vp[3] = {0.0001f, 0.0001f, -3.0f}, vi[3] = {0, 0, 0}, vu[3] = {0, 1, 0}, fov = 90.0f;
  int has_camera = 0, camera_line = 0;
  const char *tok;
  char opt[sizeof r.tok];
  while (!rc && (tok = ecs_token(&r))) {
    int line = r.tok_line;
    memcpy(opt, tok, sizeof opt);
    if (!strcmp(opt, "-vp") || !strcmp(opt, "-vi") || !strcmp(opt, "-vu")) {
      float *dst = opt[2] == 'p' ? vp : opt[2] == 'i' ? vi : vu;
      rc = ecs_numbers(&r, path, opt, 3, dst, err);
      has_camera = 1;
      camera_line = line;
    } else if (!strcmp(opt, "-fov")) {
      rc = ecs_numbers(&r, path, opt, 1, &fov, err);
      if (!rc && !(fov > 0.0f && fov < 180.0f))
        rc = cv_error_set(err, CV_EPARSE, path, line, "-fov %g is not in (0, 180) degrees", fov);
      has_camera = 1;
      camera_line = line;
    } else if (!strcmp(opt, "-pointlight")) {
      float v[6];
      rc = ecs_numbers(&r, path, opt, 6, v, err);
      if (!rc && (v[3] < 0 || v[4] < 0 || v[5] < 0))
        rc = cv_error_set(err, CV_EPARSE, path, line, "-pointlight intensity is negative");
      if (!rc) {
        cv_punctual_light light;
        memset(&light, 0, sizeof light);
        light.type = CV_LIGHT_POINT;
        light.position = v3(v[0], v[1], v[2]);
        light.direction = v3(0, -1, 0);
        light.intensity = v3(v[3], v[4], v[5]);
        light.cos_inner = light.cos_outer = -1.0f;
        int64_t li = cv__scene_add_light(s, &light);
        if (li < 0) rc = cv_error_set(err, (int)li, path, line, "cannot add the point light");
      }
    } else if (!strcmp(opt, "-i")) {
      ecs_token(&r); /* the model file: we are loading it already */
    } else if (opt[0] == '-') {
      /* Unknown option: skip its numeric arguments. */
      for (;;) {
        ecs_reader peek = r;
        const char *arg = ecs_token(&peek);
        if (!arg || !cv__obj_is_number(arg)) break;
        r = peek;
      }
    }
  }
  if (!rc && has_camera) {
    cv_vec3 fwd = v3_sub(v3(vi[0], vi[1], vi[2]), v3(vp[0], vp[1], vp[2]));
    if (v3_is_zero(fwd) || v3_is_zero(v3(vu[0], vu[1], vu[2])))
      rc =
          cv_error_set(err, CV_EPARSE, path, camera_line, "camera: -vp equals -vi, or -vu is zero");
    else {
      memcpy(s->camera.position, vp, sizeof vp);
      s->camera.forward[0] = fwd.x;
      s->camera.forward[1] = fwd.y;
      s->camera.forward[2] = fwd.z;
      memcpy(s->camera.up, vu, sizeof vu);
      s->camera.vfov_degrees = fov;
      s->has_camera = 1;
    }
  }
  free(buf);
  free(path);
  return rc;
}
