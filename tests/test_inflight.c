/* test_inflight.c: how many units the worker holds (worker/inflight.h): 2
 * before any measurement and for units of a second or more, about a second
 * of work plus the unit rendering for short units, at most
 * CV__INFLIGHT_MAX; the estimate follows a change of job within a few units;
 * timings that say nothing of speed are ignored; no division by zero (traps
 * on, where glibc can turn them on). */
#include "cv_test.h"
#include "inflight.h"

#include <fenv.h>
#include <math.h>

#define SAMPLES 16384u /* a 32x32 tile of 16 samples */

/* A fresh estimate that has seen n units of seconds each. */
static cv__inflight after(int n, double seconds) {
  cv__inflight f;
  cv__inflight_init(&f);
  for (int i = 0; i < n; i++) cv__inflight_record(&f, seconds, SAMPLES);
  return f;
}

static void test_before_any_measurement(void) {
  cv__inflight f;
  cv__inflight_init(&f);
  ASSERT_EQ(cv__inflight_target(&f), 2);
  ASSERT_TRUE(cv__inflight_unit_seconds(&f) == 0.0);
  cv__inflight zeroed = {0}; /* the header says zeroing is enough */
  ASSERT_EQ(cv__inflight_target(&zeroed), 2);
}

static void test_long_units(void) {
  const double seconds[] = {1.0, 1.5, 7.0, 3600.0, 1e30};
  for (size_t i = 0; i < sizeof seconds / sizeof seconds[0]; i++) {
    cv__inflight f = after(3, seconds[i]);
    if (cv__inflight_target(&f) != 2)
      CV_FAIL("units of %g s: target %d, expected 2", seconds[i], cv__inflight_target(&f));
  }
}

static void test_short_units(void) {
  /* ceil(1 / t) + 1, away from the ceiling's steps. */
  ASSERT_EQ(cv__inflight_target(&(cv__inflight){0}), 2);
  cv__inflight f = after(1, 0.3);
  ASSERT_EQ(cv__inflight_target(&f), 5); /* 4 queued (1.2 s) + 1 rendering */
  f = after(2, 0.125);
  ASSERT_EQ(cv__inflight_target(&f), 9);
  f = after(1, 0.023);
  ASSERT_EQ(cv__inflight_target(&f), 45);
  f = after(1, 0.6);
  ASSERT_EQ(cv__inflight_target(&f), 3);
  /* Over a sweep: within bounds, and between the clamps the units queued
   * besides the one rendering cover 1 s and one fewer would not. */
  for (double t = 1e-7; t < 100.0; t *= 1.07) {
    f = after(1, t);
    int n = cv__inflight_target(&f);
    ASSERT_TRUE(n >= CV__INFLIGHT_MIN && n <= CV__INFLIGHT_MAX);
    if (n > CV__INFLIGHT_MIN && n < CV__INFLIGHT_MAX) {
      if (!((n - 1) * t >= 1.0 - 1e-12 && (n - 2) * t < 1.0))
        CV_FAIL("units of %g s: target %d is not 1 s of work + 1", t, n);
    }
    if (t >= 1.0) ASSERT_EQ(n, 2);
    if (t * (CV__INFLIGHT_MAX - 1) < 1.0) ASSERT_EQ(n, CV__INFLIGHT_MAX);
  }
}

static void test_tiny_units(void) {
  const double seconds[] = {1.0 / 64, 1e-3, 1e-6, 1e-12, 1e-300};
  for (size_t i = 0; i < sizeof seconds / sizeof seconds[0]; i++) {
    cv__inflight f = after(3, seconds[i]);
    if (cv__inflight_target(&f) != CV__INFLIGHT_MAX)
      CV_FAIL("units of %g s: target %d, expected %d", seconds[i], cv__inflight_target(&f),
              CV__INFLIGHT_MAX);
  }
  /* The smallest time over the most samples a unit can have (a 256x256
   * tile of 2^24 samples) underflows to 0 s a sample: ignored, not 0. */
  cv__inflight f;
  cv__inflight_init(&f);
  cv__inflight_record(&f, 4.9e-324, (uint64_t)1 << 40);
  ASSERT_EQ(f.measured, 0);
  cv__inflight_record(&f, 4.9e-324, 1);
  ASSERT_EQ(cv__inflight_target(&f), CV__INFLIGHT_MAX);
  ASSERT_TRUE(CV__INFLIGHT_MAX <= 256); /* one HEARTBEAT lists them all */
}

