/*
 * tissued steady-state estimate: is the shear stress of an ensemble steady since the
 * last parameter change, and what are its mean and error? A pure module (src/steady/):
 * no I/O, no global state, fed one ensemble sample at a time.
 *
 * The caller (the server) feeds every sample: the step, strain and time and the sxy of
 * each of the R replicas, and calls td_steady_reset at every parameter change (set, a
 * stage's parameters, reset, restore), so that the estimate covers one parameter set.
 *
 * The rule (protocol/PROTOCOL.md "Steady state" restates it for users; it is the drift
 * test of tissued_client.analysis.drift_test / steady_window, made incremental):
 *
 * 1. Blocks. The samples since the change are cut into blocks of equal length (a power of
 *    two samples): blocks of one sample until there are 2 x min_blocks of them, then
 *    neighbours merge pairwise whenever 4 x min_blocks blocks are complete, so there are
 *    always between 2 x min_blocks and 4 x min_blocks complete blocks (the block length
 *    grows with the window, as the correlation time demands), in O(R x blocks) memory.
 *    Only complete blocks count.
 * 2. Window. Like steady_window: drop the first 0, 10, 20, ... 50 % of the blocks
 *    (keeping at least min_blocks); the earliest start whose window passes the drift test
 *    (3) wins. When none passes, the estimate is the last half's, not steady.
 * 3. Drift test on the window's k blocks: y_i = block mean of the ensemble-mean sxy,
 *    p_i = (i + 1/2) / k. mean = average of y_i. A straight line is fitted to y_i against
 *    p_i: drift = its slope (the change of the mean across the window). Each error is
 *    estimated twice and the two pooled by their degrees of freedom:
 *      from time (block averaging): e_b = sd(y) / sqrt(k) x sqrt((1 + rho) / (1 - rho))
 *      with k - 1 dof, where rho is the lag-1 correlation of the block means (of each
 *      replica's, about its own window mean, pooled; + 1/k for its bias; clamped to
 *      [0, 0.6]): blocks not yet long against the correlation time leave neighbours
 *      correlated and the plain sd(y) / sqrt(k) short (its 2-error interval covered a
 *      known mean ~91 % of the time under AR(1) noise with blocks of 3 correlation times,
 *      ~94-95 % with the factor); and the slope's standard error from the residuals about
 *      the line, d_b, with k - 2 dof, widened by the same factor with rho_d the lag-1
 *      correlation of those residuals (of each replica's about its own line, pooled;
 *      + 2/k for its bias about a line; clamped likewise): the slope weights the block
 *      means smoothly, so the factor is the mean's to within a few % (docs/VALIDATION.md
 *      2d); without it a known zero drift was covered 80 % of the time, not 95 %, with
 *      blocks of 0.6 correlation times;
 *      from the replicas (R >= 2, exact for independent replicas whatever the correlation
 *      time): each replica's own window mean and slope; e_r = sd(means) / sqrt(R),
 *      d_r = sd(slopes) / sqrt(R), each with R - 1 dof;
 *      err^2 = ((k-1) e_b^2 + (R-1) e_r^2) / (k + R - 2), and drift_err likewise.
 *    With scale = max(|mean|, floor_frac x sd of single values about the mean) the window
 *    passes when
 *      |drift| <= z x drift_err + rel_tol x scale   (no significant trend, or a tiny one)
 *      z x drift_err <= resolve x scale             (long enough to have seen a drift of
 *                                                    resolve x the mean: too noisy is not steady)
 *      |y_j - mean of the others| <= z_end x their sd x sqrt(1 + 1/(k-1)) for the first
 *      and the newest block j       (no transient left at the start, no jump at the end:
 *                                    either hides itself from the line fit by its residual,
 *                                    the more so as rho_d widens drift_err)
 *    The floor keeps the rule usable at a mean near zero (no shear), where Python's
 *    relative conditions never pass.
 * 4. Steady now (steady_now) = the window passes, and since the change the strain has moved
 *    by at least min_strain and the time by at least min_time. The window test runs when a
 *    block completes, so a change in the series shows in the estimate within one block.
 * 5. Steady (steady) is sticky: true from the first sample that was steady now (reached_step,
 *    _strain, _time) until the estimate is reset (a parameter change) or re-armed
 *    (td_steady_rearm: a stage change), while the mean, its error and steady_now go on
 *    following the series. A user watching the flag sees it set once, not flicker.
 *
 * Differences from the Python rule, on purpose: the window's blocks are the estimate's
 * (10 to 40 of them, a power-of-two number of samples each) rather than exactly 10; the
 * errors pool the replicas' spread with block averaging; the scale has a floor; and
 * minimum strain and time since the change replace "a transient long enough".
 */
