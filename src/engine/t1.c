/*
 * T1 transitions (docs/MODEL.md). Edge a-b is shared by cells alpha and beta; a's
 * third cell is gamma and b's is delta. With a -> b in alpha's CCW list:
 *
 *   alpha: ... a_prev a b b_next ...      ->  ... a_prev a b_next ...
 *   beta:  ... b_prev b a a_next ...      ->  ... b_prev b a_next ...
 *   gamma: ... a_next a a_prev ...        ->  ... a_next b a a_prev ...
 *   delta: ... b_next b b_prev ...        ->  ... b_next a b b_prev ...
 *
 * so a becomes a' (alpha, gamma, delta) and b becomes b' (beta, gamma, delta).
 * The new edge is perpendicular to the old one, centred on its minimum-image
 * midpoint, with a' on alpha's side (the left of a -> b).
 */
#include "sim_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static int index_of(const int *list, int n, int value)
{
    for (int k = 0; k < n; k++)
        if (list[k] == value)
            return k;
    return -1;
}

static void replace(int *three, int from, int to)
{
    for (int k = 0; k < 3; k++)
        if (three[k] == from) {
            three[k] = to;
            return;
        }
}

static void replace2(int *two, int from, int to)
{
    if (two[0] == from)
        two[0] = to;
    else if (two[1] == from)
        two[1] = to;
}

/* the edge joining neighbours a and b */
static int edge_between(const td_sim *s, int a, int b)
{
    return s->vedge[3 * a + index_of(s->vnbr + 3 * a, 3, b)] >> 1;
}

static int *cell_list(td_sim *s, int c)
{
    return s->cell_v + (size_t)c * (size_t)s->stride;
}

static void list_remove(td_sim *s, int c, int value)
{
    int *l = cell_list(s, c), n = s->cell_nv[c];
    int k = index_of(l, n, value);
    memmove(l + k, l + k + 1, (size_t)(n - k - 1) * sizeof(int));
    s->cell_nv[c] = n - 1;
}

static void list_insert_before(td_sim *s, int c, int before, int value)
{
    int *l = cell_list(s, c), n = s->cell_nv[c];
    int k = index_of(l, n, before);
    memmove(l + k + 1, l + k, (size_t)(n - k) * sizeof(int));
    l[k] = value;
    s->cell_nv[c] = n + 1;
}

/* What a T1 changes, so that it can be undone if it inverts a cell. */
struct td_t1_undo {
    int cells[4], nv[4], lists[4][TD_MAX_CELL_SIDES], elists[4][TD_MAX_CELL_SIDES];
    int verts[4], nbr[4][3], vc[4][3], ve[4][3];
    int edges[3], ev[3][2], ec[3][2];
    double xa, ya, xb, yb;
};
typedef td_t1_undo t1_undo;

static void undo_save(td_sim *s, t1_undo *u, const int cells[4], const int verts[4],
                      const int edges[3], int a, int b)
{
    for (int k = 0; k < 4; k++) {
        u->cells[k] = cells[k];
        u->nv[k] = s->cell_nv[cells[k]];
        memcpy(u->lists[k], cell_list(s, cells[k]), (size_t)u->nv[k] * sizeof(int));
        memcpy(u->elists[k], s->cell_e + (size_t)cells[k] * (size_t)s->stride,
               (size_t)u->nv[k] * sizeof(int));
        u->verts[k] = verts[k];
        memcpy(u->nbr[k], s->vnbr + 3 * verts[k], sizeof u->nbr[k]);
        memcpy(u->vc[k], s->vcell + 3 * verts[k], sizeof u->vc[k]);
        memcpy(u->ve[k], s->vedge + 3 * verts[k], sizeof u->ve[k]);
    }
    for (int k = 0; k < 3; k++) {
        u->edges[k] = edges[k];
        memcpy(u->ev[k], s->edge_v + 2 * edges[k], sizeof u->ev[k]);
        memcpy(u->ec[k], s->edge_c + 2 * edges[k], sizeof u->ec[k]);
    }
    u->xa = s->x[a];
    u->ya = s->y[a];
    u->xb = s->x[b];
    u->yb = s->y[b];
}

static void undo_apply(td_sim *s, const t1_undo *u, int a, int b)
{
    for (int k = 0; k < 4; k++) {
        s->cell_nv[u->cells[k]] = u->nv[k];
        memcpy(cell_list(s, u->cells[k]), u->lists[k], (size_t)u->nv[k] * sizeof(int));
        memcpy(s->vnbr + 3 * u->verts[k], u->nbr[k], sizeof u->nbr[k]);
        memcpy(s->vcell + 3 * u->verts[k], u->vc[k], sizeof u->vc[k]);
        memcpy(s->cell_e + (size_t)u->cells[k] * (size_t)s->stride, u->elists[k],
               (size_t)u->nv[k] * sizeof(int));
        memcpy(s->vedge + 3 * u->verts[k], u->ve[k], sizeof u->ve[k]);
    }
    for (int k = 0; k < 3; k++) {
        memcpy(s->edge_v + 2 * u->edges[k], u->ev[k], sizeof u->ev[k]);
        memcpy(s->edge_c + 2 * u->edges[k], u->ec[k], sizeof u->ec[k]);
    }
    s->x[a] = u->xa;
    s->y[a] = u->ya;
    s->x[b] = u->xb;
    s->y[b] = u->yb;
}

