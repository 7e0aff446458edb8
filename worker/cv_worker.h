/* cv_worker.h: what the files of the converge-worker program share (internal,
 * cv__ names): the coordinator link (worker_link.c: connection, handshake,
 * frame I/O), the scene cache (scene_cache.c: scene files by hash, their
 * download, unit scene options, the loaded scene), and the log line
 * (worker_main.c). */
#ifndef CV_WORKER_H
#define CV_WORKER_H

#include "cv_auth.h"
#include "cv_error.h"
#include "cv_render.h"
#include "cv_wire.h"

#include <sodium.h>
#include <stddef.h>
#include <stdint.h>

/* One line "converge-worker: ..." to stderr, written whole (threads may log). */
void cv__log(const char *fmt, ...) __attribute__((format(printf, 1, 2)));

/* Milliseconds of the monotonic clock (worker_link.c). */
uint64_t cv__now_ms(void);

/* ---- worker_link.c ---- */

/* Outcomes of the link calls that are not errors (errors are negative CV_E*). */
enum {
  CV__LINK_AGAIN = 0,   /* nothing more to read now */
  CV__LINK_FRAME = 1,   /* a frame was decoded into the caller's message */
  CV__LINK_EOF = 2,     /* the coordinator closed between frames */
  CV__LINK_TIMEOUT = 3, /* nothing arrived in time */
  CV__LINK_STOPPED = 4, /* the stop descriptor became readable */
};

/* A connection to the coordinator: a non-blocking socket, the frame reader,
 * and whole frames queued for writing. Only one thread touches a link, so
 * frames are appended and written whole and never interleave. Zero it, then
 * cv__link_connect; cv__link_close releases everything. */
typedef struct cv__link {
  int fd; /* -1 when closed */
  cv_wire_reader reader;
  int frame_taken; /* the reader's frame was handed out: drop it before reading on */
  cv_wire_buf out; /* frames queued, out.data[out_at..out.len) not yet written */
  size_t out_at;
  unsigned char in[65536]; /* bytes received, in[in_at..in_len) not yet framed */
  size_t in_at, in_len;
  int eof;
  char peer[300]; /* "HOST:PORT" as given, for messages */
} cv__link;

/* Resolves host (a name, an IPv4 address or an IPv6 one without brackets) and
 * port, and connects to the first address that answers within timeout_ms each.
 * Returns 0 (l is open, non-blocking), or CV_EIO / CV_ENOTFOUND with err. */
int cv__link_connect(cv__link *l, const char *host, const char *port, int timeout_ms,
                     cv_error *err);

/* Encodes msg (borrowed) onto the output queue and writes what the socket
 * takes now. Returns 0, or a CV_E code with err (encoding refused, or the
 * connection failed). */
int cv__link_send(cv__link *l, const cv_wire_msg *msg, cv_error *err);

/* Writes queued output until the socket would block. Returns 0 or CV_EIO. */
int cv__link_flush(cv__link *l, cv_error *err);

/* 1 if output is queued (poll for POLLOUT). */
int cv__link_pending(const cv__link *l);

/* Takes the next whole frame from what has arrived, reading the socket when
 * needed without blocking, and decodes it into msg. Borrowed fields of msg
 * (chunk data) stay valid until the next call. Returns CV__LINK_FRAME,
 * CV__LINK_AGAIN, CV__LINK_EOF, or a negative code with err: a bad frame
 * (CV_EPARSE, CV_ELIMIT, CV_EUNSUPPORTED: answer with ERROR) or a failed or
 * mid-frame-closed connection (CV_EIO). */
int cv__link_read(cv__link *l, cv_wire_msg *msg, cv_error *err);

/* cv__link_read, waiting up to timeout_ms for the frame (and writing queued
 * output meanwhile); stop_fd (-1: none) readable ends the wait with
 * CV__LINK_STOPPED. Also returns CV__LINK_TIMEOUT. */
