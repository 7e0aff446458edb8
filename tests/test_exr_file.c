/* test_exr_file.c: EXR write/read round trips (exact floats, attributes), the
 * renderer's channels from a moment buffer, files written by other tools
 * (HALF from oiiotool, tiled UINT with a negative data window from
 * OpenEXRCore), limits, and truncated or corrupted files. */
#include "cv_image.h"
#include "cv_test.h"
#include "test_util.h"

#include <OpenEXR/openexr.h>

#include <dirent.h>
#include <float.h>
#include <stdint.h>
#include <string.h>
#include <unistd.h>

static char tmpdir[256];

static void path_in_tmp(char *out, size_t size, const char *name) {
  snprintf(out, size, "%s/%s", tmpdir, name);
}

/* The read failed cleanly: negative code, empty image, message names the file. */
static void assert_failed_read(int rc, const cv_image *img, const cv_error *err, const char *path) {
  cv_test_expect_error(path, rc, err, 0, path, NULL, NULL, 0);
  ASSERT_EQ(img->num_channels, 0);
}

static int no_temp_files_left(void) {
  DIR *d = opendir(tmpdir);
  ASSERT_TRUE(d != NULL);
  struct dirent *e;
  int clean = 1;
  while ((e = readdir(d)))
    if (strstr(e->d_name, ".tmp.")) clean = 0;
  closedir(d);
  return clean;
}

/* Several channels given out of order, awkward float values, 3 ZIP blocks
 * (16 lines each) with a partial last one; back bit for bit. */
