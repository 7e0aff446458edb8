/* farm.c: jobs, scenes and results for the worker connections (cv_farm.h). */
#include "cv_farm.h"

#include "cv_array.h"
#include "cv_merge.h"
#include "cv_scheduler.h"
#include "cv_tar.h"

#include <errno.h>
#include <sodium.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct scene {
  unsigned char hash[CV_WIRE_HASH_BYTES];
  char entry[CV_WIRE_ENTRY_MAX + 1];
  char *path;
  uint64_t size;
} scene;

typedef struct job {
  uint64_t id;
  cv_farm_job_spec spec;
  char options[CV_WIRE_OPTIONS_MAX + 1];
  size_t scene; /* index into cv_farm.scenes (which may move as it grows) */
  cv_merge *merge;
  uint32_t pass, pass_end; /* current pass (1-based) ends at pass_end samples */
  int done, cancelled, failed;
  uint32_t unit_failures;
  char last_failure[CV_WIRE_TEXT_MAX + 1]; /* the latest UNIT_FAILED's message */
  char error[CV_WIRE_TEXT_MAX + 1];        /* set when it fails */
  uint64_t units_merged;
  /* Non-finite samples the workers rejected in the merged units (and in a
   * resumed frame): the count the job's status and /metrics show. */
  uint64_t rejected_samples;
  /* When cv_farm_release_frame freed the frame and left the scheduler: the
   * frame's samples and the scheduler's counts, kept for its status. */
  uint32_t released_spp;
  uint64_t released_duplicates, released_reassigned;
  /* Workers' failures in a row on this job (a merged result of theirs
   * clears it); at CV_FARM_WORKER_STRIKES the worker is excluded from it.
   * Only workers that have failed it are here: a handful. */
  struct strike {
    uint64_t worker_id;
    uint32_t count;
  } * strikes;
  size_t num_strikes, strikes_cap;
  /* The different workers whose renderer crashed on its units, and those
   * that dropped their connection holding some (CV_FARM_CRASH_WORKERS,
   * CV_FARM_LOST_WORKERS). */
  uint64_t crashed[CV_FARM_CRASH_WORKERS], lost[CV_FARM_LOST_WORKERS];
  uint32_t num_crashed, num_lost;
} job;

struct cv_farm {
  cv_scheduler *sched;
  scene *scenes;
  size_t num_scenes, scenes_cap;
  job *jobs;
  size_t num_jobs, jobs_cap;
  uint64_t next_job_id;
  cv_farm_pass_cb on_pass;
  void *on_pass_user;
  cv_farm_unit_cb on_unit;
  void *on_unit_user;
  cv_farm_job_failed_cb on_job_failed;
  void *on_job_failed_user;
  /* Workers connected (cv_farm_worker_joined, or seen asking for units)
   * and not lost: who could still render a job. */
  uint64_t *live;
  size_t num_live, live_cap;
};

void cv_farm_on_unit(cv_farm *f, cv_farm_unit_cb cb, void *user) {
  f->on_unit = cb;
  f->on_unit_user = user;
}

void cv_farm_on_job_failed(cv_farm *f, cv_farm_job_failed_cb cb, void *user) {
  f->on_job_failed = cb;
  f->on_job_failed_user = user;
}

void cv_farm_on_pass(cv_farm *f, cv_farm_pass_cb cb, void *user) {
  f->on_pass = cb;
  f->on_pass_user = user;
}

int cv_farm_new(uint32_t lease_ms, cv_farm **out, cv_error *err) {
  if (sodium_init() < 0)
    return cv_error_set(err, CV_EINTERNAL, "farm", 0, "libsodium failed to initialize");
  cv_farm *f = calloc(1, sizeof *f);
  if (!f) return cv_error_set(err, CV_ENOMEM, "farm", 0, "out of memory");
  int rc = cv_scheduler_new(lease_ms, &f->sched, err);
  if (rc) {
    free(f);
    return rc;
  }
  f->next_job_id = 1;
  *out = f;
  return CV_OK;
}

