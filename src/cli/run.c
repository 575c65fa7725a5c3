/*
 * tissued run: the headless batch runner.
 *
 *   parse args -> load scene -> build sim (create + prepare) ->
 *   loop advancing the protocol -> per-sample callback (on_sample)
 *
 * One JSON object per sample on stdout, a summary line on stderr. The
 * engine measures observables only on sampled steps. The tissue is an
 * ensemble (src/ensemble): the scene's ensemble.replicas replicas of it,
 * one by default, which is exactly the single run. Exit codes:
 *   0 done, 1 internal/engine error, 2 bad scene or usage,
 *   3 numerical instability, 130 interrupted (SIGINT/SIGTERM).
 *
 * Hook for the HDF5 layer: options (--out, --restart) go in run_options,
 * the writer in run_ctx; on_sample (and a snapshot stop, see next_stop) is
 * where each record is written; a restart replaces build_sim's
 * create+prepare by loading the checkpoint (sim + protocol cursor).
 */
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "commands.h"
#include "jsonprint.h"
#include "run_h5.h"
#include "tissued/engine.h"
#include "tissued/ensemble.h"
#include "tissued/scene.h"

enum {
    RUN_OK = 0,
    RUN_ERROR = 1,
    RUN_BAD_SCENE = 2,
    RUN_UNSTABLE = 3,
    RUN_INTERRUPTED = 130
};

/* Cell-steps per protocol call at most (about 0.1 s of work), so an
   interrupt is noticed promptly whatever the tissue's size. */
#define MAX_CHUNK_CELL_STEPS 10000000

typedef struct {
    const char *scene_path; /* NULL: the built-in default scene; "-": stdin */
    bool check_only;        /* --check: validate, print the canonical scene, exit */
    bool quiet;             /* --quiet: no summary on stderr */
    run_h5_options h5;      /* --out, --restart, --checkpoint... (run_h5.c) */
    run_edits edits;        /* --set, --strain, --time, --steps (run_edit.c) */
    int progress;           /* --progress / --no-progress (1 / 0); -1: when stderr is a terminal */
    int threads;            /* --threads N (wins over the scene's "threads"); 0: the scene's */
    bool print_seeds;       /* --print-seeds: each replica's seed, then exit */
} run_options;

typedef struct {
    FILE *out;
    int64_t samples;
    int64_t last_sample_step; /* never sample the same step twice */
    bool write_failed;        /* stdout failed (disk full, closed pipe): stop the run */
    run_h5 *h5;               /* recording and checkpoints, NULL when none */
    bool per_replica;         /* observe.per_replica: a line per replica after each sample */
    td_ens_obs obs;           /* the last sample's observables */
} run_ctx;

/* Signal handlers only set a flag (lock-free, so safe there); the loop checks it between
   chunks, and the replicas' preparation checks it too. */
static atomic_int interrupted;

static void on_signal(int sig)
{
    (void)sig;
    atomic_store(&interrupted, 1);
}

