/* test_scheduler.c: the coordinator's scheduler (daemon/cv_scheduler.h):
 * how a pass is cut into units and that the cut does not depend on the
 * workers; leases, heartbeats, expiry, lost workers and units handed back
 * by their worker; first completion accepted, later ones duplicates;
 * passes; priority and round-robin; cancel; stats; bad arguments; and a
 * farm of 100 workers with failures finishing 160k units, each exactly
 * once. */
#include "cv_scheduler.h"
#include "cv_test.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define LEASE 1000u

static cv_scheduler *new_scheduler(void) {
  cv_scheduler *s = NULL;
  cv_error err = {0};
  ASSERT_OK(cv_scheduler_new(LEASE, &s, &err));
  ASSERT_TRUE(s != NULL);
  return s;
}

/* A job of tiles x 1 tiles of 32 pixels, one range of 8 samples each. */
static void add_small_job(cv_scheduler *s, uint64_t id, int priority, uint32_t tiles) {
  cv_error err = {0};
  ASSERT_OK(cv_scheduler_add_job(s, id, priority, 32 * tiles, 32, 32, 8, &err));
  ASSERT_OK(cv_scheduler_start_pass(s, id, 0, 8, &err));
}

static cv_scheduler_job_stats stats_of(const cv_scheduler *s, uint64_t job) {
  cv_scheduler_job_stats st;
  memset(&st, 0xff, sizeof st);
  ASSERT_OK(cv_scheduler_job_stats_get(s, job, &st));
  return st;
}

static int same_unit(const cv_unit *a, const cv_unit *b) {
  return a->unit_id == b->unit_id && a->job_id == b->job_id && a->pass == b->pass &&
         a->x0 == b->x0 && a->y0 == b->y0 && a->tile_w == b->tile_w && a->tile_h == b->tile_h &&
         a->spp_begin == b->spp_begin && a->spp_end == b->spp_end;
}

static int cmp_geometry(const void *pa, const void *pb) {
  const cv_unit *a = pa, *b = pb;
  uint32_t ka[6] = {a->y0, a->x0, a->tile_h, a->tile_w, a->spp_begin, a->spp_end};
  uint32_t kb[6] = {b->y0, b->x0, b->tile_h, b->tile_w, b->spp_begin, b->spp_end};
  for (int i = 0; i < 6; i++)
    if (ka[i] != kb[i]) return ka[i] < kb[i] ? -1 : 1;
  return 0;
}

static void check_decomposition(void) {
  cv_scheduler *s = new_scheduler();
  cv_error err = {0};
  ASSERT_OK(cv_scheduler_add_job(s, 1, 0, 100, 70, 32, 16, &err));
  ASSERT_OK(cv_scheduler_start_pass(s, 1, 0, 40, &err));
  ASSERT_EQ(stats_of(s, 1).units, 36); /* 4 x 3 tiles x 3 ranges */
  cv_unit one[64];
  ASSERT_EQ(cv_scheduler_next(s, 1, 0, one, 64), 36);
  static const uint32_t begins[3] = {0, 16, 32}, ends[3] = {16, 32, 40};
  for (int i = 0; i < 36; i++) {
    int t = i / 3, r = i % 3, tx = t % 4, ty = t / 4;
    if (i > 0) ASSERT_EQ(one[i].unit_id, one[i - 1].unit_id + 1);
    ASSERT_EQ(one[i].job_id, 1);
    ASSERT_EQ(one[i].pass, 0);
    ASSERT_EQ(one[i].x0, 32 * tx);
    ASSERT_EQ(one[i].y0, 32 * ty);
    ASSERT_EQ(one[i].tile_w, tx == 3 ? 4 : 32);
    ASSERT_EQ(one[i].tile_h, ty == 2 ? 6 : 32);
    ASSERT_EQ(one[i].spp_begin, begins[r]);
    ASSERT_EQ(one[i].spp_end, ends[r]);
  }
  ASSERT_EQ(one[0].unit_id, 1);
  cv_scheduler_free(s);

  /* Three workers pulling 1, 2 or 3 at a time, one of them lost halfway
   * and one stalling: the units completed are the same set. */
  s = new_scheduler();
  ASSERT_OK(cv_scheduler_add_job(s, 1, 0, 100, 70, 32, 16, &err));
  ASSERT_OK(cv_scheduler_start_pass(s, 1, 0, 40, &err));
  cv_unit done[64], got[3];
  size_t ndone = 0;
  uint64_t now = 0;
  for (int call = 0; cv_scheduler_pass_done(s, 1) == 0; call++) {
    ASSERT_TRUE(call < 1000);
    uint64_t w = (uint64_t)(call % 3) + 1;
    size_t n = cv_scheduler_next(s, w, now, got, (size_t)(call % 3) + 1);
    if (call == 4) { /* worker 2 dies holding its units */
      ASSERT_EQ(cv_scheduler_worker_lost(s, w), n);
      continue;
    }
    if (call == 8) { /* worker 3 stalls: its lease runs out */
      now += LEASE;
      ASSERT_EQ(cv_scheduler_expire(s, now), n);
      continue;
    }
    for (size_t i = 0; i < n; i++) {
      ASSERT_TRUE(ndone < 64);
      ASSERT_EQ(cv_scheduler_complete(s, got[i].unit_id, w, &done[ndone]), CV_UNIT_ACCEPTED);
      ASSERT_TRUE(same_unit(&done[ndone], &got[i]));
      ndone++;
    }
  }
  ASSERT_EQ(ndone, 36);
  qsort(one, 36, sizeof *one, cmp_geometry);
  qsort(done, 36, sizeof *done, cmp_geometry);
  for (int i = 0; i < 36; i++) {
    ASSERT_EQ(cmp_geometry(&one[i], &done[i]), 0);
    ASSERT_EQ(one[i].unit_id, done[i].unit_id);
  }
  cv_scheduler_free(s);
}

