/*
 * Run recordings: an H5MD-like file written with SWMR (layout in
 * docs/HDF5_LAYOUT.md). Every group, attribute and dataset is created in
 * td_rec_create, before H5Fstart_swmr_write, because SWMR forbids creating
 * objects later; after that the only changes are appends to chunked
 * datasets, which a SWMR reader sees after each flush.
 */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <sys/stat.h>
#include <unistd.h>

#include "h5util.h"
#include "tissued/ensemble.h"
#include "tissued/h5.h"
#include "tissued_build.h"

/*
 * The sample table's quantities (scene.h: td_sample_quantity_name, td_sample_quantity) under
 * their HDF5 names, in the file's dataset-creation order (the table's differs: area_sum before
 * min_area there). Every row of the table has exactly one row here: the count is checked when
 * this compiles, the names when a recording is created (rec_match_quantities), and tests/h5's
 * h5-quantities checks that each quantity's recorded value is the table's. t1_count, the
 * table's last, is last here too: a separate dataset (int64 in a single run).
 */
static const struct {
    const char *h5, *sample;
} rec_quantities[] = {
    {"stress_xx", "sxx"},       {"stress_xy", "sxy"},       {"stress_yy", "syy"},
    {"stress_xx_aw", "sxx_aw"}, {"stress_xy_aw", "sxy_aw"}, {"stress_yy_aw", "syy_aw"},
    {"energy", "energy"},       {"shape_index", "shape_index"}, {"min_area", "min_area"},
    {"area_sum", "area_sum"},   {"t1_count", "t1_count"},
};
_Static_assert(sizeof rec_quantities / sizeof rec_quantities[0] == TD_SAMPLE_N_QUANTITIES,
               "every quantity of the sample table (src/scene/sample.c) needs an HDF5 name here");

/* Time-series datasets of the observables (all share one step and one time dataset). The
   first OBS_N_REPLICA (rec_quantities but t1_count) differ between replicas (with R > 1:
   value = the ensemble mean, plus se and the per-replica values); strain and shear_rate are
   common to every replica. */
enum {
    OBS_N_REPLICA = TD_SAMPLE_N_QUANTITIES - 1,
    OBS_STRAIN = OBS_N_REPLICA,
    OBS_SHEAR_RATE,
    OBS_N_DOUBLE
};
/* t1_count's index among the per-replica series (mean, se, replicas): after the doubles */
#define OBS_T1 OBS_N_REPLICA

static const char *obs_name(int i)
{
    return i < OBS_N_REPLICA ? rec_quantities[i].h5 : i == OBS_STRAIN ? "strain" : "shear_rate";
}

const char *td_rec_quantity_h5_name(int q)
{
    const char *name = td_sample_quantity_name(q);
    for (int i = 0; name && i < TD_SAMPLE_N_QUANTITIES; i++)
        if (strcmp(rec_quantities[i].sample, name) == 0)
            return rec_quantities[i].h5;
    return NULL;
}

/* rec_quantities' rows as sample-table indices (out[i] = q), or -1 when a row names no
   quantity of the table, two rows name the same one, or t1_count is not last in both. */
static int rec_match_quantities(int out[TD_SAMPLE_N_QUANTITIES])
{
    for (int i = 0; i < TD_SAMPLE_N_QUANTITIES; i++) {
        out[i] = -1;
        for (int q = 0; q < TD_SAMPLE_N_QUANTITIES; q++)
            if (strcmp(rec_quantities[i].sample, td_sample_quantity_name(q)) == 0)
                out[i] = q;
        for (int j = 0; j < i; j++)
            if (out[j] == out[i])
                return -1;
        if (out[i] < 0)
            return -1;
    }
    return out[OBS_T1] == TD_SAMPLE_N_QUANTITIES - 1 ? 0 : -1;
}

/* Per-cell snapshot fields under /particles/cells/<name>/value, shape [frame, N]. */
enum { CF_A0, CF_P0, CF_AREA, CF_PERIM, CF_TENSION, CF_PRESSURE, CF_POLARITY, CF_N_DOUBLE };
static const char *const cell_field_names[CF_N_DOUBLE] = {
    "A0", "P0", "area", "perimeter", "tension", "pressure", "polarity"};

/* One replica's snapshot datasets: /particles and /tissue (R = 1), /replicas/<r>/... (R > 1). */
typedef struct {
    td_h5_ext step, time, position, cell_field[CF_N_DOUBLE], cell_type;
    td_h5_ext le_strain, le_offset;
    td_h5_ext cell_offsets, cell_start, cell_count, cell_indices;
    td_h5_ext edge_start, edge_count, edge_vertices, edge_cells, edge_tension;
} rec_frames;

#define FRAMES_N_EXTS (15 + CF_N_DOUBLE)

static int frames_exts(rec_frames *f, td_h5_ext **out)
{
    td_h5_ext *fixed[] = {&f->step, &f->time, &f->position, &f->cell_type, &f->le_strain,
                          &f->le_offset, &f->cell_offsets, &f->cell_start, &f->cell_count,
                          &f->cell_indices, &f->edge_start, &f->edge_count, &f->edge_vertices,
                          &f->edge_cells, &f->edge_tension};
    int n = 0;
    for (size_t i = 0; i < sizeof fixed / sizeof fixed[0]; i++)
        out[n++] = fixed[i];
    for (int i = 0; i < CF_N_DOUBLE; i++)
        out[n++] = &f->cell_field[i];
    return n;
}

struct td_rec {
    hid_t file;
    bool close_failed; /* the file's last data did not reach the disk (td_h5_close_file) */
    char *path;
    int replicas;
    int n_cells, n_vertices;
    int quantity[TD_SAMPLE_N_QUANTITIES]; /* rec_quantities' rows as sample-table indices */
    int flush_every;
    double flush_seconds;
    int64_t n_samples, n_snapshots;
    double last_flush_wall;

    /* Observable samples not yet in the file: written with one append per dataset at the
       next flush (a SWMR reader sees data only after a flush anyway). Per-replica series
       hold R values per sample (sample-major), common ones one. */
    int n_pend, cap_pend;
    int64_t *pend_step, *pend_t1;
    double *pend_time, *pend_vals[OBS_N_DOUBLE];
    int32_t *pend_stage;
    double *pend_mean[OBS_N_REPLICA + 1], *pend_se[OBS_N_REPLICA + 1]; /* R > 1 only */
    double *t1_scratch; /* [R]: one sample's T1 counts as doubles */

