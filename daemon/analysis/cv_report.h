/* cv_report.h: a job's result as JSON (jansson): the goal, the stop
 * reason, the per-pass history and the estimate of the last pass with its
 * percentile curve. The CLI writes it beside the EXR (or on stdout); the
 * HTTP API serves the same object. */
#ifndef CV_REPORT_H
#define CV_REPORT_H

#include "cv_estimate.h"
#include "cv_pass_loop.h"

#include <jansson.h>

/* The estimate of one analysed image: relmse (+ se), p50..p99.9 (+ se),
 * blocks, outliers, noisy_relmse and "curve": [[p, RelSE], ...] on a
 * logit-spaced p grid. New reference (json_decref), NULL on no memory or
 * no run. */
json_t *cv_report_estimate(const cv_estimator *e);

/* One pass record as a JSON object. New reference. */
json_t *cv_report_pass(const cv_pass_record *r);

/* The whole job: goal, stop_reason, spp, seconds, passes [...], estimate
 * {...}. New reference. */
json_t *cv_report_job(const cv_pass_loop *loop);

#endif
