/* test_job_spec.c: a job's JSON (cv_job_spec.h) and the daemon's config
 * file (cv_daemon_config.h): defaults filled in, every bad field refused
 * with a message naming it, the normal form parses back to itself (what a
 * restarted daemon rebuilds its jobs from), the workers' scene options. */
#include "cv_daemon_config.h"
#include "cv_job_spec.h"
#include "cv_test.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static int parse(const char *text, cv_job_spec *s, cv_error *err) {
  cv_error_clear(err);
  return cv_job_spec_parse(text, strlen(text), s, err);
}

/* Refused, with needle in the message. */
static void refused(const char *text, const char *needle) {
  cv_job_spec s;
  cv_error err = {0};
  int rc = parse(text, &s, &err);
  if (rc == CV_OK || !strstr(err.message, needle)) {
    fprintf(stderr, "job %s: rc %d, message '%s', expected '%s'\n", text, rc, err.message, needle);
    exit(1);
  }
}

static void round_trip(const char *text) {
  cv_job_spec a, b;
  cv_error err = {0};
  ASSERT_OK(parse(text, &a, &err));
  json_t *ja = cv_job_spec_to_json(&a);
  char *dumped = json_dumps(ja, JSON_COMPACT | JSON_SORT_KEYS);
  ASSERT_OK(parse(dumped, &b, &err));
  json_t *jb = cv_job_spec_to_json(&b);
  ASSERT_TRUE(json_equal(ja, jb));
  ASSERT_EQ(a.goal.metric, b.goal.metric);
  ASSERT_TRUE(a.goal.max == b.goal.max && a.goal.p == b.goal.p);
  ASSERT_EQ(a.goal.max_spp, b.goal.max_spp);
  ASSERT_TRUE(a.goal.max_seconds == b.goal.max_seconds);
  free(dumped);
  json_decref(ja);
  json_decref(jb);
}

