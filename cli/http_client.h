/* http_client.h: the few HTTP/1.1 requests the `converge` client makes to a
 * coordinator (HTTP_API.md): plain TCP, one request per connection,
 * responses with a Content-Length. No TLS: the API listens on loopback. */
#ifndef CV_HTTP_CLIENT_H
#define CV_HTTP_CLIENT_H

#include "cv_error.h"

#include <stddef.h>

typedef struct cv_http_reply {
  int status;          /* 200, 404, ... */
  unsigned char *body; /* new (free), NUL-terminated; len bytes before the NUL */
  size_t len;
} cv_http_reply;

/* Sends METHOD server/path (server "http://HOST:PORT", borrowed) with an
 * optional Bearer token and JSON body; fills reply. Returns 0 (any HTTP
 * status), or CV_EINVAL (a bad URL), CV_EIO (cannot connect, or a broken
 * reply), CV_ELIMIT (a reply over 4 GiB) with err. */
int cv_http_request(const char *server, const char *method, const char *path, const char *token,
                    const char *json_body, cv_http_reply *reply, cv_error *err);

void cv_http_reply_free(cv_http_reply *r);

#endif