static void test_roundtrip(void) {
  cv_image img;
  ASSERT_OK(cv_image_init(&img, 7, 37));
  const char *names[] = {"Z", "R", "alpha.x", "B", "G", "variance.R"};
  const float special[] = {0.0f, -0.0f, FLT_MAX, -FLT_MAX, FLT_MIN, 1e-45f, 3.14159265f, -1e30f};
  for (int c = 0; c < 6; c++) {
    float *p = cv_image_add_channel(&img, names[c]);
    ASSERT_TRUE(p != NULL);
    for (int i = 0; i < 7 * 37; i++)
      p[i] = (i % 11 == 0) ? special[(i / 11 + c) % 8] : (float)c * 1000.0f + (float)i * 0.37f;
  }
  ASSERT_TRUE(cv_image_add_channel(&img, "R") == NULL); /* duplicate */
  ASSERT_OK(cv_image_set_attribute(&img, "converge.job", "42"));
  ASSERT_OK(cv_image_set_attribute(&img, "comment", "first"));
  ASSERT_OK(cv_image_set_attribute(&img, "comment", "hello, world: \"quoted\" \xc3\xa9"));
  ASSERT_EQ(img.num_attributes, 2);
  ASSERT_EQ(cv_image_set_attribute(&img, "type", NULL), CV_EINVAL);

  char path[512];
  path_in_tmp(path, sizeof path, "roundtrip.exr");
  cv_error err = {0};
  ASSERT_OK(cv_exr_write(path, &img, &err));
  ASSERT_TRUE(no_temp_files_left());

  cv_image back;
  ASSERT_OK(cv_exr_read(path, &back, &err));
  ASSERT_EQ(back.width, 7);
  ASSERT_EQ(back.height, 37);
  ASSERT_EQ(back.num_channels, 6);
  /* Stored sorted by name, as EXR requires. */
  ASSERT_TRUE(strcmp(back.channels[0].name, "B") == 0);
  ASSERT_TRUE(strcmp(back.channels[5].name, "variance.R") == 0);
  for (int c = 0; c < 6; c++) {
    const float *a = cv_image_channel_data(&img, names[c]);
    const float *b = cv_image_channel_data(&back, names[c]);
    ASSERT_TRUE(b != NULL);
    if (memcmp(a, b, 7 * 37 * sizeof(float)) != 0) CV_FAIL("channel %s differs", names[c]);
  }
  ASSERT_EQ(back.num_attributes, 2); /* the library's own "type" is not returned */
  ASSERT_TRUE(strcmp(cv_image_attribute_value(&back, "converge.job"), "42") == 0);
  ASSERT_TRUE(
      strcmp(cv_image_attribute_value(&back, "comment"), "hello, world: \"quoted\" \xc3\xa9") == 0);
  ASSERT_TRUE(cv_image_attribute_value(&back, "type") == NULL);
  cv_image_free(&back);

  /* Names past EXR's classic 31 bytes (up to cv_image's 63) need the
   * long-name flag; they round-trip too. */
  cv_image wide;
  ASSERT_OK(cv_image_init(&wide, 3, 2));
  const char *long_name = "a.channel.name.well.past.thirty-one.bytes.and.under.64";
  float *lp = cv_image_add_channel(&wide, long_name);
  ASSERT_TRUE(lp != NULL);
  lp[5] = 42.0f;
  ASSERT_OK(cv_image_set_attribute(&wide, "an.attribute.name.longer.than.31.bytes", "yes"));
  char wide_path[512];
  path_in_tmp(wide_path, sizeof wide_path, "long_names.exr");
  ASSERT_OK(cv_exr_write(wide_path, &wide, &err));
  cv_image_free(&wide);
  ASSERT_OK(cv_exr_read(wide_path, &back, &err));
  ASSERT_TRUE(cv_image_channel_data(&back, long_name) != NULL);
  ASSERT_TRUE(cv_image_channel_data(&back, long_name)[5] == 42.0f);
  ASSERT_TRUE(strcmp(cv_image_attribute_value(&back, "an.attribute.name.longer.than.31.bytes"),
                     "yes") == 0);
  cv_image_free(&back);

  /* A failed write leaves the earlier file whole and no temporary behind. */
  ASSERT_OK(cv_image_set_attribute(&img, "compression", "none"));
  cv_error_clear(&err);
  ASSERT_EQ(cv_exr_write(path, &img, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "compression") != NULL);
  ASSERT_TRUE(no_temp_files_left());
  ASSERT_OK(cv_exr_read(path, &back, &err));
  ASSERT_EQ(back.num_channels, 6);
  cv_image_free(&back);

  /* A directory that does not exist: an error naming the file. */
  cv_error_clear(&err);
  img.num_attributes = 0;
  ASSERT_EQ(cv_exr_write("/nonexistent-dir/x.exr", &img, &err), CV_EIO);
  ASSERT_TRUE(strstr(err.source, "/nonexistent-dir/x.exr") != NULL);
  cv_image_free(&img);
  cv_image_free(&img); /* harmless twice */

  cv_error_clear(&err);
  ASSERT_EQ(cv_exr_read("/nonexistent-dir/x.exr", &back, &err), CV_EIO);
  ASSERT_EQ(back.num_channels, 0);
}

static void test_image_container(void) {
  cv_image img;
  ASSERT_EQ(cv_image_init(&img, 0, 5), CV_EINVAL);
  ASSERT_EQ(cv_image_init(&img, 5, CV_IMAGE_MAX_SIDE + 1), CV_EINVAL);
  ASSERT_OK(cv_image_init(&img, 2, 2));
  ASSERT_TRUE(cv_image_add_channel(&img, "") == NULL);
  char longname[80];
  memset(longname, 'a', sizeof longname - 1);
  longname[sizeof longname - 1] = '\0';
  ASSERT_TRUE(cv_image_add_channel(&img, longname) == NULL);
  for (int i = 0; i < CV_IMAGE_MAX_CHANNELS; i++) {
    char name[16];
    snprintf(name, sizeof name, "c%d", i);
    ASSERT_TRUE(cv_image_add_channel(&img, name) != NULL);
  }
  ASSERT_TRUE(cv_image_add_channel(&img, "one.too.many") == NULL);
  ASSERT_TRUE(cv_image_channel_data(&img, "c63") != NULL);
  ASSERT_TRUE(cv_image_channel_data(&img, "c64") == NULL);
  ASSERT_EQ(cv_image_set_attribute(&img, longname, "x"), CV_ELIMIT);
  for (int i = 0; i < 32; i++) {
    char name[16];
    snprintf(name, sizeof name, "a%d", i);
    ASSERT_OK(cv_image_set_attribute(&img, name, "v"));
  }
  ASSERT_EQ(cv_image_set_attribute(&img, "a32", "v"), CV_ELIMIT);
  ASSERT_OK(cv_image_set_attribute(&img, "a5", "replaced"));
  ASSERT_TRUE(strcmp(cv_image_attribute_value(&img, "a5"), "replaced") == 0);
  ASSERT_TRUE(cv_image_attribute_value(&img, "nope") == NULL);
  cv_image_free(&img);
}

