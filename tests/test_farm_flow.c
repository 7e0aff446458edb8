/* test_farm_flow.c: the coordinator's job flow (daemon/cv_farm.h) without a
 * network: simulated workers take units, render them with the real
 * renderer, pack them as the wire does, and hand the results back; with 1
 * or 3 workers, with results out of order, duplicated, and with a worker
 * that vanishes (its units expire and go to others), the merged frame is
 * bit-identical. Results that do not match their unit are refused. A unit
 * a worker cannot render goes to another at once; a worker that keeps
 * failing is kept off the job; when no worker can render it the job fails,
 * once, and drops its late results. */
#include "cv_farm.h"
#include "cv_merge.h"
#include "cv_render.h"
#include "cv_scheduler.h"
#include "cv_test.h"
#include "test_util.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define W 80
#define H 48

static cv_scene *scene;
static char scene_path[512];

static void render(const cv_msg_unit_assign *a, unsigned char *pixels) {
  cv_render_settings st;
  cv_render_settings_default(&st);
  st.width = (int)a->width;
  st.height = (int)a->height;
  st.seed = a->seed;
  st.max_depth = a->max_depth;
  st.rr_start_depth = a->rr_start_depth;
  cv_moments m;
  ASSERT_OK(cv_moments_init(&m, (int)a->x0, (int)a->y0, (int)a->tile_w, (int)a->tile_h));
  ASSERT_OK(cv_render_tile(scene, &st, a->spp_begin, a->spp_end, &m));
  cv_wire_pixels_pack(&m, pixels);
  cv_moments_free(&m);
}

/* Adds the test job (of the given priority) to f. */
static void add_job(cv_farm *f, int priority, uint64_t *job) {
  cv_error err = {0};
  cv_farm_job_spec spec = {0};
  ASSERT_OK(cv_farm_add_scene(f, scene_path, "cornell-box.builtin", spec.scene_hash, &err));
  spec.priority = priority;
  spec.width = W;
  spec.height = H;
  spec.seed = 11;
  spec.max_depth = 8;
  spec.rr_start_depth = 3;
  spec.spp = 20;
  spec.pass_spp = 8; /* passes [0, 8), [8, 16), [16, 20) */
  spec.tile = 16;
  spec.unit_spp = 3;
  if (cv_farm_add_job(f, &spec, job, &err)) CV_FAIL("add job: %s", err.message);
}

static cv_farm *new_job(uint64_t *job) {
  cv_farm *f;
  ASSERT_OK(cv_farm_new(1000, &f, NULL));
  add_job(f, 0, job);
  return f;
}

/* Renders a unit and hands its result back from worker; returns merged. */
static int deliver(cv_farm *f, uint64_t worker, const cv_msg_unit_assign *a) {
  static unsigned char px[16 * 16 * CV_WIRE_PIXEL_BYTES];
  render(a, px);
  cv_msg_unit_result r = {a->unit_id,   a->x0,      a->y0, a->tile_w, a->tile_h,
                          a->spp_begin, a->spp_end, 0.0f,  px};
  int merged;
  uint64_t other;
  cv_error err = {0};
  if (cv_farm_result(f, worker, &r, &merged, &other, &err)) CV_FAIL("result: %s", err.message);
  return merged;
}

static uint64_t rng = 99;
static size_t pick(size_t n) {
  rng = rng * 6364136223846793005ull + 1442695040888963407ull;
  return (size_t)((rng >> 33) % n);
}

/* Runs the job with `workers` simulated workers taking up to 4 units each
 * round; with `chaos`, results go back in random order, some twice, and
 * worker 1 drops its units silently once (they expire). Returns the farm. */
