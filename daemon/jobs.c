/* jobs.c: the daemon's jobs, their pass loops and the analysis thread
 * (cv_jobs.h).
 *
 * Threads: everything here runs on the daemon's loop thread except
 * analyse(), which the analysis thread runs on one job at a time. While a
 * job is ANALYSING, its pass loop and its farm frame belong to that thread
 * (the farm has no units of the job out, so nothing merges into the frame);
 * the loop thread reads only the job's own copies (history, state) until
 * cv_jobs_poll takes the job back. */
#include "jobs_internal.h"

#include "cv_array.h"
#include "cv_files.h"
#include "daemon_log.h"
#include "cv_merge.h"
#include "cv_outputs.h"
#include "cv_pass_loop.h"
#include "cv_report.h"
#include "cv_monotonic.h"

#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <pthread.h>
#include <sodium.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#define UNIT_FLUSH_MS 1000
#define UNIT_FLUSH_COUNT 4096

const char *const cv__job_state_names[] = {"queued", "running",   "analysing",
                                           "done",   "cancelled", "failed"};

int64_t cv__wall_ms(void) {
  struct timespec ts;
  clock_gettime(CLOCK_REALTIME, &ts);
  return (int64_t)ts.tv_sec * 1000 + ts.tv_nsec / 1000000;
}

job *cv__job_find(const cv_jobs *js, uint64_t id) {
  for (size_t i = 0; i < js->num_jobs; i++)
    if (js->jobs[i]->id == id) return js->jobs[i];
  return NULL;
}

int cv__job_finished(const job *j) {
  return j->state == JOB_DONE || j->state == JOB_CANCELLED || j->state == JOB_FAILED;
}

void cv__job_path(const job *j, const char *name, char *out, size_t size) {
  snprintf(out, size, "%s/%s", j->dir, name);
}

/* ---- the store ---- */

/* The job's row as it stands. */
static int store_job(cv_jobs *js, const job *j, cv_error *err) {
  cv_store_job row = {
      .id = j->id,
      .state = cv__job_state_names[j->state],
      .spp_done = j->spp_merged,
      .planned_end = j->planned_end,
      .stop_reason = j->stop != CV_STOP_RUNNING ? cv_stop_reason_name(j->stop) : NULL,
      .error = j->error[0] ? j->error : NULL,
      .created_ms = j->created_ms,
      .finished_ms = j->finished_ms,
  };
  return cv_store_job_update(js->cfg.store, &row, err);
}

void cv__job_store_logged(cv_jobs *js, const job *j) {
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  if (store_job(js, j, &err))
    cv__daemon_log("job %" PRIu64 ": cannot update the store: %s", j->id,
                   cv_error_format(&err, buf, sizeof buf));
}

static void flush_units(cv_jobs *js, uint64_t now_ms) {
  js->last_flush_ms = now_ms;
  if (!js->num_units) return;
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  if (cv_store_units_put(js->cfg.store, js->units, js->num_units, &err))
    cv__daemon_log("cannot record %zu units in the store: %s", js->num_units,
                   cv_error_format(&err, buf, sizeof buf));
  else
    js->units_recorded += js->num_units;
  js->num_units = 0;
}

/* A job that has ended keeps its row, history and files, not its frames:
 * the farm's merged frame and the pass loop's film and analysis go (230 MB
 * for a 512x512 job, bench-memory), or a daemon running job after job
 * would hold every one it ever rendered. Nothing reads them once the job is over
 * (results are files; late results are dropped before any merge). */
static void release_ended(cv_jobs *js, job *j) {
  (void)cv_farm_release_frame(js->cfg.farm, j->id);
  cv_pass_loop_release(j->loop);
  j->loop = NULL;
}

