/* frame_client.c: the transport of the blocking frame client
 * (cv_frame_client.h): connect, whole frames out, one message in. */
#include "cv_frame_client.h"

#include <errno.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

static int64_t now_ms(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (int64_t)ts.tv_sec * 1000 + ts.tv_nsec / 1000000;
}

int cv_frame_client_connect(cv_frame_client *c, const char *host, uint16_t port, cv_error *err) {
  memset(c, 0, sizeof *c);
  c->fd = -1;
  int v6 = strchr(host, ':') != NULL;
  snprintf(c->peer, sizeof c->peer, "%s%s%s:%u", v6 ? "[" : "", host, v6 ? "]" : "",
           (unsigned)port);
  char service[8];
  snprintf(service, sizeof service, "%u", (unsigned)port);
  struct addrinfo hints, *res = NULL;
  memset(&hints, 0, sizeof hints);
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_NUMERICSERV;
  int g = getaddrinfo(host, service, &hints, &res);
  if (g != 0)
    return cv_error_set(err, g == EAI_NONAME ? CV_ENOTFOUND : CV_EIO, NULL, 0,
                        "cannot resolve %s: %s", c->peer,
                        g == EAI_SYSTEM ? strerror(errno) : gai_strerror(g));
  int last = ECONNREFUSED;
  for (const struct addrinfo *ai = res; ai && c->fd < 0; ai = ai->ai_next) {
    c->fd = socket(ai->ai_family, ai->ai_socktype | SOCK_CLOEXEC, ai->ai_protocol);
    if (c->fd < 0) {
      last = errno;
      continue;
    }
    if (connect(c->fd, ai->ai_addr, ai->ai_addrlen) != 0) {
      last = errno;
      close(c->fd);
      c->fd = -1;
    }
  }
  freeaddrinfo(res);
  if (c->fd < 0)
    return cv_error_set(err, CV_EIO, NULL, 0, "cannot connect to %s: %s", c->peer, strerror(last));
  /* Frames are written whole: Nagle would only hold back a small frame
   * sent right after another until the peer's ACK. */
  int one = 1;
  setsockopt(c->fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  return CV_OK;
}

int cv_frame_client_send_bytes(cv_frame_client *c, const void *bytes, size_t len, cv_error *err) {
  if (c->fd < 0) return cv_error_set(err, CV_EIO, NULL, 0, "not connected");
  const unsigned char *p = bytes;
  while (len > 0) {
    /* MSG_NOSIGNAL: a peer that has closed is an error to report, not a
     * SIGPIPE that ends the program. */
    ssize_t n = send(c->fd, p, len, MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0)
      return cv_error_set(err, CV_EIO, NULL, 0, "sending to %s: %s", c->peer, strerror(errno));
    p += n;
    len -= (size_t)n;
  }
  return CV_OK;
}

int cv_frame_client_send(cv_frame_client *c, const cv_wire_msg *msg, cv_error *err) {
  c->out.len = 0;
  int rc = cv_wire_encode(msg, &c->out, err);
  if (rc) return rc;
  return cv_frame_client_send_bytes(c, c->out.data, c->out.len, err);
}

int cv_frame_client_recv(cv_frame_client *c, cv_wire_msg *msg, int timeout_ms, cv_error *err) {
  if (c->fd < 0) return cv_error_set(err, CV_EIO, NULL, 0, "not connected");
  /* The frame returned last, which msg may have borrowed from, is done;
   * part of a frame kept from a call that timed out is not. */
  if (c->reader.ready) cv_wire_reader_next(&c->reader);
  int64_t deadline = now_ms() + (timeout_ms > 0 ? timeout_ms : 0);
  for (;;) {
    /* Bytes already here first: the peer may have sent several frames in
     * one go, and they are returned one per call without waiting. */
    while (c->in_at < c->in_len) {
      size_t used = 0;
      int rc = cv_wire_reader_push(&c->reader, c->in + c->in_at, c->in_len - c->in_at, &used, err);
      c->in_at += used;
      if (rc < 0) return rc;
      if (rc == 1) {
        rc = cv_wire_decode(c->reader.header.type, c->reader.payload, c->reader.payload_len, msg,
                            err);
        return rc ? rc : CV_FRAME_MSG;
      }
    }
    int wait = -1;
    if (timeout_ms >= 0) {
      int64_t left = deadline - now_ms();
      wait = left > 0 ? (int)left : 0;
    }
    struct pollfd p = {c->fd, POLLIN, 0};
    int n = poll(&p, 1, wait);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return cv_error_set(err, CV_EIO, NULL, 0, "poll: %s", strerror(errno));
    if (n == 0) return CV_FRAME_TIMEOUT;
    ssize_t got = recv(c->fd, c->in, sizeof c->in, 0);
    if (got < 0 && (errno == EINTR || errno == EAGAIN)) continue;
    if (got < 0)
      return cv_error_set(err, CV_EIO, NULL, 0, "receiving from %s: %s", c->peer, strerror(errno));
    if (got == 0) {
      /* A close between frames is how a session ends; inside one, the
       * frame is lost. */
      if (c->reader.head_len > 0)
        return cv_error_set(err, CV_EIO, NULL, 0, "%s closed the connection inside a frame",
                            c->peer);
      return CV_FRAME_CLOSED;
    }
    c->in_at = 0;
    c->in_len = (size_t)got;
  }
}

size_t cv_frame_client_buffered(const cv_frame_client *c) { return c->in_len - c->in_at; }

void cv_frame_client_close(cv_frame_client *c) {
  if (c->fd >= 0) close(c->fd);
  c->fd = -1;
  cv_wire_reader_free(&c->reader);
  cv_wire_buf_free(&c->out);
  c->in_at = c->in_len = 0;
}
