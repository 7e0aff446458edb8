/* test_wire.c: the wire protocol (proto/cv_wire.h): every message type
 * round-trips through encoder, streaming reader and decoder; the reader
 * takes frames split at every byte and several in one buffer; bad headers,
 * checksums, truncated or padded payloads and out-of-range fields are
 * refused with a message naming what was wrong; moment pixels round-trip
 * at float precision and bad ones are refused. */
#include "cv_test.h"
#include "cv_crc32c.h"
#include "cv_wire.h"
#include "wire_equal.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void fill(unsigned char *p, size_t n, unsigned seed) {
  for (size_t i = 0; i < n; i++) p[i] = (unsigned char)(seed * 131u + i * 7u);
}

/* One of each type, with every field away from zero. */
static unsigned char pixel_bytes[4 * 3 * CV_WIRE_PIXEL_BYTES];
static unsigned char chunk_bytes[1000];

static cv_wire_msg sample(uint32_t type) {
  cv_wire_msg m;
  memset(&m, 0, sizeof m);
  m.type = type;
  switch (type) {
    case CV_MSG_HELLO:
      m.u.hello.cores = 12;
      fill(m.u.hello.client_nonce, CV_WIRE_NONCE_BYTES, 1);
      snprintf(m.u.hello.name, sizeof m.u.hello.name, "render-node-7");
      break;
    case CV_MSG_CHALLENGE:
      fill(m.u.challenge_nonce, CV_WIRE_NONCE_BYTES, 2);
      break;
    case CV_MSG_AUTH:
      fill(m.u.auth_mac, CV_WIRE_MAC_BYTES, 3);
      break;
    case CV_MSG_WELCOME:
      m.u.welcome.worker_id = 0x0123456789ABCDEFull;
      m.u.welcome.heartbeat_ms = 1000;
      m.u.welcome.lease_ms = 10000;
      fill(m.u.welcome.mac, CV_WIRE_MAC_BYTES, 4);
      break;
    case CV_MSG_REFUSED:
      snprintf(m.u.refused_reason, sizeof m.u.refused_reason, "wrong secret");
      break;
    case CV_MSG_UNIT_REQUEST:
      m.u.request_slots = 6;
      break;
    case CV_MSG_UNIT_ASSIGN: {
      cv_msg_unit_assign *a = &m.u.assign;
      a->unit_id = 77;
      a->job_id = 5;
      fill(a->scene_hash, CV_WIRE_HASH_BYTES, 5);
      a->scene_bytes = 123456789;
      snprintf(a->scene_entry, sizeof a->scene_entry, "glTF/ToyCar.gltf");
      snprintf(a->scene_options, sizeof a->scene_options, "{\"camera\":1,\"env\":\"sky\"}");
      a->width = 1920;
      a->height = 1080;
      a->x0 = 64;
      a->y0 = 1064;
      a->tile_w = 32;
      a->tile_h = 16;
      a->spp_begin = 64;
      a->spp_end = 96;
      a->seed = 0xFEEDFACECAFEull;
      a->max_depth = 8;
      a->rr_start_depth = 3;
      a->strategy = 1;
      break;
    }
    case CV_MSG_UNIT_RESULT:
      m.u.result.unit_id = 77;
      m.u.result.x0 = 8;
      m.u.result.y0 = 4;
      m.u.result.tile_w = 4;
      m.u.result.tile_h = 3;
      m.u.result.spp_begin = 0;
      m.u.result.spp_end = 16;
      m.u.result.seconds = 0.75f;
      fill(pixel_bytes, sizeof pixel_bytes, 6);
      m.u.result.pixels = pixel_bytes;
      break;
    case CV_MSG_UNIT_CANCEL:
      m.u.cancel_unit_id = 99;
      break;
    case CV_MSG_HEARTBEAT:
      m.u.heartbeat.count = 3;
      m.u.heartbeat.unit_ids[0] = 1;
      m.u.heartbeat.unit_ids[1] = 1ull << 40;
      m.u.heartbeat.unit_ids[2] = UINT64_MAX;
      break;
    case CV_MSG_SCENE_REQUEST:
      fill(m.u.scene_request_hash, CV_WIRE_HASH_BYTES, 7);
      break;
    case CV_MSG_SCENE_CHUNK:
      fill(m.u.chunk.hash, CV_WIRE_HASH_BYTES, 8);
      m.u.chunk.total = 5000;
      m.u.chunk.offset = 4000;
      m.u.chunk.length = sizeof chunk_bytes;
      fill(chunk_bytes, sizeof chunk_bytes, 9);
      m.u.chunk.data = chunk_bytes;
      break;
    case CV_MSG_ERROR:
      m.u.error.code = CV_ELIMIT;
      snprintf(m.u.error.message, sizeof m.u.error.message, "tile too large");
      break;
    case CV_MSG_UNIT_FAILED:
      m.u.unit_failed.unit_id = 0x8000000000000077ull;
      m.u.unit_failed.code = CV_EIO;
      snprintf(m.u.unit_failed.message, sizeof m.u.unit_failed.message,
               "unit 77: cannot load the scene: scene.glb: truncated buffer");
      break;
    default:
      break;
  }
  return m;
}

