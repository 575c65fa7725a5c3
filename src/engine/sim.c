/* Allocation, creation, preparation and the read-only view. */
#define _DEFAULT_SOURCE /* madvise's MADV_HUGEPAGE */
#include "sim_internal.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>

/*
 * The tissue's arrays: zeroed, each aligned to a cache line, and those of at
 * least a huge page (2 MiB) aligned to one and marked for transparent huge
 * pages. A step of a large tissue streams every array through memory; with
 * 4 KiB pages the core's TLB covers a few MiB of them, so the passes' gathers
 * miss it (measured in docs/BENCHMARKS.md, "fourth pass"). The mark is a hint
 * (the kernel's "madvise" mode honours it, "never" ignores it). The block's
 * own address sits just before the array, for array_free; the slack past a
 * huge array is never touched, so it costs address space, not memory.
 */
#define ARRAY_ALIGN ((size_t)64)
#define HUGE_PAGE ((size_t)2 << 20)

static void *array_alloc(size_t n, size_t size)
{
    if (size && n > (SIZE_MAX / 2 - 2 * HUGE_PAGE) / size)
        return NULL;
    size_t bytes = n * size;
    bool huge = bytes >= HUGE_PAGE;
    size_t align = huge ? HUGE_PAGE : ARRAY_ALIGN;
    size_t span = huge ? (bytes + HUGE_PAGE - 1) & ~(HUGE_PAGE - 1) : bytes;
    char *raw = calloc(1, span + align + sizeof(void *));
    if (!raw)
        return NULL;
    uintptr_t a = ((uintptr_t)raw + sizeof(void *) + align - 1) & ~(uintptr_t)(align - 1);
    memcpy((char *)a - sizeof(void *), &raw, sizeof raw);
#ifdef MADV_HUGEPAGE
    if (huge)
        (void)madvise((void *)a, span, MADV_HUGEPAGE); /* a hint: without it, small pages */
#endif
    return (void *)a;
}

static void array_free(void *p)
{
    if (!p)
        return;
    void *raw;
    memcpy(&raw, (char *)p - sizeof(void *), sizeof raw);
    free(raw);
}

static void forces_free(td_forces *f)
{
    array_free(f->fx);
    array_free(f->fy);
    array_free(f->wx);
    array_free(f->wy);
    free(f->near);
}

static bool forces_alloc(td_forces *f, int nv)
{
    size_t n = (size_t)nv;
    f->fx = array_alloc(n, sizeof(double));
    f->fy = array_alloc(n, sizeof(double));
    f->wx = array_alloc(n, sizeof(double));
    f->wy = array_alloc(n, sizeof(double));
    f->near_cap = 64;
    f->n_near = 0;
    f->near_complete = false;
    f->near = malloc(2 * (size_t)f->near_cap * sizeof(int));
    return f->fx && f->fy && f->wx && f->wy && f->near;
}

static void scratch_free(td_scratch *c)
{
    double **all[] = {&c->len, &c->inv};
    for (size_t i = 0; i < sizeof all / sizeof all[0]; i++)
        array_free(*all[i]);
    td_v2 **pairs[] = {&c->es, &c->fe, &c->ml, &c->pt, &c->n};
    for (size_t i = 0; i < sizeof pairs / sizeof pairs[0]; i++)
        array_free(*pairs[i]);
    array_free(c->near_e);
}

static bool scratch_alloc(td_scratch *c, size_t N, size_t E)
{
    double **edge[] = {&c->len, &c->inv};
    bool ok = true;
    for (size_t i = 0; i < sizeof edge / sizeof edge[0]; i++)
        ok = (*edge[i] = array_alloc(E, sizeof(double))) && ok;
    ok = (c->es = array_alloc(2 * E, sizeof(td_v2))) && ok;
    ok = (c->fe = array_alloc(2 * E, sizeof(td_v2))) && ok;
    ok = (c->ml = array_alloc(E, sizeof(td_v2))) && ok;
    ok = (c->pt = array_alloc(N, sizeof(td_v2))) && ok;
    ok = (c->n = array_alloc(N, sizeof(td_v2))) && ok;
    ok = (c->near_e = array_alloc(E, sizeof(int))) && ok;
    return ok;
}

