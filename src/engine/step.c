/*
 * Time stepping. A step moves the vertices using the forces cached for the
 * current state, rotates the polarities, advances the strain, performs T1s and
 * then evaluates the forces of the new state, which doubles as the check that
 * every cell still has a positive, finite area. If any check fails the step
 * is undone (positions, polarities, strain, clock, topology and the random
 * generator), so the caller always holds the last good state.
 */
#include "sim_internal.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* Everything a failed step has to put back. */
typedef struct {
    int cur;
    double *theta;
    double gamma, delta, time;
    int64_t t1_count;
    td_rng rng;
} step_undo;

typedef struct {
    int vertex;   /* vertex with the largest non-affine move, or the first non-finite one */
    double move;  /* its move length (NaN if non-finite) */
} move_report;

/* Sum of the cell's minimum-image edge vectors (zero for a well-formed cell). */
static double closure_error(const td_sim *s, int c)
{
    td_box box = td_sim_box(s);
    const int *cv = s->cell_v + (size_t)c * (size_t)s->stride;
    int m = s->cell_nv[c];
    double sx = 0, sy = 0;
    for (int i = 0; i < m; i++) {
        int a = cv[i], b = cv[(i + 1) % m];
        double dx = s->x[b] - s->x[a], dy = s->y[b] - s->y[a];
        td_min_image(&box, &dx, &dy);
        sx += dx;
        sy += dy;
    }
    return hypot(sx, sy);
}

static td_status fail_area(td_sim *s, td_error *err, int64_t stepno, int cell)
{
    double A = s->area_new[cell];
    if (isfinite(A) && closure_error(s, cell) > 1e-6)
        /* Not a time-step problem: the cell has grown past half the box, where
           minimum images stop describing it (small tissues, large strain). */
        return td_fail(err, TD_ERR_UNSTABLE,
                       "step %lld: cell %d now spans more than half the box (%.3g x %.3g), "
                       "so its minimum-image geometry breaks (area reads %g); likely cause: the "
                       "tissue is too small for this deformation (v = %g, shear rate %g): "
                       "use more cells",
                       (long long)stepno, cell, s->Lx, s->Ly, A, s->p.v, s->p.shear_rate);
    double before = s->area[cell];
    if (isfinite(A) && before > 0 && before < 0.02 * s->A0[cell])
        /* The cell was already nearly gone before this step: it has been shrinking
           for many steps (a sliver whose edges stay longer than l_T1, so no T1
           reaches it), which a smaller dt reaches at the same time. Seen at
           p0 far above the paper's range (5.5); the model has no cell extrusion. */
        return td_fail(err, TD_ERR_UNSTABLE,
                       "step %lld: cell %d collapsed: its area fell to %g (%.2g%% of its target "
                       "A0 = %g) and then to %g; likely cause: the tissue itself, not dt = %g: a "
                       "cell shrinking to nothing without a T1 (p0 = %g, v = %g, shear rate %g); "
                       "a smaller dt reaches the same collapse at the same time (the model has no cell "
                       "extrusion)",
                       (long long)stepno, cell, before, 100.0 * before / s->A0[cell],
                       s->A0[cell], A, s->p.dt, s->p.p0, s->p.v, s->p.shear_rate);
    return td_fail(err, TD_ERR_UNSTABLE,
                   "step %lld: cell %d has %s area %g after the step; likely cause: dt = %g too "
                   "large for v = %g, shear rate %g, kA = %g, kP = %g (try a smaller dt, or "
                   "max_substeps > 1)",
                   (long long)stepno, cell, isfinite(A) ? "non-positive" : "non-finite", A,
                   s->p.dt, s->p.v, s->p.shear_rate, s->p.kA, s->p.kP);
}

