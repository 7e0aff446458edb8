/* fuzz_wire.c: libFuzzer target for the wire protocol's decoder
 * (proto/cv_wire.h). The input is a byte stream as a socket would deliver
 * it, cut into reads of a size the first byte picks. Every frame the
 * reader accepts is decoded; every message the decoder accepts must
 * encode back to the very same payload (one encoder and one decoder, no
 * drift), and a result's pixels must unpack or be refused cleanly. Any
 * crash, sanitizer report or mismatch is a finding. Built only with
 * -Dfuzzers=true (clang); tests/run_fuzzer.sh runs it for a bounded time
 * on the kept corpus tests/data/fuzz/wire. */
#include "cv_wire.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static void check_message(const cv_wire_reader *r) {
  static cv_wire_msg m; /* ~7 KB: off the fuzzer's stack */
  if (cv_wire_decode(r->header.type, r->payload, r->payload_len, &m, NULL) != 0) return;
  cv_wire_buf again = {0};
  if (cv_wire_encode(&m, &again, NULL) != 0) __builtin_trap();
  if (again.len != CV_WIRE_HEADER_BYTES + r->payload_len ||
      memcmp(again.data + CV_WIRE_HEADER_BYTES, r->payload, r->payload_len) != 0 ||
      memcmp(again.data, r->head, CV_WIRE_HEADER_BYTES) != 0)
    __builtin_trap();
  cv_wire_buf_free(&again);
  if (m.type == CV_MSG_UNIT_RESULT) {
    cv_moments tile;
    if (cv_moments_init(&tile, (int)m.u.result.x0, (int)m.u.result.y0, (int)m.u.result.tile_w,
                        (int)m.u.result.tile_h) != 0)
      return;
    (void)cv_wire_pixels_unpack(m.u.result.pixels, &tile, NULL);
    cv_moments_free(&tile);
  }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size == 0) return 0;
  size_t step = (size_t)data[0] % 64 + 1;
  data++;
  size--;
  cv_wire_reader r = {0};
  size_t at = 0;
  while (at < size) {
    size_t n = size - at < step ? size - at : step, used = 0;
    int rc = cv_wire_reader_push(&r, data + at, n, &used, NULL);
    if (used > n) __builtin_trap();
    at += used;
    if (rc < 0) break;
    if (rc == 1) {
      check_message(&r);
      cv_wire_reader_next(&r);
    } else if (used == 0) {
      __builtin_trap(); /* no progress and no frame: the reader would spin */
    }
  }
  cv_wire_reader_free(&r);
  return 0;
}
