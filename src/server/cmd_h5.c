/*
 * Server commands of the HDF5 layer:
 *   record      {"action": "start", "file", "every", "snapshot_every", "overwrite"}
 *               {"action": "stop"} | {"action": "status"}
 *   checkpoint  {"file", "overwrite"}: every replica, the scene and the server's protocol
 *               with its cursor, written atomically
 *   restore     {"file"}: replace the tissue by a checkpoint's (bit-for-bit continuation)
 * File names are relative to the data directory (--data-dir); see td_h5_safe_path.
 */
/* realpath is XSI */
#define _XOPEN_SOURCE 700
#include "cmd_h5.h"
#include "observe.h"
#include "reset.h"
#include "run.h"
#include "streams.h"

#include <inttypes.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "tissued/h5.h"

struct srv_h5 {
    char *data_dir;
    td_rec *rec;
    char rec_name[256];   /* as the client gave it */
    int64_t every, snapshot_every;
    int64_t last_sample_step, last_snapshot_step;
    const td_ens *rec_ens; /* the tissue being recorded: a reset replaces it */
    int rec_cells;
    dev_t rec_dev;         /* the recording's file, so that nothing else writes over it */
    ino_t rec_ino;
};

/* Copy msg into out with every "<data dir>/" removed: replies name files as clients do. */
static void relative_msg(const td_server *srv, const char *msg, char *out, size_t n)
{
    const char *dd = srv->h5->data_dir;
    size_t dl = strlen(dd), k = 0;
    while (*msg && k + 1 < n) {
        if (strncmp(msg, dd, dl) == 0 && msg[dl] == '/') {
            msg += dl + 1;
            continue;
        }
        out[k++] = *msg++;
    }
    out[k] = '\0';
}

/* An error from the HDF5 layer, in the reply: relative names, control characters removed. */
static void set_h5_error(td_server *srv, srv_rpc_error *err, int code, const char *msg)
{
    char rel[sizeof ((td_error *)0)->msg], clean[320];
    relative_msg(srv, msg, rel, sizeof rel);
    jr_sanitize(rel, clean, sizeof clean, 300);
    srv_rpc_error_set(err, code, "%s", clean);
}

/* The recording's calls over every replica (R = 1 writes the single-tissue layout). A sample
   uses the ensemble's measurement of this step when the stream or the steady estimate made
   one (the recorder measures itself otherwise). */
static td_status rec_sample(td_server *srv, td_error *e)
{
    td_error me = {0};
    const td_ens_obs *o = srv_measure(srv, &me);
    return td_rec_sample_ens(srv->h5->rec, td_ens_sims(srv->ens), td_ens_replicas(srv->ens), o ? o->replica : NULL,
                             srv->schedule_loaded ? srv->cursor.stage : -1, e);
}

static td_status rec_snapshot(td_server *srv, td_error *e)
{
    return td_rec_snapshot_ens(srv->h5->rec, td_ens_sims(srv->ens), td_ens_replicas(srv->ens), e);
}

static td_status rec_log_params(td_server *srv, const char *source, td_error *e)
{
    return td_rec_log_params_ens(srv->h5->rec, td_ens_sims(srv->ens), td_ens_replicas(srv->ens), source, e);
}

td_status srv_h5_init(td_server *srv, const char *data_dir, td_error *err)
{
    const char *d = data_dir && data_dir[0] ? data_dir : ".";
    char real[PATH_MAX];
    if (!realpath(d, real)) {
        return td_fail(err, TD_ERR_INVALID, "data directory '%.200s' does not exist", d);
    }
    srv->h5 = calloc(1, sizeof *srv->h5);
    if (!srv->h5 || !(srv->h5->data_dir = strdup(real))) {
        free(srv->h5);
        srv->h5 = NULL;
        return td_fail(err, TD_ERR_NOMEM, "out of memory");
    }
    srv_log(&srv->log, TD_LOG_INFO, "data directory %s", real);
    return TD_OK;
}

/* The recording's last step gets its sample and frame too (HDF5_LAYOUT.md: frames at the
   recording's first and last step), unless the tissue it recorded is gone. */
