/* tar_write.h: a scene folder as the tar archive `converge submit` uploads
 * (POST /api/scenes). The archive is deterministic, so the same folder
 * always gives the same bytes and so the same scene hash: the folder's
 * regular files only (no folder members: the server creates folders from
 * the paths), recursively, sorted by path bytes, each in a POSIX ustar
 * header with mode 0644, uid and gid 0, no owner names and mtime 0, paths
 * relative to the folder; paths over 100 bytes use the ustar prefix field.
 * It is produced piece by piece while it is sent, so a folder of hundreds
 * of MB is never held in memory.
 *
 * Refused, naming the path: symbolic links and anything else that is not a
 * regular file or a folder (nothing is skipped silently); paths ustar cannot
 * hold or the server's tar reader refuses (over CV_TAR_PATH_MAX bytes,
 * deeper than CV_TAR_WRITE_MAX_DEPTH, a last component over 100 bytes);
 * files of 8 GiB or more; more than CV_TAR_WRITE_MAX_FILES files. */
#ifndef CV_TAR_WRITE_H
#define CV_TAR_WRITE_H

#include "cv_error.h"

#include <stddef.h>
#include <stdint.h>

/* The server's tar limits (proto/tar.c defaults), checked before uploading. */
#define CV_TAR_WRITE_MAX_FILES 10000
#define CV_TAR_WRITE_MAX_DEPTH 32

typedef struct cv_tar_writer cv_tar_writer;

/* Lists the files under dir (borrowed; a symbolic link to a folder is
 * followed for dir itself only) and sizes the archive. *out is new
 * (cv_tar_writer_free). Returns 0, or CV_EINVAL (a refused file or path),
 * CV_ELIMIT (too many files), CV_EIO (an unreadable folder), CV_ENOMEM,
 * with err naming the path. */
int cv_tar_writer_open(const char *dir, cv_tar_writer **out, cv_error *err);

/* The archive's exact length in bytes (Content-Length). */
uint64_t cv_tar_writer_size(const cv_tar_writer *w);

/* How many files it holds, and their bytes. */
size_t cv_tar_writer_files(const cv_tar_writer *w);
uint64_t cv_tar_writer_file_bytes(const cv_tar_writer *w);

/* The path of file i (0 <= i < files) in the archive, in archive order;
 * borrowed, valid until cv_tar_writer_free. */
const char *cv_tar_writer_path(const cv_tar_writer *w, size_t i);

/* The next up to n bytes of the archive into buf. Returns how many (0 only
 * at its end, after cv_tar_writer_size bytes in all), or CV_EIO with err
 * when a file cannot be read or its size changed since cv_tar_writer_open
 * (the archive would not match its length). */
long long cv_tar_writer_read(cv_tar_writer *w, void *buf, size_t n, cv_error *err);

/* Closes what it holds open. NULL is allowed. */
void cv_tar_writer_free(cv_tar_writer *w);

/* The whole archive of dir in memory: *data is new (free), *len bytes.
 * Errors as cv_tar_writer_open and cv_tar_writer_read. */
int cv_tar_write_folder(const char *dir, unsigned char **data, size_t *len, cv_error *err);

#endif
