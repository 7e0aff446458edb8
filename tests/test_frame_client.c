/* test_frame_client.c: the blocking frame client (proto/cv_frame_client.h)
 * against a peer the test plays by hand on a loopback socket: what
 * test_worker_server and bench_ingest do not reach because the real server
 * behaves. A receive times out with CV_FRAME_TIMEOUT and keeps a part frame
 * for the next call; frames sent together come one per call; a close
 * between frames is CV_FRAME_CLOSED, inside one CV_EIO; garbage is
 * CV_EPARSE; a refused port is CV_EIO naming it. The handshake: a REFUSED,
 * a coordinator that cannot prove the secret, one that says nothing, one
 * that closes, each a clear code and message; in steps, a coordinator that
 * does prove it is accepted. */
#include "cv_auth.h"
#include "cv_frame_client.h"
#include "cv_test.h"
#include "cv_wire.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

static int listener;
static uint16_t port;
static cv_auth_key key;

static void listen_loopback(void) {
  listener = socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_TRUE(listener >= 0);
  struct sockaddr_in a = {0};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_TRUE(bind(listener, (struct sockaddr *)&a, sizeof a) == 0);
  ASSERT_TRUE(listen(listener, 4) == 0);
  socklen_t len = sizeof a;
  ASSERT_TRUE(getsockname(listener, (struct sockaddr *)&a, &len) == 0);
  port = ntohs(a.sin_port);
}

/* Connects c and returns the peer's end of the connection. */
static int connect_pair(cv_frame_client *c) {
  cv_error err = {0};
  if (cv_frame_client_connect(c, "127.0.0.1", port, &err)) CV_FAIL("connect: %s", err.message);
  int peer = accept(listener, NULL, NULL);
  ASSERT_TRUE(peer >= 0);
  return peer;
}

/* Appends the frame of a message to b. */
static void frame(cv_wire_buf *b, const cv_wire_msg *m) { ASSERT_OK(cv_wire_encode(m, b, NULL)); }

static void peer_write(int peer, const void *p, size_t n) {
  ASSERT_EQ(send(peer, p, n, MSG_NOSIGNAL), (ssize_t)n);
}

static double ms_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return 1e3 * (double)ts.tv_sec + 1e-6 * (double)ts.tv_nsec;
}

static void expect_text(const cv_error *err, const char *words) {
  if (!strstr(err->message, words)) CV_FAIL("'%s' lacks '%s'", err->message, words);
}

static void test_receive(void) {
  static cv_frame_client c;
  static cv_wire_msg m, cancel;
  cv_error err = {0};
  int peer = connect_pair(&c);

  /* Nothing sent: 0 returns at once, a timeout after it has passed. */
  ASSERT_EQ(cv_frame_client_recv(&c, &m, 0, &err), CV_FRAME_TIMEOUT);
  double t0 = ms_now();
  ASSERT_EQ(cv_frame_client_recv(&c, &m, 40, &err), CV_FRAME_TIMEOUT);
  ASSERT_TRUE(ms_now() - t0 >= 39.0);
  ASSERT_EQ(err.code, CV_OK); /* a timeout is not an error */

  /* Two frames in one write: one per call, the second already here. */
  cv_wire_buf b = {0};
  cancel.type = CV_MSG_UNIT_CANCEL;
  cancel.u.cancel_unit_id = 7;
  frame(&b, &cancel);
  size_t one = b.len;
  cancel.u.cancel_unit_id = 8;
  frame(&b, &cancel);
  peer_write(peer, b.data, b.len);
  ASSERT_EQ(cv_frame_client_recv(&c, &m, 1000, &err), CV_FRAME_MSG);
  ASSERT_EQ(m.type, (uint32_t)CV_MSG_UNIT_CANCEL);
  ASSERT_EQ(m.u.cancel_unit_id, 7u);
  ASSERT_EQ(cv_frame_client_buffered(&c), b.len - one);
  ASSERT_EQ(cv_frame_client_recv(&c, &m, 0, &err), CV_FRAME_MSG);
  ASSERT_EQ(m.u.cancel_unit_id, 8u);
  ASSERT_EQ(cv_frame_client_buffered(&c), 0u);

  /* A frame in two pieces: the first is kept across a timeout. */
  peer_write(peer, b.data, 10);
  ASSERT_EQ(cv_frame_client_recv(&c, &m, 20, &err), CV_FRAME_TIMEOUT);
  peer_write(peer, b.data + 10, one - 10);
  ASSERT_EQ(cv_frame_client_recv(&c, &m, 1000, &err), CV_FRAME_MSG);
  ASSERT_EQ(m.u.cancel_unit_id, 7u);

  /* The peer goes away between frames: a clean close, every time asked. */
  shutdown(peer, SHUT_WR);
  ASSERT_EQ(cv_frame_client_recv(&c, &m, 1000, &err), CV_FRAME_CLOSED);
  ASSERT_EQ(cv_frame_client_recv(&c, &m, 1000, &err), CV_FRAME_CLOSED);
  ASSERT_EQ(err.code, CV_OK);
  cv_frame_client_close(&c);
  cv_frame_client_close(&c); /* safe to repeat */
  close(peer);

  /* ... and inside one: the frame is lost, an error. */
  peer = connect_pair(&c);
  peer_write(peer, b.data, 10);
  shutdown(peer, SHUT_WR);
  ASSERT_EQ(cv_frame_client_recv(&c, &m, 1000, &err), CV_EIO);
  expect_text(&err, "closed the connection inside a frame");
  cv_frame_client_close(&c);
  close(peer);

  /* Not a frame at all. */
  peer = connect_pair(&c);
  peer_write(peer, "HTTP/1.1 200 OK\r\n", 17);
  cv_error_clear(&err);
  ASSERT_EQ(cv_frame_client_recv(&c, &m, 1000, &err), CV_EPARSE);
  expect_text(&err, "not a converge frame");
  cv_frame_client_close(&c);
  close(peer);
  cv_wire_buf_free(&b);
}

