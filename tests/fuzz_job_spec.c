/* fuzz_job_spec.c: libFuzzer target for the job parser (daemon/cv_job_spec.h)
 * on what reaches the daemon as the body of POST /api/jobs. The input is
 * the body, at most the API's 64 KiB. A finding is a crash, a sanitizer
 * report (a leak included), or a normal form that is not one: when the
 * body parses, its normal form (cv_job_spec_to_json, dumped as the store
 * keeps it: compact, sorted keys) must parse again, give the very same
 * text, and say the same scene options to the workers, since a restarted
 * daemon rebuilds its jobs from that text. A refusal must carry its code
 * and a message. Built only with -Dfuzzers=true (clang);
 * tests/run_fuzzer.sh runs it for a bounded time on the kept corpus
 * tests/data/fuzz/job_spec. */
#include "cv_job_spec.h"
#include "cv_wire.h"

#include <jansson.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define BODY_MAX (64 * 1024) /* HTTP_API.md: a larger body is 413, never parsed */

#define CHECK(c)                \
  do {                          \
    if (!(c)) __builtin_trap(); \
  } while (0)

/* The spec's normal form as text (new), as jobs.c stores it. */
static char *normal_text(const cv_job_spec *spec) {
  json_t *o = cv_job_spec_to_json(spec);
  CHECK(o);
  char *text = json_dumps(o, JSON_COMPACT | JSON_SORT_KEYS);
  json_decref(o);
  CHECK(text);
  return text;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size > BODY_MAX) return 0;
  cv_job_spec a, b;
  cv_error err = {0};
  int rc = cv_job_spec_parse((const char *)data, size, &a, &err);
  if (rc) {
    CHECK(rc < 0 && err.code == rc && err.message[0]);
    return 0;
  }
  CHECK(a.scene[0] && a.goal.max_spp >= 1 && a.goal.max_spp <= CV_WIRE_MAX_SPP);
  char *first = normal_text(&a);
  cv_error err2 = {0};
  CHECK(cv_job_spec_parse(first, strlen(first), &b, &err2) == CV_OK);
  char *second = normal_text(&b);
  CHECK(strcmp(first, second) == 0);
  char oa[CV_WIRE_OPTIONS_MAX + 1], ob[CV_WIRE_OPTIONS_MAX + 1];
  int ra = cv_job_spec_scene_options(&a, oa, sizeof oa, NULL);
  CHECK(ra == cv_job_spec_scene_options(&b, ob, sizeof ob, NULL));
  if (ra == CV_OK) CHECK(strcmp(oa, ob) == 0);
  free(first);
  free(second);
  return 0;
}
