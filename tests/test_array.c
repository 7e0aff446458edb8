/* test_array.c: cv_array_reserve grows by doubling from 8, keeps the
 * contents, and refuses sizes whose bytes would overflow without touching
 * the array. */
#include "cv_array.h"
#include "cv_error.h"
#include "cv_test.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

int main(void) {
  int *items = NULL;
  size_t cap = 0;
  ASSERT_OK(cv_array_reserve((void **)&items, &cap, 0, sizeof *items));
  ASSERT_TRUE(items == NULL && cap == 0);
  for (int i = 0; i < 1000; i++) {
    ASSERT_OK(cv_array_reserve((void **)&items, &cap, (size_t)i + 1, sizeof *items));
    ASSERT_TRUE(cap >= (size_t)i + 1);
    items[i] = i * 3;
  }
  ASSERT_EQ(cap, 1024u); /* 8, 16, ..., 1024 */
  for (int i = 0; i < 1000; i++) ASSERT_EQ(items[i], i * 3);
  int *before = items;
  ASSERT_OK(cv_array_reserve((void **)&items, &cap, 1000, sizeof *items)); /* room already */
  ASSERT_TRUE(items == before);
  /* Counts or sizes that overflow size_t are out of memory, and change nothing. */
  ASSERT_EQ(cv_array_reserve((void **)&items, &cap, SIZE_MAX, sizeof *items), CV_ENOMEM);
  ASSERT_EQ(cv_array_reserve((void **)&items, &cap, SIZE_MAX / 2 + 2, 1), CV_ENOMEM);
  ASSERT_EQ(cv_array_reserve((void **)&items, &cap, 2048, SIZE_MAX / 1024), CV_ENOMEM);
  ASSERT_EQ(cv_array_reserve((void **)&items, &cap, 2048, 0), CV_ENOMEM);
  ASSERT_TRUE(items == before && cap == 1024u);
  for (int i = 0; i < 1000; i++) ASSERT_EQ(items[i], i * 3);
  free(items);
  printf("test_array: all passed\n");
  return 0;
}