static void record_final(td_server *srv)
{
    srv_h5 *h = srv->h5;
    td_view v;
    srv_view(srv, &v);
    if (h->rec_ens != srv->ens || v.n_cells != h->rec_cells || v.step < h->last_sample_step ||
        td_rec_replicas(h->rec) != td_ens_replicas(srv->ens))
        return;
    td_error e = {0};
    td_status s = TD_OK;
    if (h->every > 0 && v.step != h->last_sample_step) {
        s = rec_sample(srv, &e);
        h->last_sample_step = v.step;
    }
    if (s == TD_OK && h->snapshot_every > 0 && v.step != h->last_snapshot_step) {
        s = rec_snapshot(srv, &e);
        h->last_snapshot_step = v.step;
    }
    if (s != TD_OK)
        srv_log(&srv->log, TD_LOG_ERROR, "recording %s: final frame: %s", h->rec_name, e.msg);
}

static void stop_recording(td_server *srv, cJSON *reply)
{
    srv_h5 *h = srv->h5;
    if (!h || !h->rec)
        return;
    if (srv->ens)
        record_final(srv);
    td_error e = {0};
    int64_t ns = td_rec_n_samples(h->rec), nf = td_rec_n_snapshots(h->rec);
    td_status s = td_rec_close(h->rec, &e);
    h->rec = NULL;
    if (s != TD_OK)
        srv_log(&srv->log, TD_LOG_ERROR, "closing the recording %s: %s", h->rec_name, e.msg);
    if (reply) {
        cJSON_AddStringToObject(reply, "file", h->rec_name);
        cJSON_AddNumberToObject(reply, "samples", (double)ns);
        cJSON_AddNumberToObject(reply, "snapshots", (double)nf);
        cJSON_AddBoolToObject(reply, "closed_cleanly", s == TD_OK);
    }
    srv_log(&srv->log, TD_LOG_INFO, "recording %s stopped (%" PRId64 " samples, %" PRId64
           " snapshots)", h->rec_name, ns, nf);
}

/* A reset built a new tissue: its samples do not belong in this file. */
static bool tissue_replaced(td_server *srv)
{
    srv_h5 *h = srv->h5;
    td_view v;
    srv_view(srv, &v);
    /* a new ensemble may reuse the old one's address: a step going back or a new size tells too */
    if (h->rec_ens == srv->ens && v.step >= h->last_sample_step && v.n_cells == h->rec_cells &&
        td_rec_replicas(h->rec) == td_ens_replicas(srv->ens))
        return false;
    srv_log(&srv->log, TD_LOG_WARN, "the tissue was replaced: recording %s stopped", h->rec_name);
    srv_stream_event(srv, "record_stopped", "the tissue was replaced (reset)", NULL);
    stop_recording(srv, NULL);
    return true;
}

void srv_h5_free(td_server *srv)
{
    if (!srv->h5)
        return;
    stop_recording(srv, NULL);
    free(srv->h5->data_dir);
    free(srv->h5);
    srv->h5 = NULL;
}

/* Resolve a client's file name; on refusal fill err (invalid params) and return false. */
static bool resolve(td_server *srv, const cJSON *params, bool must_exist, char *out,
                    size_t n, srv_rpc_error *err)
{
    const cJSON *file = cJSON_GetObjectItemCaseSensitive(params, "file");
    bool overwrite = cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(params, "overwrite"));
    if (!cJSON_IsString(file)) {
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "\"file\" (a name in the data directory) is required");
        return false;
    }
    td_error e = {0};
    if (td_h5_safe_path(srv->h5->data_dir, file->valuestring, must_exist, overwrite, out, n, &e) !=
        TD_OK) {
        char clean[320];
        jr_sanitize(e.msg, clean, sizeof clean, 300);
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "%s", clean);
        return false;
    }
    /* Nothing is written over the open recording (it would lose it and still report it
       closed cleanly), whatever name leads to it. */
    struct stat sb;
    if (!must_exist && srv->h5->rec && stat(out, &sb) == 0 && sb.st_dev == srv->h5->rec_dev &&
        sb.st_ino == srv->h5->rec_ino) {
        char name[64];
        jr_sanitize(file->valuestring, name, sizeof name, 48);
        srv_rpc_error_set(err, TD_RPC_BUSY, "'%s' is being recorded; stop the recording first", name);
        return false;
    }
    return true;
}

