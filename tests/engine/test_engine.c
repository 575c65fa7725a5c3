/* Physics and topology tests of the engine, run through its public API. */
#include "check.h"
#include "tissued/engine.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static const double HEX_AREA = 2.598076211353316; /* 3 sqrt(3) / 2 */
static const double HEX_Q = 3.722419436408964;    /* 6 / sqrt(HEX_AREA) */

static td_sim *make(int cols, int rows, double bidisp, uint64_t seed, const td_params *p)
{
    td_lattice lat = {cols, rows, bidisp, seed};
    td_error err;
    td_sim *s = td_sim_create(&lat, p, &err);
    if (!s) {
        fprintf(stderr, "create failed: %s\n", err.msg);
        exit(2);
    }
    return s;
}

/* A simple deterministic generator for the tests' own perturbations. */
static double test_rand(uint64_t *st)
{
    *st = *st * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(*st >> 11) * 0x1.0p-53;
}

static void test_hexagon(void)
{
    td_params p;
    td_params_default(&p);
    p.p0 = HEX_Q;
    td_sim *s = make(6, 6, 1.0, 1, &p);
    td_error err;
    td_observables o;
    CHECK(td_sim_measure(s, &o, &err) == TD_OK, "%s", err.msg);
    td_view v;
    td_sim_view(s, &v);
    double area_cell[36], per[36];
    td_cell_fields f = {area_cell, per, NULL, NULL, NULL, NULL, NULL};
    td_sim_cell_fields(s, &f, &err);
    for (int c = 0; c < 36; c++) {
        CHECK(fabs(area_cell[c] - HEX_AREA) < 1e-12, "cell %d area %.15g", c, area_cell[c]);
        CHECK(fabs(per[c] - 6.0) < 1e-12, "cell %d perimeter %.15g", c, per[c]);
        CHECK(fabs(v.A0[c] - HEX_AREA) < 1e-12, "A0 %.15g", v.A0[c]);
    }
    CHECK(fabs(o.shape_index - HEX_Q) < 1e-12, "q = %.15g", o.shape_index);
    CHECK(fabs(o.shape_index - 3.7224) < 1e-4, "q = %.6f vs 3.7224", o.shape_index);
    CHECK(fabs(v.Lx * v.Ly - o.area_sum) < 1e-9, "area sum");
    double fx[72], fy[72];
    td_sim_elastic_forces(s, fx, fy);
    double fmax = 0;
    for (int i = 0; i < 72; i++)
        fmax = fmax > hypot(fx[i], fy[i]) ? fmax : hypot(fx[i], fy[i]);
    CHECK(fmax < 1e-12, "hexagonal lattice at its targets has force %g", fmax);
    CHECK(fabs(o.energy) < 1e-20, "energy %g", o.energy);
    /* away from the target shape, the lattice is still in balance by symmetry */
    p.p0 = 3.9;
    CHECK(td_sim_set_params(s, &p, &err) == TD_OK, "%s", err.msg);
    td_sim_elastic_forces(s, fx, fy);
    fmax = 0;
    for (int i = 0; i < 72; i++)
        fmax = fmax > hypot(fx[i], fy[i]) ? fmax : hypot(fx[i], fy[i]);
    CHECK(fmax < 1e-12, "symmetric lattice force %g", fmax);
    CHECK(td_sim_check_topology(s, &err) == TD_OK, "%s", err.msg);
    td_sim_free(s);
}

/* Disorder a tissue, optionally shear it and move it across the boundary. */
static void disorder(td_sim *s, uint64_t *rs, double amp)
{
    td_view v;
    td_sim_view(s, &v);
    for (int i = 0; i < v.n_vertices; i++)
        td_sim_set_vertex(s, i, v.x[i] + amp * (test_rand(rs) - 0.5),
                          v.y[i] + amp * (test_rand(rs) - 0.5));
}

static void fd_case(double strain, double shift, uint64_t seed)
{
    td_params p;
    td_params_default(&p);
    p.p0 = 3.8;
    td_sim *s = make(4, 4, 1.4, seed, &p);
    uint64_t rs = seed * 977 + 3;
    if (strain != 0)
        td_sim_affine_shear(s, strain);
    td_sim_translate(s, shift, 0.37 * shift);
    disorder(s, &rs, 0.3);
    td_error err;
    CHECK(td_sim_check_topology(s, &err) == TD_OK, "%s", err.msg);
    td_view v;
    td_sim_view(s, &v);
    int V = v.n_vertices;
    double *fx = malloc(V * sizeof *fx), *fy = malloc(V * sizeof *fy);
    td_sim_elastic_forces(s, fx, fy);
    double fscale = 0, worst = 0;
    for (int i = 0; i < V; i++)
        fscale = fmax(fscale, hypot(fx[i], fy[i]));
    const double h = 1e-6;
    for (int i = 0; i < V; i++) {
        for (int d = 0; d < 2; d++) {
            td_sim_view(s, &v);
            double x0 = v.x[i], y0 = v.y[i];
            td_sim_set_vertex(s, i, x0 + (d == 0 ? h : 0), y0 + (d == 1 ? h : 0));
            double ep = td_sim_energy(s);
            td_sim_set_vertex(s, i, x0 - (d == 0 ? h : 0), y0 - (d == 1 ? h : 0));
            double em = td_sim_energy(s);
            td_sim_set_vertex(s, i, x0, y0);
            double fd = -(ep - em) / (2 * h);
            double an = d == 0 ? fx[i] : fy[i];
            worst = fmax(worst, fabs(fd - an) / fscale);
        }
    }
    CHECK(worst < 1e-6, "strain %g shift %g: force vs -dE/dr relative error %g", strain, shift,
          worst);
    CHECK(fscale > 0.01, "disordered tissue should have forces (max %g)", fscale);
    free(fx);
    free(fy);
    td_sim_free(s);
}