static void test_follows_a_change_of_job(void) {
  cv__inflight f = after(50, 0.023);
  ASSERT_EQ(cv__inflight_target(&f), 45);
  /* The next job's units are 10x slower: the first already pulls the
   * target far down, the third reaches the new job's own (6). */
  cv__inflight_record(&f, 0.23, SAMPLES);
  int first = cv__inflight_target(&f);
  ASSERT_TRUE(first <= 9);
  cv__inflight_record(&f, 0.23, SAMPLES);
  cv__inflight_record(&f, 0.23, SAMPLES);
  ASSERT_EQ(cv__inflight_target(&f), 6);
  for (int i = 0; i < 100; i++) cv__inflight_record(&f, 0.23, SAMPLES);
  ASSERT_EQ(cv__inflight_target(&f), 6);
  /* And back: it rises, never past the fast job's own, and gets there. */
  int last = cv__inflight_target(&f), reached = -1;
  for (int i = 1; i <= 20; i++) {
    cv__inflight_record(&f, 0.023, SAMPLES);
    int n = cv__inflight_target(&f);
    ASSERT_TRUE(n >= last && n <= 45);
    if (n == 45 && reached < 0) reached = i;
    last = n;
  }
  if (reached < 0 || reached > 12) CV_FAIL("back to 45 after %d fast units", reached);
}

static void test_per_sample(void) {
  /* An edge tile of half the pixels in half the time is the same speed. */
  cv__inflight f = after(1, 0.1);
  double sps = f.seconds_per_sample;
  cv__inflight_record(&f, 0.05, SAMPLES / 2);
  ASSERT_NEAR(f.seconds_per_sample, sps, sps * 1e-12);
  ASSERT_NEAR(cv__inflight_unit_seconds(&f), 0.075, 1e-12);
}

static void test_ignored_timings(void) {
  const double bad[] = {NAN, -NAN, INFINITY, -INFINITY, 0.0, -0.0, -1.0, -1e-9};
  cv__inflight f;
  cv__inflight_init(&f);
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) cv__inflight_record(&f, bad[i], SAMPLES);
  cv__inflight_record(&f, 0.1, 0); /* no samples */
  ASSERT_EQ(f.measured, 0);
  ASSERT_EQ(cv__inflight_target(&f), 2);
  ASSERT_TRUE(cv__inflight_unit_seconds(&f) == 0.0);
  f = after(4, 0.3);
  double unit = cv__inflight_unit_seconds(&f);
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    cv__inflight_record(&f, bad[i], SAMPLES);
    cv__inflight_record(&f, bad[i], 0);
  }
  cv__inflight_record(&f, 1e-3, 0);
  ASSERT_TRUE(cv__inflight_unit_seconds(&f) == unit);
  ASSERT_EQ(cv__inflight_target(&f), 5);
  ASSERT_TRUE(isfinite(f.seconds_per_sample) && isfinite(f.samples_per_unit));
}

int main(void) {
#ifdef __GLIBC__
  /* A division by zero, or an infinity or NaN made from finite inputs,
   * stops the test with SIGFPE instead of passing unseen. */
  feenableexcept(FE_DIVBYZERO | FE_INVALID | FE_OVERFLOW);
#endif
  test_before_any_measurement();
  test_long_units();
  test_short_units();
  test_tiny_units();
  test_follows_a_change_of_job();
  test_per_sample();
  test_ignored_timings();
  printf("test_inflight: all passed\n");
  return 0;
}