td_status srv_h5_scene_path(td_server *srv, const char *name, char *out, size_t n, td_error *err)
{
    return td_h5_safe_path(srv->h5->data_dir, name, true, false, out, n, err);
}

/* ---- record ---- */

static int record_start(td_server *srv, const cJSON *params, cJSON **result, srv_rpc_error *err)
{
    srv_h5 *h = srv->h5;
    if (h->rec) {
        srv_rpc_error_set(err, TD_RPC_BUSY, "already recording to %s; stop it first", h->rec_name);
        return -1;
    }
    char path[PATH_MAX];
    if (!resolve(srv, params, false, path, sizeof path, err))
        return -1;
    const cJSON *ev = cJSON_GetObjectItemCaseSensitive(params, "every");
    const cJSON *sn = cJSON_GetObjectItemCaseSensitive(params, "snapshot_every");
    int64_t every = ev ? (int64_t)ev->valuedouble
                       : (srv->scene.observe.every > 0 ? srv->scene.observe.every : 100);
    int64_t snap = sn ? (int64_t)sn->valuedouble : srv->scene.observe.snapshot_every;
    td_rec_options o;
    td_rec_options_default(&o);
    o.scene_json = srv->scene.json;
    o.overwrite = cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(params, "overwrite"));
    td_error e = {0};
    h->rec = td_rec_create_ens(path, td_ens_sims(srv->ens), td_ens_replicas(srv->ens), &o, &e);
    if (!h->rec) {
        set_h5_error(srv, err, JR_INTERNAL_ERROR, e.msg);
        return -1;
    }
    struct stat sb;
    h->rec_dev = 0;
    h->rec_ino = 0;
    if (stat(path, &sb) == 0) {
        h->rec_dev = sb.st_dev;
        h->rec_ino = sb.st_ino;
    }
    const cJSON *file = cJSON_GetObjectItemCaseSensitive(params, "file");
    snprintf(h->rec_name, sizeof h->rec_name, "%s", file->valuestring);
    h->every = every;
    h->snapshot_every = snap;
    h->last_sample_step = h->last_snapshot_step = -1;
    h->rec_ens = srv->ens;
    td_view v0;
    srv_view(srv, &v0);
    h->rec_cells = v0.n_cells;
    /* the first sample and frame are written now, whatever the cadence */
    td_status s = rec_sample(srv, &e);
    if (s == TD_OK && h->snapshot_every > 0)
        s = rec_snapshot(srv, &e);
    td_view v;
    srv_view(srv, &v);
    h->last_sample_step = h->last_snapshot_step = v.step;
    if (s != TD_OK) {
        stop_recording(srv, NULL);
        set_h5_error(srv, err, JR_INTERNAL_ERROR, e.msg);
        return -1;
    }
    cJSON *r = cJSON_CreateObject();
    cJSON_AddBoolToObject(r, "recording", true);
    cJSON_AddStringToObject(r, "file", h->rec_name);
    cJSON_AddNumberToObject(r, "every", (double)every);
    cJSON_AddNumberToObject(r, "snapshot_every", (double)snap);
    srv_add_state(r, srv);
    cJSON *d = cJSON_Duplicate(r, 1);
    srv_stream_event(srv, "record_started", NULL, d);
    srv_log(&srv->log, TD_LOG_INFO, "recording to %s", path);
    *result = r;
    return 0;
}