    td_h5_ext obs_step, obs_time, obs[OBS_N_DOUBLE], obs_t1, obs_stage;
    td_h5_ext obs_se[OBS_N_REPLICA + 1], obs_rep[OBS_N_REPLICA + 1]; /* R > 1 only */

    rec_frames *frames; /* [replicas] */

    td_h5_ext param_log;
    hid_t param_row_type;
    hid_t last_flush_ds;

    /* snapshot scratch buffers, sized at create, shared by the replicas */
    double *xy, *fields[CF_N_DOUBLE];
    int *offsets, *indices, *edge_v, *edge_c;
    double *edge_t;
    int max_entries, max_edges;
};

void td_rec_options_default(td_rec_options *o)
{
    memset(o, 0, sizeof *o);
    o->scene_json = NULL;
    o->author = NULL;
    o->flush_every = 100;
    o->flush_seconds = 1.0;
    o->deflate = 4;
    o->overwrite = false;
}

static double wall_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void utc_now(char *buf, size_t n)
{
    time_t t = time(NULL);
    struct tm tm;
    gmtime_r(&t, &tm);
    strftime(buf, n, "%Y-%m-%dT%H:%M:%SZ", &tm);
}

/* Every appendable dataset of a recorder but the snapshots', for initialisation and closing. */
static int rec_exts(td_rec *r, td_h5_ext **out)
{
    td_h5_ext *fixed[] = {&r->obs_step, &r->obs_time, &r->obs_t1, &r->obs_stage, &r->param_log};
    int n = 0;
    for (size_t i = 0; i < sizeof fixed / sizeof fixed[0]; i++)
        out[n++] = fixed[i];
    for (int i = 0; i < OBS_N_DOUBLE; i++)
        out[n++] = &r->obs[i];
    for (int i = 0; i <= OBS_N_REPLICA; i++) {
        out[n++] = &r->obs_se[i];
        out[n++] = &r->obs_rep[i];
    }
    return n;
}

#define REC_MAX_EXTS (5 + OBS_N_DOUBLE + 2 * (OBS_N_REPLICA + 1))

/* Mark every dataset id invalid, so that closing closes only what exists. */
static void rec_init_ids(td_rec *r)
{
    r->file = r->param_row_type = r->last_flush_ds = -1;
    td_h5_ext *all[REC_MAX_EXTS > FRAMES_N_EXTS ? REC_MAX_EXTS : FRAMES_N_EXTS];
    int n = rec_exts(r, all);
    for (int i = 0; i < n; i++)
        all[i]->ds = -1;
    for (int k = 0; r->frames && k < r->replicas; k++) {
        n = frames_exts(&r->frames[k], all);
        for (int i = 0; i < n; i++)
            all[i]->ds = -1;
    }
}

static void rec_close_ids(td_rec *r)
{
    td_h5_ext *all[REC_MAX_EXTS > FRAMES_N_EXTS ? REC_MAX_EXTS : FRAMES_N_EXTS];
    int n = rec_exts(r, all);
    for (int i = 0; i < n; i++)
        td_h5_ext_close(all[i]);
    for (int k = 0; r->frames && k < r->replicas; k++) {
        n = frames_exts(&r->frames[k], all);
        for (int i = 0; i < n; i++)
            td_h5_ext_close(all[i]);
    }
    if (r->param_row_type >= 0)
        H5Tclose(r->param_row_type);
    r->param_row_type = -1;
    if (r->last_flush_ds >= 0)
        H5Dclose(r->last_flush_ds);
    r->last_flush_ds = -1;
    if (r->file >= 0 && td_h5_close_file(r->file) < 0)
        r->close_failed = true;
    r->file = -1;
}

static void rec_free(td_rec *r)
{
    if (!r)
        return;
    rec_close_ids(r);
    free(r->path);
    free(r->xy);
    for (int i = 0; i < CF_N_DOUBLE; i++)
        free(r->fields[i]);
    free(r->offsets);
    free(r->indices);
    free(r->edge_v);
    free(r->edge_c);
    free(r->edge_t);
    free(r->pend_step);
    free(r->pend_t1);
    free(r->pend_time);
    free(r->pend_stage);
    for (int i = 0; i < OBS_N_DOUBLE; i++)
        free(r->pend_vals[i]);
    for (int i = 0; i <= OBS_N_REPLICA; i++) {
        free(r->pend_mean[i]);
        free(r->pend_se[i]);
    }
    free(r->t1_scratch);
    free(r->frames);
    free(r);
}

static int link_hard(hid_t file, const char *target, const char *name)
{
    hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
    H5Pset_create_intermediate_group(lcpl, 1);
    herr_t rc = H5Lcreate_hard(file, target, file, name, lcpl, H5P_DEFAULT);
    H5Pclose(lcpl);
    return rc < 0 ? -1 : 0;
}

/* /parameters: every parameter at the start as an attribute, plus the tissue size. */
static int write_parameters(hid_t f, const td_sim *sim, const td_state *st)
{
    hid_t g = td_h5_group(f, "parameters");
    if (g < 0)
        return -1;
    td_params p;
    td_sim_get_params(sim, &p);
    int rc = 0;
    const td_param_info *t = td_param_table(NULL);
    for (int i = 0; i < td_param_n_live(); i++) {
        double d = td_param_get(&t[i], &p);
        int32_t k = (int32_t)d;
        rc |= t[i].type == TD_PTYPE_DOUBLE ? td_h5_attr_f64(g, t[i].name, &d, 1)
                                           : td_h5_attr_i32(g, t[i].name, &k, 1);
    }
    rc |= td_h5_attr_str(g, "integrator_name", p.integrator == TD_INTEGRATOR_HEUN ? "heun" : "euler");
    int64_t n[2] = {st->n_cells, st->n_vertices};
    rc |= td_h5_attr_i64(g, "n_cells", &n[0], 1);
    rc |= td_h5_attr_i64(g, "n_vertices", &n[1], 1);
    double box[2] = {st->Lx, st->Ly};
    rc |= td_h5_attr_f64(g, "box", box, 2);
    rc |= td_h5_attr_f64(g, "bidispersity", &st->bidispersity, 1);
    rc |= td_h5_attr_u64(g, "seed", &st->seed, 1);
    H5Gclose(g);
    return rc;
}

