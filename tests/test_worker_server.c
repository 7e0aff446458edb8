/* test_worker_server.c: the coordinator's worker port (daemon/
 * cv_worker_server.h) over real loopback TCP, driven by hand-made clients:
 * the handshake (both MACs), units on request, scene download by hash,
 * and every kind of bad input -- garbage, a frame over its limit, a
 * truncated frame, a frame out of turn, a wrong secret, a result that does
 * not match its unit, a worker that goes silent, a truncated UNIT_FAILED --
 * each answered with a clear ERROR or REFUSED and a closed connection,
 * while a good worker on the same server goes on being served (asserted
 * after every case). UNIT_FAILED keeps the session and re-queues the unit;
 * three fail the job and cancel its units on their holders. */
#include "cv_auth.h"
#include "cv_crc32c.h"
#include "cv_farm.h"
#include "cv_frame_client.h"
#include "cv_monotonic.h"
#include "cv_scheduler.h"
#include "cv_test.h"
#include "cv_wire.h"
#include "cv_worker_server.h"
#include "test_util.h"

#include <poll.h>
#include <sodium.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

/* Long enough that a loaded machine (a sanitizer build, tests side by side)
 * does not starve the good worker's heartbeats past it; the silent worker's
 * test waits it out once. */
#define LEASE_MS 1000

static cv_worker_server *server;
static cv_farm *farm;
static cv_auth_key secret;
static unsigned char scene_hash[CV_WIRE_HASH_BYTES];
static char scene_path[512];

static void pump(int rounds) {
  for (int i = 0; i < rounds; i++) ASSERT_OK(cv_worker_server_poll(server, 5));
}

/* Connects c to the server and lets it accept. */
static void dial(cv_frame_client *c) {
  cv_error err = {0};
  if (cv_frame_client_connect(c, "127.0.0.1", cv_worker_server_port(server), &err))
    CV_FAIL("client: %s", err.message);
  pump(3); /* accept */
}

static void send_raw(cv_frame_client *c, const void *p, size_t n) {
  cv_error err = {0};
  if (cv_frame_client_send_bytes(c, p, n, &err)) CV_FAIL("client: %s", err.message);
  pump(3);
}

static void send_msg(cv_frame_client *c, const cv_wire_msg *m) {
  cv_error err = {0};
  if (cv_frame_client_send(c, m, &err))
    CV_FAIL("send %s: %s", cv_wire_type_name(m->type), err.message);
  pump(3);
}

/* Reads the next frame from c (pumping the server meanwhile) into m;
 * returns its type, or 0 if the server closed (or reset) the connection. */
static uint32_t recv_msg(cv_frame_client *c, cv_wire_msg *m) {
  for (int spins = 0; spins < 2000; spins++) {
    pump(1);
    cv_error err = {0};
    int rc = cv_frame_client_recv(c, m, 1, &err);
    if (rc == CV_FRAME_TIMEOUT) continue;
    if (rc == CV_FRAME_CLOSED || rc == CV_EIO) return 0;
    if (rc < 0) CV_FAIL("client: bad frame from the server: %s", err.message);
    ASSERT_EQ(cv_frame_client_buffered(c), 0u); /* the tests read one frame per request */
    return m->type;
  }
  CV_FAIL("client: no frame from the server");
  return 0;
}

/* True once the server has closed c (after any frames it sent). */
static int closed_by_server(cv_frame_client *c) {
  static cv_wire_msg m;
  for (int spins = 0; spins < 500; spins++) {
    pump(1);
    int rc = cv_frame_client_recv(c, &m, 1, NULL);
    if (rc == CV_FRAME_CLOSED || rc == CV_EIO) return 1; /* CV_EIO: reset */
  }
  return 0;
}

/* Runs the handshake with key k in steps, the server run between them;
 * returns the reply type (WELCOME, REFUSED). */
