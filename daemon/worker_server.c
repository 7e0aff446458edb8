/* worker_server.c: worker connections on one thread (cv_worker_server.h).
 * Each connection is a small state machine: HELLO -> CHALLENGE, AUTH ->
 * WELCOME or REFUSED, then a session of requests, heartbeats, results, unit
 * failures and scene downloads. Reads go through a cv_wire_reader; writes
 * queue in a buffer flushed when the socket takes them, and scene files are
 * streamed chunk by chunk only while that buffer is short, so one slow
 * worker never holds a whole scene in memory. */
#include "cv_worker_server.h"

#include "daemon_log.h"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include "cv_monotonic.h"

#define HANDSHAKE_MS 10000
#define CLOSING_MS 5000 /* a peer that does not take its last frames is cut off */
/* After its last frame is out the connection is shut for writing and what
 * the peer still sends is read and dropped until it closes, for at most
 * this long: closing with its data unread would reset the connection, and
 * a reset can destroy the BYE or ERROR it has not read yet (a worker
 * sending results as the coordinator says BYE got a broken pipe). */
#define LINGER_MS 1000
#define READ_BUDGET_S 0.004
#define WRITE_HIGH_WATER (4u << 20) /* stop streaming a scene above this */

typedef enum { AWAIT_HELLO, AWAIT_AUTH, READY, CLOSING } conn_state;

typedef struct conn {
  int fd;
  conn_state state;
  char peer[64];
  cv_wire_reader reader;
  cv_wire_buf out;
  size_t out_at; /* bytes of out already sent */
  uint64_t worker_id;
  char name[CV_WIRE_NAME_MAX + 1];
  uint16_t cores;
  unsigned char client_nonce[CV_WIRE_NONCE_BYTES], server_nonce[CV_WIRE_NONCE_BYTES];
  uint32_t wants; /* units asked for and not yet given */
  uint64_t last_heard_ms, opened_ms, welcomed_ms, closing_ms, shut_ms;
  int peer_closed; /* EOF or an error from it: nothing more to read or send */
  int said_bye;    /* the worker stopped cleanly (BYE) */
  int write_shut;  /* shutdown(SHUT_WR) done, lingering for the peer's close */
  /* A scene being streamed. */
  FILE *scene;
  unsigned char scene_hash[CV_WIRE_HASH_BYTES];
  uint64_t scene_size, scene_sent;
} conn;

struct cv_worker_server {
  cv_worker_server_config cfg;
  cv_farm *farm;
  int listen_fd;
  uint16_t port;
  conn *conns;
  size_t num_conns, cap_conns;
  uint64_t next_worker_id;
  struct pollfd *fds;
  cv_worker_event_cb on_worker;
  void *on_worker_user;
  size_t next_reader;  /* where the next round starts reading */
  double round_work_s; /* the last poll's time after the wait */
  int watch_fd;        /* another fd whose readiness ends the wait, or -1 */
};

void cv_worker_server_on_worker(cv_worker_server *s, cv_worker_event_cb cb, void *user) {
  s->on_worker = cb;
  s->on_worker_user = user;
}

/* Tells the daemon a worker came or went (for its store). */
static void worker_event(cv_worker_server *s, const conn *c, int connected, uint64_t now) {
  if (!s->on_worker) return;
  cv_worker_info w;
  memset(&w, 0, sizeof w);
  w.worker_id = c->worker_id;
  snprintf(w.name, sizeof w.name, "%s", c->name);
  snprintf(w.peer, sizeof w.peer, "%s", c->peer);
  w.cores = c->cores;
  w.connected_ms = now - c->welcomed_ms;
  s->on_worker(s->on_worker_user, &w, connected);
}

static uint64_t now_ms(void) { return (uint64_t)(cv__monotonic_seconds() * 1000.0); }

/* ---- setup ---- */

