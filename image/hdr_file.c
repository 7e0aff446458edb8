/* hdr_file.c: the Radiance RGBE (.hdr) reader for environment maps.
 *
 * Handles the #?RADIANCE / #?RGBE header, FORMAT=32-bit_rle_rgbe, the
 * standard "-Y H +X W" orientation, and both flat pixels and new-style
 * (per-component) run-length scanlines. Old-style RLE (1,1,1,n repeat
 * pixels, pre-1991 writers) is not decoded. Every run is checked against the
 * scanline and the buffer, and the file's size against the smallest possible
 * encoding of the declared image before the pixels are allocated. */
#include "cv_image.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#define HDR_MAX_LINE 4096
#define HDR_MAX_HEADER_LINES 1024

/* Reads one header line (without the newline) into buf. Returns its length,
 * -1 at end of file before any byte, -2 when longer than the buffer. */
static int read_line(FILE *f, char *buf, int size, int *at_eof) {
  int n = 0, c;
  *at_eof = 0;
  while ((c = getc(f)) != EOF && c != '\n') {
    if (n >= size - 1) return -2;
    buf[n++] = (char)c;
  }
  if (c == EOF) {
    *at_eof = 1;
    if (n == 0) return -1;
  }
  buf[n] = '\0';
  return n;
}

static void trim_right(char *s) {
  size_t n = strlen(s);
  while (n > 0 && (s[n - 1] == '\r' || s[n - 1] == ' ' || s[n - 1] == '\t')) s[--n] = '\0';
}

/* Parses "-Y H +X W". Returns 0, CV_EUNSUPPORTED for another orientation,
 * CV_EPARSE for anything else. */
static int parse_resolution(const char *line, long *w, long *h) {
  char s1, a1, s2, a2;
  long v1, v2;
  int used = 0;
  if (sscanf(line, " %c%c %ld %c%c %ld %n", &s1, &a1, &v1, &s2, &a2, &v2, &used) != 6 ||
      line[used] != '\0')
    return CV_EPARSE;
  if ((s1 != '-' && s1 != '+') || (s2 != '-' && s2 != '+') || (a1 != 'X' && a1 != 'Y') ||
      (a2 != 'X' && a2 != 'Y') || a1 == a2)
    return CV_EPARSE;
  if (!(s1 == '-' && a1 == 'Y' && s2 == '+' && a2 == 'X')) return CV_EUNSUPPORTED;
  *h = v1;
  *w = v2;
  return CV_OK;
}

/* Whether a scanline of this width may be run-length encoded. */
static int rle_width(long w) { return w >= 8 && w <= 0x7fff; }

/* The fewest bytes any valid encoding of a w x h image can take: flat pixels
 * are 4 bytes; an RLE line is 4 header bytes plus, per component, at least
 * one 2-byte run per 127 pixels. */
static uint64_t min_encoded_bytes(long w, long h) {
  uint64_t flat = 4u * (uint64_t)w;
  uint64_t line = flat;
  if (rle_width(w)) {
    uint64_t rle = 4u + 4u * 2u * (((uint64_t)w + 126u) / 127u);
    if (rle < line) line = rle;
  }
  return line * (uint64_t)h;
}

typedef struct hdr_reader {
  const char *path;
  const uint8_t *buf;
  size_t size, pos;
  uint64_t base; /* file offset of buf[0], for messages */
} hdr_reader;

static int truncated(hdr_reader *r, long y, cv_error *err) {
  return cv_error_set(err, CV_EPARSE, r->path, 0,
                      ".hdr is truncated: scanline %ld needs more than the %llu bytes left at "
                      "offset %llu",
                      y, (unsigned long long)(r->size - r->pos),
                      (unsigned long long)(r->base + r->pos));
}