static void usage(FILE *f)
{
    fprintf(f,
            "usage: tissued run [OPTIONS] [SCENE.json | -]\n"
            "\n"
            "Build the scene's tissue, prepare it, run its protocol to the end and print\n"
            "one JSON object per sample on stdout (step, time, strain, stage, shear_rate,\n"
            "v, p0, sxx, sxy, syy, sxx_aw, sxy_aw, syy_aw, energy, shape_index, area_sum,\n"
            "min_area, t1_count, replicas). With \"ensemble\": {\"replicas\": R} in the scene\n"
            "(R > 1) each observable is the mean over R replicas and <name>_se its standard\n"
            "error; with \"observe\": {\"per_replica\": true} each sample line is followed by\n"
            "one line per replica (its own single-run line plus \"replica\": r).\n"
            "No file: the built-in default scene (the paper's Table I at the DST point).\n"
            "'-': read the scene from stdin. Format: docs/SCENE.md.\n"
            "\n"
            "options:\n"
            "  --check     validate the scene, print it with every default filled, exit\n"
            "  --quiet, -q no summary line and no progress line on stderr\n"
            "  --set KEY.PATH=VALUE  change one key of the scene, checked as if the file said it:\n"
            "              --set tissue.p0=4.0 --set dynamics.v=0.08\n"
            "              --set protocol[0].for.strain=0.5 --set dynamics.integrator=heun\n"
            "              (VALUE is JSON, or a bare word taken as a string; repeatable)\n"
            "  --strain S | --time T | --steps N\n"
            "              the protocol's length: the last stage lasts S, T or N instead\n"
            "              (one stage, the default, is the whole run)\n"
            "  --progress / --no-progress\n"
            "              a progress line on stderr (steps, strain, rate, time left);\n"
            "              default: on when stderr is a terminal\n"
            "  --threads N threads stepping a large tissue, or the replicas of an ensemble\n"
            "              (default: the scene's \"threads\", else the machine's cores;\n"
            "              results do not depend on it)\n"
            "  --print-seeds  one line {\"replica\": r, \"seed\": s} per replica of the scene, and\n"
            "              exit: `--set tissue.seed=s` (one replica) reruns replica r alone\n"
            "  --params    list the parameters (name, range, doc) and exit\n"
            "  --params-json  the same table as JSON\n"
            "  --help      this text\n"
            "\n");
    run_h5_usage(f);
    fprintf(f,
            "\n"
            "exit status: 0 done, 1 internal error or failed write, 2 bad scene or usage,\n"
            "             3 numerical instability (message names step and cause),\n"
            "             130 interrupted\n");
}

static void print_params(FILE *f)
{
    int n;
    const td_param_info *tab = td_param_table(&n);
    fprintf(f, "%-20s %-9s %-15s %-10s %s\n", "name", "section", "range", "default", "meaning");
    for (int i = 0; i < n; i++) {
        const td_param_info *p = &tab[i];
        char range[80], value[32];
        if (p->type == TD_PTYPE_INTEGRATOR) {
            snprintf(range, sizeof range, "euler|heun");
            snprintf(value, sizeof value, "%s", p->def ? "heun" : "euler");
        } else {
            snprintf(range, sizeof range, "%s%.16g, %.16g%s", p->min_open ? "(" : "[", p->min, p->max,
                     p->max_open ? ")" : "]");
            snprintf(value, sizeof value, "%.6g", p->def);
        }
        fprintf(f, "%-20s %-9s %-15s %-10s %s\n", p->name, p->section, range, value, p->doc);
    }
}

/* The parameter table as JSON, for tools/gen_tables.py (schemas and docs made from it), one
 * row a line. Printed with the server's exact printer: cJSON's own prints 15 digits when they
 * read back within a relative epsilon, which turned the seed's maximum 2^53 into
 * 9.00719925474099e+15. */
static int print_params_json(FILE *f)
{
    int n;
    const td_param_info *tab = td_param_table(&n);
    fputs("[", f);
    for (int i = 0; i < n; i++) {
        cJSON *row = td_param_info_json(&tab[i]);
        char *text = row ? srv_json_print(row, true) : NULL;
        cJSON_Delete(row);
        if (!text) {
            fprintf(stderr, "tissued run: out of memory\n");
            return RUN_ERROR;
        }
        fprintf(f, "%s\n%s", i ? "," : "", text);
        free(text);
    }
    fputs("\n]\n", f);
    return RUN_OK;
}

