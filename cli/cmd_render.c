/* cmd_render.c: `converge render`: load a scene and path-trace it on this
 * machine in passes (cv_pass_loop.h: the coordinator's job loop, driven
 * in-process), to an error goal or a fixed sample count; every render ends
 * with a denoise and an error estimate, written as a multi-channel EXR and
 * a JSON report. */
#include "args.h"
#include "commands.h"
#include "cv_image.h"
#include "cv_outputs.h"
#include "cv_pass_loop.h"
#include "cv_render.h"
#include "progress.h"
#include "result.h"

#include <getopt.h>
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#define MAX_SPP (1u << 24)
#define MAX_SIDE 16384
/* A render holds about 1 KB a pixel at its peak (moments, film, denoiser
 * and estimator buffers: 1 GB at 1024x1024), so a 16384x16384 image would
 * need 270 GB and be killed by the OOM killer on any machine we know, after
 * the scene loaded. The default is the daemon's max_job_pixels (CONFIG.md);
 * --max-pixels raises it on a machine with the memory. */
#define DEFAULT_MAX_PIXELS (4096ll * 4096ll)
#define MAX_MAX_PIXELS ((long long)MAX_SIDE * MAX_SIDE)

static void render_usage(FILE *out) {
  fprintf(out,
          "usage: converge render [SCENE] (--goal GOAL | --spp N) -o OUT.exr [options]\n"
          "\n"
          "SCENE is an .obj (with its .mtl, and an Embree .ecs beside it if any),\n"
          "a .gltf or .glb, or a built-in scene name (default: cornell-box).\n"
          "\n"
          "  --goal GOAL          render in passes until the denoised image's estimated\n"
          "                       error meets GOAL: relmse=0.002 (mean relative MSE) or\n"
          "                       p95=0.01 (95th percentile of the relative squared error)\n"
          "  --spp N              samples per pixel (1..%u): a fixed count, or with\n"
          "                       --goal the sample cap\n"
          "  --max-seconds S      time cap for a goal render\n"
          "  -o, --output FILE    output OpenEXR file (required); the JSON report goes\n"
          "                       beside it (FILE.json)\n"
          "  --json               the report on stdout instead of FILE.json\n"
          "  --denoiser NAME      denoiser (default: the first of `converge denoise --help`)\n"
          "  --param NAME=VALUE   denoiser.NAME or estimator.NAME, repeatable\n"
          "  --width W, --height H  image size (default 512 x 512, max %d)\n"
          "  --max-pixels N       refuse a larger width x height (default %lld, about\n"
          "                       1 KB of memory a pixel)\n"
          "  --seed S             random seed (default 1); same seed, same image\n"
          "  --max-depth D        path vertices, camera hit = 1 (default 8)\n"
          "  --threads N          render threads (default: all cores)\n"
          "  --camera N           use camera N of a file with several (default 0)\n"
          "  --camera-pos X,Y,Z   camera position\n"
          "  --camera-target X,Y,Z  point the camera looks at\n"
          "  --camera-up X,Y,Z    up direction (default: the scene camera's)\n"
          "  --fov DEG            vertical field of view in degrees\n"
          "  --env SPEC           auto (default), none, sky, constant:V or constant:R,G,B,\n"
          "                       or an equirectangular .hdr/.exr map\n"
          "  --strategy S         mis (default), nee or bsdf (for testing the estimators)\n"
          "  -q, --quiet          no progress bar, no summary line\n",
          MAX_SPP, MAX_SIDE, DEFAULT_MAX_PIXELS);
}

static const char cmd_name[] = "converge render";

static int parse_env(const char *text, cv_scene_options *opt) {
  if (strcmp(text, "auto") == 0)
    opt->environment = CV_ENV_AUTO;
  else if (strcmp(text, "none") == 0)
    opt->environment = CV_ENV_NONE;
  else if (strcmp(text, "sky") == 0)
    opt->environment = CV_ENV_SKY;
  else if (strncmp(text, "constant:", 9) == 0) {
    opt->environment = CV_ENV_CONSTANT;
    if (cv__parse_vec3(cmd_name, "--env constant:", text + 9, 1, opt->env_color)) return -1;
    if (opt->env_color[0] < 0 || opt->env_color[1] < 0 || opt->env_color[2] < 0) {
      fprintf(stderr, "converge render: --env constant radiance must be >= 0\n");
      return -1;
    }
  } else {
    opt->environment = CV_ENV_MAP;
    opt->env_path = text;
  }
  return 0;
}

