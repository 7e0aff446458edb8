/* goal.c: parsing and checking error goals (cv_goal.h). */
#include "cv_goal.h"

#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_SPP 16777216.0
#define MAX_SECONDS (365.0 * 86400.0)

const char *cv_stop_reason_name(cv_stop_reason r) {
  switch (r) {
    case CV_STOP_RUNNING:
      return "running";
    case CV_STOP_GOAL_MET:
      return "goal met";
    case CV_STOP_SAMPLE_CAP:
      return "sample cap";
    case CV_STOP_TIME_CAP:
      return "time cap";
    case CV_STOP_CANCELLED:
      return "cancelled";
  }
  return "unknown";
}

int cv_goal_validate(const cv_goal *g, cv_error *err) {
  if (!g) return cv_error_set(err, CV_EINVAL, NULL, 0, "goal: none given");
  if (g->metric != CV_GOAL_SPP && !(g->max > 0.0 && isfinite(g->max)))
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "goal: the error bound must be a positive number, got %g", g->max);
  if (g->metric == CV_GOAL_PERCENTILE && !(g->p > 0.0 && g->p < 1.0))
    return cv_error_set(err, CV_EINVAL, NULL, 0, "goal: the percentile must be in (0, 100), got %g",
                        100.0 * g->p);
  if (g->metric == CV_GOAL_SPP && g->max_spp == 0)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "goal: a fixed-sample render needs a sample count");
  if ((double)g->max_spp > MAX_SPP)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "goal: max_spp %u is above %.0f", g->max_spp,
                        MAX_SPP);
  if (!(g->max_seconds >= 0.0 && g->max_seconds <= MAX_SECONDS))
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "goal: max_seconds must be in [0, %.0f] (0 = no cap), got %g", MAX_SECONDS,
                        g->max_seconds);
  return CV_OK;
}

/* A whole-string positive finite number. */
static int parse_number(const char *text, double *out) {
  char *end = NULL;
  if (!text || !*text) return -1;
  double v = strtod(text, &end);
  if (end == text || *end || !isfinite(v)) return -1;
  *out = v;
  return 0;
}

int cv_goal_parse(const char *text, cv_goal *g, cv_error *err) {
  if (!text || !g) return cv_error_set(err, CV_EINVAL, NULL, 0, "goal: none given");
  const char *eq = strchr(text, '=');
  if (!eq)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "goal '%s' must be METRIC=BOUND: relmse=0.002 or p95=0.01", text);
  size_t len = (size_t)(eq - text);
  cv_goal parsed = *g;
  if (len == 6 && strncmp(text, "relmse", 6) == 0) {
    parsed.metric = CV_GOAL_RELMSE;
    parsed.p = 0.0;
  } else if (len >= 2 && text[0] == 'p') {
    char pct[32];
    double percent;
    if (len - 1 >= sizeof pct)
      return cv_error_set(err, CV_EINVAL, NULL, 0, "goal '%s': percentile too long", text);
    memcpy(pct, text + 1, len - 1);
    pct[len - 1] = '\0';
    if (parse_number(pct, &percent) || !(percent > 0.0 && percent < 100.0))
      return cv_error_set(err, CV_EINVAL, NULL, 0,
                          "goal '%s': the percentile after 'p' must be a number in (0, 100)", text);
    parsed.metric = CV_GOAL_PERCENTILE;
    parsed.p = percent / 100.0;
  } else {
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "goal '%s': unknown metric '%.*s' (relmse, or pNN such as p95)", text,
                        (int)len, text);
  }
  if (parse_number(eq + 1, &parsed.max) || !(parsed.max > 0.0))
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "goal '%s': the bound after '=' must be a positive number", text);
  int rc = cv_goal_validate(&parsed, err);
  if (rc == CV_OK) *g = parsed;
  return rc;
}