static void fail_job(cv_jobs *js, job *j, const char *why) {
  j->state = JOB_FAILED;
  j->finished_ms = cv__wall_ms();
  /* Cut to the field: the reason comes from further down (a worker, the
   * analysis) and may be longer. */
  size_t n = strnlen(why, sizeof j->error - 1);
  memcpy(j->error, why, n);
  j->error[n] = '\0';
  cv__daemon_log("job %" PRIu64 " failed: %s", j->id, why);
  cv__job_store_logged(js, j);
  release_ended(js, j);
}

/* The frame to disk, atomically (cv_merge_checkpoint_write). The store's
 * row may be ahead of it (a mid-pass checkpoint is written after the row,
 * on the analysis thread) or behind it (a crash between the two): resume
 * takes the samples from the checkpoint and only the decisions (planned
 * end, analysed passes) from the store, so either way it goes on from a
 * state the uninterrupted run passed through. */
static void write_checkpoint(const job *j, const cv_merge *m, uint32_t pass, uint32_t spp) {
  char path[4400];
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  cv__job_path(j, "frame.ckpt", path, sizeof path);
  if (cv_merge_checkpoint_write(m, path, &err))
    cv__daemon_log("job %" PRIu64 " pass %u: checkpoint failed (a restart redoes it): %s", j->id,
                   pass, cv_error_format(&err, buf, sizeof buf));
  else
    cv__daemon_log("job %" PRIu64 " pass %u (%u spp) checkpointed", j->id, pass, spp);
}

/* ---- the analysis thread ---- */

/* The EXR attributes of a job's result beside the estimate's. */
static int result_attributes(const job *j, const cv_pass_loop *loop, cv_image *attrs) {
  char value[32];
  int rc = cv_outputs_render_attributes(attrs, j->spec.scene, j->spec.farm.seed,
                                        j->spec.farm.max_depth, j->frame, loop);
  snprintf(value, sizeof value, "%" PRIu64, j->id);
  if (rc == CV_OK) rc = cv_image_set_attribute(attrs, "converge:job", value);
  return rc;
}

/* result.exr and report.json of the loop's last analysed pass, stop
 * reason and all. On the analysis thread, or on the loop thread for a job
 * cancelled mid-pass (the analysis thread has nothing of it then). */
static int write_result(const job *j, cv_error *err) {
  const cv_film *film = cv_pass_loop_film(j->loop);
  const cv_analysis *analysis = cv_pass_loop_analysis(j->loop);
  if (!film || !analysis)
    return cv_error_set(err, CV_ENOTFOUND, NULL, 0, "no pass of the job has been analysed");
  char path[4400];
  cv_image attrs;
  memset(&attrs, 0, sizeof attrs);
  int rc = CV_OK;
  if (result_attributes(j, j->loop, &attrs))
    rc = cv_error_set(err, CV_ELIMIT, NULL, 0, "too many or too long attributes");
  cv__job_path(j, "result.exr", path, sizeof path);
  if (!rc) rc = cv_outputs_write_exr(path, film, analysis, &attrs, err);
  cv_image_free(&attrs);
  json_t *report = rc ? NULL : cv_report_job(j->loop);
  if (report) {
    json_object_set_new(report, "scene", json_string(j->spec.scene));
    json_object_set_new(report, "job", json_integer((json_int_t)j->id));
    /* The frame's own count: it survives a restart, as the EXR's does. */
    json_object_set_new(report, "rejected_samples",
                        json_integer((json_int_t)cv_moments_rejected(j->frame)));
    cv__job_path(j, "report.json", path, sizeof path);
    rc = cv_outputs_write_report(path, report, err);
  }
  return rc;
}

/* Denoise, estimate, decide; the preview after every pass, the result and
 * report once the job stops (also when it was cancelled meanwhile: the
 * pass is whole). On the analysis thread. */
