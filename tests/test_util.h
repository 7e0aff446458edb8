/* test_util.h: small helpers the C tests share: whole-file I/O, paths under
 * CV_TEST_DATA, loading scenes that must load, and the common checks on a
 * load that must fail. Every helper fails the test (exit 1, via cv_test.h)
 * instead of returning an error, so callers need no error handling. */
#ifndef CV_TEST_UTIL_H
#define CV_TEST_UTIL_H

#include "cv_error.h"
#include "cv_render.h"
#include "scene.h"

#include <stddef.h>
#include <stdint.h>

/* Writes n bytes of data to path (created or truncated); fails the test if
 * the file cannot be opened, fully written or closed. */
void cv_test_write_file(const char *path, const void *data, size_t n);

/* Reads the whole file at path; returns a new buffer (free() it) holding the
 * bytes plus a terminating NUL not counted in *n. Fails the test if the file
 * cannot be opened or read. */
unsigned char *cv_test_read_file(const char *path, size_t *n);

/* 1 if path can be opened for reading (a probe for optional inputs). */
int cv_test_file_exists(const char *path);

/* snprintf into out (size bytes) and returns it; fails the test if the
 * path does not fit. */
const char *cv_test_pathf(char *out, size_t size, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* Makes a new private directory $TMPDIR/<prefix>_XXXXXX (/tmp when TMPDIR is
 * unset or empty) and writes its path to out; fails the test if it cannot. */
void cv_test_make_tmpdir(char *out, size_t size, const char *prefix);

/* Removes dir and everything below it (rm -rf); fails the test if that
 * fails. */
void cv_test_remove_tree(const char *dir);

/* Formats "$CV_TEST_DATA/<fmt ...>" (tests/data when the variable is unset)
 * into out and returns out; fails the test if it does not fit. */
const char *cv_test_data_path(char *out, size_t size, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* "$CV_SCENES/<rel>" (the project's scenes/, set by tests/meson.build)
 * into out and returns out; fails the test, naming the path it looked for,
 * when CV_SCENES is unset or the file is not there: a scene a test needs is
 * part of the project, never a reason to skip. */
const char *cv_test_scene_path(char *out, size_t size, const char *rel);

/* Runs one loader (cv__load_obj, cv__load_gltf) on a bare scene, without
 * finalising, so tests see its own output; fails the test on error.
 * Returns a new scene. */
typedef int (*cv_test_loader)(cv_scene *s, const char *path, cv_error *err);
cv_scene *cv_test_load_raw(cv_test_loader load, const char *path);

/* cv_scene_load with opt (borrowed; NULL for defaults); fails the test with
 * the error message on error. Returns a new scene. */
cv_scene *cv_test_load_scene(const char *path, const cv_scene_options *opt);

/* Checks that an operation on `what` failed cleanly: rc is negative, err
 * carries rc and a non-empty message, rc is `code` (any negative code when
 * code is 0), the formatted error contains `names` (the file it must name;
 * NULL: no check), and err->message contains `fragment` (NULL: no check).
 * The formatted error is copied to msg (may be NULL) for further checks. */
void cv_test_expect_error(const char *what, int rc, const cv_error *err, int code,
                          const char *names, const char *fragment, char *msg, size_t msg_size);

/* A uniform double in [0, 1) from the splitmix64 sequence of *state
 * (advanced): the tests' one small, seedable, platform-independent RNG. */
double cv_test_uniform(uint64_t *state);

#endif