/* With R > 1: /provenance@replicas and the replicas' seeds (/provenance/replica_seeds [R]). */
static int write_replicas(hid_t g, int replicas, const uint64_t *seeds)
{
    if (replicas == 1)
        return 0; /* R = 1 files keep the single-run layout exactly */
    int64_t R = replicas;
    hsize_t n = (hsize_t)replicas;
    hid_t sp = H5Screate_simple(1, &n, NULL);
    hid_t d = sp >= 0 ? H5Dcreate2(g, "replica_seeds", H5T_STD_U64LE, sp, H5P_DEFAULT,
                                   H5P_DEFAULT, H5P_DEFAULT)
                      : -1;
    int rc = td_h5_attr_i64(g, "replicas", &R, 1);
    if (d < 0 || H5Dwrite(d, H5T_NATIVE_UINT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, seeds) < 0)
        rc = -1;
    if (d >= 0)
        H5Dclose(d);
    if (sp >= 0)
        H5Sclose(sp);
    return rc;
}

static int write_provenance(td_rec *r, const td_rec_options *o, const td_state *st,
                            const uint64_t *seeds)
{
    hid_t g = td_h5_group(r->file, "provenance");
    if (g < 0)
        return -1;
    char now[32];
    utc_now(now, sizeof now);
    int rc = td_h5_attr_str(g, "format", TD_REC_FORMAT) |
             td_h5_attr_str(g, "layout_version", TD_H5_LAYOUT_VERSION) |
             td_h5_attr_str(g, "program", "tissued") |
             td_h5_attr_str(g, "version", TISSUED_VERSION) |
             td_h5_attr_str(g, "git_hash", TISSUED_GIT_HASH) |
             td_h5_attr_str(g, "engine_version", TD_ENGINE_VERSION) |
             td_h5_attr_str(g, "created_utc", now) | td_h5_attr_u64(g, "seed", &st->seed, 1);
    int64_t start[2] = {st->step, 0};
    rc |= td_h5_attr_i64(g, "start_step", &start[0], 1);
    rc |= td_h5_attr_f64(g, "start_time", &st->time, 1);
    rc |= td_h5_write_str_dataset(g, "scene_json", o->scene_json ? o->scene_json : "");
    rc |= write_replicas(g, r->replicas, seeds);
    /* Rewritten at every flush: the time the file was last made consistent. */
    hid_t t = H5Tcopy(H5T_C_S1);
    H5Tset_size(t, 32);
    hid_t sp = H5Screate(H5S_SCALAR);
    r->last_flush_ds = H5Dcreate2(g, "last_flush_utc", t, sp, H5P_DEFAULT, H5P_DEFAULT,
                                  H5P_DEFAULT);
    char buf[32] = {0};
    memcpy(buf, now, strlen(now));
    if (r->last_flush_ds < 0 ||
        H5Dwrite(r->last_flush_ds, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf) < 0)
        rc = -1;
    H5Sclose(sp);
    H5Tclose(t);
    /* The parameter log: one row per change, the first row the parameters at the start. */
    r->param_row_type = td_h5_param_row_type();
    hid_t ft = r->param_row_type >= 0 ? H5Tcopy(r->param_row_type) : -1;
    if (ft < 0 || H5Tpack(ft) < 0 ||
        td_h5_ext_create(&r->param_log, g, "parameter_log", ft, r->param_row_type, 1, NULL, 64,
                         -1) < 0)
        rc = -1;
    if (ft >= 0)
        H5Tclose(ft);
    H5Gclose(g);
    return rc;
}

static hsize_t min_h(hsize_t a, hsize_t b) { return a < b ? a : b; }

/* "prefix" + name in buf (prefix "" for the single-run layout, "replicas/3/" for a replica). */
static const char *at(char *buf, size_t n, const char *prefix, const char *name)
{
    snprintf(buf, n, "%s%s", prefix, name);
    return buf;
}

/*
 * Observables: /observables/<name>/{step,time,value}, step and time shared by hard links.
 * With R > 1 every per-replica series also has se [n] and replicas [n, R], and its value is
 * the ensemble mean (float64, t1_count too).
 */
static int create_observables(td_rec *r)
{
    hid_t f = r->file;
    bool ens = r->replicas > 1;
    hsize_t R = (hsize_t)r->replicas;
    if (td_h5_ext_create(&r->obs_step, f, "observables/stress_xy/step", H5T_STD_I64LE,
                         H5T_NATIVE_INT64, 1, NULL, 1024, -1) < 0 ||
        td_h5_ext_create(&r->obs_time, f, "observables/stress_xy/time", H5T_IEEE_F64LE,
                         H5T_NATIVE_DOUBLE, 1, NULL, 1024, -1) < 0)
        return -1;
    char name[128];
    for (int i = 0; i < OBS_N_DOUBLE; i++) {
        snprintf(name, sizeof name, "observables/%s/value", obs_name(i));
        if (td_h5_ext_create(&r->obs[i], f, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, 1, NULL,
                             1024, -1) < 0)
            return -1;
    }
    if ((ens ? td_h5_ext_create(&r->obs_t1, f, "observables/t1_count/value", H5T_IEEE_F64LE,
                                H5T_NATIVE_DOUBLE, 1, NULL, 1024, -1)
             : td_h5_ext_create(&r->obs_t1, f, "observables/t1_count/value", H5T_STD_I64LE,
                                H5T_NATIVE_INT64, 1, NULL, 1024, -1)) < 0 ||
        td_h5_ext_create(&r->obs_stage, f, "observables/stage/value", H5T_STD_I32LE,
                         H5T_NATIVE_INT32, 1, NULL, 1024, -1) < 0)
        return -1;
    /* chunks of about 1024 values, whatever R */
    hsize_t rows = R >= 1024 ? 1 : 1024 / R;
    for (int i = 0; ens && i <= OBS_N_REPLICA; i++) {
        const char *n = i < OBS_N_REPLICA ? obs_name(i) : "t1_count";
        bool t1 = i == OBS_T1;
        snprintf(name, sizeof name, "observables/%s/se", n);
        if (td_h5_ext_create(&r->obs_se[i], f, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, 1, NULL,
                             1024, -1) < 0)
            return -1;
        snprintf(name, sizeof name, "observables/%s/replicas", n);
        if (td_h5_ext_create(&r->obs_rep[i], f, name, t1 ? H5T_STD_I64LE : H5T_IEEE_F64LE,
                             t1 ? H5T_NATIVE_INT64 : H5T_NATIVE_DOUBLE, 2, &R, rows, -1) < 0)
            return -1;
    }
    const char *extra[] = {"t1_count", "stage"};
    for (int i = 0; i < OBS_N_DOUBLE + 2; i++) {
        const char *n = i < OBS_N_DOUBLE ? obs_name(i) : extra[i - OBS_N_DOUBLE];
        if (strcmp(n, "stress_xy") == 0)
            continue;
        char s[128], t[128];
        snprintf(s, sizeof s, "observables/%s/step", n);
        snprintf(t, sizeof t, "observables/%s/time", n);
        if (link_hard(f, "observables/stress_xy/step", s) < 0 ||
            link_hard(f, "observables/stress_xy/time", t) < 0)
            return -1;
    }
    return 0;
}

