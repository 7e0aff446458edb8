/* converged.c: the coordinator daemon's command line. This stage serves
 * worker connections (cv_worker_server.h) for jobs of the farm (cv_farm.h);
 * the HTTP API, sqlite and the goal-driven pass loop come next. Until then
 * `--run-job` gives the daemon one job from the command line, runs it on
 * whatever workers connect, writes the merged frame as an EXR and exits:
 * what the farm tests drive.
 *
 *   converged --state DIR [--workers-listen HOST:PORT] [--http HOST:PORT] [--secret-file F]
 *             [--token-file F] [--heartbeat-ms N] [--lease-ms N]
 *             [--run-job SCENE --spp N -o OUT.exr [--width W] [--height H]
 *              [--seed S] [--max-depth D] [--tile T] [--unit-spp U]
 *              [--pass-spp P]] */
#include "cv_auth.h"
#include "cv_farm.h"
#include "cv_http_api.h"
#include "cv_image.h"
#include "cv_merge.h"
#include "cv_worker_server.h"

#include <errno.h>
#include <sodium.h>
#include <getopt.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "monotonic.h"

static volatile sig_atomic_t stop_requested;
static void on_signal(int sig) {
  (void)sig;
  stop_requested = 1;
}

static void usage(FILE *to) {
  fprintf(to,
          "usage: converged --state DIR [--workers-listen HOST:PORT] [--http HOST:PORT]\n"
          "                 [--secret-file FILE]\n"
          "                 [--token-file FILE] [--heartbeat-ms N] [--lease-ms N]\n"
          "                 [--run-job SCENE --spp N -o OUT.exr [--width W] [--height H]\n"
          "                  [--seed S] [--max-depth D] [--tile T] [--unit-spp U] "
          "[--pass-spp P]]\n");
}

