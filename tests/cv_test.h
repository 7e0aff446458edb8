/* cv_test.h: assertions for converge's C tests. A failed assertion prints
 * where and why and exits 1; CV_SKIP exits 77, which meson reports as a skip. */
#ifndef CV_TEST_H
#define CV_TEST_H

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#define CV_FAIL(...)                                \
  do {                                              \
    fprintf(stderr, "%s:%d: ", __FILE__, __LINE__); \
    fprintf(stderr, __VA_ARGS__);                   \
    fputc('\n', stderr);                            \
    exit(1);                                        \
  } while (0)

#define ASSERT_TRUE(cond)                                \
  do {                                                   \
    if (!(cond)) CV_FAIL("assertion failed: %s", #cond); \
  } while (0)

#define ASSERT_EQ(a, b)                                                     \
  do {                                                                      \
    long long a_ = (long long)(a), b_ = (long long)(b);                     \
    if (a_ != b_) CV_FAIL("%s == %s failed: %lld != %lld", #a, #b, a_, b_); \
  } while (0)

#define ASSERT_OK(expr)                                  \
  do {                                                   \
    int rc_ = (expr);                                    \
    if (rc_ != 0) CV_FAIL("%s returned %d", #expr, rc_); \
  } while (0)

/* |a - b| <= tol */
#define ASSERT_NEAR(a, b, tol)                                                   \
  do {                                                                           \
    double a_ = (double)(a), b_ = (double)(b), t_ = (double)(tol);               \
    if (!(fabs(a_ - b_) <= t_))                                                  \
      CV_FAIL("%s ~= %s failed: %.17g vs %.17g (tol %.3g)", #a, #b, a_, b_, t_); \
  } while (0)

#define CV_SKIP(...)              \
  do {                            \
    fprintf(stderr, "SKIP: ");    \
    fprintf(stderr, __VA_ARGS__); \
    fputc('\n', stderr);          \
    exit(77);                     \
  } while (0)

#endif
