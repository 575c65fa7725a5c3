/*
 * Geometry, elastic forces and motility sums, one pass over the cells.
 *
 * Each cell is unwrapped by chaining minimum-image edge vectors e_i from its
 * first vertex, so only edge vectors are needed:
 *   A = 1/2 sum X_i x e_i (X_i the unwrapped position relative to vertex 0)
 *   dA/dr_i = 1/2 (e_{i-1} + e_i) rotated by -90 degrees
 *   dP/dr_i = u_{i-1} - u_i
 * and the cell's force on its vertex i is
 *   F_i = -kA (A - A0) dA/dr_i - kP (P - P0) dP/dr_i.
 * For motility, l_i = |e_{i-1}| + |e_i| is the summed length of the cell's two
 * edges at vertex i; the vertex accumulates l_i n_cell and l_i.
 */
#include "fastmath.h"
#include "sim_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    double ex[TD_MAX_CELL_SIDES], ey[TD_MAX_CELL_SIDES], len[TD_MAX_CELL_SIDES];
    double ux[TD_MAX_CELL_SIDES], uy[TD_MAX_CELL_SIDES]; /* unit vectors */
} cell_edges;

/* Edge vectors of cell c; returns the area and sets the perimeter. */
static double cell_edges_at(const td_sim *s, int c, const double *x, const double *y,
                            const td_box *box, cell_edges *e, double *perim)
{
    const int *cv = s->cell_v + (size_t)c * (size_t)s->stride;
    int m = s->cell_nv[c];
    double X = 0, Y = 0, twiceA = 0, P = 0;
    for (int i = 0; i < m; i++) {
        int a = cv[i], b = cv[i + 1 < m ? i + 1 : 0];
        double dx = x[b] - x[a], dy = y[b] - y[a];
        td_min_image(box, &dx, &dy);
        double l = sqrt(dx * dx + dy * dy);
        double inv = 1.0 / l;
        e->ex[i] = dx;
        e->ey[i] = dy;
        e->len[i] = l;
        e->ux[i] = dx * inv;
        e->uy[i] = dy * inv;
        twiceA += X * dy - Y * dx;
        X += dx;
        Y += dy;
        P += l;
    }
    *perim = P;
    return 0.5 * twiceA;
}

void td_cell_geometry(const td_sim *s, int c, double *area, double *perim)
{
    cell_edges e;
    td_box box = td_sim_box(s);
    *area = cell_edges_at(s, c, s->x, s->y, &box, &e, perim);
}

double td_near_threshold(const td_sim *s)
{
    /* In one step each vertex moves at most max_move_fraction*l_T1 besides
       the affine flow (larger moves are refused), and the affine flow changes
       an edge's length by at most |shear_rate| dt times the length. */
    double r = fabs(s->p.shear_rate) * s->p.dt;
    if (r >= 0.5)
        return INFINITY;
    double limit = s->p.max_move_fraction * s->p.l_T1;
    return (s->p.l_T1 + 2.0 * limit) / (1.0 - r) * (1.0 + 1e-9) + 1e-12;
}

/* Pass 1, edges [e0, e1): minimum-image vector, length, inverse length. The
   gather of the end points and the arithmetic are separate loops so that the
   second one vectorises. */
/* The raw vectors of n edges. Not vectorised: without gather instructions
   (portable x86-64) GCC's emulated gathers cost more than scalar loads. */
TD_NO_TREE_VECTORIZE
static void gather_edges(const int *ev, const double *x, const double *y, double *restrict ex,
                         double *restrict ey, int n)
{
    /* the scalar loops of the passes are unrolled: their counter, compare and
       branch were a fifth to a quarter of their instructions (callgrind) */
#pragma GCC unroll 4
    for (int i = 0; i < n; i++) {
        int a = ev[2 * i], b = ev[2 * i + 1];
        ex[i] = x[b] - x[a];
        ey[i] = y[b] - y[a];
    }
}