static int parse_address(const char *text, char *host, size_t hsize, char *port, size_t psize) {
  const char *colon = strrchr(text, ':');
  if (!colon || colon == text || !colon[1]) return -1;
  const char *h = text;
  size_t hl = (size_t)(colon - text);
  if (h[0] == '[' && hl >= 2 && h[hl - 1] == ']') {
    h++;
    hl -= 2;
  }
  if (hl >= hsize || strlen(colon + 1) >= psize) return -1;
  memcpy(host, h, hl);
  host[hl] = '\0';
  snprintf(port, psize, "%s", colon + 1);
  for (const char *p = port; *p; p++)
    if (*p < '0' || *p > '9') return -1;
  return 0;
}

int cv_worker_server_new(const cv_worker_server_config *cfg, cv_farm *farm, cv_worker_server **out,
                         cv_error *err) {
  char host[256], port[16];
  if (!cfg->listen || parse_address(cfg->listen, host, sizeof host, port, sizeof port))
    return cv_error_set(err, CV_EINVAL, cfg->listen, 0,
                        "worker listen address must be HOST:PORT, e.g. 127.0.0.1:8471");
  if (!cfg->secret || cfg->secret->len < CV_AUTH_KEY_MIN)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "worker server: no secret");
  if (!cfg->heartbeat_ms || cfg->lease_ms <= cfg->heartbeat_ms)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "heartbeat %u ms with a lease of %u ms: the lease must be longer",
                        cfg->heartbeat_ms, cfg->lease_ms);
  struct addrinfo hints = {0}, *res = NULL;
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  int gai = getaddrinfo(host, port, &hints, &res);
  if (gai)
    return cv_error_set(err, CV_EINVAL, cfg->listen, 0, "cannot resolve: %s", gai_strerror(gai));
  int fd = socket(res->ai_family, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  int one = 1;
  if (fd >= 0) setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  if (fd < 0 || bind(fd, res->ai_addr, res->ai_addrlen) != 0 || listen(fd, 64) != 0) {
    int saved = errno;
    if (fd >= 0) close(fd);
    freeaddrinfo(res);
    return cv_error_set(err, CV_EIO, cfg->listen, 0, "cannot listen: %s", strerror(saved));
  }
  freeaddrinfo(res);
  struct sockaddr_storage ss;
  socklen_t sl = sizeof ss;
  uint16_t bound = 0;
  if (getsockname(fd, (struct sockaddr *)&ss, &sl) == 0)
    bound = ntohs(ss.ss_family == AF_INET6 ? ((struct sockaddr_in6 *)&ss)->sin6_port
                                           : ((struct sockaddr_in *)&ss)->sin_port);
  cv_worker_server *s = calloc(1, sizeof *s);
  if (!s) {
    close(fd);
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  }
  s->cfg = *cfg;
  s->farm = farm;
  s->listen_fd = fd;
  s->watch_fd = -1;
  s->port = bound;
  s->next_worker_id = 1;
  *out = s;
  return CV_OK;
}

uint16_t cv_worker_server_port(const cv_worker_server *s) { return s->port; }

size_t cv_worker_server_connections(const cv_worker_server *s) { return s->num_conns; }

size_t cv_worker_server_list(const cv_worker_server *s, cv_worker_info *out, size_t max) {
  size_t n = 0;
  uint64_t now = now_ms();
  for (size_t i = 0; i < s->num_conns; i++) {
    const conn *c = &s->conns[i];
    if (c->state != READY) continue;
    if (n < max) {
      cv_worker_info *w = &out[n];
      w->worker_id = c->worker_id;
      memcpy(w->name, c->name, sizeof w->name);
      memcpy(w->peer, c->peer, sizeof w->peer);
      w->cores = c->cores;
      w->connected_ms = now - c->welcomed_ms;
    }
    n++;
  }
  return n;
}

size_t cv_worker_server_workers(const cv_worker_server *s) {
  size_t n = 0;
  for (size_t i = 0; i < s->num_conns; i++) n += s->conns[i].state == READY;
  return n;
}

/* ---- sending ---- */