static td_status fail_move(td_sim *s, td_error *err, int64_t stepno, const move_report *r,
                           double h)
{
    int v = r->vertex;
    const td_forces *f = &s->fbuf[s->fcur];
    double F = hypot(f->fx[v], f->fy[v]);
    double mot = s->p.v * s->p.motility_weight_sum;
    double limit = s->p.max_move_fraction * s->p.l_T1;
    const char *cause = mot > F ? "motility" : "elastic forces";
    /* half the dt at which this vertex would just reach the limit: a margin
       for the neighbours whose forces grow as it moves */
    double safe = 0.5 * limit * s->p.zeta / (F + mot);
    /* A target shape index far from what any cell can reach (the paper's p0 is 3.6 to
       4.1; a regular hexagon has 3.72) pulls every perimeter toward a target many times
       its length or a small fraction of it: a perimeter tension that grows as the cells
       deform, so a smaller dt only delays the blow-up. Then p0 is the cause, not dt. */
    double ratio = 0.0;
    int nc = 0;
    for (int c = 0; c < s->n_cells; c++)
        if (s->P0[c] > 0 && isfinite(s->perim[c])) {
            ratio += s->perim[c] / s->P0[c];
            nc++;
        }
    ratio = nc ? ratio / nc : 1.0;
    if (mot <= F && (ratio < 0.5 || ratio > 2.0))
        return td_fail(err, TD_ERR_UNSTABLE,
                       "step %lld: vertex %d would move %.3g in one step; likely cause: p0 = %g, far "
                       "from the model's 3.6 to 4.1: the perimeters are %.2g times their "
                       "targets, so the tension kP (P - P0) drives forces (|F| = %.3g) that "
                       "grow as cells deform; a smaller dt only delays this",
                       (long long)stepno, v, r->move, s->p.p0, ratio, F);
    if (!isfinite(r->move))
        return td_fail(err, TD_ERR_UNSTABLE,
                       "step %lld: vertex %d would move to a non-finite position; likely cause: "
                       "dt = %g too large for v = %g (elastic force %g)",
                       (long long)stepno, v, h, s->p.v, F);
    return td_fail(err, TD_ERR_UNSTABLE,
                   "step %lld: vertex %d would move %.3g in one step (limit %.3g = "
                   "max_move_fraction %g x l_T1 %g); likely cause: dt = %g too large for v = %g "
                   "(%s dominate: |F| = %.3g, v*w = %.3g); try dt <= %.2g or max_substeps > 1",
                   (long long)stepno, v, r->move, limit, s->p.max_move_fraction, s->p.l_T1, h,
                   s->p.v, cause, F, mot, safe);
}

/* Non-affine velocity of vertex i from forces f: (F + v sum w n) / zeta. */
static inline void velocity(const td_sim *s, const td_forces *f, int i, double *ux, double *uy)
{
    double fx = s->p.v != 0.0 ? f->wx[i] : f->fx[i], fy = s->p.v != 0.0 ? f->wy[i] : f->fy[i];
    if (s->p.zeta != 1.0) {
        fx /= s->p.zeta;
        fy /= s->p.zeta;
    }
    *ux = fx;
    *uy = fy;
}

/*
 * Store vertex i's new position (wrapped) and keep the largest non-affine
 * move d2 seen so far; false (r->move = NaN) when the position is not finite.
 */
static inline bool place(const td_box *box, int i, double x, double y, double d2, double *max2,
                         move_report *r, double *xo, double *yo)
{
    if (!(d2 <= *max2)) { /* also true for NaN */
        *max2 = d2;
        r->vertex = i;
        if (!isfinite(d2) || !isfinite(x)) {
            r->move = NAN;
            return false;
        }
    }
    td_wrap_small(box, &x, &y);
    xo[i] = x;
    yo[i] = y;
    return true;
}

/*
 * The largest non-affine move |dr| of [v0, v1) (recomputed from the forces) and the
 * vertex it belongs to (the first with a non-finite move if any): the slow
 * path, only for the report of a move that fails the guard.
 */
