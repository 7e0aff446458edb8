/* cv_error.h: the one error-reporting pattern of converge.
 *
 * Every fallible function returns int: 0 on success, a negative CV_E* code on
 * failure. Functions that parse input (scene files, job JSON, protocol frames)
 * also fill an optional cv_error with where the input went wrong and why, so
 * the message can reach the user unchanged (CLI stderr, HTTP 400 body). */
#ifndef CV_ERROR_H
#define CV_ERROR_H

#include <stddef.h>

enum {
  CV_OK = 0,
  CV_ENOMEM = -1,       /* allocation failed */
  CV_EINVAL = -2,       /* argument or option out of range */
  CV_EIO = -3,          /* a file could not be opened, read or written */
  CV_EPARSE = -4,       /* input is malformed */
  CV_ELIMIT = -5,       /* input exceeds a hard limit (size, count) */
  CV_EUNSUPPORTED = -6, /* well-formed input using something we do not handle */
  CV_ENOTFOUND = -7,    /* a named thing does not exist */
  CV_EINTERNAL = -8,    /* a library we call failed unexpectedly */
  CV_ECRASHED = -9,     /* a process doing the work died (the renderer crashed on the input) */
};

#define CV_ERROR_MESSAGE_MAX 512

/* Where and why an operation failed. line/column are 1-based, 0 = unknown;
 * offset is a byte offset, -1 = unknown. */
typedef struct cv_error {
  int code;
  char source[256]; /* file name or other input label, "" if none */
  int line;
  int column;
  long offset;
  char message[CV_ERROR_MESSAGE_MAX];
} cv_error;

/* Static, human-readable name of a CV_E* code (never NULL). */
const char *cv_strerror(int code);

/* Resets err to "no error"; NULL is allowed. */
void cv_error_clear(cv_error *err);

/* Fills err (if not NULL and still clear: a zeroed cv_error is clear) and
 * returns code; the first, innermost error is kept, so callers can write
 * `return cv_error_set(err, CV_EPARSE, path, line, "bad vertex %d", i);`.
 * source may be NULL. */
int cv_error_set(cv_error *err, int code, const char *source, int line, const char *fmt, ...)
    __attribute__((format(printf, 5, 6)));

/* Formats err as one line "source:line: message" into buf (always
 * NUL-terminated) and returns buf. */
const char *cv_error_format(const cv_error *err, char *buf, size_t size);

#endif
