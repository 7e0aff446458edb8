/* cv_crc32c.h: CRC-32C (Castagnoli), the checksum of wire frames
 * (PROTOCOL.md) and of the coordinator's checkpoints. */
#ifndef CV_CRC32C_H
#define CV_CRC32C_H

#include <stddef.h>
#include <stdint.h>

/* CRC-32C of data[0..len), continuing from crc (start with 0): crc32c(a ||
 * b) = cv_crc32c(cv_crc32c(0, a), b). */
uint32_t cv_crc32c(uint32_t crc, const void *data, size_t len);

/* The same by table, whatever the CPU (cv_crc32c uses the CPU's crc32
 * instruction where there is one); for tests that compare the two. */
uint32_t cv__crc32c_portable(uint32_t crc, const void *data, size_t len);

#endif
