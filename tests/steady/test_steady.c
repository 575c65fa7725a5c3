/*
 * The steady-state estimate on synthetic series with a known answer (the rule is in
 * include/tissued/steady.h): a constant plus correlated noise becomes steady with the right
 * mean and an error that covers it at the rate a standard error should; a relaxation is not
 * steady until it has relaxed, a ramp never; a step change without a reset is seen and one
 * with a reset forgotten; the minimum strain and time hold; bad input is refused and changes
 * nothing. The noise comes from a fixed-seed generator, so every run sees the same numbers.
 */
#include "check.h"
#include "tissued/steady.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* test_reason_text: the hash of every reason it reads, from the eager code of a887638 */
#define REASON_HASH 0x4161ce19a8e9b6e8ull

static uint64_t rng_state;

static uint64_t next_u64(void)
{
    uint64_t z = (rng_state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static double gauss(void)
{
    double u1 = ((double)(next_u64() >> 11) + 0.5) / 9007199254740992.0;
    double u2 = (double)(next_u64() >> 11) / 9007199254740992.0;
    return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}

/* R independent AR(1) noises of stationary sd sigma and coefficient phi. */
typedef struct {
    int R;
    double phi, sigma;
    double *e;
} noise;

static void noise_init(noise *n, int R, double phi, double sigma)
{
    n->R = R;
    n->phi = phi;
    n->sigma = sigma;
    n->e = malloc(sizeof *n->e * (size_t)R);
    for (int r = 0; r < R; r++)
        n->e[r] = sigma * gauss();
}

static double noise_next(noise *n, int r)
{
    n->e[r] = n->phi * n->e[r] + n->sigma * sqrt(1 - n->phi * n->phi) * gauss();
    return n->e[r];
}

static td_steady *make(int R, double min_strain, double min_time)
{
    td_steady_config c;
    td_steady_config_default(&c);
    c.min_strain = min_strain;
    c.min_time = min_time;
    td_error err = {0};
    td_steady *s = td_steady_create(&c, R, &err);
    CHECK(s != NULL, "create: %s", err.msg);
    if (!s)
        exit(1);
    return s;
}

/* Feed sample i (step 10 i, time 0.1 i, strain 1e-3 i) of mean(t) + noise. */
static void feed(td_steady *s, int64_t i, double mean, noise *n, double *x)
{
    for (int r = 0; r < n->R; r++)
        x[r] = mean + noise_next(n, r);
    td_error err = {0};
    td_status st = td_steady_add(s, 10 * i, 1e-3 * (double)i, 0.1 * (double)i, x, &err);
    CHECK(st == TD_OK, "add: %s", err.msg);
}

/* A constant plus correlated noise: at the end steady with the right mean, the error covering
   it at about the rate of a standard error (68 % at 1 err, 95 % at 2), for R = 1 and R = 8. */
static void test_constant(void)
{
    const double c = 0.03, sigma = 0.02, phi = 0.9; /* correlation time ~ 19 samples */
    const int trials = 300, n = 4000;
    int Rs[] = {1, 8};
    for (int k = 0; k < 2; k++) {
        int R = Rs[k];
        rng_state = 12345 + (uint64_t)R;
        int steady = 0, cover1 = 0, cover2 = 0;
        double *x = malloc(sizeof *x * (size_t)R);
        for (int t = 0; t < trials; t++) {
            td_steady *s = make(R, 1.0, 0);
            noise nz;
            noise_init(&nz, R, phi, sigma);
            for (int64_t i = 0; i < n; i++)
                feed(s, i, c, &nz, x);
            td_steady_estimate e;
            td_steady_get(s, &e);
            CHECK(e.samples == n, "samples %lld", (long long)e.samples);
            CHECK(e.blocks >= 10 && e.blocks < 40, "blocks %d", e.blocks);
            CHECK(isfinite(e.sxy_err) && e.sxy_err > 0, "err %g", e.sxy_err);
            steady += e.steady_now;
            cover1 += fabs(e.sxy_mean - c) <= e.sxy_err;
            cover2 += fabs(e.sxy_mean - c) <= 2 * e.sxy_err;
            free(nz.e);
            td_steady_free(s);
        }
        double f1 = (double)cover1 / trials, f2 = (double)cover2 / trials, fs = (double)steady / trials;
        printf("R=%d: steady %.3f, |mean - c| <= err %.3f, <= 2 err %.3f\n", R, fs, f1, f2);
        /* binomial sd of a fraction near 0.68 over 300 trials is 0.027; the bounds are ~4 sd,
           plus the t-distribution's wider tails at 10-40 blocks */
        CHECK(fs >= 0.9, "R=%d: steady in only %.3f of the trials", R, fs);
        CHECK(f1 >= 0.55 && f1 <= 0.80, "R=%d: the error covers the mean in %.3f of the trials at 1 err", R, f1);
        CHECK(f2 >= 0.88 && f2 <= 0.99, "R=%d: the error covers the mean in %.3f of the trials at 2 err", R, f2);
        free(x);
    }
}

/* One coverage case: trials series of 4000 samples of AR(1) noise (coefficient phi, sd 0.02)
   about the mean 0.03 with no drift, R replicas, seed; the fractions of trials whose 2-error
   intervals cover the known mean (mean2) and the known zero drift (drift2). whole: every
   window passes (rel_tol, resolve and z_end out of reach), so the estimate is always the
   first, whole window's, not the one the window search picked for passing. */
static void coverage_trials(double phi, int R, int trials, uint64_t seed, bool whole, double *mean2,
                            double *drift2)
{
    const double c = 0.03, sigma = 0.02;
    rng_state = seed;
    int cover = 0, cover_d = 0;
    double x[8];
    for (int t = 0; t < trials; t++) {
        td_steady *s = make(R, 0, 0);
        if (whole) {
            td_steady_config cfg = *td_steady_get_config(s);
            cfg.rel_tol = cfg.resolve = cfg.z_end = 1e9;
            td_error err = {0};
            CHECK(td_steady_set_config(s, &cfg, &err) == TD_OK, "set_config: %s", err.msg);
        }
        noise nz;
        noise_init(&nz, R, phi, sigma);
        for (int64_t i = 0; i < 4000; i++)
            feed(s, i, c, &nz, x);
        td_steady_estimate e;
        td_steady_get(s, &e);
        CHECK(!whole || e.window_step == 0, "whole window: it starts at step %lld", (long long)e.window_step);
        cover += fabs(e.sxy_mean - c) <= 2 * e.sxy_err;
        cover_d += fabs(e.drift) <= 2 * e.drift_err;
        free(nz.e);
        td_steady_free(s);
    }
    *mean2 = (double)cover / trials;
    *drift2 = (double)cover_d / trials;
}

/* Coverage of the mean's error under strongly correlated noise, the case the plain block
   error got wrong: AR(1) noise of coefficient 0.95 (correlation time ~ 39 samples) about a
   known mean, 4000 samples, so the window's blocks (128 samples) are only ~3 correlation
   times long. On the whole window (whole: at 4000 samples this noise is at the edge of "too
   noisy to tell", and with the drift's error widened too the window search reports the last
   half in 38 % of the trials, not 15 %, whose fewer blocks cover at the t distribution's
   ~92 %: this tests the error, not the search). The 2-error interval must cover the mean in
   about 95 % of the trials: 94.4 % (R = 1) and 95.3 % (R = 8) here, 91.8 % and 93.3 % with
   the plain sd / sqrt(k) (the test fails on it); and the correction must not widen the error
   of white noise much beyond 95 % (96.6 %). Fixed seeds: the same numbers every run; the
   bounds are ~2-3 binomial sd. */
static void test_coverage(void)
{
    struct { double phi; int R, trials; double lo, hi; } cases[] = {
        {0.95, 1, 2000, 0.925, 0.97}, {0.95, 8, 1000, 0.94, 0.97}, {0.0, 1, 1000, 0.93, 0.975}};
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        double f, fd;
        coverage_trials(cases[k].phi, cases[k].R, cases[k].trials, 777 + k, true, &f, &fd);
        printf("coverage phi %.2f R=%d: %.3f at 2 err (%d trials)\n", cases[k].phi, cases[k].R, f, cases[k].trials);
        CHECK(f >= cases[k].lo && f <= cases[k].hi, "phi %.2f R=%d: the 2-error interval covers the mean in "
              "%.3f of the trials, expected 0.95 (bounds [%.3f, %.3f])", cases[k].phi, cases[k].R, f, cases[k].lo,
              cases[k].hi);
    }
}

/* The drift's error likewise, on the whole window: no drift, so |drift| <= 2 drift_err in about
   95 % of the trials. Widened by the residuals' lag-1 correlation: 95.6 % (phi 0.95, R = 1),
   95.1 % (R = 8), 92.9 % (phi 0.99: blocks of 0.6 correlation times, rho_d at its clamp) and
   94.9 % (white noise); with the plain residual error 93.4 %, 92.9 %, 80.3 % and 93.5 % (the
   test fails on it at phi 0.99 and R = 8). */
static void test_drift_coverage(void)
{
    struct { double phi; int R, trials; double lo, hi; } cases[] = {
        {0.95, 1, 2000, 0.925, 0.97}, {0.95, 8, 1000, 0.93, 0.97}, {0.99, 1, 1000, 0.92, 0.97},
        {0.0, 1, 1000, 0.93, 0.975}};
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        double f, fd;
        coverage_trials(cases[k].phi, cases[k].R, cases[k].trials, 1777 + k, true, &f, &fd);
        printf("drift coverage phi %.2f R=%d: %.3f at 2 drift_err (mean %.3f at 2 err, %d trials)\n", cases[k].phi,
               cases[k].R, fd, f, cases[k].trials);
        CHECK(fd >= cases[k].lo && fd <= cases[k].hi, "phi %.2f R=%d: the 2-error interval covers the zero drift "
              "in %.3f of the trials, expected 0.95 (bounds [%.3f, %.3f])", cases[k].phi, cases[k].R, fd,
              cases[k].lo, cases[k].hi);
    }
}

