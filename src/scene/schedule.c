/*
 * The stage schedule (the scene's "protocol" key): parsing, checking, and advancing a sim through them.
 *
 * A stage is entered by applying its set to the sim's parameters; it ends
 * at the exact step where its duration is reached. The number of steps
 * left is recomputed from the sim's present dt and shear rate on every
 * call, so a live change of parameters by the server (mid-stage) still
 * ends a time or strain stage at the right step.
 */
#include "tissued/scene.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "scene_json.h"

/* Largest steps count of a stage; above is an absurd duration. */
#define MAX_STAGE_STEPS 1000000000000000LL /* 1e15 */

/*
 * Rounding slack, in steps, when a time or strain stage ends: time and
 * strain accumulate dt and shear_rate*dt step by step, so after k steps of
 * a stage of exactly k*dt the elapsed time may be short by a few ulps.
 */
#define STEP_SLACK 1e-6

void td_stage_apply_set(const td_stage *st, td_params *p)
{
    int n;
    const td_param_info *tab = td_param_table(&n);
    for (int i = 0; i < n; i++) {
        if (!(st->set_mask & (1u << i)))
            continue;
        size_t size = tab[i].type == TD_PTYPE_INT          ? sizeof(int)
                      : tab[i].type == TD_PTYPE_INTEGRATOR ? sizeof(td_integrator)
                                                           : sizeof(double);
        memcpy((char *)p + tab[i].offset, (const char *)&st->set_values + tab[i].offset, size);
    }
}

static const char *const stage_keys[] = {"set", "for", NULL};
static const char *const for_keys[] = {"time", "strain", "steps", NULL};

/* "unknown parameter" with a likely intended name, else a pointer to the list. */
static td_status unknown_param(const char *key, const char *path, td_error *err)
{
    const char *names[40];
    int n;
    const td_param_info *tab = td_param_table(&n);
    for (int i = 0; i < n && i < 39; i++)
        names[i] = tab[i].name;
    names[n < 39 ? n : 39] = NULL;
    const char *close = sj_suggest(key, names);
    if (close)
        return sj_fail(err, path, "unknown parameter (did you mean %s?)", close);
    return sj_fail(err, path, "unknown parameter (see `tissued run --params`)");
}

static td_status parse_set(const cJSON *set, const char *path, td_stage *st, td_error *err)
{
    char got[64];
    if (!cJSON_IsObject(set)) {
        sj_describe(set, got, sizeof got);
        return sj_fail(err, path, "must be an object of parameters (got %s)", got);
    }
    int n;
    const td_param_info *tab = td_param_table(&n);
    for (const cJSON *it = set->child; it; it = it->next) {
        char sub[SJ_PATH_MAX];
        sj_join(sub, path, it->string);
        const td_param_info *info = td_param_find(it->string);
        if (!info)
            return unknown_param(it->string, sub, err);
        if (!info->live)
            return sj_fail(err, sub, "cannot be changed during a run");
        uint32_t bit = 1u << (unsigned)(info - tab);
        if (st->set_mask & bit)
            return sj_fail(err, sub, "key given twice");
        td_status s = td_param_from_json(info, it, sub, &st->set_values, err);
        if (s != TD_OK)
            return s;
        st->set_mask |= bit;
    }
    return TD_OK;
}

static td_status parse_for(const cJSON *f, const char *path, td_stage *st, td_error *err)
{
    if (!f)
        return sj_fail(err, path, "missing (needs exactly one of time, strain, steps)");
    td_status s = sj_check_object(f, path, for_keys, NULL, err);
    if (s != TD_OK)
        return s;
    if (cJSON_GetArraySize(f) != 1)
        return sj_fail(err, path, "needs exactly one of time, strain, steps");
    const cJSON *it = f->child;
    char sub[SJ_PATH_MAX];
    sj_join(sub, path, it->string);
    if (strcmp(it->string, "steps") == 0) {
        int64_t k;
        s = sj_integer(it, sub, 1, MAX_STAGE_STEPS, &k, err);
        if (s != TD_OK)
            return s;
        st->kind = TD_FOR_STEPS;
        st->amount = (double)k;
        return TD_OK;
    }
    double v;
    s = sj_number(it, sub, &v, err);
    if (s != TD_OK)
        return s;
    if (!(v > 0))
        return sj_fail(err, sub, "must be > 0 (got %.17g)", v);
    st->kind = strcmp(it->string, "time") == 0 ? TD_FOR_TIME : TD_FOR_STRAIN;
    st->amount = v;
    return TD_OK;
}

