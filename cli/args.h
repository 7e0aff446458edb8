/* args.h: strict parsers for option values, shared by the `converge`
 * subcommands. Each parses the whole string or fails; on failure it prints
 * one line "CMD: NAME must be ..., got 'TEXT'" to stderr and returns -1, so
 * callers only map that to exit code 2 (bad usage). */
#ifndef CV_ARGS_H
#define CV_ARGS_H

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

/* "NAME=VALUE" with a finite number: NAME into name (size bytes), the
 * value into *value. flag names the option in messages ("--param"). */
int cv__parse_name_value(const char *cmd, const char *flag, const char *text, char *name,
                         size_t size, double *value);

#endif
