/* crc32c.c: CRC-32C (cv_crc32c.h). The SSE4.2 crc32 instruction where the
 * CPU has it (x86-64: chosen once at run time), else a table: the table ran
 * at about 1 GB/s and was half of the coordinator's time taking in results
 * (perf on bench_ingest); the instruction is many times that. */
#include "cv_crc32c.h"

#include <string.h>

/* The table of the reflected Castagnoli polynomial, built on first use
 * (racing first uses write the same values; read-only afterwards). */
static uint32_t table[256];
static int table_ready;

uint32_t cv__crc32c_portable(uint32_t crc, const void *data, size_t len) {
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

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <nmmintrin.h>

__attribute__((target("sse4.2"))) static uint32_t crc32c_sse42(uint32_t crc, const void *data,
                                                                size_t len) {
  const unsigned char *p = data;
  uint64_t c = ~crc;
  for (; len && ((uintptr_t)p & 7u); len--) c = _mm_crc32_u8((uint32_t)c, *p++);
  for (; len >= 8; len -= 8, p += 8) {
    uint64_t word;
    memcpy(&word, p, sizeof word); /* aligned by now; memcpy keeps it defined */
    c = _mm_crc32_u64(c, word);
  }
  for (; len; len--) c = _mm_crc32_u8((uint32_t)c, *p++);
  return ~(uint32_t)c;
}

uint32_t cv_crc32c(uint32_t crc, const void *data, size_t len) {
  static int has_sse42 = -1;
  int has = __atomic_load_n(&has_sse42, __ATOMIC_RELAXED);
  if (has < 0) {
    __builtin_cpu_init();
    has = __builtin_cpu_supports("sse4.2") ? 1 : 0;
    __atomic_store_n(&has_sse42, has, __ATOMIC_RELAXED);
  }
  return has ? crc32c_sse42(crc, data, len) : cv__crc32c_portable(crc, data, len);
}
#else
uint32_t cv_crc32c(uint32_t crc, const void *data, size_t len) {
  return cv__crc32c_portable(crc, data, len);
}
#endif
