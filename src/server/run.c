/*
 * Advancing the simulation in slices: each slice steps for about slice_s
 * seconds of wall clock, in chunks that end exactly at the next boundary
 * (a protocol stage, a goal, a due stream message), so that every change
 * happens at a step boundary and the poll loop stays responsive.
 */
#include "commands.h"
#include "run.h"
#include "streams.h"
#include "server_internal.h"
#include "cmd_h5.h"
#include "observe.h"

#include <inttypes.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Longest chunk handed to the engine in one call, whatever the clock says. */
#define TD_MAX_CHUNK 100000
/* Shortest chunk of an ensemble of R > 1 (unless a boundary comes sooner): each td_ens_step
   call first saves every replica's state (what makes an instability's rollback exact), which
   costs about what half a step does, so chunks of the 1 ms slice (3 steps of 64 replicas of
   100 cells) spent 40 % of the time saving; at 32 steps it is ~2 %, at the price of a command
   waiting up to 32 ensemble steps (10 ms at R = 64, N = 100). docs/BENCHMARKS.md "Ensembles". */
#define SRV_ENS_MIN_CHUNK 32

int64_t srv_steps_to_time(double now, double target, double dt)
{
    if (!(target > now) || !(dt > 0))
        return 0;
    /* The same slack (1e-6 of a step) as the checks that a target is reached: time accumulates
       dt step by step, so it drifts from k*dt by far more than 1e-9 of a step over a long run. */
    double n = ceil((target - now) / dt - 1e-6);
    if (n < 1)
        n = 1;
    return n > 1e15 ? INT64_MAX : (int64_t)n;
}

int64_t srv_steps_to_strain(double now, double target, double rate_dt)
{
    if (rate_dt == 0)
        return INT64_MAX;
    double n = (target - now) / rate_dt;
    if (n <= 0)
        return (target == now) ? 0 : INT64_MAX; /* moving away: never */
    n = ceil(n - 1e-6);
    if (n < 1)
        n = 1;
    return n > 1e15 ? INT64_MAX : (int64_t)n;
}

static cJSON *state_fields(const td_server *srv)
{
    td_view v;
    srv_view(srv, &v);
    cJSON *o = cJSON_CreateObject();
    cJSON_AddNumberToObject(o, "step", (double)v.step);
    cJSON_AddNumberToObject(o, "time", v.time);
    cJSON_AddNumberToObject(o, "strain", v.gamma);
    return o;
}

void srv_set_paused(td_server *srv, const char *reason)
{
    if (!srv->running)
        return;
    srv->running = false;
    srv->pause_reason = reason;
    cJSON *d = cJSON_CreateObject();
    cJSON_AddStringToObject(d, "reason", reason);
    srv_stream_event(srv, "paused", NULL, d);
    srv_log(&srv->log, TD_LOG_INFO, "paused (%s)", reason);
}

void srv_set_running(td_server *srv)
{
    srv->unstable = false;
    if (srv->running)
        return;
    srv->running = true;
    srv->pause_reason = NULL;
    srv->rate_window_start = srv_now();
    srv->rate_window_steps = 0;
    srv_stream_event(srv, "resumed", NULL, NULL);
    srv_log(&srv->log, TD_LOG_INFO, "running");
}

/* ---- goals (step n, run_until) ---- */

static void free_waiters(srv_goal *g)
{
    for (int i = 0; i < g->n_waiters; i++)
        cJSON_Delete(g->waiters[i].id);
    free(g->waiters);
    g->waiters = NULL;
    g->n_waiters = 0;
}

void srv_goal_cancel(td_server *srv, int code, const char *why)
{
    srv_goal *g = &srv->goal;
    for (int i = 0; i < g->n_waiters; i++)
        srv_send_reply(srv, &g->waiters[i].peer, jr_error(g->waiters[i].id, code, why, NULL));
    free_waiters(g);
    g->kind = SRV_GOAL_NONE;
}

bool srv_goal_add_waiter(td_server *srv, const srv_call *call)
{
    srv_goal *g = &srv->goal;
    srv_waiter *w = realloc(g->waiters, sizeof *w * (size_t)(g->n_waiters + 1));
    if (!w)
        return false;
    g->waiters = w;
    cJSON *id = call->id ? cJSON_Duplicate(call->id, 1) : cJSON_CreateNull();
    if (!id)
        return false;
    w[g->n_waiters].peer = *call->peer;
    w[g->n_waiters].id = id;
    g->n_waiters++;
    return true;
}

