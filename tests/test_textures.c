/* test_textures.c: PNG/JPEG decoding and texture lookup (worker/scene/texture.c).
 * Images are encoded here with libpng/libjpeg; the damaged ones are made by
 * cutting and flipping bytes, plus the committed tests/data/textures/invalid. */
#include "cv_test.h"
#include "scene.h"
#include "test_util.h"

#include <dirent.h>
#include <jpeglib.h>
#include <png.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* --- encoders -------------------------------------------------------------- */

typedef struct blob {
  uint8_t *data;
  size_t size;
} blob;

/* Simplified-API PNG of `format` (PNG_FORMAT_*), rows packed. */
static blob encode_png(const void *pixels, int w, int h, png_uint_32 format, const void *colormap,
                       int colormap_entries) {
  png_image img;
  memset(&img, 0, sizeof img);
  img.version = PNG_IMAGE_VERSION;
  img.width = (png_uint_32)w;
  img.height = (png_uint_32)h;
  img.format = format;
  img.colormap_entries = (png_uint_32)colormap_entries;
  blob b = {0};
  ASSERT_TRUE(png_image_write_to_memory(&img, NULL, &b.size, 0, pixels, 0, colormap));
  b.data = malloc(b.size);
  ASSERT_TRUE(b.data != NULL);
  ASSERT_TRUE(png_image_write_to_memory(&img, b.data, &b.size, 0, pixels, 0, colormap));
  return b;
}

typedef struct mem_writer {
  blob *b;
  size_t cap;
} mem_writer;

static void mem_write(png_structp png, png_bytep data, size_t n) {
  mem_writer *w = png_get_io_ptr(png);
  if (w->b->size + n > w->cap) {
    w->cap = (w->b->size + n) * 2;
    w->b->data = realloc(w->b->data, w->cap);
    ASSERT_TRUE(w->b->data != NULL);
  }
  memcpy(w->b->data + w->b->size, data, n);
  w->b->size += n;
}

static void mem_flush(png_structp png) { (void)png; }

/* Low-level PNG: 8-bit RGB, optionally Adam7-interlaced. */
static blob encode_png_rgb_interlaced(const uint8_t *rgb, int w, int h) {
  blob b = {0};
  mem_writer mw = {&b, 0};
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, NULL, NULL, NULL);
  png_infop info = png_create_info_struct(png);
  ASSERT_TRUE(png && info);
  if (setjmp(png_jmpbuf(png))) CV_FAIL("libpng write failed");
  png_set_write_fn(png, &mw, mem_write, mem_flush);
  png_set_IHDR(png, info, (png_uint_32)w, (png_uint_32)h, 8, PNG_COLOR_TYPE_RGB,
               PNG_INTERLACE_ADAM7, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  png_bytep *rows = malloc(sizeof *rows * (size_t)h);
  for (int y = 0; y < h; y++) rows[y] = (png_bytep)rgb + (size_t)y * w * 3;
  png_write_image(png, rows);
  png_write_end(png, NULL);
  png_destroy_write_struct(&png, &info);
  free(rows);
  return b;
}

static blob encode_jpeg(const uint8_t *pixels, int w, int h, int components, int quality) {
  struct jpeg_compress_struct c;
  struct jpeg_error_mgr jerr;
  c.err = jpeg_std_error(&jerr);
  jpeg_create_compress(&c);
  unsigned char *out = NULL;
  unsigned long size = 0;
  jpeg_mem_dest(&c, &out, &size);
  c.image_width = (JDIMENSION)w;
  c.image_height = (JDIMENSION)h;
  c.input_components = components;
  c.in_color_space = components == 1 ? JCS_GRAYSCALE : components == 4 ? JCS_CMYK : JCS_RGB;
  jpeg_set_defaults(&c);
  jpeg_set_quality(&c, quality, TRUE);
  jpeg_start_compress(&c, TRUE);
  while (c.next_scanline < c.image_height) {
    JSAMPROW row = (JSAMPROW)pixels + (size_t)c.next_scanline * w * components;
    jpeg_write_scanlines(&c, &row, 1);
  }
  jpeg_finish_compress(&c);
  jpeg_destroy_compress(&c);
  blob b = {out, size};
  return b;
}

/* --- helpers ------------------------------------------------------------- */

