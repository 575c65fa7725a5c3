/*
 * Checkpoints: a td_state plus the scene and the protocol cursor in one
 * small HDF5 file (layout in docs/HDF5_LAYOUT.md, "Checkpoint files").
 *
 * Writing is atomic: the file is built under a fresh temporary name in the
 * same directory, created exclusively (td_h5_create_temp: never through a
 * planted link, never over someone's file), closed, fsync'ed, renamed over
 * PATH, and the directory is fsync'ed, so PATH is always either the previous
 * complete checkpoint or the new one, and a hard link elsewhere keeps the old
 * contents instead of being truncated.
 *
 * Reading trusts nothing: the file must be HDF5, carry the format tag and a
 * known version, every array must have the shape its counts say, and the
 * 64-bit checksum over the state, cursor and scene must match. The file is
 * written with the latest HDF5 format, whose metadata is checksummed, so a
 * damaged header is caught by HDF5 itself before it is parsed.
 */
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <libgen.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "h5util.h"
#include "tissued/h5.h"
#include "tissued_build.h"

/* Parameter-table rows the first checkpoint format had (p0 .. integrator); rows after them
   were added later and are optional in a file (see hash_state and get_params). */
#define CKPT_V1_PARAMS 14

_Static_assert(sizeof(int) == 4, "cell indices are stored as 32-bit integers");

/* Upper bounds that keep a hostile header from asking for absurd allocations. */
#define CKPT_MAX_CELLS ((int64_t)TD_SCENE_MAX_CELLS)
#define CKPT_MAX_ENTRIES (64 * CKPT_MAX_CELLS)
#define CKPT_MAX_SCENE (64u << 20)
#define CKPT_MAX_REPLICAS (1 << 20)

/* ---------------- checksum ---------------- */

typedef struct {
    uint64_t h;
} fnv;

static void fnv_bytes(fnv *f, const void *p, size_t n)
{
    const unsigned char *b = p;
    for (size_t i = 0; i < n; i++) {
        f->h ^= b[i];
        f->h *= 1099511628211ull;
    }
}
static void fnv_i64(fnv *f, int64_t v) { fnv_bytes(f, &v, sizeof v); }
static void fnv_f64(fnv *f, double v) { fnv_bytes(f, &v, sizeof v); }

static void hash_state(fnv *f, const td_state *s)
{
    fnv_i64(f, s->n_cells);
    fnv_i64(f, s->n_vertices);
    fnv_i64(f, s->n_cell_entries);
    fnv_f64(f, s->Lx);
    fnv_f64(f, s->Ly);
    fnv_f64(f, s->gamma);
    fnv_f64(f, s->time);
    fnv_i64(f, s->step);
    fnv_i64(f, s->t1_count);
    fnv_bytes(f, s->x, sizeof(double) * (size_t)s->n_vertices);
    fnv_bytes(f, s->y, sizeof(double) * (size_t)s->n_vertices);
    fnv_bytes(f, s->theta, sizeof(double) * (size_t)s->n_cells);
    fnv_bytes(f, s->A0, sizeof(double) * (size_t)s->n_cells);
    fnv_bytes(f, s->cell_type, (size_t)s->n_cells);
    fnv_bytes(f, s->cell_offsets, sizeof(int) * (size_t)(s->n_cells + 1));
    fnv_bytes(f, s->cell_indices, sizeof(int) * (size_t)s->n_cell_entries);
    fnv_bytes(f, s->rng_state, sizeof s->rng_state);
    fnv_bytes(f, s->rng_extra, sizeof s->rng_extra);
    fnv_f64(f, s->bidispersity);
    fnv_bytes(f, &s->seed, sizeof s->seed);
    /* The first CKPT_V1_PARAMS rows of the parameter table: the doubles in table order,
       then the integers (the order of the first format's hash, which files already written
       carry). A row added since is hashed, with its name, only when it is not at its
       default, so files written before it still verify. */
    const td_param_info *t = td_param_table(NULL);
    for (int i = 0; i < CKPT_V1_PARAMS; i++)
        if (t[i].type == TD_PTYPE_DOUBLE)
            fnv_f64(f, td_param_get(&t[i], &s->params));
    for (int i = 0; i < CKPT_V1_PARAMS; i++)
        if (t[i].type != TD_PTYPE_DOUBLE)
            fnv_i64(f, (int64_t)td_param_get(&t[i], &s->params));
    for (int i = CKPT_V1_PARAMS; i < td_param_n_live(); i++) {
        double v = td_param_get(&t[i], &s->params);
        if (v != t[i].def) {
            fnv_bytes(f, t[i].name, strlen(t[i].name));
            fnv_f64(f, v);
        }
    }
}

uint64_t td_state_checksum(const td_state *st)
{
    fnv f = {14695981039346656037ull};
    hash_state(&f, st);
    return f.h;
}

/* What both formats' file checksums end with: the schedule cursor, then the scene. */
static uint64_t hash_cursor_scene(fnv *f, const char *scene, const td_schedule_cursor *c)
{
    fnv_i64(f, c->stage);
    fnv_i64(f, c->stage_start_step);
    fnv_f64(f, c->stage_start_time);
    fnv_f64(f, c->stage_start_gamma);
    fnv_bytes(f, scene, strlen(scene));
    return f->h;
}