enum {
  OPT_SPP = 256,
  OPT_WIDTH,
  OPT_HEIGHT,
  OPT_SEED,
  OPT_MAX_DEPTH,
  OPT_THREADS,
  OPT_CAMERA,
  OPT_CAMERA_POS,
  OPT_CAMERA_TARGET,
  OPT_CAMERA_UP,
  OPT_FOV,
  OPT_ENV,
  OPT_STRATEGY,
  OPT_GOAL,
  OPT_MAX_SECONDS,
  OPT_JSON,
  OPT_DENOISER,
  OPT_PARAM,
  OPT_MAX_PIXELS,
};

typedef struct render_args {
  const char *scene;
  const char *output;
  long long spp;
  cv_render_settings settings;
  cv_scene_options scene_options;
  int has_pos, has_target, has_up, has_fov, quiet, json;
  float pos[3], target[3], up[3], fov;
  int has_goal;
  cv_goal goal;
  double max_seconds;
  const char *denoiser;
  cv__param_list params;
  long long max_pixels;
} render_args;

/* Returns 0, or the exit code to stop with. */
static int parse_args(int argc, char **argv, render_args *a) {
  static const struct option options[] = {
      {"spp", required_argument, 0, OPT_SPP},
      {"output", required_argument, 0, 'o'},
      {"width", required_argument, 0, OPT_WIDTH},
      {"height", required_argument, 0, OPT_HEIGHT},
      {"max-pixels", required_argument, 0, OPT_MAX_PIXELS},
      {"seed", required_argument, 0, OPT_SEED},
      {"max-depth", required_argument, 0, OPT_MAX_DEPTH},
      {"threads", required_argument, 0, OPT_THREADS},
      {"camera", required_argument, 0, OPT_CAMERA},
      {"camera-pos", required_argument, 0, OPT_CAMERA_POS},
      {"camera-target", required_argument, 0, OPT_CAMERA_TARGET},
      {"camera-up", required_argument, 0, OPT_CAMERA_UP},
      {"fov", required_argument, 0, OPT_FOV},
      {"env", required_argument, 0, OPT_ENV},
      {"strategy", required_argument, 0, OPT_STRATEGY},
      {"goal", required_argument, 0, OPT_GOAL},
      {"max-seconds", required_argument, 0, OPT_MAX_SECONDS},
      {"json", no_argument, 0, OPT_JSON},
      {"denoiser", required_argument, 0, OPT_DENOISER},
      {"param", required_argument, 0, OPT_PARAM},
      {"quiet", no_argument, 0, 'q'},
      {"help", no_argument, 0, 'h'},
      {0, 0, 0, 0},
  };
  memset(a, 0, sizeof *a);
  a->max_pixels = DEFAULT_MAX_PIXELS;
  cv_render_settings_default(&a->settings);
  cv_scene_options_default(&a->scene_options);
  long long v;
  float f3[3];
  optind = 1;
  opterr = 0;
  int c;
  while ((c = getopt_long(argc, argv, "o:qh", options, NULL)) != -1) {
    switch (c) {
      case OPT_SPP:
        if (cv__parse_int(cmd_name, "--spp", optarg, 1, MAX_SPP, &a->spp)) return 2;
        break;
      case 'o':
        a->output = optarg;
        break;
      case OPT_WIDTH:
        if (cv__parse_int(cmd_name, "--width", optarg, 1, MAX_SIDE, &v)) return 2;
        a->settings.width = (int)v;
        break;
      case OPT_HEIGHT:
        if (cv__parse_int(cmd_name, "--height", optarg, 1, MAX_SIDE, &v)) return 2;
        a->settings.height = (int)v;
        break;
      case OPT_MAX_PIXELS:
        if (cv__parse_int(cmd_name, "--max-pixels", optarg, 1, MAX_MAX_PIXELS, &a->max_pixels))
          return 2;
        break;
      case OPT_SEED:
        if (cv__parse_int(cmd_name, "--seed", optarg, 0, INT64_MAX, &v)) return 2;
        a->settings.seed = (uint64_t)v;
        break;
      case OPT_MAX_DEPTH:
        if (cv__parse_int(cmd_name, "--max-depth", optarg, 1, 1024, &v)) return 2;
        a->settings.max_depth = (int)v;
        break;
      case OPT_THREADS:
        if (cv__parse_int(cmd_name, "--threads", optarg, 0, 1024, &v)) return 2;
        a->settings.threads = (int)v;
        a->scene_options.embree_threads = (int)v;
        break;
      case OPT_CAMERA:
        if (cv__parse_int(cmd_name, "--camera", optarg, 0, 1 << 20, &v)) return 2;
        a->scene_options.camera_index = (int)v;
        break;
      case OPT_CAMERA_POS:
        if (cv__parse_vec3(cmd_name, "--camera-pos", optarg, 0, a->pos)) return 2;
        a->has_pos = 1;
        break;
      case OPT_CAMERA_TARGET:
        if (cv__parse_vec3(cmd_name, "--camera-target", optarg, 0, a->target)) return 2;
        a->has_target = 1;
        break;
      case OPT_CAMERA_UP:
        if (cv__parse_vec3(cmd_name, "--camera-up", optarg, 0, a->up)) return 2;
        a->has_up = 1;
        break;
      case OPT_FOV:
        if (cv__parse_vec3(cmd_name, "--fov", optarg, 1, f3) || !(f3[0] > 0.0f && f3[0] < 180.0f)) {
          fprintf(stderr, "converge render: --fov must be in (0, 180) degrees, got '%s'\n", optarg);
          return 2;
        }
        a->fov = f3[0];
        a->has_fov = 1;
        break;
      case OPT_ENV:
        if (parse_env(optarg, &a->scene_options)) return 2;
        break;
      case OPT_STRATEGY:
        if (strcmp(optarg, "mis") == 0)
          a->settings.strategy = CV_STRATEGY_MIS;
        else if (strcmp(optarg, "nee") == 0)
          a->settings.strategy = CV_STRATEGY_NEE_ONLY;
        else if (strcmp(optarg, "bsdf") == 0)
          a->settings.strategy = CV_STRATEGY_BSDF_ONLY;
        else {
          fprintf(stderr, "converge render: --strategy must be mis, nee or bsdf, got '%s'\n",
                  optarg);
          return 2;
        }
        break;
      case OPT_GOAL: {
        cv_error err = {0};
        if (cv_goal_parse(optarg, &a->goal, &err)) {
          fprintf(stderr, "converge render: --goal: %s\n", err.message);
          return 2;
        }
        a->has_goal = 1;
        break;
      }
      case OPT_MAX_SECONDS:
        if (cv__parse_double(cmd_name, "--max-seconds", optarg, &a->max_seconds)) return 2;
        if (!(a->max_seconds > 0.0)) {
          fprintf(stderr, "converge render: --max-seconds must be positive, got '%s'\n", optarg);
          return 2;
        }
        break;
      case OPT_JSON:
        a->json = 1;
        break;
      case OPT_DENOISER:
        a->denoiser = optarg;
        break;
      case OPT_PARAM:
        if (cv__param_list_add(cmd_name, &a->params, optarg)) return 2;
        break;
      case 'q':
        a->quiet = 1;
        break;
      case 'h':
        render_usage(stdout);
        return -1;
      default:
        fprintf(stderr, "converge render: unknown or incomplete option '%s' (see --help)\n",
                argv[optind - 1]);
        return 2;
    }
  }
  if (optind < argc) a->scene = argv[optind++];
  if (optind < argc) {
    fprintf(stderr, "converge render: unexpected argument '%s' (one scene at a time)\n",
            argv[optind]);
    return 2;
  }
  if (a->spp == 0 && !a->has_goal) {
    fprintf(stderr, "converge render: --goal GOAL or --spp N is required\n");
    return 2;
  }
  if (a->max_seconds > 0.0 && !a->has_goal) {
    fprintf(stderr,
            "converge render: --max-seconds needs --goal (a fixed --spp has no time cap)\n");
    return 2;
  }
  if (!a->has_goal) a->goal.metric = CV_GOAL_SPP;
  a->goal.max_spp = (uint32_t)a->spp;
  a->goal.max_seconds = a->max_seconds;
  if (!a->output) {
    fprintf(stderr, "converge render: -o OUT.exr is required\n");
    return 2;
  }
  long long pixels = (long long)a->settings.width * a->settings.height;
  if (pixels > a->max_pixels) {
    fprintf(stderr,
            "converge render: a %dx%d image is %lld pixels, over the limit of %lld (--max-pixels; "
            "about 1 KB of memory a pixel)\n",
            a->settings.width, a->settings.height, pixels, a->max_pixels);
    return 2;
  }
  return 0;
}