static const char *const layout[] = {
    "R",
    "G",
    "B",
    "variance.R",
    "variance.G",
    "variance.B",
    "albedo.R",
    "albedo.G",
    "albedo.B",
    "normal.X",
    "normal.Y",
    "normal.Z",
    "depth.Z",
    "albedoVariance.R",
    "albedoVariance.G",
    "albedoVariance.B",
    "normalVariance.X",
    "normalVariance.Y",
    "normalVariance.Z",
    "depthVariance.Z",
    "spp.Y",
};
#define LAYOUT_COUNT ((int)(sizeof layout / sizeof layout[0]))

static double expected_value(const cv_pixel_moments *p, int c) {
  if (c < 3) return p->mean[c];
  if (c < 6) return cv_pixel_variance_of_mean(p, c - 3);
  if (c < 13) return p->feature_mean[c - 6];
  /* The features' variances of the mean, like the colour's. */
  if (c < 20) return p->n < 2 ? 0.0 : p->feature_m2[c - 13] / ((double)p->n * (double)(p->n - 1));
  return (double)p->n;
}

static float saturated(double v) {
  return v > FLT_MAX ? FLT_MAX : v < -FLT_MAX ? -FLT_MAX : (float)v;
}

static void test_from_moments(void) {
  cv_moments m;
  ASSERT_OK(cv_moments_init(&m, 0, 0, 5, 3));
  for (int i = 0; i < 15; i++) {
    for (int s = 0; s < i % 4; s++) { /* 0 to 3 samples: n < 2 has variance 0 */
      double rgb[3] = {0.1 * i + s, 0.7 * s - i, 1e-3 * (i + 1) * (s + 1)};
      double f[CV_FEATURE_COUNT] = {0.5, 0.25 * s, 0.125, 0, 0.6 * s, -0.8, 3.5 + i + s};
      ASSERT_EQ(cv_pixel_add_sample(&m.pixels[i], rgb, f), 1);
    }
  }
  /* Doubles beyond float range saturate, never Inf. */
  m.pixels[4].n = 3;
  m.pixels[4].mean[0] = 1e39;
  m.pixels[4].mean[1] = -1e300;
  m.pixels[4].m2[2] = 1e300;
  m.pixels[4].feature_mean[CV_FEATURE_DEPTH] = 1e60;

  cv_image img;
  cv_error err = {0};
  ASSERT_OK(cv_image_from_moments(&img, &m, &err));
  ASSERT_EQ(img.num_channels, LAYOUT_COUNT);
  ASSERT_EQ(img.width, 5);
  ASSERT_EQ(img.height, 3);
  for (int c = 0; c < LAYOUT_COUNT; c++) {
    const float *p = cv_image_channel_data(&img, layout[c]);
    if (!p) CV_FAIL("channel %s missing", layout[c]);
    for (int i = 0; i < 15; i++) {
      float want = saturated(expected_value(&m.pixels[i], c));
      if (p[i] != want || !isfinite(p[i]))
        CV_FAIL("%s[%d] = %.9g, want %.9g", layout[c], i, p[i], want);
    }
  }
  ASSERT_TRUE(cv_image_channel_data(&img, "R")[4] == FLT_MAX);
  ASSERT_TRUE(cv_image_channel_data(&img, "G")[4] == -FLT_MAX);
  ASSERT_TRUE(cv_image_channel_data(&img, "variance.B")[4] == FLT_MAX);
  ASSERT_TRUE(cv_image_channel_data(&img, "spp.Y")[7] == 3.0f);

  char path[512];
  path_in_tmp(path, sizeof path, "moments.exr");
  ASSERT_OK(cv_image_set_attribute(&img, "converge.spp", "0-3"));
  ASSERT_OK(cv_exr_write(path, &img, &err));
  cv_image back;
  ASSERT_OK(cv_exr_read(path, &back, &err));
  ASSERT_EQ(back.num_channels, LAYOUT_COUNT);
  for (int c = 0; c < LAYOUT_COUNT; c++) {
    const float *a = cv_image_channel_data(&img, layout[c]);
    const float *b = cv_image_channel_data(&back, layout[c]);
    ASSERT_TRUE(b != NULL);
    if (memcmp(a, b, 15 * sizeof(float)) != 0) CV_FAIL("channel %s changed", layout[c]);
  }
  ASSERT_TRUE(strcmp(cv_image_attribute_value(&back, "converge.spp"), "0-3") == 0);
  cv_image_free(&back);
  cv_image_free(&img);

  /* Only a buffer covering the whole image. */
  m.x0 = 2;
  cv_error_clear(&err);
  ASSERT_EQ(cv_image_from_moments(&img, &m, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "(2, 0)") != NULL);
  ASSERT_EQ(img.num_channels, 0);
  cv_moments_free(&m);
  cv_error_clear(&err);
  ASSERT_EQ(cv_image_from_moments(&img, &m, &err), CV_EINVAL);
}