td_status td_schedule_from_cjson(const cJSON *array, td_stage **stages, int *n, td_error *err)
{
    char got[64];
    *stages = NULL;
    *n = 0;
    if (!cJSON_IsArray(array)) {
        sj_describe(array, got, sizeof got);
        return sj_fail(err, "protocol", "must be an array of stages (got %s)", got);
    }
    int count = cJSON_GetArraySize(array);
    if (count == 0)
        return sj_fail(err, "protocol", "needs at least one stage");
    if (count > 100000)
        return sj_fail(err, "protocol", "too many stages (%d, at most 100000)", count);
    td_stage *out = calloc((size_t)count, sizeof *out);
    if (!out) {
        return td_fail(err, TD_ERR_NOMEM, "protocol: out of memory");
    }
    int i = 0;
    for (const cJSON *it = array->child; it; it = it->next, i++) {
        char path[SJ_PATH_MAX], sub[SJ_PATH_MAX];
        sj_index(path, "protocol", i);
        td_status s = sj_check_object(it, path, stage_keys, NULL, err);
        if (s == TD_OK) {
            td_params_default(&out[i].set_values);
            const cJSON *set = cJSON_GetObjectItemCaseSensitive(it, "set");
            if (set) {
                sj_join(sub, path, "set");
                s = parse_set(set, sub, &out[i], err);
            }
        }
        if (s == TD_OK) {
            sj_join(sub, path, "for");
            s = parse_for(cJSON_GetObjectItemCaseSensitive(it, "for"), sub, &out[i], err);
        }
        if (s != TD_OK) {
            free(out);
            return s;
        }
    }
    *stages = out;
    *n = count;
    return TD_OK;
}

td_status td_schedule_check(const td_stage *stages, int n, const td_params *start,
                            td_error *err)
{
    td_params p = *start;
    for (int i = 0; i < n; i++) {
        char path[SJ_PATH_MAX];
        sj_index(path, "protocol", i);
        td_stage_apply_set(&stages[i], &p);
        td_error e = {0};
        if (td_params_validate(&p, &e) != TD_OK)
            return sj_fail(err, path, "parameters in force are invalid: %s", e.msg);
        if (stages[i].kind == TD_FOR_STRAIN && p.shear_rate == 0.0) {
            char sub[SJ_PATH_MAX];
            snprintf(sub, sizeof sub, "%.140s.for.strain", path);
            return sj_fail(err, sub,
                           "the shear rate in this stage is 0, so the strain never grows "
                           "(set shear_rate, or use time or steps)");
        }
    }
    return TD_OK;
}

cJSON *td_schedule_to_json(const td_stage *stages, int n)
{
    int nrows;
    const td_param_info *tab = td_param_table(&nrows);
    cJSON *arr = cJSON_CreateArray();
    for (int i = 0; arr && i < n; i++) {
        cJSON *stage = cJSON_CreateObject();
        cJSON *set = cJSON_CreateObject();
        cJSON *f = cJSON_CreateObject();
        if (!stage || !set || !f) {
            cJSON_Delete(stage);
            cJSON_Delete(set);
            cJSON_Delete(f);
            cJSON_Delete(arr);
            return NULL;
        }
        for (int r = 0; r < nrows; r++)
            if (stages[i].set_mask & (1u << r))
                cJSON_AddItemToObject(set, tab[r].name,
                                      td_param_to_json(&tab[r], &stages[i].set_values));
        const char *key = stages[i].kind == TD_FOR_STEPS  ? "steps"
                          : stages[i].kind == TD_FOR_TIME ? "time"
                                                          : "strain";
        cJSON_AddNumberToObject(f, key, stages[i].amount);
        cJSON_AddItemToObject(stage, "set", set);
        cJSON_AddItemToObject(stage, "for", f);
        cJSON_AddItemToArray(arr, stage);
    }
    return arr;
}

/* ---- cursor ---- */

static void mark_start(const td_sim *sim, td_schedule_cursor *cur, int stage)
{
    td_view v;
    td_sim_view(sim, &v);
    cur->stage = stage;
    cur->stage_start_step = v.step;
    cur->stage_start_time = v.time;
    cur->stage_start_gamma = v.gamma;
}

static td_status enter_stage(const td_schedule_target *t, const td_stage *stages, int n,
                             td_schedule_cursor *cur, int stage, td_error *err)
{
    if (stage < n) {
        td_params p;
        td_sim_get_params(t->clock(t->ctx), &p);
        td_stage_apply_set(&stages[stage], &p);
        td_error e = {0};
        if (t->set_params(t->ctx, &p, &e) != TD_OK) {
            return td_fail(err, e.code, "protocol[%d].set: %.280s", stage, e.msg);
        }
    }
    mark_start(t->clock(t->ctx), cur, stage);
    return TD_OK;
}