int srv_cmd_record(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                  srv_rpc_error *err)
{
    /* The dispatcher has checked "action" against the spec's choices (protocol/commands/
       record.json: required, start|stop|status): anything else is this file's bug. */
    const cJSON *action = cJSON_GetObjectItemCaseSensitive(params, "action");
    const char *a = cJSON_IsString(action) ? action->valuestring : "(none)";
    srv_h5 *h = srv->h5;
    if (strcmp(a, "start") == 0)
        return record_start(srv, params, result, err);
    if (strcmp(a, "stop") == 0) {
        if (h->rec)
            tissue_replaced(srv);
        if (!h->rec) {
            srv_rpc_error_set(err, TD_RPC_BUSY, "not recording");
            return -1;
        }
        cJSON *r = cJSON_CreateObject();
        cJSON_AddBoolToObject(r, "recording", false);
        stop_recording(srv, r);
        srv_add_state(r, srv);
        srv_stream_event(srv, "record_stopped", NULL, cJSON_Duplicate(r, 1));
        *result = r;
        return 0;
    }
    if (strcmp(a, "status") == 0) {
        if (h->rec)
            tissue_replaced(srv);
        cJSON *r = cJSON_CreateObject();
        cJSON_AddBoolToObject(r, "recording", h->rec != NULL);
        if (h->rec) {
            cJSON_AddStringToObject(r, "file", h->rec_name);
            cJSON_AddNumberToObject(r, "every", (double)h->every);
            cJSON_AddNumberToObject(r, "snapshot_every", (double)h->snapshot_every);
            cJSON_AddNumberToObject(r, "samples", (double)td_rec_n_samples(h->rec));
            cJSON_AddNumberToObject(r, "snapshots", (double)td_rec_n_snapshots(h->rec));
        }
        *result = r;
        return 0;
    }
    char clean[64];
    jr_sanitize(a, clean, sizeof clean, 48);
    srv_log(&srv->log, TD_LOG_ERROR, "record: action \"%s\" passed the spec's check but has no "
            "handler", clean);
    srv_rpc_error_set(err, JR_INTERNAL_ERROR, "record: action \"%s\" has no handler", clean);
    return -1;
}

/* ---- stepping hooks ---- */

static int64_t to_multiple(int64_t step, int64_t every)
{
    return every - step % every;
}

int64_t srv_h5_steps_to_due(td_server *srv)
{
    srv_h5 *h = srv->h5;
    if (!h || !h->rec)
        return INT64_MAX;
    td_view v;
    srv_view(srv, &v);
    int64_t n = INT64_MAX;
    if (h->every > 0)
        n = to_multiple(v.step, h->every);
    if (h->snapshot_every > 0) {
        int64_t k = to_multiple(v.step, h->snapshot_every);
        if (k < n)
            n = k;
    }
    return n;
}

static void record_failed(td_server *srv, const td_error *e)
{
    srv_log(&srv->log, TD_LOG_ERROR, "recording %s failed, stopped: %s", srv->h5->rec_name, e->msg);
    srv_stream_event(srv, "record_error", e->msg, NULL);
    srv->h5->every = srv->h5->snapshot_every = 0; /* no final frame into a failed file */
    stop_recording(srv, NULL);
}

void srv_h5_after_steps(td_server *srv, bool stage_changed)
{
    srv_h5 *h = srv->h5;
    if (!h || !h->rec || tissue_replaced(srv))
        return;
    td_view v;
    srv_view(srv, &v);
    td_error e = {0};
    td_status s = TD_OK;
    if (stage_changed) {
        char src[48];
        snprintf(src, sizeof src, td_schedule_done(srv->n_stages, &srv->cursor) ? "protocol finished"
                                                                              : "stage %d",
                 srv->cursor.stage);
        s = rec_log_params(srv, src, &e);
    }
    if (s == TD_OK && h->every > 0 && v.step % h->every == 0 && v.step != h->last_sample_step) {
        s = rec_sample(srv, &e);
        h->last_sample_step = v.step;
    }
    if (s == TD_OK && h->snapshot_every > 0 && v.step % h->snapshot_every == 0 &&
        v.step != h->last_snapshot_step) {
        s = rec_snapshot(srv, &e);
        h->last_snapshot_step = v.step;
    }
    if (s != TD_OK)
        record_failed(srv, &e);
}

