/*
 * tissued scenes: one experiment as a JSON document (see docs/SCENE.md).
 *
 * A scene says which tissue to build (lattice, cell mechanics, preparation),
 * the dynamics parameters, a stage schedule (key "protocol": a list of stages, each setting some
 * parameters on entry and then lasting a number of steps, a time or a
 * strain) and what to observe. Every key has a default, so "{}" is a valid
 * scene: the paper's Table I with p0 = 3.9, v = 0.12, shear rate 7.36e-5 and
 * one stage lasting strain 1.
 *
 * This layer does the JSON; the engine (engine.h) does the physics. The
 * same live-parameter table serves the scene parser and the server's
 * get/set/help commands, so one table says which parameters exist, their
 * ranges and their documentation.
 *
 * Errors: every function returns a td_status and fills td_error with a
 * message that starts with the key's path, e.g.
 *   "dynamics.dt: must be > 0 (got -1)"
 *   "protocol[1].for: needs exactly one of time, strain, steps"
 */
#ifndef TISSUED_SCENE_H
#define TISSUED_SCENE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <cjson/cJSON.h>

#include "tissued/engine.h"

/* Largest tissue a scene may ask for (cells); larger is an "absurd size" error. */
#define TD_SCENE_MAX_CELLS 4000000
/* Most replicas a scene's ensemble may have (memory is checked too). */
#define TD_SCENE_MAX_REPLICAS 1000000

/* ------------------------------------------------------------------ */
/* Parameters in JSON: the engine's table (engine.h, TD_PARAM_ROWS).    */
/* ------------------------------------------------------------------ */

/*
 * Read one parameter from a JSON value into its field of *base (a td_params
 * for live rows, a td_lattice for fixed ones), checking type, finiteness and
 * the row's range. path is used in the message (e.g. "protocol[0].set.dt"
 * or "set dt"); on error *base is unchanged. The engine's td_params_validate
 * remains the final word (cross-field rules such as t1_new_length > l_T1).
 */
td_status td_param_from_json(const td_param_info *info, const cJSON *value, const char *path,
                             void *base, td_error *err);
/* The parameter's current value (base as above) as a new JSON item (number or string). */
cJSON *td_param_to_json(const td_param_info *info, const void *base);
/* A row of the table itself (name, type, range or enum, live, section, default, doc) as
   JSON: what the server's help and `tissued run --params-json` print. */
cJSON *td_param_info_json(const td_param_info *info);
/* All live parameters as a JSON object {name: value}; caller frees with cJSON_Delete. */
cJSON *td_params_to_json(const td_params *p);

/* ------------------------------------------------------------------ */
/* Stage schedule: the scene's "protocol" key, a list of stages.      */
/* ("protocol" alone means the wire protocol, protocol/PROTOCOL.md.)   */
/* ------------------------------------------------------------------ */

typedef enum { TD_FOR_STEPS = 0, TD_FOR_TIME = 1, TD_FOR_STRAIN = 2 } td_stage_kind;

/* One stage of the schedule: parameters to set on entry, then a duration. */
typedef struct {
    td_params set_values; /* values to set (only fields whose bit is in set_mask matter) */
    uint32_t set_mask;    /* bit (1u << i) per row i of td_param_table() */
    td_stage_kind kind;
    double amount;        /* steps (an integer), time, or strain (|gamma - gamma at stage start|) */
} td_stage;

/*
 * Parse a JSON array of stages ({"set": {...}, "for": {"steps"|"time"|"strain": x}}).
 * *stages is allocated (free() it); an empty array is an error. Paths in
 * messages are "protocol[i]...". The check that a strain stage has a
 * non-zero shear rate needs the parameters in force, so it is done by
 * td_schedule_check (the scene parser calls it with the scene's params).
 */
td_status td_schedule_from_cjson(const cJSON *array, td_stage **stages, int *n, td_error *err);
/*
 * Check a schedule against starting parameters: applies each stage's set in
 * turn and validates the result with the engine's td_params_validate; a
 * strain stage whose shear rate is 0 is an error.
 */
td_status td_schedule_check(const td_stage *stages, int n, const td_params *start,
                            td_error *err);
/* Apply a stage's set (the fields in set_mask) to *p; no validation. */
void td_stage_apply_set(const td_stage *st, td_params *p);
/* The schedule as a JSON array (the canonical form, inverse of td_schedule_from_cjson). */
cJSON *td_schedule_to_json(const td_stage *stages, int n);