void td_sim_free(td_sim *s)
{
    if (!s)
        return;
    array_free(s->cell_nv);
    array_free(s->cell_v);
    array_free(s->vnbr);
    array_free(s->vcell);
    array_free(s->edge_v);
    array_free(s->edge_c);
    array_free(s->vedge);
    array_free(s->cell_e);
    scratch_free(&s->sc);
    for (int i = 0; i < 2; i++) {
        array_free(s->xbuf[i]);
        array_free(s->ybuf[i]);
        array_free(s->thbuf[i]);
        forces_free(&s->fbuf[i]);
    }
    array_free(s->A0);
    array_free(s->P0);
    array_free(s->type);
    array_free(s->area);
    array_free(s->perim);
    array_free(s->area_new);
    array_free(s->perim_new);
    array_free(s->xp);
    array_free(s->yp);
    free(s->measure_buf);
    forces_free(&s->fpred);
    free(s->t1_pairs);
    array_free(s->vstamp);
    td_t1_journal_free(s);
    td_pool_free(s->own_pool);
    free(s);
}

td_status td_sim_set_threads(td_sim *s, int threads, td_error *err)
{
    char msg[200];
    if (threads < 1 || threads > TD_POOL_MAX_THREADS)
        return td_fail(err, TD_ERR_INVALID, "threads: must be an integer in [1, %d] (got %d)",
                       TD_POOL_MAX_THREADS, threads);
    td_pool *p = NULL;
    if (threads > 1 && !(p = td_pool_create(threads, msg, (int)sizeof msg)))
        return td_fail(err, TD_ERR_NOMEM, "%s", msg);
    td_pool_free(s->own_pool);
    s->own_pool = p;
    s->pool = p;
    return TD_OK;
}

void td_sim_attach_pool(td_sim *s, td_pool *pool)
{
    td_pool_free(s->own_pool);
    s->own_pool = NULL;
    s->pool = pool;
}

int td_sim_threads(const td_sim *s)
{
    return td_pool_threads(s->pool);
}

td_sim *td_sim_alloc(int n_cells, int stride, td_error *err)
{
    td_sim *s = calloc(1, sizeof *s);
    if (!s) {
        td_fail(err, TD_ERR_NOMEM, "out of memory allocating the simulation");
        return NULL;
    }
    size_t N = (size_t)n_cells, V = 2 * N;
    s->n_cells = n_cells;
    s->n_vertices = (int)V;
    s->stride = stride;
    s->cell_nv = array_alloc(N, sizeof(int));
    s->cell_v = array_alloc(N * (size_t)stride, sizeof(int));
    s->vnbr = array_alloc(3 * V, sizeof(int));
    s->vcell = array_alloc(3 * V, sizeof(int));
    s->n_edges = 3 * n_cells;
    size_t E = (size_t)s->n_edges;
    s->edge_v = array_alloc(2 * E, sizeof(int));
    s->edge_c = array_alloc(2 * E, sizeof(int));
    s->vedge = array_alloc(3 * V, sizeof(int));
    s->cell_e = array_alloc(N * (size_t)stride, sizeof(int));
    bool ok = s->cell_nv && s->cell_v && s->vnbr && s->vcell && s->edge_v && s->edge_c &&
              s->vedge && s->cell_e && scratch_alloc(&s->sc, N, E);
    for (int i = 0; i < 2; i++) {
        s->xbuf[i] = array_alloc(V, sizeof(double));
        s->ybuf[i] = array_alloc(V, sizeof(double));
        s->thbuf[i] = array_alloc(N, sizeof(double));
        ok = ok && s->xbuf[i] && s->ybuf[i] && s->thbuf[i] && forces_alloc(&s->fbuf[i], (int)V);
    }
    s->A0 = array_alloc(N, sizeof(double));
    s->P0 = array_alloc(N, sizeof(double));
    s->type = array_alloc(N, 1);
    s->area = array_alloc(N, sizeof(double));
    s->perim = array_alloc(N, sizeof(double));
    s->area_new = array_alloc(N, sizeof(double));
    s->perim_new = array_alloc(N, sizeof(double));
    s->xp = array_alloc(V, sizeof(double));
    s->yp = array_alloc(V, sizeof(double));
    s->t1_cap = 64;
    s->t1_pairs = malloc(2 * (size_t)s->t1_cap * sizeof(int));
    s->vstamp = array_alloc(V, sizeof(int64_t));
    ok = ok && s->A0 && s->P0 && s->type && s->area && s->perim && s->area_new &&
         s->perim_new && s->xp && s->yp && forces_alloc(&s->fpred, (int)V) && s->t1_pairs &&
         s->vstamp;
    if (!ok) {
        td_sim_free(s);
        td_fail(err, TD_ERR_NOMEM, "out of memory allocating a tissue of %d cells", n_cells);
        return NULL;
    }
    for (size_t i = 0; i < V; i++)
        s->vstamp[i] = -1;
    s->cur = 0;
    s->x = s->xbuf[0];
    s->y = s->ybuf[0];
    s->theta = s->thbuf[0];
    s->fcur = 0;
    s->forces_valid = false;
    s->threads_min_cells = TD_THREADS_MIN_CELLS;
    s->noise_block = TD_NOISE_BLOCK;
    s->avx2 = td_cpu_has_avx2();
    td_ziggurat_init(&s->zig);
    return s;
}