/* A transient in the window's first block or two (R = 1, time constant 100 or 200 samples
   against blocks of 128 to 256): its residual about the line widens drift_err and hides it
   from the drift test; the first-block check sees it, so the window search starts after it
   and the mean is the plateau's (1.0) within 0.2 % (0.15 % at most here). With the widening
   but without the check the whole window passed, its mean 2.5 % (tau 100) and 5.0 % (tau 200)
   low; before both, 0.7 to 0.85 % low at tau 200 (the test fails on both). */
static void test_first_block(void)
{
    for (int tau = 100; tau <= 200; tau += 100)
        for (int seed = 0; seed < 5; seed++) {
            rng_state = 4000 + (uint64_t)seed;
            td_steady *s = make(1, 0, 0);
            noise nz;
            noise_init(&nz, 1, 0.0, 0.05);
            double x[1];
            for (int64_t i = 0; i < 4000; i++)
                feed(s, i, 1.0 - exp(-(double)i / tau), &nz, x);
            td_steady_estimate e;
            td_steady_get(s, &e);
            printf("first block: tau %d seed %d: mean %.4f from step %lld, %s\n", tau, seed, e.sxy_mean,
                   (long long)e.window_step, e.reason);
            CHECK(e.steady_now && e.window_step > 0, "tau %d seed %d: %s", tau, seed, e.reason);
            CHECK(fabs(e.sxy_mean - 1.0) <= 0.002, "tau %d seed %d: mean %.4f from step %lld, not the plateau's",
                  tau, seed, e.sxy_mean, (long long)e.window_step);
            free(nz.e);
            td_steady_free(s);
        }
}