static move_report worst_move(const td_sim *s, double h, int v0, int v1)
{
    const td_forces *f = &s->fbuf[s->fcur];
    const bool motile = s->p.v != 0.0;
    const double *wx = motile ? f->wx : f->fx, *wy = motile ? f->wy : f->fy;
    const double hz = h / s->p.zeta;
    move_report r = {v0, 0.0};
    double max2 = -1.0;
    for (int i = v0; i < v1; i++) {
        /* the move's own arithmetic (move_one), so the same d2 */
        double dx = hz * wx[i], dy = hz * wy[i];
        double d2 = dx * dx + dy * dy;
        if (!isfinite(d2)) {
            r.vertex = i;
            r.move = NAN;
            return r;
        }
        if (d2 > max2) {
            max2 = d2;
            r.vertex = i;
        }
    }
    r.move = sqrt(max2);
    return r;
}

/* Fold a position that moved by less than a box length back into the box,
   branch-free (the y fold shifts x by the Lees-Edwards offset). */
static inline void fold(double Lx, double Ly, double delta, double *x, double *y)
{
    double xn = *x, yn = *y;
    double ky = (yn >= Ly ? 1.0 : 0.0) - (yn < 0.0 ? 1.0 : 0.0);
    yn -= ky * Ly;
    xn -= ky * delta;
    xn -= Lx * ((xn >= Lx ? 1.0 : 0.0) - (xn < 0.0 ? 1.0 : 0.0));
    xn -= Lx * ((xn >= Lx ? 1.0 : 0.0) - (xn < 0.0 ? 1.0 : 0.0)); /* x +- delta: a second fold */
    /* rounding can leave x == Lx after x += Lx on a tiny negative x */
    *x = xn >= Lx ? 0.0 : xn;
    *y = yn >= Ly ? 0.0 : yn;
}

/*
 * Euler move of vertices [v0, v1) into (xo, yo), wrapped into the new box,
 * branch-free, so that it vectorises. Returns the number (as a double: one
 * vector type) of vertices whose squared non-affine move is not below the
 * limit lim2 (a NaN counts); only then does worst_move find which (the moves
 * are not stored: a store stream per vertex per step for a rare report).
 */
/* What the move loops share: vertex i moves by (dx, dy) plus the affine flow. */
typedef struct {
    const double *x, *y;
    double *xo, *yo;
    double rate, half, Lx, Ly, delta, lim2;
} move_ctx;

static inline double move_one(const move_ctx *c, int i, double dx, double dy)
{
    double m = dx * dx + dy * dy;
    double xn = c->x[i] + dx + c->rate * (c->y[i] - c->half), yn = c->y[i] + dy;
    fold(c->Lx, c->Ly, c->delta, &xn, &yn);
    c->xo[i] = xn;
    c->yo[i] = yn;
    return m <= c->lim2 ? 0.0 : 1.0;
}

TD_PASS double move_euler_body(const td_sim *s, double h, const td_box *box_new, double *restrict xo,
                               double *restrict yo, double lim2, int v0, int v1)
{
    const td_forces *f = &s->fbuf[s->fcur];
    const bool motile = s->p.v != 0.0;
    const double *wx = motile ? f->wx : f->fx, *wy = motile ? f->wy : f->fy;
    const move_ctx c = {s->x, s->y, xo, yo, h * s->p.shear_rate, 0.5 * s->Ly,
                        box_new->Lx, box_new->Ly, box_new->delta, lim2};
    const double hz = h / s->p.zeta;
    double over = 0.0;
    for (int i = v0; i < v1; i++)
        over += move_one(&c, i, hz * wx[i], hz * wy[i]);
    return over;
}

/* The move in each instruction set's build (sim_internal.h, TD_PASS). */
static double move_euler_base(const td_sim *s, double h, const td_box *box_new, double *xo,
                              double *yo, double lim2, int v0, int v1)
{
    return move_euler_body(s, h, box_new, xo, yo, lim2, v0, v1);
}