/* Feeds bytes to a reader `step` bytes at a time, decodes the one frame
 * into out and compares it with expect while the frame (which out borrows
 * from) is alive: 0 if equal, -102 if not. */
static int read_one(const unsigned char *bytes, size_t len, size_t step, const cv_wire_msg *expect,
                    cv_wire_msg *out, cv_error *err) {
  cv_wire_reader r = {0};
  size_t at = 0;
  int rc = 0;
  while (at < len) {
    size_t n = len - at < step ? len - at : step, used;
    rc = cv_wire_reader_push(&r, bytes + at, n, &used, err);
    at += used;
    if (rc != 0) break;
  }
  if (rc == 1) {
    rc = at == len ? cv_wire_decode(r.header.type, r.payload, r.payload_len, out, err) : -100;
    if (rc == 0 && !cv_test_wire_equal(expect, out)) rc = -102;
  } else if (rc == 0) {
    rc = -101; /* incomplete */
  }
  cv_wire_reader_free(&r);
  return rc;
}

static void test_round_trips(void) {
  for (uint32_t t = 1; t <= CV_MSG_TYPE_MAX; t++) {
    cv_wire_msg m = sample(t), back;
    cv_wire_buf buf = {0};
    cv_error err = {0};
    ASSERT_OK(cv_wire_encode(&m, &buf, &err));
    ASSERT_TRUE(buf.len >= CV_WIRE_HEADER_BYTES);
    ASSERT_TRUE(buf.len - CV_WIRE_HEADER_BYTES <= cv_wire_payload_limit(t) || t == CV_MSG_BYE);
    for (size_t step = 1; step <= buf.len; step = step < 8 ? step + 1 : step * 3) {
      memset(&back, 0xAB, sizeof back);
      int rc = read_one(buf.data, buf.len, step, &m, &back, &err);
      if (rc != 0) CV_FAIL("%s step %zu: %d %s", cv_wire_type_name(t), step, rc, err.message);
    }
    cv_wire_buf_free(&buf);
  }
}

/* Several frames in one buffer come out one by one, in order. */
static void test_stream(void) {
  cv_wire_buf buf = {0};
  for (uint32_t t = 1; t <= CV_MSG_TYPE_MAX; t++) {
    cv_wire_msg m = sample(t);
    ASSERT_OK(cv_wire_encode(&m, &buf, NULL));
  }
  cv_wire_reader r = {0};
  size_t at = 0;
  uint32_t expect = 1;
  while (at < buf.len) {
    size_t used;
    int rc = cv_wire_reader_push(&r, buf.data + at, buf.len - at, &used, NULL);
    at += used;
    ASSERT_TRUE(rc >= 0);
    if (rc == 1) {
      ASSERT_EQ(r.header.type, expect);
      cv_wire_msg m;
      ASSERT_OK(cv_wire_decode(r.header.type, r.payload, r.payload_len, &m, NULL));
      cv_wire_reader_next(&r);
      expect++;
    }
  }
  ASSERT_EQ(expect, CV_MSG_TYPE_MAX + 1);
  cv_wire_reader_free(&r);
  cv_wire_buf_free(&buf);
}