static uint64_t ckpt_checksum(const td_state *st, const char *scene, const td_schedule_cursor *c)
{
    fnv f = {14695981039346656037ull};
    hash_state(&f, st);
    return hash_cursor_scene(&f, scene, c);
}

/* Format 2 (R > 1): the replica count, each replica's state checksum, the cursor, the scene. */
static uint64_t ens_checksum(const uint64_t *state_sums, int replicas, const char *scene,
                             const td_schedule_cursor *c)
{
    fnv f = {14695981039346656037ull};
    fnv_i64(&f, replicas);
    fnv_bytes(&f, state_sums, sizeof *state_sums * (size_t)replicas);
    return hash_cursor_scene(&f, scene, c);
}

/*
 * The replicas of an ensemble share their step, size, box and parameters (commands
 * land on all at once); a set that does not is refused on writing and on reading. Returns
 * the first replica that differs from replica 0 (what in *what), or 0.
 */
static int replicas_disagree(const td_state *st, int replicas, const char **what)
{
    const td_param_info *t = td_param_table(NULL);
    for (int k = 1; k < replicas; k++) {
        const td_state *a = &st[0], *b = &st[k];
        /* not time and strain: a sub-stepped step adds dt/n n times, so they may differ
           from replica 0's in the last bits */
        *what = a->step != b->step                                           ? "step"
                : a->n_cells != b->n_cells || a->n_vertices != b->n_vertices ? "size"
                : a->Lx != b->Lx || a->Ly != b->Ly                           ? "box"
                                                                             : NULL;
        for (int i = 0; !*what && i < td_param_n_live(); i++)
            if (td_param_get(&t[i], &a->params) != td_param_get(&t[i], &b->params))
                *what = t[i].name;
        if (*what)
            return k;
    }
    return 0;
}

/* ---------------- writing ---------------- */