/* The reason is what it was word for word, however it is built: every reason read after every
   sample of seven series that reach each branch (too few samples, too noisy to tell, a drift, the
   newest block off, the first block off, steady, not yet the span, steady since a step) hashed
   (FNV-1a) against the hash of the same texts from the code that formatted them at every
   window test (a887638). The series use uniform noise from the integer generator only (no libm),
   so every build sees the same numbers. One text of each branch is printed. */
static void test_reason_text(void)
{
    static const char *branch[] = {"too few samples", "too noisy to tell", "the mean drifts",
                                   "the newest block", "the window's first block", "steady: drift",
                                   "not yet strain", "steady since step"};
    enum { NB = sizeof branch / sizeof branch[0] };
    bool seen[NB] = {false};
    uint64_t h = 1469598103934665603ull;
    long reads = 0;
    for (int series = 0; series < 7; series++) {
        rng_state = 31 + (uint64_t)series;
        td_steady *s = make(series == 5 ? 2 : 1, series == 4 ? 2.5 : 0, 0);
        if (series == 6) { /* only the end blocks can fail it */
            td_steady_config cfg = *td_steady_get_config(s);
            cfg.rel_tol = cfg.resolve = 1e3;
            td_error err = {0};
            CHECK(td_steady_set_config(s, &cfg, &err) == TD_OK, "set_config: %s", err.msg);
        }
        double x[2];
        for (int64_t i = 0; i < 3000; i++) {
            double t = (double)i, m = 0.03, amp = 0.01;
            if (series == 1)
                amp = 0.2;                      /* too noisy */
            else if (series == 2)
                m = 0.03 + 2e-5 * t;            /* a ramp */
            else if (series == 3)
                m = i < 2900 ? 0.03 : 0.06;     /* a jump at the end */
            else if (series == 4)
                m = 0.03 - (i < 100 ? 5e-4 * (100 - t) : 0); /* a transient; min_strain 2.5 */
            else if (series == 5)
                m = i < 2000 ? 0.03 : 0.034;    /* steady, then a small step: steady since */
            else if (series == 6)
                m = i == 0 ? 1.0 : 0.03;        /* a first sample off, alone in the first window */
            for (int r = 0; r < (series == 5 ? 2 : 1); r++)
                x[r] = m + amp * ((double)(next_u64() >> 11) / 9007199254740992.0 - 0.5);
            td_error err = {0};
            CHECK(td_steady_add(s, 10 * i, 1e-3 * t, 0.1 * t, x, &err) == TD_OK, "add: %s", err.msg);
            td_steady_estimate e;
            td_steady_get(s, &e);
            for (const char *c = e.reason; *c; c++)
                h = (h ^ (unsigned char)*c) * 1099511628211ull;
            h = (h ^ '\n') * 1099511628211ull;
            reads++;
            for (int b = 0; b < NB; b++)
                if (!seen[b] && strstr(e.reason, branch[b])) {
                    seen[b] = true;
                    printf("reason (series %d, sample %lld): %s\n", series, (long long)i, e.reason);
                }
        }
        td_steady_free(s);
    }
    for (int b = 0; b < NB; b++)
        CHECK(seen[b], "no reason with '%s': the series do not reach that branch", branch[b]);
    printf("reason text: %ld reads, hash %016llx\n", reads, (unsigned long long)h);
    CHECK(h == REASON_HASH, "the reasons read differ from the texts they were (hash %016llx, expected %016llx)",
          (unsigned long long)h, (unsigned long long)REASON_HASH);
}