static void test_forces_fd(void)
{
    fd_case(0.0, 0.0, 1);
    fd_case(0.0, 2.5, 2);   /* wrapped across the periodic boundary */
    fd_case(0.31, 1.7, 3);  /* sheared, Lees-Edwards offset non-zero */
    fd_case(-2.77, 4.1, 4); /* large negative strain */
}

/* Count cells whose number of sides changed, for the T1 side-count test. */
static void side_counts(td_sim *s, int *out)
{
    td_view v;
    td_sim_view(s, &v);
    for (int c = 0; c < v.n_cells; c++) {
        const int *vl;
        out[c] = td_sim_cell_vertices(s, c, &vl);
    }
}

static void test_sheared_active_run(void)
{
    td_params p;
    td_params_default(&p);
    p.p0 = 3.85;
    p.v = 1.0;
    p.shear_rate = 0.05;
    td_sim *s = make(6, 6, 1.4, 7, &p);
    td_error err;
    td_view v;
    td_sim_view(s, &v);
    int N = v.n_cells;
    int *before = malloc(N * sizeof(int)), *after = malloc(N * sizeof(int));
    int64_t last_t1 = 0, single_t1_checked = 0;
    double box = v.Lx * v.Ly;
    for (int k = 0; k < 4000; k++) {
        side_counts(s, before);
        if (td_sim_step(s, 1, &err) != TD_OK) {
            CHECK(0, "step failed: %s", err.msg);
            break;
        }
        td_observables o;
        CHECK(td_sim_measure(s, &o, &err) == TD_OK, "%s", err.msg);
        CHECK(fabs(o.area_sum - box) < 1e-9 * box, "step %d: area sum %.15g vs box %.15g", k,
              o.area_sum, box);
        td_sim_view(s, &v);
        if (v.t1_count != last_t1) {
            CHECK(td_sim_check_topology(s, &err) == TD_OK, "after T1 at step %d: %s", k,
                  err.msg);
            if (v.t1_count == last_t1 + 1) {
                side_counts(s, after);
                int lost = 0, gained = 0, other = 0;
                for (int c = 0; c < N; c++) {
                    int d = after[c] - before[c];
                    if (d == -1)
                        lost++;
                    else if (d == 1)
                        gained++;
                    else if (d != 0)
                        other++;
                }
                CHECK(lost == 2 && gained == 2 && other == 0,
                      "T1 at step %d: %d cells lost, %d gained a side", k, lost, gained);
                single_t1_checked++;
            }
            last_t1 = v.t1_count;
        }
    }
    td_sim_view(s, &v);
    CHECK(v.t1_count > 10, "expected T1s in a sheared active run, got %lld",
          (long long)v.t1_count);
    CHECK(single_t1_checked > 5, "single-T1 steps checked: %lld", (long long)single_t1_checked);
    CHECK(fabs(v.gamma - 4000 * 0.01 * 0.05) < 1e-12, "strain %.15g", v.gamma);
    free(before);
    free(after);
    td_sim_free(s);
}

/* The test's own virial stress of one cell: -(1/A) sum_c F_c (outer) r_c. */
static void virial_cell(td_sim *s, int c, const td_params *p, double sig[2][2], double *area)
{
    td_view v;
    td_sim_view(s, &v);
    const int *vl;
    int m = td_sim_cell_vertices(s, c, &vl);
    double X[64], Y[64];
    X[0] = v.x[vl[0]];
    Y[0] = v.y[vl[0]];
    for (int i = 1; i < m; i++) {
        double dx = v.x[vl[i]] - v.x[vl[i - 1]], dy = v.y[vl[i]] - v.y[vl[i - 1]];
        if (dy > v.Ly / 2) { dy -= v.Ly; dx -= v.delta; }
        else if (dy < -v.Ly / 2) { dy += v.Ly; dx += v.delta; }
        while (dx > v.Lx / 2) dx -= v.Lx;
        while (dx < -v.Lx / 2) dx += v.Lx;
        X[i] = X[i - 1] + dx;
        Y[i] = Y[i - 1] + dy;
    }
    double A = 0, P = 0;
    for (int i = 0; i < m; i++) {
        int j = (i + 1) % m;
        A += 0.5 * (X[i] * Y[j] - X[j] * Y[i]);
        P += hypot(X[j] - X[i], Y[j] - Y[i]);
    }
    double pa = p->kA * (A - v.A0[c]), tp = p->kP * (P - v.P0[c]);
    memset(sig, 0, 4 * sizeof(double));
    for (int i = 0; i < m; i++) {
        int ip = (i + m - 1) % m, in = (i + 1) % m;
        double dAx = 0.5 * (Y[in] - Y[ip]), dAy = 0.5 * (X[ip] - X[in]);
        double lp = hypot(X[i] - X[ip], Y[i] - Y[ip]), ln = hypot(X[in] - X[i], Y[in] - Y[i]);
        double dPx = (X[i] - X[ip]) / lp - (X[in] - X[i]) / ln;
        double dPy = (Y[i] - Y[ip]) / lp - (Y[in] - Y[i]) / ln;
        double Fx = -pa * dAx - tp * dPx, Fy = -pa * dAy - tp * dPy;
        double r[2] = {X[i] - X[0], Y[i] - Y[0]}, F[2] = {Fx, Fy};
        for (int a = 0; a < 2; a++)
            for (int b = 0; b < 2; b++)
                sig[a][b] -= F[a] * r[b] / A;
    }
    *area = A;
}

