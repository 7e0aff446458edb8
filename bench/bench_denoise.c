/* bench_denoise.c: how much each built-in denoiser lowers the error of the
 * renderer's images, and how fast it is (`ninja -C build bench-denoise`;
 * bench/README.md describes the method and the last figures).
 *
 * For every reference scene (tests/reference_scenes.h, the accuracy tests'
 * table): 128x128 renders at 4, 16, 64 and 256 spp (one sample sequence:
 * [0,4), then [4,16) merged in, and so on), each denoised by every denoiser,
 * against the high-spp reference of an independent seed that the tests use
 * too: the committed one when its key is fresh, else one rendered once into
 * the cache (BENCH_CACHE). Then the speed on a 1024x1024 render, and the
 * project's goals with PASS/MISS. A denoiser that fails is reported and
 * skipped; the benchmark itself never fails on a number. */
#include "cv_denoise.h"
#include "cv_image.h"
#include "cv_monotonic.h"
#include "cv_render.h"
#include "reference_scenes.h"

#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#ifndef CV_SOURCE_ROOT
#define CV_SOURCE_ROOT "."
#endif
#ifndef CV_BENCH_CACHE_DEFAULT
#define CV_BENCH_CACHE_DEFAULT "build/bench-cache"
#endif
#ifndef CV_BUILDTYPE
#define CV_BUILDTYPE "unknown"
#endif

#define SIDE CV_REFERENCE_SIDE
#define TIMING_SIDE 1024
#define TIMING_SPP 16
#define NOISY_SEED 1
#define REL_EPS 0.01
#define MAX_DENOISERS 16
#define MAX_SCENES 16
#define MAX_SELECT 32

static const uint32_t spps[] = {4, 16, 64, 256};
enum { NUM_SPPS = sizeof spps / sizeof spps[0] };

/* The reference scenes (borrowed from the library) and how many. */
static const cv_ref_scene *scenes;
static size_t num_scenes;

static double load_average(void) {
  double l[1];
  return getloadavg(l, 1) == 1 ? l[0] : -1.0;
}

/* --param DENOISER:NAME=VALUE, for tuning runs: applied to that denoiser
 * after new, before commit. */
typedef struct bench_param {
  char denoiser[64], name[64];
  double value;
} bench_param;
static bench_param params[MAX_SELECT];
static int num_params;

static int parse_param(const char *text) {
  const char *colon = strchr(text, ':'), *eq = strchr(text, '=');
  if (!colon || !eq || eq < colon || num_params >= MAX_SELECT) return -1;
  bench_param *p = &params[num_params];
  size_t dn = (size_t)(colon - text), nn = (size_t)(eq - colon - 1);
  if (dn == 0 || nn == 0 || dn >= sizeof p->denoiser || nn >= sizeof p->name) return -1;
  memcpy(p->denoiser, text, dn);
  p->denoiser[dn] = 0;
  memcpy(p->name, colon + 1, nn);
  p->name[nn] = 0;
  char *end = NULL;
  p->value = strtod(eq + 1, &end);
  if (end == eq + 1 || *end) return -1;
  num_params++;
  return 0;
}

static int apply_params(cv_denoiser *d, const char *name, cv_error *err) {
  for (int i = 0; i < num_params; i++)
    if (strcmp(params[i].denoiser, name) == 0) {
      int rc = cv_denoiser_set_param(d, params[i].name, params[i].value, err);
      if (rc) return rc;
    }
  return 0;
}