static int die(const char *fmt, const char *arg) {
  fprintf(stderr, "converged: ");
  fprintf(stderr, fmt, arg);
  fputc('\n', stderr);
  return 1;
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

static int make_dir(const char *path) { return mkdir(path, 0700) == 0 || errno == EEXIST ? 0 : -1; }

/* Registers the job's scene: a file as itself, else a built-in name. */
static int register_scene(cv_farm *farm, const char *state, const char *scene,
                          unsigned char hash[CV_WIRE_HASH_BYTES], cv_error *err) {
  struct stat st;
  if (stat(scene, &st) == 0) {
    const char *base = strrchr(scene, '/');
    return cv_farm_add_scene(farm, scene, base ? base + 1 : scene, hash, err);
  }
  if (strchr(scene, '/') || strchr(scene, '.'))
    return cv_error_set(err, CV_ENOTFOUND, scene, 0, "no such scene file");
  char dir[4096];
  if (snprintf(dir, sizeof dir, "%s/scenes", state) >= (int)sizeof dir)
    return cv_error_set(err, CV_EINVAL, state, 0, "state folder path too long");
  if (make_dir(dir)) return cv_error_set(err, CV_EIO, dir, 0, "cannot create: %s", strerror(errno));
  return cv_farm_add_builtin_scene(farm, dir, scene, hash, err);
}

/* Where a --run-job job keeps its checkpoint: named by a hash of the scene
 * and every setting, so a restart with the same command resumes it and a
 * different job never reads it. */
static void checkpoint_path(const char *state, const cv_farm_job_spec *spec, char *out,
                            size_t size) {
  char text[512];
  int n = snprintf(text, sizeof text,
                   "%ux%u seed %llu depth %u rr %u strategy %u spp %u pass %u "
                   "tile %u unit %u",
                   spec->width, spec->height, (unsigned long long)spec->seed, spec->max_depth,
                   spec->rr_start_depth, spec->strategy, spec->spp, spec->pass_spp, spec->tile,
                   spec->unit_spp);
  unsigned char h[crypto_hash_sha256_BYTES];
  crypto_hash_sha256_state st;
  crypto_hash_sha256_init(&st);
  crypto_hash_sha256_update(&st, spec->scene_hash, CV_WIRE_HASH_BYTES);
  crypto_hash_sha256_update(&st, (const unsigned char *)text, (unsigned long long)n);
  crypto_hash_sha256_final(&st, h);
  char hex[17];
  for (int i = 0; i < 8; i++) snprintf(hex + 2 * i, 3, "%02x", h[i]);
  snprintf(out, size, "%s/jobs/%s.ckpt", state, hex);
}

typedef struct checkpointer {
  char path[4400];
} checkpointer;

/* After every pass: the frame to disk, atomically, before the next pass. */
static void on_pass(void *user, uint64_t job_id, uint32_t pass, uint32_t spp, const cv_merge *m) {
  const checkpointer *c = user;
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  if (cv_merge_checkpoint_write(m, c->path, &err))
    fprintf(stderr, "converged: job %llu pass %u: checkpoint failed: %s\n",
            (unsigned long long)job_id, pass, cv_error_format(&err, buf, sizeof buf));
  else
    fprintf(stderr, "converged: job %llu pass %u (%u spp) checkpointed\n",
            (unsigned long long)job_id, pass, spp);
}

int main(int argc, char **argv) {
  const char *state = NULL, *listen_addr = "127.0.0.1:8471", *secret_file = NULL;
  const char *token_file = NULL, *run_scene = NULL, *out_path = NULL, *http_addr = NULL;
  long long heartbeat = 1000, lease = 10000;
  cv_farm_job_spec spec;
  cv_farm_job_spec_default(&spec);
  enum {
    O_STATE = 256,
    O_LISTEN,
    O_SECRET,
    O_TOKEN,
    O_HEARTBEAT,
    O_LEASE,
    O_RUN,
    O_SPP,
    O_WIDTH,
    O_HEIGHT,
    O_SEED,
    O_DEPTH,
    O_TILE,
    O_UNIT,
    O_PASS,
    O_HTTP,
    O_CONFIG
  };
  static const struct option opts[] = {
      {"state", required_argument, 0, O_STATE},
      {"workers-listen", required_argument, 0, O_LISTEN},
      {"secret-file", required_argument, 0, O_SECRET},
      {"token-file", required_argument, 0, O_TOKEN},
      {"heartbeat-ms", required_argument, 0, O_HEARTBEAT},
      {"lease-ms", required_argument, 0, O_LEASE},
      {"run-job", required_argument, 0, O_RUN},
      {"spp", required_argument, 0, O_SPP},
      {"width", required_argument, 0, O_WIDTH},
      {"height", required_argument, 0, O_HEIGHT},
      {"seed", required_argument, 0, O_SEED},
      {"max-depth", required_argument, 0, O_DEPTH},
      {"tile", required_argument, 0, O_TILE},
      {"unit-spp", required_argument, 0, O_UNIT},
      {"pass-spp", required_argument, 0, O_PASS},
      {"http", required_argument, 0, O_HTTP},
      {"config", required_argument, 0, O_CONFIG},
      {"help", no_argument, 0, 'h'},
      {0, 0, 0, 0},
  };
  int ch;
  long long v = 0;
  while ((ch = getopt_long(argc, argv, "o:h", opts, NULL)) != -1) {
    switch (ch) {
      case O_STATE:
        state = optarg;
        break;
      case O_LISTEN:
        listen_addr = optarg;
        break;
      case O_SECRET:
        secret_file = optarg;
        break;
      case O_TOKEN:
        token_file = optarg;
        break;
      case O_RUN:
        run_scene = optarg;
        break;
      case 'o':
        out_path = optarg;
        break;
      case O_HTTP:
        http_addr = optarg;
        break;
      case O_CONFIG:
        fprintf(stderr, "converged: --config: the config file is not built yet\n");
        return 2;
      case 'h':
        usage(stdout);
        return 0;
      case '?':
        usage(stderr);
        return 2;
      default: {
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
        };
        for (size_t i = 0; i < sizeof ranges / sizeof ranges[0]; i++)
          if (ranges[i].id == ch &&
              (v = number(ranges[i].flag, optarg, ranges[i].lo, ranges[i].hi)) < 0)
            return 2;
        switch (ch) {
          case O_HEARTBEAT:
            heartbeat = v;
            break;
          case O_LEASE:
            lease = v;
            break;
          case O_SPP:
            spec.spp = (uint32_t)v;
            break;
          case O_WIDTH:
            spec.width = (uint32_t)v;
            break;
          case O_HEIGHT:
            spec.height = (uint32_t)v;
            break;
          case O_SEED:
            spec.seed = (uint64_t)v;
            break;
          case O_DEPTH:
            spec.max_depth = (uint16_t)v;
            break;
          case O_TILE:
            spec.tile = (uint32_t)v;
            break;
          case O_UNIT:
            spec.unit_spp = (uint32_t)v;
            break;
          case O_PASS:
            spec.pass_spp = (uint32_t)v;
            break;
          default:
            usage(stderr);
            return 2;
        }
      }
    }
  }
  if (optind < argc) return die("unexpected argument '%s'", argv[optind]) + 1;
  if (!state) return die("%s", "--state DIR is required") + 1;
  if (run_scene && (!spec.spp || !out_path))
    return die("%s", "--run-job needs --spp N and -o OUT.exr") + 1;
  if (lease <= heartbeat) return die("%s", "--lease-ms must be longer than --heartbeat-ms") + 1;

  if (make_dir(state)) return die("cannot create the state folder %s", state);
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300], secret_path[4200], token_path[4200];
  if (strlen(state) > 4000) return die("%s", "--state: path too long");
  if (cv_auth_init(&err)) return die("%s", cv_error_format(&err, buf, sizeof buf));
  snprintf(secret_path, sizeof secret_path, "%s", secret_file ? secret_file : "");
  if (!secret_file) snprintf(secret_path, sizeof secret_path, "%s/worker-secret", state);
  snprintf(token_path, sizeof token_path, "%s", token_file ? token_file : "");
  if (!token_file) snprintf(token_path, sizeof token_path, "%s/token", state);
  cv_auth_key secret, token;
  int created = 0;
  if ((secret_file ? cv_auth_key_load(secret_path, &secret, &err)
                   : cv_auth_key_ensure(secret_path, &secret, &created, &err)))
    return die("%s", cv_error_format(&err, buf, sizeof buf));
  if (created) fprintf(stderr, "converged: created the worker secret %s\n", secret_path);
  if ((token_file ? cv_auth_key_load(token_path, &token, &err)
                  : cv_auth_key_ensure(token_path, &token, &created, &err)))
    return die("%s", cv_error_format(&err, buf, sizeof buf));

  cv_farm *farm = NULL;
  cv_worker_server *server = NULL;
  cv_http_api *api = NULL;
  uint64_t job = 0;
  int status = 1;
  if (cv_farm_new((uint32_t)lease, &farm, &err)) goto fail;
  static checkpointer ckpt;
  if (run_scene) {
    if (register_scene(farm, state, run_scene, spec.scene_hash, &err)) goto fail;
    char jobs[4200];
    snprintf(jobs, sizeof jobs, "%s/jobs", state);
    if (make_dir(jobs)) {
      cv_error_set(&err, CV_EIO, jobs, 0, "cannot create: %s", strerror(errno));
      goto fail;
    }
    checkpoint_path(state, &spec, ckpt.path, sizeof ckpt.path);
    cv_merge *resumed = NULL;
    cv_error cerr = {0};
    int rc = cv_merge_checkpoint_read(ckpt.path, &resumed, &cerr);
    if (rc == CV_OK) {
      fprintf(stderr, "converged: resuming the job from its checkpoint at %u spp\n",
              cv_merge_frame_samples(resumed));
      if (cv_farm_resume_job(farm, &spec, resumed, &job, &err)) goto fail;
    } else {
      if (rc != CV_ENOTFOUND)
        fprintf(stderr, "converged: ignoring the checkpoint: %s\n",
                cv_error_format(&cerr, buf, sizeof buf));
      if (cv_farm_add_job(farm, &spec, &job, &err)) goto fail;
    }
    cv_farm_on_pass(farm, on_pass, &ckpt);
  }
  cv_worker_server_config cfg = {listen_addr, &secret, (uint32_t)heartbeat, (uint32_t)lease, 1024};
  if (cv_worker_server_new(&cfg, farm, &server, &err)) goto fail;
  fprintf(stderr, "converged: listening for workers on %s (port %u)\n", listen_addr,
          cv_worker_server_port(server));
  if (http_addr) {
    if (cv_http_api_new(http_addr, farm, server, &token, state, &api, &err)) goto fail;
    fprintf(stderr, "converged: serving HTTP on %s (http port %u)\n", http_addr,
            cv_http_api_port(api));
  }
  signal(SIGINT, on_signal);
  signal(SIGTERM, on_signal);
  signal(SIGPIPE, SIG_IGN);
  double t0 = cv__monotonic_seconds();
  cv_farm_job_status js = {0};
  while (!stop_requested) {
    /* With HTTP, short rounds: a request waits at most one of them. */
    if (cv_worker_server_poll(server, api ? 10 : 100)) {
      cv_error_set(&err, CV_EIO, NULL, 0, "poll failed: %s", strerror(errno));
      goto fail;
    }
    cv_http_api_run(api);
    if (job && cv_farm_job_status_get(farm, job, &js) == 0 && (js.done || js.cancelled)) break;
  }
  if (job && js.cancelled)
    fprintf(stderr, "converged: job %llu cancelled at %u spp\n", (unsigned long long)job,
            js.spp_merged);
  if (job && js.done) {
    cv_image img;
    if (cv_image_from_moments(&img, cv_farm_job_frame(farm, job), &err)) goto fail;
    int rc = cv_exr_write(out_path, &img, &err);
    cv_image_free(&img);
    if (rc) goto fail;
    fprintf(stderr,
            "converged: job %llu done: %u spp in %u pass(es), %llu units merged, %llu "
            "duplicates dropped, %llu reassigned, %.2f s; wrote %s\n",
            (unsigned long long)job, js.spp_merged, js.pass, (unsigned long long)js.units_merged,
            (unsigned long long)js.duplicates, (unsigned long long)js.reassigned,
            cv__monotonic_seconds() - t0, out_path);
  }
  /* Let the BYE frames go out. */
  cv_worker_server_say_bye(server);
  for (int i = 0; i < 50 && cv_worker_server_connections(server); i++)
    (void)cv_worker_server_poll(server, 20);
  status = job && !js.done && !js.cancelled ? 1 : 0;
  goto done;
fail:
  fprintf(stderr, "converged: %s\n", cv_error_format(&err, buf, sizeof buf));
done:
  cv_http_api_free(api);
  cv_worker_server_free(server);
  cv_farm_free(farm);
  cv_auth_key_wipe(&secret);
  cv_auth_key_wipe(&token);
  return status;
}
