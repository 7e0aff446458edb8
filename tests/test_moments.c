/* test_moments.c: Welford accumulation, pairwise merge, rejection of
 * non-finite samples, and stability at high counts and large values. */
#include "cv_moments.h"
#include "cv_test.h"

#include <string.h>

static void add_constant_features(cv_pixel_moments *p, double x) {
  double rgb[3] = {x, 2.0 * x, -x};
  double feat[CV_FEATURE_COUNT] = {x, 0, 0, 0, 0, 1, 3};
  ASSERT_EQ(cv_pixel_add_sample(p, rgb, feat), 1);
}

static double lcg_uniform(unsigned long long *state) {
  *state = *state * 6364136223846793005ull + 1442695040888963407ull;
  return (double)(*state >> 11) * 0x1p-53;
}

int main(void) {
  /* Mean and M2 of a known set. */
  cv_pixel_moments p;
  memset(&p, 0, sizeof p);
  double xs[] = {1, 2, 3, 4, 10};
  for (int i = 0; i < 5; i++) add_constant_features(&p, xs[i]);
  ASSERT_EQ(p.n, 5);
  ASSERT_NEAR(p.mean[0], 4.0, 1e-15);
  ASSERT_NEAR(p.m2[0], 50.0, 1e-12); /* sum (x-4)^2 = 9+4+1+0+36 */
  ASSERT_NEAR(p.mean[1], 8.0, 1e-15);
  ASSERT_NEAR(p.feature_mean[CV_FEATURE_DEPTH], 3.0, 1e-15);
  ASSERT_NEAR(p.feature_m2[CV_FEATURE_DEPTH], 0.0, 0.0);
  ASSERT_NEAR(cv_pixel_variance_of_mean(&p, 0), 50.0 / 20.0, 1e-14);

  /* Non-finite samples are counted, never merged. */
  double nan_rgb[3] = {NAN, 0, 0}, ok_rgb[3] = {1, 1, 1};
  double feat[CV_FEATURE_COUNT] = {0};
  double inf_feat[CV_FEATURE_COUNT] = {0, 0, 0, 0, 0, 0, INFINITY};
  ASSERT_EQ(cv_pixel_add_sample(&p, nan_rgb, feat), 0);
  ASSERT_EQ(cv_pixel_add_sample(&p, ok_rgb, inf_feat), 0);
  ASSERT_EQ(p.n, 5);
  ASSERT_EQ(p.rejected, 2);
  ASSERT_NEAR(p.mean[0], 4.0, 1e-15);

  /* Pairwise merge of two halves equals one pass, and merging an empty
   * buffer either way is the identity. */
  cv_pixel_moments all, a, b, empty;
  memset(&all, 0, sizeof all);
  memset(&a, 0, sizeof a);
  memset(&b, 0, sizeof b);
  memset(&empty, 0, sizeof empty);
  unsigned long long rng = 42;
  for (int i = 0; i < 1000; i++) {
    double x = 1e6 + lcg_uniform(&rng); /* large offset: sum-of-squares would cancel */
    add_constant_features(&all, x);
    add_constant_features(i < 300 ? &a : &b, x);
  }
  cv_pixel_moments merged = a;
  cv_pixel_merge(&merged, &b);
  ASSERT_EQ(merged.n, 1000);
  ASSERT_NEAR(merged.mean[0], all.mean[0], 1e-12 * all.mean[0]);
  ASSERT_NEAR(merged.m2[0], all.m2[0], 1e-9 * all.m2[0]);
  /* Variance of U(0,1) is 1/12: the offset of 1e6 must not destroy it. */
  ASSERT_NEAR(all.m2[0] / 999.0, 1.0 / 12.0, 0.01);
  cv_pixel_moments left = empty;
  cv_pixel_merge(&left, &a);
  ASSERT_TRUE(memcmp(&left, &a, sizeof a) == 0);
  cv_pixel_moments right = a;
  cv_pixel_merge(&right, &empty);
  ASSERT_TRUE(memcmp(&right, &a, sizeof a) == 0);

  /* Buffer merge: a sub-rectangle lands on the right pixels; outside is refused. */
  cv_moments big, small;
  ASSERT_OK(cv_moments_init(&big, 0, 0, 8, 8));
  ASSERT_OK(cv_moments_init(&small, 2, 3, 4, 2));
  add_constant_features(&small.pixels[1 * 4 + 2], 5.0); /* pixel (4, 4) */
  ASSERT_OK(cv_moments_merge(&big, &small));
  ASSERT_EQ(big.pixels[4 * 8 + 4].n, 1);
  ASSERT_NEAR(big.pixels[4 * 8 + 4].mean[0], 5.0, 0.0);
  ASSERT_EQ(big.pixels[4 * 8 + 3].n, 0);
  cv_moments outside;
  ASSERT_OK(cv_moments_init(&outside, 6, 6, 4, 4));
  ASSERT_TRUE(cv_moments_merge(&big, &outside) < 0);
  cv_moments_free(&outside);
  ASSERT_TRUE(cv_moments_init(&outside, 0, 0, 0, 5) < 0);
  cv_moments_free(&big);
  cv_moments_free(&small);
  cv_moments_free(&outside);
  printf("moments: ok\n");
  return 0;
}
