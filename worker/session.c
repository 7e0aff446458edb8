/* session.c: a session of the converge-worker with the coordinator, on the
 * main thread (worker_main.c, "Threads"): the units held, in the order
 * assigned; asking for more as they are done, up to the count inflight.c
 * sizes from the measured render times (about a second of work queued, so
 * the render thread never waits on a round trip to the coordinator);
 * fetching their scenes one download at a time; handing them to the render
 * thread one at a time; sending results, UNIT_FAILED and heartbeats that
 * list every unit held; dropping cancelled units (PROTOCOL.md, "Sessions"
 * 5-9). */
#include "session.h"

#include <errno.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define FRAMES_PER_ROUND 64 /* then the timers get a turn again */

/* Every unit held must fit one HEARTBEAT. */
_Static_assert(CV__INFLIGHT_MAX <= CV_WIRE_MAX_HEARTBEAT_UNITS, "a HEARTBEAT lists every unit");

typedef enum unit_state { UNIT_NEED_SCENE, UNIT_READY, UNIT_RENDERING } unit_state;

typedef struct cv__session_unit {
  cv_msg_unit_assign a;
  cv__unit_options options;
  unit_state state;
  int cancelled; /* UNIT_CANCEL came while it rendered */
} unit;

static void drain(int fd) {
  char buf[64];
  while (read(fd, buf, sizeof buf) > 0) continue;
}

void cv__session_init(cv__session *s, cv__link *link, cv__render_thread *rend,
                      cv__scene_cache *cache, uint32_t heartbeat_ms) {
  memset(s, 0, sizeof *s);
  s->link = link;
  s->rend = rend;
  s->cache = cache;
  cv__inflight_init(&s->inflight);
  /* "At least every heartbeat ms": a quarter early absorbs timer and
   * scheduling slack. */
  s->heartbeat_every = heartbeat_ms - heartbeat_ms / 4;
  if (s->heartbeat_every < 1) s->heartbeat_every = 1;
  s->next_heartbeat = cv__now_ms() + s->heartbeat_every;
}

static int find_unit(const cv__session *s, uint64_t id) {
  for (int i = 0; i < s->count; i++)
    if (s->units[i]->a.unit_id == id) return i;
  return -1;
}

static void remove_unit(cv__session *s, int i) {
  free(s->units[i]);
  memmove(&s->units[i], &s->units[i + 1], (size_t)(s->count - i - 1) * sizeof s->units[0]);
  s->count--;
}

static int send_msg(cv__session *s, const cv_wire_msg *m) {
  cv_error err = {0};
  if (cv__link_send(s->link, m, &err) == CV_OK) return 0;
  cv__log("%s", err.message);
  return CV__SESSION_ERROR;
}

/* Asks for units until those held and asked for reach the target: at the
 * start and once a round of the session loop, so one UNIT_REQUEST asks for
 * every slot freed by a round's results, failures and cancels. A target
 * that fell is reached by not asking again until enough are done. */
static int request_units(cv__session *s) {
  int n = cv__inflight_target(&s->inflight) - (s->count + s->asked);
  if (n <= 0) return 0;
  cv_wire_msg m;
  m.type = CV_MSG_UNIT_REQUEST;
  m.u.request_slots = (uint16_t)n;
  s->asked += n;
  return send_msg(s, &m);
}

/* A protocol error: say what it was, then the session ends. */
static int protocol_error(cv__session *s, int code, const char *message) {
  cv__log("protocol error: %s; closing the connection", message);
  cv__link_send_error(s->link, code, message);
  return CV__SESSION_ERROR;
}

/* A unit the worker cannot render (its options, its entry, its scene, its
 * camera, the render): the coordinator is told which and why with
 * UNIT_FAILED, hands it to another worker and fails the job when this keeps
 * happening; the session goes on. The caller frees the unit's slot. */
