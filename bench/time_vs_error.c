/* time_vs_error.c: run time against error (issue 13): for each reference
 * scene, how long uniform renders take to reach an error, what the
 * smallest uniform sample count meeting a goal is (the oracle), and how
 * close the goal-driven pass loop (`converge render --goal`) stops to it
 * (`ninja -C build bench-time-vs-error`; bench/README.md has the method,
 * the CSV's columns and the last figures).
 *
 * Per scene (tests/reference_scenes.h), at --size (default 128):
 *  - fixed runs: one sample sequence of seed 1 at 16, 32, ... --max-spp
 *    spp, each denoised and estimated (cv_analysis: the loop's own steps);
 *    true errors against the reference with its own noise subtracted
 *    (tests/true_error.h);
 *  - two goals: mean relMSE and p95 of the denoised image, each the
 *    geometric mean of the true errors at S/2 and S spp, S = min(256,
 *    max-spp/2): about S/sqrt(2) spp uniform, so the goal lies between
 *    grid points and the oracle's check is a real render;
 *  - the oracle: the spp where the denoised true error crosses the goal,
 *    log-log between the fixed runs, checked by one render at that count;
 *  - goal-driven runs: --seeds seeds (101, 102, ...) of the real pass loop
 *    with `converge render --goal`'s defaults, every pass recorded.
 * Writes time_vs_error.csv, curves.csv and three SVG plots to --out, and
 * prints the summary table. The benchmark fails only when it cannot run;
 * it judges no number. */
#include "cv_analysis.h"
#include "cv_estimate.h"
#include "cv_film.h"
#include "cv_monotonic.h"
#include "cv_pass_loop.h"
#include "cv_render.h"
#include "reference_scenes.h"
#include "time_vs_error.h"
#include "true_error.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#ifndef CV_SOURCE_ROOT
#define CV_SOURCE_ROOT "."
#endif
#ifndef CV_BENCH_CACHE_DEFAULT
#define CV_BENCH_CACHE_DEFAULT "build/bench-cache"
#endif
#ifndef CV_BENCH_OUT_DEFAULT
#define CV_BENCH_OUT_DEFAULT "build/bench-out/time-vs-error"
#endif
#ifndef CV_BUILDTYPE
#define CV_BUILDTYPE "unknown"
#endif

#define FIXED_SEED 1
#define GOAL_SEED_BASE 100 /* goal runs: seeds 101, 102, ... */
#define MIN_SPP 16
#define MAX_PICK 32
#define GOAL_SPP_MAX 256
#define TILE_RANK_SIDE 16 /* the tiles of the error map's rank correlation */

typedef struct options {
  const char *scenes[MAX_PICK];
  int num_scenes;
  int seeds, size;
  uint32_t max_spp, ref_spp, goal_cap;
  const char *out_dir, *cache_dir, *scenes_dir;
  int replot;               /* only the plots, from out_dir's CSV files */
  double aim, confidence_z; /* the pass loop's (0 = its defaults) */
} options;

static const char *const goal_names[TVE_GOALS] = {"relmse", "p95"};

static double load_average(void) {
  double l[1];
  return getloadavg(l, 1) == 1 ? l[0] : -1.0;
}

/* ---- true errors ---- */

/* The true errors of one image: noisy (the film's colour) and denoised;
 * and how well the estimator's error map ranks the 16x16 tiles of the
 * denoised image's corrected RelSE. */
typedef struct truths {
  double noisy_relmse, noisy_p95, relmse, p95, p95_raw, tile_rank;
} truths;

static truths measure(const float *noisy, const float *denoised, const float *error_map,
                      const cv_reference *ref, double *scratch) {
  size_t n = (size_t)ref->width * (size_t)ref->height * 3;
  truths t;
  t.noisy_relmse = cv_true_relse(noisy, ref, 1, scratch);
  cv_true_sort(scratch, n);
  t.noisy_p95 = cv_true_quantile(scratch, n, 0.95);
  t.relmse = cv_true_relse(denoised, ref, 1, scratch);
  t.tile_rank =
      cv_true_tile_rank_correlation(error_map, scratch, ref->width, ref->height, TILE_RANK_SIDE);
  cv_true_sort(scratch, n);
  t.p95 = cv_true_quantile(scratch, n, 0.95);
  cv_true_relse(denoised, ref, 0, scratch);
  cv_true_sort(scratch, n);
  t.p95_raw = cv_true_quantile(scratch, n, 0.95);
  return t;
}

static double goal_truth(const truths *t, int goal) { return goal ? t->p95 : t->relmse; }

