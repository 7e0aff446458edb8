/* test_rejected.c: NaN and Inf samples from a worker, end to end on the
 * coordinator's side (daemon/cv_farm.h) without a network: a simulated
 * worker adds samples with cv_pixel_add_sample, as the renderer does,
 * some of them NaN or +-Inf; the unit results carry the per-pixel rejected
 * counts on the wire; the farm merges them. Checked:
 *  - the job's status counts every rejected sample exactly (the count the
 *    HTTP job, report.json and /metrics show), the merged frame agrees,
 *    and no rejected sample reached a mean or an M2;
 *  - a result whose wire pixels are themselves non-finite (a NaN mean, an
 *    Inf M2) or whose counts do not add up is refused, merged nowhere and
 *    counted nowhere, and the unit is still there for a good result;
 *  - through the daemon's jobs (cv_jobs.h: the pass loop, the analysis
 *    thread, the store), the job's JSON and its report.json carry the
 *    same count once it is done;
 *  - a finite sample too bright for float32 (1e20: M2 1e40) still arrives
 *    as a finite, saturated unit instead of one the coordinator refuses
 *    (which dropped every worker that rendered it). */
#include "cv_farm.h"
#include "cv_job_spec.h"
#include "cv_jobs.h"
#include "cv_store.h"
#include "cv_test.h"
#include "test_util.h"

#include <float.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#define W 32
#define H 16
#define TILE 16
#define UNIT_SPP 4
#define SPP 8

static char scene_path[512];

static cv_farm *new_job(uint64_t *job) {
  cv_farm *f;
  cv_error err = {0};
  ASSERT_OK(cv_farm_new(1000, &f, NULL));
  cv_farm_job_spec spec = {0};
  ASSERT_OK(cv_farm_add_scene(f, scene_path, "cornell-box.builtin", spec.scene_hash, &err));
  spec.width = W;
  spec.height = H;
  spec.seed = 3;
  spec.max_depth = 4;
  spec.rr_start_depth = 3;
  spec.spp = SPP;
  spec.pass_spp = SPP;
  spec.tile = TILE;
  spec.unit_spp = UNIT_SPP;
  if (cv_farm_add_job(f, &spec, job, &err)) CV_FAIL("add job: %s", err.message);
  return f;
}

/* Which sample of pixel (x, y) is poisoned, and with what: about one
 * pixel in five gets a NaN, an Inf or a -Inf in its colour or a feature. */
static double poison(int x, int y, uint32_t s, int *feature) {
  unsigned h = (unsigned)x * 73856093u ^ (unsigned)y * 19349663u ^ s * 83492791u;
  *feature = (h >> 8) & 1;
  switch (h % 15) {
    case 0:
      return NAN;
    case 1:
      return INFINITY;
    case 2:
      return -INFINITY;
    default:
      return 0.0; /* finite: not poisoned */
  }
}

/* Renders a unit the way the worker adds samples: every finite sample of a
 * pixel is 0.25 + x/100, so the merged mean must be exactly that. Returns
 * the samples rejected. */
static uint64_t render(const cv_msg_unit_assign *a, unsigned char *pixels, double bright) {
  cv_moments m;
  uint64_t rejected = 0;
  ASSERT_OK(cv_moments_init(&m, (int)a->x0, (int)a->y0, (int)a->tile_w, (int)a->tile_h));
  for (uint32_t ty = 0; ty < a->tile_h; ty++)
    for (uint32_t tx = 0; tx < a->tile_w; tx++) {
      int x = (int)(a->x0 + tx), y = (int)(a->y0 + ty);
      cv_pixel_moments *p = &m.pixels[ty * a->tile_w + tx];
      for (uint32_t s = a->spp_begin; s < a->spp_end; s++) {
        double v = 0.25 + x / 100.0;
        if (bright > 0.0 && x == 3 && y == 2 && s == 1) v = bright;
        double rgb[3] = {v, v, v}, feat[CV_FEATURE_COUNT] = {0.5, 0.5, 0.5, 0, 0, 1, 2};
        int feature;
        double bad = poison(x, y, s, &feature);
        if (bad != 0.0) (feature ? feat : rgb)[(s + (uint32_t)x) % 3] = bad;
        int accepted = cv_pixel_add_sample(p, rgb, feat);
        ASSERT_EQ(accepted, bad == 0.0);
        rejected += (uint64_t)!accepted;
      }
    }
  cv_wire_pixels_pack(&m, pixels);
  cv_moments_free(&m);
  return rejected;
}