static void test_stress(void)
{
    td_params p;
    td_params_default(&p);
    p.p0 = 3.6;
    p.v = 0;
    p.shear_rate = 0;
    td_sim *s = make(6, 6, 1.0, 3, &p);
    td_error err;
    td_observables o0, o1;
    CHECK(td_sim_measure(s, &o0, &err) == TD_OK, "%s", err.msg);
    CHECK(fabs(o0.sxy) < 1e-12, "unsheared regular lattice sxy = %g", o0.sxy);
    td_sim_affine_shear(s, 0.01);
    CHECK(td_sim_measure(s, &o1, &err) == TD_OK, "%s", err.msg);
    CHECK(o1.sxy > 1e-4, "solid p0 = 3.6 under positive shear: sxy = %g must be > 0", o1.sxy);
    CHECK(o1.sxy_aw > 1e-4, "area-weighted sxy = %g", o1.sxy_aw);

    /* disordered, sheared: the closed form equals the virial sum, which is symmetric */
    uint64_t rs = 11;
    disorder(s, &rs, 0.25);
    td_sim_affine_shear(s, 0.2);
    int N = 36;
    double sxy[36], sxx[36], syy[36];
    td_cell_fields f = {NULL, NULL, NULL, NULL, sxx, sxy, syy};
    td_sim_cell_fields(s, &f, &err);
    double mean = 0;
    for (int c = 0; c < N; c++) {
        double sig[2][2], A;
        virial_cell(s, c, &p, sig, &A);
        CHECK(fabs(sig[0][1] - sig[1][0]) < 1e-10, "cell %d virial asymmetric %g vs %g", c,
              sig[0][1], sig[1][0]);
        CHECK(fabs(sig[0][1] - sxy[c]) < 1e-10, "cell %d sxy %g vs virial %g", c, sxy[c],
              sig[0][1]);
        CHECK(fabs(sig[0][0] - sxx[c]) < 1e-10, "cell %d sxx", c);
        CHECK(fabs(sig[1][1] - syy[c]) < 1e-10, "cell %d syy", c);
        mean += sxy[c] / N;
    }
    CHECK(td_sim_measure(s, &o1, &err) == TD_OK, "%s", err.msg);
    CHECK(fabs(o1.sxy - mean) < 1e-12, "tissue sxy is the plain mean of cells");
    td_sim_free(s);
}

static void test_lees_edwards_invariance(void)
{
    td_params p;
    td_params_default(&p);
    td_sim *s = make(6, 6, 1.4, 5, &p);
    uint64_t rs = 99;
    td_sim_affine_shear(s, 0.23);
    disorder(s, &rs, 0.3);
    td_view v;
    td_sim_view(s, &v);
    int V = v.n_vertices;
    double E0 = td_sim_energy(s);
    double *f0x = malloc(V * sizeof(double)), *f0y = malloc(V * sizeof(double));
    double *f1x = malloc(V * sizeof(double)), *f1y = malloc(V * sizeof(double));
    td_sim_elastic_forces(s, f0x, f0y);
    td_sim_translate(s, 3.3, 4.9); /* crosses both boundaries */
    double E1 = td_sim_energy(s);
    td_sim_elastic_forces(s, f1x, f1y);
    double df = 0;
    for (int i = 0; i < V; i++)
        df = fmax(df, hypot(f1x[i] - f0x[i], f1y[i] - f0y[i]));
    CHECK(fabs(E1 - E0) < 1e-9 * fabs(E0), "translation changed energy %.15g -> %.15g", E0, E1);
    CHECK(df < 1e-9, "translation changed forces by %g", df);
    td_sim_view(s, &v);
    td_sim_set_strain(s, v.gamma + v.Lx / v.Ly); /* one whole offset period */
    double E2 = td_sim_energy(s);
    td_sim_elastic_forces(s, f1x, f1y);
    df = 0;
    for (int i = 0; i < V; i++)
        df = fmax(df, hypot(f1x[i] - f0x[i], f1y[i] - f0y[i]));
    CHECK(fabs(E2 - E0) < 1e-9 * fabs(E0), "strain period changed energy %.15g -> %.15g", E0,
          E2);
    CHECK(df < 1e-9, "strain period changed forces by %g", df);
    td_sim_set_strain(s, v.gamma + 7 * v.Lx / v.Ly);
    CHECK(fabs(td_sim_energy(s) - E0) < 1e-9 * fabs(E0), "7 periods");
    free(f0x);
    free(f0y);
    free(f1x);
    free(f1y);
    td_sim_free(s);
}

