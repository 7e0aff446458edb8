/* test_goal.c: error goals from the CLI form and the job spec's JSON: what
 * is accepted, what each bad input is told. */
#include "cv_goal.h"
#include "cv_test.h"

#include <string.h>

static void expect_bad_text(const char *text, const char *needle) {
  cv_goal g = {0};
  cv_error err = {0};
  ASSERT_EQ(cv_goal_parse(text, &g, &err), CV_EINVAL);
  if (!strstr(err.message, needle))
    CV_FAIL("'%s': message '%s' lacks '%s'", text, err.message, needle);
}

static void expect_bad_json(const char *json, int code, const char *needle) {
  cv_goal g = {0};
  cv_error err = {0};
  ASSERT_EQ(cv_goal_parse_json(json, &g, &err), code);
  if (!strstr(err.message, needle))
    CV_FAIL("%s: message '%s' lacks '%s'", json, err.message, needle);
}

int main(void) {
  cv_goal g = {0};
  cv_error err = {0};
  ASSERT_OK(cv_goal_parse("relmse=0.002", &g, &err));
  ASSERT_EQ(g.metric, CV_GOAL_RELMSE);
  ASSERT_NEAR(g.max, 0.002, 0.0);
  ASSERT_OK(cv_goal_parse("p95=0.01", &g, &err));
  ASSERT_EQ(g.metric, CV_GOAL_PERCENTILE);
  ASSERT_NEAR(g.p, 0.95, 1e-15);
  ASSERT_OK(cv_goal_parse("p99.9=5e-2", &g, &err));
  ASSERT_NEAR(g.p, 0.999, 1e-15);
  char buf[128];
  cv_goal_format(&g, buf, sizeof buf);
  ASSERT_TRUE(strcmp(buf, "p99.9<=0.05") == 0);
  expect_bad_text("relmse", "METRIC=BOUND");
  expect_bad_text("rmse=1", "unknown metric");
  expect_bad_text("p100=0.1", "(0, 100)");
  expect_bad_text("p0=0.1", "(0, 100)");
  expect_bad_text("pxx=0.1", "(0, 100)");
  expect_bad_text("relmse=-1", "positive");
  expect_bad_text("relmse=0.1x", "positive");
  expect_bad_text("relmse=nan", "positive");

  ASSERT_OK(
      cv_goal_parse_json("{\"metric\":\"relmse\",\"max\":0.002,\"max_spp\":4096,"
                         "\"max_seconds\":60}",
                         &g, &err));
  ASSERT_EQ(g.metric, CV_GOAL_RELMSE);
  ASSERT_EQ(g.max_spp, 4096);
  ASSERT_NEAR(g.max_seconds, 60.0, 0.0);
  cv_goal_format(&g, buf, sizeof buf);
  ASSERT_TRUE(strcmp(buf, "relmse<=0.002, max 4096 spp, max 60 s") == 0);
  ASSERT_OK(cv_goal_parse_json("{\"metric\":\"percentile\",\"p\":0.95,\"max\":0.01}", &g, &err));
  ASSERT_EQ(g.metric, CV_GOAL_PERCENTILE);
  ASSERT_EQ(g.max_spp, 0);
  expect_bad_json("{\"metric\":\"relmse\"", CV_EPARSE, "");
  expect_bad_json("[1]", CV_EPARSE, "object");
  expect_bad_json("{\"metric\":\"relmse\",\"max\":0.1,\"colour\":1}", CV_EINVAL,
                  "unknown field \"colour\"");
  expect_bad_json("{\"metric\":\"mse\",\"max\":0.1}", CV_EINVAL, "\"metric\"");
  expect_bad_json("{\"metric\":\"relmse\"}", CV_EINVAL, "\"max\"");
  expect_bad_json("{\"metric\":\"relmse\",\"max\":\"0.1\"}", CV_EINVAL, "number");
  expect_bad_json("{\"metric\":\"relmse\",\"max\":-0.1}", CV_EINVAL, "positive");
  expect_bad_json("{\"metric\":\"percentile\",\"max\":0.1}", CV_EINVAL, "\"p\"");
  expect_bad_json("{\"metric\":\"percentile\",\"p\":1.5,\"max\":0.1}", CV_EINVAL, "(0, 100)");
  expect_bad_json("{\"metric\":\"relmse\",\"p\":0.5,\"max\":0.1}", CV_EINVAL,
                  "percentile goal only");
  expect_bad_json("{\"metric\":\"relmse\",\"max\":0.1,\"max_spp\":-4}", CV_EINVAL, "max_spp");
  expect_bad_json("{\"metric\":\"relmse\",\"max\":0.1,\"max_spp\":1e9}", CV_EINVAL, "max_spp");
  expect_bad_json("{\"metric\":\"relmse\",\"max\":0.1,\"max_seconds\":-1}", CV_EINVAL,
                  "max_seconds");
  expect_bad_json("{\"metric\":\"relmse\",\"max\":0.1,\"metric\":\"relmse\"}", CV_EPARSE, "");
  ASSERT_TRUE(strcmp(cv_stop_reason_name(CV_STOP_GOAL_MET), "goal met") == 0);
  ASSERT_TRUE(strcmp(cv_stop_reason_name(CV_STOP_TIME_CAP), "time cap") == 0);
  printf("test_goal: all passed\n");
  return 0;
}
