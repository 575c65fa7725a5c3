/*
 * Engine benchmark (not a test): wall time per step with full physics
 * (activity, shear, T1s, stress sampled every 100 steps) for several tissue
 * sizes, and the cost of each part of a step measured in isolation.
 *
 *   build/bench/engine_bench [--quick] [--sizes 100,1024,...] [--threshold-steps N]
 *
 * Internal headers are included on purpose: the parts are timed by calling
 * the engine's own pass functions.
 */
#include "../src/engine/sim_internal.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* Time body repeatedly in 21 windows of min_time/21 each and keep the fastest
   window's seconds per call: on a shared machine, the minimum is the figure
   least disturbed by other work. */
#define TIME_LOOP(min_time, out, body)                                                     \
    do {                                                                                   \
        double best_ = INFINITY;                                                           \
        for (int w_ = 0; w_ < 21; w_++) {                                                  \
            long reps_ = 0;                                                                \
            double t0_ = now(), t_;                                                        \
            do {                                                                           \
                body;                                                                      \
                reps_++;                                                                   \
            } while ((t_ = now() - t0_) < (min_time) / 21);                                \
            if (t_ / reps_ < best_)                                                        \
                best_ = t_ / reps_;                                                        \
        }                                                                                  \
        (out) = best_;                                                                     \
    } while (0)

static void bench_size(int k, double min_time)
{
    td_params p;
    td_params_default(&p); /* v = 0.12, shear 7.36e-5, T1 on */
    td_lattice lat = {k, k, 1.4, 1};
    td_error err;
    td_sim *s = td_sim_create(&lat, &p, &err);
    if (!s) {
        fprintf(stderr, "%s\n", err.msg);
        exit(1);
    }
    td_prepare prep;
    td_prepare_default(&prep);
    prep.time = 2.0; /* a short randomisation: enough disorder for realistic T1 checks */
    prep.relax_time = 1.0;
    if (td_sim_prepare(s, &prep, NULL, &err)) {
        fprintf(stderr, "%s\n", err.msg);
        exit(1);
    }
    int N = s->n_cells;
    /* full step, stress sampled every 100 steps */
    double per_step, t_geom, t_mot, t_t1, t_stress;
    td_observables o;
    int64_t t1_before = s->t1_count;
    int64_t steps_before = s->step;
    TIME_LOOP(min_time, per_step, {
        if (td_sim_step(s, 100, &err)) {
            fprintf(stderr, "%s\n", err.msg);
            exit(1);
        }
        td_sim_measure(s, &o, &err);
    });
    per_step /= 100;
    double t1_rate = (double)(s->t1_count - t1_before) / (double)(s->step - steps_before);

    td_box box = td_sim_box(s);
    td_forces *f = &s->fpred;
    td_params pv = s->p;
    s->p.v = 0; /* geometry + elastic forces only */
    TIME_LOOP(min_time / 2, t_geom, td_compute_forces(s, s->x, s->y, &box, f, s->area_new, s->perim_new, -1.0));
    s->p = pv; /* with motility sums */
    TIME_LOOP(min_time / 2, t_mot, td_compute_forces(s, s->x, s->y, &box, f, s->area_new, s->perim_new, -1.0));
    t_mot -= t_geom;
    /* the T1 check over the near-T1 edge list (a T1 itself is rare); l_T1 is made tiny so
       that the timed loop performs none */
    s->p.l_T1 = 1e-9;
    TIME_LOOP(min_time / 2, t_t1, td_t1_pass(s, &s->fbuf[s->fcur]));
    s->p = pv;
    TIME_LOOP(min_time / 2, t_stress, td_sim_measure(s, &o, &err));

    printf("| %7d | %8.3f | %8.2f | %8.3f | %8.3f | %8.3f | %8.3f | %8.3f | %.2e |\n", N,
           per_step * 1e6, per_step * 1e9 / N, t_geom * 1e6, t_mot * 1e6, t_t1 * 1e6,
           t_stress * 1e6, t_stress * 1e6 / 100, t1_rate);
    td_sim_free(s);
}

typedef struct {
    const char *name;
    double v, rate;
    int every;
    td_sim *sim;
    double best; /* fastest window, us per step */
} variant;

