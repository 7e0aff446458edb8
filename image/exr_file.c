/* exr_file.c: OpenEXR read and write through the OpenEXRCore C API only.
 *
 * Writing: one scanline part, FLOAT channels, ZIP compression, written to a
 * temporary file beside the target and renamed over it only once complete,
 * so a crash or a full disk never leaves a half file under the final name.
 * Reading: any single-part scanline or tiled file (level 0 of a mipmapped
 * one) with UINT, HALF or FLOAT channels, converted to float32 planes. Every
 * size taken from the file is checked before anything is allocated, and every
 * OpenEXRCore failure becomes a cv_error naming the file. */
#include "cv_image.h"

#include <OpenEXR/openexr.h>

#include <errno.h>
#include <fcntl.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

/* A file whose decoded planes would exceed this many float samples (8 GiB)
 * is refused; CV_IMAGE_MAX_SIDE alone would allow 1 TiB. */
#define EXR_MAX_SAMPLES (1ull << 31)
/* No real compressor reaches this ratio of decoded float bytes to file
 * bytes (deflate tops out near 1032:1), so a larger claim is a corrupt or
 * hostile header, refused before its planes are allocated. */
#define EXR_MAX_EXPANSION 4096ull
#define EXR_EXPANSION_SLACK (64ull << 20)

/* Per-call state reached from OpenEXRCore's callbacks through user_data. */
typedef struct exr_io {
  const char *path;
  int fd;            /* write: the temporary file */
  char message[256]; /* the library's first message: usually the cause */
} exr_io;

static void on_exr_error(exr_const_context_t ctxt, exr_result_t code, const char *msg) {
  (void)code;
  void *ud = NULL;
  if (exr_get_user_data(ctxt, &ud) != EXR_ERR_SUCCESS || !ud) return;
  exr_io *io = ud;
  /* Keep the first: later ones are usually consequences. */
  if (!io->message[0] && msg) snprintf(io->message, sizeof io->message, "%s", msg);
}

static int cv_code_of(exr_result_t rc) {
  switch (rc) {
    case EXR_ERR_OUT_OF_MEMORY:
      return CV_ENOMEM;
    case EXR_ERR_FILE_ACCESS:
    case EXR_ERR_READ_IO:
    case EXR_ERR_WRITE_IO:
      return CV_EIO;
    case EXR_ERR_FILE_BAD_HEADER:
    case EXR_ERR_MISSING_REQ_ATTR:
    case EXR_ERR_INVALID_ATTR:
    case EXR_ERR_ATTR_TYPE_MISMATCH:
    case EXR_ERR_ATTR_SIZE_MISMATCH:
    case EXR_ERR_BAD_CHUNK_LEADER:
    case EXR_ERR_CORRUPT_CHUNK:
    case EXR_ERR_INCORRECT_PART:
    case EXR_ERR_INCORRECT_CHUNK:
    case EXR_ERR_INVALID_SAMPLE_DATA:
      return CV_EPARSE;
    case EXR_ERR_FEATURE_NOT_IMPLEMENTED:
      return CV_EUNSUPPORTED;
    case EXR_ERR_INVALID_ARGUMENT:
    case EXR_ERR_ARGUMENT_OUT_OF_RANGE:
    case EXR_ERR_NAME_TOO_LONG:
      return CV_EINVAL;
    default:
      return CV_EINTERNAL;
  }
}

/* Turns an OpenEXRCore result into the cv_error for `what`. */
static int exr_fail(cv_error *err, const exr_io *io, exr_result_t rc, const char *what) {
  return cv_error_set(err, cv_code_of(rc), io->path, 0, "EXR %s failed: %s%s%s%s", what,
                      exr_get_error_code_as_string(rc), io->message[0] ? " (" : "", io->message,
                      io->message[0] ? ")" : "");
}

/* Header attributes that describe the file's structure: set by the library
 * from the image, never taken from (or returned as) user attributes. */
static int is_structural(const char *name) {
  static const char *const names[] = {
      "channels",
      "compression",
      "dataWindow",
      "displayWindow",
      "lineOrder",
      "pixelAspectRatio",
      "screenWindowCenter",
      "screenWindowWidth",
      "tiles",
      "type",
      "name",
      "version",
      "chunkCount",
  };
  for (size_t i = 0; i < sizeof names / sizeof names[0]; i++)
    if (strcmp(name, names[i]) == 0) return 1;
  return 0;
}

