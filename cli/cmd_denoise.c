/* cmd_denoise.c: `converge denoise`: read an EXR in the renderer's channel
 * layout, run one of the built-in denoisers on it, and write every input
 * channel back with R,G,B replaced by the denoised colour and the noisy
 * colour kept in noisy.R/G/B (so a denoised file can be denoised again, or
 * compared with its input, without the original). */
#include "args.h"
#include "commands.h"
#include "cv_denoise.h"
#include "cv_image.h"
#include "progress.h"

#include <getopt.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char cmd_name[] = "converge denoise";

static void denoise_usage(FILE *out) {
  fprintf(out,
          "usage: converge denoise IN.exr -o OUT.exr [options]\n"
          "\n"
          "IN.exr holds the renderer's channels: the noisy colour (noisy.R/G/B if\n"
          "present, else R,G,B), variance.R/G/B, albedo.R/G/B, normal.X/Y/Z and depth.Z,\n"
          "and, if present, the feature variances albedoVariance.R/G/B,\n"
          "normalVariance.X/Y/Z and depthVariance.Z (they let the denoiser prefilter\n"
          "noisy features).\n"
          "OUT.exr gets every input channel but error.Y, noisy.R/G/B = the noisy colour,\n"
          "R,G,B = the denoised colour, and the attribute converge:denoiser.\n"
          "\n"
          "  -o, --output FILE      output OpenEXR file (required)\n"
          "  --denoiser NAME        which denoiser (default: the first listed below)\n"
          "  --threads N            threads (default 0: all cores)\n"
          "  --param NAME=VALUE     a numeric parameter of the denoiser (repeatable)\n"
          "  -q, --quiet            no summary line\n"
          "\n"
          "denoisers:");
  for (const char *const *n = cv_denoiser_names(); *n; n++) fprintf(out, " %s", *n);
  fprintf(out, "\n");
}

typedef struct denoise_args {
  const char *input;
  const char *output;
  const char *denoiser; /* NULL = the default */
  int threads;
  int quiet;
  cv__param_list params;
} denoise_args;

enum { OPT_DENOISER = 256, OPT_THREADS, OPT_PARAM };