static int deliver(cv_farm *f, const cv_msg_unit_assign *a, const unsigned char *px,
                   cv_error *err) {
  cv_msg_unit_result r = {a->unit_id,   a->x0,      a->y0, a->tile_w, a->tile_h,
                          a->spp_begin, a->spp_end, 0.0f,  px};
  int merged;
  uint64_t other;
  int rc = cv_farm_result(f, 1, &r, &merged, &other, err);
  if (rc == 0 && !merged) CV_FAIL("unit %llu not merged", (unsigned long long)a->unit_id);
  return rc;
}

/* Overwrites float number k (0 = colour mean R) of pixel i of packed pixels. */
static void poke(unsigned char *px, size_t i, int k, float v) {
  memcpy(px + i * CV_WIRE_PIXEL_BYTES + 8 + 4 * (size_t)k, &v, 4);
}

static void test_counted_never_merged(void) {
  uint64_t job;
  cv_farm *f = new_job(&job);
  static cv_msg_unit_assign units[16];
  static unsigned char px[TILE * TILE * CV_WIRE_PIXEL_BYTES], bad[sizeof px];
  size_t n = cv_farm_next(f, 1, 0, units, 16);
  ASSERT_EQ(n, (W / TILE) * (H / TILE) * (SPP / UNIT_SPP));
  uint64_t expected = 0;
  cv_farm_job_status st;
  for (size_t k = 0; k < n; k++) {
    uint64_t rejected = render(&units[k], px, 0.0);
    ASSERT_TRUE(rejected > 0); /* every unit has some: the sum is not luck */
    cv_error err = {0};
    /* First the same unit with its wire pixels broken: refused, counted
     * nowhere. A NaN mean, an Inf M2, a -Inf feature mean, and counts that
     * do not add up to the unit's range. */
    const struct {
      int field;
      float value;
      const char *needle;
    } breaks[] = {{0, NAN, "non-finite"},
                  {4, INFINITY, "non-finite"},
                  {6 + 3, -INFINITY, "non-finite"},
                  {-1, 0, "rejected samples for a range"}};
    for (size_t b = 0; b < sizeof breaks / sizeof breaks[0]; b++) {
      memcpy(bad, px, sizeof bad);
      size_t pixel = 5 + 7 * b;
      if (breaks[b].field >= 0) {
        poke(bad, pixel, breaks[b].field, breaks[b].value);
      } else {
        uint32_t one_more;
        memcpy(&one_more, bad + pixel * CV_WIRE_PIXEL_BYTES + 4, 4);
        one_more++; /* the wire is little-endian, like every machine we run on */
        memcpy(bad + pixel * CV_WIRE_PIXEL_BYTES + 4, &one_more, 4);
      }
      memset(&err, 0, sizeof err);
      int rc = deliver(f, &units[k], bad, &err);
      if (rc >= 0 || !strstr(err.message, breaks[b].needle))
        CV_FAIL("unit %zu, break %zu: rc %d, '%s'", k, b, rc, err.message);
      ASSERT_OK(cv_farm_job_status_get(f, job, &st));
      ASSERT_EQ(st.units_merged, k);
      ASSERT_EQ(st.rejected_samples, expected);
    }
    if (deliver(f, &units[k], px, &err)) CV_FAIL("unit %zu: %s", k, err.message);
    expected += rejected;
    ASSERT_OK(cv_farm_job_status_get(f, job, &st));
    ASSERT_EQ(st.units_merged, k + 1);
    ASSERT_EQ(st.rejected_samples, expected);
  }
  ASSERT_TRUE(st.done);
  const cv_moments *frame = cv_farm_job_frame(f, job);
  ASSERT_TRUE(frame != NULL);
  ASSERT_EQ(cv_moments_rejected(frame), expected);
  /* Each pixel: accepted + rejected = SPP, and the means are exactly the
   * finite samples' value, M2 exactly 0: nothing of a NaN or Inf merged
   * (after the float32 of the wire, which is exact for 0 and rounds the
   * mean once). */
  for (int y = 0; y < H; y++)
    for (int x = 0; x < W; x++) {
      const cv_pixel_moments *p = &frame->pixels[(size_t)y * W + x];
      uint32_t rejected = 0;
      for (uint32_t s = 0; s < SPP; s++) {
        int feature;
        rejected += poison(x, y, s, &feature) != 0.0;
      }
      ASSERT_EQ(p->rejected, rejected);
      ASSERT_EQ(p->n, SPP - rejected);
      if (p->n == 0) continue;
      for (int c = 0; c < 3; c++) {
        if (p->mean[c] != (double)(float)(0.25 + x / 100.0) || p->m2[c] != 0.0)
          CV_FAIL("pixel (%d, %d) channel %d: mean %.17g M2 %g", x, y, c, p->mean[c], p->m2[c]);
      }
      for (int k = 0; k < CV_FEATURE_COUNT; k++)
        ASSERT_TRUE(isfinite(p->feature_mean[k]) && p->feature_m2[k] == 0.0);
    }
  printf("rejected: %llu non-finite samples counted, none merged; broken wire pixels refused\n",
         (unsigned long long)expected);
  cv_farm_free(f);
}