void srv_h5_params_changed(td_server *srv, const char *source)
{
    srv_h5 *h = srv->h5;
    if (!h || !h->rec || tissue_replaced(srv))
        return;
    td_error e = {0};
    if (rec_log_params(srv, source, &e) != TD_OK)
        record_failed(srv, &e);
}

/* ---- checkpoint ---- */

/* The scene JSON to store: the server's scene with its protocol replaced by the server's
   current one (which a protocol command may have changed). */
static char *scene_for_checkpoint(td_server *srv, td_schedule_cursor *cur)
{
    cJSON *root = cJSON_Parse(srv->scene.json);
    if (!root)
        return NULL;
    td_view v;
    srv_view(srv, &v);
    if (srv->schedule_loaded && srv->n_stages > 0) {
        cJSON_ReplaceItemInObjectCaseSensitive(root, "protocol",
                                               td_schedule_to_json(srv->stages, srv->n_stages));
        *cur = srv->cursor;
    } else {
        /* no protocol running: store the scene's, finished */
        cur->stage = srv->scene.n_stages;
        cur->stage_start_step = v.step;
        cur->stage_start_time = v.time;
        cur->stage_start_gamma = v.gamma;
    }
    char *s = td_json_print_exact(root); /* malloc'd; the seed and every value exact */
    cJSON_Delete(root);
    return s;
}

int srv_cmd_checkpoint(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                      srv_rpc_error *err)
{
    char path[PATH_MAX];
    if (!resolve(srv, params, false, path, sizeof path, err))
        return -1;
    td_schedule_cursor cur;
    char *scene = scene_for_checkpoint(srv, &cur);
    if (!scene) {
        srv_rpc_error_set(err, JR_INTERNAL_ERROR, "out of memory");
        return -1;
    }
    td_error e = {0};
    td_status s = td_ckpt_write_ens(path, td_ens_sims(srv->ens), td_ens_replicas(srv->ens), scene, &cur, &e);
    free(scene);
    if (s != TD_OK) {
        set_h5_error(srv, err, JR_INTERNAL_ERROR, e.msg);
        return -1;
    }
    cJSON *r = cJSON_CreateObject();
    const cJSON *file = cJSON_GetObjectItemCaseSensitive(params, "file");
    cJSON_AddStringToObject(r, "file", file->valuestring);
    srv_add_state(r, srv);
    td_view v;
    srv_view(srv, &v);
    cJSON_AddNumberToObject(r, "t1_count", (double)v.t1_count);
    cJSON_AddNumberToObject(r, "stage", cur.stage);
    srv_stream_event(srv, "checkpoint_written", NULL, cJSON_Duplicate(r, 1));
    srv_log(&srv->log, TD_LOG_INFO, "checkpoint %s at step %" PRId64, path, v.step);
    *result = r;
    return 0;
}

/* ---- restore ---- */

/* Parse a stored scene (its "checkpoint" section, which only `tissued run` uses, removed). */
static td_status parse_stored_scene(const char *json, td_scene *sc, td_error *e)
{
    if (!json || !json[0])
        return td_scene_default(sc, e);
    cJSON *root = cJSON_Parse(json);
    if (!root)
        return td_scene_parse(json, sc, e);
    cJSON_DeleteItemFromObjectCaseSensitive(root, "checkpoint");
    td_status s = td_scene_from_cjson(root, sc, e);
    cJSON_Delete(root);
    return s;
}

