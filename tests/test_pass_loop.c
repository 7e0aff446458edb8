/* test_pass_loop.c: the job loop's decisions on synthetic samples (a
 * gradient plus Gaussian noise added through the real moment updates):
 * a fixed sample count is one pass; an easy goal stops at the first
 * decision; an unreachable one runs into its sample cap in growing passes
 * of at most 4x; cancel stops; a loop restored from a job's history
 * (the daemon after a restart) decides as the uninterrupted one; misuse is
 * refused. */
#include "cv_pass_loop.h"
#include "cv_test.h"

#include <math.h>
#include <string.h>

#define W 48
#define H 40

static uint64_t rng_state = 99;
static double uniform(void) {
  uint64_t z = (rng_state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  return ((double)(z >> 11) + 0.5) / 9007199254740992.0;
}

/* Samples [begin, end) of every pixel: mean 0.2..1, per-sample sigma 0.5. */
static void render(cv_moments *m, uint32_t begin, uint32_t end) {
  for (int y = 0; y < H; y++)
    for (int x = 0; x < W; x++)
      for (uint32_t s = begin; s < end; s++) {
        double mu = 0.2 + 0.8 * (double)x / W;
        double z = sqrt(-2.0 * log(uniform())) * cos(6.283185307179586 * uniform());
        double rgb[3] = {mu + 0.5 * z, mu + 0.5 * z, mu + 0.5 * z};
        double f[CV_FEATURE_COUNT] = {0.5, 0.5, 0.5, 0, 0, 1, 2.0};
        cv_pixel_add_sample(&m->pixels[(size_t)y * W + (size_t)x], rgb, f);
      }
}

/* Runs a job to its end; returns the stop reason and the pass count. */
static cv_stop_reason run(const cv_goal *goal, size_t *passes, int cancel_after) {
  cv_pass_loop_config cfg = {.width = W, .height = H, .goal = *goal, .threads = 1};
  cv_pass_loop *loop;
  cv_error err = {0};
  ASSERT_OK(cv_pass_loop_new(&cfg, &loop, &err));
  cv_moments m;
  ASSERT_OK(cv_moments_init(&m, 0, 0, W, H));
  uint32_t begin, end, last_end = 0;
  size_t n = 0;
  while (cv_pass_loop_next(loop, &begin, &end)) {
    ASSERT_EQ(begin, last_end);
    ASSERT_TRUE(end > begin);
    if (last_end) ASSERT_TRUE(end <= 4 * last_end);
    if (goal->max_spp) ASSERT_TRUE(end <= goal->max_spp);
    render(&m, begin, end);
    ASSERT_OK(cv_pass_loop_finish(loop, &m, 0.01, &err));
    last_end = end;
    if (++n == (size_t)cancel_after) cv_pass_loop_cancel(loop);
    ASSERT_TRUE(n < 100);
  }
  const cv_pass_record *h;
  ASSERT_EQ(cv_pass_loop_history(loop, &h), n);
  ASSERT_EQ(h[n - 1].spp, last_end);
  ASSERT_TRUE(isfinite(h[n - 1].relmse) && h[n - 1].relmse >= 0.0);
  ASSERT_TRUE(cv_pass_loop_film(loop) != NULL && cv_pass_loop_denoised(loop) != NULL);
  /* Stopped: no more passes, and finish is refused. */
  ASSERT_EQ(cv_pass_loop_next(loop, &begin, &end), 0);
  cv_error_clear(&err);
  ASSERT_EQ(cv_pass_loop_finish(loop, &m, 0.01, &err), CV_EINVAL);
  cv_stop_reason why = cv_pass_loop_stop_reason(loop);
  cv_moments_free(&m);
  cv_pass_loop_release(loop);
  *passes = n;
  return why;
}

/* Two passes on one loop; a second loop restored from its history and
 * planned end must plan and decide the same from there on. */
static void test_restore(void) {
  cv_goal hard = {.metric = CV_GOAL_RELMSE, .max = 1e-12, .max_spp = 3000};
  cv_pass_loop_config cfg = {.width = W, .height = H, .goal = hard, .threads = 1};
  cv_pass_loop *a, *b;
  cv_error err = {0};
  ASSERT_OK(cv_pass_loop_new(&cfg, &a, &err));
  ASSERT_OK(cv_pass_loop_new(&cfg, &b, &err));
  cv_moments m;
  ASSERT_OK(cv_moments_init(&m, 0, 0, W, H));
  uint32_t begin, end, begin_b, end_b;
  for (int pass = 0; pass < 2; pass++) {
    ASSERT_TRUE(cv_pass_loop_next(a, &begin, &end));
    render(&m, begin, end);
    ASSERT_OK(cv_pass_loop_finish(a, &m, 0.01, &err));
  }
  const cv_pass_record *h;
  ASSERT_EQ(cv_pass_loop_history(a, &h), 2);
  cv_pass_record saved[2];
  memcpy(saved, h, sizeof saved);
  uint32_t planned = cv_pass_loop_planned_end(a);
  ASSERT_TRUE(planned > saved[1].spp);
  /* Refused: a pass end that is not after the history, a history out of
   * order. */
  ASSERT_EQ(cv_pass_loop_restore(b, saved, 2, saved[1].spp, &err), CV_EINVAL);
  cv_pass_record swapped[2] = {saved[1], saved[0]};
  cv_error_clear(&err);
  ASSERT_EQ(cv_pass_loop_restore(b, swapped, 2, planned, &err), CV_EINVAL);
  ASSERT_OK(cv_pass_loop_restore(b, saved, 2, planned, &err));
  cv_error_clear(&err);
  ASSERT_EQ(cv_pass_loop_restore(b, saved, 2, planned, &err), CV_EINVAL); /* twice */
  for (int pass = 0; pass < 2; pass++) {
    ASSERT_TRUE(cv_pass_loop_next(a, &begin, &end));
    ASSERT_TRUE(cv_pass_loop_next(b, &begin_b, &end_b));
    ASSERT_EQ(begin, begin_b);
    ASSERT_EQ(end, end_b);
    render(&m, begin, end);
    ASSERT_OK(cv_pass_loop_finish(a, &m, 0.01, &err));
    ASSERT_OK(cv_pass_loop_finish(b, &m, 0.01, &err));
    const cv_pass_record *ha, *hb;
    size_t na = cv_pass_loop_history(a, &ha), nb = cv_pass_loop_history(b, &hb);
    ASSERT_EQ(na, nb);
    ASSERT_TRUE(ha[na - 1].goal_value == hb[nb - 1].goal_value);
    ASSERT_EQ(ha[na - 1].predicted_spp, hb[nb - 1].predicted_spp);
    ASSERT_EQ(cv_pass_loop_planned_end(a), cv_pass_loop_planned_end(b));
  }
  cv_moments_free(&m);
  cv_pass_loop_release(a);
  cv_pass_loop_release(b);
}

int main(void) {
  test_restore();
  size_t passes;
  cv_goal fixed = {.metric = CV_GOAL_SPP, .max_spp = 24};
  ASSERT_EQ(run(&fixed, &passes, 0), CV_STOP_SAMPLE_CAP);
  ASSERT_EQ(passes, 1);

  cv_goal easy = {.metric = CV_GOAL_RELMSE, .max = 10.0};
  ASSERT_EQ(run(&easy, &passes, 0), CV_STOP_GOAL_MET);
  ASSERT_EQ(passes, 1);

  cv_goal easy_p = {.metric = CV_GOAL_PERCENTILE, .p = 0.95, .max = 10.0};
  ASSERT_EQ(run(&easy_p, &passes, 0), CV_STOP_GOAL_MET);

  cv_goal hard = {.metric = CV_GOAL_RELMSE, .max = 1e-12, .max_spp = 700};
  ASSERT_EQ(run(&hard, &passes, 0), CV_STOP_SAMPLE_CAP);
  ASSERT_TRUE(passes >= 2);

  cv_goal cancelled = {.metric = CV_GOAL_RELMSE, .max = 1e-12, .max_spp = 700};
  ASSERT_EQ(run(&cancelled, &passes, 1), CV_STOP_CANCELLED);
  ASSERT_EQ(passes, 1);

  /* A bad goal or size is refused before anything is made. */
  cv_pass_loop_config bad = {.width = W, .height = H, .goal = {.metric = CV_GOAL_SPP}};
  cv_pass_loop *loop = NULL;
  cv_error err = {0};
  ASSERT_EQ(cv_pass_loop_new(&bad, &loop, &err), CV_EINVAL);
  ASSERT_TRUE(loop == NULL && strstr(err.message, "sample count") != NULL);
  bad.goal = easy;
  bad.width = 0;
  cv_error_clear(&err);
  ASSERT_EQ(cv_pass_loop_new(&bad, &loop, &err), CV_EINVAL);
  printf("test_pass_loop: all passed\n");
  return 0;
}
