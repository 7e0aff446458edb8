/* result.c: the files a render ends with (result.h). */
#include "result.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

void cv__format_estimate(const cv_estimator *e, char *buf, size_t size) {
  double se, se95, se99;
  double relmse = cv_estimator_relmse(e, &se);
  double p95 = cv_estimator_percentile(e, 0.95, &se95);
  double p99 = cv_estimator_percentile(e, 0.99, &se99);
  snprintf(buf, size,
           "relMSE %.3e +- %.1e, p95 %.3e +- %.1e, p99 %.3e +- %.1e (%zu blocks, %zu outliers)",
           relmse, se, p95, se95, p99, se99, cv_estimator_blocks(e), cv_estimator_outliers(e));
}

int cv__write_result_exr(const char *cmd, const char *path, const cv_film *film,
                         const cv_analysis *analysis, const cv_image *extra) {
  const cv_estimator *e = cv_analysis_estimator(analysis);
  cv_film_outputs outputs = {cv_analysis_denoised(analysis), cv_estimator_error_map(e)};
  cv_image img;
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  int rc = cv_image_from_film(&img, film, &outputs, &err);
  if (rc) {
    fprintf(stderr, "%s: %s\n", cmd, cv_error_format(&err, buf, sizeof buf));
    return 1;
  }
  for (int i = 0; extra && i < extra->num_attributes && rc == CV_OK; i++)
    rc = cv_image_set_attribute(&img, extra->attributes[i].name, extra->attributes[i].value);
  char value[256];
  double se;
  if (rc == CV_OK)
    rc = cv_image_set_attribute(&img, "converge:denoiser", cv_analysis_denoiser_name(analysis));
  snprintf(value, sizeof value, "%.6e", cv_estimator_relmse(e, &se));
  if (rc == CV_OK) rc = cv_image_set_attribute(&img, "converge:estimated_relmse", value);
  snprintf(value, sizeof value, "%.3e", se);
  if (rc == CV_OK) rc = cv_image_set_attribute(&img, "converge:estimated_relmse_se", value);
  snprintf(value, sizeof value, "%.6e", cv_estimator_percentile(e, 0.95, NULL));
  if (rc == CV_OK) rc = cv_image_set_attribute(&img, "converge:estimated_p95", value);
  snprintf(value, sizeof value, "%.6e", cv_estimator_percentile(e, 0.99, NULL));
  if (rc == CV_OK) rc = cv_image_set_attribute(&img, "converge:estimated_p99", value);
  if (rc) {
    fprintf(stderr, "%s: too many or too long attributes for %s\n", cmd, path);
    cv_image_free(&img);
    return 1;
  }
  cv_error_clear(&err);
  rc = cv_exr_write(path, &img, &err);
  cv_image_free(&img);
  if (rc) {
    fprintf(stderr, "%s: %s\n", cmd, cv_error_format(&err, buf, sizeof buf));
    return 1;
  }
  return 0;
}

int cv__write_report(const char *cmd, const char *path, json_t *report) {
  if (!report) {
    fprintf(stderr, "%s: out of memory for the report\n", cmd);
    return 1;
  }
  int rc = 0;
  if (!path) {
    rc = json_dumpf(report, stdout, JSON_INDENT(2) | JSON_REAL_PRECISION(6)) ? 1 : 0;
    fputc('\n', stdout);
  } else {
    /* Temp file and rename, as the EXR: a reader never sees half a report. */
    size_t len = strlen(path) + 8;
    char *tmp = malloc(len);
    if (!tmp) rc = 1;
    if (tmp) snprintf(tmp, len, "%s.tmp", path);
    if (tmp && json_dump_file(report, tmp, JSON_INDENT(2) | JSON_REAL_PRECISION(6)) != 0) rc = 1;
    if (tmp && rc == 0 && rename(tmp, path) != 0) rc = 1;
    if (rc && tmp) remove(tmp);
    free(tmp);
    if (rc) fprintf(stderr, "%s: cannot write the report %s\n", cmd, path);
  }
  json_decref(report);
  return rc;
}

char *cv__report_path_for(const char *exr_path) {
  size_t len = strlen(exr_path);
  size_t stem = len >= 4 && strcasecmp(exr_path + len - 4, ".exr") == 0 ? len - 4 : len;
  char *out = malloc(stem + 6);
  if (!out) return NULL;
  memcpy(out, exr_path, stem);
  memcpy(out + stem, ".json", 6);
  return out;
}
