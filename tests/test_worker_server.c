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
#include "cv_scheduler.h"
#include "cv_test.h"
#include "cv_wire.h"
#include "cv_worker_server.h"
#include "test_util.h"

#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <poll.h>
#include <sodium.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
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

static int dial(void) {
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_TRUE(fd >= 0);
  struct sockaddr_in a = {0};
  a.sin_family = AF_INET;
  a.sin_port = htons(cv_worker_server_port(server));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_TRUE(connect(fd, (struct sockaddr *)&a, sizeof a) == 0);
  pump(3); /* accept */
  return fd;
}

static void send_raw(int fd, const void *p, size_t n) {
  ASSERT_EQ((size_t)send(fd, p, n, MSG_NOSIGNAL), n);
  pump(3);
}

static void send_msg(int fd, const cv_wire_msg *m) {
  cv_wire_buf b = {0};
  cv_error err = {0};
  if (cv_wire_encode(m, &b, &err))
    CV_FAIL("encode %s: %s", cv_wire_type_name(m->type), err.message);
  send_raw(fd, b.data, b.len);
  cv_wire_buf_free(&b);
}

/* Reads the next frame from fd (pumping the server meanwhile) into m and
 * reader r; returns its type, or 0 if the server closed the connection. */
static uint32_t recv_msg(int fd, cv_wire_reader *r, cv_wire_msg *m) {
  cv_wire_reader_next(r);
  for (int spins = 0; spins < 2000; spins++) {
    unsigned char buf[65536];
    pump(1);
    struct pollfd p = {fd, POLLIN, 0};
    if (poll(&p, 1, 1) <= 0) continue;
    ssize_t got = recv(fd, buf, sizeof buf, 0);
    if (got <= 0) return 0;
    size_t at = 0;
    while (at < (size_t)got) {
      size_t used;
      cv_error err = {0};
      int rc = cv_wire_reader_push(r, buf + at, (size_t)got - at, &used, &err);
      at += used;
      if (rc < 0) CV_FAIL("client: bad frame from the server: %s", err.message);
      if (rc == 1) {
        /* A frame may share a read with the next: keep what is left. */
        ASSERT_EQ(at, (size_t)got); /* the tests read one frame per request */
        ASSERT_OK(cv_wire_decode(r->header.type, r->payload, r->payload_len, m, NULL));
        return m->type;
      }
    }
  }
  CV_FAIL("client: no frame from the server");
  return 0;
}

/* True once the server has closed fd (after any frames it sent). */
static int closed_by_server(int fd) {
  for (int spins = 0; spins < 500; spins++) {
    pump(1);
    unsigned char b[4096];
    struct pollfd p = {fd, POLLIN, 0};
    if (poll(&p, 1, 1) <= 0) continue;
    ssize_t got = recv(fd, b, sizeof b, 0);
    if (got == 0 || (got < 0 && errno == ECONNRESET)) return 1;
  }
  return 0;
}

/* Runs the handshake with key k; returns the reply type (WELCOME, REFUSED). */
static uint32_t handshake(int fd, const cv_auth_key *k, cv_wire_reader *r, cv_wire_msg *m) {
  static cv_wire_msg out;
  memset(&out, 0, sizeof out);
  out.type = CV_MSG_HELLO;
  out.u.hello.cores = 4;
  cv_auth_nonce(out.u.hello.client_nonce);
  snprintf(out.u.hello.name, sizeof out.u.hello.name, "test-worker");
  unsigned char client_nonce[CV_WIRE_NONCE_BYTES];
  memcpy(client_nonce, out.u.hello.client_nonce, sizeof client_nonce);
  send_msg(fd, &out);
  ASSERT_EQ(recv_msg(fd, r, m), (uint32_t)CV_MSG_CHALLENGE);
  unsigned char server_nonce[CV_WIRE_NONCE_BYTES];
  memcpy(server_nonce, m->u.challenge_nonce, sizeof server_nonce);
  memset(&out, 0, sizeof out);
  out.type = CV_MSG_AUTH;
  cv_auth_worker_mac(k, server_nonce, client_nonce, out.u.auth_mac);
  send_msg(fd, &out);
  uint32_t t = recv_msg(fd, r, m);
  if (t == CV_MSG_WELCOME) {
    unsigned char expect[CV_AUTH_MAC_BYTES];
    cv_auth_coordinator_mac(&secret, server_nonce, client_nonce, expect);
    ASSERT_TRUE(cv_auth_mac_equal(expect, m->u.welcome.mac));
    ASSERT_TRUE(m->u.welcome.lease_ms > m->u.welcome.heartbeat_ms);
  }
  return t;
}

