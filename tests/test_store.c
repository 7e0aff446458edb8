/* test_store.c: the coordinator's sqlite database (daemon/cv_store.h), on
 * real files in a temporary folder. The schema is created in WAL mode;
 * jobs, passes (every double bit-exact, NaN as NULL), scenes, units and
 * workers round-trip and survive a reopen; job ids are never reused; a
 * failed transaction leaves nothing, nested ones roll back alone; garbage,
 * newer and foreign files are refused with a message naming them; walks stop
 * when their callback says so. Prints the time of one 10000-unit batch. */
#include "cv_store.h"
#include "cv_test.h"
#include "test_util.h"

#include <float.h>
#include <math.h>
#include <sqlite3.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

static char dir[512];

static const char *file_path(char *out, size_t size, const char *name) {
  int n = snprintf(out, size, "%s/%s", dir, name);
  ASSERT_TRUE(n > 0 && (size_t)n < size);
  return out;
}

static cv_store *open_ok(const char *path) {
  cv_store *s = NULL;
  cv_error err;
  cv_error_clear(&err);
  int rc = cv_store_open(path, &s, &err);
  if (rc != CV_OK) {
    char buf[800];
    CV_FAIL("cv_store_open(%s): %s", path, cv_error_format(&err, buf, sizeof buf));
  }
  ASSERT_TRUE(s != NULL);
  return s;
}

/* A second, plain sqlite connection: what the file holds, not what the
 * store says it holds. */
static sqlite3 *raw_open(const char *path) {
  sqlite3 *db;
  if (sqlite3_open_v2(path, &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, NULL) != SQLITE_OK)
    CV_FAIL("sqlite3_open_v2(%s): %s", path, sqlite3_errmsg(db));
  return db;
}

static int64_t raw_int(const char *path, const char *sql) {
  sqlite3 *db = raw_open(path);
  sqlite3_stmt *st;
  if (sqlite3_prepare_v2(db, sql, -1, &st, NULL) != SQLITE_OK)
    CV_FAIL("%s: %s", sql, sqlite3_errmsg(db));
  if (sqlite3_step(st) != SQLITE_ROW) CV_FAIL("%s: no row: %s", sql, sqlite3_errmsg(db));
  int64_t v = sqlite3_column_int64(st, 0);
  sqlite3_finalize(st);
  sqlite3_close(db);
  return v;
}

static void raw_text(const char *path, const char *sql, char *out, size_t size) {
  sqlite3 *db = raw_open(path);
  sqlite3_stmt *st;
  if (sqlite3_prepare_v2(db, sql, -1, &st, NULL) != SQLITE_OK)
    CV_FAIL("%s: %s", sql, sqlite3_errmsg(db));
  if (sqlite3_step(st) != SQLITE_ROW) CV_FAIL("%s: no row", sql);
  const char *t = (const char *)sqlite3_column_text(st, 0);
  snprintf(out, size, "%s", t ? t : "(null)");
  sqlite3_finalize(st);
  sqlite3_close(db);
}

static void raw_exec(const char *path, const char *sql) {
  sqlite3 *db = raw_open(path);
  char *msg = NULL;
  if (sqlite3_exec(db, sql, NULL, NULL, &msg) != SQLITE_OK) CV_FAIL("%s: %s", sql, msg);
  sqlite3_close(db);
}