/* Try the T1 on edge a-b; returns true if it was done. */
static bool t1_try(td_sim *s, int a, int b)
{
    const int *ca = s->vcell + 3 * a, *cb = s->vcell + 3 * b;
    int common[2], nc = 0, gamma = -1, delta = -1;
    for (int k = 0; k < 3; k++) {
        if (index_of(cb, 3, ca[k]) >= 0) {
            if (nc < 2)
                common[nc] = ca[k];
            nc++;
        } else {
            gamma = ca[k];
        }
        if (index_of(ca, 3, cb[k]) < 0)
            delta = cb[k];
    }
    if (nc != 2 || gamma < 0 || delta < 0 || gamma == delta)
        return false; /* degenerate neighbourhood (tiny systems) */
    int alpha = common[0], beta = common[1];
    {
        int *l = cell_list(s, alpha), n = s->cell_nv[alpha];
        int ia = index_of(l, n, a);
        if (l[(ia + 1) % n] != b) {
            alpha = common[1];
            beta = common[0];
        }
    }
    /* the triangle refusal: alpha and beta each lose a side */
    if (s->cell_nv[alpha] <= 3 || s->cell_nv[beta] <= 3)
        return false;
    if (s->cell_nv[gamma] >= TD_MAX_CELL_SIDES || s->cell_nv[delta] >= TD_MAX_CELL_SIDES)
        return false;
    int need = (s->cell_nv[gamma] > s->cell_nv[delta] ? s->cell_nv[gamma] : s->cell_nv[delta]) + 1;
    if (need > s->stride && td_sim_grow_stride(s, need + 4) != TD_OK)
        return false;

    int *la = cell_list(s, alpha), na = s->cell_nv[alpha];
    int ia = index_of(la, na, a);
    if (la[(ia + 1) % na] != b)
        return false;
    int b_next = la[(ia + 2) % na];
    int *lb = cell_list(s, beta), nb = s->cell_nv[beta];
    int ib = index_of(lb, nb, b);
    if (lb[(ib + 1) % nb] != a)
        return false;
    int a_next = lb[(ib + 2) % nb];

    int cells[4] = {alpha, beta, gamma, delta};
    int verts[4] = {a, b, a_next, b_next};
    /* the edge itself, a-a_next (which becomes b-a_next) and b-b_next (a-b_next) */
    int e_ab = edge_between(s, a, b), e1 = edge_between(s, a, a_next),
        e2 = edge_between(s, b, b_next);
    int edges[3] = {e_ab, e1, e2};
    /* the undo record goes straight into the step's journal; it is kept
       (n_journal++) only if the T1 is */
    if (s->n_journal == s->journal_cap) {
        int cap = s->journal_cap ? 2 * s->journal_cap : 16;
        t1_undo *grown = realloc(s->t1_journal, (size_t)cap * sizeof *grown);
        if (!grown)
            return false; /* without room to undo it, no T1 (retried next step) */
        s->t1_journal = grown;
        s->journal_cap = cap;
    }
    t1_undo *undo = &s->t1_journal[s->n_journal];
    undo_save(s, undo, cells, verts, edges, a, b);

    list_remove(s, alpha, b);
    list_remove(s, beta, a);
    list_insert_before(s, gamma, a, b);
    list_insert_before(s, delta, b, a);
    replace(s->vnbr + 3 * a, a_next, b_next);
    replace(s->vnbr + 3 * b, b_next, a_next);
    replace(s->vnbr + 3 * a_next, a, b);
    replace(s->vnbr + 3 * b_next, b, a);
    replace(s->vcell + 3 * a, beta, delta);
    replace(s->vcell + 3 * b, alpha, gamma);
    /* edges follow the neighbour slots; then the four cells' edge lists */
    replace2(s->edge_v + 2 * e1, a, b);
    replace2(s->edge_v + 2 * e2, b, a);
    s->vedge[3 * a + index_of(s->vnbr + 3 * a, 3, b_next)] = 2 * e2 + (s->edge_v[2 * e2] == a ? 0 : 1);
    s->vedge[3 * b + index_of(s->vnbr + 3 * b, 3, a_next)] = 2 * e1 + (s->edge_v[2 * e1] == b ? 0 : 1);
    for (int k = 0; k < 4; k++) {
        td_vertex_slots_sort(s, verts[k]);
        td_cell_edges_derive(s, cells[k]);
    }

    td_box box = td_sim_box(s);
    double dx = s->x[b] - s->x[a], dy = s->y[b] - s->y[a];
    td_min_image(&box, &dx, &dy);
    double len = sqrt(dx * dx + dy * dy);
    double ux = 1.0, uy = 0.0;
    if (len > 0) {
        ux = dx / len;
        uy = dy / len;
    }
    double mx = s->x[a] + 0.5 * dx, my = s->y[a] + 0.5 * dy;
    double h = 0.5 * s->p.t1_new_length;
    double xa = mx - h * uy, ya = my + h * ux; /* left of a -> b: alpha's side */
    double xb = mx + h * uy, yb = my - h * ux;
    td_wrap_any(&box, &xa, &ya);
    td_wrap_any(&box, &xb, &yb);
    s->x[a] = xa;
    s->y[a] = ya;
    s->x[b] = xb;
    s->y[b] = yb;

    /* A T1 in a badly distorted neighbourhood can invert a cell: undo it. */
    for (int k = 0; k < 4; k++) {
        double A, P;
        td_cell_geometry(s, cells[k], &A, &P);
        if (!(A > 0)) {
            undo_apply(s, undo, a, b);
            return false;
        }
    }
    s->n_journal++;
    return true;
}

