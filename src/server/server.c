/*
 * Server creation and request dispatch: one ZeroMQ frame in, at most one
 * reply out, per JSON-RPC 2.0 (batches included). Sockets live in loop.c.
 */
#include "commands.h"
#include "conns.h"
#include "run.h"
#include "streams.h"
#include "server_internal.h"
#include "reset.h"
#include "ratelimit.h"
#include "cmd_h5.h"
#include "observe.h"

#include <inttypes.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <zmq.h>


double srv_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static char *dup_or_null(const char *s)
{
    if (!s)
        return NULL;
    size_t n = strlen(s) + 1;
    char *d = malloc(n);
    if (d)
        memcpy(d, s, n);
    return d;
}

/* Only this machine can reach the endpoint: ipc://, inproc://, or tcp:// on a loopback
   address or interface (127.0.0.0/8, ::1, localhost, lo). "*", 0.0.0.0 and the rest: no. */
bool srv_endpoint_is_local(const char *ep)
{
    if (strncmp(ep, "ipc://", 6) == 0 || strncmp(ep, "inproc://", 9) == 0)
        return true;
    if (strncmp(ep, "tcp://", 6) != 0)
        return false;
    const char *host = ep + 6;
    const char *colon = strrchr(host, ':');
    if (!colon)
        return false;
    size_t n = (size_t)(colon - host);
    if (n >= 2 && host[0] == '[' && host[n - 1] == ']') {
        host++;
        n -= 2;
    }
    if ((n == 3 && strncmp(host, "::1", 3) == 0) || (n == 9 && strncmp(host, "localhost", 9) == 0) ||
        (n == 2 && strncmp(host, "lo", 2) == 0))
        return true;
    if (n < 4 || n > 15 || strncmp(host, "127.", 4) != 0)
        return false;
    for (size_t i = 0; i < n; i++)
        if (!(host[i] == '.' || (host[i] >= '0' && host[i] <= '9')))
            return false;
    return true;
}

/* CURVE keys, or loopback only, or an explicit --insecure. */
static td_status setup_auth(td_server *srv, const td_server_config *cfg, td_error *err)
{
    td_status s = srv_auth_load(&srv->auth, cfg->curve_secret, cfg->controllers_dir, cfg->observers_dir, err);
    if (s != TD_OK)
        return s;
    if (!cfg->curve_secret && cfg->observers_dir)
        return td_fail(err, TD_ERR_INVALID, "--observers goes with --curve-secret and --controllers");
    srv->insecure = cfg->insecure;
    const char *eps[2] = {srv->control_ep_cfg, srv->stream_ep_cfg};
    for (int i = 0; i < 2; i++) {
        if (srv->auth.curve || srv_endpoint_is_local(eps[i]))
            continue;
        if (cfg->insecure) {
            srv_log(&srv->log, TD_LOG_WARN,
                    "--insecure: %s is reachable from other machines, with no authentication and "
                    "no encryption: anyone who reaches it can steer this server", eps[i]);
            continue;
        }
        return td_fail(err, TD_ERR_INVALID,
                       "refusing %.40s without CURVE (anyone reaching it could steer this server): "
                       "make keys with tissued keygen server and tissued keygen NAME, put NAME.key "
                       "in DIR, start with --curve-secret server.key_secret --controllers DIR; or "
                       "keep loopback and use an SSH tunnel; --insecure overrides", eps[i]);
    }
    if (srv->auth.curve)
        srv_log(&srv->log, TD_LOG_INFO, "CURVE on: server key %s, %d controller key(s), %d observer "
                "key(s)", srv->auth.server.public_z85, srv->auth.controllers.n, srv->auth.observers.n);
    return TD_OK;
}

static td_status load_scene(const td_server_config *cfg, td_scene *scene, td_error *err)
{
    if (cfg->scene_json)
        return td_scene_parse(cfg->scene_json, scene, err);
    if (cfg->scene_path)
        return td_scene_load_file(cfg->scene_path, scene, err);
    return td_scene_default(scene, err);
}