/* One sim as a schedule's target. */
static td_sim *sim_clock(void *ctx)
{
    return ctx;
}
static td_status sim_step(void *ctx, int64_t n, td_error *err)
{
    return td_sim_step(ctx, n, err);
}
static td_status sim_set_params(void *ctx, const td_params *p, td_error *err)
{
    return td_sim_set_params(ctx, p, err);
}
static td_schedule_target sim_target(td_sim *sim)
{
    return (td_schedule_target){.ctx = sim, .clock = sim_clock, .step = sim_step,
                                .set_params = sim_set_params};
}

td_status td_schedule_begin_target(const td_schedule_target *t, const td_stage *stages, int n,
                                   td_schedule_cursor *cur, td_error *err)
{
    return enter_stage(t, stages, n, cur, 0, err);
}

td_status td_schedule_begin(td_sim *sim, const td_stage *stages, int n, td_schedule_cursor *cur,
                            td_error *err)
{
    td_schedule_target t = sim_target(sim);
    return td_schedule_begin_target(&t, stages, n, cur, err);
}

bool td_schedule_done(int n, const td_schedule_cursor *cur)
{
    return cur->stage >= n;
}

/* Steps from a remaining amount and a per-step increment; 0 when reached. */
static int64_t steps_for(double remaining, double per_step)
{
    double r = remaining / per_step;
    if (r <= STEP_SLACK)
        return 0;
    double k = ceil(r - STEP_SLACK);
    if (k > (double)MAX_STAGE_STEPS)
        return MAX_STAGE_STEPS;
    return k < 1 ? 1 : (int64_t)k;
}

/* -1: the stage can never end (strain stage with no shear). */
int64_t td_schedule_steps_left(const td_sim *sim, const td_stage *stages, int n,
                               const td_schedule_cursor *cur)
{
    if (cur->stage >= n)
        return 0;
    const td_stage *st = &stages[cur->stage];
    td_view v;
    td_params p;
    td_sim_view(sim, &v);
    td_sim_get_params(sim, &p);
    switch (st->kind) {
    case TD_FOR_STEPS: {
        int64_t left = (int64_t)st->amount - (v.step - cur->stage_start_step);
        return left > 0 ? left : 0;
    }
    case TD_FOR_TIME:
        return steps_for(st->amount - (v.time - cur->stage_start_time), p.dt);
    case TD_FOR_STRAIN: {
        double done = fabs(v.gamma - cur->stage_start_gamma);
        double per = fabs(p.shear_rate) * p.dt;
        if (per == 0.0)
            return done >= st->amount ? 0 : -1;
        return steps_for(st->amount - done, per);
    }
    }
    return 0;
}

td_status td_schedule_advance_target(const td_schedule_target *t, const td_stage *stages, int n,
                                     td_schedule_cursor *cur, int64_t max_steps, int64_t *steps_done,
                                     bool *stage_changed, td_error *err)
{
    if (steps_done)
        *steps_done = 0;
    if (stage_changed)
        *stage_changed = false;
    if (cur->stage >= n || max_steps <= 0)
        return TD_OK;
    int64_t left = td_schedule_steps_left(t->clock(t->ctx), stages, n, cur);
    if (left < 0) {
        return td_fail(err, TD_ERR_INVALID, "protocol[%d]: strain stage with shear_rate 0 never ends", cur->stage);
    }
    if (left > 0) {
        int64_t chunk = left < max_steps ? left : max_steps;
        td_view before, after;
        td_sim_view(t->clock(t->ctx), &before);
        td_status s = t->step(t->ctx, chunk, err);
        td_sim_view(t->clock(t->ctx), &after); /* the clock may be another sim after a failure */
        if (steps_done)
            *steps_done = after.step - before.step;
        if (s != TD_OK)
            return s;
        left = td_schedule_steps_left(t->clock(t->ctx), stages, n, cur);
    }
    if (left == 0) {
        td_status s = enter_stage(t, stages, n, cur, cur->stage + 1, err);
        if (s != TD_OK)
            return s;
        if (stage_changed)
            *stage_changed = true;
    }
    return TD_OK;
}

td_status td_schedule_advance(td_sim *sim, const td_stage *stages, int n, td_schedule_cursor *cur,
                              int64_t max_steps, int64_t *steps_done, bool *stage_changed,
                              td_error *err)
{
    td_schedule_target t = sim_target(sim);
    return td_schedule_advance_target(&t, stages, n, cur, max_steps, steps_done, stage_changed, err);
}
