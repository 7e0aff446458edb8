/* cv_jobs.h: the daemon's render jobs from submission to result: the same
 * pass loop as `converge render` (cv_pass_loop.h), its passes rendered by
 * the farm's workers (cv_farm.h) and analysed (denoise, estimate, decide)
 * on a thread of its own, so the coordinator keeps serving workers and
 * HTTP while a pass is analysed. Every job, pass, unit and result is kept
 * in the store (cv_store.h) and the merged frame is checkpointed after
 * every farm pass (written and synced on the analysis thread, from a
 * snapshot when the farm merges on), so a restarted daemon resumes each
 * unfinished job from its last checkpoint and decides exactly as it would
 * have.
 *
 * Driven from the daemon's loop: cv_jobs_poll applies what the analysis
 * thread finished. Not thread-safe otherwise (one loop thread). */
#ifndef CV_JOBS_H
#define CV_JOBS_H

#include "cv_error.h"
#include "cv_farm.h"
#include "cv_job_spec.h"
#include "cv_store.h"
#include "cv_worker_server.h"

#include <jansson.h>
#include <stdint.h>

typedef struct cv_jobs cv_jobs;

typedef struct cv_jobs_config {
  const char *state_dir;   /* outputs under STATE/jobs/, built-in scene files under STATE/scenes/ */
  cv_farm *farm;           /* borrowed */
  cv_store *store;         /* borrowed */
  const char *denoiser;    /* NULL: the default */
  int analysis_threads;    /* 0: all cores */
  uint64_t max_job_pixels; /* width x height of a submitted job; 0: no limit */
} cv_jobs_config;

/* *out is new (cv_jobs_free); takes the farm's pass and unit callbacks. */
int cv_jobs_new(const cv_jobs_config *config, cv_jobs **out, cv_error *err);

/* Waits for the analysis in progress, then frees everything. */
void cv_jobs_free(cv_jobs *jobs);

/* Resolves spec->scene (a built-in name, or the hex hash of a scene the
 * farm has), stores the job (whole or not at all) and starts it; *id is
 * its id, never reused. CV_ELIMIT for a job over max_job_pixels (checked
 * first: nothing is allocated or stored for it), CV_ENOTFOUND for an
 * unknown scene, CV_EINVAL for a job the farm refuses, CV_EIO for the
 * store, each with err. */
int cv_jobs_submit(cv_jobs *jobs, const cv_job_spec *spec, uint64_t *id, cv_error *err);

/* At start: the store's scenes back into the farm, its finished jobs back
 * for the API, and every unfinished job started again from its checkpoint
 * (or from the start without one); *resumed counts those. A job that
 * cannot resume (its scene is gone) is marked failed with the reason; that
 * is not an error here. */
int cv_jobs_resume(cv_jobs *jobs, size_t *resumed, cv_error *err);

/* Applies finished analyses (next pass, or done with its outputs written),
 * and flushes the recorded units to the store about once a second. */
void cv_jobs_poll(cv_jobs *jobs, uint64_t now_ms);

/* Cancels a job that is not finished: the farm stops handing out its
 * units; leased[0..*count) are the ones out on workers (send UNIT_CANCEL).
 * CV_ENOTFOUND, or CV_EINVAL (finished already), with err. */
int cv_jobs_cancel(cv_jobs *jobs, uint64_t id, cv_unit *leased, size_t max, size_t *count,
                   cv_error *err);

/* The job as the API shows it: id, state, spec, progress, samples/s, ETA,
 * passes (each analysed pass' estimate and timings), outputs. NULL for an
 * unknown id. New reference. */
json_t *cv_jobs_json(const cv_jobs *jobs, uint64_t id, int with_passes);

/* Ids of up to max jobs, oldest first; returns how many there are. */
size_t cv_jobs_ids(const cv_jobs *jobs, uint64_t *ids, size_t max);

/* The path of a finished job's output ("exr", "png": the preview exists
 * after the first analysed pass), or NULL with a message in why. */
const char *cv_jobs_output(const cv_jobs *jobs, uint64_t id, const char *kind, char *why,
                           size_t why_size);

/* The unfinished job of the same normal form as spec (a resumed
 * `converged --run-job`), or 0. */
uint64_t cv_jobs_find_unfinished(const cv_jobs *jobs, const cv_job_spec *spec);

/* 1 while a job is neither done, cancelled nor failed. */
int cv_jobs_active(const cv_jobs *jobs, uint64_t id);

/* The worker server's event (cv_worker_server_on_worker): the store's
 * workers table, and whose units are whose. */
void cv_jobs_worker_event(cv_jobs *jobs, const cv_worker_info *info, int connected);

/* Totals for /metrics. */
typedef struct cv_jobs_totals {
  size_t jobs, active, done, failed, cancelled;
  uint64_t passes_analysed, units_recorded;
} cv_jobs_totals;
void cv_jobs_get_totals(const cv_jobs *jobs, cv_jobs_totals *out);

#endif