static cv_texture decode_ok(const blob *b, int srgb) {
  cv_texture t;
  cv_error err;
  cv_error_clear(&err);
  int rc = cv__texture_load_memory(&t, b->data, b->size, srgb, "test image", &err);
  if (rc) {
    char buf[1024];
    CV_FAIL("decode failed (%d): %s", rc, cv_error_format(&err, buf, sizeof buf));
  }
  ASSERT_TRUE(t.rgba != NULL);
  ASSERT_EQ(t.srgb, srgb);
  return t;
}

static void expect_memory_failure(const uint8_t *data, size_t size, int code) {
  cv_texture t;
  cv_error err;
  cv_error_clear(&err);
  int rc = cv__texture_load_memory(&t, data, size, 1, "damaged image", &err);
  char what[64];
  snprintf(what, sizeof what, "a damaged image of %zu bytes", size);
  cv_test_expect_error(what, rc, &err, code, NULL, NULL, NULL, 0);
  ASSERT_TRUE(strcmp(err.source, "damaged image") == 0);
  ASSERT_TRUE(t.rgba == NULL);
}

static void expect_file_failure(const char *path, int code, const char *message) {
  cv_texture t;
  cv_error err;
  cv_error_clear(&err);
  int rc = cv__texture_load_file(&t, path, 0, &err);
  const char *base = strrchr(path, '/') ? strrchr(path, '/') + 1 : path;
  cv_test_expect_error(path, rc, &err, code, base, message, NULL, 0);
}

/* A texture over caller-owned texels, for lookup tests. */
static cv_texture make_tex(int w, int h, int srgb, uint8_t *rgba) {
  cv_texture t;
  memset(&t, 0, sizeof t);
  t.width = w;
  t.height = h;
  t.srgb = srgb;
  t.rgba = rgba;
  return t;
}

static float sample(const cv_texture *t, const cv_texture_ref *ref, float u, float v, int ch) {
  float out[4];
  cv__texture_sample(t, ref, u, v, out);
  for (int i = 0; i < 4; i++) ASSERT_TRUE(isfinite(out[i]));
  return out[ch];
}

static double srgb_decode(double c) {
  return c <= 0.04045 ? c / 12.92 : pow((c + 0.055) / 1.055, 2.4);
}

/* --- decoding ------------------------------------------------------------ */

static void test_png_formats(void) {
  uint8_t rgba[3 * 2 * 4];
  for (int i = 0; i < (int)sizeof rgba; i++) rgba[i] = (uint8_t)(i * 11 + 3);
  blob b = encode_png(rgba, 3, 2, PNG_FORMAT_RGBA, NULL, 0);
  cv_texture t = decode_ok(&b, 1);
  ASSERT_EQ(t.width, 3);
  ASSERT_EQ(t.height, 2);
  ASSERT_TRUE(memcmp(t.rgba, rgba, sizeof rgba) == 0); /* row 0 first, untouched */
  cv__texture_free(&t);
  ASSERT_TRUE(t.rgba == NULL);
  free(b.data);

  uint8_t grey[2] = {10, 200};
  b = encode_png(grey, 2, 1, PNG_FORMAT_GRAY, NULL, 0);
  t = decode_ok(&b, 0);
  const uint8_t want_grey[8] = {10, 10, 10, 255, 200, 200, 200, 255};
  ASSERT_TRUE(memcmp(t.rgba, want_grey, 8) == 0);
  cv__texture_free(&t);
  free(b.data);

  uint8_t ga[4] = {50, 60, 70, 80};
  b = encode_png(ga, 2, 1, PNG_FORMAT_GA, NULL, 0);
  t = decode_ok(&b, 0);
  const uint8_t want_ga[8] = {50, 50, 50, 60, 70, 70, 70, 80};
  ASSERT_TRUE(memcmp(t.rgba, want_ga, 8) == 0);
  cv__texture_free(&t);
  free(b.data);

  uint8_t index[3] = {1, 0, 1};
  uint8_t palette[6] = {255, 0, 0, 0, 128, 255};
  b = encode_png(index, 3, 1, PNG_FORMAT_RGB_COLORMAP, palette, 2);
  t = decode_ok(&b, 0);
  const uint8_t want_pal[12] = {0, 128, 255, 255, 255, 0, 0, 255, 0, 128, 255, 255};
  ASSERT_TRUE(memcmp(t.rgba, want_pal, 12) == 0);
  cv__texture_free(&t);
  free(b.data);

  uint8_t rgba_palette[8] = {10, 20, 30, 40, 250, 240, 230, 255}; /* written with tRNS */
  b = encode_png(index, 3, 1, PNG_FORMAT_RGBA_COLORMAP, rgba_palette, 2);
  t = decode_ok(&b, 0);
  ASSERT_TRUE(memcmp(t.rgba, rgba_palette + 4, 4) == 0);
  ASSERT_TRUE(memcmp(t.rgba + 4, rgba_palette, 4) == 0);
  cv__texture_free(&t);
  free(b.data);

  /* 16-bit linear with gAMA 1.0: reduced to 8 bits, the gamma is ignored (a
   * decoder honouring gAMA would turn 32896 into about 188). */
  uint16_t deep[3] = {0, 32896, 65535};
  b = encode_png(deep, 1, 1, PNG_FORMAT_LINEAR_RGB, NULL, 0);
  t = decode_ok(&b, 0);
  ASSERT_EQ(t.rgba[0], 0);
  ASSERT_NEAR(t.rgba[1], 128, 1);
  ASSERT_EQ(t.rgba[2], 255);
  ASSERT_EQ(t.rgba[3], 255);
  cv__texture_free(&t);
  free(b.data);

  uint8_t rgb[5 * 7 * 3];
  for (int i = 0; i < (int)sizeof rgb; i++) rgb[i] = (uint8_t)(i * 7);
  b = encode_png_rgb_interlaced(rgb, 5, 7);
  t = decode_ok(&b, 0);
  ASSERT_EQ(t.width, 5);
  ASSERT_EQ(t.height, 7);
  for (int p = 0; p < 35; p++) {
    ASSERT_EQ(t.rgba[p * 4], rgb[p * 3]);
    ASSERT_EQ(t.rgba[p * 4 + 2], rgb[p * 3 + 2]);
    ASSERT_EQ(t.rgba[p * 4 + 3], 255);
  }
  cv__texture_free(&t);
  free(b.data);
}