static double now_seconds(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* ---- collecting walks ---- */

#define MAX_JOBS 16

typedef struct job_copy {
  uint64_t id;
  char spec[128], state[16], stop_reason[32], error[64];
  int has_stop_reason, has_error;
  uint32_t spp_done, planned_end;
  int64_t created_ms, finished_ms;
} job_copy;

typedef struct jobs_seen {
  job_copy job[MAX_JOBS];
  int count;
  int stop_after; /* 0 = never */
} jobs_seen;

static int collect_job(void *user, const cv_store_job *job) {
  jobs_seen *seen = user;
  ASSERT_TRUE(seen->count < MAX_JOBS);
  ASSERT_TRUE(job->spec_json && job->state);
  job_copy *c = &seen->job[seen->count++];
  memset(c, 0, sizeof *c);
  c->id = job->id;
  snprintf(c->spec, sizeof c->spec, "%s", job->spec_json);
  snprintf(c->state, sizeof c->state, "%s", job->state);
  c->has_stop_reason = job->stop_reason != NULL;
  if (job->stop_reason) snprintf(c->stop_reason, sizeof c->stop_reason, "%s", job->stop_reason);
  c->has_error = job->error != NULL;
  if (job->error) snprintf(c->error, sizeof c->error, "%s", job->error);
  c->spp_done = job->spp_done;
  c->planned_end = job->planned_end;
  c->created_ms = job->created_ms;
  c->finished_ms = job->finished_ms;
  return seen->stop_after && seen->count == seen->stop_after ? 42 : 0;
}

static jobs_seen walk_jobs(cv_store *s, int unfinished_only) {
  jobs_seen seen = {0};
  ASSERT_OK(cv_store_jobs_each(s, unfinished_only, collect_job, &seen, NULL));
  return seen;
}

#define MAX_PASSES 8

typedef struct passes_seen {
  uint32_t pass[MAX_PASSES], planned_end[MAX_PASSES];
  cv_pass_record rec[MAX_PASSES];
  int count;
} passes_seen;

static int collect_pass(void *user, uint32_t pass, uint32_t planned_end, const cv_pass_record *r) {
  passes_seen *seen = user;
  ASSERT_TRUE(seen->count < MAX_PASSES);
  seen->pass[seen->count] = pass;
  seen->planned_end[seen->count] = planned_end;
  seen->rec[seen->count++] = *r;
  return 0;
}

static passes_seen walk_passes(cv_store *s, uint64_t job) {
  passes_seen seen = {0};
  ASSERT_OK(cv_store_passes_each(s, job, collect_pass, &seen, NULL));
  return seen;
}

static uint64_t units_of(cv_store *s, uint64_t job) {
  uint64_t n = 0;
  ASSERT_OK(cv_store_units_count(s, job, &n, NULL));
  return n;
}

/* ---- schema ---- */

static void test_schema(void) {
  char path[600], mode[32];
  file_path(path, sizeof path, "schema.db");
  cv_store *s = open_ok(path);
  /* Asked of a second connection while the store is open, then after. */
  raw_text(path, "PRAGMA journal_mode", mode, sizeof mode);
  ASSERT_TRUE(strcmp(mode, "wal") == 0);
  ASSERT_EQ(raw_int(path, "PRAGMA user_version"), CV_STORE_SCHEMA_VERSION);
  ASSERT_EQ(raw_int(path,
                    "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name IN"
                    " ('scenes', 'jobs', 'passes', 'units', 'workers')"),
            5);
  cv_store_close(s);
  raw_text(path, "PRAGMA journal_mode", mode, sizeof mode);
  ASSERT_TRUE(strcmp(mode, "wal") == 0);
  /* Opening an existing database neither fails nor recreates it. */
  raw_exec(path, "INSERT INTO jobs(spec, state, created_ms) VALUES('{}', 'done', 1)");
  s = open_ok(path);
  ASSERT_EQ(walk_jobs(s, 0).count, 1);
  cv_store_close(s);

  /* The unfinished walk is served by the partial index. */
  sqlite3 *db = raw_open(path);
  sqlite3_stmt *st;
  ASSERT_EQ(sqlite3_prepare_v2(db,
                               "EXPLAIN QUERY PLAN SELECT id FROM jobs WHERE state IN"
                               " ('queued','running','analysing') ORDER BY id",
                               -1, &st, NULL),
            SQLITE_OK);
  int uses_index = 0;
  while (sqlite3_step(st) == SQLITE_ROW)
    if (strstr((const char *)sqlite3_column_text(st, 3), "jobs_unfinished")) uses_index = 1;
  sqlite3_finalize(st);
  sqlite3_close(db);
  ASSERT_TRUE(uses_index);

  /* In memory: no WAL, but the same schema. */
  s = open_ok(":memory:");
  uint64_t id;
  ASSERT_OK(cv_store_job_insert(s, "{}", "queued", 1, &id, NULL));
  ASSERT_EQ(id, 1);
  cv_store_close(s);
}

/* ---- jobs ---- */

static void test_jobs(void) {
  char path[600];
  file_path(path, sizeof path, "jobs.db");
  cv_store *s = open_ok(path);
  uint64_t id[4];
  ASSERT_OK(cv_store_job_insert(s, "{\"spp\":1}", "queued", 1000, &id[0], NULL));
  ASSERT_OK(cv_store_job_insert(s, "{\"spp\":2}", "running", 1001, &id[1], NULL));
  ASSERT_OK(cv_store_job_insert(s, "{\"spp\":3}", "queued", 1002, &id[2], NULL));
  ASSERT_OK(cv_store_job_insert(s, "{\"spp\":4}", "analysing", 1003, &id[3], NULL));
  for (int i = 1; i < 4; i++) ASSERT_TRUE(id[i] > id[i - 1]);

  jobs_seen seen = walk_jobs(s, 0);
  ASSERT_EQ(seen.count, 4);
  ASSERT_EQ(seen.job[2].id, id[2]);
  ASSERT_TRUE(strcmp(seen.job[2].spec, "{\"spp\":3}") == 0);
  ASSERT_TRUE(strcmp(seen.job[2].state, "queued") == 0);
  ASSERT_EQ(seen.job[2].spp_done, 0);
  ASSERT_EQ(seen.job[2].planned_end, 0);
  ASSERT_TRUE(!seen.job[2].has_stop_reason && !seen.job[2].has_error);
  ASSERT_EQ(seen.job[2].created_ms, 1002);
  ASSERT_EQ(seen.job[2].finished_ms, 0);

  /* Every updatable field; spec and created_ms stay. */
  cv_store_job j = {.id = id[1],
                    .spec_json = "ignored",
                    .state = "done",
                    .spp_done = 4000000000u,
                    .planned_end = 4000000001u,
                    .stop_reason = "goal met",
                    .error = NULL,
                    .created_ms = 99,
                    .finished_ms = (int64_t)1 << 50};
  ASSERT_OK(cv_store_job_update(s, &j, NULL));
  j.id = id[0];
  j.state = "failed";
  j.spp_done = 7;
  j.planned_end = 8;
  j.stop_reason = NULL;
  j.error = "worker crashed: \"bad\" scene";
  j.finished_ms = 5000;
  ASSERT_OK(cv_store_job_update(s, &j, NULL));

  seen = walk_jobs(s, 0);
  ASSERT_EQ(seen.count, 4);
  job_copy *c = &seen.job[1];
  ASSERT_EQ(c->id, id[1]);
  ASSERT_TRUE(strcmp(c->spec, "{\"spp\":2}") == 0);
  ASSERT_TRUE(strcmp(c->state, "done") == 0);
  ASSERT_EQ(c->spp_done, 4000000000u);
  ASSERT_EQ(c->planned_end, 4000000001u);
  ASSERT_TRUE(c->has_stop_reason && strcmp(c->stop_reason, "goal met") == 0);
  ASSERT_TRUE(!c->has_error);
  ASSERT_EQ(c->created_ms, 1001);
  ASSERT_EQ(c->finished_ms, (int64_t)1 << 50);
  c = &seen.job[0];
  ASSERT_TRUE(strcmp(c->state, "failed") == 0);
  ASSERT_TRUE(!c->has_stop_reason);
  ASSERT_TRUE(c->has_error && strcmp(c->error, "worker crashed: \"bad\" scene") == 0);

  /* Unfinished: queued, running, analysing only, oldest first. */
  seen = walk_jobs(s, 1);
  ASSERT_EQ(seen.count, 2);
  ASSERT_EQ(seen.job[0].id, id[2]);
  ASSERT_EQ(seen.job[1].id, id[3]);
  j.id = id[2];
  j.state = "cancelled";
  ASSERT_OK(cv_store_job_update(s, &j, NULL));
  seen = walk_jobs(s, 1);
  ASSERT_EQ(seen.count, 1);
  ASSERT_EQ(seen.job[0].id, id[3]);

  /* Unknown ids, bad states. */
  cv_error err;
  cv_error_clear(&err);
  j.id = id[3] + 100;
  cv_test_expect_error("update of an unknown job", cv_store_job_update(s, &j, &err), &err,
                       CV_ENOTFOUND, path, "no job", NULL, 0);
  cv_error_clear(&err);
  j.id = id[3];
  j.state = "paused";
  cv_test_expect_error("update to an unknown state", cv_store_job_update(s, &j, &err), &err,
                       CV_EINVAL, NULL, "paused", NULL, 0);
  uint64_t bad;
  cv_error_clear(&err);
  cv_test_expect_error("insert of an unknown state",
                       cv_store_job_insert(s, "{}", "Queued", 1, &bad, &err), &err, CV_EINVAL, NULL,
                       "Queued", NULL, 0);
  cv_error_clear(&err);
  cv_test_expect_error("delete of an unknown job", cv_store_job_delete(s, id[3] + 100, &err), &err,
                       CV_ENOTFOUND, NULL, "no job", NULL, 0);
  ASSERT_EQ(walk_jobs(s, 0).count, 4);

  /* Ids are never reused: delete the newest, reopen, insert. */
  ASSERT_OK(cv_store_job_delete(s, id[3], NULL));
  ASSERT_EQ(walk_jobs(s, 0).count, 3);
  cv_store_close(s);
  s = open_ok(path);
  uint64_t next;
  ASSERT_OK(cv_store_job_insert(s, "{}", "queued", 2000, &next, NULL));
  ASSERT_TRUE(next > id[3]);
  cv_store_close(s);
}

/* The restart pattern: requeue every unfinished job from inside the walk. */
static int requeue(void *user, const cv_store_job *job) {
  cv_store *s = user;
  cv_store_job j = *job;
  j.state = "queued";
  j.spp_done = 0;
  return cv_store_job_update(s, &j, NULL);
}

typedef struct tx_update {
  cv_store *s;
  const cv_store_job *job;
} tx_update;

static int finish_in_tx(void *user, cv_error *err) {
  tx_update *u = user;
  cv_store_job j = *u->job;
  j.state = "done";
  j.finished_ms = 77;
  int rc = cv_store_job_update(u->s, &j, err);
  cv_pass_record r = {.spp = 1};
  if (rc == CV_OK) rc = cv_store_pass_put(u->s, j.id, 1, 1, &r, err);
  return rc;
}

/* A transaction from inside a walk (finishing a job whole). */
static int finish_job(void *user, const cv_store_job *job) {
  tx_update u = {user, job};
  return cv_store_transaction(user, finish_in_tx, &u, NULL);
}

static int walk_again(void *user, const cv_store_job *job) {
  (void)job;
  cv_error err;
  cv_error_clear(&err);
  jobs_seen inner = {0};
  int rc = cv_store_jobs_each(user, 0, collect_job, &inner, &err);
  ASSERT_EQ(rc, CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "own callback") != NULL);
  return rc;
}

