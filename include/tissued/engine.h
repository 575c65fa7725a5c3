/*
 * tissued engine: the active vertex model of docs/MODEL.md as a library.
 *
 * No I/O and no global state: every function works on a td_sim handle (or on
 * plain structs), reports failure as a td_status with a message in a
 * td_error, and frees what it allocates. The server, the batch runner, the
 * tests and the benchmarks all drive the model through this API.
 *
 * Conventions (see docs/MODEL.md):
 *  - positions: vertex x in [0, Lx), y in [0, Ly); Lees-Edwards images above
 *    the box are shifted by +delta in x, delta = (gamma * Ly) mod Lx;
 *  - cells list their vertices counter-clockwise;
 *  - energy E = 1/2 sum_n [kA (A-A0)^2 + kP (P-P0)^2];
 *  - stress sign: a solid sheared by positive strain has sigma_xy > 0.
 */
#ifndef TISSUED_ENGINE_H
#define TISSUED_ENGINE_H

#include <stdbool.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdint.h>

#define TD_ENGINE_VERSION "0.1.0"

typedef enum {
    TD_OK = 0,
    TD_ERR_INVALID = 1,  /* bad argument or out-of-range parameter */
    TD_ERR_NOMEM = 2,    /* allocation failed */
    TD_ERR_UNSTABLE = 3, /* numerical instability: state left at last good step */
    TD_ERR_TOPOLOGY = 4, /* topology invariant broken (a bug, or a corrupt state) */
    TD_ERR_STATE = 5,    /* an imported state is inconsistent */
    TD_ERR_CANCELLED = 6 /* stopped on request (td_sim_prepare_cancellable) */
} td_status;

typedef struct {
    td_status code;
    char msg[512]; /* room for a file name of NAME_MAX (255) bytes and its sentence */
} td_error;

/* Integrators for the overdamped equation of motion. */
typedef enum {
    TD_INTEGRATOR_EULER = 0, /* explicit Euler, the paper's */
    TD_INTEGRATOR_HEUN = 1   /* predictor-corrector (RK2) on the deterministic part */
} td_integrator;

/*
 * The parameter table: every parameter of the model, defined once, here.
 *
 * One row per field of td_params. The struct below, the engine's defaults and
 * range checks (td_params_default, td_params_validate), the scene's keys, the
 * server's get/set/help, the HDF5 compound type, the recording's /parameters,
 * the checkpoint checksum and the generated docs all walk this list, so adding
 * a parameter is one row here plus the physics that reads it. Only rules that
 * tie several fields together stay hand-written (td_params_validate).
 *
 *   X(name, type, default, min, min_open, max, max_open, live, section, doc)
 *
 * type: DOUBLE (double), INT (int), INTEGRATOR (td_integrator, JSON "euler"/"heun").
 * min_open/max_open: true means the bound itself is excluded. live: may change between
 * steps (server `set`, a stage's "set"); section: the scene section holding the initial
 * value ("tissue" or "dynamics"); doc: one line for `help`, SCENE.md and the HDF5 docs.
 * Ranges are wide on purpose (users probe extremes); they exclude only values for
 * which the model is undefined or a step cannot be taken.
 */
