/* bench_ingest.c: how many unit results the coordinator takes in per second,
 * and how fast its HTTP API answers meanwhile. The real worker server
 * (daemon/cv_worker_server.h), jobs, store and HTTP API run on the main
 * thread, exactly as in converged; N simulated workers (threads with their
 * own TCP connections on loopback) authenticate with the real handshake,
 * ask for units, and answer each at once with a valid result of the unit's
 * size (moments of the right counts: the merge does all its work), while a
 * client thread asks GET /api/jobs/1 over and over (a new connection each,
 * as a dashboard or `converge wait` would). Prints units/s, MB/s of result
 * frames merged, the time per unit on the coordinator's thread, and the
 * p50/p99/max latency of those GETs, for each N. The job ends with its
 * denoise and estimate (on the analysis thread), not timed as ingest.
 *
 *   build/bench/bench_ingest [--no-http] [--tile 32|64] [N ...]   (default: 1 10 100)
 *
 * --no-http leaves the GETs out (the ingest rate without that load).
 *
 * What 100 real workers need: a unit is sized to about a second of work,
 * so 100 workers send ~100 units/s -- with 64x64 tiles, 36 MB/s of frames. */
#include "cv_auth.h"
#include "cv_farm.h"
#include "cv_frame_client.h"
#include "cv_http_api.h"
#include "cv_jobs.h"
#include "cv_monotonic.h"
#include "cv_store.h"
#include "cv_wire.h"
#include "cv_worker_server.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

/* The tile side: 64 by default (--tile 32 for the daemon's default units). */
static int TILE = 64;
#define UNIT_SPP 4

static cv_auth_key secret;
static uint16_t port, http_port;
static volatile int stop, http_stop;
static int http_load = 1;

typedef struct client {
  cv_frame_client link;
  cv_wire_msg msg;
  unsigned char *pixels[UNIT_SPP + 1];
} client;

/* The next message, in c->msg; its type, or 0 on close or error. */
static uint32_t recv_msg(client *c) {
  return cv_frame_client_recv(&c->link, &c->msg, -1, NULL) == CV_FRAME_MSG ? c->msg.type : 0;
}

/* Valid pixels for a range of k samples: every pixel n = k. */
static unsigned char *make_pixels(uint32_t k) {
  cv_moments m;
  if (cv_moments_init(&m, 0, 0, TILE, TILE)) return NULL;
  for (size_t i = 0; i < (size_t)TILE * TILE; i++) {
    m.pixels[i].n = k;
    for (int ch = 0; ch < 3; ch++) {
      m.pixels[i].mean[ch] = 0.25 + 0.01 * ch;
      m.pixels[i].m2[ch] = 0.01 * k;
    }
  }
  unsigned char *p = malloc((size_t)TILE * TILE * CV_WIRE_PIXEL_BYTES);
  if (p) cv_wire_pixels_pack(&m, p);
  cv_moments_free(&m);
  return p;
}

static void *worker_thread(void *arg) {
  (void)arg;
  client *c = calloc(1, sizeof *c);
  if (!c) return NULL;
  for (uint32_t k = 1; k <= UNIT_SPP; k++) c->pixels[k] = make_pixels(k);
  if (cv_frame_client_connect(&c->link, "127.0.0.1", port, NULL) ||
      cv_frame_client_handshake(&c->link, &secret, 8, "sim", -1, NULL, NULL))
    goto done;
  static __thread cv_wire_msg m;
  /* A few units in flight, like a worker with free slots. */
  memset(&m, 0, sizeof m);
  m.type = CV_MSG_UNIT_REQUEST;
  m.u.request_slots = 4;
  if (cv_frame_client_send(&c->link, &m, NULL)) goto done;
  while (!stop) {
    uint32_t t = recv_msg(c);
    if (t != CV_MSG_UNIT_ASSIGN) break;
    const cv_msg_unit_assign *u = &c->msg.u.assign;
    uint32_t k = u->spp_end - u->spp_begin;
    /* Edge tiles are smaller: their pixels are the first w*h of the tile's. */
    memset(&m, 0, sizeof m);
    m.type = CV_MSG_UNIT_RESULT;
    m.u.result = (cv_msg_unit_result){u->unit_id,   u->x0,      u->y0, u->tile_w,   u->tile_h,
                                      u->spp_begin, u->spp_end, 0.0f,  c->pixels[k]};
    if (cv_frame_client_send(&c->link, &m, NULL)) break;
    memset(&m, 0, sizeof m);
    m.type = CV_MSG_UNIT_REQUEST;
    m.u.request_slots = 1;
    if (cv_frame_client_send(&c->link, &m, NULL)) break;
  }
done:
  cv_frame_client_close(&c->link);
  for (uint32_t k = 1; k <= UNIT_SPP; k++) free(c->pixels[k]);
  free(c);
  return NULL;
}

