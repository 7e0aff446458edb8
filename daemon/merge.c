/* merge.c: a job's frame merged from unit results in sample-range order per
 * tile, and its checkpoint file (cv_merge.h). */
#include "cv_merge.h"

#include "cv_crc32c.h"
#include "cv_files.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define MAX_SIDE 16384
#define CHECKPOINT_MAGIC "CVCK"
#define CHECKPOINT_VERSION 1
/* Bytes of one pixel in a checkpoint: n, rejected, then 20 doubles. */
#define PIXEL_BYTES (8 + 8 * (6 + 2 * CV_FEATURE_COUNT))

/* A result that arrived before the ranges in front of it. */
typedef struct held {
  uint32_t begin, end;
  cv_moments moments;
  struct held *next; /* sorted by begin */
} held;

struct cv_merge {
  uint32_t width, height, tile, tiles_x, tiles_y;
  uint32_t *merged; /* per tile: samples [0, merged) are in the frame */
  held **held;      /* per tile: waiting results, sorted */
  size_t num_held;
  cv_moments frame;
};

int cv_merge_new(uint32_t width, uint32_t height, uint32_t tile, cv_merge **out, cv_error *err) {
  if (!out) return cv_error_set(err, CV_EINVAL, "merge", 0, "no output pointer");
  if (!width || !height || width > MAX_SIDE || height > MAX_SIDE || tile < 8 || tile > 256)
    return cv_error_set(err, CV_EINVAL, "merge", 0,
                        "frame %ux%u in %u-pixel tiles: sides must be 1 to %d, tiles 8 to 256",
                        width, height, tile, MAX_SIDE);
  cv_merge *m = calloc(1, sizeof *m);
  if (!m) return cv_error_set(err, CV_ENOMEM, "merge", 0, "out of memory");
  m->width = width;
  m->height = height;
  m->tile = tile;
  m->tiles_x = (width + tile - 1) / tile;
  m->tiles_y = (height + tile - 1) / tile;
  size_t tiles = (size_t)m->tiles_x * m->tiles_y;
  m->merged = calloc(tiles, sizeof *m->merged);
  m->held = calloc(tiles, sizeof *m->held);
  if (!m->merged || !m->held || cv_moments_init(&m->frame, 0, 0, (int)width, (int)height)) {
    cv_merge_free(m);
    return cv_error_set(err, CV_ENOMEM, "merge", 0, "no memory for a %ux%u frame", width, height);
  }
  *out = m;
  return CV_OK;
}

void cv_merge_free(cv_merge *m) {
  if (!m) return;
  size_t tiles = (size_t)m->tiles_x * m->tiles_y;
  for (size_t t = 0; m->held && t < tiles; t++)
    for (held *h = m->held[t], *next; h; h = next) {
      next = h->next;
      cv_moments_free(&h->moments);
      free(h);
    }
  free(m->held);
  free(m->merged);
  cv_moments_free(&m->frame);
  free(m);
}

int cv_merge_snapshot(const cv_merge *m, cv_merge **out, cv_error *err) {
  cv_merge *copy;
  int rc = cv_merge_new(m->width, m->height, m->tile, &copy, err);
  if (rc) return rc;
  memcpy(copy->merged, m->merged, (size_t)m->tiles_x * m->tiles_y * sizeof *m->merged);
  memcpy(copy->frame.pixels, m->frame.pixels,
         (size_t)m->width * m->height * sizeof *m->frame.pixels);
  *out = copy;
  return CV_OK;
}

/* The tile index of rect, if it is exactly one tile of the grid. */
static int tile_of(const cv_merge *m, const cv_moments *r, size_t *index) {
  if (r->x0 < 0 || r->y0 < 0 || (uint32_t)r->x0 % m->tile || (uint32_t)r->y0 % m->tile) return 0;
  uint32_t tx = (uint32_t)r->x0 / m->tile, ty = (uint32_t)r->y0 / m->tile;
  if (tx >= m->tiles_x || ty >= m->tiles_y) return 0;
  uint32_t w = m->width - (uint32_t)r->x0 < m->tile ? m->width - (uint32_t)r->x0 : m->tile;
  uint32_t h = m->height - (uint32_t)r->y0 < m->tile ? m->height - (uint32_t)r->y0 : m->tile;
  if ((uint32_t)r->width != w || (uint32_t)r->height != h) return 0;
  *index = (size_t)ty * m->tiles_x + tx;
  return 1;
}