static void test_walks(void) {
  char path[600];
  file_path(path, sizeof path, "walks.db");
  cv_store *s = open_ok(path);
  uint64_t id;
  for (int i = 0; i < 5; i++)
    ASSERT_OK(cv_store_job_insert(s, "{}", i % 2 ? "running" : "analysing", i, &id, NULL));

  /* A non-zero return stops the walk and is returned. */
  jobs_seen seen = {.stop_after = 2};
  ASSERT_EQ(cv_store_jobs_each(s, 0, collect_job, &seen, NULL), 42);
  ASSERT_EQ(seen.count, 2);
  /* ... and the walk starts over next time. */
  ASSERT_EQ(walk_jobs(s, 0).count, 5);

  ASSERT_OK(cv_store_jobs_each(s, 1, requeue, s, NULL));
  seen = walk_jobs(s, 1);
  ASSERT_EQ(seen.count, 5);
  for (int i = 0; i < 5; i++) ASSERT_TRUE(strcmp(seen.job[i].state, "queued") == 0);

  ASSERT_EQ(cv_store_jobs_each(s, 0, walk_again, s, NULL), CV_EINVAL);
  ASSERT_EQ(walk_jobs(s, 0).count, 5);

  ASSERT_OK(cv_store_jobs_each(s, 1, finish_job, s, NULL));
  ASSERT_EQ(walk_jobs(s, 1).count, 0);
  seen = walk_jobs(s, 0);
  ASSERT_EQ(seen.count, 5);
  for (int i = 0; i < 5; i++) {
    ASSERT_TRUE(strcmp(seen.job[i].state, "done") == 0);
    ASSERT_EQ(seen.job[i].finished_ms, 77);
    ASSERT_EQ(walk_passes(s, seen.job[i].id).count, 1);
  }
  cv_store_close(s);
}

