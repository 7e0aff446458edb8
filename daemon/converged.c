/* converged.c: the coordinator daemon's command line and its event loop:
 * worker connections (cv_worker_server.h), the HTTP API (cv_http_api.h)
 * and the jobs (cv_jobs.h) on one thread, the jobs' analyses on another.
 * State (sqlite store, checkpoints, outputs, scenes) lives under --state,
 * so a restarted daemon resumes every unfinished job.
 *
 *   converged --state DIR [--http HOST:PORT] [--workers-listen HOST:PORT] [--config FILE]
 *             [--secret-file F] [--token-file F] [--heartbeat-ms N] [--lease-ms N]
 *             [--max-workers N] [--max-http-connections N] [...: usage() lists them]
 *             [--run-job SCENE (--spp N | --goal G) -o OUT.exr [job settings]]
 *
 * `--run-job` is the batch form the farm tests drive: one job from the
 * command line (resumed if the same job was interrupted), run on whatever
 * workers connect, its result copied to OUT.exr, then exit. */
#include "cv_auth.h"
#include "cv_daemon_config.h"
#include "cv_farm.h"
#include "cv_http_api.h"
#include "cv_jobs.h"
#include "cv_state_lock.h"
#include "cv_store.h"
#include "cv_worker_server.h"

#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include "daemon_log.h"
#include "cv_monotonic.h"

static volatile sig_atomic_t stop_requested;
static void on_signal(int sig) {
  (void)sig;
  stop_requested = 1;
}

static void usage(FILE *to) {
  fprintf(to,
          "usage: converged --state DIR [--http HOST:PORT] [--workers-listen HOST:PORT]\n"
          "                 [--config FILE] [--secret-file FILE] [--token-file FILE]\n"
          "                 [--heartbeat-ms N] [--lease-ms N] [--max-workers N]\n"
          "                 [--max-upload-bytes N] [--denoiser NAME] [--analysis-threads N]\n"
          "                 [--max-http-connections N] [--max-http-connections-per-ip N]\n"
          "                 [--http-header-timeout-ms N] [--max-job-pixels N]\n"
          "                 [--max-queued-jobs N]\n"
          "       converged --state DIR --run-job SCENE (--spp N | --goal GOAL) -o OUT.exr\n"
          "                 [--width W] [--height H] [--seed S] [--max-depth D] [--tile T]\n"
          "                 [--unit-spp U] [--pass-spp P] [--max-seconds S] [--http HOST:PORT]\n"
          "                 [the daemon options]\n"
          "\n"
          "Defaults: HTTP on 127.0.0.1:8470 (none with --run-job unless --http is given),\n"
          "workers on 127.0.0.1:8471. Flags override the config file (CONFIG.md).\n");
}

/* A whole number in [lo, hi] from text, or -1 with a message. */
static long long number(const char *flag, const char *text, long long lo, long long hi) {
  char *end;
  errno = 0;
  long long v = strtoll(text, &end, 10);
  if (errno || end == text || *end || v < lo || v > hi) {
    fprintf(stderr, "converged: %s %s: expected a whole number from %lld to %lld\n", flag, text, lo,
            hi);
    return -1;
  }
  return v;
}

static int copy_string(char *dst, size_t size, const char *flag, const char *value) {
  if (strlen(value) >= size) {
    fprintf(stderr, "converged: %s: too long\n", flag);
    return -1;
  }
  snprintf(dst, size, "%s", value);
  return 0;
}

enum {
  O_STATE = 256,
  O_LISTEN,
  O_SECRET,
  O_TOKEN,
  O_HEARTBEAT,
  O_LEASE,
  O_RUN,
  O_SPP,
  O_GOAL,
  O_MAX_SECONDS,
  O_WIDTH,
  O_HEIGHT,
  O_SEED,
  O_DEPTH,
  O_TILE,
  O_UNIT,
  O_PASS,
  O_HTTP,
  O_CONFIG,
  O_MAX_WORKERS,
  O_MAX_UPLOAD,
  O_DENOISER,
  O_ANALYSIS_THREADS,
  O_MAX_HTTP,
  O_MAX_HTTP_PER_IP,
  O_HEADER_TIMEOUT,
  O_MAX_PIXELS,
  O_MAX_QUEUED,
};

typedef struct run_job {
  const char *scene, *out, *goal;
  long long spp, width, height, seed, depth, tile, unit, pass;
  double max_seconds;
} run_job;

