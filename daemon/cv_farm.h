/* cv_farm.h: the coordinator's jobs as the worker connections see them:
 * scenes by hash, jobs cut into passes and units (cv_scheduler.h), results
 * checked against the unit they answer and merged in order (cv_merge.h).
 * No sockets and no clock of its own (the caller passes now in ms), so the
 * whole flow is testable without a network.
 *
 * A job runs to its sample count in passes of pass_spp (the checkpoint
 * interval) and then waits, done; the daemon's pass loop (cv_jobs.h)
 * decides from the denoised estimate whether to extend it. */
#ifndef CV_FARM_H
#define CV_FARM_H

#include "cv_error.h"
#include "cv_moments.h"
#include "cv_wire.h"

#include <stddef.h>
#include <stdint.h>

typedef struct cv_farm cv_farm;

/* A new farm whose units are leased for lease_ms. *out is new
 * (cv_farm_free). */
int cv_farm_new(uint32_t lease_ms, cv_farm **out, cv_error *err);

void cv_farm_free(cv_farm *f);

/* Registers the scene file at path (borrowed; the farm keeps a copy of the
 * string) under the wire entry (its extension selects the worker's loader;
 * "scene.tar/PATH" for an archive, PROTOCOL.md): hashes it (SHA-256) into
 * hash. Returns 0, CV_EIO (with err), CV_EINVAL (a bad entry: empty, an
 * empty component, one starting with '.'). */
int cv_farm_add_scene(cv_farm *f, const char *path, const char *entry,
                      unsigned char hash[CV_WIRE_HASH_BYTES], cv_error *err);

/* Registers the built-in scene name ("cornell-box"), which travels as a
 * file NAME.builtin holding the name (PROTOCOL.md), written into dir.
 * Returns 0, CV_ENOTFOUND (no such built-in scene), CV_EIO (with err). */
int cv_farm_add_builtin_scene(cv_farm *f, const char *dir, const char *name,
                              unsigned char hash[CV_WIRE_HASH_BYTES], cv_error *err);

/* The registered scene of hash: its path (borrowed) and size, or NULL. */
const char *cv_farm_scene_path(const cv_farm *f, const unsigned char hash[CV_WIRE_HASH_BYTES],
                               uint64_t *size);

typedef struct cv_farm_job_spec {
  uint64_t id; /* 0: the farm numbers it; else this id (the daemon's store numbers its jobs) */
  unsigned char scene_hash[CV_WIRE_HASH_BYTES]; /* a registered scene */
  const char *scene_options;                    /* JSON text, borrowed (copied) */
  uint32_t width, height;
  uint64_t seed;
  uint16_t max_depth, rr_start_depth;
  uint8_t strategy;
  uint32_t spp;      /* samples per pixel to render (cv_farm_extend_job raises it) */
  uint32_t pass_spp; /* samples per pass, the checkpoint interval (the last may be shorter) */
  uint32_t tile;     /* tile side, 8..256 */
  uint32_t unit_spp; /* samples per unit, 1..4096 */
  int priority;
} cv_farm_job_spec;

/* The defaults of a job (one place for the command line and the HTTP API):
 * 256x256, seed 1, depth 8, roulette from 3, tiles 32, units of 64 spp,
 * passes of 64, priority 0; no scene and no sample count. */
void cv_farm_job_spec_default(cv_farm_job_spec *spec);

/* Adds a job and starts its first pass; *job_id is its id (spec->id, or
 * the next free one from 1). Returns 0 or CV_EINVAL (also: the id is taken)
 * / CV_ENOTFOUND / CV_ENOMEM with err. */
int cv_farm_add_job(cv_farm *f, const cv_farm_job_spec *spec, uint64_t *job_id, cv_error *err);

/* cv_farm_add_job for a job that was interrupted: its frame so far (merged,
 * taken whatever the result: e.g. read from a checkpoint) must hold the same
 * samples in every tile, a pass boundary, and match the spec's size; the job
 * goes on from there, so no completed pass is rendered again. */
typedef struct cv_merge cv_merge;
int cv_farm_resume_job(cv_farm *f, const cv_farm_job_spec *spec, cv_merge *merged, uint64_t *job_id,
                       cv_error *err);