/* Returns -1 to go on, else an exit status. */
static int parse_args(int argc, char **argv, run_options *o)
{
    memset(o, 0, sizeof *o);
    run_h5_options_init(&o->h5);
    o->h5.edits = &o->edits;
    o->progress = -1;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        int h5 = run_h5_parse_arg(&o->h5, argc, argv, &i);
        if (h5 == 0)
            h5 = run_edit_parse_arg(&o->edits, argc, argv, &i);
        if (h5 < 0)
            return RUN_BAD_SCENE;
        if (h5 > 0)
            continue;
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            usage(stdout);
            return RUN_OK;
        } else if (strcmp(a, "--params") == 0) {
            print_params(stdout);
            return RUN_OK;
        } else if (strcmp(a, "--params-json") == 0) {
            return print_params_json(stdout);
        } else if (strcmp(a, "--check") == 0) {
            o->check_only = true;
        } else if (strcmp(a, "--quiet") == 0 || strcmp(a, "-q") == 0) {
            o->quiet = true;
        } else if (strcmp(a, "--progress") == 0) {
            o->progress = 1;
        } else if (strcmp(a, "--no-progress") == 0) {
            o->progress = 0;
        } else if (strcmp(a, "--print-seeds") == 0) {
            o->print_seeds = true;
        } else if (strcmp(a, "--threads") == 0) {
            td_error e;
            if (i + 1 >= argc) {
                fprintf(stderr, "tissued run: --threads needs a value (see --help)\n");
                return RUN_BAD_SCENE;
            }
            if (td_threads_parse(argv[++i], "--threads", &o->threads, &e) != TD_OK) {
                fprintf(stderr, "tissued run: %s\n", e.msg);
                return RUN_BAD_SCENE;
            }
        } else if (a[0] == '-' && a[1] != '\0') {
            fprintf(stderr, "tissued run: unknown option '%s' (see --help)\n", a);
            return RUN_BAD_SCENE;
        } else if (o->scene_path) {
            fprintf(stderr, "tissued run: one scene at a time (got '%s' and '%s')\n",
                    o->scene_path, a);
            return RUN_BAD_SCENE;
        } else {
            o->scene_path = a;
        }
    }
    return -1;
}

static double now_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Print one JSON object as a line; false when out of memory. */
static bool print_line(run_ctx *ctx, cJSON *o)
{
    char *line = o ? cJSON_PrintUnformatted(o) : NULL;
    cJSON_Delete(o);
    if (!line)
        return false;
    fputs(line, ctx->out);
    fputc('\n', ctx->out);
    cJSON_free(line);
    if (ferror(ctx->out))
        ctx->write_failed = true;
    return true;
}

/* One sample: measure (non-finite observables are an instability), print the ensemble's
   line and, with per_replica, each replica's. Returns TD_OK or the failure. */
static td_status on_sample(run_ctx *ctx, td_ens *e, const td_schedule_cursor *cur,
                           td_error *err)
{
    td_view v;
    td_sim_view(td_ens_sim(e, 0), &v);
    if (v.step == ctx->last_sample_step)
        return TD_OK;
    td_status st = td_ens_measure(e, &ctx->obs, err);
    if (st != TD_OK)
        return st;
    bool ok = print_line(ctx, td_ens_sample_json(e, &ctx->obs, cur, false));
    for (int r = 0; ok && ctx->per_replica && r < td_ens_replicas(e); r++)
        ok = print_line(ctx, td_ens_replica_sample_json(e, &ctx->obs, cur, r));
    if (!ok)
        return td_fail(err, TD_ERR_NOMEM, "out of memory formatting a sample");
    if (ctx->h5) {
        st = run_h5_sample(ctx->h5, e, &ctx->obs, cur, err);
        if (st != TD_OK)
            return st;
    }
    ctx->samples++;
    ctx->last_sample_step = v.step;
    return TD_OK;
}

static int64_t steps_to_multiple(int64_t step, int64_t every)
{
    return every - step % every;
}

/* Steps to the next point where the loop must stop (a sample; later a snapshot). cells:
   of all replicas. */
static int64_t next_stop(const td_scene *sc, int64_t step, int64_t cells)
{
    int64_t n = MAX_CHUNK_CELL_STEPS / (cells > 0 ? cells : 1);
    if (n < 1)
        n = 1;
    if (sc->observe.every > 0) {
        int64_t k = steps_to_multiple(step, sc->observe.every);
        if (k < n)
            n = k;
    }
    return n;
}

/* ---- the progress line (stderr, a terminal) ---- */

typedef struct {
    bool on;
    int64_t first_step;
    double total_steps; /* estimated steps from the start of the run to the protocol's end */
    double t0, last;
    int width;          /* characters of the last line drawn, to blank it */
} progress;

/* Steps a stage lasts with the parameters in force at its start (an estimate for later
   stages: a stage that changes dt midway is counted at its entry dt). */
static double stage_steps(const td_stage *st, const td_params *p)
{
    switch (st->kind) {
    case TD_FOR_STEPS: return st->amount;
    case TD_FOR_TIME: return ceil(st->amount / p->dt);
    default: return fabs(p->shear_rate) * p->dt > 0 ? ceil(st->amount / (fabs(p->shear_rate) * p->dt))
                                                     : 0;
    }
}

