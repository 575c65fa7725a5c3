/*
 * tissued: one executable, a small table of subcommands.
 *   tissued run [SCENE.json]    headless run of a scene, samples as JSON lines
 *   tissued serve ...           the steering daemon
 *   tissued keygen NAME         a CURVE key pair for serve --curve-secret and clients
 */
#include <stdio.h>
#include <string.h>

#include "commands.h"
#include "keys.h"
#include "tissued/engine.h"
#include "tissued_build.h"
#include "tissued/h5.h"

typedef struct {
    const char *name;
    int (*handler)(int argc, char **argv);
    const char *help;
} command;

static const command commands[] = {
    {"run", tissued_run_main, "run a scene to the end without network; samples on stdout"},
    {"serve", tissued_serve_main, "start the steering daemon"},
    {"keygen", tissued_keygen_main, "write a ZeroMQ CURVE key pair: NAME.key, NAME.key_secret"},
};

#define N_COMMANDS (sizeof commands / sizeof commands[0])

static void usage(FILE *f)
{
    fprintf(f, "usage: tissued COMMAND [ARGS...]\n\ncommands:\n");
    for (size_t i = 0; i < N_COMMANDS; i++)
        fprintf(f, "  %-8s %s\n", commands[i].name, commands[i].help);
    fprintf(f, "\n`tissued COMMAND --help` describes a command; `tissued --version`.\n");
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        usage(stderr);
        return 2;
    }
    const char *name = argv[1];
    if (strcmp(name, "--help") == 0 || strcmp(name, "-h") == 0 || strcmp(name, "help") == 0) {
        usage(stdout);
        return 0;
    }
    if (strcmp(name, "--version") == 0) {
        printf("tissued %s (git %s, engine %s)\n", TISSUED_VERSION, TISSUED_GIT_HASH,
               TD_ENGINE_VERSION);
        return 0;
    }
    for (size_t i = 0; i < N_COMMANDS; i++)
        if (strcmp(commands[i].name, name) == 0) {
            td_h5_process_begin();
            int rc = commands[i].handler(argc - 1, argv + 1);
            td_h5_process_end();
            return rc;
        }
    fprintf(stderr, "tissued: unknown command '%s'\n\n", name);
    usage(stderr);
    return 2;
}
