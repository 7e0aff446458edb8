/* wire_messages.c: the payload of every message type (PROTOCOL.md), one
 * field list each, encoded and decoded by the same pair of functions per
 * type so the two sides cannot drift apart. */
#include "cv_wire.h"
#include "cv_crc32c.h"
#include "wire_bytes.h"

#include <math.h>
#include <string.h>

/* ---- strings: u16 length, bytes, no NUL, within a limit ---- */

static int text_ok(const char *s, size_t max, size_t *len) {
  size_t n = strnlen(s, max + 1);
  *len = n;
  return n <= max;
}

static void put_text(cv_wire_buf *b, const char *s, size_t n) {
  cv__ww_uint(b, n, 2);
  cv__ww_bytes(b, s, n);
}

/* Reads a string into out (max bytes + NUL); refuses one over max or with
 * a NUL inside. Returns 0 or a CV_E code with err. */
static int get_text(cv__wr *r, char *out, size_t max, const char *msg, const char *field,
                    cv_error *err) {
  size_t n = (size_t)cv__wr_uint(r, 2, field);
  out[0] = '\0';
  if (r->failed) return CV_OK; /* reported at the end */
  if (n > max)
    return cv_error_set(err, CV_ELIMIT, msg, 0, "%s of %zu bytes, over its limit of %zu", field, n,
                        max);
  cv__wr_bytes(r, out, n, field);
  out[r->failed ? 0 : n] = '\0';
  if (!r->failed && memchr(out, '\0', n))
    return cv_error_set(err, CV_EPARSE, msg, 0, "%s holds a NUL byte", field);
  return CV_OK;
}

/* ---- field checks shared by encoder and decoder ---- */

static int check_tile(uint32_t x0, uint32_t y0, uint32_t w, uint32_t h, uint32_t width,
                      uint32_t height, const char *msg, cv_error *err) {
  if (!w || !h || (uint64_t)w * h > CV_WIRE_MAX_TILE_PIXELS)
    return cv_error_set(err, CV_ELIMIT, msg, 0, "tile %ux%u: must be 1 to %u pixels", w, h,
                        CV_WIRE_MAX_TILE_PIXELS);
  if (width && ((uint64_t)x0 + w > width || (uint64_t)y0 + h > height))
    return cv_error_set(err, CV_EINVAL, msg, 0, "tile (%u, %u) %ux%u lies outside the %ux%u image",
                        x0, y0, w, h, width, height);
  return CV_OK;
}

static int check_samples(uint32_t begin, uint32_t end, const char *msg, cv_error *err) {
  if (!(begin < end) || end > CV_WIRE_MAX_SPP)
    return cv_error_set(err, CV_EINVAL, msg, 0,
                        "sample range [%u, %u): must be non-empty and end by %u", begin, end,
                        CV_WIRE_MAX_SPP);
  return CV_OK;
}

static int check_assign(const cv_msg_unit_assign *a, cv_error *err) {
  const char *m = "UNIT_ASSIGN";
  if (!a->width || !a->height || a->width > CV_WIRE_MAX_IMAGE_SIDE ||
      a->height > CV_WIRE_MAX_IMAGE_SIDE)
    return cv_error_set(err, CV_ELIMIT, m, 0, "image %ux%u: each side must be 1 to %d", a->width,
                        a->height, CV_WIRE_MAX_IMAGE_SIDE);
  int rc = check_tile(a->x0, a->y0, a->tile_w, a->tile_h, a->width, a->height, m, err);
  if (!rc) rc = check_samples(a->spp_begin, a->spp_end, m, err);
  if (rc) return rc;
  if (!a->scene_bytes || a->scene_bytes > CV_WIRE_MAX_SCENE)
    return cv_error_set(err, CV_ELIMIT, m, 0, "scene of %llu bytes: must be 1 to %llu",
                        (unsigned long long)a->scene_bytes, (unsigned long long)CV_WIRE_MAX_SCENE);
  if (!a->max_depth || a->max_depth > 1024 || a->rr_start_depth > 1024)
    return cv_error_set(err, CV_EINVAL, m, 0, "max depth %u / roulette start %u: must be 1 to 1024",
                        a->max_depth, a->rr_start_depth);
  if (!a->scene_entry[0]) return cv_error_set(err, CV_EINVAL, m, 0, "empty scene entry path");
  return CV_OK;
}

