/* cv_array.h: room for one more item in a growable array.
 *
 * Many small tables (jobs, leases, workers, strikes) grow one item at a
 * time; doubling keeps that amortised O(1), and the overflow checks live in
 * one place instead of at every call. */
#ifndef CV_ARRAY_H
#define CV_ARRAY_H

#include <stddef.h>

/* Makes *items (an array of elem_size-byte items with room for *cap) hold
 * at least need items, doubling from 8. *items and *cap change only on
 * success. Returns 0, or CV_ENOMEM (also when the bytes would overflow). */
int cv_array_reserve(void **items, size_t *cap, size_t need, size_t elem_size);

#endif
