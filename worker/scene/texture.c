/* texture.c: decoding PNG and JPEG images into cv_texture (8-bit RGBA) and
 * looking them up (bilinear, wrapping, sRGB-decoded) for the integrator.
 *
 * Formats are told apart by their signature, never by the file name. Colour
 * space information in the files (gAMA, iCCP, sRGB chunks, JFIF) is ignored,
 * as glTF requires: the material slot decides how texels are decoded. Bad
 * input never reaches libpng's or libjpeg's default handlers (which print and
 * abort or exit): both report through setjmp error managers, and libjpeg's
 * "corrupt data" warnings (a truncated file decodes as grey otherwise) are
 * errors too. */
#include "scene.h"

#include <errno.h>
#include <jpeglib.h>
#include <limits.h>
#include <math.h>
#include <png.h>
#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

/* sRGB transfer curve decoded for every 8-bit code (IEC 61966-2-1):
 * c <= 0.04045 ? c / 12.92 : ((c + 0.055) / 1.055)^2.4. A constant table so
 * lookups from any thread need no initialisation. */
static const float srgb_to_linear[256] = {
    0.0f,           0.000303526984f, 0.000607053967f, 0.000910580951f, 0.00121410793f,
    0.00151763492f, 0.0018211619f,   0.00212468888f,  0.00242821587f,  0.00273174285f,
    0.00303526984f, 0.00334653576f,  0.00367650732f,  0.00402471702f,  0.00439144204f,
    0.00477695348f, 0.0051815167f,   0.00560539162f,  0.00604883302f,  0.00651209079f,
    0.00699541019f, 0.00749903204f,  0.00802319299f,  0.00856812562f,  0.0091340587f,
    0.00972121732f, 0.010329823f,    0.010960094f,    0.0116122452f,   0.0122864884f,
    0.0129830323f,  0.013702083f,    0.0144438436f,   0.0152085144f,   0.0159962934f,
    0.0168073758f,  0.0176419545f,   0.0185002201f,   0.019382361f,    0.0202885631f,
    0.0212190104f,  0.0221738848f,   0.0231533662f,   0.0241576324f,   0.0251868596f,
    0.0262412219f,  0.0273208916f,   0.0284260395f,   0.0295568344f,   0.0307134437f,
    0.0318960331f,  0.0331047666f,   0.0343398068f,   0.0356013149f,   0.0368894504f,
    0.0382043716f,  0.0395462353f,   0.0409151969f,   0.0423114106f,   0.0437350293f,
    0.0451862044f,  0.0466650863f,   0.0481718242f,   0.049706566f,    0.0512694584f,
    0.052860647f,   0.0544802764f,   0.05612849f,     0.0578054302f,   0.0595112382f,
    0.0612460542f,  0.0630100177f,   0.0648032667f,   0.0666259386f,   0.0684781698f,
    0.0703600957f,  0.0722718507f,   0.0742135684f,   0.0761853815f,   0.0781874218f,
    0.0802198203f,  0.0822827071f,   0.0843762115f,   0.086500462f,    0.0886555863f,
    0.0908417112f,  0.0930589628f,   0.0953074666f,   0.0975873471f,   0.0998987282f,
    0.102241733f,   0.104616484f,    0.107023103f,    0.109461711f,    0.111932428f,
    0.114435374f,   0.116970668f,    0.119538428f,    0.122138772f,    0.124771818f,
    0.12743768f,    0.130136477f,    0.132868322f,    0.13563333f,     0.138431615f,
    0.141263291f,   0.144128471f,    0.147027266f,    0.14995979f,     0.152926152f,
    0.155926464f,   0.158960835f,    0.162029376f,    0.165132195f,    0.1682694f,
    0.171441101f,   0.174647404f,    0.177888416f,    0.181164244f,    0.184474995f,
    0.187820772f,   0.191201683f,    0.19461783f,     0.19806932f,     0.201556254f,
    0.205078736f,   0.20863687f,     0.212230757f,    0.2158605f,      0.2195262f,
    0.223227957f,   0.226965874f,    0.230740049f,    0.234550582f,    0.238397574f,
    0.242281122f,   0.246201327f,    0.250158285f,    0.254152094f,    0.258182853f,
    0.262250658f,   0.266355605f,    0.270497791f,    0.274677312f,    0.278894263f,
    0.28314874f,    0.287440838f,    0.29177065f,     0.296138271f,    0.300543794f,
    0.304987314f,   0.309468923f,    0.313988713f,    0.318546778f,    0.323143209f,
    0.327778098f,   0.332451536f,    0.337163615f,    0.341914425f,    0.346704056f,
    0.3515326f,     0.356400144f,    0.36130678f,     0.366252596f,    0.37123768f,
    0.376262123f,   0.381326011f,    0.386429434f,    0.391572478f,    0.396755231f,
    0.40197778f,    0.407240212f,    0.412542613f,    0.417885071f,    0.42326767f,
    0.428690497f,   0.434153636f,    0.439657174f,    0.445201195f,    0.450785783f,
    0.456411023f,   0.462077f,       0.467783796f,    0.473531496f,    0.479320183f,
    0.48514994f,    0.49102085f,     0.496932995f,    0.502886458f,    0.508881321f,
    0.514917665f,   0.520995573f,    0.527115126f,    0.533276404f,    0.539479489f,
    0.545724461f,   0.552011402f,    0.55834039f,     0.564711506f,    0.571124829f,
    0.57758044f,    0.584078418f,    0.590618841f,    0.597201788f,    0.603827339f,
    0.610495571f,   0.617206562f,    0.623960392f,    0.630757136f,    0.637596874f,
    0.644479682f,   0.651405637f,    0.658374817f,    0.665387298f,    0.672443157f,
    0.67954247f,    0.686685312f,    0.693871761f,    0.701101892f,    0.70837578f,
    0.715693501f,   0.723055129f,    0.73046074f,     0.737910409f,    0.74540421f,
    0.752942217f,   0.760524505f,    0.768151147f,    0.775822218f,    0.783537792f,
    0.79129794f,    0.799102738f,    0.806952258f,    0.814846572f,    0.822785754f,
    0.830769877f,   0.838799012f,    0.846873232f,    0.854992608f,    0.863157213f,
    0.871367119f,   0.879622397f,    0.887923118f,    0.896269353f,    0.904661174f,
    0.913098652f,   0.921581856f,    0.930110858f,    0.938685728f,    0.947306537f,
    0.955973353f,   0.964686248f,    0.97344529f,     0.98225055f,     0.991102097f,
    1.0f,
};