static int check_result(const cv_msg_unit_result *u, cv_error *err) {
  int rc = check_tile(u->x0, u->y0, u->tile_w, u->tile_h, 0, 0, "UNIT_RESULT", err);
  if (!rc) rc = check_samples(u->spp_begin, u->spp_end, "UNIT_RESULT", err);
  if (!rc && !(isfinite(u->seconds) && u->seconds >= 0.0f))
    rc = cv_error_set(err, CV_EINVAL, "UNIT_RESULT", 0, "render seconds %g", (double)u->seconds);
  return rc;
}

static int check_chunk(const cv_msg_scene_chunk *c, cv_error *err) {
  if (!c->total || c->total > CV_WIRE_MAX_SCENE || c->length > CV_WIRE_MAX_CHUNK ||
      c->offset > c->total || c->length > c->total - c->offset)
    return cv_error_set(err, CV_ELIMIT, "SCENE_CHUNK", 0,
                        "chunk [%llu, +%u) of a %llu-byte scene: outside it or over the limits "
                        "(%u bytes a chunk, %llu a scene)",
                        (unsigned long long)c->offset, c->length, (unsigned long long)c->total,
                        CV_WIRE_MAX_CHUNK, (unsigned long long)CV_WIRE_MAX_SCENE);
  return CV_OK;
}

/* A failure with code 0 (CV_OK) or above would say nothing. */
static int check_unit_failed(const cv_msg_unit_failed *f, cv_error *err) {
  if (f->code >= 0)
    return cv_error_set(err, CV_EINVAL, "UNIT_FAILED", 0,
                        "unit %llu: code %d, a failure needs a negative CV_E* code",
                        (unsigned long long)f->unit_id, (int)f->code);
  return CV_OK;
}

/* ---- encode ---- */