/* Snapshots of one replica under prefix: H5MD particle groups for vertices and cells, our
   tissue group for the rest. */
static int create_snapshots(td_rec *r, rec_frames *fr, const char *prefix, const td_state *st,
                            int deflate)
{
    hid_t f = r->file;
    char b1[160], b2[160];
    hsize_t V = (hsize_t)st->n_vertices, N = (hsize_t)st->n_cells;
    hsize_t inner2[2] = {V, 2};
    if (td_h5_ext_create(&fr->step, f, at(b1, sizeof b1, prefix, "particles/vertices/position/step"),
                         H5T_STD_I64LE, H5T_NATIVE_INT64, 1, NULL, 256, -1) < 0 ||
        td_h5_ext_create(&fr->time, f, at(b1, sizeof b1, prefix, "particles/vertices/position/time"),
                         H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, 1, NULL, 256, -1) < 0 ||
        td_h5_ext_create(&fr->position, f,
                         at(b1, sizeof b1, prefix, "particles/vertices/position/value"),
                         H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, 3, inner2, 1, deflate) < 0)
        return -1;
    /* H5MD box (every particle group has one): fixed edges; the Lees-Edwards strain and
       offset are time series in /tissue. */
    const char *boxes[] = {"particles/vertices/box", "particles/cells/box"};
    for (int b = 0; b < 2; b++) {
        hid_t box = td_h5_group(f, at(b1, sizeof b1, prefix, boxes[b]));
        if (box < 0)
            return -1;
        int32_t dim = 2;
        double edges[2] = {st->Lx, st->Ly};
        int rc = td_h5_attr_i32(box, "dimension", &dim, 1) |
                 td_h5_attr_f64(box, "edges", edges, 2) |
                 td_h5_attr_str(box, "boundary", "lees-edwards periodic");
        H5Gclose(box);
        if (rc)
            return -1;
    }
    char pos_step[160], pos_time[160];
    at(pos_step, sizeof pos_step, prefix, "particles/vertices/position/step");
    at(pos_time, sizeof pos_time, prefix, "particles/vertices/position/time");
    if (link_hard(f, pos_step, at(b1, sizeof b1, prefix, "tissue/step")) < 0 ||
        link_hard(f, pos_time, at(b2, sizeof b2, prefix, "tissue/time")) < 0)
        return -1;
    char name[128];
    for (int i = 0; i < CF_N_DOUBLE; i++) {
        snprintf(name, sizeof name, "particles/cells/%s/value", cell_field_names[i]);
        if (td_h5_ext_create(&fr->cell_field[i], f, at(b1, sizeof b1, prefix, name),
                             H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, 2, &N, 1, deflate) < 0)
            return -1;
    }
    if (td_h5_ext_create(&fr->cell_type, f, at(b1, sizeof b1, prefix, "particles/cells/type/value"),
                         H5T_STD_U8LE, H5T_NATIVE_UINT8, 2, &N, 1, deflate) < 0)
        return -1;
    for (int i = 0; i <= CF_N_DOUBLE; i++) {
        const char *n = i < CF_N_DOUBLE ? cell_field_names[i] : "type";
        char s[128], t[128];
        snprintf(s, sizeof s, "particles/cells/%s/step", n);
        snprintf(t, sizeof t, "particles/cells/%s/time", n);
        if (link_hard(f, pos_step, at(b1, sizeof b1, prefix, s)) < 0 ||
            link_hard(f, pos_time, at(b2, sizeof b2, prefix, t)) < 0)
            return -1;
    }
    /* Our group: Lees-Edwards per frame and the topology as CSR in flat appendable arrays. */
    hsize_t N1 = N + 1;
    hsize_t flat_chunk = min_h(65536, 6 * N > 1024 ? 6 * N : 1024);
    hsize_t two = 2;
    struct {
        td_h5_ext *e;
        const char *name;
        hid_t ft, mt;
        int rank;
        const hsize_t *inner;
        hsize_t rows;
        int deflate;
    } ds[] = {
        {&fr->le_strain, "tissue/lees_edwards/strain", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, 1, NULL, 256, -1},
        {&fr->le_offset, "tissue/lees_edwards/offset", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, 1, NULL, 256, -1},
        {&fr->cell_offsets, "tissue/cells/offsets", H5T_STD_I32LE, H5T_NATIVE_INT32, 2, &N1, 1, deflate},
        {&fr->cell_start, "tissue/cells/start", H5T_STD_I64LE, H5T_NATIVE_INT64, 1, NULL, 256, -1},
        {&fr->cell_count, "tissue/cells/count", H5T_STD_I64LE, H5T_NATIVE_INT64, 1, NULL, 256, -1},
        {&fr->cell_indices, "tissue/cells/indices", H5T_STD_I32LE, H5T_NATIVE_INT32, 1, NULL, flat_chunk, deflate},
        {&fr->edge_start, "tissue/edges/start", H5T_STD_I64LE, H5T_NATIVE_INT64, 1, NULL, 256, -1},
        {&fr->edge_count, "tissue/edges/count", H5T_STD_I64LE, H5T_NATIVE_INT64, 1, NULL, 256, -1},
        {&fr->edge_vertices, "tissue/edges/vertices", H5T_STD_I32LE, H5T_NATIVE_INT32, 2, &two, flat_chunk / 2, deflate},
        {&fr->edge_cells, "tissue/edges/cells", H5T_STD_I32LE, H5T_NATIVE_INT32, 2, &two, flat_chunk / 2, deflate},
        {&fr->edge_tension, "tissue/edges/tension", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, 1, NULL, flat_chunk / 2, deflate},
    };
    for (size_t i = 0; i < sizeof ds / sizeof ds[0]; i++)
        if (td_h5_ext_create(ds[i].e, f, at(b1, sizeof b1, prefix, ds[i].name), ds[i].ft,
                             ds[i].mt, ds[i].rank, ds[i].inner, ds[i].rows, ds[i].deflate) < 0)
            return -1;
    return 0;
}

