/* session.h: one session of the converge-worker with the coordinator
 * (internal, cv__ names): from after WELCOME until the connection ends, the
 * units the worker holds, their scenes, their renders and the heartbeats
 * (PROTOCOL.md, "Sessions" 5-9). Main thread only. */
#ifndef CV_SESSION_H
#define CV_SESSION_H

#include "cv_worker.h"
#include "inflight.h"
#include "render_thread.h"

#include <stdint.h>

/* How a session ended (0 from a step: it goes on). */
enum {
  CV__SESSION_EOF = 1, /* the coordinator closed between frames */
  CV__SESSION_BYE,     /* the coordinator said BYE */
  CV__SESSION_ERROR,   /* a protocol error (either side) or a failed connection */
  CV__SESSION_STOP,    /* the stop descriptor became readable (SIGINT / SIGTERM) */
};

struct cv__session_unit;

typedef struct cv__session {
  cv__link *link;                                   /* borrowed */
  cv__render_thread *rend;                          /* borrowed */
  cv__scene_cache *cache;                           /* borrowed */
  struct cv__session_unit *units[CV__INFLIGHT_MAX]; /* held, in the order assigned; owned */
  int count;
  /* Units requested and not yet assigned. count + asked is at most the
   * target of the last request, so at most CV__INFLIGHT_MAX; after the
   * target falls it stays above it until enough units are done. */
  int asked;
  cv__inflight inflight; /* this session's measure of the worker's speed */
  uint64_t next_heartbeat, heartbeat_every;
} cv__session;

/* Sets up s for a session on link, whose handshake is done and whose
 * WELCOME gave heartbeat_ms; link, rend and cache are borrowed. */
void cv__session_init(cv__session *s, cv__link *link, cv__render_thread *rend,
                      cv__scene_cache *cache, uint32_t heartbeat_ms);

/* Runs the session until it ends: asks for units (as many as
 * cv__inflight_target says), renders them on rend (whose results wake
 * wake_fd), heartbeats, and stops when stop_fd becomes readable. Returns a
 * CV__SESSION_* outcome; call cv__session_end after. */
int cv__session_run(cv__session *s, int wake_fd, int stop_fd);

/* Ends a session: stops the render (its result is dropped: the units go
 * back to the coordinator by lease expiry) and forgets every unit and the
 * download in progress. The link is the caller's to close. */
void cv__session_end(cv__session *s);

#endif