#if TD_HAVE_AVX2_PATH
TD_TARGET_AVX2 static double move_euler_avx2(const td_sim *s, double h, const td_box *box_new,
                                             double *xo, double *yo, double lim2, int v0, int v1)
{
    return move_euler_body(s, h, box_new, xo, yo, lim2, v0, v1);
}
#endif

static double move_euler_range(const td_sim *s, double h, const td_box *box_new, double *xo,
                               double *yo, double lim2, int v0, int v1)
{
#if TD_HAVE_AVX2_PATH
    if (s->avx2)
        return move_euler_avx2(s, h, box_new, xo, yo, lim2, v0, v1);
#endif
    return move_euler_base(s, h, box_new, xo, yo, lim2, v0, v1);
}

/*
 * Write the moved positions into (xo, yo). Returns the largest non-affine
 * move (NaN when a position is not finite) and the vertex it belongs to;
 * the move is only computed when it fails the guard (else 0).
 */
typedef struct {
    const td_sim *s;
    double h, lim2;
    const td_box *box;
    double *xo, *yo;
    int nparts;
    double over[TD_MAX_PARTS];
} move_job;

static void move_part(void *arg, int k)
{
    move_job *j = arg;
    int V = j->s->n_vertices;
    int v0 = (int)((int64_t)V * k / j->nparts), v1 = (int)((int64_t)V * (k + 1) / j->nparts);
    j->over[k] = move_euler_range(j->s, j->h, j->box, j->xo, j->yo, j->lim2, v0, v1);
}

static move_report move_euler(td_sim *s, double h, const td_box *box_new, double *xo, double *yo)
{
    double limit = s->p.max_move_fraction * s->p.l_T1;
    double over = 0.0;
    int nparts = td_sim_parts(s);
    if (nparts > 1) {
        move_job j = {s, h, limit * limit, box_new, xo, yo, nparts, {0}};
        td_pool_run_ranges(s->pool, move_part, &j, nparts);
        for (int k = 0; k < nparts; k++)
            over += j.over[k];
    } else {
        over = move_euler_range(s, h, box_new, xo, yo, limit * limit, 0, s->n_vertices);
    }
    if (over == 0.0) {
        move_report r = {0, 0.0};
        return r;
    }
    return worst_move(s, h, 0, s->n_vertices);
}

/* Heun: predict with Euler, evaluate forces there, move with the average. */
static move_report move_heun(td_sim *s, double h, const td_box *box_new, double *xo, double *yo)
{
    move_report r = {0, 0.0};
    double rate = s->p.shear_rate, half = 0.5 * s->Ly;
    const td_forces *f = &s->fbuf[s->fcur];
    double pred2 = 0.0;
    for (int i = 0; i < s->n_vertices; i++) {
        double ux, uy;
        velocity(s, f, i, &ux, &uy);
        s->xp[i] = s->x[i] + h * ux + h * rate * (s->y[i] - half);
        s->yp[i] = s->y[i] + h * uy;
        double d2 = h * h * (ux * ux + uy * uy);
        if (!isfinite(s->xp[i]) || !isfinite(s->yp[i])) {
            r.vertex = i;
            r.move = NAN;
            return r;
        }
        if (d2 > pred2) {
            pred2 = d2;
            r.vertex = i;
        }
    }
    /* The predictor is an Euler step: when it moves too far, Heun's average of
       two overshooting velocities can look small while being wrong (seen at
       dt = 0.1: the stress climbed with no T1s), so the same guard applies. */
    double limit = s->p.max_move_fraction * s->p.l_T1;
    if (!(sqrt(pred2) <= limit)) {
        r.move = sqrt(pred2);
        return r;
    }
    /* positions slightly outside the box are fine: forces use minimum images */
    td_compute_forces(s, s->xp, s->yp, box_new, &s->fpred, s->area_new, s->perim_new, -1.0);
    double max2 = 0.0;
    for (int i = 0; i < s->n_vertices; i++) {
        double ux, uy, vx, vy;
        velocity(s, f, i, &ux, &uy);
        velocity(s, &s->fpred, i, &vx, &vy);
        double dx = 0.5 * h * (ux + vx), dy = 0.5 * h * (uy + vy);
        double d2 = dx * dx + dy * dy;
        double x = s->x[i] + dx + h * rate * (0.5 * (s->y[i] + s->yp[i]) - half);
        double y = s->y[i] + dy;
        if (!place(box_new, i, x, y, d2, &max2, &r, xo, yo))
            return r;
    }
    r.move = sqrt(max2);
    return r;
}