td_server *td_server_create(const td_server_config *cfg, td_error *err)
{
    td_server *srv = calloc(1, sizeof *srv);
    if (!srv) {
        td_fail(err, TD_ERR_NOMEM, "out of memory");
        return NULL;
    }
    srv->log.min_level = cfg->log_level;
    srv->control_ep_cfg = dup_or_null(cfg->control_ep ? cfg->control_ep : TD_SERVER_DEFAULT_CONTROL);
    srv->stream_ep_cfg = dup_or_null(cfg->stream_ep ? cfg->stream_ep : TD_SERVER_DEFAULT_STREAM);
    srv->slice_s = (cfg->slice_ms > 0 ? cfg->slice_ms : 1.0) * 1e-3;
    srv->max_reset_cells = cfg->max_reset_cells > 0 ? cfg->max_reset_cells : TD_SCENE_MAX_CELLS;
    srv->threads_flag = cfg->threads > 0 ? cfg->threads : 0;
    srv->peer_rate = cfg->peer_rate > 0 ? cfg->peer_rate : TD_SERVER_PEER_RATE;
    srv->peer_burst = cfg->peer_burst > 0 ? cfg->peer_burst : TD_SERVER_PEER_BURST;
    srv->ns_per_step = 1e4;
    srv->started_at = srv_now();
    srv->rate_window_start = srv->started_at;
    srv_streams_init(srv);
    if (!srv->control_ep_cfg || !srv->stream_ep_cfg) {
        td_fail(err, TD_ERR_NOMEM, "out of memory");
        td_server_free(srv);
        return NULL;
    }
    if (setup_auth(srv, cfg, err) != TD_OK || load_scene(cfg, &srv->scene, err) != TD_OK ||
        srv_h5_init(srv, cfg->data_dir, err) != TD_OK) {
        td_server_free(srv);
        return NULL;
    }
    srv_log(&srv->log, TD_LOG_INFO, "building the tissue (%d x %d cells, preparation %g + %g)",
           srv->scene.lattice.cols, srv->scene.lattice.rows, srv->scene.prepare.time,
           srv->scene.prepare.relax_time);
    srv->obs_step = -1;
    srv->ens = srv_ens_build(&srv->scene, srv->threads_flag, NULL, err);
    if (!srv->ens || !srv_observe_start(srv, err)) {
        td_server_free(srv);
        return NULL;
    }
    int64_t t1_prep = td_ens_prepare_t1(srv->ens, 0);
    if (srv->scene.observe.every > 0)
        srv->topics[SRV_TOPIC_STRESS].every_steps = srv->scene.observe.every;
    if (srv->scene.observe.snapshot_every > 0)
        srv->topics[SRV_TOPIC_SNAPSHOT].every_steps = srv->scene.observe.snapshot_every;
    if (srv->scene.n_stages > 0) {
        size_t bytes = sizeof(td_stage) * (size_t)srv->scene.n_stages;
        td_stage *copy = malloc(bytes);
        if (!copy) {
            td_fail(err, TD_ERR_NOMEM, "out of memory");
            td_server_free(srv);
            return NULL;
        }
        memcpy(copy, srv->scene.stages, bytes);
        if (srv_schedule_install(srv, copy, srv->scene.n_stages, err) != TD_OK) {
            td_server_free(srv);
            return NULL;
        }
    }
    srv->running = !cfg->start_paused;
    srv->pause_reason = cfg->start_paused ? "start" : NULL;
    srv_streams_reschedule(srv);
    srv_log(&srv->log, TD_LOG_INFO, "tissue ready: %d replica(s) of %d cells on %d thread(s), %" PRId64
            " T1s during replica 0's preparation", td_ens_replicas(srv->ens),
            srv->scene.lattice.cols * srv->scene.lattice.rows, td_ens_threads(srv->ens), t1_prep);
    return srv;
}

