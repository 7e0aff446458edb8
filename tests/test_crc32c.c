/* test_crc32c.c: CRC-32C against its check value, and the CPU path (SSE4.2
 * crc32 where the machine has it) equal to the table for every length and
 * alignment, and when continued piece by piece. */
#include "cv_crc32c.h"
#include "cv_test.h"

#include <stdio.h>
#include <string.h>

int main(void) {
  /* The check value of the Castagnoli CRC (RFC 3720, B.4; the "123456789"
   * convention). */
  ASSERT_EQ(cv_crc32c(0, "123456789", 9), 0xE3069283u);
  ASSERT_EQ(cv__crc32c_portable(0, "123456789", 9), 0xE3069283u);
  ASSERT_EQ(cv_crc32c(0, "", 0), 0u);
  /* 32 bytes of zeros, of 0xFF (RFC 3720 B.4). */
  unsigned char zeros[32] = {0}, ones[32];
  memset(ones, 0xFF, sizeof ones);
  ASSERT_EQ(cv_crc32c(0, zeros, 32), 0x8A9136AAu);
  ASSERT_EQ(cv_crc32c(0, ones, 32), 0x62A8AB43u);
  static unsigned char buf[4096 + 16];
  uint64_t x = 0x9E3779B97F4A7C15ull;
  for (size_t i = 0; i < sizeof buf; i++) {
    x ^= x << 13;
    x ^= x >> 7;
    x ^= x << 17;
    buf[i] = (unsigned char)x;
  }
  for (size_t offset = 0; offset < 16; offset++)
    for (size_t len = 0; len <= 1100; len += 1 + len / 64)
      ASSERT_EQ(cv_crc32c(0, buf + offset, len), cv__crc32c_portable(0, buf + offset, len));
  uint32_t whole = cv_crc32c(0, buf, 4096), pieces = 0;
  for (size_t at = 0, step = 1; at < 4096; at += step, step = step * 3 % 97 + 1)
    pieces = cv_crc32c(pieces, buf + at, at + step > 4096 ? 4096 - at : step);
  ASSERT_EQ(pieces, whole);
  printf("test_crc32c: all passed\n");
  return 0;
}
