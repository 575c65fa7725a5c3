/*
 * The command table: one row per JSON-RPC method (name, handler, params,
 * whether it mutates, help) and the handlers. server.c checks params against
 * the row before calling the handler, so a handler sees only known,
 * well-typed, in-range params.
 *
 * To add a command (e.g. the HDF5 layer's record / checkpoint / restore):
 * write a handler with the srv_handler signature, add its srv_arg list and one
 * row to `commands` below, and document it in protocol/PROTOCOL.md with a
 * schema in protocol/schemas/.
 */
#include "commands.h"
#include "run.h"
#include "snapshot.h"
#include "streams.h"
#include "server_internal.h"
#include "cmd_h5.h"
#include "reset.h"

#include <inttypes.h>
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "tissued_build.h"

/* Quantities fixed with the tissue: the parameter table's fixed rows (bidispersity, seed)
   and the sizes that follow from the lattice. get reports them, set refuses them. */
static const char *derived_names[] = {"n_cells", "n_vertices", "cols", "rows", "Lx", "Ly"};
#define N_DERIVED ((int)(sizeof derived_names / sizeof derived_names[0]))

static bool is_fixed(const char *name)
{
    const td_param_info *info = td_param_find(name);
    if (info)
        return !info->live;
    for (int i = 0; i < N_DERIVED; i++)
        if (strcmp(derived_names[i], name) == 0)
            return true;
    return false;
}

cJSON *srv_fixed_json(const td_server *srv)
{
    td_view v;
    td_sim_view(srv->sim, &v);
    cJSON *o = cJSON_CreateObject();
    double derived[N_DERIVED] = {v.n_cells, v.n_vertices, srv->scene.lattice.cols,
                                 srv->scene.lattice.rows, v.Lx, v.Ly};
    for (int i = 0; i < N_DERIVED; i++)
        cJSON_AddNumberToObject(o, derived_names[i], derived[i]);
    int n;
    const td_param_info *t = td_param_table(&n);
    for (int i = td_param_n_live(); i < n; i++)
        cJSON_AddItemToObject(o, t[i].name, td_param_to_json(&t[i], &srv->scene.lattice));
    return o;
}

/* step, time and strain of the tissue now: the common part of many replies */
void srv_add_state(cJSON *o, const td_server *srv)
{
    td_view v;
    td_sim_view(srv->sim, &v);
    cJSON_AddNumberToObject(o, "step", (double)v.step);
    cJSON_AddNumberToObject(o, "time", v.time);
    cJSON_AddNumberToObject(o, "strain", v.gamma);
}

static const char *state_name(const td_server *srv)
{
    return srv->running ? "running" : "paused";
}

/* ---- hello, help, status ---- */

static int cmd_hello(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                     srv_rpc_error *err)
{
    cJSON *r = cJSON_CreateObject();
    cJSON_AddStringToObject(r, "server", "tissued");
    cJSON_AddStringToObject(r, "version", TISSUED_VERSION);
    cJSON_AddStringToObject(r, "git", TISSUED_GIT_HASH);
    cJSON_AddStringToObject(r, "engine_version", TD_ENGINE_VERSION);
    cJSON_AddStringToObject(r, "protocol_version", TD_PROTOCOL_VERSION);
    cJSON *ep = cJSON_AddObjectToObject(r, "endpoints");
    cJSON_AddStringToObject(ep, "control", srv->control_ep[0] ? srv->control_ep : srv->control_ep_cfg);
    cJSON_AddStringToObject(ep, "stream", srv->stream_ep[0] ? srv->stream_ep : srv->stream_ep_cfg);
    cJSON *topics = cJSON_AddArrayToObject(r, "topics");
    for (int i = 0; i < SRV_N_TOPICS; i++)
        cJSON_AddItemToArray(topics, cJSON_CreateString(srv->topics[i].name));
    cJSON *cmds = cJSON_AddArrayToObject(r, "commands");
    int n;
    const srv_command *t = srv_command_table(&n);
    for (int i = 0; i < n; i++)
        cJSON_AddItemToArray(cmds, cJSON_CreateString(t[i].name));
    cJSON *cap = cJSON_AddObjectToObject(r, "capabilities");
    cJSON_AddBoolToObject(cap, "batch", true);
    cJSON_AddBoolToObject(cap, "notifications", true);
    cJSON_AddBoolToObject(cap, "wait", true);
    cJSON_AddBoolToObject(cap, "binary_snapshots", true);
    cJSON_AddNumberToObject(cap, "max_request_bytes", SRV_MAX_REQUEST_BYTES);
    *result = r;
    return 0;
}

static const char *arg_type_json(srv_arg_type t)
{
    static const char *names[] = {"integer", "number", "boolean", "string", "object", "array"};
    return names[t];
}