/* The --run-job flags as the job JSON an HTTP client would send, parsed by
 * the same parser. */
static int run_job_spec(const run_job *r, cv_job_spec *spec, cv_error *err) {
  json_t *o = json_pack("{s:s}", "scene", r->scene);
  const struct {
    const char *key;
    long long v;
  } ints[] = {{"spp", r->spp},       {"width", r->width},     {"height", r->height},
              {"seed", r->seed},     {"max_depth", r->depth}, {"tile", r->tile},
              {"unit_spp", r->unit}, {"pass_spp", r->pass}};
  for (size_t i = 0; o && i < sizeof ints / sizeof ints[0]; i++)
    if (ints[i].v >= 0) json_object_set_new(o, ints[i].key, json_integer(ints[i].v));
  if (o && r->goal) json_object_set_new(o, "goal", json_string(r->goal));
  if (o && r->max_seconds > 0.0) json_object_set_new(o, "max_seconds", json_real(r->max_seconds));
  char *text = o ? json_dumps(o, JSON_COMPACT) : NULL;
  json_decref(o);
  if (!text) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  int rc = cv_job_spec_parse(text, strlen(text), spec, err);
  free(text);
  return rc;
}

static int copy_file(const char *from, const char *to, cv_error *err) {
  FILE *in = fopen(from, "rb");
  char tmp[4200];
  snprintf(tmp, sizeof tmp, "%s.tmp.%ld", to, (long)getpid());
  FILE *out = in ? fopen(tmp, "wb") : NULL;
  int rc = CV_OK;
  if (!in || !out) rc = cv_error_set(err, CV_EIO, in ? to : from, 0, "%s", strerror(errno));
  char buf[65536];
  size_t n;
  while (!rc && (n = fread(buf, 1, sizeof buf, in)) > 0)
    if (fwrite(buf, 1, n, out) != n) rc = cv_error_set(err, CV_EIO, to, 0, "cannot write");
  if (in) fclose(in);
  if (out && fclose(out) != 0 && !rc) rc = cv_error_set(err, CV_EIO, to, 0, "cannot write");
  if (!rc && rename(tmp, to) != 0) rc = cv_error_set(err, CV_EIO, to, 0, "%s", strerror(errno));
  if (rc) remove(tmp);
  return rc;
}

static void on_worker_event(void *user, const cv_worker_info *info, int connected) {
  cv_jobs_worker_event(user, info, connected);
}

