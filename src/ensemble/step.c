/*
 * Stepping an ensemble: one parallel region per call, one part per replica.
 *
 * Each part saves its replica's state, then steps it in short chunks; a part
 * whose step fails publishes the failing step (an atomic minimum) and the
 * others stop there instead of stepping on to the end.
 * After the region, replicas that are not at that common step (or may be
 * mid-step: a failed sub-stepped step leaves the last good sub-step) are
 * restored from their saved state and stepped to it, which is exact.
 */
#include "ens_internal.h"

#include <stdlib.h>

/* Steps between looks at the shared failure step (cheap: one atomic load). */
#define STEP_CHUNK 16

typedef struct {
    td_ens *e;
    int64_t s0, n;
    atomic_llong fail_step; /* lowest step some replica could not take; INT64_MAX: none */
    td_status *st;          /* per replica */
    td_error *errs;         /* per replica */
    int64_t *failed_at;     /* per replica: the step it could not take, 0 if none */
} step_job;

static void publish_failure(step_job *j, int r, int64_t step)
{
    j->failed_at[r] = step;
    long long cur = atomic_load(&j->fail_step);
    while (step < cur && !atomic_compare_exchange_weak(&j->fail_step, &cur, step)) {
    }
}

static void step_part(void *arg, int r)
{
    step_job *j = arg;
    td_sim *sim = j->e->sims[r];
    td_state_free(&j->e->saved[r]);
    j->st[r] = td_sim_export_state(sim, &j->e->saved[r], &j->errs[r]);
    if (j->st[r] != TD_OK) {
        publish_failure(j, r, j->s0 + 1); /* cannot be rolled back: nobody may step */
        return;
    }
    int64_t at = j->s0, end = j->s0 + j->n;
    while (at < end) {
        /* Step up to the lowest failing step known so far, trying that step too: a
           replica that fails at the same step must find out, so that the lowest such r is
           named whatever the timing (one step too far is undone like the rest). */
        int64_t stop = atomic_load(&j->fail_step);
        int64_t to = end < stop ? end : stop;
        if (to - at > STEP_CHUNK)
            to = at + STEP_CHUNK;
        if (to <= at)
            return;
        j->st[r] = td_sim_step(sim, to - at, &j->errs[r]);
        td_view v;
        td_sim_view(sim, &v);
        at = v.step;
        if (j->st[r] != TD_OK) {
            publish_failure(j, r, at + 1);
            return;
        }
    }
}

typedef struct {
    td_ens *e;
    int64_t target;
    const td_status *st;
    td_status *rst; /* per replica */
    td_error *rerr;
} rollback_job;

static void rollback_part(void *arg, int r)
{
    rollback_job *j = arg;
    td_sim *sim = j->e->sims[r];
    td_view v;
    td_params p;
    td_sim_view(sim, &v);
    td_sim_get_params(sim, &p);
    bool maybe_mid_step = j->st[r] != TD_OK && p.max_substeps > 1;
    j->rst[r] = TD_OK;
    /* no saved state: its export failed and it took no step (it is at the target) */
    if (!j->e->saved[r].x || (v.step == j->target && !maybe_mid_step))
        return;
    td_sim *back = td_sim_from_state(&j->e->saved[r], &j->rerr[r]);
    if (!back) {
        j->rst[r] = j->rerr[r].code;
        return;
    }
    td_view b;
    td_sim_view(back, &b);
    j->rst[r] = td_sim_step(back, j->target - b.step, &j->rerr[r]);
    if (j->rst[r] != TD_OK) { /* it took these steps once: cannot happen */
        td_sim_free(back);
        return;
    }
    td_sim_free(sim);
    j->e->sims[r] = back;
}

td_status td_ens_step(td_ens *e, int64_t nsteps, td_error *err)
{
    if (nsteps <= 0)
        return TD_OK;
    if (e->replicas == 1)
        return td_sim_step(e->sims[0], nsteps, err); /* exactly the single run */
    int R = e->replicas;
    td_view v0;
    td_sim_view(e->sims[0], &v0);
    step_job j = {.e = e, .s0 = v0.step, .n = nsteps};
    atomic_init(&j.fail_step, INT64_MAX);
    j.st = calloc((size_t)R, sizeof *j.st);
    j.errs = calloc((size_t)R, sizeof *j.errs);
    j.failed_at = calloc((size_t)R, sizeof *j.failed_at);
    if (!j.st || !j.errs || !j.failed_at) {
        free(j.st);
        free(j.errs);
        free(j.failed_at);
        return td_fail(err, TD_ERR_NOMEM, "out of memory stepping %d replicas", R);
    }
    td_pool_run(e->pool, step_part, &j, R);
    int64_t fail = atomic_load(&j.fail_step);
    td_status out = TD_OK;
    if (fail != INT64_MAX) {
        /* the reported replica: the lowest r whose failure is at the lowest step */
        int bad = 0;
        while (j.failed_at[bad] != fail)
            bad++;
        rollback_job rb = {.e = e, .target = fail - 1, .st = j.st};
        rb.rst = calloc((size_t)R, sizeof *rb.rst);
        rb.rerr = calloc((size_t)R, sizeof *rb.rerr);
        if (!rb.rst || !rb.rerr) {
            out = td_fail(err, TD_ERR_NOMEM,
                          "out of memory restoring the replicas after replica %d failed; the "
                          "replicas are at different steps", bad);
        } else {
            td_pool_run(e->pool, rollback_part, &rb, R);
            int rbad = -1;
            for (int r = 0; r < R && rbad < 0; r++)
                if (rb.rst[r] != TD_OK)
                    rbad = r;
            if (rbad >= 0)
                out = td_fail(err, rb.rst[rbad],
                              "replica %d failed and replica %d could not be restored (%.150s); "
                              "the replicas are at different steps", bad, rbad, rb.rerr[rbad].msg);
            else
                out = td_ens_fail_replica(e, bad, &j.errs[bad], err);
        }
        free(rb.rst);
        free(rb.rerr);
    }
    free(j.st);
    free(j.errs);
    free(j.failed_at);
    return out;
}
