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
 * names to run a subset.
 *
 * `test_stopping --ci` is the CI-sized form scripts/test.sh runs (suite
 * accuracy-ci): four scenes (ci_scenes), seeds 1-5, the same goals. Its
 * assertions are about safety and only loosely about lateness, so that a
 * pass loop or standard errors that stop sooner, and still safely, keep
 * passing: the true error within the goal in at least 4 of 5 runs per
 * scene and goal, every run stopped by its goal (not the 4096-spp cap),
 * and the median true/goal at least CI_MIN_MEDIAN (not absurdly late). It
 * prints the spp at every stop, so the lateness bound can be checked again
 * after such changes. It never renders a reference (a stale one fails,
 * naming scripts/update-references.sh). */
#include "cv_pass_loop.h"
#include "cv_test.h"
#include "reference_scenes.h"
#include "true_error.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define SEEDS 10   /* the full form's seeds 1..SEEDS */
#define CI_SEEDS 5 /* --ci: seeds 1..CI_SEEDS, the first of the full form's */
#define MIN_MEDIAN 0.5
/* --ci's lateness bound on the median true/goal: loose, so that stops
 * nearer the oracle only pass more easily. Measured at commit ffc9e2f on
 * 2026-12-20 (`test_stopping cornell-box stanford-bunny gap-room toy-car`:
 * the full form; --ci's runs are its first five of each line, the same
 * renders), median true/goal over seeds 1-5 (1-10), relMSE and p95 goals:
 * cornell-box 0.56 (0.56) and 0.52 (0.50), stanford-bunny 0.64 (0.65) and
 * 0.67 (0.69), gap-room 0.32 (0.32) and 0.44 (0.44), toy-car 0.79 (0.79)
 * and 0.75 (0.73); all 80 runs within the goal, none at the cap. 0.2 is
 * 1.6x below the lowest (the gap room, whose relMSE stops already come at
 * about 3x the oracle's spp, bench/README.md): an error a fifth of the goal
 * means several times the samples it needed. */
#define CI_MIN_MEDIAN 0.2
#define GOAL_FRACTION 0.7
#define MAX_SPP 4096
#define MAX_FAILURES 64

/* The CI form's scenes: the built-in box (area light, diffuse), the bunny
 * (environment light, fine detail on an empty background), the room lit
 * through a gap (zero variances that are luck) and the toy car (textured
 * glTF PBR; its stops come nearest the goal, so it is the first to show an
 * unsafe stop). */
static const char *const ci_scenes[] = {"cornell-box", "stanford-bunny", "gap-room", "toy-car"};
enum { NUM_CI_SCENES = sizeof ci_scenes / sizeof ci_scenes[0] };

static char failures[MAX_FAILURES][256];
static int num_failures;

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

/* The full form or the CI one. */
typedef struct form {
  int seeds;         /* seeds 1..seeds per goal */
  double min_median; /* of true/goal */
  int need_scene;    /* a missing scene file fails instead of being skipped */
} form;

/* Runs both goals on t; a goal fails when fewer than f->seeds - 1 runs end
 * within it or the median true/goal is below f->min_median. */
static void run_scene(const cv_ref_paths *paths, const cv_ref_scene *t, const form *f) {
  int seeds = f->seeds;
  cv_scene *scene;
  cv_render_settings rs;
  cv_error err = {0};
  int rc = cv_ref_scene_load(paths, t, &scene, &rs, &err);
  if (rc == CV_ENOTFOUND) {
    printf("%-26s %s: %s\n", t->name, f->need_scene ? "MISSING" : "skipped", err.message);
    if (f->need_scene && num_failures < MAX_FAILURES)
      snprintf(failures[num_failures++], sizeof failures[0], "%s: missing: %s", t->name,
               err.message);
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
    for (int s = 0; s < seeds; s++) {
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
    memcpy(sorted, ratios, (size_t)seeds * sizeof sorted[0]);
    cv_true_sort(sorted, (size_t)seeds);
    double median = cv_true_quantile(sorted, (size_t)seeds, 0.5);
    int ok = within >= seeds - 1 && median >= f->min_median;
    printf("%-26s %-6s goal %.3e: within %2d/%d, median true/goal %.2f, spp", t->name,
           k ? "p95" : "relmse", g->max, within, seeds, median);
    for (int s = 0; s < seeds; s++) printf(" %u", spps[s]);
    printf("; true/goal");
    for (int s = 0; s < seeds; s++) printf(" %.2f", ratios[s]);
    printf("%s\n", ok ? "" : "   FAIL");
    if (!ok && num_failures < MAX_FAILURES)
      snprintf(failures[num_failures++], sizeof failures[0],
               "%s %s: within the goal %d/%d (need %d), median true/goal %.2f (need >= %.2f)",
               t->name, k ? "p95" : "relmse", within, seeds, seeds - 1, median, f->min_median);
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
  const form full = {SEEDS, MIN_MEDIAN, 0}, ci = {CI_SEEDS, CI_MIN_MEDIAN, 1};
  if (argc > 1 && strcmp(argv[1], "--ci") == 0) {
    if (argc > 2) CV_FAIL("--ci runs its own scenes and takes no names");
    /* The CI form must never spend an hour on a reference. */
    paths.never_render = 1;
    printf(
        "CI form (--ci): seeds 1-%d; within the goal in at least %d of %d, median true/goal "
        ">= %.2f\n",
        CI_SEEDS, CI_SEEDS - 1, CI_SEEDS, CI_MIN_MEDIAN);
    for (int i = 0; i < NUM_CI_SCENES; i++) {
      const cv_ref_scene *t = cv_ref_scene_find(ci_scenes[i]);
      if (!t) CV_FAIL("ci_scenes names '%s', which is not a reference scene", ci_scenes[i]);
      run_scene(&paths, t, &ci);
    }
  } else {
    for (size_t i = 0; i < count; i++) {
      int wanted = argc < 2;
      for (int a = 1; a < argc; a++) wanted |= strcmp(argv[a], all[i].name) == 0;
      if (wanted) run_scene(&paths, &all[i], &full);
    }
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
