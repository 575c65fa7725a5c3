/*
 * The server's view of its ensemble's stress: one measurement per step shared by the
 * stress stream and the steady estimate, and the estimate itself (include/tissued/steady.h
 * states the rule), fed every steady_every steps whether or not anyone subscribes, and
 * started over at every parameter change so that it covers one parameter set.
 */
#include "observe.h"
#include "streams.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* The window must resolve a drift of a fifth of the mean (Python's flow_curve rule asks for
   half, after a fixed transient of strain 3; here the window starts at the change, so the
   rule itself must see the transient: at 0.5 a 16-cell tissue still rising by a quarter of
   its stress across the window passed as steady). */
#define SRV_STEADY_RESOLVE 0.2

const td_ens_obs *srv_measure(td_server *srv, td_error *err)
{
    td_view v;
    srv_view(srv, &v);
    if (srv->obs_step == v.step)
        return &srv->obs;
    srv->obs_step = -1;
    if (td_ens_measure(srv->ens, &srv->obs, err) != TD_OK)
        return NULL;
    srv->obs_step = v.step;
    return &srv->obs;
}

/* The estimate starts over at the present state with the present parameters. */
static void steady_restart(td_server *srv)
{
    td_view v;
    srv_view(srv, &v);
    srv_params(srv, &srv->steady_params);
    td_steady_config c = *td_steady_get_config(srv->steady);
    bool sheared = srv->steady_params.shear_rate != 0;
    /* the scene's "observe": {"steady": ...} minimums (scene.c has the defaults' reasons) */
    c.min_strain = sheared ? srv->scene.observe.steady_min_strain : 0;
    c.min_time = sheared ? 0 : srv->scene.observe.steady_min_time;
    td_error e = {0};
    td_steady_set_config(srv->steady, &c, &e); /* same min_blocks: cannot fail */
    td_steady_reset(srv->steady, v.step, v.gamma, v.time);
    srv->steady_last = v.step;
    srv->obs_step = -1; /* new parameters: the same state measures differently */
}

bool srv_observe_start(td_server *srv, td_error *err)
{
    int R = td_ens_replicas(srv->ens);
    td_steady_config c;
    td_steady_config_default(&c);
    c.resolve = SRV_STEADY_RESOLVE;
    c.min_blocks = srv->scene.observe.steady_min_blocks;
    td_steady *s = td_steady_create(&c, R, err);
    double *x = s ? malloc(sizeof *x * (size_t)R) : NULL;
    if (!s || !x) {
        td_steady_free(s);
        if (s)
            td_fail(err, TD_ERR_NOMEM, "out of memory for the steady estimate of %d replicas", R);
        return false;
    }
    srv_observe_free(srv);
    srv->steady = s;
    srv->steady_x = x;
    srv->steady_every = srv->scene.observe.every > 0 ? srv->scene.observe.every : 100;
    steady_restart(srv);
    return true;
}

void srv_observe_replaced(td_server *srv)
{
    td_error e = {0};
    if (!srv_observe_start(srv, &e)) {
        /* the old estimate (wrong R) must not be fed: without one the flag stays false */
        srv_observe_free(srv);
        srv_warn(srv, "no steady estimate for the new tissue: %s", e.msg);
    }
}

void srv_observe_free(td_server *srv)
{
    td_steady_free(srv->steady);
    srv->steady = NULL;
    free(srv->steady_x);
    srv->steady_x = NULL;
    td_ens_obs_free(&srv->obs);
    memset(&srv->obs, 0, sizeof srv->obs);
    srv->obs_step = -1;
}

static bool params_equal(const td_params *a, const td_params *b)
{
    int n = td_param_n_live();
    const td_param_info *t = td_param_table(NULL);
    for (int i = 0; i < n; i++) {
        double x = td_param_get(&t[i], a), y = td_param_get(&t[i], b);
        if (!(x == y || (isnan(x) && isnan(y))))
            return false;
    }
    return true;
}

