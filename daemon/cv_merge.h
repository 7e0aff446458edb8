/* cv_merge.h: a job's full-frame moment buffer, merged from unit results in
 * a fixed order, and its checkpoint file.
 *
 * The frame is cut into tiles of one size; each tile takes its units in
 * sample-range order, [0, a), [a, b), ..., whatever order they arrive in: a
 * unit that arrives early is held until the ranges before it are merged. The
 * pairwise merge is not associative in floating point, so this order is what
 * makes the merged frame bit-identical whatever the number of workers, their
 * speeds, or how often a unit was handed out again: with the scheduler's
 * fixed unit boundaries (cv_scheduler.h), every tile sees the same sequence
 * of merges. A second result for a merged or held range is a duplicate and is
 * dropped. */
#ifndef CV_MERGE_H
#define CV_MERGE_H

#include "cv_error.h"
#include "cv_moments.h"

#include <stddef.h>
#include <stdint.h>

typedef struct cv_merge cv_merge;

/* A new, empty frame of width x height (1..16384 each) in tiles of tile
 * pixels a side (8..256; edge tiles cropped). *out is new (cv_merge_free).
 * Returns 0, CV_EINVAL (with err) or CV_ENOMEM. */
int cv_merge_new(uint32_t width, uint32_t height, uint32_t tile, cv_merge **out, cv_error *err);

void cv_merge_free(cv_merge *m);

typedef enum cv_merge_outcome {
  CV_MERGE_MERGED = 0,    /* merged now (and any held ranges it unblocked) */
  CV_MERGE_HELD = 1,      /* an earlier range of its tile is missing: kept for later */
  CV_MERGE_DUPLICATE = 2, /* its range is merged or held already: dropped */
} cv_merge_outcome;

/* Offers the result of one unit: samples [spp_begin, spp_end) of the tile
 * whose rectangle `tile` covers (which must be exactly one tile of the
 * grid). Takes tile's pixels whatever the outcome (tile is left empty).
 * Returns 0 with *outcome, or CV_EINVAL (with err) for a rectangle off the
 * grid or a range that overlaps a merged or held one without matching it,
 * or CV_ENOMEM. */
int cv_merge_offer(cv_merge *m, uint32_t spp_begin, uint32_t spp_end, cv_moments *tile,
                   cv_merge_outcome *outcome, cv_error *err);

/* Samples merged into every pixel of tile (tx, ty): its units [0, n). */
uint32_t cv_merge_tile_samples(const cv_merge *m, uint32_t tx, uint32_t ty);

/* The smallest cv_merge_tile_samples over the frame: every pixel has at
 * least this many samples merged. */
uint32_t cv_merge_frame_samples(const cv_merge *m);

/* Results held for want of an earlier range, over all tiles. */
size_t cv_merge_held(const cv_merge *m);

/* The merged frame (borrowed; changes with every merge). */
const cv_moments *cv_merge_frame(const cv_merge *m);

/* A copy of the frame and its tiles' sample counts (not the held results)
 * in a new merge (*out, cv_merge_free): what a checkpoint writes, taken in
 * the time of a memory copy so the file can be written elsewhere while the
 * original merges on. Returns 0 or CV_ENOMEM (with err). */
int cv_merge_snapshot(const cv_merge *m, cv_merge **out, cv_error *err);

/* Writes the frame and its tiles' sample counts (not the held results: a
 * checkpoint is taken between passes, when none are) to path atomically:
 * a temporary file in the same folder, fsync, rename, fsync of the folder;
 * a CRC-32C over the whole content is checked on reading. Returns 0 or
 * CV_EIO (with err naming the path). */
int cv_merge_checkpoint_write(const cv_merge *m, const char *path, cv_error *err);

/* Reads a checkpoint written by cv_merge_checkpoint_write into a new merge
 * (*out, cv_merge_free). Returns 0; CV_ENOTFOUND (no file); CV_EPARSE
 * (not a checkpoint, wrong version, truncated, or a checksum that does not
 * match: with err); CV_ENOMEM. */
int cv_merge_checkpoint_read(const char *path, cv_merge **out, cv_error *err);

#endif
