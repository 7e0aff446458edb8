/* files.c: shared file-system steps (cv_files.h). */
#include "cv_files.h"

#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

void cv_sync_parent_folder(const char *path) {
  char dir[PATH_MAX];
  if (snprintf(dir, sizeof dir, "%s", path) >= (int)sizeof dir) return;
  char *slash = strrchr(dir, '/');
  const char *folder = ".";
  if (slash == dir)
    folder = "/";
  else if (slash) {
    *slash = '\0';
    folder = dir;
  }
  int fd = open(folder, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  (void)fsync(fd);
  close(fd);
}
