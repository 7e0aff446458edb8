/* cmd_render.c: `converge render`: load a scene, path-trace a fixed sample
 * count on this machine, write the moment buffers as a multi-channel EXR. */
#include "args.h"
#include "commands.h"
#include "cv_image.h"
#include "cv_render.h"
#include "progress.h"

#include <getopt.h>
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#define MAX_SPP (1u << 24)
#define MAX_SIDE 16384

static void render_usage(FILE *out) {
  fprintf(out,
          "usage: converge render [SCENE] --spp N -o OUT.exr [options]\n"
          "\n"
          "SCENE is an .obj (with its .mtl, and an Embree .ecs beside it if any),\n"
          "a .gltf or .glb, or a built-in scene name (default: cornell-box).\n"
          "\n"
          "  --spp N              samples per pixel (1..%u)\n"
          "  -o, --output FILE    output OpenEXR file (required)\n"
          "  --width W, --height H  image size (default 512 x 512, max %d)\n"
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
          MAX_SPP, MAX_SIDE);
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
};

typedef struct render_args {
  const char *scene;
  const char *output;
  long long spp;
  cv_render_settings settings;
  cv_scene_options scene_options;
  int has_pos, has_target, has_up, has_fov, quiet;
  float pos[3], target[3], up[3], fov;
} render_args;

/* Returns 0, or the exit code to stop with. */
static int parse_args(int argc, char **argv, render_args *a) {
  static const struct option options[] = {
      {"spp", required_argument, 0, OPT_SPP},
      {"output", required_argument, 0, 'o'},
      {"width", required_argument, 0, OPT_WIDTH},
      {"height", required_argument, 0, OPT_HEIGHT},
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
      {"quiet", no_argument, 0, 'q'},
      {"help", no_argument, 0, 'h'},
      {0, 0, 0, 0},
  };
  memset(a, 0, sizeof *a);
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
  if (a->spp == 0) {
    fprintf(stderr, "converge render: --spp N is required\n");
    return 2;
  }
  if (!a->output) {
    fprintf(stderr, "converge render: -o OUT.exr is required\n");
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

static int write_output(const render_args *a, const cv_moments *m, const char *scene_name) {
  cv_image img;
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  int rc = cv_image_from_moments(&img, m, &err);
  if (rc == CV_OK) {
    char value[64];
    cv_image_set_attribute(&img, "converge:scene", scene_name);
    snprintf(value, sizeof value, "%lld", a->spp);
    cv_image_set_attribute(&img, "converge:spp", value);
    snprintf(value, sizeof value, "%" PRIu64, a->settings.seed);
    cv_image_set_attribute(&img, "converge:seed", value);
    snprintf(value, sizeof value, "%d", a->settings.max_depth);
    cv_image_set_attribute(&img, "converge:max_depth", value);
    snprintf(value, sizeof value, "%" PRIu64, cv_moments_rejected(m));
    cv_image_set_attribute(&img, "converge:rejected_samples", value);
    rc = cv_exr_write(a->output, &img, &err);
    cv_image_free(&img);
  }
  if (rc) fprintf(stderr, "converge render: %s\n", cv_error_format(&err, buf, sizeof buf));
  return rc;
}

int cv_cmd_render(int argc, char **argv) {
  render_args a;
  int rc = parse_args(argc, argv, &a);
  if (rc) return rc < 0 ? 0 : rc;
  const char *scene_name = a.scene ? a.scene : "cornell-box";

  double t0 = cv_now();
  cv_scene *scene = NULL;
  cv_error err = {0};
  char buf[CV_ERROR_MESSAGE_MAX + 300];
  if (cv_scene_load(scene_name, &a.scene_options, &scene, &err)) {
    fprintf(stderr, "converge render: %s\n", cv_error_format(&err, buf, sizeof buf));
    return 1;
  }
  if (apply_camera_flags(scene, &a)) {
    cv_scene_free(scene);
    return 2;
  }
  double t1 = cv_now();
  cv_moments m;
  if (cv_moments_init(&m, 0, 0, a.settings.width, a.settings.height)) {
    fprintf(stderr, "converge render: cannot allocate a %dx%d image\n", a.settings.width,
            a.settings.height);
    cv_scene_free(scene);
    return 1;
  }
  cv_progress progress;
  cv_progress_start(&progress, "render");
  if (a.quiet) progress.enabled = 0;
  rc = cv_render_image(scene, &a.settings, 0, (uint32_t)a.spp, &m,
                       progress.enabled ? cv_progress_update_cb : NULL, &progress);
  cv_progress_finish(&progress);
  double t2 = cv_now();
  if (rc == CV_OK)
    rc = write_output(&a, &m, scene_name);
  else
    fprintf(stderr, "converge render: rendering failed: %s\n", cv_strerror(rc));
  if (rc == CV_OK && !a.quiet) {
    double samples = (double)a.settings.width * a.settings.height * (double)a.spp;
    double seconds = t2 - t1;
    fprintf(stderr,
            "converge: %s %dx%d, %lld spp: load %.3f s, render %.3f s (%.3f Msamples/s), "
            "%" PRIu64 " non-finite samples rejected; wrote %s\n",
            scene_name, a.settings.width, a.settings.height, a.spp, t1 - t0, seconds,
            seconds > 0.0 ? samples / seconds * 1e-6 : 0.0, cv_moments_rejected(&m), a.output);
  }
  cv_moments_free(&m);
  cv_scene_free(scene);
  return rc ? 1 : 0;
}
