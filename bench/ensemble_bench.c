/*
 * ensemble_bench: replica-steps per second of an ensemble of N-cell tissues
 * (the default scene: the paper's DST point, prepared as in the paper) for
 * R = 1, 2, 8, 64 replicas on T = 1 and T = 2 threads, against one single
 * td_sim stepped alone on the calling thread (what `tissued run` at T = 1
 * does), and the heap a replica takes.
 *
 * Every configuration runs in each round, in an order rotated from round to
 * round (windows interleaved), so machine load hits all alike; the figures
 * are medians over rounds of per-window rates, and the ratios are medians of
 * per-round ratios (T = 2 over T = 1 for the same R; a replica-step's rate
 * over the single sim's). A window works like `tissued run`: steps in calls
 * of `every` steps (100), each followed by a measurement of every replica.
 *
 *   ensemble_bench [--cells N] [--rounds K] [--window REPLICA_STEPS] [--quick]
 *   ensemble_bench --only R [--cells N] [--window W]
 *       one window of ensemble R at T = 1 (R = 0: the single sim) and nothing else, for
 *       instruction counts of the windows alone:
 *       valgrind --tool=callgrind --toggle-collect='window_*' build/bench/ensemble_bench --only 8
 *
 * Defaults: N = 100, K = 10, 40000 replica-steps a window (about 0.3 s at T = 1 on
 * an idle machine): some 40 s there, preparation included; minutes under load.
 * Not a test: its figures depend on the machine; docs/BENCHMARKS.md
 * "Ensembles" records them with the load average.
 */
#include <malloc.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "tissued/ensemble.h"

#define N_R 4
#define N_T 2
static const int REPLICAS[N_R] = {1, 2, 8, 64};
static const int THREADS[N_T] = {1, 2};
#define EVERY 100

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* CPU time of the whole process (all threads): over a window's wall time, the cores
   the machine actually gave it. */
static double cpu_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double last_cores; /* cores used by the last window */

static double heap_bytes(void)
{
    struct mallinfo2 m = mallinfo2();
    return (double)m.uordblks + (double)m.hblkhd;
}

static void die(const char *what, const td_error *err)
{
    fprintf(stderr, "ensemble_bench: %s: %s\n", what, err->msg);
    exit(1);
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *x, int n)
{
    qsort(x, (size_t)n, sizeof *x, cmp_double);
    return n % 2 ? x[n / 2] : 0.5 * (x[n / 2 - 1] + x[n / 2]);
}

/* One window of an ensemble: `steps` steps in calls of EVERY, each sampled. Rate in
   replica-steps/s. */
static double window_ens(td_ens *e, int64_t steps, td_ens_obs *obs)
{
    td_error err = {0};
    double t0 = now(), c0 = cpu_now();
    for (int64_t done = 0; done < steps; done += EVERY) {
        if (td_ens_step(e, EVERY, &err) != TD_OK || td_ens_measure(e, obs, &err) != TD_OK)
            die("step", &err);
    }
    double wall = now() - t0;
    last_cores = (cpu_now() - c0) / wall;
    return (double)steps * td_ens_replicas(e) / wall;
}

/* The same for one td_sim alone, no ensemble layer: the single run's rate. */
static double window_single(td_sim *sim, int64_t steps)
{
    td_error err = {0};
    td_observables o;
    double t0 = now();
    for (int64_t done = 0; done < steps; done += EVERY) {
        if (td_sim_step(sim, EVERY, &err) != TD_OK || td_sim_measure(sim, &o, &err) != TD_OK)
            die("single step", &err);
    }
    return (double)steps / (now() - t0);
}

static void loadavg(char *buf, size_t n)
{
    FILE *f = fopen("/proc/loadavg", "r");
    buf[0] = '\0';
    if (f) {
        if (!fgets(buf, (int)n, f))
            buf[0] = '\0';
        fclose(f);
    }
    buf[strcspn(buf, "\n")] = '\0';
}

