/* estimate_internal.h: the pieces of the error estimator shared between its
 * files (estimate.c runs them; kdtree.c builds the blocks). Internal to
 * daemon/. */
#ifndef CV_ESTIMATE_INTERNAL_H
#define CV_ESTIMATE_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

/* The per pixel-channel relative estimates the tree aggregates, 3 per
 * pixel, row-major; outlier entries are left out of every block statistic. */
typedef struct cv__entries {
  int width, height;
  const double *rel_sure;       /* SURE / normaliser */
  const double *rel_var;        /* estimated variance of d / normaliser */
  const unsigned char *outlier; /* non-zero: kept out (a bias outlier, or exact) */
} cv__entries;

typedef struct cv__kdtree_params {
  size_t min_leaf;     /* a child keeps at least this many pixels */
  size_t always_split; /* regions above this many pixels are always split */
  double split_z;      /* below always_split: split if the children differ by more */
} cv__kdtree_params;

/* One leaf: the rectangle [x0, x1) x [y0, y1) and the statistics of its
 * non-outlier entries. */
typedef struct cv__block {
  int x0, y0, x1, y1;
  size_t count;     /* non-outlier entries */
  double mean_sure; /* their mean relative SURE */
  double mean_var;  /* their mean relative variance */
  double se_sure;   /* standard error of mean_sure, from 4x4-pixel tile means (kdtree.c) */
} cv__block;

/* Splits the image into leaves (METHOD.md 8.4): halve the longer side;
 * always above always_split pixels, else when the halves' mean relative
 * SURE differ by more than split_z standard errors; never into a child
 * under min_leaf pixels. *blocks is new (free()). Returns 0 or CV_ENOMEM. */
int cv__kdtree_blocks(const cv__entries *entries, const cv__kdtree_params *params,
                      cv__block **blocks, size_t *count);

#endif
