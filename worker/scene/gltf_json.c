/* gltf_json.c: the glTF loader's small helpers: error and warning reports
 * naming the file, checked reads of indices, counts and numbers from the
 * JSON document, and bounded whole-file reads. */
#include "gltf_internal.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

int cv__gltf_fail(cv__gltf *g, int code, const char *fmt, ...) {
  char msg[CV_ERROR_MESSAGE_MAX];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(msg, sizeof msg, fmt, ap);
  va_end(ap);
  return cv_error_set(g->err, code, g->path, 0, "%s", msg);
}

void cv__gltf_warn(cv__gltf *g, unsigned once_bit, const char *fmt, ...) {
  if (once_bit) {
    if (g->warned & once_bit) return;
    g->warned |= once_bit;
  }
  char msg[CV_ERROR_MESSAGE_MAX];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(msg, sizeof msg, fmt, ap);
  va_end(ap);
  fprintf(stderr, "converge: %s: warning: %s\n", g->path, msg);
}

int cv__gltf_integral(json_t *v, long long *out) {
  if (json_is_integer(v)) {
    *out = json_integer_value(v);
    return 1;
  }
  if (json_is_real(v)) {
    double d = json_real_value(v);
    if (d == floor(d) && fabs(d) < 9.0e18) {
      *out = (long long)d;
      return 1;
    }
  }
  return 0;
}

int cv__gltf_get_index(cv__gltf *g, json_t *obj, const char *key, size_t limit, const char *what,
                       int64_t *out) {
  *out = -1;
  json_t *v = json_object_get(obj, key);
  if (!v) return CV_OK;
  long long i;
  if (!cv__gltf_integral(v, &i))
    return cv__gltf_fail(g, CV_EPARSE, "%s.%s is not an integer", what, key);
  if (i < 0 || (unsigned long long)i >= limit)
    return cv__gltf_fail(g, CV_EPARSE, "%s.%s = %lld is out of range (%zu available)", what, key, i,
                         limit);
  *out = i;
  return CV_OK;
}

int cv__gltf_get_uint(cv__gltf *g, json_t *obj, const char *key, uint64_t def, uint64_t max,
                      const char *what, uint64_t *out) {
  *out = def;
  json_t *v = json_object_get(obj, key);
  if (!v) return CV_OK;
  long long i;
  if (!cv__gltf_integral(v, &i))
    return cv__gltf_fail(g, CV_EPARSE, "%s.%s is not an integer", what, key);
  if (i < 0 || (unsigned long long)i > max)
    return cv__gltf_fail(g, i < 0 ? CV_EPARSE : CV_ELIMIT, "%s.%s = %lld is out of range (0..%llu)",
                         what, key, i, (unsigned long long)max);
  *out = (uint64_t)i;
  return CV_OK;
}

int cv__gltf_get_number(cv__gltf *g, json_t *obj, const char *key, double def, const char *what,
                        double *out) {
  *out = def;
  json_t *v = json_object_get(obj, key);
  if (!v) return CV_OK;
  if (!json_is_number(v) || !isfinite(json_number_value(v)))
    return cv__gltf_fail(g, CV_EPARSE, "%s.%s is not a finite number", what, key);
  *out = json_number_value(v);
  return CV_OK;
}

int cv__gltf_get_numbers(cv__gltf *g, json_t *obj, const char *key, size_t n, const char *what,
                         double *out) {
  json_t *v = json_object_get(obj, key);
  if (!v) return CV_OK;
  if (!json_is_array(v) || json_array_size(v) != n)
    return cv__gltf_fail(g, CV_EPARSE, "%s.%s is not an array of %zu numbers", what, key, n);
  for (size_t i = 0; i < n; i++) {
    json_t *x = json_array_get(v, i);
    if (!json_is_number(x) || !isfinite(json_number_value(x)))
      return cv__gltf_fail(g, CV_EPARSE, "%s.%s[%zu] is not a finite number", what, key, i);
    out[i] = json_number_value(x);
  }
  return CV_OK;
}

int cv__gltf_item(cv__gltf *g, json_t *arr, size_t i, const char *what, json_t **out) {
  *out = json_array_get(arr, i);
  if (!json_is_object(*out)) return cv__gltf_fail(g, CV_EPARSE, "%s is not an object", what);
  return CV_OK;
}

int cv__gltf_read_file(cv__gltf *g, const char *file, uint64_t max_bytes, const char *label,
                       uint8_t **out, size_t *size) {
  *out = NULL;
  *size = 0;
  char who[96] = "";
  if (label) snprintf(who, sizeof who, " (referenced by %s)", label);
  FILE *f = fopen(file, "rb");
  if (!f) return cv__gltf_fail(g, CV_EIO, "cannot open '%s'%s: %s", file, who, strerror(errno));
  struct stat st;
  if (fstat(fileno(f), &st) != 0 || !S_ISREG(st.st_mode)) {
    fclose(f);
    return cv__gltf_fail(g, CV_EIO, "'%s'%s is not a regular file", file, who);
  }
  if ((uint64_t)st.st_size > max_bytes) {
    fclose(f);
    return cv__gltf_fail(g, CV_ELIMIT, "'%s'%s has %lld bytes, over the limit of %llu", file, who,
                         (long long)st.st_size, (unsigned long long)max_bytes);
  }
  size_t n = (size_t)st.st_size;
  uint8_t *data = malloc(n ? n : 1);
  if (!data) {
    fclose(f);
    return cv__gltf_fail(g, CV_ENOMEM, "out of memory reading '%s' (%zu bytes)", file, n);
  }
  size_t got = n ? fread(data, 1, n, f) : 0;
  int read_error = ferror(f);
  fclose(f);
  if (got != n || read_error) {
    free(data);
    return cv__gltf_fail(g, CV_EIO, "cannot read '%s'%s", file, who);
  }
  *out = data;
  *size = n;
  return CV_OK;
}