void cv_farm_free(cv_farm *f) {
  if (!f) return;
  for (size_t i = 0; i < f->num_scenes; i++) free(f->scenes[i].path);
  for (size_t i = 0; i < f->num_jobs; i++) {
    cv_merge_free(f->jobs[i].merge);
    free(f->jobs[i].strikes);
  }
  free(f->live);
  free(f->scenes);
  free(f->jobs);
  cv_scheduler_free(f->sched);
  free(f);
}

/* ---- scenes ---- */

static int hash_file(const char *path, unsigned char hash[CV_WIRE_HASH_BYTES], uint64_t *size,
                     cv_error *err) {
  FILE *fp = fopen(path, "rb");
  if (!fp) return cv_error_set(err, CV_EIO, path, 0, "cannot open the scene: %s", strerror(errno));
  crypto_hash_sha256_state st;
  crypto_hash_sha256_init(&st);
  unsigned char buf[65536];
  size_t n;
  *size = 0;
  while ((n = fread(buf, 1, sizeof buf, fp)) > 0) {
    crypto_hash_sha256_update(&st, buf, n);
    *size += n;
  }
  int bad = ferror(fp);
  fclose(fp);
  if (bad) return cv_error_set(err, CV_EIO, path, 0, "cannot read the scene");
  crypto_hash_sha256_final(&st, hash);
  return CV_OK;
}

int cv_farm_add_scene(cv_farm *f, const char *path, const char *entry,
                      unsigned char hash[CV_WIRE_HASH_BYTES], cv_error *err) {
  /* The entry names a file in the worker's cache: the one rule both sides
   * apply (a plain file name, or "scene.tar/PATH" in normal form). */
  int rc = cv_tar_entry_parse(entry, NULL, err);
  if (rc) return rc;
  uint64_t size;
  rc = hash_file(path, hash, &size, err);
  if (rc) return rc;
  if (!size || size > CV_WIRE_MAX_SCENE)
    return cv_error_set(err, CV_ELIMIT, path, 0, "scene of %llu bytes: must be 1 to %llu",
                        (unsigned long long)size, (unsigned long long)CV_WIRE_MAX_SCENE);
  for (size_t i = 0; i < f->num_scenes; i++)
    if (memcmp(f->scenes[i].hash, hash, CV_WIRE_HASH_BYTES) == 0) return CV_OK;
  if (cv_array_reserve((void **)&f->scenes, &f->scenes_cap, f->num_scenes + 1, sizeof *f->scenes))
    return cv_error_set(err, CV_ENOMEM, "farm", 0, "out of memory");
  scene *s = &f->scenes[f->num_scenes];
  memcpy(s->hash, hash, CV_WIRE_HASH_BYTES);
  snprintf(s->entry, sizeof s->entry, "%s", entry);
  s->path = strdup(path);
  s->size = size;
  if (!s->path) return cv_error_set(err, CV_ENOMEM, "farm", 0, "out of memory");
  f->num_scenes++;
  return CV_OK;
}

int cv_farm_add_builtin_scene(cv_farm *f, const char *dir, const char *name,
                              unsigned char hash[CV_WIRE_HASH_BYTES], cv_error *err) {
  /* The renderer's built-in scenes (worker/scene/scene_builtin.c); checked here
   * because a name no worker can load would never finish. */
  static const char *const builtins[] = {"cornell-box"};
  int known = 0;
  for (size_t i = 0; i < sizeof builtins / sizeof builtins[0]; i++)
    known |= strcmp(name, builtins[i]) == 0;
  if (!known)
    return cv_error_set(err, CV_ENOTFOUND, name, 0,
                        "no built-in scene of that name (there is: cornell-box)");
  char path[4096];
  if (snprintf(path, sizeof path, "%s/%s.builtin", dir, name) >= (int)sizeof path)
    return cv_error_set(err, CV_EINVAL, dir, 0, "scene folder path too long");
  FILE *fp = fopen(path, "wb");
  if (!fp || fputs(name, fp) < 0 || fclose(fp) != 0)
    return cv_error_set(err, CV_EIO, path, 0, "cannot write: %s", strerror(errno));
  char entry[300];
  snprintf(entry, sizeof entry, "%s.builtin", name);
  return cv_farm_add_scene(f, path, entry, hash, err);
}