/* Parses the command line over the config; returns 0, or an exit code. */
static int parse_args(int argc, char **argv, cv_daemon_config *cfg, run_job *run, int *http_set) {
  static const struct option opts[] = {
      {"state", required_argument, 0, O_STATE},
      {"workers-listen", required_argument, 0, O_LISTEN},
      {"secret-file", required_argument, 0, O_SECRET},
      {"token-file", required_argument, 0, O_TOKEN},
      {"heartbeat-ms", required_argument, 0, O_HEARTBEAT},
      {"lease-ms", required_argument, 0, O_LEASE},
      {"run-job", required_argument, 0, O_RUN},
      {"spp", required_argument, 0, O_SPP},
      {"goal", required_argument, 0, O_GOAL},
      {"max-seconds", required_argument, 0, O_MAX_SECONDS},
      {"width", required_argument, 0, O_WIDTH},
      {"height", required_argument, 0, O_HEIGHT},
      {"seed", required_argument, 0, O_SEED},
      {"max-depth", required_argument, 0, O_DEPTH},
      {"tile", required_argument, 0, O_TILE},
      {"unit-spp", required_argument, 0, O_UNIT},
      {"pass-spp", required_argument, 0, O_PASS},
      {"http", required_argument, 0, O_HTTP},
      {"config", required_argument, 0, O_CONFIG},
      {"max-workers", required_argument, 0, O_MAX_WORKERS},
      {"max-upload-bytes", required_argument, 0, O_MAX_UPLOAD},
      {"denoiser", required_argument, 0, O_DENOISER},
      {"analysis-threads", required_argument, 0, O_ANALYSIS_THREADS},
      {"max-http-connections", required_argument, 0, O_MAX_HTTP},
      {"max-http-connections-per-ip", required_argument, 0, O_MAX_HTTP_PER_IP},
      {"http-header-timeout-ms", required_argument, 0, O_HEADER_TIMEOUT},
      {"max-job-pixels", required_argument, 0, O_MAX_PIXELS},
      {"max-queued-jobs", required_argument, 0, O_MAX_QUEUED},
      {"help", no_argument, 0, 'h'},
      {0, 0, 0, 0},
  };
  /* The config file first, wherever --config stands: flags override it. */
  for (int i = 1; i < argc; i++) {
    const char *path = NULL;
    if (strcmp(argv[i], "--config") == 0 && i + 1 < argc) path = argv[i + 1];
    if (strncmp(argv[i], "--config=", 9) == 0) path = argv[i] + 9;
    if (!path) continue;
    cv_error err = {0};
    char buf[CV_ERROR_MESSAGE_MAX + 300];
    if (cv_daemon_config_load(path, cfg, &err)) {
      fprintf(stderr, "converged: --config: %s\n", cv_error_format(&err, buf, sizeof buf));
      return 2;
    }
  }
  int ch;
  long long v = 0;
  while ((ch = getopt_long(argc, argv, "o:h", opts, NULL)) != -1) {
    static const struct {
      int id;
      const char *flag;
      long long lo, hi;
    } ranges[] = {
        {O_HEARTBEAT, "--heartbeat-ms", 10, 600000},
        {O_LEASE, "--lease-ms", 20, 86400000},
        {O_SPP, "--spp", 1, 1 << 24},
        {O_WIDTH, "--width", 1, 16384},
        {O_HEIGHT, "--height", 1, 16384},
        {O_SEED, "--seed", 0, 0x7FFFFFFF},
        {O_DEPTH, "--max-depth", 1, 1024},
        {O_TILE, "--tile", 8, 256},
        {O_UNIT, "--unit-spp", 1, 4096},
        {O_PASS, "--pass-spp", 1, 1 << 24},
        {O_MAX_WORKERS, "--max-workers", 1, 65536},
        {O_MAX_UPLOAD, "--max-upload-bytes", 1024, 1ll << 31},
        {O_ANALYSIS_THREADS, "--analysis-threads", 0, 1024},
        {O_MAX_HTTP, "--max-http-connections", 1, 65536},
        {O_MAX_HTTP_PER_IP, "--max-http-connections-per-ip", 1, 65536},
        {O_HEADER_TIMEOUT, "--http-header-timeout-ms", 100, 600000},
        {O_MAX_PIXELS, "--max-job-pixels", 1, 16384ll * 16384},
        {O_MAX_QUEUED, "--max-queued-jobs", 1, 65536},
    };
    for (size_t i = 0; i < sizeof ranges / sizeof ranges[0]; i++)
      if (ranges[i].id == ch &&
          (v = number(ranges[i].flag, optarg, ranges[i].lo, ranges[i].hi)) < 0)
        return 2;
    int bad = 0;
    switch (ch) {
      case O_STATE:
        bad = copy_string(cfg->state, sizeof cfg->state, "--state", optarg);
        break;
      case O_LISTEN:
        bad = copy_string(cfg->workers_listen, sizeof cfg->workers_listen, "--workers-listen",
                          optarg);
        break;
      case O_HTTP:
        bad = copy_string(cfg->http, sizeof cfg->http, "--http", optarg);
        *http_set = 1;
        break;
      case O_SECRET:
        bad = copy_string(cfg->secret_file, sizeof cfg->secret_file, "--secret-file", optarg);
        break;
      case O_TOKEN:
        bad = copy_string(cfg->token_file, sizeof cfg->token_file, "--token-file", optarg);
        break;
      case O_DENOISER:
        bad = copy_string(cfg->denoiser, sizeof cfg->denoiser, "--denoiser", optarg);
        break;
      case O_CONFIG:
        break; /* read above */
      case O_HEARTBEAT:
        cfg->heartbeat_ms = (uint32_t)v;
        break;
      case O_LEASE:
        cfg->lease_ms = (uint32_t)v;
        break;
      case O_MAX_WORKERS:
        cfg->max_workers = (uint32_t)v;
        break;
      case O_MAX_UPLOAD:
        cfg->max_upload_bytes = (uint64_t)v;
        break;
      case O_ANALYSIS_THREADS:
        cfg->analysis_threads = (int)v;
        break;
      case O_MAX_HTTP:
        cfg->max_http_connections = (uint32_t)v;
        break;
      case O_MAX_HTTP_PER_IP:
        cfg->max_http_connections_per_ip = (uint32_t)v;
        break;
      case O_HEADER_TIMEOUT:
        cfg->http_header_timeout_ms = (uint32_t)v;
        break;
      case O_MAX_PIXELS:
        cfg->max_job_pixels = (uint64_t)v;
        break;
      case O_MAX_QUEUED:
        cfg->max_queued_jobs = (uint32_t)v;
        break;
      case O_RUN:
        run->scene = optarg;
        break;
      case 'o':
        run->out = optarg;
        break;
      case O_GOAL:
        run->goal = optarg;
        break;
      case O_MAX_SECONDS: {
        char *end;
        run->max_seconds = strtod(optarg, &end);
        if (*end || !(run->max_seconds > 0.0)) {
          fprintf(stderr, "converged: --max-seconds %s: expected a positive number\n", optarg);
          return 2;
        }
        break;
      }
      case O_SPP:
        run->spp = v;
        break;
      case O_WIDTH:
        run->width = v;
        break;
      case O_HEIGHT:
        run->height = v;
        break;
      case O_SEED:
        run->seed = v;
        break;
      case O_DEPTH:
        run->depth = v;
        break;
      case O_TILE:
        run->tile = v;
        break;
      case O_UNIT:
        run->unit = v;
        break;
      case O_PASS:
        run->pass = v;
        break;
      case 'h':
        usage(stdout);
        return -1;
      default:
        usage(stderr);
        return 2;
    }
    if (bad) return 2;
  }
  if (optind < argc) {
    fprintf(stderr, "converged: unexpected argument '%s'\n", argv[optind]);
    return 2;
  }
  if (run->scene && ((!run->spp && !run->goal) || !run->out)) {
    fprintf(stderr, "converged: --run-job needs --spp N or --goal GOAL, and -o OUT.exr\n");
    return 2;
  }
  return 0;
}