/* With replicas the error is the replicas' spread too: the estimate with R = 16 is about 4 times
   smaller than with R = 1 on the same kind of noise. */
static void test_replicas_shrink(void)
{
    const double c = 0.03, sigma = 0.02, phi = 0.9;
    double errs[2];
    int Rs[] = {1, 16};
    for (int k = 0; k < 2; k++) {
        rng_state = 777;
        double sum = 0;
        double *x = malloc(sizeof *x * 16);
        for (int t = 0; t < 50; t++) {
            td_steady *s = make(Rs[k], 0, 0);
            noise nz;
            noise_init(&nz, Rs[k], phi, sigma);
            for (int64_t i = 0; i < 3000; i++)
                feed(s, i, c, &nz, x);
            td_steady_estimate e;
            td_steady_get(s, &e);
            sum += e.sxy_err;
            free(nz.e);
            td_steady_free(s);
        }
        free(x);
        errs[k] = sum / 50;
    }
    printf("mean err R=1 %.4g, R=16 %.4g, ratio %.2f\n", errs[0], errs[1], errs[0] / errs[1]);
    CHECK(errs[0] / errs[1] > 3.0 && errs[0] / errs[1] < 5.5, "error ratio R=1/R=16 %.2f (expected ~4)",
          errs[0] / errs[1]);
}

/* A relaxation that is exactly known: the mean falls linearly from 2c to c over T0 samples,
   then stays at c. With min_time a quarter of T0, every window before T0 is at least T0/8
   samples of the fall, a drift of at least c/8: far above 2 % of the mean and the noise's
   drift error, so never steady before T0. Once the last half is past the kink (2 T0, plus a
   block of rounding) it must be steady; whenever it is, the mean is c within the rule's 2 %. */