static int encode_body(const cv_wire_msg *m, cv_wire_buf *b, cv_error *err) {
  size_t n1, n2;
  switch (m->type) {
    case CV_MSG_HELLO:
      if (!text_ok(m->u.hello.name, CV_WIRE_NAME_MAX, &n1))
        return cv_error_set(err, CV_ELIMIT, "HELLO", 0, "worker name over %d bytes",
                            CV_WIRE_NAME_MAX);
      cv__ww_uint(b, m->u.hello.cores, 2);
      cv__ww_bytes(b, m->u.hello.client_nonce, CV_WIRE_NONCE_BYTES);
      put_text(b, m->u.hello.name, n1);
      return CV_OK;
    case CV_MSG_CHALLENGE:
      cv__ww_bytes(b, m->u.challenge_nonce, CV_WIRE_NONCE_BYTES);
      return CV_OK;
    case CV_MSG_AUTH:
      cv__ww_bytes(b, m->u.auth_mac, CV_WIRE_MAC_BYTES);
      return CV_OK;
    case CV_MSG_WELCOME:
      cv__ww_uint(b, m->u.welcome.worker_id, 8);
      cv__ww_uint(b, m->u.welcome.heartbeat_ms, 4);
      cv__ww_uint(b, m->u.welcome.lease_ms, 4);
      cv__ww_bytes(b, m->u.welcome.mac, CV_WIRE_MAC_BYTES);
      return CV_OK;
    case CV_MSG_REFUSED:
      if (!text_ok(m->u.refused_reason, CV_WIRE_TEXT_MAX, &n1))
        return cv_error_set(err, CV_ELIMIT, "REFUSED", 0, "reason over %d bytes", CV_WIRE_TEXT_MAX);
      put_text(b, m->u.refused_reason, n1);
      return CV_OK;
    case CV_MSG_UNIT_REQUEST:
      cv__ww_uint(b, m->u.request_slots, 2);
      return CV_OK;
    case CV_MSG_UNIT_ASSIGN: {
      const cv_msg_unit_assign *a = &m->u.assign;
      if (!text_ok(a->scene_entry, CV_WIRE_ENTRY_MAX, &n1) ||
          !text_ok(a->scene_options, CV_WIRE_OPTIONS_MAX, &n2))
        return cv_error_set(err, CV_ELIMIT, "UNIT_ASSIGN", 0,
                            "scene entry over %d or options over %d bytes", CV_WIRE_ENTRY_MAX,
                            CV_WIRE_OPTIONS_MAX);
      int rc = check_assign(a, err);
      if (rc) return rc;
      cv__ww_uint(b, a->unit_id, 8);
      cv__ww_uint(b, a->job_id, 8);
      cv__ww_bytes(b, a->scene_hash, CV_WIRE_HASH_BYTES);
      cv__ww_uint(b, a->scene_bytes, 8);
      put_text(b, a->scene_entry, n1);
      put_text(b, a->scene_options, n2);
      const uint32_t u32[] = {a->width,  a->height, a->x0,        a->y0,
                              a->tile_w, a->tile_h, a->spp_begin, a->spp_end};
      for (size_t i = 0; i < sizeof u32 / sizeof u32[0]; i++) cv__ww_uint(b, u32[i], 4);
      cv__ww_uint(b, a->seed, 8);
      cv__ww_uint(b, a->max_depth, 2);
      cv__ww_uint(b, a->rr_start_depth, 2);
      cv__ww_uint(b, a->strategy, 1);
      return CV_OK;
    }
    case CV_MSG_UNIT_RESULT: {
      const cv_msg_unit_result *u = &m->u.result;
      int rc = check_result(u, err);
      if (rc) return rc;
      if (!u->pixels) return cv_error_set(err, CV_EINVAL, "UNIT_RESULT", 0, "no pixels");
      cv__ww_uint(b, u->unit_id, 8);
      const uint32_t u32[] = {u->x0, u->y0, u->tile_w, u->tile_h, u->spp_begin, u->spp_end};
      for (size_t i = 0; i < sizeof u32 / sizeof u32[0]; i++) cv__ww_uint(b, u32[i], 4);
      cv__ww_f32(b, u->seconds);
      cv__ww_bytes(b, u->pixels, (size_t)u->tile_w * u->tile_h * CV_WIRE_PIXEL_BYTES);
      return CV_OK;
    }
    case CV_MSG_UNIT_CANCEL:
      cv__ww_uint(b, m->u.cancel_unit_id, 8);
      return CV_OK;
    case CV_MSG_HEARTBEAT:
      if (m->u.heartbeat.count > CV_WIRE_MAX_HEARTBEAT_UNITS)
        return cv_error_set(err, CV_ELIMIT, "HEARTBEAT", 0, "%u units, over the limit of %d",
                            m->u.heartbeat.count, CV_WIRE_MAX_HEARTBEAT_UNITS);
      cv__ww_uint(b, m->u.heartbeat.count, 4);
      for (uint32_t i = 0; i < m->u.heartbeat.count; i++)
        cv__ww_uint(b, m->u.heartbeat.unit_ids[i], 8);
      return CV_OK;
    case CV_MSG_SCENE_REQUEST:
      cv__ww_bytes(b, m->u.scene_request_hash, CV_WIRE_HASH_BYTES);
      return CV_OK;
    case CV_MSG_SCENE_CHUNK: {
      const cv_msg_scene_chunk *c = &m->u.chunk;
      int rc = check_chunk(c, err);
      if (rc) return rc;
      if (c->length && !c->data) return cv_error_set(err, CV_EINVAL, "SCENE_CHUNK", 0, "no data");
      cv__ww_bytes(b, c->hash, CV_WIRE_HASH_BYTES);
      cv__ww_uint(b, c->total, 8);
      cv__ww_uint(b, c->offset, 8);
      cv__ww_uint(b, c->length, 4);
      cv__ww_bytes(b, c->data, c->length);
      return CV_OK;
    }
    case CV_MSG_ERROR:
      if (!text_ok(m->u.error.message, CV_WIRE_TEXT_MAX, &n1))
        return cv_error_set(err, CV_ELIMIT, "ERROR", 0, "message over %d bytes", CV_WIRE_TEXT_MAX);
      cv__ww_uint(b, (uint32_t)m->u.error.code, 4);
      put_text(b, m->u.error.message, n1);
      return CV_OK;
    case CV_MSG_BYE:
      return CV_OK;
    case CV_MSG_UNIT_FAILED: {
      const cv_msg_unit_failed *f = &m->u.unit_failed;
      if (!text_ok(f->message, CV_WIRE_TEXT_MAX, &n1))
        return cv_error_set(err, CV_ELIMIT, "UNIT_FAILED", 0, "message over %d bytes",
                            CV_WIRE_TEXT_MAX);
      int rc = check_unit_failed(f, err);
      if (rc) return rc;
      cv__ww_uint(b, f->unit_id, 8);
      cv__ww_uint(b, (uint32_t)f->code, 4);
      put_text(b, f->message, n1);
      return CV_OK;
    }
  }
  return cv_error_set(err, CV_EINVAL, "frame", 0, "unknown message type %u", m->type);
}