static cJSON *command_json(const srv_command *c)
{
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "name", c->name);
    cJSON_AddBoolToObject(o, "mutates", c->mutates);
    cJSON_AddStringToObject(o, "role", c->role == SRV_ROLE_OBSERVER ? "observer" : "controller");
    cJSON_AddStringToObject(o, "help", c->help);
    cJSON *ps = cJSON_AddArrayToObject(o, "params");
    for (const srv_arg *a = c->args; a && a->name; a++) {
        cJSON *p = cJSON_CreateObject();
        cJSON_AddStringToObject(p, "name", a->name);
        cJSON_AddStringToObject(p, "type", arg_type_json(a->type));
        cJSON_AddBoolToObject(p, "required", a->required);
        if ((a->type == SRV_ARG_INT || a->type == SRV_ARG_NUMBER) && a->min <= a->max) {
            cJSON_AddNumberToObject(p, "min", a->min);
            cJSON_AddNumberToObject(p, "max", a->max);
        }
        cJSON_AddStringToObject(p, "help", a->help);
        cJSON_AddItemToArray(ps, p);
    }
    if (c->open_params)
        cJSON_AddStringToObject(o, "params_note", "names of live parameters (see \"parameters\")");
    return o;
}

static cJSON *parameters_json(void)
{
    int n;
    const td_param_info *t = td_param_table(&n);
    cJSON *arr = cJSON_CreateArray();
    for (int i = 0; i < n; i++)
        cJSON_AddItemToArray(arr, td_param_info_json(&t[i]));
    for (int i = 0; i < N_DERIVED; i++) {
        cJSON *p = cJSON_CreateObject();
        cJSON_AddStringToObject(p, "name", derived_names[i]);
        cJSON_AddStringToObject(p, "type", "number");
        cJSON_AddBoolToObject(p, "live", false);
        cJSON_AddStringToObject(p, "doc", "follows from the scene's tissue size; change it with reset");
        cJSON_AddItemToArray(arr, p);
    }
    return arr;
}

static cJSON *error_codes_json(void)
{
    cJSON *arr = cJSON_CreateArray();
    for (size_t i = 0; i < TD_RPC_N_ERRORS; i++) {
        cJSON *c = cJSON_CreateObject();
        cJSON_AddNumberToObject(c, "code", td_rpc_error_table[i].code);
        cJSON_AddStringToObject(c, "name", td_rpc_error_table[i].name);
        cJSON_AddStringToObject(c, "doc", td_rpc_error_table[i].doc);
        cJSON_AddItemToArray(arr, c);
    }
    return arr;
}

static int cmd_help(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                    srv_rpc_error *err)
{
    const cJSON *which = cJSON_GetObjectItemCaseSensitive(params, "command");
    cJSON *r = cJSON_CreateObject();
    if (which) {
        const srv_command *c = srv_command_find(which->valuestring);
        if (!c) {
            cJSON_Delete(r);
            char name[64];
            jr_sanitize(which->valuestring, name, sizeof name, 48);
            srv_rpc_error_set(err, JR_INVALID_PARAMS, "no command \"%s\"", name);
            return -1;
        }
        cJSON_AddItemToObject(r, "command", command_json(c));
    } else {
        cJSON *cmds = cJSON_AddArrayToObject(r, "commands");
        int n;
        const srv_command *t = srv_command_table(&n);
        for (int i = 0; i < n; i++)
            cJSON_AddItemToArray(cmds, command_json(&t[i]));
        cJSON_AddItemToObject(r, "parameters", parameters_json());
        cJSON *topics = cJSON_AddArrayToObject(r, "topics");
        for (int i = 0; i < SRV_N_TOPICS; i++)
            cJSON_AddItemToArray(topics, cJSON_CreateString(srv->topics[i].name));
        cJSON_AddItemToObject(r, "error_codes", error_codes_json());
    }
    *result = r;
    return 0;
}

static cJSON *goal_json(const td_server *srv)
{
    const srv_goal *g = &srv->goal;
    if (g->kind == SRV_GOAL_NONE)
        return cJSON_CreateNull();
    static const char *kinds[] = {"none", "steps", "time", "strain"};
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "origin", g->origin);
    cJSON_AddStringToObject(o, "kind", kinds[g->kind]);
    cJSON_AddNumberToObject(o, "target", g->kind == SRV_GOAL_STEPS ? (double)g->target_step : g->target);
    cJSON_AddNumberToObject(o, "waiters", g->n_waiters);
    return o;
}