int main(int argc, char **argv)
{
    int cells = 100, rounds = 10, only = -1;
    long window = 40000;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--cells") == 0 && i + 1 < argc)
            cells = atoi(argv[++i]);
        else if (strcmp(argv[i], "--rounds") == 0 && i + 1 < argc)
            rounds = atoi(argv[++i]);
        else if (strcmp(argv[i], "--window") == 0 && i + 1 < argc)
            window = atol(argv[++i]);
        else if (strcmp(argv[i], "--only") == 0 && i + 1 < argc)
            only = atoi(argv[++i]);
        else if (strcmp(argv[i], "--quick") == 0) {
            rounds = 2;
            window = 4000;
        } else {
            fprintf(stderr, "usage: ensemble_bench [--cells N] [--rounds K] [--window "
                            "REPLICA_STEPS] [--quick] [--only R]\n");
            return 2;
        }
    }
    if (rounds < 1 || window < 64 * EVERY / 4 || cells < 4) {
        fprintf(stderr, "ensemble_bench: rounds >= 1, window >= 1600, cells >= 4\n");
        return 2;
    }
    char text[200], load[128];
    snprintf(text, sizeof text, "{\"tissue\": {\"cells\": %d}, \"threads\": 1}", cells);
    td_scene sc;
    td_error err = {0};
    if (td_scene_parse(text, &sc, &err) != TD_OK)
        die("scene", &err);
    if (only >= 0) { /* one window, for instruction counts */
        td_ens_obs obs = {0};
        if (only == 0) {
            td_sim *sim = td_scene_build(&sc, NULL, &err);
            if (!sim)
                die("single", &err);
            printf("single: %.0f steps/s\n", window_single(sim, window));
            td_sim_free(sim);
        } else {
            td_ens *e = td_ens_create(&sc, only, 1, NULL, &err);
            if (!e)
                die("create", &err);
            printf("R = %d: %.0f replica-steps/s\n", only, window_ens(e, window / only, &obs));
            td_ens_free(e);
        }
        td_ens_obs_free(&obs);
        td_scene_free(&sc);
        return 0;
    }
    loadavg(load, sizeof load);
    printf("ensemble_bench: %d cells (default scene), %d rounds of %ld replica-steps a window, "
           "steps in calls of %d each sampled; load average at start: %s\n",
           cells, rounds, window, EVERY, load);

    /* build: every ensemble, and the single sim (replica 0's tissue) */
    td_ens *ens[N_R][N_T];
    double bytes_per_replica = 0;
    double t0 = now();
    for (int i = 0; i < N_R; i++)
        for (int j = 0; j < N_T; j++) {
            double before = heap_bytes();
            ens[i][j] = td_ens_create(&sc, REPLICAS[i], THREADS[j], NULL, &err);
            if (!ens[i][j])
                die("create", &err);
            if (REPLICAS[i] == 64 && THREADS[j] == 1) {
                if (td_ens_step(ens[i][j], 1, &err) != TD_OK) /* with its saved states */
                    die("step", &err);
                bytes_per_replica = (heap_bytes() - before) / REPLICAS[i];
            }
        }
    td_sim *single = td_scene_build(&sc, NULL, &err);
    if (!single)
        die("single", &err);
    printf("built %d ensembles and a single tissue in %.1f s\n", N_R * N_T, now() - t0);

    /* rates[k][round]: k = i * N_T + j, and the single sim last */
    enum { N_CONF = N_R * N_T + 1 };
    double *rate[N_CONF], *cores[N_CONF];
    for (int k = 0; k < N_CONF; k++) {
        rate[k] = calloc((size_t)rounds, sizeof(double));
        cores[k] = calloc((size_t)rounds, sizeof(double));
    }
    td_ens_obs obs = {0};
    t0 = now();
    for (int round = 0; round < rounds; round++)
        for (int n = 0; n < N_CONF; n++) {
            int k = (n + round) % N_CONF; /* rotate the order */
            if (k == N_CONF - 1) {
                rate[k][round] = window_single(single, window);
                continue;
            }
            int i = k / N_T;
            int64_t steps = window / REPLICAS[i];
            steps = steps < EVERY ? EVERY : steps - steps % EVERY;
            rate[k][round] = window_ens(ens[i][k % N_T], steps, &obs);
            cores[k][round] = last_cores;
        }
    double secs = now() - t0;
    loadavg(load, sizeof load);

    double *tmp = malloc((size_t)rounds * sizeof *tmp);
    int nr = rounds;
    for (int r = 0; r < nr; r++)
        tmp[r] = rate[N_CONF - 1][r];
    double single_rate = median(tmp, nr);
    printf("\nsingle td_sim, T = 1 (tissued run's loop): %.0f steps/s\n\n", single_rate);
    printf("%4s  %14s  %14s  %9s  %14s  %14s  %10s\n", "R", "T=1 rep-st/s", "T=2 rep-st/s",
           "T2/T1", "T=1 vs single", "T=2 vs single", "T=2 cores");
    for (int i = 0; i < N_R; i++) {
        double med[N_T], ratio21, vs[N_T];
        for (int j = 0; j < N_T; j++) {
            for (int r = 0; r < nr; r++)
                tmp[r] = rate[i * N_T + j][r];
            med[j] = median(tmp, nr);
            for (int r = 0; r < nr; r++)
                tmp[r] = rate[i * N_T + j][r] / rate[N_CONF - 1][r];
            vs[j] = median(tmp, nr);
        }
        for (int r = 0; r < nr; r++)
            tmp[r] = rate[i * N_T + 1][r] / rate[i * N_T][r];
        ratio21 = median(tmp, nr);
        for (int r = 0; r < nr; r++)
            tmp[r] = cores[i * N_T + 1][r];
        double used = median(tmp, nr);
        printf("%4d  %14.0f  %14.0f  %8.2fx  %13.3fx  %13.3fx  %10.2f\n", REPLICAS[i], med[0],
               med[1], ratio21, vs[0], vs[1], used);
    }
    printf("\n(per-round medians; 'vs single': replica-steps/s over the single sim's steps/s in "
           "the same round: 1.0 = no ensemble overhead, T=2 ideally 2.0;\n 'T=2 cores': CPU time "
           "over wall time of the T=2 windows, the cores the machine gave them, spin-waits "
           "included)\n");
    printf("memory: %.0f bytes per replica of %d cells (heap, after create and a step; "
           "the scene's estimate %.0f)\n",
           bytes_per_replica, cells, td_scene_replica_bytes(cells));
    printf("timed windows %.1f s; load average at end: %s\n", secs, load);

    free(tmp);
    td_ens_obs_free(&obs);
    for (int k = 0; k < N_CONF; k++) {
        free(rate[k]);
        free(cores[k]);
    }
    for (int i = 0; i < N_R; i++)
        for (int j = 0; j < N_T; j++)
            td_ens_free(ens[i][j]);
    td_sim_free(single);
    td_scene_free(&sc);
    return 0;
}
