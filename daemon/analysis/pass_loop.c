/* pass_loop.c: plan, analyse, decide (cv_pass_loop.h). */
#include "cv_pass_loop.h"

#include "cv_array.h"
#include "cv_monotonic.h"

#include <math.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

#define DEFAULT_MIN_DECISION_SPP 64
/* Passes are planned for the stop rule's upper bound to land at this
 * fraction of the goal: just below it, so one pass usually gets there.
 * Aiming lower (0.8 before) adds its margin on top of the stop rule's
 * own, and at the slopes of denoised errors (0.4-0.8) a 20% margin on the
 * error is 30-75% more samples. A pass that lands just above the goal
 * costs one short pass more (MIN_GROWTH), not a doubling. */
#define DEFAULT_AIM 0.95
#define DEFAULT_CONFIDENCE_Z 2.0
/* A pass at least adds this fraction of the samples so far (a pass has a
 * fixed cost: the denoise and the estimate) and at most quadruples them
 * (the prediction is an extrapolation). */
#define MIN_GROWTH 0.125
#define MAX_GROWTH 4.0
/* The error slope d log E / d log n the next pass is planned with: the
 * fit over the recent passes, kept in this range. Variance falls as 1/n
 * (slope 1); a denoiser's error falls more slowly (0.3-0.8 measured on the
 * benchmark's scenes), and noise in two nearby estimates can fake
 * anything. The floor is above the slowest slopes on purpose: a slope
 * read too steep plans a pass too small, which costs one more analysis; a
 * slope read too flat plans one too large, and samples past the goal are
 * the cost the loop is there to avoid. */
#define MIN_SLOPE 0.7
#define MAX_SLOPE 1.5

struct cv_pass_loop {
  cv_pass_loop_config cfg;
  cv_analysis *analysis;
  cv_film film;
  int have_film;
  cv_stop_reason stop;
  atomic_int cancelled;
  uint32_t done_spp, planned_end;
  int started;
  double start_time;
  double samples_per_second; /* pixel-samples per second, from the last pass */
  cv_pass_record *history;
  size_t num_history, history_capacity;
};

int cv_pass_loop_new(const cv_pass_loop_config *config, cv_pass_loop **out, cv_error *err) {
  if (!config || !out) return cv_error_set(err, CV_EINVAL, NULL, 0, "pass loop: no config");
  if (config->width <= 0 || config->height <= 0)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "pass loop: bad size %dx%d", config->width,
                        config->height);
  int rc = cv_goal_validate(&config->goal, err);
  if (rc) return rc;
  if (!(config->aim >= 0.0 && config->aim <= 1.0))
    return cv_error_set(err, CV_EINVAL, NULL, 0, "pass loop: aim %g is not in (0, 1]", config->aim);
  cv_pass_loop *l = calloc(1, sizeof *l);
  if (!l) return cv_error_set(err, CV_ENOMEM, NULL, 0, "pass loop: out of memory");
  l->cfg = *config;
  if (!l->cfg.min_decision_spp) l->cfg.min_decision_spp = DEFAULT_MIN_DECISION_SPP;
  if (l->cfg.aim == 0.0) l->cfg.aim = DEFAULT_AIM;
  if (l->cfg.confidence_z == 0.0) l->cfg.confidence_z = DEFAULT_CONFIDENCE_Z;
  if (l->cfg.confidence_z < 0.0) l->cfg.confidence_z = 0.0;
  rc = cv_analysis_new(config->denoiser, config->threads, &l->analysis, err);
  if (rc) {
    free(l);
    return rc;
  }
  atomic_init(&l->cancelled, 0);
  const cv_goal *g = &l->cfg.goal;
  /* The first pass: all of a fixed-sample job, else enough to decide on. */
  l->planned_end = g->metric == CV_GOAL_SPP ? g->max_spp : l->cfg.min_decision_spp;
  if (g->max_spp && l->planned_end > g->max_spp) l->planned_end = g->max_spp;
  *out = l;
  return CV_OK;
}

int cv_pass_loop_set_param(cv_pass_loop *l, const char *name, double value, cv_error *err) {
  if (!l) return cv_error_set(err, CV_EINVAL, NULL, 0, "pass loop: none");
  return cv_analysis_set_param(l->analysis, name, value, err);
}

int cv_pass_loop_next(cv_pass_loop *l, uint32_t *begin, uint32_t *end) {
  if (!l) return 0;
  if (l->stop == CV_STOP_RUNNING && atomic_load(&l->cancelled)) l->stop = CV_STOP_CANCELLED;
  if (l->stop != CV_STOP_RUNNING) return 0;
  if (!l->started) {
    l->started = 1;
    l->start_time = cv__monotonic_seconds();
  }
  *begin = l->done_spp;
  *end = l->planned_end;
  return 1;
}