/* Pushes frame bytes into a fresh reader; expects the code and a message
 * containing `words`. */
static void expect_reader_error(const unsigned char *bytes, size_t len, int code,
                                const char *words) {
  cv_wire_reader r = {0};
  cv_error err = {0};
  size_t used;
  int rc = cv_wire_reader_push(&r, bytes, len, &used, &err);
  if (rc != code) CV_FAIL("expected %d, got %d (%s)", code, rc, err.message);
  if (!strstr(err.message, words)) CV_FAIL("message '%s' lacks '%s'", err.message, words);
  cv_wire_reader_free(&r);
}

static void test_bad_frames(void) {
  cv_wire_msg m = sample(CV_MSG_HELLO);
  cv_wire_buf buf = {0};
  ASSERT_OK(cv_wire_encode(&m, &buf, NULL));
  unsigned char copy[512];
  ASSERT_TRUE(buf.len <= sizeof copy);

  memcpy(copy, buf.data, buf.len);
  copy[0] = 'X';
  expect_reader_error(copy, buf.len, CV_EPARSE, "magic");

  /* Another version, older or newer: both named. */
  char words[96];
  for (int v = CV_WIRE_VERSION - 1; v <= CV_WIRE_VERSION + 1; v += 2) {
    memcpy(copy, buf.data, buf.len);
    copy[4] = (unsigned char)v;
    snprintf(words, sizeof words, "protocol version %d, this build speaks version %d", v,
             CV_WIRE_VERSION);
    expect_reader_error(copy, buf.len, CV_EUNSUPPORTED, words);
  }

  memcpy(copy, buf.data, buf.len);
  copy[6] = 99; /* type 99 */
  expect_reader_error(copy, buf.len, CV_EPARSE, "type 99");

  /* A huge announced length is refused from the header alone, and nothing
   * is allocated for it. */
  memcpy(copy, buf.data, buf.len);
  copy[8] = copy[9] = copy[10] = copy[11] = 0xFF;
  {
    cv_wire_reader r = {0};
    cv_error err = {0};
    size_t used;
    ASSERT_EQ(cv_wire_reader_push(&r, copy, CV_WIRE_HEADER_BYTES, &used, &err), CV_ELIMIT);
    ASSERT_TRUE(strstr(err.message, "HELLO") && strstr(err.message, "limit"));
    ASSERT_TRUE(r.payload == NULL);
    cv_wire_reader_free(&r);
  }

  /* One flipped payload bit fails the checksum. */
  memcpy(copy, buf.data, buf.len);
  copy[CV_WIRE_HEADER_BYTES + 5] ^= 0x10;
  expect_reader_error(copy, buf.len, CV_EPARSE, "checksum");

  /* A truncated frame is not a frame yet. */
  {
    cv_wire_reader r = {0};
    size_t used;
    ASSERT_EQ(cv_wire_reader_push(&r, buf.data, buf.len - 1, &used, NULL), 0);
    ASSERT_EQ(used, buf.len - 1);
    cv_wire_reader_free(&r);
  }
  cv_wire_buf_free(&buf);
}

/* Decodes payload bytes of a type; expects the code and words. */
static void expect_decode_error(uint32_t type, const unsigned char *p, size_t len, int code,
                                const char *words) {
  cv_wire_msg m;
  cv_error err = {0};
  int rc = cv_wire_decode(type, p, len, &m, &err);
  if (rc != code)
    CV_FAIL("%s: expected %d, got %d (%s)", cv_wire_type_name(type), code, rc, err.message);
  if (!strstr(err.message, words))
    CV_FAIL("%s: message '%s' lacks '%s'", cv_wire_type_name(type), err.message, words);
}

/* The payload of sample(type), in a malloc'd copy. */
static unsigned char *payload_of(uint32_t type, size_t *len) {
  cv_wire_msg m = sample(type);
  cv_wire_buf buf = {0};
  ASSERT_OK(cv_wire_encode(&m, &buf, NULL));
  *len = buf.len - CV_WIRE_HEADER_BYTES;
  unsigned char *p = malloc(*len + 16);
  ASSERT_TRUE(p != NULL);
  memcpy(p, buf.data + CV_WIRE_HEADER_BYTES, *len);
  cv_wire_buf_free(&buf);
  return p;
}