/* A film through the renderer's channels and back: the same values; what
 * a render adds (denoised colour, error map) lands in R,G,B / noisy.* /
 * error.Y, and reading it back takes the noisy colour again. */
static void test_film_channels(void) {
  cv_moments m;
  ASSERT_OK(cv_moments_init(&m, 0, 0, 4, 3));
  for (int i = 0; i < 12; i++)
    for (int s = 0; s < 3; s++) {
      double rgb[3] = {0.1 * i + s, 2.0 - s, 1e-3 * (i + 1) * (s + 1)};
      double f[CV_FEATURE_COUNT] = {0.5, 0.2 * s, 0.1, 0, 0.6 * s, -0.8, 3.0 + i + s};
      ASSERT_EQ(cv_pixel_add_sample(&m.pixels[i], rgb, f), 1);
    }
  cv_error err = {0};
  cv_film film;
  ASSERT_OK(cv_film_from_moments(&film, &m, &err));
  cv_moments_free(&m);
  float denoised[36], error[12];
  for (int i = 0; i < 36; i++) denoised[i] = 0.5f + (float)i;
  for (int i = 0; i < 12; i++) error[i] = 1e-3f * (float)i;
  cv_film_outputs outputs = {denoised, error};
  cv_image img;
  ASSERT_OK(cv_image_from_film(&img, &film, &outputs, &err));
  ASSERT_EQ(img.num_channels, LAYOUT_COUNT + 4);
  ASSERT_TRUE(cv_image_channel_data(&img, "R")[5] == denoised[15]);
  ASSERT_TRUE(cv_image_channel_data(&img, "noisy.G")[5] == film.color[16]);
  ASSERT_TRUE(cv_image_channel_data(&img, "error.Y")[7] == error[7]);

  cv_film back;
  ASSERT_OK(cv_film_from_image(&back, &img, "x.exr", &err));
  ASSERT_TRUE(back.albedo_variance && back.normal_variance && back.depth_variance);
  ASSERT_TRUE(memcmp(back.color, film.color, 36 * sizeof(float)) == 0);
  ASSERT_TRUE(memcmp(back.variance, film.variance, 36 * sizeof(float)) == 0);
  ASSERT_TRUE(memcmp(back.normal_variance, film.normal_variance, 36 * sizeof(float)) == 0);
  ASSERT_TRUE(memcmp(back.depth, film.depth, 12 * sizeof(float)) == 0);
  ASSERT_TRUE(memcmp(back.spp, film.spp, 12 * sizeof(uint32_t)) == 0);
  cv_film_free(&back);

  /* Bad values are refused with the channel and the pixel. */
  cv_image_channel_data(&img, "variance.G")[6] = -1.0f;
  cv_error_clear(&err);
  ASSERT_EQ(cv_film_from_image(&back, &img, "x.exr", &err), CV_EPARSE);
  ASSERT_TRUE(strstr(err.message, "variance.G") && strstr(err.message, "(2, 1)"));
  ASSERT_TRUE(back.color == NULL);
  cv_image_channel_data(&img, "variance.G")[6] = 0.0f;
  cv_image_channel_data(&img, "noisy.B")[0] = NAN;
  cv_error_clear(&err);
  ASSERT_EQ(cv_film_from_image(&back, &img, "x.exr", &err), CV_EPARSE);
  ASSERT_TRUE(strstr(err.message, "noisy.B") && strstr(err.message, "not finite"));
  cv_image_channel_data(&img, "noisy.B")[0] = 0.0f;
  cv_image_channel_data(&img, "spp.Y")[3] = 2.5f;
  cv_error_clear(&err);
  ASSERT_EQ(cv_film_from_image(&back, &img, "x.exr", &err), CV_EPARSE);
  ASSERT_TRUE(strstr(err.message, "spp.Y") != NULL);
  cv_image_free(&img);

  /* Without outputs and without feature variances (another renderer's
   * file): R,G,B are the colour, the feature variances unknown; a missing
   * required channel is named. */
  free(film.albedo_variance);
  free(film.normal_variance);
  free(film.depth_variance);
  film.albedo_variance = film.normal_variance = film.depth_variance = NULL;
  ASSERT_OK(cv_image_from_film(&img, &film, NULL, &err));
  ASSERT_EQ(img.num_channels, LAYOUT_COUNT - 7);
  ASSERT_OK(cv_film_from_image(&back, &img, NULL, &err));
  ASSERT_TRUE(back.albedo_variance == NULL && back.depth_variance == NULL);
  ASSERT_TRUE(memcmp(back.color, film.color, 36 * sizeof(float)) == 0);
  cv_film_free(&back);
  snprintf(img.channels[9].name, sizeof img.channels[9].name, "renamed");
  cv_error_clear(&err);
  ASSERT_EQ(cv_film_from_image(&back, &img, "y.exr", &err), CV_EPARSE);
  ASSERT_TRUE(strstr(err.message, "normal.X") != NULL);
  ASSERT_TRUE(strcmp(err.source, "y.exr") == 0);
  cv_image_free(&img);
  cv_film_free(&film);
}

