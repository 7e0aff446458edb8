/* time_vs_error_out.c: bench/time_vs_error.c's results as CSV files and
 * SVG plots (time_vs_error.h). */
#include "cv_array.h"
#include "cv_goal.h"
#include "reference_scenes.h"
#include "svg_plot.h"
#include "time_vs_error.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- the results ---- */

int tve_add_row(tve_results *res, const tve_row *r) {
  int rc = cv_array_reserve((void **)&res->rows, &res->cap, res->count + 1, sizeof *res->rows);
  if (rc) return rc;
  res->rows[res->count++] = *r;
  return CV_OK;
}

int tve_add_curve(tve_results *res, const tve_curve *c) {
  int rc = cv_array_reserve((void **)&res->curves, &res->cap_curves, res->num_curves + 1,
                            sizeof *res->curves);
  if (rc) return rc;
  res->curves[res->num_curves++] = *c;
  return CV_OK;
}

void tve_results_free(tve_results *res) {
  free(res->rows);
  free(res->curves);
  memset(res, 0, sizeof *res);
}

/* ---- CSV ---- */

static const char *const kind_names[] = {"fixed", "oracle", "pass", "stop"};
static const char *const goal_names[] = {"relmse", "p95"};

/* An unknown number is an empty field, so readers see "missing", not a
 * string "nan". */
static void put_num(FILE *f, double v) {
  if (isfinite(v))
    fprintf(f, ",%.6g", v);
  else
    fputs(",", f);
}

static int open_out(const char *dir, const char *name, char *path, size_t size, FILE **f,
                    cv_error *err) {
  if (snprintf(path, size, "%s/%s", dir, name) >= (int)size)
    return cv_error_set(err, CV_ELIMIT, dir, 0, "path too long");
  *f = fopen(path, "w");
  if (!*f) return cv_error_set(err, CV_EIO, path, 0, "cannot write: %s", strerror(errno));
  return CV_OK;
}

static int close_out(FILE *f, const char *path, cv_error *err) {
  int bad = ferror(f);
  if (fclose(f) != 0) bad = 1;
  return bad ? cv_error_set(err, CV_EIO, path, 0, "writing failed") : CV_OK;
}

int tve_write_csv(const tve_results *res, const char *dir, cv_error *err) {
  char path[PATH_MAX];
  FILE *f;
  int rc = open_out(dir, "time_vs_error.csv", path, sizeof path, &f, err);
  if (rc) return rc;
  fputs(
      "kind,scene,size,goal,goal_value,seed,pass,spp,seconds,render_seconds,denoise_seconds,"
      "estimate_seconds,true_noisy_relmse,true_noisy_p95,true_relmse,true_p95,true_p95_raw,"
      "est_noisy_relmse,est_relmse,est_relmse_se,est_p95,est_p95_se,met,stop,oracle_spp,"
      "oracle_seconds,spp_ratio,seconds_ratio,tile_rank\n",
      f);
  for (size_t i = 0; i < res->count; i++) {
    const tve_row *r = &res->rows[i];
    fprintf(f, "%s,%s,%d,%s", kind_names[r->kind], r->scene, r->size,
            r->goal >= 0 ? goal_names[r->goal] : "");
    put_num(f, r->goal_value);
    fprintf(f, ",%llu,%d,%u", (unsigned long long)r->seed, r->pass, r->spp);
    const double v[] = {r->seconds,          r->render_seconds,    r->denoise_seconds,
                        r->estimate_seconds, r->true_noisy_relmse, r->true_noisy_p95,
                        r->true_relmse,      r->true_p95,          r->true_p95_raw,
                        r->est_noisy_relmse, r->est_relmse,        r->est_relmse_se,
                        r->est_p95,          r->est_p95_se};
    for (size_t k = 0; k < sizeof v / sizeof v[0]; k++) put_num(f, v[k]);
    if (r->met >= 0)
      fprintf(f, ",%d", r->met);
    else
      fputs(",", f);
    fprintf(f, ",%s", r->stop);
    put_num(f, r->oracle_spp);
    put_num(f, r->oracle_seconds);
    put_num(f, r->spp_ratio);
    put_num(f, r->seconds_ratio);
    put_num(f, r->tile_rank);
    fputc('\n', f);
  }
  if ((rc = close_out(f, path, err))) return rc;
  if ((rc = open_out(dir, "curves.csv", path, sizeof path, &f, err))) return rc;
  fputs("scene,spp,p,estimated,true\n", f);
  for (size_t i = 0; i < res->num_curves; i++) {
    const tve_curve *c = &res->curves[i];
    for (int k = 0; k < TVE_CURVE_POINTS; k++) {
      fprintf(f, "%s,%u,%.6g", c->scene, c->spp, c->p[k]);
      put_num(f, c->est[k]);
      put_num(f, c->truth[k]);
      fputc('\n', f);
    }
  }
  return close_out(f, path, err);
}