static void send_msg(conn *c, const cv_wire_msg *m) {
  cv_error err = {0};
  if (c->state == CLOSING) return;
  if (cv_wire_encode(m, &c->out, &err)) {
    cv__daemon_log("%s: cannot encode %s: %s", c->peer, cv_wire_type_name(m->type), err.message);
    c->state = CLOSING;
  }
}

/* Sends ERROR (or REFUSED during the handshake) and closes once written. */
static void fail_conn(conn *c, int code, const char *message) {
  static cv_wire_msg m;
  memset(&m, 0, sizeof m);
  if (c->state == AWAIT_AUTH && code == CV_EINVAL) {
    m.type = CV_MSG_REFUSED;
    cv_wire_text_copy(m.u.refused_reason, message);
  } else {
    m.type = CV_MSG_ERROR;
    m.u.error.code = code;
    cv_wire_text_copy(m.u.error.message, message);
  }
  send_msg(c, &m);
  c->state = CLOSING;
}

static void give_units(cv_worker_server *s, conn *c, uint64_t now) {
  static cv_msg_unit_assign assigns[16];
  static cv_wire_msg m;
  while (c->wants && c->state == READY) {
    size_t want = c->wants < 16 ? c->wants : 16;
    size_t n = cv_farm_next(s->farm, c->worker_id, now, assigns, want);
    for (size_t i = 0; i < n; i++) {
      memset(&m, 0, sizeof m);
      m.type = CV_MSG_UNIT_ASSIGN;
      m.u.assign = assigns[i];
      send_msg(c, &m);
    }
    c->wants -= (uint32_t)n;
    if (n < want) break; /* nothing more to hand out now */
  }
}

/* Appends scene chunks while the output buffer is short. */
static void stream_scene(conn *c) {
  static cv_wire_msg m;
  static unsigned char chunk[CV_WIRE_MAX_CHUNK];
  while (c->scene && c->state == READY && c->out.len - c->out_at < WRITE_HIGH_WATER) {
    size_t want = c->scene_size - c->scene_sent < CV_WIRE_MAX_CHUNK
                      ? (size_t)(c->scene_size - c->scene_sent)
                      : CV_WIRE_MAX_CHUNK;
    size_t got = fread(chunk, 1, want, c->scene);
    if (got != want) {
      fclose(c->scene);
      c->scene = NULL;
      fail_conn(c, CV_EIO, "the scene file could not be read");
      return;
    }
    memset(&m, 0, sizeof m);
    m.type = CV_MSG_SCENE_CHUNK;
    memcpy(m.u.chunk.hash, c->scene_hash, CV_WIRE_HASH_BYTES);
    m.u.chunk.total = c->scene_size;
    m.u.chunk.offset = c->scene_sent;
    m.u.chunk.length = (uint32_t)got;
    m.u.chunk.data = chunk;
    send_msg(c, &m);
    c->scene_sent += got;
    if (c->scene_sent == c->scene_size) {
      fclose(c->scene);
      c->scene = NULL;
    }
  }
}

/* ---- frames ---- */

/* Units of a job that failed, for UNIT_CANCEL to their holders; more are
 * cancelled too, just not told: their results drop. */
static cv_unit failed_job_units[1024];
#define FAILED_JOB_UNITS_MAX (sizeof failed_job_units / sizeof failed_job_units[0])

static void cancel_failed_job_units(cv_worker_server *s, size_t count) {
  if (count)
    cv_worker_server_cancel_units(s, failed_job_units,
                                  count < FAILED_JOB_UNITS_MAX ? count : FAILED_JOB_UNITS_MAX);
}

/* A unit the worker could not render: it goes to the next request, and a
 * job that fails with it has its other units cancelled on their holders.
 * A report for a unit the worker no longer holds is a late one, crossed
 * with an expiry or a cancel: logged and ignored, the session goes on. */