static cJSON *protocol_state_json(td_server *srv, bool with_stages)
{
    cJSON *o = cJSON_CreateObject();
    bool active = srv->schedule_loaded && !td_schedule_done(srv->n_stages, &srv->cursor);
    cJSON_AddBoolToObject(o, "loaded", srv->schedule_loaded);
    cJSON_AddBoolToObject(o, "active", active);
    cJSON_AddNumberToObject(o, "n_stages", srv->n_stages);
    cJSON_AddNumberToObject(o, "stage", srv->schedule_loaded ? srv->cursor.stage : 0);
    cJSON_AddNumberToObject(o, "stage_start_step", (double)srv->cursor.stage_start_step);
    cJSON_AddNumberToObject(o, "steps_left",
                            active ? (double)td_schedule_steps_left(srv->sim, srv->stages, srv->n_stages, &srv->cursor)
                                   : 0.0);
    cJSON_AddBoolToObject(o, "pause_at_end", srv->pause_at_schedule_end);
    if (with_stages)
        cJSON_AddItemToObject(o, "stages", srv->schedule_loaded ? td_schedule_to_json(srv->stages, srv->n_stages)
                                                                : cJSON_CreateArray());
    return o;
}

static int cmd_status(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                      srv_rpc_error *err)
{
    td_view v;
    td_sim_view(srv->sim, &v);
    td_params p;
    td_sim_get_params(srv->sim, &p);
    cJSON *r = cJSON_CreateObject();
    cJSON_AddStringToObject(r, "state", state_name(srv));
    if (srv->pause_reason && !srv->running)
        cJSON_AddStringToObject(r, "pause_reason", srv->pause_reason);
    else
        cJSON_AddNullToObject(r, "pause_reason");
    srv_add_state(r, srv);
    cJSON_AddNumberToObject(r, "offset", v.delta);
    cJSON_AddNumberToObject(r, "t1_count", (double)v.t1_count);
    cJSON_AddNumberToObject(r, "steps_per_second", srv->running ? srv->steps_per_second : 0.0);
    double smax = srv->slice_max_last > srv->slice_max_window ? srv->slice_max_last : srv->slice_max_window;
    cJSON_AddNumberToObject(r, "slice_max_ms", 1e3 * smax);
    cJSON_AddNumberToObject(r, "uptime_s", srv_now() - srv->started_at);
    cJSON_AddBoolToObject(r, "unstable", srv->unstable);
    if (srv->last_error[0])
        cJSON_AddStringToObject(r, "last_error", srv->last_error);
    else
        cJSON_AddNullToObject(r, "last_error");
    cJSON_AddItemToObject(r, "params", td_params_to_json(&p));
    cJSON_AddItemToObject(r, "fixed", srv_fixed_json(srv));
    cJSON *subs = cJSON_AddObjectToObject(r, "subscribers");
    for (int i = 0; i < SRV_N_TOPICS; i++)
        cJSON_AddNumberToObject(subs, srv->topics[i].name, srv->topics[i].subscribers);
    cJSON_AddItemToObject(r, "sequences", srv_sequences_json(srv));
    cJSON_AddItemToObject(r, "goal", goal_json(srv));
    cJSON_AddItemToObject(r, "protocol", protocol_state_json(srv, false));
    *result = r;
    return 0;
}

/* ---- get / set ---- */

static int cmd_get(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                   srv_rpc_error *err)
{
    const cJSON *names = cJSON_GetObjectItemCaseSensitive(params, "names");
    td_params p;
    td_sim_get_params(srv->sim, &p);
    cJSON *all = td_params_to_json(&p);
    cJSON *fixed = srv_fixed_json(srv);
    cJSON *r = cJSON_CreateObject();
    srv_add_state(r, srv);
    if (!names) {
        cJSON_AddItemToObject(r, "params", all);
        cJSON_AddItemToObject(r, "fixed", fixed);
        *result = r;
        return 0;
    }
    cJSON *sel = cJSON_AddObjectToObject(r, "params");
    cJSON *selfixed = cJSON_AddObjectToObject(r, "fixed");
    for (const cJSON *n = names->child; n; n = n->next) {
        const cJSON *val = cJSON_IsString(n) ? cJSON_GetObjectItemCaseSensitive(all, n->valuestring) : NULL;
        const cJSON *fval = cJSON_IsString(n) ? cJSON_GetObjectItemCaseSensitive(fixed, n->valuestring) : NULL;
        if (!val && !fval) {
            char name[64];
            jr_sanitize(cJSON_IsString(n) ? n->valuestring : "(not a string)", name, sizeof name, 48);
            srv_rpc_error_set(err, JR_INVALID_PARAMS, "unknown parameter \"%s\"", name);
            err->data = cJSON_CreateObject();
            cJSON_AddStringToObject(err->data, "param", name);
            cJSON_Delete(r);
            cJSON_Delete(all);
            cJSON_Delete(fixed);
            return -1;
        }
        cJSON *dest = val ? sel : selfixed;
        if (!cJSON_GetObjectItemCaseSensitive(dest, n->valuestring)) /* a name asked twice is listed once */
            cJSON_AddItemToObject(dest, n->valuestring, cJSON_Duplicate(val ? val : fval, 1));
    }
    cJSON_Delete(all);
    cJSON_Delete(fixed);
    *result = r;
    return 0;
}

