/* array.c: cv_array_reserve (cv_array.h). */
#include "cv_array.h"

#include "cv_error.h"

#include <stdint.h>
#include <stdlib.h>

int cv_array_reserve(void **items, size_t *cap, size_t need, size_t elem_size) {
  if (need <= *cap) return CV_OK;
  if (elem_size == 0) return CV_ENOMEM;
  size_t c = *cap ? *cap : 8;
  while (c < need) {
    if (c > SIZE_MAX / 2) return CV_ENOMEM;
    c *= 2;
  }
  if (c > SIZE_MAX / elem_size) return CV_ENOMEM;
  void *grown = realloc(*items, c * elem_size);
  if (!grown) return CV_ENOMEM;
  *items = grown;
  *cap = c;
  return CV_OK;
}
