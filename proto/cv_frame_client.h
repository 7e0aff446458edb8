/* cv_frame_client.h: a small blocking client of the worker wire protocol
 * (cv_wire.h, PROTOCOL.md) for programs that play a worker by hand: the
 * benchmarks' simulated workers and the tests that drive the coordinator's
 * worker port. One TCP connection, whole frames out, one decoded message in
 * per call, and the worker's side of the handshake.
 *
 * The real worker does not use it: worker/worker_link.c is non-blocking,
 * queues its output and reconnects with back-off, which a test or a
 * benchmark does not need.
 *
 * Errors follow cv_error.h: a negative CV_E* code and err saying what went
 * wrong, naming the peer ("127.0.0.1:8471"). After CV_EIO, or any negative
 * code of cv_frame_client_recv, the connection is out of step with the
 * peer: close it. (An encoder's refusal in cv_frame_client_send sent
 * nothing and leaves it usable.)
 *
 * The transport (connect, send, receive, close) is in cv_proto; the
 * handshake needs the MACs of cv_auth.h and is in cv_auth (auth_dep). */
#ifndef CV_FRAME_CLIENT_H
#define CV_FRAME_CLIENT_H

#include "cv_auth.h"
#include "cv_error.h"
#include "cv_wire.h"

#include <stddef.h>
#include <stdint.h>

/* What cv_frame_client_recv returns besides a negative CV_E* code. */
enum {
  CV_FRAME_TIMEOUT = 0, /* no whole frame within the timeout (bytes read so far are kept) */
  CV_FRAME_MSG = 1,     /* a message was decoded */
  CV_FRAME_CLOSED = 2,  /* the peer closed the connection between frames */
};

/* One connection. Its fields are readable (fd for poll, the nonces for a
 * test playing the coordinator); change them only through these calls. */
typedef struct cv_frame_client {
  int fd; /* -1 when closed */
  cv_wire_reader reader;
  cv_wire_buf out;         /* the frame being sent, reused from call to call */
  unsigned char in[65536]; /* bytes received, in[in_at..in_len) not yet framed */
  size_t in_at, in_len;
  char peer[300]; /* "HOST:PORT", for messages */
  unsigned char client_nonce[CV_AUTH_NONCE_BYTES], server_nonce[CV_AUTH_NONCE_BYTES];
} cv_frame_client;

/* Resolves host (a name or an address, IPv6 without brackets) and connects
 * c (caller-owned, need not be initialised, must not be open: it is
 * overwritten) to the first of its addresses that accepts, waiting as long
 * as connect(2) does. c is initialised even on failure, so
 * cv_frame_client_close is always safe after this call.
 * Returns 0, CV_ENOTFOUND (host unknown) or CV_EIO. */
int cv_frame_client_connect(cv_frame_client *c, const char *host, uint16_t port, cv_error *err);

/* Encodes msg (borrowed) and writes the whole frame. Returns 0; the
 * encoder's CV_EINVAL/CV_ELIMIT/CV_ENOMEM (nothing was sent: the
 * connection is still usable); CV_EIO. */
int cv_frame_client_send(cv_frame_client *c, const cv_wire_msg *msg, cv_error *err);

/* Writes len bytes as they are, whole: for a test that must send what the
 * encoder refuses to produce (garbage, a cut or corrupted frame). Returns 0
 * or CV_EIO. */
int cv_frame_client_send_bytes(cv_frame_client *c, const void *bytes, size_t len, cv_error *err);

/* Waits up to timeout_ms (< 0: without limit, 0: only what has arrived) for
 * the next whole frame and decodes it into msg. The message borrows from c
 * (pixels, scene bytes): it is valid until the next call on c. Returns
 * CV_FRAME_MSG; CV_FRAME_TIMEOUT; CV_FRAME_CLOSED; the reader's or the
 * decoder's CV_EPARSE/CV_ELIMIT/CV_EUNSUPPORTED/CV_ENOMEM for a bad frame;
 * CV_EIO if the connection failed (reset, or closed inside a frame). */
int cv_frame_client_recv(cv_frame_client *c, cv_wire_msg *msg, int timeout_ms, cv_error *err);

/* Bytes received beyond the frame cv_frame_client_recv returned last: more
 * frames (or part of one) the peer sent with it. */
size_t cv_frame_client_buffered(const cv_frame_client *c);

/* Closes the connection at once and frees c's buffers; safe to repeat.
 * Closing with unread input makes the kernel reset the connection, which
 * can destroy a frame the peer has not read yet: a client whose last frame
 * matters sends BYE and waits for CV_FRAME_CLOSED first. */
void cv_frame_client_close(cv_frame_client *c);

/* ---- the worker's side of the handshake (PROTOCOL.md, Sessions) ---- */

/* The handshake in one call: HELLO (cores, name), AUTH with key's MAC for
 * the CHALLENGE, and the WELCOME's MAC checked against key. Waits up to
 * timeout_ms (< 0: without limit) for each of the two replies. Returns 0
 * with the WELCOME in *welcome (may be NULL); CV_EINVAL if the coordinator
 * refused (err holds its reason) or failed to prove key; CV_EPARSE for a
 * frame out of turn or the coordinator's ERROR (err holds its message);
 * CV_EIO if it closed, failed or sent nothing in time; any code of
 * cv_frame_client_send or _recv. Nothing is answered to a coordinator that
 * misbehaves: the caller decides whether to send ERROR. */
int cv_frame_client_handshake(cv_frame_client *c, const cv_auth_key *key, uint16_t cores,
                              const char *name, int timeout_ms, cv_msg_welcome *welcome,
                              cv_error *err);

/* The same in steps, receiving left to the caller, for one that must run
 * the coordinator between them (a test that has it on the same thread).
 * Call in this order, each with the reply to the step before. */

/* Sends HELLO with a fresh client nonce (kept in c). */
int cv_frame_client_hello(cv_frame_client *c, uint16_t cores, const char *name, cv_error *err);

/* Given the reply to HELLO: sends AUTH with key's MAC if it is CHALLENGE.
 * Returns 0 or the codes of cv_frame_client_handshake. */
int cv_frame_client_auth(cv_frame_client *c, const cv_auth_key *key, const cv_wire_msg *reply,
                         cv_error *err);

/* Given the reply to AUTH: 0 if it is WELCOME and its MAC proves key, else
 * the codes of cv_frame_client_handshake. Sends nothing. */
int cv_frame_client_welcome(cv_frame_client *c, const cv_auth_key *key, const cv_wire_msg *reply,
                            cv_error *err);

#endif