static int cmd_set(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                   srv_rpc_error *err)
{
    if (!params->child) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "set needs at least one parameter");
        return -1;
    }
    td_params cur, next;
    td_sim_get_params(srv->sim, &cur);
    next = cur;
    for (const cJSON *m = params->child; m; m = m->next) {
        char name[64];
        jr_sanitize(m->string, name, sizeof name, 48);
        const td_param_info *info = td_param_find(m->string);
        if (!info) {
            if (is_fixed(m->string)) {
                srv_rpc_error_set(err, TD_RPC_NOT_LIVE, "%s is fixed by the scene and cannot change live; use reset",
                                 name);
            } else {
                srv_rpc_error_set(err, JR_INVALID_PARAMS, "unknown parameter \"%s\"", name);
            }
            err->data = cJSON_CreateObject();
            cJSON_AddStringToObject(err->data, "param", name);
            return -1;
        }
        if (!info->live) {
            srv_rpc_error_set(err, TD_RPC_NOT_LIVE, "%s is fixed by the scene and cannot change live; use reset",
                             name);
            err->data = cJSON_CreateObject();
            cJSON_AddStringToObject(err->data, "param", name);
            return -1;
        }
        char path[96];
        snprintf(path, sizeof path, "set %s", info->name);
        td_error e = {0};
        if (td_param_from_json(info, m, path, &next, &e) != TD_OK) {
            srv_rpc_error_set(err, JR_INVALID_PARAMS, "%s", e.msg);
            err->data = cJSON_CreateObject();
            cJSON_AddStringToObject(err->data, "param", info->name);
            return -1;
        }
    }
    td_error e = {0};
    /* All or nothing: the engine validates the whole new set before anything changes. */
    if (td_params_validate(&next, &e) != TD_OK || td_sim_set_params(srv->sim, &next, &e) != TD_OK) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "%s", e.msg);
        return -1;
    }
    cJSON *r = cJSON_CreateObject();
    td_view v;
    td_sim_view(srv->sim, &v);
    cJSON_AddNumberToObject(r, "applied_at_step", (double)v.step);
    cJSON_AddNumberToObject(r, "time", v.time);
    cJSON *changed = cJSON_AddObjectToObject(r, "changed");
    cJSON *previous = cJSON_AddObjectToObject(r, "previous");
    for (const cJSON *m = params->child; m; m = m->next) {
        const td_param_info *info = td_param_find(m->string);
        cJSON_AddItemToObject(changed, info->name, td_param_to_json(info, &next));
        cJSON_AddItemToObject(previous, info->name, td_param_to_json(info, &cur));
    }
    srv_streams_reschedule(srv);
    cJSON *d = cJSON_CreateObject();
    cJSON_AddNumberToObject(d, "applied_at_step", (double)v.step);
    cJSON_AddItemToObject(d, "changed", cJSON_Duplicate(changed, 1));
    cJSON_AddStringToObject(d, "source", "set");
    srv_stream_event(srv, "params_changed", NULL, d);
    srv_h5_params_changed(srv, "set");
    *result = r;
    return 0;
}

/* ---- pause, resume, step, run_until ---- */

static int cmd_pause(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                     srv_rpc_error *err)
{
    bool was = srv->running;
    srv_set_paused(srv, "user");
    cJSON *r = cJSON_CreateObject();
    cJSON_AddStringToObject(r, "state", state_name(srv));
    cJSON_AddBoolToObject(r, "changed", was);
    srv_add_state(r, srv);
    *result = r;
    return 0;
}

static int cmd_resume(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                      srv_rpc_error *err)
{
    bool was = srv->running;
    srv_set_running(srv);
    cJSON *r = cJSON_CreateObject();
    cJSON_AddStringToObject(r, "state", state_name(srv));
    cJSON_AddBoolToObject(r, "changed", !was);
    srv_add_state(r, srv);
    *result = r;
    return 0;
}

/* Install a goal, answer now or defer ("wait"). */
static int start_goal(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                      srv_rpc_error *err)
{
    bool wait = cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(params, "wait"));
    if (wait && call->in_batch) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "\"wait\" is not allowed inside a batch");
        return -1;
    }
    if (wait && !call->id) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "\"wait\" needs a request with an id");
        return -1;
    }
    if (wait && !srv_goal_add_waiter(srv, call)) {
        srv->goal.kind = SRV_GOAL_NONE;
        srv_rpc_error_set(err, JR_INTERNAL_ERROR, "out of memory");
        return -1;
    }
    srv_set_running(srv);
    cJSON *r = cJSON_CreateObject();
    srv_add_state(r, srv);
    cJSON_AddItemToObject(r, "goal", goal_json(srv));
    cJSON_AddBoolToObject(r, "reached", false);
    if (srv_goal_check(srv)) {
        /* Already met: waiters were answered by the goal itself. */
        cJSON_ReplaceItemInObject(r, "reached", cJSON_CreateBool(true));
        if (wait) {
            cJSON_Delete(r);
            return SRV_HANDLER_DEFERRED;
        }
    }
    if (wait) {
        cJSON_Delete(r);
        return SRV_HANDLER_DEFERRED;
    }
    *result = r;
    return 0;
}