static void check_leases(void) {
  cv_scheduler *s = new_scheduler();
  add_small_job(s, 7, 0, 6);
  cv_unit u[6];
  ASSERT_EQ(cv_scheduler_next(s, 1, 0, u, 2), 2);
  uint64_t a = u[0].unit_id, b = u[1].unit_id;
  ASSERT_EQ(cv_scheduler_holder(s, a), 1);
  ASSERT_EQ(cv_scheduler_holder(s, b), 1);
  ASSERT_EQ(cv_scheduler_holder(s, b + 1), 0); /* pending */
  cv_scheduler_heartbeat(s, 1, &a, 1, 600);    /* a now ends at 1600, b at 1000 */
  cv_scheduler_heartbeat(s, 2, &b, 1, 900);    /* not worker 2's: ignored */
  ASSERT_EQ(cv_scheduler_expire(s, 999), 0);
  ASSERT_EQ(cv_scheduler_expire(s, 1000), 1);
  ASSERT_EQ(cv_scheduler_holder(s, a), 1);
  ASSERT_EQ(cv_scheduler_holder(s, b), 0);
  cv_scheduler_job_stats st = stats_of(s, 7);
  ASSERT_EQ(st.pending, 5);
  ASSERT_EQ(st.leased, 1);
  ASSERT_EQ(st.reassigned, 1);
  /* The handed-back unit is the lowest pending one: it goes out first. */
  ASSERT_EQ(cv_scheduler_next(s, 2, 1000, u, 1), 1);
  ASSERT_EQ(u[0].unit_id, b);
  ASSERT_EQ(cv_scheduler_holder(s, b), 2);
  cv_scheduler_heartbeat(s, 1, &b, 1, 1500); /* worker 1 lost it: ignored */
  ASSERT_EQ(cv_scheduler_expire(s, 1599), 0);
  ASSERT_EQ(cv_scheduler_expire(s, 1600), 1); /* a */
  ASSERT_EQ(cv_scheduler_holder(s, b), 2);
  ASSERT_EQ(cv_scheduler_expire(s, 2000), 1); /* b: worker 1's heartbeat did not renew it */
  ASSERT_EQ(stats_of(s, 7).reassigned, 3);
  ASSERT_EQ(stats_of(s, 7).leased, 0);

  /* A lost worker's units all go back, and only its. */
  ASSERT_EQ(cv_scheduler_next(s, 3, 2000, u, 4), 4);
  ASSERT_EQ(u[0].unit_id, a); /* lowest first again */
  ASSERT_EQ(u[1].unit_id, b);
  ASSERT_EQ(cv_scheduler_next(s, 4, 2000, u + 4, 2), 2);
  /* Which jobs a worker holds units of: each once, none for a stranger. */
  uint64_t jobs[4];
  ASSERT_EQ(cv_scheduler_held_jobs(s, 3, jobs, 4), 1);
  ASSERT_EQ(jobs[0], 7);
  ASSERT_EQ(cv_scheduler_held_jobs(s, 3, jobs, 0), 0);
  ASSERT_EQ(cv_scheduler_held_jobs(s, 99, jobs, 4), 0);
  ASSERT_EQ(cv_scheduler_worker_lost(s, 3), 4);
  ASSERT_EQ(cv_scheduler_held_jobs(s, 3, jobs, 4), 0);
  ASSERT_EQ(cv_scheduler_worker_lost(s, 3), 0);
  ASSERT_EQ(cv_scheduler_worker_lost(s, 99), 0);
  for (int i = 0; i < 4; i++) ASSERT_EQ(cv_scheduler_holder(s, u[i].unit_id), 0);
  ASSERT_EQ(cv_scheduler_holder(s, u[4].unit_id), 4);
  st = stats_of(s, 7);
  ASSERT_EQ(st.pending, 4);
  ASSERT_EQ(st.leased, 2);
  ASSERT_EQ(st.reassigned, 7);
  /* Worker 4's leases run until 3000 and are renewed together. */
  uint64_t ids[2] = {u[4].unit_id, u[5].unit_id};
  cv_scheduler_heartbeat(s, 4, ids, 2, 2500);
  ASSERT_EQ(cv_scheduler_expire(s, 3000), 0);
  ASSERT_EQ(cv_scheduler_expire(s, 3500), 2);
  /* Worker id 0 is "none" and gets nothing. */
  ASSERT_EQ(cv_scheduler_next(s, 0, 3500, u, 1), 0);
  cv_scheduler_free(s);
}