static void test_jpeg_formats(void) {
  uint8_t rgb[16 * 16 * 3];
  for (int i = 0; i < 16 * 16; i++) {
    rgb[i * 3] = 200;
    rgb[i * 3 + 1] = 100;
    rgb[i * 3 + 2] = 50;
  }
  blob b = encode_jpeg(rgb, 16, 16, 3, 95);
  cv_texture t = decode_ok(&b, 1);
  ASSERT_EQ(t.width, 16);
  ASSERT_EQ(t.height, 16);
  for (int i = 0; i < 16 * 16; i++) {
    ASSERT_NEAR(t.rgba[i * 4], 200, 4);
    ASSERT_NEAR(t.rgba[i * 4 + 1], 100, 4);
    ASSERT_NEAR(t.rgba[i * 4 + 2], 50, 4);
    ASSERT_EQ(t.rgba[i * 4 + 3], 255);
  }
  cv__texture_free(&t);
  free(b.data);

  /* CMYK (libjpeg writes the Adobe marker, so the values count as inverted). */
  uint8_t cmyk[8 * 8 * 4];
  for (int i = 0; i < 64; i++) {
    cmyk[i * 4] = 255;
    cmyk[i * 4 + 1] = 128;
    cmyk[i * 4 + 2] = 0;
    cmyk[i * 4 + 3] = 255;
  }
  b = encode_jpeg(cmyk, 8, 8, 4, 95);
  t = decode_ok(&b, 0);
  ASSERT_NEAR(t.rgba[0], 255, 3);
  ASSERT_NEAR(t.rgba[1], 128, 3);
  ASSERT_NEAR(t.rgba[2], 0, 3);
  ASSERT_EQ(t.rgba[3], 255);
  cv__texture_free(&t);
  free(b.data);

  uint8_t grey[8 * 8];
  memset(grey, 77, sizeof grey);
  b = encode_jpeg(grey, 8, 8, 1, 90);
  t = decode_ok(&b, 0);
  ASSERT_NEAR(t.rgba[0], 77, 2);
  ASSERT_EQ(t.rgba[0], t.rgba[1]);
  ASSERT_EQ(t.rgba[0], t.rgba[2]);
  cv__texture_free(&t);
  free(b.data);
}

/* Every proper prefix of a valid image must fail cleanly, and no single-byte
 * corruption may crash (under ASan this is a small fuzz). */
