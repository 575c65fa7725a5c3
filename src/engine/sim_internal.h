/* The simulation's data, shared by the engine's source files only. */
#ifndef TD_SIM_INTERNAL_H
#define TD_SIM_INTERNAL_H

#include "tissued/engine.h"
#include "tissued/pool.h"
#include "box.h"
#include "rng.h"

#include <stdarg.h>

#define TD_TWO_PI 6.283185307179586476925286766559
#define TD_PI 3.141592653589793238462643383280
/* Sub-steps the preparation may take for a step whose move is too large. */
#define TD_PREPARE_SUBSTEPS 64
/* Below this many cells a step runs on the calling thread alone, whatever the
   thread count: the fork-joins of a step cost more than they save. Measured
   on 2 cores (docs/BENCHMARKS.md): the break-even moved between 150 and 800
   cells with the machine's kernel load; at 1024 cells 2 threads gained 1.1x to
   1.7x, never less. */
#ifndef TD_THREADS_MIN_CELLS /* a -D overrides it, to measure the threshold */
#define TD_THREADS_MIN_CELLS 1024
#endif
/* The polarity noise of a tissue of more than this many cells is drawn in
   blocks of this many cells, each from its own generator (block 0 from the
   sim's, the others seeded by one draw from it per step), so that blocks can
   run in parallel with results that do not depend on the thread count. A
   tissue of at most this many cells draws exactly as a single generator does. */
#define TD_NOISE_BLOCK 1024
/* Largest cell a T1 may create; keeps per-cell scratch on the stack. */
#define TD_MAX_CELL_SIDES 64

/* Per-vertex accumulators of one force evaluation (struct of arrays). */
typedef struct {
    double *fx, *fy;   /* elastic force */
    /* With motility (v != 0): the elastic force plus v w sum_i l_i n_i / sum_i l_i
       over the vertex's cells (l_i the cell's two edges at the vertex, n_i its
       polarity, w the motility weight sum): zeta times the velocity. Written by
       the force evaluation so that the move reads two arrays, not five. */
    double *wx, *wy;
    /* Edges (a < b pairs) shorter than the near-T1 threshold when these
       forces were evaluated: the only edges that can fall below l_T1 during
       the next move (see td_near_threshold). */
    int *near;
    int n_near, near_cap;
    bool near_complete;  /* false if the list could not grow: scan all edges */
} td_forces;

/* What one T1 changed (t1.c), so that a failed step can undo it. */
typedef struct td_t1_undo td_t1_undo;

/*
 * Scratch of one force evaluation, so that each edge is computed once:
 * per edge its minimum-image vector, length and inverse length, then the
 * force it exerts on its two ends and its motility term; per cell -Pi, T and
 * the polarity vector.
 */
/* Two doubles that the compiler keeps in one SSE register (GCC/Clang vector
   extension): an (x, y) pair of the scratch below moves with one load and is
   summed with one add. Each lane computes exactly what the scalar code did. */
typedef double td_v2 __attribute__((vector_size(16)));
typedef long long td_v2i __attribute__((vector_size(16))); /* lane indices for shuffles */

/* (a, b) -> (b, a). GCC and clang spell the shuffle differently; the fuzz target is
   built with clang (tests/server/fuzz_short.sh). */
static inline td_v2 td_v2_swap(td_v2 d)
{
#if defined(__clang__)
    return __builtin_shufflevector(d, d, 1, 0);
#else
    return __builtin_shuffle(d, (td_v2i){1, 0});
#endif
}

/* Keep GCC from vectorising a function (clang has no such attribute; it is only a
   performance hint). */
#if defined(__GNUC__) && !defined(__clang__)
#define TD_NO_TREE_VECTORIZE __attribute__((optimize("no-tree-vectorize")))
#else
#define TD_NO_TREE_VECTORIZE
#endif

/*
 * The hot passes are compiled twice from the same source: for the baseline
 * instruction set and, on x86, for AVX2 (wider vectors, three-operand VEX
 * code), which a sim takes when its CPU has it (td_sim.avx2, chosen at its
 * creation). A pass is written once as a TD_PASS function, inlined into one
 * entry point per instruction set (TD_TARGET_AVX2 on the second). No FMA is
 * enabled: the two builds do the same IEEE operations, so the same numbers bit
 * for bit (tested: engine-avx2_path).
 */
