/* test_merge.c: the coordinator's frame merge (daemon/cv_merge.h). Real
 * renders of the built-in Cornell box cut into tiles x sample ranges, offered
 * in order, shuffled, with duplicates and with results held for earlier
 * ranges: the merged frame is bit-identical every time; off-grid and
 * overlapping results are refused; checkpoints round-trip exactly and
 * corrupt, truncated or foreign files are refused. */
#include "cv_merge.h"
#include "cv_render.h"
#include "cv_test.h"
#include "test_util.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define W 72
#define H 40
#define TILE 16
#define RANGES 4
#define SPR 3 /* samples per range */

typedef struct unit {
  int x0, y0, w, h;
  uint32_t begin, end;
} unit;

static unit units[64 * RANGES];
static size_t num_units;

static void make_units(void) {
  num_units = 0;
  for (int y = 0; y < H; y += TILE)
    for (int x = 0; x < W; x += TILE)
      for (uint32_t r = 0; r < RANGES; r++) {
        unit *u = &units[num_units++];
        u->x0 = x;
        u->y0 = y;
        u->w = W - x < TILE ? W - x : TILE;
        u->h = H - y < TILE ? H - y : TILE;
        u->begin = r * SPR;
        u->end = (r + 1) * SPR;
      }
}

static cv_scene *scene;
static cv_render_settings settings;

static void render_unit(const unit *u, cv_moments *out) {
  ASSERT_OK(cv_moments_init(out, u->x0, u->y0, u->w, u->h));
  ASSERT_OK(cv_render_tile(scene, &settings, u->begin, u->end, out));
}

/* Offers the units in `order` (indices, may repeat); returns the merge. */
static cv_merge *merge_in_order(const size_t *order, size_t count, size_t *duplicates,
                                size_t *max_held) {
  cv_merge *m;
  ASSERT_OK(cv_merge_new(W, H, TILE, &m, NULL));
  *duplicates = *max_held = 0;
  for (size_t i = 0; i < count; i++) {
    cv_moments t;
    render_unit(&units[order[i]], &t);
    cv_merge_outcome o;
    cv_error err = {0};
    int rc = cv_merge_offer(m, units[order[i]].begin, units[order[i]].end, &t, &o, &err);
    if (rc) CV_FAIL("offer %zu: %s", i, err.message);
    ASSERT_TRUE(t.pixels == NULL);
    *duplicates += o == CV_MERGE_DUPLICATE;
    if (cv_merge_held(m) > *max_held) *max_held = cv_merge_held(m);
  }
  return m;
}

static uint64_t rng = 12345;
static size_t pick(size_t n) {
  rng = rng * 6364136223846793005ull + 1442695040888963407ull;
  return (size_t)((rng >> 33) % n);
}

static int same_frame(const cv_merge *a, const cv_merge *b) {
  const cv_moments *x = cv_merge_frame(a), *y = cv_merge_frame(b);
  return memcmp(x->pixels, y->pixels, (size_t)W * H * sizeof *x->pixels) == 0;
}

static void test_orders(void) {
  make_units();
  size_t order[4 * 64 * RANGES], n = num_units, dup, held;
  for (size_t i = 0; i < n; i++) order[i] = i;
  cv_merge *ref = merge_in_order(order, n, &dup, &held);
  ASSERT_EQ(dup, 0u);
  ASSERT_EQ(held, 0u);
  ASSERT_EQ(cv_merge_frame_samples(ref), RANGES * SPR);
  ASSERT_EQ(cv_merge_tile_samples(ref, 4, 2), RANGES * SPR);
  ASSERT_EQ(cv_merge_tile_samples(ref, 5, 0), 0u); /* off the grid */

  /* The merge equals merging every tile's ranges by hand, in order. */
  {
    cv_moments frame;
    ASSERT_OK(cv_moments_init(&frame, 0, 0, W, H));
    for (size_t i = 0; i < n; i++) {
      cv_moments t;
      render_unit(&units[i], &t);
      ASSERT_OK(cv_moments_merge(&frame, &t));
      cv_moments_free(&t);
    }
    ASSERT_TRUE(memcmp(frame.pixels, cv_merge_frame(ref)->pixels,
                       (size_t)W * H * sizeof *frame.pixels) == 0);
    cv_moments_free(&frame);
  }

  /* Shuffled, reversed, and with every unit offered twice or three times
   * (a reassigned unit's late original): the same bits. */
  for (int trial = 0; trial < 4; trial++) {
    size_t count = 0;
    for (size_t i = 0; i < n; i++) {
      order[count++] = i;
      if (trial >= 2) order[count++] = i;
      if (trial == 3 && i % 3 == 0) order[count++] = i;
    }
    if (trial == 1) {
      for (size_t i = 0; i < count / 2; i++) {
        size_t t = order[i];
        order[i] = order[count - 1 - i];
        order[count - 1 - i] = t;
      }
    } else {
      for (size_t i = count - 1; i > 0; i--) {
        size_t j = pick(i + 1), t = order[i];
        order[i] = order[j];
        order[j] = t;
      }
    }
    cv_merge *m = merge_in_order(order, count, &dup, &held);
    ASSERT_EQ(dup, count - n);
    ASSERT_TRUE(held > 0); /* some results did wait for earlier ranges */
    ASSERT_EQ(cv_merge_held(m), 0u);
    ASSERT_EQ(cv_merge_frame_samples(m), RANGES * SPR);
    ASSERT_TRUE(same_frame(ref, m));
    cv_merge_free(m);
  }
  cv_merge_free(ref);
}

