/* test_stopping.c: goal-driven renders stop where they should (issue 4's
 * stopping criterion), on every shared scene at 128x128 against the
 * committed references (tests/reference_scenes.h).
 *
 * Per scene, two goals: a mean-relMSE goal and a p95 goal, each set to 0.7x
 * the true error of a 64-spp render (measured here, seed 999), so every
 * scene reaches them within a few hundred spp. Ten seeds per goal run the
 * real pass loop (cv_pass_loop.h: 64 spp first, then predicted passes);
 * at the stop, the true error of the denoised image against the reference
 * must be within the goal in at least 9 of 10 runs, and the median
 * true/goal at least 0.5 (it did not stop far too late). Prints every run.
 * Release builds only (a sanitizer build would take an hour); args: scene
 * names to run a subset. */
#include "cv_pass_loop.h"
#include "cv_test.h"
#include "reference_scenes.h"
#include "true_error.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define SEEDS 10
#define GOAL_FRACTION 0.7
#define MAX_SPP 4096
#define MAX_FAILURES 64

static char failures[MAX_FAILURES][256];
static int num_failures;

static int compare_doubles(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

/* True error of x (3/pixel) against the reference (tests/true_error.h):
 * the mean RelSE with the reference's own noise taken out, or the
 * p-quantile (p > 0) of the raw RelSE, as test_estimate_accuracy has it. */
static double true_error(const float *x, const cv_reference *ref, double p, double *scratch) {
  size_t n = (size_t)ref->width * (size_t)ref->height * 3;
  double raw = cv_true_relse(x, ref, 0, scratch);
  if (p <= 0.0) return raw - cv_true_reference_noise(ref);
  cv_true_sort(scratch, n);
  return cv_true_quantile(scratch, n, p);
}

/* One goal-driven render; the true error at its stop (in the goal's
 * metric), its spp and stop reason. */
static int run_goal(const cv_scene *scene, const cv_render_settings *base, const cv_goal *goal,
                    uint64_t seed, const cv_reference *ref, double *scratch, double *truth,
                    uint32_t *spp, cv_stop_reason *why) {
  cv_render_settings rs = *base;
  rs.seed = seed;
  rs.threads = 0;
  cv_pass_loop_config cfg = {.width = rs.width, .height = rs.height, .goal = *goal};
  cv_pass_loop *loop;
  cv_error err = {0};
  ASSERT_OK(cv_pass_loop_new(&cfg, &loop, &err));
  cv_moments m;
  ASSERT_OK(cv_moments_init(&m, 0, 0, rs.width, rs.height));
  uint32_t begin, end;
  while (cv_pass_loop_next(loop, &begin, &end)) {
    ASSERT_OK(cv_render_image(scene, &rs, begin, end, &m, NULL, NULL));
    if (cv_pass_loop_finish(loop, &m, 1.0, &err)) CV_FAIL("pass loop: %s", err.message);
  }
  const cv_pass_record *h;
  size_t n = cv_pass_loop_history(loop, &h);
  *spp = h[n - 1].spp;
  *why = cv_pass_loop_stop_reason(loop);
  *truth = true_error(cv_pass_loop_denoised(loop), ref,
                      goal->metric == CV_GOAL_PERCENTILE ? goal->p : 0.0, scratch);
  cv_moments_free(&m);
  cv_pass_loop_release(loop);
  return 0;
}

static void run_scene(const cv_ref_paths *paths, const cv_ref_scene *t) {
  cv_scene *scene;
  cv_render_settings rs;
  cv_error err = {0};
  int rc = cv_ref_scene_load(paths, t, &scene, &rs, &err);
  if (rc == CV_ENOTFOUND) {
    printf("%-26s skipped: %s\n", t->name, err.message);
    return;
  }
  ASSERT_OK(rc);
  cv_reference ref;
  if (cv_reference_get(paths, t, scene, &rs, &ref, &err))
    CV_FAIL("%s: no reference: %s", t->name, err.message);
  size_t n = (size_t)rs.width * (size_t)rs.height * 3;
  double *scratch = malloc(n * sizeof *scratch);
  ASSERT_TRUE(scratch != NULL);

  /* The goals: 0.7x the true error of one 64-spp render (a 64-spp job
   * of each metric: the first pass decides, and its bound is met). */
  cv_goal goals[2] = {{.metric = CV_GOAL_RELMSE, .max_spp = MAX_SPP},
                      {.metric = CV_GOAL_PERCENTILE, .p = 0.95, .max_spp = MAX_SPP}};
  uint32_t spp;
  cv_stop_reason why;
  for (int k = 0; k < 2; k++) {
    cv_goal at64 = goals[k];
    at64.max = 1e30;
    at64.max_spp = 64;
    double truth64;
    run_goal(scene, &rs, &at64, 999, &ref, scratch, &truth64, &spp, &why);
    ASSERT_EQ(spp, 64);
    goals[k].max = GOAL_FRACTION * truth64;
  }

  for (int k = 0; k < 2; k++) {
    const cv_goal *g = &goals[k];
    double ratios[SEEDS];
    int within = 0;
    uint32_t spps[SEEDS];
    for (int s = 0; s < SEEDS; s++) {
      double truth;
      run_goal(scene, &rs, g, (uint64_t)(s + 1), &ref, scratch, &truth, &spps[s], &why);
      ratios[s] = truth / g->max;
      within += truth <= g->max;
      if (why != CV_STOP_GOAL_MET) {
        if (num_failures < MAX_FAILURES)
          snprintf(failures[num_failures++], sizeof failures[0],
                   "%s %s seed %d: stopped by %s at %u spp", t->name, k ? "p95" : "relmse", s + 1,
                   cv_stop_reason_name(why), spps[s]);
      }
    }
    double sorted[SEEDS];
    memcpy(sorted, ratios, sizeof sorted);
    qsort(sorted, SEEDS, sizeof sorted[0], compare_doubles);
    double median = 0.5 * (sorted[SEEDS / 2 - 1] + sorted[SEEDS / 2]);
    int ok = within >= SEEDS - 1 && median >= 0.5;
    printf("%-26s %-6s goal %.3e: within %2d/%d, median true/goal %.2f, spp", t->name,
           k ? "p95" : "relmse", g->max, within, SEEDS, median);
    for (int s = 0; s < SEEDS; s++) printf(" %u", spps[s]);
    printf("; true/goal");
    for (int s = 0; s < SEEDS; s++) printf(" %.2f", ratios[s]);
    printf("%s\n", ok ? "" : "   FAIL");
    if (!ok && num_failures < MAX_FAILURES)
      snprintf(failures[num_failures++], sizeof failures[0],
               "%s %s: within the goal %d/%d (need %d), median true/goal %.2f (need >= 0.5)",
               t->name, k ? "p95" : "relmse", within, SEEDS, SEEDS - 1, median);
    fflush(stdout);
  }
  free(scratch);
  cv_reference_free(&ref);
  cv_scene_free(scene);
}

int main(int argc, char **argv) {
#if defined(__SANITIZE_ADDRESS__) || !defined(__OPTIMIZE__)
  CV_SKIP("test_stopping runs in optimised, unsanitized builds only (hundreds of renders)");
#endif
  cv_ref_paths paths;
  cv_error err = {0};
  /* The working dir is the build's tests/, as for test_estimate_accuracy:
   * the two share the reference cache. */
  if (cv_ref_paths_from_test_env(&paths, "reference-cache", &err))
    CV_FAIL("reference paths: %s", err.message);
  size_t count;
  const cv_ref_scene *all = cv_ref_scenes(&count);
  double t0 = (double)clock();
  for (size_t i = 0; i < count; i++) {
    int wanted = argc < 2;
    for (int a = 1; a < argc; a++) wanted |= strcmp(argv[a], all[i].name) == 0;
    if (wanted) run_scene(&paths, &all[i]);
  }
  printf("cpu %.0f s\n", ((double)clock() - t0) / CLOCKS_PER_SEC);
  if (num_failures) {
    printf("\n%d FAILURE(S):\n", num_failures);
    for (int i = 0; i < num_failures; i++) printf("  %s\n", failures[i]);
    return 1;
  }
  printf("test_stopping: all passed\n");
  return 0;
}