static cv_farm *run(int workers, int chaos, uint64_t *job) {
  cv_farm *f = new_job(job);
  static cv_msg_unit_assign held[64];
  static unsigned char pixels[64][16 * 16 * CV_WIRE_PIXEL_BYTES];
  uint64_t now = 0;
  int dropped = 0;
  cv_farm_job_status st = {0};
  for (int round = 0; round < 10000; round++) {
    ASSERT_OK(cv_farm_job_status_get(f, *job, &st));
    if (st.done) break;
    size_t n = 0;
    for (int w = 1; w <= workers; w++) {
      size_t got = cv_farm_next(f, (uint64_t)w, now, held + n, 4);
      for (size_t k = 0; k < got; k++) render(&held[n + k], pixels[n + k]);
      if (chaos && w == 1 && !dropped && got) {
        dropped = 1; /* the worker vanishes with these units */
        continue;
      }
      n += got;
    }
    /* Hand back in order, or shuffled with some duplicates. */
    size_t order[128], count = 0;
    for (size_t k = 0; k < n; k++) {
      order[count++] = k;
      if (chaos && pick(4) == 0) order[count++] = k;
    }
    if (chaos)
      for (size_t k = count; k > 1; k--) {
        size_t j = pick(k), t = order[k - 1];
        order[k - 1] = order[j];
        order[j] = t;
      }
    for (size_t k = 0; k < count; k++) {
      const cv_msg_unit_assign *a = &held[order[k]];
      cv_msg_unit_result r = {a->unit_id,   a->x0,      a->y0, a->tile_w,       a->tile_h,
                              a->spp_begin, a->spp_end, 0.01f, pixels[order[k]]};
      int merged;
      uint64_t other;
      cv_error err = {0};
      if (cv_farm_result(f, 1 + (uint64_t)(order[k] % (size_t)workers), &r, &merged, &other, &err))
        CV_FAIL("result: %s", err.message);
    }
    now += 400; /* leases of 1000 ms: the dropped units expire after a few rounds */
    (void)cv_farm_expire(f, now);
  }
  ASSERT_TRUE(st.done);
  ASSERT_EQ(st.spp_merged, 20u);
  ASSERT_EQ(st.pass, 3u);
  if (chaos) ASSERT_TRUE(st.reassigned > 0 && st.duplicates > 0);
  return f;
}

/* An ended job's frame can be freed; what is left still answers. */
static void test_release_frame(void) {
  uint64_t job, other;
  cv_farm *f = run(3, 1, &job); /* with duplicates and units handed out again */
  add_job(f, 0, &other);
  cv_farm_job_status before;
  ASSERT_OK(cv_farm_job_status_get(f, job, &before));
  cv_error err = {0};
  ASSERT_EQ(cv_farm_release_frame(f, other), CV_EINVAL); /* still to render */
  ASSERT_TRUE(cv_farm_job_frame(f, other) != NULL);
  ASSERT_EQ(cv_farm_release_frame(f, 999), CV_ENOTFOUND);
  ASSERT_OK(cv_farm_release_frame(f, job));
  ASSERT_OK(cv_farm_release_frame(f, job)); /* twice is once */
  ASSERT_TRUE(cv_farm_job_frame(f, job) == NULL);
  cv_farm_job_status st;
  ASSERT_OK(cv_farm_job_status_get(f, job, &st));
  ASSERT_TRUE(st.done);
  ASSERT_EQ(st.spp_merged, 20u);
  ASSERT_EQ(st.duplicates, before.duplicates);
  ASSERT_EQ(st.reassigned, before.reassigned);
  ASSERT_EQ(st.units_merged, before.units_merged);
  ASSERT_EQ(cv_farm_extend_job(f, job, 40, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "released") != NULL);
  /* The other job is served as before. */
  cv_msg_unit_assign a;
  ASSERT_EQ(cv_farm_next(f, 1, 0, &a, 1), 1u);
  ASSERT_EQ(a.job_id, other);
  ASSERT_EQ(deliver(f, 1, &a), 1);
  cv_farm_free(f);
}