void td_server_free(td_server *srv)
{
    if (!srv)
        return;
    srv_goal_cancel(srv, TD_RPC_SHUTTING_DOWN, "the server is stopping");
    srv_h5_free(srv);
    srv_schedule_clear(srv);
    srv_streams_free(srv);
    srv_observe_free(srv);
    td_ens_free(srv->ens);
    td_scene_free(&srv->scene);
    srv_reset_free(srv);
    srv_auth_free(&srv->auth);
    free(srv->buckets);
    srv_conns_free(srv);
    free(srv->control_ep_cfg);
    free(srv->stream_ep_cfg);
    free(srv);
}

bool td_server_stop_requested(const td_server *srv)
{
    return srv->stop_requested;
}

void srv_send_reply(td_server *srv, const srv_peer *peer, cJSON *reply)
{
    if (!reply)
        return;
    if (!peer || !peer->valid || !srv->control) {
        cJSON_Delete(reply);
        return;
    }
    char *text = srv_json_print(reply, true);
    cJSON_Delete(reply);
    if (!text) {
        srv_log(&srv->log, TD_LOG_ERROR, "out of memory printing a reply");
        return;
    }
    /* ROUTER sends never block: a peer past its high-water mark or gone loses the reply. */
    int rc = zmq_send(srv->control, peer->id, peer->id_len, ZMQ_SNDMORE | ZMQ_DONTWAIT);
    if (rc >= 0 && peer->delimiter)
        rc = zmq_send(srv->control, "", 0, ZMQ_SNDMORE | ZMQ_DONTWAIT);
    if (rc >= 0)
        rc = zmq_send(srv->control, text, strlen(text), ZMQ_DONTWAIT);
    if (rc < 0)
        srv_log(&srv->log, TD_LOG_WARN, "reply not sent: %s", zmq_strerror(zmq_errno()));
    free(text);
}

/* ---- params checking driven by the command table ---- */

static const char *arg_type_name(srv_arg_type t)
{
    switch (t) {
    case SRV_ARG_INT: return "an integer";
    case SRV_ARG_NUMBER: return "a number";
    case SRV_ARG_BOOL: return "a boolean";
    case SRV_ARG_STRING: return "a string";
    case SRV_ARG_OBJECT: return "an object";
    case SRV_ARG_ARRAY: return "an array";
    }
    return "?";
}

static bool arg_value_ok(const srv_arg *a, const cJSON *v, srv_rpc_error *err)
{
    bool ok = false;
    switch (a->type) {
    case SRV_ARG_INT:
        ok = cJSON_IsNumber(v) && isfinite(v->valuedouble) && floor(v->valuedouble) == v->valuedouble &&
             fabs(v->valuedouble) <= 9007199254740992.0;
        break;
    case SRV_ARG_NUMBER: ok = cJSON_IsNumber(v) && isfinite(v->valuedouble); break;
    case SRV_ARG_BOOL: ok = cJSON_IsBool(v); break;
    case SRV_ARG_STRING: ok = cJSON_IsString(v); break;
    case SRV_ARG_OBJECT: ok = cJSON_IsObject(v); break;
    case SRV_ARG_ARRAY: ok = cJSON_IsArray(v); break;
    }
    if (!ok) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "\"%s\" must be %s%s", a->name, arg_type_name(a->type),
                         (a->type == SRV_ARG_INT || a->type == SRV_ARG_NUMBER) ? " (finite)" : "");
        return false;
    }
    if ((a->type == SRV_ARG_INT || a->type == SRV_ARG_NUMBER) && a->min <= a->max &&
        (v->valuedouble < a->min || v->valuedouble > a->max)) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "\"%s\" must be in [%.17g, %.17g] (got %.17g)", a->name,
                         a->min, a->max, v->valuedouble);
        return false;
    }
    if (a->type == SRV_ARG_STRING && (int)strlen(v->valuestring) < a->min_length) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "\"%s\" must have at least %d characters", a->name,
                          a->min_length);
        return false;
    }
    if (a->type == SRV_ARG_STRING && a->choices) {
        const char *const *c = a->choices;
        while (*c && strcmp(*c, v->valuestring) != 0)
            c++;
        if (!*c) {
            char list[256] = "", got[64];
            for (c = a->choices; *c; c++)
                snprintf(list + strlen(list), sizeof list - strlen(list), "%s%s",
                         c == a->choices ? "" : ", ", *c);
            jr_sanitize(v->valuestring, got, sizeof got, 48);
            srv_rpc_error_set(err, JR_INVALID_PARAMS, "\"%s\" must be one of %s (got \"%s\")", a->name,
                              list, got);
            return false;
        }
    }
    return true;
}