void cv_wire_text_copy(char dst[CV_WIRE_TEXT_MAX + 1], const char *text) {
  size_t n = strlen(text);
  if (n > CV_WIRE_TEXT_MAX) {
    n = CV_WIRE_TEXT_MAX;
    while (n > 0 && ((unsigned char)text[n] & 0xC0) == 0x80) n--;
  }
  memcpy(dst, text, n);
  dst[n] = '\0';
}

int cv_wire_encode(const cv_wire_msg *msg, cv_wire_buf *out, cv_error *err) {
  uint32_t limit = cv_wire_payload_limit(msg->type);
  if (!limit && msg->type != CV_MSG_BYE)
    return cv_error_set(err, CV_EINVAL, "frame", 0, "unknown message type %u", msg->type);
  size_t start = out->len;
  if (cv__wire_buf_reserve(out, CV_WIRE_HEADER_BYTES + (size_t)limit))
    return cv_error_set(err, CV_ENOMEM, "frame", 0, "no memory for a %s frame",
                        cv_wire_type_name(msg->type));
  out->len += CV_WIRE_HEADER_BYTES;
  int rc = encode_body(msg, out, err);
  if (rc) {
    out->len = start;
    return rc;
  }
  size_t payload = out->len - start - CV_WIRE_HEADER_BYTES;
  size_t end = out->len;
  out->len = start;
  cv__ww_bytes(out, CV_WIRE_MAGIC, 4);
  cv__ww_uint(out, CV_WIRE_VERSION, 2);
  cv__ww_uint(out, msg->type, 2);
  cv__ww_uint(out, payload, 4);
  uint32_t crc = cv_crc32c(0, out->data + start, 12);
  crc = cv_crc32c(crc, out->data + start + CV_WIRE_HEADER_BYTES, payload);
  cv__ww_uint(out, crc, 4);
  out->len = end;
  return CV_OK;
}

/* ---- decode ---- */