/* new + commit + execute; times in seconds. Returns 0, or prints why not. */
static int run_denoiser(const char *name, const cv_film *in, float *out, double *commit_s,
                        double *execute_s, char *why, size_t why_size) {
  cv_denoiser *d = NULL;
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  int rc = cv_denoiser_new(name, &d, &err);
  if (rc) {
    snprintf(why, why_size, "new: %s", cv_error_format(&err, buf, sizeof buf));
    return rc;
  }
  rc = apply_params(d, name, &err);
  if (rc) {
    snprintf(why, why_size, "param: %s", cv_error_format(&err, buf, sizeof buf));
    cv_denoiser_release(d);
    return rc;
  }
  cv_denoise_guides g = cv_denoise_guides_of_film(in);
  double t0 = cv__monotonic_seconds();
  rc = cv_denoiser_commit(d, &g, &err);
  double t1 = cv__monotonic_seconds();
  if (rc) {
    snprintf(why, why_size, "commit: %s", cv_error_format(&err, buf, sizeof buf));
  } else {
    rc = cv_denoiser_execute(d, in->color, out);
    if (rc) snprintf(why, why_size, "execute: %s", cv_strerror(rc));
  }
  double t2 = cv__monotonic_seconds();
  if (commit_s) *commit_s = t1 - t0;
  if (execute_s) *execute_s = t2 - t1;
  cv_denoiser_release(d);
  return rc;
}

/* ---- error figures ---- */

typedef struct rel_mse {
  double raw;       /* mean over pixel-channels of (x - ref)^2 / (ref^2 + eps) */
  double corrected; /* the same with the reference's variance subtracted */
} rel_mse;

static rel_mse relative_mse(const float *x, const cv_reference *r, size_t count) {
  double raw = 0.0, corr = 0.0;
  for (size_t i = 0; i < count; i++) {
    double ref = r->mean[i], d = (double)x[i] - ref, norm = ref * ref + REL_EPS;
    raw += d * d / norm;
    corr += (d * d - (double)r->variance[i]) / norm;
  }
  rel_mse e = {raw / (double)count, corr / (double)count};
  return e;
}

/* ---- results and goals ---- */

typedef struct result {
  int ran;        /* 1 if the denoiser produced an image */
  double ratio;   /* noisy / denoised corrected relMSE */
  double den_rel; /* denoised corrected relMSE */
} result;

static const char *denoisers[MAX_DENOISERS];
static int num_denoisers;
static result results[MAX_SCENES][NUM_SPPS][MAX_DENOISERS];
static int scene_ran[MAX_SCENES];

static void print_ratio(double noisy, double den, char *buf, size_t size) {
  if (den > 0.0)
    snprintf(buf, size, "%8.2fx", noisy / den);
  else
    snprintf(buf, size, "%9s", "ref-noise");
}

/* Renders, denoises and prints one scene; ref_spp (0: the table's)
 * replaces the scene's reference spp. */