static int write_array(hid_t g, const char *name, hid_t ftype, hid_t mtype, const void *buf,
                       hsize_t n)
{
    hid_t sp = H5Screate_simple(1, &n, NULL);
    if (sp < 0)
        return -1;
    hid_t d = H5Dcreate2(g, name, ftype, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    int rc = -1;
    if (d >= 0 && (n == 0 || H5Dwrite(d, mtype, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf) >= 0))
        rc = 0;
    if (d >= 0)
        H5Dclose(d);
    H5Sclose(sp);
    return rc;
}

static int write_params(hid_t g, const td_params *p)
{
    hid_t mt = H5Tcreate(H5T_COMPOUND, sizeof(td_params));
    if (mt < 0)
        return -1;
    int rc = -1;
    hid_t ft = -1, sp = -1, d = -1;
    if (td_h5_params_insert(mt, 0) < 0 || (ft = H5Tcopy(mt)) < 0 || H5Tpack(ft) < 0)
        goto done;
    sp = H5Screate(H5S_SCALAR);
    d = H5Dcreate2(g, "params", ft, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    if (d >= 0 && H5Dwrite(d, mt, H5S_ALL, H5S_ALL, H5P_DEFAULT, p) >= 0)
        rc = 0;
done:
    if (d >= 0)
        H5Dclose(d);
    if (sp >= 0)
        H5Sclose(sp);
    if (ft >= 0)
        H5Tclose(ft);
    H5Tclose(mt);
    return rc;
}

/* One td_state as a group's attributes and datasets (/checkpoint/state, or a replica's). */
static int write_state(hid_t s, const td_state *st)
{
    int64_t counts[] = {st->n_cells, st->n_vertices, st->n_cell_entries, st->step, st->t1_count};
    int rc = td_h5_attr_i64(s, "n_cells", &counts[0], 1) | td_h5_attr_i64(s, "n_vertices", &counts[1], 1) |
          td_h5_attr_i64(s, "n_cell_entries", &counts[2], 1) | td_h5_attr_i64(s, "step", &counts[3], 1) |
          td_h5_attr_i64(s, "t1_count", &counts[4], 1) | td_h5_attr_f64(s, "Lx", &st->Lx, 1) |
          td_h5_attr_f64(s, "Ly", &st->Ly, 1) | td_h5_attr_f64(s, "gamma", &st->gamma, 1) |
          td_h5_attr_f64(s, "time", &st->time, 1) |
          td_h5_attr_f64(s, "bidispersity", &st->bidispersity, 1) |
          td_h5_attr_u64(s, "seed", &st->seed, 1);
    hsize_t V = (hsize_t)st->n_vertices, N = (hsize_t)st->n_cells;
    rc |= write_array(s, "x", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, st->x, V) |
          write_array(s, "y", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, st->y, V) |
          write_array(s, "theta", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, st->theta, N) |
          write_array(s, "A0", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, st->A0, N) |
          write_array(s, "cell_type", H5T_STD_U8LE, H5T_NATIVE_UINT8, st->cell_type, N) |
          write_array(s, "cell_offsets", H5T_STD_I32LE, H5T_NATIVE_INT, st->cell_offsets, N + 1) |
          write_array(s, "cell_indices", H5T_STD_I32LE, H5T_NATIVE_INT, st->cell_indices,
                      (hsize_t)st->n_cell_entries) |
          write_array(s, "rng_state", H5T_STD_U64LE, H5T_NATIVE_UINT64, st->rng_state, 4) |
          write_array(s, "rng_extra", H5T_STD_U64LE, H5T_NATIVE_UINT64, st->rng_extra, 2) |
          write_params(s, &st->params);
    return rc;
}

/* Format 2's replicas: /checkpoint/replica_seeds [R] and /checkpoint/replicas/<r> (a state
   group with its own @checksum). sums: each replica's td_state_checksum. */
static int write_replicas(hid_t c, const td_state *st, int replicas, const uint64_t *sums)
{
    uint64_t *seeds = malloc(sizeof *seeds * (size_t)replicas);
    if (!seeds)
        return -1;
    for (int k = 0; k < replicas; k++)
        seeds[k] = st[k].seed;
    int64_t R = replicas;
    int rc = td_h5_attr_i64(c, "replicas", &R, 1) |
             write_array(c, "replica_seeds", H5T_STD_U64LE, H5T_NATIVE_UINT64, seeds,
                         (hsize_t)replicas);
    free(seeds);
    char name[64];
    for (int k = 0; rc == 0 && k < replicas; k++) {
        snprintf(name, sizeof name, "replicas/%d", k);
        hid_t g = td_h5_group(c, name);
        if (g < 0)
            return -1;
        rc |= td_h5_attr_u64(g, "checksum", &sums[k], 1) | write_state(g, &st[k]);
        H5Gclose(g);
    }
    return rc;
}

static int write_contents(hid_t f, const td_state *st, int replicas, const char *scene,
                          const td_schedule_cursor *cur, int64_t now_unix)
{
    const char *author = getenv("USER");
    if (td_h5_write_h5md(f, author && author[0] ? author : "unknown") < 0)
        return -1;
    uint64_t *sums = malloc(sizeof *sums * (size_t)replicas);
    hid_t c = sums ? td_h5_group(f, "checkpoint") : -1;
    if (c < 0) {
        free(sums);
        return -1;
    }
    for (int k = 0; k < replicas; k++)
        sums[k] = td_state_checksum(&st[k]);
    char now[32];
    time_t t = (time_t)now_unix;
    struct tm tm;
    gmtime_r(&t, &tm);
    strftime(now, sizeof now, "%Y-%m-%dT%H:%M:%SZ", &tm);
    /* one replica: format 1 exactly, which every tissued reads */
    int32_t fv = replicas == 1 ? 1 : TD_CKPT_FORMAT_VERSION;
    uint64_t sum = replicas == 1 ? ckpt_checksum(st, scene, cur)
                                 : ens_checksum(sums, replicas, scene, cur);
    int rc = td_h5_attr_str(c, "format", TD_CKPT_FORMAT) | td_h5_attr_i32(c, "format_version", &fv, 1) |
             td_h5_attr_u64(c, "checksum", &sum, 1) | td_h5_attr_str(c, "program", "tissued") |
             td_h5_attr_str(c, "version", TISSUED_VERSION) |
             td_h5_attr_str(c, "git_hash", TISSUED_GIT_HASH) |
             td_h5_attr_str(c, "engine_version", TD_ENGINE_VERSION) |
             td_h5_attr_str(c, "written_utc", now) | td_h5_attr_i64(c, "written_unix", &now_unix, 1);
    if (replicas == 1) {
        hid_t s = td_h5_group(c, "state");
        rc |= s < 0 ? -1 : write_state(s, st);
        if (s >= 0)
            H5Gclose(s);
    } else {
        rc |= write_replicas(c, st, replicas, sums);
    }
    free(sums);
    hid_t p = td_h5_group(c, "protocol");
    if (p < 0) {
        H5Gclose(c);
        return -1;
    }
    int32_t stage = cur->stage;
    rc |= td_h5_attr_i32(p, "stage", &stage, 1) |
          td_h5_attr_i64(p, "stage_start_step", &cur->stage_start_step, 1) |
          td_h5_attr_f64(p, "stage_start_time", &cur->stage_start_time, 1) |
          td_h5_attr_f64(p, "stage_start_gamma", &cur->stage_start_gamma, 1) |
          td_h5_write_str_dataset(p, "scene_json", scene);
    H5Gclose(p);
    H5Gclose(c);
    return rc;
}

/* The last component of a path: what messages name (never the directory it lives in). */
static const char *base_name(const char *path)
{
    const char *slash = strrchr(path, '/');
    return slash ? slash + 1 : path;
}

static int fsync_path(const char *path, int flags)
{
    int fd = open(path, flags);
    if (fd < 0)
        return -1;
    int rc = fsync(fd);
    close(fd);
    return rc;
}

td_status td_ckpt_write_states(const char *path, const td_state *st, int replicas,
                               const char *scene_json, const td_schedule_cursor *cursor,
                               td_error *err)
{
    if (!path || !path[0] || !st || replicas < 1) {
        td_h5_fail(err, TD_ERR_INVALID, "checkpoint: no file name or no state");
        return TD_ERR_INVALID;
    }
    const char *what = NULL;
    int k = replicas_disagree(st, replicas, &what);
    if (k) {
        td_h5_fail(err, TD_ERR_INVALID,
                   "checkpoint: replica %d differs from replica 0 in its %s; the replicas of an "
                   "ensemble share them", k, what);
        return TD_ERR_INVALID;
    }
    td_schedule_cursor none = {0, st->step, st->time, st->gamma};
    const td_schedule_cursor *cur = cursor ? cursor : &none;
    const char *scene = scene_json ? scene_json : "";
    /* rename() replaces whatever has the name: never a device, a directory or a link
       (a checkpoint aimed at /dev/null would otherwise replace the device itself) */
    struct stat sb;
    if (lstat(path, &sb) == 0 && !S_ISREG(sb.st_mode)) {
        td_h5_fail(err, TD_ERR_INVALID,
                   "checkpoint: '%s' exists and is not a regular file; refusing to replace it",
                   path);
        return TD_ERR_INVALID;
    }
    char tmp[PATH_MAX];
    td_h5_quiet q;
    td_h5_quiet_begin(&q);
    td_status s = TD_OK;
    hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
    H5Pset_libver_bounds(fapl, H5F_LIBVER_LATEST, H5F_LIBVER_LATEST);
    /* a fresh, exclusively created temporary: never a planted link or someone's file */
    hid_t f = td_h5_create_temp(path, fapl, tmp, sizeof tmp, "checkpoint", err);
    H5Pclose(fapl);
    if (f < 0) {
        td_h5_quiet_end(&q);
        return TD_ERR_INVALID;
    }
    int rc = write_contents(f, st, replicas, scene, cur, (int64_t)time(NULL));
    errno = 0;
    if (td_h5_close_file(f) < 0)
        rc = -1;
    if (rc) {
        int e = errno;
        td_h5_fail(err, TD_ERR_INVALID, "checkpoint: writing '%s' failed%s%s", base_name(path),
                   e ? ": " : "", e ? strerror(e) : "");
        s = TD_ERR_INVALID;
    }
    td_h5_quiet_end(&q);
    if (s == TD_OK && fsync_path(tmp, O_RDONLY) < 0) {
        td_h5_fail(err, TD_ERR_INVALID, "checkpoint: fsync of '%s' failed: %s", base_name(path),
                   strerror(errno));
        s = TD_ERR_INVALID;
    }
    if (s == TD_OK && td_h5_commit_temp(tmp, path, true, "checkpoint", err) < 0)
        return TD_ERR_INVALID; /* the temporary is gone */
    if (s != TD_OK) {
        unlink(tmp);
        return s;
    }
    /* make the rename itself durable */
    char dir[PATH_MAX];
    snprintf(dir, sizeof dir, "%s", path);
    fsync_path(dirname(dir), O_RDONLY | O_DIRECTORY);
    return TD_OK;
}

td_status td_ckpt_write(const char *path, const td_state *st, const char *scene_json,
                        const td_schedule_cursor *cursor, td_error *err)
{
    return td_ckpt_write_states(path, st, 1, scene_json, cursor, err);
}

td_status td_ckpt_write_ens(const char *path, td_sim *const *sims, int replicas,
                            const char *scene_json, const td_schedule_cursor *cursor,
                            td_error *err)
{
    if (!sims || replicas < 1) {
        td_h5_fail(err, TD_ERR_INVALID, "checkpoint: no simulation");
        return TD_ERR_INVALID;
    }
    td_state *st = calloc((size_t)replicas, sizeof *st);
    if (!st) {
        td_h5_fail(err, TD_ERR_NOMEM, "checkpoint: out of memory");
        return TD_ERR_NOMEM;
    }
    td_status s = TD_OK;
    int n = 0;
    for (; n < replicas && s == TD_OK; n++)
        s = sims[n] ? td_sim_export_state(sims[n], &st[n], err)
                    : td_fail(err, TD_ERR_INVALID, "checkpoint: replica %d has no simulation", n);
    if (s == TD_OK)
        s = td_ckpt_write_states(path, st, replicas, scene_json, cursor, err);
    td_ckpt_states_free(st, n);
    return s;
}

td_status td_ckpt_write_sim(const char *path, const td_sim *sim, const char *scene_json,
                            const td_schedule_cursor *cursor, td_error *err)
{
    td_sim *s = (td_sim *)sim; /* only read */
    return td_ckpt_write_ens(path, sim ? &s : NULL, 1, scene_json, cursor, err);
}

void td_ckpt_states_free(td_state *st, int replicas)
{
    for (int k = 0; st && k < replicas; k++)
        td_state_free(&st[k]);
    free(st);
}

/* ---------------- reading ---------------- */

typedef struct {
    const char *path;
    td_error *err;
} rd;

static td_status bad(rd *r, const char *fmt, const char *what)
{
    char m[200];
    snprintf(m, sizeof m, fmt, what);
    td_h5_fail(r->err, TD_ERR_STATE, "checkpoint '%.100s': %s", r->path, m);
    return TD_ERR_STATE;
}

static td_status get_attr(rd *r, hid_t loc, const char *name, hid_t mtype, void *out)
{
    if (H5Aexists(loc, name) <= 0)
        return bad(r, "missing attribute '%s' (not a tissued checkpoint, or damaged)", name);
    hid_t a = H5Aopen(loc, name, H5P_DEFAULT);
    hid_t sp = a >= 0 ? H5Aget_space(a) : -1;
    hid_t ft = a >= 0 ? H5Aget_type(a) : -1;
    td_status s = TD_OK;
    if (sp < 0 || ft < 0 || H5Sget_simple_extent_npoints(sp) != 1 ||
        H5Tget_class(ft) != H5Tget_class(mtype))
        s = bad(r, "attribute '%s' has the wrong type or shape", name);
    else if (H5Aread(a, mtype, out) < 0)
        s = bad(r, "cannot read attribute '%s'", name);
    if (ft >= 0)
        H5Tclose(ft);
    if (sp >= 0)
        H5Sclose(sp);
    if (a >= 0)
        H5Aclose(a);
    return s;
}

/* Read a 1-D dataset of exactly n elements of the given class into buf. */
static td_status get_array(rd *r, hid_t g, const char *name, hid_t mtype, void *buf, hsize_t n)
{
    if (H5Lexists(g, name, H5P_DEFAULT) <= 0)
        return bad(r, "missing dataset '%s'", name);
    hid_t d = H5Dopen2(g, name, H5P_DEFAULT);
    hid_t sp = d >= 0 ? H5Dget_space(d) : -1;
    hid_t ft = d >= 0 ? H5Dget_type(d) : -1;
    td_status s = TD_OK;
    hsize_t dims[2] = {0, 0};
    if (sp < 0 || ft < 0)
        s = bad(r, "cannot open dataset '%s'", name);
    else if (H5Sget_simple_extent_ndims(sp) != 1 || H5Sget_simple_extent_dims(sp, dims, NULL) < 0 ||
             dims[0] != n)
        s = bad(r, "dataset '%s' does not have the size its counts say", name);
    else if (H5Tget_class(ft) != H5Tget_class(mtype) || H5Tget_size(ft) != H5Tget_size(mtype))
        s = bad(r, "dataset '%s' has the wrong element type", name);
    else if (n > 0 && H5Dread(d, mtype, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf) < 0)
        s = bad(r, "cannot read dataset '%s' (damaged file)", name);
    if (ft >= 0)
        H5Tclose(ft);
    if (sp >= 0)
        H5Sclose(sp);
    if (d >= 0)
        H5Dclose(d);
    return s;
}

static td_status get_params(rd *r, hid_t g, td_params *p)
{
    if (H5Lexists(g, "params", H5P_DEFAULT) <= 0)
        return bad(r, "missing dataset '%s'", "params");
    hid_t d = H5Dopen2(g, "params", H5P_DEFAULT);
    hid_t ft = d >= 0 ? H5Dget_type(d) : -1;
    hid_t sp = d >= 0 ? H5Dget_space(d) : -1;
    hid_t mt = H5Tcreate(H5T_COMPOUND, sizeof(td_params));
    td_status s = TD_OK;
    if (ft < 0 || sp < 0 || mt < 0 || H5Tget_class(ft) != H5T_COMPOUND ||
        H5Sget_simple_extent_npoints(sp) != 1) {
        s = bad(r, "dataset '%s' is not a parameter record", "params");
        goto done;
    }
    /* Rows of the first format must be there; a row added since that the file lacks takes
       its default (which is how the program that wrote the file ran). */
    const td_param_info *t = td_param_table(NULL);
    td_params_default(p);
    int rc = 0;
    for (int i = 0; i < td_param_n_live(); i++) {
        if (H5Tget_member_index(ft, t[i].name) < 0) {
            if (i >= CKPT_V1_PARAMS)
                continue;
            s = bad(r, "the parameters lack '%s' (written by another program?)", t[i].name);
            goto done;
        }
        rc |= H5Tinsert(mt, t[i].name, t[i].offset, td_h5_param_type(&t[i])) < 0;
    }
    if (rc || H5Dread(d, mt, H5S_ALL, H5S_ALL, H5P_DEFAULT, p) < 0)
        s = bad(r, "cannot read dataset '%s'", "params");
done:
    if (mt >= 0)
        H5Tclose(mt);
    if (sp >= 0)
        H5Sclose(sp);
    if (ft >= 0)
        H5Tclose(ft);
    if (d >= 0)
        H5Dclose(d);
    return s;
}

static td_status read_state(rd *r, hid_t s, td_state *st)
{
    int64_t nc, nv, ne;
    td_status e;
    if ((e = get_attr(r, s, "n_cells", H5T_NATIVE_INT64, &nc)) ||
        (e = get_attr(r, s, "n_vertices", H5T_NATIVE_INT64, &nv)) ||
        (e = get_attr(r, s, "n_cell_entries", H5T_NATIVE_INT64, &ne)) ||
        (e = get_attr(r, s, "step", H5T_NATIVE_INT64, &st->step)) ||
        (e = get_attr(r, s, "t1_count", H5T_NATIVE_INT64, &st->t1_count)) ||
        (e = get_attr(r, s, "Lx", H5T_NATIVE_DOUBLE, &st->Lx)) ||
        (e = get_attr(r, s, "Ly", H5T_NATIVE_DOUBLE, &st->Ly)) ||
        (e = get_attr(r, s, "gamma", H5T_NATIVE_DOUBLE, &st->gamma)) ||
        (e = get_attr(r, s, "time", H5T_NATIVE_DOUBLE, &st->time)) ||
        (e = get_attr(r, s, "bidispersity", H5T_NATIVE_DOUBLE, &st->bidispersity)) ||
        (e = get_attr(r, s, "seed", H5T_NATIVE_UINT64, &st->seed)))
        return e;
    if (nc < 1 || nc > CKPT_MAX_CELLS || nv < 1 || nv > 4 * CKPT_MAX_CELLS || ne < 0 ||
        ne > CKPT_MAX_ENTRIES)
        return bad(r, "%s: cell or vertex counts out of range", "state");
    st->n_cells = (int)nc;
    st->n_vertices = (int)nv;
    st->n_cell_entries = (int)ne;
    st->x = malloc(sizeof(double) * (size_t)nv);
    st->y = malloc(sizeof(double) * (size_t)nv);
    st->theta = malloc(sizeof(double) * (size_t)nc);
    st->A0 = malloc(sizeof(double) * (size_t)nc);
    st->cell_type = malloc((size_t)nc);
    st->cell_offsets = malloc(sizeof(int) * (size_t)(nc + 1));
    st->cell_indices = malloc(sizeof(int) * (size_t)(ne > 0 ? ne : 1));
    if (!st->x || !st->y || !st->theta || !st->A0 || !st->cell_type || !st->cell_offsets ||
        !st->cell_indices) {
        td_h5_fail(r->err, TD_ERR_NOMEM, "checkpoint: out of memory");
        return TD_ERR_NOMEM;
    }
    if ((e = get_array(r, s, "x", H5T_NATIVE_DOUBLE, st->x, (hsize_t)nv)) ||
        (e = get_array(r, s, "y", H5T_NATIVE_DOUBLE, st->y, (hsize_t)nv)) ||
        (e = get_array(r, s, "theta", H5T_NATIVE_DOUBLE, st->theta, (hsize_t)nc)) ||
        (e = get_array(r, s, "A0", H5T_NATIVE_DOUBLE, st->A0, (hsize_t)nc)) ||
        (e = get_array(r, s, "cell_type", H5T_NATIVE_UINT8, st->cell_type, (hsize_t)nc)) ||
        (e = get_array(r, s, "cell_offsets", H5T_NATIVE_INT, st->cell_offsets, (hsize_t)nc + 1)) ||
        (e = get_array(r, s, "cell_indices", H5T_NATIVE_INT, st->cell_indices, (hsize_t)ne)) ||
        (e = get_array(r, s, "rng_state", H5T_NATIVE_UINT64, st->rng_state, 4)) ||
        (e = get_array(r, s, "rng_extra", H5T_NATIVE_UINT64, st->rng_extra, 2)) ||
        (e = get_params(r, s, &st->params)))
        return e;
    return TD_OK;
}

static td_status read_protocol(rd *r, hid_t p, td_ckpt_meta *m)
{
    int32_t stage;
    td_status e;
    if ((e = get_attr(r, p, "stage", H5T_NATIVE_INT32, &stage)) ||
        (e = get_attr(r, p, "stage_start_step", H5T_NATIVE_INT64, &m->cursor.stage_start_step)) ||
        (e = get_attr(r, p, "stage_start_time", H5T_NATIVE_DOUBLE, &m->cursor.stage_start_time)) ||
        (e = get_attr(r, p, "stage_start_gamma", H5T_NATIVE_DOUBLE, &m->cursor.stage_start_gamma)))
        return e;
    if (stage < 0)
        return bad(r, "%s: negative protocol stage", "protocol");
    m->cursor.stage = stage;
    m->scene_json = td_h5_read_str_dataset(p, "scene_json");
    if (!m->scene_json)
        return bad(r, "missing or unreadable dataset '%s'", "protocol/scene_json");
    if (strlen(m->scene_json) > CKPT_MAX_SCENE)
        return bad(r, "%s too large", "scene_json");
    return TD_OK;
}

/* Why a file that is not a checkpoint was refused, in words. */
static td_status not_checkpoint(rd *r, hid_t f)
{
    char *fmt = NULL;
    if (H5Lexists(f, "provenance", H5P_DEFAULT) > 0) {
        hid_t g = H5Gopen2(f, "provenance", H5P_DEFAULT);
        if (g >= 0) {
            fmt = td_h5_read_str_attr(g, "format");
            H5Gclose(g);
        }
    }
    td_status s;
    if (fmt && strcmp(fmt, TD_REC_FORMAT) == 0)
        s = bad(r, "%s", "is a tissued run recording, not a checkpoint");
    else
        s = bad(r, "%s", "is an HDF5 file but not a tissued checkpoint (no /checkpoint group)");
    free(fmt);
    return s;
}

/* Format 2: @replicas, replica_seeds [R] and the groups replicas/0 .. replicas/R-1, each a
   state with its own checksum. *st receives R states (calloc'ed). */
static td_status read_replicas(rd *r, hid_t c, td_state **out, int *replicas, uint64_t **sums)
{
    int64_t R = 0;
    td_status e = get_attr(r, c, "replicas", H5T_NATIVE_INT64, &R);
    if (e)
        return e;
    if (R < 2 || R > CKPT_MAX_REPLICAS) {
        char v[32];
        snprintf(v, sizeof v, "%lld", (long long)R);
        return bad(r, "replicas = %s is out of range (an ensemble checkpoint holds 2 or more)", v);
    }
    *out = NULL;
    *replicas = 0;
    hid_t reps = H5Lexists(c, "replicas", H5P_DEFAULT) > 0 ? H5Gopen2(c, "replicas", H5P_DEFAULT)
                                                           : -1;
    if (reps < 0)
        return bad(r, "%s", "missing /checkpoint/replicas (damaged file)");
    /* the count first, before allocating for R (a hostile R needs R groups really there),
       and so that a wrong R is named as such, not as a seed list of the wrong size */
    H5G_info_t gi;
    memset(&gi, 0, sizeof gi);
    if (H5Gget_info(reps, &gi) < 0 || gi.nlinks != (hsize_t)R) {
        char m[96];
        snprintf(m, sizeof m, "replicas = %lld but /checkpoint/replicas holds %llu groups",
                 (long long)R, (unsigned long long)gi.nlinks);
        H5Gclose(reps);
        return bad(r, "%s", m);
    }
    td_state *st = calloc((size_t)R, sizeof *st);
    uint64_t *seeds = malloc(sizeof *seeds * (size_t)R);
    *sums = malloc(sizeof **sums * (size_t)R);
    *out = st;
    if (!st || !seeds || !*sums) {
        free(seeds);
        H5Gclose(reps);
        td_h5_fail(r->err, TD_ERR_NOMEM, "checkpoint: out of memory");
        return TD_ERR_NOMEM;
    }
    if (!e)
        e = get_array(r, c, "replica_seeds", H5T_NATIVE_UINT64, seeds, (hsize_t)R);
    char name[32];
    for (int k = 0; !e && k < R; k++) {
        snprintf(name, sizeof name, "%d", k);
        *replicas = k + 1; /* states[0..k] to free */
        hid_t g = H5Lexists(reps, name, H5P_DEFAULT) > 0 ? H5Gopen2(reps, name, H5P_DEFAULT) : -1;
        if (g < 0) {
            char m[64];
            snprintf(m, sizeof m, "replicas/%d", k);
            e = bad(r, "missing replica group '%s'", m);
            break;
        }
        e = get_attr(r, g, "checksum", H5T_NATIVE_UINT64, &(*sums)[k]);
        if (!e)
            e = read_state(r, g, &st[k]);
        H5Gclose(g);
        char m[96];
        if (!e && td_state_checksum(&st[k]) != (*sums)[k]) {
            snprintf(m, sizeof m, "replica %d: checksum mismatch: the file is corrupt", k);
            e = bad(r, "%s", m);
        } else if (!e && st[k].seed != seeds[k]) {
            snprintf(m, sizeof m, "replica %d: its seed disagrees with replica_seeds", k);
            e = bad(r, "%s", m);
        }
    }
    H5Gclose(reps);
    free(seeds);
    const char *what = NULL;
    int k = e ? 0 : replicas_disagree(st, (int)R, &what);
    if (k) {
        char m[160];
        snprintf(m, sizeof m, "replica %d differs from replica 0 in its %.60s", k, what);
        e = bad(r, "%s", m);
    }
    return e;
}

static td_status read_file(rd *r, hid_t f, td_state **states, int *replicas, td_ckpt_meta *m)
{
    if (H5Lexists(f, "checkpoint", H5P_DEFAULT) <= 0)
        return not_checkpoint(r, f);
    hid_t c = H5Gopen2(f, "checkpoint", H5P_DEFAULT);
    if (c < 0)
        return bad(r, "%s", "cannot open /checkpoint (damaged file)");
    td_status e = TD_OK;
    char *fmt = td_h5_read_str_attr(c, "format");
    int32_t ver = 0;
    uint64_t sum = 0, *sums = NULL;
    hid_t s = -1, p = -1;
    if (!fmt || strcmp(fmt, TD_CKPT_FORMAT) != 0) {
        e = bad(r, "%s", "/checkpoint has no 'tissued-checkpoint' format tag (foreign file)");
        goto done;
    }
    if ((e = get_attr(r, c, "format_version", H5T_NATIVE_INT32, &ver)))
        goto done;
    if (ver != 1 && ver != 2) {
        char v[32];
        snprintf(v, sizeof v, "%d", (int)ver);
        e = bad(r, "format version %s is not supported by this tissued (expects 1 or 2)", v);
        goto done;
    }
    if ((e = get_attr(r, c, "checksum", H5T_NATIVE_UINT64, &sum)) ||
        (e = get_attr(r, c, "written_unix", H5T_NATIVE_INT64, &m->written_unix)))
        goto done;
    if ((ver == 1 && H5Lexists(c, "state", H5P_DEFAULT) <= 0) ||
        H5Lexists(c, "protocol", H5P_DEFAULT) <= 0) {
        e = bad(r, "%s", "missing /checkpoint/state or /checkpoint/protocol");
        goto done;
    }
    p = H5Gopen2(c, "protocol", H5P_DEFAULT);
    if (p < 0) {
        e = bad(r, "%s", "cannot open the protocol group (damaged file)");
        goto done;
    }
    if (ver == 1) {
        *replicas = 1;
        *states = calloc(1, sizeof **states);
        if (!*states) {
            td_h5_fail(r->err, TD_ERR_NOMEM, "checkpoint: out of memory");
            e = TD_ERR_NOMEM;
            goto done;
        }
        s = H5Gopen2(c, "state", H5P_DEFAULT);
        if (s < 0) {
            e = bad(r, "%s", "cannot open the state group (damaged file)");
            goto done;
        }
        if ((e = read_state(r, s, *states)) || (e = read_protocol(r, p, m)))
            goto done;
        if (ckpt_checksum(*states, m->scene_json, &m->cursor) != sum)
            e = bad(r, "%s", "checksum mismatch: the file is corrupt");
    } else {
        if ((e = read_replicas(r, c, states, replicas, &sums)) || (e = read_protocol(r, p, m)))
            goto done;
        if (ens_checksum(sums, *replicas, m->scene_json, &m->cursor) != sum)
            e = bad(r, "%s", "checksum mismatch: the file is corrupt");
    }
done:
    free(sums);
    if (p >= 0)
        H5Gclose(p);
    if (s >= 0)
        H5Gclose(s);
    free(fmt);
    H5Gclose(c);
    return e;
}

void td_ckpt_meta_free(td_ckpt_meta *m)
{
    if (!m)
        return;
    free(m->scene_json);
    memset(m, 0, sizeof *m);
}

td_status td_ckpt_read_ens(const char *path, td_state **states, td_ckpt_meta *meta,
                           td_error *err)
{
    *states = NULL;
    memset(meta, 0, sizeof *meta);
    rd r = {path ? path : "", err};
    struct stat sb;
    if (!path || stat(path, &sb) != 0) {
        if (err) {
            td_fail(err, TD_ERR_INVALID, "checkpoint '%.200s': %s", r.path, path ? strerror(errno) : "no file name");
        }
        return TD_ERR_INVALID;
    }
    if (!S_ISREG(sb.st_mode))
        return bad(&r, "%s", "not a regular file");
    if (sb.st_size == 0)
        return bad(&r, "%s", "empty file");
    td_h5_quiet q;
    td_h5_quiet_begin(&q);
    td_status e;
    htri_t is = H5Fis_hdf5(path);
    if (is <= 0) {
        H5Eclear2(H5E_DEFAULT);
        e = bad(&r, "%s", "not an HDF5 file");
        td_h5_quiet_end(&q);
        return e;
    }
    hid_t f = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
    if (f < 0) {
        e = bad(&r, "%s", "cannot open: truncated or corrupt HDF5 file");
        td_h5_quiet_end(&q);
        return e;
    }
    int replicas = 0;
    e = read_file(&r, f, states, &replicas, meta);
    H5Fclose(f);
    H5Eclear2(H5E_DEFAULT);
    td_h5_quiet_end(&q);
    meta->replicas = replicas;
    if (e != TD_OK) {
        td_ckpt_states_free(*states, replicas);
        *states = NULL;
        td_ckpt_meta_free(meta);
    }
    return e;
}

/* The single-tissue readers refuse an ensemble rather than take one replica of it. */
static td_status not_single(const char *path, int replicas, td_error *err)
{
    rd r = {path, err};
    char m[96];
    snprintf(m, sizeof m, "holds an ensemble of %d replicas; restore it as an ensemble",
             replicas);
    return bad(&r, "%s", m);
}

td_status td_ckpt_read(const char *path, td_state *st, td_ckpt_meta *meta, td_error *err)
{
    memset(st, 0, sizeof *st);
    td_state *all = NULL;
    td_status e = td_ckpt_read_ens(path, &all, meta, err);
    if (e != TD_OK)
        return e;
    int R = meta->replicas;
    if (R != 1) {
        td_ckpt_states_free(all, R);
        td_ckpt_meta_free(meta);
        return not_single(path, R, err);
    }
    *st = all[0]; /* the arrays move to the caller */
    free(all);
    return TD_OK;
}

td_sim **td_ckpt_load_sims(const char *path, td_ckpt_meta *meta, td_error *err)
{
    td_state *st = NULL;
    if (td_ckpt_read_ens(path, &st, meta, err) != TD_OK)
        return NULL;
    int R = meta->replicas;
    td_sim **sims = calloc((size_t)R, sizeof *sims);
    int k = 0;
    for (; sims && k < R; k++)
        if (!(sims[k] = td_sim_from_state(&st[k], err)))
            break;
    td_ckpt_states_free(st, R);
    if (sims && k == R)
        return sims;
    if (!sims) {
        td_h5_fail(err, TD_ERR_NOMEM, "checkpoint: out of memory");
    } else if (err) {
        char m[sizeof err->msg], who[32] = "";
        snprintf(m, sizeof m, "%s", err->msg);
        if (R > 1)
            snprintf(who, sizeof who, "replica %d: ", k);
        td_fail(err, TD_ERR_STATE, "checkpoint '%.80s': %sinconsistent state: %s", path, who, m);
    }
    td_ckpt_sims_free(sims, R);
    td_ckpt_meta_free(meta);
    return NULL;
}

void td_ckpt_sims_free(td_sim **sims, int replicas)
{
    for (int k = 0; sims && k < replicas; k++)
        td_sim_free(sims[k]);
    free(sims);
}

td_sim *td_ckpt_load_sim(const char *path, td_ckpt_meta *meta, td_error *err)
{
    td_sim **sims = td_ckpt_load_sims(path, meta, err);
    if (!sims)
        return NULL;
    int R = meta->replicas;
    if (R != 1) {
        td_ckpt_sims_free(sims, R);
        td_ckpt_meta_free(meta);
        not_single(path, R, err);
        return NULL;
    }
    td_sim *sim = sims[0];
    free(sims);
    return sim;
}