static uint32_t handshake(cv_frame_client *c, const cv_auth_key *k, cv_wire_msg *m) {
  cv_error err = {0};
  if (cv_frame_client_hello(c, 4, "test-worker", &err)) CV_FAIL("HELLO: %s", err.message);
  pump(3);
  ASSERT_EQ(recv_msg(c, m), (uint32_t)CV_MSG_CHALLENGE);
  if (cv_frame_client_auth(c, k, m, &err)) CV_FAIL("AUTH: %s", err.message);
  pump(3);
  uint32_t t = recv_msg(c, m);
  if (t == CV_MSG_WELCOME) {
    /* The coordinator proves the real secret, whatever the worker sent. */
    if (cv_frame_client_welcome(c, &secret, m, &err)) CV_FAIL("WELCOME: %s", err.message);
    ASSERT_TRUE(m->u.welcome.lease_ms > m->u.welcome.heartbeat_ms);
  }
  return t;
}

/* A good worker, kept across the bad cases: it must still get units. */
static cv_frame_client good;

/* Every unit the good worker was given. It heartbeats them all, as a real
 * worker does: an older unit left to expire would go back to the queue and,
 * being lower, be handed out before the unit a test is watching. */
static uint64_t good_held[CV_WIRE_MAX_HEARTBEAT_UNITS];
static size_t good_held_count;

static void heartbeat_good_worker(void) {
  static cv_wire_msg hb;
  memset(&hb, 0, sizeof hb);
  hb.type = CV_MSG_HEARTBEAT;
  hb.u.heartbeat.count = (uint32_t)good_held_count;
  memcpy(hb.u.heartbeat.unit_ids, good_held, good_held_count * sizeof good_held[0]);
  send_msg(&good, &hb);
}

/* Returns the unit it got, which it holds (heartbeated with the others). */
static uint64_t good_worker_still_served(void) {
  static cv_wire_msg m;
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_REQUEST;
  m.u.request_slots = 1;
  send_msg(&good, &m);
  ASSERT_EQ(recv_msg(&good, &m), (uint32_t)CV_MSG_UNIT_ASSIGN);
  ASSERT_TRUE(good_held_count < CV_WIRE_MAX_HEARTBEAT_UNITS);
  good_held[good_held_count++] = m.u.assign.unit_id;
  heartbeat_good_worker();
  return m.u.assign.unit_id;
}

/* Expects an ERROR (or REFUSED) whose text holds words, then a close. */
static void expect_error(cv_frame_client *c, uint32_t type, const char *words) {
  static cv_wire_msg m;
  uint32_t t = recv_msg(c, &m);
  if (t != type) CV_FAIL("expected %s, got %s", cv_wire_type_name(type), cv_wire_type_name(t));
  const char *text = t == CV_MSG_REFUSED ? m.u.refused_reason : m.u.error.message;
  if (!strstr(text, words)) CV_FAIL("'%s' lacks '%s'", text, words);
  ASSERT_TRUE(closed_by_server(c));
  cv_frame_client_close(c);
  good_worker_still_served();
}

static void test_session(void) {
  static cv_wire_msg m;
  dial(&good);
  ASSERT_EQ(handshake(&good, &secret, &m), (uint32_t)CV_MSG_WELCOME);
  ASSERT_EQ(cv_worker_server_workers(server), 1u);
  good_worker_still_served();

  /* The scene by hash: chunks that reassemble to the file. */
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_SCENE_REQUEST;
  memcpy(m.u.scene_request_hash, scene_hash, CV_WIRE_HASH_BYTES);
  send_msg(&good, &m);
  ASSERT_EQ(recv_msg(&good, &m), (uint32_t)CV_MSG_SCENE_CHUNK);
  size_t size;
  unsigned char *bytes = cv_test_read_file(scene_path, &size);
  ASSERT_EQ(m.u.chunk.total, (uint64_t)size);
  ASSERT_EQ(m.u.chunk.offset, 0u);
  ASSERT_EQ(m.u.chunk.length, (uint32_t)size);
  ASSERT_TRUE(memcmp(m.u.chunk.data, bytes, size) == 0);
  free(bytes);
}

