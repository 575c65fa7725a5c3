/*
 * tissued HDF5 layer: run recordings, checkpoints and safe file names.
 *
 * Layout of both file kinds: docs/HDF5_LAYOUT.md.
 *
 * Recording (td_rec): an H5MD-like file written with SWMR so that a reader
 * (h5py with swmr=True) can follow it while the run goes on. Every object is
 * created when the file is created; afterwards only chunked datasets grow.
 * Samples are buffered in memory and appended (one call per dataset) at each
 * flush (H5Fflush): after every snapshot, after every `flush_every`
 * observable samples, after every parameter change, when `flush_seconds` of
 * wall time have passed at a sample, and on close. A writer killed with
 * kill -9 leaves every sample up to the last flush readable; the superblock
 * still says "open for writing", so plain readers need `h5clear -s FILE`
 * first (tools/td_h5open.py does it).
 *
 * Checkpoints (td_ckpt_*): one small HDF5 file holding a td_state (engine.h:
 * the exact-restart contract), the scene JSON and the protocol cursor.
 * Written to a temporary file in the same directory, fsync'ed, renamed over
 * the target and the directory fsync'ed: a crash leaves either the old
 * checkpoint or the new one, never half of one. A reader checks the format
 * tag, version, shapes and a 64-bit checksum of the state, so a corrupt,
 * truncated or foreign file is refused with a message, never a crash.
 *
 * Errors are td_error values (engine.h): TD_ERR_INVALID for bad arguments,
 * refused paths and I/O failures, TD_ERR_STATE for files that are not a
 * valid checkpoint. The HDF5 library's own error printing is suppressed
 * inside these calls; its innermost message is appended to ours.
 */
#ifndef TISSUED_H5_H
#define TISSUED_H5_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "tissued/engine.h"
#include "tissued/scene.h"

/* Version of the layout written; readers accept files with the same major. */
#define TD_H5_LAYOUT_VERSION "1.0"
#define TD_CKPT_FORMAT "tissued-checkpoint"
/* 1: one tissue; 2: an ensemble of R > 1 replicas. A 1-replica checkpoint is written as
   format 1, so that every tissued reads it; readers accept both. */
#define TD_CKPT_FORMAT_VERSION 2
#define TD_REC_FORMAT "tissued-recording"

/* ------------------------------------------------------------------ */
/* Safe file names                                                     */
/* ------------------------------------------------------------------ */

/*
 * Resolve a file name given by a client (protocol command) inside data_dir.
 * Refused, with a message saying why: empty names, absolute paths, any ".."
 * component, names whose existing parent directories resolve (through
 * symlinks) outside data_dir, a name that is itself a symlink, a name that
 * is a directory, and (when must_exist is false and overwrite is false) an
 * existing file. must_exist: the file is to be read (restore) and has to
 * exist. On success *out (size out_size) holds data_dir "/" name.
 */
td_status td_h5_safe_path(const char *data_dir, const char *name, bool must_exist,
                          bool overwrite, char *out, size_t out_size, td_error *err);

/* ------------------------------------------------------------------ */
/* Recording                                                           */
/* ------------------------------------------------------------------ */

typedef struct {
    const char *scene_json;  /* provenance: the canonical scene JSON ("" if NULL) */
    const char *author;      /* /h5md/author name; NULL: $USER, else "unknown" */
    int flush_every;         /* flush after this many observable samples (default 100) */
    double flush_seconds;    /* flush at a sample when this much wall time has passed (default 1) */
    int deflate;             /* gzip level 0-9 for snapshot datasets (default 4) */
    bool overwrite;          /* replace an existing file (default false: refuse) */
} td_rec_options;

void td_rec_options_default(td_rec_options *o);

typedef struct td_rec td_rec;

/*
 * Create the file, write /h5md, /parameters (the sim's parameters now) and
 * /provenance, create every dataset, log the current parameters as the
 * first parameter-log row, then switch to SWMR writing.
 */
td_rec *td_rec_create(const char *path, const td_sim *sim, const td_rec_options *opt,
                      td_error *err);
/* One observable sample at the sim's current step (obs NULL: measured here). stage: protocol
   stage index or -1. */
td_status td_rec_sample(td_rec *rec, td_sim *sim, const td_observables *obs, int stage,
                        td_error *err);
/* One snapshot: positions, polygons (CSR), per-cell and per-edge fields, Lees-Edwards. */
td_status td_rec_snapshot(td_rec *rec, td_sim *sim, td_error *err);
/* Log the sim's parameters as now in force, with the step and a short source ("stage 2",
   "set v"); truncated to 47 characters. */
td_status td_rec_log_params(td_rec *rec, const td_sim *sim, const char *source, td_error *err);
td_status td_rec_flush(td_rec *rec, td_error *err);
/* Flush and close; frees rec even on error. NULL is a no-op. */
td_status td_rec_close(td_rec *rec, td_error *err);

