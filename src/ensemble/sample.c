/*
 * The sample object of an ensemble: the one builder of `tissued run`'s
 * sample lines and the server's stress stream (format: docs/SCENE.md and
 * protocol/PROTOCOL.md). It extends the single run's object (td_sample_json)
 * so that a 1-replica ensemble prints exactly a single run's keys.
 */
#include "ens_internal.h"

#include <stdio.h>
#include <stdlib.h>

cJSON *td_ens_sample_json(const td_ens *e, const td_ens_obs *obs, const td_schedule_cursor *cur,
                          bool per_replica)
{
    int R = e->replicas;
    if (obs && obs->replicas != R)
        obs = NULL; /* not a sample of this ensemble */
    /* replica 0's clock and parameters (shared), the means as the observables */
    cJSON *o = td_sample_json(e->sims[0], obs ? (R == 1 ? &obs->replica[0] : &obs->mean_obs) : NULL,
                              cur);
    if (!o)
        return NULL;
    if (R > 1) {
        /* t1_count (td_sample_json's last key) becomes the mean too */
        double t1_mean, t1_se;
        if (obs) {
            t1_mean = obs->mean[TD_ENS_T1_COUNT];
            t1_se = obs->se[TD_ENS_T1_COUNT];
        } else {
            double *t1 = malloc((size_t)R * sizeof *t1);
            if (!t1) {
                cJSON_Delete(o);
                return NULL;
            }
            for (int r = 0; r < R; r++) {
                td_view v;
                td_sim_view(e->sims[r], &v);
                t1[r] = (double)v.t1_count;
            }
            td_ens_mean_se(t1, R, 1, &t1_mean, &t1_se);
            free(t1);
        }
        cJSON_DeleteItemFromObjectCaseSensitive(o, "t1_count");
        td_sample_add_number(o, "t1_count", t1_mean);
        char key[40];
        for (int q = 0; q < TD_ENS_N_OBS; q++) {
            if (!obs && q != TD_ENS_T1_COUNT)
                continue;
            snprintf(key, sizeof key, "%s_se", td_ens_quantity_name(q));
            td_sample_add_number(o, key, q == TD_ENS_T1_COUNT ? t1_se : obs->se[q]);
        }
    }
    td_sample_add_number(o, "replicas", R);
    if (per_replica && obs) {
        cJSON *pr = cJSON_AddObjectToObject(o, "per_replica");
        for (int q = 0; pr && q < TD_ENS_N_OBS; q++) {
            cJSON *arr = cJSON_AddArrayToObject(pr, td_ens_quantity_name(q));
            if (!arr)
                break;
            for (int r = 0; r < R; r++)
                cJSON_AddItemToArray(arr, td_sample_number(obs->values[(size_t)r * TD_ENS_N_OBS + q]));
        }
    }
    return o;
}

cJSON *td_ens_replica_sample_json(const td_ens *e, const td_ens_obs *obs,
                                  const td_schedule_cursor *cur, int r)
{
    if (r < 0 || r >= e->replicas)
        return NULL;
    bool have = obs && obs->replicas == e->replicas;
    cJSON *o = td_sample_json(e->sims[r], have ? &obs->replica[r] : NULL, cur);
    if (o)
        td_sample_add_number(o, "replica", r);
    return o;
}