static const scene *find_scene(const cv_farm *f, const unsigned char hash[CV_WIRE_HASH_BYTES]) {
  for (size_t i = 0; i < f->num_scenes; i++)
    if (memcmp(f->scenes[i].hash, hash, CV_WIRE_HASH_BYTES) == 0) return &f->scenes[i];
  return NULL;
}

const char *cv_farm_scene_path(const cv_farm *f, const unsigned char hash[CV_WIRE_HASH_BYTES],
                               uint64_t *size) {
  const scene *s = find_scene(f, hash);
  if (!s) return NULL;
  *size = s->size;
  return s->path;
}

/* ---- jobs ---- */

static job *find_job(const cv_farm *f, uint64_t id) {
  for (size_t i = 0; i < f->num_jobs; i++)
    if (f->jobs[i].id == id) return &f->jobs[i];
  return NULL;
}

static int start_pass(cv_farm *f, job *j, cv_error *err) {
  uint32_t begin = j->pass_end;
  uint32_t end = j->spec.spp - begin < j->spec.pass_spp ? j->spec.spp : begin + j->spec.pass_spp;
  int rc = cv_scheduler_start_pass(f->sched, j->id, begin, end, err);
  if (rc) return rc;
  j->pass++;
  j->pass_end = end;
  return CV_OK;
}

void cv_farm_job_spec_default(cv_farm_job_spec *spec) {
  memset(spec, 0, sizeof *spec);
  spec->width = 256;
  spec->height = 256;
  spec->seed = 1;
  spec->max_depth = 8;
  spec->rr_start_depth = 3;
  spec->tile = 32;
  spec->unit_spp = 64;
  spec->pass_spp = 64;
}

/* Adds a job whose frame so far is `merged` (taken; NULL: a new one) and
 * starts its next pass. */
static int add_job(cv_farm *f, const cv_farm_job_spec *spec, cv_merge *merged, uint64_t *job_id,
                   cv_error *err) {
  const scene *s = find_scene(f, spec->scene_hash);
  int rc = CV_OK;
  const char *options = spec->scene_options ? spec->scene_options : "{}";
  if (!s)
    rc = cv_error_set(err, CV_ENOTFOUND, "job", 0, "no scene of that hash");
  else if (spec->id && find_job(f, spec->id))
    rc = cv_error_set(err, CV_EINVAL, "job", 0, "job id %llu is taken",
                      (unsigned long long)spec->id);
  else if (!spec->spp || spec->spp > CV_WIRE_MAX_SPP || !spec->pass_spp)
    rc = cv_error_set(err, CV_EINVAL, "job", 0,
                      "%u spp in passes of %u: must be 1 to %u, passes at least 1", spec->spp,
                      spec->pass_spp, CV_WIRE_MAX_SPP);
  else if (strlen(options) > CV_WIRE_OPTIONS_MAX)
    rc = cv_error_set(err, CV_ELIMIT, "job", 0, "scene options over %d bytes", CV_WIRE_OPTIONS_MAX);
  if (!rc && cv_array_reserve((void **)&f->jobs, &f->jobs_cap, f->num_jobs + 1, sizeof *f->jobs))
    rc = cv_error_set(err, CV_ENOMEM, "farm", 0, "out of memory");
  if (rc) {
    cv_merge_free(merged);
    return rc;
  }
  job *j = &f->jobs[f->num_jobs];
  memset(j, 0, sizeof *j);
  j->id = spec->id ? spec->id : f->next_job_id;
  j->spec = *spec;
  j->spec.id = j->id;
  snprintf(j->options, sizeof j->options, "%s", options);
  j->spec.scene_options = NULL;
  j->scene = (size_t)(s - f->scenes);
  j->merge = merged;
  if (!merged) rc = cv_merge_new(spec->width, spec->height, spec->tile, &j->merge, err);
  if (!rc) {
    /* A resumed frame starts the job at its samples (a pass boundary). */
    j->pass_end = cv_merge_frame_samples(j->merge);
    j->rejected_samples = cv_moments_rejected(cv_merge_frame(j->merge));
    rc = cv_scheduler_add_job(f->sched, j->id, spec->priority, spec->width, spec->height,
                              spec->tile, spec->unit_spp, err);
  }
  if (!rc && j->pass_end >= spec->spp)
    j->done = 1;
  else if (!rc)
    rc = start_pass(f, j, err);
  if (rc) {
    cv_merge_free(j->merge);
    return rc;
  }
  f->num_jobs++;
  if (j->id >= f->next_job_id) f->next_job_id = j->id + 1;
  *job_id = j->id;
  return CV_OK;
}

