/* wire_equal.h: whether two decoded wire messages say the same thing, for
 * the wire tests' round trips (test_wire.c, test_wire_props.c). */
#ifndef CV_WIRE_EQUAL_H
#define CV_WIRE_EQUAL_H

#include "cv_wire.h"

/* 1 if a and b have the same type and fields; the bytes a result's pixels,
 * a chunk's data and a heartbeat's ids borrow are compared by content. */
int cv_test_wire_equal(const cv_wire_msg *a, const cv_wire_msg *b);

#endif