static void bench_one(size_t si, const cv_ref_paths *paths, uint32_t ref_spp) {
  cv_ref_scene scene_copy = scenes[si];
  if (ref_spp) scene_copy.ref_spp = ref_spp;
  const cv_ref_scene *rs = &scene_copy;
  cv_scene *scene = NULL;
  cv_render_settings st;
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  if (cv_ref_scene_load(paths, rs, &scene, &st, &err)) {
    printf("%-26s cannot load: %s\n", rs->name, cv_error_format(&err, buf, sizeof buf));
    return;
  }
  cv_reference ref;
  int rc = cv_reference_get(paths, rs, scene, &st, &ref, &err);
  if (rc) {
    printf("%-26s no reference: %s\n", rs->name, cv_error_format(&err, buf, sizeof buf));
    cv_scene_free(scene);
    return;
  }
  st.seed = NOISY_SEED;

  size_t count = (size_t)SIDE * SIDE * 3;
  double ref_noise = 0.0;
  for (size_t i = 0; i < count; i++)
    ref_noise += ref.variance[i] / ((double)ref.mean[i] * ref.mean[i] + REL_EPS);
  ref_noise /= (double)count;
  printf("\n%s (reference %u spp, %s, its own relMSE %.2e; key %s)\n", rs->name, ref.spp,
         cv_reference_origin_name(ref.origin), ref_noise, ref.key);
  printf("  %5s %11s %11s  %-12s %11s %11s %9s %8s\n", "spp", "noisy raw", "noisy corr", "denoiser",
         "den raw", "den corr", "ratio", "ms");

  cv_moments m, part;
  float *out = malloc(count * sizeof *out);
  if (!out || cv_moments_init(&m, 0, 0, SIDE, SIDE)) {
    printf("  out of memory\n");
    free(out);
    cv_reference_free(&ref);
    cv_scene_free(scene);
    return;
  }
  uint32_t done = 0;
  for (int s = 0; s < NUM_SPPS; s++) {
    /* Samples [done, spps[s]) merged in: the same sample sequence as one
     * render of [0, spps[s]). */
    if (cv_moments_init(&part, 0, 0, SIDE, SIDE) ||
        cv_render_image(scene, &st, done, spps[s], &part, NULL, NULL) ||
        cv_moments_merge(&m, &part)) {
      printf("  %5u render failed\n", spps[s]);
      cv_moments_free(&part);
      break;
    }
    cv_moments_free(&part);
    done = spps[s];
    cv_film in;
    if (cv_film_from_moments(&in, &m, NULL)) {
      printf("  %5u out of memory\n", spps[s]);
      break;
    }
    rel_mse noisy = relative_mse(in.color, &ref, count);
    for (int d = 0; d < num_denoisers; d++) {
      char why[CV_ERROR_MESSAGE_MAX + 400];
      double tc = 0.0, te = 0.0;
      rc = run_denoiser(denoisers[d], &in, out, &tc, &te, why, sizeof why);
      if (rc) {
        printf("  %5u %11.4e %11.4e  %-12s FAILED: %s\n", spps[s], noisy.raw, noisy.corrected,
               denoisers[d], why);
        continue;
      }
      rel_mse den = relative_mse(out, &ref, count);
      char ratio[32];
      print_ratio(noisy.corrected, den.corrected, ratio, sizeof ratio);
      printf("  %5u %11.4e %11.4e  %-12s %11.4e %11.4e %s %8.1f\n", spps[s], noisy.raw,
             noisy.corrected, denoisers[d], den.raw, den.corrected, ratio, (tc + te) * 1e3);
      result *r = &results[si][s][d];
      r->ran = 1;
      r->den_rel = den.corrected;
      r->ratio = den.corrected > 0.0 ? noisy.corrected / den.corrected : INFINITY;
    }
    cv_film_free(&in);
    fflush(stdout);
  }
  scene_ran[si] = done == spps[NUM_SPPS - 1];
  cv_moments_free(&m);
  free(out);
  cv_reference_free(&ref);
  cv_scene_free(scene);
}

/* ms per megapixel of new + commit + execute on a 1024x1024 Cornell box
 * (the best of 3 runs, so the figure is the denoiser's, not the other
 * processes'). Fills ms_per_mp[d] (NAN when it failed). */
