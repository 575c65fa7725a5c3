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
    fprintf(stderr, "usage: %s time N WINDOWS WINDOW_S [THREADS] | steps N STEPS [THREADS]\n",
            argv[0]);
    return 2;
}