TD_PASS void edge_pass(const td_sim *s, const double *x, const double *y, const td_box *box,
                      int e0, int e1)
{
    const td_scratch *c = &s->sc;
    const int *ev = s->edge_v;
    double *restrict len = c->len, *restrict inv = c->inv;
    td_v2 *restrict es = c->es;
    const td_box bx = *box;
    /* blocks of EDGE_BLOCK edges through a buffer on the stack (in L1): only
       the results go to memory, which bounds a large tissue's step */
    enum { EDGE_BLOCK = 256 };
    double ex[EDGE_BLOCK], ey[EDGE_BLOCK];
    for (int b0 = e0; b0 < e1; b0 += EDGE_BLOCK) {
        int n = e1 - b0 < EDGE_BLOCK ? e1 - b0 : EDGE_BLOCK;
        gather_edges(ev + 2 * b0, x, y, ex, ey, n);
        double *restrict lb = len + b0, *restrict ib = inv + b0;
        /* the signed pairs as doubles: GCC vectorises these interleaved
           stores (it does not vectorise stores of vector-extension types) */
        double *restrict esb = (double *)(es + 2 * b0);
        for (int i = 0; i < n; i++) {
            double dx = ex[i], dy = ey[i];
            td_min_image(&bx, &dx, &dy);
            double l = sqrt(dx * dx + dy * dy);
            lb[i] = l;
            ib[i] = 1.0 / l;
            esb[4 * i] = dx; /* as the edge's left cell walks it, then its right */
            esb[4 * i + 1] = dy;
            esb[4 * i + 2] = -dx;
            esb[4 * i + 3] = -dy;
        }
    }
}

/* Near edges are few (a few per hundred edges): the AVX2 build's scans test
   blocks of NEAR_BLOCK lengths at once, in a loop that vectorises, and look at
   the edges of a block only when it has one (in the baseline build that test
   cost more than the edge-by-edge scan). `wide`: the AVX2 build. */
enum { NEAR_BLOCK = 8 };

/* Whether one of the NEAR_BLOCK lengths from l on is below the threshold. */
static inline __attribute__((always_inline)) bool near_block_hit(const double *l, double threshold)
{
    long long hits = 0;
    for (int i = 0; i < NEAR_BLOCK; i++)
        hits |= l[i] < threshold ? -1LL : 0LL;
    return hits != 0;
}

/* Edges of [e0, e1) shorter than the threshold, in order, into near_e from e0
   on; returns how many. The serial evaluation scans all edges as one part. */
TD_PASS int near_scan_part(const td_sim *s, double threshold, int e0, int e1, bool wide)
{
    const double *len = s->sc.len;
    int *out = s->sc.near_e + e0, n = 0;
    if (!wide) {
        for (int e = e0; e < e1; e++)
            if (len[e] < threshold)
                out[n++] = e;
        return n;
    }
    for (int b0 = e0; b0 < e1; b0 += NEAR_BLOCK) {
        int b1 = e1 - b0 < NEAR_BLOCK ? e1 : b0 + NEAR_BLOCK;
        if (b1 - b0 == NEAR_BLOCK && !near_block_hit(len + b0, threshold))
            continue;
        for (int e = b0; e < b1; e++)
            if (len[e] < threshold)
                out[n++] = e;
    }
    return n;
}

/*
 * Pass 2, cells [c0, c1): area (chaining the cell's edge vectors from its
 * first vertex), perimeter, -Pi, T and the polarity vector. Returns the
 * first cell of the range without a positive finite area, or -1.
 */