/* ---- plots ---- */

#define PANEL_W 380
#define PANEL_H 250
#define MARGIN_L 70
#define MARGIN_T 30
#define MARGIN_B 45
#define MARGIN_R 20
#define CELL_W (MARGIN_L + PANEL_W + MARGIN_R)
#define CELL_H (MARGIN_T + PANEL_H + MARGIN_B)
#define MAX_SCENES 32

static const char *const palette[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e",
                                      "#8c564b", "#e377c2", "#17becf", "#7f7f7f"};
#define PALETTE (sizeof palette / sizeof palette[0])

/* The scenes in the order they were run. Returns how many. */
static size_t scene_list(const tve_results *res, const char **out) {
  size_t n = 0;
  for (size_t i = 0; i < res->count; i++) {
    size_t k = 0;
    while (k < n && strcmp(out[k], res->rows[i].scene) != 0) k++;
    if (k == n && n < MAX_SCENES) out[n++] = res->rows[i].scene;
  }
  return n;
}

static cv_svg_axes cell(int col, int row) {
  cv_svg_axes ax;
  memset(&ax, 0, sizeof ax);
  ax.left = col * CELL_W + MARGIN_L;
  ax.top = row * CELL_H + MARGIN_T;
  ax.width = PANEL_W;
  ax.height = PANEL_H;
  ax.xscale = ax.yscale = CV_SVG_LOG;
  ax.xmin = ax.ymin = INFINITY;
  ax.xmax = ax.ymax = -INFINITY;
  return ax;
}

static double metric(const tve_row *r, int goal, int noisy) {
  if (noisy) return goal ? r->true_noisy_p95 : r->true_noisy_relmse;
  return goal ? r->true_p95 : r->true_relmse;
}

/* Plot 1: per scene and metric, true error against wall seconds: the
 * fixed series noisy and denoised, the goal, the oracle's check and the
 * goal-driven runs' stops. */
/* Room for one x and one y per row of res, the most any plot draws in one
 * series. Returns 0 or CV_ENOMEM (then both are NULL). */
static int point_buffers(const tve_results *res, double **x, double **y) {
  size_t cap = res->count ? res->count : 1;
  *x = malloc(cap * sizeof **x);
  *y = malloc(cap * sizeof **y);
  if (*x && *y) return CV_OK;
  free(*x);
  free(*y);
  *x = *y = NULL;
  return CV_ENOMEM;
}