static void replace_goal(td_server *srv)
{
    if (srv->goal.kind != SRV_GOAL_NONE)
        srv_goal_cancel(srv, TD_RPC_CANCELLED, "replaced by a newer step or run_until");
}

static int cmd_step(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                    srv_rpc_error *err)
{
    const cJSON *n = cJSON_GetObjectItemCaseSensitive(params, "n");
    int64_t steps = n ? (int64_t)n->valuedouble : 1;
    replace_goal(srv);
    td_view v;
    td_sim_view(srv->sim, &v);
    srv->goal.kind = SRV_GOAL_STEPS;
    srv->goal.origin = "step";
    srv->goal.start_step = v.step;
    srv->goal.target_step = v.step + steps;
    return start_goal(srv, params, call, result, err);
}

static int cmd_run_until(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                         srv_rpc_error *err)
{
    const cJSON *t = cJSON_GetObjectItemCaseSensitive(params, "time");
    const cJSON *s = cJSON_GetObjectItemCaseSensitive(params, "strain");
    const cJSON *k = cJSON_GetObjectItemCaseSensitive(params, "steps");
    if ((t != NULL) + (s != NULL) + (k != NULL) != 1) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "run_until needs exactly one of time, strain, steps");
        return -1;
    }
    td_view v;
    td_sim_view(srv->sim, &v);
    td_params p;
    td_sim_get_params(srv->sim, &p);
    if (s && s->valuedouble != v.gamma && p.shear_rate * (s->valuedouble - v.gamma) <= 0) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS,
                         "strain %.17g cannot be reached from %.17g with shear_rate %.17g", s->valuedouble, v.gamma,
                         p.shear_rate);
        return -1;
    }
    replace_goal(srv);
    srv_goal *g = &srv->goal;
    g->origin = "run_until";
    g->start_step = v.step;
    if (t) {
        g->kind = SRV_GOAL_TIME;
        g->target = t->valuedouble;
    } else if (s) {
        g->kind = SRV_GOAL_STRAIN;
        g->target = s->valuedouble;
        g->direction = s->valuedouble >= v.gamma ? 1.0 : -1.0;
    } else {
        g->kind = SRV_GOAL_STEPS;
        g->target_step = (int64_t)k->valuedouble;
    }
    return start_goal(srv, params, call, result, err);
}

/* ---- protocol ---- */

static int cmd_protocol(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                        srv_rpc_error *err)
{
    const char *action = cJSON_GetObjectItemCaseSensitive(params, "action")->valuestring;
    const cJSON *stages = cJSON_GetObjectItemCaseSensitive(params, "stages");
    const cJSON *pae = cJSON_GetObjectItemCaseSensitive(params, "pause_at_end");
    bool loading = strcmp(action, "load") == 0 || strcmp(action, "replace") == 0;
    if (!loading && strcmp(action, "get") != 0 && strcmp(action, "clear") != 0) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "action must be one of load, replace, get, clear");
        return -1;
    }
    if (!loading && (stages || pae)) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "\"stages\" and \"pause_at_end\" go with load or replace");
        return -1;
    }
    if (strcmp(action, "get") == 0) {
        *result = protocol_state_json(srv, true);
        return 0;
    }
    if (strcmp(action, "clear") == 0) {
        bool had = srv->schedule_loaded;
        srv_schedule_clear(srv);
        cJSON *r = cJSON_CreateObject();
        cJSON_AddBoolToObject(r, "cleared", had);
        srv_add_state(r, srv);
        if (had)
            srv_stream_event(srv, "protocol_cleared", NULL, NULL);
        *result = r;
        return 0;
    }
    if (!stages) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "%s needs \"stages\"", action);
        return -1;
    }
    if (strcmp(action, "load") == 0 && srv->schedule_loaded && !td_schedule_done(srv->n_stages, &srv->cursor)) {
        srv_rpc_error_set(err, TD_RPC_BUSY, "a protocol is running (stage %d of %d); use replace or clear",
                         srv->cursor.stage, srv->n_stages);
        return -1;
    }
    td_stage *st = NULL;
    int n = 0;
    td_error e = {0};
    td_params p;
    td_sim_get_params(srv->sim, &p);
    if (td_schedule_from_cjson(stages, &st, &n, &e) != TD_OK || td_schedule_check(st, n, &p, &e) != TD_OK) {
        free(st);
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "%s", e.msg);
        return -1;
    }
    if (srv_schedule_install(srv, st, n, &e) != TD_OK) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "%s", e.msg);
        return -1;
    }
    srv->pause_at_schedule_end = cJSON_IsTrue(pae);
    cJSON *r = cJSON_CreateObject();
    td_view v;
    td_sim_view(srv->sim, &v);
    cJSON_AddNumberToObject(r, "loaded_at_step", (double)v.step);
    cJSON_AddItemToObject(r, "protocol", protocol_state_json(srv, true));
    *result = r;
    return 0;
}