/*
 * Every replica's snapshot datasets. R = 1: /particles and /tissue. R > 1: /replicas/<r>/
 * holds replica r's (with @seed), and /particles, /tissue are hard links to replica 0's, so
 * that a reader of single runs shows replica 0.
 */
static int create_all_snapshots(td_rec *r, const td_state *st, const uint64_t *seeds,
                                int deflate)
{
    if (r->replicas == 1)
        return create_snapshots(r, &r->frames[0], "", st, deflate);
    char prefix[64];
    for (int k = 0; k < r->replicas; k++) {
        snprintf(prefix, sizeof prefix, "replicas/%d", k);
        hid_t g = td_h5_group(r->file, prefix);
        if (g < 0)
            return -1;
        int rc = td_h5_attr_u64(g, "seed", &seeds[k], 1);
        H5Gclose(g);
        snprintf(prefix, sizeof prefix, "replicas/%d/", k);
        if (rc || create_snapshots(r, &r->frames[k], prefix, st, deflate) < 0)
            return -1;
    }
    return link_hard(r->file, "replicas/0/particles", "particles") |
           link_hard(r->file, "replicas/0/tissue", "tissue");
}

static int alloc_buffers(td_rec *r)
{
    int N = r->n_cells, V = r->n_vertices;
    /* A T1 keeps the total number of polygon entries (6 N on a torus); allow growth anyway. */
    r->max_entries = 6 * N + 64;
    r->max_edges = 3 * V / 2 + 8;
    r->xy = malloc(sizeof(double) * 2 * (size_t)V);
    for (int i = 0; i < CF_N_DOUBLE; i++)
        r->fields[i] = malloc(sizeof(double) * (size_t)N);
    r->offsets = malloc(sizeof(int) * (size_t)(N + 1));
    r->indices = malloc(sizeof(int) * (size_t)r->max_entries);
    r->edge_v = malloc(sizeof(int) * 2 * (size_t)r->max_edges);
    r->edge_c = malloc(sizeof(int) * 2 * (size_t)r->max_edges);
    r->edge_t = malloc(sizeof(double) * (size_t)r->max_edges);
    size_t cap = (size_t)r->flush_every, R = (size_t)r->replicas;
    r->cap_pend = r->flush_every;
    r->pend_step = malloc(sizeof(int64_t) * cap);
    r->pend_t1 = malloc(sizeof(int64_t) * cap * R);
    r->pend_time = malloc(sizeof(double) * cap);
    r->pend_stage = malloc(sizeof(int32_t) * cap);
    for (int i = 0; i < OBS_N_DOUBLE; i++)
        if (!(r->pend_vals[i] = malloc(sizeof(double) * cap * (i < OBS_N_REPLICA ? R : 1))))
            return -1;
    if (!(r->t1_scratch = malloc(sizeof(double) * R)))
        return -1;
    for (int i = 0; R > 1 && i <= OBS_N_REPLICA; i++)
        if (!(r->pend_mean[i] = malloc(sizeof(double) * cap)) ||
            !(r->pend_se[i] = malloc(sizeof(double) * cap)))
            return -1;
    if (!r->xy || !r->offsets || !r->indices || !r->edge_v || !r->edge_c || !r->edge_t ||
        !r->pend_step || !r->pend_t1 || !r->pend_time || !r->pend_stage)
        return -1;
    for (int i = 0; i < CF_N_DOUBLE; i++)
        if (!r->fields[i])
            return -1;
    return 0;
}

/* The states of every replica (for the layout: sizes, box, seeds), checked to agree. */
static td_status export_all(td_sim *const *sims, int replicas, td_state *st, uint64_t *seeds,
                            td_error *err)
{
    for (int k = 0; k < replicas; k++) {
        td_state s;
        td_status rc = td_sim_export_state(sims[k], k == 0 ? st : &s, err);
        if (rc != TD_OK) {
            if (k > 0)
                td_state_free(st);
            return rc;
        }
        if (k == 0) {
            seeds[0] = st->seed;
            continue;
        }
        seeds[k] = s.seed;
        bool same = s.n_cells == st->n_cells && s.n_vertices == st->n_vertices &&
                    s.step == st->step && s.Lx == st->Lx && s.Ly == st->Ly;
        td_state_free(&s);
        if (!same) {
            td_state_free(st);
            td_h5_fail(err, TD_ERR_INVALID,
                       "record: replica %d differs from replica 0 in size, box or step", k);
            return TD_ERR_INVALID;
        }
    }
    return TD_OK;
}