static int unit_failed(cv__session *s, uint64_t unit_id, int code, const char *message) {
  cv__log("%s", message);
  static cv_wire_msg m; /* main thread only */
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_FAILED;
  m.u.unit_failed.unit_id = unit_id;
  /* The wire takes only failure codes (< 0); a positive internal outcome
   * that got here is the worker's own fault. */
  m.u.unit_failed.code = code < 0 ? code : CV_EINTERNAL;
  cv_wire_text_copy(m.u.unit_failed.message, message);
  return send_msg(s, &m);
}

/* Starts the next download and the next render, whichever can start. */
static int pump(cv__session *s) {
  for (int i = 0; i < s->count && !s->cache->downloading; i++) {
    unit *u = s->units[i];
    if (u->state != UNIT_NEED_SCENE) continue;
    if (cv__cache_has(s->cache, u->a.scene_hash, u->a.scene_entry, u->a.scene_bytes)) {
      u->state = UNIT_READY;
      continue;
    }
    cv_error err = {0};
    if (cv__cache_begin(s->cache, u->a.scene_hash, u->a.scene_entry, u->a.scene_bytes, &err)) {
      char text[CV_ERROR_MESSAGE_MAX + 300];
      cv__log("scene cache: %s", cv_error_format(&err, text, sizeof text));
      cv__link_send_error(s->link, err.code, err.message);
      return CV__SESSION_ERROR;
    }
    cv__log("fetching scene %s (%llu bytes)", u->a.scene_entry,
            (unsigned long long)u->a.scene_bytes);
    cv_wire_msg m;
    m.type = CV_MSG_SCENE_REQUEST;
    memcpy(m.u.scene_request_hash, u->a.scene_hash, CV_WIRE_HASH_BYTES);
    int rc = send_msg(s, &m);
    if (rc) return rc;
  }
  if (!cv__render_thread_idle(s->rend)) return 0;
  for (int i = 0; i < s->count; i++) {
    unit *u = s->units[i];
    if (u->state != UNIT_READY) continue;
    u->state = UNIT_RENDERING;
    cv__render_thread_submit(s->rend, &u->a, &u->options);
    break;
  }
  return 0;
}

static int on_assign(cv__session *s, const cv_msg_unit_assign *a) {
  char text[CV_ERROR_MESSAGE_MAX + 64];
  if (s->asked == 0 || s->count >= CV__INFLIGHT_MAX) {
    snprintf(text, sizeof text, "UNIT_ASSIGN of unit %llu beyond the slots requested (%d held)",
             (unsigned long long)a->unit_id, s->count);
    return protocol_error(s, CV_EPARSE, text);
  }
  if (find_unit(s, a->unit_id) >= 0) {
    snprintf(text, sizeof text, "unit %llu assigned twice", (unsigned long long)a->unit_id);
    return protocol_error(s, CV_EPARSE, text);
  }
  if (a->strategy > CV_STRATEGY_BSDF_ONLY) {
    snprintf(text, sizeof text, "UNIT_ASSIGN: unit %llu has light strategy %u, expected 0 to 2",
             (unsigned long long)a->unit_id, a->strategy);
    return protocol_error(s, CV_EINVAL, text);
  }
  s->asked--;
  cv__unit_options options;
  cv_error err = {0};
  int rc = cv__entry_check(a->scene_entry, &err);
  if (!rc) rc = cv__unit_options_parse(a->scene_options, &options, &err);
  if (rc) {
    snprintf(text, sizeof text, "unit %llu: %s", (unsigned long long)a->unit_id, err.message);
    return unit_failed(s, a->unit_id, rc, text);
  }
  unit *u = malloc(sizeof *u);
  if (!u) return protocol_error(s, CV_ENOMEM, "out of memory for a unit");
  u->a = *a;
  u->options = options;
  u->cancelled = 0;
  u->state = cv__cache_has(s->cache, a->scene_hash, a->scene_entry, a->scene_bytes)
                 ? UNIT_READY
                 : UNIT_NEED_SCENE;
  s->units[s->count++] = u;
  return pump(s);
}

