/* result.c: the files a render ends with (result.h). */
#include "result.h"

#include "cv_outputs.h"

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
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  if (cv_outputs_write_exr(path, film, analysis, extra, &err) == CV_OK) return 0;
  fprintf(stderr, "%s: %s\n", cmd, cv_error_format(&err, buf, sizeof buf));
  return 1;
}

int cv__write_report(const char *cmd, const char *path, json_t *report) {
  if (!report) {
    fprintf(stderr, "%s: out of memory for the report\n", cmd);
    return 1;
  }
  if (!path) {
    int rc = json_dumpf(report, stdout, JSON_INDENT(2) | JSON_REAL_PRECISION(6)) ? 1 : 0;
    fputc('\n', stdout);
    json_decref(report);
    return rc;
  }
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  if (cv_outputs_write_report(path, report, &err) == CV_OK) return 0;
  fprintf(stderr, "%s: %s\n", cmd, cv_error_format(&err, buf, sizeof buf));
  return 1;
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