/* A good worker, kept across the bad cases: it must still get units. */
static int good_fd;
static cv_wire_reader good_reader;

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
  send_msg(good_fd, &hb);
}

/* Returns the unit it got, which it holds (heartbeated with the others). */
static uint64_t good_worker_still_served(void) {
  static cv_wire_msg m;
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_REQUEST;
  m.u.request_slots = 1;
  send_msg(good_fd, &m);
  ASSERT_EQ(recv_msg(good_fd, &good_reader, &m), (uint32_t)CV_MSG_UNIT_ASSIGN);
  ASSERT_TRUE(good_held_count < CV_WIRE_MAX_HEARTBEAT_UNITS);
  good_held[good_held_count++] = m.u.assign.unit_id;
  heartbeat_good_worker();
  return m.u.assign.unit_id;
}

/* Expects an ERROR (or REFUSED) whose text holds words, then a close. */
static void expect_error(int fd, cv_wire_reader *r, uint32_t type, const char *words) {
  static cv_wire_msg m;
  uint32_t t = recv_msg(fd, r, &m);
  if (t != type) CV_FAIL("expected %s, got %s", cv_wire_type_name(type), cv_wire_type_name(t));
  const char *text = t == CV_MSG_REFUSED ? m.u.refused_reason : m.u.error.message;
  if (!strstr(text, words)) CV_FAIL("'%s' lacks '%s'", text, words);
  ASSERT_TRUE(closed_by_server(fd));
  close(fd);
  good_worker_still_served();
}

static void test_session(void) {
  static cv_wire_msg m;
  good_fd = dial();
  ASSERT_EQ(handshake(good_fd, &secret, &good_reader, &m), (uint32_t)CV_MSG_WELCOME);
  ASSERT_EQ(cv_worker_server_workers(server), 1u);
  good_worker_still_served();

  /* The scene by hash: chunks that reassemble to the file. */
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_SCENE_REQUEST;
  memcpy(m.u.scene_request_hash, scene_hash, CV_WIRE_HASH_BYTES);
  send_msg(good_fd, &m);
  ASSERT_EQ(recv_msg(good_fd, &good_reader, &m), (uint32_t)CV_MSG_SCENE_CHUNK);
  size_t size;
  unsigned char *bytes = cv_test_read_file(scene_path, &size);
  ASSERT_EQ(m.u.chunk.total, (uint64_t)size);
  ASSERT_EQ(m.u.chunk.offset, 0u);
  ASSERT_EQ(m.u.chunk.length, (uint32_t)size);
  ASSERT_TRUE(memcmp(m.u.chunk.data, bytes, size) == 0);
  free(bytes);
}

