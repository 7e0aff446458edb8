/* args.c: strict option-value parsers for the `converge` subcommands: a
 * value is accepted only if all of it parses and it is in range, so typos
 * ("--spp 1O", "--fov 40deg") are errors instead of silently truncated. */
#include "args.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int cv__parse_int(const char *cmd, const char *name, const char *text, long long lo, long long hi,
                  long long *out) {
  char *end;
  errno = 0;
  long long v = strtoll(text, &end, 10);
  if (errno || end == text || *end != '\0' || v < lo || v > hi) {
    fprintf(stderr, "%s: %s must be an integer in [%lld, %lld], got '%s'\n", cmd, name, lo, hi,
            text);
    return -1;
  }
  *out = v;
  return 0;
}

int cv__parse_double(const char *cmd, const char *name, const char *text, double *out) {
  char *end;
  errno = 0;
  double v = strtod(text, &end);
  /* ERANGE also flags underflow to a denormal; only overflow is an error. */
  if (end == text || *end != '\0' || !isfinite(v) || (errno == ERANGE && fabs(v) > 1.0)) {
    fprintf(stderr, "%s: %s must be a finite number, got '%s'\n", cmd, name, text);
    return -1;
  }
  *out = v;
  return 0;
}

int cv__parse_vec3(const char *cmd, const char *name, const char *text, int allow_scalar,
                   float v[3]) {
  double d[3];
  char *end;
  const char *p = text;
  int n = 0;
  for (; n < 3; n++) {
    errno = 0;
    d[n] = strtod(p, &end);
    if (errno || end == p || !isfinite(d[n])) break;
    p = end;
    if (*p == ',')
      p++;
    else if (*p == '\0') {
      n++;
      break;
    } else
      break;
  }
  if (*p == '\0' && n == 3) {
    for (int i = 0; i < 3; i++) v[i] = (float)d[i];
    return 0;
  }
  if (*p == '\0' && n == 1 && allow_scalar) {
    v[0] = v[1] = v[2] = (float)d[0];
    return 0;
  }
  fprintf(stderr, "%s: %s must be three finite numbers X,Y,Z, got '%s'\n", cmd, name, text);
  return -1;
}

int cv__param_list_add(const char *cmd, cv__param_list *list, const char *text) {
  if (list->count >= CV__MAX_PARAMS) {
    fprintf(stderr, "%s: at most %d --param options\n", cmd, CV__MAX_PARAMS);
    return -1;
  }
  const char *eq = strchr(text, '=');
  if (!eq || eq == text) {
    fprintf(stderr, "%s: --param must be NAME=VALUE, got '%s'\n", cmd, text);
    return -1;
  }
  size_t len = (size_t)(eq - text);
  char *name = list->items[list->count].name;
  if (len >= CV__MAX_PARAM_NAME) {
    fprintf(stderr, "%s: --param name '%.*s' is too long (max %d characters)\n", cmd, (int)len,
            text, CV__MAX_PARAM_NAME - 1);
    return -1;
  }
  memcpy(name, text, len);
  name[len] = '\0';
  char label[CV__MAX_PARAM_NAME + 16];
  snprintf(label, sizeof label, "--param %s", name);
  if (cv__parse_double(cmd, label, eq + 1, &list->items[list->count].value)) return -1;
  list->count++;
  return 0;
}

int cv__param_list_apply(const char *cmd, const cv__param_list *list,
                         int (*set)(void *obj, const char *name, double value, cv_error *err),
                         void *obj) {
  for (int i = 0; i < list->count; i++) {
    cv_error err = {0};
    if (set(obj, list->items[i].name, list->items[i].value, &err)) {
      char buf[CV_ERROR_MESSAGE_MAX + 300];
      fprintf(stderr, "%s: --param %s=%g: %s\n", cmd, list->items[i].name, list->items[i].value,
              cv_error_format(&err, buf, sizeof buf));
      return -1;
    }
  }
  return 0;
}