int cv__link_wait(cv__link *l, cv_wire_msg *msg, int timeout_ms, int stop_fd, cv_error *err);

/* Tries for up to timeout_ms to write what is queued (a last ERROR or BYE),
 * then closes the socket and frees the buffers. Safe on a closed link. */
void cv__link_close(cv__link *l, int timeout_ms);

/* Queues an ERROR frame carrying code and message (cut to the wire limit). */
void cv__link_send_error(cv__link *l, int code, const char *message);

/* Handshake outcomes beyond 0 and the CV_E codes of a failed connection. */
enum {
  CV__HANDSHAKE_FATAL = 1, /* refused, or the coordinator could not prove the secret */
};

/* HELLO, CHALLENGE, AUTH, WELCOME (PROTOCOL.md, Sessions 1-4) within
 * timeout_ms; key borrowed. Returns 0 with *welcome filled; CV__HANDSHAKE_FATAL
 * (already logged: retrying cannot help); CV__LINK_STOPPED; or a negative
 * code with err (the connection failed or the coordinator misbehaved: worth
 * another attempt). */
int cv__link_handshake(cv__link *l, const cv_auth_key *key, uint16_t cores, const char *name,
                       int timeout_ms, int stop_fd, cv_msg_welcome *welcome, cv_error *err);

/* ---- scene_cache.c ---- */

/* Checks a unit's scene entry (PROTOCOL.md, "Scenes"; cv_tar_entry_parse):
 * a plain file name (no '/', not starting with '.'), or "scene.tar/PATH"
 * with every component of PATH checked. Returns 0 or CV_EINVAL with err. */
int cv__entry_check(const char *entry, cv_error *err);

/* A unit's camera override: the scene's camera with its position, the
 * direction to target, and optionally its up and field of view replaced. */
typedef struct cv__unit_camera {
  int set; /* a "camera" object was given */
  float position[3], target[3];
  int has_up, has_fov;
  float up[3], fov; /* fov: vertical, degrees */
} cv__unit_camera;

/* The scene options of a unit, parsed from its JSON text. */
typedef struct cv__unit_options {
  int camera_index;
  cv_environment_kind environment; /* CV_ENV_AUTO, NONE, SKY or CONSTANT */
  float env_color[3];              /* CV_ENV_CONSTANT radiance; default 1 */
  cv__unit_camera camera;
} cv__unit_options;

/* Parses a unit's scene options (borrowed JSON text; "" means none): an
 * object with optional "camera_index" (integer >= 0), "environment"
 * ("auto", "none", "sky" or "constant"), "env_color" ([r, g, b], finite,
 * >= 0; only with "constant") and "camera" ({"position": [x, y, z],
 * "target": [x, y, z], "up": [x, y, z] (optional), "fov": degrees in
 * (0, 180) (optional)}). Returns 0, or CV_EPARSE / CV_EINVAL with err naming
 * the key or the JSON error. */
int cv__unit_options_parse(const char *json, cv__unit_options *out, cv_error *err);

/* Scene files on disk, and the one download in progress (into the blob's
 * path + ".part"). A single-file scene's blob is CACHE/<64 hex of
 * hash>/<entry>; an archive scene's ("scene.tar/PATH") is
 * CACHE/<hex>/scene.tar, extracted once into CACHE/<hex>/files/. The
 * download is main-thread only. */
typedef struct cv__scene_cache {
  char *dir; /* CACHE, owned */
  int downloading;
  unsigned char hash[CV_WIRE_HASH_BYTES];
  uint64_t total, received;
  int fd;
  char *part_path, *final_path; /* owned while downloading */
  crypto_hash_sha256_state sha;
} cv__scene_cache;

/* Creates dir (borrowed, copied) and its parents if missing. Returns 0 or
 * CV_EIO / CV_ENOMEM with err. */
int cv__cache_init(cv__scene_cache *c, const char *dir, cv_error *err);

/* Aborts any download and frees c. */
void cv__cache_free(cv__scene_cache *c);