static void unit_failed(cv_worker_server *s, conn *c, const cv_msg_unit_failed *uf) {
  cv_unit *leased = failed_job_units;
  size_t count = 0;
  cv_error err = {0};
  if (cv_farm_unit_failed(s->farm, c->worker_id, uf->unit_id, uf->code, uf->message, leased,
                          FAILED_JOB_UNITS_MAX, &count, &err)) {
    cv__daemon_log("worker %llu (%s): UNIT_FAILED ignored: %s", (unsigned long long)c->worker_id,
                   c->name, err.message);
    return;
  }
  cv__daemon_log("worker %llu (%s): unit %llu failed (%s): %s", (unsigned long long)c->worker_id,
                 c->name, (unsigned long long)uf->unit_id, cv_strerror(uf->code), uf->message);
  cancel_failed_job_units(s, count);
}

static void handle(cv_worker_server *s, conn *c, const cv_wire_msg *m, uint64_t now) {
  static cv_wire_msg out;
  char text[CV_ERROR_MESSAGE_MAX + 64];
  switch (c->state) {
    case AWAIT_HELLO:
      if (m->type != CV_MSG_HELLO) break;
      c->cores = m->u.hello.cores;
      snprintf(c->name, sizeof c->name, "%s", m->u.hello.name);
      memcpy(c->client_nonce, m->u.hello.client_nonce, CV_WIRE_NONCE_BYTES);
      cv_auth_nonce(c->server_nonce);
      memset(&out, 0, sizeof out);
      out.type = CV_MSG_CHALLENGE;
      memcpy(out.u.challenge_nonce, c->server_nonce, CV_WIRE_NONCE_BYTES);
      send_msg(c, &out);
      c->state = AWAIT_AUTH;
      return;
    case AWAIT_AUTH: {
      if (m->type != CV_MSG_AUTH) break;
      unsigned char expect[CV_AUTH_MAC_BYTES];
      cv_auth_worker_mac(s->cfg.secret, c->server_nonce, c->client_nonce, expect);
      if (!cv_auth_mac_equal(expect, m->u.auth_mac)) {
        cv__daemon_log("worker %s (%s) refused: wrong secret", c->peer, c->name);
        fail_conn(c, CV_EINVAL, "wrong secret");
        return;
      }
      c->worker_id = s->next_worker_id++;
      memset(&out, 0, sizeof out);
      out.type = CV_MSG_WELCOME;
      out.u.welcome.worker_id = c->worker_id;
      out.u.welcome.heartbeat_ms = s->cfg.heartbeat_ms;
      out.u.welcome.lease_ms = s->cfg.lease_ms;
      cv_auth_coordinator_mac(s->cfg.secret, c->server_nonce, c->client_nonce, out.u.welcome.mac);
      send_msg(c, &out);
      if (cv_farm_worker_joined(s->farm, c->worker_id)) {
        fail_conn(c, CV_ENOMEM, "the coordinator is out of memory");
        return;
      }
      c->state = READY;
      c->welcomed_ms = now;
      cv__daemon_log("worker %llu connected: %s (%s), %u cores", (unsigned long long)c->worker_id,
                     c->name, c->peer, c->cores);
      worker_event(s, c, 1, now);
      return;
    }
    case READY:
      switch (m->type) {
        case CV_MSG_UNIT_REQUEST:
          c->wants += m->u.request_slots;
          if (c->wants > 1024) c->wants = 1024;
          give_units(s, c, now);
          return;
        case CV_MSG_HEARTBEAT:
          cv_farm_heartbeat(s->farm, c->worker_id, m->u.heartbeat.unit_ids, m->u.heartbeat.count,
                            now);
          return;
        case CV_MSG_UNIT_RESULT: {
          cv_error err = {0};
          int merged;
          uint64_t other = 0;
          if (cv_farm_result(s->farm, c->worker_id, &m->u.result, &merged, &other, &err)) {
            cv__daemon_log("worker %llu (%s): bad result: %s", (unsigned long long)c->worker_id,
                           c->name, err.message);
            fail_conn(c, err.code ? err.code : CV_EPARSE, err.message);
          } else if (other) {
            /* The unit had been handed out again: its new holder can stop. */
            for (size_t i = 0; i < s->num_conns; i++)
              if (s->conns[i].worker_id == other && s->conns[i].state == READY) {
                memset(&out, 0, sizeof out);
                out.type = CV_MSG_UNIT_CANCEL;
                out.u.cancel_unit_id = m->u.result.unit_id;
                send_msg(&s->conns[i], &out);
              }
          }
          return;
        }
        case CV_MSG_UNIT_FAILED:
          unit_failed(s, c, &m->u.unit_failed);
          return;
        case CV_MSG_SCENE_REQUEST: {
          uint64_t size = 0;
          const char *path = cv_farm_scene_path(s->farm, m->u.scene_request_hash, &size);
          if (!path) {
            fail_conn(c, CV_ENOTFOUND, "no scene of that hash");
            return;
          }
          if (c->scene) fclose(c->scene);
          c->scene = fopen(path, "rb");
          if (!c->scene) {
            fail_conn(c, CV_EIO, "the scene file could not be opened");
            return;
          }
          memcpy(c->scene_hash, m->u.scene_request_hash, CV_WIRE_HASH_BYTES);
          c->scene_size = size;
          c->scene_sent = 0;
          stream_scene(c);
          return;
        }
        case CV_MSG_BYE:
          c->said_bye = 1; /* a clean stop: not counted against its jobs */
          c->state = CLOSING;
          return;
        case CV_MSG_ERROR:
          cv__daemon_log("worker %llu (%s) reports: %s", (unsigned long long)c->worker_id, c->name,
                         m->u.error.message);
          c->state = CLOSING;
          return;
        default:
          break;
      }
      break;
    case CLOSING:
      return;
  }
  snprintf(text, sizeof text, "unexpected %s frame %s", cv_wire_type_name(m->type),
           c->state == READY ? "in a session" : "during the handshake");
  cv__daemon_log("%s (%s): %s", c->peer, c->name[0] ? c->name : "?", text);
  fail_conn(c, CV_EPARSE, text);
}

