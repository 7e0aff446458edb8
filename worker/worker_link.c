/* worker_link.c: the worker's connection to the coordinator (cv_worker.h):
 * connecting, the handshake, and frames in and out over a non-blocking
 * socket. */
#include "cv_worker.h"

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

uint64_t cv__now_ms(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (uint64_t)ts.tv_sec * 1000u + (uint64_t)ts.tv_nsec / 1000000u;
}

/* Connects one address without blocking longer than timeout_ms. Returns the
 * socket, or -1 with errno set. */
static int connect_one(const struct addrinfo *ai, int timeout_ms) {
  int fd = socket(ai->ai_family, ai->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, ai->ai_protocol);
  if (fd < 0) return -1;
  if (connect(fd, ai->ai_addr, ai->ai_addrlen) == 0) return fd;
  if (errno != EINPROGRESS) goto fail;
  struct pollfd p = {fd, POLLOUT, 0};
  uint64_t deadline = cv__now_ms() + (uint64_t)timeout_ms;
  for (;;) {
    uint64_t now = cv__now_ms();
    int left = now >= deadline ? 0 : (int)(deadline - now);
    int n = poll(&p, 1, left);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) goto fail;
    if (n == 0) {
      errno = ETIMEDOUT;
      goto fail;
    }
    break;
  }
  int so = 0;
  socklen_t sl = sizeof so;
  if (getsockopt(fd, SOL_SOCKET, SO_ERROR, &so, &sl) != 0) goto fail;
  if (so != 0) {
    errno = so;
    goto fail;
  }
  return fd;
fail:;
  int saved = errno;
  close(fd);
  errno = saved;
  return -1;
}