/* A unit its worker could not render goes back at once, to the next
 * request, lowest id first; only its holder can hand it back. */
static void check_release(void) {
  cv_scheduler *s = new_scheduler();
  add_small_job(s, 4, 0, 4);
  cv_unit u[4];
  ASSERT_EQ(cv_scheduler_next(s, 1, 0, u, 2), 2);
  ASSERT_EQ(cv_scheduler_next(s, 2, 0, u + 2, 1), 1);
  ASSERT_EQ(cv_scheduler_release(s, u[1].unit_id, 2), CV_ENOTFOUND); /* worker 1's */
  ASSERT_EQ(cv_scheduler_release(s, u[1].unit_id, 0), CV_ENOTFOUND);
  ASSERT_EQ(cv_scheduler_holder(s, u[1].unit_id), 1);
  ASSERT_OK(cv_scheduler_release(s, u[1].unit_id, 1));
  ASSERT_EQ(cv_scheduler_holder(s, u[1].unit_id), 0);
  ASSERT_EQ(cv_scheduler_holder(s, u[0].unit_id), 1);                /* its other unit stays */
  ASSERT_EQ(cv_scheduler_release(s, u[1].unit_id, 1), CV_ENOTFOUND); /* pending now */
  cv_scheduler_job_stats st = stats_of(s, 4);
  ASSERT_EQ(st.pending, 2);
  ASSERT_EQ(st.leased, 2);
  ASSERT_EQ(st.reassigned, 1);
  /* Not to wait for a lease: the next request gets it, before the
   * never-handed-out unit 4. */
  cv_unit again;
  ASSERT_EQ(cv_scheduler_next(s, 2, 0, &again, 1), 1);
  ASSERT_EQ(again.unit_id, u[1].unit_id);
  ASSERT_TRUE(same_unit(&again, &u[1]));
  ASSERT_EQ(cv_scheduler_holder(s, u[1].unit_id), 2);
  /* Its lease is the new holder's alone: nothing of worker 1's expires it
   * early, and worker 1 losing the connection leaves it. */
  ASSERT_EQ(cv_scheduler_worker_lost(s, 1), 1); /* u[0] */
  ASSERT_EQ(cv_scheduler_holder(s, u[1].unit_id), 2);
  ASSERT_EQ(cv_scheduler_release(s, u[2].unit_id, 2), CV_OK);
  ASSERT_EQ(cv_scheduler_worker_lost(s, 2), 1); /* u[1] only */
  /* Done, unknown and cancelled units are not released. */
  ASSERT_EQ(cv_scheduler_next(s, 3, 0, u, 4), 4);
  ASSERT_EQ(cv_scheduler_complete(s, u[0].unit_id, 3, NULL), CV_UNIT_ACCEPTED);
  ASSERT_EQ(cv_scheduler_release(s, u[0].unit_id, 3), CV_ENOTFOUND);
  ASSERT_EQ(cv_scheduler_release(s, 999999, 3), CV_ENOTFOUND);
  ASSERT_EQ(cv_scheduler_cancel_job(s, 4, NULL, 0), 3);
  ASSERT_EQ(cv_scheduler_release(s, u[1].unit_id, 3), CV_ENOTFOUND);
  ASSERT_EQ(cv_scheduler_release(NULL, 1, 1), CV_ENOTFOUND);
  ASSERT_EQ(cv_scheduler_expire(s, 10 * LEASE), 0); /* no lease left behind */
  cv_scheduler_free(s);
}