static void on_readable(cv_worker_server *s, conn *c, uint64_t now) {
  static unsigned char buf[65536];
  static cv_wire_msg m;
  ssize_t got = recv(c->fd, buf, sizeof buf, 0);
  if (got == 0 || (got < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
    c->state = CLOSING;
    c->peer_closed = 1;
    c->out.len = c->out_at = 0; /* the peer is gone: nothing more to send */
    return;
  }
  if (got < 0) return;
  c->last_heard_ms = now;
  size_t at = 0;
  while (at < (size_t)got && c->state != CLOSING) {
    size_t used = 0;
    cv_error err = {0};
    int rc = cv_wire_reader_push(&c->reader, buf + at, (size_t)got - at, &used, &err);
    at += used;
    if (rc < 0) {
      cv__daemon_log("%s (%s): bad frame: %s", c->peer, c->name[0] ? c->name : "?", err.message);
      fail_conn(c, rc, err.message);
      return;
    }
    if (rc == 0) continue;
    rc = cv_wire_decode(c->reader.header.type, c->reader.payload, c->reader.payload_len, &m, &err);
    if (rc) {
      /* The decoder's message names the field; the peer is told the type. */
      char text[CV_ERROR_MESSAGE_MAX + 32];
      snprintf(text, sizeof text, "bad %s: %s", cv_wire_type_name(c->reader.header.type),
               err.message);
      cv__daemon_log("%s (%s): %s", c->peer, c->name[0] ? c->name : "?", text);
      fail_conn(c, rc, text);
      return;
    }
    handle(s, c, &m, now);
    cv_wire_reader_next(&c->reader);
  }
}

static void on_writable(conn *c) {
  while (c->out_at < c->out.len) {
    ssize_t n = send(c->fd, c->out.data + c->out_at, c->out.len - c->out_at, MSG_NOSIGNAL);
    if (n < 0) {
      if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) return;
      c->state = CLOSING;
      c->peer_closed = 1;
      c->out_at = c->out.len;
      return;
    }
    c->out_at += (size_t)n;
  }
  c->out.len = c->out_at = 0;
}