static void analyse(job *j) {
  cv_error err = {0};
  char path[4400];
  if (j->checkpoint) write_checkpoint(j, j->checkpoint, j->checkpoint_pass, j->planned_end);
  j->checkpoint = NULL;
  int rc = cv_pass_loop_finish(j->loop, j->frame, j->render_seconds, &err);
  const cv_film *film = cv_pass_loop_film(j->loop);
  const cv_analysis *analysis = cv_pass_loop_analysis(j->loop);
  if (!rc) {
    cv__job_path(j, "preview.png", path, sizeof path);
    rc = cv_outputs_write_preview(path, film, analysis, &err);
  }
  uint32_t begin = 0;
  j->more = rc ? 0 : cv_pass_loop_next(j->loop, &begin, &j->next_end);
  if (!rc && !j->more) rc = write_result(j, &err);
  j->analysis_rc = rc;
  if (rc) cv_error_format(&err, j->analysis_error, sizeof j->analysis_error);
}

/* Mid-pass checkpoints go first: they are older than any queued pass of
 * their job (a job has none out while its pass is analysed), and a restart
 * must never find an older checkpoint than the one written last. Called
 * and returning with js->mu held. */
static void write_pending_checkpoints(cv_jobs *js) {
  while (js->num_checkpoints) {
    job *j = js->checkpoints[0];
    memmove(js->checkpoints, js->checkpoints + 1, --js->num_checkpoints * sizeof *js->checkpoints);
    cv_merge *copy = j->pending_checkpoint;
    uint32_t pass = j->pending_pass, spp = j->pending_spp;
    j->pending_checkpoint = NULL;
    pthread_mutex_unlock(&js->mu);
    write_checkpoint(j, copy, pass, spp);
    cv_merge_free(copy);
    pthread_mutex_lock(&js->mu);
  }
}

static void *analysis_main(void *arg) {
  cv_jobs *js = arg;
  pthread_mutex_lock(&js->mu);
  for (;;) {
    while (!js->num_queue && !js->num_checkpoints && !js->quit)
      pthread_cond_wait(&js->wake, &js->mu);
    write_pending_checkpoints(js);
    if (!js->num_queue) {
      if (js->quit) break;
      continue;
    }
    job *j = js->queue[0];
    memmove(js->queue, js->queue + 1, --js->num_queue * sizeof *js->queue);
    pthread_mutex_unlock(&js->mu);
    analyse(j);
    pthread_mutex_lock(&js->mu);
    js->done[js->num_done++] = j;
  }
  pthread_mutex_unlock(&js->mu);
  return NULL;
}

/* Hands the job's whole pass to the analysis thread. The lists hold every
 * job at most once, so they never need more room than there are jobs. */
void cv__job_queue_analysis(cv_jobs *js, job *j, const cv_moments *frame) {
  j->state = JOB_ANALYSING;
  j->frame = frame;
  j->render_seconds = cv__monotonic_seconds() - j->pass_started;
  pthread_mutex_lock(&js->mu);
  js->queue[js->num_queue++] = j;
  pthread_cond_signal(&js->wake);
  pthread_mutex_unlock(&js->mu);
}

/* A mid-pass checkpoint: the farm merges on at once, so a snapshot (a
 * memory copy, on this thread) goes to the analysis thread, which writes
 * and syncs it (for a 2-megapixel frame, 350 MB: seconds this loop would
 * not serve workers or HTTP). Without memory for the copy it is written
 * here. */
static void queue_checkpoint(cv_jobs *js, job *j, const cv_merge *m, uint32_t pass, uint32_t spp) {
  cv_merge *copy = NULL;
  if (cv_merge_snapshot(m, &copy, NULL)) {
    write_checkpoint(j, m, pass, spp);
    return;
  }
  pthread_mutex_lock(&js->mu);
  cv_merge *older = j->pending_checkpoint;
  if (!older) js->checkpoints[js->num_checkpoints++] = j;
  j->pending_checkpoint = copy;
  j->pending_pass = pass;
  j->pending_spp = spp;
  pthread_cond_signal(&js->wake);
  pthread_mutex_unlock(&js->mu);
  cv_merge_free(older); /* superseded before it was written */
}

/* ---- the farm's callbacks ---- */