#define TD_PARAM_ROWS(X)                                                                       \
    X(p0, DOUBLE, 3.9, 0.0, true, 100.0, false, true, "tissue",                                \
      "target shape index P0/sqrt(A0), same for every cell")                                   \
    X(kA, DOUBLE, 0.5, 0.0, false, 1e6, false, true, "tissue", "area stiffness")               \
    X(kP, DOUBLE, 1.0, 0.0, false, 1e6, false, true, "tissue", "perimeter stiffness")          \
    X(v, DOUBLE, 0.12, 0.0, false, 1e4, false, true, "dynamics", "motility speed v0")          \
    X(Dr, DOUBLE, 0.5, 0.0, false, 1e6, false, true, "dynamics",                               \
      "rotational diffusion of the polarity angle")                                            \
    X(l_T1, DOUBLE, 0.07, 0.0, true, 10.0, false, true, "dynamics",                            \
      "edge length below which a T1 transition happens")                                       \
    X(t1_new_length, DOUBLE, 0.105, 0.0, true, 10.0, false, true, "dynamics",                  \
      "length of the edge a T1 creates (must exceed l_T1; default 1.5 l_T1, the paper is "     \
      "silent)")                                                                               \
    X(shear_rate, DOUBLE, 7.36e-5, -1e3, false, 1e3, false, true, "dynamics",                  \
      "imposed shear rate d(gamma)/dt")                                                        \
    X(dt, DOUBLE, 0.01, 0.0, true, 10.0, false, true, "dynamics", "time step")                 \
    X(zeta, DOUBLE, 1.0, 0.0, true, 1e6, false, true, "dynamics", "drag coefficient")          \
    X(motility_weight_sum, DOUBLE, 2.0 / 7.0, 0.0, false, 10.0, false, true, "dynamics",       \
      "sum of the motility weights w_i at a vertex (2/7 reproduces the paper, "                \
      "docs/VALIDATION.md; 1/6 is its literal formula)")                                       \
    X(max_move_fraction, DOUBLE, 0.5, 0.0, true, 100.0, false, true, "dynamics",               \
      "instability guard: a vertex may move at most this fraction of l_T1 per step")           \
    X(max_substeps, INT, 1, 1.0, false, 1000.0, false, true, "dynamics",                       \
      "1: a too-large move is an instability; >1: retry the step as up to this many "          \
      "sub-steps")                                                                             \
    X(integrator, INTEGRATOR, TD_INTEGRATOR_EULER, 0.0, false, 1.0, false, true, "dynamics",   \
      "\"euler\" (explicit Euler, the paper's) or \"heun\" (predictor-corrector)")            \
    X(vertex_temperature, DOUBLE, 0.0, 0.0, false, 1e3, false, true, "dynamics",               \
      "translational noise on the vertices (Brownian vertex dynamics): each coordinate "       \
      "diffuses with D = vertex_temperature / zeta; 0: none, at no cost")

#define TD_PARAM_CTYPE_DOUBLE double
#define TD_PARAM_CTYPE_INT int
#define TD_PARAM_CTYPE_INTEGRATOR td_integrator
#define TD_PARAM_FIELD(name, type, ...) TD_PARAM_CTYPE_##type name;

/* The model's parameters (see TD_PARAM_ROWS); td_sim_set_params applies all or nothing. */
typedef struct {
    TD_PARAM_ROWS(TD_PARAM_FIELD)
} td_params;

typedef enum {
    TD_PTYPE_DOUBLE = 0,     /* double field; JSON number */
    TD_PTYPE_INT = 1,        /* int field; JSON number that is an integer */
    TD_PTYPE_INTEGRATOR = 2, /* td_integrator field; JSON string "euler" or "heun" */
    TD_PTYPE_UINT64 = 3      /* uint64_t field; JSON integer up to 2^53 */
} td_param_type;

/*
 * One row of the table as data. Live rows are the fields of td_params (offset into
 * td_params); the rows after them, live = false, are the quantities fixed when the
 * tissue is built, fields of td_lattice (offset into td_lattice): changing one needs
 * a new tissue (the server's reset), never a `set`.
 */
typedef struct {
    const char *name;    /* JSON key and C field name, e.g. "shear_rate" */
    size_t offset;       /* offsetof(td_params or td_lattice, field) */
    int type;            /* td_param_type */
    double def;          /* default (integrator: enum value) */
    double min, max;     /* allowed range (integrator: enum values) */
    bool min_open;       /* true: value must be > min (not >= min) */
    bool max_open;       /* true: value must be < max */
    bool live;           /* may change between steps; false: fixed with the tissue */
    const char *section; /* scene section holding the value: "tissue" or "dynamics" */
    const char *doc;     /* one line for `help`, docs/SCENE.md and HDF5_LAYOUT.md */
} td_param_info;

/* The whole table, live rows first; *n (if non-NULL) gets its length. Static. */
const td_param_info *td_param_table(int *n);
/* Number of live rows (the fields of td_params, rows 0 .. n_live-1). */
int td_param_n_live(void);
/* Row by name, NULL if none. */
const td_param_info *td_param_find(const char *name);
/* A row's value as a double; base is a td_params (live rows) or a td_lattice (fixed). */
double td_param_get(const td_param_info *info, const void *base);
/* Store a value (already checked) into its field; integers and enums are converted. */
void td_param_put(const td_param_info *info, void *base, double value);
/* The row's own range check (finite, bounds, integer-ness); message "name: ...". */
td_status td_param_check(const td_param_info *info, double value, td_error *err);