static int pair_cmp(const void *p, const void *q)
{
    const int *a = p, *b = q;
    if (a[0] != b[0])
        return a[0] < b[0] ? -1 : 1;
    return (a[1] > b[1]) - (a[1] < b[1]);
}

/* Append edge i-j to the candidates if it is shorter than l_T1. */
static bool consider(td_sim *s, const td_box *box, double l2, int i, int j, int *n)
{
    double dx = s->x[j] - s->x[i], dy = s->y[j] - s->y[i];
    td_min_image(box, &dx, &dy);
    if (dx * dx + dy * dy >= l2)
        return true;
    if (*n == s->t1_cap) {
        int *grown = realloc(s->t1_pairs, 4 * (size_t)s->t1_cap * sizeof(int));
        if (!grown)
            return false; /* handle those found so far; the rest next step */
        s->t1_pairs = grown;
        s->t1_cap *= 2;
    }
    s->t1_pairs[2 * *n] = i;
    s->t1_pairs[2 * *n + 1] = j;
    (*n)++;
    return true;
}

int td_t1_pass(td_sim *s, const td_forces *near)
{
    td_box box = td_sim_box(s);
    double l2 = s->p.l_T1 * s->p.l_T1;
    int n = 0;
    if (near && near->near_complete) {
        /* only edges that were near l_T1 before the move can be below it now */
        for (int k = 0; k < near->n_near; k++)
            if (!consider(s, &box, l2, near->near[2 * k], near->near[2 * k + 1], &n))
                break;
    } else {
        for (int i = 0; i < s->n_vertices; i++)
            for (int k = 0; k < 3; k++) {
                int j = s->vnbr[3 * i + k];
                if (j > i && !consider(s, &box, l2, i, j, &n))
                    goto process;
            }
    }
process:
    if (n == 0)
        return 0;
    /* A canonical order (the neighbour slots' order depends on history), then
       a seeded shuffle so no direction in the box is favoured. */
    qsort(s->t1_pairs, (size_t)n, 2 * sizeof(int), pair_cmp);
    for (int i = n - 1; i > 0; i--) {
        int j = (int)td_rng_below(&s->rng, (uint64_t)i + 1);
        int t0 = s->t1_pairs[2 * i], t1 = s->t1_pairs[2 * i + 1];
        s->t1_pairs[2 * i] = s->t1_pairs[2 * j];
        s->t1_pairs[2 * i + 1] = s->t1_pairs[2 * j + 1];
        s->t1_pairs[2 * j] = t0;
        s->t1_pairs[2 * j + 1] = t1;
    }
    s->t1_pass_id++;
    int done = 0;
    for (int k = 0; k < n; k++) {
        int a = s->t1_pairs[2 * k], b = s->t1_pairs[2 * k + 1];
        if (s->vstamp[a] == s->t1_pass_id || s->vstamp[b] == s->t1_pass_id)
            continue; /* a vertex already moved by a T1 in this step */
        if (index_of(s->vnbr + 3 * a, 3, b) < 0)
            continue;
        if (t1_try(s, a, b)) {
            s->vstamp[a] = s->vstamp[b] = s->t1_pass_id;
            s->t1_count++;
            done++;
        }
    }
    return done;
}

void td_t1_journal_clear(td_sim *s)
{
    s->n_journal = 0;
}

void td_t1_journal_undo(td_sim *s)
{
    /* newest first: each record holds the state its T1 started from */
    for (int k = s->n_journal - 1; k >= 0; k--) {
        const t1_undo *u = &s->t1_journal[k];
        undo_apply(s, u, u->verts[0], u->verts[1]);
    }
    s->n_journal = 0;
}

void td_t1_journal_free(td_sim *s)
{
    free(s->t1_journal);
    s->t1_journal = NULL;
    s->n_journal = s->journal_cap = 0;
}