/* A reply that comes later (SRV_DEFERS_*) cannot be part of a batch's one reply. In-process
   callers (no socket peer) get every reply at once, so only "wait" defers for them. */
static bool defer_ok(const srv_command *cmd, const cJSON *params, const srv_peer *peer, bool in_batch,
                     srv_rpc_error *err)
{
    if (!in_batch)
        return true;
    if (cmd->defers == SRV_DEFERS_WITH_WAIT &&
        cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(params, "wait"))) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "\"wait\" is not allowed inside a batch");
        return false;
    }
    if (cmd->defers == SRV_DEFERS_ALWAYS && peer && peer->valid) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "%s is not allowed inside a batch (its reply comes "
                          "when it is done)", cmd->name);
        return false;
    }
    return true;
}

static bool check_params(const srv_command *cmd, const cJSON *params, srv_rpc_error *err)
{
    if (params && !cJSON_IsObject(params)) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS,
                         "params must be an object (named parameters); positional arrays are not supported");
        return false;
    }
    for (const cJSON *m = params ? params->child : NULL; m; m = m->next) {
        for (const cJSON *o = params->child; o != m; o = o->next)
            if (strcmp(o->string, m->string) == 0) {
                char name[64];
                jr_sanitize(m->string, name, sizeof name, 48);
                srv_rpc_error_set(err, JR_INVALID_PARAMS, "duplicate parameter \"%s\"", name);
                return false;
            }
        if (cmd->open_params)
            continue;
        const srv_arg *a = cmd->args;
        while (a && a->name && strcmp(a->name, m->string) != 0)
            a++;
        if (!a || !a->name) {
            char name[64];
            jr_sanitize(m->string, name, sizeof name, 48);
            srv_rpc_error_set(err, JR_INVALID_PARAMS, "unknown parameter \"%s\" for %s", name, cmd->name);
            err->data = cJSON_CreateObject();
            cJSON_AddStringToObject(err->data, "param", name);
            return false;
        }
        if (!arg_value_ok(a, m, err))
            return false;
    }
    for (const srv_arg *a = cmd->args; a && a->name; a++)
        if (a->required && !(params && cJSON_GetObjectItemCaseSensitive(params, a->name))) {
            srv_rpc_error_set(err, JR_INVALID_PARAMS, "%s needs \"%s\"", cmd->name, a->name);
            return false;
        }
    return true;
}

/* A mutating command is an INFO line naming its client (an audit trail), at most
   SRV_COMMAND_LOG_PER_S a second: beyond that a flood costs one summary line a second, not
   megabytes a minute. Reading commands are DEBUG lines. */
#define SRV_COMMAND_LOG_PER_S 20
static void log_command(td_server *srv, const srv_peer *peer, const srv_command *cmd)
{
    const char *who = peer && peer->who[0] ? peer->who : "in-process";
    if (!cmd->mutates) {
        srv_log(&srv->log, TD_LOG_DEBUG, "command %s from %s", cmd->name, who);
        return;
    }
    double now = srv_now();
    if (now - srv->cmdlog_window >= 1.0) {
        if (srv->cmdlog_suppressed > 0)
            srv_log(&srv->log, TD_LOG_INFO, "(%d more command lines in the last second not logged)",
                    srv->cmdlog_suppressed);
        srv->cmdlog_window = now;
        srv->cmdlog_count = 0;
        srv->cmdlog_suppressed = 0;
    }
    if (srv->cmdlog_count++ < SRV_COMMAND_LOG_PER_S)
        srv_log(&srv->log, TD_LOG_INFO, "command %s from %s", cmd->name, who);
    else
        srv->cmdlog_suppressed++;
}

