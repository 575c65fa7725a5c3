/*
 * The live-parameter table: one row per field of td_params, used by the
 * scene parser (tissue/dynamics/protocol set) and by the server's
 * get/set/help. Ranges mirror td_params_validate in src/engine/params.c so
 * that a bad value is reported here with its key's path; the engine's
 * validation stays the final word (and checks cross-field rules).
 */
#include "tissued/scene.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "scene_json.h"

#define ROW(field, type, lo, lo_open, hi, hi_open, section, doc) \
    { #field, offsetof(td_params, field), type, lo, hi, lo_open, hi_open, true, section, doc }

static const td_param_info table[] = {
    ROW(p0, TD_PTYPE_DOUBLE, 0.0, true, 100.0, false, "tissue",
        "target shape index P0/sqrt(A0), same for every cell"),
    ROW(kA, TD_PTYPE_DOUBLE, 0.0, false, 1e6, false, "tissue", "area stiffness"),
    ROW(kP, TD_PTYPE_DOUBLE, 0.0, false, 1e6, false, "tissue", "perimeter stiffness"),
    ROW(v, TD_PTYPE_DOUBLE, 0.0, false, 1e4, false, "dynamics", "motility speed v0"),
    ROW(Dr, TD_PTYPE_DOUBLE, 0.0, false, 1e6, false, "dynamics",
        "rotational diffusion of the polarity angle"),
    ROW(l_T1, TD_PTYPE_DOUBLE, 0.0, true, 10.0, false, "dynamics",
        "edge length below which a T1 transition happens"),
    ROW(t1_new_length, TD_PTYPE_DOUBLE, 0.0, true, 10.0, false, "dynamics",
        "length of the edge a T1 creates (must exceed l_T1)"),
    ROW(shear_rate, TD_PTYPE_DOUBLE, -1e3, false, 1e3, false, "dynamics",
        "imposed shear rate d(gamma)/dt"),
    ROW(dt, TD_PTYPE_DOUBLE, 0.0, true, 10.0, false, "dynamics", "time step"),
    ROW(zeta, TD_PTYPE_DOUBLE, 0.0, true, 1e6, false, "dynamics", "drag coefficient"),
    ROW(motility_weight_sum, TD_PTYPE_DOUBLE, 0.0, false, 10.0, false, "dynamics",
        "sum of the motility weights w_i at a vertex (2/7 reproduces the paper; 1/6: its literal "
        "formula)"),
    ROW(max_move_fraction, TD_PTYPE_DOUBLE, 0.0, true, 100.0, false, "dynamics",
        "instability guard: a vertex may move at most this fraction of l_T1 per step"),
    ROW(max_substeps, TD_PTYPE_INT, 1.0, false, 1000.0, false, "dynamics",
        "1: a too-large move is an instability; >1: retry the step as up to this many sub-steps"),
    ROW(integrator, TD_PTYPE_INTEGRATOR, 0.0, false, 1.0, false, "dynamics",
        "\"euler\" (explicit Euler, the paper's) or \"heun\" (predictor-corrector)"),
};

#define N_ROWS ((int)(sizeof table / sizeof table[0]))

/* set_mask in td_stage has one bit per row. */
_Static_assert(sizeof table / sizeof table[0] <= 32, "td_stage.set_mask has 32 bits");

static const char *integrator_names[] = {"euler", "heun"};

const td_param_info *td_param_table(int *n)
{
    if (n)
        *n = N_ROWS;
    return table;
}

const td_param_info *td_param_find(const char *name)
{
    if (!name)
        return NULL;
    for (int i = 0; i < N_ROWS; i++)
        if (strcmp(table[i].name, name) == 0)
            return &table[i];
    return NULL;
}

double td_param_get(const td_param_info *info, const td_params *p)
{
    const char *base = (const char *)p + info->offset;
    switch (info->type) {
    case TD_PTYPE_INT: {
        int v;
        memcpy(&v, base, sizeof v);
        return v;
    }
    case TD_PTYPE_INTEGRATOR: {
        td_integrator v;
        memcpy(&v, base, sizeof v);
        return (double)v;
    }
    default: {
        double v;
        memcpy(&v, base, sizeof v);
        return v;
    }
    }
}

td_status td_param_from_json(const td_param_info *info, const cJSON *value, const char *path,
                             td_params *p, td_error *err)
{
    char *base = (char *)p + info->offset;
    if (info->type == TD_PTYPE_INTEGRATOR) {
        char got[64];
        if (cJSON_IsString(value)) {
            for (int i = 0; i < (int)(sizeof integrator_names / sizeof *integrator_names); i++) {
                if (strcmp(value->valuestring, integrator_names[i]) == 0) {
                    td_integrator v = (td_integrator)i;
                    memcpy(base, &v, sizeof v);
                    return TD_OK;
                }
            }
        }
        sj_describe(value, got, sizeof got);
        return sj_fail(err, path, "must be \"euler\" or \"heun\" (got %s)", got);
    }
    if (info->type == TD_PTYPE_INT) {
        int64_t v;
        td_status st = sj_integer(value, path, (int64_t)info->min, (int64_t)info->max, &v, err);
        if (st != TD_OK)
            return st;
        int iv = (int)v;
        memcpy(base, &iv, sizeof iv);
        return TD_OK;
    }
    double v;
    td_status st = sj_number_range(value, path, info->min, info->min_open, info->max,
                                   info->max_open, &v, err);
    if (st != TD_OK)
        return st;
    memcpy(base, &v, sizeof v);
    return TD_OK;
}

cJSON *td_param_to_json(const td_param_info *info, const td_params *p)
{
    if (info->type == TD_PTYPE_INTEGRATOR) {
        int i = (int)td_param_get(info, p);
        if (i < 0 || i > 1)
            return cJSON_CreateNull();
        return cJSON_CreateString(integrator_names[i]);
    }
    return cJSON_CreateNumber(td_param_get(info, p));
}

cJSON *td_params_to_json(const td_params *p)
{
    cJSON *obj = cJSON_CreateObject();
    if (!obj)
        return NULL;
    for (int i = 0; i < N_ROWS; i++) {
        cJSON *item = td_param_to_json(&table[i], p);
        if (!item || !cJSON_AddItemToObject(obj, table[i].name, item)) {
            cJSON_Delete(item);
            cJSON_Delete(obj);
            return NULL;
        }
    }
    return obj;
}
