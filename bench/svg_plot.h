/* svg_plot.h: a small SVG writer for the benchmarks' plots: panels with
 * linear, log10 or logit axes, polylines, markers and a legend. Enough for
 * bench/time_vs_error.c's figures, with no plotting package to install.
 *
 * cv_svg_begin -> per panel: set a cv_svg_axes, cv_svg_axes_draw, then
 * lines / points / legend entries -> cv_svg_end. Points that the axis
 * cannot show (non-finite; <= 0 on a log axis; outside (0,1) on a logit
 * one) are skipped, and a line breaks there. */
#ifndef CV_SVG_PLOT_H
#define CV_SVG_PLOT_H

#include "cv_error.h"

#include <stddef.h>
#include <stdio.h>

typedef enum cv_svg_scale { CV_SVG_LINEAR = 0, CV_SVG_LOG, CV_SVG_LOGIT } cv_svg_scale;

typedef struct cv_svg {
  FILE *f;
  const char *path; /* borrowed */
} cv_svg;

typedef struct cv_svg_axes {
  double left, top, width, height; /* the plot area, in SVG pixels */
  double xmin, xmax, ymin, ymax;   /* data range (cv_svg_range_* help) */
  cv_svg_scale xscale, yscale;
  const char *title, *xlabel, *ylabel; /* borrowed, may be NULL */
  int legend_entries;                  /* cv_svg_legend's counter; 0 at the start */
} cv_svg_axes;

/* Opens path for writing a width x height picture. CV_EIO with err. */
int cv_svg_begin(cv_svg *s, const char *path, int width, int height, cv_error *err);

/* A text at (x, y) pixels; anchor "start", "middle" or "end". */
void cv_svg_text(cv_svg *s, double x, double y, const char *anchor, int size, const char *text);

/* Widens [*lo, *hi] to hold v when the scale can show v. Start with
 * *lo = INFINITY, *hi = -INFINITY. */
void cv_svg_range_add(double *lo, double *hi, double v, cv_svg_scale scale);

/* Makes an empty or one-value range drawable and, on a log axis, rounds
 * it out to decades. */
void cv_svg_range_finish(double *lo, double *hi, cv_svg_scale scale);

/* Frame, ticks, tick labels, axis labels and title. */
void cv_svg_axes_draw(cv_svg *s, const cv_svg_axes *ax);

/* A polyline through (x[i], y[i]); dash: 0 solid, 1 dashed, 2 dotted. */
void cv_svg_line(cv_svg *s, const cv_svg_axes *ax, const double *x, const double *y, size_t n,
                 const char *color, int dash);

/* Markers at (x[i], y[i]): shape 0 filled circle, 1 cross, 2 open square. */
void cv_svg_points(cv_svg *s, const cv_svg_axes *ax, const double *x, const double *y, size_t n,
                   const char *color, int shape);

/* The next legend entry in the panel's top-right corner: a short line
 * (dash >= 0) or a marker (shape >= 0, dash < 0). */
void cv_svg_legend(cv_svg *s, cv_svg_axes *ax, const char *label, const char *color, int dash,
                   int shape);

/* Closes the picture. CV_EIO with err if writing failed. */
int cv_svg_end(cv_svg *s, cv_error *err);

#endif