static int plot_error_vs_seconds(const tve_results *res, const char *path, cv_error *err) {
  const char *scenes[MAX_SCENES];
  size_t ns = scene_list(res, scenes);
  cv_svg s;
  int rc = cv_svg_begin(&s, path, 2 * CELL_W, (int)(ns ? ns : 1) * CELL_H, err);
  if (rc) return rc;
  double *x, *y;
  if ((rc = point_buffers(res, &x, &y))) {
    cv_svg_end(&s, err);
    return cv_error_set(err, rc, path, 0, "out of memory");
  }
  for (size_t si = 0; si < ns; si++)
    for (int g = 0; g < 2; g++) {
      cv_svg_axes ax = cell(g, (int)si);
      char title[160];
      snprintf(title, sizeof title, "%s: %s", scenes[si], g ? "p95 RelSE" : "mean relMSE");
      ax.title = title;
      ax.xlabel = "wall seconds";
      ax.ylabel = g ? "true p95" : "true relMSE";
      for (size_t i = 0; i < res->count; i++) {
        const tve_row *r = &res->rows[i];
        if (strcmp(r->scene, scenes[si]) != 0) continue;
        if (r->kind == TVE_FIXED) {
          cv_svg_range_add(&ax.xmin, &ax.xmax, r->render_seconds, ax.xscale);
          cv_svg_range_add(&ax.ymin, &ax.ymax, metric(r, g, 1), ax.yscale);
        }
        if (r->kind != TVE_PASS && (r->kind == TVE_FIXED || r->goal == g)) {
          cv_svg_range_add(&ax.xmin, &ax.xmax, r->seconds, ax.xscale);
          cv_svg_range_add(&ax.ymin, &ax.ymax, metric(r, g, 0), ax.yscale);
        }
      }
      cv_svg_range_finish(&ax.xmin, &ax.xmax, ax.xscale);
      cv_svg_range_finish(&ax.ymin, &ax.ymax, ax.yscale);
      cv_svg_axes_draw(&s, &ax);
      size_t n = 0;
      for (int noisy = 1; noisy >= 0; noisy--) {
        n = 0;
        for (size_t i = 0; i < res->count; i++) {
          const tve_row *r = &res->rows[i];
          if (r->kind != TVE_FIXED || strcmp(r->scene, scenes[si]) != 0) continue;
          x[n] = noisy ? r->render_seconds : r->render_seconds + r->denoise_seconds;
          y[n++] = metric(r, g, noisy);
        }
        cv_svg_line(&s, &ax, x, y, n, noisy ? "#888" : "#1f77b4", 0);
        cv_svg_points(&s, &ax, x, y, n, noisy ? "#888" : "#1f77b4", 0);
      }
      cv_svg_legend(&s, &ax, "noisy, fixed spp", "#888", 0, -1);
      cv_svg_legend(&s, &ax, "denoised, fixed spp", "#1f77b4", 0, -1);
      double goal = NAN;
      n = 0;
      for (size_t i = 0; i < res->count; i++) {
        const tve_row *r = &res->rows[i];
        if (r->kind != TVE_ORACLE || r->goal != g || strcmp(r->scene, scenes[si]) != 0) continue;
        goal = r->goal_value;
        x[n] = r->seconds;
        y[n++] = metric(r, g, 0);
      }
      if (isfinite(goal)) {
        double gx[2] = {ax.xmin, ax.xmax}, gy[2] = {goal, goal};
        cv_svg_line(&s, &ax, gx, gy, 2, "#2ca02c", 1);
        cv_svg_legend(&s, &ax, "goal", "#2ca02c", 1, -1);
      }
      cv_svg_points(&s, &ax, x, y, n, "#000", 2);
      cv_svg_legend(&s, &ax, "oracle check", "#000", -1, 2);
      n = 0;
      for (size_t i = 0; i < res->count; i++) {
        const tve_row *r = &res->rows[i];
        if (r->kind != TVE_STOP || r->goal != g || strcmp(r->scene, scenes[si]) != 0) continue;
        x[n] = r->seconds;
        y[n++] = metric(r, g, 0);
      }
      cv_svg_points(&s, &ax, x, y, n, "#d62728", 1);
      cv_svg_legend(&s, &ax, "goal-driven stops", "#d62728", -1, 1);
    }
  free(x);
  free(y);
  return cv_svg_end(&s, err);
}

/* Plot 2: every goal-driven pass's estimate against its true error, per
 * metric, coloured by scene, with the diagonal. */
static int plot_estimated_vs_true(const tve_results *res, const char *path, cv_error *err) {
  const char *scenes[MAX_SCENES];
  size_t ns = scene_list(res, scenes);
  cv_svg s;
  int rc = cv_svg_begin(&s, path, 2 * CELL_W, CELL_H + 20, err);
  if (rc) return rc;
  double *x, *y;
  if ((rc = point_buffers(res, &x, &y))) {
    cv_svg_end(&s, err);
    return cv_error_set(err, rc, path, 0, "out of memory");
  }
  for (int g = 0; g < 2; g++) {
    cv_svg_axes ax = cell(g, 0);
    ax.title = g ? "p95: estimated vs true, every goal-driven pass"
                 : "relMSE: estimated vs true, every goal-driven pass";
    ax.xlabel = "true (reference's noise subtracted)";
    ax.ylabel = "estimated";
    for (size_t i = 0; i < res->count; i++) {
      const tve_row *r = &res->rows[i];
      if (r->kind != TVE_PASS) continue;
      double t = metric(r, g, 0), e = g ? r->est_p95 : r->est_relmse;
      cv_svg_range_add(&ax.xmin, &ax.xmax, t, ax.xscale);
      cv_svg_range_add(&ax.xmin, &ax.xmax, e, ax.xscale);
    }
    cv_svg_range_finish(&ax.xmin, &ax.xmax, ax.xscale);
    ax.ymin = ax.xmin;
    ax.ymax = ax.xmax;
    cv_svg_axes_draw(&s, &ax);
    double dx[2] = {ax.xmin, ax.xmax};
    cv_svg_line(&s, &ax, dx, dx, 2, "#888", 1);
    for (size_t si = 0; si < ns; si++) {
      size_t n = 0;
      for (size_t i = 0; i < res->count; i++) {
        const tve_row *r = &res->rows[i];
        if (r->kind != TVE_PASS || strcmp(r->scene, scenes[si]) != 0) continue;
        x[n] = metric(r, g, 0);
        y[n++] = g ? r->est_p95 : r->est_relmse;
      }
      cv_svg_points(&s, &ax, x, y, n, palette[si % PALETTE], 0);
      cv_svg_legend(&s, &ax, scenes[si], palette[si % PALETTE], -1, 0);
    }
  }
  free(x);
  free(y);
  return cv_svg_end(&s, err);
}

