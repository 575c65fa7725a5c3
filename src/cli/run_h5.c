/*
 * tissued run, HDF5 side: --out, --restart, periodic checkpoints (see run_h5.h).
 */
#include "run_h5.h"

#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cjson/cJSON.h>

#include "tissued/h5.h"

struct run_h5 {
    td_rec *rec;
    const char *scene_json;
    int snapshot_every;
    int64_t last_snapshot_step;
    const char *ckpt_file; /* NULL: no checkpoints */
    int64_t ckpt_every;
    double ckpt_seconds;
    double last_ckpt_wall;
    int64_t last_ckpt_step;
    int64_t start_step;
};

static double wall_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void run_h5_options_init(run_h5_options *o)
{
    memset(o, 0, sizeof *o);
    o->ckpt_every_arg = -1;
    o->ckpt_minutes_arg = -1;
}

void run_h5_options_free(run_h5_options *o)
{
    free(o->ckpt_file);
    free(o->scene_json);
    o->ckpt_file = o->scene_json = NULL;
}

void run_h5_usage(FILE *f)
{
    fprintf(f,
            "recording and checkpoints (docs/HDF5_LAYOUT.md):\n"
            "  --out F.h5                record samples and snapshots to F.h5 (SWMR: readable\n"
            "                            while the run goes on); refuses an existing file\n"
            "  --overwrite               replace an existing --out file\n"
            "  --restart CKPT.h5         continue bit-for-bit from a checkpoint (its scene is\n"
            "                            stored in it: give no SCENE)\n"
            "  --checkpoint FILE         checkpoint file ('{step}' is replaced by the step);\n"
            "                            written at the end and on interrupt, and periodically\n"
            "  --checkpoint-every STEPS  periodic checkpoints every STEPS steps\n"
            "  --checkpoint-minutes M    periodic checkpoints every M minutes of wall time\n"
            "  scene key \"checkpoint\": {\"file\": F, \"every\": STEPS, \"minutes\": M} does the same\n");
}

static int need_value(int argc, char **argv, int i)
{
    if (i + 1 >= argc) {
        fprintf(stderr, "tissued run: %s needs a value\n", argv[i]);
        return -1;
    }
    return 0;
}

int run_h5_parse_arg(run_h5_options *o, int argc, char **argv, int *i)
{
    const char *a = argv[*i];
    if (strcmp(a, "--overwrite") == 0) {
        o->overwrite = true;
        return 1;
    }
    bool out = strcmp(a, "--out") == 0, rs = strcmp(a, "--restart") == 0,
         ck = strcmp(a, "--checkpoint") == 0, every = strcmp(a, "--checkpoint-every") == 0,
         mins = strcmp(a, "--checkpoint-minutes") == 0;
    if (!out && !rs && !ck && !every && !mins)
        return 0;
    if (need_value(argc, argv, *i) < 0)
        return -1;
    const char *v = argv[++*i];
    if (out)
        o->out_path = v;
    else if (rs)
        o->restart_path = v;
    else if (ck)
        o->ckpt_arg = v;
    else {
        char *end = NULL;
        errno = 0;
        double d = strtod(v, &end);
        if (errno || !end || *end || !isfinite(d) || d < 0 || (every && d != floor(d)) ||
            d > 1e15) {
            fprintf(stderr, "tissued run: %s: expected a %s >= 0, got '%s'\n", a,
                    every ? "whole number of steps" : "number of minutes", v);
            return -1;
        }
        if (every)
            o->ckpt_every_arg = (int64_t)d;
        else
            o->ckpt_minutes_arg = d;
    }
    return 1;
}

