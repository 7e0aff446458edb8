/* http_client.c: minimal HTTP/1.1 requests to the coordinator (http_client.h). */
#include "http_client.h"

#include <errno.h>
#include <netdb.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <unistd.h>

#define MAX_REPLY (4ull << 30)
#define MAX_HEAD 65536         /* bytes of a reply's status line and headers */
#define SEND_CHUNK (256 << 10) /* a streamed body goes out in pieces of this */

/* "http://HOST:PORT[/]" into host and port. */
static int parse_server(const char *url, char *host, size_t hsize, char *port, size_t psize) {
  if (strncmp(url, "http://", 7) != 0) return -1;
  const char *h = url + 7, *end = h + strcspn(h, "/");
  const char *colon = NULL;
  for (const char *p = h; p < end; p++)
    if (*p == ':') colon = p;
  if (h[0] == '[') { /* [IPv6]:port */
    const char *close = memchr(h, ']', (size_t)(end - h));
    if (!close || close + 1 != colon) return -1;
    h++;
    if ((size_t)(close - h) >= hsize) return -1;
    memcpy(host, h, (size_t)(close - h));
    host[close - h] = '\0';
  } else {
    if (!colon || (size_t)(colon - h) >= hsize || colon == h) return -1;
    memcpy(host, h, (size_t)(colon - h));
    host[colon - h] = '\0';
  }
  size_t pl = (size_t)(end - colon - 1);
  if (!pl || pl >= psize) return -1;
  memcpy(port, colon + 1, pl);
  port[pl] = '\0';
  return 0;
}

/* Sends all n bytes (a short send is continued): 0, or -1 with errno. */
static int send_all(int fd, const void *data, size_t n) {
  const char *p = data;
  while (n) {
    ssize_t k = send(fd, p, n, MSG_NOSIGNAL);
    if (k < 0 && errno == EINTR) continue;
    if (k <= 0) {
      if (k == 0) errno = EPIPE;
      return -1;
    }
    p += k;
    n -= (size_t)k;
  }
  return 0;
}

/* Sends the body. Returns 0; 1 when the connection broke (errno kept in
 * *sock_errno: the server may have answered already, so the caller reads
 * on); or the callback's negative error. */
static int send_body(int fd, const cv_http_body *b, int *sock_errno, cv_error *err) {
  if (b->data) {
    if (send_all(fd, b->data, (size_t)b->len) == 0) return 0;
    *sock_errno = errno;
    return 1;
  }
  size_t cap = b->len < SEND_CHUNK ? (size_t)b->len : SEND_CHUNK;
  unsigned char *buf = malloc(cap ? cap : 1);
  if (!buf) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  uint64_t sent = 0;
  int rc = 0;
  while (!rc && sent < b->len) {
    uint64_t left = b->len - sent;
    size_t want = left < cap ? (size_t)left : cap;
    long long k = b->read(b->user, buf, want, err);
    if (k < 0) {
      rc = (int)k;
    } else if (k == 0 || (unsigned long long)k > want) {
      rc = cv_error_set(err, CV_EINTERNAL, NULL, 0,
                        "the request body ended at %llu of its %llu bytes",
                        (unsigned long long)sent, (unsigned long long)b->len);
    } else if (send_all(fd, buf, (size_t)k) != 0) {
      *sock_errno = errno;
      rc = 1;
    } else {
      sent += (uint64_t)k;
    }
  }
  free(buf);
  return rc;
}

/* A reply's head, once all of it came. */
typedef struct head {
  int status;
  size_t body_at; /* offset of the body */
  int chunked;
  int has_length;
  uint64_t length;
} head;

/* The value of header name in the header lines p[0..n), or NULL; *vlen its
 * length without surrounding blanks. */
static const char *header(const char *p, size_t n, const char *name, size_t *vlen) {
  size_t nl = strlen(name);
  const char *end = p + n;
  while (p < end) {
    const char *eol = memchr(p, '\n', (size_t)(end - p));
    if (!eol) eol = end;
    if ((size_t)(eol - p) > nl && strncasecmp(p, name, nl) == 0 && p[nl] == ':') {
      const char *v = p + nl + 1, *ve = eol;
      while (v < ve && (*v == ' ' || *v == '\t')) v++;
      while (ve > v && (ve[-1] == '\r' || ve[-1] == ' ' || ve[-1] == '\t')) ve--;
      *vlen = (size_t)(ve - v);
      return v;
    }
    p = eol + 1;
  }
  return NULL;
}