static void test_bit_identical(void) {
  uint64_t j1, j3, jc;
  cv_farm *one = run(1, 0, &j1), *three = run(3, 0, &j3), *chaos = run(3, 1, &jc);
  const cv_moments *a = cv_farm_job_frame(one, j1), *b = cv_farm_job_frame(three, j3),
                   *c = cv_farm_job_frame(chaos, jc);
  size_t bytes = (size_t)W * H * sizeof *a->pixels;
  ASSERT_TRUE(memcmp(a->pixels, b->pixels, bytes) == 0);
  ASSERT_TRUE(memcmp(a->pixels, c->pixels, bytes) == 0);
  for (size_t i = 0; i < (size_t)W * H; i++) ASSERT_EQ(a->pixels[i].n, 20u);
  cv_farm_free(one);
  cv_farm_free(three);
  cv_farm_free(chaos);
}

typedef struct failures_seen {
  int calls;
  uint64_t job;
  char message[CV_WIRE_TEXT_MAX + 1];
} failures_seen;

static void on_job_failed(void *user, uint64_t job, const char *message) {
  failures_seen *seen = user;
  seen->calls++;
  seen->job = job;
  snprintf(seen->message, sizeof seen->message, "%s", message);
}

/* The units to cancel that the last fail_one's report gave back. */
static cv_unit fail_one_leased[16];

/* Worker w takes one unit and reports it failed; returns the unit. */
static cv_msg_unit_assign fail_one(cv_farm *f, uint64_t w, const char *why, size_t *count) {
  cv_msg_unit_assign a;
  ASSERT_EQ(cv_farm_next(f, w, 0, &a, 1), 1u);
  ASSERT_OK(cv_farm_unit_failed(f, w, a.unit_id, CV_EINVAL, why, fail_one_leased, 16, count, NULL));
  return a;
}

/* Runs the job to the end with worker w alone. */
static void finish_with(cv_farm *f, uint64_t job, uint64_t w) {
  cv_farm_job_status st;
  cv_msg_unit_assign b;
  for (int round = 0; round < 1000; round++) {
    ASSERT_OK(cv_farm_job_status_get(f, job, &st));
    if (st.done) return;
    while (cv_farm_next(f, w, 0, &b, 1) == 1) ASSERT_EQ(deliver(f, w, &b), 1);
  }
  CV_FAIL("job %llu did not finish", (unsigned long long)job);
}

static void assert_frame_is_reference(cv_farm *f, uint64_t job) {
  uint64_t ref_job;
  cv_farm *ref = run(1, 0, &ref_job);
  ASSERT_TRUE(memcmp(cv_farm_job_frame(f, job)->pixels, cv_farm_job_frame(ref, ref_job)->pixels,
                     (size_t)W * H * sizeof(cv_pixel_moments)) == 0);
  cv_farm_free(ref);
}

/* One worker that cannot render a job is kept off it after
 * CV_FARM_WORKER_STRIKES failures in a row, and the others finish it; a
 * merged result of its own clears its strikes. */
static void test_worker_strikes(void) {
  uint64_t job;
  cv_farm *f = new_job(&job);
  failures_seen seen = {0};
  cv_farm_on_job_failed(f, on_job_failed, &seen);
  ASSERT_OK(cv_farm_worker_joined(f, 2));
  size_t count = 99;
  cv_farm_job_status st;
  for (int i = 0; i < CV_FARM_WORKER_STRIKES; i++) fail_one(f, 1, "out of memory", &count);
  ASSERT_EQ(count, 0u);
  ASSERT_OK(cv_farm_job_status_get(f, job, &st));
  ASSERT_EQ(st.failed, 0);
  ASSERT_EQ(st.workers_excluded, 1u);
  ASSERT_EQ(st.unit_failures, (uint32_t)CV_FARM_WORKER_STRIKES);
  cv_msg_unit_assign a;
  ASSERT_EQ(cv_farm_next(f, 1, 0, &a, 1), 0u); /* nothing for it: the only job excludes it */
  finish_with(f, job, 2);
  ASSERT_OK(cv_farm_job_status_get(f, job, &st));
  ASSERT_TRUE(st.done && !st.failed);
  ASSERT_EQ(seen.calls, 0);
  assert_frame_is_reference(f, job);
  cv_farm_free(f);

  /* Failures with a good result between them are not in a row. */
  f = new_job(&job);
  for (int round = 0; round < 3; round++) {
    for (int i = 0; i < CV_FARM_WORKER_STRIKES - 1; i++) fail_one(f, 1, "flaky", &count);
    ASSERT_EQ(cv_farm_next(f, 1, 0, &a, 1), 1u);
    ASSERT_EQ(deliver(f, 1, &a), 1);
  }
  ASSERT_OK(cv_farm_job_status_get(f, job, &st));
  ASSERT_EQ(st.unit_failures, 3u * (CV_FARM_WORKER_STRIKES - 1));
  ASSERT_EQ(st.workers_excluded, 0u);
  ASSERT_EQ(st.failed, 0);
  finish_with(f, job, 1);
  assert_frame_is_reference(f, job);
  cv_farm_free(f);
}