/* --- decoding ------------------------------------------------------------ */

#define MSG_MAX 200

static int check_dimensions(const char *what, uint32_t w, uint32_t h, const char *label,
                            cv_error *err) {
  if (w == 0 || h == 0)
    return cv_error_set(err, CV_EPARSE, label, 0, "%s image has zero size (%u x %u)", what, w, h);
  if (w > CV_TEXTURE_MAX_SIDE || h > CV_TEXTURE_MAX_SIDE)
    return cv_error_set(err, CV_ELIMIT, label, 0,
                        "%s image is %u x %u texels; textures are limited to %d per side", what, w,
                        h, CV_TEXTURE_MAX_SIDE);
  return 0;
}

/* PNG through libpng's low-level API: the simplified png_image API would
 * apply the file's gamma, which glTF says to ignore. */
typedef struct png_ctx {
  const uint8_t *data;
  size_t size, pos;
  const char *label;
  cv_error *err;
  int code; /* set when we stop decoding ourselves (limits) */
  char msg[MSG_MAX];
  uint8_t *rgba;
  png_bytep *rows;
  uint32_t width, height;
} png_ctx;

static void png_read_cb(png_structp png, png_bytep out, size_t n) {
  png_ctx *ctx = png_get_io_ptr(png);
  if (n > ctx->size - ctx->pos) png_error(png, "unexpected end of file (truncated)");
  memcpy(out, ctx->data + ctx->pos, n);
  ctx->pos += n;
}