/* Every row's default. */
void td_params_default(td_params *p);
/* Each row's range, then the cross-field rules; the message names the offending field. */
td_status td_params_validate(const td_params *p, td_error *err);

/* The initial tissue: a lattice of regular hexagons of edge 1. */
typedef struct {
    int cols;            /* hexagons per row (>= 2) */
    int rows;            /* rows of hexagons (even, >= 2) */
    double bidispersity; /* large/small target perimeter ratio; 1 = monodisperse */
    uint64_t seed;       /* seeds the random generator (types, polarities, noise, T1 order) */
} td_lattice;

/* The fixed rows of a lattice (bidispersity, seed) against their table ranges; td_sim_create
   calls it. cols and rows have their own shape rules (lattice.c). */
td_status td_lattice_validate_fixed(const td_lattice *lat, td_error *err);

/* Randomisation then relaxation (the paper's preparation). Times of 0 skip a phase. */
typedef struct {
    double v;          /* motility during randomisation (paper: 4.0) */
    double Dr;         /* rotational diffusion during randomisation (paper: 0.25) */
    double time;       /* randomisation time (paper: 14.5) */
    double relax_time; /* relaxation at v = 0, no shear (paper: 5.5) */
    double motility_weight_sum; /* weight sum during randomisation (1/6, see td_prepare_default) */
} td_prepare;

void td_prepare_default(td_prepare *p);

typedef struct td_sim td_sim;

/* Build the hexagonal tissue, assign small/large cells at random, random polarities. */
td_sim *td_sim_create(const td_lattice *lat, const td_params *params, td_error *err);
/* The same, returning NULL with TD_ERR_CANCELLED ("cancelled") soon after *cancel becomes
   non-zero (another thread sets it; looked at every 65536 cells: a 4,000,000-cell tissue
   takes seconds to build). cancel may be NULL. */
td_sim *td_sim_create_cancellable(const td_lattice *lat, const td_params *params,
                                  const atomic_int *cancel, td_error *err);
void td_sim_free(td_sim *sim);

/*
 * Run the preparation protocol with T1s on and no shear (sub-stepping, up to
 * 64 sub-steps, any step whose move exceeds the guard), then restore the
 * sim's own parameters and reset step, time, strain and the T1 count to 0
 * (the preparation's T1 count is returned in *t1_during_prepare if non-NULL).
 */
td_status td_sim_prepare(td_sim *sim, const td_prepare *prep, int64_t *t1_during_prepare,
                         td_error *err);
/* The same, stopping with TD_ERR_CANCELLED ("cancelled") soon after *cancel becomes
   non-zero (another thread sets it; checked every few hundred steps, fewer on large
   tissues). A cancelled sim is mid-preparation: only td_sim_free it. cancel may be NULL. */
td_status td_sim_prepare_cancellable(td_sim *sim, const td_prepare *prep, const atomic_int *cancel,
                                     int64_t *t1_during_prepare, td_error *err);

/* Parameters: set validates first and changes nothing on error. */
td_status td_sim_set_params(td_sim *sim, const td_params *params, td_error *err);
void td_sim_get_params(const td_sim *sim, td_params *out);

/*
 * Advance nsteps steps. Returns TD_OK, or TD_ERR_UNSTABLE with a message
 * naming the step, the vertex or cell and the likely cause; the state is then
 * the last good one (as it was before the failing step) and may be read,
 * exported or stepped again after changing parameters.
 */
td_status td_sim_step(td_sim *sim, int64_t nsteps, td_error *err);

/* Tissue-level observables; computed on demand only. */
typedef struct {
    double sxx, sxy, syy;          /* plain mean over cells of the cell stress (paper) */
    double sxx_aw, sxy_aw, syy_aw; /* area-weighted mean (global virial stress) */
    double energy;                 /* elastic energy per cell */
    double shape_index;            /* <P / sqrt(A)> */
    double area_sum;               /* sum of cell areas (equals Lx*Ly) */
    double min_area;
} td_observables;

td_status td_sim_measure(td_sim *sim, td_observables *out, td_error *err);

/* Per-cell quantities, arrays of length n_cells (any may be NULL). */
typedef struct {
    double *area, *perimeter;
    double *pressure; /* Pi = -kA (A - A0) */
    double *tension;  /* T = kP (P - P0) */
    double *sxx, *sxy, *syy;
} td_cell_fields;

td_status td_sim_cell_fields(td_sim *sim, const td_cell_fields *out, td_error *err);