static void fill_truths(tve_row *r, const truths *t) {
  r->true_noisy_relmse = t->noisy_relmse;
  r->true_noisy_p95 = t->noisy_p95;
  r->true_relmse = t->relmse;
  r->true_p95 = t->p95;
  r->true_p95_raw = t->p95_raw;
  r->tile_rank = t->tile_rank;
}

static tve_row blank_row(tve_kind kind, const char *scene, int size) {
  tve_row r;
  memset(&r, 0, sizeof r);
  r.kind = kind;
  r.scene = scene;
  r.size = size;
  r.goal = -1;
  r.met = -1;
  r.stop = "";
  r.goal_value = r.denoise_seconds = r.estimate_seconds = NAN;
  r.est_noisy_relmse = r.est_relmse = r.est_relmse_se = r.est_p95 = r.est_p95_se = NAN;
  r.oracle_spp = r.oracle_seconds = r.spp_ratio = r.seconds_ratio = r.tile_rank = NAN;
  return r;
}

static void fill_estimates(tve_row *r, const cv_estimator *e) {
  r->est_relmse = cv_estimator_relmse(e, &r->est_relmse_se);
  r->est_p95 = cv_estimator_percentile(e, 0.95, &r->est_p95_se);
  r->est_noisy_relmse = cv_estimator_noisy_relmse(e);
}

/* ---- one scene ---- */

typedef struct scene_ctx {
  const options *opt;
  const cv_ref_scene *rs;
  cv_scene *scene;
  cv_render_settings st;
  cv_reference ref;
  double *scratch;
  tve_results *res;
} scene_ctx;

/* Renders [0, spp) of seed `seed` into a fresh buffer and analyses it; the
 * film is left in *film (new), the analysis in a. */
static int render_and_analyse(scene_ctx *c, cv_analysis *a, uint32_t spp, uint64_t seed,
                              cv_film *film, double *render_seconds, cv_error *err) {
  cv_render_settings st = c->st;
  st.seed = seed;
  cv_moments m;
  int rc = cv_moments_init(&m, 0, 0, st.width, st.height);
  if (rc) return cv_error_set(err, rc, c->rs->name, 0, "out of memory");
  double t0 = cv__monotonic_seconds();
  rc = cv_render_image(c->scene, &st, 0, spp, &m, NULL, NULL);
  *render_seconds = cv__monotonic_seconds() - t0;
  if (rc == CV_OK)
    rc = cv_film_from_moments(film, &m, err);
  else
    cv_error_set(err, rc, c->rs->name, 0, "render failed: %s", cv_strerror(rc));
  cv_moments_free(&m);
  if (rc) return rc;
  rc = cv_analysis_run(a, film, err);
  if (rc) cv_film_free(film);
  return rc;
}

/* The fixed series: fills err_at[goal][i] with the denoised true error at
 * spps[i]; the curve at curve_spp. Returns the number of spp run. */