/* The test ramp: channel c at (x, y) of the data window; exact in HALF. */
static float ramp(int x, int y, int c) {
  return (float)x + 16.0f * (float)y + 0.25f * (float)c - 20.0f;
}

static void check_ramp(const cv_image *img, const char *what) {
  static const char *const rgb[] = {"R", "G", "B"};
  ASSERT_EQ(img->width, 11);
  ASSERT_EQ(img->height, 7);
  ASSERT_EQ(img->num_channels, 3);
  for (int c = 0; c < 3; c++) {
    const float *p = cv_image_channel_data(img, rgb[c]);
    if (!p) CV_FAIL("%s: no channel %s", what, rgb[c]);
    for (int y = 0; y < 7; y++)
      for (int x = 0; x < 11; x++)
        if (p[y * 11 + x] != ramp(x, y, c))
          CV_FAIL("%s: %s(%d,%d) = %g, want %g", what, rgb[c], x, y, p[y * 11 + x], ramp(x, y, c));
  }
}

/* HALF files written by oiiotool (commands in tests/data/image/README.md):
 * scanline ZIP with a data window at (3,2), and tiled 4x4 PIZ. */
static void test_external_half(void) {
  if (!getenv("CV_TEST_DATA")) CV_FAIL("CV_TEST_DATA is not set");
  char path[512];
  cv_image img;
  cv_error err = {0};
  cv_test_data_path(path, sizeof path, "image/half_offset.exr");
  ASSERT_OK(cv_exr_read(path, &img, &err));
  check_ramp(&img, path);
  ASSERT_TRUE(strcmp(cv_image_attribute_value(&img, "comment"), "half ramp from oiiotool") == 0);
  cv_image_free(&img);

  cv_test_data_path(path, sizeof path, "image/half_tiled_piz.exr");
  ASSERT_OK(cv_exr_read(path, &img, &err));
  check_ramp(&img, path);
  cv_image_free(&img);

  /* And, where oiiotool is installed, a fresh conversion of our own file. */
  if (system("command -v oiiotool >/dev/null 2>&1") != 0) {
    fprintf(stderr, "note: oiiotool not installed; fresh HALF conversion not checked\n");
    return;
  }
  ASSERT_OK(cv_image_init(&img, 11, 7));
  for (int c = 0; c < 3; c++) {
    float *p = cv_image_add_channel(&img, (const char *[]){"R", "G", "B"}[c]);
    for (int y = 0; y < 7; y++)
      for (int x = 0; x < 11; x++) p[y * 11 + x] = ramp(x, y, c);
  }
  char src[512], dst[512], cmd[1400];
  path_in_tmp(src, sizeof src, "ramp_float.exr");
  path_in_tmp(dst, sizeof dst, "ramp_half_mip.exr");
  ASSERT_OK(cv_exr_write(src, &img, &err));
  cv_image_free(&img);
  /* Tiled, mipmapped, HALF: we read level 0. */
  snprintf(cmd, sizeof cmd, "oiiotool '%s' -d half -otex '%s'", src, dst);
  ASSERT_EQ(system(cmd), 0);
  ASSERT_OK(cv_exr_read(dst, &img, &err));
  check_ramp(&img, dst);
  cv_image_free(&img);
}