#ifndef TISSUED_STEADY_H
#define TISSUED_STEADY_H

#include <stdbool.h>
#include <stdint.h>

#include "tissued/engine.h"

typedef struct {
    int min_blocks;     /* blocks in a tested window (>= 4); default 10 (Python's STEADY_BLOCKS) */
    double z;           /* default 2 (STEADY_Z) */
    double z_end;       /* default 3: the window's first and newest blocks, each against the others */
    double rel_tol;     /* default 0.02 (STEADY_REL_TOL) */
    double resolve;     /* default 0.5 (STEADY_RESOLVE) */
    double floor_frac;  /* default 0.25: scale floor as a fraction of the single-value sd */
    double min_strain;  /* |strain - strain at the change| needed; default 0 */
    double min_time;    /* time since the change needed; default 0 */
} td_steady_config;

typedef struct {
    int64_t since_step;   /* the step of the last change (reset) */
    double since_strain, since_time;
    int64_t samples;      /* samples since the change */
    int blocks;           /* blocks in the reported window (0: too few samples to test) */
    int64_t block_samples; /* samples per block */
    int64_t window_step;  /* first step of the reported window (since_step when none) */
    double sxy_mean;      /* window mean; with no window yet the mean of all samples (NAN: none) */
    double sxy_err;       /* its standard error (NAN until a window exists) */
    double drift, drift_err; /* NAN until a window exists */
    bool steady;          /* reached since the last reset or re-arm (sticky, rule 5) */
    bool steady_now;      /* the rule at the latest sample (rule 4) */
    int64_t reached_step; /* the sample where steady was reached; -1 while not */
    double reached_strain, reached_time; /* there; NAN while not */
    /* why it is or is not steady, one sentence */
    char reason[280];
} td_steady_estimate;

typedef struct td_steady td_steady;

/* The defaults above. */
void td_steady_config_default(td_steady_config *c);
/* Checks the config (clear message on a bad field). */
td_status td_steady_config_check(const td_steady_config *c, td_error *err);

/* An estimate for R replicas (R >= 1) with its config (NULL: defaults), reset at step 0. */
td_steady *td_steady_create(const td_steady_config *c, int replicas, td_error *err);
void td_steady_free(td_steady *s);
int td_steady_replicas(const td_steady *s);
const td_steady_config *td_steady_get_config(const td_steady *s);
/* A new config (e.g. minimum strain for the new shear rate); takes effect at once. */
td_status td_steady_set_config(td_steady *s, const td_steady_config *c, td_error *err);

/* Forget every sample: a parameter change at this state. */
void td_steady_reset(td_steady *s, int64_t step, double strain, double time);
/* Keep the samples but clear the sticky flag (a stage entered with the same parameters): it
   is set again at the next sample that is steady now. */
void td_steady_rearm(td_steady *s);

/* One sample: sxy[r] for each of the R replicas. A non-finite value is refused
   (TD_ERR_INVALID) and the estimate is left as it was. */
td_status td_steady_add(td_steady *s, int64_t step, double strain, double time, const double *sxy,
                        td_error *err);

/* The estimate now (cheap: the window test runs when a block completes; the reason is
   printed here, for whoever reads it, from the numbers the window test kept). */
void td_steady_get(const td_steady *s, td_steady_estimate *out);
/* td_steady_get's steady alone (no reason printed): reached since the last reset or re-arm. */
bool td_steady_reached(const td_steady *s);

#endif