/* ---- writing ---------------------------------------------------------- */

static int64_t write_to_fd(exr_const_context_t ctxt, void *ud, const void *buf, uint64_t size,
                           uint64_t offset, exr_stream_error_func_ptr_t error_cb) {
  exr_io *io = ud;
  const uint8_t *p = buf;
  uint64_t done = 0;
  while (done < size) {
    ssize_t n = pwrite(io->fd, p + done, (size_t)(size - done), (off_t)(offset + done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      error_cb(ctxt, EXR_ERR_WRITE_IO, "cannot write %s: %s", io->path,
               n < 0 ? strerror(errno) : "no progress");
      return -1;
    }
    done += (uint64_t)n;
  }
  return (int64_t)done;
}

static int check_image(const char *path, const cv_image *img, cv_error *err) {
  if (!img || img->width <= 0 || img->height <= 0 || img->width > CV_IMAGE_MAX_SIDE ||
      img->height > CV_IMAGE_MAX_SIDE)
    return cv_error_set(err, CV_EINVAL, path, 0, "EXR write: bad image size %dx%d",
                        img ? img->width : 0, img ? img->height : 0);
  if (img->num_channels <= 0 || img->num_channels > CV_IMAGE_MAX_CHANNELS)
    return cv_error_set(err, CV_EINVAL, path, 0, "EXR write: %d channels (need 1 to %d)",
                        img->num_channels, CV_IMAGE_MAX_CHANNELS);
  for (int i = 0; i < img->num_channels; i++) {
    const cv_image_channel *c = &img->channels[i];
    if (!c->name[0] || !memchr(c->name, 0, sizeof c->name) || !c->data)
      return cv_error_set(err, CV_EINVAL, path, 0, "EXR write: channel %d has no name or data", i);
    for (int j = 0; j < i; j++)
      if (strcmp(img->channels[j].name, c->name) == 0)
        return cv_error_set(err, CV_EINVAL, path, 0, "EXR write: channel %s appears twice",
                            c->name);
  }
  if (img->num_attributes < 0 ||
      img->num_attributes > (int)(sizeof img->attributes / sizeof img->attributes[0]))
    return cv_error_set(err, CV_EINVAL, path, 0, "EXR write: bad attribute count %d",
                        img->num_attributes);
  for (int i = 0; i < img->num_attributes; i++) {
    const cv_image_attribute *a = &img->attributes[i];
    if (!a->name[0] || !memchr(a->name, 0, sizeof a->name) || !memchr(a->value, 0, sizeof a->value))
      return cv_error_set(err, CV_EINVAL, path, 0, "EXR write: attribute %d is malformed", i);
    if (is_structural(a->name))
      return cv_error_set(err, CV_EINVAL, path, 0,
                          "EXR write: attribute %s is a reserved EXR header attribute", a->name);
  }
  return CV_OK;
}

/* Defines the header, then encodes and writes every chunk. */
static int write_part(exr_context_t ctxt, exr_io *io, const cv_image *img, cv_error *err) {
  /* Names over 31 bytes need the long-name flag (OpenEXR 1.7+ readers);
   * set it only then, so other files stay readable by the oldest tools. */
  int long_names = 0;
  for (int i = 0; i < img->num_channels; i++) long_names |= strlen(img->channels[i].name) > 31;
  for (int i = 0; i < img->num_attributes; i++) long_names |= strlen(img->attributes[i].name) > 31;
  exr_result_t rc = long_names ? exr_set_longname_support(ctxt, 1) : EXR_ERR_SUCCESS;
  if (rc != EXR_ERR_SUCCESS) return exr_fail(err, io, rc, "enable long names");
  int part = 0;
  rc = exr_add_part(ctxt, NULL, EXR_STORAGE_SCANLINE, &part);
  if (rc != EXR_ERR_SUCCESS) return exr_fail(err, io, rc, "add part");
  /* ZIP: lossless (variances and moments must round-trip bit-exactly), read
   * by every EXR tool, and its 16-line blocks compress noisy float data
   * better than ZIPS's single lines; PIZ is tuned for HALF and slower. */
  rc =
      exr_initialize_required_attr_simple(ctxt, part, img->width, img->height, EXR_COMPRESSION_ZIP);
  if (rc != EXR_ERR_SUCCESS) return exr_fail(err, io, rc, "set required attributes");
  rc = exr_set_compression(ctxt, part, EXR_COMPRESSION_ZIP);
  if (rc != EXR_ERR_SUCCESS) return exr_fail(err, io, rc, "set compression");
  exr_attr_box2i_t dw = {.min = {.x = 0, .y = 0},
                         .max = {.x = img->width - 1, .y = img->height - 1}};
  rc = exr_set_data_window(ctxt, part, &dw);
  if (rc != EXR_ERR_SUCCESS) return exr_fail(err, io, rc, "set data window");
  /* The library keeps the channel list sorted by name, as EXR requires. */
  for (int i = 0; i < img->num_channels; i++) {
    /* pLinear off, as the C++ library writes RGB and data channels. */
    rc = exr_add_channel(ctxt, part, img->channels[i].name, EXR_PIXEL_FLOAT,
                         EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1);
    if (rc != EXR_ERR_SUCCESS) {
      char what[96];
      snprintf(what, sizeof what, "add channel %s", img->channels[i].name);
      return exr_fail(err, io, rc, what);
    }
  }
  for (int i = 0; i < img->num_attributes; i++) {
    rc = exr_attr_set_string(ctxt, part, img->attributes[i].name, img->attributes[i].value);
    if (rc != EXR_ERR_SUCCESS) {
      char what[96];
      snprintf(what, sizeof what, "set attribute %s", img->attributes[i].name);
      return exr_fail(err, io, rc, what);
    }
  }
  rc = exr_write_header(ctxt);
  if (rc != EXR_ERR_SUCCESS) return exr_fail(err, io, rc, "write header");

  int32_t lines = 0;
  rc = exr_get_scanlines_per_chunk(ctxt, part, &lines);
  if (rc != EXR_ERR_SUCCESS) return exr_fail(err, io, rc, "query scanlines per chunk");
  if (lines <= 0)
    return cv_error_set(err, CV_EINTERNAL, io->path, 0, "EXR: %d lines per chunk", (int)lines);

  exr_encode_pipeline_t enc = EXR_ENCODE_PIPELINE_INITIALIZER;
  int started = 0, status = CV_OK;
  for (int y = 0; y < img->height && status == CV_OK; y += lines) {
    exr_chunk_info_t ci;
    rc = exr_write_scanline_chunk_info(ctxt, part, y, &ci);
    if (rc == EXR_ERR_SUCCESS) {
      rc = started ? exr_encoding_update(ctxt, part, &ci, &enc)
                   : exr_encoding_initialize(ctxt, part, &ci, &enc);
      started = started || rc == EXR_ERR_SUCCESS;
    }
    if (rc != EXR_ERR_SUCCESS) {
      status = exr_fail(err, io, rc, "prepare chunk");
      break;
    }
    for (int c = 0; c < enc.channel_count; c++) {
      exr_coding_channel_info_t *ch = &enc.channels[c];
      const float *plane = cv_image_channel_data(img, ch->channel_name);
      if (!plane) {
        status = cv_error_set(err, CV_EINTERNAL, io->path, 0,
                              "EXR write: the library lists channel %s, not in the image",
                              ch->channel_name);
        break;
      }
      ch->user_bytes_per_element = 4;
      ch->user_data_type = EXR_PIXEL_FLOAT;
      ch->user_pixel_stride = 4;
      ch->user_line_stride = 4 * img->width;
      ch->encode_from_ptr = (const uint8_t *)(plane + (size_t)y * (size_t)img->width);
    }
    if (status != CV_OK) break;
    if (y == 0) {
      rc = exr_encoding_choose_default_routines(ctxt, part, &enc);
      if (rc != EXR_ERR_SUCCESS) {
        status = exr_fail(err, io, rc, "choose encoder");
        break;
      }
    }
    rc = exr_encoding_run(ctxt, part, &enc);
    if (rc != EXR_ERR_SUCCESS) {
      char what[64];
      snprintf(what, sizeof what, "encode lines %d-%d", y, y + ci.height - 1);
      status = exr_fail(err, io, rc, what);
    }
  }
  if (started) exr_encoding_destroy(ctxt, &enc);
  return status;
}

/* Makes a rename durable: fsyncs the directory holding `path` (modified in
 * place). Best effort: the file itself is already complete and synced. */
static void sync_directory(char *path) {
  char *slash = strrchr(path, '/');
  const char *dir = ".";
  if (slash == path) {
    dir = "/";
  } else if (slash) {
    *slash = '\0';
    dir = path;
  }
  int fd = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) {
    (void)fsync(fd);
    close(fd);
  }
}