/* The parameters now differ from those the estimate started with. */
static bool params_moved(const td_server *srv)
{
    td_params p;
    srv_params(srv, &p);
    return !params_equal(&p, &srv->steady_params);
}

void srv_steady_params_changed(td_server *srv)
{
    if (srv->steady && params_moved(srv))
        steady_restart(srv);
}

void srv_steady_stage_entered(td_server *srv)
{
    if (!srv->steady)
        return;
    if (params_moved(srv))
        steady_restart(srv);
    else
        td_steady_rearm(srv->steady); /* same parameters: keep the samples, earn the flag again */
}

int64_t srv_steady_steps_to_due(td_server *srv)
{
    if (!srv->steady)
        return INT64_MAX;
    td_view v;
    srv_view(srv, &v);
    return srv->steady_every - v.step % srv->steady_every;
}

void srv_steady_after_steps(td_server *srv)
{
    if (!srv->steady)
        return;
    td_view v;
    srv_view(srv, &v);
    if (v.step % srv->steady_every != 0 || v.step == srv->steady_last)
        return;
    srv->steady_last = v.step;
    td_error e = {0};
    const td_ens_obs *o = srv_measure(srv, &e);
    if (!o) {
        srv_warn(srv, "steady estimate: stress not measured: %s", e.msg);
        return;
    }
    int R = td_ens_replicas(srv->ens);
    for (int r = 0; r < R; r++)
        srv->steady_x[r] = o->values[(size_t)r * TD_ENS_N_OBS + TD_ENS_SXY];
    if (td_steady_add(srv->steady, v.step, v.gamma, v.time, srv->steady_x, &e) != TD_OK)
        srv_warn(srv, "steady estimate: %s", e.msg);
}

bool srv_steady_now(const td_server *srv)
{
    return srv->steady && td_steady_reached(srv->steady); /* no reason printed for a goal check */
}

static void add_num(cJSON *o, const char *name, double v)
{
    if (isfinite(v))
        cJSON_AddNumberToObject(o, name, v);
    else
        cJSON_AddNullToObject(o, name);
}

cJSON *srv_steady_json(const td_server *srv)
{
    if (!srv->steady)
        return cJSON_CreateNull();
    td_steady_estimate e;
    td_steady_get(srv->steady, &e);
    const td_steady_config *c = td_steady_get_config(srv->steady);
    cJSON *o = cJSON_CreateObject();
    cJSON_AddNumberToObject(o, "since_step", (double)e.since_step);
    cJSON_AddNumberToObject(o, "since_strain", e.since_strain);
    cJSON_AddNumberToObject(o, "since_time", e.since_time);
    cJSON_AddNumberToObject(o, "samples", (double)e.samples);
    cJSON_AddNumberToObject(o, "every_steps", (double)srv->steady_every);
    cJSON_AddNumberToObject(o, "blocks", e.blocks);
    cJSON_AddNumberToObject(o, "block_samples", (double)e.block_samples);
    cJSON_AddNumberToObject(o, "window_step", (double)e.window_step);
    add_num(o, "sxy_mean", e.sxy_mean);
    add_num(o, "sxy_err", e.sxy_err);
    add_num(o, "drift", e.drift);
    add_num(o, "drift_err", e.drift_err);
    cJSON_AddNumberToObject(o, "min_strain", c->min_strain);
    cJSON_AddNumberToObject(o, "min_time", c->min_time);
    cJSON_AddBoolToObject(o, "steady", e.steady);
    cJSON_AddStringToObject(o, "reason", e.reason);
    cJSON_AddBoolToObject(o, "steady_now", e.steady_now);
    if (e.reached_step >= 0)
        cJSON_AddNumberToObject(o, "reached_step", (double)e.reached_step);
    else
        cJSON_AddNullToObject(o, "reached_step");
    add_num(o, "reached_strain", e.reached_strain);
    add_num(o, "reached_time", e.reached_time);
    return o;
}