/*
 * Where a sim is in its schedule. Checkpoints store these four fields.
 * Invariant: for stage < n_stages the stage has been entered (its set has
 * been applied to the sim) and the start fields hold the sim's step, time
 * and strain at entry. stage == n_stages: schedule finished.
 */
typedef struct {
    int stage;                /* index of the current stage, n_stages when finished */
    int64_t stage_start_step;
    double stage_start_time, stage_start_gamma;
} td_schedule_cursor;

/*
 * Start a schedule on a sim from its current state: enters stage 0 (applies
 * its set), cursor at the sim's current step/time/strain. n == 0 leaves the
 * cursor finished.
 */
td_status td_schedule_begin(td_sim *sim, const td_stage *stages, int n, td_schedule_cursor *cur,
                            td_error *err);
/*
 * Advance up to max_steps steps, never crossing a stage boundary inside one
 * call: when the current stage's duration is reached (at the exact step:
 * steps stages after `amount` steps, time/strain stages at the first step
 * where the elapsed time/strain reaches `amount` up to rounding), the next
 * stage is entered (its set applied), *stage_changed is set and the call
 * returns. *steps_done (if non-NULL) gets the number of steps taken. Engine
 * errors (TD_ERR_UNSTABLE...) are returned as is, with the cursor
 * consistent with the sim's last good state. Finished schedule: returns
 * TD_OK with 0 steps.
 */
td_status td_schedule_advance(td_sim *sim, const td_stage *stages, int n, td_schedule_cursor *cur,
                              int64_t max_steps, int64_t *steps_done, bool *stage_changed,
                              td_error *err);
/* Steps left in the current stage given the sim's present dt and shear rate: 0 when the
   stage's duration is reached or the schedule finished, -1 for a strain stage that can
   never end (shear rate 0). */
int64_t td_schedule_steps_left(const td_sim *sim, const td_stage *stages, int n,
                               const td_schedule_cursor *cur);
/* true when the schedule is finished. */
bool td_schedule_done(int n, const td_schedule_cursor *cur);
/*
 * What a schedule drives, for layers above one sim (the ensemble): the
 * stages are counted on clock()'s step, time, strain and parameters (asked
 * anew at each use: a failed step may replace it), step() advances the
 * whole target and set_params() changes it all or not at all. td_schedule_begin
 * and td_schedule_advance are these with one sim as clock and target.
 */
typedef struct {
    void *ctx;
    td_sim *(*clock)(void *ctx);
    td_status (*step)(void *ctx, int64_t nsteps, td_error *err);
    td_status (*set_params)(void *ctx, const td_params *p, td_error *err);
} td_schedule_target;
td_status td_schedule_begin_target(const td_schedule_target *t, const td_stage *stages, int n,
                                   td_schedule_cursor *cur, td_error *err);
td_status td_schedule_advance_target(const td_schedule_target *t, const td_stage *stages, int n,
                                     td_schedule_cursor *cur, int64_t max_steps, int64_t *steps_done,
                                     bool *stage_changed, td_error *err);

/* ------------------------------------------------------------------ */
/* Scenes                                                               */
/* ------------------------------------------------------------------ */

typedef struct {
    int every;          /* sample stress/observables every k steps (0 = never; step 0 and the end
                           are sampled when every > 0) */
    int snapshot_every; /* full snapshot (vertex positions) every k steps, 0 = never (h5, server) */
    bool stage_ends;    /* also sample when a stage ends (default true) */
    bool per_replica;   /* ensembles: each replica's values too (default false) */
    /* "steady": the minimums of the server's steady-state estimate (steady.h, PROTOCOL.md
       "Steady state"): span since a parameter change before it may say steady, strain under
       shear and time at zero shear rate, and blocks in a tested window */
    double steady_min_strain; /* default 1, [0, 1e6] */
    double steady_min_time;   /* default 100, [0, 1e9] */
    int steady_min_blocks;    /* default 10, [4, 1000] */
} td_observe;

typedef struct {
    td_lattice lattice;
    td_prepare prepare;
    td_params params;    /* parameters before the schedule's first stage */
    td_stage *stages;
    int n_stages;
    td_observe observe;
    char *name;          /* "name" key, "" by default */
    char *json;          /* canonical JSON of the whole scene with defaults filled */
    int threads;         /* "threads" key: threads stepping the tissue, [1, TD_POOL_MAX_THREADS];
                            0 (key absent): the machine's cores. Results do not depend on it. */
    int replicas;        /* "ensemble": {"replicas": R}, default 1 (ensemble.h) */
} td_scene;

