/* cv_auth.h: shared-secret authentication of workers and of the HTTP API.
 *
 * Key files: the daemon keeps DIR/worker-secret and DIR/token, each one line
 * of text, created mode 0600 on first start. A key is used as its text (not
 * decoded), so an operator may write any printable secret into the file.
 *
 * Worker handshake (mutual, the secret never travels): the worker sends a
 * client nonce, the coordinator a server nonce; the worker proves the secret
 * with cv_auth_worker_mac, the coordinator checks it with cv_auth_mac_equal
 * and proves the secret back with cv_auth_coordinator_mac. The two MACs use
 * different labels and nonce orders, so neither side's answer can be replayed
 * as the other's.
 *
 * Call cv_auth_init once before anything else here. */
#ifndef CV_AUTH_H
#define CV_AUTH_H

#include "cv_error.h"

#include <stddef.h>

#define CV_AUTH_NONCE_BYTES 32
#define CV_AUTH_MAC_BYTES 32
#define CV_AUTH_KEY_MIN 16  /* bytes of key text */
#define CV_AUTH_KEY_MAX 256 /* bytes of key text */

/* A secret or token: the key file's text without its trailing newline. Holds
 * a secret: wipe it (cv_auth_key_wipe) when done. */
typedef struct cv_auth_key {
  size_t len;
  unsigned char bytes[CV_AUTH_KEY_MAX];
} cv_auth_key;

/* Initializes libsodium; safe to call repeatedly and from several threads.
 * Returns 0 or CV_EINTERNAL. */
int cv_auth_init(cv_error *err);

/* Creates a NEW file at path (borrowed), mode 0600, holding 32 random bytes as
 * 64 lowercase hex characters and a newline, synced to disk. An existing file
 * is never touched: CV_EIO ("exists"); CV_EIO for any other failure. */
int cv_auth_key_create(const char *path, cv_error *err);

/* Loads the key file at path (borrowed) into out (caller-owned; wiped on
 * failure), stripping one trailing "\n" or "\r\n". Returns 0; CV_ENOTFOUND
 * (missing); CV_EINVAL (not a regular file, or readable or writable by group
 * or others); CV_ELIMIT (key shorter than CV_AUTH_KEY_MIN or longer than
 * CV_AUTH_KEY_MAX); CV_EPARSE (a control character, NUL or whitespace in the
 * key); CV_EIO (cannot open or read). */
int cv_auth_key_load(const char *path, cv_auth_key *out, cv_error *err);

/* cv_auth_key_load, but a missing file is first created (cv_auth_key_create);
 * *created (may be NULL) is set to 1 if this call created it, else 0. */
int cv_auth_key_ensure(const char *path, cv_auth_key *out, int *created, cv_error *err);

/* Zeroes k (length included) so the secret does not linger in memory. */
void cv_auth_key_wipe(cv_auth_key *k);

/* Fills out with fresh random bytes from the OS generator. */
void cv_auth_nonce(unsigned char out[CV_AUTH_NONCE_BYTES]);

/* The worker's proof: HMAC-SHA256(k, "converge worker v1" || server_nonce ||
 * client_nonce). k (borrowed) must be a loaded key: a shorter one (e.g. wiped)
 * gives a random MAC that matches nothing. */
void cv_auth_worker_mac(const cv_auth_key *k, const unsigned char server_nonce[CV_AUTH_NONCE_BYTES],
                        const unsigned char client_nonce[CV_AUTH_NONCE_BYTES],
                        unsigned char mac[CV_AUTH_MAC_BYTES]);

/* The coordinator's proof: HMAC-SHA256(k, "converge coordinator v1" ||
 * client_nonce || server_nonce); same key rule as cv_auth_worker_mac. */
void cv_auth_coordinator_mac(const cv_auth_key *k,
                             const unsigned char server_nonce[CV_AUTH_NONCE_BYTES],
                             const unsigned char client_nonce[CV_AUTH_NONCE_BYTES],
                             unsigned char mac[CV_AUTH_MAC_BYTES]);

/* 1 if a and b are equal, else 0, in time independent of the contents. */
int cv_auth_mac_equal(const unsigned char a[CV_AUTH_MAC_BYTES],
                      const unsigned char b[CV_AUTH_MAC_BYTES]);

/* 1 if the bearer token given (borrowed, given_len bytes, may hold anything)
 * equals the text of k, else 0; the time taken reveals neither where they
 * differ nor the key's length. A k shorter than CV_AUTH_KEY_MIN matches
 * nothing. */
int cv_auth_token_matches(const cv_auth_key *k, const char *given, size_t given_len);

/* HMAC-SHA256 of msg under a key of any length (RFC 2104); the primitive
 * behind the MACs, exposed for the RFC 4231 test. */
void cv_auth_hmac_sha256(const unsigned char *key, size_t key_len, const unsigned char *msg,
                         size_t msg_len, unsigned char out[32]);

#endif
