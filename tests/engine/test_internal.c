/* White-box tests of engine shortcuts: each must give exactly what the plain
   method gives. */
#include "check.h"
#include "../../src/engine/fastmath.h"
#include "../../src/engine/rng.h"
#include "../../src/engine/sim_internal.h"

#include <math.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

/* The near-T1 edge list must find every T1 the full edge scan finds. */
static void test_t1_near_list(void)
{
    td_params p;
    td_params_default(&p);
    p.v = 1.5;
    p.shear_rate = 0.1;
    p.p0 = 3.8;
    td_lattice lat = {8, 8, 1.4, 3};
    td_error err;
    td_sim *a = td_sim_create(&lat, &p, &err), *b = td_sim_create(&lat, &p, &err);
    for (int k = 0; k < 3000; k++) {
        CHECK(td_sim_step(a, 1, &err) == TD_OK, "%s", err.msg);
        if (b->forces_valid)
            b->fbuf[b->fcur].near_complete = false; /* force the full scan */
        CHECK(td_sim_step(b, 1, &err) == TD_OK, "%s", err.msg);
    }
    CHECK(a->t1_count > 20, "need T1s to compare (got %lld)", (long long)a->t1_count);
    CHECK(a->t1_count == b->t1_count, "T1 counts %lld vs %lld", (long long)a->t1_count,
          (long long)b->t1_count);
    CHECK(memcmp(a->x, b->x, a->n_vertices * sizeof(double)) == 0 &&
              memcmp(a->y, b->y, a->n_vertices * sizeof(double)) == 0,
          "positions differ between near-list and full-scan T1 detection");
    td_sim_free(a);
    td_sim_free(b);
}

/* A k x k tissue (a failed creation is a failed check). */
static td_sim *square_sim(int k, uint64_t seed, const td_params *p)
{
    td_lattice lat = {k, k, 1.4, seed};
    td_error err;
    td_sim *s = td_sim_create(&lat, p, &err);
    CHECK(s != NULL, "%s", err.msg);
    return s;
}

/* Bytes of every topology array and of the positions, to compare before/after. */
static unsigned char *topology_bytes(const td_sim *s, size_t *n)
{
    size_t N = (size_t)s->n_cells, V = (size_t)s->n_vertices, E = (size_t)s->n_edges;
    size_t st = (size_t)s->stride;
    size_t sizes[] = {N * sizeof(int), N * st * sizeof(int), N * st * sizeof(int),
                      3 * V * sizeof(int), 3 * V * sizeof(int), 3 * V * sizeof(int),
                      2 * E * sizeof(int), 2 * E * sizeof(int), V * sizeof(double),
                      V * sizeof(double)};
    const void *src[] = {s->cell_nv, s->cell_v, s->cell_e, s->vnbr, s->vcell, s->vedge,
                         s->edge_v, s->edge_c, s->x, s->y};
    size_t total = 0;
    for (int k = 0; k < 10; k++)
        total += sizes[k];
    unsigned char *out = malloc(total), *w = out;
    for (int k = 0; k < 10; k++) {
        /* cell lists: only the entries in use (the tail of each row is free space) */
        if (k == 1 || k == 2) {
            memset(w, 0, sizes[k]);
            const int *l = src[k];
            for (size_t c = 0; c < N; c++)
                memcpy(w + c * st * sizeof(int), l + c * st, (size_t)s->cell_nv[c] * sizeof(int));
        } else {
            memcpy(w, src[k], sizes[k]);
        }
        w += sizes[k];
    }
    *n = total;
    return out;
}

/* A failed step undoes its T1s from the journal, newest first: after many T1s in one
   pass (neighbouring ones included), every topology array is back byte for byte. */
static void test_t1_journal(void)
{
    td_params p;
    td_params_default(&p);
    td_error err;
    td_sim *s = square_sim(12, 5, &p);
    if (!s)
        return;
    CHECK(td_sim_step(s, 50, &err) == TD_OK, "%s", err.msg);
    size_t n0, n1;
    unsigned char *before = topology_bytes(s, &n0);
    s->p.l_T1 = 0.8; /* most edges qualify: T1s next to T1s */
    td_t1_journal_clear(s);
    int done = td_t1_pass(s, NULL);
    printf("%d T1s in one pass\n", done);
    CHECK(done > 20 && s->n_journal == done, "%d T1s, %d in the journal", done, s->n_journal);
    CHECK(td_sim_check_topology(s, &err) == TD_OK, "after the T1s: %s", err.msg);
    td_t1_journal_undo(s);
    unsigned char *after = topology_bytes(s, &n1);
    CHECK(n0 == n1 && memcmp(before, after, n0) == 0, "topology not restored after %d T1s", done);
    CHECK(td_sim_check_topology(s, &err) == TD_OK, "after the undo: %s", err.msg);
    free(before);
    free(after);
    td_sim_free(s);
}