/* The blob path of a scene (above) into buf (size bytes): the bytes the
 * hash is of. The entry must have passed cv__entry_check. Returns 0 or
 * CV_ELIMIT. */
int cv__cache_path(const char *dir, const unsigned char hash[CV_WIRE_HASH_BYTES], const char *entry,
                   char *buf, size_t size);

/* 1 if the scene's blob is cached with the expected size, else 0. */
int cv__cache_has(const cv__scene_cache *c, const unsigned char hash[CV_WIRE_HASH_BYTES],
                  const char *entry, uint64_t bytes);

/* The file to load for a cached scene into path (size bytes): the blob of
 * a single-file scene; for an archive scene CACHE/<hex>/files/PATH, after
 * extracting the blob there if not done yet (cv_tar_extract into a fresh
 * folder, renamed to files/ when complete, so files/ is whole or absent).
 * Render thread; no download of the same hash may be in progress. Returns
 * 0, or the extraction's CV_E code with err. */
int cv__cache_scene_file(const char *dir, const unsigned char hash[CV_WIRE_HASH_BYTES],
                         const char *entry, char *path, size_t size, cv_error *err);

/* Starts receiving a scene of total bytes into its blob path + ".part".
 * Returns 0, or CV_EIO / CV_ENOMEM with err. */
int cv__cache_begin(cv__scene_cache *c, const unsigned char hash[CV_WIRE_HASH_BYTES],
                    const char *entry, uint64_t total, cv_error *err);

/* Takes one SCENE_CHUNK (borrowed) of the download: it must name the scene
 * being received, its size, and continue at the next offset. When the last
 * byte has come, checks the SHA-256, syncs, renames into place and sets
 * *done. Returns 0; CV_EPARSE with err for a chunk out of place or bytes that
 * do not hash to the scene's hash (both protocol errors; the download is
 * dropped); CV_EIO with err if the file cannot be written. */
int cv__cache_chunk(cv__scene_cache *c, const cv_msg_scene_chunk *chunk, int *done, cv_error *err);

/* Drops the download in progress, if any, and its .part file. */
void cv__cache_abort(cv__scene_cache *c);

/* The scene the render thread holds: loaded once per (hash, entry,
 * camera_index, environment, env_color) and kept for the next units of the
 * same scene; a unit with another camera override only changes its camera.
 * Zero-initialise; one thread. */
typedef struct cv__loaded_scene {
  int valid; /* key below names a scene, or a failed load */
  unsigned char hash[CV_WIRE_HASH_BYTES];
  char entry[CV_WIRE_ENTRY_MAX + 1];
  cv__unit_options options; /* of the load; .camera: the override applied now */
  cv_scene *scene;          /* NULL if the load failed */
  cv_camera file_camera;    /* the scene's own camera, before any override */
  cv_error failure;
} cv__loaded_scene;

/* Errors of cv__loaded_scene_get beyond the load's own. */
enum {
  CV__SCENE_CAMERA_FAILED = 1, /* loaded, but the unit's camera is degenerate (err says why) */
};

/* The scene for a unit, loading it from the cache dir (borrowed) if the key
 * differs from the one held (which is freed first), with the unit's camera
 * override (options->camera) applied, or the scene's own camera if none. A
 * built-in scene arrives as NAME.builtin holding NAME. *out is borrowed from
 * ls. Returns 0; the load's CV_E code with err (remembered: the same key
 * fails again at once); or CV__SCENE_CAMERA_FAILED with err (a camera that
 * forms no view, such as one looking along the scene's up; the scene stays
 * loaded for the next unit). */
int cv__loaded_scene_get(cv__loaded_scene *ls, const char *cache_dir,
                         const unsigned char hash[CV_WIRE_HASH_BYTES], const char *entry,
                         const cv__unit_options *options, int threads, const cv_scene **out,
                         cv_error *err);

void cv__loaded_scene_free(cv__loaded_scene *ls);

#endif
