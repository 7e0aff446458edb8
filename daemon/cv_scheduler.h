/* cv_scheduler.h: the coordinator's scheduler. Jobs -> passes -> work units
 * (tile x sample range); units are leased to workers, leases are renewed by
 * heartbeats, the units of a dead or stalled worker are handed out again,
 * late duplicates are told apart, several jobs share the farm by priority.
 *
 * Pure: no I/O, no threads, no clock. The caller passes now in milliseconds
 * (any monotonic origin) and serialises the calls.
 *
 * A pass's units are a fixed function of (image size, tile, pass sample
 * range, samples per unit), never of the workers, so merging each tile's
 * units in sample-range order gives bit-identical buffers whatever the
 * number of workers and failures. Workers of different speeds are served
 * fairly by asking for as many units as they have free slots.
 *
 * Unit ids start at 1, are unique across the scheduler and increase in
 * creation order; worker ids start at 1 (0 means "none").
 *
 * Costs, with J jobs, n units in a job's pass, L leased units, W workers
 * holding units, P passes of live jobs: next O(k (J + log n + log L) + W) for
 * k units, never a scan of the units (a per-job cursor plus a min-heap of
 * handed-back units); a lookup by unit id O(log P); heartbeat
 * O(c (log P + log L)); expire O(log n + log L + W) per expired unit, and
 * worker_lost the same per unit held, release the same for its one unit;
 * complete O(log P + log L + W); cancel_job O(n + P). Memory: 24 bytes per
 * unit of a current pass, 4 more reserved for its re-queue slot, plus 24 per
 * leased unit. */
#ifndef CV_SCHEDULER_H
#define CV_SCHEDULER_H

#include "cv_error.h"

#include <stddef.h>
#include <stdint.h>

#define CV_SCHEDULER_MAX_LEASE_MS 86400000u  /* one day */
#define CV_SCHEDULER_MAX_PASS_UNITS 4194304u /* ~100 MB of unit state */

typedef struct cv_scheduler cv_scheduler;

/* One work unit: samples [spp_begin, spp_end) of every pixel of the tile
 * [x0, x0 + tile_w) x [y0, y0 + tile_h) (edge tiles cropped) of pass number
 * pass (0 = the job's first) of job job_id. */
typedef struct cv_unit {
  uint64_t unit_id, job_id;
  uint32_t pass;
  uint32_t x0, y0, tile_w, tile_h;
  uint32_t spp_begin, spp_end;
  uint64_t holder; /* the worker holding its lease when the unit was read, 0 if none */
} cv_unit;

typedef enum {
  CV_UNIT_ACCEPTED = 0,  /* first completion: the caller merges it */
  CV_UNIT_DUPLICATE = 1, /* already complete: the caller drops it */
  CV_UNIT_UNKNOWN = 2,   /* no such unit, or its job is cancelled: dropped */
} cv_unit_outcome;

/* A job's counts: pass (number of the current pass; 0 also before the first,
 * when units is 0), its units by state, and over the job's life the units
 * handed back to pending (expired or lost) and the duplicate completions. */
typedef struct cv_scheduler_job_stats {
  uint32_t pass;
  size_t units, pending, leased, done;
  uint64_t reassigned, duplicates;
} cv_scheduler_job_stats;

/* A new, empty scheduler whose leases last lease_ms (1..CV_SCHEDULER_MAX_LEASE_MS)
 * from each next or heartbeat; *out is new (cv_scheduler_free). */
int cv_scheduler_new(uint32_t lease_ms, cv_scheduler **out, cv_error *err);

/* Frees s and everything it holds; NULL is allowed. */
void cv_scheduler_free(cv_scheduler *s);

/* Adds a job with no pass yet; higher priority is served first. width and
 * height 1..16384, tile 8..256, samples_per_unit 1..4096; a job id already
 * in s is CV_EINVAL. */
int cv_scheduler_add_job(cv_scheduler *s, uint64_t job_id, int priority, uint32_t width,
                         uint32_t height, uint32_t tile, uint32_t samples_per_unit, cv_error *err);

/* Creates the job's next pass: for every tile in row-major order, the sample
 * ranges [b, min(b + samples_per_unit, spp_end)) from spp_begin. Refused
 * (CV_EINVAL) if the current pass is not done, if spp_begin is not the
 * current pass's end (the first pass may begin anywhere), or if the range is
 * empty; CV_ENOTFOUND for an unknown job; CV_ELIMIT above
 * CV_SCHEDULER_MAX_PASS_UNITS units. The previous pass's unit state is freed. */
