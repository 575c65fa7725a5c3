/*
 * Driver for bench/engine_compare (not a test). Uses only the public engine
 * API of include/tissued/engine.h, so the same file compiles against the
 * engine of any commit; bench/engine_compare builds it twice (an old commit's
 * engine from git history and the working tree's) and runs the two binaries
 * in alternation.
 *
 *   engine_compare_drv time N WINDOWS WINDOW_S [THREADS]
 *       prepares a tissue of about N cells, then prints the cell count and
 *       the fastest of WINDOWS timing windows in us per step, wall and
 *       process CPU time (full default physics, stress every 100 steps)
 *   engine_compare_drv steps N STEPS [THREADS]
 *       runs STEPS steps (stress every 100) and prints a checksum; under
 *       callgrind --toggle-collect=td_sim_step --toggle-collect=td_sim_measure
 *       this counts the instructions of the steps alone
 *
 *   engine_compare_drv stat N SEED SHEAR_RATE STRAIN DISCARD
 *       the paper's Table I at v = 0.12 with motility weight sum 2/7 (prepared
 *       at 1/6, the paper's protocol), sheared to STRAIN; prints the mean
 *       sxy after strain DISCARD, its standard error from 10 block means, and
 *       the T1 rate per cell and unit time (used by bench/engine_agreement)
 *
 * THREADS is used only when the engine has td_sim_set_threads (compiled with
 * -DTD_COMPARE_THREADS); otherwise it must be 1.
 */
#include "tissued/engine.h"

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

/* CPU time of the process (all threads): with one thread, unlike wall time, it does
   not count the time the scheduler gave to other work on a loaded machine. */
static double cpu_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void die(const char *what, const td_error *err)
{
    fprintf(stderr, "engine_compare_drv: %s: %s\n", what, err->msg);
    exit(1);
}

static td_sim *make(int n, int threads)
{
    int k = (int)lround(sqrt((double)n));
    if (k % 2)
        k++;
    if (k < 4)
        k = 4;
    td_params p;
    td_params_default(&p); /* v = 0.12, shear 7.36e-5, T1s on */
    td_lattice lat = {k, k, 1.4, 1};
    td_error err;
    td_sim *s = td_sim_create(&lat, &p, &err);
    if (!s)
        die("create", &err);
#ifdef TD_COMPARE_THREADS
    if (td_sim_set_threads(s, threads, &err))
        die("threads", &err);
#else
    if (threads != 1) {
        fprintf(stderr, "engine_compare_drv: this engine has no threads\n");
        exit(2);
    }
#endif
    td_prepare prep;
    td_prepare_default(&prep);
    prep.time = 2.0; /* short: a disordered tissue with realistic T1 checks */
    prep.relax_time = 1.0;
    if (td_sim_prepare(s, &prep, NULL, &err))
        die("prepare", &err);
    return s;
}

/* 100 steps and one stress sample: the default scene's observation rate. */
static double chunk(td_sim *s)
{
    td_error err;
    td_observables o;
    if (td_sim_step(s, 100, &err))
        die("step", &err);
    if (td_sim_measure(s, &o, &err))
        die("measure", &err);
    return o.sxy;
}

/* Mean stress of a steady sheared run, for the statistical agreement of two engines. */
static int stat_run(int n, uint64_t seed, double rate, double strain, double discard)
{
    int k = (int)lround(sqrt((double)n));
    if (k % 2)
        k++;
    td_params p;
    td_params_default(&p);
    p.p0 = 3.9;
    p.v = 0.12;
    p.shear_rate = rate;
    p.motility_weight_sum = 1.0 / 6.0; /* the preparation's, in engines old and new alike */
    td_lattice lat = {k, k, 1.4, seed};
    td_error err;
    td_sim *s = td_sim_create(&lat, &p, &err);
    if (!s)
        die("create", &err);
    td_prepare prep;
    td_prepare_default(&prep); /* the paper's 14.5 + 5.5 */
    if (td_sim_prepare(s, &prep, NULL, &err))
        die("prepare", &err);
    p.motility_weight_sum = 2.0 / 7.0;
    if (td_sim_set_params(s, &p, &err))
        die("params", &err);
    long total = lround(strain / (rate * p.dt)), skip = lround(discard / (rate * p.dt));
    long every = 100, nsamp = 0;
    double sum[10] = {0};
    long cnt[10] = {0};
    long nkeep = (total - skip) / every;
    td_view v;
    td_sim_view(s, &v);
    int64_t t1_at_skip = 0;
    for (long step = 0; step < total; step += every) {
        if (step == skip) {
            td_sim_view(s, &v);
            t1_at_skip = v.t1_count;
        }
        if (td_sim_step(s, every, &err))
            die("step", &err);
        if (step + every > skip) {
            td_observables o;
            if (td_sim_measure(s, &o, &err))
                die("measure", &err);
            int b = (int)(nsamp * 10 / (nkeep > 0 ? nkeep : 1));
            if (b > 9)
                b = 9;
            sum[b] += o.sxy;
            cnt[b]++;
            nsamp++;
        }
    }
    td_sim_view(s, &v);
    double m = 0, m2 = 0;
    for (int b = 0; b < 10; b++) {
        double bm = cnt[b] ? sum[b] / (double)cnt[b] : 0;
        m += bm / 10;
        m2 += bm * bm / 10;
    }
    double se = sqrt(fmax(m2 - m * m, 0.0) / 9.0);
    double t1_rate = (double)(v.t1_count - t1_at_skip) / (double)v.n_cells / ((strain - discard) / rate);
    printf("%.10g %.10g %.10g\n", m, se, t1_rate);
    td_sim_free(s);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc >= 5 && strcmp(argv[1], "time") == 0) {
        int n = atoi(argv[2]), windows = atoi(argv[3]);
        double wlen = atof(argv[4]);
        int threads = argc > 5 ? atoi(argv[5]) : 1;
        td_sim *s = make(n, threads);
        td_view v;
        td_sim_view(s, &v);
        double best = INFINITY, best_cpu = INFINITY;
        chunk(s); /* warm the caches */
        for (int w = 0; w < windows; w++) {
            long steps = 0;
            double t0 = now(), c0 = cpu_now(), t;
            do {
                chunk(s);
                steps += 100;
            } while ((t = now() - t0) < wlen);
            double c = cpu_now() - c0;
            if (t / (double)steps < best)
                best = t / (double)steps;
            if (c / (double)steps < best_cpu)
                best_cpu = c / (double)steps;
        }
        printf("%d %.6f %.6f\n", v.n_cells, best * 1e6, best_cpu * 1e6);
        td_sim_free(s);
        return 0;
    }
    if (argc >= 4 && strcmp(argv[1], "steps") == 0) {
        int n = atoi(argv[2]);
        long steps = atol(argv[3]);
        int threads = argc > 4 ? atoi(argv[4]) : 1;
        td_sim *s = make(n, threads);
        td_view v;
        td_sim_view(s, &v);
        double sum = 0;
        for (long k = 0; k < steps; k += 100)
            sum += chunk(s);
        printf("%d %ld %.17g\n", v.n_cells, steps, sum);
        td_sim_free(s);
        return 0;
    }
    if (argc >= 7 && strcmp(argv[1], "stat") == 0)
        return stat_run(atoi(argv[2]), strtoull(argv[3], NULL, 10), atof(argv[4]), atof(argv[5]),
                        atof(argv[6]));
    fprintf(stderr, "usage: %s time N WINDOWS WINDOW_S [THREADS] | steps N STEPS [THREADS] | "
            "stat N SEED SHEAR_RATE STRAIN DISCARD\n", argv[0]);
    return 2;
}
