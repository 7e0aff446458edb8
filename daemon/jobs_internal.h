/* jobs_internal.h: what the files of the daemon's jobs share (jobs.c: the
 * loop, the analysis thread, submitting; jobs_resume.c: back from the
 * store after a restart; jobs_read.c: the jobs as the API shows them).
 * Internal (cv__ names); see cv_jobs.h for the threads' rules. */
#ifndef CV_JOBS_INTERNAL_H
#define CV_JOBS_INTERNAL_H

#include "cv_jobs.h"
#include "cv_merge.h"
#include "cv_pass_loop.h"

#include <pthread.h>

typedef enum job_state {
  JOB_QUEUED, /* no unit merged yet */
  JOB_RUNNING,
  JOB_ANALYSING,
  JOB_DONE,
  JOB_CANCELLED,
  JOB_FAILED,
} job_state;

extern const char *const cv__job_state_names[];

typedef struct job {
  uint64_t id;
  cv_job_spec spec;
  job_state state;
  cv_pass_loop *loop;
  cv_pass_record *history; /* the loop thread's copy of the loop's history */
  size_t num_history;
  uint32_t planned_end; /* the pass being rendered ends here */
  uint32_t spp_merged;  /* every pixel has this many (a farm pass boundary) */
  uint32_t resumed_spp; /* samples the job had when this process took it */
  cv_stop_reason stop;
  char error[CV_ERROR_MESSAGE_MAX];
  int64_t created_ms, finished_ms; /* wall clock */
  double run_started;              /* monotonic: this process began rendering it */
  double pass_started;             /* monotonic: the pass being rendered began */
  int has_preview, has_result;
  char dir[4200];
  /* The analysis thread's in and out. */
  const cv_moments *frame;
  const cv_merge *checkpoint; /* to write first, or NULL */
  uint32_t checkpoint_pass;
  /* A mid-pass checkpoint for the analysis thread to write (a snapshot it
   * owns; under cv_jobs.mu): the newest replaces one not yet written. */
  cv_merge *pending_checkpoint;
  uint32_t pending_pass, pending_spp;
  double render_seconds;
  int analysis_rc;
  char analysis_error[CV_ERROR_MESSAGE_MAX + 300];
  int more;
  uint32_t next_end;
} job;

typedef struct worker_row {
  uint64_t session;
  int64_t row;
  uint64_t units;
} worker_row;

struct cv_jobs {
  cv_jobs_config cfg;
  char state_dir[4096];
  job **jobs;
  size_t num_jobs, cap_jobs;
  /* The analysis thread. */
  pthread_t thread;
  int thread_started;
  pthread_mutex_t mu;
  pthread_cond_t wake;
  job **queue, **done;
  size_t num_queue, num_done, cap_lists;
  job **checkpoints; /* jobs with a pending_checkpoint, oldest first */
  size_t num_checkpoints;
  int quit;
  /* Units merged and not yet in the store. */
  cv_store_unit *units;
  size_t num_units, cap_units;
  uint64_t last_flush_ms;
  worker_row *workers;
  size_t num_workers, cap_workers;
  uint64_t passes_analysed, units_recorded;
};

/* Wall-clock Unix milliseconds (the store's times). */
int64_t cv__wall_ms(void);
job *cv__job_find(const cv_jobs *js, uint64_t id);
int cv__job_finished(const job *j);
/* STATE/jobs/ID/name. */
void cv__job_path(const job *j, const char *name, char *out, size_t size);
/* The job's store row as it stands; a failure is logged. */
void cv__job_store_logged(cv_jobs *js, const job *j);
/* Hands the job's whole pass (frame) to the analysis thread. */
void cv__job_queue_analysis(cv_jobs *js, job *j, const cv_moments *frame);
/* spec->scene (a built-in name or a hash the farm has) into its hash. */
int cv__job_resolve_scene(cv_jobs *js, cv_job_spec *spec, cv_error *err);
/* Room for one more job. */
int cv__jobs_reserve(cv_jobs *js, cv_error *err);
/* A job in memory with its pass loop, not in the list nor the farm. */
int cv__job_new(cv_jobs *js, const cv_job_spec *spec, uint64_t id, job **out, cv_error *err);
void cv__job_drop(job *j);

#endif