static void test_damaged_images(void) {
  uint8_t rgba[8 * 8 * 4];
  for (int i = 0; i < (int)sizeof rgba; i++) rgba[i] = (uint8_t)(i * 37);
  blob png = encode_png(rgba, 8, 8, PNG_FORMAT_RGBA, NULL, 0);
  uint8_t rgb[24 * 16 * 3];
  for (int i = 0; i < (int)sizeof rgb; i++) rgb[i] = (uint8_t)(i * 13);
  blob jpg = encode_jpeg(rgb, 24, 16, 3, 80);
  blob both[2] = {png, jpg};
  for (int k = 0; k < 2; k++) {
    blob b = both[k];
    uint8_t *copy = malloc(b.size);
    ASSERT_TRUE(copy != NULL);
    for (size_t n = 0; n < b.size; n++) {
      memcpy(copy, b.data, n); /* exactly n bytes: ASan sees any over-read */
      expect_memory_failure(copy, n, 0);
    }
    for (size_t i = 0; i < b.size; i++) {
      memcpy(copy, b.data, b.size);
      copy[i] ^= 0x41;
      cv_texture t;
      cv_error err;
      cv_error_clear(&err);
      int rc = cv__texture_load_memory(&t, copy, b.size, 0, "flipped", &err);
      if (rc == 0) {
        ASSERT_TRUE(t.width > 0 && t.height > 0 && t.rgba != NULL);
        cv__texture_free(&t);
      } else {
        ASSERT_TRUE(rc < 0 && err.message[0] != 0);
      }
    }
    free(copy);
  }

  /* A JPEG whose frame header claims 20000 x 20000 stops before decoding. */
  uint8_t *big = malloc(jpg.size);
  memcpy(big, jpg.data, jpg.size);
  size_t sof = 0;
  for (size_t i = 2; i + 9 < jpg.size && !sof; i++)
    if (big[i] == 0xff && big[i + 1] == 0xc0) sof = i;
  ASSERT_TRUE(sof > 0);
  big[sof + 5] = 20000 >> 8; /* height */
  big[sof + 6] = 20000 & 0xff;
  big[sof + 7] = 20000 >> 8; /* width */
  big[sof + 8] = 20000 & 0xff;
  expect_memory_failure(big, jpg.size, CV_ELIMIT);
  free(big);

  expect_memory_failure((const uint8_t *)"GIF89a....", 10, CV_EUNSUPPORTED);
  expect_memory_failure((const uint8_t *)"", 0, CV_EPARSE);
  expect_memory_failure(NULL, 0, CV_EPARSE);

  /* The file variants name the file. */
  char dir[] = "/tmp/cv_test_textures_XXXXXX";
  ASSERT_TRUE(mkdtemp(dir) != NULL);
  char good[256], cut_png[256], cut_jpg[256], missing[256];
  snprintf(good, sizeof good, "%s/good.jpg", dir);
  snprintf(cut_png, sizeof cut_png, "%s/cut_in_half.png", dir);
  snprintf(cut_jpg, sizeof cut_jpg, "%s/cut_in_half.jpg", dir);
  snprintf(missing, sizeof missing, "%s/missing.png", dir);
  cv_test_write_file(good, jpg.data, jpg.size);
  cv_test_write_file(cut_png, png.data, png.size / 2);
  cv_test_write_file(cut_jpg, jpg.data, jpg.size / 2);
  cv_texture t;
  cv_error err;
  cv_error_clear(&err);
  ASSERT_OK(cv__texture_load_file(&t, good, 1, &err));
  ASSERT_EQ(t.width, 24);
  ASSERT_EQ(t.height, 16);
  cv__texture_free(&t);
  expect_file_failure(cut_png, CV_EPARSE, "PNG");
  expect_file_failure(cut_jpg, CV_EPARSE, "JPEG");
  expect_file_failure(missing, CV_EIO, "cannot open");
  expect_file_failure(dir, CV_EIO, NULL);
  unlink(good);
  unlink(cut_png);
  unlink(cut_jpg);
  rmdir(dir);
  free(png.data);
  free(jpg.data);
}