td_rec *td_rec_create_ens(const char *path, td_sim *const *sims, int replicas,
                          const td_rec_options *opt, td_error *err)
{
    if (!path || !path[0] || !sims || replicas < 1) {
        td_h5_fail(err, TD_ERR_INVALID, "record: no file name or no simulation");
        return NULL;
    }
    for (int k = 0; k < replicas; k++)
        if (!sims[k]) {
            td_h5_fail(err, TD_ERR_INVALID, "record: replica %d has no simulation", k);
            return NULL;
        }
    td_rec_options o;
    td_rec_options_default(&o);
    if (opt)
        o = *opt;
    if (o.flush_every < 1)
        o.flush_every = 1;
    if (o.flush_every > 100000)
        o.flush_every = 100000;
    if (o.deflate > 9)
        o.deflate = 9;
    const char *author = o.author ? o.author : getenv("USER");
    if (!author || !author[0])
        author = "unknown";

    const char *slash = strrchr(path, '/');
    const char *base = slash ? slash + 1 : path; /* messages name the file, not its directory */
    char tmp[PATH_MAX];
    tmp[0] = '\0';
    uint64_t *seeds = malloc(sizeof *seeds * (size_t)replicas);
    if (!seeds) {
        td_h5_fail(err, TD_ERR_NOMEM, "record: out of memory");
        return NULL;
    }
    td_state st;
    td_error e2;
    if (export_all(sims, replicas, &st, seeds, &e2) != TD_OK) {
        free(seeds);
        if (err)
            *err = e2;
        return NULL;
    }
    td_h5_quiet q;
    td_h5_quiet_begin(&q);
    td_rec *r = calloc(1, sizeof *r);
    hid_t fapl = -1;
    if (!r || !(r->frames = calloc((size_t)replicas, sizeof *r->frames))) {
        td_h5_fail(err, TD_ERR_NOMEM, "record: out of memory");
        goto fail;
    }
    r->replicas = replicas;
    /* every id starts invalid so rec_free can close what exists */
    rec_init_ids(r);
    if (rec_match_quantities(r->quantity) < 0) {
        td_h5_fail(err, TD_ERR_INVALID, "record: the observables' HDF5 names (recorder.c) do "
                   "not match the sample table (sample.c)");
        goto fail;
    }
    r->path = strdup(path);
    r->n_cells = st.n_cells;
    r->n_vertices = st.n_vertices;
    r->flush_every = o.flush_every;
    r->flush_seconds = o.flush_seconds;
    if (!r->path || alloc_buffers(r) < 0) {
        td_h5_fail(err, TD_ERR_NOMEM, "record: out of memory");
        goto fail;
    }
    /* SWMR needs the latest file format (and it gives metadata checksums). */
    fapl = H5Pcreate(H5P_FILE_ACCESS);
    if (fapl < 0 || H5Pset_libver_bounds(fapl, H5F_LIBVER_LATEST, H5F_LIBVER_LATEST) < 0) {
        td_h5_fail(err, TD_ERR_INVALID, "record: cannot set up HDF5 file access");
        goto fail;
    }
    struct stat sb;
    if (lstat(path, &sb) == 0 && !S_ISREG(sb.st_mode)) {
        td_h5_fail(err, TD_ERR_INVALID, "record: '%s' exists and is not a regular file", base);
        goto fail;
    }
    if (!o.overwrite && lstat(path, &sb) == 0) {
        td_h5_fail(err, TD_ERR_INVALID, "record: '%s' exists; refusing to overwrite it", base);
        goto fail;
    }
    /* Laid out under an exclusive temporary, then renamed into place (h5util.h): an existing
       file is replaced, never truncated through a hard link, and a failure leaves nothing. */
    r->file = td_h5_create_temp(path, fapl, tmp, sizeof tmp, "record", err);
    if (r->file < 0)
        goto fail;
    if (td_h5_write_h5md(r->file, author) < 0 || write_parameters(r->file, sims[0], &st) < 0 ||
        write_provenance(r, &o, &st, seeds) < 0 || create_observables(r) < 0 ||
        create_all_snapshots(r, &st, seeds, o.deflate < 0 ? -1 : o.deflate) < 0) {
        td_h5_fail(err, TD_ERR_INVALID, "record: cannot lay out '%s'", base);
        goto fail;
    }
    H5Pclose(fapl);
    fapl = -1;
    td_state_free(&st);
    free(seeds);
    seeds = NULL;
    td_h5_quiet_end(&q);
    /* The starting parameters are the log's first row. */
    if (td_rec_log_params_ens(r, sims, replicas, "start", err) != TD_OK)
        goto fail_after;
    td_h5_quiet_begin(&q);
    if (H5Fstart_swmr_write(r->file) < 0) {
        td_h5_fail(err, TD_ERR_INVALID, "record: cannot start SWMR writing on '%s'", base);
        td_h5_quiet_end(&q);
        goto fail_after;
    }
    td_h5_quiet_end(&q);
    /* the open file follows its inode: writing goes on under the final name */
    if (td_h5_commit_temp(tmp, path, o.overwrite, "record", err) < 0) {
        tmp[0] = '\0'; /* removed already */
        goto fail_after;
    }
    r->last_flush_wall = wall_now();
    return r;
fail:
    if (fapl >= 0)
        H5Pclose(fapl);
    td_state_free(&st);
    free(seeds);
    rec_free(r);
    td_h5_quiet_end(&q);
    if (tmp[0])
        unlink(tmp);
    return NULL;
fail_after:
    td_h5_quiet_begin(&q);
    rec_free(r);
    td_h5_quiet_end(&q);
    if (tmp[0])
        unlink(tmp);
    return NULL;
}

td_rec *td_rec_create(const char *path, const td_sim *sim, const td_rec_options *opt,
                      td_error *err)
{
    td_sim *s = (td_sim *)sim; /* only read */
    return td_rec_create_ens(path, sim ? &s : NULL, 1, opt, err);
}

/* Append the buffered samples, one call per dataset. */
static int write_pending(td_rec *r)
{
    if (r->n_pend == 0)
        return 0;
    hsize_t n = (hsize_t)r->n_pend;
    bool ens = r->replicas > 1;
    int rc = td_h5_ext_append(&r->obs_step, r->pend_step, n) |
             td_h5_ext_append(&r->obs_time, r->pend_time, n) |
             td_h5_ext_append(&r->obs_t1, ens ? (void *)r->pend_mean[OBS_T1] : r->pend_t1, n) |
             td_h5_ext_append(&r->obs_stage, r->pend_stage, n);
    for (int i = 0; i < OBS_N_DOUBLE; i++)
        rc |= td_h5_ext_append(&r->obs[i], ens && i < OBS_N_REPLICA ? r->pend_mean[i]
                                                                    : r->pend_vals[i], n);
    for (int i = 0; ens && i <= OBS_N_REPLICA; i++)
        rc |= td_h5_ext_append(&r->obs_se[i], r->pend_se[i], n) |
              td_h5_ext_append(&r->obs_rep[i], i == OBS_T1 ? (void *)r->pend_t1 : r->pend_vals[i],
                               n);
    r->n_pend = 0;
    return rc;
}

static td_status do_flush(td_rec *r, td_error *err)
{
    if (write_pending(r) != 0) {
        td_h5_fail(err, TD_ERR_INVALID, "record: writing samples to '%s' failed", r->path);
        return TD_ERR_INVALID;
    }
    char now[32] = {0};
    utc_now(now, sizeof now);
    hid_t t = H5Tcopy(H5T_C_S1);
    H5Tset_size(t, 32);
    herr_t w = H5Dwrite(r->last_flush_ds, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, now);
    H5Tclose(t);
    if (w < 0 || H5Fflush(r->file, H5F_SCOPE_GLOBAL) < 0) {
        td_h5_fail(err, TD_ERR_INVALID, "record: flush of '%s' failed", r->path);
        return TD_ERR_INVALID;
    }
    r->last_flush_wall = wall_now();
    return TD_OK;
}

td_status td_rec_flush(td_rec *r, td_error *err)
{
    if (!r) {
        td_h5_fail(err, TD_ERR_INVALID, "record: not recording");
        return TD_ERR_INVALID;
    }
    td_h5_quiet q;
    td_h5_quiet_begin(&q);
    td_status s = do_flush(r, err);
    td_h5_quiet_end(&q);
    return s;
}