static td_sim *run_active(uint64_t seed, int64_t steps)
{
    td_params p;
    td_params_default(&p);
    p.v = 0.8;
    p.shear_rate = 0.02;
    td_sim *s = make(6, 6, 1.4, seed, &p);
    td_error err;
    CHECK(td_sim_step(s, steps, &err) == TD_OK, "%s", err.msg);
    return s;
}

static bool same_positions(td_sim *a, td_sim *b)
{
    td_view va, vb;
    td_sim_view(a, &va);
    td_sim_view(b, &vb);
    return va.n_vertices == vb.n_vertices &&
           memcmp(va.x, vb.x, va.n_vertices * sizeof(double)) == 0 &&
           memcmp(va.y, vb.y, va.n_vertices * sizeof(double)) == 0 &&
           memcmp(va.theta, vb.theta, va.n_cells * sizeof(double)) == 0 &&
           va.t1_count == vb.t1_count;
}

static void test_determinism(void)
{
    td_sim *a = run_active(42, 1500), *b = run_active(42, 1500), *c = run_active(43, 1500);
    CHECK(same_positions(a, b), "same seed must give bit-identical states");
    CHECK(!same_positions(a, c), "different seeds must differ");
    td_view v;
    td_sim_view(a, &v);
    CHECK(v.t1_count > 0, "the determinism run should include T1s (got %lld)",
          (long long)v.t1_count);
    td_sim_free(a);
    td_sim_free(b);
    td_sim_free(c);
}

static void test_state_roundtrip(void)
{
    td_sim *a = run_active(9, 700);
    td_error err;
    td_state st;
    CHECK(td_sim_export_state(a, &st, &err) == TD_OK, "%s", err.msg);
    td_sim *b = td_sim_from_state(&st, &err);
    CHECK(b != NULL, "%s", err.msg);
    if (b) {
        CHECK(td_sim_step(a, 800, &err) == TD_OK, "%s", err.msg);
        CHECK(td_sim_step(b, 800, &err) == TD_OK, "%s", err.msg);
        CHECK(same_positions(a, b), "restored state must continue bit-for-bit");
        td_observables oa, ob;
        td_sim_measure(a, &oa, &err);
        td_sim_measure(b, &ob, &err);
        CHECK(memcmp(&oa, &ob, sizeof oa) == 0, "observables differ after restore");
        td_sim_free(b);
    }
    /* corrupt states are refused */
    st.cell_indices[5] = st.n_vertices + 3;
    CHECK(td_sim_from_state(&st, &err) == NULL && err.code == TD_ERR_STATE,
          "bad vertex index accepted");
    st.cell_indices[5] = st.cell_indices[6];
    CHECK(td_sim_from_state(&st, &err) == NULL, "duplicate vertex accepted");
    td_state_free(&st);
    td_sim_free(a);
}

static void test_blowup(void)
{
    td_params p;
    td_params_default(&p);
    p.dt = 1.0;
    p.v = 50;
    td_sim *s = make(4, 4, 1.4, 1, &p);
    td_error err;
    td_status st = td_sim_step(s, 100, &err);
    CHECK(st == TD_ERR_UNSTABLE, "dt = 1, v = 50 must be detected (got %d)", st);
    CHECK(strstr(err.msg, "dt") && strstr(err.msg, "step 1"), "message: %s", err.msg);
    td_observables o;
    CHECK(td_sim_measure(s, &o, &err) == TD_OK, "last good state measurable: %s", err.msg);
    CHECK(isfinite(o.sxy) && isfinite(o.energy), "no NaN in the last good state");
    CHECK(td_sim_check_topology(s, &err) == TD_OK, "%s", err.msg);
    /* steering out of it: a sane dt continues from the kept state */
    p.dt = 0.01;
    p.v = 0.5;
    CHECK(td_sim_set_params(s, &p, &err) == TD_OK, "%s", err.msg);
    CHECK(td_sim_step(s, 200, &err) == TD_OK, "after fixing dt: %s", err.msg);
    td_sim_free(s);

    /* a cell sheared past half the box is named as such (not a dt problem) */
    td_params_default(&p);
    p.v = 0;
    p.shear_rate = 100; /* strain 1 per step */
    p.max_move_fraction = 100;
    s = make(4, 4, 1.4, 1, &p);
    st = td_sim_step(s, 100, &err);
    CHECK(st == TD_ERR_UNSTABLE && strstr(err.msg, "half the box"), "%d: %s", st, err.msg);
    CHECK(td_sim_check_topology(s, &err) == TD_OK, "last good state kept: %s", err.msg);
    td_sim_free(s);

    /* sub-stepping rescues a step that is too large, and costs more steps */
    td_params_default(&p);
    p.dt = 0.2;
    p.v = 1.0;
    p.max_substeps = 50;
    s = make(4, 4, 1.4, 2, &p);
    CHECK(td_sim_step(s, 50, &err) == TD_OK, "sub-stepping should rescue: %s", err.msg);
    td_view v;
    td_sim_view(s, &v);
    CHECK(fabs(v.time - 10.0) < 1e-9 && v.step == 50, "time %g step %lld", v.time,
          (long long)v.step);
    td_sim_free(s);
}

