/* inflight.c: the sizing rule of inflight.h.
 *
 * Why seconds per sample: a unit's cost is about proportional to its
 * samples, so a cropped edge tile does not read as a faster worker, and the
 * prediction is the per-sample cost times the typical unit size.
 *
 * Why an exponentially weighted mean with weight 1/2: two numbers of state
 * and no history. The units of one job on one worker cost about the same
 * per sample, so a short memory loses little, while a change of job (or
 * units of two jobs interleaved by the coordinator) must show within a few
 * units, since the queue it sizes is only about a second long: a step to 10x
 * slower units is 94% followed after 4 units. A single odd unit moves the
 * estimate half-way and is half forgotten by the next; a window of the last
 * N would follow a step only linearly, and a median only after N/2 units. */
#include "inflight.h"

#include <math.h>

#define WEIGHT 0.5 /* of the newest unit */

void cv__inflight_init(cv__inflight *f) {
  f->measured = 0;
  f->seconds_per_sample = 0.0;
  f->samples_per_unit = 0.0;
}

void cv__inflight_record(cv__inflight *f, double seconds, uint64_t samples) {
  if (!isfinite(seconds) || !(seconds > 0.0) || samples == 0) return;
  double n = (double)samples, sps = seconds / n;
  if (!(sps > 0.0)) return; /* underflowed: no measure */
  if (!f->measured) {
    f->seconds_per_sample = sps;
    f->samples_per_unit = n;
    f->measured = 1;
    return;
  }
  f->seconds_per_sample += WEIGHT * (sps - f->seconds_per_sample);
  f->samples_per_unit += WEIGHT * (n - f->samples_per_unit);
}

double cv__inflight_unit_seconds(const cv__inflight *f) {
  return f->measured ? f->seconds_per_sample * f->samples_per_unit : 0.0;
}

int cv__inflight_target(const cv__inflight *f) {
  if (!f->measured) return CV__INFLIGHT_MIN;
  double unit = cv__inflight_unit_seconds(f);
  /* Tested before dividing: a unit too short to time is as many as allowed. */
  if (!(unit * (CV__INFLIGHT_MAX - 1) > CV__INFLIGHT_SECONDS)) return CV__INFLIGHT_MAX;
  double want = ceil(CV__INFLIGHT_SECONDS / unit) + 1.0;
  if (want < CV__INFLIGHT_MIN) return CV__INFLIGHT_MIN;
  if (want > CV__INFLIGHT_MAX) return CV__INFLIGHT_MAX;
  return (int)want;
}
