/* cv_store.h: the coordinator's sqlite database: the scenes it was given,
 * its jobs and their states, every finished pass of a job, the work units
 * workers completed and the worker connections. A restarted coordinator
 * reads its unfinished jobs back from here.
 *
 * One file, schema version 1 (PRAGMA user_version), opened in WAL mode with
 * synchronous=NORMAL: a crash of the process loses nothing committed; a
 * power loss or OS crash may lose the last few committed transactions, never
 * the database's consistency. Foreign keys are enforced; a writer held up by
 * another connection waits up to 5 s before failing.
 *
 * A cv_store is one sqlite connection: use it from one thread at a time
 * (the caller serialises). Every function returns 0 or a negative CV_E*
 * code with err filled: CV_EINVAL for a bad argument or a row the schema
 * refuses, CV_ENOTFOUND for a missing row (including a unit or pass whose
 * job does not exist), CV_EIO for a file that cannot be opened, read,
 * written or locked, CV_EPARSE for a file that is not a database or is
 * corrupt, CV_EUNSUPPORTED for a database of a newer converge or of another
 * program, CV_ENOMEM, CV_EINTERNAL for anything else sqlite reports. err's
 * source is the database's path.
 *
 * Walks (cv_store_*_each) call their callback once per row; strings in the
 * row are borrowed until the callback returns (NULL for SQL NULL). The
 * callback may call other functions of the store, including updating the
 * row it was given (cv_store_job_update inside cv_store_jobs_each), but not
 * start the same walk again (CV_EINVAL). A non-zero return stops the walk,
 * which returns that value.
 *
 * uint64_t values (ids, byte counts) are stored as sqlite's signed 64-bit
 * integers: values above INT64_MAX are refused with CV_EINVAL. */
#ifndef CV_STORE_H
#define CV_STORE_H

#include "cv_error.h"
#include "cv_pass_loop.h"

#include <stddef.h>
#include <stdint.h>

#define CV_STORE_SCHEMA_VERSION 1

typedef struct cv_store cv_store;

/* Opens (creating if absent) the database at path; ":memory:" is a private
 * in-memory database (not WAL: nothing to recover). Creates the tables in
 * one transaction if the file is new. Refuses, with a message naming path,
 * a file that is not a sqlite database (CV_EPARSE), one of a newer schema
 * version or another program's database (CV_EUNSUPPORTED), one that
 * cannot be opened or set to WAL (CV_EIO). *out is new (cv_store_close). */
int cv_store_open(const char *path, cv_store **out, cv_error *err);

/* Closes the database (rolling back a transaction left open) and frees s;
 * NULL is allowed. */
void cv_store_close(cv_store *s);

/* A scene given to the coordinator, by the hex hash of its contents. */
typedef struct cv_store_scene {
  const char *hash_hex; /* required */
  const char *entry;    /* the file to load inside the scene, NULL = none */
  const char *path;     /* where the coordinator keeps it, NULL = none */
  uint64_t bytes;
  const char *name; /* NULL = none */
  int64_t created_ms;
} cv_store_scene;

/* Records a scene (strings borrowed). The same hash again is a no-op that
 * keeps the first record and returns CV_OK: the hash names the contents. */
int cv_store_scene_put(cv_store *s, const cv_store_scene *scene, cv_error *err);

/* Non-zero stops the walk and is returned. */
typedef int (*cv_store_scene_cb)(void *user, const cv_store_scene *scene);

/* The scenes, in the order they were first recorded. */
int cv_store_scenes_each(cv_store *s, cv_store_scene_cb cb, void *user, cv_error *err);

/* A job. state is one of "queued", "running", "analysing", "done",
 * "cancelled", "failed". In a walk, strings are borrowed during the
 * callback; NULL for SQL NULL. */
typedef struct cv_store_job {
  uint64_t id;
  const char *spec_json; /* the job as submitted */
  const char *state;
  uint32_t spp_done, planned_end;
  const char *stop_reason; /* NULL = none yet */
  const char *error;       /* NULL = none */
  int64_t created_ms;
  int64_t finished_ms; /* 0 = not finished (stored as NULL) */
} cv_store_job;