static void test_params(void)
{
    td_params p;
    td_params_default(&p);
    td_error err;
    CHECK(td_params_validate(&p, &err) == TD_OK, "defaults valid: %s", err.msg);
    CHECK(fabs(p.p0 - 3.9) < 1e-15 && fabs(p.v - 0.12) < 1e-15 && fabs(p.kA - 0.5) < 1e-15 &&
              fabs(p.shear_rate - 7.36e-5) < 1e-20 && fabs(p.dt - 0.01) < 1e-15 &&
              fabs(p.l_T1 - 0.07) < 1e-15 && fabs(p.Dr - 0.5) < 1e-15,
          "Table I defaults");
    td_params q = p;
    q.dt = -1;
    CHECK(td_params_validate(&q, &err) == TD_ERR_INVALID && strstr(err.msg, "dt"), "%s",
          err.msg);
    q = p;
    q.v = NAN;
    CHECK(td_params_validate(&q, &err) == TD_ERR_INVALID && strstr(err.msg, "v:"), "%s",
          err.msg);
    q = p;
    q.t1_new_length = 0.05;
    CHECK(td_params_validate(&q, &err) == TD_ERR_INVALID && strstr(err.msg, "flip"), "%s",
          err.msg);
    td_sim *s = make(4, 4, 1.4, 1, &p);
    q = p;
    q.kA = -3;
    CHECK(td_sim_set_params(s, &q, &err) == TD_ERR_INVALID, "negative kA accepted");
    td_params now;
    td_sim_get_params(s, &now);
    CHECK(memcmp(&now, &p, sizeof p) == 0, "failed set must change nothing");
    td_lattice bad = {4, 3, 1.4, 1};
    CHECK(td_sim_create(&bad, &p, &err) == NULL && strstr(err.msg, "even"), "%s", err.msg);
    /* the fixed rows' ranges come from the parameter table (bidispersity [1, 10], seed up to
       2^53), at the table's edges and beyond them */
    const struct { double b; uint64_t seed; const char *why; } fixed[] = {
        {0.999, 1, "bidispersity: must be >= 1"}, {10.001, 1, "bidispersity: must be <= 10"},
        {NAN, 1, "bidispersity: must be a finite"}, {1.4, (1ull << 53) + 2, "seed: must be <="},
        {1.0, 1, NULL}, {10.0, 1ull << 53, NULL}};
    for (size_t i = 0; i < sizeof fixed / sizeof fixed[0]; i++) {
        td_lattice lat = {4, 4, fixed[i].b, fixed[i].seed};
        td_error e = {0};
        td_sim *t = td_sim_create(&lat, &p, &e);
        if (fixed[i].why)
            CHECK(!t && e.code == TD_ERR_INVALID && strstr(e.msg, fixed[i].why), "%g %llu: %s",
                  fixed[i].b, (unsigned long long)fixed[i].seed, e.msg);
        else
            CHECK(t != NULL, "%g %llu refused: %s", fixed[i].b, (unsigned long long)fixed[i].seed,
                  e.msg);
        td_sim_free(t);
    }
    td_sim_free(s);
}

static void test_prepare(void)
{
    td_params p;
    td_params_default(&p);
    td_sim *s = make(6, 6, 1.4, 4, &p);
    td_prepare prep;
    td_prepare_default(&prep);
    td_error err;
    int64_t t1 = -1;
    CHECK(td_sim_prepare(s, &prep, &t1, &err) == TD_OK, "%s", err.msg);
    td_view v;
    td_sim_view(s, &v);
    CHECK(v.step == 0 && v.time == 0 && v.gamma == 0 && v.t1_count == 0,
          "preparation resets the clock");
    CHECK(t1 > 0, "randomisation at v = 4 should cause T1s (got %lld)", (long long)t1);
    td_params now;
    td_sim_get_params(s, &now);
    CHECK(memcmp(&now, &p, sizeof p) == 0, "preparation restores the parameters");
    CHECK(td_sim_check_topology(s, &err) == TD_OK, "%s", err.msg);
    td_observables o;
    td_sim_measure(s, &o, &err);
    CHECK(o.shape_index > 3.75, "randomised tissue q = %g", o.shape_index);
    td_sim_free(s);
}

/* Final positions of a deterministic sheared relaxation run to time 2 at dt. */
static void relax_positions(double dt, td_integrator integ, double *x, double *y, int *nv)
{
    td_params p;
    td_params_default(&p);
    p.v = 0;
    p.p0 = 3.65;
    p.shear_rate = 1e-2;
    p.dt = dt;
    p.integrator = integ;
    td_sim *s = make(4, 4, 1.4, 8, &p);
    uint64_t rs = 5;
    disorder(s, &rs, 0.1);
    td_error err;
    CHECK(td_sim_step(s, (int64_t)llround(2.0 / dt), &err) == TD_OK, "%s", err.msg);
    td_view v;
    td_sim_view(s, &v);
    CHECK(v.t1_count == 0, "the convergence run must stay smooth (no T1)");
    memcpy(x, v.x, sizeof(double) * (size_t)v.n_vertices);
    memcpy(y, v.y, sizeof(double) * (size_t)v.n_vertices);
    *nv = v.n_vertices;
    td_sim_free(s);
}

static double rms_distance(const double *x, const double *y, const double *rx, const double *ry,
                           int n)
{
    double sum = 0;
    for (int i = 0; i < n; i++) {
        double dx = x[i] - rx[i], dy = y[i] - ry[i];
        dx -= 4 * sqrt(3.0) * round(dx / (4 * sqrt(3.0))); /* 4 x 4 box: Lx = 4 sqrt 3, Ly = 6 */
        dy -= 6.0 * round(dy / 6.0);
        sum += dx * dx + dy * dy;
    }
    return sqrt(sum / n);
}

