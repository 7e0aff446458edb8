/* time_vs_error.h: what bench/time_vs_error.c measures, as rows (one per
 * measurement, the CSV's rows) and percentile curves, shared by the
 * measuring code (time_vs_error.c) and the writers of the CSV and the SVG
 * plots (time_vs_error_out.c). */
#ifndef CV_TIME_VS_ERROR_H
#define CV_TIME_VS_ERROR_H

#include "cv_error.h"

#include <stddef.h>
#include <stdint.h>

typedef enum tve_kind {
  TVE_FIXED = 0, /* a fixed-spp render of the doubling series */
  TVE_ORACLE,    /* the check render at the oracle's count */
  TVE_PASS,      /* one pass of a goal-driven run */
  TVE_STOP,      /* a goal-driven run at its stop */
} tve_kind;

enum { TVE_GOALS = 2 }; /* goal 0: mean relMSE, goal 1: p95 */

typedef struct tve_row {
  tve_kind kind;
  const char *scene; /* static (the reference table) */
  int size;
  int goal;          /* 0, 1, or -1 (fixed rows) */
  double goal_value; /* NAN for fixed rows */
  uint64_t seed;
  int pass; /* 1-based pass of a goal run; 0 otherwise */
  uint32_t spp;
  double seconds;        /* wall: see the CSV's column docs (README) */
  double render_seconds; /* rendering only */
  double denoise_seconds, estimate_seconds;
  double true_noisy_relmse, true_noisy_p95, true_relmse, true_p95, true_p95_raw;
  double est_noisy_relmse, est_relmse, est_relmse_se, est_p95, est_p95_se;
  int met;          /* the goal's true error within the goal: 0/1, -1 n/a */
  const char *stop; /* cv_stop_reason_name, or "" */
  double oracle_spp, oracle_seconds, spp_ratio, seconds_ratio; /* NAN: n/a */
  double tile_rank; /* rank correlation of the error map's 16x16 tiles with the truth */
} tve_row;

#define TVE_CURVE_POINTS 41

/* The estimated and the true percentile curve of one fixed render's
 * denoised image, at logit-spaced p (as cv_report's curve). */
typedef struct tve_curve {
  const char *scene;
  uint32_t spp;
  double p[TVE_CURVE_POINTS], est[TVE_CURVE_POINTS], truth[TVE_CURVE_POINTS];
} tve_curve;

typedef struct tve_results {
  tve_row *rows;
  size_t count, cap;
  tve_curve *curves;
  size_t num_curves, cap_curves;
} tve_results;

/* Appends a copy of r. CV_ENOMEM. */
int tve_add_row(tve_results *res, const tve_row *r);
int tve_add_curve(tve_results *res, const tve_curve *c);
void tve_results_free(tve_results *res);

/* <dir>/time_vs_error.csv and <dir>/curves.csv. CV_EIO with err. */
int tve_write_csv(const tve_results *res, const char *dir, cv_error *err);

/* Reads back what tve_write_csv wrote (appending to res), for --replot.
 * CV_EIO, CV_EPARSE (with the line), CV_ENOMEM. */
int tve_read_csv(tve_results *res, const char *dir, cv_error *err);

/* <dir>/error_vs_seconds.svg, <dir>/estimated_vs_true.svg and
 * <dir>/percentiles.svg. CV_EIO with err. */
int tve_write_plots(const tve_results *res, const char *dir, cv_error *err);

#endif