/* tests/data/textures/invalid: each file fails and the error names it. */
static void test_invalid_folder(void) {
  char dir[2048];
  cv_test_data_path(dir, sizeof dir, "textures/invalid");
  static const struct {
    const char *file;
    int code;
  } expect[] = {
      {"truncated.png", CV_EPARSE},
      {"header_only.png", CV_EPARSE},
      {"huge_dimensions.png", CV_ELIMIT},
      {"bad_crc.png", CV_EPARSE},
      {"bad_zlib.png", CV_EPARSE},
      {"empty.png", CV_EPARSE},
      {"not_an_image.png", CV_EUNSUPPORTED},
      {"gif_signature.jpg", CV_EUNSUPPORTED},
      {"garbage.jpg", CV_EPARSE},
  };
  size_t n = sizeof expect / sizeof expect[0];
  for (size_t i = 0; i < n; i++) {
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, expect[i].file);
    expect_file_failure(path, expect[i].code, NULL);
  }
  DIR *d = opendir(dir);
  ASSERT_TRUE(d != NULL);
  struct dirent *e;
  size_t files = 0;
  while ((e = readdir(d))) {
    if (e->d_name[0] == '.') continue;
    files++;
    int found = 0;
    for (size_t i = 0; i < n && !found; i++) found = !strcmp(expect[i].file, e->d_name);
    if (!found) {
      closedir(d);
      CV_FAIL("%s/%s has no expected error", dir, e->d_name);
    }
  }
  closedir(d);
  ASSERT_EQ(files, n);
}

/* --- lookup -------------------------------------------------------------- */

static void test_srgb_decode(void) {
  uint8_t px[4 * 4] = {0, 128, 255, 128, 1, 10, 100, 200, 255, 255, 255, 255, 0, 0, 0, 0};
  for (int i = 0; i < 4; i++) {
    cv_texture t = make_tex(1, 1, 1, px + i * 4);
    cv_texture l = make_tex(1, 1, 0, px + i * 4);
    for (int c = 0; c < 3; c++) {
      ASSERT_NEAR(sample(&t, NULL, 0.3f, 0.6f, c), srgb_decode(px[i * 4 + c] / 255.0), 1e-6);
      ASSERT_NEAR(sample(&l, NULL, 0.3f, 0.6f, c), px[i * 4 + c] / 255.0, 1e-6);
    }
    ASSERT_NEAR(sample(&t, NULL, 0.3f, 0.6f, 3), px[i * 4 + 3] / 255.0, 1e-6); /* alpha linear */
  }
  /* Every code of the table. */
  uint8_t ramp[256 * 4];
  for (int i = 0; i < 256; i++)
    ramp[i * 4] = ramp[i * 4 + 1] = ramp[i * 4 + 2] = ramp[i * 4 + 3] = (uint8_t)i;
  cv_texture t = make_tex(256, 1, 1, ramp);
  for (int i = 0; i < 256; i++) {
    float u = (i + 0.5f) / 256.0f; /* a texel centre: no blending */
    ASSERT_NEAR(sample(&t, NULL, u, 0.5f, 1), srgb_decode(i / 255.0), 1e-6);
    ASSERT_NEAR(sample(&t, NULL, u, 0.5f, 3), i / 255.0, 1e-6);
  }
  cv__texture_compute_average(&t);
  double mean = 0;
  for (int i = 0; i < 256; i++) mean += srgb_decode(i / 255.0) / 256.0;
  ASSERT_NEAR(t.average[0], mean, 1e-6);
  ASSERT_NEAR(t.average[3], 0.5, 1e-6);
}

