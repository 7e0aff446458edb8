/* progress.h: a one-line progress bar on stderr, drawn only on a terminal. */
#ifndef CV_PROGRESS_H
#define CV_PROGRESS_H

#include <stdint.h>

typedef struct cv_progress {
  int enabled;  /* stderr is a terminal */
  double start; /* monotonic seconds */
  double last_draw;
  char label[64];
} cv_progress;

/* Monotonic clock in seconds. */
double cv_now(void);

void cv_progress_start(cv_progress *p, const char *label);

/* Matches cv_render_progress_cb; never cancels. */
int cv_progress_update_cb(void *user, uint64_t done, uint64_t total);

/* Clears the bar line. */
void cv_progress_finish(cv_progress *p);

#endif