static void bench_speed(double ms_per_mp[MAX_DENOISERS]) {
  for (int d = 0; d < num_denoisers; d++) ms_per_mp[d] = NAN;
  cv_scene *scene = NULL;
  cv_error err = {0};
  if (cv_scene_load("cornell-box", NULL, &scene, &err)) {
    printf("speed: cannot load the cornell box: %s\n", err.message);
    return;
  }
  cv_render_settings st;
  cv_render_settings_default(&st);
  st.width = st.height = TIMING_SIDE;
  cv_moments m;
  if (cv_moments_init(&m, 0, 0, TIMING_SIDE, TIMING_SIDE)) {
    cv_scene_free(scene);
    return;
  }
  fprintf(stderr, "bench-denoise: rendering the %dx%d speed image, %d spp ...\n", TIMING_SIDE,
          TIMING_SIDE, TIMING_SPP);
  double t0 = cv__monotonic_seconds();
  int rc = cv_render_image(scene, &st, 0, TIMING_SPP, &m, NULL, NULL);
  double render_s = cv__monotonic_seconds() - t0;
  cv_scene_free(scene);
  cv_film in;
  if (rc || cv_film_from_moments(&in, &m, NULL)) {
    printf("speed: the %dx%d render failed\n", TIMING_SIDE, TIMING_SIDE);
    cv_moments_free(&m);
    return;
  }
  cv_moments_free(&m);
  float *out = malloc((size_t)TIMING_SIDE * TIMING_SIDE * 3 * sizeof *out);
  double mp = (double)TIMING_SIDE * TIMING_SIDE * 1e-6;
  printf("\nspeed: cornell-box %dx%d, %d spp (rendered in %.1f s), best of 3, load %.2f\n",
         TIMING_SIDE, TIMING_SIDE, TIMING_SPP, render_s, load_average());
  printf("  %-12s %10s %10s %10s %12s\n", "denoiser", "commit ms", "execute ms", "total ms",
         "total ms/MP");
  for (int d = 0; d < num_denoisers && out; d++) {
    double best_c = INFINITY, best_e = INFINITY;
    char why[CV_ERROR_MESSAGE_MAX + 400];
    for (int round = 0; round < 3; round++) {
      double tc, te;
      if (run_denoiser(denoisers[d], &in, out, &tc, &te, why, sizeof why)) {
        best_c = NAN;
        break;
      }
      best_c = fmin(best_c, tc);
      best_e = fmin(best_e, te);
    }
    if (isnan(best_c)) {
      printf("  %-12s FAILED: %s\n", denoisers[d], why);
      continue;
    }
    ms_per_mp[d] = (best_c + best_e) * 1e3 / mp;
    printf("  %-12s %10.1f %10.1f %10.1f %12.1f\n", denoisers[d], best_c * 1e3, best_e * 1e3,
           (best_c + best_e) * 1e3, ms_per_mp[d]);
  }
  free(out);
  cv_film_free(&in);
}

/* Worst ratio over the scenes that count, at spp index s; *which = its
 * scene; returns NAN if the denoiser has no result for one of them. */
static double worst_ratio(int d, int s, int cornell_only, int *which, int *missing) {
  double worst = INFINITY;
  *which = -1;
  *missing = 0;
  for (size_t si = 0; si < num_scenes; si++) {
    if (cornell_only && !scenes[si].cornell) continue;
    if (!scene_ran[si]) continue;
    const result *r = &results[si][s][d];
    if (!r->ran) {
      (*missing)++;
      continue;
    }
    if (r->ratio < worst) {
      worst = r->ratio;
      *which = (int)si;
    }
  }
  return worst;
}

static void print_goal(const char *what, double value, int pass, int which, int missing,
                       const char *unit) {
  char where[64] = "";
  if (which >= 0) snprintf(where, sizeof where, " (worst: %s)", scenes[which].name);
  if (missing)
    printf("    %-44s MISS  %d run(s) failed\n", what, missing);
  else if (isinf(value) && which < 0)
    printf("    %-44s MISS  no scene ran\n", what);
  else
    printf("    %-44s %s  %.*f%s%s\n", what, pass ? "PASS" : "MISS", value < 10.0 ? 3 : 1, value,
           unit, where);
}

static void usage(FILE *f) {
  fprintf(f,
          "usage: bench_denoise [--scene NAME]... [--denoiser NAME]... [--cache DIR]\n"
          "                     [--scenes DIR] [--ref-spp N] [--no-speed]\n"
          "                     [--param DENOISER:NAME=VALUE]...\n"
          "--ref-spp N overrides every scene's reference spp (quick looks; own cache entry;\n"
          "the committed references are not used then).\n"
          "References: the committed ones in %s/tests/data/references when fresh, else\n"
          "rendered into the cache. Environment: BENCH_CACHE (reference cache, default %s),\n"
          "CV_SCENES (default %s/scenes).\n",
          CV_SOURCE_ROOT, CV_BENCH_CACHE_DEFAULT, CV_SOURCE_ROOT);
}