/*
 * The polarity noise of a large tissue comes in blocks, each from its own
 * generator: the increments must be N(0, 2 Dr dt) and the blocks independent
 * (a block that repeated another's stream would correlate fully with it).
 */
static void test_noise_blocks(void)
{
    td_params p;
    td_params_default(&p);
    p.Dr = 1.0;
    td_error err;
    td_sim *s = square_sim(40, 9, &p);
    if (!s)
        return;
    const int B = 64, N = s->n_cells;
    s->noise_block = B;
    double *before = malloc((size_t)N * sizeof(double)), *d = malloc((size_t)N * sizeof(double));
    double m1 = 0, m2 = 0, cross = 0;
    int steps = 20, ncross = 0;
    for (int k = 0; k < steps; k++) {
        memcpy(before, s->theta, (size_t)N * sizeof(double));
        CHECK(td_sim_step(s, 1, &err) == TD_OK, "%s", err.msg);
        for (int c = 0; c < N; c++) {
            double x = s->theta[c] - before[c];
            d[c] = x - TD_TWO_PI * floor((x + TD_PI) / TD_TWO_PI);
            m1 += d[c];
            m2 += d[c] * d[c];
        }
        for (int c = 0; c + B < N; c++, ncross++)
            cross += d[c] * d[c + B];
    }
    double n = (double)N * steps, var = 2.0 * p.Dr * p.dt;
    m1 /= n;
    m2 /= n;
    double corr = cross / ncross / var;
    CHECK(fabs(m1) < 5 * sqrt(var / n), "mean increment %g", m1);
    CHECK(fabs(m2 / var - 1) < 5 * sqrt(2.0 / n), "variance %g, expected %g", m2, var);
    CHECK(fabs(corr) < 5 / sqrt((double)ncross), "neighbouring blocks correlate: %g", corr);
    printf("%d blocks: variance ratio %.4f, block-to-block correlation %.4f (%d pairs)\n",
           (N + B - 1) / B, m2 / var, corr, ncross);
    free(before);
    free(d);
    td_sim_free(s);
}

static void test_sincos(void)
{
    double worst = 0;
    uint64_t st = 1;
    for (int i = 0; i < 2000000; i++) {
        st = st * 6364136223846793005ULL + 1442695040888963407ULL;
        double u = (double)(st >> 11) * 0x1.0p-53;
        double x = i < 1000000 ? (u - 0.5) * 2 * 3.2 : (u - 0.5) * 2e4;
        double s, c;
        td_sincos(x, &s, &c);
        worst = fmax(worst, fmax(fabs(s - sin(x)), fabs(c - cos(x))));
    }
    CHECK(worst < 1e-15, "td_sincos differs from libm by %g", worst);
    double s, c;
    td_sincos(0.0, &s, &c);
    CHECK(s == 0.0 && c == 1.0, "sincos(0) = %g, %g", s, c);
}

static void test_ziggurat(void)
{
    td_rng r;
    td_rng_seed(&r, 12345);
    td_ziggurat z;
    td_ziggurat_init(&z);
    const int n = 4000000;
    double m1 = 0, m2 = 0, m4 = 0;
    long tail3 = 0, tail4 = 0;
    for (int i = 0; i < n; i++) {
        double x = td_rng_normal_zig(&r, &z);
        m1 += x;
        m2 += x * x;
        m4 += x * x * x * x;
        tail3 += fabs(x) > 3.0;
        tail4 += fabs(x) > 3.9;
    }
    m1 /= n;
    m2 /= n;
    m4 /= n;
    CHECK(fabs(m1) < 5 * sqrt(1.0 / n), "mean %g", m1);
    CHECK(fabs(m2 - 1) < 5 * sqrt(2.0 / n), "variance %g", m2);
    CHECK(fabs(m4 - 3) < 5 * sqrt(96.0 / n), "fourth moment %g", m4);
    double p3 = 0.0026997960632601866, p4 = 9.6193e-05; /* P(|x| > 3), P(|x| > 3.9) */
    CHECK(fabs(tail3 - p3 * n) < 5 * sqrt(p3 * n), "P(|x|>3): %ld vs %g", tail3, p3 * n);
    CHECK(fabs(tail4 - p4 * n) < 5 * sqrt(p4 * n), "P(|x|>3.9) (the table's tail): %ld vs %g",
          tail4, p4 * n);
}