int cv__link_connect(cv__link *l, const char *host, const char *port, int timeout_ms,
                     cv_error *err) {
  memset(l, 0, sizeof *l);
  l->fd = -1;
  snprintf(l->peer, sizeof l->peer, "%s%s%s:%s", strchr(host, ':') ? "[" : "", host,
           strchr(host, ':') ? "]" : "", port);
  struct addrinfo hints, *res = NULL;
  memset(&hints, 0, sizeof hints);
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_ADDRCONFIG;
  int g = getaddrinfo(host, port, &hints, &res);
  if (g != 0)
    return cv_error_set(err, g == EAI_NONAME ? CV_ENOTFOUND : CV_EIO, NULL, 0,
                        "cannot resolve %s: %s", l->peer,
                        g == EAI_SYSTEM ? strerror(errno) : gai_strerror(g));
  int last = ECONNREFUSED;
  for (const struct addrinfo *ai = res; ai && l->fd < 0; ai = ai->ai_next) {
    l->fd = connect_one(ai, timeout_ms);
    if (l->fd < 0) last = errno;
  }
  freeaddrinfo(res);
  if (l->fd < 0)
    return cv_error_set(err, CV_EIO, NULL, 0, "cannot connect to %s: %s", l->peer, strerror(last));
  int one = 1;
  /* Frames are written whole: Nagle would only delay heartbeats and requests. */
  setsockopt(l->fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  /* A coordinator that vanishes without a FIN (power loss, partition) would
   * otherwise leave the worker waiting for frames forever. */
  setsockopt(l->fd, SOL_SOCKET, SO_KEEPALIVE, &one, sizeof one);
  int idle = 30, intvl = 10, cnt = 3;
  setsockopt(l->fd, IPPROTO_TCP, TCP_KEEPIDLE, &idle, sizeof idle);
  setsockopt(l->fd, IPPROTO_TCP, TCP_KEEPINTVL, &intvl, sizeof intvl);
  setsockopt(l->fd, IPPROTO_TCP, TCP_KEEPCNT, &cnt, sizeof cnt);
  return CV_OK;
}

int cv__link_pending(const cv__link *l) { return l->out_at < l->out.len; }

int cv__link_flush(cv__link *l, cv_error *err) {
  while (l->out_at < l->out.len) {
    ssize_t n = send(l->fd, l->out.data + l->out_at, l->out.len - l->out_at, MSG_NOSIGNAL);
    if (n < 0) {
      if (errno == EINTR) continue;
      if (errno == EAGAIN || errno == EWOULDBLOCK) return CV_OK;
      return cv_error_set(err, CV_EIO, NULL, 0, "sending to %s: %s", l->peer, strerror(errno));
    }
    l->out_at += (size_t)n;
  }
  l->out.len = l->out_at = 0;
  return CV_OK;
}

int cv__link_send(cv__link *l, const cv_wire_msg *msg, cv_error *err) {
  if (l->fd < 0) return cv_error_set(err, CV_EIO, NULL, 0, "not connected");
  int rc = cv_wire_encode(msg, &l->out, err);
  if (rc) return rc;
  return cv__link_flush(l, err);
}

void cv__link_send_error(cv__link *l, int code, const char *message) {
  cv_wire_msg m;
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_ERROR;
  m.u.error.code = code;
  cv_wire_text_copy(m.u.error.message, message);
  cv_error ignored = {0};
  cv__link_send(l, &m, &ignored);
}

int cv__link_read(cv__link *l, cv_wire_msg *msg, cv_error *err) {
  if (l->frame_taken) {
    cv_wire_reader_next(&l->reader);
    l->frame_taken = 0;
  }
  for (;;) {
    if (l->in_at < l->in_len) {
      size_t used = 0;
      int rc = cv_wire_reader_push(&l->reader, l->in + l->in_at, l->in_len - l->in_at, &used, err);
      l->in_at += used;
      if (rc < 0) return rc;
      if (rc == 1) {
        l->frame_taken = 1;
        rc = cv_wire_decode(l->reader.header.type, l->reader.payload, l->reader.payload_len, msg,
                            err);
        return rc ? rc : CV__LINK_FRAME;
      }
      continue;
    }
    if (l->eof || l->fd < 0) {
      if (l->reader.head_len > 0)
        return cv_error_set(err, CV_EIO, NULL, 0, "%s closed the connection inside a frame",
                            l->peer);
      return CV__LINK_EOF;
    }
    ssize_t n = recv(l->fd, l->in, sizeof l->in, 0);
    if (n > 0) {
      l->in_at = 0;
      l->in_len = (size_t)n;
    } else if (n == 0) {
      l->eof = 1;
    } else if (errno == EINTR) {
      continue;
    } else if (errno == EAGAIN || errno == EWOULDBLOCK) {
      return CV__LINK_AGAIN;
    } else {
      return cv_error_set(err, CV_EIO, NULL, 0, "receiving from %s: %s", l->peer, strerror(errno));
    }
  }
}

int cv__link_wait(cv__link *l, cv_wire_msg *msg, int timeout_ms, int stop_fd, cv_error *err) {
  uint64_t deadline = cv__now_ms() + (uint64_t)(timeout_ms > 0 ? timeout_ms : 0);
  for (;;) {
    int rc = cv__link_read(l, msg, err);
    if (rc != CV__LINK_AGAIN) return rc;
    uint64_t now = cv__now_ms();
    if (now >= deadline) return CV__LINK_TIMEOUT;
    struct pollfd p[2] = {{l->fd, (short)(POLLIN | (cv__link_pending(l) ? POLLOUT : 0)), 0},
                          {stop_fd, POLLIN, 0}};
    int n = poll(p, stop_fd >= 0 ? 2 : 1, (int)(deadline - now));
    if (n < 0 && errno != EINTR)
      return cv_error_set(err, CV_EIO, NULL, 0, "poll: %s", strerror(errno));
    if (n <= 0) continue;
    if (stop_fd >= 0 && (p[1].revents & POLLIN)) return CV__LINK_STOPPED;
    if (p[0].revents & POLLOUT) {
      rc = cv__link_flush(l, err);
      if (rc) return rc;
    }
  }
}

void cv__link_close(cv__link *l, int timeout_ms) {
  if (l->fd >= 0) {
    uint64_t deadline = cv__now_ms() + (uint64_t)timeout_ms;
    cv_error ignored = {0};
    while (cv__link_pending(l) && cv__link_flush(l, &ignored) == CV_OK && cv__link_pending(l)) {
      uint64_t now = cv__now_ms();
      if (now >= deadline) break;
      struct pollfd p = {l->fd, POLLOUT, 0};
      if (poll(&p, 1, (int)(deadline - now)) < 0 && errno != EINTR) break;
    }
    /* Closing with unread input makes the kernel send a reset, which can
     * destroy a last ERROR or BYE before the peer reads it: half-close, and
     * read until the peer closes too (briefly). */
    if (!l->eof && shutdown(l->fd, SHUT_WR) == 0) {
      for (;;) {
        uint64_t now = cv__now_ms();
        if (now >= deadline) break;
        struct pollfd p = {l->fd, POLLIN, 0};
        int n = poll(&p, 1, (int)(deadline - now));
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) break;
        ssize_t got = recv(l->fd, l->in, sizeof l->in, 0);
        if (got == 0 || (got < 0 && errno != EINTR && errno != EAGAIN)) break;
      }
    }
    close(l->fd);
    l->fd = -1;
  }
  cv_wire_reader_free(&l->reader);
  cv_wire_buf_free(&l->out);
  l->out_at = l->in_at = l->in_len = 0;
  l->frame_taken = 0;
}

