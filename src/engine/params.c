#include "sim_internal.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

void td_params_default(td_params *p)
{
    p->p0 = 3.9;
    p->kA = 0.5;
    p->kP = 1.0;
    p->v = 0.12;
    p->Dr = 0.5;
    p->l_T1 = 0.07;
    p->t1_new_length = 0.105; /* 1.5 * l_T1: docs/MODEL.md's default, the paper is silent */
    p->shear_rate = 7.36e-5;
    p->dt = 0.01;
    p->zeta = 1.0;
    /* 2/7: the sum measured to reproduce the paper's DST window and flow curves
       (docs/VALIDATION.md); the literal w = l / (12 L_T) gives 1/6, still valid. */
    p->motility_weight_sum = 2.0 / 7.0;
    p->max_move_fraction = 0.5;
    p->max_substeps = 1;
    p->integrator = TD_INTEGRATOR_EULER;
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

/* One range rule: name, value, lower and upper bounds and whether they are open. */
static td_status check_range(td_error *err, const char *name, double v, double lo, bool lo_open,
                             double hi)
{
    if (!isfinite(v))
        return td_fail(err, TD_ERR_INVALID, "%s: must be a finite number (got %g)", name, v);
    if (lo_open ? !(v > lo) : !(v >= lo))
        return td_fail(err, TD_ERR_INVALID, "%s: must be %s %g (got %g)", name,
                       lo_open ? ">" : ">=", lo, v);
    if (!(v <= hi))
        return td_fail(err, TD_ERR_INVALID, "%s: must be <= %g (got %g)", name, hi, v);
    return TD_OK;
}

td_status td_params_validate(const td_params *p, td_error *err)
{
    td_status st;
    /* Ranges are wide on purpose (users probe extremes); they exclude only
       values for which the model is undefined or a step cannot be taken. */
    if ((st = check_range(err, "p0", p->p0, 0.0, true, 100.0)) ||
        (st = check_range(err, "kA", p->kA, 0.0, false, 1e6)) ||
        (st = check_range(err, "kP", p->kP, 0.0, false, 1e6)) ||
        (st = check_range(err, "v", p->v, 0.0, false, 1e4)) ||
        (st = check_range(err, "Dr", p->Dr, 0.0, false, 1e6)) ||
        (st = check_range(err, "l_T1", p->l_T1, 0.0, true, 10.0)) ||
        (st = check_range(err, "t1_new_length", p->t1_new_length, 0.0, true, 10.0)) ||
        (st = check_range(err, "shear_rate", p->shear_rate, -1e3, false, 1e3)) ||
        (st = check_range(err, "dt", p->dt, 0.0, true, 10.0)) ||
        (st = check_range(err, "zeta", p->zeta, 0.0, true, 1e6)) ||
        (st = check_range(err, "motility_weight_sum", p->motility_weight_sum, 0.0, false, 10.0)) ||
        (st = check_range(err, "max_move_fraction", p->max_move_fraction, 0.0, true, 100.0)))
        return st;
    if (p->t1_new_length <= p->l_T1)
        return td_fail(err, TD_ERR_INVALID,
                       "t1_new_length: must exceed l_T1 = %g (got %g), or the new edge would "
                       "flip straight back",
                       p->l_T1, p->t1_new_length);
    if (p->max_substeps < 1 || p->max_substeps > 1000)
        return td_fail(err, TD_ERR_INVALID, "max_substeps: must be in [1, 1000] (got %d)",
                       p->max_substeps);
    if (p->integrator != TD_INTEGRATOR_EULER && p->integrator != TD_INTEGRATOR_HEUN)
        return td_fail(err, TD_ERR_INVALID, "integrator: unknown value %d", (int)p->integrator);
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
    }
    return "unknown";
}