/* Called when a job's pass is complete, before the next one starts: the
 * moment to checkpoint (merge is borrowed, whole at spp samples). */
typedef void (*cv_farm_pass_cb)(void *user, uint64_t job_id, uint32_t pass, uint32_t spp,
                                const cv_merge *merge);
void cv_farm_on_pass(cv_farm *f, cv_farm_pass_cb cb, void *user);

/* A job that is done (every sample of its spec merged) and not cancelled
 * goes on to spp samples (> its count now) in further passes: the pass
 * loop asked for more. Returns 0, CV_ENOTFOUND, or CV_EINVAL with err. */
int cv_farm_extend_job(cv_farm *f, uint64_t job_id, uint32_t spp, cv_error *err);

/* Called for every unit result merged (the daemon records its units).
 * unit is borrowed for the call. */
typedef struct cv_unit cv_unit;
typedef void (*cv_farm_unit_cb)(void *user, const cv_unit *unit, uint64_t worker_id);
void cv_farm_on_unit(cv_farm *f, cv_farm_unit_cb cb, void *user);

/* A worker is connected (authenticated): it counts among those who could
 * render a job until cv_farm_worker_lost. Asking for units joins too.
 * Returns 0, CV_EINVAL for id 0, CV_ENOMEM. */
int cv_farm_worker_joined(cv_farm *f, uint64_t worker_id);

/* Up to max units for the worker, as the UNIT_ASSIGN messages to send
 * (none of a job that excludes it, see CV_FARM_WORKER_STRIKES). */
size_t cv_farm_next(cv_farm *f, uint64_t worker_id, uint64_t now_ms, cv_msg_unit_assign *out,
                    size_t max);

void cv_farm_heartbeat(cv_farm *f, uint64_t worker_id, const uint64_t *unit_ids, size_t count,
                       uint64_t now_ms);

/* Hands out again the units whose lease ran out; returns how many. */
size_t cv_farm_expire(cv_farm *f, uint64_t now_ms);

/* How many different workers may die on one job before it fails instead
 * of being handed to the next: a scene that crashes the renderer would
 * otherwise take down every worker of the farm in turn, and one restarted
 * by its service manager again on the same unit. A crash the worker
 * reports (UNIT_FAILED with CV_ECRASHED: its renderer process died) is
 * near certain to be the scene's doing; a worker that disconnects holding
 * units may have been stopped or lost its network, so it takes one more. */
#define CV_FARM_CRASH_WORKERS 2
#define CV_FARM_LOST_WORKERS 3

/* The worker's connection is gone: its units go back to pending. dropped:
 * it went without saying BYE (a crash, a kill, the network); each job it
 * held units of then counts it, and one that reaches
 * CV_FARM_LOST_WORKERS such workers fails ("N workers disconnected while
 * rendering its units ..."). A job that it was the last live worker able
 * to render fails too (as in cv_farm_unit_failed). The units other workers
 * held of jobs that failed come back in leased[0..max) for UNIT_CANCEL.
 * Returns how many there were (possibly > max). */
size_t cv_farm_worker_lost(cv_farm *f, uint64_t worker_id, int dropped, cv_unit *leased,
                           size_t max);

/* A UNIT_RESULT from the worker. A result that does not match its unit's
 * tile and sample range, or whose pixels are bad, is a protocol error
 * (CV_EPARSE/CV_EINVAL with err: close that connection); a duplicate or a
 * result for a finished or unknown job is dropped (0, *merged = 0). When
 * the unit had been handed out again to another worker, *cancel_holder is
 * that worker's id (send it UNIT_CANCEL), else 0. */
int cv_farm_result(cv_farm *f, uint64_t worker_id, const cv_msg_unit_result *r, int *merged,
                   uint64_t *cancel_holder, cv_error *err);

/* A worker that fails this many units of a job in a row (UNIT_FAILED, no
 * merged result of its own between) gets no more units of it: one failure
 * can be the worker's trouble of the moment, a few in a row mean it cannot
 * render that job (a scene too big for its memory, a driver, a missing
 * file), while other workers may. */
#define CV_FARM_WORKER_STRIKES 3

