/* cv_goal.h: what a user asks of a render: an error goal on the denoised
 * image (mean relMSE, or a percentile of the per pixel-channel relative
 * squared error), or a fixed sample count, with optional sample and time
 * caps; and why a job ended. Parsed from the CLI's short form and from the
 * job spec's JSON. */
#ifndef CV_GOAL_H
#define CV_GOAL_H

#include "cv_error.h"

#include <stddef.h>
#include <stdint.h>

typedef enum cv_goal_metric {
  CV_GOAL_SPP = 0,    /* no error goal: render max_spp samples */
  CV_GOAL_RELMSE,     /* estimated mean relMSE <= max */
  CV_GOAL_PERCENTILE, /* estimated p-quantile of RelSE <= max */
} cv_goal_metric;

typedef struct cv_goal {
  cv_goal_metric metric;
  double p;           /* CV_GOAL_PERCENTILE: in (0, 1) */
  double max;         /* the bound on the metric (> 0) */
  uint32_t max_spp;   /* sample cap (required for CV_GOAL_SPP); 0 = none */
  double max_seconds; /* time cap; 0 = none */
} cv_goal;

typedef enum cv_stop_reason {
  CV_STOP_RUNNING = 0,
  CV_STOP_GOAL_MET,
  CV_STOP_SAMPLE_CAP, /* also: a fixed sample count reached */
  CV_STOP_TIME_CAP,
  CV_STOP_CANCELLED,
} cv_stop_reason;

/* Static names: "running", "goal met", "sample cap", "time cap", "cancelled". */
const char *cv_stop_reason_name(cv_stop_reason r);

/* The CLI form: "relmse=0.002", "p95=0.01", "p99.9=0.05" (percentile in
 * (0, 100)). Sets metric, p and max; leaves the caps. CV_EINVAL with a
 * message saying what was wrong. */
int cv_goal_parse(const char *text, cv_goal *goal, cv_error *err);

/* The job spec form: {"metric":"relmse","max":0.002} or
 * {"metric":"percentile","p":0.95,"max":0.01}, each with optional
 * "max_spp" and "max_seconds"; unknown fields are refused. Fills the whole
 * goal. CV_EPARSE / CV_EINVAL with a message. */
int cv_goal_parse_json(const char *json, cv_goal *goal, cv_error *err);

/* Checks a goal's ranges (the parsers call it). */
int cv_goal_validate(const cv_goal *goal, cv_error *err);

/* "relmse<=0.002", "p95<=0.01" or "64 spp", plus caps; always terminated. */
void cv_goal_format(const cv_goal *goal, char *buf, size_t size);

#endif