static int fixed_series(scene_ctx *c, const uint32_t *spps, int count, uint32_t curve_spp,
                        double err_at[TVE_GOALS][32], cv_error *err) {
  cv_analysis *a = NULL;
  int rc = cv_analysis_new(NULL, 0, &a, err);
  if (rc) return rc;
  cv_render_settings st = c->st;
  st.seed = FIXED_SEED;
  cv_moments m;
  if ((rc = cv_moments_init(&m, 0, 0, st.width, st.height))) {
    cv_analysis_release(a);
    return cv_error_set(err, rc, c->rs->name, 0, "out of memory");
  }
  double render_total = 0.0;
  uint32_t done = 0;
  int i;
  for (i = 0; i < count; i++) {
    /* Samples [done, spps[i]) added to the buffer: the same image as one
     * render of [0, spps[i]); the time is the sum of the passes'. */
    double t0 = cv__monotonic_seconds();
    rc = cv_render_image(c->scene, &st, done, spps[i], &m, NULL, NULL);
    render_total += cv__monotonic_seconds() - t0;
    if (rc) {
      cv_error_set(err, rc, c->rs->name, 0, "render failed: %s", cv_strerror(rc));
      break;
    }
    done = spps[i];
    cv_film film;
    if ((rc = cv_film_from_moments(&film, &m, err))) break;
    if ((rc = cv_analysis_run(a, &film, err))) {
      cv_film_free(&film);
      break;
    }
    truths t = measure(film.color, cv_analysis_denoised(a),
                       cv_estimator_error_map(cv_analysis_estimator(a)), &c->ref, c->scratch);
    tve_row r = blank_row(TVE_FIXED, c->rs->name, c->opt->size);
    r.seed = FIXED_SEED;
    r.spp = spps[i];
    r.render_seconds = r.seconds = render_total;
    r.denoise_seconds = cv_analysis_denoise_seconds(a);
    r.estimate_seconds = cv_analysis_estimate_seconds(a);
    fill_truths(&r, &t);
    fill_estimates(&r, cv_analysis_estimator(a));
    for (int g = 0; g < TVE_GOALS; g++) err_at[g][i] = goal_truth(&t, g);
    if ((rc = tve_add_row(c->res, &r))) break;
    if (spps[i] == curve_spp) {
      tve_curve cv;
      cv.scene = c->rs->name;
      cv.spp = spps[i];
      for (int k = 0; k < TVE_CURVE_POINTS; k++) {
        /* cv_report's points: logit from -5.3 (0.5%) to 7.6 (99.95%) */
        double z = -5.3 + (7.6 + 5.3) * (double)k / (TVE_CURVE_POINTS - 1);
        cv.p[k] = 1.0 / (1.0 + exp(-z));
      }
      size_t n = (size_t)st.width * (size_t)st.height * 3;
      cv_true_relse(cv_analysis_denoised(a), &c->ref, 1, c->scratch);
      cv_true_sort(c->scratch, n);
      for (int k = 0; k < TVE_CURVE_POINTS; k++)
        cv.truth[k] = cv_true_quantile(c->scratch, n, cv.p[k]);
      if (cv_estimator_curve(cv_analysis_estimator(a), cv.p, TVE_CURVE_POINTS, cv.est))
        for (int k = 0; k < TVE_CURVE_POINTS; k++) cv.est[k] = NAN;
      if ((rc = tve_add_curve(c->res, &cv))) break;
    }
    printf(
        "  fixed %5u spp %7.2f s: noisy relMSE %.3e p95 %.3e | denoised relMSE %.3e "
        "(est %.3e +- %.1e) p95 %.3e (est %.3e +- %.1e)\n",
        r.spp, r.seconds, t.noisy_relmse, t.noisy_p95, t.relmse, r.est_relmse, r.est_relmse_se,
        t.p95, r.est_p95, r.est_p95_se);
    fflush(stdout);
    cv_film_free(&film);
  }
  if (rc == CV_ENOMEM) cv_error_set(err, rc, c->rs->name, 0, "out of memory");
  cv_moments_free(&m);
  cv_analysis_release(a);
  return rc ? rc : i;
}

/* The smallest spp whose denoised true error meets goal, log-log between
 * the fixed runs; spps[0] when the first already does (a bound: the series
 * starts there), NAN when none does. A true error <= 0 (below the
 * reference's own noise) meets any goal. */
static double oracle_spp(const uint32_t *spps, const double *e, int count, double goal) {
  if (count < 1) return NAN;
  if (e[0] <= goal) return spps[0];
  for (int i = 0; i + 1 < count; i++) {
    if (e[i + 1] > goal) continue;
    if (e[i + 1] <= 0.0) return spps[i + 1];
    double t = (log(goal) - log(e[i])) / (log(e[i + 1]) - log(e[i]));
    return exp(log((double)spps[i]) + t * (log((double)spps[i + 1]) - log((double)spps[i])));
  }
  return NAN;
}

/* One goal-driven run, exactly as `converge render --goal` drives the loop
 * (cli/cmd_render.c: default denoiser, all cores, the loop's defaults),
 * with the cap the benchmark sets; a row per pass and one at the stop. */
