/* cv_wire.h: the coordinator-worker wire protocol (PROTOCOL.md): frames,
 * messages, and the compact moment pixels units travel in. One encoder and
 * one decoder, used by both sides; no sockets here (the caller moves bytes).
 *
 * A frame is a 16-byte header (magic, version, type, payload length, CRC-32C
 * of header and payload) and a payload. Every length and count is checked
 * against a limit before anything is allocated: the header against the
 * type's payload limit, each field against its own. Decoded messages borrow
 * from the frame's payload (strings are copied into fixed arrays; pixel and
 * scene bytes are borrowed pointers, valid while the frame is). */
#ifndef CV_WIRE_H
#define CV_WIRE_H

#include "cv_error.h"
#include "cv_moments.h"

#include <stddef.h>
#include <stdint.h>

#define CV_WIRE_MAGIC "CVRG"
#define CV_WIRE_VERSION 2
#define CV_WIRE_HEADER_BYTES 16

#define CV_WIRE_NONCE_BYTES 32
#define CV_WIRE_MAC_BYTES 32
#define CV_WIRE_HASH_BYTES 32    /* SHA-256 of a scene archive */
#define CV_WIRE_NAME_MAX 64      /* bytes of a worker name, no NUL */
#define CV_WIRE_TEXT_MAX 255     /* bytes of a reason or error message */
#define CV_WIRE_OPTIONS_MAX 4096 /* bytes of a unit's scene options (JSON text) */
#define CV_WIRE_ENTRY_MAX 255    /* bytes of the scene's main file path in its archive */
#define CV_WIRE_MAX_HEARTBEAT_UNITS 256
#define CV_WIRE_MAX_TILE_PIXELS (256u * 256u)
#define CV_WIRE_MAX_IMAGE_SIDE 16384
#define CV_WIRE_MAX_CHUNK (1u << 20)   /* scene bytes per SCENE_CHUNK */
#define CV_WIRE_MAX_SCENE (1ull << 31) /* bytes of one scene archive */
#define CV_WIRE_MAX_SPP (1u << 24)     /* sample index bound of a unit */

/* Bytes per pixel of a unit result: n and rejected (2 x u32), colour mean
 * and M2 (6 x f32), feature means and M2 (14 x f32). */
#define CV_WIRE_PIXEL_BYTES (8 + 4 * (6 + 2 * CV_FEATURE_COUNT))

typedef enum cv_wire_type {
  CV_MSG_HELLO = 1,          /* worker -> coordinator: who, cores, client nonce */
  CV_MSG_CHALLENGE = 2,      /* coordinator -> worker: server nonce */
  CV_MSG_AUTH = 3,           /* worker: MAC over both nonces */
  CV_MSG_WELCOME = 4,        /* coordinator: accepted, its own MAC, timings */
  CV_MSG_REFUSED = 5,        /* coordinator: not accepted, why */
  CV_MSG_UNIT_REQUEST = 6,   /* worker: free slots */
  CV_MSG_UNIT_ASSIGN = 7,    /* coordinator: one unit (tile x sample range) */
  CV_MSG_UNIT_RESULT = 8,    /* worker: the unit's moments */
  CV_MSG_UNIT_CANCEL = 9,    /* coordinator: drop a unit */
  CV_MSG_HEARTBEAT = 10,     /* worker: alive, and the units it holds */
  CV_MSG_SCENE_REQUEST = 11, /* worker: send me the scene of this hash */
  CV_MSG_SCENE_CHUNK = 12,   /* coordinator: a piece of it */
  CV_MSG_ERROR = 13,         /* either side: a protocol error, then close */
  CV_MSG_BYE = 14,           /* either side: closing cleanly */
  CV_MSG_UNIT_FAILED = 15,   /* worker: this unit cannot be rendered here, why */
  CV_MSG_TYPE_MAX = 15,
} cv_wire_type;

/* Static name of a message type ("HELLO"), "?" if unknown. */
const char *cv_wire_type_name(uint32_t type);