static void test_bad_inputs(void) {
  static cv_frame_client c;
  static cv_wire_msg m;

  /* Garbage instead of a frame. */
  dial(&c);
  send_raw(&c, "GET / HTTP/1.0\r\n\r\n", 18);
  expect_error(&c, CV_MSG_ERROR, "not a converge frame");

  /* A header announcing a payload over its type's limit. */
  dial(&c);
  unsigned char huge[16] = {'C',  'V',  'R', 'G', CV_WIRE_VERSION, 0, CV_MSG_HELLO, 0,
                            0xFF, 0xFF, 0,   0};
  send_raw(&c, huge, sizeof huge);
  expect_error(&c, CV_MSG_ERROR, "over its limit");

  /* A truncated frame, then the client goes away: nothing to answer. */
  dial(&c);
  send_raw(&c, huge, 10);
  cv_frame_client_close(&c);
  pump(5);
  good_worker_still_served();

  /* A frame out of turn: work before the handshake. */
  dial(&c);
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_REQUEST;
  m.u.request_slots = 3;
  send_msg(&c, &m);
  expect_error(&c, CV_MSG_ERROR, "unexpected UNIT_REQUEST frame during the handshake");

  /* A wrong secret: refused, and the secret is not its own to prove. */
  dial(&c);
  cv_auth_key wrong = secret;
  wrong.bytes[0] ^= 1;
  ASSERT_EQ(handshake(&c, &wrong, &m), (uint32_t)CV_MSG_REFUSED);
  ASSERT_TRUE(strstr(m.u.refused_reason, "wrong secret") != NULL);
  ASSERT_TRUE(closed_by_server(&c));
  cv_frame_client_close(&c);
  good_worker_still_served();

  /* A checksum that does not match. */
  dial(&c);
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_HELLO;
  m.u.hello.cores = 1;
  cv_wire_buf b = {0};
  ASSERT_OK(cv_wire_encode(&m, &b, NULL));
  b.data[b.len - 1] ^= 0x40;
  send_raw(&c, b.data, b.len);
  cv_wire_buf_free(&b);
  expect_error(&c, CV_MSG_ERROR, "checksum");

  /* An unknown scene. */
  dial(&c);
  ASSERT_EQ(handshake(&c, &secret, &m), (uint32_t)CV_MSG_WELCOME);
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_SCENE_REQUEST;
  send_msg(&c, &m);
  expect_error(&c, CV_MSG_ERROR, "no scene of that hash");

  /* A result that does not match its unit: refused, the unit handed out
   * again (the good worker then gets it or later ones). */
  dial(&c);
  ASSERT_EQ(handshake(&c, &secret, &m), (uint32_t)CV_MSG_WELCOME);
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_REQUEST;
  m.u.request_slots = 1;
  send_msg(&c, &m);
  ASSERT_EQ(recv_msg(&c, &m), (uint32_t)CV_MSG_UNIT_ASSIGN);
  cv_msg_unit_assign a = m.u.assign;
  static unsigned char px[256 * CV_WIRE_PIXEL_BYTES];
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_RESULT;
  /* The next tile's rectangle for this unit. */
  m.u.result = (cv_msg_unit_result){a.unit_id,   a.x0 + 16, a.y0, a.tile_w, a.tile_h,
                                    a.spp_begin, a.spp_end, 0.5f, px};
  send_msg(&c, &m);
  expect_error(&c, CV_MSG_ERROR, "the unit is");

  /* A worker that authenticates and then says nothing: dropped after its
   * lease (LEASE_MS here). The good worker heartbeats meanwhile. */
  dial(&c);
  ASSERT_EQ(handshake(&c, &secret, &m), (uint32_t)CV_MSG_WELCOME);
  size_t before = cv_worker_server_workers(server);
  for (int i = 0; i < 8; i++) {
    usleep(LEASE_MS * 1000 / 5); /* 8 of them: past the lease, whatever the rounds take */
    good_worker_still_served();
  }
  ASSERT_EQ(recv_msg(&c, &m), (uint32_t)CV_MSG_ERROR);
  ASSERT_TRUE(strstr(m.u.error.message, "no heartbeat") != NULL);
  ASSERT_TRUE(closed_by_server(&c));
  cv_frame_client_close(&c);
  ASSERT_EQ(cv_worker_server_workers(server), before - 1);
}

