/* cv_worker_server.h: the coordinator's side of the worker protocol
 * (PROTOCOL.md): a listening TCP socket and every worker connection on one
 * thread with poll(2), the handshake, and the frames of a session, handed to
 * the farm (cv_farm.h). A connection that sends a bad frame, fails the
 * handshake or goes silent is closed with an ERROR (or REFUSED) frame; the
 * others go on. */
#ifndef CV_WORKER_SERVER_H
#define CV_WORKER_SERVER_H

#include "cv_auth.h"
#include "cv_error.h"
#include "cv_farm.h"
#include "cv_scheduler.h"

#include <stddef.h>
#include <stdint.h>

typedef struct cv_worker_server cv_worker_server;

typedef struct cv_worker_server_config {
  const char *listen;        /* "HOST:PORT" (port 0: any free one); borrowed */
  const cv_auth_key *secret; /* borrowed, must outlive the server */
  uint32_t heartbeat_ms;     /* told to workers in WELCOME */
  uint32_t lease_ms;         /* > heartbeat_ms; a silent worker is dropped after it */
  size_t max_connections;    /* beyond it a new connection is refused */
} cv_worker_server_config;

/* Binds and listens. *out is new (cv_worker_server_free); farm is borrowed.
 * Returns 0, CV_EINVAL (bad address, with err) or CV_EIO (bind/listen
 * failed, with err). */
int cv_worker_server_new(const cv_worker_server_config *cfg, cv_farm *farm, cv_worker_server **out,
                         cv_error *err);

/* Closes every connection (after a BYE) and the socket. */
void cv_worker_server_free(cv_worker_server *s);

/* One round of the event loop: waits up to timeout_ms for sockets, then
 * accepts, reads, handles frames, writes, expires leases and drops silent
 * workers. Returns 0, or CV_EIO if poll itself failed. */
int cv_worker_server_poll(cv_worker_server *s, int timeout_ms);

/* How long the last cv_worker_server_poll worked after its wait (reading,
 * merging, answering): what it kept the daemon's loop from other work. */
double cv_worker_server_round_seconds(const cv_worker_server *s);

/* Also ends cv_worker_server_poll's wait when fd is readable (the HTTP
 * server's, so a request is answered at once, not after the wait); -1 for
 * none. The fd is only polled, never read. */
void cv_worker_server_watch_fd(cv_worker_server *s, int fd);

/* The port the server listens on (useful after port 0). */
uint16_t cv_worker_server_port(const cv_worker_server *s);

/* Authenticated worker connections now. */
size_t cv_worker_server_workers(const cv_worker_server *s);

/* Sends BYE to every worker and closes the connections once written (the
 * server keeps listening). Call cv_worker_server_poll until
 * cv_worker_server_connections is 0 to let the frames go out. */
void cv_worker_server_say_bye(cv_worker_server *s);

typedef struct cv_worker_info {
  uint64_t worker_id;
  char name[CV_WIRE_NAME_MAX + 1];
  char peer[64];
  uint16_t cores;
  uint64_t connected_ms; /* how long ago it authenticated */
} cv_worker_info;

/* The authenticated workers, up to max; returns how many there are. */
size_t cv_worker_server_list(const cv_worker_server *s, cv_worker_info *out, size_t max);

/* Called when a worker has authenticated (connected = 1) and when its
 * connection is gone (0). info is borrowed for the call. */
typedef void (*cv_worker_event_cb)(void *user, const cv_worker_info *info, int connected);
void cv_worker_server_on_worker(cv_worker_server *s, cv_worker_event_cb cb, void *user);

/* Sends UNIT_CANCEL for each unit to the worker holding it (cv_unit.holder),
 * if that worker is still connected. */
void cv_worker_server_cancel_units(cv_worker_server *s, const cv_unit *units, size_t count);

/* Open connections (authenticated or not). */
size_t cv_worker_server_connections(const cv_worker_server *s);

#endif