/* Copies text into a message's text field (CV_WIRE_TEXT_MAX + 1 bytes),
 * cut to fit before a UTF-8 continuation byte, never inside a character:
 * a reason longer than the wire allows still arrives as valid text. */
void cv_wire_text_copy(char dst[CV_WIRE_TEXT_MAX + 1], const char *text);

/* The largest payload a frame of this type may carry, 0 for an unknown
 * type. */
uint32_t cv_wire_payload_limit(uint32_t type);

/* ---- messages ---- */

typedef struct cv_msg_hello {
  uint16_t cores;
  unsigned char client_nonce[CV_WIRE_NONCE_BYTES];
  char name[CV_WIRE_NAME_MAX + 1];
} cv_msg_hello;

typedef struct cv_msg_welcome {
  uint64_t worker_id;
  uint32_t heartbeat_ms; /* send a HEARTBEAT at least this often */
  uint32_t lease_ms;     /* a unit not heartbeated for this long is handed out again */
  unsigned char mac[CV_WIRE_MAC_BYTES]; /* the coordinator's proof of the secret */
} cv_msg_welcome;

typedef struct cv_msg_unit_assign {
  uint64_t unit_id, job_id;
  unsigned char scene_hash[CV_WIRE_HASH_BYTES];
  uint64_t scene_bytes;
  char scene_entry[CV_WIRE_ENTRY_MAX + 1];     /* main file inside the archive */
  char scene_options[CV_WIRE_OPTIONS_MAX + 1]; /* JSON text: camera, environment */
  uint32_t width, height;                      /* full image */
  uint32_t x0, y0, tile_w, tile_h;             /* the tile, inside the image */
  uint32_t spp_begin, spp_end;                 /* samples [begin, end) of every pixel */
  uint64_t seed;
  uint16_t max_depth, rr_start_depth;
  uint8_t strategy;
} cv_msg_unit_assign;

typedef struct cv_msg_unit_result {
  uint64_t unit_id;
  uint32_t x0, y0, tile_w, tile_h;
  uint32_t spp_begin, spp_end;
  float seconds;               /* render time on the worker */
  const unsigned char *pixels; /* borrowed: tile_w * tile_h * CV_WIRE_PIXEL_BYTES */
} cv_msg_unit_result;

typedef struct cv_msg_heartbeat {
  uint32_t count;
  uint64_t unit_ids[CV_WIRE_MAX_HEARTBEAT_UNITS];
} cv_msg_heartbeat;

typedef struct cv_msg_scene_chunk {
  unsigned char hash[CV_WIRE_HASH_BYTES];
  uint64_t total, offset;
  uint32_t length;
  const unsigned char *data; /* borrowed: length bytes */
} cv_msg_scene_chunk;

typedef struct cv_msg_error {
  int32_t code; /* a CV_E* code */
  char message[CV_WIRE_TEXT_MAX + 1];
} cv_msg_error;

/* A unit the worker cannot render (its scene does not load, its camera is
 * refused, the render fails): the session goes on, the unit goes back to
 * the coordinator, which fails the job after a few of these. */
typedef struct cv_msg_unit_failed {
  uint64_t unit_id;
  int32_t code; /* a CV_E* code: negative */
  char message[CV_WIRE_TEXT_MAX + 1];
} cv_msg_unit_failed;

/* One message of any type. */
typedef struct cv_wire_msg {
  uint32_t type; /* cv_wire_type */
  union {
    cv_msg_hello hello;
    unsigned char challenge_nonce[CV_WIRE_NONCE_BYTES]; /* CHALLENGE */
    unsigned char auth_mac[CV_WIRE_MAC_BYTES];          /* AUTH */
    cv_msg_welcome welcome;
    char refused_reason[CV_WIRE_TEXT_MAX + 1]; /* REFUSED */
    uint16_t request_slots;                    /* UNIT_REQUEST */
    cv_msg_unit_assign assign;
    cv_msg_unit_result result;
    uint64_t cancel_unit_id; /* UNIT_CANCEL */
    cv_msg_heartbeat heartbeat;
    unsigned char scene_request_hash[CV_WIRE_HASH_BYTES]; /* SCENE_REQUEST */
    cv_msg_scene_chunk chunk;
    cv_msg_error error;
    cv_msg_unit_failed unit_failed;
  } u; /* BYE has no body */
} cv_wire_msg;