static void check_complete(void) {
  cv_scheduler *s = new_scheduler();
  add_small_job(s, 3, 0, 4);
  cv_unit u[4], out;
  ASSERT_EQ(cv_scheduler_next(s, 1, 0, u, 2), 2);
  ASSERT_EQ(cv_scheduler_expire(s, LEASE), 2);
  cv_unit r[2];
  ASSERT_EQ(cv_scheduler_next(s, 2, LEASE, r, 2), 2);
  ASSERT_EQ(r[0].unit_id, u[0].unit_id);
  ASSERT_EQ(r[1].unit_id, u[1].unit_id);

  /* The original worker reports first: accepted, and worker 2 loses it. */
  memset(&out, 0, sizeof out);
  ASSERT_EQ(cv_scheduler_complete(s, u[0].unit_id, 1, &out), CV_UNIT_ACCEPTED);
  ASSERT_TRUE(same_unit(&out, &u[0]));
  ASSERT_EQ(cv_scheduler_holder(s, u[0].unit_id), 0);
  ASSERT_EQ(cv_scheduler_complete(s, u[0].unit_id, 2, &out), CV_UNIT_DUPLICATE);
  /* The reassigned worker reports first: accepted; the original is late. */
  ASSERT_EQ(cv_scheduler_complete(s, u[1].unit_id, 2, &out), CV_UNIT_ACCEPTED);
  ASSERT_TRUE(same_unit(&out, &u[1]));
  ASSERT_EQ(cv_scheduler_complete(s, u[1].unit_id, 1, NULL), CV_UNIT_DUPLICATE);
  ASSERT_EQ(cv_scheduler_worker_lost(s, 2), 0); /* holds nothing any more */
  ASSERT_EQ(cv_scheduler_complete(s, 999999, 1, &out), CV_UNIT_UNKNOWN);
  ASSERT_EQ(cv_scheduler_complete(s, 0, 1, &out), CV_UNIT_UNKNOWN);

  cv_scheduler_job_stats st = stats_of(s, 3);
  ASSERT_EQ(st.done, 2);
  ASSERT_EQ(st.duplicates, 2);
  ASSERT_EQ(cv_scheduler_pass_done(s, 3), 0);
  /* A unit never handed out, completed anyway (results are deterministic):
   * accepted, and next skips it. */
  uint64_t last = u[0].unit_id + 3;
  ASSERT_EQ(cv_scheduler_complete(s, last, 5, &out), CV_UNIT_ACCEPTED);
  ASSERT_EQ(cv_scheduler_next(s, 1, LEASE, u, 4), 1);
  ASSERT_EQ(u[0].unit_id, last - 1);
  ASSERT_EQ(cv_scheduler_pass_done(s, 3), 0);
  ASSERT_EQ(cv_scheduler_complete(s, last - 1, 1, &out), CV_UNIT_ACCEPTED);
  ASSERT_EQ(cv_scheduler_pass_done(s, 3), 1);
  st = stats_of(s, 3);
  ASSERT_EQ(st.units, 4);
  ASSERT_EQ(st.done, 4);
  ASSERT_EQ(st.pending, 0);
  ASSERT_EQ(st.leased, 0);
  ASSERT_EQ(cv_scheduler_next(s, 1, LEASE, u, 4), 0);
  ASSERT_EQ(cv_scheduler_pass_done(s, 42), CV_ENOTFOUND);
  cv_scheduler_free(s);
}

static void expect_refused(int rc, int code, const cv_error *err, const char *needle) {
  ASSERT_EQ(rc, code);
  if (!strstr(err->message, needle)) CV_FAIL("message '%s' lacks '%s'", err->message, needle);
}

static void check_passes(void) {
  cv_scheduler *s = new_scheduler();
  cv_error err = {0};
  ASSERT_OK(cv_scheduler_add_job(s, 5, 0, 64, 32, 32, 8, &err));
  ASSERT_EQ(cv_scheduler_pass_done(s, 5), 0); /* no pass yet */
  ASSERT_EQ(stats_of(s, 5).units, 0);
  ASSERT_OK(cv_scheduler_start_pass(s, 5, 0, 8, &err));
  cv_unit u[2];
  ASSERT_EQ(cv_scheduler_next(s, 1, 0, u, 2), 2);
  ASSERT_EQ(cv_scheduler_complete(s, u[0].unit_id, 1, NULL), CV_UNIT_ACCEPTED);
  cv_error_clear(&err);
  expect_refused(cv_scheduler_start_pass(s, 5, 8, 16, &err), CV_EINVAL, &err, "not done");
  ASSERT_EQ(cv_scheduler_complete(s, u[1].unit_id, 1, NULL), CV_UNIT_ACCEPTED);
  ASSERT_EQ(cv_scheduler_pass_done(s, 5), 1);
  cv_error_clear(&err);
  expect_refused(cv_scheduler_start_pass(s, 5, 12, 16, &err), CV_EINVAL, &err,
                 "previous pass's end 8");
  cv_error_clear(&err);
  expect_refused(cv_scheduler_start_pass(s, 5, 8, 8, &err), CV_EINVAL, &err, "empty");
  cv_error_clear(&err);
  expect_refused(cv_scheduler_start_pass(s, 6, 0, 8, &err), CV_ENOTFOUND, &err, "job 6");
  ASSERT_OK(cv_scheduler_start_pass(s, 5, 8, 20, &err));
  cv_scheduler_job_stats st = stats_of(s, 5);
  ASSERT_EQ(st.pass, 1);
  ASSERT_EQ(st.units, 4); /* 2 tiles x [8,16),[16,20) */
  ASSERT_EQ(st.pending, 4);
  ASSERT_EQ(st.done, 0);
  ASSERT_EQ(cv_scheduler_pass_done(s, 5), 0);
  cv_unit v[4];
  ASSERT_EQ(cv_scheduler_next(s, 1, 0, v, 4), 4);
  ASSERT_TRUE(v[0].unit_id > u[1].unit_id);
  ASSERT_EQ(v[0].pass, 1);
  ASSERT_EQ(v[0].spp_begin, 8);
  ASSERT_EQ(v[0].spp_end, 16);
  ASSERT_EQ(v[1].spp_begin, 16);
  ASSERT_EQ(v[1].spp_end, 20);
  ASSERT_EQ(v[2].x0, 32);
  /* A late copy of a unit of the finished pass is a duplicate. */
  ASSERT_EQ(cv_scheduler_complete(s, u[0].unit_id, 2, NULL), CV_UNIT_DUPLICATE);
  ASSERT_EQ(cv_scheduler_holder(s, u[0].unit_id), 0);
  ASSERT_EQ(stats_of(s, 5).duplicates, 1);
  cv_scheduler_free(s);
}