/* ---- passes ---- */

static int same_double(double a, double b) {
  return isnan(a) ? isnan(b) : memcmp(&a, &b, sizeof a) == 0;
}

static int same_record(const cv_pass_record *a, const cv_pass_record *b) {
  return a->spp == b->spp && a->predicted_spp == b->predicted_spp &&
         same_double(a->seconds, b->seconds) && same_double(a->render_seconds, b->render_seconds) &&
         same_double(a->denoise_seconds, b->denoise_seconds) &&
         same_double(a->estimate_seconds, b->estimate_seconds) &&
         same_double(a->relmse, b->relmse) && same_double(a->relmse_se, b->relmse_se) &&
         same_double(a->p90, b->p90) && same_double(a->p90_se, b->p90_se) &&
         same_double(a->p95, b->p95) && same_double(a->p95_se, b->p95_se) &&
         same_double(a->p99, b->p99) && same_double(a->p99_se, b->p99_se) &&
         same_double(a->goal_value, b->goal_value) && same_double(a->goal_se, b->goal_se);
}

static void test_passes(void) {
  char path[600];
  file_path(path, sizeof path, "passes.db");
  cv_store *s = open_ok(path);
  uint64_t job, other;
  ASSERT_OK(cv_store_job_insert(s, "{}", "running", 1, &job, NULL));
  ASSERT_OK(cv_store_job_insert(s, "{}", "running", 2, &other, NULL));

  /* Every field distinct, and the doubles a REAL column or a text round
   * trip would bend: -0.0, integral values, the smallest subnormal,
   * infinities, 0.1, 1/3. */
  cv_pass_record r1 = {.spp = 64,
                       .seconds = 1.0 / 3.0,
                       .render_seconds = 0.1,
                       .denoise_seconds = -0.0,
                       .estimate_seconds = 5e-324,
                       .relmse = 2.0,
                       .relmse_se = NAN,
                       .p90 = DBL_MAX,
                       .p90_se = DBL_MIN,
                       .p95 = INFINITY,
                       .p95_se = -INFINITY,
                       .p99 = 0.0123456789012345678,
                       .p99_se = 1e-300,
                       .goal_value = 3.0e8,
                       .goal_se = -7.25,
                       .predicted_spp = 4000000000u};
  cv_pass_record r2 = r1, r3 = r1;
  r2.spp = 128;
  r2.relmse_se = 0.5;
  r2.goal_se = NAN;
  r2.predicted_spp = 0;
  r3.spp = 256;
  /* Out of order on purpose: the walk is in pass order. */
  ASSERT_OK(cv_store_pass_put(s, job, 2, 128, &r2, NULL));
  ASSERT_OK(cv_store_pass_put(s, job, 1, 64, &r1, NULL));
  ASSERT_OK(cv_store_pass_put(s, other, 1, 32, &r3, NULL));

  passes_seen seen = walk_passes(s, job);
  ASSERT_EQ(seen.count, 2);
  ASSERT_EQ(seen.pass[0], 1);
  ASSERT_EQ(seen.planned_end[0], 64);
  ASSERT_EQ(seen.pass[1], 2);
  ASSERT_EQ(seen.planned_end[1], 128);
  ASSERT_TRUE(same_record(&seen.rec[0], &r1));
  ASSERT_TRUE(same_record(&seen.rec[1], &r2));
  ASSERT_TRUE(signbit(seen.rec[0].denoise_seconds));
  ASSERT_TRUE(isnan(seen.rec[0].relmse_se));
  ASSERT_TRUE(isnan(seen.rec[1].goal_se));
  /* NaN is NULL in the file, so SQL sees "unknown", not a number. */
  ASSERT_EQ(raw_int(path, "SELECT count(*) FROM passes WHERE relmse_se IS NULL"), 2);

  /* Replacing pass 2 (re-analysed after a restart). */
  cv_pass_record r2b = r2;
  r2b.relmse = 1.5;
  r2b.goal_se = 0.25;
  r2b.predicted_spp = 512;
  ASSERT_OK(cv_store_pass_put(s, job, 2, 160, &r2b, NULL));
  seen = walk_passes(s, job);
  ASSERT_EQ(seen.count, 2);
  ASSERT_EQ(seen.planned_end[1], 160);
  ASSERT_TRUE(same_record(&seen.rec[1], &r2b));
  ASSERT_TRUE(same_record(&seen.rec[0], &r1));

  ASSERT_EQ(walk_passes(s, other).count, 1);
  ASSERT_EQ(walk_passes(s, other + 100).count, 0);

  cv_error err;
  cv_error_clear(&err);
  cv_test_expect_error("a pass of an unknown job",
                       cv_store_pass_put(s, other + 100, 1, 1, &r1, &err), &err, CV_ENOTFOUND, path,
                       "no job", NULL, 0);
  cv_error_clear(&err);
  cv_test_expect_error("pass 0", cv_store_pass_put(s, job, 0, 1, &r1, &err), &err, CV_EINVAL, NULL,
                       "start at 1", NULL, 0);

  /* Deleting a job takes its passes with it. */
  ASSERT_OK(cv_store_job_delete(s, other, NULL));
  ASSERT_EQ(raw_int(path, "SELECT count(*) FROM passes"), 2);

  cv_store_close(s);
  s = open_ok(path);
  seen = walk_passes(s, job);
  ASSERT_EQ(seen.count, 2);
  ASSERT_TRUE(same_record(&seen.rec[0], &r1));
  ASSERT_TRUE(same_record(&seen.rec[1], &r2b));
  cv_store_close(s);
}