/* ---- snapshot, reset, shutdown, stream ---- */

static int cmd_snapshot(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                        srv_rpc_error *err)
{
    const cJSON *arrays = cJSON_GetObjectItemCaseSensitive(params, "arrays");
    td_error e = {0};
    cJSON *r = srv_snapshot_json(srv, arrays ? cJSON_IsTrue(arrays) : true, &e);
    if (!r) {
        srv_rpc_error_set(err, JR_INTERNAL_ERROR, "%s", e.msg);
        return -1;
    }
    *result = r;
    return 0;
}

static int cmd_reset(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                     srv_rpc_error *err)
{
    const cJSON *scene = cJSON_GetObjectItemCaseSensitive(params, "scene");
    const cJSON *file = cJSON_GetObjectItemCaseSensitive(params, "scene_file");
    const cJSON *seed = cJSON_GetObjectItemCaseSensitive(params, "seed");
    const cJSON *cancel = cJSON_GetObjectItemCaseSensitive(params, "cancel");
    if (cJSON_IsTrue(cancel)) {
        if (scene || file || seed) {
            srv_rpc_error_set(err, JR_INVALID_PARAMS, "\"cancel\" goes alone");
            return -1;
        }
        bool had = srv_reset_pending(srv);
        srv_reset_abandon(srv, TD_RPC_CANCELLED, "the reset was cancelled");
        cJSON *r = cJSON_CreateObject();
        srv_add_state(r, srv);
        cJSON_AddStringToObject(r, "state", state_name(srv));
        cJSON_AddItemToObject(r, "fixed", srv_fixed_json(srv));
        cJSON_AddNumberToObject(r, "t1_during_prepare", 0);
        cJSON_AddStringToObject(r, "name", srv->scene.name ? srv->scene.name : "");
        cJSON_AddBoolToObject(r, "cancelled", had);
        *result = r;
        return 0;
    }
    if (srv_reset_pending(srv)) {
        srv_rpc_error_set(err, TD_RPC_BUSY, "a new tissue is being built; wait for its reply, or "
                          "reset {\"cancel\": true}");
        return -1;
    }
    if (call->in_batch && call->peer && call->peer->valid) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "reset is not allowed inside a batch (its reply "
                          "comes when the new tissue is built)");
        return -1;
    }
    if (scene && file) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "give scene or scene_file, not both");
        return -1;
    }
    /* A scene file lives in the data directory like every other file a client names. */
    char scene_path[PATH_MAX];
    if (file) {
        td_error pe = {0};
        if (srv_h5_scene_path(srv, file->valuestring, scene_path, sizeof scene_path, &pe) != TD_OK) {
            char clean[320];
            jr_sanitize(pe.msg, clean, sizeof clean, 300);
            srv_rpc_error_set(err, TD_RPC_SCENE, "%s", clean);
            return -1;
        }
    }
    td_scene sc;
    td_error e = {0};
    td_status st;
    if (scene)
        st = td_scene_from_cjson(scene, &sc, &e);
    else if (file)
        st = td_scene_load_file(scene_path, &sc, &e);
    else
        st = td_scene_parse(srv->scene.json, &sc, &e);
    if (st != TD_OK) {
        if (file) {
            /* say where, but never echo what the file holds ("(got string ...)") nor where the
               data directory is */
            char *got = strstr(e.msg, " (got ");
            if (got)
                *got = '\0';
            char name[64];
            jr_sanitize(file->valuestring, name, sizeof name, 48);
            srv_rpc_error_set(err, TD_RPC_SCENE, "scene file '%s': %s", name,
                              strstr(e.msg, scene_path) ? "cannot be read" : e.msg);
        } else {
            srv_rpc_error_set(err, TD_RPC_SCENE, "%s", e.msg);
        }
        return -1;
    }
    if (seed)
        sc.lattice.seed = (uint64_t)seed->valuedouble;
    if ((int64_t)sc.lattice.cols * sc.lattice.rows > srv->max_reset_cells) {
        srv_rpc_error_set(err, TD_RPC_SCENE, "the scene has %lld cells; this server builds at most %d",
                         (long long)sc.lattice.cols * sc.lattice.rows, srv->max_reset_cells);
        td_scene_free(&sc);
        return -1;
    }
    if (call->peer && call->peer->valid) {
        /* Over a socket the tissue is built off the loop; the reply comes when it is in. */
        if (!srv_reset_start(srv, &sc, call, err)) {
            td_scene_free(&sc);
            return -1;
        }
        return SRV_HANDLER_DEFERRED;
    }
    int64_t t1 = 0;
    if (srv->threads_flag)
        sc.threads = srv->threads_flag; /* tissued serve --threads wins over the scene */
    td_sim *sim = td_scene_build(&sc, &t1, &e);
    if (!sim) {
        td_scene_free(&sc);
        srv_rpc_error_set(err, e.code == TD_ERR_UNSTABLE ? TD_RPC_UNSTABLE : TD_RPC_SCENE, "%s", e.msg);
        return -1;
    }
    *result = srv_reset_install(srv, &sc, sim, t1);
    return 0;
}

