/*
 * tissued ensembles: R replicas of one scene, stepped in parallel.
 *
 * A layer above the engine (engine.h) and the scene (scene.h): it holds R
 * td_sim built from one scene with derived seeds and a td_pool of T threads.
 * With R > 1 the pool runs the replicas, one part per replica, and the sims
 * get no pool; with R = 1 the one sim gets the pool (threads inside one
 * tissue, as a single run). No I/O, no global state, errors as values.
 *
 * Exactness: replica r is bit for bit the single run of the same scene with
 * tissue.seed = td_ens_replica_seed(seed, r), for any T: a part's work
 * depends on its replica alone, and every reduction across replicas (means,
 * standard errors) runs in replica order on the calling thread.
 *
 * Synchronisation: td_ens_step(n) is one parallel region for all n steps.
 * The replicas meet only where the caller stops them (samples, stage
 * boundaries, a command's step).
 *
 * Failure: if a replica fails a step (TD_ERR_UNSTABLE), the whole ensemble
 * is left at its last common good state: every replica at step s0 + k, where
 * s0 is the step at the call and s0 + k + 1 the first step some replica could
 * not take (the lowest such step; of several replicas failing there, the
 * lowest r). The replicas are put there by restoring each from the state
 * saved at the start of the call and re-stepping k steps, which is exact
 * (td_sim_from_state continues bit for bit). err's message is
 * "replica r: " + the engine's message. Restoring replaces the td_sim
 * objects: pointers from td_ens_sim / td_ens_sims are valid until a
 * td_ens_step that fails (or td_ens_free). With R = 1 nothing is saved or
 * replaced: the sim is left as the engine leaves it and the message has no
 * prefix, exactly as a single run.
 */
#ifndef TISSUED_ENSEMBLE_H
#define TISSUED_ENSEMBLE_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>

#include <cjson/cJSON.h>

#include "tissued/engine.h"
#include "tissued/scene.h"

/* Most replicas an ensemble may hold: the scene's bound (scene.h; memory is checked there,
   td_scene_check_replicas). */
#define TD_ENS_MAX_REPLICAS TD_SCENE_MAX_REPLICAS

/*
 * Replica r's seed: r = 0 gives seed itself (so a 1-replica ensemble is the
 * single run); r >= 1 gives splitmix64's output for the state
 * seed + r * 0x9E3779B97F4A7C15, shifted right by 11 bits into [0, 2^53)
 * (scene seeds are JSON integers). Documented in docs/SCENE.md.
 */
uint64_t td_ens_replica_seed(uint64_t seed, int r);

typedef struct td_ens td_ens;

/*
 * Build and prepare the scene's R replicas in parallel on a pool of
 * `threads` threads ([1, TD_POOL_MAX_THREADS]; the caller resolves the scene's
 * default, td_scene_threads). The scene's own "threads" key is not read
 * here. Gives up with TD_ERR_CANCELLED ("cancelled") soon after *cancel
 * becomes non-zero (cancel may be NULL). A replica whose preparation fails
 * fails the whole call: "replica r: " + its message (no prefix when R = 1).
 * *t1_during_prepare (may be NULL) gets replica 0's preparation T1 count;
 * td_ens_prepare_t1 gives every replica's.
 */
td_ens *td_ens_create(const td_scene *scene, int replicas, int threads, const atomic_int *cancel,
                      td_error *err);
/*
 * An ensemble of sims the caller already has (a checkpoint's replicas): on
 * success it owns them and sims[] itself may be freed; on failure the caller
 * still owns them. They must share step and n_cells (TD_ERR_STATE otherwise).
 * Any pool a sim had is dropped: R = 1 gets the ensemble's pool, R > 1 none.
 */
td_ens *td_ens_from_sims(td_sim **sims, int replicas, int threads, td_error *err);
void td_ens_free(td_ens *e);

int td_ens_replicas(const td_ens *e);
int td_ens_threads(const td_ens *e);
/* Replica r's sim (r in [0, R)), for reading, exporting, snapshots. */
td_sim *td_ens_sim(td_ens *e, int r);
/* All R sims in replica order, for the HDF5 layer. */
td_sim *const *td_ens_sims(const td_ens *e);
/* The preparation's T1 count of replica r (0 for an ensemble from td_ens_from_sims). */
int64_t td_ens_prepare_t1(const td_ens *e, int r);

