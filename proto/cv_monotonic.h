/* cv_monotonic.h: wall-clock seconds on the monotonic clock, for the
 * timings the analysis library and the coordinator report (the pass loop's
 * history, the analysis steps, slow loop rounds). Header-only. */
#ifndef CV_MONOTONIC_H
#define CV_MONOTONIC_H

#include <time.h>

static inline double cv__monotonic_seconds(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

#endif