/* Evaluate forces for the current state if they are stale. */
static td_status ensure_forces(td_sim *s, td_error *err)
{
    if (s->forces_valid)
        return TD_OK;
    td_box box = td_sim_box(s);
    int bad = td_compute_forces(s, s->x, s->y, &box, &s->fbuf[s->fcur], s->area, s->perim,
                                td_near_threshold(s));
    if (bad >= 0)
        return td_fail(err, TD_ERR_UNSTABLE,
                       "step %lld: cell %d has non-positive or non-finite area %g in the "
                       "current state",
                       (long long)s->step, bad, s->area[bad]);
    s->forces_valid = true;
    return TD_OK;
}

/*
 * Brownian vertex dynamics (vertex_temperature T > 0): every coordinate gets a kick
 * sqrt(2 D h) xi, D = T / zeta, xi a standard normal deviate drawn serially vertex by
 * vertex (x then y), so results do not depend on the thread count. The vertex's whole
 * non-affine move (forces, motility and kick) is held to the move guard, which keeps the
 * near-T1 edge list complete; a too-large kick is a too-large move (sub-stepped if
 * allowed). On failure the generator is restored and the state untouched.
 */
static td_status add_vertex_noise(td_sim *s, double h, const td_box *box, double *xo, double *yo,
                                  int64_t stepno, bool *too_far, double *move, td_error *err)
{
    const double amp = sqrt(2.0 * s->p.vertex_temperature / s->p.zeta * h);
    const double limit = s->p.max_move_fraction * s->p.l_T1;
    const double rate = h * s->p.shear_rate, half = 0.5 * s->Ly;
    td_rng saved = s->rng;
    for (int i = 0; i < s->n_vertices; i++) {
        double xn = xo[i] + amp * td_rng_normal_zig(&s->rng, &s->zig);
        double yn = yo[i] + amp * td_rng_normal_zig(&s->rng, &s->zig);
        /* the non-affine move from the old position, by minimum image in the new box */
        double dx = xn - (s->x[i] + rate * (s->y[i] - half)), dy = yn - s->y[i];
        if (dy > half) {
            dy -= box->Ly;
            dx -= box->delta;
        } else if (dy < -half) {
            dy += box->Ly;
            dx += box->delta;
        }
        dx -= box->Lx * floor(dx / box->Lx + 0.5);
        double m = hypot(dx, dy);
        if (!(m <= limit)) {
            s->rng = saved;
            *too_far = isfinite(m);
            *move = m;
            return td_fail(err, TD_ERR_UNSTABLE,
                           "step %lld: vertex %d would move %.3g in one step with its thermal "
                           "kick (limit %.3g = max_move_fraction %g x l_T1 %g); likely cause: "
                           "vertex_temperature = %g too large for dt = %g; try a smaller dt or "
                           "max_substeps > 1",
                           (long long)stepno, i, m, limit, s->p.max_move_fraction, s->p.l_T1,
                           s->p.vertex_temperature, h);
        }
        fold(box->Lx, box->Ly, box->delta, &xn, &yn);
        xo[i] = xn;
        yo[i] = yn;
    }
    return TD_OK;
}

/* Rotational diffusion of the polarities of cells [c0, c1), from generator r.
   The same numbers as td_rng_normal_zig_inline on r, with the generator's four
   words in locals: through r, GCC kept them in memory (the rare slow path takes
   its address) and each draw waited on the last one's store, about half of
   this loop's time with -march=native. */