static void test_heun(void)
{
    /* The order of each integrator from the ratio of its errors at dt and dt/2, against a
       fine Heun reference: Euler is first order (ratio 2), Heun second order (ratio 4). */
    enum { NV = 32 };
    double rx[NV], ry[NV], x[NV], y[NV];
    int nv;
    relax_positions(0.0003125, TD_INTEGRATOR_HEUN, rx, ry, &nv);
    CHECK(nv == NV, "%d vertices", nv);
    const td_integrator integ[2] = {TD_INTEGRATOR_EULER, TD_INTEGRATOR_HEUN};
    const double order[2] = {1, 2};
    for (int k = 0; k < 2; k++) {
        double e[2];
        for (int h = 0; h < 2; h++) {
            relax_positions(h == 0 ? 0.005 : 0.0025, integ[k], x, y, &nv);
            e[h] = rms_distance(x, y, rx, ry, nv);
        }
        double ratio = e[0] / e[1], expect = pow(2.0, order[k]);
        CHECK(fabs(ratio / expect - 1) < 0.15, "%s: error ratio dt/(dt/2) = %g (errors %g, %g), "
              "order %g expects %g", k ? "heun" : "euler", ratio, e[0], e[1], order[k], expect);
    }

    /* the predictor is an Euler step and is held to the same move guard */
    td_params p;
    td_params_default(&p);
    p.integrator = TD_INTEGRATOR_HEUN;
    p.dt = 0.5;
    p.v = 0;
    td_sim *s = make(4, 4, 1.4, 8, &p);
    uint64_t rs = 7;
    disorder(s, &rs, 0.3);
    td_error err;
    td_status st = td_sim_step(s, 20, &err);
    CHECK(st == TD_ERR_UNSTABLE && strstr(err.msg, "would move"),
          "Heun with a too-large predictor move must be refused: %d %s", st, err.msg);
    td_sim_free(s);
}

/* At p0 = 5.5 a cell of the paper's preparation shrinks to nothing within t ~ 0.3
   (a sliver no T1 reaches):
   a collapse of the tissue, not of the time step. It must be reported as such,
   and a 5x smaller dt must fail at the same time (the physics, not dt). */
static void test_collapse(void)
{
    double t_fail[2];
    const double dts[2] = {0.01, 0.002};
    for (int k = 0; k < 2; k++) {
        td_params p;
        td_params_default(&p);
        p.p0 = 5.5;
        p.v = 0;
        p.shear_rate = 0;
        p.dt = dts[k];
        p.max_substeps = 10;
        td_sim *s = make(10, 10, 1.4, 1, &p);
        td_error err;
        td_prepare prep;
        td_prepare_default(&prep); /* the paper's: v = 4 from the lattice */
        td_status st = td_sim_prepare(s, &prep, NULL, &err);
        td_view v;
        td_sim_view(s, &v);
        t_fail[k] = v.time;
        CHECK(st == TD_ERR_UNSTABLE && strstr(err.msg, "collapsed") && strstr(err.msg, "not dt"),
              "dt = %g: %d: %s", p.dt, st, err.msg);
        td_observables o;
        CHECK(td_sim_measure(s, &o, &err) == TD_OK && o.min_area > 0,
              "last good state kept: %s", err.msg);
        td_sim_free(s);
    }
    CHECK(t_fail[0] > 0 && fabs(t_fail[1] - t_fail[0]) < 0.1 * t_fail[0],
          "collapse time independent of dt: %g (dt 0.01) vs %g (dt 0.002)", t_fail[0], t_fail[1]);
}

/* Passive tissue under an affine shear: the area-weighted stress times the box area is the
   strain derivative of the energy, Lx Ly sigma_xy_aw = dE/dgamma (central difference). The
   stress is computed from forces and positions, the energy from areas and perimeters: two
   independent routes, so a sign, factor or Lees-Edwards slip in either shows here. */
static void test_stress_energy(void)
{
    td_params p;
    td_params_default(&p);
    p.v = 0;
    p.shear_rate = 0;
    const double p0s[2] = {3.6, 3.95}; /* a solid and a soft tissue */
    for (int k = 0; k < 2; k++) {
        p.p0 = p0s[k];
        td_sim *s = make(6, 6, 1.4, 4 + (uint64_t)k, &p);
        uint64_t rs = 17 + (uint64_t)k;
        disorder(s, &rs, 0.2);
        td_sim_affine_shear(s, 0.13); /* away from gamma = 0: the offset delta is in play */
        td_view v;
        td_sim_view(s, &v);
        td_observables o;
        td_error err;
        CHECK(td_sim_measure(s, &o, &err) == TD_OK, "%s", err.msg);
        const double h = 1e-5;
        td_sim_affine_shear(s, h);
        double ep = td_sim_energy(s);
        td_sim_affine_shear(s, -2 * h);
        double em = td_sim_energy(s);
        td_sim_affine_shear(s, h);
        double dE = (ep - em) / (2 * h);
        double lhs = v.Lx * v.Ly * o.sxy_aw;
        CHECK(fabs(dE) > 1e-3, "p0 = %g: dE/dgamma = %g should not vanish here", p.p0, dE);
        CHECK(fabs(lhs - dE) < 1e-6 * fmax(1.0, fabs(dE)),
              "p0 = %g: Lx Ly sxy_aw = %.12g, dE/dgamma = %.12g", p.p0, lhs, dE);
        td_sim_free(s);
    }
}