static void put_u32(unsigned char *p, uint32_t v) {
  for (int i = 0; i < 4; i++) p[i] = (unsigned char)(v >> (8 * i));
}

static void test_bad_payloads(void) {
  /* Every truncation of every type, and one byte too many. */
  for (uint32_t t = 1; t <= CV_MSG_TYPE_MAX; t++) {
    size_t len;
    unsigned char *p = payload_of(t, &len);
    for (size_t cut = 0; cut < len; cut++) expect_decode_error(t, p, cut, CV_EPARSE, "ends inside");
    p[len] = 0;
    expect_decode_error(t, p, len + 1, CV_EPARSE, "after the last field");
    free(p);
  }
  size_t len;
  unsigned char *p;

  /* A string longer than its limit (the length field says 300). */
  p = payload_of(CV_MSG_REFUSED, &len);
  p[0] = 300 & 0xFF;
  p[1] = 300 >> 8;
  expect_decode_error(CV_MSG_REFUSED, p, len, CV_ELIMIT, "reason of 300 bytes");
  free(p);

  /* A NUL inside the worker name. */
  p = payload_of(CV_MSG_HELLO, &len);
  p[2 + CV_WIRE_NONCE_BYTES + 2 + 3] = 0;
  expect_decode_error(CV_MSG_HELLO, p, len, CV_EPARSE, "NUL");
  /* Zero cores. */
  p[2 + CV_WIRE_NONCE_BYTES + 2 + 3] = 'x';
  p[0] = p[1] = 0;
  expect_decode_error(CV_MSG_HELLO, p, len, CV_EINVAL, "0 cores");
  free(p);

  /* A heartbeat that claims 257 units. */
  p = payload_of(CV_MSG_HEARTBEAT, &len);
  put_u32(p, 257);
  expect_decode_error(CV_MSG_HEARTBEAT, p, len, CV_ELIMIT, "257 units");
  free(p);

  /* A chunk that runs past its scene's end. */
  p = payload_of(CV_MSG_SCENE_CHUNK, &len);
  p[CV_WIRE_HASH_BYTES + 8] = 0x10; /* offset 4096 + ... */
  p[CV_WIRE_HASH_BYTES + 9] = 0x10;
  expect_decode_error(CV_MSG_SCENE_CHUNK, p, len, CV_ELIMIT, "outside");
  free(p);

  /* A welcome whose lease is shorter than its heartbeat. */
  p = payload_of(CV_MSG_WELCOME, &len);
  put_u32(p + 12, 500);
  expect_decode_error(CV_MSG_WELCOME, p, len, CV_EINVAL, "lease");
  free(p);

  /* Unit assignments: a tile outside the image, an empty sample range, an
   * oversized image. The fixed fields follow the two strings. */
  {
    cv_wire_msg m = sample(CV_MSG_UNIT_ASSIGN);
    cv_wire_buf buf = {0};
    cv_error err = {0};
    m.u.assign.x0 = 1900;
    ASSERT_EQ(cv_wire_encode(&m, &buf, &err), CV_EINVAL);
    ASSERT_TRUE(strstr(err.message, "outside the 1920x1080 image") != NULL);
    ASSERT_EQ(buf.len, 0u);
    m = sample(CV_MSG_UNIT_ASSIGN);
    m.u.assign.spp_end = m.u.assign.spp_begin;
    cv_error_clear(&err);
    ASSERT_EQ(cv_wire_encode(&m, &buf, &err), CV_EINVAL);
    ASSERT_TRUE(strstr(err.message, "sample range") != NULL);
    m = sample(CV_MSG_UNIT_ASSIGN);
    m.u.assign.width = 20000;
    cv_error_clear(&err);
    ASSERT_EQ(cv_wire_encode(&m, &buf, &err), CV_ELIMIT);
    m = sample(CV_MSG_UNIT_ASSIGN);
    m.u.assign.tile_w = 512; /* 512 x 16 fits the image but not the tile limit... */
    m.u.assign.tile_h = 256; /* ...once it is 512 x 256 */
    m.u.assign.x0 = 0;
    m.u.assign.y0 = 0;
    cv_error_clear(&err);
    ASSERT_EQ(cv_wire_encode(&m, &buf, &err), CV_ELIMIT);
    ASSERT_TRUE(strstr(err.message, "tile 512x256") != NULL);
    cv_wire_buf_free(&buf);

    /* The decoder checks the same: patch x0 in an encoded payload. */
    p = payload_of(CV_MSG_UNIT_ASSIGN, &len);
    size_t entry = strlen(sample(CV_MSG_UNIT_ASSIGN).u.assign.scene_entry);
    size_t options = strlen(sample(CV_MSG_UNIT_ASSIGN).u.assign.scene_options);
    size_t fixed = 8 + 8 + CV_WIRE_HASH_BYTES + 8 + 2 + entry + 2 + options;
    put_u32(p + fixed + 8, 1900); /* x0 */
    expect_decode_error(CV_MSG_UNIT_ASSIGN, p, len, CV_EINVAL, "outside");
    free(p);
  }

  /* A unit failure: a message over its limit, a NUL in it, a code that is
   * not a failure. Fields: unit id (8), code (4), message (2 + n). */
  p = payload_of(CV_MSG_UNIT_FAILED, &len);
  p[12] = 256 & 0xFF;
  p[13] = 256 >> 8;
  expect_decode_error(CV_MSG_UNIT_FAILED, p, len, CV_ELIMIT, "message of 256 bytes");
  free(p);
  p = payload_of(CV_MSG_UNIT_FAILED, &len);
  p[14 + 4] = 0;
  expect_decode_error(CV_MSG_UNIT_FAILED, p, len, CV_EPARSE, "NUL");
  put_u32(p + 8, 0);
  p[14 + 4] = 'x';
  expect_decode_error(CV_MSG_UNIT_FAILED, p, len, CV_EINVAL, "code 0");
  put_u32(p + 8, 7);
  expect_decode_error(CV_MSG_UNIT_FAILED, p, len, CV_EINVAL, "negative");
  put_u32(p + 8, (uint32_t)CV_ENOTFOUND);
  {
    cv_wire_msg m;
    ASSERT_OK(cv_wire_decode(CV_MSG_UNIT_FAILED, p, len, &m, NULL));
    ASSERT_EQ(m.u.unit_failed.code, CV_ENOTFOUND);
    ASSERT_EQ(m.u.unit_failed.unit_id, 0x8000000000000077ull);
  }
  free(p);

  /* A result tile of no pixels. */
  p = payload_of(CV_MSG_UNIT_RESULT, &len);
  put_u32(p + 8 + 8, 0); /* tile_w */
  expect_decode_error(CV_MSG_UNIT_RESULT, p, len, CV_ELIMIT, "tile 0x3");
  free(p);

  /* The encoder refuses what the decoder would. */
  {
    cv_wire_msg m = sample(CV_MSG_HELLO);
    cv_wire_buf buf = {0};
    cv_error err = {0};
    memset(m.u.hello.name, 'a', CV_WIRE_NAME_MAX + 1);
    ASSERT_EQ(cv_wire_encode(&m, &buf, &err), CV_ELIMIT);
    m = sample(CV_MSG_HEARTBEAT);
    m.u.heartbeat.count = CV_WIRE_MAX_HEARTBEAT_UNITS + 1;
    ASSERT_EQ(cv_wire_encode(&m, &buf, NULL), CV_ELIMIT);
    m = sample(CV_MSG_UNIT_FAILED);
    m.u.unit_failed.code = CV_OK;
    cv_error_clear(&err);
    ASSERT_EQ(cv_wire_encode(&m, &buf, &err), CV_EINVAL);
    ASSERT_TRUE(strstr(err.message, "unit 9223372036854775927: code 0") != NULL);
    m = sample(CV_MSG_UNIT_FAILED);
    memset(m.u.unit_failed.message, 'a', CV_WIRE_TEXT_MAX + 1);
    ASSERT_EQ(cv_wire_encode(&m, &buf, NULL), CV_ELIMIT);
    m.u.unit_failed.message[CV_WIRE_TEXT_MAX] = '\0'; /* exactly the limit */
    ASSERT_OK(cv_wire_encode(&m, &buf, NULL));
    ASSERT_EQ(buf.len, CV_WIRE_HEADER_BYTES + cv_wire_payload_limit(CV_MSG_UNIT_FAILED));
    buf.len = 0;
    m.type = 0;
    ASSERT_EQ(cv_wire_encode(&m, &buf, NULL), CV_EINVAL);
    ASSERT_EQ(buf.len, 0u);
    cv_wire_buf_free(&buf);
  }
}