static void test_refusals(void) {
  cv_merge *m;
  cv_error err = {0};
  ASSERT_EQ(cv_merge_new(0, 10, 16, &m, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "0x10") != NULL);
  ASSERT_EQ(cv_merge_new(10, 10, 4, &m, NULL), CV_EINVAL);
  ASSERT_OK(cv_merge_new(W, H, TILE, &m, NULL));
  cv_moments t;
  cv_merge_outcome o;

  /* Off the grid: misaligned, wrong size, the cropped edge tile's size wrong. */
  const int rects[][4] = {{8, 0, 16, 16}, {0, 0, 8, 16}, {64, 32, 16, 16}, {80, 0, 16, 16}};
  for (size_t i = 0; i < sizeof rects / sizeof rects[0]; i++) {
    ASSERT_OK(cv_moments_init(&t, rects[i][0], rects[i][1], rects[i][2], rects[i][3]));
    cv_error_clear(&err);
    ASSERT_EQ(cv_merge_offer(m, 0, 4, &t, &o, &err), CV_EINVAL);
    ASSERT_TRUE(strstr(err.message, "not a tile") != NULL);
    ASSERT_TRUE(t.pixels == NULL);
  }
  /* The right edge tile: 72 - 64 = 8 wide, 40 - 32 = 8 high. */
  ASSERT_OK(cv_moments_init(&t, 64, 32, 8, 8));
  ASSERT_OK(cv_merge_offer(m, 0, 4, &t, &o, NULL));
  ASSERT_EQ(o, CV_MERGE_MERGED);
  ASSERT_EQ(cv_merge_tile_samples(m, 4, 2), 4u);

  /* Held [8, 12), then a duplicate of it, then an overlap with it. */
  ASSERT_OK(cv_moments_init(&t, 64, 32, 8, 8));
  ASSERT_OK(cv_merge_offer(m, 8, 12, &t, &o, NULL));
  ASSERT_EQ(o, CV_MERGE_HELD);
  ASSERT_OK(cv_moments_init(&t, 64, 32, 8, 8));
  ASSERT_OK(cv_merge_offer(m, 8, 12, &t, &o, NULL));
  ASSERT_EQ(o, CV_MERGE_DUPLICATE);
  ASSERT_OK(cv_moments_init(&t, 64, 32, 8, 8));
  cv_error_clear(&err);
  ASSERT_EQ(cv_merge_offer(m, 6, 10, &t, &o, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "overlap") != NULL);
  /* An overlap with the merged part, and an empty range. */
  ASSERT_OK(cv_moments_init(&t, 64, 32, 8, 8));
  ASSERT_EQ(cv_merge_offer(m, 2, 6, &t, &o, NULL), CV_EINVAL);
  ASSERT_OK(cv_moments_init(&t, 64, 32, 8, 8));
  ASSERT_EQ(cv_merge_offer(m, 5, 5, &t, &o, NULL), CV_EINVAL);
  /* A duplicate of the merged range. */
  ASSERT_OK(cv_moments_init(&t, 64, 32, 8, 8));
  ASSERT_OK(cv_merge_offer(m, 0, 4, &t, &o, NULL));
  ASSERT_EQ(o, CV_MERGE_DUPLICATE);
  /* [4, 8) unblocks the held [8, 12). */
  ASSERT_EQ(cv_merge_held(m), 1u);
  ASSERT_OK(cv_moments_init(&t, 64, 32, 8, 8));
  ASSERT_OK(cv_merge_offer(m, 4, 8, &t, &o, NULL));
  ASSERT_EQ(o, CV_MERGE_MERGED);
  ASSERT_EQ(cv_merge_held(m), 0u);
  ASSERT_EQ(cv_merge_tile_samples(m, 4, 2), 12u);
  ASSERT_EQ(cv_merge_frame_samples(m), 0u); /* the other tiles have none */
  cv_merge_free(m);
}