int cv_exr_write(const char *path, const cv_image *img, cv_error *err) {
  if (!path || !path[0]) return cv_error_set(err, CV_EINVAL, NULL, 0, "EXR write: no path");
  int status = check_image(path, img, err);
  if (status != CV_OK) return status;

  /* The temporary file lives in the target's directory, so the rename is
   * atomic; mkstemp makes its name unique even between threads. */
  size_t len = strlen(path);
  char *tmp = malloc(len + 16);
  if (!tmp) return cv_error_set(err, CV_ENOMEM, path, 0, "EXR write: out of memory");
  memcpy(tmp, path, len);
  memcpy(tmp + len, ".tmp.XXXXXX", 12);
  exr_io io = {.path = path, .fd = mkstemp(tmp)};
  if (io.fd < 0) {
    status = cv_error_set(err, CV_EIO, path, 0, "EXR write: cannot create a temporary file: %s",
                          strerror(errno));
    free(tmp);
    return status;
  }
  (void)fchmod(io.fd, 0644); /* mkstemp's 0600 is too strict for an output */

  exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
  init.error_handler_fn = on_exr_error;
  init.user_data = &io;
  init.write_fn = write_to_fd;
  exr_context_t ctxt = NULL;
  exr_result_t rc = exr_start_write(&ctxt, path, EXR_WRITE_FILE_DIRECTLY, &init);
  if (rc != EXR_ERR_SUCCESS) {
    status = exr_fail(err, &io, rc, "start write");
  } else {
    status = write_part(ctxt, &io, img, err);
    /* exr_finish writes the chunk offset table: the file is not complete
     * before it returns. */
    rc = exr_finish(&ctxt);
    if (status == CV_OK && rc != EXR_ERR_SUCCESS) status = exr_fail(err, &io, rc, "finish");
  }
  if (status == CV_OK && fsync(io.fd) != 0)
    status = cv_error_set(err, CV_EIO, path, 0, "EXR write: fsync failed: %s", strerror(errno));
  if (close(io.fd) != 0 && status == CV_OK)
    status = cv_error_set(err, CV_EIO, path, 0, "EXR write: close failed: %s", strerror(errno));
  if (status == CV_OK && rename(tmp, path) != 0)
    status = cv_error_set(err, CV_EIO, path, 0, "EXR write: cannot rename %s into place: %s", tmp,
                          strerror(errno));
  if (status != CV_OK) unlink(tmp);
  if (status == CV_OK) sync_directory(tmp);
  free(tmp);
  return status;
}