/* The payload limits PROTOCOL.md documents, type by type. */
/* CRC-32C's check value (RFC 3720 B.4 / the Castagnoli catalogue). */
static void test_crc(void) {
  ASSERT_EQ(cv_crc32c(0, "123456789", 9), 0xE3069283u);
  ASSERT_EQ(cv_crc32c(cv_crc32c(0, "1234", 4), "56789", 5), 0xE3069283u);
  unsigned char zeros[32] = {0};
  ASSERT_EQ(cv_crc32c(0, zeros, 32), 0x8A9136AAu);
}

static void test_limits(void) {
  static const uint32_t documented[CV_MSG_TYPE_MAX + 1] = {
      0, 100, 32, 32, 48, 257, 2, 4456, 5767204, 8, 2052, 32, 1048628, 261, 0, 269};
  for (uint32_t t = 1; t <= CV_MSG_TYPE_MAX; t++)
    ASSERT_EQ(cv_wire_payload_limit(t), documented[t]);
  ASSERT_EQ(cv_wire_payload_limit(0), 0u);
  ASSERT_EQ(cv_wire_payload_limit(CV_MSG_TYPE_MAX + 1), 0u);
}

static void test_pixels(void) {
  ASSERT_EQ(CV_WIRE_PIXEL_BYTES, 88);
  cv_moments m, back;
  ASSERT_OK(cv_moments_init(&m, 3, 5, 4, 3));
  ASSERT_OK(cv_moments_init(&back, 3, 5, 4, 3));
  for (int i = 0; i < 12; i++) {
    cv_pixel_moments *p = &m.pixels[i];
    p->n = i == 7 ? 0 : 16 + (uint32_t)i;
    p->rejected = (uint32_t)i % 3;
    if (p->n == 0) continue;
    for (int c = 0; c < 3; c++) {
      p->mean[c] = 0.1 * (i + 1) + 1e-9 * c;
      p->m2[c] = 3.0e-3 * (c + 1) * (i + 1);
    }
    for (int k = 0; k < CV_FEATURE_COUNT; k++) {
      p->feature_mean[k] = 0.5 - 0.01 * k;
      p->feature_m2[k] = 1e-6 * k;
    }
  }
  unsigned char bytes[12 * CV_WIRE_PIXEL_BYTES];
  cv_wire_pixels_pack(&m, bytes);
  ASSERT_OK(cv_wire_pixels_unpack(bytes, &back, NULL));
  for (int i = 0; i < 12; i++) {
    ASSERT_EQ(back.pixels[i].n, m.pixels[i].n);
    ASSERT_EQ(back.pixels[i].rejected, m.pixels[i].rejected);
    for (int c = 0; c < 3; c++) {
      ASSERT_TRUE(back.pixels[i].mean[c] == (double)(float)m.pixels[i].mean[c]);
      ASSERT_NEAR(back.pixels[i].m2[c], m.pixels[i].m2[c], 1e-7 * m.pixels[i].m2[c]);
    }
  }
  /* Packing the unpacked moments gives the same bytes: the round trip is
   * exact after the first rounding. */
  unsigned char again[sizeof bytes];
  cv_wire_pixels_pack(&back, again);
  ASSERT_TRUE(memcmp(bytes, again, sizeof bytes) == 0);

  /* A NaN mean, a negative M2, an empty pixel with a mean: refused, the
   * pixel named. */
  float nan = NAN, neg = -1.0f, one = 1.0f;
  unsigned char bad[sizeof bytes];
  cv_error err = {0};
  memcpy(bad, bytes, sizeof bad);
  memcpy(bad + 2 * CV_WIRE_PIXEL_BYTES + 8, &nan, 4);
  ASSERT_EQ(cv_wire_pixels_unpack(bad, &back, &err), CV_EPARSE);
  ASSERT_TRUE(strstr(err.message, "pixel 2 (2, 0") != NULL);
  memcpy(bad, bytes, sizeof bad);
  memcpy(bad + 5 * CV_WIRE_PIXEL_BYTES + 8 + 12, &neg, 4);
  ASSERT_EQ(cv_wire_pixels_unpack(bad, &back, NULL), CV_EPARSE);
  memcpy(bad, bytes, sizeof bad);
  memcpy(bad + 7 * CV_WIRE_PIXEL_BYTES + 8, &one, 4);
  ASSERT_EQ(cv_wire_pixels_unpack(bad, &back, NULL), CV_EPARSE);
  cv_moments_free(&m);
  cv_moments_free(&back);
}