typedef struct latencies {
  double *ms;
  size_t count, cap;
  size_t failed;
} latencies;

/* One GET /api/jobs/1 on a new connection: its latency in ms, or -1. */
static double get_job(void) {
  double t0 = cv__monotonic_seconds();
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  struct sockaddr_in a = {.sin_family = AF_INET, .sin_port = htons(http_port)};
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (fd < 0 || connect(fd, (struct sockaddr *)&a, sizeof a) != 0) {
    if (fd >= 0) close(fd);
    return -1.0;
  }
  static const char req[] = "GET /api/jobs/1 HTTP/1.1\r\nHost: bench\r\nConnection: close\r\n\r\n";
  char buf[8192];
  size_t got = 0;
  /* A blocking send returns short only when a signal interrupts it, and
   * this program handles none. */
  int ok = send(fd, req, sizeof req - 1, MSG_NOSIGNAL) == (ssize_t)(sizeof req - 1);
  ssize_t k;
  while (ok && (k = recv(fd, buf + (got < 64 ? got : 64), sizeof buf - 65, 0)) > 0)
    got += (size_t)k;
  close(fd);
  /* Only the status line is checked: "HTTP/1.1 200". */
  return ok && got >= 12 && memcmp(buf + 9, "200", 3) == 0 ? 1e3 * (cv__monotonic_seconds() - t0)
                                                           : -1.0;
}

static void *http_thread(void *arg) {
  latencies *l = arg;
  while (!http_stop) {
    double ms = get_job();
    if (ms < 0) {
      l->failed++;
      continue;
    }
    if (l->count == l->cap) {
      size_t cap = l->cap ? 2 * l->cap : 1024;
      double *grown = realloc(l->ms, cap * sizeof *grown);
      if (!grown) break;
      l->ms = grown;
      l->cap = cap;
    }
    l->ms[l->count++] = ms;
  }
  return NULL;
}

