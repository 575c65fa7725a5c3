/*
 * The stage schedule over all replicas. Replicas share step and parameters,
 * so one cursor (replica 0's clock) serves them all and a stage's set is
 * applied to every replica at the same step (td_ens_set_params: all or none).
 */
#include "ens_internal.h"

static void mark_start(const td_ens *e, td_schedule_cursor *cur, int stage)
{
    td_view v;
    td_sim_view(e->sims[0], &v);
    cur->stage = stage;
    cur->stage_start_step = v.step;
    cur->stage_start_time = v.time;
    cur->stage_start_gamma = v.gamma;
}

/* As a single run enters a stage (scene/schedule.c), on every replica. */
static td_status enter_stage(td_ens *e, const td_stage *stages, int n, td_schedule_cursor *cur,
                             int stage, td_error *err)
{
    if (stage < n) {
        td_params p;
        td_ens_get_params(e, &p);
        td_stage_apply_set(&stages[stage], &p);
        td_error e1 = {0};
        if (td_ens_set_params(e, &p, &e1) != TD_OK)
            return td_fail(err, e1.code, "protocol[%d].set: %.280s", stage, e1.msg);
    }
    mark_start(e, cur, stage);
    return TD_OK;
}

td_status td_ens_schedule_begin(td_ens *e, const td_stage *stages, int n, td_schedule_cursor *cur,
                                td_error *err)
{
    return enter_stage(e, stages, n, cur, 0, err);
}

int64_t td_ens_schedule_steps_left(const td_ens *e, const td_stage *stages, int n,
                                   const td_schedule_cursor *cur)
{
    return td_schedule_steps_left(e->sims[0], stages, n, cur);
}

td_status td_ens_schedule_advance(td_ens *e, const td_stage *stages, int n,
                                  td_schedule_cursor *cur, int64_t max_steps, int64_t *steps_done,
                                  bool *stage_changed, td_error *err)
{
    if (steps_done)
        *steps_done = 0;
    if (stage_changed)
        *stage_changed = false;
    if (cur->stage >= n || max_steps <= 0)
        return TD_OK;
    int64_t left = td_ens_schedule_steps_left(e, stages, n, cur);
    if (left < 0)
        return td_fail(err, TD_ERR_INVALID, "protocol[%d]: strain stage with shear_rate 0 never ends",
                       cur->stage);
    if (left > 0) {
        int64_t chunk = left < max_steps ? left : max_steps;
        td_view before, after;
        td_sim_view(e->sims[0], &before);
        td_status s = td_ens_step(e, chunk, err);
        td_sim_view(e->sims[0], &after); /* the common step, also after a failure */
        if (steps_done)
            *steps_done = after.step - before.step;
        if (s != TD_OK)
            return s;
        left = td_ens_schedule_steps_left(e, stages, n, cur);
    }
    if (left == 0) {
        td_status s = enter_stage(e, stages, n, cur, cur->stage + 1, err);
        if (s != TD_OK)
            return s;
        if (stage_changed)
            *stage_changed = true;
    }
    return TD_OK;
}