/*
 * Ensembles: the same recording of R replicas (sims[0..R), all at one step, with common
 * parameters; an ensemble hands them out with td_ens_sims). R = 1 writes exactly the
 * single-run layout (the functions above are these with R = 1). R > 1 (HDF5_LAYOUT.md,
 * "Ensembles"): /provenance@replicas and replica_seeds; each per-replica observable's value is
 * the ensemble mean, with se (standard error, n - 1) and replicas [n, R]; every replica's
 * snapshots under /replicas/<r>/, /particles and /tissue being replica 0's. obs: R
 * observables (or NULL: measured here). Calls with another R than the recording's, or with
 * replicas at different steps, are refused.
 */
td_rec *td_rec_create_ens(const char *path, td_sim *const *sims, int replicas,
                          const td_rec_options *opt, td_error *err);
td_status td_rec_sample_ens(td_rec *rec, td_sim *const *sims, int replicas,
                            const td_observables *obs, int stage, td_error *err);
td_status td_rec_snapshot_ens(td_rec *rec, td_sim *const *sims, int replicas, td_error *err);
td_status td_rec_log_params_ens(td_rec *rec, td_sim *const *sims, int replicas,
                                const char *source, td_error *err);

/* The HDF5 name of the sample table's quantity q (scene.h: td_sample_quantity_name), recorded
   as /observables/<name>/value: "stress_xy" for "sxy", ...; NULL when q is out of range. */
const char *td_rec_quantity_h5_name(int q);

/* Counters for tests and status replies. */
int td_rec_replicas(const td_rec *rec);
int64_t td_rec_n_samples(const td_rec *rec);
int64_t td_rec_n_snapshots(const td_rec *rec);
const char *td_rec_path(const td_rec *rec);

/* ------------------------------------------------------------------ */
/* Checkpoints                                                         */
/* ------------------------------------------------------------------ */

/* What a checkpoint carries besides the engine state. */
typedef struct {
    char *scene_json;          /* canonical scene JSON (owned; NULL/"" when none) */
    td_schedule_cursor cursor; /* where the run is in the scene's protocol */
    int64_t written_unix;      /* when it was written (seconds since 1970), set by the writer */
    int replicas;              /* how many states the file holds (1: a single run) */
} td_ckpt_meta;

/*
 * Export the sim's state and write it with meta atomically to path
 * (an existing checkpoint there is replaced: that is the point of periodic
 * checkpoints; callers that must not overwrite check with td_h5_safe_path).
 */
td_status td_ckpt_write_sim(const char *path, const td_sim *sim, const char *scene_json,
                            const td_schedule_cursor *cursor, td_error *err);
td_status td_ckpt_write(const char *path, const td_state *st, const char *scene_json,
                        const td_schedule_cursor *cursor, td_error *err);
/*
 * Read and verify a checkpoint. On success *st and *meta are filled (free
 * with td_state_free and td_ckpt_meta_free); on error both are zeroed.
 */
td_status td_ckpt_read(const char *path, td_state *st, td_ckpt_meta *meta, td_error *err);
/* td_ckpt_read then td_sim_from_state. */
td_sim *td_ckpt_load_sim(const char *path, td_ckpt_meta *meta, td_error *err);

/*
 * Ensembles (HDF5_LAYOUT.md, "Ensemble checkpoints"): every replica's state, their seeds, R,
 * the scene and the cursor. The replicas must share step, size, box and
 * parameters (an ensemble's do); a set that does not is refused. R = 1 writes the single-run
 * format 1 exactly; R > 1 format 2. The single-tissue calls above are these with R = 1, and
 * td_ckpt_read / td_ckpt_load_sim refuse a file of R > 1 replicas (naming R) rather than
 * take one of them.
 */
td_status td_ckpt_write_ens(const char *path, td_sim *const *sims, int replicas,
                            const char *scene_json, const td_schedule_cursor *cursor,
                            td_error *err);
td_status td_ckpt_write_states(const char *path, const td_state *states, int replicas,
                               const char *scene_json, const td_schedule_cursor *cursor,
                               td_error *err);
/* Read and verify either format: *states = meta->replicas states (free with
   td_ckpt_states_free); on error *states is NULL and meta zeroed. Refused with a message:
   R out of range, a replica group missing, replica_seeds of another length, a replica's or
   the file's checksum mismatch, replicas that disagree (step, size, parameters). */
td_status td_ckpt_read_ens(const char *path, td_state **states, td_ckpt_meta *meta,
                           td_error *err);
/* td_ckpt_read_ens then td_sim_from_state for each: meta->replicas sims in a malloc'ed
   array (the caller owns both: td_ckpt_sims_free, or hand the sims to td_ens_from_sims and
   free() the array). */
td_sim **td_ckpt_load_sims(const char *path, td_ckpt_meta *meta, td_error *err);
void td_ckpt_states_free(td_state *states, int replicas);
void td_ckpt_sims_free(td_sim **sims, int replicas);
void td_ckpt_meta_free(td_ckpt_meta *meta);

/* 64-bit FNV-1a checksum of a state (every field in a fixed order), as stored in a checkpoint. */
uint64_t td_state_checksum(const td_state *st);

/* Process-wide HDF5 life cycle for executables: td_h5_process_begin() first
   thing in main, td_h5_process_end() before returning (see h5util.c: works
   around HDF5's exit-time crash after a failed write). */
void td_h5_process_begin(void);
void td_h5_process_end(void);

#endif