int srv_cmd_restore(td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                   srv_rpc_error *err)
{
    /* A reset being built would install its tissue over the restored one when it finishes:
       one tissue replacement at a time, as for a second reset. */
    if (srv_reset_pending(srv)) {
        srv_rpc_error_set(err, TD_RPC_BUSY, "a new tissue is being built; wait for its reply, or "
                          "reset {\"cancel\": true}");
        return -1;
    }
    char path[PATH_MAX];
    if (!resolve(srv, params, true, path, sizeof path, err))
        return -1;
    td_ckpt_meta meta;
    td_error e = {0};
    td_sim **sims = td_ckpt_load_sims(path, &meta, &e); /* every replica, verified */
    if (!sims) {
        /* name the file as the client did, not by the server's absolute path */
        const char *why = strstr(e.msg, "': ");
        const cJSON *file = cJSON_GetObjectItemCaseSensitive(params, "file");
        char clean[320];
        jr_sanitize(why ? why + 3 : e.msg, clean, sizeof clean, 240);
        char name[64];
        jr_sanitize(file->valuestring, name, sizeof name, 48);
        srv_rpc_error_set(err, JR_INVALID_PARAMS, "checkpoint '%s': %s", name, clean);
        return -1;
    }
    int R = meta.replicas;
    td_scene sc;
    td_ens *ens = NULL;
    td_status s = parse_stored_scene(meta.scene_json, &sc, &e);
    if (s == TD_OK) {
        if (meta.cursor.stage > sc.n_stages) {
            s = td_fail(&e, TD_ERR_STATE, "protocol stage %d beyond the stored protocol (%d stages)",
                        meta.cursor.stage, sc.n_stages);
        } else if (sc.replicas != R) {
            s = td_fail(&e, TD_ERR_STATE, "it holds %d replica%s but its scene's ensemble.replicas is %d", R,
                        R == 1 ? "" : "s", sc.replicas);
        } else {
            int threads = srv->threads_flag > 0 ? srv->threads_flag : td_scene_threads(&sc);
            if (!(ens = td_ens_from_sims(sims, R, threads, &e)))
                s = e.code;
        }
        if (s != TD_OK)
            td_scene_free(&sc);
    }
    if (ens)
        free(sims); /* the ensemble owns the sims */
    else
        td_ckpt_sims_free(sims, R);
    if (s != TD_OK) {
        td_ckpt_meta_free(&meta);
        char clean[320];
        jr_sanitize(e.msg, clean, sizeof clean, 280);
        srv_rpc_error_set(err, TD_RPC_SCENE, "checkpoint %s: %s", "refused", clean);
        return -1;
    }
    td_stage *stages = NULL;
    if (sc.n_stages > 0 && !(stages = malloc(sizeof *stages * (size_t)sc.n_stages))) {
        td_ens_free(ens);
        td_scene_free(&sc);
        td_ckpt_meta_free(&meta);
        srv_rpc_error_set(err, JR_INTERNAL_ERROR, "out of memory");
        return -1;
    }
    if (stages)
        memcpy(stages, sc.stages, sizeof *stages * (size_t)sc.n_stages);
    /* The checkpoint replaces the tissue only once it is fully loaded. */
    cJSON *r = cJSON_CreateObject();
    bool was_recording = srv->h5->rec != NULL;
    if (was_recording) {
        cJSON *rec = cJSON_AddObjectToObject(r, "recording_stopped");
        stop_recording(srv, rec);
    }
    int n_stages = sc.n_stages;
    srv_replace_tissue(srv, ens, &sc, "the tissue was restored from a checkpoint");
    /* the checkpoint's place in its schedule, not a fresh start of it */
    srv->stages = stages;
    srv->n_stages = n_stages;
    srv->cursor = meta.cursor;
    srv->schedule_loaded = n_stages > 0;
    td_ckpt_meta_free(&meta);
    const cJSON *file = cJSON_GetObjectItemCaseSensitive(params, "file");
    cJSON_AddStringToObject(r, "file", file->valuestring);
    srv_add_state(r, srv);
    td_view v;
    srv_view(srv, &v);
    cJSON_AddNumberToObject(r, "t1_count", (double)v.t1_count);
    cJSON_AddNumberToObject(r, "n_cells", v.n_cells);
    cJSON_AddNumberToObject(r, "stage", srv->cursor.stage);
    cJSON_AddNumberToObject(r, "n_stages", srv->n_stages);
    cJSON_AddStringToObject(r, "state", srv->running ? "running" : "paused");
    srv_stream_event(srv, "restored", NULL, cJSON_Duplicate(r, 1));
    srv_log(&srv->log, TD_LOG_INFO, "restored %s at step %" PRId64, path, v.step);
    *result = r;
    return 0;
}
