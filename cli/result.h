/* result.h: what every render (and `converge estimate`) writes: the EXR
 * with the denoised colour, the noisy one, the error map and attributes,
 * and the JSON report beside it or on stdout. */
#ifndef CV_RESULT_H
#define CV_RESULT_H

#include "cv_image.h"
#include "cv_report.h"

/* Writes the film with outputs (denoised, error map from the analysis) and
 * the attributes in `extra` (borrowed) plus the estimate's. Returns 0 or 1
 * (message printed, prefixed with cmd). */
int cv__write_result_exr(const char *cmd, const char *path, const cv_film *film,
                         const cv_analysis *analysis, const cv_image *extra);

/* The report as JSON into path, or on stdout when path is NULL. Takes the
 * report reference. Returns 0 or 1 (message printed). */
int cv__write_report(const char *cmd, const char *path, json_t *report);

/* OUT.exr -> OUT.json (a new string, free()). */
char *cv__report_path_for(const char *exr_path);

/* One line: "relMSE 1.2e-03 +- 4e-05, p95 ... (N blocks, M outliers)". */
void cv__format_estimate(const cv_estimator *e, char *buf, size_t size);

#endif