void cv_pass_loop_cancel(cv_pass_loop *l) {
  if (l) atomic_store(&l->cancelled, 1);
}

/* The goal's metric and its standard error from the last analysis. */
static double goal_value(const cv_pass_loop *l, const cv_estimator *e, double *se) {
  if (l->cfg.goal.metric == CV_GOAL_PERCENTILE)
    return cv_estimator_percentile(e, l->cfg.goal.p, se);
  return cv_estimator_relmse(e, se);
}

/* The slope s of E ~ n^-s over the recent passes with enough samples to
 * decide on (least squares in log-log), or 1 (variance alone) with fewer
 * than two. */
static double fitted_slope(const cv_pass_loop *l) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int k = 0;
  for (size_t i = l->num_history; i-- > 0 && k < 3;) {
    const cv_pass_record *r = &l->history[i];
    if (r->spp < l->cfg.min_decision_spp || !(r->goal_value > 0.0)) break;
    double x = log((double)r->spp), y = log(r->goal_value);
    sx += x;
    sy += y;
    sxx += x * x;
    sxy += x * y;
    k++;
  }
  if (k < 2) return 1.0;
  double den = (double)k * sxx - sx * sx;
  if (!(den > 0.0)) return 1.0;
  double s = -((double)k * sxy - sx * sy) / den;
  return s < MIN_SLOPE ? MIN_SLOPE : s > MAX_SLOPE ? MAX_SLOPE : s;
}

/* Plans the next pass after a record; sets l->stop if there is none. */
static void decide(cv_pass_loop *l, cv_pass_record *rec) {
  const cv_goal *g = &l->cfg.goal;
  uint32_t n = l->done_spp;
  double elapsed = cv__monotonic_seconds() - l->start_time;
  if (g->metric == CV_GOAL_SPP) {
    l->stop = CV_STOP_SAMPLE_CAP;
    return;
  }
  double upper =
      rec->goal_value + l->cfg.confidence_z * (isfinite(rec->goal_se) ? rec->goal_se : 0.0);
  if (n >= l->cfg.min_decision_spp && upper <= g->max) {
    l->stop = CV_STOP_GOAL_MET;
    return;
  }
  if (g->max_spp && n >= g->max_spp) {
    l->stop = CV_STOP_SAMPLE_CAP;
    return;
  }
  if (g->max_seconds > 0.0 && elapsed >= g->max_seconds) {
    l->stop = CV_STOP_TIME_CAP;
    return;
  }
  /* Predicted samples to reach aim * goal with the margin the stop rule
   * needs: the upper bound, not the value, has to get there. */
  double target = l->cfg.aim * g->max;
  double value = upper > 0.0 ? upper : rec->goal_value;
  double want = (double)n;
  if (value > 0.0 && isfinite(value)) want = (double)n * pow(value / target, 1.0 / fitted_slope(l));
  rec->predicted_spp = want < 4294967295.0 ? (uint32_t)ceil(want) : UINT32_MAX;
  double lo = (double)n * (1.0 + MIN_GROWTH), hi = (double)n * MAX_GROWTH;
  double next = want < lo ? lo : want > hi ? hi : want;
  if (next < (double)l->cfg.min_decision_spp) next = (double)l->cfg.min_decision_spp;
  if (g->max_spp && next > (double)g->max_spp) next = (double)g->max_spp;
  if (g->max_seconds > 0.0 && l->samples_per_second > 0.0) {
    /* What the time left buys at the last pass's rate, minus this pass's
     * analysis time again. */
    double left = g->max_seconds - elapsed - rec->denoise_seconds - rec->estimate_seconds;
    double pixels = (double)l->cfg.width * (double)l->cfg.height;
    double affordable = (double)n + (left > 0.0 ? left * l->samples_per_second / pixels : 0.0);
    if (next > affordable) next = floor(affordable);
    if (next < (double)n + 1.0) {
      l->stop = CV_STOP_TIME_CAP;
      return;
    }
  }
  l->planned_end = (uint32_t)ceil(next);
  if (l->planned_end <= n) l->planned_end = n + 1;
}

static int push_record(cv_pass_loop *l, const cv_pass_record *r);