static void progress_begin(progress *pg, bool on, const td_scene *sc, td_sim *sim,
                           const td_schedule_cursor *cur)
{
    memset(pg, 0, sizeof *pg);
    pg->on = on;
    if (!on)
        return;
    td_view v;
    td_sim_view(sim, &v);
    pg->first_step = v.step;
    int64_t left = td_schedule_steps_left(sim, sc->stages, sc->n_stages, cur);
    double total = left > 0 ? (double)left : 0;
    td_params p;
    td_sim_get_params(sim, &p);
    for (int k = cur->stage + 1; k < sc->n_stages; k++) {
        td_stage_apply_set(&sc->stages[k], &p);
        total += stage_steps(&sc->stages[k], &p);
    }
    pg->total_steps = total;
    pg->t0 = now_seconds();
    pg->last = pg->t0 - 1.0; /* the first update draws at once */
}

static void progress_update(progress *pg, td_sim *sim, const td_schedule_cursor *cur, int n_stages,
                            bool force)
{
    if (!pg->on)
        return;
    double now = now_seconds();
    if (!force && now - pg->last < 0.25)
        return;
    pg->last = now;
    td_view v;
    td_sim_view(sim, &v);
    double done = (double)(v.step - pg->first_step), el = now - pg->t0;
    double rate = el > 0 ? done / el : 0;
    double frac = pg->total_steps > 0 ? done / pg->total_steps : 1;
    if (frac > 1)
        frac = 1;
    char left[32] = "";
    if (rate > 0 && frac < 1) {
        double s = (pg->total_steps - done) / rate;
        if (s < 10)
            snprintf(left, sizeof left, "~%.1f s left", s);
        else if (s < 120)
            snprintf(left, sizeof left, "~%.0f s left", s);
        else if (s < 7200)
            snprintf(left, sizeof left, "~%.0f min left", s / 60);
        else
            snprintf(left, sizeof left, "~%.1f h left", s / 3600);
    }
    char line[200];
    int n = snprintf(line, sizeof line,
                     "tissued run: %3.0f%%  step %lld of ~%.0f  strain %.4g  stage %d/%d  %.0f steps/s  %s",
                     100 * frac, (long long)v.step, (double)pg->first_step + pg->total_steps, v.gamma,
                     cur->stage < n_stages ? cur->stage + 1 : n_stages, n_stages, rate, left);
    if (n < 0)
        return;
    if (n >= (int)sizeof line)
        n = (int)sizeof line - 1;
    fprintf(stderr, "\r%s%*s", line, pg->width > n ? pg->width - n : 0, "");
    fflush(stderr);
    pg->width = n;
}

/* Blank the progress line so the summary (or an error) starts on a clean line. */
static void progress_end(progress *pg)
{
    if (pg->on && pg->width > 0) {
        fprintf(stderr, "\r%*s\r", pg->width, "");
        fflush(stderr);
    }
}

static int exit_for(td_status st)
{
    switch (st) {
    case TD_OK: return RUN_OK;
    case TD_ERR_UNSTABLE: return RUN_UNSTABLE;
    case TD_ERR_INVALID: return RUN_BAD_SCENE;
    default: return RUN_ERROR;
    }
}

static int exit_for_build(td_status st)
{
    return st == TD_ERR_INVALID    ? RUN_BAD_SCENE
           : st == TD_ERR_UNSTABLE ? RUN_UNSTABLE
           : st == TD_ERR_CANCELLED ? RUN_INTERRUPTED
                                   : RUN_ERROR;
}

/* The scene's ensemble, built and prepared (or restored from --restart: *restarted, *cur
   set). Exit status in *rc when NULL. */
