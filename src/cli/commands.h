/*
 * The subcommands of the tissued executable. Each takes the arguments after
 * "tissued" (argv[0] is the subcommand's name) and returns the process exit
 * status.
 */
#ifndef TISSUED_CLI_COMMANDS_H
#define TISSUED_CLI_COMMANDS_H

/* tissued run [SCENE.json|-]: the headless batch runner (run.c). */
int tissued_run_main(int argc, char **argv);

/* tissued serve ...: the ZeroMQ daemon (serve.c). */
int tissued_serve_main(int argc, char **argv);

#endif
