/* kdtree.c: the estimator's blocks (METHOD.md 4 and 8.4). Per-pixel SURE is
 * far too noisy to use alone and one global block gets the tails wrong, so
 * the image is cut into rectangles that are as large as the data allow:
 * big regions are always split, smaller ones only where the two halves'
 * mean relative SURE differ significantly.
 *
 * The statistics are summed directly over each region's pixels (each tree
 * level reads every pixel once: O(N log N)) rather than from summed-area
 * tables, whose differences lose the small sums of a dark block next to a
 * bright one. */
#include "estimate_internal.h"

#include "cv_error.h"

#include <math.h>
#include <stdlib.h>

typedef struct sums {
  size_t n;
  double s, ss, v, vv; /* sums of rel SURE, its square, rel var, its square */
  /* Per TILE x TILE tile t of the region with n_t entries and SURE sum S_t:
   * the sums of S_t^2, S_t n_t and n_t^2, and the number of tiles. */
  double tss, tsn, tnn;
  size_t tiles;
} sums;

/* The tile of the cluster standard error (se2_clustered): neighbouring
 * entries are not independent -- a pixel's three channels share its
 * samples, and the denoiser mixes every pixel's noise into its neighbours'
 * SURE -- so the entries' own spread understates the uncertainty of a
 * block mean several times; means over small tiles are far closer to
 * independent. */
#define TILE 4

static sums region_sums(const cv__entries *e, int x0, int y0, int x1, int y1) {
  sums r = {0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0};
  for (int ty = y0; ty < y1; ty += TILE)
    for (int tx = x0; tx < x1; tx += TILE) {
      size_t tn = 0;
      double ts = 0.0;
      int ye = ty + TILE < y1 ? ty + TILE : y1, xe = tx + TILE < x1 ? tx + TILE : x1;
      for (int y = ty; y < ye; y++) {
        size_t row = (size_t)y * (size_t)e->width;
        for (int x = tx; x < xe; x++) {
          size_t j = 3 * (row + (size_t)x);
          for (int c = 0; c < 3; c++) {
            if (e->outlier[j + c]) continue;
            double s = e->rel_sure[j + c];
            tn++;
            ts += s;
            r.ss += s * s;
            double v = e->rel_var[j + c];
            r.v += v;
            r.vv += v * v;
          }
        }
      }
      if (!tn) continue;
      r.n += tn;
      r.s += ts;
      r.tss += ts * ts;
      r.tsn += ts * (double)tn;
      r.tnn += (double)tn * (double)tn;
      r.tiles++;
    }
  return r;
}

/* Mean and squared standard error of the mean of n values with sum s and
 * sum of squares ss (the entries' own spread). */
static double mean_of(size_t n, double s) { return n ? s / (double)n : 0.0; }
static double se2_of(size_t n, double s, double ss) {
  if (n < 2) return 0.0;
  double m = mean_of(n, s);
  double var = (ss - (double)n * m * m) / (double)(n - 1);
  return var > 0.0 ? var / (double)n : 0.0;
}

/* Do two halves differ by more than z standard errors in the mean of one
 * quantity? With no spread at all, any difference counts. */
static int differ(size_t na, double sa, double ssa, size_t nc, double sc, double ssc, double z) {
  if (!na || !nc) return 0;
  double se2 = se2_of(na, sa, ssa) + se2_of(nc, sc, ssc);
  double diff = fabs(mean_of(na, sa) - mean_of(nc, sc));
  return se2 > 0.0 ? diff > z * sqrt(se2) : diff > 0.0;
}

/* Squared standard error of the mean SURE from the tiles' sums (the
 * cluster-robust form of a ratio mean): T/(T-1) sum_t (S_t - M n_t)^2 / N^2.
 * With a single tile, the entries' own spread is all there is. */
static double se2_clustered(const sums *r) {
  if (r->tiles < 2) return se2_of(r->n, r->s, r->ss);
  double n = (double)r->n, m = r->s / n;
  double dev = r->tss - 2.0 * m * r->tsn + m * m * r->tnn;
  double t = (double)r->tiles;
  return dev > 0.0 ? t / (t - 1.0) * dev / (n * n) : 0.0;
}