/* Parses the head of buf[0..len), skipping interim 1xx replies: 1 with h
 * filled, 0 when it has not all come yet, -1 when it is not HTTP. */
static int parse_head(const char *buf, size_t len, head *h) {
  size_t at = 0;
  for (;;) {
    size_t scan = len - at < MAX_HEAD ? len - at : MAX_HEAD;
    const char *end = memmem(buf + at, scan, "\r\n\r\n", 4);
    if (!end) return scan == MAX_HEAD ? -1 : 0;
    const char *s = buf + at;
    size_t hl = (size_t)(end - s) + 2; /* the lines, each ending in CRLF */
    if (hl < 14 || memcmp(s, "HTTP/1.", 7) != 0 || s[8] != ' ') return -1;
    int status = 0;
    for (int i = 9; i < 12; i++) {
      if (s[i] < '0' || s[i] > '9') return -1;
      status = status * 10 + (s[i] - '0');
    }
    if (status < 100 || (s[12] != ' ' && s[12] != '\r')) return -1;
    at += hl + 2;
    if (status < 200) continue; /* 100 Continue and the like */
    memset(h, 0, sizeof *h);
    h->status = status;
    h->body_at = at;
    size_t vl;
    const char *v = header(s, hl, "Transfer-Encoding", &vl);
    if (v && vl >= 7 && strncasecmp(v + vl - 7, "chunked", 7) == 0) h->chunked = 1;
    v = header(s, hl, "Content-Length", &vl);
    if (v && !h->chunked) {
      uint64_t n = 0;
      if (!vl) return -1;
      for (size_t i = 0; i < vl; i++) {
        if (v[i] < '0' || v[i] > '9' || n > (UINT64_MAX - 9) / 10) return -1;
        n = n * 10 + (uint64_t)(v[i] - '0');
      }
      h->has_length = 1;
      h->length = n;
    }
    return 1;
  }
}

/* Decodes a chunked body p[0..n) in place into *out bytes: 0, or -1 when
 * it is malformed or cut off. Trailers are ignored. */
static int dechunk(unsigned char *p, size_t n, size_t *out) {
  size_t r = 0, w = 0;
  for (;;) {
    uint64_t size = 0;
    int digits = 0;
    for (; r < n; r++, digits++) {
      unsigned char c = p[r];
      int d = c >= '0' && c <= '9'   ? c - '0'
              : c >= 'a' && c <= 'f' ? c - 'a' + 10
              : c >= 'A' && c <= 'F' ? c - 'A' + 10
                                     : -1;
      if (d < 0) break;
      if (size > (UINT64_MAX >> 4)) return -1;
      size = size * 16 + (uint64_t)d;
    }
    if (!digits) return -1;
    while (r < n && p[r] != '\n') r++; /* chunk extensions */
    if (r >= n) return -1;
    r++;
    if (size == 0) break;
    if (size > n - r) return -1;
    memmove(p + w, p + r, (size_t)size);
    w += (size_t)size;
    r += (size_t)size;
    if (n - r < 2 || p[r] != '\r' || p[r + 1] != '\n') return -1;
    r += 2;
  }
  *out = w;
  return 0;
}

/* Reads the reply until the server closes, or until its Content-Length
 * came. *buf is new; 0, or an error with err. */
static int read_reply(int fd, const char *server, unsigned char **out, size_t *out_len,
                      cv_error *err) {
  size_t cap = 65536, len = 0;
  unsigned char *buf = malloc(cap + 1);
  head h;
  int have_head = 0;
  for (;;) {
    if (!buf) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
    if (len == cap) {
      if (cap >= MAX_REPLY) {
        free(buf);
        return cv_error_set(err, CV_ELIMIT, server, 0, "reply over 4 GiB");
      }
      cap *= 2;
      unsigned char *grown = realloc(buf, cap + 1);
      if (!grown) free(buf);
      buf = grown;
      continue;
    }
    ssize_t k = recv(fd, buf + len, cap - len, 0);
    if (k < 0 && errno == EINTR) continue;
    if (k < 0) {
      int e = errno;
      free(buf);
      /* A reset before anything came: no reply (the caller says why). */
      if (len == 0 && (e == ECONNRESET || e == EPIPE)) return 1;
      return cv_error_set(err, CV_EIO, server, 0, "reading the reply: %s", strerror(e));
    }
    if (k == 0) break;
    len += (size_t)k;
    if (!have_head) have_head = parse_head((const char *)buf, len, &h) == 1;
    if (have_head && h.has_length && len - h.body_at >= h.length) break;
  }
  *out = buf;
  *out_len = len;
  return 0;
}