/* ---- encoding ---- */

/* A growable byte buffer. Zero-initialise; cv_wire_buf_free releases. */
typedef struct cv_wire_buf {
  unsigned char *data;
  size_t len, cap;
} cv_wire_buf;

void cv_wire_buf_free(cv_wire_buf *b);

/* Appends one whole frame (header and payload) of msg to out, after
 * checking every field against its limit (the sender refuses what the
 * receiver would). Returns 0, CV_EINVAL/CV_ELIMIT (with err) or CV_ENOMEM. */
int cv_wire_encode(const cv_wire_msg *msg, cv_wire_buf *out, cv_error *err);

/* ---- decoding ---- */

typedef struct cv_wire_header {
  uint32_t version, type, length, crc;
} cv_wire_header;

/* Parses and checks the 16 header bytes: magic, version, known type,
 * length within the type's limit. Returns 0, CV_EPARSE, CV_EUNSUPPORTED or
 * CV_ELIMIT (with err). The CRC is checked with the payload. */
int cv_wire_header_decode(const unsigned char bytes[CV_WIRE_HEADER_BYTES], cv_wire_header *out,
                          cv_error *err);

/* Incremental frame reader for a byte stream: push bytes as they arrive,
 * take whole frames. Zero-initialise; cv_wire_reader_free releases. */
typedef struct cv_wire_reader {
  unsigned char head[CV_WIRE_HEADER_BYTES];
  size_t head_len;
  cv_wire_header header;
  unsigned char *payload; /* allocated once the header is valid */
  size_t payload_len;
  int ready; /* a whole, checked frame is in header/payload */
} cv_wire_reader;

/* Consumes bytes from data[0..len) into r until a frame is complete;
 * *used says how many were taken (the rest belong to later frames).
 * Returns 1 when a frame is ready (read it from r->header and r->payload,
 * then call cv_wire_reader_next), 0 when more bytes are needed, or a
 * negative code (with err) for a bad header or checksum: the stream is
 * then unusable and should be closed. */
int cv_wire_reader_push(cv_wire_reader *r, const unsigned char *data, size_t len, size_t *used,
                        cv_error *err);

/* Drops the ready frame so the next one can be read. */
void cv_wire_reader_next(cv_wire_reader *r);

void cv_wire_reader_free(cv_wire_reader *r);

/* Decodes the payload of a checked frame of the given type into msg
 * (borrowing from payload, see above). Every field is range-checked; a
 * payload shorter or longer than its fields is refused. Returns 0,
 * CV_EPARSE or CV_ELIMIT (with err naming the message and field). */
int cv_wire_decode(uint32_t type, const unsigned char *payload, size_t len, cv_wire_msg *msg,
                   cv_error *err);

/* ---- moment pixels ---- */

/* Packs the moments of m (tile_w x tile_h pixels) into out, which must hold
 * m->width * m->height * CV_WIRE_PIXEL_BYTES: counts exact, means and M2 as
 * float32 (their rounding, ~6e-8 relative, is far below any Monte Carlo
 * noise; the coordinator merges in double), saturated at +-FLT_MAX so a
 * finite moment never becomes an infinity the unpacker refuses. */
void cv_wire_pixels_pack(const cv_moments *m, unsigned char *out);

/* Unpacks tile pixels into m (already initialised to the tile's rectangle).
 * Refuses non-finite or negative-M2 values and rejected counts that do not
 * fit: CV_EPARSE with err naming the pixel. */
int cv_wire_pixels_unpack(const unsigned char *pixels, cv_moments *m, cv_error *err);

#endif