/* The replicas passed must be the recording's, all at one step. */
static td_status check_replicas(const td_rec *r, td_sim *const *sims, int replicas,
                                td_error *err)
{
    if (!r || !sims) {
        td_h5_fail(err, TD_ERR_INVALID, "record: not recording");
        return TD_ERR_INVALID;
    }
    if (replicas != r->replicas) {
        td_h5_fail(err, TD_ERR_INVALID, "record: '%s' records %d replicas, got %d", r->path,
                   r->replicas, replicas);
        return TD_ERR_INVALID;
    }
    td_view v0;
    for (int k = 0; k < replicas; k++) {
        if (!sims[k]) {
            td_h5_fail(err, TD_ERR_INVALID, "record: replica %d has no simulation", k);
            return TD_ERR_INVALID;
        }
        td_view v;
        td_sim_view(sims[k], k == 0 ? &v0 : &v);
        if (k > 0 && v.step != v0.step) {
            td_h5_fail(err, TD_ERR_INVALID,
                       "record: replica %d is at step %lld, replica 0 at step %lld", k,
                       (long long)v.step, (long long)v0.step);
            return TD_ERR_INVALID;
        }
    }
    return TD_OK;
}

td_status td_rec_sample_ens(td_rec *r, td_sim *const *sims, int replicas,
                            const td_observables *obs_in, int stage, td_error *err)
{
    td_status s = check_replicas(r, sims, replicas, err);
    if (s != TD_OK)
        return s;
    int k = r->n_pend, R = replicas;
    for (int rr = 0; rr < R; rr++) {
        td_observables o;
        if (obs_in) {
            o = obs_in[rr];
        } else if ((s = td_sim_measure(sims[rr], &o, err)) != TD_OK) {
            return s;
        }
        td_view v;
        td_sim_view(sims[rr], &v);
        for (int i = 0; i < OBS_N_REPLICA; i++)
            r->pend_vals[i][(size_t)k * R + rr] = td_sample_quantity(&o, &v, r->quantity[i]);
        r->pend_t1[(size_t)k * R + rr] = v.t1_count;
    }
    td_view v;
    td_sim_view(sims[0], &v);
    td_params p;
    td_sim_get_params(sims[0], &p);
    r->pend_step[k] = v.step;
    r->pend_time[k] = v.time;
    r->pend_stage[k] = stage;
    r->pend_vals[OBS_STRAIN][k] = v.gamma;
    r->pend_vals[OBS_SHEAR_RATE][k] = p.shear_rate;
    if (R > 1) {
        for (int i = 0; i < OBS_N_REPLICA; i++)
            td_ens_mean_se(&r->pend_vals[i][(size_t)k * R], R, 1, &r->pend_mean[i][k],
                           &r->pend_se[i][k]);
        for (int rr = 0; rr < R; rr++)
            r->t1_scratch[rr] = (double)r->pend_t1[(size_t)k * R + rr];
        td_ens_mean_se(r->t1_scratch, R, 1, &r->pend_mean[OBS_T1][k], &r->pend_se[OBS_T1][k]);
    }
    r->n_pend++;
    r->n_samples++;
    if (r->n_pend >= r->cap_pend ||
        (r->flush_seconds > 0 && wall_now() - r->last_flush_wall >= r->flush_seconds)) {
        td_h5_quiet q;
        td_h5_quiet_begin(&q);
        s = do_flush(r, err);
        td_h5_quiet_end(&q);
    }
    return s;
}

td_status td_rec_sample(td_rec *r, td_sim *sim, const td_observables *obs, int stage,
                        td_error *err)
{
    return td_rec_sample_ens(r, &sim, 1, obs, stage, err);
}

/* Edges from the vertex adjacency: each edge once (lower vertex first), with the two cells it
   separates and its tension T_a + T_b. */
static int build_edges(td_rec *r, const td_view *v, const double *tension)
{
    int ne = 0;
    for (int a = 0; a < v->n_vertices; a++) {
        for (int k = 0; k < 3; k++) {
            int b = v->vertex_neighbors[3 * a + k];
            if (b <= a)
                continue;
            if (ne >= r->max_edges)
                return -1;
            int cells[2] = {-1, -1}, nc = 0;
            for (int i = 0; i < 3 && nc < 2; i++)
                for (int j = 0; j < 3; j++)
                    if (v->vertex_cells[3 * a + i] == v->vertex_cells[3 * b + j]) {
                        cells[nc++] = v->vertex_cells[3 * a + i];
                        break;
                    }
            r->edge_v[2 * ne] = a;
            r->edge_v[2 * ne + 1] = b;
            r->edge_c[2 * ne] = cells[0];
            r->edge_c[2 * ne + 1] = cells[1];
            double t = 0;
            for (int i = 0; i < nc; i++)
                t += tension[cells[i]];
            r->edge_t[ne] = t;
            ne++;
        }
    }
    return ne;
}

