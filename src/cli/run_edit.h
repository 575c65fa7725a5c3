/*
 * tissued run's edits of the scene from the command line: --set KEY.PATH=VALUE and
 * --strain S / --time T / --steps N. They change the scene's JSON tree before the
 * scene parser reads it, so every value is checked exactly as if the file said it
 * (same rules, same messages with the key's path).
 */
#ifndef TISSUED_CLI_RUN_EDIT_H
#define TISSUED_CLI_RUN_EDIT_H

#include <stdbool.h>

#include <cjson/cJSON.h>

#include "tissued/engine.h"

#define RUN_EDIT_MAX_SETS 64

typedef struct {
    const char *sets[RUN_EDIT_MAX_SETS]; /* "KEY.PATH=VALUE" as given */
    int n_sets;
    const char *length_kind;             /* "strain", "time", "steps" or NULL */
    double length;
} run_edits;

/* true when there is anything to apply */
bool run_edit_any(const run_edits *e);
/* If argv[*i] is --set/--strain/--time/--steps, consume it and its value, return 1; 0 if
   not ours; -1 on a usage error (message printed). */
int run_edit_parse_arg(run_edits *e, int argc, char **argv, int *i);
/* Apply the edits to a scene's JSON object (the length goes to the last stage's "for"). */
td_status run_edit_apply(const run_edits *e, cJSON *root, td_error *err);

#endif
