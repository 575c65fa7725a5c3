/*
 * Per-operation cost of recording (not a test; run by tools/h5_bench.py):
 *   h5_bench_ops N FILE.h5
 * Times td_sim_step, td_rec_sample (buffered), td_rec_snapshot and the flush
 * on an N-cell tissue and prints the predicted overhead of "stress every 100
 * steps + a snapshot every 10 000 steps" as a fraction of the stepping time.
 * Deterministic per operation, unlike whole-run wall times on a busy machine.
 */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include <unistd.h>

#include "tissued/h5.h"

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: h5_bench_ops N FILE.h5\n");
        return 2;
    }
    int side = 2;
    while (side * side < atoi(argv[1]))
        side += 2;
    td_lattice lat = {side, side, 1.4, 1};
    td_params p;
    td_params_default(&p);
    td_error e;
    td_sim *s = td_sim_create(&lat, &p, &e);
    if (!s) {
        fprintf(stderr, "%s\n", e.msg);
        return 1;
    }
    td_prepare prep;
    td_prepare_default(&prep);
    prep.time = 0.5; /* a disordered tissue (compression of a perfect lattice flatters) */
    prep.relax_time = 0;
    td_sim_prepare(s, &prep, NULL, &e);
    unlink(argv[2]);
    int n_steps = side * side <= 400 ? 2000 : 50;
    int n_samples = 2000, n_snaps = side * side <= 400 ? 100 : 10;

    double t0 = now();
    td_rec_options ro;
    td_rec_options_default(&ro);
    td_rec *r = td_rec_create(argv[2], s, &ro, &e);
    if (!r) {
        fprintf(stderr, "%s\n", e.msg);
        return 1;
    }
    double t1 = now();
    td_sim_step(s, n_steps, &e);
    double t2 = now();
    td_observables o;
    td_sim_measure(s, &o, &e);
    for (int i = 0; i < n_samples; i++) /* the runner measures for its own output anyway */
        td_rec_sample(r, s, &o, 0, &e);
    double t3 = now();
    int n_measure = n_samples / 20;
    for (int i = 0; i < n_measure; i++)
        td_sim_measure(s, &o, &e);
    double t4 = now();
    for (int i = 0; i < n_snaps; i++)
        td_rec_snapshot(r, s, &e);
    double t5 = now();
    td_rec_close(r, &e);
    double t6 = now();

    double step = (t2 - t1) / n_steps, measure = (t4 - t3) / n_measure;
    double sample = (t3 - t2) / n_samples, snap = (t5 - t4) / n_snaps;
    /* per 10 000 steps: 100 samples (the runner measures anyway for its own output) + 1 snapshot */
    double overhead = (100 * sample + snap) / (10000 * step);
    printf("N = %d: step %.1f us, measure %.1f us, record a sample %.2f us (buffered, flushed every "
           "100), snapshot %.0f us (with its flush), create %.1f ms, close %.1f ms\n",
           side * side, step * 1e6, measure * 1e6, sample * 1e6, snap * 1e6, (t1 - t0) * 1e3,
           (t6 - t5) * 1e3);
    printf("N = %d: predicted recording overhead at stress/100 + snapshot/10000 steps: %.2f%% "
           "(plus the fixed create + close)\n",
           side * side, 100 * overhead);
    td_sim_free(s);
    return 0;
}