static void test_jobs(void) {
  cv_job_spec s;
  cv_error err = {0};
  ASSERT_OK(parse("{\"scene\":\"cornell-box\",\"spp\":32}", &s, &err));
  ASSERT_EQ(s.goal.metric, CV_GOAL_SPP);
  ASSERT_EQ(s.goal.max_spp, 32);
  ASSERT_EQ(s.farm.width, 256);
  ASSERT_EQ(s.farm.pass_spp, 64);
  ASSERT_TRUE(strcmp(s.environment, "auto") == 0);

  ASSERT_OK(
      parse("{\"scene\":\"x\",\"goal\":\"p95=0.01\",\"spp\":4096,\"max_seconds\":60}", &s, &err));
  ASSERT_EQ(s.goal.metric, CV_GOAL_PERCENTILE);
  ASSERT_NEAR(s.goal.p, 0.95, 1e-12);
  ASSERT_EQ(s.goal.max_spp, 4096);
  ASSERT_NEAR(s.goal.max_seconds, 60.0, 0.0);
  /* A goal without a cap gets the protocol's sample bound, not "forever". */
  ASSERT_OK(parse("{\"scene\":\"x\",\"goal\":{\"metric\":\"relmse\",\"max\":0.01}}", &s, &err));
  ASSERT_EQ(s.goal.max_spp, CV_WIRE_MAX_SPP);

  round_trip("{\"scene\":\"cornell-box\",\"spp\":32,\"width\":64,\"height\":48,\"seed\":7}");
  round_trip("{\"scene\":\"x\",\"goal\":\"relmse=0.002\",\"max_seconds\":12.5,\"priority\":-3}");
  round_trip("{\"scene\":\"x\",\"goal\":\"p99.9=0.5\",\"spp\":100,\"environment\":\"sky\"}");
  round_trip(
      "{\"scene\":\"x\",\"spp\":1,\"camera\":{\"index\":2,\"position\":[1,2,3],"
      "\"target\":[0,0.5,0],\"up\":[0,0,1],\"fov\":35}}");

  char options[CV_WIRE_OPTIONS_MAX + 1];
  ASSERT_OK(
      parse("{\"scene\":\"x\",\"spp\":1,\"camera\":{\"position\":[1,2,3],\"target\":[0,0,0]"
            ",\"fov\":40}}",
            &s, &err));
  ASSERT_OK(cv_job_spec_scene_options(&s, options, sizeof options, &err));
  ASSERT_TRUE(strstr(options, "\"camera\":{") && strstr(options, "\"fov\":40"));
  ASSERT_TRUE(strstr(options, "\"position\":[1.0,2.0,3.0]") != NULL);
  ASSERT_EQ(cv_job_spec_scene_options(&s, options, 10, &err), CV_ELIMIT);

  refused("{\"scene\":", "not valid JSON");
  refused("[1]", "JSON object");
  refused("{\"spp\":4}", "'scene'");
  refused("{\"scene\":\"\",\"spp\":4}", "'scene'");
  refused("{\"scene\":\"x\"}", "'spp' or 'goal' is required");
  refused("{\"scene\":\"x\",\"spp\":0}", "'spp' must be");
  refused("{\"scene\":\"x\",\"spp\":4,\"width\":-5}", "'width' must be");
  refused("{\"scene\":\"x\",\"spp\":4,\"height\":100000}", "'height' must be");
  refused("{\"scene\":\"x\",\"spp\":4,\"tile\":4}", "'tile' must be");
  refused("{\"scene\":\"x\",\"spp\":4,\"seed\":1.5}", "'seed' must be");
  refused("{\"scene\":\"x\",\"spp\":4,\"colour\":1}", "unknown field 'colour'");
  refused("{\"scene\":\"x\",\"goal\":\"relmse=0\"}", "");
  refused("{\"scene\":\"x\",\"goal\":7}", "'goal' must be");
  refused("{\"scene\":\"x\",\"goal\":{\"metric\":\"relmse\",\"max\":1,\"max_spp\":8},\"spp\":9}",
          "sample cap once");
  refused("{\"scene\":\"x\",\"spp\":4,\"max_seconds\":5}", "needs a 'goal'");
  refused("{\"scene\":\"x\",\"goal\":\"relmse=0.1\",\"max_seconds\":-1}", "'max_seconds'");
  refused("{\"scene\":\"x\",\"spp\":4,\"camera\":[]}", "'camera' must be an object");
  refused("{\"scene\":\"x\",\"spp\":4,\"camera\":{\"position\":[0,0,0]}}", "both");
  refused("{\"scene\":\"x\",\"spp\":4,\"camera\":{\"fov\":30}}", "both");
  refused("{\"scene\":\"x\",\"spp\":4,\"camera\":{\"position\":[1,1],\"target\":[0,0,0]}}",
          "camera.position");
  refused("{\"scene\":\"x\",\"spp\":4,\"camera\":{\"position\":[0,0,0],\"target\":[0,0,0]}}",
          "equals");
  refused("{\"scene\":\"x\",\"spp\":4,\"camera\":{\"zoom\":2}}", "unknown field 'camera.zoom'");
  /* Bounds hold for the float that is kept (found by fuzz_job_spec): 1e30
   * is accepted and its normal form (1.0000000150e30) parses again; a fov
   * that rounds to 0 or 180 as a float is refused. */
  round_trip(
      "{\"scene\":\"x\",\"spp\":8,\"camera\":{\"position\":[1e30,0,0],"
      "\"target\":[0,2,0],\"fov\":1}}");
  refused(
      "{\"scene\":\"x\",\"spp\":8,\"camera\":{\"position\":[1.0000001e30,0,0],"
      "\"target\":[0,2,0]}}",
      "camera.position");
  refused(
      "{\"scene\":\"x\",\"spp\":4,\"camera\":{\"position\":[0,0,1],\"target\":[0,0,0],"
      "\"fov\":1e-50}}",
      "camera.fov");
  refused(
      "{\"scene\":\"x\",\"spp\":4,\"camera\":{\"position\":[0,0,1],\"target\":[0,0,0],"
      "\"fov\":179.999999}}",
      "camera.fov");
  refused(
      "{\"scene\":\"x\",\"spp\":4,\"camera\":{\"position\":[0,0,1],\"target\":[0,0,0],"
      "\"fov\":1e300}}",
      "camera.fov");
  refused("{\"scene\":\"x\",\"spp\":4,\"environment\":\"moon\"}", "'environment'");
  refused("{\"scene\":\"x\",\"spp\":4,\"spp\":5}", "not valid JSON"); /* duplicate key */
}

static void write_file(const char *path, const char *text) {
  FILE *f = fopen(path, "w");
  ASSERT_TRUE(f != NULL);
  fputs(text, f);
  fclose(f);
}