/* A round of the loop that kept workers and HTTP clients waiting this long
 * is logged with where the time went: the loop is the daemon's one thread
 * for both, so a stall anywhere shows up as latency everywhere. */
#define SLOW_ROUND_S 0.1

/* How long a stopping daemon waits for its workers to take BYE and close. */
#define BYE_SECONDS 1.5

static void report_slow_round(double workers_s, double http_s, double jobs_s) {
  if (workers_s + http_s + jobs_s < SLOW_ROUND_S) return;
  cv__daemon_log("slow loop round: %.0f ms (workers %.0f, HTTP %.0f, jobs %.0f)",
                 1e3 * (workers_s + http_s + jobs_s), 1e3 * workers_s, 1e3 * http_s, 1e3 * jobs_s);
}

static int make_dir(const char *path) { return mkdir(path, 0700) == 0 || errno == EEXIST ? 0 : -1; }

/* Every connection the limits allow must get a descriptor, or a flood of
 * them would leave none for the store, checkpoints and results (a job
 * failing to write its result) or for the workers. The soft limit is
 * raised to what the limits need (its default of 1024 is for select(),
 * which the daemon does not use); a hard limit below it is a setting the
 * daemon cannot keep, so it refuses to start, saying which. */
static int fit_fd_limit(const cv_daemon_config *cfg, cv_error *err) {
  uint64_t need = cv_daemon_config_fds_needed(cfg);
  struct rlimit rl;
  if (getrlimit(RLIMIT_NOFILE, &rl) != 0)
    return cv_error_set(err, CV_EINTERNAL, NULL, 0, "getrlimit: %s", strerror(errno));
  if (rl.rlim_cur == RLIM_INFINITY || rl.rlim_cur >= need) return CV_OK;
  if (rl.rlim_max != RLIM_INFINITY && rl.rlim_max < need)
    return cv_error_set(
        err, CV_EINVAL, NULL, 0,
        "the connection limits need %llu file descriptors (2 x max_http_connections %u + "
        "max_workers %u + %d), but this process may open at most %llu (RLIMIT_NOFILE): lower "
        "max_http_connections or max_workers, or raise the limit (ulimit -Hn, LimitNOFILE=)",
        (unsigned long long)need, cfg->http[0] ? cfg->max_http_connections : 0, cfg->max_workers,
        CV_CONFIG_SPARE_FDS, (unsigned long long)rl.rlim_max);
  rl.rlim_cur = (rlim_t)need;
  if (setrlimit(RLIMIT_NOFILE, &rl) != 0)
    return cv_error_set(err, CV_EINTERNAL, NULL, 0, "cannot raise RLIMIT_NOFILE to %llu: %s",
                        (unsigned long long)need, strerror(errno));
  return CV_OK;
}