static void test_bad_inputs(void) {
  cv_wire_reader r = {0};
  static cv_wire_msg m;
  int fd;

  /* Garbage instead of a frame. */
  fd = dial();
  send_raw(fd, "GET / HTTP/1.0\r\n\r\n", 18);
  expect_error(fd, &r, CV_MSG_ERROR, "not a converge frame");

  /* A header announcing a payload over its type's limit. */
  fd = dial();
  unsigned char huge[16] = {'C',  'V',  'R', 'G', CV_WIRE_VERSION, 0, CV_MSG_HELLO, 0,
                            0xFF, 0xFF, 0,   0};
  send_raw(fd, huge, sizeof huge);
  expect_error(fd, &r, CV_MSG_ERROR, "over its limit");

  /* A truncated frame, then the client goes away: nothing to answer. */
  fd = dial();
  send_raw(fd, huge, 10);
  close(fd);
  pump(5);
  good_worker_still_served();

  /* A frame out of turn: work before the handshake. */
  fd = dial();
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_REQUEST;
  m.u.request_slots = 3;
  send_msg(fd, &m);
  expect_error(fd, &r, CV_MSG_ERROR, "unexpected UNIT_REQUEST frame during the handshake");

  /* A wrong secret: refused, and the secret is not its own to prove. */
  fd = dial();
  cv_auth_key wrong = secret;
  wrong.bytes[0] ^= 1;
  ASSERT_EQ(handshake(fd, &wrong, &r, &m), (uint32_t)CV_MSG_REFUSED);
  ASSERT_TRUE(strstr(m.u.refused_reason, "wrong secret") != NULL);
  ASSERT_TRUE(closed_by_server(fd));
  close(fd);
  good_worker_still_served();

  /* A checksum that does not match. */
  fd = dial();
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_HELLO;
  m.u.hello.cores = 1;
  cv_wire_buf b = {0};
  ASSERT_OK(cv_wire_encode(&m, &b, NULL));
  b.data[b.len - 1] ^= 0x40;
  send_raw(fd, b.data, b.len);
  cv_wire_buf_free(&b);
  expect_error(fd, &r, CV_MSG_ERROR, "checksum");

  /* An unknown scene. */
  fd = dial();
  ASSERT_EQ(handshake(fd, &secret, &r, &m), (uint32_t)CV_MSG_WELCOME);
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_SCENE_REQUEST;
  send_msg(fd, &m);
  expect_error(fd, &r, CV_MSG_ERROR, "no scene of that hash");

  /* A result that does not match its unit: refused, the unit handed out
   * again (the good worker then gets it or later ones). */
  fd = dial();
  ASSERT_EQ(handshake(fd, &secret, &r, &m), (uint32_t)CV_MSG_WELCOME);
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_REQUEST;
  m.u.request_slots = 1;
  send_msg(fd, &m);
  ASSERT_EQ(recv_msg(fd, &r, &m), (uint32_t)CV_MSG_UNIT_ASSIGN);
  cv_msg_unit_assign a = m.u.assign;
  static unsigned char px[256 * CV_WIRE_PIXEL_BYTES];
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_RESULT;
  /* The next tile's rectangle for this unit. */
  m.u.result = (cv_msg_unit_result){a.unit_id,   a.x0 + 16, a.y0, a.tile_w, a.tile_h,
                                    a.spp_begin, a.spp_end, 0.5f, px};
  send_msg(fd, &m);
  expect_error(fd, &r, CV_MSG_ERROR, "the unit is");

  /* A worker that authenticates and then says nothing: dropped after its
   * lease (LEASE_MS here). The good worker heartbeats meanwhile. */
  fd = dial();
  ASSERT_EQ(handshake(fd, &secret, &r, &m), (uint32_t)CV_MSG_WELCOME);
  size_t before = cv_worker_server_workers(server);
  for (int i = 0; i < 8; i++) {
    usleep(LEASE_MS * 1000 / 5); /* 8 of them: past the lease, whatever the rounds take */
    good_worker_still_served();
  }
  ASSERT_EQ(recv_msg(fd, &r, &m), (uint32_t)CV_MSG_ERROR);
  ASSERT_TRUE(strstr(m.u.error.message, "no heartbeat") != NULL);
  ASSERT_TRUE(closed_by_server(fd));
  close(fd);
  ASSERT_EQ(cv_worker_server_workers(server), before - 1);
  cv_wire_reader_free(&r);
}