static td_ens *build_ensemble(const run_options *opt, const td_scene *sc, int64_t *t1_prep,
                              td_schedule_cursor *cur, bool *restarted, int *rc)
{
    td_error err = {0};
    int threads = td_scene_threads(sc);
    *restarted = false;
    td_ens *e = NULL;
    if (opt->h5.restart_path) {
        e = run_h5_restore(&opt->h5, sc, threads, cur, &err);
        *restarted = e != NULL;
    } else if (sc->replicas == 1) {
        td_sim *sim = td_scene_build(sc, t1_prep, &err);
        if (sim && !(e = td_ens_from_sims(&sim, 1, threads, &err)))
            td_sim_free(sim);
    } else {
        e = td_ens_create(sc, sc->replicas, threads, &interrupted, &err);
        if (e)
            for (int r = 0; r < sc->replicas; r++)
                *t1_prep += td_ens_prepare_t1(e, r);
    }
    if (!e) {
        if (err.code == TD_ERR_CANCELLED)
            fprintf(stderr, "tissued run: interrupted while preparing the replicas\n");
        else
            fprintf(stderr, "tissued run: cannot build the tissue: %s\n", err.msg);
        *rc = exit_for_build(err.code);
    }
    return e;
}

static int run_scene(const run_options *opt, const td_scene *sc)
{
    td_error err = {0};
    run_ctx ctx = {.out = stdout, .samples = 0, .last_sample_step = -1,
                   .per_replica = sc->observe.per_replica};
    double t_start = now_seconds();
    int64_t t1_prep = 0;
    td_schedule_cursor cur;
    bool restarted = false;
    int status = RUN_ERROR;
    td_ens *e = build_ensemble(opt, sc, &t1_prep, &cur, &restarted, &status);
    if (!e)
        return status;
    int R = td_ens_replicas(e);
    td_sim *sim0 = td_ens_sim(e, 0); /* the clock; with one replica, the tissue */
    double t_run = now_seconds();
    bool write_failed = false;

    td_status st = restarted ? TD_OK : td_ens_schedule_begin(e, sc->stages, sc->n_stages, &cur, &err);
    if (st == TD_OK)
        st = run_h5_open(&opt->h5, sc, e, &ctx.h5, &err);
    td_view v;
    td_sim_view(sim0, &v);
    int64_t first_step = v.step;
    if (st == TD_OK && sc->observe.every > 0)
        st = on_sample(&ctx, e, &cur, &err);
    progress pg;
    progress_begin(&pg, st == TD_OK && !opt->quiet &&
                            (opt->progress == 1 || (opt->progress == -1 && isatty(STDERR_FILENO))),
                   sc, sim0, &cur);

    while (st == TD_OK && !td_schedule_done(sc->n_stages, &cur) && !atomic_load(&interrupted) &&
           !ctx.write_failed) {
        td_sim_view(sim0, &v);
        int64_t done = 0;
        bool changed = false;
        st = td_ens_schedule_advance(
            e, sc->stages, sc->n_stages, &cur,
            run_h5_next_stop(ctx.h5, v.step, next_stop(sc, v.step, (int64_t)v.n_cells * R)), &done,
            &changed, &err);
        sim0 = td_ens_sim(e, 0); /* a failed step may have replaced the replicas' sims */
        if (st != TD_OK)
            break;
        td_sim_view(sim0, &v);
        bool finished = td_schedule_done(sc->n_stages, &cur);
        bool due = (sc->observe.every > 0 && (v.step % sc->observe.every == 0 || finished)) ||
                   (changed && sc->observe.stage_ends);
        if (due)
            st = on_sample(&ctx, e, &cur, &err);
        if (st == TD_OK) {
            st = run_h5_after_advance(ctx.h5, e, &cur, changed, finished, &err);
            write_failed = st != TD_OK;
        }
        progress_update(&pg, sim0, &cur, sc->n_stages, false);
    }
    progress_end(&pg);
    fflush(ctx.out);
    {
        td_error cerr = {0};
        td_status cs = run_h5_close(ctx.h5, e, &cur, st != TD_OK, &cerr);
        if (st == TD_OK && cs != TD_OK) {
            st = cs;
            err = cerr;
            write_failed = true;
        }
    }

    td_sim_view(sim0, &v);
    double t_end = now_seconds();
    int64_t steps = v.step - first_step;
    double secs = t_end - t_run;
    /* a recording or checkpoint that cannot be written mid-run is a failed
       write (exit 1), not a bad scene, whatever status the HDF5 layer used */
    status = write_failed ? RUN_ERROR : exit_for(st);
    if (st != TD_OK) {
        fprintf(stderr, "tissued run: %s: %s\n",
                st == TD_ERR_UNSTABLE ? "numerical instability"
                : write_failed        ? "write failed"
                                      : td_status_name(st),
                err.msg);
    } else if (atomic_load(&interrupted)) {
        status = RUN_INTERRUPTED;
        fprintf(stderr, "tissued run: interrupted at step %lld\n", (long long)v.step);
    }
    if (ctx.write_failed || ferror(ctx.out)) {
        /* Samples lost (disk full, closed pipe...): the run is not a success. */
        fprintf(stderr, "tissued run: error writing samples to stdout\n");
        if (status == RUN_OK)
            status = RUN_ERROR;
    }
    if (!opt->quiet && R == 1)
        fprintf(stderr,
                "tissued run: %s: %d cells, %lld steps in %.3f s (%.0f steps/s), strain %.6g, "
                "%lld T1s (%lld during preparation), %lld samples, preparation %.3f s\n",
                status == RUN_OK ? "done" : "stopped", v.n_cells, (long long)steps, secs,
                secs > 0 ? (double)steps / secs : 0.0, v.gamma, (long long)v.t1_count,
                (long long)t1_prep, (long long)ctx.samples, t_run - t_start);
    else if (!opt->quiet) {
        int64_t t1 = 0;
        for (int r = 0; r < R; r++) {
            td_view vr;
            td_sim_view(td_ens_sim(e, r), &vr);
            t1 += vr.t1_count;
        }
        fprintf(stderr,
                "tissued run: %s: %d replicas of %d cells on %d thread%s, %lld steps in %.3f s "
                "(%.0f replica-steps/s), strain %.6g, %lld T1s in all (%lld during preparation), "
                "%lld samples, preparation %.3f s\n",
                status == RUN_OK ? "done" : "stopped", R, v.n_cells, td_ens_threads(e),
                td_ens_threads(e) == 1 ? "" : "s", (long long)steps, secs, secs > 0 ? (double)steps * R / secs : 0.0, v.gamma,
                (long long)t1, (long long)t1_prep, (long long)ctx.samples, t_run - t_start);
    }
    td_ens_obs_free(&ctx.obs);
    td_ens_free(e);
    return status;
}