static void on_farm_pass(void *user, uint64_t job_id, uint32_t pass, uint32_t spp,
                         const cv_merge *m) {
  cv_jobs *js = user;
  job *j = cv__job_find(js, job_id);
  if (!j) return;
  j->spp_merged = spp;
  flush_units(js, (uint64_t)(cv__monotonic_seconds() * 1000.0));
  if (spp >= j->planned_end) {
    /* The pass is whole and the farm has none of the job's units out: the
     * frame holds still, so the analysis thread writes the checkpoint (a
     * 2-megapixel frame is 350 MB: over a second this loop would not serve
     * workers or HTTP). */
    j->checkpoint = m;
    j->checkpoint_pass = pass;
    cv__job_queue_analysis(js, j, cv_merge_frame(m));
  } else {
    queue_checkpoint(js, j, m, pass, spp);
  }
  cv__job_store_logged(js, j);
}

/* No connected worker can render the job (each failed
 * CV_FARM_WORKER_STRIKES of its units in a row: its scene does not load,
 * its camera is refused): the farm has stopped it; it ends failed with the
 * workers' reason. */
static void on_farm_job_failed(void *user, uint64_t job_id, const char *message) {
  cv_jobs *js = user;
  job *j = cv__job_find(js, job_id);
  if (!j || cv__job_finished(j)) return;
  cv_pass_loop_cancel(j->loop);
  char why[CV_ERROR_MESSAGE_MAX];
  snprintf(why, sizeof why, "the workers cannot render it: %s", message);
  fail_job(js, j, why);
}

static void on_farm_unit(void *user, const cv_unit *u, uint64_t worker_id) {
  cv_jobs *js = user;
  job *j = cv__job_find(js, u->job_id);
  if (j && j->state == JOB_QUEUED) j->state = JOB_RUNNING;
  int64_t row = 0;
  for (size_t i = 0; i < js->num_workers; i++)
    if (js->workers[i].session == worker_id) {
      row = js->workers[i].row;
      js->workers[i].units++;
    }
  if (cv_array_reserve((void **)&js->units, &js->cap_units, js->num_units + 1, sizeof *js->units))
    return; /* the unit is merged; only its record is lost */
  /* Recorded by where it lies in the job (first sample, tile), not by the
   * scheduler's id, which starts again at 1 in a restarted daemon: the same
   * unit rendered again after a restart is then the same row. */
  uint32_t tile = j ? j->spec.farm.tile : 1;
  uint32_t tiles_x = j ? (j->spec.farm.width + tile - 1) / tile : 1;
  js->units[js->num_units++] = (cv_store_unit){
      .unit_id = ((uint64_t)u->spp_begin << 32) | ((u->y0 / tile) * tiles_x + u->x0 / tile),
      .job_id = u->job_id,
      .worker = row,
      .x0 = u->x0,
      .y0 = u->y0,
      .w = u->tile_w,
      .h = u->tile_h,
      .spp_begin = u->spp_begin,
      .spp_end = u->spp_end,
      .done_ms = cv__wall_ms(),
  };
}

void cv_jobs_worker_event(cv_jobs *js, const cv_worker_info *w, int connected) {
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  if (connected) {
    if (cv_array_reserve((void **)&js->workers, &js->cap_workers, js->num_workers + 1,
                         sizeof *js->workers))
      return;
    int64_t row = 0;
    if (cv_store_worker_connected(js->cfg.store, w->name, w->peer, w->cores, cv__wall_ms(), &row,
                                  &err))
      cv__daemon_log("cannot record worker %s: %s", w->name,
                     cv_error_format(&err, buf, sizeof buf));
    js->workers[js->num_workers++] = (worker_row){w->worker_id, row, 0};
    return;
  }
  for (size_t i = 0; i < js->num_workers; i++) {
    if (js->workers[i].session != w->worker_id) continue;
    if (js->workers[i].row &&
        cv_store_worker_disconnected(js->cfg.store, js->workers[i].row, cv__wall_ms(),
                                     js->workers[i].units, &err))
      cv__daemon_log("cannot record worker %s leaving: %s", w->name,
                     cv_error_format(&err, buf, sizeof buf));
    js->workers[i] = js->workers[--js->num_workers];
    return;
  }
}

