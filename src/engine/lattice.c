/*
 * The paper's initial tissue: rows of regular pointy-top hexagons with edge
 * length 1, odd rows shifted right by half a cell, Lx = cols*sqrt(3),
 * Ly = 1.5*rows. Cell (r, c) owns two vertices: its top one (2k) and its
 * upper-left one (2k+1), k = r*cols + c; its other four are owned by its
 * right neighbour and the two cells below. Cells and vertices are numbered
 * row by row, which keeps neighbours close in memory.
 */
#include "sim_internal.h"

#include <math.h>
#include <stdlib.h>

static int cell_index(int r, int c, int rows, int cols)
{
    r = ((r % rows) + rows) % rows;
    c = ((c % cols) + cols) % cols;
    return r * cols + c;
}

td_sim *td_sim_create(const td_lattice *lat, const td_params *params, td_error *err)
{
    return td_sim_create_cancellable(lat, params, NULL, err);
}

td_sim *td_sim_create_cancellable(const td_lattice *lat, const td_params *params,
                                  const atomic_int *cancel, td_error *err)
{
    if (td_params_validate(params, err))
        return NULL;
    if (lat->cols < 2 || lat->rows < 2 || lat->rows % 2 != 0) {
        td_fail(err, TD_ERR_INVALID,
                "lattice: needs cols >= 2 and an even number of rows >= 2 (got %d x %d)",
                lat->cols, lat->rows);
        return NULL;
    }
    if ((int64_t)lat->cols * lat->rows > 4000000) {
        td_fail(err, TD_ERR_INVALID, "lattice: %d x %d cells is more than 4,000,000", lat->cols,
                lat->rows);
        return NULL;
    }
    if (td_lattice_validate_fixed(lat, err))
        return NULL;
    int cols = lat->cols, rows = lat->rows, N = cols * rows;
    td_sim *s = td_sim_alloc(N, 16, err);
    if (!s)
        return NULL;
    s->p = *params;
    s->seed = lat->seed;
    s->bidispersity = lat->bidispersity;
    td_rng_seed(&s->rng, lat->seed);
    const double h = sqrt(3.0);
    s->Lx = cols * h;
    s->Ly = 1.5 * rows;
    td_sim_set_strain(s, 0.0);

    int rows_per_look = cols >= TD_CANCEL_STRIDE ? 1 : TD_CANCEL_STRIDE / cols;
    for (int r = 0; r < rows; r++) {
        if (r % rows_per_look == 0 && td_cancelled(cancel, 0, err)) {
            td_sim_free(s);
            return NULL;
        }
        for (int c = 0; c < cols; c++) {
            int k = r * cols + c;
            double cx = h * (c + 0.5 + 0.5 * (r % 2));
            double cy = 1.5 * r + 0.5;
            s->x[2 * k] = cx; /* top */
            s->y[2 * k] = cy + 1.0;
            s->x[2 * k + 1] = cx - 0.5 * h; /* upper left */
            s->y[2 * k + 1] = cy + 0.5;
            /* the cells of the row below to the left and right */
            int bl = (r % 2) ? cell_index(r - 1, c, rows, cols) : cell_index(r - 1, c - 1, rows, cols);
            int br = (r % 2) ? cell_index(r - 1, c + 1, rows, cols) : cell_index(r - 1, c, rows, cols);
            int right = cell_index(r, c + 1, rows, cols);
            int *cv = s->cell_v + (size_t)k * (size_t)s->stride;
            cv[0] = 2 * right + 1; /* upper right = right neighbour's upper left */
            cv[1] = 2 * k;         /* top */
            cv[2] = 2 * k + 1;     /* upper left */
            cv[3] = 2 * bl;        /* lower left = below-left's top */
            cv[4] = 2 * br + 1;    /* bottom = below-right's upper left */
            cv[5] = 2 * br;        /* lower right = below-right's top */
            s->cell_nv[k] = 6;
        }
    }
    td_box b = td_sim_box(s);
    for (int i = 0; i < s->n_vertices; i++)
        td_wrap_any(&b, &s->x[i], &s->y[i]);

    if (td_topology_build_cancellable(s, cancel, err)) {
        td_sim_free(s);
        return NULL;
    }

    /* Bidisperse targets: a random half small, the rest large, with target
       perimeters 1 : b and areas 1 : b^2 (so p0 is the same for all), scaled
       so that the target areas fill the box. */
    int *order = malloc((size_t)N * sizeof(int));
    if (!order) {
        td_sim_free(s);
        td_fail(err, TD_ERR_NOMEM, "out of memory");
        return NULL;
    }
    for (int i = 0; i < N; i++)
        order[i] = i;
    for (int i = N - 1; i > 0; i--) {
        int j = (int)td_rng_below(&s->rng, (uint64_t)i + 1);
        int t = order[i];
        order[i] = order[j];
        order[j] = t;
    }
    int n_small = N / 2;
    for (int i = 0; i < N; i++)
        s->type[order[i]] = i < n_small ? 0 : 1;
    free(order);
    double b2 = lat->bidispersity * lat->bidispersity;
    double a_small = s->Lx * s->Ly / (n_small + (N - n_small) * b2);
    for (int c = 0; c < N; c++)
        s->A0[c] = s->type[c] ? a_small * b2 : a_small;
    td_update_targets(s);
    for (int c = 0; c < N; c++)
        s->theta[c] = TD_TWO_PI * td_rng_uniform(&s->rng);
    return s;
}