static td_sim *variant_sim(int k, double v, double rate)
{
    td_params p;
    td_params_default(&p);
    td_lattice lat = {k, k, 1.4, 1};
    td_error err;
    td_sim *s = td_sim_create(&lat, &p, &err);
    td_prepare prep;
    td_prepare_default(&prep);
    prep.time = 2.0;
    prep.relax_time = 1.0;
    if (!s || td_sim_prepare(s, &prep, NULL, &err)) {
        fprintf(stderr, "%s\n", err.msg);
        exit(1);
    }
    p.v = v;
    p.shear_rate = rate;
    td_sim_set_params(s, &p, &err);
    return s;
}

/* Variants are timed in interleaved windows (round robin, fastest window
   kept), so a change of machine speed hits all of them alike. */
static void bench_variants(int k, double min_time)
{
    variant rows[] = {
        {"full (v = 0.12, shear 7.36e-5, stress every 100)", 0.12, 7.36e-5, 100, NULL, INFINITY},
        {"v = 0 (no motility, no random numbers)", 0.0, 7.36e-5, 100, NULL, INFINITY},
        {"shear rate 0 (no affine flow, offset fixed)", 0.12, 0.0, 100, NULL, INFINITY},
        {"v = 0 and shear rate 0", 0.0, 0.0, 100, NULL, INFINITY},
        {"stress sampled every step", 0.12, 7.36e-5, 1, NULL, INFINITY},
        {"stress sampled every 1000 steps", 0.12, 7.36e-5, 1000, NULL, INFINITY},
    };
    int n = (int)(sizeof rows / sizeof rows[0]);
    for (int i = 0; i < n; i++)
        rows[i].sim = variant_sim(k, rows[i].v, rows[i].rate);
    double window = min_time / 21;
    td_error err;
    td_observables o;
    for (int round = 0; round < 21; round++) {
        for (int i = 0; i < n; i++) {
            int64_t steps = 0;
            double t0 = now(), t;
            do {
                if (td_sim_step(rows[i].sim, rows[i].every, &err)) {
                    fprintf(stderr, "%s\n", err.msg);
                    exit(1);
                }
                td_sim_measure(rows[i].sim, &o, &err);
                steps += rows[i].every;
            } while ((t = now() - t0) < window);
            double per = t / (double)steps * 1e6;
            if (per < rows[i].best)
                rows[i].best = per;
        }
    }
    printf("\nWhat a scene does not ask for costs nothing (N = %d, us/step, interleaved):\n\n",
           k * k);
    printf("| variant | us/step | ratio to full |\n|---|---|---|\n");
    for (int i = 0; i < n; i++) {
        printf("| %s | %.3f | %.2f |\n", rows[i].name, rows[i].best, rows[i].best / rows[0].best);
        td_sim_free(rows[i].sim);
    }
}

int main(int argc, char **argv)
{
    double min_time = 2.0;
    int sizes[8] = {10, 32, 100, 320}, nsizes = 4;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--quick") == 0)
            min_time = 0.2;
        else if (strcmp(argv[i], "--sizes") == 0 && i + 1 < argc) {
            nsizes = 0;
            char *tok = strtok(argv[++i], ",");
            while (tok && nsizes < 8) {
                int n = atoi(tok), kk = (int)lround(sqrt(n));
                if (kk % 2)
                    kk++;
                sizes[nsizes++] = kk;
                tok = strtok(NULL, ",");
            }
        } else {
            fprintf(stderr, "usage: %s [--quick] [--sizes 100,1024,10000,102400]\n", argv[0]);
            return 2;
        }
    }
    printf("Engine benchmark: default scene physics (v = 0.12, shear 7.36e-5, T1 on), "
           "stress every 100 steps; one core.\n\n");
    printf("| N cells | us/step  | ns/cell  | geom+F us| motil us | T1 chk us| stress us| "
           "stress/100 | T1 per step |\n");
    printf("|---------|----------|----------|----------|----------|----------|----------|"
           "----------|-------------|\n");
    for (int i = 0; i < nsizes; i++)
        bench_size(sizes[i], min_time);
    bench_variants(32, min_time);
    return 0;
}