/* The job fails, once, when no live worker can render it: when the last
 * one able to gets its strikes, or disconnects. */
static void test_no_renderer_left(void) {
  uint64_t job, other;
  cv_farm *f = new_job(&job);
  add_job(f, -1, &other); /* lower priority: served once the first has no units */
  failures_seen seen = {0};
  cv_farm_on_job_failed(f, on_job_failed, &seen);
  static cv_unit leased[16];
  size_t count = 99;
  cv_error err = {0};
  cv_farm_job_status st;
  cv_msg_unit_assign a, c[2];
  ASSERT_EQ(cv_farm_next(f, 3, 0, c, 2), 2u); /* worker 3 holds two units of the job */
  ASSERT_TRUE(c[0].job_id == job && c[1].job_id == job);
  for (int i = 0; i < CV_FARM_WORKER_STRIKES; i++) fail_one(f, 1, "first", &count);
  for (int i = 0; i < CV_FARM_WORKER_STRIKES; i++) fail_one(f, 2, "second", &count);
  ASSERT_EQ(seen.calls, 0);
  /* Workers 1 and 2 are off the job; they get the other job's units. */
  ASSERT_EQ(cv_farm_next(f, 1, 0, &a, 1), 1u);
  ASSERT_EQ(a.job_id, other);
  ASSERT_EQ(deliver(f, 1, &a), 1);
  const char *why = "unit 5: camera looks along the scene's up; give it an \"up\"";
  ASSERT_OK(cv_farm_unit_failed(f, 3, c[0].unit_id, CV_EINVAL, why, leased, 16, &count, NULL));
  ASSERT_EQ(seen.calls, 0);
  fail_one(f, 3, why, &count);
  ASSERT_EQ(seen.calls, 0);
  fail_one(f, 3, why, &count); /* its third in a row: no one is left */
  ASSERT_EQ(seen.calls, 1);
  ASSERT_EQ(seen.job, job);
  ASSERT_TRUE(strcmp(seen.message, why) == 0);
  ASSERT_EQ(count, 1u); /* the unit worker 3 still held, for UNIT_CANCEL */
  ASSERT_EQ(fail_one_leased[0].holder, 3u);
  ASSERT_EQ(fail_one_leased[0].unit_id, c[1].unit_id);
  ASSERT_OK(cv_farm_job_status_get(f, job, &st));
  ASSERT_EQ(st.failed, 1);
  ASSERT_EQ(st.done, 0);
  ASSERT_EQ(st.cancelled, 0);
  ASSERT_EQ(st.workers_excluded, 3u);
  ASSERT_TRUE(strcmp(st.error, why) == 0);
  /* Late results and reports are dropped; the callback is not called again. */
  ASSERT_EQ(deliver(f, 3, &c[1]), 0);
  ASSERT_EQ(cv_farm_unit_failed(f, 3, c[1].unit_id, CV_EIO, "late", leased, 16, &count, NULL),
            CV_ENOTFOUND);
  ASSERT_EQ(count, 0u);
  ASSERT_EQ(seen.calls, 1);
  ASSERT_OK(cv_farm_job_status_get(f, job, &st));
  ASSERT_EQ(st.units_merged, 0u);
  /* It cannot be cancelled or extended; the other job goes on. */
  ASSERT_EQ(cv_farm_cancel_job(f, job, leased, 16, &count, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "failed already") != NULL);
  cv_error_clear(&err);
  ASSERT_EQ(cv_farm_extend_job(f, job, 40, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "failed") != NULL);
  ASSERT_EQ(cv_farm_next(f, 4, 0, &a, 1), 1u);
  ASSERT_EQ(a.job_id, other);
  ASSERT_EQ(deliver(f, 4, &a), 1);
  ASSERT_OK(cv_farm_job_status_get(f, other, &st));
  ASSERT_EQ(st.failed, 0);
  ASSERT_EQ(st.units_merged, 2u);
  cv_farm_free(f);

  /* The last worker that could render it disconnects: it fails then, and
   * the excluded worker's unit of it comes back for UNIT_CANCEL. */
  f = new_job(&job);
  memset(&seen, 0, sizeof seen);
  cv_farm_on_job_failed(f, on_job_failed, &seen);
  ASSERT_EQ(cv_farm_next(f, 2, 0, &a, 1), 1u);
  ASSERT_EQ(cv_farm_next(f, 1, 0, c, 1), 1u);
  for (int i = 0; i < CV_FARM_WORKER_STRIKES; i++) fail_one(f, 1, "no GPU", &count);
  ASSERT_EQ(seen.calls, 0);
  ASSERT_EQ(cv_farm_worker_lost(f, 2, 1, leased, 16), 1u);
  ASSERT_EQ(seen.calls, 1);
  ASSERT_TRUE(strcmp(seen.message, "no GPU") == 0);
  ASSERT_EQ(leased[0].holder, 1u);
  ASSERT_EQ(leased[0].unit_id, c[0].unit_id);
  cv_farm_free(f);

  /* With no worker left at all the job waits: one may come. */
  f = new_job(&job);
  memset(&seen, 0, sizeof seen);
  cv_farm_on_job_failed(f, on_job_failed, &seen);
  for (int i = 0; i < CV_FARM_WORKER_STRIKES - 1; i++) fail_one(f, 1, "flaky", &count);
  ASSERT_EQ(cv_farm_worker_lost(f, 1, 1, leased, 16), 0u);
  ASSERT_EQ(seen.calls, 0);
  finish_with(f, job, 5);
  cv_farm_free(f);

  /* A single worker with its strikes: failed; without a message the error
   * names the code. */
  f = new_job(&job);
  static cv_unit none[1];
  for (int i = 0; i < CV_FARM_WORKER_STRIKES; i++) {
    ASSERT_EQ(cv_farm_next(f, 1, 0, &a, 1), 1u);
    ASSERT_OK(cv_farm_unit_failed(f, 1, a.unit_id, CV_EIO, "", none, 1, &count, NULL));
  }
  ASSERT_OK(cv_farm_job_status_get(f, job, &st));
  ASSERT_EQ(st.failed, 1);
  ASSERT_TRUE(strcmp(st.error, cv_strerror(CV_EIO)) == 0);
  ASSERT_EQ(cv_farm_next(f, 1, 0, &a, 1), 0u);
  cv_farm_free(f);
}