static void check_priority(void) {
  cv_scheduler *s = new_scheduler();
  add_small_job(s, 1, 0, 4);
  add_small_job(s, 2, 5, 4); /* added later, served first */
  cv_unit u[8];
  ASSERT_EQ(cv_scheduler_next(s, 1, 0, u, 6), 6);
  for (int i = 0; i < 4; i++) ASSERT_EQ(u[i].job_id, 2);
  for (int i = 4; i < 6; i++) ASSERT_EQ(u[i].job_id, 1);
  ASSERT_EQ(cv_scheduler_next(s, 2, 0, u, 8), 2);
  ASSERT_EQ(cv_scheduler_next(s, 2, 0, u, 8), 0);
  /* A lost worker's units of the high-priority job go out before the rest. */
  add_small_job(s, 3, 0, 4);
  ASSERT_EQ(cv_scheduler_worker_lost(s, 1), 6);
  ASSERT_EQ(cv_scheduler_next(s, 3, 0, u, 4), 4);
  for (int i = 0; i < 4; i++) ASSERT_EQ(u[i].job_id, 2);
  cv_scheduler_free(s);

  /* Equal priorities alternate unit by unit, whether asked in one batch or
   * one at a time; when one runs out the other continues. */
  s = new_scheduler();
  add_small_job(s, 10, 1, 3);
  add_small_job(s, 20, 1, 5);
  add_small_job(s, 30, 0, 2);
  ASSERT_EQ(cv_scheduler_next(s, 1, 0, u, 4), 4);
  static const uint64_t batch[4] = {10, 20, 10, 20};
  for (int i = 0; i < 4; i++) ASSERT_EQ(u[i].job_id, batch[i]);
  static const uint64_t single[6] = {10, 20, 20, 20, 30, 30};
  for (int i = 0; i < 6; i++) {
    ASSERT_EQ(cv_scheduler_next(s, 2, 0, u, 1), 1);
    ASSERT_EQ(u[0].job_id, single[i]);
  }
  cv_scheduler_free(s);
}

static void check_cancel(void) {
  cv_scheduler *s = new_scheduler();
  add_small_job(s, 1, 0, 8); /* units 1..8 */
  add_small_job(s, 2, 0, 2); /* units 9, 10 */
  cv_unit u[8], c[2];
  ASSERT_EQ(cv_scheduler_next(s, 1, 0, u, 4), 4);     /* 1 9 2 10 */
  ASSERT_EQ(cv_scheduler_next(s, 2, 0, u + 4, 3), 3); /* 3 4 5 */
  ASSERT_EQ(cv_scheduler_complete(s, 1, 1, NULL), CV_UNIT_ACCEPTED);
  ASSERT_EQ(cv_scheduler_expire(s, LEASE), 6);
  /* Job 2 was served longest ago, so it leads this time. */
  ASSERT_EQ(cv_scheduler_next(s, 1, LEASE, u, 4), 4);
  static const uint64_t ids[4] = {9, 2, 10, 3};
  for (int i = 0; i < 4; i++) ASSERT_EQ(u[i].unit_id, ids[i]);
  ASSERT_EQ(cv_scheduler_next(s, 2, LEASE, u + 4, 2), 2); /* 4 5 */
  ASSERT_EQ(stats_of(s, 1).leased, 4);
  /* All four counted, the first two (by id) written. */
  ASSERT_EQ(cv_scheduler_cancel_job(s, 1, c, 2), 4);
  ASSERT_EQ(c[0].unit_id, 2);
  ASSERT_EQ(c[1].unit_id, 3);
  ASSERT_EQ(c[0].job_id, 1);
  ASSERT_EQ(cv_scheduler_holder(s, 2), 0);
  ASSERT_EQ(cv_scheduler_complete(s, 2, 1, NULL), CV_UNIT_UNKNOWN);
  ASSERT_EQ(cv_scheduler_complete(s, 4, 2, NULL), CV_UNIT_UNKNOWN);
  ASSERT_EQ(cv_scheduler_complete(s, 1, 1, NULL), CV_UNIT_UNKNOWN); /* was done */
  ASSERT_EQ(cv_scheduler_complete(s, 8, 1, NULL), CV_UNIT_UNKNOWN); /* was pending */
  cv_scheduler_job_stats gone;
  ASSERT_EQ(cv_scheduler_job_stats_get(s, 1, &gone), CV_ENOTFOUND);
  ASSERT_EQ(cv_scheduler_cancel_job(s, 1, NULL, 0), 0);
  /* Job 2 is untouched; the cancelled units left the workers' holdings. */
  cv_scheduler_job_stats st = stats_of(s, 2);
  ASSERT_EQ(st.leased, 2);
  ASSERT_EQ(cv_scheduler_holder(s, 9), 1);
  ASSERT_EQ(cv_scheduler_worker_lost(s, 2), 0);
  ASSERT_EQ(cv_scheduler_worker_lost(s, 1), 2);
  ASSERT_EQ(cv_scheduler_next(s, 3, LEASE, u, 8), 2);
  ASSERT_EQ(u[0].unit_id, 9);
  ASSERT_EQ(u[1].unit_id, 10);
  ASSERT_EQ(cv_scheduler_cancel_job(s, 2, NULL, 0), 2); /* counted, none written */
  ASSERT_EQ(cv_scheduler_next(s, 3, LEASE, u, 8), 0);
  ASSERT_EQ(cv_scheduler_expire(s, 10 * LEASE), 0);
  ASSERT_EQ(cv_scheduler_worker_lost(s, 3), 0);
  cv_scheduler_free(s);
}

