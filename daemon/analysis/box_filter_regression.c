/* box_filter_regression.c: deterministic separable box sums in double and
 * the per-thread scratch pool of the regression denoiser.
 *
 * Why not plain sliding sums: subtracting what leaves the window lets
 * rounding error build up along a whole column (and a 1e8 firefly leaves a
 * residue in every later sum), and the result would depend on where a band
 * started, so a different thread count would change bits. Here the column
 * sums restart from an exact sum every VBLOCK rows and the row sums every
 * HBLOCK columns, at positions fixed in the image: at most a few add/
 * subtract steps separate any sum from an exact one, and a band that starts
 * inside a block replays the same steps from the block start. */
#include "denoise_impl.h"
#include "denoise_regression.h"

#include <stdlib.h>
#include <string.h>

#define VBLOCK 8
#define HBLOCK 32

int cv__rbox_pool_init(cv__rbox_pool *pool, int slots, size_t per_slot) {
  pool->slots = slots;
  pool->per_slot = per_slot;
  pool->mem = NULL;
  pool->busy = NULL;
  if (slots < 1 || per_slot > (size_t)-1 / sizeof(double) / (size_t)slots) return CV_ENOMEM;
  pool->mem = malloc(sizeof(double) * per_slot * (size_t)slots);
  pool->busy = malloc(sizeof(atomic_int) * (size_t)slots);
  if (!pool->mem || !pool->busy) {
    cv__rbox_pool_free(pool);
    return CV_ENOMEM;
  }
  for (int i = 0; i < slots; i++) atomic_init(&pool->busy[i], 0);
  return CV_OK;
}

void cv__rbox_pool_free(cv__rbox_pool *pool) {
  free(pool->mem);
  free(pool->busy);
  pool->mem = NULL;
  pool->busy = NULL;
}

int cv__rbox_pool_acquire(cv__rbox_pool *pool) {
  /* cv__parallel_rows never runs more bands at once than there are slots. */
  for (;;)
    for (int i = 0; i < pool->slots; i++)
      if (atomic_exchange(&pool->busy[i], 1) == 0) return i;
}

double *cv__rbox_pool_slot(cv__rbox_pool *pool, int slot) {
  return pool->mem + pool->per_slot * (size_t)slot;
}

void cv__rbox_pool_release(cv__rbox_pool *pool, int slot) { atomic_store(&pool->busy[slot], 0); }

size_t cv__rbox_scratch(int width, int channels) { return 3 * (size_t)width * (size_t)channels; }

double cv__rbox_count(int x, int y, int width, int height, int r) {
  int x0 = x - r < 0 ? 0 : x - r, x1 = x + r >= width ? width - 1 : x + r;
  int y0 = y - r < 0 ? 0 : y - r, y1 = y + r >= height ? height - 1 : y + r;
  return (double)(x1 - x0 + 1) * (double)(y1 - y0 + 1);
}

static void add_row(double *acc, const double *row, size_t n) {
  for (size_t i = 0; i < n; i++) acc[i] += row[i];
}

static void sub_row(double *acc, const double *row, size_t n) {
  for (size_t i = 0; i < n; i++) acc[i] -= row[i];
}

/* Moves the column sums from window centre row t-1 to t. */
static void slide_rows(const cv__rbox_pass *p, double *col, double *tmp, int t) {
  size_t n = (size_t)p->width * (size_t)p->channels;
  if (t + p->radius < p->height) {
    p->gen(p->ctx, t + p->radius, tmp);
    add_row(col, tmp, n);
  }
  if (t - p->radius - 1 >= 0) {
    p->gen(p->ctx, t - p->radius - 1, tmp);
    sub_row(col, tmp, n);
  }
}

/* Horizontal window sums of one row of column sums. */
static void row_sums(const cv__rbox_pass *p, const double *col, double *out) {
  int w = p->width, r = p->radius, c = p->channels;
  for (int x = 0; x < w; x++) {
    double *o = out + (size_t)x * c;
    if (x % HBLOCK == 0) {
      int x0 = x - r < 0 ? 0 : x - r, x1 = x + r >= w ? w - 1 : x + r;
      for (int k = 0; k < c; k++) o[k] = 0.0;
      for (int xx = x0; xx <= x1; xx++) {
        const double *s = col + (size_t)xx * c;
        for (int k = 0; k < c; k++) o[k] += s[k];
      }
    } else {
      const double *prev = o - c;
      for (int k = 0; k < c; k++) o[k] = prev[k];
      if (x + r < w) {
        const double *s = col + (size_t)(x + r) * c;
        for (int k = 0; k < c; k++) o[k] += s[k];
      }
      if (x - r - 1 >= 0) {
        const double *s = col + (size_t)(x - r - 1) * c;
        for (int k = 0; k < c; k++) o[k] -= s[k];
      }
    }
  }
}

static void box_band(void *arg, int y0, int y1) {
  cv__rbox_pass *p = arg;
  int slot = cv__rbox_pool_acquire(p->pool);
  size_t n = (size_t)p->width * (size_t)p->channels;
  double *col = cv__rbox_pool_slot(p->pool, slot), *tmp = col + n, *out = tmp + n;
  for (int y = y0; y < y1; y++) {
    if (y == y0 || y % VBLOCK == 0) {
      int b = y - y % VBLOCK;
      int t0 = b - p->radius < 0 ? 0 : b - p->radius;
      int t1 = b + p->radius >= p->height ? p->height - 1 : b + p->radius;
      memset(col, 0, sizeof(double) * n);
      for (int t = t0; t <= t1; t++) {
        p->gen(p->ctx, t, tmp);
        add_row(col, tmp, n);
      }
      for (int t = b + 1; t <= y; t++) slide_rows(p, col, tmp, t);
    } else {
      slide_rows(p, col, tmp, y);
    }
    row_sums(p, col, out);
    p->use(p->ctx, y, out);
  }
  cv__rbox_pool_release(p->pool, slot);
}

int cv__rbox_run(cv__rbox_pass *pass, int threads) {
  return cv__parallel_rows(pass->height, threads, box_band, pass);
}
