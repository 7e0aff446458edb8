/* outputs.c: a render's result files (cv_outputs.h). */
#include "cv_outputs.h"

#include "cv_files.h"

#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* The estimate's attributes, the ones every result file carries. */
static int estimate_attributes(cv_image *img, const cv_analysis *analysis) {
  const cv_estimator *e = cv_analysis_estimator(analysis);
  char value[256];
  double se;
  int rc = cv_image_set_attribute(img, "converge:denoiser", cv_analysis_denoiser_name(analysis));
  snprintf(value, sizeof value, "%.6e", cv_estimator_relmse(e, &se));
  if (rc == CV_OK) rc = cv_image_set_attribute(img, "converge:estimated_relmse", value);
  snprintf(value, sizeof value, "%.3e", se);
  if (rc == CV_OK) rc = cv_image_set_attribute(img, "converge:estimated_relmse_se", value);
  snprintf(value, sizeof value, "%.6e", cv_estimator_percentile(e, 0.95, NULL));
  if (rc == CV_OK) rc = cv_image_set_attribute(img, "converge:estimated_p95", value);
  snprintf(value, sizeof value, "%.6e", cv_estimator_percentile(e, 0.99, NULL));
  if (rc == CV_OK) rc = cv_image_set_attribute(img, "converge:estimated_p99", value);
  return rc;
}

int cv_outputs_write_exr(const char *path, const cv_film *film, const cv_analysis *analysis,
                         const cv_image *extra, cv_error *err) {
  const cv_estimator *e = cv_analysis_estimator(analysis);
  cv_film_outputs outputs = {cv_analysis_denoised(analysis), cv_estimator_error_map(e)};
  cv_image img;
  int rc = cv_image_from_film(&img, film, &outputs, err);
  if (rc) return rc;
  for (int i = 0; extra && i < extra->num_attributes && rc == CV_OK; i++)
    rc = cv_image_set_attribute(&img, extra->attributes[i].name, extra->attributes[i].value);
  if (rc == CV_OK) rc = estimate_attributes(&img, analysis);
  if (rc)
    rc = cv_error_set(err, CV_ELIMIT, path, 0, "too many or too long attributes for the EXR");
  else
    rc = cv_exr_write(path, &img, err);
  cv_image_free(&img);
  return rc;
}

int cv_outputs_render_attributes(cv_image *attrs, const char *scene, uint64_t seed, int max_depth,
                                 const cv_moments *m, const cv_pass_loop *loop) {
  char value[256];
  const cv_pass_record *h;
  size_t n = cv_pass_loop_history(loop, &h);
  int rc = cv_image_init(attrs, 1, 1);
  if (rc == CV_OK) rc = cv_image_set_attribute(attrs, "converge:scene", scene);
  snprintf(value, sizeof value, "%u", n ? h[n - 1].spp : 0);
  if (rc == CV_OK) rc = cv_image_set_attribute(attrs, "converge:spp", value);
  snprintf(value, sizeof value, "%" PRIu64, seed);
  if (rc == CV_OK) rc = cv_image_set_attribute(attrs, "converge:seed", value);
  snprintf(value, sizeof value, "%d", max_depth);
  if (rc == CV_OK) rc = cv_image_set_attribute(attrs, "converge:max_depth", value);
  snprintf(value, sizeof value, "%" PRIu64, cv_moments_rejected(m));
  if (rc == CV_OK) rc = cv_image_set_attribute(attrs, "converge:rejected_samples", value);
  cv_goal_format(cv_pass_loop_goal(loop), value, sizeof value);
  if (rc == CV_OK) rc = cv_image_set_attribute(attrs, "converge:goal", value);
  if (rc == CV_OK)
    rc = cv_image_set_attribute(attrs, "converge:stop_reason",
                                cv_stop_reason_name(cv_pass_loop_stop_reason(loop)));
  return rc;
}

int cv_outputs_write_report(const char *path, json_t *report, cv_error *err) {
  if (!report) return cv_error_set(err, CV_ENOMEM, path, 0, "out of memory for the report");
  size_t len = strlen(path);
  char *tmp = malloc(len + 16);
  int rc = CV_OK;
  if (!tmp) rc = cv_error_set(err, CV_ENOMEM, path, 0, "out of memory for the report");
  if (tmp) snprintf(tmp, len + 16, "%s.tmp.%ld", path, (long)getpid());
  if (tmp && json_dump_file(report, tmp, JSON_INDENT(2) | JSON_REAL_PRECISION(6)) != 0)
    rc = cv_error_set(err, CV_EIO, path, 0, "cannot write the report");
  if (tmp && rc == CV_OK && rename(tmp, path) != 0)
    rc = cv_error_set(err, CV_EIO, path, 0, "cannot rename the report into place");
  if (tmp && rc) remove(tmp);
  if (rc == CV_OK) cv_sync_parent_folder(path);
  free(tmp);
  json_decref(report);
  return rc;
}

int cv_outputs_write_preview(const char *path, const cv_film *film, const cv_analysis *analysis,
                             cv_error *err) {
  const float *rgb = cv_analysis_denoised(analysis);
  if (!film || !rgb) return cv_error_set(err, CV_EINVAL, path, 0, "no analysed image to preview");
  return cv_png_write_srgb(path, film->width, film->height, rgb, 0.0f, err);
}