static void request_one(cv_frame_client *c) {
  static cv_wire_msg m;
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_REQUEST;
  m.u.request_slots = 1;
  send_msg(c, &m);
}

static void send_unit_failed(cv_frame_client *c, uint64_t unit_id, const char *message) {
  static cv_wire_msg m;
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_FAILED;
  m.u.unit_failed.unit_id = unit_id;
  m.u.unit_failed.code = CV_EIO;
  snprintf(m.u.unit_failed.message, sizeof m.u.unit_failed.message, "%s", message);
  send_msg(c, &m);
}

static cv_farm_job_status status_of(uint64_t job) {
  cv_farm_job_status st;
  ASSERT_OK(cv_farm_job_status_get(farm, job, &st));
  return st;
}

/* UNIT_FAILED over TCP: the session goes on and the unit goes to the next
 * request; a report for a unit the worker does not hold is ignored; a
 * truncated one is a protocol error naming the message and the field. */
static void test_unit_failed(uint64_t job) {
  static cv_frame_client c;
  static cv_wire_msg m;
  dial(&c);
  ASSERT_EQ(handshake(&c, &secret, &m), (uint32_t)CV_MSG_WELCOME);
  uint32_t failures = status_of(job).unit_failures;
  request_one(&c);
  ASSERT_EQ(recv_msg(&c, &m), (uint32_t)CV_MSG_UNIT_ASSIGN);
  uint64_t unit = m.u.assign.unit_id;
  send_unit_failed(&c, unit, "cannot load the scene: scene.glb: truncated");
  ASSERT_EQ(status_of(job).unit_failures, failures + 1);
  ASSERT_EQ(status_of(job).failed, 0);
  request_one(&c);
  ASSERT_EQ(recv_msg(&c, &m), (uint32_t)CV_MSG_UNIT_ASSIGN);
  ASSERT_EQ(m.u.assign.unit_id, unit);

  /* The good worker's unit, and one never handed out: not this worker's. */
  uint64_t theirs = good_worker_still_served();
  send_unit_failed(&c, theirs, "not mine");
  send_unit_failed(&c, 999999999, "no such unit");
  ASSERT_EQ(status_of(job).unit_failures, failures + 1);
  request_one(&c); /* still in session */
  ASSERT_EQ(recv_msg(&c, &m), (uint32_t)CV_MSG_UNIT_ASSIGN);
  ASSERT_TRUE(m.u.assign.unit_id != theirs && m.u.assign.unit_id != unit);
  good_worker_still_served();

  /* A frame whose payload stops inside the message (the CRC is right). */
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_FAILED;
  m.u.unit_failed.unit_id = unit;
  m.u.unit_failed.code = CV_EIO;
  snprintf(m.u.unit_failed.message, sizeof m.u.unit_failed.message, "cut short");
  cv_wire_buf b = {0};
  ASSERT_OK(cv_wire_encode(&m, &b, NULL));
  b.len -= 4;
  uint32_t length = (uint32_t)(b.len - CV_WIRE_HEADER_BYTES);
  for (int i = 0; i < 4; i++) b.data[8 + i] = (unsigned char)(length >> (8 * i));
  uint32_t crc = cv_crc32c(0, b.data, 12);
  crc = cv_crc32c(crc, b.data + CV_WIRE_HEADER_BYTES, length);
  for (int i = 0; i < 4; i++) b.data[12 + i] = (unsigned char)(crc >> (8 * i));
  send_raw(&c, b.data, b.len);
  cv_wire_buf_free(&b);
  expect_error(&c, CV_MSG_ERROR, "bad UNIT_FAILED: payload of 19 bytes ends inside the field");
  ASSERT_EQ(status_of(job).unit_failures, failures + 1);
}

static int failed_calls;
static uint64_t failed_job;
static char failed_message[CV_WIRE_TEXT_MAX + 1];

static void on_job_failed(void *user, uint64_t job, const char *message) {
  (void)user;
  failed_calls++;
  failed_job = job;
  snprintf(failed_message, sizeof failed_message, "%s", message);
}