TD_PASS int cell_pass(const td_sim *s, double *area, double *perim, bool motile, int c0, int c1)
{
    const td_scratch *sc = &s->sc;
    const td_v2 k2 = {s->p.kA, s->p.kP};
    const td_v2 *es = sc->es;
    const double *len = sc->len;
    int bad = -1;
    for (int c = c0; c < c1; c++) {
        const int *ce = s->cell_e + (size_t)c * (size_t)s->stride;
        int m = s->cell_nv[c]; /* >= 3: checked on import, kept by the T1s */
        /* Shoelace over the fan from vertex 0: X_i = e_0 + ... + e_{i-1} and
           2A = sum X_i x e_i for i = 1 .. m-2 (the terms i = 0 and m-1 vanish
           on a closed cell: X_0 = 0, X_{m-1} = -e_{m-1}). The cross products
           accumulate as one (X dy, Y dx) pair, subtracted once at the end. */
        /* unsigned: the index widens to 64 bits for free (no sign extension) */
        unsigned k = (unsigned)ce[0];
        td_v2 XY = es[k], acc = {0, 0};
        double P = len[k >> 1];
#pragma GCC unroll 2
        for (int i = 1; i < m - 1; i++) {
            k = (unsigned)ce[i];
            td_v2 d = es[k];
            acc += XY * td_v2_swap(d);
            XY += d;
            P += len[k >> 1];
        }
        k = (unsigned)ce[m - 1];
        P += len[k >> 1];
        XY += es[k];
        double A = 0.5 * (acc[0] - acc[1]);
        area[c] = A;
        perim[c] = P;
        /* The chain must close: it does not where the cell spans more than half
           the box and a minimum image picks another image (the fan's area is
           then meaningless; step.c's fail_area names that cause). A non-finite
           edge fails this test too (c2 is then NaN or infinite). */
        td_v2 q = XY * XY;
        double c2 = q[0] + q[1];
        td_v2 ap = {A - s->A0[c], P - s->P0[c]};
        if (__builtin_expect(!(A > 0.0 && A <= 1.7976931348623157e308 && c2 <= 1e-12), 0)) {
            if (bad < 0)
                bad = c;
            ap = (td_v2){0.0, 0.0}; /* keep the forces finite; the evaluation is rejected anyway */
        }
        sc->pt[c] = k2 * ap;
    }
    if (motile) {
        const double *th = s->theta;
        /* the pairs as doubles: GCC does not vectorise loads or stores of
           vector-extension types in a loop */
        double *restrict n = (double *)sc->n;
        double big = 0;
        for (int c = c0; c < c1; c++)
            big = fabs(th[c]) > big ? fabs(th[c]) : big;
        if (big < 1e6) /* always, unless an imported angle is huge: the loop vectorises */
            for (int c = c0; c < c1; c++) {
                double sn, cs;
                td_sincos_small(th[c], &sn, &cs);
                n[2 * c] = cs;
                n[2 * c + 1] = sn;
            }
        else
            for (int c = c0; c < c1; c++)
                td_sincos(th[c], &n[2 * c + 1], &n[2 * c]);
    }
    return bad;
}

/*
 * Pass 3, edges [e0, e1): the force of the edge's two cells on its ends.
 * Cell L walks a -> b (vector e, unit u), cell R walks b -> a; from
 * F_i = -kA (A - A0) dA/dr_i - kP (P - P0) dP/dr_i with dA/dr_i summing half
 * of each adjacent edge rotated by -90 degrees and dP/dr_i = u_{i-1} - u_i:
 *   F_a = g + t, F_b = g - t,  g = (pa_R - pa_L)/2 (ey, -ex),  t = (T_L + T_R) u.
 * Motility: the edge adds |e| to l_i of both its ends in both its cells.
 */
/* The force of edge e's cells L and R on its two ends. */
static inline __attribute__((always_inline)) void edge_force_one(const td_v2 *pt, const td_v2 *es, const double *inv, td_v2 *restrict fe,
                            int e, unsigned L, unsigned R, td_v2 flip)
{
    /* (pa_R - pa_L, tp_R + tp_L): tp_R - (-tp_L) is the same sum exactly */
    td_v2 v = pt[R] - pt[L] * flip;
    double hp = 0.5 * v[0];
    double t = v[1] * inv[e];
    td_v2 d = es[2 * e];           /* (ex, ey) */
    td_v2 h2 = {hp, -hp};
    td_v2 g = h2 * td_v2_swap(d);  /* (hp ey, -hp ex) */
    td_v2 tv = t * d;
    fe[2 * e] = g + tv;
    fe[2 * e + 1] = g - tv;
}

