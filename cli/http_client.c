/* http_client.c: minimal HTTP/1.1 requests to the coordinator (http_client.h). */
#include "http_client.h"

#include <errno.h>
#include <netdb.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#define MAX_REPLY (4ull << 30)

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

static int send_all(int fd, const char *p, size_t n) {
  while (n) {
    ssize_t k = send(fd, p, n, MSG_NOSIGNAL);
    if (k < 0 && errno == EINTR) continue;
    if (k <= 0) return -1;
    p += k;
    n -= (size_t)k;
  }
  return 0;
}

int cv_http_request(const char *server, const char *method, const char *path, const char *token,
                    const char *json_body, cv_http_reply *reply, cv_error *err) {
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
  size_t blen = json_body ? strlen(json_body) : 0;
  char head[1024];
  int hn =
      snprintf(head, sizeof head,
               "%s %s HTTP/1.1\r\nHost: %s:%s\r\nConnection: close\r\nUser-Agent: "
               "converge\r\n%s%s%s%s%sContent-Length: %zu\r\n\r\n",
               method, path, host, port, token ? "Authorization: Bearer " : "", token ? token : "",
               token ? "\r\n" : "", json_body ? "Content-Type: application/json" : "",
               json_body ? "\r\n" : "", blen);
  if (hn < 0 || (size_t)hn >= sizeof head || send_all(fd, head, (size_t)hn) ||
      (blen && send_all(fd, json_body, blen))) {
    close(fd);
    return cv_error_set(err, CV_EIO, server, 0, "cannot send the request");
  }
  size_t cap = 65536, len = 0;
  unsigned char *buf = malloc(cap + 1);
  for (;;) {
    if (!buf) {
      close(fd);
      return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
    }
    if (len == cap) {
      if (cap >= MAX_REPLY) {
        free(buf);
        close(fd);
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
      free(buf);
      close(fd);
      return cv_error_set(err, CV_EIO, server, 0, "reading the reply: %s", strerror(errno));
    }
    if (k == 0) break;
    len += (size_t)k;
  }
  close(fd);
  buf[len] = '\0';
  int status = 0;
  unsigned char *body = (unsigned char *)strstr((char *)buf, "\r\n\r\n");
  if (sscanf((char *)buf, "HTTP/1.%*d %d", &status) != 1 || !body) {
    free(buf);
    return cv_error_set(err, CV_EIO, server, 0, "not an HTTP reply");
  }
  body += 4;
  size_t blen_reply = len - (size_t)(body - buf);
  /* Content-Length, when given, must match what came (a cut-off reply). */
  const char *cl = strcasestr((char *)buf, "\r\nContent-Length:");
  if (cl && cl < (char *)body) {
    unsigned long long want = strtoull(cl + 17, NULL, 10);
    if (want != blen_reply) {
      free(buf);
      return cv_error_set(err, CV_EIO, server, 0, "reply cut off: %zu of %llu bytes", blen_reply,
                          want);
    }
  }
  memmove(buf, body, blen_reply);
  buf[blen_reply] = '\0';
  reply->status = status;
  reply->body = buf;
  reply->len = blen_reply;
  return CV_OK;
}

void cv_http_reply_free(cv_http_reply *r) {
  if (!r) return;
  free(r->body);
  r->body = NULL;
  r->len = 0;
}
