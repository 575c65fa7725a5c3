/* Observables across replicas: each replica measured in parallel, statistics in order. */
#include "ens_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* the ensemble's quantities are the sample's, in its order */
_Static_assert(TD_ENS_N_OBS == TD_SAMPLE_N_QUANTITIES && TD_ENS_T1_COUNT == TD_ENS_N_OBS - 1,
               "td_ens_quantity follows the sample's table (scene.h)");

const char *td_ens_quantity_name(int q)
{
    return td_sample_quantity_name(q);
}

void td_ens_mean_se(const double *x, int n, int stride, double *mean, double *se)
{
    double sum = 0;
    for (int i = 0; i < n; i++)
        sum += x[(size_t)i * stride];
    double m = n > 0 ? sum / n : 0;
    double ss = 0;
    for (int i = 0; i < n; i++) {
        double d = x[(size_t)i * stride] - m;
        ss += d * d;
    }
    *mean = m;
    *se = n >= 2 ? sqrt(ss / (n - 1)) / sqrt((double)n) : 0;
}

void td_ens_obs_free(td_ens_obs *o)
{
    free(o->replica);
    free(o->values);
    memset(o, 0, sizeof *o);
}

typedef struct {
    td_ens *e;
    td_ens_obs *out;
    td_status *st;
    td_error *errs;
} measure_job;

static void measure_part(void *arg, int r)
{
    measure_job *j = arg;
    td_sim *sim = j->e->sims[r];
    td_observables *o = &j->out->replica[r];
    j->st[r] = td_sim_measure(sim, o, &j->errs[r]);
    if (j->st[r] != TD_OK)
        return;
    td_view v;
    td_sim_view(sim, &v);
    double *row = &j->out->values[(size_t)r * TD_ENS_N_OBS];
    for (int q = 0; q < TD_ENS_N_OBS; q++)
        row[q] = td_sample_quantity(o, &v, q);
    for (int q = 0; q < TD_ENS_N_OBS; q++)
        if (!isfinite(row[q])) {
            j->st[r] = td_fail(&j->errs[r], TD_ERR_UNSTABLE,
                               "step %lld: non-finite observables (stress or energy); the tissue "
                               "blew up", (long long)v.step);
            return;
        }
}

td_status td_ens_measure(td_ens *e, td_ens_obs *out, td_error *err)
{
    int R = e->replicas;
    if (out->replicas != R || !out->replica || !out->values) {
        td_ens_obs_free(out);
        out->replica = calloc((size_t)R, sizeof *out->replica);
        out->values = calloc((size_t)R * TD_ENS_N_OBS, sizeof *out->values);
        if (!out->replica || !out->values) {
            td_ens_obs_free(out);
            return td_fail(err, TD_ERR_NOMEM, "out of memory measuring %d replicas", R);
        }
        out->replicas = R;
    }
    td_status st1;
    td_error err1;
    measure_job j = {.e = e, .out = out, .st = &st1, .errs = &err1};
    if (R > 1) {
        j.st = calloc((size_t)R, sizeof *j.st);
        j.errs = calloc((size_t)R, sizeof *j.errs);
        if (!j.st || !j.errs) {
            free(j.st);
            free(j.errs);
            return td_fail(err, TD_ERR_NOMEM, "out of memory measuring %d replicas", R);
        }
        td_pool_run(e->pool, measure_part, &j, R);
    } else {
        measure_part(&j, 0);
    }
    td_status s = TD_OK;
    for (int r = 0; r < R && s == TD_OK; r++)
        if (j.st[r] != TD_OK)
            s = td_ens_fail_replica(e, r, &j.errs[r], err);
    if (R > 1) {
        free(j.st);
        free(j.errs);
    }
    if (s != TD_OK)
        return s;
    for (int q = 0; q < TD_ENS_N_OBS; q++) {
        td_ens_mean_se(&out->values[q], R, TD_ENS_N_OBS, &out->mean[q], &out->se[q]);
        td_sample_quantity_put(&out->mean_obs, q, out->mean[q]);
    }
    return TD_OK;
}
