/* Vertex adjacency from the cell lists, and the topology invariants. */
#include "sim_internal.h"

#include <math.h>
#include <stdlib.h>

static bool add_unique(int *slots, int *count, int value)
{
    for (int k = 0; k < *count; k++)
        if (slots[k] == value)
            return true;
    if (*count == 3)
        return false;
    slots[(*count)++] = value;
    return true;
}

static int slot_of(const int *three, int value)
{
    for (int k = 0; k < 3; k++)
        if (three[k] == value)
            return k;
    return -1;
}

bool td_cancelled(const atomic_int *cancel, int64_t i, td_error *err)
{
    if (!cancel || i % TD_CANCEL_STRIDE != 0 || !atomic_load_explicit(cancel, memory_order_relaxed))
        return false;
    td_fail(err, TD_ERR_CANCELLED, "cancelled");
    return true;
}

td_status td_topology_build(td_sim *s, td_error *err)
{
    return td_topology_build_cancellable(s, NULL, err);
}

td_status td_topology_build_cancellable(td_sim *s, const atomic_int *cancel, td_error *err)
{
    int V = s->n_vertices;
    int *ncell = calloc((size_t)V, sizeof(int));
    int *nnbr = calloc((size_t)V, sizeof(int));
    if (!ncell || !nnbr) {
        free(ncell);
        free(nnbr);
        return td_fail(err, TD_ERR_NOMEM, "out of memory building adjacency");
    }
    td_status st = TD_OK;
    for (int c = 0; c < s->n_cells && !st; c++) {
        if (td_cancelled(cancel, c, err)) {
            st = TD_ERR_CANCELLED;
            break;
        }
        const int *cv = s->cell_v + (size_t)c * (size_t)s->stride;
        int m = s->cell_nv[c];
        for (int i = 0; i < m && !st; i++) {
            int a = cv[i], b = cv[(i + 1) % m];
            if (a < 0 || a >= V || b < 0 || b >= V || a == b)
                st = td_fail(err, TD_ERR_TOPOLOGY, "cell %d: bad vertex index in its list", c);
            else if (!add_unique(s->vcell + 3 * a, &ncell[a], c))
                st = td_fail(err, TD_ERR_TOPOLOGY, "vertex %d belongs to more than 3 cells", a);
            else if (!add_unique(s->vnbr + 3 * a, &nnbr[a], b) ||
                     !add_unique(s->vnbr + 3 * b, &nnbr[b], a))
                st = td_fail(err, TD_ERR_TOPOLOGY, "vertex %d or %d has more than 3 neighbours",
                             a, b);
        }
    }
    for (int i = 0; i < V && !st; i++)
        if (ncell[i] != 3 || nnbr[i] != 3)
            st = td_fail(err, TD_ERR_TOPOLOGY,
                         "vertex %d has %d cells and %d neighbours (needs 3 and 3; the lattice "
                         "may be too small)",
                         i, ncell[i], nnbr[i]);
    free(ncell);
    free(nnbr);
    if (st)
        return st;
    /* Edges: numbered in the order of their lower vertex, so that edge data
       stays as local in memory as the vertices. */
    int E = 0;
    for (int i = 0; i < V; i++) {
        if (td_cancelled(cancel, i, err))
            return TD_ERR_CANCELLED;
        for (int k = 0; k < 3; k++) {
            int j = s->vnbr[3 * i + k];
            if (j < i)
                continue;
            int kj = slot_of(s->vnbr + 3 * j, i);
            if (E >= s->n_edges || kj < 0)
                return td_fail(err, TD_ERR_TOPOLOGY, "vertex %d: edge to %d is not mutual", i, j);
            s->edge_v[2 * E] = i;
            s->edge_v[2 * E + 1] = j;
            s->edge_c[2 * E] = s->edge_c[2 * E + 1] = -1;
            s->vedge[3 * i + k] = 2 * E;
            s->vedge[3 * j + kj] = 2 * E + 1;
            E++;
        }
    }
    if (E != s->n_edges)
        return td_fail(err, TD_ERR_TOPOLOGY, "%d edges, expected 3N = %d", E, s->n_edges);
    for (int c = 0; c < s->n_cells; c++) {
        if (td_cancelled(cancel, c, err))
            return TD_ERR_CANCELLED;
        td_cell_edges_derive(s, c);
    }
    for (int i = 0; i < V; i++)
        td_vertex_slots_sort(s, i);
    for (int e = 0; e < E; e++)
        if (s->edge_c[2 * e] < 0 || s->edge_c[2 * e + 1] < 0 || s->edge_c[2 * e] == s->edge_c[2 * e + 1])
            return td_fail(err, TD_ERR_TOPOLOGY,
                           "edge %d-%d is not walked once in each direction by two cells",
                           s->edge_v[2 * e], s->edge_v[2 * e + 1]);
    return TD_OK;
}