int cv_farm_add_job(cv_farm *f, const cv_farm_job_spec *spec, uint64_t *job_id, cv_error *err) {
  return add_job(f, spec, NULL, job_id, err);
}

int cv_farm_resume_job(cv_farm *f, const cv_farm_job_spec *spec, cv_merge *merged, uint64_t *job_id,
                       cv_error *err) {
  const cv_moments *frame = cv_merge_frame(merged);
  uint32_t spp = cv_merge_frame_samples(merged),
           tiles_x = (spec->width + spec->tile - 1) / spec->tile;
  uint32_t tiles_y = (spec->height + spec->tile - 1) / spec->tile;
  int even = (uint32_t)frame->width == spec->width && (uint32_t)frame->height == spec->height &&
             cv_merge_tile_samples(merged, tiles_x - 1, tiles_y - 1) == spp;
  for (uint32_t ty = 0; even && ty < tiles_y; ty++)
    for (uint32_t tx = 0; even && tx < tiles_x; tx++)
      even = cv_merge_tile_samples(merged, tx, ty) == spp;
  if (!even || cv_merge_held(merged)) {
    cv_merge_free(merged);
    return cv_error_set(err, CV_EINVAL, "job", 0,
                        "the frame to resume from is not a %ux%u frame in %u-pixel tiles at one "
                        "pass boundary",
                        spec->width, spec->height, spec->tile);
  }
  return add_job(f, spec, merged, job_id, err);
}

size_t cv_farm_next(cv_farm *f, uint64_t worker_id, uint64_t now_ms, cv_msg_unit_assign *out,
                    size_t max) {
  enum { BATCH = 64 };
  cv_unit units[BATCH];
  if (max > BATCH) max = BATCH;
  /* A worker the farm cannot count among the live gets no units: it could
   * not be told apart from one that has gone when a job needs a renderer. */
  if (cv_farm_worker_joined(f, worker_id)) return 0;
  size_t n = cv_scheduler_next(f->sched, worker_id, now_ms, units, max);
  for (size_t i = 0; i < n; i++) {
    const job *j = find_job(f, units[i].job_id);
    const scene *sc = &f->scenes[j->scene];
    cv_msg_unit_assign *a = &out[i];
    memset(a, 0, sizeof *a);
    a->unit_id = units[i].unit_id;
    a->job_id = units[i].job_id;
    memcpy(a->scene_hash, sc->hash, CV_WIRE_HASH_BYTES);
    a->scene_bytes = sc->size;
    snprintf(a->scene_entry, sizeof a->scene_entry, "%s", sc->entry);
    snprintf(a->scene_options, sizeof a->scene_options, "%s", j->options);
    a->width = j->spec.width;
    a->height = j->spec.height;
    a->x0 = units[i].x0;
    a->y0 = units[i].y0;
    a->tile_w = units[i].tile_w;
    a->tile_h = units[i].tile_h;
    a->spp_begin = units[i].spp_begin;
    a->spp_end = units[i].spp_end;
    a->seed = j->spec.seed;
    a->max_depth = j->spec.max_depth;
    a->rr_start_depth = j->spec.rr_start_depth;
    a->strategy = j->spec.strategy;
  }
  return n;
}