static void close_conn(cv_worker_server *s, size_t i) {
  conn *c = &s->conns[i];
  if (c->worker_id) {
    worker_event(s, c, 0, now_ms());
    uint64_t gone = c->worker_id;
    c->worker_id = 0; /* not among the holders told to cancel */
    size_t count =
        cv_farm_worker_lost(s->farm, gone, !c->said_bye, failed_job_units, FAILED_JOB_UNITS_MAX);
    cv__daemon_log("worker %llu (%s) disconnected", (unsigned long long)gone, c->name);
    cancel_failed_job_units(s, count);
  }
  close(c->fd);
  if (c->scene) fclose(c->scene);
  cv_wire_reader_free(&c->reader);
  cv_wire_buf_free(&c->out);
  s->conns[i] = s->conns[--s->num_conns];
}

static void accept_all(cv_worker_server *s, uint64_t now) {
  for (;;) {
    struct sockaddr_storage ss;
    socklen_t sl = sizeof ss;
    int fd = accept4(s->listen_fd, (struct sockaddr *)&ss, &sl, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) return;
    if (s->num_conns >= s->cfg.max_connections) {
      cv__daemon_log("refusing a connection: %zu open, the limit", s->num_conns);
      close(fd);
      continue;
    }
    if (s->num_conns == s->cap_conns) {
      size_t cap = s->cap_conns ? 2 * s->cap_conns : 16;
      conn *grown = realloc(s->conns, cap * sizeof *grown);
      struct pollfd *fds = realloc(s->fds, (cap + 2) * sizeof *fds);
      if (fds) s->fds = fds;
      if (!grown || !fds) {
        if (grown) s->conns = grown;
        close(fd);
        continue;
      }
      s->conns = grown;
      s->cap_conns = cap;
    }
    int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    conn *c = &s->conns[s->num_conns++];
    memset(c, 0, sizeof *c);
    c->fd = fd;
    c->state = AWAIT_HELLO;
    c->opened_ms = c->last_heard_ms = now;
    char host[INET6_ADDRSTRLEN] = "?";
    uint16_t port = 0;
    if (ss.ss_family == AF_INET) {
      inet_ntop(AF_INET, &((struct sockaddr_in *)&ss)->sin_addr, host, sizeof host);
      port = ntohs(((struct sockaddr_in *)&ss)->sin_port);
    } else if (ss.ss_family == AF_INET6) {
      inet_ntop(AF_INET6, &((struct sockaddr_in6 *)&ss)->sin6_addr, host, sizeof host);
      port = ntohs(((struct sockaddr_in6 *)&ss)->sin6_port);
    }
    snprintf(c->peer, sizeof c->peer, "%s:%u", host, port);
  }
}

