/* jobs_resume.c: the daemon's jobs back from its store after a restart
 * (cv_jobs_resume): finished jobs for the API, unfinished ones into the
 * farm where their checkpoints stand, with their pass history, so their
 * decisions are the ones they would have made. */
#include "jobs_internal.h"

#include "cv_array.h"
#include "daemon_log.h"
#include "cv_monotonic.h"

#include <inttypes.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

/* ---- resume ---- */

typedef struct stored_job {
  uint64_t id;
  char *spec_json;
  char state[16];
  char *stop_reason, *error;
  uint32_t planned_end, spp_done;
  int64_t created_ms, finished_ms;
} stored_job;

typedef struct stored_jobs {
  stored_job *items;
  size_t count, cap;
} stored_jobs;

static int collect_job(void *user, const cv_store_job *row) {
  stored_jobs *l = user;
  if (cv_array_reserve((void **)&l->items, &l->cap, l->count + 1, sizeof *l->items))
    return CV_ENOMEM;
  stored_job *sj = &l->items[l->count];
  memset(sj, 0, sizeof *sj);
  sj->id = row->id;
  sj->spec_json = strdup(row->spec_json ? row->spec_json : "");
  sj->stop_reason = row->stop_reason ? strdup(row->stop_reason) : NULL;
  sj->error = row->error ? strdup(row->error) : NULL;
  snprintf(sj->state, sizeof sj->state, "%s", row->state ? row->state : "");
  sj->planned_end = row->planned_end;
  sj->spp_done = row->spp_done;
  sj->created_ms = row->created_ms;
  sj->finished_ms = row->finished_ms;
  l->count++;
  if (!sj->spec_json) return CV_ENOMEM;
  return 0;
}

typedef struct stored_passes {
  cv_pass_record *records;
  size_t count, cap;
} stored_passes;

static int collect_pass(void *user, uint32_t pass, uint32_t planned_end, const cv_pass_record *r) {
  (void)pass;
  (void)planned_end;
  stored_passes *l = user;
  if (cv_array_reserve((void **)&l->records, &l->cap, l->count + 1, sizeof *l->records))
    return CV_ENOMEM;
  l->records[l->count++] = *r;
  return 0;
}

static int register_stored_scene(void *user, const cv_store_scene *s) {
  cv_jobs *js = user;
  unsigned char hash[CV_WIRE_HASH_BYTES];
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  if (cv_farm_add_scene(js->cfg.farm, s->path, s->entry, hash, &err))
    cv__daemon_log("stored scene %s is unusable: %s", s->hash_hex,
                   cv_error_format(&err, buf, sizeof buf));
  return 0;
}

/* One stored job back into the farm where its checkpoint stands. */
static int resume_one(cv_jobs *js, const stored_job *sj, cv_error *err) {
  cv_job_spec spec;
  int rc = cv_job_spec_parse(sj->spec_json, strlen(sj->spec_json), &spec, err);
  char options[CV_WIRE_OPTIONS_MAX + 1];
  if (!rc) rc = cv__job_resolve_scene(js, &spec, err);
  if (!rc) rc = cv_job_spec_scene_options(&spec, options, sizeof options, err);
  job *j = NULL;
  if (!rc) rc = cv__job_new(js, &spec, sj->id, &j, err);
  if (rc) return rc;
  j->created_ms = sj->created_ms;
  char path[4400];
  cv__job_path(j, "frame.ckpt", path, sizeof path);
  cv_merge *frame = NULL;
  cv_error cerr = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  int crc = cv_merge_checkpoint_read(path, &frame, &cerr);
  if (crc && crc != CV_ENOTFOUND)
    cv__daemon_log("job %" PRIu64 ": starting over, the checkpoint is unusable: %s", j->id,
                   cv_error_format(&cerr, buf, sizeof buf));
  uint32_t at = frame ? cv_merge_frame_samples(frame) : 0;
  stored_passes passes = {0};
  rc = cv_store_passes_each(js->cfg.store, j->id, collect_pass, &passes, err);
  /* The analysed passes the frame holds; the one ending at the
   * checkpoint only if its decision (a later planned end) was stored. */
  size_t keep = 0;
  uint32_t planned = sj->planned_end;
  while (!rc && keep < passes.count && passes.records[keep].spp <= at &&
         (passes.records[keep].spp < at || planned > at))
    keep++;
  if (at == 0) {
    keep = 0;
  } else if (planned <= at) {
    planned = at; /* rendered but not analysed: analyse it again */
  }
  if (!rc && at > 0) rc = cv_pass_loop_restore(j->loop, passes.records, keep, planned, err);
  free(passes.records);
  if (!rc) {
    j->history = keep ? malloc(keep * sizeof *j->history) : NULL;
    if (keep && !j->history) rc = cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
    const cv_pass_record *h;
    cv_pass_loop_history(j->loop, &h);
    if (j->history) memcpy(j->history, h, keep * sizeof *h);
    j->num_history = keep;
  }
  uint32_t begin;
  if (!rc) (void)cv_pass_loop_next(j->loop, &begin, &j->planned_end);
  j->spec.farm.id = j->id;
  j->spec.farm.spp = j->planned_end;
  j->spec.farm.scene_options = options;
  uint64_t farm_id;
  if (!rc)
    rc = frame ? cv_farm_resume_job(js->cfg.farm, &j->spec.farm, frame, &farm_id, err)
               : cv_farm_add_job(js->cfg.farm, &j->spec.farm, &farm_id, err);
  else
    cv_merge_free(frame);
  j->spec.farm.scene_options = NULL;
  if (rc) {
    cv__job_drop(j);
    return rc;
  }
  js->jobs[js->num_jobs++] = j;
  j->spp_merged = j->resumed_spp = at;
  j->run_started = j->pass_started = cv__monotonic_seconds();
  j->state = at ? JOB_RUNNING : JOB_QUEUED;
  cv__daemon_log("job %" PRIu64
                 ": resumed from its checkpoint at %u spp (%zu passes analysed), "
                 "rendering to %u",
                 j->id, at, keep, j->planned_end);
  if (at >= j->planned_end) cv__job_queue_analysis(js, j, cv_farm_job_frame(js->cfg.farm, j->id));
  cv__job_store_logged(js, j);
  return CV_OK;
}

