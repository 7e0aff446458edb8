/* error.c: error codes and the cv_error report (see cv_error.h). */
#include "cv_error.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

const char *cv_strerror(int code) {
  switch (code) {
    case CV_OK:
      return "success";
    case CV_ENOMEM:
      return "out of memory";
    case CV_EINVAL:
      return "invalid argument";
    case CV_EIO:
      return "input/output error";
    case CV_EPARSE:
      return "malformed input";
    case CV_ELIMIT:
      return "limit exceeded";
    case CV_EUNSUPPORTED:
      return "unsupported";
    case CV_ENOTFOUND:
      return "not found";
    case CV_EINTERNAL:
      return "internal error";
    case CV_ECRASHED:
      return "the process doing it crashed";
    default:
      return "unknown error";
  }
}

void cv_error_clear(cv_error *err) {
  if (!err) return;
  memset(err, 0, sizeof *err);
  err->offset = -1;
}

int cv_error_set(cv_error *err, int code, const char *source, int line, const char *fmt, ...) {
  if (!err) return code;
  /* Keep the first error: the innermost failure is the one that explains. */
  if (err->code != CV_OK) return code;
  err->code = code;
  snprintf(err->source, sizeof err->source, "%s", source ? source : "");
  err->line = line;
  err->column = 0;
  err->offset = -1;
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(err->message, sizeof err->message, fmt, ap);
  va_end(ap);
  return code;
}

const char *cv_error_format(const cv_error *err, char *buf, size_t size) {
  if (size == 0) return buf;
  if (!err || err->code == CV_OK) {
    snprintf(buf, size, "no error");
  } else if (err->source[0] && err->line > 0) {
    snprintf(buf, size, "%s:%d: %s", err->source, err->line, err->message);
  } else if (err->source[0]) {
    snprintf(buf, size, "%s: %s", err->source, err->message);
  } else {
    snprintf(buf, size, "%s", err->message[0] ? err->message : cv_strerror(err->code));
  }
  return buf;
}
