/* cv_state_lock.h: one coordinator per state folder.
 *
 * sqlite in WAL mode lets several processes open the database, and the
 * checkpoints and outputs are plain files, so two daemons started on one
 * --state (a second systemd instance, a test run beside a service) would
 * both resume the same jobs and overwrite each other's files. An exclusive
 * flock(2) on STATE/lock, held for the process's life and released by the
 * kernel however it ends (SIGKILL too), makes the second one refuse. */
#ifndef CV_STATE_LOCK_H
#define CV_STATE_LOCK_H

#include "cv_error.h"

/* Takes the lock on dir/lock (created 0600, the holder's pid written in
 * it), returning its descriptor in *fd: keep it open while the process
 * runs. CV_EINVAL (with err saying which pid holds it) when another
 * process has it, CV_EIO when the file cannot be opened or locked. */
int cv_state_lock(const char *dir, int *fd, cv_error *err);

#endif