/* Merges tile moments into the frame and frees them. */
static void merge_in(cv_merge *m, cv_moments *t) {
  (void)cv_moments_merge(&m->frame, t); /* inside the frame: checked by tile_of */
  cv_moments_free(t);
}

int cv_merge_offer(cv_merge *m, uint32_t spp_begin, uint32_t spp_end, cv_moments *tile,
                   cv_merge_outcome *outcome, cv_error *err) {
  size_t t;
  if (!tile_of(m, tile, &t)) {
    int rc =
        cv_error_set(err, CV_EINVAL, "merge", 0,
                     "result rectangle (%d, %d) %dx%d is not a tile of the %ux%u frame's "
                     "%u-pixel grid",
                     tile->x0, tile->y0, tile->width, tile->height, m->width, m->height, m->tile);
    cv_moments_free(tile);
    return rc;
  }
  uint32_t done = m->merged[t];
  int overlap = !(spp_begin < spp_end) || (spp_begin < done && spp_end > done);
  if (!overlap && spp_end <= done) {
    cv_moments_free(tile);
    *outcome = CV_MERGE_DUPLICATE;
    return CV_OK;
  }
  if (!overlap && spp_begin == done) {
    merge_in(m, tile);
    m->merged[t] = spp_end;
    /* Drain what this unblocked. */
    while (m->held[t] && m->held[t]->begin == m->merged[t]) {
      held *h = m->held[t];
      m->held[t] = h->next;
      merge_in(m, &h->moments);
      m->merged[t] = h->end;
      free(h);
      m->num_held--;
    }
    *outcome = CV_MERGE_MERGED;
    return CV_OK;
  }
  /* Later than the next range: hold it, in order, unless it repeats or
   * overlaps a held one. */
  held **at = &m->held[t];
  while (!overlap && *at && (*at)->end <= spp_begin) at = &(*at)->next;
  if (!overlap && *at && (*at)->begin == spp_begin && (*at)->end == spp_end) {
    cv_moments_free(tile);
    *outcome = CV_MERGE_DUPLICATE;
    return CV_OK;
  }
  if (overlap || (*at && (*at)->begin < spp_end)) {
    int rc = cv_error_set(err, CV_EINVAL, "merge", 0,
                          "samples [%u, %u) of tile (%d, %d) overlap a range merged or held "
                          "without matching it (merged up to %u)",
                          spp_begin, spp_end, tile->x0, tile->y0, done);
    cv_moments_free(tile);
    return rc;
  }
  held *h = malloc(sizeof *h);
  if (!h) {
    cv_moments_free(tile);
    return cv_error_set(err, CV_ENOMEM, "merge", 0, "out of memory");
  }
  h->begin = spp_begin;
  h->end = spp_end;
  h->moments = *tile;
  tile->pixels = NULL;
  h->next = *at;
  *at = h;
  m->num_held++;
  *outcome = CV_MERGE_HELD;
  return CV_OK;
}

uint32_t cv_merge_tile_samples(const cv_merge *m, uint32_t tx, uint32_t ty) {
  if (tx >= m->tiles_x || ty >= m->tiles_y) return 0;
  return m->merged[(size_t)ty * m->tiles_x + tx];
}

uint32_t cv_merge_frame_samples(const cv_merge *m) {
  size_t tiles = (size_t)m->tiles_x * m->tiles_y;
  uint32_t least = UINT32_MAX;
  for (size_t t = 0; t < tiles; t++)
    if (m->merged[t] < least) least = m->merged[t];
  return least;
}

size_t cv_merge_held(const cv_merge *m) { return m->num_held; }

const cv_moments *cv_merge_frame(const cv_merge *m) { return &m->frame; }

/* ---- checkpoints ---- */

/* Little-endian fields into a byte buffer, whatever the host. */
static unsigned char *put_u32(unsigned char *p, uint32_t v) {
  for (int i = 0; i < 4; i++) *p++ = (unsigned char)(v >> (8 * i));
  return p;
}