/* Writes the fuzz corpus seeds: one valid frame of every type, and all of
 * them in one stream (tests/data/fuzz/wire; the first byte of a fuzz input
 * picks the read size). */
static int write_corpus(const char *dir) {
  cv_wire_buf all = {0};
  for (uint32_t t = 1; t <= CV_MSG_TYPE_MAX; t++) {
    cv_wire_msg m = sample(t);
    cv_wire_buf one = {0};
    ASSERT_OK(cv_wire_encode(&m, &one, NULL));
    ASSERT_OK(cv_wire_encode(&m, &all, NULL));
    char path[4096];
    snprintf(path, sizeof path, "%s/%02u-%s.bin", dir, t, cv_wire_type_name(t));
    FILE *f = fopen(path, "wb");
    if (!f) CV_FAIL("cannot write %s", path);
    unsigned char step = (unsigned char)(t * 5);
    fwrite(&step, 1, 1, f);
    fwrite(one.data, 1, one.len, f);
    fclose(f);
    cv_wire_buf_free(&one);
  }
  char path[4096];
  snprintf(path, sizeof path, "%s/00-stream.bin", dir);
  FILE *f = fopen(path, "wb");
  if (!f) CV_FAIL("cannot write %s", path);
  unsigned char step = 63;
  fwrite(&step, 1, 1, f);
  fwrite(all.data, 1, all.len, f);
  fclose(f);
  cv_wire_buf_free(&all);
  return 0;
}