TD_PASS void edge_force_pass(const td_sim *s, bool motile, int e0, int e1)
{
    const td_scratch *c = &s->sc;
    const int *ec = s->edge_c;
    const td_v2 *pt = c->pt, *es = c->es, *n = c->n;
    const double *inv = c->inv, *len = c->len;
    td_v2 *restrict fe = c->fe, *restrict ml = c->ml;
    const td_v2 flip = {1.0, -1.0};
    /* two loops, not a test per edge (GCC -O2 does not unswitch loops) */
    if (motile) {
#pragma GCC unroll 2
        for (int e = e0; e < e1; e++) {
            unsigned L = (unsigned)ec[2 * e], R = (unsigned)ec[2 * e + 1];
            edge_force_one(pt, es, inv, fe, e, L, R, flip);
            ml[e] = len[e] * (n[L] + n[R]);
        }
    } else {
#pragma GCC unroll 2
        for (int e = e0; e < e1; e++)
            edge_force_one(pt, es, inv, fe, e, (unsigned)ec[2 * e], (unsigned)ec[2 * e + 1], flip);
    }
}

/* Pass 4, vertices [v0, v1): sum of the three edges' terms, in slot order. */
TD_PASS void vertex_pass(const td_sim *s, td_forces *f, bool motile, int v0, int v1)
{
    const td_scratch *c = &s->sc;
    const int *ve = s->vedge;
    const td_v2 *fe = c->fe;
    double *restrict fx = f->fx, *restrict fy = f->fy;
    if (!motile) {
        for (int v = v0; v < v1; v++) {
            td_v2 F = fe[(unsigned)ve[3 * v]] + fe[(unsigned)ve[3 * v + 1]] +
                      fe[(unsigned)ve[3 * v + 2]];
            fx[v] = F[0];
            fy[v] = F[1];
        }
        return;
    }
    const td_v2 *ml = c->ml;
    const double *len = c->len;
    const double vw = s->p.v * s->p.motility_weight_sum;
    double *restrict wx = f->wx, *restrict wy = f->wy;
#pragma GCC unroll 2
    for (int v = v0; v < v1; v++) {
        /* unsigned: the indices widen to 64 bits for free (no sign extension) */
        unsigned k0 = (unsigned)ve[3 * v], k1 = (unsigned)ve[3 * v + 1], k2 = (unsigned)ve[3 * v + 2];
        td_v2 F = fe[k0] + fe[k1] + fe[k2];
        fx[v] = F[0];
        fy[v] = F[1];
        k0 >>= 1;
        k1 >>= 1;
        k2 >>= 1;
        td_v2 M = ml[k0] + ml[k1] + ml[k2];
        /* each edge counts in both its cells */
        double scale = vw / (2.0 * (len[k0] + len[k1] + len[k2]));
        td_v2 W = F + scale * M;
        wx[v] = W[0];
        wy[v] = W[1];
    }
}

/* Start of part k of nparts equal ranges of [0, n). */
static inline int part_start(int n, int k, int nparts)
{
    return (int)((int64_t)n * k / nparts);
}

/* One pass of a force evaluation, split in fixed ranges over a pool. */
typedef struct {
    const td_sim *s;
    const double *x, *y;
    const td_box *box;
    td_forces *f;
    double *area, *perim;
    bool motile;
    double near_threshold;
    int pass, nparts;
    bool near_copy;              /* pass 1 also copies the near edges into f->near */
    int bad[TD_MAX_PARTS];
    int n_near[TD_MAX_PARTS];    /* pass 0: part k's near edges; then where they go in f->near */
} force_job;

