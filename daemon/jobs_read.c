/* jobs_read.c: the daemon's jobs as the API and the command line see them
 * (cv_jobs_json, outputs, ids, totals). */
#include "jobs_internal.h"

#include "cv_report.h"
#include "daemon_log.h"
#include "cv_monotonic.h"

#include <inttypes.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

/* ---- reading ---- */

static json_t *number_or_null(double v) { return isfinite(v) ? json_real(v) : json_null(); }

json_t *cv_jobs_json(const cv_jobs *js, uint64_t id, int with_passes) {
  const job *j = cv__job_find(js, id);
  if (!j) return NULL;
  char goal[256];
  cv_goal_format(&j->spec.goal, goal, sizeof goal);
  cv_farm_job_status st = {0};
  int in_farm = cv_farm_job_status_get(js->cfg.farm, id, &st) == CV_OK;
  uint32_t spp = in_farm ? st.spp_merged : j->spp_merged;
  /* Samples per pixel per second over this process' run of the job. */
  double elapsed = cv__monotonic_seconds() - j->run_started;
  double rate =
      cv__job_finished(j) || !(elapsed > 0.0) ? 0.0 : (double)(spp - j->resumed_spp) / elapsed;
  const cv_pass_record *last = j->num_history ? &j->history[j->num_history - 1] : NULL;
  uint32_t target = j->planned_end;
  if (j->spec.goal.metric != CV_GOAL_SPP && last && last->predicted_spp > target)
    target = last->predicted_spp;
  if (j->spec.goal.max_spp && target > j->spec.goal.max_spp) target = j->spec.goal.max_spp;
  double progress = cv__job_finished(j) ? 1.0 : target ? (double)spp / (double)target : 0.0;
  json_t *o = json_object();
  json_object_set_new(o, "id", json_integer((json_int_t)id));
  json_object_set_new(o, "state", json_string(cv__job_state_names[j->state]));
  json_object_set_new(o, "scene", json_string(j->spec.scene));
  json_object_set_new(o, "goal", json_string(goal));
  json_object_set_new(o, "width", json_integer(j->spec.farm.width));
  json_object_set_new(o, "height", json_integer(j->spec.farm.height));
  json_object_set_new(o, "priority", json_integer(j->spec.farm.priority));
  json_object_set_new(o, "spp_done", json_integer(spp));
  json_object_set_new(o, "spp_target", json_integer(target));
  json_object_set_new(o, "pass_end", json_integer(j->planned_end));
  json_object_set_new(o, "progress", json_real(progress > 1.0 ? 1.0 : progress));
  json_object_set_new(o, "samples_per_second",
                      json_real(rate * j->spec.farm.width * (double)j->spec.farm.height));
  json_object_set_new(
      o, "eta_seconds",
      rate > 0.0 && target > spp ? json_real((double)(target - spp) / rate) : json_null());
  json_object_set_new(
      o, "stop_reason",
      j->stop != CV_STOP_RUNNING ? json_string(cv_stop_reason_name(j->stop)) : json_null());
  json_object_set_new(o, "error", j->error[0] ? json_string(j->error) : json_null());
  json_object_set_new(o, "units_merged", json_integer((json_int_t)st.units_merged));
  json_object_set_new(o, "duplicates", json_integer((json_int_t)st.duplicates));
  json_object_set_new(o, "reassigned", json_integer((json_int_t)st.reassigned));
  json_object_set_new(o, "unit_failures", json_integer((json_int_t)st.unit_failures));
  json_object_set_new(o, "workers_excluded", json_integer((json_int_t)st.workers_excluded));
  json_object_set_new(o, "rejected_samples", json_integer((json_int_t)st.rejected_samples));
  json_object_set_new(o, "created_ms", json_integer(j->created_ms));
  json_object_set_new(o, "finished_ms",
                      j->finished_ms ? json_integer(j->finished_ms) : json_null());
  if (last) {
    json_t *e = json_object();
    json_object_set_new(e, "spp", json_integer(last->spp));
    json_object_set_new(e, "relmse", number_or_null(last->relmse));
    json_object_set_new(e, "relmse_se", number_or_null(last->relmse_se));
    json_object_set_new(e, "p95", number_or_null(last->p95));
    json_object_set_new(e, "p99", number_or_null(last->p99));
    json_object_set_new(e, "goal_value", number_or_null(last->goal_value));
    json_object_set_new(e, "goal_se", number_or_null(last->goal_se));
    json_object_set_new(o, "estimate", e);
  } else {
    json_object_set_new(o, "estimate", json_null());
  }
  char url[128];
  json_t *outputs = json_object();
  snprintf(url, sizeof url, "/api/jobs/%" PRIu64 "/result.exr", id);
  if (j->has_result) json_object_set_new(outputs, "result", json_string(url));
  snprintf(url, sizeof url, "/api/jobs/%" PRIu64 "/preview.png", id);
  if (j->has_preview) json_object_set_new(outputs, "preview", json_string(url));
  json_object_set_new(o, "outputs", outputs);
  if (with_passes) {
    json_t *passes = json_array();
    for (size_t i = 0; i < j->num_history; i++)
      json_array_append_new(passes, cv_report_pass(&j->history[i]));
    json_object_set_new(o, "passes", passes);
    json_object_set_new(o, "spec", cv_job_spec_to_json(&j->spec));
  }
  return o;
}

size_t cv_jobs_ids(const cv_jobs *js, uint64_t *ids, size_t max) {
  for (size_t i = 0; i < js->num_jobs && i < max; i++) ids[i] = js->jobs[i]->id;
  return js->num_jobs;
}

const char *cv_jobs_output(const cv_jobs *js, uint64_t id, const char *kind, char *why,
                           size_t why_size) {
  static __thread char path[4400];
  const job *j = cv__job_find(js, id);
  if (!j) {
    snprintf(why, why_size, "no job %" PRIu64, id);
    return NULL;
  }
  int exr = strcmp(kind, "exr") == 0;
  if (exr ? !j->has_result : !j->has_preview) {
    snprintf(why, why_size, "job %" PRIu64 " is %s: %s", id, cv__job_state_names[j->state],
             exr ? "its result is written when it is done"
                 : "the preview comes with its first analysed pass");
    return NULL;
  }
  cv__job_path(j, exr ? "result.exr" : "preview.png", path, sizeof path);
  return path;
}

uint64_t cv_jobs_find_unfinished(const cv_jobs *js, const cv_job_spec *spec) {
  json_t *want = cv_job_spec_to_json(spec);
  uint64_t found = 0;
  for (size_t i = 0; want && !found && i < js->num_jobs; i++) {
    const job *j = js->jobs[i];
    if (cv__job_finished(j)) continue;
    json_t *have = cv_job_spec_to_json(&j->spec);
    if (have && json_equal(have, want)) found = j->id;
    json_decref(have);
  }
  json_decref(want);
  return found;
}

int cv_jobs_active(const cv_jobs *js, uint64_t id) {
  const job *j = cv__job_find(js, id);
  return j && !cv__job_finished(j);
}

void cv_jobs_get_totals(const cv_jobs *js, cv_jobs_totals *out) {
  memset(out, 0, sizeof *out);
  out->jobs = js->num_jobs;
  for (size_t i = 0; i < js->num_jobs; i++) {
    const job *j = js->jobs[i];
    out->active += !cv__job_finished(j);
    out->done += j->state == JOB_DONE;
    out->failed += j->state == JOB_FAILED;
    out->cancelled += j->state == JOB_CANCELLED;
  }
  out->passes_analysed = js->passes_analysed;
  out->units_recorded = js->units_recorded;
}