/* ---- units and workers ---- */

#define BATCH 10000

static void test_units_workers(void) {
  char path[600];
  file_path(path, sizeof path, "units.db");
  cv_store *s = open_ok(path);
  uint64_t job, job2;
  ASSERT_OK(cv_store_job_insert(s, "{}", "running", 1, &job, NULL));
  ASSERT_OK(cv_store_job_insert(s, "{}", "running", 2, &job2, NULL));
  int64_t w1, w2;
  ASSERT_OK(cv_store_worker_connected(s, "render-01", "10.0.0.5:40100", 32, 5000, &w1, NULL));
  ASSERT_OK(cv_store_worker_connected(s, NULL, NULL, 1, 5001, &w2, NULL));
  ASSERT_TRUE(w2 > w1 && w1 > 0);

  cv_store_unit *units = calloc(BATCH, sizeof *units);
  ASSERT_TRUE(units != NULL);
  for (uint32_t i = 0; i < BATCH; i++)
    units[i] = (cv_store_unit){.unit_id = i + 1,
                               .job_id = job,
                               .worker = i % 3 == 2 ? 0 : (i % 3 ? w2 : w1),
                               .x0 = (i % 100) * 16,
                               .y0 = (i / 100) * 16,
                               .w = 16,
                               .h = 16,
                               .spp_begin = 0,
                               .spp_end = 64,
                               .done_ms = 6000 + i};
  double t0 = now_seconds();
  ASSERT_OK(cv_store_units_put(s, units, BATCH, NULL));
  double t1 = now_seconds();
  printf("cv_store_units_put: %d units in %.1f ms\n", BATCH, 1e3 * (t1 - t0));
  ASSERT_EQ(units_of(s, job), BATCH);
  ASSERT_EQ(units_of(s, job2), 0);
  ASSERT_EQ(raw_int(path, "SELECT count(*) FROM units WHERE worker IS NULL"), BATCH / 3);
  ASSERT_EQ(raw_int(path,
                    "SELECT x0 + 1000 * y0 + 1000000 * spp_end FROM units"
                    " WHERE unit_id = 1234"),
            (1233 % 100) * 16 + 1000 * (1233 / 100) * 16 + 1000000 * 64);

  /* The same units again (as after a restart, with other values): ignored. */
  for (uint32_t i = 0; i < 100; i++) {
    units[i].done_ms = 99999;
    units[i].spp_end = 7;
  }
  units[100] = (cv_store_unit){.unit_id = 1, .job_id = job2, .w = 8, .h = 8, .spp_end = 4};
  ASSERT_OK(cv_store_units_put(s, units, 101, NULL));
  ASSERT_EQ(units_of(s, job), BATCH);
  ASSERT_EQ(units_of(s, job2), 1);
  ASSERT_EQ(raw_int(path, "SELECT count(*) FROM units WHERE done_ms = 99999"), 0);

  /* All or none: a unit of an unknown job fails the whole batch. */
  cv_store_unit bad[3] = {
      {.unit_id = 2, .job_id = job2, .spp_end = 1},
      {.unit_id = 3, .job_id = job2, .spp_end = 1},
      {.unit_id = 4, .job_id = job2 + 100, .spp_end = 1},
  };
  cv_error err;
  cv_error_clear(&err);
  cv_test_expect_error("a unit of an unknown job", cv_store_units_put(s, bad, 3, &err), &err,
                       CV_ENOTFOUND, path, "no job", NULL, 0);
  ASSERT_EQ(units_of(s, job2), 1);
  bad[2].job_id = job2;
  bad[2].worker = w2 + 100;
  cv_error_clear(&err);
  cv_test_expect_error("a unit of an unknown worker row", cv_store_units_put(s, bad, 3, &err), &err,
                       CV_ENOTFOUND, NULL, "worker row", NULL, 0);
  ASSERT_EQ(units_of(s, job2), 1);
  bad[2].worker = w2;
  ASSERT_OK(cv_store_units_put(s, bad, 3, NULL));
  ASSERT_EQ(units_of(s, job2), 4);
  ASSERT_OK(cv_store_units_put(s, NULL, 0, NULL));
  cv_error_clear(&err);
  bad[0].unit_id = (uint64_t)INT64_MAX + 1;
  cv_test_expect_error("a unit id above INT64_MAX", cv_store_units_put(s, bad, 1, &err), &err,
                       CV_EINVAL, NULL, "unit id", NULL, 0);

  ASSERT_OK(cv_store_worker_disconnected(s, w1, 9000, 6667, NULL));
  cv_error_clear(&err);
  cv_test_expect_error("an unknown worker row",
                       cv_store_worker_disconnected(s, w2 + 100, 9000, 1, &err), &err, CV_ENOTFOUND,
                       NULL, "worker row", NULL, 0);
  cv_store_close(s);

  /* After a reopen: units, worker rows, and worker ids not reused. */
  s = open_ok(path);
  ASSERT_EQ(units_of(s, job), BATCH);
  ASSERT_EQ(units_of(s, job2), 4);
  char text[64];
  raw_text(path, "SELECT name || ' ' || peer || ' ' || cores FROM workers WHERE id = 1", text,
           sizeof text);
  ASSERT_TRUE(strcmp(text, "render-01 10.0.0.5:40100 32") == 0);
  ASSERT_EQ(raw_int(path, "SELECT disconnected_ms + units_done FROM workers WHERE id = 1"),
            9000 + 6667);
  ASSERT_EQ(raw_int(path,
                    "SELECT disconnected_ms IS NULL AND units_done = 0 AND name IS NULL"
                    " FROM workers WHERE id = 2"),
            1);
  int64_t w3;
  ASSERT_OK(cv_store_worker_connected(s, "render-02", "[::1]:40101", 8, 10000, &w3, NULL));
  ASSERT_TRUE(w3 > w2);
  /* Deleting a job takes its units with it. */
  ASSERT_OK(cv_store_job_delete(s, job, NULL));
  ASSERT_EQ(units_of(s, job), 0);
  ASSERT_EQ(raw_int(path, "SELECT count(*) FROM units"), 4);
  cv_store_close(s);
  free(units);
}