static void test_config(void) {
  char dir[] = "/tmp/cv-config-XXXXXX", path[256];
  ASSERT_TRUE(mkdtemp(dir) != NULL);
  snprintf(path, sizeof path, "%s/converged.json", dir);
  cv_daemon_config c;
  cv_error err = {0};
  cv_daemon_config_default(&c);
  ASSERT_TRUE(strcmp(c.http, "127.0.0.1:8470") == 0 &&
              strcmp(c.workers_listen, "127.0.0.1:8471") == 0);
  ASSERT_EQ(cv_daemon_config_check(&c, &err), CV_EINVAL); /* no state folder */
  write_file(path,
             "{\"state\":\"/var/lib/converge\",\"http\":\"127.0.0.1:9000\",\"lease_ms\":"
             "20000,\"max_upload_bytes\":1048576,\"denoiser\":\"nlm\"}");
  ASSERT_OK(cv_daemon_config_load(path, &c, &err));
  ASSERT_TRUE(strcmp(c.state, "/var/lib/converge") == 0 && strcmp(c.http, "127.0.0.1:9000") == 0);
  ASSERT_EQ(c.lease_ms, 20000);
  ASSERT_EQ(c.heartbeat_ms, 1000); /* untouched keys keep their defaults */
  ASSERT_EQ(c.max_upload_bytes, 1048576);
  ASSERT_OK(cv_daemon_config_check(&c, &err));
  /* The limits (CONFIG.md): defaults, then each from the file. */
  ASSERT_EQ(c.max_http_connections, 1024);
  ASSERT_EQ(c.max_http_connections_per_ip, 32);
  ASSERT_EQ(c.http_header_timeout_ms, 5000);
  ASSERT_EQ(c.max_job_pixels, 4096 * 4096);
  ASSERT_EQ(c.max_queued_jobs, 64);
  ASSERT_EQ(cv_daemon_config_fds_needed(&c), 2 * 1024 + 1024 + CV_CONFIG_SPARE_FDS);
  write_file(path,
             "{\"max_http_connections\":4096,\"max_http_connections_per_ip\":64,"
             "\"http_header_timeout_ms\":2500,\"max_job_pixels\":268435456,\"max_queued_jobs\":8,"
             "\"max_workers\":16}");
  ASSERT_OK(cv_daemon_config_load(path, &c, &err));
  ASSERT_EQ(c.max_http_connections, 4096);
  ASSERT_EQ(c.max_http_connections_per_ip, 64);
  ASSERT_EQ(c.http_header_timeout_ms, 2500);
  ASSERT_EQ(c.max_job_pixels, 16384ull * 16384);
  ASSERT_EQ(c.max_queued_jobs, 8);
  ASSERT_EQ(c.lease_ms, 20000); /* the earlier file's keys stay */
  ASSERT_OK(cv_daemon_config_check(&c, &err));
  ASSERT_EQ(cv_daemon_config_fds_needed(&c), 2 * 4096 + 16 + CV_CONFIG_SPARE_FDS);
  c.http[0] = '\0'; /* no HTTP API: no HTTP connections to count */
  ASSERT_EQ(cv_daemon_config_fds_needed(&c), 16 + CV_CONFIG_SPARE_FDS);

  const struct {
    const char *text, *needle;
  } bad[] = {
      {"{\"stat\":\"/x\"}", "unknown key \"stat\""},
      {"{\"lease_ms\":\"10\"}", "\"lease_ms\" must be a whole number"},
      {"{\"heartbeat_ms\":5}", "\"heartbeat_ms\" must be"},
      {"{\"http\":7}", "\"http\" must be a string"},
      {"{\"max_http_connections\":0}",
       "\"max_http_connections\" must be a whole number from 1 to 65536"},
      {"{\"max_http_connections_per_ip\":65537}", "\"max_http_connections_per_ip\" must be"},
      {"{\"http_header_timeout_ms\":99}",
       "\"http_header_timeout_ms\" must be a whole number from 100"},
      {"{\"max_job_pixels\":268435457}",
       "\"max_job_pixels\" must be a whole number from 1 to 268435456"},
      {"{\"max_job_pixels\":1.5}", "\"max_job_pixels\" must be"},
      {"{\"max_queued_jobs\":-1}", "\"max_queued_jobs\" must be"},
      {"{\"max_queued_jobs\":1,\"max_queued_jobs\":2}", ""},
      {"[]", "JSON object"},
      {"{\"state\":", ""},
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    cv_daemon_config before = c;
    write_file(path, bad[i].text);
    cv_error_clear(&err);
    ASSERT_TRUE(cv_daemon_config_load(path, &c, &err) != CV_OK);
    ASSERT_TRUE(strstr(err.message, bad[i].needle) != NULL);
    ASSERT_TRUE(strstr(err.source, "converged.json") != NULL);
    ASSERT_TRUE(memcmp(&before, &c, sizeof c) == 0); /* nothing half-applied */
  }
  /* One address may have all the connections (behind a proxy, every client
   * is the proxy), not more. */
  c.max_http_connections_per_ip = c.max_http_connections;
  ASSERT_OK(cv_daemon_config_check(&c, &err));
  c.max_http_connections_per_ip = c.max_http_connections + 1;
  cv_error_clear(&err);
  ASSERT_EQ(cv_daemon_config_check(&c, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message,
                     "max_http_connections_per_ip (4097) must not be above "
                     "max_http_connections (4096)") != NULL);
  c.max_http_connections_per_ip = 64;
  c.lease_ms = c.heartbeat_ms;
  cv_error_clear(&err);
  ASSERT_EQ(cv_daemon_config_check(&c, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "longer than the heartbeat") != NULL);
  remove(path);
  cv_error_clear(&err);
  ASSERT_EQ(cv_daemon_config_load(path, &c, &err), CV_EIO);
  rmdir(dir);
}

int main(void) {
  test_jobs();
  test_config();
  printf("test_job_spec: all passed\n");
  return 0;
}