static void check_stats(void) {
  cv_scheduler *s = new_scheduler();
  add_small_job(s, 9, 0, 10);
  cv_unit u[10];
  ASSERT_EQ(cv_scheduler_next(s, 1, 0, u, 3), 3);
  ASSERT_EQ(cv_scheduler_next(s, 2, 100, u + 3, 3), 3);
  ASSERT_EQ(cv_scheduler_complete(s, u[0].unit_id, 1, NULL), CV_UNIT_ACCEPTED);
  ASSERT_EQ(cv_scheduler_complete(s, u[0].unit_id, 1, NULL), CV_UNIT_DUPLICATE);
  ASSERT_EQ(cv_scheduler_expire(s, LEASE), 2);  /* worker 1's other two */
  ASSERT_EQ(cv_scheduler_worker_lost(s, 2), 3); /* worker 2's three */
  ASSERT_EQ(cv_scheduler_next(s, 3, LEASE, u, 2), 2);
  cv_scheduler_job_stats st = stats_of(s, 9);
  ASSERT_EQ(st.pass, 0);
  ASSERT_EQ(st.units, 10);
  ASSERT_EQ(st.done, 1);
  ASSERT_EQ(st.leased, 2);
  ASSERT_EQ(st.pending, 7);
  ASSERT_EQ(st.reassigned, 5);
  ASSERT_EQ(st.duplicates, 1);
  cv_scheduler_job_stats none;
  ASSERT_EQ(cv_scheduler_job_stats_get(s, 8, &none), CV_ENOTFOUND);
  cv_scheduler_free(s);
}

static void expect_bad_job(cv_scheduler *s, uint64_t id, uint32_t w, uint32_t h, uint32_t tile,
                           uint32_t spu, const char *needle) {
  cv_error err = {0};
  expect_refused(cv_scheduler_add_job(s, id, 0, w, h, tile, spu, &err), CV_EINVAL, &err, needle);
}

static void check_bad_arguments(void) {
  cv_scheduler *s = NULL;
  cv_error err = {0};
  expect_refused(cv_scheduler_new(0, &s, &err), CV_EINVAL, &err, "lease");
  ASSERT_TRUE(s == NULL);
  s = new_scheduler();
  expect_bad_job(s, 1, 64, 64, 0, 8, "tile size must be 8..256, got 0");
  expect_bad_job(s, 1, 64, 64, 257, 8, "tile size");
  expect_bad_job(s, 1, 0, 64, 32, 8, "width and height must be 1..16384, got 0x64");
  expect_bad_job(s, 1, 64, 16385, 32, 8, "16384");
  expect_bad_job(s, 1, 64, 64, 32, 0, "samples per unit");
  expect_bad_job(s, 1, 64, 64, 32, 4097, "samples per unit");
  ASSERT_OK(cv_scheduler_add_job(s, 1, 0, 64, 64, 32, 8, &err));
  expect_bad_job(s, 1, 64, 64, 32, 8, "job 1: already scheduled");
  /* 16384^2 pixels in 8-pixel tiles, 2 ranges: 8M units, over the limit. */
  ASSERT_OK(cv_scheduler_add_job(s, 2, 0, 16384, 16384, 8, 1, &err));
  cv_error_clear(&err);
  expect_refused(cv_scheduler_start_pass(s, 2, 0, 2, &err), CV_ELIMIT, &err, "exceeds");
  ASSERT_EQ(stats_of(s, 2).units, 0);
  cv_scheduler_free(s);
}