int cv_scheduler_start_pass(cv_scheduler *s, uint64_t job_id, uint32_t spp_begin, uint32_t spp_end,
                            cv_error *err);

/* Leases up to max pending units to worker_id (nonzero) until now_ms +
 * lease_ms, writing them to out (caller-owned, max entries): from the
 * highest-priority job with pending units that does not exclude the
 * worker (cv_scheduler_exclude), round-robin unit by unit among jobs of
 * equal priority, lowest unit id first within a job. Returns how
 * many (fewer also if memory runs out). */
size_t cv_scheduler_next(cv_scheduler *s, uint64_t worker_id, uint64_t now_ms, cv_unit *out,
                         size_t max);

/* Hands worker_id no more units of job_id (it could not render them; its
 * units held now stay leased until they come back). Returns 0 (also if it
 * was excluded already), CV_ENOTFOUND for an unknown job, CV_ENOMEM. */
int cv_scheduler_exclude(cv_scheduler *s, uint64_t job_id, uint64_t worker_id, cv_error *err);

/* Renews until now_ms + lease_ms the leases of those of unit_ids (borrowed,
 * count entries) that worker_id holds; the others are ignored. */
void cv_scheduler_heartbeat(cv_scheduler *s, uint64_t worker_id, const uint64_t *unit_ids,
                            size_t count, uint64_t now_ms);

/* Hands back to pending every unit whose lease ended at or before now_ms
 * (its worker is presumed stalled). Returns how many. */
size_t cv_scheduler_expire(cv_scheduler *s, uint64_t now_ms);

/* The jobs of the units worker_id holds, each once, into job_ids[0..max);
 * returns how many it listed (at most max). */
size_t cv_scheduler_held_jobs(const cv_scheduler *s, uint64_t worker_id, uint64_t *job_ids,
                              size_t max);

/* Hands back to pending every unit worker_id holds. Returns how many. */
size_t cv_scheduler_worker_lost(cv_scheduler *s, uint64_t worker_id);

/* Hands unit_id back to pending at once if worker_id holds its lease (the
 * worker could not render it: the unit goes to the next request, lowest id
 * first, and counts as reassigned). Returns 0, or CV_ENOTFOUND if worker_id
 * does not hold it (a late report: the lease expired, the unit is done, its
 * job cancelled), changing nothing. */
int cv_scheduler_release(cv_scheduler *s, uint64_t unit_id, uint64_t worker_id);

/* Records a unit's result from worker_id. The first completion is accepted
 * whoever sends it, even of a unit never leased or leased to another
 * (results are deterministic); unit_out (may be NULL) is then filled. If
 * another worker held the unit it no longer does: call cv_scheduler_holder
 * first to know whom to send UNIT_CANCEL. */
cv_unit_outcome cv_scheduler_complete(cv_scheduler *s, uint64_t unit_id, uint64_t worker_id,
                                      cv_unit *unit_out);

/* 1 when every unit of the job's current pass is complete, 0 if not or if
 * no pass has started, CV_ENOTFOUND for an unknown job. */
int cv_scheduler_pass_done(const cv_scheduler *s, uint64_t job_id);

/* Removes the job (cancelled or finished); its later completions are
 * UNKNOWN. Writes to leased_out (caller-owned, may be NULL if max is 0) the
 * first max of its leased units in id order, so the caller can cancel them
 * on their workers, and returns how many were leased (possibly > max). */
size_t cv_scheduler_cancel_job(cv_scheduler *s, uint64_t job_id, cv_unit *leased_out, size_t max);

/* Fills *out (caller-owned) with the job's counts; CV_ENOTFOUND if unknown. */
int cv_scheduler_job_stats_get(const cv_scheduler *s, uint64_t job_id, cv_scheduler_job_stats *out);

/* The unit unit_id if it is still to be done (pending or leased) in a live
 * job's current pass: fills out and returns 0; else CV_ENOTFOUND. Lets a
 * caller check a result against its unit before cv_scheduler_complete. */
int cv_scheduler_unit(const cv_scheduler *s, uint64_t unit_id, cv_unit *out);

/* The worker id holding unit_id under lease, 0 if none. */
uint64_t cv_scheduler_holder(const cv_scheduler *s, uint64_t unit_id);

#endif
