/* wire_frame.c: frames of the wire protocol (cv_wire.h): the header, its
 * limits, the CRC-32C, and the incremental reader. */
#include "cv_wire.h"
#include "cv_crc32c.h"
#include "wire_bytes.h"

#include <stdlib.h>
#include <string.h>

/* Payload limits per type, the first check on every frame: a header that
 * announces more is refused before a byte of payload is allocated. */
static const struct {
  const char *name;
  uint32_t limit;
} types[CV_MSG_TYPE_MAX + 1] = {
    [CV_MSG_HELLO] = {"HELLO", 2 + CV_WIRE_NONCE_BYTES + 2 + CV_WIRE_NAME_MAX},
    [CV_MSG_CHALLENGE] = {"CHALLENGE", CV_WIRE_NONCE_BYTES},
    [CV_MSG_AUTH] = {"AUTH", CV_WIRE_MAC_BYTES},
    [CV_MSG_WELCOME] = {"WELCOME", 8 + 4 + 4 + CV_WIRE_MAC_BYTES},
    [CV_MSG_REFUSED] = {"REFUSED", 2 + CV_WIRE_TEXT_MAX},
    [CV_MSG_UNIT_REQUEST] = {"UNIT_REQUEST", 2},
    [CV_MSG_UNIT_ASSIGN] = {"UNIT_ASSIGN", 8 + 8 + CV_WIRE_HASH_BYTES + 8 + 2 + CV_WIRE_ENTRY_MAX +
                                               2 + CV_WIRE_OPTIONS_MAX + 4 * 8 + 8 + 2 + 2 + 1},
    [CV_MSG_UNIT_RESULT] = {"UNIT_RESULT",
                            8 + 6 * 4 + 4 + CV_WIRE_MAX_TILE_PIXELS *CV_WIRE_PIXEL_BYTES},
    [CV_MSG_UNIT_CANCEL] = {"UNIT_CANCEL", 8},
    [CV_MSG_HEARTBEAT] = {"HEARTBEAT", 4 + 8 * CV_WIRE_MAX_HEARTBEAT_UNITS},
    [CV_MSG_SCENE_REQUEST] = {"SCENE_REQUEST", CV_WIRE_HASH_BYTES},
    [CV_MSG_SCENE_CHUNK] = {"SCENE_CHUNK", CV_WIRE_HASH_BYTES + 8 + 8 + 4 + CV_WIRE_MAX_CHUNK},
    [CV_MSG_ERROR] = {"ERROR", 4 + 2 + CV_WIRE_TEXT_MAX},
    [CV_MSG_BYE] = {"BYE", 0},
    [CV_MSG_UNIT_FAILED] = {"UNIT_FAILED", 8 + 4 + 2 + CV_WIRE_TEXT_MAX},
};

const char *cv_wire_type_name(uint32_t type) {
  return type >= 1 && type <= CV_MSG_TYPE_MAX ? types[type].name : "?";
}

uint32_t cv_wire_payload_limit(uint32_t type) {
  return type >= 1 && type <= CV_MSG_TYPE_MAX ? types[type].limit : 0;
}

void cv_wire_buf_free(cv_wire_buf *b) {
  if (!b) return;
  free(b->data);
  b->data = NULL;
  b->len = b->cap = 0;
}

int cv__wire_buf_reserve(cv_wire_buf *b, size_t n) {
  if (n <= b->cap - b->len) return CV_OK;
  size_t want = b->len + n, cap = b->cap ? b->cap : 256;
  while (cap < want) cap *= 2;
  unsigned char *d = realloc(b->data, cap);
  if (!d) return CV_ENOMEM;
  b->data = d;
  b->cap = cap;
  return CV_OK;
}

int cv_wire_header_decode(const unsigned char bytes[CV_WIRE_HEADER_BYTES], cv_wire_header *out,
                          cv_error *err) {
  if (memcmp(bytes, CV_WIRE_MAGIC, 4) != 0)
    return cv_error_set(err, CV_EPARSE, "frame", 0,
                        "not a converge frame: magic %02x %02x %02x %02x, expected \"%s\"",
                        bytes[0], bytes[1], bytes[2], bytes[3], CV_WIRE_MAGIC);
  cv__wr r = {bytes, CV_WIRE_HEADER_BYTES, 4, NULL};
  out->version = (uint32_t)cv__wr_uint(&r, 2, "version");
  out->type = (uint32_t)cv__wr_uint(&r, 2, "type");
  out->length = (uint32_t)cv__wr_uint(&r, 4, "length");
  out->crc = (uint32_t)cv__wr_uint(&r, 4, "crc");
  if (out->version != CV_WIRE_VERSION)
    return cv_error_set(err, CV_EUNSUPPORTED, "frame", 0,
                        "protocol version %u, this build speaks version %d", out->version,
                        CV_WIRE_VERSION);
  uint32_t limit = cv_wire_payload_limit(out->type);
  if (!limit && out->type != CV_MSG_BYE)
    return cv_error_set(err, CV_EPARSE, "frame", 0, "unknown message type %u", out->type);
  if (out->length > limit)
    return cv_error_set(err, CV_ELIMIT, "frame", 0,
                        "%s frame of %u payload bytes, over its limit of %u",
                        cv_wire_type_name(out->type), out->length, limit);
  return CV_OK;
}

int cv_wire_reader_push(cv_wire_reader *r, const unsigned char *data, size_t len, size_t *used,
                        cv_error *err) {
  size_t at = 0;
  *used = 0;
  if (r->ready) return 1;
  if (r->head_len < CV_WIRE_HEADER_BYTES) {
    size_t n = CV_WIRE_HEADER_BYTES - r->head_len;
    if (n > len) n = len;
    memcpy(r->head + r->head_len, data, n);
    r->head_len += n;
    at += n;
    *used = at;
    if (r->head_len < CV_WIRE_HEADER_BYTES) return 0;
    int rc = cv_wire_header_decode(r->head, &r->header, err);
    if (rc) return rc;
    free(r->payload);
    /* One spare byte so an empty payload still has an address. */
    r->payload = malloc((size_t)r->header.length + 1);
    if (!r->payload) return cv_error_set(err, CV_ENOMEM, "frame", 0, "no memory for a frame");
    r->payload_len = 0;
  }
  size_t n = r->header.length - r->payload_len;
  if (n > len - at) n = len - at;
  if (n) memcpy(r->payload + r->payload_len, data + at, n);
  r->payload_len += n;
  at += n;
  *used = at;
  if (r->payload_len < r->header.length) return 0;
  uint32_t crc = cv_crc32c(0, r->head, 12);
  crc = cv_crc32c(crc, r->payload, r->payload_len);
  if (crc != r->header.crc)
    return cv_error_set(err, CV_EPARSE, "frame", 0,
                        "%s frame checksum %08x, the bytes give %08x (corrupt or truncated)",
                        cv_wire_type_name(r->header.type), r->header.crc, crc);
  r->ready = 1;
  return 1;
}

void cv_wire_reader_next(cv_wire_reader *r) {
  r->ready = 0;
  r->head_len = 0;
  r->payload_len = 0;
}

void cv_wire_reader_free(cv_wire_reader *r) {
  if (!r) return;
  free(r->payload);
  memset(r, 0, sizeof *r);
}