/* Writes with OpenEXRCore directly: UINT channels, scanline or 4x4 tiles,
 * any data window. Channel k at (x, y) of the window holds uint_value(). */
static uint32_t uint_value(int x, int y, int k) {
  if (x == 0 && y == 0) return 4294967295u;
  if (x == 1 && y == 0) return 16777217u; /* rounds to 16777216.0f */
  return (uint32_t)(x * 7 + y * 1000 + k * 100000);
}

static void write_core_exr(const char *path, int tiled, int nch, const char *prefix,
                           exr_attr_box2i_t dw) {
  exr_context_t ctxt = NULL;
  ASSERT_EQ(exr_start_write(&ctxt, path, EXR_WRITE_FILE_DIRECTLY, NULL), EXR_ERR_SUCCESS);
  ASSERT_EQ(exr_set_longname_support(ctxt, 1), EXR_ERR_SUCCESS);
  int part = 0;
  ASSERT_EQ(exr_add_part(ctxt, "p", tiled ? EXR_STORAGE_TILED : EXR_STORAGE_SCANLINE, &part), 0);
  exr_attr_v2f_t swc = {.x = 0, .y = 0};
  ASSERT_EQ(exr_initialize_required_attr(ctxt, part, &dw, &dw, 1.0f, &swc, 1.0f,
                                         EXR_LINEORDER_INCREASING_Y, EXR_COMPRESSION_ZIP),
            0);
  if (tiled)
    ASSERT_EQ(exr_set_tile_descriptor(ctxt, part, 4, 4, EXR_TILE_ONE_LEVEL, EXR_TILE_ROUND_DOWN),
              0);
  for (int k = 0; k < nch; k++) {
    char name[128];
    snprintf(name, sizeof name, "%s%02d", prefix, k);
    ASSERT_EQ(exr_add_channel(ctxt, part, name, EXR_PIXEL_UINT, EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1),
              0);
  }
  ASSERT_EQ(exr_write_header(ctxt), 0);
  int w = dw.max.x - dw.min.x + 1, h = dw.max.y - dw.min.y + 1;
  uint32_t *planes = calloc((size_t)nch * (size_t)w * (size_t)h, sizeof *planes);
  ASSERT_TRUE(planes != NULL);
  for (int k = 0; k < nch; k++)
    for (int y = 0; y < h; y++)
      for (int x = 0; x < w; x++) planes[((size_t)k * h + y) * w + x] = uint_value(x, y, k);
  int bw = tiled ? 4 : w, bh = 0;
  if (!tiled) {
    int32_t lines = 0;
    ASSERT_EQ(exr_get_scanlines_per_chunk(ctxt, part, &lines), 0);
    bh = lines;
  } else {
    bh = 4;
  }
  exr_encode_pipeline_t enc = EXR_ENCODE_PIPELINE_INITIALIZER;
  int started = 0;
  for (int by = 0; by < h; by += bh) {
    for (int bx = 0; bx < w; bx += bw) {
      exr_chunk_info_t ci;
      if (tiled)
        ASSERT_EQ(exr_write_tile_chunk_info(ctxt, part, bx / 4, by / 4, 0, 0, &ci), 0);
      else
        ASSERT_EQ(exr_write_scanline_chunk_info(ctxt, part, dw.min.y + by, &ci), 0);
      if (started)
        ASSERT_EQ(exr_encoding_update(ctxt, part, &ci, &enc), 0);
      else
        ASSERT_EQ(exr_encoding_initialize(ctxt, part, &ci, &enc), 0);
      for (int c = 0; c < enc.channel_count; c++) {
        int k = atoi(enc.channels[c].channel_name + strlen(prefix));
        enc.channels[c].user_bytes_per_element = 4;
        enc.channels[c].user_data_type = EXR_PIXEL_UINT;
        enc.channels[c].user_pixel_stride = 4;
        enc.channels[c].user_line_stride = 4 * w;
        enc.channels[c].encode_from_ptr = (const uint8_t *)&planes[((size_t)k * h + by) * w + bx];
      }
      if (!started) ASSERT_EQ(exr_encoding_choose_default_routines(ctxt, part, &enc), 0);
      started = 1;
      ASSERT_EQ(exr_encoding_run(ctxt, part, &enc), 0);
    }
  }
  exr_encoding_destroy(ctxt, &enc);
  ASSERT_EQ(exr_finish(&ctxt), 0);
  free(planes);
}

