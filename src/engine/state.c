/* Export and import of the full state, for checkpoints and exact restart. */
#include "sim_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

void td_state_free(td_state *st)
{
    if (!st)
        return;
    free(st->x);
    free(st->y);
    free(st->theta);
    free(st->A0);
    free(st->cell_type);
    free(st->cell_offsets);
    free(st->cell_indices);
    memset(st, 0, sizeof *st);
}

td_status td_sim_export_state(const td_sim *s, td_state *o, td_error *err)
{
    memset(o, 0, sizeof *o);
    size_t N = (size_t)s->n_cells, V = (size_t)s->n_vertices;
    int entries = td_sim_total_cell_vertices(s);
    o->x = malloc(V * sizeof(double));
    o->y = malloc(V * sizeof(double));
    o->theta = malloc(N * sizeof(double));
    o->A0 = malloc(N * sizeof(double));
    o->cell_type = malloc(N);
    o->cell_offsets = malloc((N + 1) * sizeof(int));
    o->cell_indices = malloc((size_t)entries * sizeof(int));
    if (!o->x || !o->y || !o->theta || !o->A0 || !o->cell_type || !o->cell_offsets ||
        !o->cell_indices) {
        td_state_free(o);
        return td_fail(err, TD_ERR_NOMEM, "out of memory exporting the state");
    }
    o->n_cells = s->n_cells;
    o->n_vertices = s->n_vertices;
    o->n_cell_entries = entries;
    o->Lx = s->Lx;
    o->Ly = s->Ly;
    o->gamma = s->gamma;
    o->time = s->time;
    o->step = s->step;
    o->t1_count = s->t1_count;
    memcpy(o->x, s->x, V * sizeof(double));
    memcpy(o->y, s->y, V * sizeof(double));
    memcpy(o->theta, s->theta, N * sizeof(double));
    memcpy(o->A0, s->A0, N * sizeof(double));
    memcpy(o->cell_type, s->type, N);
    td_sim_cells_csr(s, o->cell_offsets, o->cell_indices);
    memcpy(o->rng_state, s->rng.s, sizeof o->rng_state);
    o->rng_extra[0] = (uint64_t)s->rng.has_spare;
    memcpy(&o->rng_extra[1], &s->rng.spare, sizeof(double));
    o->bidispersity = s->bidispersity;
    o->seed = s->seed;
    o->params = s->p;
    return TD_OK;
}

td_sim *td_sim_from_state(const td_state *st, td_error *err)
{
    if (st->n_cells < 1 || st->n_cells > 4000000 || st->n_vertices != 2 * st->n_cells ||
        st->n_cell_entries != 3 * st->n_vertices) {
        td_fail(err, TD_ERR_STATE,
                "state: inconsistent sizes (%d cells, %d vertices, %d list entries)",
                st->n_cells, st->n_vertices, st->n_cell_entries);
        return NULL;
    }
    if (!st->x || !st->y || !st->theta || !st->A0 || !st->cell_type || !st->cell_offsets ||
        !st->cell_indices) {
        td_fail(err, TD_ERR_STATE, "state: missing arrays");
        return NULL;
    }
    if (!(st->Lx > 0) || !(st->Ly > 0) || !isfinite(st->Lx) || !isfinite(st->Ly) ||
        !isfinite(st->gamma) || !isfinite(st->time) || st->step < 0 || st->t1_count < 0) {
        td_fail(err, TD_ERR_STATE, "state: bad box, strain, time or counters");
        return NULL;
    }
    td_error perr;
    if (td_params_validate(&st->params, &perr)) {
        td_fail(err, TD_ERR_STATE, "state: parameters: %s", perr.msg);
        return NULL;
    }
    int N = st->n_cells, maxn = 0;
    if (st->cell_offsets[0] != 0 || st->cell_offsets[N] != st->n_cell_entries) {
        td_fail(err, TD_ERR_STATE, "state: cell offsets do not span the index array");
        return NULL;
    }
    for (int c = 0; c < N; c++) {
        int n = st->cell_offsets[c + 1] - st->cell_offsets[c];
        if (n < 3 || n > TD_MAX_CELL_SIDES) {
            td_fail(err, TD_ERR_STATE, "state: cell %d has %d vertices", c, n);
            return NULL;
        }
        if (n > maxn)
            maxn = n;
    }
    for (int i = 0; i < st->n_vertices; i++)
        if (!isfinite(st->x[i]) || !isfinite(st->y[i]) || st->x[i] < 0 || st->x[i] >= st->Lx ||
            st->y[i] < 0 || st->y[i] >= st->Ly) {
            td_fail(err, TD_ERR_STATE, "state: vertex %d is outside the box or not finite", i);
            return NULL;
        }
    for (int c = 0; c < N; c++)
        if (!isfinite(st->theta[c]) || !(st->A0[c] > 0) || !isfinite(st->A0[c]) ||
            st->cell_type[c] > 1) {
            td_fail(err, TD_ERR_STATE, "state: cell %d has a bad polarity, A0 or type", c);
            return NULL;
        }
    td_sim *s = td_sim_alloc(N, maxn > 16 ? maxn + 4 : 16, err);
    if (!s)
        return NULL;
    s->Lx = st->Lx;
    s->Ly = st->Ly;
    s->time = st->time;
    s->step = st->step;
    s->t1_count = st->t1_count;
    s->p = st->params;
    s->bidispersity = st->bidispersity;
    s->seed = st->seed;
    td_sim_set_strain(s, st->gamma);
    memcpy(s->x, st->x, (size_t)st->n_vertices * sizeof(double));
    memcpy(s->y, st->y, (size_t)st->n_vertices * sizeof(double));
    memcpy(s->theta, st->theta, (size_t)N * sizeof(double));
    memcpy(s->A0, st->A0, (size_t)N * sizeof(double));
    memcpy(s->type, st->cell_type, (size_t)N);
    for (int c = 0; c < N; c++) {
        int off = st->cell_offsets[c], n = st->cell_offsets[c + 1] - off;
        s->cell_nv[c] = n;
        memcpy(s->cell_v + (size_t)c * (size_t)s->stride, st->cell_indices + off,
               (size_t)n * sizeof(int));
    }
    td_update_targets(s);
    memcpy(s->rng.s, st->rng_state, sizeof s->rng.s);
    s->rng.has_spare = st->rng_extra[0] != 0;
    memcpy(&s->rng.spare, &st->rng_extra[1], sizeof(double));
    td_error terr;
    if (td_topology_build(s, &terr) || td_sim_check_topology(s, &terr)) {
        td_fail(err, TD_ERR_STATE, "state: %s", terr.msg);
        td_sim_free(s);
        return NULL;
    }
    return s;
}