/* Records a new job (strings borrowed) with spp_done and planned_end 0 and
 * no stop reason, error or finish time; *id is its id, greater than every
 * id this file ever gave, deleted jobs' included. */
int cv_store_job_insert(cv_store *s, const char *spec_json, const char *state, int64_t created_ms,
                        uint64_t *id, cv_error *err);

/* Updates everything but id, spec and created_ms of job->id (strings
 * borrowed). CV_ENOTFOUND for an unknown id. */
int cv_store_job_update(cv_store *s, const cv_store_job *job, cv_error *err);

/* Deletes a job with its passes and units. CV_ENOTFOUND for an unknown id. */
int cv_store_job_delete(cv_store *s, uint64_t id, cv_error *err);

typedef int (*cv_store_job_cb)(void *user, const cv_store_job *job);

/* Jobs oldest first; unfinished_only: state queued, running or analysing. */
int cv_store_jobs_each(cv_store *s, int unfinished_only, cv_store_job_cb cb, void *user,
                       cv_error *err);

/* Records pass number pass (1-based) of job_id: planned_end is the sample
 * count the pass was planned to reach, r (borrowed) its record. Replacing
 * an existing (job, pass) row is allowed: a pass re-analysed after a
 * restart. Doubles are stored bit-exact; NaN is stored as NULL and read
 * back as NaN. CV_ENOTFOUND if the job does not exist. */
int cv_store_pass_put(cv_store *s, uint64_t job_id, uint32_t pass, uint32_t planned_end,
                      const cv_pass_record *r, cv_error *err);

/* r is borrowed during the callback. */
typedef int (*cv_store_pass_cb)(void *user, uint32_t pass, uint32_t planned_end,
                                const cv_pass_record *r);

/* The passes of job_id in pass order (none for an unknown job). */
int cv_store_passes_each(cv_store *s, uint64_t job_id, cv_store_pass_cb cb, void *user,
                         cv_error *err);

/* A work unit a worker completed: samples [spp_begin, spp_end) of the tile
 * [x0, x0 + w) x [y0, y0 + h). */
typedef struct cv_store_unit {
  uint64_t unit_id, job_id;
  int64_t worker; /* a cv_store_worker_connected row, 0 = unknown */
  uint32_t x0, y0, w, h, spp_begin, spp_end;
  int64_t done_ms;
} cv_store_unit;

/* Records count units (borrowed) in one transaction (a savepoint inside
 * cv_store_transaction): all or none. A (job_id, unit_id) already recorded
 * is left as it is, so re-recording a unit after a restart is harmless.
 * CV_ENOTFOUND (nothing recorded) if a unit's job or worker row does not
 * exist. */
int cv_store_units_put(cv_store *s, const cv_store_unit *units, size_t count, cv_error *err);

/* The number of units recorded for job_id. */
int cv_store_units_count(cv_store *s, uint64_t job_id, uint64_t *count, cv_error *err);

/* Records a worker connection (strings borrowed, NULL allowed) with 0
 * units done; *row is its id, for cv_store_worker_disconnected and
 * cv_store_unit.worker, never reused. */
int cv_store_worker_connected(cv_store *s, const char *name, const char *peer, uint32_t cores,
                              int64_t connected_ms, int64_t *row, cv_error *err);

/* Records the end of connection row. CV_ENOTFOUND for an unknown row. */
int cv_store_worker_disconnected(cv_store *s, int64_t row, int64_t disconnected_ms,
                                 uint64_t units_done, cv_error *err);

/* Runs fn(user, err) inside one transaction (BEGIN IMMEDIATE .. COMMIT):
 * a job and its first state are stored whole or not at all. If fn returns
 * non-zero, everything it did is rolled back and its value is returned
 * (fn fills err). Nests: inside another transaction (or fn) it is a
 * savepoint, rolled back alone; the outermost COMMIT makes it durable. */
int cv_store_transaction(cv_store *s, int (*fn)(void *user, cv_error *err), void *user,
                         cv_error *err);

#endif