/* Returns 0 to go on, -1 after --help, or the exit code to stop with. */
static int parse_args(int argc, char **argv, denoise_args *a) {
  static const struct option options[] = {
      {"output", required_argument, 0, 'o'},
      {"denoiser", required_argument, 0, OPT_DENOISER},
      {"threads", required_argument, 0, OPT_THREADS},
      {"param", required_argument, 0, OPT_PARAM},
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
      case 'q':
        a->quiet = 1;
        break;
      case 'h':
        denoise_usage(stdout);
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
  if (!a->output) {
    fprintf(stderr, "%s: -o OUT.exr is required\n", cmd_name);
    return 2;
  }
  return 0;
}

static const char *const rgb_names[] = {"R", "G", "B"};
static const char *const noisy_names[] = {"noisy.R", "noisy.G", "noisy.B"};

/* The output image: every input channel except the colour ones, then the
 * noisy and the denoised colour; the input's attributes plus the
 * denoiser's. out is new on success. Returns 0 or 1 (message printed). */
static int build_output(const cv_image *in, const denoise_args *a, const char *denoiser,
                        const cv_film *film, const float *denoised_color, cv_image *out) {
  if (cv_image_init(out, in->width, in->height)) return 1;
  size_t n = (size_t)in->width * (size_t)in->height;
  for (int i = 0; i < in->num_channels; i++) {
    const char *name = in->channels[i].name;
    int colour = 0;
    for (int c = 0; c < 3; c++)
      if (strcmp(name, rgb_names[c]) == 0 || strcmp(name, noisy_names[c]) == 0) colour = 1;
    /* A render's error map describes its own denoised colour, not ours. */
    if (colour || strcmp(name, "error.Y") == 0) continue;
    float *plane = cv_image_add_channel(out, name);
    if (!plane) goto no_channel;
    memcpy(plane, in->channels[i].data, n * sizeof *plane);
  }
  for (int c = 0; c < 3; c++) {
    float *noisy = cv_image_add_channel(out, noisy_names[c]);
    float *denoised = cv_image_add_channel(out, rgb_names[c]);
    if (!noisy || !denoised) goto no_channel;
    for (size_t i = 0; i < n; i++) {
      noisy[i] = film->color[i * 3 + (size_t)c];
      denoised[i] = denoised_color[i * 3 + (size_t)c];
    }
  }
  for (int i = 0; i < in->num_attributes; i++)
    if (cv_image_set_attribute(out, in->attributes[i].name, in->attributes[i].value))
      goto no_attribute;
  if (cv_image_set_attribute(out, "converge:denoiser", denoiser)) goto no_attribute;
  if (a->params.count > 0) {
    /* "name=value ..." with %.17g, so the run can be repeated exactly. */
    char text[sizeof out->attributes[0].value];
    size_t len = 0;
    text[0] = '\0';
    for (int i = 0; i < a->params.count && len < sizeof text; i++)
      len += (size_t)snprintf(text + len, sizeof text - len, "%s%s=%.17g", i ? " " : "",
                              a->params.items[i].name, a->params.items[i].value);
    if (len >= sizeof text || cv_image_set_attribute(out, "converge:denoiser_params", text))
      goto no_attribute;
  }
  return 0;
no_channel:
  fprintf(stderr, "%s: cannot add the output channels (out of memory, or %s already has %d)\n",
          cmd_name, a->input, CV_IMAGE_MAX_CHANNELS);
  cv_image_free(out);
  return 1;
no_attribute:
  fprintf(stderr, "%s: too many or too long attributes for the output (from %s)\n", cmd_name,
          a->input);
  cv_image_free(out);
  return 1;
}

static int set_denoiser_param(void *d, const char *name, double value, cv_error *err) {
  return cv_denoiser_set_param(d, name, value, err);
}

int cv_cmd_denoise(int argc, char **argv) {
  denoise_args a;
  int rc = parse_args(argc, argv, &a);
  if (rc) return rc < 0 ? 0 : rc;

  char buf[CV_ERROR_MESSAGE_MAX + 300];
  cv_error err = {0};
  /* Usage errors (a wrong name or parameter) first, before reading a file. */
  cv_denoiser *d = NULL;
  if (cv_denoiser_new(a.denoiser, &d, &err)) {
    fprintf(stderr, "%s: %s\n", cmd_name, cv_error_format(&err, buf, sizeof buf));
    return err.code == CV_ENOMEM ? 1 : 2;
  }
  cv_denoiser_set_threads(d, a.threads);
  if (cv__param_list_apply(cmd_name, &a.params, set_denoiser_param, d)) {
    cv_denoiser_release(d);
    return 2;
  }
  const char *name = cv_denoiser_name(d);

  double t0 = cv_now();
  cv_image in;
  cv_error_clear(&err);
  if (cv_exr_read(a.input, &in, &err)) {
    fprintf(stderr, "%s: %s\n", cmd_name, cv_error_format(&err, buf, sizeof buf));
    cv_denoiser_release(d);
    return 1;
  }
  cv_film film;
  float *denoised = NULL;
  cv_error_clear(&err);
  if (cv_film_from_image(&film, &in, a.input, &err)) {
    fprintf(stderr, "%s: %s\n", cmd_name, cv_error_format(&err, buf, sizeof buf));
    cv_image_free(&in);
    cv_denoiser_release(d);
    return 1;
  }
  denoised = malloc(cv_film_pixels(&film) * 3 * sizeof *denoised);
  if (!denoised) {
    fprintf(stderr, "%s: out of memory for a %dx%d image\n", cmd_name, in.width, in.height);
    cv_film_free(&film);
    cv_image_free(&in);
    cv_denoiser_release(d);
    return 1;
  }
  cv_denoise_guides g = cv_denoise_guides_of_film(&film);
  double t1 = cv_now();
  cv_error_clear(&err);
  rc = cv_denoiser_commit(d, &g, &err);
  double t2 = cv_now();
  if (rc) {
    fprintf(stderr, "%s: %s: %s\n", cmd_name, a.input, cv_error_format(&err, buf, sizeof buf));
  } else {
    rc = cv_denoiser_execute(d, film.color, denoised);
    if (rc)
      fprintf(stderr, "%s: %s: the %s denoiser failed: %s\n", cmd_name, a.input, name,
              cv_strerror(rc));
  }
  double t3 = cv_now();
  cv_image out;
  if (rc == 0 && (rc = build_output(&in, &a, name, &film, denoised, &out)) == 0) {
    cv_error_clear(&err);
    rc = cv_exr_write(a.output, &out, &err);
    if (rc) fprintf(stderr, "%s: %s\n", cmd_name, cv_error_format(&err, buf, sizeof buf));
    cv_image_free(&out);
  }
  if (rc == 0 && !a.quiet) {
    double mp = (double)in.width * in.height * 1e-6;
    fprintf(stderr,
            "converge: denoised %s (%dx%d) with %s: read %.3f s, commit %.3f s, execute %.3f s "
            "(%.0f ms/MP); wrote %s\n",
            a.input, in.width, in.height, name, t1 - t0, t2 - t1, t3 - t2,
            mp > 0.0 ? (t3 - t1) * 1e3 / mp : 0.0, a.output);
  }
  free(denoised);
  cv_film_free(&film);
  cv_image_free(&in);
  cv_denoiser_release(d);
  return rc ? 1 : 0;
}