static void noise_range(const td_sim *s, td_rng *r, double amp, double *th_new, int c0, int c1)
{
    const double *th = s->theta;
    const td_ziggurat *z = &s->zig;
    uint64_t s0 = r->s[0], s1 = r->s[1], s2 = r->s[2], s3 = r->s[3];
#pragma GCC unroll 2
    for (int c = c0; c < c1; c++) {
        /* xoshiro256** (td_rng_next_inline) */
        const uint64_t x5 = s1 * 5;
        const uint64_t u = ((x5 << 7) | (x5 >> 57)) * 9;
        const uint64_t t17 = s1 << 17;
        s2 ^= s0;
        s3 ^= s1;
        s1 ^= s2;
        s0 ^= s3;
        s2 ^= t17;
        s3 = (s3 << 45) | (s3 >> 19);
        /* the ziggurat's common case (td_rng_normal_zig_inline) */
        int iz = (int)(u & 255);
        int32_t hz = (int32_t)(uint32_t)(u >> 32);
        uint32_t ahz = hz < 0 ? (uint32_t)(-(int64_t)hz) : (uint32_t)hz;
        double xi;
        if (ahz < z->k[iz]) {
            xi = hz * z->w[iz];
        } else {
            r->s[0] = s0;
            r->s[1] = s1;
            r->s[2] = s2;
            r->s[3] = s3;
            xi = td_rng_normal_zig_slow(r, z, u);
            s0 = r->s[0];
            s1 = r->s[1];
            s2 = r->s[2];
            s3 = r->s[3];
        }
        /* keep the angle in [-pi, pi): cheap argument reduction for sin/cos */
        double t = th[c] + amp * xi;
        if (t >= TD_PI || t < -TD_PI)
            t -= TD_TWO_PI * floor((t + TD_PI) / TD_TWO_PI);
        th_new[c] = t;
    }
    r->s[0] = s0;
    r->s[1] = s1;
    r->s[2] = s2;
    r->s[3] = s3;
}

typedef struct {
    td_sim *s;
    double amp;
    double *th_new;
    uint64_t key;
} noise_job;

/* Block k of TD_NOISE_BLOCK cells: block 0 draws from the sim's generator,
   block k > 0 from member k of the family keyed by this step's key. */
static void noise_part(void *arg, int k)
{
    noise_job *j = arg;
    td_sim *s = j->s;
    int B = s->noise_block, c0 = k * B, c1 = c0 + B < s->n_cells ? c0 + B : s->n_cells;
    /* a local generator: drawing on s->rng in place would write a cache line
       (next to the ziggurat tables) that the other blocks' threads read */
    td_rng r;
    if (k == 0)
        r = s->rng;
    else
        td_rng_seed_stream(&r, j->key, (uint64_t)k);
    noise_range(s, &r, j->amp, j->th_new, c0, c1);
    if (k == 0)
        s->rng = r;
}

/*
 * Polarity noise of a step into the other theta buffer. A tissue of more
 * than noise_block cells draws block by block (see TD_NOISE_BLOCK), the
 * blocks in parallel on the pool when the step is threaded: the numbers
 * depend on the block size alone, never on the thread count.
 */
static void polarity_noise(td_sim *s, double h)
{
    double *th_new = s->theta == s->thbuf[0] ? s->thbuf[1] : s->thbuf[0];
    double amp = sqrt(2.0 * s->p.Dr * h);
    int nblocks = (s->n_cells + s->noise_block - 1) / s->noise_block;
    if (nblocks <= 1) {
        noise_range(s, &s->rng, amp, th_new, 0, s->n_cells);
    } else {
        noise_job j = {s, amp, th_new, td_rng_next(&s->rng)};
        if (td_sim_parts(s) > 1)
            td_pool_run_ranges(s->pool, noise_part, &j, nblocks);
        else
            for (int k = 0; k < nblocks; k++)
                noise_part(&j, k);
    }
    s->theta = th_new;
}

