/* progress.c: the terminal progress bar (redrawn at most 10 times a second). */
#include "progress.h"

#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

double cv_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void cv_progress_start(cv_progress *p, const char *label) {
  memset(p, 0, sizeof *p);
  p->enabled = isatty(STDERR_FILENO);
  p->start = cv_now();
  snprintf(p->label, sizeof p->label, "%s", label);
}

int cv_progress_update_cb(void *user, uint64_t done, uint64_t total) {
  cv_progress *p = user;
  if (!p->enabled || total == 0) return 0;
  double now = cv_now();
  if (done < total && now - p->last_draw < 0.1) return 0;
  p->last_draw = now;
  const int width = 30;
  double frac = (double)done / (double)total;
  int filled = (int)(frac * width);
  char bar[64];
  for (int i = 0; i < width; i++) bar[i] = i < filled ? '#' : '.';
  bar[width] = '\0';
  double elapsed = now - p->start;
  double eta = frac > 0.0 ? elapsed * (1.0 - frac) / frac : 0.0;
  fprintf(stderr, "\r%s [%s] %5.1f%%  %.1fs elapsed, %.1fs left ", p->label, bar, 100.0 * frac,
          elapsed, eta);
  fflush(stderr);
  return 0;
}

void cv_progress_finish(cv_progress *p) {
  if (!p->enabled) return;
  fprintf(stderr, "\r%*s\r", 100, "");
  fflush(stderr);
}