/* ---- life cycle ---- */

int cv_jobs_new(const cv_jobs_config *config, cv_jobs **out, cv_error *err) {
  if (!config || !config->farm || !config->store || !config->state_dir ||
      strlen(config->state_dir) >= sizeof((cv_jobs *)0)->state_dir)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "jobs: no farm, store or state folder");
  cv_jobs *js = calloc(1, sizeof *js);
  if (!js) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  js->cfg = *config;
  snprintf(js->state_dir, sizeof js->state_dir, "%s", config->state_dir);
  js->cfg.state_dir = js->state_dir;
  pthread_mutex_init(&js->mu, NULL);
  pthread_cond_init(&js->wake, NULL);
  if (pthread_create(&js->thread, NULL, analysis_main, js) != 0) {
    pthread_mutex_destroy(&js->mu);
    pthread_cond_destroy(&js->wake);
    free(js);
    return cv_error_set(err, CV_EINTERNAL, NULL, 0, "cannot start the analysis thread");
  }
  js->thread_started = 1;
  cv_farm_on_pass(config->farm, on_farm_pass, js);
  cv_farm_on_unit(config->farm, on_farm_unit, js);
  cv_farm_on_job_failed(config->farm, on_farm_job_failed, js);
  *out = js;
  return CV_OK;
}

void cv_jobs_free(cv_jobs *js) {
  if (!js) return;
  pthread_mutex_lock(&js->mu);
  js->quit = 1;
  js->num_queue = 0; /* queued analyses are redone after a restart; checkpoints are written */
  pthread_cond_signal(&js->wake);
  pthread_mutex_unlock(&js->mu);
  if (js->thread_started) pthread_join(js->thread, NULL);
  flush_units(js, 0);
  cv_farm_on_pass(js->cfg.farm, NULL, NULL);
  cv_farm_on_unit(js->cfg.farm, NULL, NULL);
  cv_farm_on_job_failed(js->cfg.farm, NULL, NULL);
  for (size_t i = 0; i < js->num_jobs; i++) cv__job_drop(js->jobs[i]);
  free(js->jobs);
  free(js->queue);
  free(js->done);
  free(js->checkpoints);
  free(js->units);
  free(js->workers);
  pthread_mutex_destroy(&js->mu);
  pthread_cond_destroy(&js->wake);
  free(js);
}

/* ---- submitting and resuming ---- */

static int make_dir(const char *path, cv_error *err) {
  if (mkdir(path, 0700) == 0 || errno == EEXIST) return CV_OK;
  return cv_error_set(err, CV_EIO, path, 0, "cannot create: %s", strerror(errno));
}

static int parse_hex_hash(const char *text, unsigned char hash[CV_WIRE_HASH_BYTES]) {
  size_t bin_len = 0;
  if (strlen(text) != 2 * CV_WIRE_HASH_BYTES) return 0;
  for (const char *p = text; *p; p++)
    if (!strchr("0123456789abcdef", *p)) return 0;
  return sodium_hex2bin(hash, CV_WIRE_HASH_BYTES, text, strlen(text), NULL, &bin_len, NULL) == 0 &&
         bin_len == CV_WIRE_HASH_BYTES;
}

/* The spec's scene as a farm scene hash. */
int cv__job_resolve_scene(cv_jobs *js, cv_job_spec *spec, cv_error *err) {
  uint64_t size;
  if (parse_hex_hash(spec->scene, spec->farm.scene_hash)) {
    if (!cv_farm_scene_path(js->cfg.farm, spec->farm.scene_hash, &size))
      return cv_error_set(err, CV_ENOTFOUND, spec->scene, 0,
                          "no scene of that hash: upload it first (POST /api/scenes)");
    return CV_OK;
  }
  char dir[4200];
  snprintf(dir, sizeof dir, "%s/scenes", js->state_dir);
  int rc = make_dir(dir, err);
  return rc ? rc
            : cv_farm_add_builtin_scene(js->cfg.farm, dir, spec->scene, spec->farm.scene_hash, err);
}