static void request_one(int fd) {
  static cv_wire_msg m;
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_REQUEST;
  m.u.request_slots = 1;
  send_msg(fd, &m);
}

static void send_unit_failed(int fd, uint64_t unit_id, const char *message) {
  static cv_wire_msg m;
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_FAILED;
  m.u.unit_failed.unit_id = unit_id;
  m.u.unit_failed.code = CV_EIO;
  snprintf(m.u.unit_failed.message, sizeof m.u.unit_failed.message, "%s", message);
  send_msg(fd, &m);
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
  cv_wire_reader r = {0};
  static cv_wire_msg m;
  int fd = dial();
  ASSERT_EQ(handshake(fd, &secret, &r, &m), (uint32_t)CV_MSG_WELCOME);
  uint32_t failures = status_of(job).unit_failures;
  request_one(fd);
  ASSERT_EQ(recv_msg(fd, &r, &m), (uint32_t)CV_MSG_UNIT_ASSIGN);
  uint64_t unit = m.u.assign.unit_id;
  send_unit_failed(fd, unit, "cannot load the scene: scene.glb: truncated");
  ASSERT_EQ(status_of(job).unit_failures, failures + 1);
  ASSERT_EQ(status_of(job).failed, 0);
  request_one(fd);
  ASSERT_EQ(recv_msg(fd, &r, &m), (uint32_t)CV_MSG_UNIT_ASSIGN);
  ASSERT_EQ(m.u.assign.unit_id, unit);

  /* The good worker's unit, and one never handed out: not this worker's. */
  uint64_t theirs = good_worker_still_served();
  send_unit_failed(fd, theirs, "not mine");
  send_unit_failed(fd, 999999999, "no such unit");
  ASSERT_EQ(status_of(job).unit_failures, failures + 1);
  request_one(fd); /* still in session */
  ASSERT_EQ(recv_msg(fd, &r, &m), (uint32_t)CV_MSG_UNIT_ASSIGN);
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
  send_raw(fd, b.data, b.len);
  cv_wire_buf_free(&b);
  expect_error(fd, &r, CV_MSG_ERROR, "bad UNIT_FAILED: payload of 19 bytes ends inside the field");
  ASSERT_EQ(status_of(job).unit_failures, failures + 1);
  cv_wire_reader_free(&r);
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

static double seconds_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Asserts fd gets no frame while the server runs for ms; fd (which holds
 * nothing) and the good worker heartbeat every 50 ms of the clock
 * meanwhile, not every so many rounds: on a loaded machine rounds stretch,
 * and a lease would run out. */
static void nothing_sent(int fd, cv_wire_reader *r, int ms) {
  static cv_wire_msg hb;
  memset(&hb, 0, sizeof hb);
  hb.type = CV_MSG_HEARTBEAT;
  double start = seconds_now(), beat = -1.0;
  for (double t = 0.0; t < 1e-3 * ms; t = seconds_now() - start) {
    if (t - beat >= 0.05) {
      send_msg(fd, &hb);
      heartbeat_good_worker();
      beat = t;
    }
    pump(1);
    struct pollfd p = {fd, POLLIN, 0};
    if (poll(&p, 1, 0) > 0) {
      static cv_wire_msg m;
      uint32_t type = recv_msg(fd, r, &m);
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
  cv_wire_reader r = {0};
  static cv_wire_msg m;
  int fd = dial();
  ASSERT_EQ(handshake(fd, &secret, &r, &m), (uint32_t)CV_MSG_WELCOME);
  uint64_t first = 0;
  char why[64];
  for (int i = 0; i < CV_FARM_WORKER_STRIKES; i++) {
    request_one(fd);
    ASSERT_EQ(recv_msg(fd, &r, &m), (uint32_t)CV_MSG_UNIT_ASSIGN);
    ASSERT_EQ(m.u.assign.job_id, job);
    if (i == 0) first = m.u.assign.unit_id;
    ASSERT_EQ(m.u.assign.unit_id, first); /* straight back to the next request */
    snprintf(why, sizeof why, "unit %llu: render failed (%d)", (unsigned long long)first, i);
    heartbeat_good_worker(); /* it keeps its units meanwhile */
    send_unit_failed(fd, first, why);
  }
  ASSERT_EQ(failed_calls, 0); /* the good worker may still render it */
  cv_farm_job_status st = status_of(job);
  ASSERT_EQ(st.failed, 0);
  ASSERT_EQ(st.workers_excluded, 1u);
  request_one(fd);
  nothing_sent(fd, &r, 200); /* the only job with units excludes it */

  /* The good worker fails the same unit three times too: no one is left. */
  static cv_wire_msg idle; /* fd holds nothing and says so meanwhile */
  memset(&idle, 0, sizeof idle);
  idle.type = CV_MSG_HEARTBEAT;
  for (int i = 0; i < CV_FARM_WORKER_STRIKES; i++) {
    ASSERT_EQ(failed_calls, 0);
    send_msg(fd, &idle);
    ASSERT_EQ(good_worker_still_served(), first);
    snprintf(why, sizeof why, "unit %llu: out of memory (%d)", (unsigned long long)first, i);
    send_unit_failed(good_fd, first, why);
  }
  pump(5);
  ASSERT_EQ(failed_calls, 1);
  ASSERT_EQ(failed_job, job);
  ASSERT_TRUE(strcmp(failed_message, why) == 0);
  st = status_of(job);
  ASSERT_EQ(st.failed, 1);
  ASSERT_EQ(st.workers_excluded, 2u);
  ASSERT_TRUE(strcmp(st.error, why) == 0);
  ASSERT_EQ(recv_msg(good_fd, &good_reader, &m), (uint32_t)CV_MSG_UNIT_CANCEL);
  ASSERT_EQ(m.u.cancel_unit_id, held);
  /* A late report is ignored and the session goes on. */
  send_unit_failed(fd, first, "late");
  ASSERT_EQ(failed_calls, 1);
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_SCENE_REQUEST;
  memcpy(m.u.scene_request_hash, scene_hash, CV_WIRE_HASH_BYTES);
  send_msg(fd, &m);
  ASSERT_EQ(recv_msg(fd, &r, &m), (uint32_t)CV_MSG_SCENE_CHUNK);
  close(fd);
  pump(5);
  cv_wire_reader_free(&r);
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
    /* One UNIT_CANCEL per unit it held, possibly several in one read. */
    size_t cancels = 0;
    cv_wire_reader_next(&good_reader);
    for (int spins = 0; spins < 200 && cancels < held; spins++) {
      pump(1);
      unsigned char buf[4096];
      struct pollfd p = {good_fd, POLLIN, 0};
      if (poll(&p, 1, 5) <= 0) continue;
      ssize_t got = recv(good_fd, buf, sizeof buf, 0);
      ASSERT_TRUE(got > 0);
      for (size_t at = 0, used; at < (size_t)got; at += used) {
        int rc = cv_wire_reader_push(&good_reader, buf + at, (size_t)got - at, &used, NULL);
        ASSERT_TRUE(rc >= 0);
        if (rc == 1) {
          ASSERT_EQ(good_reader.header.type, (uint32_t)CV_MSG_UNIT_CANCEL);
          cancels++;
          cv_wire_reader_next(&good_reader);
        }
      }
    }
    ASSERT_TRUE(held >= 1);
    ASSERT_EQ(cancels, held);
  }
  test_job_fails(&spec);
  cv_worker_server_say_bye(server);
  ASSERT_EQ(recv_msg(good_fd, &good_reader, &m), (uint32_t)CV_MSG_BYE);
  close(good_fd);
  cv_wire_reader_free(&good_reader);
  cv_worker_server_free(server);
  cv_farm_free(farm);
  cv_test_remove_tree(dir);
  printf("test_worker_server: all passed\n");
  return 0;
}
