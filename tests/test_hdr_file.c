/* test_hdr_file.c: the Radiance .hdr reader on files made here: flat and
 * RLE scanlines (and a mix), header variants, and every way a file can be
 * truncated, malformed or too large. */
#include "cv_image.h"
#include "cv_test.h"
#include "test_util.h"

#include <stdint.h>
#include <string.h>
#include <unistd.h>

static char tmpdir[256];

typedef struct buf {
  unsigned char *p;
  size_t n, cap;
} buf;

static void put(buf *b, const void *data, size_t n) {
  if (b->n + n > b->cap) {
    b->cap = (b->n + n) * 2 + 64;
    b->p = realloc(b->p, b->cap);
    ASSERT_TRUE(b->p != NULL);
  }
  memcpy(b->p + b->n, data, n);
  b->n += n;
}
static void put_byte(buf *b, unsigned v) {
  unsigned char c = (unsigned char)v;
  put(b, &c, 1);
}
static void put_str(buf *b, const char *s) { put(b, s, strlen(s)); }

/* Radiance's float -> RGBE: a shared exponent for the largest component. */
static void to_rgbe(const float *rgb, unsigned char *out) {
  float v = fmaxf(rgb[0], fmaxf(rgb[1], rgb[2]));
  if (v < 1e-32f) {
    memset(out, 0, 4);
    return;
  }
  int e;
  double d = frexp(v, &e) * 256.0 / v;
  for (int c = 0; c < 3; c++) out[c] = (unsigned char)(rgb[c] * d);
  out[3] = (unsigned char)(e + 128);
}

static float from_rgbe(unsigned m, unsigned e) {
  return e == 0 ? 0.0f : (float)((m + 0.5) * ldexp(1.0, (int)e - 136));
}

/* One component of a new-style RLE scanline: runs of 3+ as (128+n, v),
 * everything else as literals of up to 128 bytes. */
static void rle_component(buf *b, const unsigned char *v, int w) {
  int i = 0;
  while (i < w) {
    int run = 1;
    while (i + run < w && run < 127 && v[i + run] == v[i]) run++;
    if (run >= 3) {
      put_byte(b, 128u + (unsigned)run);
      put_byte(b, v[i]);
      i += run;
      continue;
    }
    int start = i, count = 0;
    while (i < w && count < 128) {
      int r = 1;
      while (i + r < w && r < 3 && v[i + r] == v[i]) r++;
      if (r >= 3) break;
      i++;
      count++;
    }
    put_byte(b, (unsigned)count);
    put(b, v + start, (size_t)count);
  }
}

/* Line y of the test image: runs of a constant colour, then a ramp, a black
 * pixel and a very bright one, so every code path of the decoder is used. */
static void test_pixel(int x, int y, int w, float *rgb) {
  if (x < w / 3) {
    rgb[0] = 0.75f;
    rgb[1] = 0.5f;
    rgb[2] = 0.25f * (float)(y + 1);
  } else if (x == w - 2) {
    rgb[0] = rgb[1] = rgb[2] = 0.0f;
  } else if (x == w - 1) {
    rgb[0] = 5000.0f;
    rgb[1] = 120.0f;
    rgb[2] = 0.001f;
  } else {
    rgb[0] = 0.01f * (float)(x * x) + 0.1f * (float)y;
    rgb[1] = 1.0f / (float)(x + 1);
    rgb[2] = 3.0f * (float)y + 0.5f;
  }
}

enum { FLAT, RLE, MIXED };

/* Builds a file; *rgbe_out (4 bytes per pixel) is what it stores. */
static buf make_hdr(const char *magic, const char *format, int w, int h, int mode,
                    unsigned char **rgbe_out) {
  buf b = {0};
  char line[128];
  put_str(&b, magic);
  put_str(&b, "\n# made by test_hdr_file\n");
  if (format) {
    snprintf(line, sizeof line, "FORMAT=%s\n", format);
    put_str(&b, line);
  }
  put_str(&b, "EXPOSURE=1.0\n\n");
  snprintf(line, sizeof line, "-Y %d +X %d\n", h, w);
  put_str(&b, line);
  unsigned char *rgbe = malloc((size_t)w * h * 4);
  ASSERT_TRUE(rgbe != NULL);
  for (int y = 0; y < h; y++)
    for (int x = 0; x < w; x++) {
      float rgb[3];
      test_pixel(x, y, w, rgb);
      to_rgbe(rgb, rgbe + 4 * ((size_t)y * w + x));
    }
  for (int y = 0; y < h; y++) {
    unsigned char *row = rgbe + 4 * (size_t)y * w;
    if (mode == FLAT || (mode == MIXED && y % 2 == 1)) {
      put(&b, row, 4 * (size_t)w);
      continue;
    }
    put_byte(&b, 2);
    put_byte(&b, 2);
    put_byte(&b, (unsigned)w >> 8);
    put_byte(&b, (unsigned)w & 0xff);
    unsigned char comp[1024];
    ASSERT_TRUE(w <= 1024);
    for (int c = 0; c < 4; c++) {
      for (int x = 0; x < w; x++) comp[x] = row[4 * x + c];
      rle_component(&b, comp, w);
    }
  }
  *rgbe_out = rgbe;
  return b;
}