/* One request object; returns the reply, or NULL (notification, or deferred). */
static cJSON *dispatch_one(td_server *srv, const srv_peer *peer, const cJSON *obj, bool in_batch)
{
    jr_request req;
    const cJSON *reply_id = NULL;
    srv_rpc_error err = {0};
    if (!jr_check_request(obj, &req, &reply_id, &err)) {
        srv_log(&srv->log, TD_LOG_INFO, "invalid request: %s", err.message);
        return jr_error_from(reply_id, &err);
    }
    bool notification = (req.id == NULL);
    const srv_command *cmd = srv_command_find(req.method);
    if (!cmd) {
        char name[64];
        jr_sanitize(req.method, name, sizeof name, 48);
        srv_log(&srv->log, TD_LOG_INFO, "unknown method \"%s\"", name);
        if (notification)
            return NULL;
        cJSON *data = cJSON_CreateObject();
        cJSON_AddStringToObject(data, "method", name);
        return jr_error(req.id, JR_METHOD_NOT_FOUND, "method not found", data);
    }
    if (peer && peer->role == SRV_ROLE_OBSERVER && cmd->role != SRV_ROLE_OBSERVER) {
        srv_log(&srv->log, TD_LOG_WARN, "%s refused: %s is an observer", cmd->name, peer->who);
        if (notification)
            return NULL;
        cJSON *data = cJSON_CreateObject();
        cJSON_AddStringToObject(data, "method", cmd->name);
        cJSON_AddStringToObject(data, "role", srv_role_name(peer->role));
        return jr_error(req.id, TD_RPC_FORBIDDEN, "forbidden: observers may not call this command",
                        data);
    }
    if (!check_params(cmd, req.params, &err) || !defer_ok(cmd, req.params, peer, in_batch, &err)) {
        srv_log(&srv->log, TD_LOG_INFO, "%s: invalid params: %s", cmd->name, err.message);
        if (notification) {
            cJSON_Delete(err.data);
            return NULL;
        }
        return jr_error_from(req.id, &err);
    }
    /* Handlers always see an object: absent params are an empty one. */
    cJSON *no_params = req.params ? NULL : cJSON_CreateObject();
    const cJSON *params = req.params ? req.params : no_params;
    srv_call call = {.peer = peer, .id = req.id};
    cJSON *result = NULL;
    log_command(srv, peer, cmd);
    int rc = params ? cmd->handler(srv, params, &call, &result, &err)
                    : (srv_rpc_error_set(&err, JR_INTERNAL_ERROR, "out of memory"), -1);
    cJSON_Delete(no_params);
    if (rc == SRV_HANDLER_DEFERRED)
        return NULL;
    if (rc != 0) {
        srv_log(&srv->log, TD_LOG_INFO, "%s failed (%d): %s", cmd->name, err.code, err.message);
        if (notification) {
            cJSON_Delete(err.data);
            return NULL;
        }
        return jr_error_from(req.id, &err);
    }
    if (notification) {
        cJSON_Delete(result);
        return NULL;
    }
    return jr_result(req.id, result);
}

/* Print without freeing (NULL for no reply). */
static char *print_and_free_keep(const cJSON *reply)
{
    return reply ? srv_json_print(reply, true) : NULL;
}

static char *print_and_free(cJSON *reply)
{
    if (!reply)
        return NULL;
    char *text = srv_json_print(reply, true);
    cJSON_Delete(reply);
    return text;
}

/* The reply's id (for an error in its place), as far as the request had a usable one. */
static const cJSON *reply_id(const cJSON *reply)
{
    const cJSON *id = reply ? cJSON_GetObjectItemCaseSensitive(reply, "id") : NULL;
    return (cJSON_IsString(id) || cJSON_IsNumber(id)) ? id : NULL;
}

