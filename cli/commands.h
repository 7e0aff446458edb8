/* commands.h: the subcommands of `converge`. Each takes its own argv
 * (argv[0] is the command name) and returns the process exit code:
 * 0 success, 1 failure, 2 bad usage. */
#ifndef CV_COMMANDS_H
#define CV_COMMANDS_H

int cv_cmd_render(int argc, char **argv);
int cv_cmd_denoise(int argc, char **argv);
int cv_cmd_estimate(int argc, char **argv);

#endif
