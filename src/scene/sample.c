/* The sample object: one line of `tissued run` output, one message of the server's stream. */
#include "tissued/scene.h"

#include <math.h>
#include <stddef.h>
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

/* The observables of a sample, in output order: the engine's td_observables, then the
   T1 count from the view. The ensemble's statistics walk the same table. */
static const struct {
    const char *name;
    ptrdiff_t offset; /* into td_observables; -1: t1_count, from the view */
} quantities[TD_SAMPLE_N_QUANTITIES] = {
    {"sxx", offsetof(td_observables, sxx)},
    {"sxy", offsetof(td_observables, sxy)},
    {"syy", offsetof(td_observables, syy)},
    {"sxx_aw", offsetof(td_observables, sxx_aw)},
    {"sxy_aw", offsetof(td_observables, sxy_aw)},
    {"syy_aw", offsetof(td_observables, syy_aw)},
    {"energy", offsetof(td_observables, energy)},
    {"shape_index", offsetof(td_observables, shape_index)},
    /* area_sum equals Lx*Ly in a valid tissue and min_area > 0: a live check of
       the tissue for anyone reading the stream, without a snapshot */
    {"area_sum", offsetof(td_observables, area_sum)},
    {"min_area", offsetof(td_observables, min_area)},
    {"t1_count", -1},
};

const char *td_sample_quantity_name(int q)
{
    return q >= 0 && q < TD_SAMPLE_N_QUANTITIES ? quantities[q].name : NULL;
}

double td_sample_quantity(const td_observables *obs, const td_view *v, int q)
{
    if (q == TD_SAMPLE_N_QUANTITIES - 1)
        return (double)v->t1_count;
    return *(const double *)((const char *)obs + quantities[q].offset);
}

void td_sample_quantity_put(td_observables *obs, int q, double x)
{
    if (q >= 0 && q < TD_SAMPLE_N_QUANTITIES - 1)
        *(double *)((char *)obs + quantities[q].offset) = x;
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
    /* the observables if measured; t1_count (the last) always */
    for (int q = obs ? 0 : TD_SAMPLE_N_QUANTITIES - 1; q < TD_SAMPLE_N_QUANTITIES; q++)
        td_sample_add_number(o, quantities[q].name, td_sample_quantity(obs, &v, q));
    return o;
}