static int goal_run(scene_ctx *c, int g, const cv_goal *goal, uint64_t seed, double oracle,
                    double oracle_seconds, cv_error *err) {
  cv_render_settings st = c->st;
  st.seed = seed;
  cv_pass_loop_config cfg = {.width = st.width,
                             .height = st.height,
                             .goal = *goal,
                             .denoiser = NULL,
                             .threads = 0,
                             .aim = c->opt->aim,
                             .confidence_z = c->opt->confidence_z};
  cv_pass_loop *loop = NULL;
  int rc = cv_pass_loop_new(&cfg, &loop, err);
  if (rc) return rc;
  cv_moments m;
  if ((rc = cv_moments_init(&m, 0, 0, st.width, st.height))) {
    cv_pass_loop_release(loop);
    return cv_error_set(err, rc, c->rs->name, 0, "out of memory");
  }
  double render_total = 0.0;
  tve_row last = blank_row(TVE_PASS, c->rs->name, c->opt->size);
  uint32_t begin, end;
  while (rc == CV_OK && cv_pass_loop_next(loop, &begin, &end)) {
    double t0 = cv__monotonic_seconds();
    rc = cv_render_image(c->scene, &st, begin, end, &m, NULL, NULL);
    double pass_seconds = cv__monotonic_seconds() - t0;
    render_total += pass_seconds;
    if (rc) {
      cv_error_set(err, rc, c->rs->name, 0, "render failed: %s", cv_strerror(rc));
      break;
    }
    if ((rc = cv_pass_loop_finish(loop, &m, pass_seconds, err))) break;
    const cv_pass_record *h;
    size_t n = cv_pass_loop_history(loop, &h);
    const cv_pass_record *pr = &h[n - 1];
    const cv_estimator *e = cv_analysis_estimator(cv_pass_loop_analysis(loop));
    truths t = measure(cv_pass_loop_film(loop)->color, cv_pass_loop_denoised(loop),
                       cv_estimator_error_map(e), &c->ref, c->scratch);
    tve_row r = blank_row(TVE_PASS, c->rs->name, c->opt->size);
    r.goal = g;
    r.goal_value = goal->max;
    r.seed = seed;
    r.pass = (int)n;
    r.spp = pr->spp;
    r.seconds = pr->seconds;
    r.render_seconds = render_total;
    r.denoise_seconds = pr->denoise_seconds;
    r.estimate_seconds = pr->estimate_seconds;
    fill_truths(&r, &t);
    r.est_relmse = pr->relmse;
    r.est_relmse_se = pr->relmse_se;
    r.est_p95 = pr->p95;
    r.est_p95_se = pr->p95_se;
    r.est_noisy_relmse = cv_estimator_noisy_relmse(e);
    r.met = goal_truth(&t, g) <= goal->max;
    r.oracle_spp = oracle;
    r.oracle_seconds = oracle_seconds;
    if ((rc = tve_add_row(c->res, &r))) break;
    last = r;
  }
  if (rc == CV_OK && last.spp) {
    last.kind = TVE_STOP;
    last.stop = cv_stop_reason_name(cv_pass_loop_stop_reason(loop));
    last.spp_ratio = (double)last.spp / ceil(oracle);
    last.seconds_ratio = last.seconds / oracle_seconds;
    rc = tve_add_row(c->res, &last);
    printf(
        "  goal %-6s seed %3llu: stop at %4u spp, %6.2f s (%s), true %.3e %s goal; "
        "spp/oracle %.2f, s/oracle %.2f\n",
        goal_names[g], (unsigned long long)seed, last.spp, last.seconds, last.stop,
        g ? last.true_p95 : last.true_relmse, last.met ? "<=" : "> ", last.spp_ratio,
        last.seconds_ratio);
    fflush(stdout);
  }
  if (rc == CV_ENOMEM) cv_error_set(err, rc, c->rs->name, 0, "out of memory");
  cv_moments_free(&m);
  cv_pass_loop_release(loop);
  return rc;
}

