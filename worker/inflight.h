/* inflight.h: how many units the converge-worker holds at once (internal,
 * cv__ names). Units are fixed by the coordinator (a function of job and
 * pass, so merges are bit-identical), so a worker sizes the work it holds by
 * their count: enough units for about CV__INFLIGHT_SECONDS of rendering on
 * this worker, plus the one rendering now, from a smoothed measure of its
 * seconds per sample. Pure: no I/O, no clock, no threads. */
#ifndef CV_INFLIGHT_H
#define CV_INFLIGHT_H

#include <stdint.h>

#define CV__INFLIGHT_MIN 2       /* one renders, the next waits: also before any measurement */
#define CV__INFLIGHT_MAX 64      /* well within HEARTBEAT's 256 ids */
#define CV__INFLIGHT_SECONDS 1.0 /* of queued work, besides the unit rendering */

/* The estimate. Zero it (or cv__inflight_init); one thread. */
typedef struct cv__inflight {
  int measured;              /* a unit has been recorded */
  double seconds_per_sample; /* smoothed, of this worker on the units it gets */
  double samples_per_unit;   /* smoothed, of the units it gets */
} cv__inflight;

void cv__inflight_init(cv__inflight *f);

/* Records a unit rendered in seconds of wall time (the render, not the scene
 * load) for samples (tile pixels x samples per pixel). A time that is not
 * finite and > 0, or zero samples, is ignored: it says nothing of speed. */
void cv__inflight_record(cv__inflight *f, double seconds, uint64_t samples);

/* The seconds a unit is predicted to take; 0 before any measurement. */
double cv__inflight_unit_seconds(const cv__inflight *f);

/* The units to hold (rendering, waiting, or requested and not yet
 * assigned): CV__INFLIGHT_MIN before any measurement, else
 * ceil(CV__INFLIGHT_SECONDS / unit seconds) + 1 clamped to
 * [CV__INFLIGHT_MIN, CV__INFLIGHT_MAX]. */
int cv__inflight_target(const cv__inflight *f);

#endif