int srv_goal_drop_waiters(td_server *srv, bool (*gone)(const td_server *, const srv_peer *))
{
    srv_goal *g = &srv->goal;
    int kept = 0, dropped = 0;
    for (int i = 0; i < g->n_waiters; i++) {
        if (gone(srv, &g->waiters[i].peer)) {
            cJSON_Delete(g->waiters[i].id);
            dropped++;
        } else {
            g->waiters[kept++] = g->waiters[i];
        }
    }
    g->n_waiters = kept;
    return dropped;
}

/* Steps until the goal is reached with the parameters in force (INT64_MAX: not foreseeable). */
static int64_t goal_steps_left(td_server *srv)
{
    td_view v;
    srv_view(srv, &v);
    td_params p;
    srv_params(srv, &p);
    switch (srv->goal.kind) {
    case SRV_GOAL_NONE: return INT64_MAX;
    case SRV_GOAL_STEPS: return srv->goal.target_step > v.step ? srv->goal.target_step - v.step : 0;
    case SRV_GOAL_TIME: return srv_steps_to_time(v.time, srv->goal.target, p.dt);
    case SRV_GOAL_STRAIN: return srv_steps_to_strain(v.gamma, srv->goal.target, p.shear_rate * p.dt);
    }
    return INT64_MAX;
}

static bool goal_reached(td_server *srv)
{
    td_view v;
    srv_view(srv, &v);
    td_params p;
    srv_params(srv, &p);
    const srv_goal *g = &srv->goal;
    if (g->kind != SRV_GOAL_NONE && g->until_steady && srv_steady_now(srv))
        return true;
    switch (g->kind) {
    case SRV_GOAL_NONE: return false;
    case SRV_GOAL_STEPS: return v.step >= g->target_step;
    case SRV_GOAL_TIME: return v.time >= g->target - 1e-6 * p.dt;
    case SRV_GOAL_STRAIN:
        return g->direction * (v.gamma - g->target) >= -1e-6 * fabs(p.shear_rate * p.dt) - 1e-12 * fabs(g->target);
    }
    return false;
}

static void goal_complete(td_server *srv)
{
    srv_goal *g = &srv->goal;
    cJSON *res = state_fields(srv);
    cJSON_AddBoolToObject(res, "reached", true);
    cJSON_AddStringToObject(res, "origin", g->origin);
    static const char *kinds[] = {"none", "steps", "time", "strain"};
    cJSON_AddStringToObject(res, "kind", kinds[g->kind]);
    if (g->kind == SRV_GOAL_STEPS)
        cJSON_AddNumberToObject(res, "target", (double)g->target_step);
    else
        cJSON_AddNumberToObject(res, "target", g->target);
    if (g->until_steady) {
        /* steady, or stopped at the cap (target) without it */
        cJSON_AddBoolToObject(res, "until_steady", true);
        cJSON_AddBoolToObject(res, "steady_reached", srv_steady_now(srv));
        cJSON_AddItemToObject(res, "steady", srv_steady_json(srv));
    }
    for (int i = 0; i < g->n_waiters; i++)
        srv_send_reply(srv, &g->waiters[i].peer,
                             jr_result(g->waiters[i].id, cJSON_Duplicate(res, 1)));
    free_waiters(g);
    g->kind = SRV_GOAL_NONE;
    srv_log(&srv->log, TD_LOG_INFO, "%s reached", g->origin);
    srv_stream_event(srv, "run_until_reached", NULL, res);
    srv_set_paused(srv, "goal");
}

bool srv_goal_check(td_server *srv)
{
    if (srv->goal.kind != SRV_GOAL_NONE && goal_reached(srv)) {
        goal_complete(srv);
        return true;
    }
    return false;
}

/* ---- tissue replacement (reset and restore) ---- */

void srv_replace_tissue(td_server *srv, td_ens *ens, td_scene *sc, const char *why)
{
    srv_goal_cancel(srv, TD_RPC_CANCELLED, why);
    srv_schedule_clear(srv);
    td_ens_free(srv->ens);
    td_scene_free(&srv->scene);
    srv->ens = ens;
    srv->scene = *sc;
    memset(sc, 0, sizeof *sc);
    srv->unstable = false;
    srv->last_error[0] = '\0';
    srv_observe_replaced(srv);
    srv_streams_reschedule(srv);
}

