/* The sample object: one line of `tissued run` output, one message of the server's stream. */
#include "tissued/scene.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

/*
 * A number printed with the fewest digits that read back as exactly the
 * same double. cJSON's own printing stops at 15 digits when that is merely
 * close (0.0016681021210511197 became 0.00166810212105112), which loses the
 * last bits of every sample.
 */
cJSON *td_sample_number(double v)
{
    if (!isfinite(v)) /* JSON has no NaN/inf; the engine never hands them out */
        return cJSON_CreateNull();
    char buf[40];
    for (int digits = 15; digits <= 17; digits++) {
        snprintf(buf, sizeof buf, "%.*g", digits, v);
        if (strtod(buf, NULL) == v)
            break;
    }
    return cJSON_CreateRaw(buf);
}

void td_sample_add_number(cJSON *o, const char *name, double v)
{
    cJSON_AddItemToObject(o, name, td_sample_number(v));
}

cJSON *td_sample_json(const td_sim *sim, const td_observables *obs,
                      const td_schedule_cursor *cur)
{
    td_view v;
    td_params p;
    td_sim_view(sim, &v);
    td_sim_get_params(sim, &p);
    cJSON *o = cJSON_CreateObject();
    if (!o)
        return NULL;
    /* Fixed key order so that the output of a run is byte-for-byte reproducible. */
    td_sample_add_number(o, "step", (double)v.step);
    td_sample_add_number(o, "time", v.time);
    td_sample_add_number(o, "strain", v.gamma);
    if (cur)
        td_sample_add_number(o, "stage", cur->stage);
    td_sample_add_number(o, "shear_rate", p.shear_rate);
    td_sample_add_number(o, "v", p.v);
    td_sample_add_number(o, "p0", p.p0);
    if (obs) {
        td_sample_add_number(o, "sxx", obs->sxx);
        td_sample_add_number(o, "sxy", obs->sxy);
        td_sample_add_number(o, "syy", obs->syy);
        td_sample_add_number(o, "sxx_aw", obs->sxx_aw);
        td_sample_add_number(o, "sxy_aw", obs->sxy_aw);
        td_sample_add_number(o, "syy_aw", obs->syy_aw);
        td_sample_add_number(o, "energy", obs->energy);
        td_sample_add_number(o, "shape_index", obs->shape_index);
        /* area_sum equals Lx*Ly in a valid tissue and min_area > 0: a live check of
           the tissue for anyone reading the stream, without a snapshot */
        td_sample_add_number(o, "area_sum", obs->area_sum);
        td_sample_add_number(o, "min_area", obs->min_area);
    }
    td_sample_add_number(o, "t1_count", (double)v.t1_count);
    return o;
}