/* Take the "checkpoint" section out of a scene object and into o. */
static td_status take_checkpoint_section(run_h5_options *o, cJSON *root, td_error *err)
{
    cJSON *c = cJSON_DetachItemFromObjectCaseSensitive(root, "checkpoint");
    if (!c)
        return TD_OK;
    td_status s = TD_OK;
    if (!cJSON_IsObject(c)) {
        s = td_fail(err, TD_ERR_INVALID, "checkpoint: must be an object {file, every, minutes}");
        goto done;
    }
    for (cJSON *it = c->child; it; it = it->next) {
        const char *k = it->string;
        if (strcmp(k, "file") == 0) {
            if (!cJSON_IsString(it) || !it->valuestring[0]) {
                s = td_fail(err, TD_ERR_INVALID, "checkpoint.file: must be a non-empty string");
                goto done;
            }
            free(o->ckpt_file);
            o->ckpt_file = strdup(it->valuestring);
        } else if (strcmp(k, "every") == 0 || strcmp(k, "minutes") == 0) {
            bool every = k[0] == 'e';
            double d = cJSON_IsNumber(it) ? it->valuedouble : -1;
            if (!cJSON_IsNumber(it) || !isfinite(d) || d < 0 || (every && d != floor(d)) ||
                d > 1e15) {
                s = td_fail(err, TD_ERR_INVALID, "checkpoint.%.60s: must be a number >= 0", k);
                goto done;
            }
            if (every)
                o->ckpt_every = (int64_t)d;
            else
                o->ckpt_minutes = d;
        } else {
            s = td_fail(err, TD_ERR_INVALID, "checkpoint.%.60s: unknown key (known: file, every, minutes)", k);
            goto done;
        }
    }
done:
    cJSON_Delete(c);
    return s;
}

/* The canonical scene JSON with the checkpoint section added back (what files store). */
static char *scene_json_with_checkpoint(const run_h5_options *o, const char *canonical)
{
    if (!o->ckpt_file && o->ckpt_every == 0 && o->ckpt_minutes == 0)
        return strdup(canonical);
    cJSON *root = cJSON_Parse(canonical);
    if (!root)
        return NULL;
    cJSON *c = cJSON_AddObjectToObject(root, "checkpoint");
    if (o->ckpt_file)
        cJSON_AddStringToObject(c, "file", o->ckpt_file);
    cJSON_AddNumberToObject(c, "every", (double)o->ckpt_every);
    cJSON_AddNumberToObject(c, "minutes", o->ckpt_minutes);
    char *out = td_json_print_exact(root); /* the canonical scene's numbers stay exact */
    cJSON_Delete(root);
    return out;
}

/* Parse a scene text, taking out the checkpoint section first. */
static td_status parse_scene_text(run_h5_options *o, const char *text, td_scene *sc,
                                  td_error *err)
{
    cJSON *root = cJSON_Parse(text);
    if (!root || !cJSON_IsObject(root)) {
        cJSON_Delete(root);
        return td_scene_parse(text, sc, err); /* the scene layer words the syntax error */
    }
    td_status s = take_checkpoint_section(o, root, err);
    if (s == TD_OK && o->edits)
        s = run_edit_apply(o->edits, root, err); /* before the parser: its checks apply */
    if (s == TD_OK)
        s = td_scene_from_cjson(root, sc, err);
    cJSON_Delete(root);
    return s;
}