/* Waits for the next handshake frame; anything but a frame is reported as a
 * connection failure (CV_EIO) or a stop. */
static int handshake_wait(cv__link *l, cv_wire_msg *m, uint64_t deadline, int stop_fd,
                          const char *step, cv_error *err) {
  uint64_t now = cv__now_ms();
  int rc = cv__link_wait(l, m, now >= deadline ? 0 : (int)(deadline - now), stop_fd, err);
  if (rc == CV__LINK_FRAME || rc == CV__LINK_STOPPED) return rc;
  if (rc == CV__LINK_EOF)
    return cv_error_set(err, CV_EIO, NULL, 0, "%s closed the connection before %s", l->peer, step);
  if (rc == CV__LINK_TIMEOUT)
    return cv_error_set(err, CV_EIO, NULL, 0, "%s sent no %s in time", l->peer, step);
  if (rc != CV_EIO) {
    char text[CV_ERROR_MESSAGE_MAX + 300];
    cv__link_send_error(l, rc, cv_error_format(err, text, sizeof text));
  }
  return rc;
}

/* The frame m, which is not the step expected: a verdict to stop on
 * (REFUSED), the coordinator's ERROR, or a protocol error answered with one. */
static int handshake_other(cv__link *l, const cv_wire_msg *m, const char *step, cv_error *err) {
  if (m->type == CV_MSG_REFUSED) {
    cv__log("refused by the coordinator %s: %s", l->peer, m->u.refused_reason);
    return CV__HANDSHAKE_FATAL;
  }
  if (m->type == CV_MSG_ERROR)
    return cv_error_set(err, CV_EPARSE, NULL, 0, "the coordinator %s reports an error: %s", l->peer,
                        m->u.error.message);
  cv_error_set(err, CV_EPARSE, NULL, 0, "unexpected %s frame from %s, expected %s",
               cv_wire_type_name(m->type), l->peer, step);
  cv__link_send_error(l, CV_EPARSE, err->message);
  return CV_EPARSE;
}

int cv__link_handshake(cv__link *l, const cv_auth_key *key, uint16_t cores, const char *name,
                       int timeout_ms, int stop_fd, cv_msg_welcome *welcome, cv_error *err) {
  static cv_wire_msg m; /* one handshake at a time, on the main thread */
  uint64_t deadline = cv__now_ms() + (uint64_t)timeout_ms;
  unsigned char client_nonce[CV_AUTH_NONCE_BYTES], server_nonce[CV_AUTH_NONCE_BYTES];
  cv_auth_nonce(client_nonce);

  memset(&m, 0, sizeof m);
  m.type = CV_MSG_HELLO;
  m.u.hello.cores = cores;
  memcpy(m.u.hello.client_nonce, client_nonce, sizeof client_nonce);
  snprintf(m.u.hello.name, sizeof m.u.hello.name, "%s", name);
  int rc = cv__link_send(l, &m, err);
  if (rc) return rc;

  rc = handshake_wait(l, &m, deadline, stop_fd, "CHALLENGE", err);
  if (rc != CV__LINK_FRAME) return rc;
  if (m.type != CV_MSG_CHALLENGE) return handshake_other(l, &m, "CHALLENGE", err);
  memcpy(server_nonce, m.u.challenge_nonce, sizeof server_nonce);

  memset(&m, 0, sizeof m);
  m.type = CV_MSG_AUTH;
  cv_auth_worker_mac(key, server_nonce, client_nonce, m.u.auth_mac);
  rc = cv__link_send(l, &m, err);
  if (rc) return rc;

  rc = handshake_wait(l, &m, deadline, stop_fd, "WELCOME", err);
  if (rc != CV__LINK_FRAME) return rc;
  if (m.type != CV_MSG_WELCOME) return handshake_other(l, &m, "WELCOME", err);
  unsigned char expect[CV_AUTH_MAC_BYTES];
  cv_auth_coordinator_mac(key, server_nonce, client_nonce, expect);
  int proven = cv_auth_mac_equal(expect, m.u.welcome.mac);
  sodium_memzero(expect, sizeof expect);
  if (!proven) {
    /* Whoever answered does not hold the secret: no unit from it can be
     * trusted, and asking again will not change that. */
    cv__log("coordinator failed to prove the secret (%s)", l->peer);
    cv__link_send_error(l, CV_EINVAL, "coordinator failed to prove the secret");
    return CV__HANDSHAKE_FATAL;
  }
  *welcome = m.u.welcome;
  return CV_OK;
}