static void png_error_cb(png_structp png, png_const_charp msg) {
  png_ctx *ctx = png_get_error_ptr(png);
  snprintf(ctx->msg, sizeof ctx->msg, "%s", msg);
  png_longjmp(png, 1);
}

static void png_warning_cb(png_structp png, png_const_charp msg) {
  /* Ancillary-chunk problems do not affect the texels; stay quiet. */
  (void)png;
  (void)msg;
}

/* Everything that must survive a longjmp lives in *ctx (the caller's frame),
 * not in this function's locals. */
static int png_decode(png_ctx *ctx) {
  png_structp png =
      png_create_read_struct(PNG_LIBPNG_VER_STRING, ctx, png_error_cb, png_warning_cb);
  if (!png) return cv_error_set(ctx->err, CV_ENOMEM, ctx->label, 0, "out of memory (libpng)");
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_read_struct(&png, NULL, NULL);
    return cv_error_set(ctx->err, CV_ENOMEM, ctx->label, 0, "out of memory (libpng)");
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info, NULL);
    if (ctx->code) return ctx->code;
    return cv_error_set(ctx->err, CV_EPARSE, ctx->label, 0, "PNG image is corrupt: %s", ctx->msg);
  }
  /* Our own limit is checked below with a clearer message than libpng's. */
  png_set_user_limits(png, 0x7fffffff, 0x7fffffff);
  png_set_read_fn(png, ctx, png_read_cb);
  png_read_info(png, info);

  png_uint_32 w, h;
  int depth, ctype, interlace;
  png_get_IHDR(png, info, &w, &h, &depth, &ctype, &interlace, NULL, NULL);
  int rc = check_dimensions("PNG", w, h, ctx->label, ctx->err);
  if (rc) {
    ctx->code = rc;
    png_longjmp(png, 1);
  }
  int has_trns = png_get_valid(png, info, PNG_INFO_tRNS) != 0;
  if (ctype == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
  if (ctype == PNG_COLOR_TYPE_GRAY && depth < 8) png_set_expand_gray_1_2_4_to_8(png);
  if (has_trns) png_set_tRNS_to_alpha(png);
  if (depth == 16) png_set_scale_16(png);
  if (ctype == PNG_COLOR_TYPE_GRAY || ctype == PNG_COLOR_TYPE_GRAY_ALPHA) png_set_gray_to_rgb(png);
  if (!(ctype & PNG_COLOR_MASK_ALPHA) && !has_trns) png_set_filler(png, 0xff, PNG_FILLER_AFTER);
  png_set_interlace_handling(png);
  png_read_update_info(png, info);
  if (png_get_rowbytes(png, info) != (size_t)w * 4) {
    ctx->code = cv_error_set(ctx->err, CV_EINTERNAL, ctx->label, 0,
                             "libpng did not expand the image to 8-bit RGBA");
    png_longjmp(png, 1);
  }

  ctx->width = w;
  ctx->height = h;
  ctx->rgba = malloc((size_t)w * h * 4);
  ctx->rows = malloc((size_t)h * sizeof *ctx->rows);
  if (!ctx->rgba || !ctx->rows) {
    ctx->code = cv_error_set(ctx->err, CV_ENOMEM, ctx->label, 0,
                             "out of memory for a %u x %u texture", w, h);
    png_longjmp(png, 1);
  }
  for (uint32_t y = 0; y < h; y++) ctx->rows[y] = ctx->rgba + (size_t)y * w * 4;
  png_read_image(png, ctx->rows);
  /* Reading through IEND also catches a file cut after the pixel data. */
  png_read_end(png, NULL);
  png_destroy_read_struct(&png, &info, NULL);
  return 0;
}