static int by_value(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

static double quantile(const latencies *l, double q) {
  if (!l->count) return 0.0;
  size_t i = (size_t)(q * (double)(l->count - 1) + 0.5);
  return l->ms[i];
}

static int run(int workers) {
  cv_farm *farm;
  cv_error err = {0};
  if (cv_farm_new(60000, &farm, &err)) return 1;
  char dir[] = "/tmp/bench-ingest-XXXXXX", db[256];
  if (!mkdtemp(dir)) return 1;
  snprintf(db, sizeof db, "%s/converge.db", dir);
  cv_store *store;
  cv_jobs *jobs;
  if (cv_store_open(db, &store, &err)) return 1;
  cv_jobs_config jcfg = {.state_dir = dir, .farm = farm, .store = store, .analysis_threads = 1};
  if (cv_jobs_new(&jcfg, &jobs, &err)) return 1;
  const char *text =
      "{\"scene\":\"cornell-box\",\"spp\":64,\"pass_spp\":64,\"width\":1920,"
      "\"height\":1088,\"tile\":%d,\"unit_spp\":4}"; /* whole tiles: full-size results */
  cv_job_spec spec;
  uint64_t job;
  char job_text[256];
  snprintf(job_text, sizeof job_text, text, TILE);
  if (cv_job_spec_parse(job_text, strlen(job_text), &spec, &err) ||
      cv_jobs_submit(jobs, &spec, &job, &err)) {
    fprintf(stderr, "%s\n", err.message);
    return 1;
  }
  cv_worker_server *server;
  cv_worker_server_config cfg = {"127.0.0.1:0", &secret, 1000, 60000, 1024};
  if (cv_worker_server_new(&cfg, farm, &server, &err)) {
    fprintf(stderr, "%s\n", err.message);
    return 1;
  }
  port = cv_worker_server_port(server);
  cv_auth_key token = secret;
  cv_http_api *api;
  cv_http_api_config hcfg = {.listen = "127.0.0.1:0",
                             .jobs = jobs,
                             .farm = farm,
                             .workers = server,
                             .store = store,
                             .token = &token,
                             .state_dir = dir}; /* the default limits */
  if (cv_http_api_new(&hcfg, &api, &err)) {
    fprintf(stderr, "%s\n", err.message);
    return 1;
  }
  http_port = cv_http_api_port(api);
  cv_worker_server_watch_fd(server, cv_http_api_wake_fd(api)); /* as converged does */
  stop = http_stop = 0;
  latencies lat = {0};
  pthread_t poller;
  if (http_load) pthread_create(&poller, NULL, http_thread, &lat);
  pthread_t *threads = calloc((size_t)workers, sizeof *threads);
  for (int i = 0; i < workers; i++) pthread_create(&threads[i], NULL, worker_thread, NULL);
  double t0 = cv__monotonic_seconds(), busy = 0.0;
  /* The slowest round's work (after the poll's wait) and where it went:
   * what a GET that arrived at its start waited for. */
  double worst[3] = {0.0, 0.0, 0.0};
  cv_farm_job_status st = {0};
  /* The daemon's loop: workers, HTTP, jobs. */
  while (cv__monotonic_seconds() - t0 < 120.0) {
    double a = cv__monotonic_seconds();
    cv_worker_server_poll(server, 10);
    double b = cv__monotonic_seconds();
    cv_http_api_run(api);
    double c = cv__monotonic_seconds();
    cv_jobs_poll(jobs, (uint64_t)(c * 1000.0));
    double d = cv__monotonic_seconds();
    busy += d - a;
    double work[3] = {cv_worker_server_round_seconds(server), c - b, d - c};
    if (work[0] + work[1] + work[2] > worst[0] + worst[1] + worst[2])
      memcpy(worst, work, sizeof worst);
    cv_farm_job_status_get(farm, job, &st);
    if (st.done) break;
  }
  double seconds = cv__monotonic_seconds() - t0;
  http_stop = 1;
  /* The poller's last request needs the loop to be answered. */
  for (int i = 0; http_load && i < 100 && pthread_tryjoin_np(poller, NULL) != 0; i++) {
    cv_worker_server_poll(server, 5);
    cv_http_api_run(api);
  }
  stop = 1;
  cv_worker_server_say_bye(server);
  for (int i = 0; i < 50 && cv_worker_server_connections(server); i++)
    cv_worker_server_poll(server, 10);
  cv_http_api_free(api);
  cv_worker_server_free(server);
  for (int i = 0; i < workers; i++) pthread_join(threads[i], NULL);
  free(threads);
  cv_jobs_free(jobs);
  cv_store_close(store);
  qsort(lat.ms, lat.count, sizeof *lat.ms, by_value);
  double bytes =
      (double)st.units_merged * (16.0 + 36.0 + (double)TILE * TILE * CV_WIRE_PIXEL_BYTES);
  printf(
      "%4d simulated workers: %6llu units merged in %6.2f s: %7.0f units/s, %7.1f MB/s of "
      "result frames; coordinator thread %.0f us/unit (its poll time, incl. waiting)%s\n",
      workers, (unsigned long long)st.units_merged, seconds, (double)st.units_merged / seconds,
      bytes / seconds / 1e6, 1e6 * busy / (double)st.units_merged,
      st.done ? "" : " -- did NOT finish");
  if (http_load)
    printf(
        "     GET /api/jobs/1 meanwhile: %zu answered (%zu failed), latency p50 %.2f ms, p99 "
        "%.2f ms, max %.2f ms\n",
        lat.count, lat.failed, quantile(&lat, 0.5), quantile(&lat, 0.99),
        lat.count ? lat.ms[lat.count - 1] : 0.0);
  printf("     slowest loop round: %.1f ms (workers %.1f, HTTP %.1f, jobs %.1f)\n",
         1e3 * (worst[0] + worst[1] + worst[2]), 1e3 * worst[0], 1e3 * worst[1], 1e3 * worst[2]);
  free(lat.ms);
  cv_farm_free(farm);
  char cmd[300];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  if (system(cmd) != 0) fprintf(stderr, "could not remove %s\n", dir);
  return st.done ? 0 : 1;
}

int main(int argc, char **argv) {
  if (cv_auth_init(NULL)) return 1;
  secret.len = 32;
  memset(secret.bytes, 'k', secret.len);
  int counts[16] = {1, 10, 100}, n = 3;
  if (argc > 1) {
    n = 0;
    for (int i = 1; i < argc && n < 16; i++) {
      if (strcmp(argv[i], "--no-http") == 0)
        http_load = 0;
      else if (strcmp(argv[i], "--tile") == 0 && i + 1 < argc &&
               (atoi(argv[i + 1]) == 32 || atoi(argv[i + 1]) == 64))
        TILE = atoi(argv[++i]);
      else
        counts[n++] = atoi(argv[i]);
    }
    if (!n) counts[n++] = 1, counts[n++] = 10, counts[n++] = 100;
  }
  printf(
      "coordinator ingest: 1920x1088 frame, %dx%d tiles, %d spp per unit (%d bytes of pixels "
      "a result), 64 spp: %d units a job\n",
      TILE, TILE, UNIT_SPP, TILE * TILE * CV_WIRE_PIXEL_BYTES,
      (1920 / TILE) * (1088 / TILE) * (64 / UNIT_SPP));
  int bad = 0;
  for (int i = 0; i < n; i++) bad |= run(counts[i]);
  return bad;
}
