/* cmd_estimate.c: `converge estimate`: the error estimator alone, on an EXR
 * with the renderer's channels (ours, or another renderer's written in the
 * same layout): denoise it, estimate the denoised image's error, print the
 * estimate, and optionally write the denoised EXR with its error map. */
#include "args.h"
#include "commands.h"
#include "cv_analysis.h"
#include "cv_image.h"
#include "progress.h"
#include "result.h"

#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char cmd_name[] = "converge estimate";

static void estimate_usage(FILE *out) {
  fprintf(
      out,
      "usage: converge estimate IN.exr [-o OUT.exr] [options]\n"
      "\n"
      "IN.exr holds the renderer's channels (see `converge denoise --help`); the\n"
      "per-pixel sample count spp.Y is used when present. Prints the estimated\n"
      "relMSE and percentiles of the denoised image's relative squared error,\n"
      "each with its standard error.\n"
      "\n"
      "  -o, --output FILE    write the denoised EXR: R,G,B denoised, noisy.R/G/B,\n"
      "                       error.Y (expected RelSE per pixel), and FILE.json beside it\n"
      "  --json               the report (JSON) on stdout instead of FILE.json\n"
      "  --denoiser NAME      which denoiser (default: the first of `converge denoise --help`)\n"
      "  --threads N          threads (default 0: all cores)\n"
      "  --param NAME=VALUE   denoiser.NAME or estimator.NAME (probes, fd_eps, seed,\n"
      "                       min_leaf, split_z, ...), repeatable\n"
      "  -q, --quiet          no summary line\n");
}

typedef struct estimate_args {
  const char *input, *output, *denoiser;
  int threads, quiet, json;
  cv__param_list params;
} estimate_args;

enum { OPT_DENOISER = 256, OPT_THREADS, OPT_PARAM, OPT_JSON };

static int parse_args(int argc, char **argv, estimate_args *a) {
  static const struct option options[] = {
      {"output", required_argument, 0, 'o'},
      {"denoiser", required_argument, 0, OPT_DENOISER},
      {"threads", required_argument, 0, OPT_THREADS},
      {"param", required_argument, 0, OPT_PARAM},
      {"json", no_argument, 0, OPT_JSON},
      {"quiet", no_argument, 0, 'q'},
      {"help", no_argument, 0, 'h'},
      {0, 0, 0, 0},
  };
  memset(a, 0, sizeof *a);
  long long v;
  optind = 1;
  opterr = 0;
  int c;
  while ((c = getopt_long(argc, argv, "o:qh", options, NULL)) != -1) {
    switch (c) {
      case 'o':
        a->output = optarg;
        break;
      case OPT_DENOISER:
        a->denoiser = optarg;
        break;
      case OPT_THREADS:
        if (cv__parse_int(cmd_name, "--threads", optarg, 0, 1024, &v)) return 2;
        a->threads = (int)v;
        break;
      case OPT_PARAM:
        if (cv__param_list_add(cmd_name, &a->params, optarg)) return 2;
        break;
      case OPT_JSON:
        a->json = 1;
        break;
      case 'q':
        a->quiet = 1;
        break;
      case 'h':
        estimate_usage(stdout);
        return -1;
      default:
        fprintf(stderr, "%s: unknown or incomplete option '%s' (see --help)\n", cmd_name,
                argv[optind - 1]);
        return 2;
    }
  }
  if (optind < argc) a->input = argv[optind++];
  if (optind < argc) {
    fprintf(stderr, "%s: unexpected argument '%s' (one input file at a time)\n", cmd_name,
            argv[optind]);
    return 2;
  }
  if (!a->input) {
    fprintf(stderr, "%s: an input IN.exr is required\n", cmd_name);
    return 2;
  }
  return 0;
}

static int set_analysis_param(void *a, const char *name, double value, cv_error *err) {
  return cv_analysis_set_param(a, name, value, err);
}

int cv_cmd_estimate(int argc, char **argv) {
  estimate_args a;
  int rc = parse_args(argc, argv, &a);
  if (rc) return rc < 0 ? 0 : rc;
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  cv_error err = {0};
  cv_analysis *analysis = NULL;
  /* Usage errors (a wrong name or parameter) before reading a file. */
  if (cv_analysis_new(a.denoiser, a.threads, &analysis, &err)) {
    fprintf(stderr, "%s: %s\n", cmd_name, cv_error_format(&err, buf, sizeof buf));
    return err.code == CV_ENOMEM ? 1 : 2;
  }
  if (cv__param_list_apply(cmd_name, &a.params, set_analysis_param, analysis)) {
    cv_analysis_release(analysis);
    return 2;
  }
  cv_image in;
  cv_film film;
  memset(&film, 0, sizeof film);
  cv_error_clear(&err);
  rc = cv_exr_read(a.input, &in, &err);
  if (rc == CV_OK) {
    rc = cv_film_from_image(&film, &in, a.input, &err);
    if (rc) cv_image_free(&in);
  }
  if (rc == CV_OK) {
    rc = cv_analysis_run(analysis, &film, &err);
    if (rc) cv_image_free(&in);
  }
  if (rc) {
    fprintf(stderr, "%s: %s\n", cmd_name, cv_error_format(&err, buf, sizeof buf));
    cv_film_free(&film);
    cv_analysis_release(analysis);
    return 1;
  }
  const cv_estimator *e = cv_analysis_estimator(analysis);
  if (a.output) rc = cv__write_result_exr(cmd_name, a.output, &film, analysis, &in);
  if (rc == 0 && (a.json || a.output)) {
    char *report_path = a.json ? NULL : cv__report_path_for(a.output);
    json_t *report = cv_report_estimate(e);
    if (report) json_object_set_new(report, "input", json_string(a.input));
    rc = (!a.json && !report_path) ? 1 : cv__write_report(cmd_name, report_path, report);
    free(report_path);
  }
  if (rc == 0 && !a.quiet) {
    cv__format_estimate(e, buf, sizeof buf);
    fprintf(stderr, "converge: %s (%dx%d, %s): %s; denoise %.3f s, estimate %.3f s\n", a.input,
            film.width, film.height, cv_analysis_denoiser_name(analysis), buf,
            cv_analysis_denoise_seconds(analysis), cv_analysis_estimate_seconds(analysis));
  }
  cv_image_free(&in);
  cv_film_free(&film);
  cv_analysis_release(analysis);
  return rc ? 1 : 0;
}
