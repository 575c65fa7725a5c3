/* The sample object: one line of `tissued run` output, one message of the server's stream. */
#include "tissued/scene.h"

cJSON *td_sample_json(const td_sim *sim, const td_observables *obs,
                      const td_protocol_cursor *cur)
{
    td_view v;
    td_params p;
    td_sim_view(sim, &v);
    td_sim_get_params(sim, &p);
    cJSON *o = cJSON_CreateObject();
    if (!o)
        return NULL;
    /* Fixed key order so that the output of a run is byte-for-byte reproducible. */
    cJSON_AddNumberToObject(o, "step", (double)v.step);
    cJSON_AddNumberToObject(o, "time", v.time);
    cJSON_AddNumberToObject(o, "strain", v.gamma);
    if (cur)
        cJSON_AddNumberToObject(o, "stage", cur->stage);
    cJSON_AddNumberToObject(o, "shear_rate", p.shear_rate);
    cJSON_AddNumberToObject(o, "v", p.v);
    cJSON_AddNumberToObject(o, "p0", p.p0);
    if (obs) {
        cJSON_AddNumberToObject(o, "sxx", obs->sxx);
        cJSON_AddNumberToObject(o, "sxy", obs->sxy);
        cJSON_AddNumberToObject(o, "syy", obs->syy);
        cJSON_AddNumberToObject(o, "sxx_aw", obs->sxx_aw);
        cJSON_AddNumberToObject(o, "sxy_aw", obs->sxy_aw);
        cJSON_AddNumberToObject(o, "syy_aw", obs->syy_aw);
        cJSON_AddNumberToObject(o, "energy", obs->energy);
        cJSON_AddNumberToObject(o, "shape_index", obs->shape_index);
    }
    cJSON_AddNumberToObject(o, "t1_count", (double)v.t1_count);
    return o;
}