void td_vertex_slots_sort(td_sim *s, int v)
{
    int *nb = s->vnbr + 3 * v, *ve = s->vedge + 3 * v;
    for (int i = 1; i < 3; i++)
        for (int k = i; k > 0 && nb[k - 1] > nb[k]; k--) {
            int t = nb[k];
            nb[k] = nb[k - 1];
            nb[k - 1] = t;
            t = ve[k];
            ve[k] = ve[k - 1];
            ve[k - 1] = t;
        }
}

void td_cell_edges_derive(td_sim *s, int c)
{
    const int *cv = s->cell_v + (size_t)c * (size_t)s->stride;
    int *ce = s->cell_e + (size_t)c * (size_t)s->stride;
    int m = s->cell_nv[c];
    for (int i = 0; i < m; i++) {
        int a = cv[i], b = cv[i + 1 < m ? i + 1 : 0];
        int k = slot_of(s->vnbr + 3 * a, b);
        int e = k < 0 ? 0 : s->vedge[3 * a + k] >> 1;
        int r = s->edge_v[2 * e] == a ? 0 : 1;
        ce[i] = 2 * e + r;
        s->edge_c[2 * e + r] = c;
    }
}

td_status td_edges_check(td_sim *s, td_error *err)
{
    for (int c = 0; c < s->n_cells; c++) {
        const int *cv = s->cell_v + (size_t)c * (size_t)s->stride;
        const int *ce = s->cell_e + (size_t)c * (size_t)s->stride;
        int m = s->cell_nv[c];
        for (int i = 0; i < m; i++) {
            int a = cv[i], b = cv[i + 1 < m ? i + 1 : 0];
            int e = ce[i] >> 1, r = ce[i] & 1;
            if (e < 0 || e >= s->n_edges || s->edge_v[2 * e + r] != a ||
                s->edge_v[2 * e + 1 - r] != b || s->edge_c[2 * e + r] != c)
                return td_fail(err, TD_ERR_TOPOLOGY,
                               "cell %d: edge list entry %d does not match vertices %d -> %d", c,
                               i, a, b);
        }
    }
    for (int v = 0; v < s->n_vertices; v++)
        for (int k = 0; k < 3; k++) {
            int e = s->vedge[3 * v + k] >> 1, r = s->vedge[3 * v + k] & 1;
            int w = s->vnbr[3 * v + k];
            if (e < 0 || e >= s->n_edges || s->edge_v[2 * e + r] != v ||
                s->edge_v[2 * e + 1 - r] != w)
                return td_fail(err, TD_ERR_TOPOLOGY, "vertex %d: edge slot %d does not join %d",
                               v, k, w);
        }
    return TD_OK;
}

static int find_in(const int *list, int n, int value)
{
    for (int k = 0; k < n; k++)
        if (list[k] == value)
            return k;
    return -1;
}

