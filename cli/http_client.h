/* http_client.h: the few HTTP/1.1 requests the `converge` client makes to a
 * coordinator (HTTP_API.md): plain TCP, one request per connection
 * (Connection: close), a body of known length sent from memory or streamed
 * from a callback (a scene upload of hundreds of MB is never held twice),
 * replies with a Content-Length, chunked, or ended by the close. No TLS:
 * the API listens on loopback. */
#ifndef CV_HTTP_CLIENT_H
#define CV_HTTP_CLIENT_H

#include "cv_error.h"

#include <stddef.h>
#include <stdint.h>

/* Reads the next up to n bytes of a streamed body into buf: returns how
 * many (> 0), or a negative CV_E code with err. Called until len bytes
 * came; returning 0 before that is an error. */
typedef long long (*cv_http_read_cb)(void *user, void *buf, size_t n, cv_error *err);

/* A request body: len bytes of type (borrowed), from data (borrowed) or,
 * when data is NULL, from read(user, ...). */
typedef struct cv_http_body {
  const char *type;
  uint64_t len;
  const void *data;
  cv_http_read_cb read;
  void *user;
} cv_http_body;

typedef struct cv_http_reply {
  int status;          /* 200, 404, ... */
  unsigned char *body; /* new (free), NUL-terminated; len bytes before the NUL */
  size_t len;
} cv_http_reply;

/* Sends METHOD server/path (server "http://HOST:PORT", borrowed) with an
 * optional Bearer token and body (NULL: none); fills reply. When the server
 * answers before taking the whole body (and closes), that answer is the
 * reply. Returns 0 (any HTTP status), or CV_EINVAL (a bad URL), CV_EIO
 * (cannot connect or send, or a broken reply), CV_ELIMIT (a reply over 4
 * GiB), CV_ENOMEM, or the body callback's error, with err. */
int cv_http_request(const char *server, const char *method, const char *path, const char *token,
                    const cv_http_body *body, cv_http_reply *reply, cv_error *err);

void cv_http_reply_free(cv_http_reply *r);

#endif