td_status td_sim_grow_stride(td_sim *s, int new_stride)
{
    size_t N = (size_t)s->n_cells;
    int *nv = array_alloc(N * (size_t)new_stride, sizeof(int));
    int *ne = array_alloc(N * (size_t)new_stride, sizeof(int));
    if (!nv || !ne) {
        array_free(nv);
        array_free(ne);
        return TD_ERR_NOMEM;
    }
    for (size_t c = 0; c < N; c++) {
        memcpy(nv + c * (size_t)new_stride, s->cell_v + c * (size_t)s->stride,
               (size_t)s->cell_nv[c] * sizeof(int));
        memcpy(ne + c * (size_t)new_stride, s->cell_e + c * (size_t)s->stride,
               (size_t)s->cell_nv[c] * sizeof(int));
    }
    array_free(s->cell_v);
    array_free(s->cell_e);
    s->cell_v = nv;
    s->cell_e = ne;
    s->stride = new_stride;
    return TD_OK;
}

/* Steps between two looks at the cancel flag: a few hundred, fewer on large tissues
   so that a look comes about every 2e6 cell-steps. Stepping in chunks gives the same
   numbers as one call. */
static td_status prepare_steps(td_sim *s, int64_t n, const atomic_int *cancel, td_error *err)
{
    if (!cancel)
        return td_sim_step(s, n, err);
    int64_t chunk = 2000000 / (s->n_cells > 0 ? s->n_cells : 1);
    if (chunk > 256)
        chunk = 256;
    if (chunk < 1)
        chunk = 1;
    for (int64_t done = 0; done < n; done += chunk) {
        if (atomic_load_explicit(cancel, memory_order_relaxed))
            return td_fail(err, TD_ERR_CANCELLED, "cancelled");
        td_status st = td_sim_step(s, n - done < chunk ? n - done : chunk, err);
        if (st)
            return st;
    }
    return TD_OK;
}

td_status td_sim_prepare(td_sim *s, const td_prepare *prep, int64_t *t1_prep, td_error *err)
{
    return td_sim_prepare_cancellable(s, prep, NULL, t1_prep, err);
}

