/* wire_bytes.h: little-endian field readers and writers of the wire
 * protocol (internal to proto/wire_*.c). A reader never reads past its end:
 * the first short read marks it failed and every later read returns zero,
 * so a decoder checks once, at the end, with the field that failed named. */
#ifndef CV_WIRE_BYTES_H
#define CV_WIRE_BYTES_H

#include "cv_wire.h"

#include <stdint.h>
#include <string.h>

typedef struct cv__wr {
  const unsigned char *p;
  size_t len, at;
  const char *failed; /* the first field that did not fit, NULL if none */
} cv__wr;

static inline int cv__wr_take(cv__wr *r, size_t n, const char *field) {
  if (r->failed) return 0;
  if (n > r->len - r->at) {
    r->failed = field;
    return 0;
  }
  return 1;
}

static inline uint64_t cv__wr_uint(cv__wr *r, int bytes, const char *field) {
  if (!cv__wr_take(r, (size_t)bytes, field)) return 0;
  uint64_t v = 0;
  for (int i = bytes - 1; i >= 0; i--) v = (v << 8) | r->p[r->at + (size_t)i];
  r->at += (size_t)bytes;
  return v;
}

static inline float cv__wr_f32(cv__wr *r, const char *field) {
  uint32_t u = (uint32_t)cv__wr_uint(r, 4, field);
  float f;
  memcpy(&f, &u, sizeof f);
  return f;
}

static inline void cv__wr_bytes(cv__wr *r, void *out, size_t n, const char *field) {
  if (!cv__wr_take(r, n, field)) {
    memset(out, 0, n);
    return;
  }
  memcpy(out, r->p + r->at, n);
  r->at += n;
}

/* A borrowed view of n bytes, NULL if they are not there. */
static inline const unsigned char *cv__wr_view(cv__wr *r, size_t n, const char *field) {
  if (!cv__wr_take(r, n, field)) return NULL;
  const unsigned char *v = r->p + r->at;
  r->at += n;
  return v;
}

/* Writers append to a cv_wire_buf whose capacity the caller reserved. */
static inline void cv__ww_uint(cv_wire_buf *b, uint64_t v, int bytes) {
  for (int i = 0; i < bytes; i++) b->data[b->len++] = (unsigned char)(v >> (8 * i));
}

static inline void cv__ww_f32(cv_wire_buf *b, float f) {
  uint32_t u;
  memcpy(&u, &f, sizeof u);
  cv__ww_uint(b, u, 4);
}

static inline void cv__ww_bytes(cv_wire_buf *b, const void *p, size_t n) {
  if (n) memcpy(b->data + b->len, p, n);
  b->len += n;
}

/* Makes room for n more bytes. Returns 0 or CV_ENOMEM. */
int cv__wire_buf_reserve(cv_wire_buf *b, size_t n);

#endif