typedef struct region {
  int x0, y0, x1, y1;
} region;

typedef struct builder {
  const cv__entries *e;
  const cv__kdtree_params *p;
  cv__block *blocks;
  size_t count, capacity;
  region *stack;
  size_t depth, stack_capacity;
} builder;

static int push_region(builder *b, region r) {
  if (b->depth == b->stack_capacity) {
    size_t cap = b->stack_capacity ? 2 * b->stack_capacity : 64;
    region *s = realloc(b->stack, cap * sizeof *s);
    if (!s) return CV_ENOMEM;
    b->stack = s;
    b->stack_capacity = cap;
  }
  b->stack[b->depth++] = r;
  return CV_OK;
}

static int add_leaf(builder *b, region r, const sums *s) {
  if (b->count == b->capacity) {
    size_t cap = b->capacity ? 2 * b->capacity : 64;
    cv__block *nb = realloc(b->blocks, cap * sizeof *nb);
    if (!nb) return CV_ENOMEM;
    b->blocks = nb;
    b->capacity = cap;
  }
  cv__block *k = &b->blocks[b->count++];
  k->x0 = r.x0;
  k->y0 = r.y0;
  k->x1 = r.x1;
  k->y1 = r.y1;
  k->count = s->n;
  k->mean_sure = mean_of(s->n, s->s);
  k->mean_var = mean_of(s->n, s->v);
  k->se_sure = sqrt(se2_clustered(s));
  return CV_OK;
}

/* Decides one region: pushes its halves, or records it as a leaf. */
static int visit(builder *b, region r) {
  int w = r.x1 - r.x0, h = r.y1 - r.y0;
  size_t pixels = (size_t)w * (size_t)h;
  region a = r, c = r;
  if (w >= h) {
    a.x1 = c.x0 = r.x0 + w / 2;
  } else {
    a.y1 = c.y0 = r.y0 + h / 2;
  }
  size_t pa = (size_t)(a.x1 - a.x0) * (size_t)(a.y1 - a.y0);
  size_t pc = pixels - pa;
  int can_split = pa >= b->p->min_leaf && pc >= b->p->min_leaf;
  if (can_split && pixels > b->p->always_split) {
    int rc = push_region(b, a);
    return rc ? rc : push_region(b, c);
  }
  const cv__entries *e = b->e;
  if (can_split) {
    sums sa = region_sums(e, a.x0, a.y0, a.x1, a.y1);
    sums sc = region_sums(e, c.x0, c.y0, c.x1, c.y1);
    double z = b->p->split_z;
    /* METHOD 8.4 splits on SURE alone; SURE is so noisy on real renders
     * that the tree then rarely splits at all and one block mixes, say, an
     * emitter with empty background. The variance estimate is far less
     * noisy and tells such regions apart, so a difference in either
     * splits. */
    if (differ(sa.n, sa.s, sa.ss, sc.n, sc.s, sc.ss, z) ||
        differ(sa.n, sa.v, sa.vv, sc.n, sc.v, sc.vv, z)) {
      int rc = push_region(b, a);
      return rc ? rc : push_region(b, c);
    }
    sums all = {sa.n + sc.n,   sa.s + sc.s,         sa.ss + sc.ss,   sa.v + sc.v,
                sa.vv + sc.vv, sa.tss + sc.tss,     sa.tsn + sc.tsn, sa.tnn + sc.tnn,
                sa.tiles + sc.tiles};
    return add_leaf(b, r, &all);
  }
  sums all = region_sums(e, r.x0, r.y0, r.x1, r.y1);
  return add_leaf(b, r, &all);
}

int cv__kdtree_blocks(const cv__entries *entries, const cv__kdtree_params *params,
                      cv__block **blocks, size_t *count) {
  builder b = {entries, params, NULL, 0, 0, NULL, 0, 0};
  int rc = push_region(&b, (region){0, 0, entries->width, entries->height});
  while (rc == CV_OK && b.depth > 0) rc = visit(&b, b.stack[--b.depth]);
  free(b.stack);
  if (rc) {
    free(b.blocks);
    return rc;
  }
  *blocks = b.blocks;
  *count = b.count;
  return CV_OK;
}