int cv_worker_server_poll(cv_worker_server *s, int timeout_ms) {
  if (!s->fds) {
    s->fds = malloc(2 * sizeof *s->fds); /* the listener and the watched fd */
    if (!s->fds) return CV_ENOMEM;
  }
  s->fds[0] = (struct pollfd){s->listen_fd, POLLIN, 0};
  for (size_t i = 0; i < s->num_conns; i++) {
    conn *c = &s->conns[i];
    short ev = POLLIN;
    if (c->out_at < c->out.len) ev |= POLLOUT;
    s->fds[i + 1] = (struct pollfd){c->fd, ev, 0};
  }
  size_t polled = s->num_conns, nfds = polled + 1;
  if (s->watch_fd >= 0) s->fds[nfds++] = (struct pollfd){s->watch_fd, POLLIN, 0};
  int n = poll(s->fds, nfds, timeout_ms);
  if (n < 0 && errno != EINTR) return CV_EIO;
  uint64_t now = now_ms();
  double woke = cv__monotonic_seconds();
  /* A round reads for at most READ_BUDGET_S, starting after where the last
   * one stopped: with many workers sending results at once, the daemon's
   * loop still comes round to HTTP every few ms, and every worker gets its
   * turn. What is left unread stays readable for the next round. */
  double started = cv__monotonic_seconds();
  size_t first = polled ? s->next_reader % polled : 0;
  for (size_t k = 0; n > 0 && k < polled; k++) {
    size_t i = (first + k) % polled;
    if (k && cv__monotonic_seconds() - started > READ_BUDGET_S) {
      s->next_reader = i;
      break;
    }
    conn *c = &s->conns[i];
    short re = s->fds[i + 1].revents;
    if (re & (POLLIN | POLLHUP | POLLERR)) on_readable(s, c, now);
    if (re & POLLOUT) on_writable(c);
  }
  if (n > 0 && (s->fds[0].revents & POLLIN)) accept_all(s, now);
  (void)cv_farm_expire(s->farm, now);
  for (size_t i = 0; i < s->num_conns;) {
    conn *c = &s->conns[i];
    if (c->state != CLOSING) {
      uint64_t quiet = now - c->last_heard_ms;
      if (c->state != READY && now - c->opened_ms > HANDSHAKE_MS)
        fail_conn(c, CV_EPARSE, "handshake not finished in time");
      else if (c->state == READY && quiet > s->cfg.lease_ms) {
        cv__daemon_log("worker %llu (%s) silent for %llu ms: dropped",
                       (unsigned long long)c->worker_id, c->name, (unsigned long long)quiet);
        fail_conn(c, CV_EPARSE, "no heartbeat within the lease");
      } else {
        give_units(s, c, now); /* work may have appeared (a new pass) */
        stream_scene(c);
      }
      if (c->out_at < c->out.len) on_writable(c);
    }
    if (c->state == CLOSING && !c->closing_ms) c->closing_ms = now;
    if (c->state == CLOSING && !c->peer_closed && !c->write_shut && c->out_at >= c->out.len) {
      shutdown(c->fd, SHUT_WR);
      c->write_shut = 1;
      c->shut_ms = now;
    }
    if (c->state == CLOSING && (c->peer_closed || (c->write_shut && now - c->shut_ms > LINGER_MS) ||
                                now - c->closing_ms > CLOSING_MS)) {
      close_conn(s, i);
      continue;
    }
    i++;
  }
  s->round_work_s = cv__monotonic_seconds() - woke;
  return CV_OK;
}

double cv_worker_server_round_seconds(const cv_worker_server *s) { return s->round_work_s; }

void cv_worker_server_watch_fd(cv_worker_server *s, int fd) { s->watch_fd = fd; }

void cv_worker_server_cancel_units(cv_worker_server *s, const cv_unit *units, size_t count) {
  cv_wire_msg m;
  for (size_t k = 0; k < count; k++)
    for (size_t i = 0; i < s->num_conns; i++) {
      conn *c = &s->conns[i];
      if (c->state != READY || c->worker_id != units[k].holder) continue;
      memset(&m, 0, sizeof m);
      m.type = CV_MSG_UNIT_CANCEL;
      m.u.cancel_unit_id = units[k].unit_id;
      send_msg(c, &m);
    }
}

void cv_worker_server_say_bye(cv_worker_server *s) {
  cv_wire_msg m;
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_BYE;
  for (size_t i = 0; i < s->num_conns; i++) {
    send_msg(&s->conns[i], &m);
    s->conns[i].state = CLOSING;
  }
}

void cv_worker_server_free(cv_worker_server *s) {
  if (!s) return;
  cv_worker_server_say_bye(s);
  for (size_t i = 0; i < s->num_conns; i++) on_writable(&s->conns[i]);
  while (s->num_conns) close_conn(s, s->num_conns - 1);
  close(s->listen_fd);
  free(s->conns);
  free(s->fds);
  free(s);
}