/* ---- scenes ---- */

typedef struct scenes_seen {
  int count;
  char hash[4][72], name[4][32];
  int has_entry[4];
  uint64_t bytes[4];
  int64_t created[4];
} scenes_seen;

static int collect_scene(void *user, const cv_store_scene *scene) {
  scenes_seen *seen = user;
  ASSERT_TRUE(seen->count < 4);
  int i = seen->count++;
  snprintf(seen->hash[i], sizeof seen->hash[i], "%s", scene->hash_hex);
  snprintf(seen->name[i], sizeof seen->name[i], "%s", scene->name ? scene->name : "(null)");
  seen->has_entry[i] = scene->entry != NULL;
  seen->bytes[i] = scene->bytes;
  seen->created[i] = scene->created_ms;
  return 0;
}

static int stop_at_first_scene(void *user, const cv_store_scene *scene) {
  (void)scene;
  ++*(int *)user;
  return -1;
}

static void test_scenes(void) {
  char path[600];
  file_path(path, sizeof path, "scenes.db");
  cv_store *s = open_ok(path);
  cv_store_scene a = {.hash_hex = "b3a1",
                      .entry = "scene.gltf",
                      .path = "/var/scenes/b3a1",
                      .bytes = (uint64_t)5 << 32,
                      .name = "kitchen",
                      .created_ms = 10};
  cv_store_scene b = {.hash_hex = "07ff", .bytes = 12, .created_ms = 11};
  ASSERT_OK(cv_store_scene_put(s, &a, NULL));
  ASSERT_OK(cv_store_scene_put(s, &b, NULL));
  /* The same hash again: a no-op that keeps the first record. */
  cv_store_scene a2 = a;
  a2.name = "renamed";
  ASSERT_OK(cv_store_scene_put(s, &a2, NULL));
  cv_error err;
  cv_error_clear(&err);
  cv_store_scene nohash = {.hash_hex = NULL};
  cv_test_expect_error("a scene without a hash", cv_store_scene_put(s, &nohash, &err), &err,
                       CV_EINVAL, NULL, "hash", NULL, 0);
  cv_store_close(s);

  s = open_ok(path);
  scenes_seen seen = {0};
  ASSERT_OK(cv_store_scenes_each(s, collect_scene, &seen, NULL));
  ASSERT_EQ(seen.count, 2);
  ASSERT_TRUE(strcmp(seen.hash[0], "b3a1") == 0 && strcmp(seen.name[0], "kitchen") == 0);
  ASSERT_TRUE(seen.has_entry[0] && !seen.has_entry[1]);
  ASSERT_EQ(seen.bytes[0], (uint64_t)5 << 32);
  ASSERT_EQ(seen.created[0], 10);
  ASSERT_TRUE(strcmp(seen.hash[1], "07ff") == 0 && strcmp(seen.name[1], "(null)") == 0);
  int calls = 0;
  ASSERT_EQ(cv_store_scenes_each(s, stop_at_first_scene, &calls, NULL), -1);
  ASSERT_EQ(calls, 1);
  cv_store_close(s);
}