#define TD_PASS static inline __attribute__((always_inline))
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define TD_HAVE_AVX2_PATH 1
#define TD_TARGET_AVX2 __attribute__((target("avx2")))
#else
#define TD_HAVE_AVX2_PATH 0
#endif
/* Whether this CPU runs the AVX2 build (false where there is none). */
bool td_cpu_has_avx2(void);

typedef struct {
    double *len, *inv;               /* edge a -> b: length, 1 / length */
    td_v2 *es;                       /* [2e + r]: the edge as walked by its cell edge_c[2e + r] */
    td_v2 *fe;                       /* [2e + r]: force of the edge's two cells on its end r */
    td_v2 *ml;                       /* |e| (n_left + n_right) */
    td_v2 *pt;                       /* per cell: (kA (A - A0), kP (P - P0)) */
    td_v2 *n;                        /* per cell: the polarity (cos, sin) */
    int *near_e;                     /* threaded near scan: part k's edges from its range start */
} td_scratch;

struct td_sim {
    int n_cells, n_vertices;

    /* Topology: cellGPU-style fixed-degree vertex arrays, cell lists with a
       common capacity `stride` that grows when a T1 needs it. */
    int stride;
    int *cell_nv;   /* vertices in each cell */
    int *cell_v;    /* cell c's CCW list at cell_v[c*stride ...] */
    int *vnbr;      /* 3 neighbouring vertices per vertex */
    int *vcell;     /* 3 cells per vertex */
    /* Edges, kept through T1s: edge e joins edge_v[2e] = a to edge_v[2e+1] = b;
       edge_c[2e] is the cell that walks a -> b in its CCW list (the edge's
       left), edge_c[2e+1] the one that walks b -> a. vedge[3v+k] = 2e + r is
       the edge to vnbr[3v+k], v being its end edge_v[2e+r]. cell_e[c*stride+i] = 2e + r is the edge from cell_v[i]
       to cell_v[i+1] of cell c, r = 1 where the cell walks it b -> a. */
    int n_edges;
    int *edge_v, *edge_c, *vedge, *cell_e;
    td_scratch sc;

    /* Positions and polarities are double-buffered: a step writes the other
       buffer and swaps, so a failed step leaves the last good state. */
    double *xbuf[2], *ybuf[2], *thbuf[2];
    int cur;
    double *x, *y, *theta;

    double *A0, *P0;
    uint8_t *type;

    /* Forces at the current positions, double-buffered for the same reason.
       `forces_valid` is false after anything that invalidates them. */
    td_forces fbuf[2];
    int fcur;
    bool forces_valid;
    double *area, *perim;       /* geometry from the last force evaluation */
    double *area_new, *perim_new;

    /* A threaded measure's per-cell results (5 per cell: A, P, sxx, sxy, syy),
       summed in cell order afterwards; allocated on its first use. */
    void *measure_buf;

    /* Heun predictor scratch */
    double *xp, *yp;
    td_forces fpred;

    double Lx, Ly, gamma, delta, time;
    int64_t step, t1_count;
    td_params p;
    td_rng rng;
    td_ziggurat zig;
    double bidispersity;
    uint64_t seed;

    /* Threads: the pool the passes run on (NULL: the calling thread alone);
       own_pool is the one td_sim_set_threads made, freed with the sim. */
    td_pool *pool, *own_pool;
    int threads_min_cells; /* TD_THREADS_MIN_CELLS; tests lower it */
    bool avx2;             /* run the passes' AVX2 build: td_cpu_has_avx2(); tests set it */
    int noise_block;       /* TD_NOISE_BLOCK; tests lower it (it changes the numbers) */