td_status td_sim_prepare_cancellable(td_sim *s, const td_prepare *prep, const atomic_int *cancel,
                                     int64_t *t1_prep, td_error *err)
{
    if (!isfinite(prep->v) || prep->v < 0 || !isfinite(prep->Dr) || prep->Dr < 0 ||
        !isfinite(prep->time) || prep->time < 0 || !isfinite(prep->relax_time) ||
        prep->relax_time < 0 || !isfinite(prep->motility_weight_sum) ||
        prep->motility_weight_sum < 0)
        return td_fail(err, TD_ERR_INVALID, "prepare: v, Dr, time, relax_time and "
                       "motility_weight_sum must be finite and >= 0");
    td_params keep = s->p, phase = s->p;
    phase.shear_rate = 0.0;
    phase.v = prep->v;
    phase.Dr = prep->Dr;
    phase.motility_weight_sum = prep->motility_weight_sum;
    /* The preparation only has to produce a random relaxed tissue, and its
       first steps from the regular lattice move fastest (at p0 >= 4.05 they
       exceed the default move guard): let it sub-step where needed. Steps
       that need none are computed exactly as without. */
    if (phase.max_substeps < TD_PREPARE_SUBSTEPS)
        phase.max_substeps = TD_PREPARE_SUBSTEPS;
    td_status st = td_sim_set_params(s, &phase, err);
    if (st)
        return st;
    int64_t n1 = llround(prep->time / s->p.dt);
    st = prepare_steps(s, n1, cancel, err);
    if (!st) {
        phase.v = 0.0;
        st = td_sim_set_params(s, &phase, err);
    }
    if (!st)
        st = prepare_steps(s, llround(prep->relax_time / s->p.dt), cancel, err);
    int64_t t1 = s->t1_count;
    td_error ignore;
    td_sim_set_params(s, &keep, &ignore);
    if (st)
        return st;
    if (t1_prep)
        *t1_prep = t1;
    s->step = 0;
    s->time = 0.0;
    s->t1_count = 0;
    td_sim_set_strain(s, 0.0);
    return TD_OK;
}

void td_sim_view(const td_sim *s, td_view *v)
{
    v->n_cells = s->n_cells;
    v->n_vertices = s->n_vertices;
    v->x = s->x;
    v->y = s->y;
    v->theta = s->theta;
    v->A0 = s->A0;
    v->P0 = s->P0;
    v->cell_type = s->type;
    v->vertex_neighbors = s->vnbr;
    v->vertex_cells = s->vcell;
    v->Lx = s->Lx;
    v->Ly = s->Ly;
    v->gamma = s->gamma;
    v->delta = s->delta;
    v->time = s->time;
    v->step = s->step;
    v->t1_count = s->t1_count;
}

int td_sim_cell_vertices(const td_sim *s, int c, const int **verts)
{
    *verts = s->cell_v + (size_t)c * (size_t)s->stride;
    return s->cell_nv[c];
}

int td_sim_total_cell_vertices(const td_sim *s)
{
    int n = 0;
    for (int c = 0; c < s->n_cells; c++)
        n += s->cell_nv[c];
    return n;
}

void td_sim_cells_csr(const td_sim *s, int *offsets, int *indices)
{
    int k = 0;
    for (int c = 0; c < s->n_cells; c++) {
        offsets[c] = k;
        const int *cv = s->cell_v + (size_t)c * (size_t)s->stride;
        for (int i = 0; i < s->cell_nv[c]; i++)
            indices[k++] = cv[i];
    }
    offsets[s->n_cells] = k;
}

void td_sim_set_vertex(td_sim *s, int i, double x, double y)
{
    if (i < 0 || i >= s->n_vertices || !isfinite(x) || !isfinite(y))
        return;
    td_box b = td_sim_box(s);
    td_wrap_any(&b, &x, &y);
    s->x[i] = x;
    s->y[i] = y;
    s->forces_valid = false;
}

void td_sim_translate(td_sim *s, double dx, double dy)
{
    for (int i = 0; i < s->n_vertices; i++)
        td_sim_set_vertex(s, i, s->x[i] + dx, s->y[i] + dy);
}

void td_sim_set_strain(td_sim *s, double gamma)
{
    s->gamma = gamma;
    s->delta = td_fold_offset(gamma, s->Lx, s->Ly);
    s->forces_valid = false;
}

void td_sim_affine_shear(td_sim *s, double dgamma)
{
    td_sim_set_strain(s, s->gamma + dgamma);
    for (int i = 0; i < s->n_vertices; i++)
        td_sim_set_vertex(s, i, s->x[i] + dgamma * (s->y[i] - 0.5 * s->Ly), s->y[i]);
}
