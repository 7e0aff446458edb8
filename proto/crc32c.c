/* crc32c.c: CRC-32C (cv_crc32c.h), table-driven: ~1 GB/s is plenty next
 * to the network and the disk it guards. */
#include "cv_crc32c.h"

/* The table of the reflected Castagnoli polynomial, built on first use
 * (racing first uses write the same values; read-only afterwards). */
static uint32_t table[256];
static int table_ready;

uint32_t cv_crc32c(uint32_t crc, const void *data, size_t len) {
  if (!__atomic_load_n(&table_ready, __ATOMIC_ACQUIRE)) {
    for (uint32_t i = 0; i < 256; i++) {
      uint32_t c = i;
      for (int k = 0; k < 8; k++) c = (c >> 1) ^ (0x82F63B78u & (0u - (c & 1u)));
      table[i] = c;
    }
    __atomic_store_n(&table_ready, 1, __ATOMIC_RELEASE);
  }
  const unsigned char *p = data;
  crc = ~crc;
  for (size_t i = 0; i < len; i++) crc = table[(crc ^ p[i]) & 0xFFu] ^ (crc >> 8);
  return ~crc;
}