int main(int argc, char **argv) {
  cv_daemon_config cfg;
  cv_daemon_config_default(&cfg);
  run_job run = {.spp = 0,
                 .width = -1,
                 .height = -1,
                 .seed = -1,
                 .depth = -1,
                 .tile = -1,
                 .unit = -1,
                 .pass = -1};
  int http_set = 0;
  int status = parse_args(argc, argv, &cfg, &run, &http_set);
  if (status) return status < 0 ? 0 : status;
  if (!run.spp) run.spp = -1;
  /* A batch job serves no HTTP unless asked: its tests run side by side. */
  if (run.scene && !http_set) cfg.http[0] = '\0';
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  if (cv_daemon_config_check(&cfg, &err) || fit_fd_limit(&cfg, &err)) {
    fprintf(stderr, "converged: %s\n", cv_error_format(&err, buf, sizeof buf));
    return 2;
  }
  cv_job_spec run_spec;
  if (run.scene && run_job_spec(&run, &run_spec, &err)) {
    fprintf(stderr, "converged: --run-job: %s\n", cv_error_format(&err, buf, sizeof buf));
    return 2;
  }
  if (make_dir(cfg.state)) {
    fprintf(stderr, "converged: cannot create the state folder %s: %s\n", cfg.state,
            strerror(errno));
    return 1;
  }
  int state_lock;
  if (cv_state_lock(cfg.state, &state_lock, &err)) {
    fprintf(stderr, "converged: %s\n", cv_error_format(&err, buf, sizeof buf));
    return 1;
  }
  char secret_path[4200], token_path[4200], db_path[4200];
  snprintf(secret_path, sizeof secret_path, "%s", cfg.secret_file);
  if (!cfg.secret_file[0]) snprintf(secret_path, sizeof secret_path, "%s/worker-secret", cfg.state);
  snprintf(token_path, sizeof token_path, "%s", cfg.token_file);
  if (!cfg.token_file[0]) snprintf(token_path, sizeof token_path, "%s/token", cfg.state);
  snprintf(db_path, sizeof db_path, "%s/converge.db", cfg.state);

  cv_auth_key secret, token;
  int created = 0;
  cv_farm *farm = NULL;
  cv_store *store = NULL;
  cv_jobs *jobs = NULL;
  cv_worker_server *server = NULL;
  cv_http_api *api = NULL;
  uint64_t job = 0;
  status = 1;
  memset(&secret, 0, sizeof secret);
  memset(&token, 0, sizeof token);
  if (cv_auth_init(&err)) goto fail;
  if ((cfg.secret_file[0] ? cv_auth_key_load(secret_path, &secret, &err)
                          : cv_auth_key_ensure(secret_path, &secret, &created, &err)))
    goto fail;
  if (created) fprintf(stderr, "converged: created the worker secret %s\n", secret_path);
  if ((cfg.token_file[0] ? cv_auth_key_load(token_path, &token, &err)
                         : cv_auth_key_ensure(token_path, &token, &created, &err)))
    goto fail;
  if (created) fprintf(stderr, "converged: created the API token %s\n", token_path);
  if (cv_store_open(db_path, &store, &err) || cv_farm_new(cfg.lease_ms, &farm, &err)) goto fail;
  cv_jobs_config jcfg = {
      .state_dir = cfg.state,
      .farm = farm,
      .store = store,
      .denoiser = cfg.denoiser[0] ? cfg.denoiser : NULL,
      .analysis_threads = cfg.analysis_threads,
      .max_job_pixels = cfg.max_job_pixels,
  };
  if (cv_jobs_new(&jcfg, &jobs, &err)) goto fail;
  size_t resumed = 0;
  if (cv_jobs_resume(jobs, &resumed, &err)) goto fail;
  if (resumed) fprintf(stderr, "converged: resumed %zu unfinished job(s)\n", resumed);
  if (run.scene) {
    job = cv_jobs_find_unfinished(jobs, &run_spec);
    if (job)
      fprintf(stderr, "converged: --run-job is job %llu, resumed\n", (unsigned long long)job);
    else if (cv_jobs_submit(jobs, &run_spec, &job, &err))
      goto fail;
  }
  cv_worker_server_config wcfg = {cfg.workers_listen, &secret, cfg.heartbeat_ms, cfg.lease_ms,
                                  cfg.max_workers};
  if (cv_worker_server_new(&wcfg, farm, &server, &err)) goto fail;
  cv_worker_server_on_worker(server, on_worker_event, jobs);
  fprintf(stderr, "converged: listening for workers on %s (port %u)\n", cfg.workers_listen,
          cv_worker_server_port(server));
  if (cfg.http[0]) {
    cv_http_api_config hcfg = {
        .listen = cfg.http,
        .jobs = jobs,
        .farm = farm,
        .workers = server,
        .store = store,
        .token = &token,
        .state_dir = cfg.state,
        .max_upload_bytes = cfg.max_upload_bytes,
        .max_connections = cfg.max_http_connections,
        .max_connections_per_ip = cfg.max_http_connections_per_ip,
        .header_timeout_ms = cfg.http_header_timeout_ms,
        .max_queued_jobs = cfg.max_queued_jobs,
    };
    if (cv_http_api_new(&hcfg, &api, &err)) goto fail;
    fprintf(stderr, "converged: serving HTTP on %s (http port %u)\n", cfg.http,
            cv_http_api_port(api));
    cv_worker_server_watch_fd(server, cv_http_api_wake_fd(api));
  }
  signal(SIGINT, on_signal);
  signal(SIGTERM, on_signal);
  signal(SIGPIPE, SIG_IGN);
  double t0 = cv__monotonic_seconds();
  while (!stop_requested) {
    /* With HTTP, short rounds: a request waits at most one of them. */
    if (cv_worker_server_poll(server, api ? 10 : 20)) {
      cv_error_set(&err, CV_EIO, NULL, 0, "poll failed: %s", strerror(errno));
      goto fail;
    }
    double polled = cv__monotonic_seconds();
    cv_http_api_run(api);
    double served = cv__monotonic_seconds();
    cv_jobs_poll(jobs, (uint64_t)(served * 1000.0));
    report_slow_round(cv_worker_server_round_seconds(server), served - polled,
                      cv__monotonic_seconds() - served);
    if (job && !cv_jobs_active(jobs, job)) break;
  }
  if (job && !cv_jobs_active(jobs, job)) {
    char why[300];
    json_t *j = cv_jobs_json(jobs, job, 0);
    const char *state = json_string_value(json_object_get(j, "state"));
    const char *path = cv_jobs_output(jobs, job, "exr", why, sizeof why);
    if (path && copy_file(path, run.out, &err) == CV_OK) {
      fprintf(stderr,
              "converged: job %llu done: %lld spp, %s, %lld units merged, %lld "
              "duplicates dropped, %lld reassigned, %.2f s; wrote %s\n",
              (unsigned long long)job,
              (long long)json_integer_value(json_object_get(j, "spp_done")),
              json_string_value(json_object_get(j, "stop_reason")),
              (long long)json_integer_value(json_object_get(j, "units_merged")),
              (long long)json_integer_value(json_object_get(j, "duplicates")),
              (long long)json_integer_value(json_object_get(j, "reassigned")),
              cv__monotonic_seconds() - t0, run.out);
      status = 0;
    } else {
      const char *e = json_string_value(json_object_get(j, "error"));
      fprintf(stderr, "converged: job %llu %s%s%s\n", (unsigned long long)job, state ? state : "?",
              e ? ": " : "", e ? e : "");
      /* Done, but its result could not be copied out. */
      if (path) fprintf(stderr, "converged: %s\n", cv_error_format(&err, buf, sizeof buf));
      status = state && strcmp(state, "cancelled") == 0 ? 0 : 1;
    }
    json_decref(j);
  } else {
    status = job ? 1 : 0; /* stopped by a signal */
  }
  /* Let the BYE frames go out and the workers close first (the worker
   * server lingers for them): by the clock, not a count of rounds, since a
   * worker still sending results wakes every round at once. */
  cv_worker_server_say_bye(server);
  double bye_until = cv__monotonic_seconds() + BYE_SECONDS;
  while (cv_worker_server_connections(server) && cv__monotonic_seconds() < bye_until)
    (void)cv_worker_server_poll(server, 20);
  goto done;
fail:
  fprintf(stderr, "converged: %s\n", cv_error_format(&err, buf, sizeof buf));
done:
  cv_http_api_free(api);
  cv_worker_server_free(server);
  cv_jobs_free(jobs);
  cv_farm_free(farm);
  cv_store_close(store);
  cv_auth_key_wipe(&secret);
  cv_auth_key_wipe(&token);
  close(state_lock); /* last: everything under the state folder is written */
  return status;
}