/* One replica's frame appended to its datasets (no flush). */
static td_status snapshot_one(td_rec *r, rec_frames *fr, td_sim *sim, td_error *err)
{
    td_view v;
    td_sim_view(sim, &v);
    if (v.n_cells != r->n_cells || v.n_vertices != r->n_vertices) {
        td_h5_fail(err, TD_ERR_INVALID, "record: the tissue changed size (%d cells, file has %d)",
                   v.n_cells, r->n_cells);
        return TD_ERR_INVALID;
    }
    td_cell_fields cf = {.area = r->fields[CF_AREA], .perimeter = r->fields[CF_PERIM],
                         .pressure = r->fields[CF_PRESSURE], .tension = r->fields[CF_TENSION]};
    td_status s = td_sim_cell_fields(sim, &cf, err);
    if (s != TD_OK)
        return s;
    td_sim_view(sim, &v); /* pointers may move after a computing call */
    int total = td_sim_total_cell_vertices(sim);
    if (total > r->max_entries) {
        int *ni = realloc(r->indices, sizeof(int) * (size_t)total);
        if (!ni) {
            td_h5_fail(err, TD_ERR_NOMEM, "record: out of memory");
            return TD_ERR_NOMEM;
        }
        r->indices = ni;
        r->max_entries = total;
    }
    td_sim_cells_csr(sim, r->offsets, r->indices);
    for (int i = 0; i < v.n_vertices; i++) {
        r->xy[2 * i] = v.x[i];
        r->xy[2 * i + 1] = v.y[i];
    }
    memcpy(r->fields[CF_A0], v.A0, sizeof(double) * (size_t)v.n_cells);
    memcpy(r->fields[CF_P0], v.P0, sizeof(double) * (size_t)v.n_cells);
    memcpy(r->fields[CF_POLARITY], v.theta, sizeof(double) * (size_t)v.n_cells);
    int ne = build_edges(r, &v, r->fields[CF_TENSION]);
    if (ne < 0) {
        td_h5_fail(err, TD_ERR_TOPOLOGY, "record: more edges than 3V/2");
        return TD_ERR_TOPOLOGY;
    }
    int64_t cstart = (int64_t)fr->cell_indices.n, ccount = total;
    int64_t estart = (int64_t)fr->edge_tension.n, ecount = ne;

    td_h5_quiet q;
    td_h5_quiet_begin(&q);
    int rc = td_h5_ext_append(&fr->step, &v.step, 1) |
             td_h5_ext_append(&fr->time, &v.time, 1) |
             td_h5_ext_append(&fr->position, r->xy, 1) |
             td_h5_ext_append(&fr->cell_type, v.cell_type, 1) |
             td_h5_ext_append(&fr->le_strain, &v.gamma, 1) |
             td_h5_ext_append(&fr->le_offset, &v.delta, 1) |
             td_h5_ext_append(&fr->cell_offsets, r->offsets, 1) |
             td_h5_ext_append(&fr->cell_start, &cstart, 1) |
             td_h5_ext_append(&fr->cell_count, &ccount, 1) |
             td_h5_ext_append(&fr->cell_indices, r->indices, (hsize_t)total) |
             td_h5_ext_append(&fr->edge_start, &estart, 1) |
             td_h5_ext_append(&fr->edge_count, &ecount, 1) |
             td_h5_ext_append(&fr->edge_vertices, r->edge_v, (hsize_t)ne) |
             td_h5_ext_append(&fr->edge_cells, r->edge_c, (hsize_t)ne) |
             td_h5_ext_append(&fr->edge_tension, r->edge_t, (hsize_t)ne);
    for (int i = 0; i < CF_N_DOUBLE; i++)
        rc |= td_h5_ext_append(&fr->cell_field[i], r->fields[i], 1);
    if (rc) {
        td_h5_fail(err, TD_ERR_INVALID, "record: writing a snapshot to '%s' failed", r->path);
        s = TD_ERR_INVALID;
    }
    td_h5_quiet_end(&q);
    return s;
}

td_status td_rec_snapshot_ens(td_rec *r, td_sim *const *sims, int replicas, td_error *err)
{
    td_status s = check_replicas(r, sims, replicas, err);
    if (s != TD_OK)
        return s;
    td_h5_quiet q;
    td_h5_quiet_begin(&q);
    if (write_pending(r) != 0) {
        td_h5_fail(err, TD_ERR_INVALID, "record: writing samples to '%s' failed", r->path);
        s = TD_ERR_INVALID;
    }
    td_h5_quiet_end(&q);
    for (int k = 0; s == TD_OK && k < replicas; k++) {
        s = snapshot_one(r, &r->frames[k], sims[k], err);
        if (s != TD_OK && replicas > 1 && err) {
            char m[sizeof err->msg];
            snprintf(m, sizeof m, "%s", err->msg);
            td_fail(err, s, "replica %d: %s", k, m);
        }
    }
    if (s != TD_OK)
        return s;
    r->n_snapshots++;
    td_h5_quiet_begin(&q);
    s = do_flush(r, err);
    td_h5_quiet_end(&q);
    return s;
}

td_status td_rec_snapshot(td_rec *r, td_sim *sim, td_error *err)
{
    return td_rec_snapshot_ens(r, &sim, 1, err);
}

td_status td_rec_log_params_ens(td_rec *r, td_sim *const *sims, int replicas,
                                const char *source, td_error *err)
{
    td_status s = check_replicas(r, sims, replicas, err);
    if (s != TD_OK)
        return s;
    td_h5_param_row row;
    memset(&row, 0, sizeof row);
    td_view v;
    td_sim_view(sims[0], &v);
    row.step = v.step;
    row.time = v.time;
    snprintf(row.source, sizeof row.source, "%s", source ? source : "");
    td_sim_get_params(sims[0], &row.p);
    /* one log for the ensemble: its parameters are set on every replica at once */
    const td_param_info *t = td_param_table(NULL);
    for (int k = 1; k < replicas; k++) {
        td_params p;
        td_sim_get_params(sims[k], &p);
        for (int i = 0; i < td_param_n_live(); i++)
            if (td_param_get(&t[i], &p) != td_param_get(&t[i], &row.p)) {
                td_h5_fail(err, TD_ERR_INVALID,
                           "record: replica %d's %s differs from replica 0's; an ensemble's "
                           "parameters are common", k, t[i].name);
                return TD_ERR_INVALID;
            }
    }
    td_h5_quiet q;
    td_h5_quiet_begin(&q);
    if (td_h5_ext_append(&r->param_log, &row, 1) < 0) {
        td_h5_fail(err, TD_ERR_INVALID, "record: writing the parameter log of '%s' failed",
                   r->path);
        s = TD_ERR_INVALID;
    } else if (r->n_samples + r->n_snapshots > 0 || r->param_log.n > 1) {
        /* changes during the run are rare and precious: flush (not for the first row, which
           is written before SWMR starts) */
        s = do_flush(r, err);
    }
    td_h5_quiet_end(&q);
    return s;
}

td_status td_rec_log_params(td_rec *r, const td_sim *sim, const char *source, td_error *err)
{
    td_sim *s = (td_sim *)sim; /* only read */
    return td_rec_log_params_ens(r, sim ? &s : NULL, 1, source, err);
}

td_status td_rec_close(td_rec *r, td_error *err)
{
    if (!r)
        return TD_OK;
    td_h5_quiet q;
    td_h5_quiet_begin(&q);
    td_status s = do_flush(r, err);
    rec_close_ids(r);
    if (s == TD_OK && r->close_failed) {
        td_h5_fail(err, TD_ERR_INVALID, "record: closing '%s' failed: %s", r->path,
                   errno ? strerror(errno) : "HDF5 error");
        s = TD_ERR_INVALID;
    }
    td_h5_quiet_end(&q);
    rec_free(r);
    return s;
}

int64_t td_rec_n_samples(const td_rec *r) { return r ? r->n_samples : 0; }
int64_t td_rec_n_snapshots(const td_rec *r) { return r ? r->n_snapshots : 0; }
int td_rec_replicas(const td_rec *r) { return r ? r->replicas : 0; }
const char *td_rec_path(const td_rec *r) { return r ? r->path : NULL; }