/* One T1 made on purpose: shorten one edge of the regular lattice below l_T1, take one tiny
   step. The new edge joins the same two vertex indices, has length t1_new_length, is
   perpendicular to the old edge and centred on its midpoint. */
static void test_t1_geometry(void)
{
    td_params p;
    td_params_default(&p);
    p.v = 0;
    p.shear_rate = 0;
    p.dt = 1e-7; /* the step's motion is ~1e-7: the T1's geometry is what is measured */
    td_sim *s = make(4, 4, 1.0, 1, &p);
    td_view v;
    td_sim_view(s, &v);
    int a = 5, b = v.vertex_neighbors[3 * a];
    double ax = v.x[a], ay = v.y[a];
    double dx = v.x[b] - ax, dy = v.y[b] - ay;
    dx -= v.Lx * round(dx / v.Lx); /* no shear: plain minimum image */
    dy -= v.Ly * round(dy / v.Ly);
    double len = hypot(dx, dy), ux = dx / len, uy = dy / len;
    double mx = ax + 0.5 * dx, my = ay + 0.5 * dy;
    double half = 0.5 * 0.5 * p.l_T1; /* new old-edge length: l_T1 / 2 */
    td_sim_set_vertex(s, a, mx - half * ux, my - half * uy);
    td_sim_set_vertex(s, b, mx + half * ux, my + half * uy);
    td_error err;
    CHECK(td_sim_step(s, 1, &err) == TD_OK, "%s", err.msg);
    td_sim_view(s, &v);
    CHECK(v.t1_count == 1, "one T1 expected, got %lld", (long long)v.t1_count);
    CHECK(td_sim_check_topology(s, &err) == TD_OK, "%s", err.msg);
    bool joined = false;
    for (int k = 0; k < 3; k++)
        joined |= v.vertex_neighbors[3 * a + k] == b;
    CHECK(joined, "a and b stay neighbours across the new edge");
    double nx = v.x[b] - v.x[a], ny = v.y[b] - v.y[a];
    nx -= v.Lx * round(nx / v.Lx);
    ny -= v.Ly * round(ny / v.Ly);
    double nlen = hypot(nx, ny);
    CHECK(fabs(nlen - p.t1_new_length) < 1e-5, "new edge length %.9g, t1_new_length %g", nlen,
          p.t1_new_length);
    CHECK(fabs((nx * ux + ny * uy) / nlen) < 1e-5, "new edge not perpendicular: cos = %g",
          (nx * ux + ny * uy) / nlen);
    double cx = v.x[a] + 0.5 * nx - mx, cy = v.y[a] + 0.5 * ny - my;
    cx -= v.Lx * round(cx / v.Lx);
    cy -= v.Ly * round(cy / v.Ly);
    CHECK(hypot(cx, cy) < 1e-5, "new edge centred %g from the old midpoint", hypot(cx, cy));
    td_sim_free(s);
}

/*
 * A pinned reference trajectory: a few numbers of a short active, sheared run with T1s,
 * recorded once. It fails when anything changes the numbers: the use of the random
 * generator, the order of a summation, the T1 order, a default. Such a change may be
 * right (a faster summation order); then look at why the numbers moved, and re-pin:
 *     build/tests/engine/test_engine pinned --print
 * prints the new PINNED lines to paste here, with the commit that changed them named in
 * the comment below.
 * Pinned at: the parameter table commit (engine of 040c49b, summation per edge).
 */
static const double PINNED[] = {
    1390.0553688126968, 1003.633298002477, 1.3559482256964455, 0.0052824815679378447,
    0.020815536338266348, 14,
};

static void pinned_values(double out[6])
{
    td_params p;
    td_params_default(&p);
    p.v = 0.8;
    p.shear_rate = 0.02;
    td_sim *s = make(6, 6, 1.4, 11, &p);
    td_error err;
    CHECK(td_sim_step(s, 1500, &err) == TD_OK, "%s", err.msg);
    td_view v;
    td_sim_view(s, &v);
    double sx = 0, sy = 0, st = 0;
    for (int i = 0; i < v.n_vertices; i++) {
        sx += v.x[i] * (1 + i % 7);
        sy += v.y[i] * (1 + i % 5);
    }
    for (int c = 0; c < v.n_cells; c++)
        st += v.theta[c];
    td_observables o;
    CHECK(td_sim_measure(s, &o, &err) == TD_OK, "%s", err.msg);
    double vals[6] = {sx, sy, st, o.energy, o.sxy, (double)v.t1_count};
    memcpy(out, vals, sizeof vals);
    td_sim_free(s);
}

static bool print_pinned;

static void test_pinned(void)
{
    double got[6];
    pinned_values(got);
    if (print_pinned) {
        printf("static const double PINNED[] = {\n   ");
        for (int i = 0; i < 6; i++)
            printf(" %.17g,", got[i]);
        printf("\n};\n");
    }
    static const char *names[6] = {"weighted sum x", "weighted sum y", "sum theta", "energy",
                                   "sxy", "t1_count"};
    for (int i = 0; i < 6; i++)
        CHECK(fabs(got[i] - PINNED[i]) <= 1e-12 * fmax(1.0, fabs(PINNED[i])),
              "%s: %.17g, pinned %.17g (re-pin with `test_engine pinned --print` if the change "
              "is meant)",
              names[i], got[i], PINNED[i]);
    CHECK(PINNED[5] > 0, "the pinned run must include T1s");
}