/* The full state as bytes that must match: positions, polarities, cell lists, counters. */
static bool same_state(td_sim *a, td_sim *b, const char *what)
{
    td_state sa, sb;
    td_error err;
    CHECK(td_sim_export_state(a, &sa, &err) == TD_OK, "%s", err.msg);
    CHECK(td_sim_export_state(b, &sb, &err) == TD_OK, "%s", err.msg);
    bool same = sa.n_cells == sb.n_cells && sa.n_cell_entries == sb.n_cell_entries &&
                sa.step == sb.step && sa.t1_count == sb.t1_count &&
                memcmp(&sa.gamma, &sb.gamma, sizeof sa.gamma) == 0 &&
                memcmp(sa.x, sb.x, sa.n_vertices * sizeof(double)) == 0 &&
                memcmp(sa.y, sb.y, sa.n_vertices * sizeof(double)) == 0 &&
                memcmp(sa.theta, sb.theta, sa.n_cells * sizeof(double)) == 0 &&
                memcmp(sa.cell_offsets, sb.cell_offsets, (sa.n_cells + 1) * sizeof(int)) == 0 &&
                memcmp(sa.cell_indices, sb.cell_indices, sa.n_cell_entries * sizeof(int)) == 0 &&
                memcmp(sa.rng_state, sb.rng_state, sizeof sa.rng_state) == 0;
    CHECK(same, "%s: states differ", what);
    td_observables oa, ob;
    CHECK(td_sim_measure(a, &oa, &err) == TD_OK && td_sim_measure(b, &ob, &err) == TD_OK, "%s",
          err.msg);
    CHECK(memcmp(&oa, &ob, sizeof oa) == 0, "%s: observables differ (sxy %.17g vs %.17g)", what,
          oa.sxy, ob.sxy);
    td_state_free(&sa);
    td_state_free(&sb);
    return same;
}

/*
 * Results identical for any thread count: a sheared active tissue with T1s
 * stepped on 1, 2 and 3 threads (3 does not divide the element counts
 * evenly) must give the same state bytes. The size threshold for threads is
 * lowered so that a 20 x 20 tissue takes the threaded passes (the test stays
 * fast under valgrind). Bad thread counts are refused with a message.
 */