td_status td_sim_check_topology(td_sim *s, td_error *err)
{
    int N = s->n_cells, V = s->n_vertices;
    if (V != 2 * N)
        return td_fail(err, TD_ERR_TOPOLOGY, "V = %d but 2N = %d", V, 2 * N);
    int64_t entries = 0;
    td_box b = td_sim_box(s);
    for (int c = 0; c < N; c++) {
        int m = s->cell_nv[c];
        const int *cv = s->cell_v + (size_t)c * (size_t)s->stride;
        if (m < 3 || m > s->stride)
            return td_fail(err, TD_ERR_TOPOLOGY, "cell %d has %d vertices", c, m);
        entries += m;
        double sx = 0, sy = 0, len = 0;
        for (int i = 0; i < m; i++) {
            int a = cv[i], n = cv[(i + 1) % m];
            if (a < 0 || a >= V)
                return td_fail(err, TD_ERR_TOPOLOGY, "cell %d lists vertex %d", c, a);
            if (find_in(cv, i, a) >= 0)
                return td_fail(err, TD_ERR_TOPOLOGY, "cell %d lists vertex %d twice", c, a);
            if (find_in(s->vcell + 3 * a, 3, c) < 0)
                return td_fail(err, TD_ERR_TOPOLOGY,
                               "cell %d lists vertex %d, which does not list the cell", c, a);
            if (find_in(s->vnbr + 3 * a, 3, n) < 0)
                return td_fail(err, TD_ERR_TOPOLOGY,
                               "cell %d: consecutive vertices %d, %d are not neighbours", c, a,
                               n);
            double dx = s->x[n] - s->x[a], dy = s->y[n] - s->y[a];
            td_min_image(&b, &dx, &dy);
            sx += dx;
            sy += dy;
            len += sqrt(dx * dx + dy * dy);
        }
        if (fabs(sx) > 1e-9 * (1 + len) || fabs(sy) > 1e-9 * (1 + len))
            return td_fail(err, TD_ERR_TOPOLOGY,
                           "cell %d: edge vectors do not close (sum %g, %g): the cell is wider "
                           "than half the box",
                           c, sx, sy);
        double A, P;
        td_cell_geometry(s, c, &A, &P);
        if (!(A > 0))
            return td_fail(err, TD_ERR_TOPOLOGY, "cell %d has area %g (not CCW or inverted)", c,
                           A);
    }
    /* each cell list entry is one (vertex, cell) incidence: 3 per vertex */
    if (entries != 3 * (int64_t)V)
        return td_fail(err, TD_ERR_TOPOLOGY, "cell lists hold %lld entries, expected 3V = %d",
                       (long long)entries, 3 * V);
    int64_t edges = 0;
    for (int i = 0; i < V; i++) {
        const int *nb = s->vnbr + 3 * i, *vc = s->vcell + 3 * i;
        if (vc[0] == vc[1] || vc[1] == vc[2] || vc[0] == vc[2])
            return td_fail(err, TD_ERR_TOPOLOGY, "vertex %d: its 3 cells are not distinct", i);
        if (nb[0] == nb[1] || nb[1] == nb[2] || nb[0] == nb[2])
            return td_fail(err, TD_ERR_TOPOLOGY, "vertex %d: its 3 neighbours are not distinct",
                           i);
        for (int k = 0; k < 3; k++) {
            int j = nb[k];
            if (j < 0 || j >= V || j == i)
                return td_fail(err, TD_ERR_TOPOLOGY, "vertex %d: bad neighbour %d", i, j);
            if (find_in(s->vnbr + 3 * j, 3, i) < 0)
                return td_fail(err, TD_ERR_TOPOLOGY, "vertex %d lists %d but not the reverse",
                               i, j);
            if (j > i)
                edges++;
            int c = vc[k];
            if (c < 0 || c >= N ||
                find_in(s->cell_v + (size_t)c * (size_t)s->stride, s->cell_nv[c], i) < 0)
                return td_fail(err, TD_ERR_TOPOLOGY, "vertex %d lists cell %d, which lacks it",
                               i, c);
        }
    }
    if (edges != 3 * (int64_t)N)
        return td_fail(err, TD_ERR_TOPOLOGY, "E = %lld but 3N = %d", (long long)edges, 3 * N);
    return td_edges_check(s, err);
}