/* The built-in default scene (same as parsing "{}"). */
td_status td_scene_default(td_scene *out, td_error *err);
/* Parse a JSON text. "{}" is valid. On error *out is zeroed and needs no free. */
td_status td_scene_parse(const char *json_text, td_scene *out, td_error *err);
td_status td_scene_from_cjson(const cJSON *root, td_scene *out, td_error *err);
/*
 * The text of a scene file ("-": stdin), NUL-terminated, in *text (free()).
 * Refuses a directory, a file over 64 MiB, a NUL byte and an empty or
 * all-blank text, with messages starting "PATH: " ("stdin: " for "-").
 * For callers that edit the JSON before td_scene_from_cjson.
 */
td_status td_scene_read_text(const char *path, char **text, td_error *err);
/* Load from a file; path "-" reads stdin. */
td_status td_scene_load_file(const char *path, td_scene *out, td_error *err);
void td_scene_free(td_scene *s);

/* td_sim_create + td_sim_prepare with the scene's lattice, params and preparation.
   *t1_during_prepare may be NULL. */
td_sim *td_scene_build(const td_scene *s, int64_t *t1_during_prepare, td_error *err);
/* The same, giving up with TD_ERR_CANCELLED soon after *cancel becomes non-zero (set
   from another thread; see td_sim_prepare_cancellable). cancel may be NULL. */
td_sim *td_scene_build_cancellable(const td_scene *s, const atomic_int *cancel,
                                   int64_t *t1_during_prepare, td_error *err);
/*
 * Ensembles: rough heap of one replica of n_cells cells (the engine's arrays,
 * measured), and the check of a replica count: [1, TD_SCENE_MAX_REPLICAS] and
 * R replicas within the machine's physical memory, else TD_ERR_INVALID with
 * the figure ("ensemble.replicas: 100000 replicas of 10000 cells need about
 * 1.1 TiB; this machine has 24 GiB (about 11 MiB per replica)").
 */
double td_scene_replica_bytes(int n_cells);
td_status td_scene_check_replicas(int64_t replicas, int n_cells, td_error *err);
/* The thread count a scene asks for: its "threads" key, else the machine's cores. */
int td_scene_threads(const td_scene *s);
/* Check a thread count from a flag or a key ("--threads" or "threads" in the message). */
td_status td_threads_check(long threads, const char *what, td_error *err);
/* A thread count from a command-line value (a whole decimal integer, checked as above). */
td_status td_threads_parse(const char *text, const char *what, int *out, td_error *err);

/*
 * The sample object printed by `tissued run` and reused by the server's
 * stress stream: step, time, strain, shear_rate, v, p0, stage, t1_count and,
 * if obs is non-NULL, sxx, sxy, syy, sxx_aw, sxy_aw, syy_aw, energy,
 * shape_index. cur may be NULL (no "stage" key). Caller frees.
 */
cJSON *td_sample_json(const td_sim *sim, const td_observables *obs,
                      const td_schedule_cursor *cur);
/*
 * The sample's observables as a table, in output order: sxx, sxy, syy, sxx_aw,
 * sxy_aw, syy_aw, energy, shape_index, area_sum, min_area (td_observables'
 * fields), then t1_count (the view's, always last). td_sample_quantity reads
 * quantity q (obs may be NULL for t1_count alone); _put stores a value into
 * obs's field (not t1_count).
 */
#define TD_SAMPLE_N_QUANTITIES 11
const char *td_sample_quantity_name(int q);
double td_sample_quantity(const td_observables *obs, const td_view *v, int q);
void td_sample_quantity_put(td_observables *obs, int q, double x);
/* A number as td_sample_json writes it: the fewest digits that read back as exactly the
   same double (null if not finite, which a checked sample never has); add it to o. */
cJSON *td_sample_number(double v);
/* printf's "%.<digits>g" of v (digits 1 to 17 without snprintf for normal doubles from about
   1e-5 to 1e20; snprintf otherwise) into out (TD_FORMAT_G_BYTES); returns its length.
   reads_back (may be NULL): whether strtod of it gives v exactly. */
#define TD_FORMAT_G_BYTES 40
int td_format_g(double v, int digits, char *out, bool *reads_back);
void td_sample_add_number(cJSON *o, const char *name, double v);
/* cJSON_PrintUnformatted with every number printed as td_sample_number prints it, so that it
   reads back as the same double (cJSON's own printer keeps 15 digits whenever they read back
   within a relative epsilon: a seed 5103132997656651 became 5103132997656650). For scene
   JSON. Returns a malloc'd string, NULL when out of memory. */
char *td_json_print_exact(const cJSON *item);

#endif