/* Plot 3: per scene, the estimated percentile curve of the denoised image
 * beside the true one: logit-spaced p on x, log error on y (the curve
 * cv_report writes). */
static int plot_percentiles(const tve_results *res, const char *path, cv_error *err) {
  size_t n = res->num_curves, cols = n < 3 ? (n ? n : 1) : 3, rows = (n + cols - 1) / cols;
  cv_svg s;
  int rc = cv_svg_begin(&s, path, (int)cols * CELL_W, (int)(rows ? rows : 1) * CELL_H, err);
  if (rc) return rc;
  for (size_t i = 0; i < n; i++) {
    const tve_curve *c = &res->curves[i];
    cv_svg_axes ax = cell((int)(i % cols), (int)(i / cols));
    ax.xscale = CV_SVG_LOGIT;
    char title[160];
    snprintf(title, sizeof title, "%s, %u spp: RelSE percentiles", c->scene, c->spp);
    ax.title = title;
    ax.xlabel = "p (logit scale)";
    ax.ylabel = "RelSE at p";
    ax.xmin = c->p[0];
    ax.xmax = c->p[TVE_CURVE_POINTS - 1];
    for (int k = 0; k < TVE_CURVE_POINTS; k++) {
      cv_svg_range_add(&ax.ymin, &ax.ymax, c->est[k], ax.yscale);
      cv_svg_range_add(&ax.ymin, &ax.ymax, c->truth[k], ax.yscale);
    }
    /* The low tail goes to 1e-30 and below (pixel-channels with almost no
     * error): eight decades under the top show what matters. */
    if (ax.ymin < ax.ymax * 1e-8) ax.ymin = ax.ymax * 1e-8;
    cv_svg_range_finish(&ax.ymin, &ax.ymax, ax.yscale);
    cv_svg_axes_draw(&s, &ax);
    cv_svg_line(&s, &ax, c->p, c->truth, TVE_CURVE_POINTS, "#000", 1);
    cv_svg_line(&s, &ax, c->p, c->est, TVE_CURVE_POINTS, "#d62728", 0);
    /* The legend at the top left, where the rising curves are low. */
    cv_svg_axes lg = ax;
    lg.left = ax.left - ax.width + 140;
    cv_svg_legend(&s, &lg, "true", "#000", 1, -1);
    cv_svg_legend(&s, &lg, "estimated", "#d62728", 0, -1);
  }
  return cv_svg_end(&s, err);
}

int tve_write_plots(const tve_results *res, const char *dir, cv_error *err) {
  char path[PATH_MAX];
  int rc;
  if (snprintf(path, sizeof path, "%s/error_vs_seconds.svg", dir) >= (int)sizeof path)
    return cv_error_set(err, CV_ELIMIT, dir, 0, "path too long");
  if ((rc = plot_error_vs_seconds(res, path, err))) return rc;
  snprintf(path, sizeof path, "%s/estimated_vs_true.svg", dir);
  if ((rc = plot_estimated_vs_true(res, path, err))) return rc;
  snprintf(path, sizeof path, "%s/percentiles.svg", dir);
  return plot_percentiles(res, path, err);
}

/* ---- reading the CSV back (--replot) ---- */

/* Splits line at commas in place into at most max fields. */
static int split(char *line, char **fields, int max) {
  int n = 0;
  line[strcspn(line, "\r\n")] = '\0';
  for (char *p = line; n < max;) {
    fields[n++] = p;
    char *c = strchr(p, ',');
    if (!c) break;
    *c = '\0';
    p = c + 1;
  }
  return n;
}

static double num(const char *s) { return *s ? strtod(s, NULL) : NAN; }

