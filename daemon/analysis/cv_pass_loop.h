/* cv_pass_loop.h: a render job's passes: plan the pass -> (the caller
 * renders its samples and merges them) -> denoise -> estimate -> decide.
 * The local `converge render` drives it in-process; the coordinator drives
 * the same object from its scheduler, rendering each pass on workers. It
 * holds no scene and does no I/O: it sees merged moments only.
 *
 * Passes cover every pixel with samples [begin, end) of its one sample
 * sequence, so a job's image is the same whatever the passes were. The
 * first decision waits for min_decision_spp samples (METHOD.md 8: the
 * estimate is unreliable below 16 spp, below 64 for a denoiser that reads
 * the variance, as the built-in ones do); later pass sizes come from the
 * observed fall of the error with samples, aimed just below the goal
 * (the stop rule's upper bound at 0.95 of it) so a job stops near it
 * instead of a doubling past it. */
#ifndef CV_PASS_LOOP_H
#define CV_PASS_LOOP_H

#include "cv_analysis.h"
#include "cv_error.h"
#include "cv_film.h"
#include "cv_goal.h"
#include "cv_moments.h"

#include <stddef.h>
#include <stdint.h>

typedef struct cv_pass_loop_config {
  int width, height;
  cv_goal goal;
  const char *denoiser;      /* NULL = the default */
  int threads;               /* denoise threads, 0 = all cores */
  uint32_t min_decision_spp; /* 0 = 64 */
  double aim;                /* passes aim at aim * goal; 0 = 0.95 */
  double confidence_z;       /* stop when value + z se <= goal; 0 = 2, < 0 = none */
} cv_pass_loop_config;

/* One pass, as the job's history records it. */
typedef struct cv_pass_record {
  uint32_t spp;          /* samples per pixel after the pass */
  double seconds;        /* since the first pass was planned */
  double render_seconds; /* this pass: rendering (as reported), denoising, estimating */
  double denoise_seconds, estimate_seconds;
  double relmse, relmse_se;
  double p90, p90_se, p95, p95_se, p99, p99_se;
  double goal_value, goal_se; /* the goal's metric (relmse for a fixed-spp job) */
  uint32_t predicted_spp;     /* total spp predicted to meet the goal; 0 = unknown */
} cv_pass_record;

typedef struct cv_pass_loop cv_pass_loop;

/* A new loop; checks the goal (cv_goal_validate) and makes the analysis.
 * *out is new. */
int cv_pass_loop_new(const cv_pass_loop_config *config, cv_pass_loop **out, cv_error *err);

/* Parameters of the analysis ("denoiser.NAME", "estimator.NAME"). */
int cv_pass_loop_set_param(cv_pass_loop *loop, const char *name, double value, cv_error *err);

/* The next pass: samples [*begin, *end) of every pixel. Returns 1 if there
 * is one to render, 0 when the job has stopped. */
int cv_pass_loop_next(cv_pass_loop *loop, uint32_t *begin, uint32_t *end);

/* After the caller merged the planned pass: `merged` holds samples
 * [0, end) of the whole image. Denoises, estimates, records the pass and
 * decides (stop or plan the next). render_seconds is the pass's render
 * time, for the history and the time cap's predictions. */
int cv_pass_loop_finish(cv_pass_loop *loop, const cv_moments *merged, double render_seconds,
                        cv_error *err);

/* Puts a new loop where an interrupted job was (the daemon after a
 * restart): records[0..count) are its analysed passes, oldest first (spp
 * increasing, copied; the last one's spp is where the analysis stands);
 * planned_end the end of the pass it was rendering (> done_spp).
 * The next cv_pass_loop_next returns [done_spp, planned_end), and the
 * decisions after it are the ones the job would have made: the same
 * history, the same analysis. Only before the first cv_pass_loop_next.
 * Returns 0, or CV_EINVAL / CV_ENOMEM with err. */
int cv_pass_loop_restore(cv_pass_loop *loop, const cv_pass_record *records, size_t count,
                         uint32_t planned_end, cv_error *err);

/* The end of the pass being rendered (or the last one, once stopped). */
uint32_t cv_pass_loop_planned_end(const cv_pass_loop *loop);

/* Stops the job at the next decision point (any thread). */
void cv_pass_loop_cancel(cv_pass_loop *loop);

cv_stop_reason cv_pass_loop_stop_reason(const cv_pass_loop *loop);
const cv_goal *cv_pass_loop_goal(const cv_pass_loop *loop);

/* The history, oldest first (borrowed until the next finish). */
size_t cv_pass_loop_history(const cv_pass_loop *loop, const cv_pass_record **records);

/* The last finished pass's film, denoised colour and analysis (borrowed
 * until the next finish; NULL before the first). */
const cv_film *cv_pass_loop_film(const cv_pass_loop *loop);
const float *cv_pass_loop_denoised(const cv_pass_loop *loop);
const cv_analysis *cv_pass_loop_analysis(const cv_pass_loop *loop);

void cv_pass_loop_release(cv_pass_loop *loop);

#endif