/* ---- reading ---------------------------------------------------------- */

/* Decodes one chunk into the planes at (col, row) of the data window. */
static int decode_chunk(exr_const_context_t ctxt, exr_io *io, exr_decode_pipeline_t *dec,
                        int *started, const exr_chunk_info_t *ci, int col, int row, cv_image *img,
                        cv_error *err) {
  if (col < 0 || row < 0 || ci->width <= 0 || ci->height <= 0 ||
      (int64_t)col + ci->width > img->width || (int64_t)row + ci->height > img->height)
    return cv_error_set(err, CV_EPARSE, io->path, 0,
                        "EXR chunk %d (%dx%d at %d,%d) lies outside the %dx%d data window",
                        (int)ci->idx, (int)ci->width, (int)ci->height, col, row, img->width,
                        img->height);
  exr_result_t rc =
      *started ? exr_decoding_update(ctxt, 0, ci, dec) : exr_decoding_initialize(ctxt, 0, ci, dec);
  if (rc != EXR_ERR_SUCCESS) return exr_fail(err, io, rc, "prepare decoding");
  int first = !*started;
  *started = 1;
  for (int c = 0; c < dec->channel_count; c++) {
    exr_coding_channel_info_t *ch = &dec->channels[c];
    float *plane = cv_image_channel_data(img, ch->channel_name);
    if (!plane || ch->width != ci->width || ch->height != ci->height)
      return cv_error_set(err, CV_EPARSE, io->path, 0,
                          "EXR chunk %d: channel %s does not match the header", (int)ci->idx,
                          ch->channel_name ? ch->channel_name : "?");
    ch->user_bytes_per_element = 4;
    ch->user_data_type = EXR_PIXEL_FLOAT;
    ch->user_pixel_stride = 4;
    ch->user_line_stride = 4 * img->width;
    ch->decode_to_ptr = (uint8_t *)(plane + (size_t)row * (size_t)img->width + (size_t)col);
  }
  if (first) {
    rc = exr_decoding_choose_default_routines(ctxt, 0, dec);
    if (rc != EXR_ERR_SUCCESS) return exr_fail(err, io, rc, "choose decoder");
  }
  rc = exr_decoding_run(ctxt, 0, dec);
  if (rc != EXR_ERR_SUCCESS) {
    char what[96];
    snprintf(what, sizeof what, "decode of chunk %d (%dx%d at %d,%d)", (int)ci->idx, (int)ci->width,
             (int)ci->height, col, row);
    return exr_fail(err, io, rc, what);
  }
  return CV_OK;
}