/* Room for one more job in the list and in the analysis thread's lists
 * (each holds a job at most once, so they never need more than the jobs). */
int cv__jobs_reserve(cv_jobs *js, cv_error *err) {
  if (js->num_jobs == js->cap_jobs) {
    size_t cap = js->cap_jobs ? 2 * js->cap_jobs : 16;
    job **grown = realloc(js->jobs, cap * sizeof *grown);
    if (!grown) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
    js->jobs = grown;
    pthread_mutex_lock(&js->mu);
    job **q = realloc(js->queue, cap * sizeof *q);
    if (q) js->queue = q;
    job **d = q ? realloc(js->done, cap * sizeof *d) : NULL;
    if (d) js->done = d;
    job **c = d ? realloc(js->checkpoints, cap * sizeof *c) : NULL;
    if (c) js->checkpoints = c;
    pthread_mutex_unlock(&js->mu);
    if (!q || !d || !c) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
    js->cap_jobs = cap;
  }
  return CV_OK;
}

/* A job in memory with its pass loop, not yet in the farm. */
int cv__job_new(cv_jobs *js, const cv_job_spec *spec, uint64_t id, job **out, cv_error *err) {
  int rc = cv__jobs_reserve(js, err);
  if (rc) return rc;
  job *j = calloc(1, sizeof *j);
  if (!j) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  j->id = id;
  j->spec = *spec;
  cv_pass_loop_config cfg = {
      .width = (int)spec->farm.width,
      .height = (int)spec->farm.height,
      .goal = spec->goal,
      .denoiser = js->cfg.denoiser,
      .threads = js->cfg.analysis_threads,
  };
  rc = cv_pass_loop_new(&cfg, &j->loop, err);
  if (rc) {
    free(j);
    return rc;
  }
  snprintf(j->dir, sizeof j->dir, "%s/jobs/%" PRIu64, js->state_dir, id);
  *out = j;
  return CV_OK;
}

void cv__job_drop(job *j) {
  cv_merge_free(j->pending_checkpoint);
  cv_pass_loop_release(j->loop);
  free(j->history);
  free(j);
}

typedef struct submit_ctx {
  cv_jobs *js;
  const cv_job_spec *spec;
  uint64_t id;
  int64_t created_ms;
} submit_ctx;

static int insert_job_row(void *user, cv_error *err) {
  submit_ctx *c = user;
  json_t *o = cv_job_spec_to_json(c->spec);
  char *text = o ? json_dumps(o, JSON_COMPACT | JSON_SORT_KEYS) : NULL;
  json_decref(o);
  if (!text) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  int rc = cv_store_job_insert(c->js->cfg.store, text, "queued", c->created_ms, &c->id, err);
  free(text);
  return rc;
}

/* A job's frames are allocated whole when it is submitted and held until
 * it ends (about 1 KB a pixel at the peak of an analysis, CONFIG.md), so a
 * frame over the limit is refused before anything is allocated: an
 * allocation that fails is a failed job, and one that succeeds may take
 * the machine's memory from every other job. */
static int check_pixels(const cv_jobs *js, const cv_job_spec *spec, cv_error *err) {
  uint64_t pixels = (uint64_t)spec->farm.width * spec->farm.height;
  if (!js->cfg.max_job_pixels || pixels <= js->cfg.max_job_pixels) return CV_OK;
  return cv_error_set(err, CV_ELIMIT, "job", 0,
                      "a %ux%u frame is %" PRIu64 " pixels, over this daemon's limit of %" PRIu64
                      " pixels per job (max_job_pixels)",
                      spec->farm.width, spec->farm.height, pixels, js->cfg.max_job_pixels);
}