static void test_threads(void)
{
    td_params p;
    td_params_default(&p);
    p.p0 = 3.85;
    p.v = 1.0;
    p.shear_rate = 0.2;
    td_sim *s[3];
    td_error err;
    for (int t = 0; t < 3; t++) {
        td_lattice lat = {20, 20, 1.4, 11};
        s[t] = td_sim_create(&lat, &p, &err);
        CHECK(s[t] != NULL, "%s", err.msg);
        if (!s[t])
            return;
        s[t]->threads_min_cells = 0;
        s[t]->noise_block = 64; /* the polarity noise in 7 blocks, in parallel */
        for (int b = 0; b < 2; b++)
            s[t]->fbuf[b].near_cap = 1; /* the near lists grow (the buffers are larger) */
        CHECK(td_sim_set_threads(s[t], t + 1, &err) == TD_OK, "%s", err.msg);
        CHECK(td_sim_threads(s[t]) == t + 1, "threads %d", td_sim_threads(s[t]));
    }
    for (int k = 0; k < 4; k++)
        for (int t = 0; t < 3; t++)
            CHECK(td_sim_step(s[t], 100, &err) == TD_OK, "%d threads: %s", t + 1, err.msg);
    td_view v;
    td_sim_view(s[0], &v);
    CHECK(td_sim_parts(s[2]) == 3 * TD_PARTS_PER_THREAD, "the threaded passes are not taken");
    CHECK(v.t1_count > 10, "needs T1s to compare (got %lld)", (long long)v.t1_count);
    printf("%lld T1s\n", (long long)v.t1_count);
    same_state(s[0], s[1], "1 vs 2 threads");
    same_state(s[0], s[2], "1 vs 3 threads");
    /* the observables: threaded, the cells' stresses are computed in parallel
       and summed in cell order */
    td_observables o[3];
    for (int t = 0; t < 3; t++)
        CHECK(td_sim_measure(s[t], &o[t], &err) == TD_OK, "%s", err.msg);
    CHECK(!memcmp(&o[0], &o[1], sizeof o[0]) && !memcmp(&o[0], &o[2], sizeof o[0]),
          "observables differ with the thread count (sxy %.17g, %.17g, %.17g)", o[0].sxy, o[1].sxy,
          o[2].sxy);
    /* the near-T1 list that the next step's T1 pass reads: the threaded parts
       copy it in parallel; the same pairs in the same order as one scan */
    const td_forces *f0 = &s[0]->fbuf[s[0]->fcur];
    CHECK(f0->near_complete && f0->n_near > 8, "near list: %d pairs (complete %d): too few to check "
          "its growth", f0->n_near, f0->near_complete);
    for (int t = 1; t < 3; t++) {
        const td_forces *ft = &s[t]->fbuf[s[t]->fcur];
        CHECK(ft->n_near == f0->n_near && ft->near_complete == f0->near_complete &&
                  !memcmp(ft->near, f0->near, 2 * (size_t)f0->n_near * sizeof(int)),
              "%d threads: near list differs (%d pairs, one thread %d)", t + 1, ft->n_near,
              f0->n_near);
    }
    /* changing the count mid-run changes nothing either */
    CHECK(td_sim_set_threads(s[1], 1, &err) == TD_OK, "%s", err.msg);
    CHECK(td_sim_set_threads(s[2], 2, &err) == TD_OK, "%s", err.msg);
    for (int t = 0; t < 3; t++)
        CHECK(td_sim_step(s[t], 20, &err) == TD_OK, "%s", err.msg);
    same_state(s[0], s[1], "after switching 2 -> 1 threads");
    same_state(s[0], s[2], "after switching 3 -> 2 threads");
    int bad[] = {0, -1, 257, 100000};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        err.msg[0] = 0;
        CHECK(td_sim_set_threads(s[0], bad[i], &err) == TD_ERR_INVALID, "threads %d accepted",
              bad[i]);
        CHECK(strstr(err.msg, "threads") != NULL, "message: %s", err.msg);
    }
    CHECK(td_sim_threads(s[0]) == 1, "a refused count must leave the sim as it was");
    for (int t = 0; t < 3; t++)
        td_sim_free(s[t]);
}

/*
 * The passes' AVX2 build (sim_internal.h, TD_PASS) does the same IEEE
 * operations as the baseline one: a sheared active tissue with T1s stepped on
 * each (one thread and the threaded passes; Euler and Heun) must give the same
 * state bytes and observables.
 */
static void test_avx2_path(void)
{
#if TD_HAVE_AVX2_PATH
    CHECK(td_cpu_has_avx2(), "this CPU has no AVX2: the AVX2 build of the passes cannot be "
                             "compared with the baseline one here");
    td_params p;
    td_params_default(&p);
    p.p0 = 3.85;
    p.v = 1.0;
    p.shear_rate = 0.2;
    for (int heun = 0; heun < 2; heun++) {
        td_sim *s[4];
        td_error err;
        p.integrator = heun ? TD_INTEGRATOR_HEUN : TD_INTEGRATOR_EULER;
        for (int k = 0; k < 4; k++) {
            td_lattice lat = {20, 20, 1.4, 11};
            s[k] = td_sim_create(&lat, &p, &err);
            CHECK(s[k] != NULL, "%s", err.msg);
            if (!s[k])
                return;
            CHECK(s[k]->avx2, "a sim on an AVX2 CPU must take the AVX2 build");
            s[k]->avx2 = k % 2 == 1; /* 0, 2: baseline; 1, 3: AVX2 */
            if (k >= 2) {
                s[k]->threads_min_cells = 0;
                CHECK(td_sim_set_threads(s[k], 2, &err) == TD_OK, "%s", err.msg);
            }
        }
        for (int k = 0; k < 4; k++)
            CHECK(td_sim_step(s[k], 400, &err) == TD_OK, "%s", err.msg);
        td_view v;
        td_sim_view(s[0], &v);
        CHECK(v.t1_count > 10, "needs T1s to compare (got %lld)", (long long)v.t1_count);
        printf("%s: %lld T1s\n", heun ? "heun" : "euler", (long long)v.t1_count);
        same_state(s[0], s[1], heun ? "Heun, baseline vs AVX2" : "baseline vs AVX2");
        same_state(s[0], s[3], heun ? "Heun, baseline vs AVX2, 2 threads"
                                    : "baseline vs AVX2, 2 threads");
        same_state(s[0], s[2], "baseline, 1 vs 2 threads");
        for (int k = 0; k < 4; k++)
            td_sim_free(s[k]);
    }
#else
    CHECK(!td_cpu_has_avx2(), "no AVX2 build here, yet the CPU check says it runs");
    printf("no AVX2 build of the passes on this architecture: one build, nothing to compare\n");
#endif
}

