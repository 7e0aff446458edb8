/* commands.h: the subcommands of `converge`. Each takes its own argv
 * (argv[0] is the command name) and returns the process exit code:
 * 0 success, 1 failure, 2 bad usage. */
#ifndef CV_COMMANDS_H
#define CV_COMMANDS_H

int cv_cmd_render(int argc, char **argv);
int cv_cmd_denoise(int argc, char **argv);
int cv_cmd_estimate(int argc, char **argv);

/* The farm client's global options (before the command). */
typedef struct cv_farm_client {
  const char *server;     /* --server URL, NULL: CONVERGE_SERVER or the default */
  const char *token_file; /* --token-file, NULL: CONVERGE_TOKEN_FILE */
} cv_farm_client;

/* submit, status, wait, fetch, cancel (argv[0] names which). */
int cv_cmd_farm(const cv_farm_client *c, int argc, char **argv);

#endif