int cv_jobs_submit(cv_jobs *js, const cv_job_spec *in, uint64_t *id, cv_error *err) {
  cv_job_spec spec = *in;
  char options[CV_WIRE_OPTIONS_MAX + 1];
  int rc = check_pixels(js, &spec, err);
  if (!rc) rc = cv__job_resolve_scene(js, &spec, err);
  if (!rc) rc = cv_job_spec_scene_options(&spec, options, sizeof options, err);
  if (rc) return rc;
  /* The pass loop checks the goal before anything is stored. */
  job *j = NULL;
  rc = cv__job_new(js, &spec, 0, &j, err);
  if (rc) return rc;
  submit_ctx ctx = {js, &spec, 0, cv__wall_ms()};
  rc = cv_store_transaction(js->cfg.store, insert_job_row, &ctx, err);
  if (rc) {
    cv__job_drop(j);
    return rc;
  }
  j->id = ctx.id;
  j->created_ms = ctx.created_ms;
  snprintf(j->dir, sizeof j->dir, "%s/jobs/%" PRIu64, js->state_dir, j->id);
  char jobs_dir[4200];
  snprintf(jobs_dir, sizeof jobs_dir, "%s/jobs", js->state_dir);
  uint32_t begin;
  (void)cv_pass_loop_next(j->loop, &begin, &j->planned_end);
  j->spec.farm.id = j->id;
  j->spec.farm.spp = j->planned_end;
  j->spec.farm.scene_options = options;
  uint64_t farm_id = 0;
  rc = make_dir(jobs_dir, err);
  if (!rc) rc = make_dir(j->dir, err);
  if (!rc) rc = cv_farm_add_job(js->cfg.farm, &j->spec.farm, &farm_id, err);
  j->spec.farm.scene_options = NULL;
  js->jobs[js->num_jobs++] = j;
  if (rc) {
    /* Stored but not startable (the farm refused its settings): it stays
     * visible as failed, with the reason, rather than half there. */
    char buf[CV_ERROR_MESSAGE_MAX + 300];
    fail_job(js, j, cv_error_format(err, buf, sizeof buf));
    return rc;
  }
  j->run_started = j->pass_started = cv__monotonic_seconds();
  cv__job_store_logged(js, j);
  char goal[256];
  cv_goal_format(&spec.goal, goal, sizeof goal);
  cv__daemon_log("job %" PRIu64 ": %s %ux%u, %s", j->id, spec.scene, spec.farm.width,
                 spec.farm.height, goal);
  *id = j->id;
  return CV_OK;
}

/* ---- the loop ---- */

typedef struct pass_row {
  cv_jobs *js;
  const job *j;
  uint32_t pass;
  const cv_pass_record *record;
} pass_row;

static int store_pass_and_job(void *user, cv_error *err) {
  const pass_row *p = user;
  int rc =
      cv_store_pass_put(p->js->cfg.store, p->j->id, p->pass, p->j->planned_end, p->record, err);
  return rc ? rc : store_job(p->js, p->j, err);
}

/* The analysis thread is done with j: take its history, store the pass,
 * and go on or finish. */