/* ---- stage schedule ---- */

void srv_schedule_clear(td_server *srv)
{
    free(srv->stages);
    srv->stages = NULL;
    srv->n_stages = 0;
    srv->schedule_loaded = false;
    /* pause_at_end belongs to the protocol that asked for it: a reset's (or restore's)
       protocol, like a fresh server's, does not pause at its end */
    srv->pause_at_schedule_end = false;
    memset(&srv->cursor, 0, sizeof srv->cursor);
}

static void stage_event(td_server *srv)
{
    cJSON *d = cJSON_CreateObject();
    cJSON_AddNumberToObject(d, "stage", srv->cursor.stage);
    cJSON_AddNumberToObject(d, "n_stages", srv->n_stages);
    td_params p;
    srv_params(srv, &p);
    if (td_schedule_done(srv->n_stages, &srv->cursor))
        srv_steady_params_changed(srv); /* the end of the protocol changes nothing else */
    else
        srv_steady_stage_entered(srv); /* a new stage re-arms the flag, new parameters restart */
    if (td_schedule_done(srv->n_stages, &srv->cursor)) {
        srv_log(&srv->log, TD_LOG_INFO, "protocol finished");
        srv_stream_event(srv, "protocol_finished", NULL, d);
        if (srv->pause_at_schedule_end)
            srv_set_paused(srv, "protocol_end");
    } else {
        cJSON_AddItemToObject(d, "params", td_params_to_json(&p));
        srv_log(&srv->log, TD_LOG_INFO, "stage %d of %d entered", srv->cursor.stage, srv->n_stages);
        srv_stream_event(srv, "stage_entered", NULL, d);
    }
    /* A stage may change dt: time cadences are recomputed. */
    srv_streams_reschedule(srv);
}

td_status srv_schedule_install(td_server *srv, td_stage *stages, int n, td_error *err)
{
    srv_schedule_clear(srv);
    srv->stages = stages;
    srv->n_stages = n;
    if (td_ens_schedule_begin(srv->ens, stages, n, &srv->cursor, err) != TD_OK) {
        srv_schedule_clear(srv);
        return err->code;
    }
    srv->schedule_loaded = true;
    stage_event(srv);
    return TD_OK;
}

/* ---- stepping ---- */

static void on_failure(td_server *srv, td_status st, const td_error *err)
{
    td_view v;
    srv_view(srv, &v);
    snprintf(srv->last_error, sizeof srv->last_error, "%s", err->msg);
    srv->unstable = true;
    srv_log(&srv->log, st == TD_ERR_UNSTABLE ? TD_LOG_WARN : TD_LOG_ERROR,
           "stepping stopped at step %" PRId64 " (%s): %s", v.step, td_status_name(st), err->msg);
    cJSON *d = cJSON_CreateObject();
    cJSON_AddStringToObject(d, "status", td_status_name(st));
    /* the ensemble names the failing replica first ("replica r: ..."; not when R = 1) */
    int r;
    if (td_ens_replicas(srv->ens) > 1 && sscanf(err->msg, "replica %d:", &r) == 1)
        cJSON_AddNumberToObject(d, "replica", r);
    srv->obs_step = -1; /* the ensemble went back to its last common good state */
    srv_stream_event(srv, st == TD_ERR_UNSTABLE ? "instability" : "error", err->msg, d);
    srv_goal_cancel(srv, TD_RPC_UNSTABLE, err->msg);
    srv_set_paused(srv, "instability");
}

static void account_rate(td_server *srv, int64_t steps, double seconds)
{
    if (steps > 0 && seconds > 0) {
        double ns = seconds * 1e9 / (double)steps;
        srv->ns_per_step = 0.7 * srv->ns_per_step + 0.3 * ns;
    }
    srv->total_steps += steps;
    srv->rate_window_steps += steps;
    double now = srv_now();
    double span = now - srv->rate_window_start;
    if (span >= 0.5) {
        srv->steps_per_second = (double)srv->rate_window_steps / span;
        srv->slice_max_last = srv->slice_max_window;
        srv->slice_max_window = 0;
        srv->rate_window_start = now;
        srv->rate_window_steps = 0;
    }
}

static void slice_done(td_server *srv, double started)
{
    double took = srv_now() - started;
    if (took > srv->slice_max_window)
        srv->slice_max_window = took;
}

