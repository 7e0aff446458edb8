/* args.h: strict parsers for option values, shared by the `converge`
 * subcommands. Each parses the whole string or fails; on failure it prints
 * one line "CMD: NAME must be ..., got 'TEXT'" to stderr and returns -1, so
 * callers only map that to exit code 2 (bad usage). */
#ifndef CV_ARGS_H
#define CV_ARGS_H

#include "cv_error.h"

#include <stddef.h>

/* An integer in [lo, hi]. cmd is the message prefix ("converge render"),
 * name the option ("--spp"); both borrowed. */
int cv__parse_int(const char *cmd, const char *name, const char *text, long long lo, long long hi,
                  long long *out);

/* A finite number (strtod syntax). */
int cv__parse_double(const char *cmd, const char *name, const char *text, double *out);

/* "X,Y,Z" of finite numbers, or a single value copied to all three when
 * allow_scalar. */
int cv__parse_vec3(const char *cmd, const char *name, const char *text, int allow_scalar,
                   float v[3]);

#define CV__MAX_PARAMS 32
#define CV__MAX_PARAM_NAME 64

/* A command's --param NAME=VALUE options, in the order given. */
typedef struct cv__param_list {
  int count;
  struct {
    char name[CV__MAX_PARAM_NAME];
    double value;
  } items[CV__MAX_PARAMS];
} cv__param_list;

/* Adds the text of one --param option ("NAME=VALUE", a finite number).
 * Returns 0 or -1 (message printed: bad syntax, name too long, too many). */
int cv__param_list_add(const char *cmd, cv__param_list *list, const char *text);

/* Sets every parameter through set(obj, name, value, err), in order; for
 * the first one refused prints "CMD: --param NAME=VALUE: why" and returns
 * -1. Returns 0 when all were taken. */
int cv__param_list_apply(const char *cmd, const cv__param_list *list,
                         int (*set)(void *obj, const char *name, double value, cv_error *err),
                         void *obj);

#endif