/* --print-seeds: the replicas' seeds (td_ens_replica_seed), one JSON line each. */
static void print_seeds(const td_scene *sc)
{
    for (int r = 0; r < sc->replicas; r++)
        printf("{\"replica\":%d,\"seed\":%llu}\n", r,
               (unsigned long long)td_ens_replica_seed(sc->lattice.seed, r));
}

int tissued_run_main(int argc, char **argv)
{
    run_options opt;
    int rc = parse_args(argc, argv, &opt);
    if (rc >= 0)
        return rc;

    td_scene sc;
    td_error err = {0};
    td_status st = run_h5_load_scene(&opt.h5, opt.scene_path, &sc, &err);
    if (st != TD_OK) {
        const char *where = opt.h5.restart_path ? opt.h5.restart_path
                            : !opt.scene_path                  ? "default scene"
                            : strcmp(opt.scene_path, "-") == 0 ? "stdin"
                                                               : opt.scene_path;
        /* messages about the file itself already start with its name */
        if (strncmp(err.msg, where, strlen(where)) == 0)
            fprintf(stderr, "tissued run: %s\n", err.msg);
        else
            fprintf(stderr, "tissued run: %s: %s\n", where, err.msg);
        run_h5_options_free(&opt.h5);
        return st == TD_ERR_INVALID ? RUN_BAD_SCENE : RUN_ERROR;
    }
    if (opt.threads > 0)
        sc.threads = opt.threads; /* the flag wins over the scene's "threads" */
    if (opt.print_seeds) {
        print_seeds(&sc);
        td_scene_free(&sc);
        run_h5_options_free(&opt.h5);
        return RUN_OK;
    }
    if (opt.check_only) {
        printf("%s\n", sc.json);
        td_scene_free(&sc);
        run_h5_options_free(&opt.h5);
        return RUN_OK;
    }

    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);

    static char outbuf[1 << 16];
    setvbuf(stdout, outbuf, _IOFBF, sizeof outbuf);
    rc = run_scene(&opt, &sc);
    td_scene_free(&sc);
    run_h5_options_free(&opt.h5);
    return rc;
}