td_status run_h5_load_scene(run_h5_options *o, const char *scene_path, td_scene *sc,
                            td_error *err)
{
    memset(sc, 0, sizeof *sc);
    td_status s;
    bool edited = o->edits && run_edit_any(o->edits);
    if (o->restart_path && edited)
        return td_fail(err, TD_ERR_INVALID,
                       "--restart continues the checkpoint's own scene: --set, --strain, --time and "
                       "--steps cannot change it");
    if (o->restart_path) {
        if (scene_path)
            return td_fail(err, TD_ERR_INVALID,
                           "--restart takes the scene stored in the checkpoint; do not also give "
                           "a scene (got '%.200s')", scene_path);
        td_state *st = NULL;
        td_ckpt_meta meta;
        s = td_ckpt_read_ens(o->restart_path, &st, &meta, err);
        if (s != TD_OK)
            return s;
        td_ckpt_states_free(st, meta.replicas); /* read again, as sims, by run_h5_restore */
        if (!meta.scene_json || !meta.scene_json[0])
            s = td_scene_default(sc, err);
        else
            s = parse_scene_text(o, meta.scene_json, sc, err);
        td_ckpt_meta_free(&meta);
        if (s != TD_OK) {
            char m[sizeof err->msg];
            snprintf(m, sizeof m, "%s", err->msg);
            return td_fail(err, s, "the scene stored in the checkpoint: %s", m);
        }
    } else if (scene_path) {
        char *text = NULL;
        s = td_scene_read_text(scene_path, &text, err);
        if (s != TD_OK)
            return s;
        s = parse_scene_text(o, text, sc, err);
        free(text);
        if (s != TD_OK)
            return s;
    } else {
        /* the default scene is "{}": edits apply to it like to a file */
        s = edited ? parse_scene_text(o, "{}", sc, err) : td_scene_default(sc, err);
        if (s != TD_OK)
            return s;
    }
    /* command-line flags override the scene's checkpoint section */
    if (o->ckpt_arg) {
        free(o->ckpt_file);
        o->ckpt_file = strdup(o->ckpt_arg);
    }
    if (o->ckpt_every_arg >= 0)
        o->ckpt_every = o->ckpt_every_arg;
    if (o->ckpt_minutes_arg >= 0)
        o->ckpt_minutes = o->ckpt_minutes_arg;
    if ((o->ckpt_every > 0 || o->ckpt_minutes > 0) && !o->ckpt_file) {
        td_scene_free(sc);
        return td_fail(err, TD_ERR_INVALID,
                       "periodic checkpoints need a file (--checkpoint FILE or checkpoint.file)");
    }
    free(o->scene_json);
    o->scene_json = scene_json_with_checkpoint(o, sc->json);
    if (!o->scene_json) {
        td_scene_free(sc);
        return td_fail(err, TD_ERR_NOMEM, "out of memory");
    }
    return TD_OK;
}

td_ens *run_h5_restore(const run_h5_options *o, const td_scene *sc, int threads,
                       td_schedule_cursor *cur, td_error *err)
{
    td_ckpt_meta meta;
    td_sim **sims = td_ckpt_load_sims(o->restart_path, &meta, err);
    if (!sims)
        return NULL;
    int R = meta.replicas;
    *cur = meta.cursor;
    td_ckpt_meta_free(&meta);
    td_ens *e = NULL;
    if (cur->stage > sc->n_stages)
        td_fail(err, TD_ERR_STATE, "checkpoint '%.200s': protocol stage beyond the scene's protocol",
                o->restart_path);
    else if (R != sc->replicas)
        td_fail(err, TD_ERR_STATE,
                "checkpoint '%.200s' holds %d replica%s but its scene's ensemble.replicas is %d",
                o->restart_path, R, R == 1 ? "" : "s", sc->replicas);
    else
        e = td_ens_from_sims(sims, R, threads, err);
    if (!e) {
        td_ckpt_sims_free(sims, R);
        return NULL;
    }
    free(sims); /* the ensemble owns the sims */
    return e;
}

/* The checkpoint file name for a step ("{step}" replaced). */
static void ckpt_name(const char *tmpl, int64_t step, char *out, size_t n)
{
    const char *p = strstr(tmpl, "{step}");
    if (!p) {
        snprintf(out, n, "%s", tmpl);
        return;
    }
    snprintf(out, n, "%.*s%" PRId64 "%s", (int)(p - tmpl), tmpl, step, p + 6);
}

static int64_t ens_step(const td_ens *e)
{
    td_view v;
    td_sim_view(td_ens_sims(e)[0], &v);
    return v.step;
}

static td_status write_checkpoint(run_h5 *h, td_ens *e, const td_schedule_cursor *cur,
                                  td_error *err)
{
    int64_t step = ens_step(e);
    char name[4096];
    ckpt_name(h->ckpt_file, step, name, sizeof name);
    td_status s = td_ckpt_write_ens(name, td_ens_sims(e), td_ens_replicas(e), h->scene_json, cur,
                                    err);
    if (s == TD_OK) {
        h->last_ckpt_step = step;
        h->last_ckpt_wall = wall_now();
    }
    return s;
}

static td_status snapshot(run_h5 *h, td_ens *e, td_error *err)
{
    int64_t step = ens_step(e);
    if (!h->rec || h->snapshot_every <= 0 || step == h->last_snapshot_step)
        return TD_OK;
    h->last_snapshot_step = step;
    return td_rec_snapshot_ens(h->rec, td_ens_sims(e), td_ens_replicas(e), err);
}