/* Asserts c gets no frame while the server runs for ms; c (which holds
 * nothing) and the good worker heartbeat every 50 ms of the clock
 * meanwhile, not every so many rounds: on a loaded machine rounds stretch,
 * and a lease would run out. */
static void nothing_sent(cv_frame_client *c, int ms) {
  static cv_wire_msg hb;
  memset(&hb, 0, sizeof hb);
  hb.type = CV_MSG_HEARTBEAT;
  double start = cv__monotonic_seconds(), beat = -1.0;
  for (double t = 0.0; t < 1e-3 * ms; t = cv__monotonic_seconds() - start) {
    if (t - beat >= 0.05) {
      send_msg(c, &hb);
      heartbeat_good_worker();
      beat = t;
    }
    pump(1);
    struct pollfd p = {c->fd, POLLIN, 0};
    if (poll(&p, 1, 0) > 0) {
      static cv_wire_msg m;
      uint32_t type = recv_msg(c, &m);
      CV_FAIL("the server sent %s (%s); none was due", type ? cv_wire_type_name(type) : "a close",
              type == CV_MSG_ERROR ? m.u.error.message : "");
    }
  }
}

/* A job every unit of which fails. A worker failing three in a row is kept
 * off it while another can still render it; when the last one also has its
 * three the job fails, once, and that worker is told to drop the unit of
 * the job it still holds. */
static void test_job_fails(const cv_farm_job_spec *spec) {
  uint64_t job;
  ASSERT_OK(cv_farm_add_job(farm, spec, &job, NULL));
  cv_farm_on_job_failed(farm, on_job_failed, NULL);
  uint64_t held = good_worker_still_served();
  static cv_frame_client c;
  static cv_wire_msg m;
  dial(&c);
  ASSERT_EQ(handshake(&c, &secret, &m), (uint32_t)CV_MSG_WELCOME);
  uint64_t first = 0;
  char why[64];
  for (int i = 0; i < CV_FARM_WORKER_STRIKES; i++) {
    request_one(&c);
    ASSERT_EQ(recv_msg(&c, &m), (uint32_t)CV_MSG_UNIT_ASSIGN);
    ASSERT_EQ(m.u.assign.job_id, job);
    if (i == 0) first = m.u.assign.unit_id;
    ASSERT_EQ(m.u.assign.unit_id, first); /* straight back to the next request */
    snprintf(why, sizeof why, "unit %llu: render failed (%d)", (unsigned long long)first, i);
    heartbeat_good_worker(); /* it keeps its units meanwhile */
    send_unit_failed(&c, first, why);
  }
  ASSERT_EQ(failed_calls, 0); /* the good worker may still render it */
  cv_farm_job_status st = status_of(job);
  ASSERT_EQ(st.failed, 0);
  ASSERT_EQ(st.workers_excluded, 1u);
  request_one(&c);
  nothing_sent(&c, 200); /* the only job with units excludes it */

  /* The good worker fails the same unit three times too: no one is left. */
  static cv_wire_msg idle; /* c holds nothing and says so meanwhile */
  memset(&idle, 0, sizeof idle);
  idle.type = CV_MSG_HEARTBEAT;
  for (int i = 0; i < CV_FARM_WORKER_STRIKES; i++) {
    ASSERT_EQ(failed_calls, 0);
    send_msg(&c, &idle);
    ASSERT_EQ(good_worker_still_served(), first);
    snprintf(why, sizeof why, "unit %llu: out of memory (%d)", (unsigned long long)first, i);
    send_unit_failed(&good, first, why);
  }
  pump(5);
  ASSERT_EQ(failed_calls, 1);
  ASSERT_EQ(failed_job, job);
  ASSERT_TRUE(strcmp(failed_message, why) == 0);
  st = status_of(job);
  ASSERT_EQ(st.failed, 1);
  ASSERT_EQ(st.workers_excluded, 2u);
  ASSERT_TRUE(strcmp(st.error, why) == 0);
  ASSERT_EQ(recv_msg(&good, &m), (uint32_t)CV_MSG_UNIT_CANCEL);
  ASSERT_EQ(m.u.cancel_unit_id, held);
  /* A late report is ignored and the session goes on. */
  send_unit_failed(&c, first, "late");
  ASSERT_EQ(failed_calls, 1);
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_SCENE_REQUEST;
  memcpy(m.u.scene_request_hash, scene_hash, CV_WIRE_HASH_BYTES);
  send_msg(&c, &m);
  ASSERT_EQ(recv_msg(&c, &m), (uint32_t)CV_MSG_SCENE_CHUNK);
  cv_frame_client_close(&c);
  pump(5);
}

