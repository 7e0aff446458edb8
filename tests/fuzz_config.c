/* fuzz_config.c: libFuzzer target for converged's config file parser
 * (daemon/cv_daemon_config.h). The input is the file's bytes. The parser
 * reads only from a path, so each input is written to one memfd that is
 * loaded as /proc/self/fd/N (no daemon change, no disk file). The API has
 * no normal form; this target writes one (every key, as CONFIG.md lists
 * them) to check the parser against itself. A finding is a crash, a
 * sanitizer report (a leak included), or a broken promise:
 *  - a refusal is CV_EPARSE or CV_EINVAL with err naming it, and leaves
 *    the settings as they were (the file applies whole or not at all);
 *  - accepted settings are in CONFIG.md's ranges, strings terminated;
 *  - loading the same file again over its result changes nothing;
 *  - the settings written back as a config file load to the same ones.
 * Built only with -Dfuzzers=true (clang); tests/run_fuzzer.sh runs it for a
 * bounded time on the kept corpus tests/data/fuzz/config. */
#include "cv_daemon_config.h"

#include <jansson.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#define FILE_MAX (64 * 1024)

#define CHECK(c)                \
  do {                          \
    if (!(c)) __builtin_trap(); \
  } while (0)

static int memfd = -1;
static char memfd_path[64];

/* Makes path name a file holding data[0..size). */
static void put_file(const uint8_t *data, size_t size) {
  if (memfd < 0) {
    memfd = memfd_create("fuzz_config", MFD_CLOEXEC);
    if (memfd < 0) {
      perror("memfd_create");
      abort();
    }
    snprintf(memfd_path, sizeof memfd_path, "/proc/self/fd/%d", memfd);
  }
  if (ftruncate(memfd, 0) != 0) abort();
  size_t at = 0;
  while (at < size) {
    ssize_t w = pwrite(memfd, data + at, size - at, (off_t)at);
    if (w <= 0) abort();
    at += (size_t)w;
  }
}

static int terminated(const char *s, size_t size) { return memchr(s, '\0', size) != NULL; }

static int same(const cv_daemon_config *a, const cv_daemon_config *b) {
  return strcmp(a->state, b->state) == 0 && strcmp(a->http, b->http) == 0 &&
         strcmp(a->workers_listen, b->workers_listen) == 0 &&
         strcmp(a->secret_file, b->secret_file) == 0 && strcmp(a->token_file, b->token_file) == 0 &&
         a->heartbeat_ms == b->heartbeat_ms && a->lease_ms == b->lease_ms &&
         a->max_workers == b->max_workers && a->max_upload_bytes == b->max_upload_bytes &&
         strcmp(a->denoiser, b->denoiser) == 0 && a->analysis_threads == b->analysis_threads &&
         a->max_http_connections == b->max_http_connections &&
         a->max_http_connections_per_ip == b->max_http_connections_per_ip &&
         a->http_header_timeout_ms == b->http_header_timeout_ms &&
         a->max_job_pixels == b->max_job_pixels && a->max_queued_jobs == b->max_queued_jobs;
}

static void check_ranges(const cv_daemon_config *c) {
  CHECK(terminated(c->state, sizeof c->state) && terminated(c->http, sizeof c->http) &&
        terminated(c->workers_listen, sizeof c->workers_listen) &&
        terminated(c->secret_file, sizeof c->secret_file) &&
        terminated(c->token_file, sizeof c->token_file) &&
        terminated(c->denoiser, sizeof c->denoiser));
  CHECK(c->heartbeat_ms >= 10 && c->heartbeat_ms <= 600000);
  CHECK(c->lease_ms >= 20 && c->lease_ms <= 86400000);
  CHECK(c->max_workers >= 1 && c->max_workers <= 65536);
  CHECK(c->max_upload_bytes >= 1024 && c->max_upload_bytes <= (1ull << 31));
  CHECK(c->analysis_threads >= 0 && c->analysis_threads <= 1024);
  CHECK(c->max_http_connections >= 1 && c->max_http_connections <= 65536);
  CHECK(c->max_http_connections_per_ip >= 1 && c->max_http_connections_per_ip <= 65536);
  CHECK(c->http_header_timeout_ms >= 100 && c->http_header_timeout_ms <= 600000);
  CHECK(c->max_job_pixels >= 1 && c->max_job_pixels <= 16384ull * 16384);
  CHECK(c->max_queued_jobs >= 1 && c->max_queued_jobs <= 65536);
}

/* The settings as a config file (new text). */
static char *config_text(const cv_daemon_config *c) {
  json_t *o = json_pack(
      "{s:s, s:s, s:s, s:s, s:s, s:I, s:I, s:I, s:I, s:s, s:I, s:I, s:I, s:I, s:I, s:I}", "state",
      c->state, "http", c->http, "workers_listen", c->workers_listen, "secret_file", c->secret_file,
      "token_file", c->token_file, "heartbeat_ms", (json_int_t)c->heartbeat_ms, "lease_ms",
      (json_int_t)c->lease_ms, "max_workers", (json_int_t)c->max_workers, "max_upload_bytes",
      (json_int_t)c->max_upload_bytes, "denoiser", c->denoiser, "analysis_threads",
      (json_int_t)c->analysis_threads, "max_http_connections", (json_int_t)c->max_http_connections,
      "max_http_connections_per_ip", (json_int_t)c->max_http_connections_per_ip,
      "http_header_timeout_ms", (json_int_t)c->http_header_timeout_ms, "max_job_pixels",
      (json_int_t)c->max_job_pixels, "max_queued_jobs", (json_int_t)c->max_queued_jobs);
  CHECK(o);
  char *text = json_dumps(o, JSON_COMPACT | JSON_SORT_KEYS);
  json_decref(o);
  CHECK(text);
  return text;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size > FILE_MAX) return 0;
  /* static: the struct is ~16 KB, kept off the fuzzer's stack */
  static cv_daemon_config def, c, again, back;
  cv_daemon_config_default(&def);
  c = def;
  put_file(data, size);
  cv_error err = {0};
  int rc = cv_daemon_config_load(memfd_path, &c, &err);
  if (rc) {
    CHECK((rc == CV_EPARSE || rc == CV_EINVAL) && err.code == rc && err.message[0]);
    CHECK(same(&c, &def));
    return 0;
  }
  check_ranges(&c);
  (void)cv_daemon_config_check(&c, NULL);
  again = c;
  CHECK(cv_daemon_config_load(memfd_path, &again, NULL) == CV_OK && same(&again, &c));
  char *text = config_text(&c);
  put_file((const uint8_t *)text, strlen(text));
  free(text);
  cv_daemon_config_default(&back);
  cv_error err2 = {0};
  CHECK(cv_daemon_config_load(memfd_path, &back, &err2) == CV_OK && same(&back, &c));
  return 0;
}
