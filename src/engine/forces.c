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

/* Record edge a-b as near a T1; returns false if the list cannot grow. */
static bool near_push(td_forces *f, int a, int b)
{
    if (f->n_near == f->near_cap) {
        int *grown = realloc(f->near, 4 * (size_t)f->near_cap * sizeof(int));
        if (!grown)
            return false;
        f->near = grown;
        f->near_cap *= 2;
    }
    f->near[2 * f->n_near] = a;
    f->near[2 * f->n_near + 1] = b;
    f->n_near++;
    return true;
}

int td_compute_forces(const td_sim *s, const double *x, const double *y, const td_box *box,
                      td_forces *f, double *area, double *perim, double near_threshold)
{
    size_t V = (size_t)s->n_vertices;
    bool motile = s->p.v != 0.0;
    memset(f->fx, 0, V * sizeof(double));
    memset(f->fy, 0, V * sizeof(double));
    if (motile) {
        memset(f->mx, 0, V * sizeof(double));
        memset(f->my, 0, V * sizeof(double));
        memset(f->lsum, 0, V * sizeof(double));
    }
    const double kA = s->p.kA, kP = s->p.kP;
    bool collect = near_threshold >= 0.0;
    f->n_near = 0;
    f->near_complete = collect;
    int bad = -1;
    cell_edges e;
    for (int c = 0; c < s->n_cells; c++) {
        const int *cv = s->cell_v + (size_t)c * (size_t)s->stride;
        int m = s->cell_nv[c];
        double P;
        double A = cell_edges_at(s, c, x, y, box, &e, &P);
        area[c] = A;
        perim[c] = P;
        if (!(A > 0.0) || !isfinite(A) || !isfinite(P)) {
            if (bad < 0)
                bad = c;
            continue;
        }
        double pa = kA * (A - s->A0[c]); /* -Pi */
        double tp = kP * (P - s->P0[c]); /* T */
        double nx = 0, ny = 0;
        if (motile) {
            td_sincos(s->theta[c], &ny, &nx);
        }
        int ip = m - 1;
        double uxp = e.ux[ip], uyp = e.uy[ip];
        for (int i = 0; i < m; i++) {
            double ux = e.ux[i], uy = e.uy[i];
            double dAx = 0.5 * (e.ey[ip] + e.ey[i]);
            double dAy = -0.5 * (e.ex[ip] + e.ex[i]);
            int v = cv[i];
            /* each edge once: from the cell that walks it from lower to higher index */
            if (collect && e.len[i] < near_threshold) {
                int w = cv[i + 1 < m ? i + 1 : 0];
                if (v < w && !near_push(f, v, w))
                    f->near_complete = false;
            }
            f->fx[v] -= pa * dAx + tp * (uxp - ux);
            f->fy[v] -= pa * dAy + tp * (uyp - uy);
            if (motile) {
                double l = e.len[ip] + e.len[i];
                f->mx[v] += l * nx;
                f->my[v] += l * ny;
                f->lsum[v] += l;
            }
            ip = i;
            uxp = ux;
            uyp = uy;
        }
    }
    return bad;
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