int main(void) {
  ASSERT_OK(cv_auth_init(NULL));
  char dir[256];
  cv_test_make_tmpdir(dir, sizeof dir, "cv-wserver");
  char key_path[512];
  snprintf(key_path, sizeof key_path, "%s/secret", dir);
  ASSERT_OK(cv_auth_key_create(key_path, NULL));
  ASSERT_OK(cv_auth_key_load(key_path, &secret, NULL));
  snprintf(scene_path, sizeof scene_path, "%s/cornell-box.builtin", dir);
  cv_test_write_file(scene_path, "cornell-box", 11);

  ASSERT_OK(cv_farm_new(LEASE_MS, &farm, NULL));
  cv_farm_job_spec spec = {0};
  ASSERT_OK(cv_farm_add_scene(farm, scene_path, "cornell-box.builtin", spec.scene_hash, NULL));
  memcpy(scene_hash, spec.scene_hash, sizeof scene_hash);
  spec.width = 256;
  spec.height = 256;
  spec.max_depth = 8;
  spec.rr_start_depth = 3;
  spec.spp = 64;
  spec.pass_spp = 64;
  spec.tile = 16;
  spec.unit_spp = 1; /* plenty of units for every request */
  uint64_t job;
  ASSERT_OK(cv_farm_add_job(farm, &spec, &job, NULL));
  cv_worker_server_config cfg = {"127.0.0.1:0", &secret, 50, LEASE_MS, 64};
  cv_error err = {0};
  if (cv_worker_server_new(&cfg, farm, &server, &err)) CV_FAIL("server: %s", err.message);
  ASSERT_TRUE(cv_worker_server_port(server) != 0);

  test_session();
  test_bad_inputs();
  test_unit_failed(job);

  /* Cancelling the job tells the worker holding its units to drop them. */
  static cv_wire_msg m;
  {
    static cv_unit leased[64];
    size_t count = 0;
    good_worker_still_served(); /* it holds a fresh unit */
    ASSERT_OK(cv_farm_cancel_job(farm, job, leased, 64, &count, NULL));
    ASSERT_TRUE(count >= 1);
    int held_by_good = 0;
    for (size_t i = 0; i < count && i < 64; i++) held_by_good |= leased[i].holder != 0;
    ASSERT_TRUE(held_by_good);
    size_t held = 0;
    for (size_t i = 0; i < count && i < 64; i++) held += leased[i].holder == 1;
    cv_worker_server_cancel_units(server, leased, count < 64 ? count : 64);
    /* One UNIT_CANCEL per unit it held, possibly several in one read:
     * each round takes every frame that has arrived. */
    size_t cancels = 0;
    for (int spins = 0; spins < 200 && cancels < held; spins++) {
      pump(1);
      int rc;
      for (int wait = 5; (rc = cv_frame_client_recv(&good, &m, wait, NULL)) == CV_FRAME_MSG;
           wait = 0) {
        ASSERT_EQ(m.type, (uint32_t)CV_MSG_UNIT_CANCEL);
        cancels++;
      }
      ASSERT_EQ(rc, CV_FRAME_TIMEOUT); /* not closed, no bad frame */
    }
    ASSERT_TRUE(held >= 1);
    ASSERT_EQ(cancels, held);
  }
  test_job_fails(&spec);
  cv_worker_server_say_bye(server);
  ASSERT_EQ(recv_msg(&good, &m), (uint32_t)CV_MSG_BYE);
  cv_frame_client_close(&good);
  cv_worker_server_free(server);
  cv_farm_free(farm);
  cv_test_remove_tree(dir);
  printf("test_worker_server: all passed\n");
  return 0;
}
