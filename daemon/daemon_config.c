/* daemon_config.c: converged's config file (cv_daemon_config.h). */
#include "cv_daemon_config.h"

#include "cv_http_api.h"

#include <jansson.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

void cv_daemon_config_default(cv_daemon_config *c) {
  memset(c, 0, sizeof *c);
  snprintf(c->http, sizeof c->http, "127.0.0.1:8470");
  snprintf(c->workers_listen, sizeof c->workers_listen, "127.0.0.1:8471");
  c->heartbeat_ms = 1000;
  c->lease_ms = 10000;
  c->max_workers = 1024;
  c->max_upload_bytes = CV_HTTP_DEFAULT_MAX_UPLOAD;
  c->max_http_connections = CV_HTTP_DEFAULT_MAX_CONNECTIONS;
  c->max_http_connections_per_ip = CV_HTTP_DEFAULT_MAX_CONNECTIONS_PER_IP;
  c->http_header_timeout_ms = CV_HTTP_DEFAULT_HEADER_TIMEOUT_MS;
  c->max_job_pixels = CV_CONFIG_DEFAULT_MAX_JOB_PIXELS;
  c->max_queued_jobs = CV_HTTP_DEFAULT_MAX_QUEUED_JOBS;
}

typedef struct string_key {
  const char *name;
  size_t offset, size;
} string_key;

/* A whole-number key and where it goes: a uint32_t, int or uint64_t field
 * (size says which of the 4- and 8-byte kinds). */
typedef struct number_key {
  const char *name;
  long long lo, hi;
  size_t offset, size;
} number_key;

#define NUMBER(name, lo, hi) \
  { #name, lo, hi, offsetof(cv_daemon_config, name), sizeof(((cv_daemon_config *)0)->name) }

_Static_assert(sizeof(int) == sizeof(uint32_t), "analysis_threads is stored as 4 bytes");

/* n is within the key's range, so it fits its field (and is not negative). */
static void store_number(cv_daemon_config *c, const number_key *k, long long n) {
  char *field = (char *)c + k->offset;
  if (k->size == sizeof(uint64_t)) {
    uint64_t v = (uint64_t)n;
    memcpy(field, &v, sizeof v);
  } else {
    uint32_t v = (uint32_t)n;
    memcpy(field, &v, sizeof v);
  }
}

int cv_daemon_config_load(const char *path, cv_daemon_config *c, cv_error *err) {
  static const string_key strings[] = {
      {"state", offsetof(cv_daemon_config, state), CV_CONFIG_PATH_MAX},
      {"http", offsetof(cv_daemon_config, http), CV_CONFIG_ADDRESS_MAX},
      {"workers_listen", offsetof(cv_daemon_config, workers_listen), CV_CONFIG_ADDRESS_MAX},
      {"secret_file", offsetof(cv_daemon_config, secret_file), CV_CONFIG_PATH_MAX},
      {"token_file", offsetof(cv_daemon_config, token_file), CV_CONFIG_PATH_MAX},
      {"denoiser", offsetof(cv_daemon_config, denoiser), 64},
  };
  static const number_key numbers[] = {
      NUMBER(heartbeat_ms, 10, 600000),
      NUMBER(lease_ms, 20, 86400000),
      NUMBER(max_workers, 1, 65536),
      NUMBER(max_upload_bytes, 1024, 1ll << 31),
      NUMBER(analysis_threads, 0, 1024),
      NUMBER(max_http_connections, 1, 65536),
      NUMBER(max_http_connections_per_ip, 1, 65536),
      NUMBER(http_header_timeout_ms, 100, 600000),
      NUMBER(max_job_pixels, 1, 16384ll * 16384),
      NUMBER(max_queued_jobs, 1, 65536),
  };
  json_error_t jerr;
  json_t *root = json_load_file(path, JSON_REJECT_DUPLICATES, &jerr);
  if (!root)
    return cv_error_set(err, jerr.line > 0 ? CV_EPARSE : CV_EIO, path, jerr.line, "%s%s", jerr.text,
                        jerr.line > 0 ? "" : " (cannot read the config file)");
  cv_daemon_config out = *c;
  int rc = json_is_object(root)
               ? CV_OK
               : cv_error_set(err, CV_EPARSE, path, 0, "the config must be a JSON object");
  const char *key;
  json_t *v;
  json_object_foreach(root, key, v) {
    if (rc) break;
    int known = 0;
    for (size_t i = 0; i < sizeof strings / sizeof strings[0] && !known; i++) {
      if (strcmp(key, strings[i].name)) continue;
      known = 1;
      if (!json_is_string(v) || json_string_length(v) >= strings[i].size)
        rc = cv_error_set(err, CV_EINVAL, path, 0, "\"%s\" must be a string under %zu bytes", key,
                          strings[i].size);
      else
        snprintf((char *)&out + strings[i].offset, strings[i].size, "%s", json_string_value(v));
    }
    for (size_t i = 0; i < sizeof numbers / sizeof numbers[0] && !known; i++) {
      if (strcmp(key, numbers[i].name)) continue;
      known = 1;
      json_int_t n = json_integer_value(v);
      if (!json_is_integer(v) || n < numbers[i].lo || n > numbers[i].hi)
        rc =
            cv_error_set(err, CV_EINVAL, path, 0, "\"%s\" must be a whole number from %lld to %lld",
                         key, numbers[i].lo, numbers[i].hi);
      else
        store_number(&out, &numbers[i], n);
    }
    if (!known && !rc)
      rc = cv_error_set(err, CV_EINVAL, path, 0,
                        "unknown key \"%.100s\" (see CONFIG.md for the keys)", key);
  }
  json_decref(root);
  if (!rc) *c = out;
  return rc;
}

int cv_daemon_config_check(const cv_daemon_config *c, cv_error *err) {
  if (!c->state[0])
    return cv_error_set(err, CV_EINVAL, NULL, 0, "a state folder is required (--state DIR)");
  if (c->lease_ms <= c->heartbeat_ms)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "the lease (%u ms) must be longer than the heartbeat (%u ms)", c->lease_ms,
                        c->heartbeat_ms);
  if (!c->workers_listen[0])
    return cv_error_set(err, CV_EINVAL, NULL, 0, "a worker listen address is required");
  /* Equal is allowed: behind a proxy every client has the proxy's address. */
  if (c->max_http_connections_per_ip > c->max_http_connections)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "max_http_connections_per_ip (%u) must not be above "
                        "max_http_connections (%u)",
                        c->max_http_connections_per_ip, c->max_http_connections);
  return CV_OK;
}

uint64_t cv_daemon_config_fds_needed(const cv_daemon_config *c) {
  uint64_t http = c->http[0] ? 2ull * c->max_http_connections : 0;
  return http + c->max_workers + CV_CONFIG_SPARE_FDS;
}
