#include "sim_internal.h"

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#define LIVE_ROW(name, type, def, lo, lo_open, hi, hi_open, live, section, doc)              \
    {#name, offsetof(td_params, name), TD_PTYPE_##type, (double)(def), lo, hi, lo_open, hi_open, \
     live, section, doc},

static const td_param_info table[] = {
    TD_PARAM_ROWS(LIVE_ROW)
    /* Fixed with the tissue (fields of td_lattice); cols and rows come from the scene's
       "cells" or "lattice" key, which have their own rules (scene.c). */
    {"bidispersity", offsetof(td_lattice, bidispersity), TD_PTYPE_DOUBLE, 1.4, 1.0, 10.0, false,
     false, false, "tissue", "large/small target perimeter ratio (1: monodisperse)"},
    {"seed", offsetof(td_lattice, seed), TD_PTYPE_UINT64, 1.0, 0.0, 9007199254740992.0, false,
     false, false, "tissue",
     "seeds the random generator (cell types, polarities, noise, T1 order)"},
};

#define N_ROWS ((int)(sizeof table / sizeof table[0]))
#define N_LIVE_ROW(...) +1
#define N_LIVE (0 TD_PARAM_ROWS(N_LIVE_ROW))

/* A stage's set_mask (scene.h) has one bit per row. */
_Static_assert(N_ROWS <= 32, "td_stage.set_mask has 32 bits");
_Static_assert(sizeof(td_integrator) == sizeof(int), "integrator stored as an int");

const td_param_info *td_param_table(int *n)
{
    if (n)
        *n = N_ROWS;
    return table;
}

int td_param_n_live(void)
{
    return N_LIVE;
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

double td_param_get(const td_param_info *info, const void *base)
{
    const char *at = (const char *)base + info->offset;
    switch (info->type) {
    case TD_PTYPE_INT:
    case TD_PTYPE_INTEGRATOR: { /* an enum is stored as an int (asserted above) */
        int v;
        memcpy(&v, at, sizeof v);
        return v;
    }
    case TD_PTYPE_UINT64: {
        uint64_t v;
        memcpy(&v, at, sizeof v);
        return (double)v;
    }
    default: {
        double v;
        memcpy(&v, at, sizeof v);
        return v;
    }
    }
}

void td_param_put(const td_param_info *info, void *base, double value)
{
    char *at = (char *)base + info->offset;
    switch (info->type) {
    case TD_PTYPE_INT:
    case TD_PTYPE_INTEGRATOR: {
        int v = (int)value;
        memcpy(at, &v, sizeof v);
        break;
    }
    case TD_PTYPE_UINT64: {
        uint64_t v = (uint64_t)value;
        memcpy(at, &v, sizeof v);
        break;
    }
    default:
        memcpy(at, &value, sizeof value);
    }
}

td_status td_param_check(const td_param_info *info, double v, td_error *err)
{
    const char *name = info->name;
    if (info->type == TD_PTYPE_INTEGRATOR) {
        if (!(v >= info->min && v <= info->max))
            return td_fail(err, TD_ERR_INVALID, "%s: unknown value %g", name, v);
        return TD_OK;
    }
    if (!isfinite(v))
        return td_fail(err, TD_ERR_INVALID, "%s: must be a finite number (got %g)", name, v);
    if (info->type != TD_PTYPE_DOUBLE && v != floor(v))
        return td_fail(err, TD_ERR_INVALID, "%s: must be an integer (got %g)", name, v);
    if (info->min_open ? !(v > info->min) : !(v >= info->min))
        return td_fail(err, TD_ERR_INVALID, "%s: must be %s %g (got %g)", name,
                       info->min_open ? ">" : ">=", info->min, v);
    if (info->max_open ? !(v < info->max) : !(v <= info->max))
        return td_fail(err, TD_ERR_INVALID, "%s: must be %s %g (got %g)", name,
                       info->max_open ? "<" : "<=", info->max, v);
    return TD_OK;
}

void td_params_default(td_params *p)
{
    memset(p, 0, sizeof *p);
    for (int i = 0; i < N_LIVE; i++)
        td_param_put(&table[i], p, table[i].def);
}

void td_prepare_default(td_prepare *p)
{
    p->v = 4.0;
    p->Dr = 0.25;
    p->time = 14.5;
    p->relax_time = 5.5;
    /* The randomisation keeps the literal 1/6: at 2/7 (a 1.7x stronger push at v = 4)
       a cell collapses during it at p0 >= 4.0, and 1/6 is the preparation every
       validated result was made from. */
    p->motility_weight_sum = 1.0 / 6.0;
}

td_status td_fail(td_error *err, td_status code, const char *fmt, ...)
{
    if (err) {
        err->code = code;
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err->msg, sizeof err->msg, fmt, ap);
        va_end(ap);
    }
    return code;
}

td_status td_params_validate(const td_params *p, td_error *err)
{
    td_status st;
    for (int i = 0; i < N_LIVE; i++)
        if ((st = td_param_check(&table[i], td_param_get(&table[i], p), err)) != TD_OK)
            return st;
    /* Cross-field rules. */
    if (p->t1_new_length <= p->l_T1)
        return td_fail(err, TD_ERR_INVALID,
                       "t1_new_length: must exceed l_T1 = %g (got %g), or the new edge would "
                       "flip straight back",
                       p->l_T1, p->t1_new_length);
    return TD_OK;
}

td_status td_lattice_validate_fixed(const td_lattice *lat, td_error *err)
{
    td_status st;
    for (int i = N_LIVE; i < N_ROWS; i++)
        if ((st = td_param_check(&table[i], td_param_get(&table[i], lat), err)) != TD_OK)
            return st;
    return TD_OK;
}

/* P0 follows p0 and each cell's A0. */
void td_update_targets(td_sim *s)
{
    for (int c = 0; c < s->n_cells; c++)
        s->P0[c] = s->p.p0 * sqrt(s->A0[c]);
}

td_status td_sim_set_params(td_sim *s, const td_params *p, td_error *err)
{
    td_status st = td_params_validate(p, err);
    if (st)
        return st;
    bool targets = p->p0 != s->p.p0;
    bool changed = memcmp(p, &s->p, sizeof *p) != 0;
    s->p = *p;
    if (targets)
        td_update_targets(s);
    /* Cached forces depend on kA, kP, p0 and (motility sums) on whether v is
       zero; the near-T1 edge list on l_T1, dt, the shear rate and the move
       limit. Re-evaluating once per change is cheap and always right. */
    if (changed)
        s->forces_valid = false;
    return TD_OK;
}

void td_sim_get_params(const td_sim *s, td_params *out)
{
    *out = s->p;
}

const char *td_status_name(td_status s)
{
    switch (s) {
    case TD_OK: return "ok";
    case TD_ERR_INVALID: return "invalid";
    case TD_ERR_NOMEM: return "out of memory";
    case TD_ERR_UNSTABLE: return "unstable";
    case TD_ERR_TOPOLOGY: return "topology";
    case TD_ERR_STATE: return "bad state";
    case TD_ERR_CANCELLED: return "cancelled";
    }
    return "unknown";
}