/* A unit a worker cannot render goes to another worker at once and the job
 * goes on; CV_FARM_MAX_UNIT_FAILURES of them fail the job, once. */
/* A scene that kills the renderer: a crash one worker reports hands the
 * unit on (and counts that worker once, however often); at
 * CV_FARM_CRASH_WORKERS different workers the job fails with the reason,
 * the units others held coming back for UNIT_CANCEL. Workers that drop
 * their connection holding its units fail it at CV_FARM_LOST_WORKERS;
 * one that says BYE, or holds none of its units, does not count. */
static void test_crashing_scene(void) {
  uint64_t job;
  size_t count = 0;
  cv_unit leased[16];
  cv_msg_unit_assign a, held;
  cv_farm_job_status st;
  failures_seen seen;
  cv_farm *f = new_job(&job);
  memset(&seen, 0, sizeof seen);
  cv_farm_on_job_failed(f, on_job_failed, &seen);
  for (int i = 0; i < 2; i++) {
    ASSERT_EQ(cv_farm_next(f, 1, 0, &a, 1), 1u);
    ASSERT_OK(cv_farm_unit_failed(f, 1, a.unit_id, CV_ECRASHED, "unit 1: the renderer died", leased,
                                  16, &count, NULL));
    ASSERT_EQ(seen.calls, 0);
    ASSERT_EQ(count, 0u);
  }
  ASSERT_EQ(cv_farm_next(f, 2, 0, &held, 1), 1u);
  ASSERT_EQ(cv_farm_next(f, 3, 0, &a, 1), 1u);
  ASSERT_OK(cv_farm_unit_failed(f, 3, a.unit_id, CV_ECRASHED,
                                "unit 9: the renderer process died rendering it (signal 6)", leased,
                                16, &count, NULL));
  ASSERT_EQ(seen.calls, 1);
  ASSERT_EQ(seen.job, job);
  ASSERT_TRUE(strstr(seen.message, "crashed on units of this job on 2 workers") != NULL);
  ASSERT_TRUE(strstr(seen.message, "unit 9: the renderer process died") != NULL);
  ASSERT_EQ(count, 1u);
  ASSERT_EQ(leased[0].holder, 2u);
  ASSERT_EQ(leased[0].unit_id, held.unit_id);
  ASSERT_OK(cv_farm_job_status_get(f, job, &st));
  ASSERT_EQ(st.failed, 1);
  ASSERT_TRUE(strcmp(st.error, seen.message) == 0);
  cv_farm_free(f);

  /* Other failures are strikes only: two workers refusing a camera leave
   * the job to a third. */
  f = new_job(&job);
  memset(&seen, 0, sizeof seen);
  cv_farm_on_job_failed(f, on_job_failed, &seen);
  fail_one(f, 1, "camera refused", &count);
  fail_one(f, 2, "camera refused", &count);
  ASSERT_EQ(seen.calls, 0);
  finish_with(f, job, 3);
  cv_farm_free(f);

  f = new_job(&job);
  memset(&seen, 0, sizeof seen);
  cv_farm_on_job_failed(f, on_job_failed, &seen);
  for (uint64_t w = 1; w < CV_FARM_LOST_WORKERS; w++) {
    ASSERT_EQ(cv_farm_next(f, w, 0, &a, 1), 1u);
    ASSERT_EQ(cv_farm_worker_lost(f, w, 1, leased, 16), 0u);
    ASSERT_EQ(seen.calls, 0);
  }
  ASSERT_EQ(cv_farm_next(f, 10, 0, &a, 1), 1u);
  ASSERT_EQ(cv_farm_worker_lost(f, 10, 0, leased, 16), 0u); /* BYE */
  ASSERT_OK(cv_farm_worker_joined(f, 11));
  ASSERT_EQ(cv_farm_worker_lost(f, 11, 1, leased, 16), 0u); /* held nothing */
  ASSERT_EQ(seen.calls, 0);
  ASSERT_EQ(cv_farm_next(f, 12, 0, &held, 1), 1u);
  ASSERT_EQ(cv_farm_next(f, 13, 0, &a, 1), 1u);
  ASSERT_EQ(cv_farm_worker_lost(f, 13, 1, leased, 16), 1u);
  ASSERT_EQ(seen.calls, 1);
  ASSERT_TRUE(strstr(seen.message, "3 workers disconnected while rendering units of this job") !=
              NULL);
  ASSERT_EQ(leased[0].holder, 12u);
  ASSERT_EQ(leased[0].unit_id, held.unit_id);
  ASSERT_OK(cv_farm_job_status_get(f, job, &st));
  ASSERT_EQ(st.failed, 1);
  cv_farm_free(f);
}