/* ---- transactions ---- */

typedef struct tx_ctx {
  cv_store *s;
  uint64_t job;
  int fail;       /* return this after doing everything */
  int inner_fail; /* fail a nested transaction (outer carries on) */
} tx_ctx;

static int nested_fn(void *user, cv_error *err) {
  tx_ctx *c = user;
  uint64_t id;
  int rc = cv_store_job_insert(c->s, "{\"nested\":1}", "queued", 8, &id, err);
  if (rc != CV_OK) return rc;
  return c->inner_fail ? cv_error_set(err, CV_EINVAL, "test", 0, "inner fails") : CV_OK;
}

static int tx_fn(void *user, cv_error *err) {
  tx_ctx *c = user;
  int rc = cv_store_job_insert(c->s, "{\"tx\":1}", "queued", 7, &c->job, err);
  if (rc != CV_OK) return rc;
  cv_store_job j = {.id = c->job, .state = "running", .planned_end = 64};
  if ((rc = cv_store_job_update(c->s, &j, err)) != CV_OK) return rc;
  cv_pass_record r = {.spp = 64, .relmse = 0.01};
  if ((rc = cv_store_pass_put(c->s, c->job, 1, 64, &r, err)) != CV_OK) return rc;
  cv_store_unit u[2] = {{.unit_id = 1, .job_id = c->job, .w = 8, .h = 8, .spp_end = 64},
                        {.unit_id = 2, .job_id = c->job, .w = 8, .h = 8, .spp_end = 64}};
  /* units_put's own transaction becomes a savepoint in this one. */
  if ((rc = cv_store_units_put(c->s, u, 2, err)) != CV_OK) return rc;
  cv_error inner;
  cv_error_clear(&inner);
  rc = cv_store_transaction(c->s, nested_fn, c, &inner);
  if (c->inner_fail)
    ASSERT_EQ(rc, CV_EINVAL);
  else if (rc != CV_OK)
    return rc;
  return c->fail ? cv_error_set(err, c->fail, "test", 0, "fn fails") : CV_OK;
}

static int bad_unit_fn(void *user, cv_error *err) {
  tx_ctx *c = user;
  int rc = cv_store_job_insert(c->s, "{}", "queued", 9, &c->job, err);
  if (rc != CV_OK) return rc;
  cv_store_unit u[2] = {{.unit_id = 1, .job_id = c->job, .spp_end = 1},
                        {.unit_id = 1, .job_id = c->job + 100, .spp_end = 1}};
  return cv_store_units_put(c->s, u, 2, err);
}

static int count_jobs(cv_store *s) { return walk_jobs(s, 0).count; }

static void test_transactions(void) {
  char path[600];
  file_path(path, sizeof path, "tx.db");
  cv_store *s = open_ok(path);

  /* fn fails: nothing it did is left, not even the job id it took. */
  tx_ctx c = {.s = s, .fail = CV_EIO};
  cv_error err;
  cv_error_clear(&err);
  ASSERT_EQ(cv_store_transaction(s, tx_fn, &c, &err), CV_EIO);
  ASSERT_TRUE(strstr(err.message, "fn fails") != NULL);
  uint64_t failed_job = c.job;
  ASSERT_EQ(count_jobs(s), 0);
  ASSERT_EQ(walk_passes(s, failed_job).count, 0);
  ASSERT_EQ(units_of(s, failed_job), 0);

  /* fn succeeds with a failed nested transaction: only that one is undone. */
  c.fail = 0;
  c.inner_fail = 1;
  ASSERT_OK(cv_store_transaction(s, tx_fn, &c, NULL));
  jobs_seen seen = walk_jobs(s, 0);
  ASSERT_EQ(seen.count, 1);
  ASSERT_EQ(seen.job[0].id, c.job);
  ASSERT_TRUE(strcmp(seen.job[0].state, "running") == 0);
  ASSERT_EQ(seen.job[0].planned_end, 64);
  ASSERT_EQ(walk_passes(s, c.job).count, 1);
  ASSERT_EQ(units_of(s, c.job), 2);
  /* The store still takes ordinary calls and new transactions. */
  c.inner_fail = 0;
  ASSERT_OK(cv_store_transaction(s, tx_fn, &c, NULL));
  ASSERT_EQ(count_jobs(s), 3);

  /* A store error inside fn (a unit of an unknown job) rolls back too. */
  uint64_t before = units_of(s, c.job);
  tx_ctx bad = {.s = s};
  cv_error_clear(&err);
  ASSERT_EQ(cv_store_transaction(s, bad_unit_fn, &bad, &err), CV_ENOTFOUND);
  ASSERT_TRUE(strstr(err.message, "no job") != NULL);
  ASSERT_EQ(count_jobs(s), 3);
  ASSERT_EQ(units_of(s, bad.job), 0);
  cv_store_close(s);

  /* Everything committed survived the reopen. */
  s = open_ok(path);
  ASSERT_EQ(count_jobs(s), 3);
  ASSERT_EQ(units_of(s, c.job), before);
  cv_error_clear(&err);
  ASSERT_EQ(cv_store_transaction(s, NULL, NULL, &err), CV_EINVAL);
  cv_store_close(s);
}