void cv_farm_heartbeat(cv_farm *f, uint64_t worker_id, const uint64_t *unit_ids, size_t count,
                       uint64_t now_ms) {
  cv_scheduler_heartbeat(f->sched, worker_id, unit_ids, count, now_ms);
}

size_t cv_farm_expire(cv_farm *f, uint64_t now_ms) { return cv_scheduler_expire(f->sched, now_ms); }

/* ---- workers, and jobs no one can render ---- */

static size_t live_index(const cv_farm *f, uint64_t worker_id) {
  for (size_t i = 0; i < f->num_live; i++)
    if (f->live[i] == worker_id) return i;
  return f->num_live;
}

int cv_farm_worker_joined(cv_farm *f, uint64_t worker_id) {
  if (worker_id == 0) return CV_EINVAL;
  if (live_index(f, worker_id) < f->num_live) return CV_OK;
  if (cv_array_reserve((void **)&f->live, &f->live_cap, f->num_live + 1, sizeof *f->live))
    return CV_ENOMEM;
  f->live[f->num_live++] = worker_id;
  return CV_OK;
}

static struct strike *strike_of(job *j, uint64_t worker_id) {
  for (size_t i = 0; i < j->num_strikes; i++)
    if (j->strikes[i].worker_id == worker_id) return &j->strikes[i];
  return NULL;
}

static int is_excluded(job *j, uint64_t worker_id) {
  const struct strike *st = strike_of(j, worker_id);
  return st && st->count >= CV_FARM_WORKER_STRIKES;
}

/* 1 when a live worker may still render the job; with none live at all
 * the job waits for one to come, so that also counts as 1. */
static int has_renderer(const cv_farm *f, job *j) {
  if (f->num_live == 0) return 1;
  for (size_t i = 0; i < f->num_live; i++)
    if (!is_excluded(j, f->live[i])) return 1;
  return 0;
}

static int is_active(const job *j) { return !j->done && !j->cancelled && !j->failed; }

/* Ends the job as failed with message: out of the scheduler, its held
 * units in leased[0..max) for UNIT_CANCEL (*count: how many there were),
 * then the callback. */
static void fail_job(cv_farm *f, job *j, const char *message, cv_unit *leased, size_t max,
                     size_t *count) {
  *count = cv_scheduler_cancel_job(f->sched, j->id, leased, max);
  j->failed = 1;
  snprintf(j->error, sizeof j->error, "%s", message);
  /* Copies: the callback may add jobs, which moves f->jobs. */
  uint64_t id = j->id;
  char text[sizeof j->error];
  memcpy(text, j->error, sizeof text);
  if (f->on_job_failed) f->on_job_failed(f->on_job_failed_user, id, text);
}

/* Adds worker_id to set[0..*n) (of room for cap) if it is not there;
 * returns 1 when that made the set full. */
static int count_worker(uint64_t *set, uint32_t *n, uint32_t cap, uint64_t worker_id) {
  for (uint32_t i = 0; i < *n; i++)
    if (set[i] == worker_id) return 0;
  if (*n < cap) set[(*n)++] = worker_id;
  return *n == cap;
}