static unsigned char *put_f64(unsigned char *p, double d) {
  uint64_t u;
  memcpy(&u, &d, sizeof u);
  for (int i = 0; i < 8; i++) *p++ = (unsigned char)(u >> (8 * i));
  return p;
}

static const unsigned char *get_u32(const unsigned char *p, uint32_t *v) {
  *v = 0;
  for (int i = 3; i >= 0; i--) *v = (*v << 8) | p[i];
  return p + 4;
}

static const unsigned char *get_f64(const unsigned char *p, double *d) {
  uint64_t u = 0;
  for (int i = 7; i >= 0; i--) u = (u << 8) | p[i];
  memcpy(d, &u, sizeof *d);
  return p + 8;
}

static void pack_pixel(const cv_pixel_moments *px, unsigned char *p) {
  p = put_u32(p, px->n);
  p = put_u32(p, px->rejected);
  for (int c = 0; c < 3; c++) p = put_f64(p, px->mean[c]);
  for (int c = 0; c < 3; c++) p = put_f64(p, px->m2[c]);
  for (int k = 0; k < CV_FEATURE_COUNT; k++) p = put_f64(p, px->feature_mean[k]);
  for (int k = 0; k < CV_FEATURE_COUNT; k++) p = put_f64(p, px->feature_m2[k]);
}

static void unpack_pixel(const unsigned char *p, cv_pixel_moments *px) {
  p = get_u32(p, &px->n);
  p = get_u32(p, &px->rejected);
  for (int c = 0; c < 3; c++) p = get_f64(p, &px->mean[c]);
  for (int c = 0; c < 3; c++) p = get_f64(p, &px->m2[c]);
  for (int k = 0; k < CV_FEATURE_COUNT; k++) p = get_f64(p, &px->feature_mean[k]);
  for (int k = 0; k < CV_FEATURE_COUNT; k++) p = get_f64(p, &px->feature_m2[k]);
}

/* Writes n bytes, folding them into *crc. */
static int write_crc(FILE *f, const void *p, size_t n, uint32_t *crc) {
  *crc = cv_crc32c(*crc, p, n);
  return fwrite(p, 1, n, f) == n ? 0 : -1;
}

int cv_merge_checkpoint_write(const cv_merge *m, const char *path, cv_error *err) {
  char tmp[PATH_MAX];
  if (snprintf(tmp, sizeof tmp, "%s.tmp.%ld", path, (long)getpid()) >= (int)sizeof tmp)
    return cv_error_set(err, CV_EIO, path, 0, "checkpoint path too long");
  FILE *f = fopen(tmp, "wb");
  if (!f) return cv_error_set(err, CV_EIO, tmp, 0, "cannot create: %s", strerror(errno));
  uint32_t crc = 0;
  unsigned char head[4 + 4 * 4], *p = head;
  memcpy(p, CHECKPOINT_MAGIC, 4);
  p = put_u32(p + 4, CHECKPOINT_VERSION);
  p = put_u32(p, m->width);
  p = put_u32(p, m->height);
  put_u32(p, m->tile);
  int bad = write_crc(f, head, sizeof head, &crc);
  size_t tiles = (size_t)m->tiles_x * m->tiles_y;
  for (size_t t = 0; !bad && t < tiles; t++) {
    unsigned char b[4];
    put_u32(b, m->merged[t]);
    bad = write_crc(f, b, 4, &crc);
  }
  /* Pixels in batches: one frame can be over a gigabyte. */
  enum { BATCH = 4096 };
  unsigned char *buf = malloc(BATCH * PIXEL_BYTES);
  if (!buf) bad = 1;
  size_t n = (size_t)m->width * m->height;
  for (size_t i = 0; !bad && i < n; i += BATCH) {
    size_t k = n - i < BATCH ? n - i : BATCH;
    for (size_t j = 0; j < k; j++) pack_pixel(&m->frame.pixels[i + j], buf + j * PIXEL_BYTES);
    bad = write_crc(f, buf, k * PIXEL_BYTES, &crc);
  }
  free(buf);
  unsigned char tail[4];
  put_u32(tail, crc);
  if (!bad) bad = fwrite(tail, 1, 4, f) != 4;
  if (!bad) bad = fflush(f) != 0 || fsync(fileno(f)) != 0;
  int saved = errno;
  if (fclose(f) != 0 && !bad) {
    bad = 1;
    saved = errno;
  }
  if (bad) {
    unlink(tmp);
    return cv_error_set(err, CV_EIO, tmp, 0, "cannot write the checkpoint: %s", strerror(saved));
  }
  if (rename(tmp, path) != 0) {
    saved = errno;
    unlink(tmp);
    return cv_error_set(err, CV_EIO, path, 0, "cannot rename the checkpoint into place: %s",
                        strerror(saved));
  }
  cv_sync_parent_folder(path);
  return CV_OK;
}