int main(int argc, char **argv) {
  const char *cache_dir = getenv("BENCH_CACHE");
  const char *scenes_dir = getenv("CV_SCENES");
  const char *pick_scenes[MAX_SELECT], *pick_denoisers[MAX_SELECT];
  int num_pick_scenes = 0, num_pick_denoisers = 0, speed = 1;
  uint32_t ref_spp = 0;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    const char *v = i + 1 < argc ? argv[i + 1] : NULL;
    if (strcmp(a, "--scene") == 0 && v && num_pick_scenes < MAX_SELECT)
      pick_scenes[num_pick_scenes++] = argv[++i];
    else if (strcmp(a, "--denoiser") == 0 && v && num_pick_denoisers < MAX_SELECT)
      pick_denoisers[num_pick_denoisers++] = argv[++i];
    else if (strcmp(a, "--cache") == 0 && v)
      cache_dir = argv[++i];
    else if (strcmp(a, "--scenes") == 0 && v)
      scenes_dir = argv[++i];
    else if (strcmp(a, "--ref-spp") == 0 && v && atol(v) >= 2 && atol(v) <= (1L << 24))
      ref_spp = (uint32_t)atol(argv[++i]);
    else if (strcmp(a, "--no-speed") == 0)
      speed = 0;
    else if (strcmp(a, "--param") == 0 && v && parse_param(v) == 0)
      i++;
    else if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
      usage(stdout);
      return 0;
    } else {
      fprintf(stderr, "bench_denoise: bad argument '%s'\n", a);
      usage(stderr);
      return 2;
    }
  }
  if (!cache_dir || !cache_dir[0]) cache_dir = CV_BENCH_CACHE_DEFAULT;
  char default_scenes[4096];
  if (!scenes_dir || !scenes_dir[0]) {
    snprintf(default_scenes, sizeof default_scenes, "%s/scenes", CV_SOURCE_ROOT);
    scenes_dir = default_scenes;
  }
  char real_scenes[PATH_MAX];
  if (realpath(scenes_dir, real_scenes)) scenes_dir = real_scenes;
  for (const char *const *n = cv_denoiser_names(); *n && num_denoisers < MAX_DENOISERS; n++) {
    int wanted = num_pick_denoisers == 0;
    for (int i = 0; i < num_pick_denoisers; i++) wanted |= strcmp(pick_denoisers[i], *n) == 0;
    if (wanted) denoisers[num_denoisers++] = *n;
  }
  scenes = cv_ref_scenes(&num_scenes);
  if (num_scenes > MAX_SCENES) {
    fprintf(stderr, "bench_denoise: %zu reference scenes, room for %d (MAX_SCENES)\n", num_scenes,
            MAX_SCENES);
    return 1;
  }
  int wanted_scene[MAX_SCENES];
  for (size_t si = 0; si < num_scenes; si++) {
    wanted_scene[si] = num_pick_scenes == 0;
    for (int i = 0; i < num_pick_scenes; i++)
      wanted_scene[si] |= strcmp(pick_scenes[i], scenes[si].name) == 0;
  }
  for (int i = 0; i < num_pick_scenes; i++) {
    int known = 0;
    for (size_t si = 0; si < num_scenes; si++)
      known |= strcmp(pick_scenes[i], scenes[si].name) == 0;
    if (!known) {
      fprintf(stderr, "bench_denoise: no scene called '%s' (have:", pick_scenes[i]);
      for (size_t si = 0; si < num_scenes; si++) fprintf(stderr, " %s", scenes[si].name);
      fprintf(stderr, ")\n");
      return 2;
    }
  }
  for (int i = 0; i < num_pick_denoisers; i++) {
    int known = 0;
    for (int d = 0; d < num_denoisers; d++) known |= strcmp(pick_denoisers[i], denoisers[d]) == 0;
    if (!known) {
      fprintf(stderr, "bench_denoise: no denoiser called '%s'\n", pick_denoisers[i]);
      return 2;
    }
  }
  /* The tests' committed references are the same images (same table, key
   * and settings), so a fresh one saves a render; with --ref-spp none can
   * match, so they are not looked at (no "stale" note about them). The
   * library creates the cache when it first renders into it. */
  char committed[4096];
  snprintf(committed, sizeof committed, "%s/tests/data/references", CV_SOURCE_ROOT);
  cv_ref_paths paths;
  cv_error err = {0};
  if (cv_ref_paths_init(&paths, CV_SOURCE_ROOT, scenes_dir, ref_spp ? NULL : committed, cache_dir,
                        &err)) {
    char buf[CV_ERROR_MESSAGE_MAX + 300];
    fprintf(stderr, "bench_denoise: %s\n", cv_error_format(&err, buf, sizeof buf));
    return 1;
  }

  time_t t = time(NULL);
  char date[64];
  strftime(date, sizeof date, "%Y-%m-%d %H:%M UTC", gmtime(&t));
  printf("converge denoiser benchmark, %s, %ld cores, %s build, load %.2f\n", date,
         sysconf(_SC_NPROCESSORS_ONLN), CV_BUILDTYPE, load_average());
  printf("images %dx%d at", SIDE, SIDE);
  for (int s = 0; s < NUM_SPPS; s++) printf(" %u", spps[s]);
  printf(" spp (seed %d), references of seed %#x; denoisers:", NOISY_SEED,
         (unsigned)CV_REFERENCE_SEED);
  for (int d = 0; d < num_denoisers; d++) printf(" %s", denoisers[d]);
  printf(
      "\nrelMSE = mean over pixel-channels of (x - ref)^2 / (ref^2 + %.2g); \"corr\" subtracts\n"
      "the reference's variance of the mean from each squared error (its own noise);\n"
      "ratio = noisy corr / denoised corr; ms = commit + execute at %dx%d\n",
      REL_EPS, SIDE, SIDE);
  printf("scenes: %s; references: %s, cache: %s\n", scenes_dir,
         paths.committed_dir[0] ? paths.committed_dir : "(not with --ref-spp)", cache_dir);
  fflush(stdout);

  for (size_t si = 0; si < num_scenes; si++)
    if (wanted_scene[si]) bench_one(si, &paths, ref_spp);

  double ms_per_mp[MAX_DENOISERS];
  for (int d = 0; d < MAX_DENOISERS; d++) ms_per_mp[d] = NAN;
  if (speed) bench_speed(ms_per_mp);

  int s16 = 1, s256 = 3;
  printf("\ngoals (relMSE corrected for the reference's noise):\n");
  for (int d = 0; d < num_denoisers; d++) {
    printf("  %s\n", denoisers[d]);
    int which, missing;
    double v = worst_ratio(d, s16, 1, &which, &missing);
    print_goal(">= 10x at 16 spp on the Cornell boxes", v, v >= 10.0, which, missing, "x");
    v = worst_ratio(d, s16, 0, &which, &missing);
    print_goal(">= 3x at 16 spp on every scene", v, v >= 3.0, which, missing, "x");
    v = worst_ratio(d, s256, 0, &which, &missing);
    print_goal("denoised <= noisy at 256 spp (ratio >= 1)", v, v >= 1.0, which, missing, "x");
    if (!speed)
      printf("    %-44s not measured (--no-speed)\n", "< 1000 ms/MP");
    else if (isnan(ms_per_mp[d]))
      printf("    %-44s MISS  failed\n", "< 1000 ms/MP");
    else
      printf("    %-44s %s  %.0f ms/MP\n", "< 1000 ms/MP", ms_per_mp[d] < 1000.0 ? "PASS" : "MISS",
             ms_per_mp[d]);
  }
  return 0;
}