static int run_scene(const options *opt, const cv_ref_paths *paths, const cv_ref_scene *table,
                     tve_results *res, cv_error *err) {
  cv_ref_scene rs = *table;
  if (opt->ref_spp) rs.ref_spp = opt->ref_spp;
  scene_ctx c = {.opt = opt, .rs = table, .res = res};
  int rc = cv_ref_scene_load(paths, &rs, &c.scene, &c.st, err);
  if (rc) return rc;
  c.st.width = c.st.height = opt->size;
  c.st.threads = 0;
  if ((rc = cv_reference_get(paths, &rs, c.scene, &c.st, &c.ref, err))) {
    cv_scene_free(c.scene);
    return rc;
  }
  printf("\n%s %dx%d: reference %u spp (%s, key %s, its own relMSE %.2e)\n", rs.name, opt->size,
         opt->size, c.ref.spp, cv_reference_origin_name(c.ref.origin), c.ref.key,
         cv_true_reference_noise(&c.ref));
  c.scratch = malloc((size_t)opt->size * (size_t)opt->size * 3 * sizeof *c.scratch);
  if (!c.scratch) {
    rc = cv_error_set(err, CV_ENOMEM, rs.name, 0, "out of memory");
    goto done;
  }

  uint32_t spps[32];
  int count = 0;
  for (uint32_t s = MIN_SPP; s <= opt->max_spp && count < 32; s *= 2) spps[count++] = s;
  uint32_t goal_spp = opt->max_spp / 2 < GOAL_SPP_MAX ? opt->max_spp / 2 : GOAL_SPP_MAX;
  double err_at[TVE_GOALS][32];
  int ran = fixed_series(&c, spps, count, goal_spp, err_at, err);
  if (ran < 0) {
    rc = ran;
    goto done;
  }
  int gi = 0;
  while (gi + 1 < ran && spps[gi] < goal_spp) gi++;

  cv_analysis *a = NULL;
  if ((rc = cv_analysis_new(NULL, 0, &a, err))) goto done;
  for (int g = 0; g < TVE_GOALS && rc == CV_OK; g++) {
    /* Between the grid points S/2 and S (see the file comment). */
    double lo = err_at[g][gi > 0 ? gi - 1 : 0], hi = err_at[g][gi];
    double value = lo > 0.0 && hi > 0.0 ? sqrt(lo * hi) : fmax(lo, hi);
    if (!(value > 0.0)) {
      printf("  goal %s: the true error at %u spp is below the reference's noise; skipped\n",
             goal_names[g], spps[gi]);
      continue;
    }
    cv_goal goal = {.metric = g ? CV_GOAL_PERCENTILE : CV_GOAL_RELMSE,
                    .p = g ? 0.95 : 0.0,
                    .max = value,
                    .max_spp = opt->goal_cap};
    double oracle = oracle_spp(spps, err_at[g], ran, value);
    tve_row r = blank_row(TVE_ORACLE, rs.name, opt->size);
    r.goal = g;
    r.goal_value = value;
    r.seed = FIXED_SEED;
    r.oracle_spp = oracle;
    if (isfinite(oracle)) {
      cv_film film;
      double render_seconds = 0.0;
      uint32_t check = (uint32_t)ceil(oracle);
      if ((rc = render_and_analyse(&c, a, check, FIXED_SEED, &film, &render_seconds, err))) break;
      truths t = measure(film.color, cv_analysis_denoised(a),
                         cv_estimator_error_map(cv_analysis_estimator(a)), &c.ref, c.scratch);
      cv_film_free(&film);
      r.spp = check;
      r.render_seconds = render_seconds;
      r.denoise_seconds = cv_analysis_denoise_seconds(a);
      r.estimate_seconds = cv_analysis_estimate_seconds(a);
      /* The oracle knows the count: one render and one denoise, no
       * estimates. */
      r.seconds = r.oracle_seconds = render_seconds + r.denoise_seconds;
      fill_truths(&r, &t);
      fill_estimates(&r, cv_analysis_estimator(a));
      r.met = goal_truth(&t, g) <= value;
    }
    if ((rc = tve_add_row(res, &r))) break;
    printf("  goal %-6s %.3e: oracle %.1f spp, check at %u spp: true %.3e (%s), %.2f s\n",
           goal_names[g], value, oracle, r.spp, g ? r.true_p95 : r.true_relmse,
           r.met == 1   ? "met"
           : r.met == 0 ? "NOT met"
                        : "n/a",
           r.oracle_seconds);
    fflush(stdout);
    if (!isfinite(oracle)) continue;
    for (int s = 1; s <= opt->seeds && rc == CV_OK; s++)
      rc = goal_run(&c, g, &goal, GOAL_SEED_BASE + (uint64_t)s, oracle, r.oracle_seconds, err);
  }
  cv_analysis_release(a);
done:
  free(c.scratch);
  cv_reference_free(&c.ref);
  cv_scene_free(c.scene);
  return rc;
}

/* ---- the summary ---- */