/* Room for n near pairs in f (the list a serial scan would grow to). */
static bool near_reserve(td_forces *f, int n)
{
    if (n <= f->near_cap)
        return true;
    int cap = f->near_cap > 0 ? f->near_cap : 1;
    while (cap < n)
        cap = cap > INT32_MAX / 2 ? n : 2 * cap;
    int *grown = realloc(f->near, 2 * (size_t)cap * sizeof(int));
    if (!grown)
        return false;
    f->near = grown;
    f->near_cap = cap;
    return true;
}

/* Part k's near edges (found from near_e[e0] on) as (a < b) pairs into f->near from `at`. */
TD_PASS void near_copy_part(const td_sim *s, td_forces *f, int e0, int count, int at)
{
    const int *found = s->sc.near_e + e0, *ev = s->edge_v;
    int *out = f->near + 2 * (size_t)at;
    for (int i = 0; i < count; i++) {
        int a = ev[2 * found[i]], b = ev[2 * found[i] + 1];
        out[2 * i] = a < b ? a : b;
        out[2 * i + 1] = a < b ? b : a;
    }
}

TD_PASS void force_part_body(void *arg, int k, bool wide)
{
    force_job *j = arg;
    const td_sim *s = j->s;
    int E = s->n_edges, N = s->n_cells, V = s->n_vertices;
    switch (j->pass) {
    case 0: {
        int e0 = part_start(E, k, j->nparts), e1 = part_start(E, k + 1, j->nparts);
        edge_pass(s, j->x, j->y, j->box, e0, e1);
        if (j->near_threshold >= 0.0)
            j->n_near[k] = near_scan_part(s, j->near_threshold, e0, e1, wide);
        break;
    }
    case 1:
        if (j->near_copy) {
            int e0 = part_start(E, k, j->nparts);
            int count = (k + 1 < j->nparts ? j->n_near[k + 1] : j->f->n_near) - j->n_near[k];
            near_copy_part(s, j->f, e0, count, j->n_near[k]);
        }
        j->bad[k] = cell_pass(s, j->area, j->perim, j->motile, part_start(N, k, j->nparts),
                              part_start(N, k + 1, j->nparts));
        break;
    case 2:
        edge_force_pass(s, j->motile, part_start(E, k, j->nparts), part_start(E, k + 1, j->nparts));
        break;
    default:
        vertex_pass(s, j->f, j->motile, part_start(V, k, j->nparts), part_start(V, k + 1, j->nparts));
        break;
    }
}

/* Part k of a threaded evaluation, in each instruction set's build. */
static void force_part(void *arg, int k)
{
    force_part_body(arg, k, false);
}

#if TD_HAVE_AVX2_PATH
TD_TARGET_AVX2 static void force_part_avx2(void *arg, int k)
{
    force_part_body(arg, k, true);
}
#endif

/* The serial scan's n near edges (near_e from 0 on) as f's near list. */
TD_PASS void near_list_serial(const td_sim *s, td_forces *f, int n)
{
    if (!near_reserve(f, n)) {
        f->near_complete = false; /* the T1 pass scans every edge */
        return;
    }
    near_copy_part(s, f, 0, n, 0);
    f->n_near = n;
}

/* The passes of an evaluation on the calling thread alone. */
TD_PASS int forces_serial_body(const td_sim *s, const double *x, const double *y,
                               const td_box *box, td_forces *f, double *area, double *perim,
                               double near_threshold, bool wide)
{
    bool motile = s->p.v != 0.0;
    int E = s->n_edges, V = s->n_vertices;
    edge_pass(s, x, y, box, 0, E);
    if (near_threshold >= 0.0)
        near_list_serial(s, f, near_scan_part(s, near_threshold, 0, E, wide));
    int bad = cell_pass(s, area, perim, motile, 0, s->n_cells);
    edge_force_pass(s, motile, 0, E);
    vertex_pass(s, f, motile, 0, V);
    return bad;
}