static int on_cancel(cv__session *s, uint64_t id) {
  int i = find_unit(s, id);
  if (i < 0) {
    /* Its result may be on the way already: not an error. */
    cv__log("UNIT_CANCEL of unit %llu, which is not held (ignored)", (unsigned long long)id);
    return 0;
  }
  if (s->units[i]->state == UNIT_RENDERING) {
    s->units[i]->cancelled = 1;
    cv__render_thread_cancel(s->rend);
    cv__log("unit %llu cancelled while rendering; stopping it", (unsigned long long)id);
    return 0; /* its slot frees when the render thread gives it back */
  }
  cv__log("unit %llu cancelled", (unsigned long long)id);
  remove_unit(s, i);
  return pump(s);
}

static int on_chunk(cv__session *s, const cv_msg_scene_chunk *c) {
  int done = 0;
  cv_error err = {0};
  int rc = cv__cache_chunk(s->cache, c, &done, &err);
  if (rc) {
    char text[CV_ERROR_MESSAGE_MAX + 300];
    return protocol_error(s, rc, cv_error_format(&err, text, sizeof text));
  }
  if (!done) return 0;
  for (int i = 0; i < s->count; i++) {
    unit *u = s->units[i];
    if (u->state == UNIT_NEED_SCENE && memcmp(u->a.scene_hash, c->hash, CV_WIRE_HASH_BYTES) == 0 &&
        cv__cache_has(s->cache, u->a.scene_hash, u->a.scene_entry, u->a.scene_bytes))
      u->state = UNIT_READY;
  }
  cv__log("scene received: %llu bytes, SHA-256 checked", (unsigned long long)c->total);
  return pump(s);
}

/* Takes the render thread's result, if there is one. */
static int on_render_done(cv__session *s) {
  cv__render_thread *r = s->rend;
  if (!cv__render_thread_take(r)) return 0;
  const cv_msg_unit_assign *a = &r->job;
  /* A render that completed times the worker, whether or not it is still
   * wanted; a failed or cancelled one stopped part way. */
  if (r->rc == CV_OK)
    cv__inflight_record(&s->inflight, r->seconds,
                        (uint64_t)a->tile_w * a->tile_h * (a->spp_end - a->spp_begin));
  int i = find_unit(s, a->unit_id);
  int rc = 0;
  if (i < 0 || s->units[i]->cancelled) {
    cv__log("unit %llu dropped (cancelled)", (unsigned long long)a->unit_id);
  } else if (r->rc) {
    rc = unit_failed(s, a->unit_id, r->rc, r->message);
  } else {
    cv_wire_msg *m = calloc(1, sizeof *m);
    if (!m) return protocol_error(s, CV_ENOMEM, "out of memory for a result");
    m->type = CV_MSG_UNIT_RESULT;
    m->u.result = (cv_msg_unit_result){a->unit_id,   a->x0,      a->y0,      a->tile_w, a->tile_h,
                                       a->spp_begin, a->spp_end, r->seconds, r->pixels};
    rc = send_msg(s, m);
    free(m);
    if (!rc)
      cv__log("unit %llu done: job %llu, tile %ux%u at (%u, %u), samples [%u, %u), %.2f s",
              (unsigned long long)a->unit_id, (unsigned long long)a->job_id, a->tile_w, a->tile_h,
              a->x0, a->y0, a->spp_begin, a->spp_end, (double)r->seconds);
  }
  free(r->pixels);
  r->pixels = NULL;
  if (i >= 0) remove_unit(s, i);
  return rc ? rc : pump(s);
}

static int on_frame(cv__session *s, const cv_wire_msg *m) {
  char text[CV_ERROR_MESSAGE_MAX + 64];
  switch (m->type) {
    case CV_MSG_UNIT_ASSIGN:
      return on_assign(s, &m->u.assign);
    case CV_MSG_UNIT_CANCEL:
      return on_cancel(s, m->u.cancel_unit_id);
    case CV_MSG_SCENE_CHUNK:
      return on_chunk(s, &m->u.chunk);
    case CV_MSG_BYE:
      cv__log("the coordinator said BYE");
      return CV__SESSION_BYE;
    case CV_MSG_ERROR:
      cv__log("the coordinator reports an error (%s): %s", cv_strerror(m->u.error.code),
              m->u.error.message);
      return CV__SESSION_ERROR;
    default:
      snprintf(text, sizeof text, "unexpected %s frame in a session", cv_wire_type_name(m->type));
      return protocol_error(s, CV_EPARSE, text);
  }
}