int cv_pass_loop_restore(cv_pass_loop *l, const cv_pass_record *records, size_t count,
                         uint32_t planned_end, cv_error *err) {
  if (!l || l->started || l->num_history)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "pass loop: restore only into a new loop");
  uint32_t done = 0;
  for (size_t i = 0; i < count; i++) {
    if (records[i].spp <= done)
      return cv_error_set(err, CV_EINVAL, NULL, 0,
                          "pass loop: restored pass %zu at %u spp does not follow %u spp", i + 1,
                          records[i].spp, done);
    done = records[i].spp;
  }
  if (planned_end <= done)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "pass loop: the pass to render ends at %u spp, not after %u", planned_end,
                        done);
  for (size_t i = 0; i < count; i++)
    if (push_record(l, &records[i]))
      return cv_error_set(err, CV_ENOMEM, NULL, 0, "pass loop: no memory for the history");
  l->done_spp = done;
  l->planned_end = planned_end;
  l->started = 1;
  /* The clock goes on from where the job's history ends. */
  l->start_time = cv__monotonic_seconds() - (count ? records[count - 1].seconds : 0.0);
  if (count && records[count - 1].render_seconds > 0.0) {
    uint32_t before = count >= 2 ? records[count - 2].spp : 0;
    l->samples_per_second = (double)(done - before) * (double)l->cfg.width * (double)l->cfg.height /
                            records[count - 1].render_seconds;
  }
  return CV_OK;
}

uint32_t cv_pass_loop_planned_end(const cv_pass_loop *l) { return l ? l->planned_end : 0; }

static int push_record(cv_pass_loop *l, const cv_pass_record *r) {
  if (cv_array_reserve((void **)&l->history, &l->history_capacity, l->num_history + 1,
                       sizeof *l->history))
    return CV_ENOMEM;
  l->history[l->num_history++] = *r;
  return CV_OK;
}

int cv_pass_loop_finish(cv_pass_loop *l, const cv_moments *merged, double render_seconds,
                        cv_error *err) {
  if (!l || !merged) return cv_error_set(err, CV_EINVAL, NULL, 0, "pass loop: no moments");
  if (l->stop != CV_STOP_RUNNING || !l->started)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "pass loop: no pass is planned");
  if (merged->width != l->cfg.width || merged->height != l->cfg.height)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "pass loop: merged buffer is %dx%d, the job is %dx%d", merged->width,
                        merged->height, l->cfg.width, l->cfg.height);
  cv_film_free(&l->film);
  l->have_film = 0;
  int rc = cv_film_from_moments(&l->film, merged, err);
  if (rc) return rc;
  l->have_film = 1;
  rc = cv_analysis_run(l->analysis, &l->film, err);
  if (rc) return rc;
  uint32_t pass_spp = l->planned_end - l->done_spp;
  l->done_spp = l->planned_end;
  if (render_seconds > 0.0)
    l->samples_per_second =
        (double)pass_spp * (double)l->cfg.width * (double)l->cfg.height / render_seconds;

  const cv_estimator *e = cv_analysis_estimator(l->analysis);
  cv_pass_record r;
  memset(&r, 0, sizeof r);
  r.spp = l->done_spp;
  r.render_seconds = render_seconds;
  r.denoise_seconds = cv_analysis_denoise_seconds(l->analysis);
  r.estimate_seconds = cv_analysis_estimate_seconds(l->analysis);
  r.relmse = cv_estimator_relmse(e, &r.relmse_se);
  r.p90 = cv_estimator_percentile(e, 0.90, &r.p90_se);
  r.p95 = cv_estimator_percentile(e, 0.95, &r.p95_se);
  r.p99 = cv_estimator_percentile(e, 0.99, &r.p99_se);
  r.goal_value = goal_value(l, e, &r.goal_se);
  if (atomic_load(&l->cancelled))
    l->stop = CV_STOP_CANCELLED;
  else
    decide(l, &r);
  r.seconds = cv__monotonic_seconds() - l->start_time;
  rc = push_record(l, &r);
  if (rc) return cv_error_set(err, rc, NULL, 0, "pass loop: no memory for the history");
  return CV_OK;
}

cv_stop_reason cv_pass_loop_stop_reason(const cv_pass_loop *l) {
  return l ? l->stop : CV_STOP_RUNNING;
}
const cv_goal *cv_pass_loop_goal(const cv_pass_loop *l) { return l ? &l->cfg.goal : NULL; }
size_t cv_pass_loop_history(const cv_pass_loop *l, const cv_pass_record **records) {
  if (records) *records = l ? l->history : NULL;
  return l ? l->num_history : 0;
}
const cv_film *cv_pass_loop_film(const cv_pass_loop *l) {
  return l && l->have_film ? &l->film : NULL;
}
const float *cv_pass_loop_denoised(const cv_pass_loop *l) {
  return l && l->have_film ? cv_analysis_denoised(l->analysis) : NULL;
}
const cv_analysis *cv_pass_loop_analysis(const cv_pass_loop *l) { return l ? l->analysis : NULL; }

void cv_pass_loop_release(cv_pass_loop *l) {
  if (!l) return;
  cv_analysis_release(l->analysis);
  cv_film_free(&l->film);
  free(l->history);
  free(l);
}