/* Applies --camera-* / --fov on top of the scene's own camera. */
static int apply_camera_flags(cv_scene *scene, const render_args *a) {
  if (!a->has_pos && !a->has_target && !a->has_up && !a->has_fov) return 0;
  cv_camera cam;
  cv_scene_camera(scene, &cam);
  if (a->has_pos) memcpy(cam.position, a->pos, sizeof cam.position);
  if (a->has_target)
    for (int i = 0; i < 3; i++) cam.forward[i] = a->target[i] - cam.position[i];
  if (a->has_up) memcpy(cam.up, a->up, sizeof cam.up);
  if (a->has_fov) cam.vfov_degrees = a->fov;
  cv_error err = {0};
  if (cv_scene_set_camera(scene, &cam, &err)) {
    fprintf(stderr, "converge render: %s\n", err.message);
    return -1;
  }
  return 0;
}

/* One line per pass: samples, time, the estimate and what is left. */
static void print_pass(const cv_pass_loop *loop) {
  const cv_pass_record *h;
  size_t n = cv_pass_loop_history(loop, &h);
  if (!n) return;
  const cv_pass_record *r = &h[n - 1];
  const cv_goal *g = cv_pass_loop_goal(loop);
  char left[64] = "";
  if (g->metric != CV_GOAL_SPP && cv_pass_loop_stop_reason(loop) == CV_STOP_RUNNING &&
      r->predicted_spp)
    snprintf(left, sizeof left, ", goal predicted at %u spp", r->predicted_spp);
  const char *name = g->metric == CV_GOAL_PERCENTILE ? "p" : "relMSE";
  char pct[16] = "";
  if (g->metric == CV_GOAL_PERCENTILE) snprintf(pct, sizeof pct, "%g", 100.0 * g->p);
  fprintf(stderr,
          "converge: pass %zu: %u spp, %.2f s (render %.2f, denoise %.2f, estimate %.2f): "
          "%s%s %.3e +- %.1e%s\n",
          n, r->spp, r->seconds, r->render_seconds, r->denoise_seconds, r->estimate_seconds, name,
          pct, r->goal_value, r->goal_se, left);
}

