/* test_wire_props.c: property tests of the wire protocol (proto/cv_wire.h)
 * on random inputs from a fixed-seed PRNG, where test_wire.c checks one
 * hand-made message of each type: any valid message, with its fields drawn
 * over their whole documented ranges (PROTOCOL.md) and strings of any
 * non-NUL bytes up to their limits, encodes, reads back through the
 * streaming reader in random-sized pieces, decodes equal and re-encodes to
 * the same bytes; any buffer of moment pixels packs and unpacks with the
 * counts exact and every value at float precision (saturated beyond float
 * range), and packing the unpacked buffer gives the same bytes. */
#include "cv_test.h"
#include "cv_wire.h"
#include "wire_equal.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static uint64_t rng_state = 0xC0FFEE;
static uint64_t next_u64(void) {
  uint64_t z = (rng_state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
/* Uniform in [lo, hi], and often an end of the range: limits are where
 * encoders and decoders disagree. */
static uint64_t in_range(uint64_t lo, uint64_t hi) {
  switch (next_u64() % 8) {
    case 0:
      return lo;
    case 1:
      return hi;
    default:
      return hi - lo == UINT64_MAX ? next_u64() : lo + next_u64() % (hi - lo + 1);
  }
}
static void random_bytes(unsigned char *p, size_t n) {
  for (size_t i = 0; i < n; i++) p[i] = (unsigned char)next_u64();
}
/* A string of 1..255-valued bytes (any UTF-8 or not: the wire carries
 * bytes) of min..max length; the rest of the field stays zero. */
static void random_text(char *dst, size_t min, size_t max) {
  size_t n = (size_t)in_range(min, max);
  for (size_t i = 0; i < n; i++) dst[i] = (char)(1 + next_u64() % 255);
  dst[n] = '\0';
}

static unsigned char pixel_bytes[CV_WIRE_MAX_TILE_PIXELS * CV_WIRE_PIXEL_BYTES];
static unsigned char chunk_bytes[1 << 14];

static cv_wire_msg random_msg(uint32_t type) {
  cv_wire_msg m;
  memset(&m, 0, sizeof m);
  m.type = type;
  switch (type) {
    case CV_MSG_HELLO:
      m.u.hello.cores = (uint16_t)in_range(1, UINT16_MAX);
      random_bytes(m.u.hello.client_nonce, CV_WIRE_NONCE_BYTES);
      random_text(m.u.hello.name, 0, CV_WIRE_NAME_MAX);
      break;
    case CV_MSG_CHALLENGE:
      random_bytes(m.u.challenge_nonce, CV_WIRE_NONCE_BYTES);
      break;
    case CV_MSG_AUTH:
      random_bytes(m.u.auth_mac, CV_WIRE_MAC_BYTES);
      break;
    case CV_MSG_WELCOME:
      m.u.welcome.worker_id = next_u64();
      m.u.welcome.heartbeat_ms = (uint32_t)in_range(1, UINT32_MAX - 1);
      m.u.welcome.lease_ms = (uint32_t)in_range(m.u.welcome.heartbeat_ms + 1ull, UINT32_MAX);
      random_bytes(m.u.welcome.mac, CV_WIRE_MAC_BYTES);
      break;
    case CV_MSG_REFUSED:
      random_text(m.u.refused_reason, 0, CV_WIRE_TEXT_MAX);
      break;
    case CV_MSG_UNIT_REQUEST:
      m.u.request_slots = (uint16_t)next_u64();
      break;
    case CV_MSG_UNIT_ASSIGN: {
      cv_msg_unit_assign *a = &m.u.assign;
      a->unit_id = next_u64();
      a->job_id = next_u64();
      random_bytes(a->scene_hash, CV_WIRE_HASH_BYTES);
      a->scene_bytes = in_range(1, CV_WIRE_MAX_SCENE);
      random_text(a->scene_entry, 1, CV_WIRE_ENTRY_MAX);
      random_text(a->scene_options, 0, CV_WIRE_OPTIONS_MAX);
      a->width = (uint32_t)in_range(1, CV_WIRE_MAX_IMAGE_SIDE);
      a->height = (uint32_t)in_range(1, CV_WIRE_MAX_IMAGE_SIDE);
      a->tile_w = (uint32_t)in_range(1, a->width < 256 ? a->width : 256);
      a->tile_h = (uint32_t)in_range(1, a->height < 256 ? a->height : 256);
      a->x0 = (uint32_t)in_range(0, a->width - a->tile_w);
      a->y0 = (uint32_t)in_range(0, a->height - a->tile_h);
      a->spp_end = (uint32_t)in_range(1, CV_WIRE_MAX_SPP);
      a->spp_begin = (uint32_t)in_range(0, a->spp_end - 1);
      a->seed = next_u64();
      a->max_depth = (uint16_t)in_range(1, 1024);
      a->rr_start_depth = (uint16_t)in_range(0, 1024);
      a->strategy = (uint8_t)next_u64();
      break;
    }
    case CV_MSG_UNIT_RESULT: {
      cv_msg_unit_result *u = &m.u.result;
      u->unit_id = next_u64();
      /* Mostly small tiles (the test's time), sometimes the largest. */
      int big = next_u64() % 50 == 0;
      u->tile_w = (uint32_t)in_range(1, big ? 256 : 24);
      u->tile_h = (uint32_t)in_range(1, big ? 256 : 24);
      u->x0 = (uint32_t)in_range(0, UINT32_MAX - u->tile_w);
      u->y0 = (uint32_t)in_range(0, UINT32_MAX - u->tile_h);
      u->spp_end = (uint32_t)in_range(1, CV_WIRE_MAX_SPP);
      u->spp_begin = (uint32_t)in_range(0, u->spp_end - 1);
      u->seconds = (float)((double)in_range(0, 1u << 30) / (double)in_range(1, 1u << 20));
      random_bytes(pixel_bytes, (size_t)u->tile_w * u->tile_h * CV_WIRE_PIXEL_BYTES);
      u->pixels = pixel_bytes;
      break;
    }
    case CV_MSG_UNIT_CANCEL:
      m.u.cancel_unit_id = next_u64();
      break;
    case CV_MSG_HEARTBEAT:
      m.u.heartbeat.count = (uint32_t)in_range(0, CV_WIRE_MAX_HEARTBEAT_UNITS);
      for (uint32_t i = 0; i < m.u.heartbeat.count; i++) m.u.heartbeat.unit_ids[i] = next_u64();
      break;
    case CV_MSG_SCENE_REQUEST:
      random_bytes(m.u.scene_request_hash, CV_WIRE_HASH_BYTES);
      break;
    case CV_MSG_SCENE_CHUNK: {
      cv_msg_scene_chunk *c = &m.u.chunk;
      random_bytes(c->hash, CV_WIRE_HASH_BYTES);
      c->total = in_range(1, CV_WIRE_MAX_SCENE);
      c->offset = in_range(0, c->total);
      uint64_t room = c->total - c->offset;
      c->length = (uint32_t)in_range(0, room < sizeof chunk_bytes ? room : sizeof chunk_bytes);
      random_bytes(chunk_bytes, c->length);
      c->data = chunk_bytes;
      break;
    }
    case CV_MSG_ERROR:
      m.u.error.code = (int32_t)(uint32_t)next_u64();
      random_text(m.u.error.message, 0, CV_WIRE_TEXT_MAX);
      break;
    case CV_MSG_UNIT_FAILED:
      m.u.unit_failed.unit_id = next_u64();
      m.u.unit_failed.code = (int32_t) - (int64_t)in_range(1, (uint64_t)INT32_MAX + 1);
      random_text(m.u.unit_failed.message, 0, CV_WIRE_TEXT_MAX);
      break;
    default: /* BYE: no body */
      break;
  }
  return m;
}

static void test_messages(void) {
  enum { CASES = 20000 };
  static cv_wire_msg m, back, again_msg;
  cv_wire_buf buf = {0}, again = {0};
  size_t per_type[CV_MSG_TYPE_MAX + 1] = {0};
  for (int t = 0; t < CASES; t++) {
    uint32_t type = 1 + (uint32_t)(next_u64() % CV_MSG_TYPE_MAX);
    m = random_msg(type);
    cv_error err = {0};
    buf.len = 0;
    if (cv_wire_encode(&m, &buf, &err))
      CV_FAIL("case %d: a valid %s refused by the encoder: %s", t, cv_wire_type_name(type),
              err.message);
    /* The reader in random pieces, the way TCP delivers. */
    cv_wire_reader r = {0};
    size_t at = 0;
    int rc = 0;
    while (at < buf.len && rc == 0) {
      size_t n = 1 + (size_t)(next_u64() % (next_u64() % 2 ? 7 : buf.len));
      if (n > buf.len - at) n = buf.len - at;
      size_t used;
      rc = cv_wire_reader_push(&r, buf.data + at, n, &used, &err);
      at += used;
    }
    if (rc != 1 || at != buf.len)
      CV_FAIL("case %d (%s): reader rc %d at %zu of %zu: %s", t, cv_wire_type_name(type), rc, at,
              buf.len, err.message);
    memset(&back, 0xAB, sizeof back);
    if (cv_wire_decode(r.header.type, r.payload, r.payload_len, &back, &err))
      CV_FAIL("case %d (%s): decode: %s", t, cv_wire_type_name(type), err.message);
    if (!cv_test_wire_equal(&m, &back))
      CV_FAIL("case %d (%s): decoded differently", t, cv_wire_type_name(type));
    again.len = 0;
    again_msg = back;
    ASSERT_OK(cv_wire_encode(&again_msg, &again, &err));
    if (again.len != buf.len || memcmp(again.data, buf.data, buf.len) != 0)
      CV_FAIL("case %d (%s): re-encoded to other bytes", t, cv_wire_type_name(type));
    cv_wire_reader_free(&r);
    per_type[type]++;
  }
  for (uint32_t t = 1; t <= CV_MSG_TYPE_MAX; t++)
    if (per_type[t] < 100) CV_FAIL("only %zu cases of %s", per_type[t], cv_wire_type_name(t));
  cv_wire_buf_free(&buf);
  cv_wire_buf_free(&again);
  printf("wire properties: %d random messages of %d types round-trip\n", CASES, CV_MSG_TYPE_MAX);
}

/* A random double over 80 decades, sometimes beyond float range. */
static double random_value(int nonnegative) {
  double v = pow(10.0, -40.0 + 80.0 * (double)(next_u64() >> 11) * 0x1p-53);
  if (next_u64() % 10 == 0) v = 0.0;
  return nonnegative || next_u64() % 2 ? v : -v;
}

static float as_float(double v) {
  return v > FLT_MAX ? FLT_MAX : v < -FLT_MAX ? -FLT_MAX : (float)v;
}

static void test_pixels(void) {
  enum { CASES = 2000 };
  static unsigned char bytes[CV_WIRE_MAX_TILE_PIXELS * CV_WIRE_PIXEL_BYTES], again[sizeof bytes];
  for (int t = 0; t < CASES; t++) {
    int w = (int)in_range(1, 32), h = (int)in_range(1, 32);
    cv_moments m, back;
    ASSERT_OK(cv_moments_init(&m, (int)in_range(0, 1000), (int)in_range(0, 1000), w, h));
    ASSERT_OK(cv_moments_init(&back, m.x0, m.y0, w, h));
    size_t n = (size_t)w * h;
    for (size_t i = 0; i < n; i++) {
      cv_pixel_moments *p = &m.pixels[i];
      p->n = (uint32_t)(next_u64() % 6 == 0 ? 0 : in_range(1, UINT32_MAX));
      p->rejected = (uint32_t)in_range(0, UINT32_MAX);
      if (p->n == 0) continue; /* an empty pixel has zero moments */
      for (int c = 0; c < 3; c++) {
        p->mean[c] = random_value(0);
        p->m2[c] = random_value(1);
      }
      for (int k = 0; k < CV_FEATURE_COUNT; k++) {
        p->feature_mean[k] = random_value(0);
        p->feature_m2[k] = random_value(1);
      }
    }
    cv_wire_pixels_pack(&m, bytes);
    cv_error err = {0};
    if (cv_wire_pixels_unpack(bytes, &back, &err)) CV_FAIL("case %d: %s", t, err.message);
    for (size_t i = 0; i < n; i++) {
      const cv_pixel_moments *p = &m.pixels[i], *q = &back.pixels[i];
      ASSERT_EQ(q->n, p->n);
      ASSERT_EQ(q->rejected, p->rejected);
      for (int c = 0; c < 3; c++)
        if (q->mean[c] != (double)as_float(p->mean[c]) || q->m2[c] != (double)as_float(p->m2[c]))
          CV_FAIL("case %d pixel %zu channel %d: %.9g/%.9g back as %.9g/%.9g", t, i, c, p->mean[c],
                  p->m2[c], q->mean[c], q->m2[c]);
      for (int k = 0; k < CV_FEATURE_COUNT; k++)
        if (q->feature_mean[k] != (double)as_float(p->feature_mean[k]) ||
            q->feature_m2[k] != (double)as_float(p->feature_m2[k]))
          CV_FAIL("case %d pixel %zu feature %d differs", t, i, k);
    }
    cv_wire_pixels_pack(&back, again);
    if (memcmp(bytes, again, n * CV_WIRE_PIXEL_BYTES) != 0)
      CV_FAIL("case %d: packing the unpacked pixels gave other bytes", t);
    cv_moments_free(&m);
    cv_moments_free(&back);
  }
  printf("wire properties: %d random pixel buffers pack and unpack at float precision\n", CASES);
}

int main(void) {
  test_messages();
  test_pixels();
  printf("test_wire_props: ok\n");
  return 0;
}