static void test_relaxation(void)
{
    const double c = 0.03, sigma = 0.001;
    const int R = 4, T0 = 4000, n = 12000;
    rng_state = 99;
    td_steady *s = make(R, 0, 0.1 * T0 / 4); /* feed(): time 0.1 per sample */
    noise nz;
    noise_init(&nz, R, 0.5, sigma);
    double x[4];
    int64_t first = -1;
    for (int64_t i = 0; i < n; i++) {
        feed(s, i, i < T0 ? c * (2.0 - (double)i / T0) : c, &nz, x);
        td_steady_estimate e;
        td_steady_get(s, &e);
        if (e.steady_now && first < 0)
            first = i;
        if (i < T0)
            CHECK(!e.steady_now, "steady at sample %lld, still relaxing until %d: %s", (long long)i, T0, e.reason);
        /* steady: any transient left in the window is within the rule's 2 % of the mean */
        if (e.steady_now)
            CHECK(fabs(e.sxy_mean - c) <= 0.02 * c + 4 * e.sxy_err, "steady at %lld with mean %g +- %g, relaxed %g",
                  (long long)i, e.sxy_mean, e.sxy_err, c);
    }
    td_steady_estimate e;
    td_steady_get(s, &e);
    printf("relaxation: first steady at sample %lld (relaxed at %d); end mean %.5f +- %.5f\n", (long long)first, T0,
           e.sxy_mean, e.sxy_err);
    CHECK(first >= T0 && first <= 2 * T0 + 2 * e.block_samples,
          "first steady at sample %lld, expected after the relaxation (%d) and by the time the last half has "
          "relaxed (%d)", (long long)first, T0, 2 * T0);
    CHECK(e.steady_now, "not steady at the end: %s", e.reason);
    CHECK(fabs(e.sxy_mean - c) <= 4 * e.sxy_err, "end mean %g +- %g, expected %g", e.sxy_mean, e.sxy_err, c);
    free(nz.e);
    td_steady_free(s);
}

/* An exponential relaxation c + c exp(-t/tau) with a minimum time of tau: not steady while
   the transient at the start of the shortest window (the last half) is above 5 % of c; steady
   at the end with the relaxed mean. */
static void test_exponential(void)
{
    const double c = 0.03, tau = 800, sigma = 0.001;
    const int R = 4, n = 16000;
    rng_state = 98;
    td_steady *s = make(R, 0, 0.1 * tau);
    noise nz;
    noise_init(&nz, R, 0.5, sigma);
    double x[4];
    int64_t first = -1;
    for (int64_t i = 0; i < n; i++) {
        feed(s, i, c + c * exp(-(double)i / tau), &nz, x);
        td_steady_estimate e;
        td_steady_get(s, &e);
        if (e.steady_now && first < 0)
            first = i;
        double left = c * exp(-(double)i / (2 * tau));
        CHECK(!(e.steady_now && left > 0.05 * c), "steady at sample %lld with a transient of %.3g c left: %s",
              (long long)i, left / c, e.reason);
    }
    td_steady_estimate e;
    td_steady_get(s, &e);
    printf("exponential: first steady at sample %lld (t/tau %.1f); end mean %.5f +- %.5f\n", (long long)first,
           first / tau, e.sxy_mean, e.sxy_err);
    CHECK(e.steady_now, "not steady at the end: %s", e.reason);
    CHECK(fabs(e.sxy_mean - c) <= 4 * e.sxy_err + 1e-4, "end mean %g +- %g, expected %g", e.sxy_mean, e.sxy_err, c);
    free(nz.e);
    td_steady_free(s);
}

/* A ramp, the mean growing without end, is never steady after the minimum time (1000
   samples: the last half of any window then spans a rise of at least 0.005, 15 times what the
   rule allows at this noise). */
static void test_ramp(void)
{
    const int R = 4, n = 20000;
    rng_state = 5;
    td_steady *s = make(R, 0, 100);
    noise nz;
    noise_init(&nz, R, 0.5, 0.003);
    double x[4];
    int steady = 0;
    for (int64_t i = 0; i < n; i++) {
        feed(s, i, 0.01 + 1e-5 * (double)i, &nz, x);
        td_steady_estimate e;
        td_steady_get(s, &e);
        steady += e.steady_now;
    }
    td_steady_estimate e;
    td_steady_get(s, &e);
    printf("ramp: %s\n", e.reason);
    CHECK(steady == 0, "a ramp was steady at %d samples", steady);
    CHECK(e.drift > 0, "ramp drift %g", e.drift);
    free(nz.e);
    td_steady_free(s);
}

