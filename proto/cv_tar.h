/* cv_tar.h: a small, strict reader of tar archives held in memory (POSIX
 * ustar, pax and GNU tar as Debian's `tar cf` writes them), its safe
 * extractor, and the scene rules built on it: which file of an archive is
 * the scene, and how a scene entry on the wire names it (PROTOCOL.md,
 * "Scenes").
 *
 * Accepted: regular files ('0', NUL, '7') and folders ('5'); pax extended
 * headers ('x': "path" and "size" are used, times, owners, "SCHILY.*" and
 * "LIBARCHIVE.*" records ignored; 'g': ignored unless it sets a path or
 * size); GNU long names ('L'). Refused, naming the member: hard links,
 * symbolic links, devices, FIFOs, GNU sparse files and long link names,
 * multi-volume and unknown types, V7 headers without the ustar magic, a bad
 * header checksum, sizes that run past the archive's end, a missing
 * end-of-archive block, and member paths that are absolute, climb out
 * ("..", or a "." after the start), have empty components, backslashes,
 * control bytes or NUL, or are longer or deeper than the limits. A leading
 * "./" (from `tar cf x.tar -C dir .`) is dropped, and the bare "./" folder
 * is skipped. */
#ifndef CV_TAR_H
#define CV_TAR_H

#include "cv_error.h"

#include <stddef.h>
#include <stdint.h>

/* Bytes of a member path after normalisation: "scene.tar/" + path must fit
 * a wire scene entry (CV_WIRE_ENTRY_MAX, 255). */
#define CV_TAR_PATH_MAX 245

/* Limits on one archive. Every field 0 means "the default". */
typedef struct cv_tar_limits {
  uint64_t max_bytes;   /* sum of the file sizes; default: no limit beyond the archive's size */
  uint32_t max_members; /* files and folders; default 10000 */
  uint32_t max_depth;   /* path components; default 32 */
  uint32_t max_path;    /* bytes of a path, <= CV_TAR_PATH_MAX (the default) */
} cv_tar_limits;

typedef enum cv_tar_kind { CV_TAR_FILE, CV_TAR_DIR } cv_tar_kind;

/* One member. data is borrowed from the archive. */
typedef struct cv_tar_member {
  uint32_t index; /* 1-based, as `tar tf` lists them */
  cv_tar_kind kind;
  char path[CV_TAR_PATH_MAX + 1]; /* no leading "./", no trailing '/' */
  uint32_t depth;                 /* components of path */
  uint64_t size;                  /* 0 for a folder */
  const unsigned char *data;      /* size bytes, borrowed */
  size_t header_offset;           /* of its (first) header, for messages */
} cv_tar_member;

/* Walks an archive's members in order. Zero-initialise, then
 * cv_tar_reader_init; nothing to free. */
typedef struct cv_tar_reader {
  const unsigned char *data; /* borrowed */
  size_t len, at;
  cv_tar_limits lim;
  uint32_t members;
  uint64_t bytes;
  int done;
} cv_tar_reader;

/* Starts reading data[0..len) (borrowed: it must outlive the reader). lim
 * is copied; NULL means the defaults. */
void cv_tar_reader_init(cv_tar_reader *r, const void *data, size_t len, const cv_tar_limits *lim);

/* The next member into *m: returns 1 with *m filled, 0 at the end of the
 * archive (its zero blocks seen, nothing but zeros after them), or a
 * negative CV_E code (CV_EPARSE, CV_ELIMIT, CV_EUNSUPPORTED) with err saying
 * which member and why ("tar member 3 '../etc/passwd': path climbs out of
 * the archive ('..')"; err->offset is its header's byte offset). After an
 * error or the end, it keeps returning the same. */
int cv_tar_next(cv_tar_reader *r, cv_tar_member *m, cv_error *err);

/* Checks the whole archive (every header, path and limit) without writing
 * anything. Returns 0 or cv_tar_next's error. */
int cv_tar_check(const void *data, size_t len, const cv_tar_limits *lim, cv_error *err);

/* Extracts the archive under the existing folder dir (borrowed), checking
 * it whole first so a bad archive writes nothing. Files are created with
 * O_CREAT | O_EXCL | O_NOFOLLOW, mode 0600, folders 0700, each opened
 * relative to its parent's descriptor with O_NOFOLLOW: nothing lands
 * outside dir, a symbolic link already there is never followed, and a path
 * that exists already (twice in the archive, or present in dir) is refused.
 * Files are written and synced; on failure what was written stays (the
 * caller extracts into a fresh folder and removes it). Returns 0, a
 * cv_tar_next error, CV_EIO or CV_EINVAL (with err naming the member). */
int cv_tar_extract(const void *data, size_t len, const char *dir, const cv_tar_limits *lim,
                   cv_error *err);

/* Removes dir and everything under it without following symbolic links
 * (for undoing a failed extraction). Returns 0, or CV_EIO with err; a
 * missing dir is not an error. */
int cv_tar_remove_tree(const char *dir, cv_error *err);

/* ---- scenes ---- */

/* The archive's scene file: the one .gltf, .glb or .obj (any case) with the
 * fewest path components; files under a component starting with '.' (such
 * as macOS "._x.obj" companions) are not candidates. Writes its path in the
 * archive to entry_out (size bytes). Checks the whole archive as
 * cv_tar_check does (lim: NULL for the defaults). Returns 0; CV_ENOTFOUND
 * for none ("the archive has no scene file (.gltf, .glb or .obj)");
 * CV_EINVAL for a tie at that depth ("the archive has several scene files
 * at the top: a.obj, b.gltf"); CV_ELIMIT if entry_out is too small; or the
 * archive's error. */
int cv_tar_scene_entry(const void *data, size_t len, const cv_tar_limits *lim, char *entry_out,
                       size_t size, cv_error *err);

/* The name an archive scene's bytes have in a scene entry, and its prefix. */
#define CV_TAR_SCENE_ARCHIVE "scene.tar"
#define CV_TAR_SCENE_PREFIX CV_TAR_SCENE_ARCHIVE "/"

/* Checks a scene entry of the wire and says what it names. An entry without
 * '/' is a single file: a plain name, not starting with '.' (*inner =
 * NULL). An entry "scene.tar/PATH" is an archive scene: the scene's bytes
 * are a tar and PATH, a member path as cv_tar_next accepts it (each
 * component checked), is its scene file; *inner points at PATH inside entry
 * (borrowed). Anything else is CV_EINVAL with err. inner may be NULL. */
int cv_tar_entry_parse(const char *entry, const char **inner, cv_error *err);

#endif