static void test_bilinear_wrap_transform(void) {
  /* 2 x 1 linear: black, white. Centres at u = 0.25 and 0.75. */
  uint8_t px[8] = {0, 0, 0, 0, 255, 255, 255, 255};
  cv_texture t = make_tex(2, 1, 0, px);
  ASSERT_NEAR(sample(&t, NULL, 0.25f, 0.5f, 0), 0.0, 1e-6);
  ASSERT_NEAR(sample(&t, NULL, 0.75f, 0.5f, 0), 1.0, 1e-6);
  ASSERT_NEAR(sample(&t, NULL, 0.5f, 0.5f, 0), 0.5, 1e-6); /* midpoint */
  ASSERT_NEAR(sample(&t, NULL, 0.375f, 0.1f, 0), 0.25, 1e-6);
  /* Wrap (repeat): u = 0 and 1 sit between texel 1 and texel 0. */
  ASSERT_NEAR(sample(&t, NULL, 0.0f, 0.5f, 0), 0.5, 1e-6);
  ASSERT_NEAR(sample(&t, NULL, 1.0f, 0.5f, 0), 0.5, 1e-6);
  ASSERT_NEAR(sample(&t, NULL, 1.25f, 0.5f, 0), 0.0, 1e-6);
  ASSERT_NEAR(sample(&t, NULL, -0.25f, 0.5f, 0), 1.0, 1e-6);
  ASSERT_NEAR(sample(&t, NULL, -7.75f, 3.0f, 0), 0.0, 1e-5);
  ASSERT_NEAR(sample(&t, NULL, 0.125f, 0.5f, 0), 0.25, 1e-6); /* blends with the wrapped texel */
  ASSERT_NEAR(sample(&t, NULL, -1e-9f, 0.5f, 0), 0.5, 1e-6);
  (void)sample(&t, NULL, NAN, INFINITY, 0); /* finite, no crash */
  (void)sample(&t, NULL, 3e38f, -3e38f, 0);

  /* sRGB decodes texels before blending: the midpoint is 0.5 in linear. */
  cv_texture s = make_tex(2, 1, 1, px);
  ASSERT_NEAR(sample(&s, NULL, 0.5f, 0.5f, 0), 0.5, 1e-6);
  ASSERT_NEAR(sample(&s, NULL, 0.5f, 0.5f, 3), 0.5, 1e-6);
  cv__texture_compute_average(&s);
  ASSERT_NEAR(s.average[0], 0.5, 1e-6);

  /* 1 x 2: row 0 (black) is the top, at v = 0.25. */
  cv_texture col = make_tex(1, 2, 0, px);
  ASSERT_NEAR(sample(&col, NULL, 0.5f, 0.25f, 0), 0.0, 1e-6);
  ASSERT_NEAR(sample(&col, NULL, 0.5f, 0.75f, 0), 1.0, 1e-6);
  ASSERT_NEAR(sample(&col, NULL, 0.9f, 0.5f, 0), 0.5, 1e-6);

  /* The uv transform applies before the lookup. */
  cv_texture_ref ref = cv__texture_ref_none();
  ASSERT_NEAR(sample(&t, &ref, 0.75f, 0.5f, 0), 1.0, 1e-6);
  ref.uv_transform[0] = 2.0f; /* u' = 2u */
  ASSERT_NEAR(sample(&t, &ref, 0.125f, 0.5f, 0), 0.0, 1e-6);
  ASSERT_NEAR(sample(&t, &ref, 0.375f, 0.5f, 0), 1.0, 1e-6);
  ref = cv__texture_ref_none();
  ref.uv_transform[2] = 0.5f; /* u' = u + 0.5 */
  ASSERT_NEAR(sample(&t, &ref, 0.25f, 0.5f, 0), 1.0, 1e-6);
  ref = cv__texture_ref_none();
  ref.uv_transform[0] = 0; /* swap: u' = v, v' = u */
  ref.uv_transform[1] = 1;
  ref.uv_transform[3] = 1;
  ref.uv_transform[4] = 0;
  ASSERT_NEAR(sample(&t, &ref, 0.5f, 0.75f, 0), 1.0, 1e-6);
  ASSERT_NEAR(sample(&t, &ref, 0.75f, 0.25f, 0), 0.0, 1e-6);
  ASSERT_NEAR(sample(&col, &ref, 0.75f, 0.5f, 0), 1.0, 1e-6);

  /* 3 x 3 bilinear in both axes. */
  uint8_t g[9 * 4];
  for (int i = 0; i < 9; i++)
    g[i * 4] = g[i * 4 + 1] = g[i * 4 + 2] = g[i * 4 + 3] = (uint8_t)(i * 30);
  cv_texture sq = make_tex(3, 3, 0, g);
  /* Halfway between texels (0,0), (1,0), (0,1), (1,1): mean of 0, 30, 90, 120. */
  ASSERT_NEAR(sample(&sq, NULL, 1.0f / 3.0f, 1.0f / 3.0f, 0), 60.0 / 255.0, 1e-5);
}

int main(void) {
  if (!getenv("CV_TEST_DATA")) CV_SKIP("CV_TEST_DATA is not set");
  test_png_formats();
  test_jpeg_formats();
  test_damaged_images();
  test_invalid_folder();
  test_srgb_decode();
  test_bilinear_wrap_transform();
  printf("test_textures: ok\n");
  return 0;
}
