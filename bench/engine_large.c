/*
 * Cost per cell of a large tissue, without preparing one for every timing
 * run (not a test). A prepared tissue is written once to a file; timing runs
 * load it (td_sim_from_state) and time windows of steps, so that two
 * engines, or one engine with and without some setting, can alternate in
 * runs of seconds at N = 1e6 (preparing one takes a minute).
 *
 *   engine_large prep N STRAIN RATE FILE [THREADS]
 *       a tissue of about N cells, prepared as bench/engine_compare's driver
 *       does (default physics, short preparation), then sheared at RATE to
 *       STRAIN (0: not at all; a high rate scrambles the neighbourhoods by
 *       T1s quickly), written to FILE; prints the cell count and T1s per cell
 *   engine_large time FILE WINDOWS WINDOW_S [THREADS [REPEAT]]
 *       loads FILE and prints, per window, ns per cell-step (wall), fastest
 *       first: "cells best median" (full default physics, shear 7.36e-5,
 *       stress every 100 steps); REPEAT > 1 times it REPEAT times in one
 *       process, printing one line each; with THREADS > 1 also the pool runs
 *       (fork-joins) per step and the time of an empty run on the same pool
 *   engine_large resave FILE STRAIN RATE OUT [THREADS]
 *       loads FILE, shears it at RATE to STRAIN and writes it to OUT (prints the
 *       T1s per cell of the shear)
 *   engine_large shear FILE STRAIN RATE WINDOWS WINDOW_S [THREADS]
 *       loads FILE, and times windows (as `time`) before and after shearing
 *       it at RATE to STRAIN in the same sim (its edges keep the numbering
 *       the T1s left, which a reload would redo)
 *
 * The file is this program's own (raw td_state fields, native byte order).
 */
#include "tissued/engine.h"
#include "tissued/pool.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void die(const char *what, const td_error *err)
{
    fprintf(stderr, "engine_large: %s: %s\n", what, err ? err->msg : "failed");
    exit(1);
}

/* A pool of the caller's for threads > 1 (so that its runs can be counted), else none. */
static td_pool *threads_or_die(td_sim *s, int threads)
{
    if (threads <= 1)
        return NULL;
    char msg[200];
    td_pool *p = td_pool_create(threads, msg, (int)sizeof msg);
    if (!p) {
        fprintf(stderr, "engine_large: %s\n", msg);
        exit(1);
    }
    td_sim_attach_pool(s, p);
    return p;
}

static void shear(td_sim *s, double strain, double rate)
{
    td_params p;
    td_sim_get_params(s, &p);
    td_params keep = p;
    p.shear_rate = rate;
    td_error err;
    if (td_sim_set_params(s, &p, &err))
        die("params", &err);
    long n = lround(strain / (rate * p.dt));
    if (n > 0 && td_sim_step(s, n, &err))
        die("shear", &err);
    if (td_sim_set_params(s, &keep, &err))
        die("params", &err);
}

#define WRITE(f, p, n) (fwrite((p), sizeof *(p), (size_t)(n), f) == (size_t)(n))
#define READ(f, p, n) (fread((p), sizeof *(p), (size_t)(n), f) == (size_t)(n))

static void save(const td_sim *s, const char *path)
{
    td_state st;
    td_error err;
    if (td_sim_export_state(s, &st, &err))
        die("export", &err);
    FILE *f = fopen(path, "wb");
    int ok = f && WRITE(f, &st, 1) && WRITE(f, st.x, st.n_vertices) && WRITE(f, st.y, st.n_vertices) &&
             WRITE(f, st.theta, st.n_cells) && WRITE(f, st.A0, st.n_cells) &&
             WRITE(f, st.cell_type, st.n_cells) && WRITE(f, st.cell_offsets, st.n_cells + 1) &&
             WRITE(f, st.cell_indices, st.n_cell_entries);
    if (!f || fclose(f) || !ok)
        die("write", NULL);
    td_state_free(&st);
}

