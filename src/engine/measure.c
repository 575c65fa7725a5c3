/*
 * Observables. The cell stress, with docs/MODEL.md's sign (a solid sheared by
 * positive strain has sigma_xy > 0), is
 *   sigma = -(1/A) sum_c F_c (outer) r_c = -Pi I + (T/A) sum_edges l (outer) l / |l|,
 * Pi = -kA (A - A0), T = kP (P - P0); it is symmetric by construction.
 */
#include "sim_internal.h"

#include <math.h>
#include <stdlib.h>

typedef struct {
    double A, P, sxx, sxy, syy;
} cell_stress;

static void cell_stress_at(const td_sim *s, int c, const td_box *box, cell_stress *out)
{
    const int *cv = s->cell_v + (size_t)c * (size_t)s->stride;
    int m = s->cell_nv[c];
    double X = 0, Y = 0, twiceA = 0, P = 0, txx = 0, txy = 0, tyy = 0;
    for (int i = 0; i < m; i++) {
        int a = cv[i], b = cv[i + 1 < m ? i + 1 : 0];
        double dx = s->x[b] - s->x[a], dy = s->y[b] - s->y[a];
        td_min_image(box, &dx, &dy);
        double l = sqrt(dx * dx + dy * dy);
        twiceA += X * dy - Y * dx;
        X += dx;
        Y += dy;
        P += l;
        txx += dx * dx / l;
        txy += dx * dy / l;
        tyy += dy * dy / l;
    }
    double A = 0.5 * twiceA;
    double pressure = -s->p.kA * (A - s->A0[c]);
    double tension = s->p.kP * (P - s->P0[c]);
    out->A = A;
    out->P = P;
    out->sxx = -pressure + tension / A * txx;
    out->sxy = tension / A * txy;
    out->syy = -pressure + tension / A * tyy;
}

/* A threaded measure: each part computes its cells' stresses into the buffer. */
typedef struct {
    const td_sim *s;
    const td_box *box;
    cell_stress *out;
    int nparts;
} measure_job;

static void measure_part(void *arg, int k)
{
    measure_job *j = arg;
    int N = j->s->n_cells;
    int c0 = (int)((int64_t)N * k / j->nparts), c1 = (int)((int64_t)N * (k + 1) / j->nparts);
    for (int c = c0; c < c1; c++)
        cell_stress_at(j->s, c, j->box, &j->out[c]);
}

td_status td_sim_measure(td_sim *s, td_observables *o, td_error *err)
{
    td_box box = td_sim_box(s);
    double sxx = 0, sxy = 0, syy = 0, wxx = 0, wxy = 0, wyy = 0, E = 0, q = 0, Asum = 0;
    double Amin = INFINITY;
    /* Threaded: the cells' stresses in parallel (most of the work: a sqrt and
       three divisions per edge), then the same sums in the same cell order as
       one thread's loop, so the observables do not depend on the thread count. */
    const cell_stress *pre = NULL;
    int nparts = td_sim_parts(s);
    if (nparts > 1) {
        if (!s->measure_buf)
            s->measure_buf = malloc((size_t)s->n_cells * sizeof(cell_stress));
        if (s->measure_buf) { /* else one thread does it all, as below */
            measure_job j = {s, &box, (cell_stress *)s->measure_buf, nparts};
            td_pool_run_ranges(s->pool, measure_part, &j, nparts);
            pre = j.out;
        }
    }
    for (int c = 0; c < s->n_cells; c++) {
        cell_stress cs;
        if (pre)
            cs = pre[c];
        else
            cell_stress_at(s, c, &box, &cs);
        if (!(cs.A > 0) || !isfinite(cs.sxx + cs.sxy + cs.syy))
            return td_fail(err, TD_ERR_UNSTABLE, "measure: cell %d has area %g", c, cs.A);
        sxx += cs.sxx;
        sxy += cs.sxy;
        syy += cs.syy;
        wxx += cs.A * cs.sxx;
        wxy += cs.A * cs.sxy;
        wyy += cs.A * cs.syy;
        double da = cs.A - s->A0[c], dp = cs.P - s->P0[c];
        E += 0.5 * (s->p.kA * da * da + s->p.kP * dp * dp);
        q += cs.P / sqrt(cs.A);
        Asum += cs.A;
        if (cs.A < Amin)
            Amin = cs.A;
    }
    double n = s->n_cells;
    o->sxx = sxx / n;
    o->sxy = sxy / n;
    o->syy = syy / n;
    o->sxx_aw = wxx / Asum;
    o->sxy_aw = wxy / Asum;
    o->syy_aw = wyy / Asum;
    o->energy = E / n;
    o->shape_index = q / n;
    o->area_sum = Asum;
    o->min_area = Amin;
    return TD_OK;
}

td_status td_sim_cell_fields(td_sim *s, const td_cell_fields *f, td_error *err)
{
    td_box box = td_sim_box(s);
    for (int c = 0; c < s->n_cells; c++) {
        cell_stress cs;
        cell_stress_at(s, c, &box, &cs);
        if (f->area)
            f->area[c] = cs.A;
        if (f->perimeter)
            f->perimeter[c] = cs.P;
        if (f->pressure)
            f->pressure[c] = -s->p.kA * (cs.A - s->A0[c]);
        if (f->tension)
            f->tension[c] = s->p.kP * (cs.P - s->P0[c]);
        if (f->sxx)
            f->sxx[c] = cs.sxx;
        if (f->sxy)
            f->sxy[c] = cs.sxy;
        if (f->syy)
            f->syy[c] = cs.syy;
    }
    (void)err;
    return TD_OK;
}