/* splitmix64: a fixed, portable sequence. */
static uint64_t rng_state = 0x5eed;
static uint64_t rnd(void) {
  uint64_t z = (rng_state += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

enum { WORKERS = 100, SLOTS = 8, TILES = 200, RANGES = 4, UNITS = TILES * TILES * RANGES };

typedef struct sim_worker {
  cv_unit held[SLOTS];
  size_t n;
  int stalled; /* rounds left without heartbeats */
} sim_worker;

typedef struct late_result {
  uint64_t unit_id, worker;
} late_result;

static size_t accepted_total, duplicate_total;
static uint8_t *accepted; /* per unit index */

static void deliver(cv_scheduler *s, const cv_unit *u, uint64_t worker) {
  cv_unit out;
  uint64_t holder = cv_scheduler_holder(s, u->unit_id);
  cv_unit_outcome o = cv_scheduler_complete(s, u->unit_id, worker, &out);
  if (o == CV_UNIT_ACCEPTED) {
    ASSERT_TRUE(same_unit(&out, u));
    size_t i = (size_t)(u->unit_id - 1);
    ASSERT_TRUE(i < UNITS);
    ASSERT_EQ(accepted[i], 0);
    accepted[i] = 1;
    accepted_total++;
    ASSERT_EQ(cv_scheduler_holder(s, u->unit_id), 0);
  } else {
    ASSERT_EQ(o, CV_UNIT_DUPLICATE);
    ASSERT_EQ(holder, 0); /* a completed unit is nobody's */
    duplicate_total++;
  }
}

/* Expected geometry of unit index i: tile-major, 8-pixel tiles, 4-sample
 * ranges of [0, 16). */
static void check_geometry(const cv_unit *u) {
  size_t i = (size_t)(u->unit_id - 1), t = i / RANGES, r = i % RANGES;
  ASSERT_EQ(u->x0, 8 * (t % TILES));
  ASSERT_EQ(u->y0, 8 * (t / TILES));
  ASSERT_EQ(u->tile_w, 8);
  ASSERT_EQ(u->tile_h, 8);
  ASSERT_EQ(u->spp_begin, 4 * r);
  ASSERT_EQ(u->spp_end, 4 * r + 4);
}

static void check_scale(void) {
  cv_scheduler *s = new_scheduler();
  cv_error err = {0};
  ASSERT_OK(cv_scheduler_add_job(s, 77, 0, 8 * TILES, 8 * TILES, 8, 4, &err));
  ASSERT_OK(cv_scheduler_start_pass(s, 77, 0, 4 * RANGES, &err));
  ASSERT_EQ(stats_of(s, 77).units, UNITS);
  accepted = calloc(UNITS, 1);
  sim_worker *w = calloc(WORKERS + 1, sizeof *w);
  size_t late_cap = 1 << 16, nlate = 0;
  late_result *late = malloc(late_cap * sizeof *late);
  cv_unit *late_units = malloc(late_cap * sizeof *late_units);
  ASSERT_TRUE(accepted && w && late && late_units);
  size_t expired = 0, lost = 0, handed = 0, rounds = 0;
  uint64_t now = 0;
  while (cv_scheduler_pass_done(s, 77) == 0) {
    ASSERT_TRUE(++rounds < 100000);
    now += 100;
    for (uint64_t id = 1; id <= WORKERS; id++) {
      sim_worker *v = &w[id];
      if (v->stalled > 0) {
        /* Wakes up and sends what it had: accepted if nobody finished it
         * meanwhile, else a duplicate. */
        if (--v->stalled == 0) {
          for (size_t i = 0; i < v->n; i++) deliver(s, &v->held[i], id);
          v->n = 0;
        }
        continue;
      }
      uint64_t r = rnd() % 1000;
      if (r < 5 && v->n > 0) { /* stalls: no heartbeats for 5..24 rounds */
        v->stalled = 5 + (int)(rnd() % 20);
        continue;
      }
      if (r < 10 && v->n > 0) { /* connection lost; some results arrive later anyway */
        lost += cv_scheduler_worker_lost(s, id);
        for (size_t i = 0; i < v->n; i++) {
          if (rnd() % 2 || nlate == late_cap) continue;
          late[nlate] = (late_result){v->held[i].unit_id, id};
          late_units[nlate++] = v->held[i];
        }
        v->n = 0;
      }
      /* Finishes a random number of its units, renews the rest, fills its slots. */
      size_t finish = v->n ? (size_t)(rnd() % (v->n + 1)) : 0;
      for (size_t i = 0; i < finish; i++) deliver(s, &v->held[i], id);
      memmove(v->held, v->held + finish, (v->n - finish) * sizeof *v->held);
      v->n -= finish;
      uint64_t ids[SLOTS];
      for (size_t i = 0; i < v->n; i++) ids[i] = v->held[i].unit_id;
      cv_scheduler_heartbeat(s, id, ids, v->n, now);
      size_t got = cv_scheduler_next(s, id, now, v->held + v->n, SLOTS - v->n);
      for (size_t i = 0; i < got; i++) check_geometry(&v->held[v->n + i]);
      handed += got;
      v->n += got;
    }
    /* Late results trickle in. */
    for (size_t i = 0; i < nlate;) {
      if (rnd() % 10 == 0) {
        deliver(s, &late_units[i], late[i].worker);
        late[i] = late[--nlate];
        late_units[i] = late_units[nlate];
      } else {
        i++;
      }
    }
    expired += cv_scheduler_expire(s, now);
    cv_scheduler_job_stats st = stats_of(s, 77);
    ASSERT_EQ(st.pending + st.leased + st.done, UNITS);
    ASSERT_EQ(st.done, accepted_total);
  }
  /* Everything left over arrives after the pass is done: all duplicates. */
  size_t dup_before = duplicate_total, leftovers = nlate;
  for (size_t i = 0; i < nlate; i++) deliver(s, &late_units[i], late[i].worker);
  for (uint64_t id = 1; id <= WORKERS; id++) {
    for (size_t i = 0; i < w[id].n; i++) deliver(s, &w[id].held[i], id);
    leftovers += w[id].n;
  }
  ASSERT_EQ(duplicate_total - dup_before, leftovers);
  ASSERT_EQ(accepted_total, UNITS);
  for (size_t i = 0; i < UNITS; i++) ASSERT_EQ(accepted[i], 1);
  cv_scheduler_job_stats st = stats_of(s, 77);
  ASSERT_EQ(st.done, UNITS);
  ASSERT_EQ(st.pending, 0);
  ASSERT_EQ(st.leased, 0);
  ASSERT_EQ(st.duplicates, duplicate_total);
  ASSERT_EQ(st.reassigned, expired + lost);
  ASSERT_TRUE(expired > 0 && lost > 0 && duplicate_total > 0);
  /* Every reassignment and every accepted unit was a hand-out. */
  ASSERT_TRUE(handed >= UNITS);
  ASSERT_EQ(cv_scheduler_expire(s, now + 10 * LEASE), 0);
  fprintf(stderr,
          "scale: %d units, %zu rounds, %zu handed out, %zu expired, %zu lost, %zu duplicates\n",
          UNITS, rounds, handed, expired, lost, duplicate_total);
  free(late);
  free(late_units);
  free(w);
  free(accepted);
  cv_scheduler_free(s);
}

/* An excluded worker gets none of the job's units, not even as the count
 * of what it may take; others do, and units it held stay its own. */
static void check_exclude(void) {
  cv_scheduler *s = new_scheduler();
  cv_error err = {0};
  add_small_job(s, 1, 5, 4);
  add_small_job(s, 2, 0, 2);
  cv_unit u[8];
  ASSERT_EQ(cv_scheduler_next(s, 7, 0, u, 1), 1);
  ASSERT_EQ(u[0].job_id, 1);
  ASSERT_OK(cv_scheduler_exclude(s, 1, 7, &err));
  ASSERT_OK(cv_scheduler_exclude(s, 1, 7, &err)); /* twice is once */
  ASSERT_EQ(cv_scheduler_exclude(s, 99, 7, &err), CV_ENOTFOUND);
  ASSERT_EQ(cv_scheduler_exclude(s, 1, 0, NULL), CV_ENOTFOUND);
  ASSERT_EQ(cv_scheduler_holder(s, u[0].unit_id), 7);
  /* The higher-priority job has 3 pending, but worker 7 may take only the
   * other job's 2. */
  ASSERT_EQ(cv_scheduler_next(s, 7, 0, u + 1, 8), 2);
  ASSERT_TRUE(u[1].job_id == 2 && u[2].job_id == 2);
  ASSERT_EQ(cv_scheduler_next(s, 7, 0, u + 3, 8), 0);
  ASSERT_EQ(cv_scheduler_next(s, 8, 0, u + 3, 8), 3);
  for (int i = 3; i < 6; i++) ASSERT_EQ(u[i].job_id, 1);
  /* Its unit handed back goes to another worker, never to it. */
  ASSERT_OK(cv_scheduler_release(s, u[0].unit_id, 7));
  ASSERT_EQ(cv_scheduler_next(s, 7, 0, u + 6, 1), 0);
  ASSERT_EQ(cv_scheduler_next(s, 8, 0, u + 6, 1), 1);
  ASSERT_EQ(u[6].unit_id, u[0].unit_id);
  cv_scheduler_free(s);
}

int main(void) {
  check_decomposition();
  check_leases();
  check_release();
  check_exclude();
  check_complete();
  check_passes();
  check_priority();
  check_cancel();
  check_stats();
  check_bad_arguments();
  check_scale();
  return 0;
}
