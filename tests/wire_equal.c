/* wire_equal.c: field-by-field equality of wire messages (wire_equal.h). */
#include "wire_equal.h"

#include <string.h>

int cv_test_wire_equal(const cv_wire_msg *a, const cv_wire_msg *b) {
  if (a->type != b->type) return 0;
  switch (a->type) {
    case CV_MSG_UNIT_RESULT: {
      const cv_msg_unit_result *x = &a->u.result, *y = &b->u.result;
      return x->unit_id == y->unit_id && x->x0 == y->x0 && x->y0 == y->y0 &&
             x->tile_w == y->tile_w && x->tile_h == y->tile_h && x->spp_begin == y->spp_begin &&
             x->spp_end == y->spp_end && x->seconds == y->seconds &&
             memcmp(x->pixels, y->pixels, (size_t)x->tile_w * x->tile_h * CV_WIRE_PIXEL_BYTES) == 0;
    }
    case CV_MSG_SCENE_CHUNK: {
      const cv_msg_scene_chunk *x = &a->u.chunk, *y = &b->u.chunk;
      return memcmp(x->hash, y->hash, CV_WIRE_HASH_BYTES) == 0 && x->total == y->total &&
             x->offset == y->offset && x->length == y->length &&
             memcmp(x->data, y->data, x->length) == 0;
    }
    case CV_MSG_HEARTBEAT:
      return a->u.heartbeat.count == b->u.heartbeat.count &&
             memcmp(a->u.heartbeat.unit_ids, b->u.heartbeat.unit_ids,
                    a->u.heartbeat.count * sizeof(uint64_t)) == 0;
    default:
      /* Every other body is plain data; the callers zero a message before
       * filling it, and the decoder does too. */
      return memcmp(&a->u, &b->u, sizeof a->u) == 0;
  }
}