static int forces_serial(const td_sim *s, const double *x, const double *y, const td_box *box,
                         td_forces *f, double *area, double *perim, double near_threshold)
{
    return forces_serial_body(s, x, y, box, f, area, perim, near_threshold, false);
}

#if TD_HAVE_AVX2_PATH
TD_TARGET_AVX2 static int forces_serial_avx2(const td_sim *s, const double *x, const double *y,
                                             const td_box *box, td_forces *f, double *area,
                                             double *perim, double near_threshold)
{
    return forces_serial_body(s, x, y, box, f, area, perim, near_threshold, true);
}

bool td_cpu_has_avx2(void)
{
    return __builtin_cpu_supports("avx2");
}
#else
bool td_cpu_has_avx2(void)
{
    return false;
}
#endif

int td_compute_forces(const td_sim *s, const double *x, const double *y, const td_box *box,
                      td_forces *f, double *area, double *perim, double near_threshold)
{
    bool motile = s->p.v != 0.0;
    f->n_near = 0;
    f->near_complete = near_threshold >= 0.0;
    int nparts = td_sim_parts(s);
    if (nparts > 1) {
        /* Every pass writes only its own elements' data, and every element's
           arithmetic is the same whichever part holds it: results do not
           depend on the number of parts. */
        force_job j; /* bad[] and n_near[] are written by the parts: no zero fill */
        j.s = s;
        j.x = x;
        j.y = y;
        j.box = box;
        j.f = f;
        j.area = area;
        j.perim = perim;
        j.motile = motile;
        j.near_threshold = near_threshold;
        j.pass = 0;
        j.nparts = nparts;
        j.near_copy = false;
        void (*part)(void *, int) = force_part;
#if TD_HAVE_AVX2_PATH
        if (s->avx2)
            part = force_part_avx2;
#endif
        td_pool_run_ranges(s->pool, part, &j, nparts);
        if (near_threshold >= 0.0) {
            /* the parts' near edges in part order (the list one scan makes),
               copied by the parts of the next pass: here only where each goes */
            int total = 0;
            for (int k = 0; k < nparts; k++) {
                int c = j.n_near[k];
                j.n_near[k] = total;
                total += c;
            }
            if (near_reserve(f, total)) {
                f->n_near = total;
                j.near_copy = true;
            } else {
                f->near_complete = false; /* the T1 pass scans every edge */
            }
        }
        j.pass = 1;
        td_pool_run_ranges(s->pool, part, &j, nparts);
        j.pass = 2;
        td_pool_run_ranges(s->pool, part, &j, nparts);
        j.pass = 3;
        td_pool_run_ranges(s->pool, part, &j, nparts);
        for (int k = 0; k < nparts; k++)
            if (j.bad[k] >= 0)
                return j.bad[k]; /* the lowest bad cell, as in one part */
        return -1;
    }
#if TD_HAVE_AVX2_PATH
    if (s->avx2)
        return forces_serial_avx2(s, x, y, box, f, area, perim, near_threshold);
#endif
    return forces_serial(s, x, y, box, f, area, perim, near_threshold);
}

double td_sim_energy(td_sim *s)
{
    double E = 0;
    for (int c = 0; c < s->n_cells; c++) {
        double A, P;
        td_cell_geometry(s, c, &A, &P);
        double da = A - s->A0[c], dp = P - s->P0[c];
        E += 0.5 * (s->p.kA * da * da + s->p.kP * dp * dp);
    }
    return E;
}

void td_sim_elastic_forces(td_sim *s, double *fx, double *fy)
{
    td_forces *f = &s->fpred;
    td_box box = td_sim_box(s);
    td_compute_forces(s, s->x, s->y, &box, f, s->area_new, s->perim_new, -1.0);
    memcpy(fx, f->fx, (size_t)s->n_vertices * sizeof(double));
    memcpy(fy, f->fy, (size_t)s->n_vertices * sizeof(double));
}
