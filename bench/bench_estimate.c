/* bench_estimate.c: what the error estimate costs (`ninja -C build
 * bench-estimate`). The built-in Cornell box at 64 spp, rendered once; then,
 * for every denoiser, the best of four of: commit (the guides), execute
 * (the denoise itself), and the estimator (its probe denoises included,
 * and the mean and the p90, p95, p99 and a p95 goal with their standard
 * errors, as the pass loop asks them after every pass),
 * in ms per megapixel, and the share of a 64-spp pass that denoise +
 * estimate take beside the render. Prints figures; asserts nothing. */
#include "cv_analysis.h"
#include "cv_monotonic.h"
#include "cv_render.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double load_average(void) {
  double l[1];
  return getloadavg(l, 1) == 1 ? l[0] : -1.0;
}

int main(int argc, char **argv) {
  int side = argc > 1 ? atoi(argv[1]) : 512;
  if (side < 16 || side > 8192) {
    fprintf(stderr, "usage: bench_estimate [SIDE (16..8192, default 512)]\n");
    return 2;
  }
  const uint32_t spp = 64;
  cv_error err = {0};
  cv_scene *scene;
  cv_scene_options opt;
  cv_scene_options_default(&opt);
  if (cv_scene_load("cornell-box", &opt, &scene, &err)) {
    fprintf(stderr, "bench_estimate: %s\n", err.message);
    return 1;
  }
  cv_render_settings rs;
  cv_render_settings_default(&rs);
  rs.width = rs.height = side;
  cv_moments m;
  if (cv_moments_init(&m, 0, 0, side, side)) return 1;
  double t0 = cv__monotonic_seconds();
  if (cv_render_image(scene, &rs, 0, spp, &m, NULL, NULL)) return 1;
  double render_s = cv__monotonic_seconds() - t0;
  cv_film film;
  if (cv_film_from_moments(&film, &m, &err)) return 1;
  double mp = (double)side * side * 1e-6;
  printf("bench-estimate: cornell-box %dx%d, %u spp, rendered in %.2f s (%.0f ms/MP), load %.2f\n",
         side, side, spp, render_s, render_s * 1e3 / mp, load_average());
  printf("  %-11s %10s %10s %11s %10s %13s\n", "denoiser", "commit", "execute", "estimate",
         "est/exec", "pass share");
  for (const char *const *name = cv_denoiser_names(); *name; name++) {
    double best_commit = 1e30, best_exec = 1e30, best_est = 1e30;
    /* One denoiser and estimator for all rounds, as the pass loop keeps
     * them between passes (the first round pays for fresh pages). */
    cv_denoiser *d;
    cv_estimator *e;
    float *out = malloc(3 * cv_film_pixels(&film) * sizeof *out);
    if (!out || cv_denoiser_new(*name, &d, &err) || cv_estimator_new(&e, &err)) return 1;
    for (int round = 0; round < 4; round++) {
      cv_denoise_guides g = cv_denoise_guides_of_film(&film);
      double a = cv__monotonic_seconds();
      if (cv_denoiser_commit(d, &g, &err)) return 1;
      double b = cv__monotonic_seconds();
      if (cv_denoiser_execute(d, film.color, out)) return 1;
      double c = cv__monotonic_seconds();
      if (cv_estimator_run(e, &film, NULL, d, out, &err)) return 1;
      /* What the pass loop asks of every estimate (its pass record and a
       * p95 goal): the percentiles' standard errors are computed here. */
      double se;
      cv_estimator_relmse(e, &se);
      static const double asked[] = {0.90, 0.95, 0.99, 0.95};
      for (size_t k = 0; k < sizeof asked / sizeof asked[0]; k++)
        cv_estimator_percentile(e, asked[k], &se);
      double dd = cv__monotonic_seconds();
      if (b - a < best_commit) best_commit = b - a;
      if (c - b < best_exec) best_exec = c - b;
      if (dd - c < best_est) best_est = dd - c;
    }
    cv_estimator_release(e);
    cv_denoiser_release(d);
    free(out);
    double analysis = best_commit + best_exec + best_est;
    printf("  %-11s %7.0f ms %7.0f ms %8.0f ms %9.2fx %12.1f%%   (ms per MP: %.0f / %.0f / %.0f)\n",
           *name, best_commit * 1e3, best_exec * 1e3, best_est * 1e3, best_est / best_exec,
           100.0 * analysis / (analysis + render_s), best_commit * 1e3 / mp, best_exec * 1e3 / mp,
           best_est * 1e3 / mp);
  }
  printf(
      "  (pass share: (commit + execute + estimate) / (that + the 64-spp render); a later\n"
      "   pass renders only its new samples, so its share is larger when passes are small)\n");
  cv_film_free(&film);
  cv_moments_free(&m);
  cv_scene_free(scene);
  return 0;
}