/*
 * One move of length h. On a too-large move, returns TD_ERR_UNSTABLE with
 * *too_far set and the state untouched, so the caller may sub-step.
 */
static td_status advance(td_sim *s, double h, int64_t stepno, bool *too_far, double *move,
                         td_error *err)
{
    *too_far = false;
    int other = 1 - s->cur;
    double gamma_new = s->gamma + s->p.shear_rate * h;
    td_box box_new = td_box_make(s->Lx, s->Ly, td_fold_offset(gamma_new, s->Lx, s->Ly));
    move_report r = s->p.integrator == TD_INTEGRATOR_HEUN
                        ? move_heun(s, h, &box_new, s->xbuf[other], s->ybuf[other])
                        : move_euler(s, h, &box_new, s->xbuf[other], s->ybuf[other]);
    *move = r.move;
    double limit = s->p.max_move_fraction * s->p.l_T1;
    if (!(r.move <= limit)) {
        *too_far = isfinite(r.move);
        return fail_move(s, err, stepno, &r, h);
    }

    step_undo u = {s->cur, s->theta, s->gamma, s->delta, s->time, s->t1_count, s->rng};
    if (s->p.vertex_temperature != 0.0) {
        td_status st = add_vertex_noise(s, h, &box_new, s->xbuf[other], s->ybuf[other], stepno,
                                        too_far, move, err);
        if (st)
            return st;
    }
    bool noise = s->p.v != 0.0 && s->p.Dr != 0.0;
    if (noise)
        polarity_noise(s, h);
    s->cur = other;
    s->x = s->xbuf[other];
    s->y = s->ybuf[other];
    s->gamma = gamma_new;
    s->delta = box_new.delta;
    s->time += h;

    td_t1_journal_clear(s);
    td_t1_pass(s, &s->fbuf[s->fcur]);

    td_box box = td_sim_box(s);
    int fnext = 1 - s->fcur;
    int bad = td_compute_forces(s, s->x, s->y, &box, &s->fbuf[fnext], s->area_new, s->perim_new,
                                td_near_threshold(s));
    if (bad >= 0) {
        td_status st = fail_area(s, err, stepno, bad);
        td_t1_journal_undo(s);
        s->cur = u.cur;
        s->x = s->xbuf[u.cur];
        s->y = s->ybuf[u.cur];
        s->theta = u.theta;
        s->gamma = u.gamma;
        s->delta = u.delta;
        s->time = u.time;
        s->t1_count = u.t1_count;
        s->rng = u.rng;
        return st;
    }
    s->fcur = fnext;
    double *t = s->area;
    s->area = s->area_new;
    s->area_new = t;
    t = s->perim;
    s->perim = s->perim_new;
    s->perim_new = t;
    return TD_OK;
}

td_status td_sim_step(td_sim *s, int64_t nsteps, td_error *err)
{
    for (int64_t k = 0; k < nsteps; k++) {
        td_status st = ensure_forces(s, err);
        if (st)
            return st;
        int64_t stepno = s->step + 1;
        bool too_far;
        double move;
        st = advance(s, s->p.dt, stepno, &too_far, &move, err);
        if (st && too_far && s->p.max_substeps > 1) {
            /* Sub-step: split the step so each part moves less than the limit. */
            double limit = s->p.max_move_fraction * s->p.l_T1;
            int n = (int)ceil(move / limit * 1.25);
            if (n < 2)
                n = 2;
            if (n <= s->p.max_substeps) {
                double h = s->p.dt / n;
                st = TD_OK;
                for (int j = 0; j < n && !st; j++)
                    st = advance(s, h, stepno, &too_far, &move, err);
                if (st && err) {
                    size_t len = strlen(err->msg);
                    snprintf(err->msg + len, sizeof err->msg - len,
                             " [while sub-stepping x%d; the state is the last good sub-step]",
                             n);
                }
            }
        }
        if (st)
            return st;
        s->step = stepno;
    }
    return TD_OK;
}