static void test_unit_failures(void) {
  uint64_t job;
  cv_farm *f = new_job(&job);
  failures_seen seen = {0};
  cv_farm_on_job_failed(f, on_job_failed, &seen);
  cv_msg_unit_assign a, b;
  static cv_unit leased[16];
  size_t count = 99;
  cv_error err = {0};
  cv_farm_job_status st;

  /* One failure: the unit is pending again, the next request gets it, and
   * another worker's result for it counts as usual. */
  ASSERT_EQ(cv_farm_next(f, 1, 0, &a, 1), 1u);
  ASSERT_OK(cv_farm_unit_failed(f, 1, a.unit_id, CV_EIO, "unit 1: cannot load the scene", leased,
                                16, &count, &err));
  ASSERT_EQ(count, 0u);
  ASSERT_OK(cv_farm_job_status_get(f, job, &st));
  ASSERT_EQ(st.unit_failures, 1u);
  ASSERT_EQ(st.failed, 0);
  ASSERT_EQ(st.error[0], '\0');
  ASSERT_EQ(seen.calls, 0);
  ASSERT_EQ(cv_farm_next(f, 2, 0, &b, 1), 1u);
  ASSERT_EQ(b.unit_id, a.unit_id);
  /* The first worker's report again (or one for a unit it never held) is
   * late: ignored, not counted. */
  cv_error_clear(&err);
  ASSERT_EQ(cv_farm_unit_failed(f, 1, a.unit_id, CV_EIO, "again", leased, 16, &count, &err),
            CV_ENOTFOUND);
  ASSERT_TRUE(strstr(err.message, "not held by worker 1") != NULL);
  ASSERT_EQ(cv_farm_unit_failed(f, 1, 999999, CV_EIO, "unknown", leased, 16, &count, NULL),
            CV_ENOTFOUND);
  ASSERT_OK(cv_farm_job_status_get(f, job, &st));
  ASSERT_EQ(st.unit_failures, 1u);
  ASSERT_EQ(deliver(f, 2, &b), 1);
  /* Worker 2 finishes the job alone; the frame is the one of a run without
   * failures. */
  for (int round = 0; round < 1000; round++) {
    ASSERT_OK(cv_farm_job_status_get(f, job, &st));
    if (st.done) break;
    while (cv_farm_next(f, 2, 0, &b, 1) == 1) ASSERT_EQ(deliver(f, 2, &b), 1);
  }
  ASSERT_TRUE(st.done && !st.failed);
  ASSERT_EQ(st.spp_merged, 20u);
  uint64_t ref_job;
  cv_farm *ref = run(1, 0, &ref_job);
  ASSERT_TRUE(memcmp(cv_farm_job_frame(f, job)->pixels, cv_farm_job_frame(ref, ref_job)->pixels,
                     (size_t)W * H * sizeof(cv_pixel_moments)) == 0);
  cv_farm_free(ref);
  cv_farm_free(f);

  test_worker_strikes();
  test_no_renderer_left();
}