/* Brownian vertex dynamics: with no elastic forces (kA = kP = 0), no motility and no shear,
   each vertex coordinate is a free random walk, so its mean-square displacement over a time
   t is 2 D t with D = vertex_temperature / zeta. 10 windows x 512 vertices x 2 coordinates
   give the mean to 1.4% (one sigma); it is checked to 6%. A kick too large for the move
   guard is an instability that names vertex_temperature. */
static void test_vertex_noise(void)
{
    td_params p;
    td_params_default(&p);
    p.kA = 0;
    p.kP = 0;
    p.v = 0;
    p.shear_rate = 0;
    p.l_T1 = 1e-3; /* free walkers: no T1 should move them */
    p.t1_new_length = 2e-3;
    p.max_move_fraction = 100; /* a guard of 0.1, far above the kicks (~0.006) */
    p.zeta = 2.0;
    p.vertex_temperature = 4e-3; /* D = 2e-3 */
    const double D = p.vertex_temperature / p.zeta, window = 1.0;
    td_sim *s = make(16, 16, 1.0, 21, &p);
    td_view v;
    td_sim_view(s, &v);
    int V = v.n_vertices;
    double *x0 = malloc(sizeof(double) * (size_t)V), *y0 = malloc(sizeof(double) * (size_t)V);
    double sum = 0;
    int samples = 0;
    td_error err;
    for (int w = 0; w < 10; w++) {
        td_sim_view(s, &v);
        memcpy(x0, v.x, sizeof(double) * (size_t)V);
        memcpy(y0, v.y, sizeof(double) * (size_t)V);
        CHECK(td_sim_step(s, (int64_t)llround(window / p.dt), &err) == TD_OK, "%s", err.msg);
        td_sim_view(s, &v);
        for (int i = 0; i < V; i++) {
            double dx = v.x[i] - x0[i], dy = v.y[i] - y0[i];
            dx -= v.Lx * round(dx / v.Lx);
            dy -= v.Ly * round(dy / v.Ly);
            sum += dx * dx + dy * dy;
            samples += 2;
        }
    }
    double msd = sum / samples;
    CHECK(fabs(msd / (2 * D * window) - 1) < 0.06, "per-coordinate MSD %g over t = %g, 2 D t = %g",
          msd, window, 2 * D * window);
    CHECK(v.t1_count == 0, "free walkers had %lld T1s", (long long)v.t1_count);
    free(x0);
    free(y0);
    td_sim_free(s);

    /* at zero temperature the same run does not move at all (and draws nothing) */
    p.vertex_temperature = 0;
    s = make(4, 4, 1.0, 21, &p);
    td_sim_view(s, &v);
    double x1 = v.x[3];
    CHECK(td_sim_step(s, 10, &err) == TD_OK, "%s", err.msg);
    td_sim_view(s, &v);
    CHECK(v.x[3] == x1, "no forces, no noise: vertex moved from %.17g to %.17g", x1, v.x[3]);
    td_sim_free(s);

    p.vertex_temperature = 50; /* kicks of ~0.7 against a guard of 0.5 l_T1 */
    p.l_T1 = 0.07;
    p.t1_new_length = 0.105;
    p.max_move_fraction = 0.5;
    s = make(4, 4, 1.0, 21, &p);
    td_status st = td_sim_step(s, 1, &err);
    CHECK(st == TD_ERR_UNSTABLE && strstr(err.msg, "vertex_temperature"), "%d %s", st, err.msg);
    td_sim_view(s, &v);
    CHECK(v.step == 0 && v.x[3] == x1, "a refused kick leaves the state as it was");
    td_sim_free(s);
}

typedef struct {
    const char *name;
    void (*fn)(void);
} test_case;

static const test_case TESTS[] = {
    {"hexagon", test_hexagon},
    {"forces_fd", test_forces_fd},
    {"sheared_active_run", test_sheared_active_run},
    {"stress", test_stress},
    {"lees_edwards", test_lees_edwards_invariance},
    {"determinism", test_determinism},
    {"state_roundtrip", test_state_roundtrip},
    {"blowup", test_blowup},
    {"collapse", test_collapse},
    {"params", test_params},
    {"prepare", test_prepare},
    {"heun", test_heun},
    {"stress_energy", test_stress_energy},
    {"t1_geometry", test_t1_geometry},
    {"pinned", test_pinned},
    {"vertex_noise", test_vertex_noise},
};

int main(int argc, char **argv)
{
    print_pinned = argc > 2 && strcmp(argv[2], "--print") == 0;
    int ran = 0;
    for (size_t i = 0; i < sizeof TESTS / sizeof TESTS[0]; i++) {
        if (argc > 1 && strcmp(argv[1], TESTS[i].name) != 0)
            continue;
        int before = check_failures;
        TESTS[i].fn();
        printf("%s %s\n", check_failures == before ? "ok" : "FAIL", TESTS[i].name);
        ran++;
    }
    if (!ran) {
        fprintf(stderr, "no test named %s\n", argc > 1 ? argv[1] : "");
        return 2;
    }
    return check_summary("engine");
}