/* Message texts cut to fit the wire end on a character boundary. */
static void test_text_copy(void) {
  char dst[CV_WIRE_TEXT_MAX + 1];
  cv_wire_text_copy(dst, "short");
  ASSERT_TRUE(strcmp(dst, "short") == 0);
  char text[CV_WIRE_TEXT_MAX + 16];
  memset(text, 'a', sizeof text - 1);
  text[sizeof text - 1] = '\0';
  cv_wire_text_copy(dst, text);
  ASSERT_EQ(strlen(dst), (size_t)CV_WIRE_TEXT_MAX);
  /* A 3-byte character (U+20AC, the euro sign) across the limit is left
   * out whole. */
  memset(text, 'a', sizeof text - 1);
  memcpy(text + CV_WIRE_TEXT_MAX - 1, "\xe2\x82\xac", 3);
  cv_wire_text_copy(dst, text);
  ASSERT_EQ(strlen(dst), (size_t)CV_WIRE_TEXT_MAX - 1);
  ASSERT_EQ((unsigned char)dst[CV_WIRE_TEXT_MAX - 2], (unsigned)'a');
  /* One that ends exactly at the limit is kept. */
  memcpy(text + CV_WIRE_TEXT_MAX - 3, "\xe2\x82\xac", 3);
  text[CV_WIRE_TEXT_MAX] = '\0';
  cv_wire_text_copy(dst, text);
  ASSERT_EQ(strlen(dst), (size_t)CV_WIRE_TEXT_MAX);
}

int main(int argc, char **argv) {
  if (argc == 3 && strcmp(argv[1], "--write-corpus") == 0) return write_corpus(argv[2]);
  test_round_trips();
  test_stream();
  test_bad_frames();
  test_bad_payloads();
  test_crc();
  test_limits();
  test_pixels();
  test_text_copy();
  printf("test_wire: all passed\n");
  return 0;
}
