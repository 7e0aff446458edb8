/* report.c: results as JSON (cv_report.h). */
#include "cv_report.h"

#include <math.h>

/* JSON has no NaN or Inf: an unknown number is null. */
static json_t *number(double v) { return isfinite(v) ? json_real(v) : json_null(); }

/* Percentiles in the report and the plot's probabilities: logit-spaced
 * from 0.5% to 99.95%, plus the usual round ones. */
static const double named_p[] = {0.5, 0.9, 0.95, 0.99, 0.999};
static const char *const named_key[] = {"p50", "p90", "p95", "p99", "p99.9"};
#define CURVE_POINTS 41

json_t *cv_report_estimate(const cv_estimator *e) {
  double se;
  double relmse = cv_estimator_relmse(e, &se);
  if (!isfinite(relmse)) return NULL;
  json_t *o = json_object();
  if (!o) return NULL;
  json_object_set_new(o, "relmse", number(relmse));
  json_object_set_new(o, "relmse_se", number(se));
  json_t *pct = json_object();
  for (size_t i = 0; i < sizeof named_p / sizeof named_p[0]; i++) {
    double pse, q = cv_estimator_percentile(e, named_p[i], &pse);
    json_t *entry = json_pack("{s:o, s:o}", "value", number(q), "se", number(pse));
    json_object_set_new(pct, named_key[i], entry);
  }
  json_object_set_new(o, "percentiles", pct);
  json_object_set_new(o, "blocks", json_integer((json_int_t)cv_estimator_blocks(e)));
  json_object_set_new(o, "outliers", json_integer((json_int_t)cv_estimator_outliers(e)));
  json_object_set_new(o, "noisy_relmse", number(cv_estimator_noisy_relmse(e)));
  double p[CURVE_POINTS], x[CURVE_POINTS];
  for (int i = 0; i < CURVE_POINTS; i++) {
    /* logit from -5.3 (0.5%) to 7.6 (99.95%) */
    double t = -5.3 + (7.6 + 5.3) * (double)i / (CURVE_POINTS - 1);
    p[i] = 1.0 / (1.0 + exp(-t));
  }
  json_t *curve = json_array();
  if (cv_estimator_curve(e, p, CURVE_POINTS, x) == 0)
    for (int i = 0; i < CURVE_POINTS; i++)
      json_array_append_new(curve, json_pack("[o, o]", number(p[i]), number(x[i])));
  json_object_set_new(o, "curve", curve);
  return o;
}

json_t *cv_report_pass(const cv_pass_record *r) {
  json_t *o = json_object();
  if (!o) return NULL;
  json_object_set_new(o, "spp", json_integer(r->spp));
  json_object_set_new(o, "seconds", number(r->seconds));
  json_object_set_new(o, "render_seconds", number(r->render_seconds));
  json_object_set_new(o, "denoise_seconds", number(r->denoise_seconds));
  json_object_set_new(o, "estimate_seconds", number(r->estimate_seconds));
  json_object_set_new(o, "relmse", number(r->relmse));
  json_object_set_new(o, "relmse_se", number(r->relmse_se));
  json_object_set_new(o, "p90", number(r->p90));
  json_object_set_new(o, "p90_se", number(r->p90_se));
  json_object_set_new(o, "p95", number(r->p95));
  json_object_set_new(o, "p95_se", number(r->p95_se));
  json_object_set_new(o, "p99", number(r->p99));
  json_object_set_new(o, "p99_se", number(r->p99_se));
  json_object_set_new(o, "goal_value", number(r->goal_value));
  json_object_set_new(o, "goal_se", number(r->goal_se));
  json_object_set_new(o, "predicted_spp",
                      r->predicted_spp ? json_integer(r->predicted_spp) : json_null());
  return o;
}

json_t *cv_report_job(const cv_pass_loop *loop) {
  json_t *o = json_object();
  if (!o) return NULL;
  char goal[256];
  const cv_goal *g = cv_pass_loop_goal(loop);
  cv_goal_format(g, goal, sizeof goal);
  json_object_set_new(o, "goal", json_string(goal));
  json_object_set_new(o, "stop_reason",
                      json_string(cv_stop_reason_name(cv_pass_loop_stop_reason(loop))));
  json_object_set_new(o, "denoiser",
                      json_string(cv_analysis_denoiser_name(cv_pass_loop_analysis(loop))));
  const cv_pass_record *h;
  size_t n = cv_pass_loop_history(loop, &h);
  json_object_set_new(o, "spp", json_integer(n ? h[n - 1].spp : 0));
  json_object_set_new(o, "seconds", number(n ? h[n - 1].seconds : 0.0));
  json_t *passes = json_array();
  for (size_t i = 0; i < n; i++) json_array_append_new(passes, cv_report_pass(&h[i]));
  json_object_set_new(o, "passes", passes);
  json_t *est = n ? cv_report_estimate(cv_analysis_estimator(cv_pass_loop_analysis(loop))) : NULL;
  json_object_set_new(o, "estimate", est ? est : json_null());
  /* How many pixel-channels of the last pass had a zero variance the
   * analysis did not believe (variance_trust.h): a user seeing most of an
   * image here knows its light is still being found. */
  json_object_set_new(
      o, "untrusted_zero_variance",
      json_integer((json_int_t)cv_analysis_untrusted_zeros(cv_pass_loop_analysis(loop))));
  return o;
}