static cJSON *too_large(const cJSON *id, size_t bytes, const char *why)
{
    cJSON *data = cJSON_CreateObject();
    cJSON_AddNumberToObject(data, "limit_bytes", SRV_MAX_REPLY_BYTES);
    if (bytes)
        cJSON_AddNumberToObject(data, "reply_bytes", (double)bytes);
    return jr_error(id, TD_RPC_TOO_LARGE, why, data);
}

/* Print a reply; one longer than budget becomes a too_large error in its place. */
static char *bounded_text(td_server *srv, cJSON *reply, size_t budget, bool *replaced)
{
    char *text = print_and_free_keep(reply);
    if (text && strlen(text) > budget) {
        if (replaced)
            *replaced = true;
        size_t n = strlen(text);
        free(text);
        srv_log(&srv->log, TD_LOG_WARN, "a reply of %zu bytes replaced by too_large (limit %d)", n,
                SRV_MAX_REPLY_BYTES);
        cJSON *e = too_large(reply_id(reply), n,
                             "reply too large (for big tissues: snapshot {\"arrays\": false}, or the "
                             "binary snapshot stream)");
        text = srv_json_print(e, true);
        cJSON_Delete(e);
    }
    cJSON_Delete(reply);
    return text;
}

/*
 * A batch: the replies are printed one by one into one array, at most SRV_MAX_REPLY_BYTES
 * in all. Once that is used up the remaining requests are not run (a batch of 256
 * snapshots of a big tissue took 646 MB and 70 s): each gets a too_large error, so the
 * client knows which to send again.
 */
static char *process_batch(td_server *srv, const srv_peer *peer, const cJSON *doc)
{
    size_t cap = 4096, len = 1;
    char *out = malloc(cap);
    if (!out)
        return NULL;
    out[0] = '[';
    int n_replies = 0, refused = 0;
    bool full = false; /* a reply did not fit: nothing more is run */
    for (const cJSON *e = doc->child; e; e = e->next) {
        char *t;
        if (!full) {
            t = bounded_text(srv, dispatch_one(srv, peer, e, true), SRV_MAX_REPLY_BYTES - len, &full);
        } else {
            const cJSON *id = cJSON_IsObject(e) ? cJSON_GetObjectItemCaseSensitive(e, "id") : NULL;
            if (!id && cJSON_IsObject(e))
                continue; /* a notification: no reply either way */
            refused++;
            cJSON *r = too_large((cJSON_IsString(id) || cJSON_IsNumber(id)) ? id : NULL, 0,
                                 "not run: this batch's replies reached the reply limit; send it "
                                 "again in a later request");
            t = srv_json_print(r, true);
            cJSON_Delete(r);
        }
        if (!t)
            continue;
        size_t tl = strlen(t);
        if (len + tl + 2 > cap) {
            while (len + tl + 2 > cap)
                cap *= 2;
            char *g = realloc(out, cap);
            if (!g) {
                free(t);
                free(out);
                return NULL;
            }
            out = g;
        }
        if (n_replies++)
            out[len++] = ',';
        memcpy(out + len, t, tl);
        len += tl;
        free(t);
    }
    if (refused)
        srv_log(&srv->log, TD_LOG_WARN, "batch: %d request(s) not run, the reply limit (%d bytes) "
                "was reached", refused, SRV_MAX_REPLY_BYTES);
    if (n_replies == 0) {
        free(out); /* all notifications: nothing to send */
        return NULL;
    }
    out[len++] = ']';
    out[len] = '\0';
    return out;
}