size_t cv_farm_worker_lost(cv_farm *f, uint64_t worker_id, int dropped, cv_unit *leased,
                           size_t max) {
  /* Which jobs it held units of, before the scheduler hands them back. A
   * worker holds at most CV_WIRE_MAX_HEARTBEAT_UNITS units. */
  uint64_t held[CV_WIRE_MAX_HEARTBEAT_UNITS];
  size_t num_held =
      dropped ? cv_scheduler_held_jobs(f->sched, worker_id, held, CV_WIRE_MAX_HEARTBEAT_UNITS) : 0;
  (void)cv_scheduler_worker_lost(f->sched, worker_id);
  size_t at = live_index(f, worker_id);
  int was_live = at < f->num_live;
  if (was_live) f->live[at] = f->live[--f->num_live];
  size_t told = 0, count = 0;
  for (size_t i = 0; i < f->num_jobs; i++) {
    job *j = &f->jobs[i];
    if (!is_active(j)) continue;
    char why[sizeof j->error];
    const char *message = NULL;
    for (size_t k = 0; k < num_held && !message; k++)
      if (held[k] == j->id &&
          count_worker(j->lost, &j->num_lost, CV_FARM_LOST_WORKERS, worker_id)) {
        snprintf(why, sizeof why,
                 "%u workers disconnected while rendering units of this job (the last: worker "
                 "%llu): its scene may crash the renderer",
                 j->num_lost, (unsigned long long)worker_id);
        message = why;
      }
    /* The last worker that could render a job may be the one gone. */
    if (!message && was_live && j->num_strikes > 0 && !has_renderer(f, j))
      message = j->last_failure;
    if (!message) continue;
    size_t n;
    fail_job(f, j, message, leased + told, max - told, &n);
    count += n;
    told += n < max - told ? n : max - told;
  }
  return count;
}

int cv_farm_result(cv_farm *f, uint64_t worker_id, const cv_msg_unit_result *r, int *merged,
                   uint64_t *cancel_holder, cv_error *err) {
  *merged = 0;
  *cancel_holder = 0;
  cv_unit u;
  job *j = NULL;
  /* Check the result against its unit before completing it: a bad result
   * must leave the unit to be done by someone else. A unit that is done
   * already (or unknown) is counted as a duplicate and dropped. */
  if (cv_scheduler_unit(f->sched, r->unit_id, &u) != CV_OK || !(j = find_job(f, u.job_id))) {
    (void)cv_scheduler_complete(f->sched, r->unit_id, worker_id, NULL);
    return CV_OK;
  }
  if (r->x0 != u.x0 || r->y0 != u.y0 || r->tile_w != u.tile_w || r->tile_h != u.tile_h ||
      r->spp_begin != u.spp_begin || r->spp_end != u.spp_end)
    return cv_error_set(err, CV_EINVAL, "UNIT_RESULT", 0,
                        "unit %llu: result for tile (%u, %u) %ux%u samples [%u, %u), the unit is "
                        "(%u, %u) %ux%u [%u, %u)",
                        (unsigned long long)r->unit_id, r->x0, r->y0, r->tile_w, r->tile_h,
                        r->spp_begin, r->spp_end, u.x0, u.y0, u.tile_w, u.tile_h, u.spp_begin,
                        u.spp_end);
  cv_moments tile;
  if (cv_moments_init(&tile, (int)u.x0, (int)u.y0, (int)u.tile_w, (int)u.tile_h))
    return cv_error_set(err, CV_ENOMEM, "farm", 0, "out of memory");
  int rc = cv_wire_pixels_unpack(r->pixels, &tile, err);
  /* Each sample of the range counts once per pixel, accepted or rejected. */
  for (size_t i = 0; !rc && i < (size_t)u.tile_w * u.tile_h; i++)
    if ((uint64_t)tile.pixels[i].n + tile.pixels[i].rejected != u.spp_end - u.spp_begin)
      rc = cv_error_set(err, CV_EINVAL, "UNIT_RESULT", 0,
                        "unit %llu pixel %zu: %u + %u rejected samples for a range of %u",
                        (unsigned long long)r->unit_id, i, tile.pixels[i].n,
                        tile.pixels[i].rejected, u.spp_end - u.spp_begin);
  if (rc) {
    cv_moments_free(&tile);
    return rc;
  }
  uint64_t holder = cv_scheduler_holder(f->sched, r->unit_id);
  if (cv_scheduler_complete(f->sched, r->unit_id, worker_id, NULL) != CV_UNIT_ACCEPTED) {
    cv_moments_free(&tile); /* cannot happen: the unit was to be done a moment ago */
    return CV_OK;
  }
  cv_merge_outcome mo;
  uint64_t rejected = cv_moments_rejected(&tile); /* the merge takes the tile */
  rc = cv_merge_offer(j->merge, u.spp_begin, u.spp_end, &tile, &mo, err);
  if (rc) return rc;
  j->units_merged++;
  j->rejected_samples += rejected;
  *merged = 1;
  /* It renders this job after all: its failures so far were its own trouble
   * of the moment. Once excluded it stays so (until it reconnects). */
  struct strike *st = strike_of(j, worker_id);
  if (st && st->count < CV_FARM_WORKER_STRIKES) *st = j->strikes[--j->num_strikes];
  if (f->on_unit) f->on_unit(f->on_unit_user, &u, worker_id);
  if (holder && holder != worker_id) *cancel_holder = holder;
  if (cv_scheduler_pass_done(f->sched, j->id)) {
    if (f->on_pass) f->on_pass(f->on_pass_user, j->id, j->pass, j->pass_end, j->merge);
    if (j->pass_end >= j->spec.spp)
      j->done = 1;
    else if ((rc = start_pass(f, j, err)))
      return rc;
  }
  return CV_OK;
}