static td_sim *load(const char *path)
{
    td_state st;
    FILE *f = fopen(path, "rb");
    if (!f || !READ(f, &st, 1))
        die("read", NULL);
    st.x = malloc((size_t)st.n_vertices * sizeof(double));
    st.y = malloc((size_t)st.n_vertices * sizeof(double));
    st.theta = malloc((size_t)st.n_cells * sizeof(double));
    st.A0 = malloc((size_t)st.n_cells * sizeof(double));
    st.cell_type = malloc((size_t)st.n_cells);
    st.cell_offsets = malloc(((size_t)st.n_cells + 1) * sizeof(int));
    st.cell_indices = malloc((size_t)st.n_cell_entries * sizeof(int));
    if (!st.x || !st.y || !st.theta || !st.A0 || !st.cell_type || !st.cell_offsets ||
        !st.cell_indices || !READ(f, st.x, st.n_vertices) || !READ(f, st.y, st.n_vertices) ||
        !READ(f, st.theta, st.n_cells) || !READ(f, st.A0, st.n_cells) ||
        !READ(f, st.cell_type, st.n_cells) || !READ(f, st.cell_offsets, st.n_cells + 1) ||
        !READ(f, st.cell_indices, st.n_cell_entries))
        die("read", NULL);
    fclose(f);
    td_error err;
    td_sim *s = td_sim_from_state(&st, &err);
    if (!s)
        die("from_state", &err);
    td_state_free(&st);
    return s;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static void nothing(void *arg, int part)
{
    (void)arg;
    (void)part;
}

/* ns per cell-step: fastest and median of the windows (chunks of 100 steps + a measure). */
static void windows(td_sim *s, int nwin, double window, td_pool *pool)
{
    td_pool_stats st0, st1;
    long all = 0;
    td_pool_get_stats(pool, &st0);
    td_view v;
    td_sim_view(s, &v);
    td_error err;
    td_observables o;
    if (td_sim_step(s, 20, &err)) /* forces, caches, pages */
        die("step", &err);
    double w[64];
    if (nwin > 64)
        nwin = 64;
    for (int i = 0; i < nwin; i++) {
        long steps = 0;
        double t0 = now(), t;
        do {
            int chunk = v.n_cells >= 100000 ? 5 : 100;
            if (td_sim_step(s, chunk, &err))
                die("step", &err);
            steps += chunk;
            if (steps % 100 == 0 && td_sim_measure(s, &o, &err))
                die("measure", &err);
            t = now();
        } while (t - t0 < window);
        w[i] = (t - t0) / (double)steps / v.n_cells * 1e9;
        all += steps;
    }
    td_pool_get_stats(pool, &st1);
    qsort(w, (size_t)nwin, sizeof w[0], cmp);
    printf("%d %.2f %.2f", v.n_cells, w[0], w[nwin / 2]);
    if (pool) {
        int n = 20000, parts = 32 * td_pool_threads(pool);
        double t0 = now();
        for (int i = 0; i < n; i++)
            td_pool_run_ranges(pool, nothing, NULL, parts);
        printf(" runs/step %.3f empty-run-us %.3f", (double)(st1.runs - st0.runs) / (double)all,
               (now() - t0) / n * 1e6);
    }
    printf("\n");
    fflush(stdout);
}

int main(int argc, char **argv)
{
    if (argc >= 6 && !strcmp(argv[1], "prep")) {
        int n = atoi(argv[2]);
        int threads = argc > 6 ? atoi(argv[6]) : 1;
        int k = (int)lround(sqrt((double)n));
        if (k % 2)
            k++;
        td_params p;
        td_params_default(&p);
        td_lattice lat = {k, k, 1.4, 1};
        td_error err;
        td_sim *s = td_sim_create(&lat, &p, &err);
        if (!s)
            die("create", &err);
        td_pool *pool = threads_or_die(s, threads);
        td_prepare prep;
        td_prepare_default(&prep);
        prep.time = 2.0;
        prep.relax_time = 1.0;
        if (td_sim_prepare(s, &prep, NULL, &err))
            die("prepare", &err);
        shear(s, atof(argv[3]), atof(argv[4]));
        td_view v;
        td_sim_view(s, &v);
        save(s, argv[5]);
        printf("%d %.3f\n", v.n_cells, (double)v.t1_count / v.n_cells);
        td_sim_free(s);
        td_pool_free(pool);
        return 0;
    }
    if (argc >= 5 && !strcmp(argv[1], "time")) {
        int threads = argc > 5 ? atoi(argv[5]) : 1, repeat = argc > 6 ? atoi(argv[6]) : 1;
        td_sim *s = load(argv[2]);
        td_pool *pool = threads_or_die(s, threads);
        for (int r = 0; r < repeat; r++)
            windows(s, atoi(argv[3]), atof(argv[4]), pool);
        td_sim_free(s);
        td_pool_free(pool);
        return 0;
    }
    if (argc >= 6 && !strcmp(argv[1], "resave")) {
        td_sim *s = load(argv[2]);
        td_pool *pool = threads_or_die(s, argc > 6 ? atoi(argv[6]) : 1);
        td_view v;
        td_sim_view(s, &v);
        int64_t t1 = v.t1_count;
        shear(s, atof(argv[3]), atof(argv[4]));
        td_sim_view(s, &v);
        save(s, argv[5]);
        printf("%d %.3f\n", v.n_cells, (double)(v.t1_count - t1) / v.n_cells);
        td_sim_free(s);
        td_pool_free(pool);
        return 0;
    }
    if (argc >= 7 && !strcmp(argv[1], "shear")) {
        int threads = argc > 7 ? atoi(argv[7]) : 1;
        td_sim *s = load(argv[2]);
        td_pool *pool = threads_or_die(s, threads);
        windows(s, atoi(argv[5]), atof(argv[6]), pool);
        shear(s, atof(argv[3]), atof(argv[4]));
        windows(s, atoi(argv[5]), atof(argv[6]), pool);
        td_view v;
        td_sim_view(s, &v);
        printf("T1 per cell %.3f\n", (double)v.t1_count / v.n_cells);
        td_sim_free(s);
        td_pool_free(pool);
        return 0;
    }
    fprintf(stderr, "usage: engine_large prep N STRAIN RATE FILE [THREADS]\n"
                    "       engine_large time FILE WINDOWS WINDOW_S [THREADS [REPEAT]]\n"
                    "       engine_large resave FILE STRAIN RATE OUT [THREADS]\n"
                    "       engine_large shear FILE STRAIN RATE WINDOWS WINDOW_S [THREADS]\n");
    return 2;
}
