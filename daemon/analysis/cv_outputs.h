/* cv_outputs.h: the files a render ends with, the same from `converge
 * render` and from the farm: the EXR (denoised R,G,B, the noisy colour,
 * the error map, the features, the estimate as attributes), the JSON
 * report, and the sRGB PNG preview of the denoised colour. Every file is
 * written to a temporary name and renamed, so a reader never sees half of
 * one. */
#ifndef CV_OUTPUTS_H
#define CV_OUTPUTS_H

#include "cv_analysis.h"
#include "cv_error.h"
#include "cv_film.h"
#include "cv_image.h"
#include "cv_pass_loop.h"

#include <jansson.h>

/* The film with the analysis' outputs and the attributes in extra
 * (borrowed, may be NULL) plus the estimate's. */
int cv_outputs_write_exr(const char *path, const cv_film *film, const cv_analysis *analysis,
                         const cv_image *extra, cv_error *err);

/* The attributes every render's EXR carries beside the estimate's: scene,
 * spp, seed, max_depth, rejected samples (of m), goal and stop reason (of
 * loop). attrs is new (a 1x1 image holding only attributes). */
int cv_outputs_render_attributes(cv_image *attrs, const char *scene, uint64_t seed, int max_depth,
                                 const cv_moments *m, const cv_pass_loop *loop);

/* The report (taken: its reference is dropped whatever happens). */
int cv_outputs_write_report(const char *path, json_t *report, cv_error *err);

/* The denoised colour of the analysis as an 8-bit sRGB PNG. */
int cv_outputs_write_preview(const char *path, const cv_film *film, const cv_analysis *analysis,
                             cv_error *err);

#endif