static void check_read(const char *name, const char *magic, int w, int h, int mode) {
  char path[512];
  snprintf(path, sizeof path, "%s/%s", tmpdir, name);
  unsigned char *rgbe = NULL;
  buf b = make_hdr(magic, "32-bit_rle_rgbe", w, h, mode, &rgbe);
  cv_test_write_file(path, b.p, b.n);
  if (mode == RLE) ASSERT_TRUE(b.n < 4 * (size_t)w * h); /* the runs did compress */
  int rw = 0, rh = 0;
  float *rgb = NULL;
  cv_error err = {0};
  ASSERT_OK(cv_hdr_read(path, &rw, &rh, &rgb, &err));
  ASSERT_EQ(rw, w);
  ASSERT_EQ(rh, h);
  for (int y = 0; y < h; y++)
    for (int x = 0; x < w; x++) {
      float want[3];
      test_pixel(x, y, w, want);
      const unsigned char *q = rgbe + 4 * ((size_t)y * w + x);
      const float *got = rgb + 3 * ((size_t)y * w + x);
      float big = fmaxf(want[0], fmaxf(want[1], want[2]));
      for (int c = 0; c < 3; c++) {
        /* Exactly Radiance's decoding of the stored bytes... */
        if (got[c] != from_rgbe(q[c], q[3]))
          CV_FAIL("%s (%d,%d)[%d] = %.9g, stored bytes decode to %.9g", name, x, y, c, got[c],
                  from_rgbe(q[c], q[3]));
        /* ...which is the original within RGBE's 8-bit shared mantissa. */
        ASSERT_NEAR(got[c], want[c], big / 128.0);
      }
    }
  ASSERT_TRUE(rgb[3 * ((size_t)w - 2)] == 0.0f); /* black stays black */
  free(rgb);
  free(rgbe);
  free(b.p);
}

/* Reading fails with `code` and names the file; outputs stay empty. */
static void expect_error(const char *name, const void *data, size_t n, int code,
                         const char *words) {
  char path[512];
  snprintf(path, sizeof path, "%s/%s", tmpdir, name);
  cv_test_write_file(path, data, n);
  int w = -1, h = -1;
  float *rgb = (float *)&w; /* must be reset to NULL */
  cv_error err = {0};
  int rc = cv_hdr_read(path, &w, &h, &rgb, &err);
  cv_test_expect_error(name, rc, &err, code, path, words, NULL, 0);
  ASSERT_TRUE(rgb == NULL);
  ASSERT_EQ(w, 0);
  ASSERT_EQ(h, 0);
}