static void apply_analysis(cv_jobs *js, job *j) {
  if (j->analysis_rc) {
    fail_job(js, j, j->analysis_error);
    return;
  }
  const cv_pass_record *h;
  size_t n = cv_pass_loop_history(j->loop, &h);
  cv_pass_record *copy = realloc(j->history, (n ? n : 1) * sizeof *copy);
  if (!copy) {
    fail_job(js, j, "out of memory for the pass history");
    return;
  }
  memcpy(copy, h, n * sizeof *h);
  j->history = copy;
  j->num_history = n;
  j->has_preview = 1;
  js->passes_analysed++;
  j->stop = cv_pass_loop_stop_reason(j->loop);
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  if (j->more) {
    j->planned_end = j->next_end;
    if (cv_farm_extend_job(js->cfg.farm, j->id, j->planned_end, &err)) {
      fail_job(js, j, cv_error_format(&err, buf, sizeof buf));
      return;
    }
    j->state = JOB_RUNNING;
    j->pass_started = cv__monotonic_seconds();
  } else {
    j->state = j->stop == CV_STOP_CANCELLED ? JOB_CANCELLED : JOB_DONE;
    j->has_result = 1;
    j->finished_ms = cv__wall_ms();
  }
  /* The pass and the decision together: a restart sees both or neither. */
  pass_row row = {js, j, (uint32_t)n, &h[n - 1]};
  if (cv_store_transaction(js->cfg.store, store_pass_and_job, &row, &err))
    cv__daemon_log("job %" PRIu64 ": cannot store pass %zu: %s", j->id, n,
                   cv_error_format(&err, buf, sizeof buf));
  const cv_pass_record *r = &h[n - 1];
  cv__daemon_log("job %" PRIu64
                 " pass %zu: %u spp, relMSE %.3e +- %.1e, goal value %.3e +- %.1e: %s",
                 j->id, n, r->spp, r->relmse, r->relmse_se, r->goal_value, r->goal_se,
                 j->more ? "rendering on" : cv_stop_reason_name(j->stop));
  if (cv__job_finished(j)) release_ended(js, j);
}

void cv_jobs_poll(cv_jobs *js, uint64_t now_ms) {
  job *ready[64];
  size_t n;
  do {
    pthread_mutex_lock(&js->mu);
    n = js->num_done < 64 ? js->num_done : 64;
    if (n) {
      memcpy(ready, js->done, n * sizeof *ready);
      memmove(js->done, js->done + n, (js->num_done - n) * sizeof *js->done);
      js->num_done -= n;
    }
    pthread_mutex_unlock(&js->mu);
    for (size_t i = 0; i < n; i++) apply_analysis(js, ready[i]);
  } while (n == 64);
  if (js->num_units >= UNIT_FLUSH_COUNT || now_ms - js->last_flush_ms >= UNIT_FLUSH_MS)
    flush_units(js, now_ms);
}

int cv_jobs_cancel(cv_jobs *js, uint64_t id, cv_unit *leased, size_t max, size_t *count,
                   cv_error *err) {
  *count = 0;
  job *j = cv__job_find(js, id);
  if (!j) return cv_error_set(err, CV_ENOTFOUND, "job", 0, "no job %" PRIu64, id);
  if (cv__job_finished(j))
    return cv_error_set(err, CV_EINVAL, "job", 0, "job %" PRIu64 " is %s already", id,
                        cv__job_state_names[j->state]);
  cv_pass_loop_cancel(j->loop);
  if (j->state == JOB_ANALYSING) return CV_OK; /* it stops when the analysis ends */
  int rc = cv_farm_cancel_job(js->cfg.farm, id, leased, max, count, err);
  if (rc) return rc;
  j->state = JOB_CANCELLED;
  j->stop = CV_STOP_CANCELLED;
  j->finished_ms = cv__wall_ms();
  /* Its last analysed pass is its result: what the user stopped it with.
   * Samples merged since then are not in it (nor analysed); the file's
   * spp attribute says which pass it is. Once per job, so on this thread. */
  uint32_t begin, end;
  (void)cv_pass_loop_next(j->loop, &begin, &end); /* the loop records its stop: cancelled */
  if (j->num_history > 0) {
    cv_error werr = {0};
    char buf[CV_ERROR_MESSAGE_MAX + 300];
    if (write_result(j, &werr) == CV_OK)
      j->has_result = 1;
    else
      cv__daemon_log("job %" PRIu64 ": cancelled, but its result was not written: %s", id,
                     cv_error_format(&werr, buf, sizeof buf));
  }
  cv__job_store_logged(js, j);
  release_ended(js, j);
  return CV_OK;
}