/* A UNIT_FAILED from the worker: the unit goes back to pending at once (to
 * the next request) and is a strike of the worker on its job. The job
 * fails when no live worker is left that could render it (each has
 * CV_FARM_WORKER_STRIKES): a scene that does not load, a camera refused,
 * fails after that many reports from each worker. A code of CV_ECRASHED
 * (the worker's renderer died on the unit) also counts the worker among
 * the job's crashes: at CV_FARM_CRASH_WORKERS different workers the job
 * fails with that message. It is then taken out of
 * the scheduler like a cancelled one (no more units, late results dropped),
 * its status says failed with this message (borrowed, copied; if empty,
 * code's name), the job-failed callback is called, and the units of the
 * job that workers still held come back in leased[0..max) for UNIT_CANCEL,
 * *count saying how many there were (possibly > max; 0 while the job goes
 * on). Returns 0, or CV_ENOTFOUND (with err) when the worker does not hold
 * the unit -- a late report (the lease expired, the unit is done, the job
 * cancelled or failed), to be ignored; nothing changes then. */
int cv_farm_unit_failed(cv_farm *f, uint64_t worker_id, uint64_t unit_id, int code,
                        const char *message, cv_unit *leased, size_t max, size_t *count,
                        cv_error *err);

/* Called once when a job fails (cv_farm_unit_failed, cv_farm_worker_lost),
 * after the farm has taken it out of the scheduler; message is borrowed for
 * the call (the last unit failure's). */
typedef void (*cv_farm_job_failed_cb)(void *user, uint64_t job_id, const char *message);
void cv_farm_on_job_failed(cv_farm *f, cv_farm_job_failed_cb cb, void *user);

typedef struct cv_farm_job_status {
  int done;            /* every sample merged */
  int cancelled;       /* cv_farm_cancel_job: no more units are handed out */
  int failed;          /* no live worker could render it: ended as if cancelled */
  uint32_t spp;        /* the job's sample count */
  uint32_t spp_merged; /* every pixel has at least this many */
  uint32_t pass;       /* 1-based */
  uint64_t units_merged, duplicates, reassigned;
  uint32_t unit_failures;    /* UNIT_FAILED reports counted against it, over its life */
  uint32_t workers_excluded; /* workers given no more of its units (CV_FARM_WORKER_STRIKES) */
  /* Non-finite samples (NaN, Inf) the workers rejected in its merged units
   * and its resumed frame: counted per pixel on the wire, never merged. */
  uint64_t rejected_samples;
  /* Why it failed (the message of the unit failure that failed it), "" if
   * it has not. */
  char error[CV_WIRE_TEXT_MAX + 1];
} cv_farm_job_status;

/* CV_ENOTFOUND for an unknown job. */
int cv_farm_job_status_get(const cv_farm *f, uint64_t job_id, cv_farm_job_status *out);

/* The ids of up to max jobs, oldest first; returns how many there are. */
size_t cv_farm_job_ids(const cv_farm *f, uint64_t *ids, size_t max);

/* Cancels a job that is not done: its units are no longer handed out and
 * late results are dropped. The units that were leased come back in
 * leased[0..max) (their holders are to be sent UNIT_CANCEL); *count says
 * how many there were. Returns 0, CV_ENOTFOUND, or CV_EINVAL (done,
 * cancelled or failed already, with err). */
int cv_farm_cancel_job(cv_farm *f, uint64_t job_id, cv_unit *leased, size_t max, size_t *count,
                       cv_error *err);

/* The job's merged frame (borrowed; changes as results merge); NULL once
 * released (cv_farm_release_frame). */
const cv_moments *cv_farm_job_frame(const cv_farm *f, uint64_t job_id);

/* Frees the merged frame of a job that has ended (done with nothing more
 * to come, cancelled or failed): a daemon runs job after job, and each
 * frame is 168 bytes a pixel (350 MB at 2 megapixels). Its status keeps
 * its sample count; cv_farm_job_frame is NULL and cv_farm_extend_job
 * refuses after it. Returns 0, CV_ENOTFOUND, or CV_EINVAL for a job still
 * rendering. */
int cv_farm_release_frame(cv_farm *f, uint64_t job_id);

#endif