static void test_errors(void) {
  unsigned char *rgbe = NULL;
  buf b = make_hdr("#?RADIANCE", "32-bit_rle_rgbe", 40, 6, RLE, &rgbe);
  free(rgbe);
  const char *res = strstr((const char *)b.p, "-Y 6 +X 40\n");
  ASSERT_TRUE(res != NULL);
  size_t pixels_at = (size_t)(res - (const char *)b.p) + strlen("-Y 6 +X 40\n");

  /* Truncated everywhere: in the magic, the header, the resolution line,
   * the first scanline's header, in runs, just before the end. */
  size_t cuts[] = {0,
                   5,
                   20,
                   pixels_at - 12,
                   pixels_at - 1,
                   pixels_at,
                   pixels_at + 2,
                   pixels_at + 9,
                   (pixels_at + b.n) / 2,
                   b.n - 2,
                   b.n - 1};
  for (size_t i = 0; i < sizeof cuts / sizeof cuts[0]; i++) {
    char name[64];
    snprintf(name, sizeof name, "cut%zu.hdr", cuts[i]);
    expect_error(name, b.p, cuts[i], CV_EPARSE, NULL);
  }
  expect_error("cut_end.hdr", b.p, b.n - 1, CV_EPARSE, "truncated");

  /* A run longer than what is left of the scanline. */
  buf bad = {0};
  put(&bad, b.p, pixels_at);
  const unsigned char line_head[] = {2, 2, 0, 40, 128 + 41, 7};
  put(&bad, line_head, sizeof line_head);
  for (int i = 0; i < 4000; i++) put_byte(&bad, 1);
  expect_error("overrun.hdr", bad.p, bad.n, CV_EPARSE, "does not fit");
  /* A zero-length literal. */
  bad.p[pixels_at + 4] = 0;
  expect_error("zero_run.hdr", bad.p, bad.n, CV_EPARSE, "does not fit");
  /* A scanline that says another width. */
  bad.p[pixels_at + 3] = 39;
  expect_error("line_width.hdr", bad.p, bad.n, CV_EPARSE, "width 39");
  free(bad.p);

  const char *xyze = "#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 1 +X 1\n\x80\x80\x80\x80";
  expect_error("xyze.hdr", xyze, strlen(xyze), CV_EUNSUPPORTED, "XYZE");
  const char *other = "#?RADIANCE\nFORMAT=48-bit_float\n\n-Y 1 +X 1\n\x80\x80\x80\x80";
  expect_error("format.hdr", other, strlen(other), CV_EUNSUPPORTED, "48-bit_float");
  const char *flip = "#?RADIANCE\n\n+Y 1 +X 1\n\x80\x80\x80\x80";
  expect_error("flipped.hdr", flip, strlen(flip), CV_EUNSUPPORTED, "orientation");
  const char *swapped = "#?RADIANCE\n\n+X 1 -Y 1\n\x80\x80\x80\x80";
  expect_error("swapped.hdr", swapped, strlen(swapped), CV_EUNSUPPORTED, "orientation");
  const char *garbage = "#?RADIANCE\n\n-Y one +X 1\n\x80\x80\x80\x80";
  expect_error("garbage.hdr", garbage, strlen(garbage), CV_EPARSE, "resolution");
  const char *magic = "#?PNG\n\n-Y 1 +X 1\n\x80\x80\x80\x80";
  expect_error("magic.hdr", magic, strlen(magic), CV_EPARSE, "#?RADIANCE");
  const char *zero = "#?RADIANCE\n\n-Y 0 +X 4\n";
  expect_error("zero.hdr", zero, strlen(zero), CV_EPARSE, NULL);
  const char *huge = "#?RADIANCE\n\n-Y 70000 +X 4\n\x80\x80\x80\x80";
  expect_error("huge.hdr", huge, strlen(huge), CV_ELIMIT, "65536");
  /* A few bytes claiming 60000 x 60000 (43 GB of floats): refused before
   * anything that size is allocated. */
  const char *claim = "#?RADIANCE\n\n-Y 60000 +X 60000\n\x02\x02\xea\x60\x80";
  expect_error("claim.hdr", claim, strlen(claim), CV_EPARSE, "truncated");
  char longline[6000];
  snprintf(longline, sizeof longline, "#?RADIANCE\n# %05000d\n\n-Y 1 +X 1\n", 7);
  expect_error("longline.hdr", longline, strlen(longline), CV_ELIMIT, NULL);

  int w, h;
  float *rgb = NULL;
  cv_error err = {0};
  ASSERT_EQ(cv_hdr_read("/nonexistent-dir/env.hdr", &w, &h, &rgb, &err), CV_EIO);
  ASSERT_TRUE(rgb == NULL);
  free(b.p);
}

/* Pixel data after the last scanline is ignored; a header with no FORMAT
 * line is RGBE (Radiance's default). */
static void test_lenient(void) {
  char path[512];
  snprintf(path, sizeof path, "%s/noformat.hdr", tmpdir);
  unsigned char *rgbe = NULL;
  buf b = make_hdr("#?RGBE", NULL, 9, 2, RLE, &rgbe);
  put_str(&b, "trailing bytes");
  cv_test_write_file(path, b.p, b.n);
  int w = 0, h = 0;
  float *rgb = NULL;
  cv_error err = {0};
  ASSERT_OK(cv_hdr_read(path, &w, &h, &rgb, &err));
  ASSERT_EQ(w, 9);
  ASSERT_EQ(h, 2);
  ASSERT_TRUE(rgb[0] == from_rgbe(rgbe[0], rgbe[3]));
  free(rgb);
  free(rgbe);
  free(b.p);
}

int main(void) {
  cv_test_make_tmpdir(tmpdir, sizeof tmpdir, "cv_test_hdr");
  check_read("flat_small.hdr", "#?RADIANCE", 5, 3, FLAT); /* too narrow for RLE */
  check_read("flat_wide.hdr", "#?RADIANCE", 37, 4, FLAT); /* could be RLE, is not */
  check_read("rle.hdr", "#?RADIANCE", 300, 5, RLE);       /* runs and long literals */
  check_read("mixed.hdr", "#?RGBE", 37, 6, MIXED);        /* RLE and flat lines */
  test_lenient();
  test_errors();
  cv_test_remove_tree(tmpdir);
  printf("test_hdr_file: all passed\n");
  return 0;
}