/* A finished job of an earlier run, for the API: its row and passes, no
 * pass loop and nothing in the farm. */
static int load_finished(cv_jobs *js, const stored_job *sj, cv_error *err) {
  int rc = cv__jobs_reserve(js, err);
  if (rc) return rc;
  job *j = calloc(1, sizeof *j);
  if (!j) return cv_error_set(err, CV_ENOMEM, NULL, 0, "out of memory");
  j->id = sj->id;
  cv_error perr = {0};
  if (cv_job_spec_parse(sj->spec_json, strlen(sj->spec_json), &j->spec, &perr))
    snprintf(j->spec.scene, sizeof j->spec.scene, "?");
  j->state = strcmp(sj->state, "done") == 0        ? JOB_DONE
             : strcmp(sj->state, "cancelled") == 0 ? JOB_CANCELLED
                                                   : JOB_FAILED;
  for (int r = CV_STOP_GOAL_MET; r <= CV_STOP_CANCELLED; r++)
    if (sj->stop_reason && strcmp(sj->stop_reason, cv_stop_reason_name((cv_stop_reason)r)) == 0)
      j->stop = (cv_stop_reason)r;
  if (sj->error) snprintf(j->error, sizeof j->error, "%s", sj->error);
  j->spp_merged = sj->spp_done;
  j->planned_end = sj->planned_end;
  j->created_ms = sj->created_ms;
  j->finished_ms = sj->finished_ms;
  snprintf(j->dir, sizeof j->dir, "%s/jobs/%" PRIu64, js->state_dir, j->id);
  stored_passes passes = {0};
  rc = cv_store_passes_each(js->cfg.store, j->id, collect_pass, &passes, err);
  j->history = passes.records;
  j->num_history = passes.count;
  char path[4400];
  struct stat st;
  cv__job_path(j, "result.exr", path, sizeof path);
  j->has_result = (j->state == JOB_DONE || j->state == JOB_CANCELLED) && stat(path, &st) == 0;
  cv__job_path(j, "preview.png", path, sizeof path);
  j->has_preview = stat(path, &st) == 0;
  js->jobs[js->num_jobs++] = j;
  return rc;
}

int cv_jobs_resume(cv_jobs *js, size_t *resumed, cv_error *err) {
  *resumed = 0;
  int rc = cv_store_scenes_each(js->cfg.store, register_stored_scene, js, err);
  stored_jobs list = {0};
  if (!rc) rc = cv_store_jobs_each(js->cfg.store, 0, collect_job, &list, err);
  for (size_t i = 0; !rc && i < list.count; i++) {
    const char *state = list.items[i].state;
    if (strcmp(state, "done") == 0 || strcmp(state, "cancelled") == 0 ||
        strcmp(state, "failed") == 0) {
      rc = load_finished(js, &list.items[i], err);
      continue;
    }
    cv_error jerr = {0};
    char buf[CV_ERROR_MESSAGE_MAX + 300];
    if (resume_one(js, &list.items[i], &jerr) == CV_OK) {
      (*resumed)++;
      continue;
    }
    /* Not resumable (its scene is gone, its spec no longer valid): it
     * ends as failed with the reason, and the others go on. */
    cv_store_job row = {.id = list.items[i].id,
                        .state = "failed",
                        .error = cv_error_format(&jerr, buf, sizeof buf),
                        .created_ms = list.items[i].created_ms,
                        .finished_ms = cv__wall_ms()};
    cv__daemon_log("job %" PRIu64 " cannot resume: %s", row.id, row.error);
    rc = cv_store_job_update(js->cfg.store, &row, err);
    snprintf(list.items[i].state, sizeof list.items[i].state, "failed");
    free(list.items[i].error);
    list.items[i].error = strdup(row.error);
    if (!rc) rc = load_finished(js, &list.items[i], err);
  }
  for (size_t i = 0; i < list.count; i++) {
    free(list.items[i].spec_json);
    free(list.items[i].stop_reason);
    free(list.items[i].error);
  }
  free(list.items);
  return rc;
}