static void test_connect_refused(void) {
  /* A port nobody listens on: the one just closed. */
  int s = socket(AF_INET, SOCK_STREAM, 0);
  struct sockaddr_in a = {0};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_TRUE(bind(s, (struct sockaddr *)&a, sizeof a) == 0);
  socklen_t len = sizeof a;
  ASSERT_TRUE(getsockname(s, (struct sockaddr *)&a, &len) == 0);
  close(s);
  static cv_frame_client c;
  cv_error err = {0};
  ASSERT_EQ(cv_frame_client_connect(&c, "127.0.0.1", ntohs(a.sin_port), &err), CV_EIO);
  char where[64];
  snprintf(where, sizeof where, "cannot connect to 127.0.0.1:%u", (unsigned)ntohs(a.sin_port));
  expect_text(&err, where);
  cv_frame_client_close(&c); /* safe after a failed connect */
  static cv_wire_msg m;
  ASSERT_EQ(cv_frame_client_recv(&c, &m, 0, NULL), CV_EIO);
}

/* Runs the one-call handshake against replies the peer wrote beforehand
 * (they do not depend on the client's nonce); returns its code, err. */
static int handshake_against(const cv_wire_buf *replies, int close_after, int timeout_ms,
                             cv_error *err) {
  static cv_frame_client c;
  int peer = connect_pair(&c);
  if (replies->len) peer_write(peer, replies->data, replies->len);
  if (close_after) shutdown(peer, SHUT_WR);
  cv_error_clear(err);
  int rc = cv_frame_client_handshake(&c, &key, 2, "probe", timeout_ms, NULL, err);
  cv_frame_client_close(&c);
  close(peer);
  return rc;
}

static void test_handshake(void) {
  static cv_wire_msg m;
  cv_error err;
  cv_wire_buf b = {0};

  /* Refused with a reason: CV_EINVAL saying it. */
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_REFUSED;
  snprintf(m.u.refused_reason, sizeof m.u.refused_reason, "wrong secret");
  frame(&b, &m);
  ASSERT_EQ(handshake_against(&b, 0, 1000, &err), CV_EINVAL);
  expect_text(&err, "refused by the coordinator");
  expect_text(&err, "wrong secret");

  /* A CHALLENGE, then a WELCOME whose MAC does not prove the key. */
  b.len = 0;
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_CHALLENGE;
  cv_auth_nonce(m.u.challenge_nonce);
  frame(&b, &m);
  size_t challenge_len = b.len;
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_WELCOME;
  m.u.welcome.worker_id = 1;
  m.u.welcome.heartbeat_ms = 100;
  m.u.welcome.lease_ms = 1000;
  frame(&b, &m);
  ASSERT_EQ(handshake_against(&b, 0, 1000, &err), CV_EINVAL);
  expect_text(&err, "failed to prove the secret");

  /* A frame out of turn. */
  b.len = challenge_len;
  frame(&b, &(cv_wire_msg){.type = CV_MSG_BYE});
  ASSERT_EQ(handshake_against(&b, 0, 1000, &err), CV_EPARSE);
  expect_text(&err, "unexpected BYE frame");
  expect_text(&err, "expected WELCOME");

  /* Silence, and a close. */
  b.len = 0;
  ASSERT_EQ(handshake_against(&b, 0, 30, &err), CV_EIO);
  expect_text(&err, "sent no CHALLENGE within 30 ms");
  ASSERT_EQ(handshake_against(&b, 1, 1000, &err), CV_EIO);
  expect_text(&err, "closed the connection before CHALLENGE");
  cv_wire_buf_free(&b);

  /* In steps, the test as the coordinator: it proves the key. */
  static cv_frame_client c;
  err = (cv_error){0};
  int peer = connect_pair(&c);
  ASSERT_OK(cv_frame_client_hello(&c, 2, "probe", &err));
  cv_wire_msg challenge = {.type = CV_MSG_CHALLENGE};
  cv_auth_nonce(challenge.u.challenge_nonce);
  ASSERT_OK(cv_frame_client_auth(&c, &key, &challenge, &err));
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_WELCOME;
  m.u.welcome.heartbeat_ms = 100;
  m.u.welcome.lease_ms = 1000;
  cv_auth_coordinator_mac(&key, challenge.u.challenge_nonce, c.client_nonce, m.u.welcome.mac);
  ASSERT_OK(cv_frame_client_welcome(&c, &key, &m, &err));
  cv_auth_key other = key;
  other.bytes[0] ^= 1;
  ASSERT_EQ(cv_frame_client_welcome(&c, &other, &m, &err), CV_EINVAL);
  cv_frame_client_close(&c);
  close(peer);
}

int main(void) {
  ASSERT_OK(cv_auth_init(NULL));
  key.len = 32;
  memset(key.bytes, 'k', key.len);
  listen_loopback();
  test_receive();
  test_connect_refused();
  test_handshake();
  close(listener);
  printf("test_frame_client: all passed\n");
  return 0;
}