int cv_http_request(const char *server, const char *method, const char *path, const char *token,
                    const cv_http_body *body, cv_http_reply *reply, cv_error *err) {
  memset(reply, 0, sizeof *reply);
  char host[256], port[16];
  if (parse_server(server, host, sizeof host, port, sizeof port))
    return cv_error_set(err, CV_EINVAL, server, 0,
                        "the server must be http://HOST:PORT, e.g. http://127.0.0.1:8470");
  struct addrinfo hints = {0}, *res = NULL;
  hints.ai_socktype = SOCK_STREAM;
  int g = getaddrinfo(host, port, &hints, &res);
  if (g) return cv_error_set(err, CV_EIO, server, 0, "cannot resolve: %s", gai_strerror(g));
  int fd = -1;
  for (struct addrinfo *a = res; a && fd < 0; a = a->ai_next) {
    fd = socket(a->ai_family, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd >= 0 && connect(fd, a->ai_addr, a->ai_addrlen) != 0) {
      close(fd);
      fd = -1;
    }
  }
  freeaddrinfo(res);
  if (fd < 0)
    return cv_error_set(err, CV_EIO, server, 0, "cannot connect: %s (is converged running?)",
                        strerror(errno));
  /* IPv6 literals go back in brackets. */
  int v6 = strchr(host, ':') != NULL;
  char head_text[1024];
  int hn = snprintf(head_text, sizeof head_text,
                    "%s %s HTTP/1.1\r\nHost: %s%s%s:%s\r\nConnection: close\r\nUser-Agent: "
                    "converge\r\n%s%s%s%s%s%sContent-Length: %llu\r\n\r\n",
                    method, path, v6 ? "[" : "", host, v6 ? "]" : "", port,
                    token ? "Authorization: Bearer " : "", token ? token : "", token ? "\r\n" : "",
                    body ? "Content-Type: " : "", body ? body->type : "", body ? "\r\n" : "",
                    body ? (unsigned long long)body->len : 0ull);
  int sock_errno = 0, rc = 0;
  if (hn < 0 || (size_t)hn >= sizeof head_text) {
    close(fd);
    return cv_error_set(err, CV_EINVAL, server, 0, "request head too long");
  }
  if (send_all(fd, head_text, (size_t)hn) != 0) {
    sock_errno = errno;
    rc = 1;
  }
  explicit_bzero(head_text, sizeof head_text); /* it held the token */
  if (!rc && body && body->len) rc = send_body(fd, body, &sock_errno, err);
  if (rc < 0) {
    close(fd);
    return rc;
  }
  unsigned char *buf = NULL;
  size_t len = 0;
  int got = read_reply(fd, server, &buf, &len, err);
  close(fd);
  if (got < 0) return got;
  head h;
  int parsed = got == 0 ? parse_head((const char *)buf, len, &h) : -1;
  if (parsed != 1) {
    free(buf);
    if (rc)
      return cv_error_set(err, CV_EIO, server, 0, "cannot send the request: %s",
                          strerror(sock_errno));
    if (got) return cv_error_set(err, CV_EIO, server, 0, "the connection was reset, no reply");
    return cv_error_set(err, CV_EIO, server, 0, len ? "not an HTTP reply" : "no reply");
  }
  size_t blen = len - h.body_at;
  if (h.chunked) {
    if (dechunk(buf + h.body_at, blen, &blen) != 0) {
      free(buf);
      return cv_error_set(err, CV_EIO, server, 0, "a broken or cut-off chunked reply");
    }
  } else if (h.has_length) {
    if (blen < h.length) {
      free(buf);
      return cv_error_set(err, CV_EIO, server, 0, "reply cut off: %zu of %llu bytes", blen,
                          (unsigned long long)h.length);
    }
    blen = (size_t)h.length;
  }
  memmove(buf, buf + h.body_at, blen);
  buf[blen] = '\0';
  reply->status = h.status;
  reply->body = buf;
  reply->len = blen;
  return CV_OK;
}

void cv_http_reply_free(cv_http_reply *r) {
  if (!r) return;
  free(r->body);
  r->body = NULL;
  r->len = 0;
}
