/* svg_plot.c: the benchmarks' SVG writer (svg_plot.h). */
#include "svg_plot.h"

#include <errno.h>
#include <math.h>
#include <string.h>

int cv_svg_begin(cv_svg *s, const char *path, int width, int height, cv_error *err) {
  s->path = path;
  s->f = fopen(path, "w");
  if (!s->f) return cv_error_set(err, CV_EIO, path, 0, "cannot write: %s", strerror(errno));
  fprintf(s->f,
          "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" "
          "viewBox=\"0 0 %d %d\" font-family=\"sans-serif\">\n"
          "<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n",
          width, height, width, height);
  return CV_OK;
}

/* Text is the caller's (scene names, labels): escape what XML reserves. */
static void put_escaped(FILE *f, const char *t) {
  for (; *t; t++) {
    if (*t == '<')
      fputs("&lt;", f);
    else if (*t == '>')
      fputs("&gt;", f);
    else if (*t == '&')
      fputs("&amp;", f);
    else
      fputc(*t, f);
  }
}

void cv_svg_text(cv_svg *s, double x, double y, const char *anchor, int size, const char *text) {
  fprintf(s->f, "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"%s\" font-size=\"%d\">", x, y, anchor,
          size);
  put_escaped(s->f, text);
  fputs("</text>\n", s->f);
}

static int showable(double v, cv_svg_scale scale) {
  if (!isfinite(v)) return 0;
  if (scale == CV_SVG_LOG) return v > 0.0;
  if (scale == CV_SVG_LOGIT) return v > 0.0 && v < 1.0;
  return 1;
}

static double transform(double v, cv_svg_scale scale) {
  if (scale == CV_SVG_LOG) return log10(v);
  if (scale == CV_SVG_LOGIT) return log(v / (1.0 - v));
  return v;
}

void cv_svg_range_add(double *lo, double *hi, double v, cv_svg_scale scale) {
  if (!showable(v, scale)) return;
  if (v < *lo) *lo = v;
  if (v > *hi) *hi = v;
}

void cv_svg_range_finish(double *lo, double *hi, cv_svg_scale scale) {
  if (!(*lo <= *hi)) {
    *lo = scale == CV_SVG_LINEAR ? 0.0 : scale == CV_SVG_LOG ? 1e-3 : 0.01;
    *hi = scale == CV_SVG_LINEAR ? 1.0 : scale == CV_SVG_LOG ? 1.0 : 0.99;
    return;
  }
  if (scale == CV_SVG_LOG) {
    *lo = pow(10.0, floor(log10(*lo)));
    *hi = pow(10.0, ceil(log10(*hi)));
    if (*hi <= *lo) *hi = *lo * 10.0;
  } else if (scale == CV_SVG_LINEAR && *hi <= *lo) {
    *lo -= 0.5;
    *hi += 0.5;
  }
}

static double px(const cv_svg_axes *ax, double x) {
  double a = transform(ax->xmin, ax->xscale), b = transform(ax->xmax, ax->xscale);
  return ax->left + (transform(x, ax->xscale) - a) / (b - a) * ax->width;
}

static double py(const cv_svg_axes *ax, double y) {
  double a = transform(ax->ymin, ax->yscale), b = transform(ax->ymax, ax->yscale);
  return ax->top + ax->height - (transform(y, ax->yscale) - a) / (b - a) * ax->height;
}

static int inside(double v, double lo, double hi, cv_svg_scale scale) {
  return showable(v, scale) && v >= lo * (1 - 1e-9) && v <= hi * (1 + 1e-9);
}

/* Tick values of one axis: decades on a log axis, round probabilities on
 * a logit one, five steps on a linear one. Returns how many. */
static int ticks(double lo, double hi, cv_svg_scale scale, double *out, int max) {
  int n = 0;
  if (scale == CV_SVG_LOG) {
    /* Over two decades or fewer, 2x and 5x too: a decade alone would
     * leave a panel with two labels. */
    int fine = log10(hi / lo) <= 2.01;
    /* Over many decades, every k-th, so the labels do not overlap. */
    double step = ceil(log10(hi / lo) / 10.0);
    if (step < 1) step = 1;
    for (double e = floor(log10(lo)); e <= ceil(log10(hi)) && n < max; e += step)
      for (int m = 1; m <= 5 && n < max; m += fine ? (m == 1 ? 1 : 3) : 5) {
        double v = m * pow(10.0, e);
        if (v >= lo * (1 - 1e-9) && v <= hi * (1 + 1e-9)) out[n++] = v;
      }
  } else if (scale == CV_SVG_LOGIT) {
    static const double ps[] = {0.001, 0.01, 0.1, 0.5, 0.9, 0.99, 0.999, 0.9999};
    for (size_t i = 0; i < sizeof ps / sizeof ps[0] && n < max; i++)
      if (ps[i] >= lo && ps[i] <= hi) out[n++] = ps[i];
  } else {
    for (int i = 0; i <= 4 && n < max; i++) out[n++] = lo + (hi - lo) * i / 4.0;
  }
  return n;
}