typedef struct jpeg_err_mgr {
  struct jpeg_error_mgr pub;
  jmp_buf jump;
  char msg[JMSG_LENGTH_MAX];
} jpeg_err_mgr;

static void jpeg_error_exit_cb(j_common_ptr cinfo) {
  jpeg_err_mgr *e = (jpeg_err_mgr *)cinfo->err;
  cinfo->err->format_message(cinfo, e->msg);
  longjmp(e->jump, 1);
}

/* Warnings (level < 0) mean corrupt data, e.g. "premature end of JPEG file",
 * after which libjpeg would fill the rest with grey: treat them as errors.
 * Trace messages (level >= 0) are dropped. */
static void jpeg_emit_message_cb(j_common_ptr cinfo, int level) {
  if (level < 0) jpeg_error_exit_cb(cinfo);
}

typedef struct jpeg_ctx {
  struct jpeg_decompress_struct cinfo;
  jpeg_err_mgr jerr;
  const char *label;
  cv_error *err;
  int code;
  uint8_t *rgba;
  uint8_t *row; /* CMYK scanline */
  uint32_t width, height;
} jpeg_ctx;

static int jpeg_decode(jpeg_ctx *ctx, const uint8_t *data, size_t size) {
  struct jpeg_decompress_struct *ci = &ctx->cinfo;
  ci->err = jpeg_std_error(&ctx->jerr.pub);
  ctx->jerr.pub.error_exit = jpeg_error_exit_cb;
  ctx->jerr.pub.emit_message = jpeg_emit_message_cb;
  if (setjmp(ctx->jerr.jump)) {
    jpeg_destroy_decompress(ci);
    if (ctx->code) return ctx->code;
    return cv_error_set(ctx->err, CV_EPARSE, ctx->label, 0, "JPEG image is corrupt: %s",
                        ctx->jerr.msg);
  }
  jpeg_create_decompress(ci);
  if (size > ULONG_MAX) {
    ctx->code = cv_error_set(ctx->err, CV_ELIMIT, ctx->label, 0, "JPEG data is too large");
    longjmp(ctx->jerr.jump, 1);
  }
  jpeg_mem_src(ci, data, (unsigned long)size);
  jpeg_read_header(ci, TRUE);
  int rc = check_dimensions("JPEG", ci->image_width, ci->image_height, ctx->label, ctx->err);
  if (rc) {
    ctx->code = rc;
    longjmp(ctx->jerr.jump, 1);
  }
  /* libjpeg cannot convert CMYK to RGB itself; we do it per scanline. */
  int cmyk = ci->jpeg_color_space == JCS_CMYK || ci->jpeg_color_space == JCS_YCCK;
  ci->out_color_space = cmyk ? JCS_CMYK : JCS_EXT_RGBA;
  jpeg_start_decompress(ci);
  uint32_t w = ci->output_width, h = ci->output_height;
  if (ci->output_components != 4 || w != ci->image_width || h != ci->image_height) {
    ctx->code = cv_error_set(ctx->err, CV_EINTERNAL, ctx->label, 0,
                             "libjpeg did not decode to 4 channels at full size");
    longjmp(ctx->jerr.jump, 1);
  }
  ctx->width = w;
  ctx->height = h;
  ctx->rgba = malloc((size_t)w * h * 4);
  if (cmyk) ctx->row = malloc((size_t)w * 4);
  if (!ctx->rgba || (cmyk && !ctx->row)) {
    ctx->code = cv_error_set(ctx->err, CV_ENOMEM, ctx->label, 0,
                             "out of memory for a %u x %u texture", w, h);
    longjmp(ctx->jerr.jump, 1);
  }
  while (ci->output_scanline < h) {
    uint8_t *dst = ctx->rgba + (size_t)ci->output_scanline * w * 4;
    JSAMPROW row = cmyk ? ctx->row : dst;
    if (jpeg_read_scanlines(ci, &row, 1) != 1) {
      ctx->code = cv_error_set(ctx->err, CV_EPARSE, ctx->label, 0, "JPEG image is truncated");
      longjmp(ctx->jerr.jump, 1);
    }
    if (cmyk) {
      /* Adobe writes inverted CMYK (the common case for CMYK JPEGs). */
      int inverted = ci->saw_Adobe_marker;
      for (uint32_t x = 0; x < w; x++) {
        unsigned c = row[4 * x], m = row[4 * x + 1], yy = row[4 * x + 2], k = row[4 * x + 3];
        if (!inverted) {
          c = 255 - c;
          m = 255 - m;
          yy = 255 - yy;
          k = 255 - k;
        }
        dst[4 * x] = (uint8_t)((c * k + 127) / 255);
        dst[4 * x + 1] = (uint8_t)((m * k + 127) / 255);
        dst[4 * x + 2] = (uint8_t)((yy * k + 127) / 255);
        dst[4 * x + 3] = 255;
      }
    }
  }
  jpeg_finish_decompress(ci);
  jpeg_destroy_decompress(ci);
  return 0;
}

