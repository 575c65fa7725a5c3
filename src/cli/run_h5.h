/*
 * The HDF5 side of `tissued run` (run.c calls these at
 * its hook points): --out recording, --restart from a checkpoint, periodic
 * and final checkpoints.
 *
 * Periodic checkpoints are a scene option handled here, not by the scene
 * parser: a scene may carry
 *     "checkpoint": {"file": "ckpt.h5", "every": 100000, "minutes": 30}
 * (file: "{step}" in it is replaced by the step; every: steps, 0 = off;
 * minutes: wall-clock interval, 0 = off). It is taken out of the scene
 * before the strict scene parser sees it, and put back into the scene JSON
 * stored in recordings and checkpoints, so a restart keeps checkpointing
 * the same way. --checkpoint/--checkpoint-every/--checkpoint-minutes
 * override it. A checkpoint is also written when the run ends or is
 * interrupted, if a checkpoint file is set.
 *
 * Everything works on the run's ensemble (td_ens): with R > 1 replicas the recording and
 * the checkpoints hold every replica (docs/HDF5_LAYOUT.md "Ensembles"); with R = 1 they are
 * a single run's files.
 */
#ifndef TISSUED_CLI_RUN_H5_H
#define TISSUED_CLI_RUN_H5_H

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>

#include "tissued/engine.h"
#include "tissued/ensemble.h"
#include "tissued/scene.h"
#include "run_edit.h"

typedef struct {
    const char *out_path;     /* --out F.h5 */
    const char *restart_path; /* --restart CKPT.h5 */
    bool overwrite;           /* --overwrite: replace an existing --out file */
    const char *ckpt_arg;     /* --checkpoint FILE */
    int64_t ckpt_every_arg;   /* --checkpoint-every STEPS (-1: not given) */
    double ckpt_minutes_arg;  /* --checkpoint-minutes M (-1: not given) */
    /* from the scene's "checkpoint" section (owned, filled by run_h5_load_scene) */
    char *ckpt_file;
    int64_t ckpt_every;
    double ckpt_minutes;
    char *scene_json;         /* scene JSON to store in files: canonical + "checkpoint" */
    const run_edits *edits;   /* --set, --strain...: applied to the JSON before the parser */
} run_h5_options;

typedef struct run_h5 run_h5;


void run_h5_options_init(run_h5_options *o);
void run_h5_options_free(run_h5_options *o);
/* If argv[*i] is one of our options, consume it (and its value), return 1; 0 if not ours;
   -1 on a usage error (message printed). */
int run_h5_parse_arg(run_h5_options *o, int argc, char **argv, int *i);
void run_h5_usage(FILE *f);
/*
 * Load the scene: from the checkpoint's stored scene with --restart (a scene
 * path is then an error), else from scene_path (NULL: default scene),
 * taking out the "checkpoint" section.
 */
td_status run_h5_load_scene(run_h5_options *o, const char *scene_path, td_scene *sc,
                            td_error *err);
/* With --restart: the ensemble (its replicas from the checkpoint, on `threads` threads) and
   the cursor; NULL with err set when the file is refused or its replica count is not its
   scene's ensemble.replicas. */
td_ens *run_h5_restore(const run_h5_options *o, const td_scene *sc, int threads,
                       td_schedule_cursor *cur, td_error *err);
/* Open the recording (if --out) once the protocol has begun; *out may be set to NULL when
   there is nothing to do. */
td_status run_h5_open(const run_h5_options *o, const td_scene *sc, td_ens *e, run_h5 **out,
                      td_error *err);
/* A sample the runner has measured (obs: td_ens_measure's) and printed. */
td_status run_h5_sample(run_h5 *h, td_ens *e, const td_ens_obs *obs,
                        const td_schedule_cursor *cur, td_error *err);
/* After each protocol advance: parameter log on a stage change, snapshots, periodic
   checkpoints. */
td_status run_h5_after_advance(run_h5 *h, td_ens *e, const td_schedule_cursor *cur,
                               bool stage_changed, bool finished, td_error *err);
/* Shorten a chunk so the loop stops at snapshot and checkpoint steps. */
int64_t run_h5_next_stop(const run_h5 *h, int64_t step, int64_t n);
/* Final checkpoint (if a file is set and the run did not fail), close the recording, free. */
td_status run_h5_close(run_h5 *h, td_ens *e, const td_schedule_cursor *cur, bool failed,
                       td_error *err);

#endif