static int read_pixels(exr_const_context_t ctxt, exr_io *io, exr_storage_t storage,
                       const exr_attr_box2i_t *dw, cv_image *img, cv_error *err) {
  exr_decode_pipeline_t dec = EXR_DECODE_PIPELINE_INITIALIZER;
  int started = 0, status = CV_OK;
  exr_result_t rc;
  if (storage == EXR_STORAGE_SCANLINE) {
    int32_t lines = 0;
    rc = exr_get_scanlines_per_chunk(ctxt, 0, &lines);
    if (rc != EXR_ERR_SUCCESS) return exr_fail(err, io, rc, "query scanlines per chunk");
    if (lines <= 0) return cv_error_set(err, CV_EPARSE, io->path, 0, "EXR: bad chunk height");
    for (int64_t y = dw->min.y; y <= dw->max.y && status == CV_OK; y += lines) {
      exr_chunk_info_t ci;
      rc = exr_read_scanline_chunk_info(ctxt, 0, (int)y, &ci);
      if (rc != EXR_ERR_SUCCESS) {
        char what[64];
        snprintf(what, sizeof what, "read of the chunk at line %lld", (long long)y);
        status = exr_fail(err, io, rc, what);
        break;
      }
      status = decode_chunk(ctxt, io, &dec, &started, &ci, (int)((int64_t)ci.start_x - dw->min.x),
                            (int)((int64_t)ci.start_y - dw->min.y), img, err);
    }
  } else {
    int32_t tw = 0, th = 0, lw = 0, lh = 0;
    rc = exr_get_tile_sizes(ctxt, 0, 0, 0, &tw, &th);
    if (rc == EXR_ERR_SUCCESS) rc = exr_get_level_sizes(ctxt, 0, 0, 0, &lw, &lh);
    if (rc != EXR_ERR_SUCCESS) return exr_fail(err, io, rc, "query tile sizes");
    if (tw <= 0 || th <= 0 || lw != img->width || lh != img->height)
      return cv_error_set(err, CV_EPARSE, io->path, 0,
                          "EXR: tiles %dx%d, level 0 %dx%d, data window %dx%d disagree", (int)tw,
                          (int)th, (int)lw, (int)lh, img->width, img->height);
    int ntx = (int)(((int64_t)lw + tw - 1) / tw), nty = (int)(((int64_t)lh + th - 1) / th);
    for (int ty = 0; ty < nty && status == CV_OK; ty++) {
      for (int tx = 0; tx < ntx && status == CV_OK; tx++) {
        exr_chunk_info_t ci;
        rc = exr_read_tile_chunk_info(ctxt, 0, tx, ty, 0, 0, &ci);
        if (rc != EXR_ERR_SUCCESS) {
          char what[64];
          snprintf(what, sizeof what, "read of tile (%d, %d)", tx, ty);
          status = exr_fail(err, io, rc, what);
          break;
        }
        status = decode_chunk(ctxt, io, &dec, &started, &ci, (int)((int64_t)tx * tw),
                              (int)((int64_t)ty * th), img, err);
      }
    }
  }
  if (started) exr_decoding_destroy(ctxt, &dec);
  return status;
}