/* A step from c1 to c2 without a reset: after it (and the block it fell in) not steady until
   the window has (nearly) left it, and then with mean c2. With a reset at the step
   the estimate starts over at once: no samples, not steady, then steady at c2. */
static void test_step_change(void)
{
    const double c1 = 0.02, c2 = 0.05;
    const int R = 4, n0 = 4000, n = 16000;
    double x[4];
    for (int with_reset = 0; with_reset < 2; with_reset++) {
        rng_state = 31 + (uint64_t)with_reset;
        td_steady *s = make(R, 0, 0);
        noise nz;
        noise_init(&nz, R, 0.8, 0.01);
        int64_t again = -1;
        for (int64_t i = 0; i < n; i++) {
            if (i == n0 && with_reset) {
                td_steady_estimate b;
                td_steady_get(s, &b);
                CHECK(b.steady_now, "not steady before the step: %s", b.reason);
                td_steady_reset(s, 10 * i, 1e-3 * (double)i, 0.1 * (double)i);
                td_steady_get(s, &b);
                CHECK(!b.steady_now && b.samples == 0 && b.blocks == 0 && isnan(b.sxy_mean) && isnan(b.sxy_err),
                      "after a reset: steady %d samples %lld blocks %d mean %g", b.steady_now, (long long)b.samples,
                      b.blocks, b.sxy_mean);
                CHECK(b.since_step == 10 * i, "since_step %lld", (long long)b.since_step);
            }
            feed(s, i, i < n0 ? c1 : c2, &nz, x);
            td_steady_estimate e;
            td_steady_get(s, &e);
            /* the estimate covers complete blocks: without a reset the step shows within one */
            if (!with_reset && i < n0 + e.block_samples)
                continue;
            if (i > n0 && e.steady_now && again < 0)
                again = i;
            /* steady: the window holds at most a sliver of c1, within the rule's 2 % */
            if (i > n0 && e.steady_now)
                CHECK(fabs(e.sxy_mean - c2) < 0.02 * c2 + 5 * e.sxy_err, "steady at %lld with mean %g +- %g, not c2 %g",
                      (long long)i, e.sxy_mean, e.sxy_err, c2);
        }
        printf("step %s reset: steady again %lld samples after the step\n", with_reset ? "with" : "without",
               (long long)(again - n0));
        CHECK(again > n0, "never steady after the step (reset %d)", with_reset);
        free(nz.e);
        td_steady_free(s);
    }
}

/* min_strain and min_time: a constant is not steady before them, steady after. */
static void test_minimum_span(void)
{
    double x[2];
    for (int which = 0; which < 2; which++) {
        rng_state = 71;
        /* feed(): strain 1e-3 per sample, time 0.1 per sample: both reach 3 / 300 at sample 3000 */
        td_steady *s = which == 0 ? make(2, 3.0, 0) : make(2, 0, 300);
        noise nz;
        noise_init(&nz, 2, 0.5, 0.005);
        int64_t first = -1;
        for (int64_t i = 0; i < 6000; i++) {
            feed(s, i, 0.04, &nz, x);
            td_steady_estimate e;
            td_steady_get(s, &e);
            if (e.steady_now && first < 0)
                first = i;
            if (i < 3000)
                CHECK(!e.steady_now, "steady at sample %lld before the minimum %s", (long long)i,
                      which ? "time" : "strain");
        }
        CHECK(first >= 3000 && first < 3200, "first steady at %lld, the minimum is reached at 3000", (long long)first);
        free(nz.e);
        td_steady_free(s);
    }
}

/* No shear: mean zero. The floor of the scale makes it steady, with an error covering 0. */
static void test_zero_mean(void)
{
    rng_state = 4;
    td_steady *s = make(8, 0, 0);
    noise nz;
    noise_init(&nz, 8, 0.8, 0.02);
    double x[8];
    for (int64_t i = 0; i < 16000; i++)
        feed(s, i, 0.0, &nz, x);
    td_steady_estimate e;
    td_steady_get(s, &e);
    printf("zero mean: %g +- %g, %s\n", e.sxy_mean, e.sxy_err, e.reason);
    CHECK(e.steady_now, "a stationary zero-mean series is not steady: %s", e.reason);
    CHECK(fabs(e.sxy_mean) < 4 * e.sxy_err, "mean %g +- %g", e.sxy_mean, e.sxy_err);
    free(nz.e);
    td_steady_free(s);
}