/* Decodes scanline y into rgbe (4 * w bytes, interleaved). */
static int read_scanline(hdr_reader *r, long w, long y, uint8_t *rgbe, cv_error *err) {
  const uint8_t *p = r->buf + r->pos;
  size_t left = r->size - r->pos;
  if (rle_width(w) && left >= 4 && p[0] == 2 && p[1] == 2 && !(p[2] & 0x80)) {
    long line_w = ((long)p[2] << 8) | p[3];
    if (line_w != w)
      return cv_error_set(err, CV_EPARSE, r->path, 0,
                          ".hdr scanline %ld at offset %llu says width %ld, header says %ld", y,
                          (unsigned long long)(r->base + r->pos), line_w, w);
    r->pos += 4;
    for (int c = 0; c < 4; c++) {
      long x = 0;
      while (x < w) {
        if (r->pos >= r->size) return truncated(r, y, err);
        unsigned code = r->buf[r->pos++];
        long count = code > 128 ? (long)code - 128 : (long)code;
        if (count == 0 || count > w - x)
          return cv_error_set(err, CV_EPARSE, r->path, 0,
                              ".hdr scanline %ld: a run of %ld at x=%ld (offset %llu) does not "
                              "fit in width %ld",
                              y, count, x, (unsigned long long)(r->base + r->pos - 1), w);
        if (code > 128) {
          if (r->pos >= r->size) return truncated(r, y, err);
          uint8_t v = r->buf[r->pos++];
          for (long i = 0; i < count; i++) rgbe[4 * (x + i) + c] = v;
        } else {
          if ((size_t)count > r->size - r->pos) return truncated(r, y, err);
          for (long i = 0; i < count; i++) rgbe[4 * (x + i) + c] = r->buf[r->pos + (size_t)i];
          r->pos += (size_t)count;
        }
        x += count;
      }
    }
    return CV_OK;
  }
  /* Flat pixels: R, G, B, E per pixel. */
  if ((uint64_t)left < 4u * (uint64_t)w) return truncated(r, y, err);
  memcpy(rgbe, p, 4u * (size_t)w);
  r->pos += 4u * (size_t)w;
  return CV_OK;
}

/* Radiance's own decoding: the mantissa stands for the middle of its bin. */
static void rgbe_to_float(const uint8_t *rgbe, float *rgb) {
  if (rgbe[3] == 0) {
    rgb[0] = rgb[1] = rgb[2] = 0.0f;
    return;
  }
  double f = ldexp(1.0, (int)rgbe[3] - (128 + 8));
  for (int c = 0; c < 3; c++) rgb[c] = (float)((rgbe[c] + 0.5) * f);
}

/* Reads the header up to and including the resolution line. */
static int read_header(FILE *f, const char *path, long *w, long *h, cv_error *err) {
  char line[HDR_MAX_LINE];
  int eof = 0, lineno = 1;
  int n = read_line(f, line, sizeof line, &eof);
  if (n >= 0) trim_right(line);
  if (n < 0 || (strcmp(line, "#?RADIANCE") != 0 && strcmp(line, "#?RGBE") != 0))
    return cv_error_set(err, CV_EPARSE, path, 1,
                        "not a Radiance .hdr file: the first line must be #?RADIANCE or #?RGBE");
  for (;;) {
    lineno++;
    if (lineno > HDR_MAX_HEADER_LINES)
      return cv_error_set(err, CV_ELIMIT, path, lineno, ".hdr header has over %d lines",
                          HDR_MAX_HEADER_LINES);
    n = read_line(f, line, sizeof line, &eof);
    if (n == -2)
      return cv_error_set(err, CV_ELIMIT, path, lineno, ".hdr header line over %d bytes",
                          HDR_MAX_LINE - 1);
    if (n == -1 || (eof && n >= 0))
      return cv_error_set(err, CV_EPARSE, path, lineno,
                          ".hdr header ends before the blank line and resolution line");
    trim_right(line);
    if (line[0] == '\0') break;
    if (strncmp(line, "FORMAT=", 7) == 0) {
      const char *fmt = line + 7;
      if (strcmp(fmt, "32-bit_rle_xyze") == 0)
        return cv_error_set(err, CV_EUNSUPPORTED, path, lineno,
                            ".hdr is in XYZE (CIE XYZ) format; only 32-bit_rle_rgbe is read");
      if (strcmp(fmt, "32-bit_rle_rgbe") != 0)
        return cv_error_set(err, CV_EUNSUPPORTED, path, lineno,
                            ".hdr FORMAT=%.64s is not supported (only 32-bit_rle_rgbe)", fmt);
    }
    /* EXPOSURE, GAMMA, PRIMARIES, SOFTWARE, comments: ignored, as by most
     * renderers' environment-map loaders. */
  }
  lineno++;
  n = read_line(f, line, sizeof line, &eof);
  if (n < 0)
    return cv_error_set(err, n == -2 ? CV_ELIMIT : CV_EPARSE, path, lineno,
                        ".hdr resolution line is missing or too long");
  if (eof) return cv_error_set(err, CV_EPARSE, path, lineno, ".hdr ends after the resolution line");
  trim_right(line);
  int rc = parse_resolution(line, w, h);
  if (rc == CV_EUNSUPPORTED)
    return cv_error_set(err, rc, path, lineno,
                        ".hdr orientation \"%.64s\" is not supported (only \"-Y height +X "
                        "width\")",
                        line);
  if (rc != CV_OK)
    return cv_error_set(err, rc, path, lineno,
                        ".hdr resolution line \"%.64s\" is not \"-Y height +X width\"", line);
  if (*w <= 0 || *h <= 0 || *w > CV_IMAGE_MAX_SIDE || *h > CV_IMAGE_MAX_SIDE)
    return cv_error_set(err, *w <= 0 || *h <= 0 ? CV_EPARSE : CV_ELIMIT, path, lineno,
                        ".hdr size %ldx%ld is outside 1..%d", *w, *h, CV_IMAGE_MAX_SIDE);
  return CV_OK;
}

