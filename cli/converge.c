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
          "the farm (a running converged; HTTP_API.md):\n"
          "  [--server URL] [--token-file FILE] submit [SCENE] (--spp N | --goal GOAL)\n"
          "                 [--width W] [--height H] [--seed S] ...   prints the job id;\n"
          "                 a scene file or folder is uploaded first (submit --help)\n"
          "  status [ID]      one job, or all          wait ID    until done (progress bar)\n"
          "  fetch ID [--preview] -o OUT               cancel ID  (needs the token)\n"
          "  the server: --server, else CONVERGE_SERVER, else http://127.0.0.1:8470; the API\n"
          "  token: --token-file, else CONVERGE_TOKEN_FILE (the daemon's DIR/token)\n"
          "\n"
          "`converge <command> --help` describes a command's options.\n");
}

int main(int argc, char **argv) {
  /* The farm client's global options come before the command. */
  cv_farm_client client = {NULL, NULL};
  while (argc >= 3 && (strcmp(argv[1], "--server") == 0 || strcmp(argv[1], "--token-file") == 0)) {
    if (strcmp(argv[1], "--server") == 0)
      client.server = argv[2];
    else
      client.token_file = argv[2];
    argv += 2;
    argc -= 2;
  }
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
  static const char *const farm[] = {"submit", "status", "wait", "fetch", "cancel"};
  for (size_t i = 0; i < sizeof farm / sizeof farm[0]; i++)
    if (strcmp(argv[1], farm[i]) == 0) return cv_cmd_farm(&client, argc - 1, argv + 1);
  fprintf(stderr, "converge: unknown command '%s' (try `converge --help`)\n", argv[1]);
  return 2;
}
