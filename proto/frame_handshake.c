/* frame_handshake.c: the worker's side of the handshake for the blocking
 * frame client (cv_frame_client.h). In cv_auth, not cv_proto: it needs the
 * MACs, and so libsodium, which the rest of cv_proto does without. */
#include "cv_frame_client.h"

#include <sodium.h>
#include <stdio.h>
#include <string.h>

/* reply is not the step expected: the coordinator's verdict or error, or a
 * frame out of turn. */
static int unexpected(const cv_frame_client *c, const cv_wire_msg *reply, const char *step,
                      cv_error *err) {
  if (reply->type == CV_MSG_REFUSED)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "refused by the coordinator %s: %s", c->peer,
                        reply->u.refused_reason);
  if (reply->type == CV_MSG_ERROR)
    return cv_error_set(err, CV_EPARSE, NULL, 0, "the coordinator %s reports an error: %s", c->peer,
                        reply->u.error.message);
  return cv_error_set(err, CV_EPARSE, NULL, 0, "unexpected %s frame from %s, expected %s",
                      cv_wire_type_name(reply->type), c->peer, step);
}

int cv_frame_client_hello(cv_frame_client *c, uint16_t cores, const char *name, cv_error *err) {
  cv_wire_msg m;
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_HELLO;
  m.u.hello.cores = cores;
  cv_auth_nonce(c->client_nonce);
  memcpy(m.u.hello.client_nonce, c->client_nonce, sizeof c->client_nonce);
  snprintf(m.u.hello.name, sizeof m.u.hello.name, "%s", name);
  return cv_frame_client_send(c, &m, err);
}

int cv_frame_client_auth(cv_frame_client *c, const cv_auth_key *key, const cv_wire_msg *reply,
                         cv_error *err) {
  if (reply->type != CV_MSG_CHALLENGE) return unexpected(c, reply, "CHALLENGE", err);
  memcpy(c->server_nonce, reply->u.challenge_nonce, sizeof c->server_nonce);
  cv_wire_msg m;
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_AUTH;
  cv_auth_worker_mac(key, c->server_nonce, c->client_nonce, m.u.auth_mac);
  return cv_frame_client_send(c, &m, err);
}

int cv_frame_client_welcome(cv_frame_client *c, const cv_auth_key *key, const cv_wire_msg *reply,
                            cv_error *err) {
  if (reply->type != CV_MSG_WELCOME) return unexpected(c, reply, "WELCOME", err);
  unsigned char expect[CV_AUTH_MAC_BYTES];
  cv_auth_coordinator_mac(key, c->server_nonce, c->client_nonce, expect);
  int proven = cv_auth_mac_equal(expect, reply->u.welcome.mac);
  sodium_memzero(expect, sizeof expect);
  /* Whoever answered does not hold the secret: nothing it sends can be
   * trusted. */
  if (!proven)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "the coordinator %s failed to prove the secret",
                        c->peer);
  return CV_OK;
}

/* The next reply of the handshake; anything but a message is a failure. */
static int reply_to(cv_frame_client *c, cv_wire_msg *m, int timeout_ms, const char *step,
                    cv_error *err) {
  int rc = cv_frame_client_recv(c, m, timeout_ms, err);
  if (rc == CV_FRAME_MSG) return CV_OK;
  if (rc == CV_FRAME_TIMEOUT)
    return cv_error_set(err, CV_EIO, NULL, 0, "%s sent no %s within %d ms", c->peer, step,
                        timeout_ms);
  if (rc == CV_FRAME_CLOSED)
    return cv_error_set(err, CV_EIO, NULL, 0, "%s closed the connection before %s", c->peer, step);
  return rc;
}

int cv_frame_client_handshake(cv_frame_client *c, const cv_auth_key *key, uint16_t cores,
                              const char *name, int timeout_ms, cv_msg_welcome *welcome,
                              cv_error *err) {
  cv_wire_msg m;
  int rc = cv_frame_client_hello(c, cores, name, err);
  if (!rc) rc = reply_to(c, &m, timeout_ms, "CHALLENGE", err);
  if (!rc) rc = cv_frame_client_auth(c, key, &m, err);
  if (!rc) rc = reply_to(c, &m, timeout_ms, "WELCOME", err);
  if (!rc) rc = cv_frame_client_welcome(c, key, &m, err);
  if (!rc && welcome) *welcome = m.u.welcome;
  return rc;
}