static const uint8_t png_signature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};

int cv__texture_load_memory(cv_texture *tex, const uint8_t *data, size_t size, int srgb,
                            const char *label, cv_error *err) {
  memset(tex, 0, sizeof *tex);
  if (!label) label = "(image in memory)";
  if (!data || size == 0) return cv_error_set(err, CV_EPARSE, label, 0, "image is empty");
  int rc;
  uint8_t *rgba = NULL;
  uint32_t w = 0, h = 0;
  if (size >= 8 && memcmp(data, png_signature, 8) == 0) {
    png_ctx ctx;
    memset(&ctx, 0, sizeof ctx);
    ctx.data = data;
    ctx.size = size;
    ctx.label = label;
    ctx.err = err;
    rc = png_decode(&ctx);
    free(ctx.rows);
    rgba = ctx.rgba;
    w = ctx.width;
    h = ctx.height;
  } else if (size >= 3 && data[0] == 0xff && data[1] == 0xd8 && data[2] == 0xff) {
    jpeg_ctx *ctx = calloc(1, sizeof *ctx); /* jpeg structs are large */
    if (!ctx) return cv_error_set(err, CV_ENOMEM, label, 0, "out of memory");
    ctx->label = label;
    ctx->err = err;
    rc = jpeg_decode(ctx, data, size);
    free(ctx->row);
    rgba = ctx->rgba;
    w = ctx->width;
    h = ctx->height;
    free(ctx);
  } else {
    return cv_error_set(err, CV_EUNSUPPORTED, label, 0,
                        "not a PNG or JPEG image (unrecognised file signature)");
  }
  if (rc) {
    free(rgba);
    return rc;
  }
  tex->width = (int)w;
  tex->height = (int)h;
  tex->srgb = srgb ? 1 : 0;
  tex->rgba = rgba;
  return 0;
}

int cv__texture_load_file(cv_texture *tex, const char *path, int srgb, cv_error *err) {
  memset(tex, 0, sizeof *tex);
  FILE *f = fopen(path, "rb");
  if (!f) return cv_error_set(err, CV_EIO, path, 0, "cannot open image: %s", strerror(errno));
  struct stat st;
  if (fstat(fileno(f), &st) != 0 || !S_ISREG(st.st_mode)) {
    fclose(f);
    return cv_error_set(err, CV_EIO, path, 0, "not a regular file");
  }
  if ((unsigned long long)st.st_size > CV_SCENE_MAX_FILE_BYTES) {
    fclose(f);
    return cv_error_set(err, CV_ELIMIT, path, 0, "image file is larger than %llu bytes",
                        (unsigned long long)CV_SCENE_MAX_FILE_BYTES);
  }
  size_t size = (size_t)st.st_size;
  uint8_t *data = malloc(size ? size : 1);
  if (!data) {
    fclose(f);
    return cv_error_set(err, CV_ENOMEM, path, 0, "out of memory reading %zu bytes", size);
  }
  size_t got = fread(data, 1, size, f);
  int read_error = ferror(f);
  fclose(f);
  if (read_error || got != size) {
    free(data);
    return cv_error_set(err, CV_EIO, path, 0, "cannot read image: %s",
                        read_error ? strerror(errno) : "file shrank while reading");
  }
  int rc = cv__texture_load_memory(tex, data, size, srgb, path, err);
  free(data);
  return rc;
}