/* Reads exactly n bytes, folding them into *crc; 0 on success. */
static int read_crc(FILE *f, void *p, size_t n, uint32_t *crc) {
  if (fread(p, 1, n, f) != n) return -1;
  *crc = cv_crc32c(*crc, p, n);
  return 0;
}

int cv_merge_checkpoint_read(const char *path, cv_merge **out, cv_error *err) {
  FILE *f = fopen(path, "rb");
  if (!f) {
    int code = errno == ENOENT ? CV_ENOTFOUND : CV_EIO;
    return cv_error_set(err, code, path, 0, "cannot open the checkpoint: %s", strerror(errno));
  }
  uint32_t crc = 0, version, width, height, tile;
  unsigned char head[4 + 4 * 4];
  cv_merge *m = NULL;
  int rc = CV_OK;
  if (read_crc(f, head, sizeof head, &crc) || memcmp(head, CHECKPOINT_MAGIC, 4) != 0) {
    rc = cv_error_set(err, CV_EPARSE, path, 0, "not a converge checkpoint");
    goto done;
  }
  const unsigned char *p = get_u32(head + 4, &version);
  p = get_u32(p, &width);
  p = get_u32(p, &height);
  get_u32(p, &tile);
  if (version != CHECKPOINT_VERSION) {
    rc = cv_error_set(err, CV_EPARSE, path, 0, "checkpoint version %u, this build reads %d",
                      version, CHECKPOINT_VERSION);
    goto done;
  }
  cv_error inner = {0};
  rc = cv_merge_new(width, height, tile, &m, &inner);
  if (rc) {
    rc = cv_error_set(err, rc == CV_ENOMEM ? CV_ENOMEM : CV_EPARSE, path, 0, "checkpoint: %s",
                      inner.message);
    goto done;
  }
  size_t tiles = (size_t)m->tiles_x * m->tiles_y;
  for (size_t t = 0; t < tiles && rc == CV_OK; t++) {
    unsigned char b[4];
    if (read_crc(f, b, 4, &crc)) rc = CV_EPARSE;
    get_u32(b, &m->merged[t]);
  }
  enum { BATCH = 4096 };
  unsigned char *buf = malloc(BATCH * PIXEL_BYTES);
  if (!buf) {
    rc = cv_error_set(err, CV_ENOMEM, path, 0, "out of memory");
    goto done;
  }
  size_t n = (size_t)width * height;
  for (size_t i = 0; i < n && rc == CV_OK; i += BATCH) {
    size_t k = n - i < BATCH ? n - i : BATCH;
    if (read_crc(f, buf, k * PIXEL_BYTES, &crc)) {
      rc = CV_EPARSE;
      break;
    }
    for (size_t j = 0; j < k; j++) unpack_pixel(buf + j * PIXEL_BYTES, &m->frame.pixels[i + j]);
  }
  free(buf);
  unsigned char tail[5];
  uint32_t stored = 0;
  if (rc == CV_OK && fread(tail, 1, 5, f) != 4) rc = CV_EPARSE; /* exactly 4 bytes left */
  if (rc != CV_OK) {
    rc = cv_error_set(err, CV_EPARSE, path, 0,
                      "checkpoint truncated or with trailing bytes (%ux%u frame)", width, height);
    goto done;
  }
  get_u32(tail, &stored);
  if (stored != crc) {
    rc = cv_error_set(err, CV_EPARSE, path, 0,
                      "checkpoint checksum %08x, its content gives %08x: corrupt", stored, crc);
    goto done;
  }
done:
  fclose(f);
  if (rc) {
    cv_merge_free(m);
    return rc;
  }
  *out = m;
  return CV_OK;
}