char *srv_process(td_server *srv, const srv_peer *peer, const char *buf, size_t len)
{
    if (len > SRV_MAX_REQUEST_BYTES) {
        srv_log(&srv->log, TD_LOG_WARN, "request of %zu bytes refused (limit %d)", len, SRV_MAX_REQUEST_BYTES);
        cJSON *data = cJSON_CreateObject();
        cJSON_AddNumberToObject(data, "limit_bytes", SRV_MAX_REQUEST_BYTES);
        return print_and_free(jr_error(NULL, TD_RPC_TOO_LARGE, "request too large", data));
    }
    /* JSON text is UTF-8 without NUL bytes; checking first keeps invalid bytes out of replies. */
    if (memchr(buf, '\0', len) || !jr_utf8_valid(buf, len)) {
        srv_log(&srv->log, TD_LOG_INFO, "parse error: %zu bytes that are not UTF-8 JSON text", len);
        return print_and_free(jr_error(NULL, JR_PARSE_ERROR, "parse error: not UTF-8 JSON text", NULL));
    }
    const char *end = NULL;
    cJSON *doc = cJSON_ParseWithLengthOpts(buf, len, &end, 0);
    if (doc && end) {
        while (end < buf + len && (*end == ' ' || *end == '\t' || *end == '\n' || *end == '\r'))
            end++;
        if (end != buf + len) {
            cJSON_Delete(doc);
            doc = NULL;
        }
    }
    if (!doc) {
        srv_log(&srv->log, TD_LOG_INFO, "parse error in a request of %zu bytes", len);
        return print_and_free(jr_error(NULL, JR_PARSE_ERROR, "parse error", NULL));
    }
    /* Fairness: each request (each batch entry) takes from the connection's bucket. */
    int n_req = cJSON_IsArray(doc) ? cJSON_GetArraySize(doc) : 1;
    double retry_ms = 0;
    if (n_req > 0 && n_req <= TD_MAX_BATCH && !srv_limits_take(srv, peer, n_req, &retry_ms)) {
        cJSON_Delete(doc);
        double now = srv_now();
        if (now - srv->ratelog_window >= 1.0) {
            int refused = srv->ratelog_count + 1;
            srv_log(&srv->log, TD_LOG_WARN, "rate limit: %s sends faster than %g request%s a second "
                    "(%d refusal%s in the last second)", peer->who[0] ? peer->who : "a client",
                    srv->peer_rate, srv->peer_rate == 1 ? "" : "s", refused, refused == 1 ? "" : "s");
            srv->ratelog_window = now;
            srv->ratelog_count = 0;
        } else {
            srv->ratelog_count++;
        }
        cJSON *data = cJSON_CreateObject();
        cJSON_AddNumberToObject(data, "retry_after_ms", ceil(retry_ms));
        cJSON_AddNumberToObject(data, "limit_per_s", srv->peer_rate);
        cJSON_AddNumberToObject(data, "burst", srv->peer_burst);
        return print_and_free(jr_error(NULL, TD_RPC_RATE_LIMITED, "rate limited: this connection "
                                       "sends requests faster than its share", data));
    }
    char *text = NULL;
    if (cJSON_IsArray(doc)) {
        int n = cJSON_GetArraySize(doc);
        if (n == 0) {
            text = print_and_free(jr_error(NULL, JR_INVALID_REQUEST, "empty batch", NULL));
        } else if (n > TD_MAX_BATCH) {
            cJSON *data = cJSON_CreateObject();
            cJSON_AddNumberToObject(data, "limit", TD_MAX_BATCH);
            text = print_and_free(jr_error(NULL, JR_INVALID_REQUEST, "batch too long", data));
        } else {
            text = process_batch(srv, peer, doc);
        }
    } else {
        text = bounded_text(srv, dispatch_one(srv, peer, doc, false), SRV_MAX_REPLY_BYTES, NULL);
    }
    cJSON_Delete(doc);
    return text;
}

char *td_server_handle_frame(td_server *srv, const void *data, size_t len)
{
    srv_peer anon = {.valid = false};
    return srv_process(srv, &anon, (const char *)data, len);
}

void td_server_advance(td_server *srv, int64_t max_steps)
{
    if (srv->running && !srv->stop_requested)
        srv_run_slice(srv, 1e9, max_steps);
}