static void test_beyond_float(void) {
  uint64_t job;
  cv_farm *f = new_job(&job);
  static cv_msg_unit_assign units[16];
  static unsigned char px[TILE * TILE * CV_WIRE_PIXEL_BYTES];
  size_t n = cv_farm_next(f, 1, 0, units, 16);
  for (size_t k = 0; k < n; k++) {
    (void)render(&units[k], px, 1e20);
    cv_error err = {0};
    if (deliver(f, &units[k], px, &err))
      CV_FAIL("unit %zu with a 1e20 sample refused: %s", k, err.message);
  }
  cv_farm_job_status st;
  ASSERT_OK(cv_farm_job_status_get(f, job, &st));
  ASSERT_TRUE(st.done);
  const cv_pixel_moments *p = &cv_farm_job_frame(f, job)->pixels[2 * W + 3];
  ASSERT_TRUE(isfinite(p->mean[0]) && isfinite(p->m2[0]));
  ASSERT_TRUE(p->m2[0] >= (double)FLT_MAX); /* saturated, and still the brightest */
  cv_farm_free(f);
}

/* The same poisoned units through cv_jobs: the job JSON (GET /api/jobs/ID,
 * whose farm status /metrics sums) and report.json count them. */
static void test_job_report(const char *dir) {
  cv_farm *farm;
  cv_store *store;
  cv_jobs *jobs;
  cv_error err = {0};
  char path[600];
  ASSERT_OK(cv_farm_new(60000, &farm, NULL));
  ASSERT_OK(cv_store_open(cv_test_pathf(path, sizeof path, "%s/converge.db", dir), &store, &err));
  cv_jobs_config cfg = {.state_dir = dir, .farm = farm, .store = store, .analysis_threads = 1};
  ASSERT_OK(cv_jobs_new(&cfg, &jobs, &err));
  const char *text =
      "{\"scene\":\"cornell-box\",\"spp\":8,\"pass_spp\":8,\"width\":32,"
      "\"height\":16,\"tile\":16,\"unit_spp\":4}";
  cv_job_spec spec;
  uint64_t id;
  if (cv_job_spec_parse(text, strlen(text), &spec, &err) || cv_jobs_submit(jobs, &spec, &id, &err))
    CV_FAIL("submit: %s", err.message);
  static cv_msg_unit_assign units[16];
  static unsigned char px[TILE * TILE * CV_WIRE_PIXEL_BYTES];
  size_t n = cv_farm_next(farm, 1, 0, units, 16);
  ASSERT_EQ(n, 4);
  uint64_t expected = 0;
  for (size_t k = 0; k < n; k++) {
    expected += render(&units[k], px, 0.0);
    if (deliver(farm, &units[k], px, &err)) CV_FAIL("unit %zu: %s", k, err.message);
  }
  /* The analysis thread denoises, estimates and writes the report. */
  for (int i = 0; i < 3000 && cv_jobs_active(jobs, id); i++) {
    cv_jobs_poll(jobs, (uint64_t)i * 10);
    nanosleep(&(struct timespec){0, 10000000}, NULL);
  }
  if (cv_jobs_active(jobs, id)) CV_FAIL("the job did not finish in 30 s");
  json_t *j = cv_jobs_json(jobs, id, 0);
  ASSERT_TRUE(j != NULL);
  ASSERT_TRUE(strcmp(json_string_value(json_object_get(j, "state")), "done") == 0);
  ASSERT_EQ(json_integer_value(json_object_get(j, "rejected_samples")), expected);
  json_decref(j);
  json_error_t jerr;
  json_t *report = json_load_file(
      cv_test_pathf(path, sizeof path, "%s/jobs/%llu/report.json", dir, (unsigned long long)id), 0,
      &jerr);
  if (!report) CV_FAIL("%s: %s", path, jerr.text);
  ASSERT_EQ(json_integer_value(json_object_get(report, "rejected_samples")), expected);
  json_decref(report);
  printf("rejected: %llu counted in the job JSON and report.json\n", (unsigned long long)expected);
  cv_jobs_free(jobs);
  cv_store_close(store);
  cv_farm_free(farm);
}

int main(void) {
  char dir[256];
  cv_test_make_tmpdir(dir, sizeof dir, "cv-rejected");
  snprintf(scene_path, sizeof scene_path, "%s/cornell-box.builtin", dir);
  cv_test_write_file(scene_path, "cornell-box", 11);
  test_counted_never_merged();
  test_beyond_float();
  test_job_report(dir);
  cv_test_remove_tree(dir);
  printf("test_rejected: ok\n");
  return 0;
}
