/* cv_files.h: file-system steps shared by whatever writes files that must
 * survive a crash (key files, checkpoints, cached scenes). */
#ifndef CV_FILES_H
#define CV_FILES_H

/* Syncs the folder holding path (borrowed), so a file just created or
 * renamed into it survives a crash. Best effort: some file systems refuse
 * fsync on a folder, and nothing is reported. */
void cv_sync_parent_folder(const char *path);

#endif