/* Advance every replica nsteps steps in one parallel region; failure as above. */
td_status td_ens_step(td_ens *e, int64_t nsteps, td_error *err);
/* The same parameters on every replica; validated first, so all change or none. */
td_status td_ens_set_params(td_ens *e, const td_params *p, td_error *err);
void td_ens_get_params(const td_ens *e, td_params *out);

/* ---- observables across replicas ---- */

/* The observables of a sample, in output order; t1_count last (from the view). */
typedef enum {
    TD_ENS_SXX, TD_ENS_SXY, TD_ENS_SYY, TD_ENS_SXX_AW, TD_ENS_SXY_AW, TD_ENS_SYY_AW,
    TD_ENS_ENERGY, TD_ENS_SHAPE_INDEX, TD_ENS_AREA_SUM, TD_ENS_MIN_AREA, TD_ENS_T1_COUNT,
    TD_ENS_N_OBS
} td_ens_quantity;

/* The quantity's key in samples ("sxy", ...); NULL out of range. */
const char *td_ens_quantity_name(int q);

/*
 * One sample of the ensemble. Start from {0}; td_ens_measure (re)sizes the
 * arrays; td_ens_obs_free frees them.
 */
typedef struct {
    int replicas;
    td_observables *replica; /* R: each replica's observables */
    double *values;          /* R * TD_ENS_N_OBS: values[r * TD_ENS_N_OBS + q] */
    double mean[TD_ENS_N_OBS];
    double se[TD_ENS_N_OBS]; /* std(ddof = 1) / sqrt(R); 0 when R = 1 (undefined, not output) */
    td_observables mean_obs; /* mean[] as the engine's struct (for writers that take one) */
} td_ens_obs;

/*
 * Measure every replica (in parallel), then mean and standard error per
 * quantity in replica order. Non-finite observables are an instability
 * ("replica r: step s: non-finite observables ...", no prefix when R = 1).
 */
td_status td_ens_measure(td_ens *e, td_ens_obs *out, td_error *err);
void td_ens_obs_free(td_ens_obs *o);
/* Mean and standard error of n values as td_ens_measure computes them (in order;
   se = sqrt(sum (x - mean)^2 / (n - 1)) / sqrt(n), 0 for n < 2). */
void td_ens_mean_se(const double *x, int n, int stride, double *mean, double *se);

/* ---- the stage schedule over all replicas ---- */

/*
 * As td_schedule_begin/_advance/_steps_left (scene.h) for every replica at
 * once. The replicas share step and parameters; a stage's length is counted
 * on replica 0's clock (time and strain advance by the same dt and shear
 * rate on every replica; with max_substeps > 1 a sub-stepped replica's time
 * and strain may differ from replica 0's in the last bits, which moves no
 * stage boundary: they are found with a slack of 1e-6 step). A stage's set
 * is applied to every replica at the same step. On a failed step the cursor
 * stays consistent with the common last good state.
 */
td_status td_ens_schedule_begin(td_ens *e, const td_stage *stages, int n, td_schedule_cursor *cur,
                                td_error *err);
td_status td_ens_schedule_advance(td_ens *e, const td_stage *stages, int n,
                                  td_schedule_cursor *cur, int64_t max_steps, int64_t *steps_done,
                                  bool *stage_changed, td_error *err);
int64_t td_ens_schedule_steps_left(const td_ens *e, const td_stage *stages, int n,
                                   const td_schedule_cursor *cur);

/* ---- samples as JSON ---- */

/*
 * THE sample object of an ensemble, for `tissued run` lines and the stress
 * stream: td_sample_json's keys (step, time, strain, stage, shear_rate, v,
 * p0 from replica 0) with every observable as the ensemble mean, then, when
 * R >= 2, "<name>_se" for each, then "replicas": R, then with per_replica
 * "per_replica": {"sxx": [R numbers], ...} (every quantity). With R = 1 it is
 * td_sample_json's object plus "replicas": 1. obs NULL: no observables
 * (t1_count still, as its mean). cur may be NULL. Caller frees.
 */
cJSON *td_ens_sample_json(const td_ens *e, const td_ens_obs *obs, const td_schedule_cursor *cur,
                          bool per_replica);
/* Replica r's own single-run sample object (td_sample_json of its sim) plus "replica": r:
   the per-replica lines of `tissued run`. */
cJSON *td_ens_replica_sample_json(const td_ens *e, const td_ens_obs *obs,
                                  const td_schedule_cursor *cur, int r);

#endif