static int cmd_shutdown(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                        srv_rpc_error *err)
{
    srv->stop_requested = true;
    cJSON *r = cJSON_CreateObject();
    cJSON_AddBoolToObject(r, "stopping", true);
    srv_add_state(r, srv);
    *result = r;
    return 0;
}

static int cmd_stream(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                      srv_rpc_error *err)
{
    const cJSON *topic = cJSON_GetObjectItemCaseSensitive(params, "topic");
    const cJSON *ks = cJSON_GetObjectItemCaseSensitive(params, "every_steps");
    const cJSON *kt = cJSON_GetObjectItemCaseSensitive(params, "every_time");
    const cJSON *en = cJSON_GetObjectItemCaseSensitive(params, "enabled");
    srv_topic *t = NULL;
    if (topic) {
        t = srv_topic_find(srv, topic->valuestring);
        if (!t) {
            char name[64];
            jr_sanitize(topic->valuestring, name, sizeof name, 48);
            srv_rpc_error_set(err, JR_INVALID_PARAMS, "no topic \"%s\"", name);
            return -1;
        }
    } else if (ks || kt || en) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "configuring a stream needs \"topic\"");
        return -1;
    }
    if (ks && kt) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "give every_steps or every_time, not both");
        return -1;
    }
    if (t && !t->has_cadence && (ks || kt)) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "the %s topic has no cadence", t->name);
        return -1;
    }
    if (t) {
        if (ks) {
            t->every_steps = (int64_t)ks->valuedouble;
            t->every_time = 0;
        }
        if (kt) {
            t->every_time = kt->valuedouble;
            t->every_steps = 0;
        }
        if (en)
            t->enabled = cJSON_IsTrue(en);
        if (t->has_cadence)
            srv_streams_reschedule(srv);
    }
    cJSON *r = cJSON_CreateObject();
    cJSON *topics = cJSON_AddObjectToObject(r, "topics");
    for (int i = 0; i < SRV_N_TOPICS; i++)
        cJSON_AddItemToObject(topics, srv->topics[i].name, srv_topic_json(&srv->topics[i]));
    srv_add_state(r, srv);
    *result = r;
    return 0;
}

/* ---- the table ---- */

