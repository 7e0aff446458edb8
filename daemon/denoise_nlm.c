/* denoise_nlm.c: placeholder until the nlm denoiser lands. */
#include "denoise_impl.h"
#include <stdlib.h>
static void *create(void) { return malloc(1); }
static int set_param(void *s, const char *name, double v, cv_error *err) {
  (void)s; (void)v;
  return cv_error_set(err, CV_EINVAL, NULL, 0, "unknown parameter '%s'", name);
}
static int commit(void *s, const cv_denoise_guides *g, int threads, cv_error *err) {
  (void)s; (void)g; (void)threads;
  return cv_error_set(err, CV_EUNSUPPORTED, NULL, 0, "the nlm denoiser is not built yet");
}
static int execute(void *s, const float *c, float *o, int threads) {
  (void)s; (void)c; (void)o; (void)threads;
  return CV_EUNSUPPORTED;
}
static void destroy(void *s) { free(s); }
const cv__denoiser_impl cv__denoiser_nlm = {"nlm", create, set_param, commit, execute, destroy};
