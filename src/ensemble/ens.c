/* The ensemble handle: building the replicas, taking sims over, parameters. */
#include "ens_internal.h"

#include <stdlib.h>
#include <string.h>

td_status td_ens_fail_replica(const td_ens *e, int r, const td_error *e_r, td_error *err)
{
    if (e->replicas == 1)
        return td_fail(err, e_r->code, "%s", e_r->msg);
    return td_fail(err, e_r->code, "replica %d: %.290s", r, e_r->msg);
}

/* The handle with its pool and arrays, no sims yet. */
static td_ens *ens_alloc(int replicas, int threads, td_error *err)
{
    if (replicas < 1 || replicas > TD_ENS_MAX_REPLICAS) {
        td_fail(err, TD_ERR_INVALID, "ensemble.replicas: must be an integer in [1, %d] (got %d)",
                TD_ENS_MAX_REPLICAS, replicas);
        return NULL;
    }
    if (td_threads_check(threads, "threads", err) != TD_OK)
        return NULL;
    td_ens *e = calloc(1, sizeof *e);
    if (!e) {
        td_fail(err, TD_ERR_NOMEM, "out of memory allocating the ensemble");
        return NULL;
    }
    e->replicas = replicas;
    e->threads = threads;
    e->sims = calloc((size_t)replicas, sizeof *e->sims);
    e->prepare_t1 = calloc((size_t)replicas, sizeof *e->prepare_t1);
    e->saved = replicas > 1 ? calloc((size_t)replicas, sizeof *e->saved) : NULL;
    if (!e->sims || !e->prepare_t1 || (replicas > 1 && !e->saved)) {
        td_ens_free(e);
        td_fail(err, TD_ERR_NOMEM, "out of memory allocating %d replicas", replicas);
        return NULL;
    }
    char msg[200];
    if (!(e->pool = td_pool_create(threads, msg, (int)sizeof msg))) {
        td_ens_free(e);
        td_fail(err, TD_ERR_NOMEM, "threads: %s", msg);
        return NULL;
    }
    return e;
}

void td_ens_free(td_ens *e)
{
    if (!e)
        return;
    for (int r = 0; e->sims && r < e->replicas; r++)
        td_sim_free(e->sims[r]); /* before the pool a sim may use */
    for (int r = 0; e->saved && r < e->replicas; r++)
        td_state_free(&e->saved[r]);
    td_pool_free(e->pool);
    free(e->sims);
    free(e->prepare_t1);
    free(e->saved);
    free(e);
}

/* Give the sims their threads: the pool to a lone replica, none to several. */
static void attach_pools(td_ens *e)
{
    for (int r = 0; r < e->replicas; r++)
        td_sim_attach_pool(e->sims[r], e->replicas == 1 ? e->pool : NULL);
}

typedef struct {
    td_ens *e;
    const td_scene *scene;
    const atomic_int *cancel;
    atomic_int failed;  /* a part failed: the parts not yet started need not run */
    td_error *errs;     /* one per replica */
} build_job;

static void build_part(void *arg, int r)
{
    build_job *j = arg;
    td_error *err = &j->errs[r];
    if (atomic_load(&j->failed) || (j->cancel && atomic_load(j->cancel))) {
        td_fail(err, TD_ERR_CANCELLED, "cancelled");
        return;
    }
    td_lattice lat = j->scene->lattice;
    lat.seed = td_ens_replica_seed(lat.seed, r);
    td_sim *sim = td_sim_create_cancellable(&lat, &j->scene->params, j->cancel, err);
    if (sim) {
        /* threads as the ensemble steps it, before the preparation (most of a short run) */
        td_sim_attach_pool(sim, j->e->replicas == 1 ? j->e->pool : NULL);
        if (td_sim_prepare_cancellable(sim, &j->scene->prepare, j->cancel, &j->e->prepare_t1[r],
                                       err) != TD_OK) {
            td_sim_free(sim);
            sim = NULL;
        }
    }
    j->e->sims[r] = sim;
    if (!sim)
        atomic_store(&j->failed, 1);
}

td_ens *td_ens_create(const td_scene *scene, int replicas, int threads, const atomic_int *cancel,
                      td_error *err)
{
    td_ens *e = ens_alloc(replicas, threads, err);
    if (!e)
        return NULL;
    build_job j = {.e = e, .scene = scene, .cancel = cancel};
    atomic_init(&j.failed, 0);
    j.errs = calloc((size_t)replicas, sizeof *j.errs);
    if (!j.errs) {
        td_ens_free(e);
        td_fail(err, TD_ERR_NOMEM, "out of memory allocating %d replicas", replicas);
        return NULL;
    }
    if (replicas == 1)
        build_part(&j, 0); /* the pool works inside the one tissue */
    else
        td_pool_run(e->pool, build_part, &j, replicas);
    /* report the lowest replica's own failure, not a part skipped because of it */
    int bad = -1;
    for (int r = 0; r < replicas && bad < 0; r++)
        if (!e->sims[r] && j.errs[r].code != TD_ERR_CANCELLED)
            bad = r;
    for (int r = 0; r < replicas && bad < 0; r++)
        if (!e->sims[r])
            bad = r;
    if (bad >= 0) {
        bool cancelled = cancel && atomic_load(cancel);
        if (cancelled)
            td_fail(err, TD_ERR_CANCELLED, "cancelled");
        else
            td_ens_fail_replica(e, bad, &j.errs[bad], err);
        free(j.errs);
        td_ens_free(e);
        return NULL;
    }
    free(j.errs);
    return e;
}

td_ens *td_ens_from_sims(td_sim **sims, int replicas, int threads, td_error *err)
{
    if (!sims || replicas < 1) {
        td_fail(err, TD_ERR_INVALID, "ensemble: no sims (replicas %d)", replicas);
        return NULL;
    }
    td_view v0;
    td_sim_view(sims[0], &v0);
    for (int r = 1; r < replicas; r++) {
        td_view v;
        td_sim_view(sims[r], &v);
        if (v.step != v0.step || v.n_cells != v0.n_cells) {
            td_fail(err, TD_ERR_STATE,
                    "ensemble: replica %d is at step %lld with %d cells, replica 0 at step "
                    "%lld with %d cells; replicas must share step and size",
                    r, (long long)v.step, v.n_cells, (long long)v0.step, v0.n_cells);
            return NULL;
        }
    }
    td_ens *e = ens_alloc(replicas, threads, err);
    if (!e)
        return NULL;
    memcpy(e->sims, sims, (size_t)replicas * sizeof *sims);
    attach_pools(e);
    return e;
}

int td_ens_replicas(const td_ens *e)
{
    return e->replicas;
}

int td_ens_threads(const td_ens *e)
{
    return e->threads;
}

td_sim *td_ens_sim(td_ens *e, int r)
{
    return r >= 0 && r < e->replicas ? e->sims[r] : NULL;
}

td_sim *const *td_ens_sims(const td_ens *e)
{
    return e->sims;
}

int64_t td_ens_prepare_t1(const td_ens *e, int r)
{
    return r >= 0 && r < e->replicas ? e->prepare_t1[r] : 0;
}

td_status td_ens_set_params(td_ens *e, const td_params *p, td_error *err)
{
    /* the same checks on every sim: validating once makes it all or none */
    td_status s = td_params_validate(p, err);
    for (int r = 0; s == TD_OK && r < e->replicas; r++)
        s = td_sim_set_params(e->sims[r], p, err);
    return s;
}

void td_ens_get_params(const td_ens *e, td_params *out)
{
    td_sim_get_params(e->sims[0], out);
}
