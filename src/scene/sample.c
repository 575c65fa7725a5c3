/* The sample object: one line of `tissued run` output, one message of the server's stream. */
#include "tissued/scene.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

/*
 * Add a number printed with the fewest digits that read back as exactly the
 * same double. cJSON's own printing stops at 15 digits when that is merely
 * close (0.0016681021210511197 became 0.00166810212105112), which loses the
 * last bits of every sample.
 */
static void add_exact(cJSON *o, const char *name, double v)
{
    if (!isfinite(v)) { /* JSON has no NaN/inf; the engine never hands them out */
        cJSON_AddNullToObject(o, name);
        return;
    }
    char buf[40];
    for (int digits = 15; digits <= 17; digits++) {
        snprintf(buf, sizeof buf, "%.*g", digits, v);
        if (strtod(buf, NULL) == v)
            break;
    }
    cJSON_AddRawToObject(o, name, buf);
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
    add_exact(o, "step", (double)v.step);
    add_exact(o, "time", v.time);
    add_exact(o, "strain", v.gamma);
    if (cur)
        add_exact(o, "stage", cur->stage);
    add_exact(o, "shear_rate", p.shear_rate);
    add_exact(o, "v", p.v);
    add_exact(o, "p0", p.p0);
    if (obs) {
        add_exact(o, "sxx", obs->sxx);
        add_exact(o, "sxy", obs->sxy);
        add_exact(o, "syy", obs->syy);
        add_exact(o, "sxx_aw", obs->sxx_aw);
        add_exact(o, "sxy_aw", obs->sxy_aw);
        add_exact(o, "syy_aw", obs->syy_aw);
        add_exact(o, "energy", obs->energy);
        add_exact(o, "shape_index", obs->shape_index);
        /* area_sum equals Lx*Ly in a valid tissue and min_area > 0: a live check of
           the tissue for anyone reading the stream, without a snapshot */
        add_exact(o, "area_sum", obs->area_sum);
        add_exact(o, "min_area", obs->min_area);
    }
    add_exact(o, "t1_count", (double)v.t1_count);
    return o;
}