td_status run_h5_open(const run_h5_options *o, const td_scene *sc, td_ens *e, run_h5 **out,
                      td_error *err)
{
    *out = NULL;
    if (!o->out_path && !o->ckpt_file)
        return TD_OK;
    run_h5 *h = calloc(1, sizeof *h);
    if (!h)
        return td_fail(err, TD_ERR_NOMEM, "out of memory");
    int64_t step = ens_step(e);
    h->scene_json = o->scene_json;
    h->snapshot_every = sc->observe.snapshot_every;
    h->last_snapshot_step = -1;
    h->ckpt_file = o->ckpt_file;
    h->ckpt_every = o->ckpt_every;
    h->ckpt_seconds = 60.0 * o->ckpt_minutes;
    h->last_ckpt_wall = wall_now();
    h->last_ckpt_step = step; /* the starting state is not worth a checkpoint */
    h->start_step = step;
    if (o->out_path) {
        td_rec_options ro;
        td_rec_options_default(&ro);
        ro.scene_json = o->scene_json;
        ro.overwrite = o->overwrite;
        h->rec = td_rec_create_ens(o->out_path, td_ens_sims(e), td_ens_replicas(e), &ro, err);
        if (!h->rec) {
            free(h);
            return err->code;
        }
        td_status s = snapshot(h, e, err); /* the recording's first frame */
        if (s != TD_OK) {
            td_rec_close(h->rec, NULL);
            free(h);
            return s;
        }
    }
    *out = h;
    return TD_OK;
}

td_status run_h5_sample(run_h5 *h, td_ens *e, const td_ens_obs *obs,
                        const td_schedule_cursor *cur, td_error *err)
{
    if (!h || !h->rec)
        return TD_OK;
    return td_rec_sample_ens(h->rec, td_ens_sims(e), td_ens_replicas(e),
                             obs ? obs->replica : NULL, cur ? cur->stage : -1, err);
}

td_status run_h5_after_advance(run_h5 *h, td_ens *e, const td_schedule_cursor *cur,
                               bool stage_changed, bool finished, td_error *err)
{
    if (!h)
        return TD_OK;
    int64_t step = ens_step(e);
    td_status s = TD_OK;
    if (h->rec && stage_changed) {
        char src[48];
        snprintf(src, sizeof src, finished ? "protocol finished" : "stage %d", cur->stage);
        s = td_rec_log_params_ens(h->rec, td_ens_sims(e), td_ens_replicas(e), src, err);
    }
    if (s == TD_OK && h->snapshot_every > 0 && (step % h->snapshot_every == 0 || finished))
        s = snapshot(h, e, err);
    if (s == TD_OK && h->ckpt_file && step != h->last_ckpt_step && !finished &&
        ((h->ckpt_every > 0 && step % h->ckpt_every == 0) ||
         (h->ckpt_seconds > 0 && wall_now() - h->last_ckpt_wall >= h->ckpt_seconds)))
        s = write_checkpoint(h, e, cur, err);
    return s;
}

int64_t run_h5_next_stop(const run_h5 *h, int64_t step, int64_t n)
{
    if (!h)
        return n;
    if (h->rec && h->snapshot_every > 0) {
        int64_t k = h->snapshot_every - step % h->snapshot_every;
        if (k < n)
            n = k;
    }
    if (h->ckpt_file && h->ckpt_every > 0) {
        int64_t k = h->ckpt_every - step % h->ckpt_every;
        if (k < n)
            n = k;
    }
    return n;
}

td_status run_h5_close(run_h5 *h, td_ens *e, const td_schedule_cursor *cur, bool failed,
                       td_error *err)
{
    if (!h)
        return TD_OK;
    td_status s = TD_OK;
    int64_t step = ens_step(e);
    /* The final state is worth keeping (also after an interrupt); after an engine failure
       the ensemble is at its last good state, but the run is suspect: keep the last periodic
       one. */
    if (!failed && h->ckpt_file && (step != h->last_ckpt_step || step == h->start_step))
        s = write_checkpoint(h, e, cur, err);
    td_error e2;
    td_status s2 = td_rec_close(h->rec, &e2);
    if (s == TD_OK && s2 != TD_OK) {
        *err = e2;
        s = s2;
    }
    free(h);
    return s;
}