int cv_hdr_read(const char *path, int *width, int *height, float **rgb, cv_error *err) {
  if (rgb) *rgb = NULL;
  if (width) *width = 0;
  if (height) *height = 0;
  if (!path || !width || !height || !rgb)
    return cv_error_set(err, CV_EINVAL, path, 0, ".hdr read: missing argument");
  FILE *f = fopen(path, "rb");
  if (!f) return cv_error_set(err, CV_EIO, path, 0, "cannot open: %s", strerror(errno));
  long w = 0, h = 0;
  uint8_t *data = NULL, *line = NULL;
  float *out = NULL;
  int status = read_header(f, path, &w, &h, err);
  struct stat st;
  long header_end = ftell(f);
  if (status == CV_OK && (fstat(fileno(f), &st) != 0 || header_end < 0))
    status = cv_error_set(err, CV_EIO, path, 0, "cannot stat: %s", strerror(errno));
  uint64_t left = 0;
  if (status == CV_OK) {
    left = st.st_size > header_end ? (uint64_t)st.st_size - (uint64_t)header_end : 0;
    uint64_t need = min_encoded_bytes(w, h);
    if (left < need)
      status = cv_error_set(err, CV_EPARSE, path, 0,
                            ".hdr is truncated: %ldx%ld pixels need at least %llu bytes, the "
                            "file has %llu after its header",
                            w, h, (unsigned long long)need, (unsigned long long)left);
  }
  /* Runs never expand, so no valid pixel data is longer than the flat form
   * plus one count byte per pixel and component; anything after is ignored. */
  uint64_t most = (uint64_t)w * (uint64_t)h * 8u + 4u * (uint64_t)h;
  if (status == CV_OK && left > most) left = most;
  if (status == CV_OK) {
    data = malloc(left ? (size_t)left : 1);
    line = malloc(4u * (size_t)w);
    out = malloc((size_t)w * (size_t)h * 3u * sizeof *out);
    if (!data || !line || !out)
      status =
          cv_error_set(err, CV_ENOMEM, path, 0, ".hdr read: no memory for %ldx%ld pixels", w, h);
  }
  if (status == CV_OK && fread(data, 1, (size_t)left, f) != (size_t)left)
    status = cv_error_set(err, CV_EIO, path, 0, ".hdr read failed: %s",
                          ferror(f) ? strerror(errno) : "file shrank while reading");
  hdr_reader r = {.path = path, .buf = data, .size = (size_t)left, .base = (uint64_t)header_end};
  for (long y = 0; status == CV_OK && y < h; y++) {
    status = read_scanline(&r, w, y, line, err);
    if (status != CV_OK) break;
    float *row = out + (size_t)y * (size_t)w * 3u;
    for (long x = 0; x < w; x++) rgbe_to_float(line + 4 * x, row + 3 * x);
  }
  fclose(f);
  free(data);
  free(line);
  if (status != CV_OK) {
    free(out);
    return status;
  }
  *width = (int)w;
  *height = (int)h;
  *rgb = out;
  return CV_OK;
}
