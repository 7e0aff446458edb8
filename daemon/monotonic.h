/* monotonic.h: wall-clock seconds for the timings daemon/ reports (the
 * pass loop's history, the analysis steps). Internal to daemon/. */
#ifndef CV_MONOTONIC_H
#define CV_MONOTONIC_H

#include <time.h>

static inline double cv__monotonic_seconds(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

#endif