/* --- lookup -------------------------------------------------------------- */

static inline void texel(const cv_texture *tex, int x, int y, float out[4]) {
  const uint8_t *p = tex->rgba + ((size_t)y * (size_t)tex->width + (size_t)x) * 4;
  if (tex->srgb) {
    out[0] = srgb_to_linear[p[0]];
    out[1] = srgb_to_linear[p[1]];
    out[2] = srgb_to_linear[p[2]];
  } else {
    out[0] = p[0] * (1.0f / 255.0f);
    out[1] = p[1] * (1.0f / 255.0f);
    out[2] = p[2] * (1.0f / 255.0f);
  }
  out[3] = p[3] * (1.0f / 255.0f);
}

/* Texel indices i0, i1 = i0 + 1 (both wrapped into [0, n)) and the weight of
 * i1 for coordinate t; texel i's centre is at (i + 0.5) / n. */
static inline void wrap_axis(float t, int n, int *i0, int *i1, float *frac) {
  if (!isfinite(t)) t = 0.0f;
  t -= floorf(t); /* [0, 1]; exactly 1 only by rounding, handled below */
  float x = t * (float)n - 0.5f;
  float fx = floorf(x);
  int k = (int)fx; /* in [-1, n - 1] */
  *frac = x - fx;
  *i0 = k < 0 ? n - 1 : k;
  *i1 = k + 1 >= n ? k + 1 - n : k + 1;
}

void cv__texture_sample(const cv_texture *tex, const cv_texture_ref *ref, float u, float v,
                        float out_rgba[4]) {
  if (!tex || !tex->rgba || tex->width <= 0 || tex->height <= 0) {
    out_rgba[0] = out_rgba[1] = out_rgba[2] = out_rgba[3] = 1.0f;
    return;
  }
  float tu = u, tv = v;
  if (ref) {
    const float *m = ref->uv_transform;
    tu = m[0] * u + m[1] * v + m[2];
    tv = m[3] * u + m[4] * v + m[5];
  }
  int x0, x1, y0, y1;
  float fx, fy;
  wrap_axis(tu, tex->width, &x0, &x1, &fx);
  wrap_axis(tv, tex->height, &y0, &y1, &fy);
  float a[4], b[4], c[4], d[4];
  texel(tex, x0, y0, a);
  texel(tex, x1, y0, b);
  texel(tex, x0, y1, c);
  texel(tex, x1, y1, d);
  for (int i = 0; i < 4; i++) {
    float top = a[i] + (b[i] - a[i]) * fx;
    float bottom = c[i] + (d[i] - c[i]) * fx;
    out_rgba[i] = top + (bottom - top) * fy;
  }
}

void cv__texture_compute_average(cv_texture *tex) {
  double sum[4] = {0, 0, 0, 0};
  size_t n = (tex->rgba && tex->width > 0 && tex->height > 0)
                 ? (size_t)tex->width * (size_t)tex->height
                 : 0;
  for (size_t i = 0; i < n; i++) {
    const uint8_t *p = tex->rgba + i * 4;
    for (int c = 0; c < 3; c++) sum[c] += tex->srgb ? (double)srgb_to_linear[p[c]] : p[c] / 255.0;
    sum[3] += p[3] / 255.0;
  }
  for (int c = 0; c < 4; c++) tex->average[c] = n ? (float)(sum[c] / (double)n) : 0.0f;
}

void cv__texture_free(cv_texture *tex) {
  if (!tex) return;
  free(tex->rgba);
  memset(tex, 0, sizeof *tex);
}