/* ---- refused files ---- */

static void test_refused(void) {
  char path[600], msg[800];
  cv_store *s = (cv_store *)1;
  cv_error err;

  file_path(path, sizeof path, "garbage.db");
  char garbage[4096];
  for (size_t i = 0; i < sizeof garbage; i++) garbage[i] = (char)(i * 7919u >> 3);
  cv_test_write_file(path, garbage, sizeof garbage);
  cv_error_clear(&err);
  cv_test_expect_error("a garbage file", cv_store_open(path, &s, &err), &err, CV_EPARSE, path,
                       "not a sqlite database", msg, sizeof msg);
  ASSERT_TRUE(s == NULL);
  /* Refused without being touched. */
  size_t n;
  unsigned char *back = cv_test_read_file(path, &n);
  ASSERT_TRUE(n == sizeof garbage && memcmp(back, garbage, n) == 0);
  free(back);

  /* sqlite alone would take a file shorter than a page for an empty
   * database and write over it. */
  file_path(path, sizeof path, "small.txt");
  cv_test_write_file(path, "x", 1);
  cv_error_clear(&err);
  cv_test_expect_error("a one-byte file", cv_store_open(path, &s, &err), &err, CV_EPARSE, path,
                       "not a sqlite database", NULL, 0);
  back = cv_test_read_file(path, &n);
  ASSERT_TRUE(n == 1 && back[0] == 'x');
  free(back);

  /* sqlite's header, then garbage: sqlite itself refuses it. */
  file_path(path, sizeof path, "header-only.db");
  memcpy(garbage, "SQLite format 3", 16);
  cv_test_write_file(path, garbage, sizeof garbage);
  cv_error_clear(&err);
  cv_test_expect_error("a file with sqlite's header and garbage", cv_store_open(path, &s, &err),
                       &err, CV_EPARSE, path, "cannot read the database", NULL, 0);

  /* A folder. */
  cv_error_clear(&err);
  cv_test_expect_error("a folder", cv_store_open(dir, &s, &err), &err, CV_EIO, dir, NULL, NULL, 0);

  file_path(path, sizeof path, "newer.db");
  s = open_ok(path);
  cv_store_close(s);
  raw_exec(path, "PRAGMA user_version = 2");
  cv_error_clear(&err);
  cv_test_expect_error("a newer schema", cv_store_open(path, &s, &err), &err, CV_EUNSUPPORTED, path,
                       "newer", msg, sizeof msg);
  ASSERT_TRUE(s == NULL);

  /* Another program's database, with and without a schema version. */
  file_path(path, sizeof path, "foreign.db");
  raw_exec(path, "CREATE TABLE jobs(x)");
  cv_error_clear(&err);
  cv_test_expect_error("a foreign database", cv_store_open(path, &s, &err), &err, CV_EUNSUPPORTED,
                       path, "not a converge database", msg, sizeof msg);
  raw_exec(path, "PRAGMA user_version = 1");
  cv_error_clear(&err);
  cv_test_expect_error("a foreign database with version 1", cv_store_open(path, &s, &err), &err,
                       CV_EUNSUPPORTED, path, "application_id", msg, sizeof msg);

  /* A path that cannot be created. */
  file_path(path, sizeof path, "no/such/dir/x.db");
  cv_error_clear(&err);
  cv_test_expect_error("a missing folder", cv_store_open(path, &s, &err), &err, CV_EIO, path, NULL,
                       msg, sizeof msg);
  cv_error_clear(&err);
  cv_test_expect_error("no path", cv_store_open(NULL, &s, &err), &err, CV_EINVAL, NULL, NULL, NULL,
                       0);
}

int main(void) {
  cv_test_make_tmpdir(dir, sizeof dir, "cv_store");
  test_schema();
  test_jobs();
  test_walks();
  test_passes();
  test_units_workers();
  test_scenes();
  test_transactions();
  test_refused();
  cv_test_remove_tree(dir);
  printf("test_store: ok\n");
  return 0;
}
