/* state_lock.c: cv_state_lock (cv_state_lock.h). */
#include "cv_state_lock.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <unistd.h>

int cv_state_lock(const char *dir, int *fd, cv_error *err) {
  *fd = -1;
  char path[4200];
  if (snprintf(path, sizeof path, "%s/lock", dir) >= (int)sizeof path)
    return cv_error_set(err, CV_EINVAL, dir, 0, "the state folder's path is too long");
  int f = open(path, O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (f < 0) return cv_error_set(err, CV_EIO, path, 0, "cannot open: %s", strerror(errno));
  if (flock(f, LOCK_EX | LOCK_NB) != 0) {
    int e = errno;
    char text[32] = "";
    ssize_t n = e == EWOULDBLOCK ? pread(f, text, sizeof text - 1, 0) : -1;
    close(f);
    if (e != EWOULDBLOCK) return cv_error_set(err, CV_EIO, path, 0, "cannot lock: %s", strerror(e));
    text[n > 0 ? n : 0] = '\0';
    long pid = strtol(text, NULL, 10);
    return cv_error_set(err, CV_EINVAL, dir, 0,
                        "the state folder is in use by another converged (pid %ld); one "
                        "coordinator per state folder",
                        pid);
  }
  /* The pid is for the message above and for people; the lock is the flock. */
  char text[32];
  int len = snprintf(text, sizeof text, "%ld\n", (long)getpid());
  if (ftruncate(f, 0) != 0 || pwrite(f, text, (size_t)len, 0) != len) {
    int e = errno;
    close(f);
    return cv_error_set(err, CV_EIO, path, 0, "cannot write the pid: %s", strerror(e));
  }
  *fd = f;
  return CV_OK;
}