int cv_farm_unit_failed(cv_farm *f, uint64_t worker_id, uint64_t unit_id, int code,
                        const char *message, cv_unit *leased, size_t max, size_t *count,
                        cv_error *err) {
  *count = 0;
  cv_unit u;
  job *j = NULL;
  /* Only the holder's report counts: after an expiry the unit may be with
   * another worker (who may well render it), and a job that failed or was
   * cancelled has left the scheduler, so its late reports land here too. */
  if (cv_scheduler_unit(f->sched, unit_id, &u) != CV_OK || !(j = find_job(f, u.job_id)) ||
      cv_scheduler_holder(f->sched, unit_id) != worker_id)
    return cv_error_set(err, CV_ENOTFOUND, "UNIT_FAILED", 0,
                        "unit %llu is not held by worker %llu (a late report)",
                        (unsigned long long)unit_id, (unsigned long long)worker_id);
  struct strike *st = strike_of(j, worker_id);
  if (!st) {
    if (cv_array_reserve((void **)&j->strikes, &j->strikes_cap, j->num_strikes + 1,
                         sizeof *j->strikes))
      return cv_error_set(err, CV_ENOMEM, "farm", 0, "out of memory");
    st = &j->strikes[j->num_strikes++];
    *st = (struct strike){worker_id, 0};
  }
  (void)cv_scheduler_release(f->sched, unit_id, worker_id);
  j->unit_failures++;
  snprintf(j->last_failure, sizeof j->last_failure, "%s",
           message && *message ? message : cv_strerror(code));
  /* Out of memory here leaves the worker served: it fails again, and the
   * job's fate below already counts it out. */
  if (++st->count == CV_FARM_WORKER_STRIKES)
    (void)cv_scheduler_exclude(f->sched, j->id, worker_id, NULL);
  if (code == CV_ECRASHED &&
      count_worker(j->crashed, &j->num_crashed, CV_FARM_CRASH_WORKERS, worker_id)) {
    char why[sizeof j->error];
    snprintf(why, sizeof why,
             "the renderer crashed on units of this job on %u workers; the last: %.180s",
             j->num_crashed, j->last_failure);
    fail_job(f, j, why, leased, max, count);
  } else if (!has_renderer(f, j)) {
    fail_job(f, j, j->last_failure, leased, max, count);
  }
  return CV_OK;
}

int cv_farm_extend_job(cv_farm *f, uint64_t job_id, uint32_t spp, cv_error *err) {
  job *j = find_job(f, job_id);
  if (!j)
    return cv_error_set(err, CV_ENOTFOUND, "job", 0, "no job %llu", (unsigned long long)job_id);
  if (!j->merge)
    return cv_error_set(err, CV_EINVAL, "job", 0, "job %llu has ended: its frame was released",
                        (unsigned long long)job_id);
  if (!j->done || j->cancelled || j->failed || spp <= j->spec.spp || spp > CV_WIRE_MAX_SPP)
    return cv_error_set(err, CV_EINVAL, "job", 0, "job %llu (%s, %u spp) cannot go on to %u spp",
                        (unsigned long long)job_id,
                        j->cancelled ? "cancelled"
                        : j->failed  ? "failed"
                        : j->done    ? "done"
                                     : "running",
                        j->spec.spp, spp);
  j->spec.spp = spp;
  int rc = start_pass(f, j, err);
  if (!rc) j->done = 0;
  return rc;
}