int cv_goal_parse_json(const char *json, cv_goal *g, cv_error *err) {
  if (!json || !g) return cv_error_set(err, CV_EINVAL, NULL, 0, "goal: none given");
  json_error_t jerr;
  json_t *root = json_loads(json, JSON_REJECT_DUPLICATES, &jerr);
  if (!root)
    return cv_error_set(err, CV_EPARSE, "goal", jerr.line, "%s (column %d)", jerr.text,
                        jerr.column);
  int rc = CV_OK;
  cv_goal parsed = {0};
  const char *key;
  json_t *value;
  if (!json_is_object(root)) {
    rc = cv_error_set(err, CV_EPARSE, "goal", 0, "the goal must be a JSON object");
    goto done;
  }
  json_object_foreach(root, key, value) {
    if (strcmp(key, "metric") == 0) {
      const char *m = json_string_value(value);
      if (m && strcmp(m, "relmse") == 0)
        parsed.metric = CV_GOAL_RELMSE;
      else if (m && strcmp(m, "percentile") == 0)
        parsed.metric = CV_GOAL_PERCENTILE;
      else {
        rc = cv_error_set(err, CV_EINVAL, "goal", 0,
                          "\"metric\" must be \"relmse\" or \"percentile\"");
        goto done;
      }
    } else if (strcmp(key, "p") == 0 || strcmp(key, "max") == 0 ||
               strcmp(key, "max_seconds") == 0) {
      if (!json_is_number(value)) {
        rc = cv_error_set(err, CV_EINVAL, "goal", 0, "\"%s\" must be a number", key);
        goto done;
      }
      double v = json_number_value(value);
      if (key[0] == 'p')
        parsed.p = v;
      else if (strcmp(key, "max") == 0)
        parsed.max = v;
      else
        parsed.max_seconds = v;
    } else if (strcmp(key, "max_spp") == 0) {
      json_int_t v = json_integer_value(value);
      if (!json_is_integer(value) || v < 1 || (double)v > MAX_SPP) {
        rc = cv_error_set(err, CV_EINVAL, "goal", 0,
                          "\"max_spp\" must be a whole number in [1, %.0f]", MAX_SPP);
        goto done;
      }
      parsed.max_spp = (uint32_t)v;
    } else {
      rc = cv_error_set(err, CV_EINVAL, "goal", 0,
                        "unknown field \"%s\" (metric, p, max, max_spp, max_seconds)", key);
      goto done;
    }
  }
  if (!json_object_get(root, "metric") || !json_object_get(root, "max")) {
    rc = cv_error_set(err, CV_EINVAL, "goal", 0, "the goal needs \"metric\" and \"max\"");
    goto done;
  }
  if (parsed.metric == CV_GOAL_PERCENTILE && !json_object_get(root, "p")) {
    rc = cv_error_set(err, CV_EINVAL, "goal", 0, "a percentile goal needs \"p\" in (0, 1)");
    goto done;
  }
  if (parsed.metric == CV_GOAL_RELMSE && json_object_get(root, "p")) {
    rc = cv_error_set(err, CV_EINVAL, "goal", 0, "\"p\" belongs to a percentile goal only");
    goto done;
  }
  rc = cv_goal_validate(&parsed, err);
  if (rc == CV_OK) *g = parsed;
done:
  json_decref(root);
  return rc;
}

void cv_goal_format(const cv_goal *g, char *buf, size_t size) {
  if (!buf || size == 0) return;
  int len;
  if (g->metric == CV_GOAL_RELMSE)
    len = snprintf(buf, size, "relmse<=%g", g->max);
  else if (g->metric == CV_GOAL_PERCENTILE)
    len = snprintf(buf, size, "p%g<=%g", 100.0 * g->p, g->max);
  else
    len = snprintf(buf, size, "%u spp", g->max_spp);
  if (len < 0 || (size_t)len >= size) return;
  if (g->metric != CV_GOAL_SPP && g->max_spp)
    len += snprintf(buf + len, size - (size_t)len, ", max %u spp", g->max_spp);
  if (len >= 0 && (size_t)len < size && g->max_seconds > 0.0)
    snprintf(buf + len, size - (size_t)len, ", max %g s", g->max_seconds);
}