/* Names from the file mapped to the static strings the rows hold: scenes
 * from the reference table, stop reasons from cv_stop_reason_name. */
static const char *static_scene(const char *name) {
  const cv_ref_scene *rs = cv_ref_scene_find(name);
  return rs ? rs->name : NULL;
}

static const char *static_stop(const char *name) {
  for (int r = CV_STOP_RUNNING; r <= CV_STOP_CANCELLED; r++)
    if (strcmp(cv_stop_reason_name((cv_stop_reason)r), name) == 0)
      return cv_stop_reason_name((cv_stop_reason)r);
  return "";
}

int tve_read_csv(tve_results *res, const char *dir, cv_error *err) {
  char path[PATH_MAX], line[4096];
  char *f[40];
  if (snprintf(path, sizeof path, "%s/time_vs_error.csv", dir) >= (int)sizeof path)
    return cv_error_set(err, CV_ELIMIT, dir, 0, "path too long");
  FILE *in = fopen(path, "r");
  if (!in) return cv_error_set(err, CV_EIO, path, 0, "cannot read: %s", strerror(errno));
  int rc = CV_OK, lineno = 0;
  while (rc == CV_OK && fgets(line, sizeof line, in)) {
    if (++lineno == 1) continue;
    /* 28 columns before tile_rank was added: such files still replot. */
    int columns = split(line, f, 40);
    if ((columns != 28 && columns != 29) || !static_scene(f[1])) {
      rc = cv_error_set(err, CV_EPARSE, path, lineno, "not a time_vs_error row");
      break;
    }
    tve_row r;
    memset(&r, 0, sizeof r);
    r.kind = TVE_FIXED;
    for (int k = 0; k < 4; k++)
      if (strcmp(f[0], kind_names[k]) == 0) r.kind = (tve_kind)k;
    r.scene = static_scene(f[1]);
    r.size = atoi(f[2]);
    r.goal = strcmp(f[3], "relmse") == 0 ? 0 : strcmp(f[3], "p95") == 0 ? 1 : -1;
    r.goal_value = num(f[4]);
    r.seed = strtoull(f[5], NULL, 10);
    r.pass = atoi(f[6]);
    r.spp = (uint32_t)strtoul(f[7], NULL, 10);
    double *v[] = {&r.seconds,          &r.render_seconds,    &r.denoise_seconds,
                   &r.estimate_seconds, &r.true_noisy_relmse, &r.true_noisy_p95,
                   &r.true_relmse,      &r.true_p95,          &r.true_p95_raw,
                   &r.est_noisy_relmse, &r.est_relmse,        &r.est_relmse_se,
                   &r.est_p95,          &r.est_p95_se};
    for (int k = 0; k < 14; k++) *v[k] = num(f[8 + k]);
    r.met = *f[22] ? atoi(f[22]) : -1;
    r.stop = static_stop(f[23]);
    r.oracle_spp = num(f[24]);
    r.oracle_seconds = num(f[25]);
    r.spp_ratio = num(f[26]);
    r.seconds_ratio = num(f[27]);
    r.tile_rank = columns > 28 ? num(f[28]) : NAN;
    if (tve_add_row(res, &r)) rc = cv_error_set(err, CV_ENOMEM, path, lineno, "out of memory");
  }
  fclose(in);
  if (rc) return rc;
  snprintf(path, sizeof path, "%s/curves.csv", dir);
  if (!(in = fopen(path, "r")))
    return cv_error_set(err, CV_EIO, path, 0, "cannot read: %s", strerror(errno));
  lineno = 0;
  tve_curve c;
  int k = 0;
  while (rc == CV_OK && fgets(line, sizeof line, in)) {
    if (++lineno == 1) continue;
    if (split(line, f, 40) != 5 || !static_scene(f[0])) {
      rc = cv_error_set(err, CV_EPARSE, path, lineno, "not a curves row");
      break;
    }
    /* A curve's points are consecutive rows, TVE_CURVE_POINTS of them. */
    c.scene = static_scene(f[0]);
    c.spp = (uint32_t)strtoul(f[1], NULL, 10);
    c.p[k] = num(f[2]);
    c.est[k] = num(f[3]);
    c.truth[k] = num(f[4]);
    if (++k == TVE_CURVE_POINTS) {
      k = 0;
      if (tve_add_curve(res, &c)) rc = cv_error_set(err, CV_ENOMEM, path, lineno, "out of memory");
    }
  }
  fclose(in);
  return rc;
}