static void test_checkpoints(void) {
  char dir[256], path[512];
  cv_test_make_tmpdir(dir, sizeof dir, "cv-merge");
  snprintf(path, sizeof path, "%s/job-1.ckpt", dir);
  make_units();
  size_t order[64 * RANGES], dup, held;
  size_t n = 0;
  for (size_t i = 0; i < num_units; i++)
    if (units[i].begin < 2 * SPR) order[n++] = i; /* two of the four ranges */
  cv_merge *m = merge_in_order(order, n, &dup, &held);
  cv_error err = {0};
  ASSERT_OK(cv_merge_checkpoint_write(m, path, &err));
  /* Atomic: only the checkpoint itself is left in the folder. */
  char tmp[600];
  snprintf(tmp, sizeof tmp, "%s.tmp.%ld", path, (long)getpid());
  ASSERT_TRUE(!cv_test_file_exists(tmp));

  /* A snapshot is the same frame and counts, and stays so while the
   * original merges on; its checkpoint is the same file. */
  cv_merge *snap;
  ASSERT_OK(cv_merge_snapshot(m, &snap, &err));
  ASSERT_TRUE(same_frame(m, snap));
  ASSERT_EQ(cv_merge_held(snap), 0u);
  char snap_path[600];
  snprintf(snap_path, sizeof snap_path, "%s/snapshot.ckpt", dir);
  ASSERT_OK(cv_merge_checkpoint_write(snap, snap_path, &err));
  size_t size_a, size_b;
  unsigned char *file_a = cv_test_read_file(path, &size_a);
  unsigned char *file_b = cv_test_read_file(snap_path, &size_b);
  ASSERT_TRUE(file_a && file_b && size_a == size_b && memcmp(file_a, file_b, size_a) == 0);
  free(file_a);
  free(file_b);

  cv_merge *back;
  ASSERT_OK(cv_merge_checkpoint_read(path, &back, &err));
  ASSERT_TRUE(same_frame(m, back));
  ASSERT_EQ(cv_merge_frame_samples(back), 2 * SPR);
  for (uint32_t ty = 0; ty < 3; ty++)
    for (uint32_t tx = 0; tx < 5; tx++)
      ASSERT_EQ(cv_merge_tile_samples(back, tx, ty), cv_merge_tile_samples(m, tx, ty));
  /* The resumed merge goes on exactly as the uninterrupted one. */
  for (size_t i = 0; i < num_units; i++) {
    if (units[i].begin < 2 * SPR) continue;
    cv_moments a, b;
    render_unit(&units[i], &a);
    render_unit(&units[i], &b);
    cv_merge_outcome o;
    ASSERT_OK(cv_merge_offer(m, units[i].begin, units[i].end, &a, &o, NULL));
    ASSERT_OK(cv_merge_offer(back, units[i].begin, units[i].end, &b, &o, NULL));
  }
  ASSERT_TRUE(same_frame(m, back));
  cv_merge_free(back);
  ASSERT_TRUE(!same_frame(m, snap));
  ASSERT_EQ(cv_merge_frame_samples(snap), 2 * SPR);
  cv_merge_free(snap);

  /* Corruption: one flipped byte anywhere; truncation; a trailing byte; a
   * foreign file; a missing one. */
  size_t size;
  unsigned char *bytes = cv_test_read_file(path, &size);
  ASSERT_EQ(size, 4 + 16 + 15 * 4 + (size_t)W * H * 168 + 4); /* head, tiles, pixels, CRC */
  char bad[600];
  snprintf(bad, sizeof bad, "%s/bad.ckpt", dir);
  const size_t flips[] = {9, 30, size / 2, size - 2};
  for (size_t i = 0; i < sizeof flips / sizeof flips[0]; i++) {
    bytes[flips[i]] ^= 0x04;
    cv_test_write_file(bad, bytes, size);
    bytes[flips[i]] ^= 0x04;
    cv_error_clear(&err);
    int rc = cv_merge_checkpoint_read(bad, &back, &err);
    if (rc != CV_EPARSE) CV_FAIL("flip at %zu: rc %d (%s)", flips[i], rc, err.message);
  }
  cv_test_write_file(bad, bytes, size - 100);
  cv_error_clear(&err);
  ASSERT_EQ(cv_merge_checkpoint_read(bad, &back, &err), CV_EPARSE);
  ASSERT_TRUE(strstr(err.message, "truncated") != NULL);
  unsigned char *longer = malloc(size + 1);
  ASSERT_TRUE(longer != NULL);
  memcpy(longer, bytes, size);
  longer[size] = 0;
  cv_test_write_file(bad, longer, size + 1);
  ASSERT_EQ(cv_merge_checkpoint_read(bad, &back, NULL), CV_EPARSE);
  free(longer);
  cv_test_write_file(bad, "hello world, not a checkpoint", 29);
  cv_error_clear(&err);
  ASSERT_EQ(cv_merge_checkpoint_read(bad, &back, &err), CV_EPARSE);
  ASSERT_TRUE(strstr(err.message, "not a converge checkpoint") != NULL);
  snprintf(bad, sizeof bad, "%s/missing.ckpt", dir);
  ASSERT_EQ(cv_merge_checkpoint_read(bad, &back, NULL), CV_ENOTFOUND);
  /* Writing into a folder that is not there fails cleanly. */
  snprintf(bad, sizeof bad, "%s/no/such/folder.ckpt", dir);
  cv_error_clear(&err);
  ASSERT_EQ(cv_merge_checkpoint_write(m, bad, &err), CV_EIO);
  free(bytes);
  cv_merge_free(m);
  cv_test_remove_tree(dir);
}

int main(void) {
  scene = cv_test_load_scene("cornell-box", NULL);
  cv_render_settings_default(&settings);
  settings.width = W;
  settings.height = H;
  settings.seed = 7;
  test_orders();
  test_refusals();
  test_checkpoints();
  cv_scene_free(scene);
  printf("test_merge: all passed\n");
  return 0;
}