static int send_heartbeat(cv__session *s) {
  static cv_wire_msg m; /* 2 KiB of ids; main thread only */
  m.type = CV_MSG_HEARTBEAT;
  m.u.heartbeat.count = (uint32_t)s->count;
  for (int i = 0; i < s->count; i++) m.u.heartbeat.unit_ids[i] = s->units[i]->a.unit_id;
  return send_msg(s, &m);
}

/* Reads and handles the frames that have arrived (a bounded number). */
static int read_frames(cv__session *s) {
  static cv_wire_msg m; /* 6 KiB; main thread only */
  for (int k = 0; k < FRAMES_PER_ROUND; k++) {
    cv_error err = {0};
    int rc = cv__link_read(s->link, &m, &err);
    if (rc == CV__LINK_AGAIN) return 0;
    if (rc == CV__LINK_EOF) {
      cv__log("the coordinator closed the connection");
      return CV__SESSION_EOF;
    }
    if (rc == CV_EIO) {
      cv__log("%s", err.message);
      return CV__SESSION_ERROR;
    }
    if (rc < 0) {
      char text[CV_ERROR_MESSAGE_MAX + 300];
      return protocol_error(s, rc, cv_error_format(&err, text, sizeof text));
    }
    rc = on_frame(s, &m);
    if (rc) return rc;
  }
  return 0;
}

int cv__session_run(cv__session *s, int wake_fd, int stop_fd) {
  /* A wake-up of the last session's abandoned render may be left. */
  drain(wake_fd);
  int rc = request_units(s);
  if (rc) return rc;
  for (;;) {
    uint64_t now = cv__now_ms();
    if (now >= s->next_heartbeat) {
      rc = send_heartbeat(s);
      if (rc) return rc;
      s->next_heartbeat = now + s->heartbeat_every;
    }
    int buffered = s->link->in_at < s->link->in_len;
    struct pollfd p[3] = {
        {s->link->fd, (short)(POLLIN | (cv__link_pending(s->link) ? POLLOUT : 0)), 0},
        {wake_fd, POLLIN, 0},
        {stop_fd, POLLIN, 0},
    };
    uint64_t wait = s->next_heartbeat - now;
    int n = poll(p, 3, buffered ? 0 : wait > 60000 ? 60000 : (int)wait);
    if (n < 0 && errno != EINTR) {
      cv__log("poll: %s", strerror(errno));
      return CV__SESSION_ERROR;
    }
    /* The stop pipe stays readable once written. */
    if (p[2].revents & POLLIN) return CV__SESSION_STOP;
    if (n < 0) continue;
    /* Frames before the render's result, and the slots freed by both asked
     * for once after them: a coordinator that cancels units and then says
     * BYE and closes (a --run-job coordinator whose job was cancelled) is
     * heard before the worker writes to the closed connection, which it
     * would do at once with many units held and each done in milliseconds. */
    if (buffered || (p[0].revents & (POLLIN | POLLHUP | POLLERR))) {
      rc = read_frames(s);
      if (rc) return rc;
    }
    if (p[1].revents & POLLIN) {
      drain(wake_fd);
      rc = on_render_done(s);
      if (rc) return rc;
    }
    rc = request_units(s);
    if (rc) return rc;
    if (p[0].revents & POLLOUT) {
      cv_error err = {0};
      if (cv__link_flush(s->link, &err)) {
        cv__log("%s", err.message);
        return CV__SESSION_ERROR;
      }
    }
  }
}

void cv__session_end(cv__session *s) {
  cv__render_thread_abandon(s->rend);
  if (s->count) cv__log("%d unit(s) dropped with the connection", s->count);
  while (s->count) remove_unit(s, s->count - 1);
  cv__cache_abort(s->cache);
}
