/*
 * The stage schedule over all replicas: the scene layer's schedule (td_schedule_*_target)
 * with the ensemble as its target. The replicas share step and parameters, so one
 * cursor on replica 0's clock serves them all, and a stage's set reaches every replica
 * at the same step (td_ens_set_params: all or none).
 */
#include "ens_internal.h"

static td_sim *ens_clock(void *ctx)
{
    td_ens *e = ctx;
    return e->sims[0];
}
static td_status ens_step(void *ctx, int64_t n, td_error *err)
{
    return td_ens_step(ctx, n, err);
}
static td_status ens_set_params(void *ctx, const td_params *p, td_error *err)
{
    return td_ens_set_params(ctx, p, err);
}
static td_schedule_target ens_target(td_ens *e)
{
    return (td_schedule_target){.ctx = e, .clock = ens_clock, .step = ens_step,
                                .set_params = ens_set_params};
}

td_status td_ens_schedule_begin(td_ens *e, const td_stage *stages, int n, td_schedule_cursor *cur,
                                td_error *err)
{
    td_schedule_target t = ens_target(e);
    return td_schedule_begin_target(&t, stages, n, cur, err);
}

td_status td_ens_schedule_advance(td_ens *e, const td_stage *stages, int n,
                                  td_schedule_cursor *cur, int64_t max_steps, int64_t *steps_done,
                                  bool *stage_changed, td_error *err)
{
    td_schedule_target t = ens_target(e);
    return td_schedule_advance_target(&t, stages, n, cur, max_steps, steps_done, stage_changed, err);
}

int64_t td_ens_schedule_steps_left(const td_ens *e, const td_stage *stages, int n,
                                   const td_schedule_cursor *cur)
{
    return td_schedule_steps_left(e->sims[0], stages, n, cur);
}