static void tick_label(double v, cv_svg_scale scale, char *buf, size_t size) {
  if (scale == CV_SVG_LOG) {
    int e = (int)floor(log10(v) + 1e-9);
    long m = lround(v / pow(10.0, e));
    if (m == 1)
      snprintf(buf, size, "1e%d", e);
    else
      snprintf(buf, size, "%lde%d", m, e);
  } else
    snprintf(buf, size, "%g", v);
}

void cv_svg_axes_draw(cv_svg *s, const cv_svg_axes *ax) {
  FILE *f = s->f;
  fprintf(f,
          "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" fill=\"none\" "
          "stroke=\"black\"/>\n",
          ax->left, ax->top, ax->width, ax->height);
  double t[32];
  char buf[32];
  int n = ticks(ax->xmin, ax->xmax, ax->xscale, t, 32);
  for (int i = 0; i < n; i++) {
    double x = px(ax, t[i]);
    fprintf(f, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#ddd\"/>\n", x,
            ax->top, x, ax->top + ax->height);
    tick_label(t[i], ax->xscale, buf, sizeof buf);
    cv_svg_text(s, x, ax->top + ax->height + 13, "middle", 10, buf);
  }
  n = ticks(ax->ymin, ax->ymax, ax->yscale, t, 32);
  for (int i = 0; i < n; i++) {
    double y = py(ax, t[i]);
    fprintf(f, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#ddd\"/>\n",
            ax->left, y, ax->left + ax->width, y);
    tick_label(t[i], ax->yscale, buf, sizeof buf);
    cv_svg_text(s, ax->left - 4, y + 3, "end", 10, buf);
  }
  if (ax->title) cv_svg_text(s, ax->left + ax->width / 2, ax->top - 6, "middle", 12, ax->title);
  if (ax->xlabel)
    cv_svg_text(s, ax->left + ax->width / 2, ax->top + ax->height + 27, "middle", 11, ax->xlabel);
  if (ax->ylabel) {
    fprintf(f, "<g transform=\"translate(%.1f %.1f) rotate(-90)\">", ax->left - 36,
            ax->top + ax->height / 2);
    cv_svg_text(s, 0, 0, "middle", 11, ax->ylabel);
    fputs("</g>\n", f);
  }
}

static const char *dash_attr(int dash) {
  return dash == 1 ? " stroke-dasharray=\"6 3\"" : dash == 2 ? " stroke-dasharray=\"2 2\"" : "";
}

void cv_svg_line(cv_svg *s, const cv_svg_axes *ax, const double *x, const double *y, size_t n,
                 const char *color, int dash) {
  int open = 0;
  for (size_t i = 0; i <= n; i++) {
    int ok = i < n && inside(x[i], ax->xmin, ax->xmax, ax->xscale) &&
             inside(y[i], ax->ymin, ax->ymax, ax->yscale);
    if (ok) {
      if (!open)
        fprintf(s->f, "<polyline fill=\"none\" stroke=\"%s\" stroke-width=\"1.5\"%s points=\"",
                color, dash_attr(dash));
      fprintf(s->f, "%.1f,%.1f ", px(ax, x[i]), py(ax, y[i]));
      open = 1;
    } else if (open) {
      fputs("\"/>\n", s->f);
      open = 0;
    }
  }
}

static void marker(FILE *f, double x, double y, const char *color, int shape) {
  if (shape == 1)
    fprintf(f, "<path d=\"M%.1f %.1fl6 6m0 -6l-6 6\" stroke=\"%s\" stroke-width=\"1.5\"/>\n", x - 3,
            y - 3, color);
  else if (shape == 2)
    fprintf(f,
            "<rect x=\"%.1f\" y=\"%.1f\" width=\"6\" height=\"6\" fill=\"none\" stroke=\"%s\"/>\n",
            x - 3, y - 3, color);
  else
    fprintf(f, "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"2.5\" fill=\"%s\" fill-opacity=\"0.7\"/>\n", x,
            y, color);
}

void cv_svg_points(cv_svg *s, const cv_svg_axes *ax, const double *x, const double *y, size_t n,
                   const char *color, int shape) {
  for (size_t i = 0; i < n; i++)
    if (inside(x[i], ax->xmin, ax->xmax, ax->xscale) &&
        inside(y[i], ax->ymin, ax->ymax, ax->yscale))
      marker(s->f, px(ax, x[i]), py(ax, y[i]), color, shape);
}

void cv_svg_legend(cv_svg *s, cv_svg_axes *ax, const char *label, const char *color, int dash,
                   int shape) {
  double x = ax->left + ax->width - 130, y = ax->top + 12 + 13 * ax->legend_entries++;
  if (dash >= 0)
    fprintf(s->f,
            "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"%s\" "
            "stroke-width=\"1.5\"%s/>\n",
            x, y - 3, x + 16, y - 3, color, dash_attr(dash));
  else
    marker(s->f, x + 8, y - 3, color, shape);
  cv_svg_text(s, x + 20, y, "start", 10, label);
}

int cv_svg_end(cv_svg *s, cv_error *err) {
  fputs("</svg>\n", s->f);
  int bad = ferror(s->f);
  if (fclose(s->f) != 0) bad = 1;
  s->f = NULL;
  if (bad) return cv_error_set(err, CV_EIO, s->path, 0, "writing failed");
  return CV_OK;
}