static int compare_doubles(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

static double median(double *v, size_t n) {
  if (!n) return NAN;
  qsort(v, n, sizeof *v, compare_doubles);
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/* A Markdown table: one line per scene x goal (what bench/README.md shows). */
static void print_summary(const tve_results *res) {
  printf(
      "\n| scene | goal | oracle spp (check) | stop spp median | spp / oracle median "
      "[range] | s / oracle median [range] | true <= goal | stopped by the goal |\n"
      "|---|---|---|---|---|---|---|---|\n");
  /* Per goal, the sum of log(median spp / oracle) over the scenes: the
   * issue's headline, their geometric mean, after the table. */
  double log_sum[TVE_GOALS] = {0.0};
  int scenes[TVE_GOALS] = {0};
  for (size_t i = 0; i < res->count; i++) {
    const tve_row *o = &res->rows[i];
    if (o->kind != TVE_ORACLE) continue;
    double sr[256], tr[256], sp[256];
    size_t n = 0, within = 0, by_goal = 0;
    for (size_t j = 0; j < res->count && n < 256; j++) {
      const tve_row *r = &res->rows[j];
      if (r->kind != TVE_STOP || r->goal != o->goal || strcmp(r->scene, o->scene) != 0) continue;
      sr[n] = r->spp_ratio;
      tr[n] = r->seconds_ratio;
      sp[n] = r->spp;
      within += r->met == 1;
      by_goal += strcmp(r->stop, cv_stop_reason_name(CV_STOP_GOAL_MET)) == 0;
      n++;
    }
    char goal[64], check[64];
    snprintf(goal, sizeof goal, "%s <= %.3g", goal_names[o->goal], o->goal_value);
    if (isfinite(o->oracle_spp))
      snprintf(check, sizeof check, "%.0f (%s)", o->oracle_spp, o->met ? "met" : "not met");
    else
      snprintf(check, sizeof check, "not reached");
    if (!n) {
      printf("| %s | %s | %s | - | - | - | - | - |\n", o->scene, goal, check);
      continue;
    }
    double lo_s = sr[0], hi_s = sr[0], lo_t = tr[0], hi_t = tr[0];
    for (size_t k = 1; k < n; k++) {
      lo_s = fmin(lo_s, sr[k]);
      hi_s = fmax(hi_s, sr[k]);
      lo_t = fmin(lo_t, tr[k]);
      hi_t = fmax(hi_t, tr[k]);
    }
    double spp_ratio = median(sr, n);
    printf("| %s | %s | %s | %.0f | %.2f [%.2f, %.2f] | %.2f [%.2f, %.2f] | %zu/%zu | %zu/%zu |\n",
           o->scene, goal, check, median(sp, n), spp_ratio, lo_s, hi_s, median(tr, n), lo_t, hi_t,
           within, n, by_goal, n);
    if (isfinite(spp_ratio)) {
      log_sum[o->goal] += log(spp_ratio);
      scenes[o->goal]++;
    }
  }
  for (int g = 0; g < TVE_GOALS; g++)
    if (scenes[g])
      printf("%s goals: geometric mean over %d scene(s) of the median spp / oracle: %.2f\n",
             goal_names[g], scenes[g], exp(log_sum[g] / scenes[g]));
}

/* Per scene, the fixed series' estimate against the truth at 64 and 256
 * spp: mean relMSE and p95 (estimated / true) and the error map's 16x16
 * tile rank correlation. */
static void print_estimates(const tve_results *res) {
  printf(
      "\n| scene | spp | relMSE est / true | p95 est / true | p95 se / est | tile rank corr |\n"
      "|---|---|---|---|---|---|\n");
  for (size_t i = 0; i < res->count; i++) {
    const tve_row *r = &res->rows[i];
    if (r->kind != TVE_FIXED || (r->spp != 64 && r->spp != 256)) continue;
    printf("| %s | %u | %.2f | %.2f | %.2f | %.2f |\n", r->scene, r->spp,
           r->est_relmse / r->true_relmse, r->est_p95 / r->true_p95, r->est_p95_se / r->est_p95,
           r->tile_rank);
  }
}

/* ---- arguments ---- */

static void usage(FILE *f) {
  fprintf(f,
          "usage: time_vs_error [--scene NAME]... [--seeds N] [--size N] [--max-spp N]\n"
          "                     [--out DIR] [--cache DIR] [--scenes DIR] [--ref-spp N]\n"
          "                     [--goal-cap N] [--aim X] [--confidence-z Z] [--quick]\n"
          "                     [--replot]\n"
          "  --seeds N     goal-driven runs per scene and goal (default 5)\n"
          "  --size N      image side (default 128; other sizes render their references\n"
          "                into the cache on first use: at 512, minutes per scene)\n"
          "  --max-spp N   the fixed series' last count, a power of two >= 32 (default 4096)\n"
          "  --goal-cap N  the goal runs' sample cap (default 4 x --max-spp)\n"
          "  --ref-spp N   reference spp instead of the table's (own cache entry)\n"
          "  --aim X, --confidence-z Z  the pass loop's aim and stop margin instead of\n"
          "                its defaults (cv_pass_loop.h), to tune them\n"
          "  --quick       smoke run: cornell-box only unless --scene, 32x32, max spp 64,\n"
          "                1 seed, 1024-spp reference (each unless given)\n"
          "  --replot      no renders: the summary and the plots again from the CSV files\n"
          "                in --out (after a change to the plots)\n"
          "Defaults: --out %s, --cache %s (or BENCH_CACHE),\n"
          "--scenes %s/scenes (or CV_SCENES).\n",
          CV_BENCH_OUT_DEFAULT, CV_BENCH_CACHE_DEFAULT, CV_SOURCE_ROOT);
}

static int parse_uint(const char *v, long lo, long hi, long *out) {
  char *end = NULL;
  errno = 0;
  long x = v ? strtol(v, &end, 10) : 0;
  if (!v || errno || end == v || *end || x < lo || x > hi) return -1;
  *out = x;
  return 0;
}

/* Returns 0, 1 (--help shown) or 2 (bad arguments). */
static int parse_args(int argc, char **argv, options *o) {
  long seeds = -1, size = -1, max_spp = -1, ref_spp = -1, cap = -1, x;
  int quick = 0;
  memset(o, 0, sizeof *o);
  o->cache_dir = getenv("BENCH_CACHE");
  o->scenes_dir = getenv("CV_SCENES");
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
    long *target = NULL, lo = 1, hi = 1L << 24;
    if (strcmp(a, "--scene") == 0 && v && o->num_scenes < MAX_PICK) {
      o->scenes[o->num_scenes++] = argv[++i];
      continue;
    } else if (strcmp(a, "--out") == 0 && v) {
      o->out_dir = argv[++i];
      continue;
    } else if (strcmp(a, "--cache") == 0 && v) {
      o->cache_dir = argv[++i];
      continue;
    } else if (strcmp(a, "--scenes") == 0 && v) {
      o->scenes_dir = argv[++i];
      continue;
    } else if (strcmp(a, "--replot") == 0) {
      o->replot = 1;
      continue;
    } else if (strcmp(a, "--quick") == 0) {
      quick = 1;
      continue;
    } else if ((strcmp(a, "--aim") == 0 || strcmp(a, "--confidence-z") == 0) && v) {
      char *end = NULL;
      double d = strtod(argv[++i], &end);
      int is_aim = strcmp(a, "--aim") == 0;
      if (end == v || *end || !(d > 0.0 && d <= (is_aim ? 1.0 : 10.0))) {
        fprintf(stderr, "time_vs_error: %s must be a number in (0, %s], got '%s'\n", a,
                is_aim ? "1" : "10", v);
        return 2;
      }
      *(is_aim ? &o->aim : &o->confidence_z) = d;
      continue;
    } else if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
      usage(stdout);
      return 1;
    } else if (strcmp(a, "--seeds") == 0) {
      target = &seeds, lo = 0, hi = 1000;
    } else if (strcmp(a, "--size") == 0) {
      target = &size, lo = 8, hi = 4096;
    } else if (strcmp(a, "--max-spp") == 0) {
      target = &max_spp, lo = 32;
    } else if (strcmp(a, "--ref-spp") == 0) {
      target = &ref_spp, lo = 2;
    } else if (strcmp(a, "--goal-cap") == 0) {
      target = &cap;
    }
    if (!target || parse_uint(v, lo, hi, &x)) {
      fprintf(stderr, "time_vs_error: bad argument '%s'%s%s\n", a, v && target ? " " : "",
              v && target ? v : "");
      usage(stderr);
      return 2;
    }
    *target = x;
    i++;
  }
  if (max_spp > 0 && (max_spp & (max_spp - 1))) {
    fprintf(stderr, "time_vs_error: --max-spp must be a power of two\n");
    return 2;
  }
  if (quick && o->num_scenes == 0) o->scenes[o->num_scenes++] = "cornell-box";
  o->seeds = seeds >= 0 ? (int)seeds : quick ? 1 : 5;
  o->size = size > 0 ? (int)size : quick ? 32 : CV_REFERENCE_SIDE;
  o->max_spp = (uint32_t)(max_spp > 0 ? max_spp : quick ? 64 : 4096);
  o->ref_spp = (uint32_t)(ref_spp > 0 ? ref_spp : quick ? 1024 : 0);
  o->goal_cap = (uint32_t)(cap > 0 ? cap : 4 * (long)o->max_spp);
  if (!o->out_dir) o->out_dir = CV_BENCH_OUT_DEFAULT;
  if (!o->cache_dir || !o->cache_dir[0]) o->cache_dir = CV_BENCH_CACHE_DEFAULT;
  return 0;
}