/* The min, max pair of a srv_arg that has no range (min > max means none). */
#define NO_RANGE 1, 0
static const srv_arg help_args[] = {
    {"command", SRV_ARG_STRING, false, NO_RANGE, "describe only this command"},
    {NULL, 0, false, 0, 0, NULL},
};
static const srv_arg get_args[] = {
    {"names", SRV_ARG_ARRAY, false, NO_RANGE, "parameter names to read (default: all)"},
    {NULL, 0, false, 0, 0, NULL},
};
static const srv_arg step_args[] = {
    {"n", SRV_ARG_INT, false, 1, 1e12, "number of steps (default 1), then pause"},
    {"wait", SRV_ARG_BOOL, false, NO_RANGE, "reply when done instead of at once"},
    {NULL, 0, false, 0, 0, NULL},
};
static const srv_arg run_until_args[] = {
    {"time", SRV_ARG_NUMBER, false, NO_RANGE, "run until the simulated time reaches this"},
    {"strain", SRV_ARG_NUMBER, false, NO_RANGE, "run until the accumulated strain reaches this"},
    {"steps", SRV_ARG_INT, false, 0, 9e15, "run until the step counter reaches this"},
    {"wait", SRV_ARG_BOOL, false, NO_RANGE, "reply when reached instead of at once"},
    {NULL, 0, false, 0, 0, NULL},
};
static const srv_arg protocol_args[] = {
    {"action", SRV_ARG_STRING, true, NO_RANGE, "load, replace, get or clear"},
    {"stages", SRV_ARG_ARRAY, false, NO_RANGE, "the stages (scene protocol format) for load/replace"},
    {"pause_at_end", SRV_ARG_BOOL, false, NO_RANGE, "pause when the last stage ends (default false)"},
    {NULL, 0, false, 0, 0, NULL},
};
static const srv_arg snapshot_args[] = {
    {"arrays", SRV_ARG_BOOL, false, NO_RANGE, "include the per-vertex and per-cell arrays (default true)"},
    {NULL, 0, false, 0, 0, NULL},
};
static const srv_arg reset_args[] = {
    {"scene", SRV_ARG_OBJECT, false, NO_RANGE, "a scene document (default: the current scene)"},
    {"scene_file", SRV_ARG_STRING, false, NO_RANGE, "name of a scene file in the data directory"},
    {"seed", SRV_ARG_INT, false, 0, 9007199254740992.0, "override the scene's seed"},
    {"cancel", SRV_ARG_BOOL, false, NO_RANGE, "abandon the reset being built (its caller gets -32003)"},
    {NULL, 0, false, 0, 0, NULL},
};
static const srv_arg stream_args[] = {
    {"topic", SRV_ARG_STRING, false, NO_RANGE, "stress, snapshot or event (absent: report all)"},
    {"every_steps", SRV_ARG_INT, false, 1, 1e12, "publish when the step is a multiple of this"},
    {"every_time", SRV_ARG_NUMBER, false, 1e-12, 1e12, "publish each time the time crosses a multiple of this"},
    {"enabled", SRV_ARG_BOOL, false, NO_RANGE, "switch the topic on or off"},
    {NULL, 0, false, 0, 0, NULL},
};

static const srv_command commands[] = {
    {"hello", cmd_hello, NULL, false, false, "server and protocol version, endpoints, topics, capabilities", SRV_ROLE_OBSERVER},
    {"help", cmd_help, help_args, false, false, "the commands, their params, the parameters and error codes", SRV_ROLE_OBSERVER},
    {"status", cmd_status, NULL, false, false,
     "running or paused, step, time, strain, parameters, T1 count, steps per second, subscribers", SRV_ROLE_OBSERVER},
    {"get", cmd_get, get_args, false, false, "read parameters (all, or the named ones)", SRV_ROLE_OBSERVER},
    {"set", cmd_set, NULL, true, true,
     "set live parameters, all or nothing, from the next step; replies with the step it took effect", SRV_ROLE_CONTROLLER},
    {"pause", cmd_pause, NULL, false, true, "stop stepping (idempotent)", SRV_ROLE_CONTROLLER},
    {"resume", cmd_resume, NULL, false, true, "start stepping (idempotent)", SRV_ROLE_CONTROLLER},
    {"step", cmd_step, step_args, false, true, "run n steps then pause", SRV_ROLE_CONTROLLER},
    {"run_until", cmd_run_until, run_until_args, false, true, "run until a time, strain or step, then pause", SRV_ROLE_CONTROLLER},
    {"protocol", cmd_protocol, protocol_args, false, true, "load, replace, inspect or clear the server-side protocol", SRV_ROLE_CONTROLLER},
    {"snapshot", cmd_snapshot, snapshot_args, false, false, "the full configuration now, with sequence numbers", SRV_ROLE_OBSERVER},
    {"reset", cmd_reset, reset_args, false, true, "build a new tissue from a scene", SRV_ROLE_CONTROLLER},
    {"shutdown", cmd_shutdown, NULL, false, true, "stop at the step boundary, close the sockets, exit 0", SRV_ROLE_CONTROLLER},
    {"stream", cmd_stream, stream_args, false, true, "what each topic publishes and how often", SRV_ROLE_CONTROLLER},
    /* the HDF5 layer's commands (cmd_h5.c) */
    {"record", srv_cmd_record, td_record_args, false, true,
     "record observables and snapshots to an HDF5 file in the data directory: start, stop, status", SRV_ROLE_CONTROLLER},
    {"checkpoint", srv_cmd_checkpoint, td_checkpoint_args, false, false,
     "write the full state (exact restart) to an HDF5 file in the data directory", SRV_ROLE_CONTROLLER},
    {"restore", srv_cmd_restore, td_restore_args, false, true,
     "replace the tissue by a checkpoint's; it continues bit for bit", SRV_ROLE_CONTROLLER},
};

const srv_command *srv_command_table(int *n)
{
    if (n)
        *n = (int)(sizeof commands / sizeof commands[0]);
    return commands;
}

const srv_command *srv_command_find(const char *name)
{
    int n;
    const srv_command *t = srv_command_table(&n);
    for (int i = 0; i < n; i++)
        if (strcmp(t[i].name, name) == 0)
            return &t[i];
    return NULL;
}