/* Copies the file's string attributes (but the structural "type" and
 * "name", which OpenEXRCore writes itself); others have no place in cv_image.
 * Names or values too long for it are skipped rather than truncated. */
static void read_attributes(exr_const_context_t ctxt, cv_image *img) {
  int32_t count = 0;
  if (exr_get_attribute_count(ctxt, 0, &count) != EXR_ERR_SUCCESS) return;
  for (int32_t i = 0; i < count; i++) {
    const exr_attribute_t *a = NULL;
    if (exr_get_attribute_by_index(ctxt, 0, EXR_ATTR_LIST_FILE_ORDER, i, &a) != EXR_ERR_SUCCESS ||
        !a || a->type != EXR_ATTR_STRING || !a->string || !a->name || is_structural(a->name))
      continue;
    int32_t n = a->string->length;
    if (n < 0 || (size_t)n >= sizeof img->attributes[0].value || a->name_length == 0 ||
        a->name_length >= sizeof img->attributes[0].name)
      continue;
    char value[sizeof img->attributes[0].value];
    if (n > 0 && a->string->str) memcpy(value, a->string->str, (size_t)n);
    value[n] = '\0';
    if (cv_image_set_attribute(img, a->name, value) == CV_ELIMIT) return;
  }
}

/* Header checks and plane allocation; everything sized by the file. */
static int read_header(exr_const_context_t ctxt, exr_io *io, exr_storage_t *storage,
                       exr_attr_box2i_t *dw, cv_image *img, cv_error *err) {
  int parts = 0;
  exr_result_t rc = exr_get_count(ctxt, &parts);
  if (rc != EXR_ERR_SUCCESS) return exr_fail(err, io, rc, "part count");
  if (parts != 1)
    return cv_error_set(err, CV_EUNSUPPORTED, io->path, 0,
                        "EXR has %d parts; only single-part files are read", parts);
  rc = exr_get_storage(ctxt, 0, storage);
  if (rc != EXR_ERR_SUCCESS) return exr_fail(err, io, rc, "storage type");
  if (*storage != EXR_STORAGE_SCANLINE && *storage != EXR_STORAGE_TILED)
    return cv_error_set(err, CV_EUNSUPPORTED, io->path, 0,
                        "deep EXR data is not supported (only scanline and tiled images)");
  rc = exr_get_data_window(ctxt, 0, dw);
  if (rc != EXR_ERR_SUCCESS) return exr_fail(err, io, rc, "data window");
  int64_t w = (int64_t)dw->max.x - dw->min.x + 1, h = (int64_t)dw->max.y - dw->min.y + 1;
  if (w <= 0 || h <= 0)
    return cv_error_set(err, CV_EPARSE, io->path, 0, "EXR data window (%d,%d)-(%d,%d) is empty",
                        (int)dw->min.x, (int)dw->min.y, (int)dw->max.x, (int)dw->max.y);
  if (w > CV_IMAGE_MAX_SIDE || h > CV_IMAGE_MAX_SIDE)
    return cv_error_set(err, CV_ELIMIT, io->path, 0,
                        "EXR image is %lldx%lld; the limit is %d on a side", (long long)w,
                        (long long)h, CV_IMAGE_MAX_SIDE);
  const exr_attr_chlist_t *chl = NULL;
  rc = exr_get_channels(ctxt, 0, &chl);
  if (rc != EXR_ERR_SUCCESS) return exr_fail(err, io, rc, "channel list");
  if (!chl || chl->num_channels <= 0)
    return cv_error_set(err, CV_EPARSE, io->path, 0, "EXR has no channels");
  if (chl->num_channels > CV_IMAGE_MAX_CHANNELS)
    return cv_error_set(err, CV_ELIMIT, io->path, 0, "EXR has %d channels; the limit is %d",
                        chl->num_channels, CV_IMAGE_MAX_CHANNELS);
  uint64_t samples = (uint64_t)w * (uint64_t)h * (uint64_t)chl->num_channels;
  struct stat st;
  uint64_t file_bytes = stat(io->path, &st) == 0 && st.st_size > 0 ? (uint64_t)st.st_size : 0;
  if (samples > EXR_MAX_SAMPLES ||
      samples * 4 > file_bytes * EXR_MAX_EXPANSION + EXR_EXPANSION_SLACK)
    return cv_error_set(err, CV_ELIMIT, io->path, 0,
                        "EXR declares %lldx%lld pixels x %d channels, too much for a %llu-byte "
                        "file or over the %llu-sample limit",
                        (long long)w, (long long)h, chl->num_channels,
                        (unsigned long long)file_bytes, (unsigned long long)EXR_MAX_SAMPLES);

  if (cv_image_init(img, (int)w, (int)h) != CV_OK)
    return cv_error_set(err, CV_EINTERNAL, io->path, 0, "EXR read: bad size %lldx%lld",
                        (long long)w, (long long)h);
  for (int i = 0; i < chl->num_channels; i++) {
    const exr_attr_chlist_entry_t *e = &chl->entries[i];
    char name[sizeof img->channels[0].name];
    if (e->name.length <= 0 || (size_t)e->name.length >= sizeof name || !e->name.str)
      return cv_error_set(err, CV_ELIMIT, io->path, 0,
                          "EXR channel %d has a name of %d bytes (1 to %zu allowed)", i,
                          (int)e->name.length, sizeof name - 1);
    memcpy(name, e->name.str, (size_t)e->name.length);
    name[e->name.length] = '\0';
    if (e->pixel_type != EXR_PIXEL_UINT && e->pixel_type != EXR_PIXEL_HALF &&
        e->pixel_type != EXR_PIXEL_FLOAT)
      return cv_error_set(err, CV_EPARSE, io->path, 0, "EXR channel %s has pixel type %d", name,
                          (int)e->pixel_type);
    if (e->x_sampling != 1 || e->y_sampling != 1)
      return cv_error_set(err, CV_EUNSUPPORTED, io->path, 0,
                          "EXR channel %s is subsampled (%d x %d); not supported", name,
                          (int)e->x_sampling, (int)e->y_sampling);
    if (cv_image_channel_data(img, name))
      return cv_error_set(err, CV_EPARSE, io->path, 0, "EXR channel %s appears twice", name);
    if (!cv_image_add_channel(img, name))
      return cv_error_set(err, CV_ENOMEM, io->path, 0,
                          "EXR read: no memory for channel %s (%lldx%lld)", name, (long long)w,
                          (long long)h);
  }
  return CV_OK;
}

