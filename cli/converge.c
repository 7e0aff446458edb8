/* converge.c: the `converge` command: dispatches to its subcommands. */
#include "commands.h"

#include <stdio.h>
#include <string.h>

static void usage(FILE *out) {
  fprintf(out,
          "usage: converge <command> [options]\n"
          "\n"
          "commands:\n"
          "  render [SCENE]   path-trace SCENE (.obj, .gltf, .glb or a built-in name;\n"
          "                   default cornell-box) into a multi-channel OpenEXR file\n"
          "  denoise IN.exr   denoise a rendered EXR (-o OUT.exr; --denoiser NAME)\n"
          "  estimate IN.exr  estimate the error of its denoised image (-o OUT.exr)\n"
          "\n"
          "`converge <command> --help` describes a command's options.\n");
}

int main(int argc, char **argv) {
  if (argc < 2) {
    usage(stderr);
    return 2;
  }
  if (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0 ||
      strcmp(argv[1], "help") == 0) {
    usage(stdout);
    return 0;
  }
  if (strcmp(argv[1], "render") == 0) return cv_cmd_render(argc - 1, argv + 1);
  if (strcmp(argv[1], "denoise") == 0) return cv_cmd_denoise(argc - 1, argv + 1);
  if (strcmp(argv[1], "estimate") == 0) return cv_cmd_estimate(argc - 1, argv + 1);
  fprintf(stderr, "converge: unknown command '%s' (try `converge --help`)\n", argv[1]);
  return 2;
}