static int set_loop_param(void *loop, const char *name, double value, cv_error *err) {
  return cv_pass_loop_set_param(loop, name, value, err);
}

int cv_cmd_render(int argc, char **argv) {
  render_args a;
  int rc = parse_args(argc, argv, &a);
  if (rc) return rc < 0 ? 0 : rc;
  const char *scene_name = a.scene ? a.scene : "cornell-box";

  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  cv_pass_loop_config cfg = {
      .width = a.settings.width,
      .height = a.settings.height,
      .goal = a.goal,
      .denoiser = a.denoiser,
      .threads = a.settings.threads,
  };
  cv_pass_loop *loop = NULL;
  /* Usage errors (denoiser, parameters) before the scene loads. */
  if (cv_pass_loop_new(&cfg, &loop, &err)) {
    fprintf(stderr, "converge render: %s\n", cv_error_format(&err, buf, sizeof buf));
    return err.code == CV_ENOMEM ? 1 : 2;
  }
  if (cv__param_list_apply(cmd_name, &a.params, set_loop_param, loop)) {
    cv_pass_loop_release(loop);
    return 2;
  }

  double t0 = cv_now();
  cv_scene *scene = NULL;
  cv_error_clear(&err);
  if (cv_scene_load(scene_name, &a.scene_options, &scene, &err)) {
    fprintf(stderr, "converge render: %s\n", cv_error_format(&err, buf, sizeof buf));
    cv_pass_loop_release(loop);
    return 1;
  }
  if (apply_camera_flags(scene, &a)) {
    cv_scene_free(scene);
    cv_pass_loop_release(loop);
    return 2;
  }
  double t1 = cv_now();
  cv_moments m;
  if (cv_moments_init(&m, 0, 0, a.settings.width, a.settings.height)) {
    fprintf(stderr, "converge render: cannot allocate a %dx%d image\n", a.settings.width,
            a.settings.height);
    cv_scene_free(scene);
    cv_pass_loop_release(loop);
    return 1;
  }
  /* The passes add their samples to one buffer in sample order, so the
   * image is bit-identical to a single render of the same count. */
  double render_seconds = 0.0;
  uint32_t begin, end;
  while (rc == CV_OK && cv_pass_loop_next(loop, &begin, &end)) {
    cv_progress progress;
    cv_progress_start(&progress, "render");
    if (a.quiet) progress.enabled = 0;
    double r0 = cv_now();
    rc = cv_render_image(scene, &a.settings, begin, end, &m,
                         progress.enabled ? cv_progress_update_cb : NULL, &progress);
    cv_progress_finish(&progress);
    double pass_seconds = cv_now() - r0;
    render_seconds += pass_seconds;
    if (rc) {
      fprintf(stderr, "converge render: rendering failed: %s\n", cv_strerror(rc));
      break;
    }
    cv_error_clear(&err);
    rc = cv_pass_loop_finish(loop, &m, pass_seconds, &err);
    if (rc)
      fprintf(stderr, "converge render: %s\n", cv_error_format(&err, buf, sizeof buf));
    else if (!a.quiet)
      print_pass(loop);
  }
  cv_image attrs;
  memset(&attrs, 0, sizeof attrs);
  if (rc == CV_OK && cv_outputs_render_attributes(&attrs, scene_name, a.settings.seed,
                                                  a.settings.max_depth, &m, loop)) {
    fprintf(stderr, "converge render: too many or too long attributes\n");
    rc = 1;
  }
  if (rc == CV_OK)
    rc = cv__write_result_exr(cmd_name, a.output, cv_pass_loop_film(loop),
                              cv_pass_loop_analysis(loop), &attrs);
  cv_image_free(&attrs);
  if (rc == CV_OK) {
    char *report_path = a.json ? NULL : cv__report_path_for(a.output);
    json_t *report = cv_report_job(loop);
    if (report) json_object_set_new(report, "scene", json_string(scene_name));
    if (report)
      json_object_set_new(report, "rejected_samples",
                          json_integer((json_int_t)cv_moments_rejected(&m)));
    rc = (!a.json && !report_path) ? 1 : cv__write_report(cmd_name, report_path, report);
    free(report_path);
  }
  if (rc == CV_OK && !a.quiet) {
    const cv_pass_record *h;
    size_t n = cv_pass_loop_history(loop, &h);
    uint32_t spp = n ? h[n - 1].spp : 0;
    double samples = (double)a.settings.width * a.settings.height * (double)spp;
    cv__format_estimate(cv_analysis_estimator(cv_pass_loop_analysis(loop)), buf, sizeof buf);
    fprintf(stderr,
            "converge: %s %dx%d, %u spp in %zu pass%s (%s): load %.3f s, render %.3f s "
            "(%.3f Msamples/s), %" PRIu64 " non-finite samples rejected; %s; wrote %s\n",
            scene_name, a.settings.width, a.settings.height, spp, n, n == 1 ? "" : "es",
            cv_stop_reason_name(cv_pass_loop_stop_reason(loop)), t1 - t0, render_seconds,
            render_seconds > 0.0 ? samples / render_seconds * 1e-6 : 0.0, cv_moments_rejected(&m),
            buf, a.output);
  }
  cv_moments_free(&m);
  cv_scene_free(scene);
  cv_pass_loop_release(loop);
  return rc ? 1 : 0;
}