static int mkdir_p(const char *dir, cv_error *err) {
  char buf[PATH_MAX];
  if (snprintf(buf, sizeof buf, "%s", dir) >= (int)sizeof buf)
    return cv_error_set(err, CV_ELIMIT, dir, 0, "path too long");
  for (char *p = buf + 1;; p++) {
    if (*p == '/' || *p == '\0') {
      char keep = *p;
      *p = '\0';
      if (mkdir(buf, 0777) != 0 && errno != EEXIST)
        return cv_error_set(err, CV_EIO, buf, 0, "cannot create: %s", strerror(errno));
      *p = keep;
      if (!keep) break;
    }
  }
  return CV_OK;
}

int main(int argc, char **argv) {
  options opt;
  int rc = parse_args(argc, argv, &opt);
  if (rc) return rc == 1 ? 0 : 2;
  for (int i = 0; i < opt.num_scenes; i++)
    if (!cv_ref_scene_find(opt.scenes[i])) {
      size_t n;
      const cv_ref_scene *all = cv_ref_scenes(&n);
      fprintf(stderr, "time_vs_error: no scene called '%s' (have:", opt.scenes[i]);
      for (size_t k = 0; k < n; k++) fprintf(stderr, " %s", all[k].name);
      fprintf(stderr, ")\n");
      return 2;
    }
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  if (opt.replot) {
    tve_results res = {0};
    rc = tve_read_csv(&res, opt.out_dir, &err);
    if (rc == CV_OK) {
      print_summary(&res);
      print_estimates(&res);
      rc = tve_write_plots(&res, opt.out_dir, &err);
    }
    if (rc) fprintf(stderr, "time_vs_error: %s\n", cv_error_format(&err, buf, sizeof buf));
    tve_results_free(&res);
    return rc ? 1 : 0;
  }
  char default_scenes[PATH_MAX], real_scenes[PATH_MAX], committed[PATH_MAX];
  if (!opt.scenes_dir || !opt.scenes_dir[0]) {
    snprintf(default_scenes, sizeof default_scenes, "%s/scenes", CV_SOURCE_ROOT);
    opt.scenes_dir = default_scenes;
  }
  if (realpath(opt.scenes_dir, real_scenes)) opt.scenes_dir = real_scenes;
  /* The committed references are 128x128 of the table's spp: anything
   * else has its own key and is rendered into the cache. */
  int use_committed = opt.size == CV_REFERENCE_SIDE && !opt.ref_spp;
  snprintf(committed, sizeof committed, "%s/tests/data/references", CV_SOURCE_ROOT);
  cv_ref_paths paths;
  if (cv_ref_paths_init(&paths, CV_SOURCE_ROOT, opt.scenes_dir, use_committed ? committed : NULL,
                        opt.cache_dir, &err) ||
      mkdir_p(opt.out_dir, &err)) {
    fprintf(stderr, "time_vs_error: %s\n", cv_error_format(&err, buf, sizeof buf));
    return 1;
  }
  if (!use_committed)
    fprintf(stderr,
            "time_vs_error: %dx%d%s: references come from the cache %s, rendered there on first "
            "use (slow: minutes per scene at 512x512)\n",
            opt.size, opt.size, opt.ref_spp ? " with --ref-spp" : "", opt.cache_dir);

  time_t now = time(NULL);
  char date[64];
  strftime(date, sizeof date, "%Y-%m-%d %H:%M UTC", gmtime(&now));
  printf("converge time vs error, %s, %ld cores, %s build, load %.2f\n", date,
         sysconf(_SC_NPROCESSORS_ONLN), CV_BUILDTYPE, load_average());
  printf("%dx%d, fixed spp %d..%u (seed %d), goal runs: %d seed(s) from %d, cap %u spp\n", opt.size,
         opt.size, MIN_SPP, opt.max_spp, FIXED_SEED, opt.seeds, GOAL_SEED_BASE + 1, opt.goal_cap);
  fflush(stdout);

  tve_results res = {0};
  size_t n;
  const cv_ref_scene *all = cv_ref_scenes(&n);
  int failed = 0;
  double t0 = cv__monotonic_seconds();
  for (size_t i = 0; i < n; i++) {
    int wanted = opt.num_scenes == 0;
    for (int k = 0; k < opt.num_scenes; k++) wanted |= strcmp(opt.scenes[k], all[i].name) == 0;
    if (!wanted) continue;
    cv_error_clear(&err);
    if (run_scene(&opt, &paths, &all[i], &res, &err)) {
      printf("%s FAILED: %s\n", all[i].name, cv_error_format(&err, buf, sizeof buf));
      failed++;
    }
  }
  print_summary(&res);
  print_estimates(&res);
  cv_error_clear(&err);
  if (tve_write_csv(&res, opt.out_dir, &err) || tve_write_plots(&res, opt.out_dir, &err)) {
    fprintf(stderr, "time_vs_error: %s\n", cv_error_format(&err, buf, sizeof buf));
    failed++;
  } else {
    printf(
        "\nwrote %s/{time_vs_error.csv,curves.csv,error_vs_seconds.svg,estimated_vs_true.svg,"
        "percentiles.svg}\n",
        opt.out_dir);
  }
  printf("%.0f s, load %.2f\n", cv__monotonic_seconds() - t0, load_average());
  tve_results_free(&res);
  return failed ? 1 : 0;
}