static void test_refusals(void) {
  uint64_t job;
  cv_farm *f = new_job(&job);
  cv_msg_unit_assign a;
  ASSERT_EQ(cv_farm_next(f, 1, 0, &a, 1), 1u);
  static unsigned char px[16 * 16 * CV_WIRE_PIXEL_BYTES];
  render(&a, px);
  cv_error err = {0};
  int merged;
  uint64_t other;
  /* The wrong sample range for the unit. */
  cv_msg_unit_result r = {a.unit_id,   a.x0,          a.y0, a.tile_w, a.tile_h,
                          a.spp_begin, a.spp_end + 1, 0.0f, px};
  ASSERT_EQ(cv_farm_result(f, 1, &r, &merged, &other, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "the unit is") != NULL);
  /* Pixels whose counts do not add up to the range (another unit's
   * pixels): refused; the unit stays to be done. */
  ASSERT_EQ(cv_farm_next(f, 2, 0, &a, 1), 1u);
  r = (cv_msg_unit_result){a.unit_id,   a.x0,      a.y0, a.tile_w, a.tile_h,
                           a.spp_begin, a.spp_end, 0.0f, px};
  memset(px, 0, CV_WIRE_PIXEL_BYTES); /* first pixel: 0 samples */
  cv_error_clear(&err);
  ASSERT_EQ(cv_farm_result(f, 2, &r, &merged, &other, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "rejected samples for a range") != NULL);
  /* An unknown unit is dropped, not merged. */
  r.unit_id = 999999;
  ASSERT_OK(cv_farm_result(f, 2, &r, &merged, &other, NULL));
  ASSERT_EQ(merged, 0);
  /* A unit whose lease ran out goes to another worker; when the first one
   * reports after all, the result is merged and the new holder is named so
   * it can be told to stop. */
  {
    uint64_t job2;
    cv_farm *g = new_job(&job2);
    cv_msg_unit_assign first, again;
    ASSERT_EQ(cv_farm_next(g, 1, 0, &first, 1), 1u);
    ASSERT_EQ(cv_farm_expire(g, 5000), 1u);
    ASSERT_EQ(cv_farm_next(g, 2, 5000, &again, 1), 1u);
    ASSERT_EQ(again.unit_id, first.unit_id);
    render(&first, px);
    cv_msg_unit_result late = {first.unit_id, first.x0,     first.y0,
                               first.tile_w,  first.tile_h, first.spp_begin,
                               first.spp_end, 0.0f,         px};
    ASSERT_OK(cv_farm_result(g, 1, &late, &merged, &other, NULL));
    ASSERT_EQ(merged, 1);
    ASSERT_EQ(other, 2u);
    /* The new holder's copy is a duplicate now. */
    ASSERT_OK(cv_farm_result(g, 2, &late, &merged, &other, NULL));
    ASSERT_EQ(merged, 0);
    cv_farm_free(g);
  }
  /* Resuming from a frame that is not a pass boundary of this job's grid. */
  {
    cv_farm_job_spec rs = {0};
    unsigned char h[CV_WIRE_HASH_BYTES];
    ASSERT_OK(cv_farm_add_scene(f, scene_path, "cornell-box.builtin", h, NULL));
    memcpy(rs.scene_hash, h, sizeof h);
    rs.width = W;
    rs.height = H;
    rs.max_depth = 8;
    rs.spp = 20;
    rs.pass_spp = 8;
    rs.tile = 16;
    rs.unit_spp = 3;
    cv_merge *wrong;
    ASSERT_OK(cv_merge_new(W + 1, H, 16, &wrong, NULL));
    uint64_t id;
    cv_error_clear(&err);
    ASSERT_EQ(cv_farm_resume_job(f, &rs, wrong, &id, &err), CV_EINVAL);
    ASSERT_TRUE(strstr(err.message, "pass boundary") != NULL);
    cv_merge *uneven;
    ASSERT_OK(cv_merge_new(W, H, 16, &uneven, NULL));
    cv_moments t;
    cv_merge_outcome o;
    ASSERT_OK(cv_moments_init(&t, 0, 0, 16, 16));
    for (int i = 0; i < 256; i++) t.pixels[i].n = 3;
    ASSERT_OK(cv_merge_offer(uneven, 0, 3, &t, &o, NULL));
    ASSERT_EQ(cv_farm_resume_job(f, &rs, uneven, &id, NULL), CV_EINVAL);
  }
  /* Bad jobs and scenes. */
  cv_farm_job_spec spec = {0};
  cv_error_clear(&err);
  ASSERT_EQ(cv_farm_add_job(f, &spec, &job, &err), CV_ENOTFOUND);
  unsigned char hash[CV_WIRE_HASH_BYTES];
  cv_error_clear(&err);
  ASSERT_EQ(cv_farm_add_scene(f, scene_path, "../x.glb", hash, &err), CV_EINVAL);
  ASSERT_EQ(cv_farm_add_scene(f, "/no/such/file.glb", "file.glb", hash, NULL), CV_EIO);
  cv_farm_free(f);
}

int main(void) {
  char dir[256];
  cv_test_make_tmpdir(dir, sizeof dir, "cv-farm");
  snprintf(scene_path, sizeof scene_path, "%s/cornell-box.builtin", dir);
  cv_test_write_file(scene_path, "cornell-box", 11);
  scene = cv_test_load_scene("cornell-box", NULL);
  test_bit_identical();
  test_refusals();
  test_unit_failures();
  test_crashing_scene();
  test_release_frame();
  cv_scene_free(scene);
  cv_test_remove_tree(dir);
  printf("test_farm_flow: all passed\n");
  return 0;
}