/* The near-T1 scans (blocks of NEAR_BLOCK lengths in the AVX2 build, edge by edge
   in the baseline one; serial, and threaded parts of any length) list exactly the
   edges shorter than the threshold, in edge order, as (a < b) pairs. */
static void test_near_scan(void)
{
    td_params p;
    td_params_default(&p);
    p.v = 1.0;
    td_error err;
    /* 10 x 14 cells: 420 edges, not a multiple of 8 (a short last block); 40 x 40 with
       2 threads: 64 parts of ~75 edges (full blocks, and a short one in each part) */
    const int rows[2] = {10, 40}, cols[2] = {14, 40};
    for (int size = 0; size < 2; size++) {
        td_lattice lat = {rows[size], cols[size], 1.4, 7};
        td_sim *s = td_sim_create(&lat, &p, &err);
        CHECK(s != NULL, "%s", err.msg);
        if (!s)
            return;
        if (size == 1) {
            s->threads_min_cells = 1;
            CHECK(td_sim_set_threads(s, 2, &err) == TD_OK, "%s", err.msg);
            CHECK(td_sim_parts(s) > 1, "the threaded passes are not taken");
        }
        CHECK(td_sim_step(s, 200, &err) == TD_OK, "%s", err.msg);
        int E = s->n_edges;
        td_forces *f = &s->fbuf[1 - s->fcur];
        td_box box = td_sim_box(s);
        int *want = malloc(2 * (size_t)E * sizeof(int));
        CHECK(want != NULL, "out of memory");
        if (!want)
            return;
        /* thresholds: none, the sim's own, and about half and most of the edges */
        double mean = 0;
        for (int e = 0; e < E; e++)
            mean += s->sc.len[e] / E;
        const double thresholds[] = {0.0, td_near_threshold(s), 0.5 * mean, mean, INFINITY};
        int shown = 0;
        for (int wide = 0; wide < 2; wide++) {
            if (wide && !td_cpu_has_avx2())
                continue;
            s->avx2 = wide;
            for (size_t t = 0; t < sizeof thresholds / sizeof thresholds[0]; t++) {
                double thr = thresholds[t];
                td_compute_forces(s, s->x, s->y, &box, f, s->area_new, s->perim_new, thr);
                int n = 0;
                for (int e = 0; e < E; e++)
                    if (s->sc.len[e] < thr) {
                        int a = s->edge_v[2 * e], b = s->edge_v[2 * e + 1];
                        want[2 * n] = a < b ? a : b;
                        want[2 * n + 1] = a < b ? b : a;
                        n++;
                    }
                if (t == 1)
                    shown = n;
                CHECK(f->near_complete && f->n_near == n &&
                          !memcmp(f->near, want, 2 * (size_t)n * sizeof(int)),
                      "%d x %d, %s build, threshold %g: near list of %d pairs (complete %d), "
                      "the edges below it: %d",
                      rows[size], cols[size], wide ? "AVX2" : "baseline", thr, f->n_near,
                      f->near_complete, n);
            }
        }
        /* the check means something only if some blocks have near edges and some not */
        CHECK(shown > 0 && shown < E / 8, "%d near edges at the sim's threshold", shown);
        free(want);
        td_sim_free(s);
    }
}

int main(int argc, char **argv)
{
    static const check_test tests[] = {{"t1_near_list", test_t1_near_list}, {"t1_journal", test_t1_journal},
                                       {"noise_blocks", test_noise_blocks}, {"sincos", test_sincos},
                                       {"ziggurat", test_ziggurat},         {"threads", test_threads},
                                       {"avx2_path", test_avx2_path},       {"near_scan", test_near_scan}};
    return check_run("engine internal", tests, sizeof tests / sizeof tests[0], argc, argv);
}