/* The window mean is the plain mean of the window's samples (blocks and merges lose nothing),
   and the blocks stay between min_blocks and 4 min_blocks. */
static void test_window_mean_exact(void)
{
    rng_state = 8;
    const int R = 3, n = 5000;
    td_steady *s = make(R, 0, 0);
    double *ens = malloc(sizeof *ens * n);
    double x[3];
    for (int64_t i = 0; i < n; i++) {
        double m = 0;
        for (int r = 0; r < R; r++) {
            x[r] = 0.01 * (double)(r + 1) + 0.02 * gauss() + (i % 7 == 0 ? 0.01 : 0);
            m += x[r];
        }
        ens[i] = m / R;
        td_error err = {0};
        CHECK(td_steady_add(s, 10 * i, 1e-3 * (double)i, 0.1 * (double)i, x, &err) == TD_OK, "%s", err.msg);
        td_steady_estimate e;
        td_steady_get(s, &e);
        if (e.blocks == 0)
            continue;
        CHECK(e.blocks >= 10 && e.blocks < 40, "blocks %d", e.blocks);
        int64_t first = e.window_step / 10, count = (int64_t)e.blocks * e.block_samples;
        CHECK(first + count <= i + 1, "window %lld + %lld beyond sample %lld", (long long)first, (long long)count,
              (long long)i);
        double sum = 0;
        for (int64_t j = first; j < first + count; j++)
            sum += ens[j];
        CHECK(fabs(sum / (double)count - e.sxy_mean) < 1e-12, "window mean %.15g, samples' mean %.15g",
              e.sxy_mean, sum / (double)count);
    }
    free(ens);
    td_steady_free(s);
}

/* The flag is sticky: once steady now at some sample, steady stays true (with that sample's
   step, strain and time) while the series jumps and steady_now goes false and back; the mean
   follows the series all the same. td_steady_rearm clears the flag, keeping the samples, and
   it is set again at the next sample that is steady now; td_steady_reset clears everything. */
static void test_sticky(void)
{
    const double c1 = 0.02, c2 = 0.05;
    const int R = 4, n0 = 4000, n = 12000;
    double x[4];
    rng_state = 97;
    td_steady *s = make(R, 0, 0);
    noise nz;
    noise_init(&nz, R, 0.8, 0.01);
    int64_t first = -1, lost = 0, rearmed_at = -1, relatched = -1;
    for (int64_t i = 0; i < n; i++) {
        feed(s, i, i < n0 ? c1 : c2, &nz, x);
        td_steady_estimate e;
        td_steady_get(s, &e);
        if (e.steady_now && first < 0) {
            first = i;
            CHECK(e.steady && e.reached_step == 10 * i && e.reached_strain == 1e-3 * (double)i &&
                      e.reached_time == 0.1 * (double)i,
                  "reached at sample %lld: steady %d step %lld strain %g time %g", (long long)i, e.steady,
                  (long long)e.reached_step, e.reached_strain, e.reached_time);
        }
        if (first < 0)
            CHECK(!e.steady && e.reached_step == -1 && isnan(e.reached_strain),
                  "steady before it was ever steady now (sample %lld)", (long long)i);
        else if (rearmed_at < 0)
            CHECK(e.steady && e.reached_step == 10 * first, "sample %lld: steady %d reached_step %lld, "
                  "reached at %lld", (long long)i, e.steady, (long long)e.reached_step, (long long)(10 * first));
        if (first >= 0 && rearmed_at < 0 && !e.steady_now) {
            lost++;
            CHECK(strstr(e.reason, "steady since step") != NULL, "reason while lost: %s", e.reason);
        }
        /* the estimate keeps following the series: well after the jump its mean is c2's */
        if (i == n - 1)
            CHECK(fabs(e.sxy_mean - c2) < 0.1 * c2, "mean %g at the end, series at %g", e.sxy_mean, c2);
        if (i == 9000) {
            td_steady_rearm(s);
            rearmed_at = i;
            td_steady_get(s, &e);
            CHECK(!e.steady && e.reached_step == -1 && e.samples == i + 1 && e.blocks > 0,
                  "after rearm: steady %d reached %lld samples %lld blocks %d", e.steady,
                  (long long)e.reached_step, (long long)e.samples, e.blocks);
        } else if (rearmed_at >= 0 && relatched < 0 && e.steady) {
            relatched = i;
            CHECK(e.steady_now && e.reached_step == 10 * i, "relatched at %lld: now %d step %lld", (long long)i,
                  e.steady_now, (long long)e.reached_step);
        }
    }
    printf("sticky: steady at sample %lld, not steady now at %lld samples after, re-armed at %lld, steady again "
           "at %lld\n", (long long)first, (long long)lost, (long long)rearmed_at, (long long)relatched);
    CHECK(first >= 0 && first < n0, "never steady before the jump");
    CHECK(lost > 0, "steady_now never went false after the jump: the test shows nothing");
    CHECK(relatched > rearmed_at, "not steady again after the re-arm");
    td_steady_reset(s, 10 * n, 1e-3 * n, 0.1 * n);
    td_steady_estimate e;
    td_steady_get(s, &e);
    CHECK(!e.steady && !e.steady_now && e.reached_step == -1 && e.samples == 0, "after reset: steady %d",
          e.steady);
    free(nz.e);
    td_steady_free(s);
}