/* Read-only view of the state; pointers valid until the next mutating call. */
typedef struct {
    int n_cells, n_vertices;
    const double *x, *y;     /* vertex positions, length n_vertices */
    const double *theta;     /* cell polarity angles, length n_cells */
    const double *A0, *P0;   /* target area and perimeter per cell */
    const uint8_t *cell_type;/* 0 small, 1 large */
    const int *vertex_neighbors; /* 3 per vertex */
    const int *vertex_cells;     /* 3 per vertex */
    double Lx, Ly;
    double gamma;            /* accumulated strain (unbounded) */
    double delta;            /* Lees-Edwards offset, folded into [0, Lx) */
    double time;
    int64_t step;
    int64_t t1_count;
} td_view;

void td_sim_view(const td_sim *sim, td_view *out);
/* The cell's CCW vertex list; returns its length, sets *verts. */
int td_sim_cell_vertices(const td_sim *sim, int cell, const int **verts);
/* Total number of entries in all cell vertex lists (= 6 N on a torus). */
int td_sim_total_cell_vertices(const td_sim *sim);
/* CSR form of the cell lists: offsets has n_cells+1 entries, indices total entries. */
void td_sim_cells_csr(const td_sim *sim, int *offsets, int *indices);

/* Check V = 2N, E = 3N, 3 distinct cells per vertex, list/adjacency consistency,
   CCW orientation (positive areas) and edge closure. */
td_status td_sim_check_topology(td_sim *sim, td_error *err);

/* Total elastic energy E and the elastic force on every vertex (for tests). */
double td_sim_energy(td_sim *sim);
void td_sim_elastic_forces(td_sim *sim, double *fx, double *fy);

/* Direct manipulation (tests, tools): positions are wrapped into the box. */
void td_sim_set_vertex(td_sim *sim, int vertex, double x, double y);
void td_sim_translate(td_sim *sim, double dx, double dy);
/* Apply an affine shear step: x += dgamma*(y - Ly/2), gamma += dgamma. */
void td_sim_affine_shear(td_sim *sim, double dgamma);
/* Set the strain (and so the Lees-Edwards offset) without moving vertices. */
void td_sim_set_strain(td_sim *sim, double gamma);

/*
 * Full state for checkpoints and exact restart. td_sim_export_state fills a
 * td_state whose arrays it allocates (free with td_state_free);
 * td_sim_from_state rebuilds a sim that continues bit-for-bit.
 */
typedef struct {
    int n_cells, n_vertices, n_cell_entries;
    double Lx, Ly, gamma, time;
    int64_t step, t1_count;
    double *x, *y;       /* n_vertices */
    double *theta, *A0;  /* n_cells */
    uint8_t *cell_type;  /* n_cells */
    int *cell_offsets;   /* n_cells + 1 */
    int *cell_indices;   /* n_cell_entries */
    uint64_t rng_state[4];
    uint64_t rng_extra[2]; /* generator's cached normal deviate: [0] flag, [1] bits */
    double bidispersity;
    uint64_t seed;
    td_params params;
} td_state;

td_status td_sim_export_state(const td_sim *sim, td_state *out, td_error *err);
void td_state_free(td_state *st);
td_sim *td_sim_from_state(const td_state *st, td_error *err);

/*
 * Threads for one large tissue. td_sim_set_threads gives the sim its own
 * pool of that many threads in all (1: none; [1, 256], else TD_ERR_INVALID);
 * td_sim_attach_pool makes it use a pool the caller owns and frees after the
 * sim (NULL: none), e.g. one pool shared by an ensemble's sims. Tissues
 * below a measured size run on the calling thread whatever the count.
 * Results are bit-identical for every thread count: each pass is split in
 * fixed ranges, no element's arithmetic depends on the split, and no sum
 * runs across ranges.
 */
struct td_pool;
td_status td_sim_set_threads(td_sim *sim, int threads, td_error *err);
void td_sim_attach_pool(td_sim *sim, struct td_pool *pool);
int td_sim_threads(const td_sim *sim);

/* The one error helper of every layer: set err's code and printf-style message (err may be
   NULL) and return code, so that `return td_fail(err, TD_ERR_INVALID, "...", ...);` reads. */
td_status td_fail(td_error *err, td_status code, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* Human-readable name of a status code. */
const char *td_status_name(td_status s);

#endif