static int decode_body(uint32_t type, cv__wr *r, cv_wire_msg *m, cv_error *err) {
  const char *name = cv_wire_type_name(type);
  int rc = CV_OK;
  switch (type) {
    case CV_MSG_HELLO:
      m->u.hello.cores = (uint16_t)cv__wr_uint(r, 2, "cores");
      cv__wr_bytes(r, m->u.hello.client_nonce, CV_WIRE_NONCE_BYTES, "client nonce");
      rc = get_text(r, m->u.hello.name, CV_WIRE_NAME_MAX, name, "worker name", err);
      if (!rc && !r->failed && m->u.hello.cores == 0)
        rc = cv_error_set(err, CV_EINVAL, name, 0, "a worker with 0 cores");
      return rc;
    case CV_MSG_CHALLENGE:
      cv__wr_bytes(r, m->u.challenge_nonce, CV_WIRE_NONCE_BYTES, "server nonce");
      return CV_OK;
    case CV_MSG_AUTH:
      cv__wr_bytes(r, m->u.auth_mac, CV_WIRE_MAC_BYTES, "mac");
      return CV_OK;
    case CV_MSG_WELCOME:
      m->u.welcome.worker_id = cv__wr_uint(r, 8, "worker id");
      m->u.welcome.heartbeat_ms = (uint32_t)cv__wr_uint(r, 4, "heartbeat ms");
      m->u.welcome.lease_ms = (uint32_t)cv__wr_uint(r, 4, "lease ms");
      cv__wr_bytes(r, m->u.welcome.mac, CV_WIRE_MAC_BYTES, "mac");
      if (!r->failed &&
          (!m->u.welcome.heartbeat_ms || m->u.welcome.lease_ms <= m->u.welcome.heartbeat_ms))
        rc = cv_error_set(err, CV_EINVAL, name, 0,
                          "heartbeat every %u ms with a lease of %u ms: the lease must be longer",
                          m->u.welcome.heartbeat_ms, m->u.welcome.lease_ms);
      return rc;
    case CV_MSG_REFUSED:
      return get_text(r, m->u.refused_reason, CV_WIRE_TEXT_MAX, name, "reason", err);
    case CV_MSG_UNIT_REQUEST:
      m->u.request_slots = (uint16_t)cv__wr_uint(r, 2, "slots");
      return CV_OK;
    case CV_MSG_UNIT_ASSIGN: {
      cv_msg_unit_assign *a = &m->u.assign;
      a->unit_id = cv__wr_uint(r, 8, "unit id");
      a->job_id = cv__wr_uint(r, 8, "job id");
      cv__wr_bytes(r, a->scene_hash, CV_WIRE_HASH_BYTES, "scene hash");
      a->scene_bytes = cv__wr_uint(r, 8, "scene bytes");
      rc = get_text(r, a->scene_entry, CV_WIRE_ENTRY_MAX, name, "scene entry", err);
      if (!rc) rc = get_text(r, a->scene_options, CV_WIRE_OPTIONS_MAX, name, "scene options", err);
      if (rc) return rc;
      uint32_t *u32[] = {&a->width,  &a->height, &a->x0,        &a->y0,
                         &a->tile_w, &a->tile_h, &a->spp_begin, &a->spp_end};
      for (size_t i = 0; i < sizeof u32 / sizeof u32[0]; i++)
        *u32[i] = (uint32_t)cv__wr_uint(r, 4, "image and tile");
      a->seed = cv__wr_uint(r, 8, "seed");
      a->max_depth = (uint16_t)cv__wr_uint(r, 2, "max depth");
      a->rr_start_depth = (uint16_t)cv__wr_uint(r, 2, "roulette start");
      a->strategy = (uint8_t)cv__wr_uint(r, 1, "strategy");
      return r->failed ? CV_OK : check_assign(a, err);
    }
    case CV_MSG_UNIT_RESULT: {
      cv_msg_unit_result *u = &m->u.result;
      u->unit_id = cv__wr_uint(r, 8, "unit id");
      uint32_t *u32[] = {&u->x0, &u->y0, &u->tile_w, &u->tile_h, &u->spp_begin, &u->spp_end};
      for (size_t i = 0; i < sizeof u32 / sizeof u32[0]; i++)
        *u32[i] = (uint32_t)cv__wr_uint(r, 4, "tile");
      u->seconds = cv__wr_f32(r, "seconds");
      if (r->failed) return CV_OK;
      rc = check_result(u, err);
      if (rc) return rc;
      u->pixels = cv__wr_view(r, (size_t)u->tile_w * u->tile_h * CV_WIRE_PIXEL_BYTES, "pixels");
      return CV_OK;
    }
    case CV_MSG_UNIT_CANCEL:
      m->u.cancel_unit_id = cv__wr_uint(r, 8, "unit id");
      return CV_OK;
    case CV_MSG_HEARTBEAT:
      m->u.heartbeat.count = (uint32_t)cv__wr_uint(r, 4, "count");
      if (r->failed) return CV_OK;
      if (m->u.heartbeat.count > CV_WIRE_MAX_HEARTBEAT_UNITS)
        return cv_error_set(err, CV_ELIMIT, name, 0, "%u units, over the limit of %d",
                            m->u.heartbeat.count, CV_WIRE_MAX_HEARTBEAT_UNITS);
      for (uint32_t i = 0; i < m->u.heartbeat.count; i++)
        m->u.heartbeat.unit_ids[i] = cv__wr_uint(r, 8, "unit ids");
      return CV_OK;
    case CV_MSG_SCENE_REQUEST:
      cv__wr_bytes(r, m->u.scene_request_hash, CV_WIRE_HASH_BYTES, "hash");
      return CV_OK;
    case CV_MSG_SCENE_CHUNK: {
      cv_msg_scene_chunk *c = &m->u.chunk;
      cv__wr_bytes(r, c->hash, CV_WIRE_HASH_BYTES, "hash");
      c->total = cv__wr_uint(r, 8, "total");
      c->offset = cv__wr_uint(r, 8, "offset");
      c->length = (uint32_t)cv__wr_uint(r, 4, "length");
      if (r->failed) return CV_OK;
      rc = check_chunk(c, err);
      if (rc) return rc;
      c->data = cv__wr_view(r, c->length, "data");
      return CV_OK;
    }
    case CV_MSG_ERROR:
      m->u.error.code = (int32_t)(uint32_t)cv__wr_uint(r, 4, "code");
      return get_text(r, m->u.error.message, CV_WIRE_TEXT_MAX, name, "message", err);
    case CV_MSG_BYE:
      return CV_OK;
    case CV_MSG_UNIT_FAILED: {
      cv_msg_unit_failed *f = &m->u.unit_failed;
      f->unit_id = cv__wr_uint(r, 8, "unit id");
      f->code = (int32_t)(uint32_t)cv__wr_uint(r, 4, "code");
      rc = get_text(r, f->message, CV_WIRE_TEXT_MAX, name, "message", err);
      return rc || r->failed ? rc : check_unit_failed(f, err);
    }
  }
  return cv_error_set(err, CV_EPARSE, "frame", 0, "unknown message type %u", type);
}

int cv_wire_decode(uint32_t type, const unsigned char *payload, size_t len, cv_wire_msg *msg,
                   cv_error *err) {
  memset(msg, 0, sizeof *msg);
  msg->type = type;
  cv__wr r = {payload, len, 0, NULL};
  int rc = decode_body(type, &r, msg, err);
  if (rc) return rc;
  if (r.failed)
    return cv_error_set(err, CV_EPARSE, cv_wire_type_name(type), 0,
                        "payload of %zu bytes ends inside the field '%s'", len, r.failed);
  if (r.at != len)
    return cv_error_set(err, CV_EPARSE, cv_wire_type_name(type), 0,
                        "%zu bytes after the last field (payload %zu bytes)", len - r.at, len);
  return CV_OK;
}