    /* T1 scratch */
    int *t1_pairs;      /* candidate (a, b) pairs */
    int t1_cap;
    int64_t *vstamp;    /* T1 pass id that last moved each vertex */
    int64_t t1_pass_id;
    /* The T1s of the current step, in the order done: a failed step undoes
       them in reverse (cost per T1, not per tissue). */
    td_t1_undo *t1_journal;
    int n_journal, journal_cap;
};

/* Parts a threaded pass is split into, per thread: small enough that the
   faster core can take over the tail of a slower one's range (td_pool_run_ranges),
   large enough that claiming a part costs little against its work. */
#ifndef TD_PARTS_PER_THREAD /* a -D overrides it, to measure */
#define TD_PARTS_PER_THREAD 32
#endif
/* Most parts of one pass (the per-part results live on the stack). */
#ifndef TD_MAX_PARTS
#define TD_MAX_PARTS 1024
#endif

/* Parts a pass is split into: 1 unless the tissue is threaded. Results never
   depend on it (fixed arithmetic per element, reductions in element order). */
static inline int td_sim_parts(const td_sim *s)
{
    if (!s->pool || s->n_cells < s->threads_min_cells)
        return 1;
    int n = td_pool_threads(s->pool);
    if (n <= 1)
        return 1;
    n *= TD_PARTS_PER_THREAD;
    return n < TD_MAX_PARTS ? n : TD_MAX_PARTS;
}

static inline td_box td_sim_box(const td_sim *s)
{
    return td_box_make(s->Lx, s->Ly, s->delta);
}

/* allocation of every array for n cells (topology stride given) */
td_sim *td_sim_alloc(int n_cells, int stride, td_error *err);
/* grow the common cell-list capacity */
td_status td_sim_grow_stride(td_sim *s, int new_stride);

/* topology.c: vertex adjacency and the edge arrays from the cell lists */
td_status td_topology_build(td_sim *s, td_error *err);
/* The same, stopping with TD_ERR_CANCELLED soon after *cancel becomes non-zero (NULL: never):
   on a 4,000,000-cell tissue the build takes seconds. */
td_status td_topology_build_cancellable(td_sim *s, const atomic_int *cancel, td_error *err);
/* true (and err set to TD_ERR_CANCELLED) when *cancel is set; looked at only every
   TD_CANCEL_STRIDE-th i, so a loop can ask at every iteration. cancel may be NULL. */
#define TD_CANCEL_STRIDE 65536
bool td_cancelled(const atomic_int *cancel, int64_t i, td_error *err);
/* Sort vertex v's neighbour slots (vnbr, vedge) by neighbour index. Kept so
   through T1s, this makes the order in which a vertex sums its three edges'
   forces a function of the state alone, as a checkpoint stores it: a
   restarted run continues bit for bit (per-edge terms do not depend on the
   edge's numbering or direction: its vector changes sign exactly). */
void td_vertex_slots_sort(td_sim *s, int v);
/* cell c's edge list and its edges' cells from its vertex list and vedge */
void td_cell_edges_derive(td_sim *s, int c);
/* edge arrays against the cell lists and adjacency (part of td_sim_check_topology) */
td_status td_edges_check(td_sim *s, td_error *err);

/* forces.c: evaluate elastic forces, motility sums and geometry at (x, y).
   Returns -1 if every cell has a positive finite area, else the first bad
   cell's index. */
int td_compute_forces(const td_sim *s, const double *x, const double *y, const td_box *box,
                      td_forces *f, double *area, double *perim, double near_threshold);
/* Length below which an edge may become shorter than l_T1 within one step
   (negative: collect nothing). */
double td_near_threshold(const td_sim *s);
/* area and perimeter of one cell at the current positions */
void td_cell_geometry(const td_sim *s, int c, double *area, double *perim);

/* t1.c: one T1 pass over the edges that forces `near` found close to l_T1
   (all edges if near is NULL or incomplete); returns the number performed */
int td_t1_pass(td_sim *s, const td_forces *near);
/* Forget the journal (a step starts), or undo its T1s, newest first. */
void td_t1_journal_clear(td_sim *s);
void td_t1_journal_undo(td_sim *s);
void td_t1_journal_free(td_sim *s);

/* params.c */
void td_update_targets(td_sim *s);

#endif