int cv_farm_job_status_get(const cv_farm *f, uint64_t job_id, cv_farm_job_status *out) {
  const job *j = find_job(f, job_id);
  if (!j) return CV_ENOTFOUND;
  cv_scheduler_job_stats st = {0};
  (void)cv_scheduler_job_stats_get(f->sched, job_id, &st);
  out->done = j->done;
  out->cancelled = j->cancelled;
  out->failed = j->failed;
  snprintf(out->error, sizeof out->error, "%s", j->error);
  out->unit_failures = j->unit_failures;
  out->workers_excluded = 0;
  for (size_t i = 0; i < j->num_strikes; i++)
    out->workers_excluded += j->strikes[i].count >= CV_FARM_WORKER_STRIKES;
  out->spp = j->spec.spp;
  out->spp_merged = j->merge ? cv_merge_frame_samples(j->merge) : j->released_spp;
  out->pass = j->pass;
  out->units_merged = j->units_merged;
  out->rejected_samples = j->rejected_samples;
  out->duplicates = j->merge ? st.duplicates : j->released_duplicates;
  out->reassigned = j->merge ? st.reassigned : j->released_reassigned;
  return CV_OK;
}

size_t cv_farm_job_ids(const cv_farm *f, uint64_t *ids, size_t max) {
  for (size_t i = 0; i < f->num_jobs && i < max; i++) ids[i] = f->jobs[i].id;
  return f->num_jobs;
}

int cv_farm_cancel_job(cv_farm *f, uint64_t job_id, cv_unit *leased, size_t max, size_t *count,
                       cv_error *err) {
  *count = 0;
  job *j = find_job(f, job_id);
  if (!j)
    return cv_error_set(err, CV_ENOTFOUND, "job", 0, "no job %llu", (unsigned long long)job_id);
  if (j->failed)
    return cv_error_set(err, CV_EINVAL, "job", 0, "job %llu failed already: %s",
                        (unsigned long long)job_id, j->error);
  if (j->done || j->cancelled)
    return cv_error_set(err, CV_EINVAL, "job", 0, "job %llu is %s already",
                        (unsigned long long)job_id, j->done ? "done" : "cancelled");
  *count = cv_scheduler_cancel_job(f->sched, job_id, leased, max);
  j->cancelled = 1;
  return CV_OK;
}

const cv_moments *cv_farm_job_frame(const cv_farm *f, uint64_t job_id) {
  const job *j = find_job(f, job_id);
  return j && j->merge ? cv_merge_frame(j->merge) : NULL;
}

int cv_farm_release_frame(cv_farm *f, uint64_t job_id) {
  job *j = find_job(f, job_id);
  if (!j) return CV_ENOTFOUND;
  if (!j->done && !j->cancelled && !j->failed) return CV_EINVAL;
  if (j->merge) {
    cv_scheduler_job_stats st = {0};
    (void)cv_scheduler_job_stats_get(f->sched, job_id, &st);
    j->released_spp = cv_merge_frame_samples(j->merge);
    j->released_duplicates = st.duplicates;
    j->released_reassigned = st.reassigned;
    cv_merge_free(j->merge);
    j->merge = NULL;
    /* Out of the scheduler too: it walks its jobs for every unit it hands
     * out, and a daemon's ended jobs only grow in number. Its late results
     * are then unknown units, dropped as before. */
    (void)cv_scheduler_cancel_job(f->sched, job_id, NULL, 0);
  }
  return CV_OK;
}