int cv_exr_read(const char *path, cv_image *img, cv_error *err) {
  if (!img) return cv_error_set(err, CV_EINVAL, path, 0, "EXR read: no image");
  memset(img, 0, sizeof *img);
  if (!path || !path[0]) return cv_error_set(err, CV_EINVAL, NULL, 0, "EXR read: no path");
  exr_io io = {.path = path, .fd = -1};
  exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
  init.error_handler_fn = on_exr_error;
  init.user_data = &io;
  init.max_image_width = CV_IMAGE_MAX_SIDE;
  init.max_image_height = CV_IMAGE_MAX_SIDE;
  exr_context_t ctxt = NULL;
  exr_result_t rc = exr_start_read(&ctxt, path, &init);
  if (rc != EXR_ERR_SUCCESS) {
    int status = exr_fail(err, &io, rc, "open");
    exr_finish(&ctxt);
    return status;
  }
  exr_storage_t storage = EXR_STORAGE_SCANLINE;
  exr_attr_box2i_t dw;
  int status = read_header(ctxt, &io, &storage, &dw, img, err);
  if (status == CV_OK) {
    /* A cv_image's size comes from the data window; planes are allocated
     * by read_header only after the window passed the limits. */
    status = read_pixels(ctxt, &io, storage, &dw, img, err);
  }
  if (status == CV_OK) read_attributes(ctxt, img);
  exr_finish(&ctxt);
  if (status != CV_OK) cv_image_free(img);
  return status;
}
