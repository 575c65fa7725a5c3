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
#include <stddef.h>
#include <stdint.h>

#define TD_ENGINE_VERSION "0.1.0"

typedef enum {
    TD_OK = 0,
    TD_ERR_INVALID = 1,  /* bad argument or out-of-range parameter */
    TD_ERR_NOMEM = 2,    /* allocation failed */
    TD_ERR_UNSTABLE = 3, /* numerical instability: state left at last good step */
    TD_ERR_TOPOLOGY = 4, /* topology invariant broken (a bug, or a corrupt state) */
    TD_ERR_STATE = 5     /* an imported state is inconsistent */
} td_status;

typedef struct {
    td_status code;
    char msg[320];
} td_error;

/* Integrators for the overdamped equation of motion. */
typedef enum {
    TD_INTEGRATOR_EULER = 0, /* explicit Euler, the paper's */
    TD_INTEGRATOR_HEUN = 1   /* predictor-corrector (RK2) on the deterministic part */
} td_integrator;

/*
 * Every parameter that can change between steps. Ranges are enforced by
 * td_params_validate; td_sim_set_params applies all or nothing.
 */
typedef struct {
    double p0;           /* target shape index P0/sqrt(A0), same for all cells */
    double kA;           /* area stiffness */
    double kP;           /* perimeter stiffness */
    double v;            /* motility speed */
    double Dr;           /* rotational diffusion of the polarity angle */
    double l_T1;         /* edge length below which a T1 happens */
    double t1_new_length;/* length of the edge a T1 creates; must exceed l_T1 (flip-back guard) */
    double shear_rate;   /* imposed shear rate d(gamma)/dt */
    double dt;           /* time step */
    double zeta;         /* drag coefficient */
    double motility_weight_sum; /* sum_i w_i of the motility weights (open convention; default 2/7, 1/6 literal) */
    double max_move_fraction;   /* instability guard: a vertex's non-affine move in one step must stay below
                                   max_move_fraction * l_T1 */
    int max_substeps;    /* 1: a too-large move is an instability; >1: the step is retried as up to this
                            many equal sub-steps before it is declared unstable */
    td_integrator integrator;
} td_params;

/* The paper's Table I with p0 = 3.9, v = 0.12, shear rate 7.36e-5. */
void td_params_default(td_params *p);
/* Range checks; the message names the offending field. */
td_status td_params_validate(const td_params *p, td_error *err);

/* The initial tissue: a lattice of regular hexagons of edge 1. */
typedef struct {
    int cols;            /* hexagons per row (>= 2) */
    int rows;            /* rows of hexagons (even, >= 2) */
    double bidispersity; /* large/small target perimeter ratio; 1 = monodisperse */
    uint64_t seed;       /* seeds the random generator (types, polarities, noise, T1 order) */
} td_lattice;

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
void td_sim_free(td_sim *sim);

/*
 * Run the preparation protocol with T1s on and no shear (sub-stepping, up to
 * 64 sub-steps, any step whose move exceeds the guard), then restore the
 * sim's own parameters and reset step, time, strain and the T1 count to 0
 * (the preparation's T1 count is returned in *t1_during_prepare if non-NULL).
 */
td_status td_sim_prepare(td_sim *sim, const td_prepare *prep, int64_t *t1_during_prepare,
                         td_error *err);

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

/* Human-readable name of a status code. */
const char *td_status_name(td_status s);

#endif