/* Bad input: a NaN or infinity is refused and changes nothing; bad configs and replica counts
   are refused with a message naming the field. */
static void test_bad_input(void)
{
    td_steady *s = make(2, 0, 0);
    double x[2] = {0.01, 0.02};
    td_error err = {0};
    for (int64_t i = 0; i < 100; i++)
        CHECK(td_steady_add(s, i, 0, 0, x, &err) == TD_OK, "%s", err.msg);
    td_steady_estimate a, b;
    td_steady_get(s, &a);
    double bad[][2] = {{NAN, 0.01}, {0.01, INFINITY}};
    for (int k = 0; k < 2; k++) {
        err.code = TD_OK;
        CHECK(td_steady_add(s, 100, 0, 0, bad[k], &err) == TD_ERR_INVALID, "a non-finite sxy was taken");
        CHECK(strstr(err.msg, "not finite") != NULL, "message '%s'", err.msg);
    }
    CHECK(td_steady_add(s, 100, NAN, 0, x, &err) == TD_ERR_INVALID, "a NaN strain was taken");
    td_steady_get(s, &b);
    CHECK(memcmp(&a, &b, sizeof a) == 0 || (a.samples == b.samples && a.sxy_mean == b.sxy_mean),
          "refused samples changed the estimate (%lld -> %lld samples)", (long long)a.samples, (long long)b.samples);
    td_steady_free(s);

    td_steady_config c;
    td_steady_config_default(&c);
    err.msg[0] = 0;
    CHECK(td_steady_create(&c, 0, &err) == NULL && strstr(err.msg, "replicas"), "0 replicas: '%s'", err.msg);
    c.min_blocks = 2;
    CHECK(td_steady_create(&c, 1, &err) == NULL && strstr(err.msg, "min_blocks"), "min_blocks 2: '%s'", err.msg);
    td_steady_config_default(&c);
    c.min_strain = -1;
    CHECK(td_steady_create(&c, 1, &err) == NULL && strstr(err.msg, "min_strain"), "min_strain -1: '%s'", err.msg);
    c.min_strain = NAN;
    CHECK(td_steady_config_check(&c, &err) == TD_ERR_INVALID, "min_strain NaN accepted");
}

int main(int argc, char **argv)
{
    static const check_test tests[] = {
        {"constant", test_constant},       {"replicas", test_replicas_shrink},
        {"relaxation", test_relaxation},   {"exponential", test_exponential}, {"ramp", test_ramp},
        {"step_change", test_step_change}, {"minimum_span", test_minimum_span},
        {"zero_mean", test_zero_mean},     {"window_mean", test_window_mean_exact},
        {"bad_input", test_bad_input},     {"sticky", test_sticky},
        {"coverage", test_coverage},       {"drift_coverage", test_drift_coverage},
        {"first_block", test_first_block}, {"reason_text", test_reason_text},
    };
    return check_run("steady", tests, sizeof tests / sizeof tests[0], argc, argv);
}