/*
 * The server's periodic duties, one row each: how many steps until it is next due
 * (INT64_MAX: not due) and what it does after every chunk of steps (true: end the slice).
 * srv_run_slice steps to the nearest due row and then runs every row's after_steps in this
 * order (a stream message due at a stage's last step goes out before the stage event
 * reschedules the cadences; a goal is checked last). A new duty (say, periodic checkpoints)
 * is one row.
 */
typedef struct {
    const char *name;
    int64_t (*steps_to_due)(td_server *srv);
    bool (*after_steps)(td_server *srv, bool stage_changed);
} srv_duty;

static bool streams_after(td_server *srv, bool stage_changed)
{
    srv_streams_publish_due(srv);
    return false;
}

static int64_t schedule_steps_to_due(td_server *srv)
{
    if (!srv->schedule_loaded || td_schedule_done(srv->n_stages, &srv->cursor))
        return INT64_MAX;
    int64_t left = td_ens_schedule_steps_left(srv->ens, srv->stages, srv->n_stages, &srv->cursor);
    return left < 0 ? INT64_MAX : left; /* -1: a strain stage at shear rate 0 never ends */
}

static bool schedule_after(td_server *srv, bool stage_changed)
{
    if (stage_changed)
        stage_event(srv);
    return false;
}

static bool recorder_after(td_server *srv, bool stage_changed)
{
    srv_h5_after_steps(srv, stage_changed);
    return false;
}

static bool steady_after(td_server *srv, bool stage_changed)
{
    srv_steady_after_steps(srv);
    return false;
}

static bool goal_after(td_server *srv, bool stage_changed)
{
    return srv_goal_check(srv);
}

static const srv_duty duties[] = {
    /* first, so that a stress message carries the sample of its own step; before the goal
       for run_until steady */
    {"steady", srv_steady_steps_to_due, steady_after},
    {"streams", srv_streams_steps_to_due, streams_after},
    {"schedule", schedule_steps_to_due, schedule_after},
    {"recorder", srv_h5_steps_to_due, recorder_after},
    {"goal", goal_steps_left, goal_after},
};

void srv_run_slice(td_server *srv, double budget_s, int64_t max_steps)
{
    double started = srv_now();
    double deadline = started + budget_s;
    int64_t taken = 0;
    while (srv->running && !srv->stop_requested && taken < max_steps) {
        /* Anything due at the present state goes first (a new subscriber, a goal already met). */
        srv_streams_publish_due(srv);
        if (srv_goal_check(srv) || !srv->running)
            break;
        double remain = deadline - srv_now();
        if (remain <= 0)
            break;
        int64_t limit = INT64_MAX;
        for (size_t d = 0; d < sizeof duties / sizeof duties[0]; d++) {
            int64_t due = duties[d].steps_to_due(srv);
            if (due < limit)
                limit = due;
        }
        if (limit < 1)
            limit = 1;
        double want = remain * 1e9 / (srv->ns_per_step > 1 ? srv->ns_per_step : 1);
        int64_t chunk = want < 1 ? 1 : (want > TD_MAX_CHUNK ? TD_MAX_CHUNK : (int64_t)want);
        if (chunk < SRV_ENS_MIN_CHUNK && td_ens_replicas(srv->ens) > 1)
            chunk = SRV_ENS_MIN_CHUNK;
        if (chunk > limit)
            chunk = limit;
        if (chunk > max_steps - taken)
            chunk = max_steps - taken;

        td_view v;
        srv_view(srv, &v);
        int64_t before = v.step;
        td_error err = {0};
        td_status st;
        bool stage_changed = false;
        double c0 = srv_now();
        if (srv->schedule_loaded && !td_schedule_done(srv->n_stages, &srv->cursor))
            st = td_ens_schedule_advance(srv->ens, srv->stages, srv->n_stages, &srv->cursor, chunk, NULL,
                                         &stage_changed, &err);
        else
            st = td_ens_step(srv->ens, chunk, &err);
        double c1 = srv_now();
        srv_view(srv, &v);
        account_rate(srv, v.step - before, c1 - c0);
        taken += v.step - before;
        if (st != TD_OK) {
            on_failure(srv, st, &err);
            break;
        }
        bool stop = false;
        for (size_t d = 0; d < sizeof duties / sizeof duties[0]; d++)
            stop |= duties[d].after_steps(srv, stage_changed);
        if (stop)
            break;
    }
    slice_done(srv, started);
}