static void test_uint_tiled_and_offsets(void) {
  char path[512];
  cv_image img;
  cv_error err = {0};
  struct {
    int tiled;
    exr_attr_box2i_t dw;
  } cases[] = {
      {1, {.min = {.x = -3, .y = 5}, .max = {.x = 6, .y = 11}}}, /* 10x7: partial tiles */
      {0, {.min = {.x = 4, .y = -20}, .max = {.x = 8, .y = 0}}}, /* 5x21: 2 ZIP blocks */
  };
  for (int t = 0; t < 2; t++) {
    path_in_tmp(path, sizeof path, t ? "uint_scan.exr" : "uint_tiled.exr");
    write_core_exr(path, cases[t].tiled, 3, "id", cases[t].dw);
    ASSERT_OK(cv_exr_read(path, &img, &err));
    int w = cases[t].dw.max.x - cases[t].dw.min.x + 1;
    int h = cases[t].dw.max.y - cases[t].dw.min.y + 1;
    ASSERT_EQ(img.width, w);
    ASSERT_EQ(img.height, h);
    ASSERT_EQ(img.num_channels, 3);
    for (int k = 0; k < 3; k++) {
      char name[16];
      snprintf(name, sizeof name, "id%02d", k);
      const float *p = cv_image_channel_data(&img, name);
      ASSERT_TRUE(p != NULL);
      for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++)
          if (p[y * w + x] != (float)uint_value(x, y, k))
            CV_FAIL("%s %s(%d,%d) = %.9g, want %u", path, name, x, y, p[y * w + x],
                    uint_value(x, y, k));
    }
    ASSERT_TRUE(cv_image_channel_data(&img, "id00")[0] == 4294967296.0f);
    cv_image_free(&img);
  }

  /* Over CV_IMAGE_MAX_CHANNELS, and a channel name too long for cv_image. */
  exr_attr_box2i_t small = {.min = {.x = 0, .y = 0}, .max = {.x = 1, .y = 1}};
  path_in_tmp(path, sizeof path, "many_channels.exr");
  write_core_exr(path, 0, CV_IMAGE_MAX_CHANNELS + 1, "c", small);
  ASSERT_EQ(cv_exr_read(path, &img, &err), CV_ELIMIT);
  assert_failed_read(err.code, &img, &err, path);
  ASSERT_TRUE(strstr(err.message, "channels") != NULL);
  cv_error_clear(&err);
  char prefix[80];
  memset(prefix, 'n', 70);
  prefix[70] = '\0';
  path_in_tmp(path, sizeof path, "long_name.exr");
  write_core_exr(path, 1, 1, prefix, small);
  ASSERT_EQ(cv_exr_read(path, &img, &err), CV_ELIMIT);
  assert_failed_read(err.code, &img, &err, path);
}

