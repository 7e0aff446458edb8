/* daemon_log.c: converged's log line (daemon_log.h). */
#include "daemon_log.h"

#include <stdarg.h>
#include <stdio.h>

void cv__daemon_log(const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  fprintf(stderr, "converged: ");
  vfprintf(stderr, fmt, ap);
  fputc('\n', stderr);
  va_end(ap);
}
