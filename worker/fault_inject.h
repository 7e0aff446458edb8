/* fault_inject.h: a test hook of converge-worker (internal, cv__ names), so
 * a test can check the farm's handling of NaN and Inf samples through a
 * real worker: with CONVERGE_WORKER_INJECT_NONFINITE=N in its environment
 * (read once at start, logged), every unit the worker renders carries 3N
 * non-finite samples (N NaN, N +Inf, N -Inf) in place of rendered ones,
 * added with cv_pixel_add_sample as the renderer adds its own, so the real
 * rejection path counts them. Off unless set; never for production. */
#ifndef CV_FAULT_INJECT_H
#define CV_FAULT_INJECT_H

#include "cv_render.h"

#define CV__INJECT_NONFINITE_ENV "CONVERGE_WORKER_INJECT_NONFINITE"
#define CV__INJECT_NONFINITE_MAX 1000 /* N, per kind and unit */

/* Replaces samples of m, a unit's tile just rendered with samples
 * [s0, s1) of settings on scene (both borrowed): bad sample j (0 <= j < 3n)
 * is sample s0 + j / pixels of tile pixel j % pixels, re-rendering the
 * rest of that pixel's range, so each pixel still has s1 - s0 samples in
 * all (the coordinator checks that) and keeps at least one rendered one.
 * Returns how many were injected: 3n, or fewer when the tile has no room
 * (pixels x (s1 - s0 - 1) samples); or a negative CV_E code (CV_ENOMEM, or
 * cv_render_tile's). */
int cv__inject_nonfinite(const cv_scene *scene, const cv_render_settings *settings, uint32_t s0,
                         uint32_t s1, cv_moments *m, int n);

#endif