/* Finds the 16 value bytes of box2i attribute `name` in a header. */
static unsigned char *find_box2i(unsigned char *buf, size_t n, const char *name) {
  size_t len = strlen(name);
  for (size_t i = 0; i + len + 7 + 4 + 16 <= n; i++)
    if (memcmp(buf + i, name, len + 1) == 0 && memcmp(buf + i + len + 1, "box2i", 6) == 0)
      return buf + i + len + 1 + 6 + 4;
  return NULL;
}

static void put_le32(unsigned char *p, int32_t v) {
  uint32_t u = (uint32_t)v;
  for (int i = 0; i < 4; i++) p[i] = (unsigned char)(u >> (8 * i));
}

static void test_corrupt_files(void) {
  char good[512], bad[512];
  path_in_tmp(good, sizeof good, "moments.exr"); /* from test_from_moments */
  path_in_tmp(bad, sizeof bad, "bad.exr");
  size_t n = 0;
  unsigned char *buf = cv_test_read_file(good, &n);
  ASSERT_TRUE(n > 400);
  cv_image img;
  cv_error err;

  /* Truncated anywhere: magic, header, offset table, pixel data. */
  size_t cuts[] = {0, 1, 3, 4, 7, 8, 12, 40, 100, n / 4, n / 3, n / 2, n - 100, n - 17, n - 1};
  for (size_t i = 0; i < sizeof cuts / sizeof cuts[0]; i++) {
    cv_test_write_file(bad, buf, cuts[i]);
    cv_error_clear(&err);
    int rc = cv_exr_read(bad, &img, &err);
    assert_failed_read(rc, &img, &err, bad);
  }

  /* A data window far beyond the limit, and one that would need gigabytes
   * from a file of a few hundred bytes: refused before allocating. */
  unsigned char *copy = malloc(n);
  ASSERT_TRUE(copy != NULL);
  int32_t sizes[][2] = {{CV_IMAGE_MAX_SIDE + 10, 2}, {60000, 60000}, {-5, 2}};
  for (int s = 0; s < 3; s++) {
    memcpy(copy, buf, n);
    unsigned char *dw = find_box2i(copy, n, "dataWindow");
    ASSERT_TRUE(dw != NULL);
    put_le32(dw + 8, sizes[s][0]);
    put_le32(dw + 12, sizes[s][1]);
    cv_test_write_file(bad, copy, n);
    cv_error_clear(&err);
    int rc = cv_exr_read(bad, &img, &err);
    assert_failed_read(rc, &img, &err, bad);
  }

  /* Bytes flipped all over: an error or a sane image, never a crash (this
   * test runs under ASan/UBSan in the sanitizer build). */
  int failures = 0;
  for (size_t pos = 0; pos < n; pos += 3) {
    memcpy(copy, buf, n);
    copy[pos] ^= (unsigned char)(0x5a + pos);
    cv_test_write_file(bad, copy, n);
    cv_error_clear(&err);
    int rc = cv_exr_read(bad, &img, &err);
    if (rc < 0) {
      assert_failed_read(rc, &img, &err, bad);
      failures++;
    } else {
      ASSERT_TRUE(img.width > 0 && img.height > 0 && img.num_channels > 0);
      cv_image_free(&img);
    }
  }
  ASSERT_TRUE(failures > 0);
  free(copy);
  free(buf);
  unlink(bad);
}

int main(void) {
  cv_test_make_tmpdir(tmpdir, sizeof tmpdir, "cv_test_exr");
  test_image_container();
  test_roundtrip();
  test_from_moments();
  test_film_channels();
  test_external_half();
  test_uint_tiled_and_offsets();
  test_corrupt_files();
  cv_test_remove_tree(tmpdir);
  printf("test_exr_file: all passed\n");
  return 0;
}
