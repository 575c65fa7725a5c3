/*
 * Recordings and checkpoints of R replicas (the HDF5 layer's ensemble calls), driven by
 * tests/h5/test_ens_h5.py, which reads the files with h5py and compares processes:
 *
 *   test_ens record DIR R          DIR/ens.h5 of R replicas and DIR/single_<r>.h5 of each
 *                                  replica alone (same steps, samples, snapshots, a `set`)
 *   test_ens straight R N T OUT    build R replicas, step N, dump the final states to OUT
 *   test_ens ckpt R N T CKPT       build R replicas, step N, checkpoint to CKPT
 *   test_ens resume CKPT N T OUT   a new process: restore CKPT, step N, dump to OUT
 *   test_ens errors                damaged and mismatched ensemble checkpoints refused
 *   test_ens flips                 every 13th byte of an ensemble checkpoint flipped in turn
 *                                  (these two in a temporary directory of their own)
 *
 * The replicas are a td_ens of one small sheared active scene on T threads (results must not
 * depend on T); the single files hold the single runs of the replicas' seeds
 * (td_ens_replica_seed).
 */
#include <hdf5.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "check.h"
#include "test_dir.h"
#include "tissued/ensemble.h"
#include "tissued/h5.h"

#define SCENE                                                                              \
    "{\"tissue\": {\"cells\": 36, \"seed\": 5, \"p0\": 3.85,"                              \
    " \"prepare\": {\"time\": 1.0, \"relax_time\": 0.2}},"                                 \
    " \"dynamics\": {\"shear_rate\": 0.05, \"v\": 1.0}}"

static td_scene scene(void)
{
    td_scene sc;
    td_error err;
    if (td_scene_parse(SCENE, &sc, &err) != TD_OK) {
        fprintf(stderr, "scene: %s\n", err.msg);
        exit(2);
    }
    return sc;
}

/* The ensemble of R replicas on T threads. */
static td_ens *build(int R, int T)
{
    td_scene sc = scene();
    td_error err;
    td_ens *e = td_ens_create(&sc, R, T, NULL, &err);
    if (!e) {
        fprintf(stderr, "ensemble: %s\n", err.msg);
        exit(2);
    }
    td_scene_free(&sc);
    return e;
}

/* Replica r alone: the single run of the scene with its derived seed. */
static td_sim *build_single(int r)
{
    td_scene sc = scene();
    td_error err;
    sc.lattice.seed = td_ens_replica_seed(sc.lattice.seed, r);
    td_sim *sim = td_scene_build(&sc, NULL, &err);
    if (!sim) {
        fprintf(stderr, "replica %d alone: %s\n", r, err.msg);
        exit(2);
    }
    td_scene_free(&sc);
    return sim;
}

/* The driver's calls for an ensemble or a single sim (e NULL: sim). */
typedef struct {
    td_ens *e;
    td_sim *sim;
} run_of;

static td_sim *const *sims_of(const run_of *w) { return w->e ? td_ens_sims(w->e) : &w->sim; }
static int replicas_of(const run_of *w) { return w->e ? td_ens_replicas(w->e) : 1; }

static void step_run(run_of *w, int64_t n)
{
    td_error err;
    td_status s = w->e ? td_ens_step(w->e, n, &err) : td_sim_step(w->sim, n, &err);
    if (s != TD_OK) {
        fprintf(stderr, "step: %s\n", err.msg);
        exit(2);
    }
}

static void set_v(run_of *w, double v)
{
    td_error err;
    td_params p;
    if (w->e)
        td_ens_get_params(w->e, &p);
    else
        td_sim_get_params(w->sim, &p);
    p.v = v;
    td_status s = w->e ? td_ens_set_params(w->e, &p, &err) : td_sim_set_params(w->sim, &p, &err);
    if (s != TD_OK) {
        fprintf(stderr, "set: %s\n", err.msg);
        exit(2);
    }
}

/* The recording schedule both the ensemble file and the single files follow: samples every
   20 steps (the ensemble's through td_ens_measure, as `tissued run` does), frames every 100,
   a `set` at step 120. */
static int record_run(const char *path, run_of *w)
{
    td_rec_options o;
    td_rec_options_default(&o);
    o.scene_json = SCENE;
    o.overwrite = true;
    o.flush_every = 4; /* several flushes, a partial last batch */
    td_error err;
    int R = replicas_of(w);
    td_rec *rec = td_rec_create_ens(path, sims_of(w), R, &o, &err);
    CHECK(rec != NULL, "create %s: %s", path, err.msg);
    if (!rec)
        return 1;
    CHECK(td_rec_replicas(rec) == R, "replicas %d", td_rec_replicas(rec));
    CHECK(td_rec_snapshot_ens(rec, sims_of(w), R, &err) == TD_OK, "snapshot: %s", err.msg);
    td_ens_obs obs = {0};
    for (int k = 1; k <= 10; k++) {
        step_run(w, 20);
        if (k == 6) {
            set_v(w, 0.4);
            CHECK(td_rec_log_params_ens(rec, sims_of(w), R, "set v", &err) == TD_OK, "log: %s",
                  err.msg);
        }
        const td_observables *ob = NULL;
        if (w->e) {
            CHECK(td_ens_measure(w->e, &obs, &err) == TD_OK, "measure: %s", err.msg);
            ob = obs.replica;
        }
        CHECK(td_rec_sample_ens(rec, sims_of(w), R, ob, k < 6 ? 0 : 1, &err) == TD_OK,
              "sample: %s", err.msg);
        if (k % 5 == 0)
            CHECK(td_rec_snapshot_ens(rec, sims_of(w), R, &err) == TD_OK, "snapshot: %s",
                  err.msg);
    }
    td_ens_obs_free(&obs);
    /* the wrong number of replicas is refused, the file unharmed */
    CHECK(td_rec_sample_ens(rec, sims_of(w), R + 1, NULL, 0, &err) != TD_OK &&
              strstr(err.msg, "replicas"),
          "a sample of R + 1 replicas was taken: %s", err.msg);
    CHECK(td_rec_n_samples(rec) == 10 && td_rec_n_snapshots(rec) == 3, "counts");
    CHECK(td_rec_close(rec, &err) == TD_OK, "close: %s", err.msg);
    return 0;
}

static int cmd_record(const char *dir, int R)
{
    char path[512];
    run_of w = {build(R, 1), NULL};
    snprintf(path, sizeof path, "%s/ens.h5", dir);
    record_run(path, &w);
    td_ens_free(w.e);
    /* each replica alone, the single run of its seed: one tissue per file */
    for (int r = 0; r < R; r++) {
        run_of one = {NULL, build_single(r)};
        snprintf(path, sizeof path, "%s/single_%d.h5", dir, r);
        record_run(path, &one);
        td_sim_free(one.sim);
    }
    return check_failures ? 1 : 0;
}

/* Every state's bytes, replica by replica, to a file the driver compares with cmp. */
static void dump(const char *out, td_sim *const *sims, int R)
{
    FILE *f = fopen(out, "wb");
    if (!f) {
        perror(out);
        exit(2);
    }
    td_error err;
    for (int r = 0; r < R; r++) {
        td_state st;
        if (td_sim_export_state(sims[r], &st, &err) != TD_OK) {
            fprintf(stderr, "export: %s\n", err.msg);
            exit(2);
        }
        size_t V = (size_t)st.n_vertices, N = (size_t)st.n_cells;
        fwrite(&st.step, sizeof st.step, 1, f);
        fwrite(&st.t1_count, sizeof st.t1_count, 1, f);
        fwrite(&st.gamma, sizeof st.gamma, 1, f);
        fwrite(&st.time, sizeof st.time, 1, f);
        fwrite(&st.seed, sizeof st.seed, 1, f);
        fwrite(st.x, sizeof(double), V, f);
        fwrite(st.y, sizeof(double), V, f);
        fwrite(st.theta, sizeof(double), N, f);
        fwrite(st.A0, sizeof(double), N, f);
        fwrite(st.cell_type, 1, N, f);
        fwrite(st.cell_offsets, sizeof(int), N + 1, f);
        fwrite(st.cell_indices, sizeof(int), (size_t)st.n_cell_entries, f);
        fwrite(st.rng_state, sizeof st.rng_state, 1, f);
        fwrite(st.rng_extra, sizeof st.rng_extra, 1, f);
        td_observables o;
        CHECK(td_sim_measure(sims[r], &o, &err) == TD_OK, "measure: %s", err.msg);
        fwrite(&o, sizeof o, 1, f);
        printf("replica %d: step %lld t1 %lld sxy %.17g\n", r, (long long)st.step,
               (long long)st.t1_count, o.sxy);
        td_state_free(&st);
    }
    fclose(f);
}

static int cmd_straight(int R, int64_t n, int T, const char *out)
{
    run_of w = {build(R, T), NULL};
    step_run(&w, n);
    dump(out, sims_of(&w), R);
    td_ens_free(w.e);
    return check_failures ? 1 : 0;
}

static td_schedule_cursor cursor_at(td_sim *sim)
{
    td_view v;
    td_sim_view(sim, &v);
    td_schedule_cursor cur = {0, v.step, v.time, v.gamma};
    return cur;
}

static int cmd_ckpt(int R, int64_t n, int T, const char *path)
{
    run_of w = {build(R, T), NULL};
    step_run(&w, n);
    td_schedule_cursor cur = cursor_at(sims_of(&w)[0]);
    td_error err;
    CHECK(td_ckpt_write_ens(path, sims_of(&w), R, SCENE, &cur, &err) == TD_OK, "write: %s",
          err.msg);
    td_ens_free(w.e);
    return check_failures ? 1 : 0;
}

static int cmd_resume(const char *path, int64_t n, int T, const char *out)
{
    td_ckpt_meta meta;
    td_error err;
    td_sim **sims = td_ckpt_load_sims(path, &meta, &err);
    CHECK(sims != NULL, "load: %s", err.msg);
    if (!sims)
        return 1;
    int R = meta.replicas;
    CHECK(meta.scene_json && strcmp(meta.scene_json, SCENE) == 0, "scene stored");
    run_of w = {td_ens_from_sims(sims, R, T, &err), NULL};
    CHECK(w.e != NULL, "ensemble from the checkpoint: %s", err.msg);
    if (!w.e) {
        td_ckpt_sims_free(sims, R);
        td_ckpt_meta_free(&meta);
        return 1;
    }
    free(sims); /* the ensemble owns the sims */
    step_run(&w, n);
    dump(out, sims_of(&w), R);
    td_ens_free(w.e);
    td_ckpt_meta_free(&meta);
    return check_failures ? 1 : 0;
}

/* ---- refusals ---- */


static void copy(const char *from, const char *to)
{
    FILE *a = fopen(from, "rb"), *b = fopen(to, "wb");
    char buf[65536];
    size_t n;
    while (a && b && (n = fread(buf, 1, sizeof buf, a)) > 0)
        fwrite(buf, 1, n, b);
    if (a)
        fclose(a);
    if (b)
        fclose(b);
}

/* A copy of the good file with one change made through HDF5. */
typedef void (*damage_fn)(hid_t file);

static const char *damaged(const char *name, damage_fn fn)
{
    const char *p = path_in(name);
    copy(path_in("good.h5"), p);
    hid_t f = H5Fopen(p, H5F_ACC_RDWR, H5P_DEFAULT);
    CHECK(f >= 0, "open %s", p);
    fn(f);
    H5Fclose(f);
    return p;
}

static void write_i64_attr(hid_t f, const char *obj, const char *name, int64_t v)
{
    hid_t g = H5Gopen2(f, obj, H5P_DEFAULT);
    hid_t a = H5Aopen(g, name, H5P_DEFAULT);
    CHECK(a >= 0 && H5Awrite(a, H5T_NATIVE_INT64, &v) >= 0, "attr %s", name);
    H5Aclose(a);
    H5Gclose(g);
}

static void more_replicas(hid_t f) { write_i64_attr(f, "checkpoint", "replicas", 4); }
static void fewer_replicas(hid_t f) { write_i64_attr(f, "checkpoint", "replicas", 2); }
static void one_replica(hid_t f) { write_i64_attr(f, "checkpoint", "replicas", 1); }
static void drop_replica(hid_t f) { H5Ldelete(f, "checkpoint/replicas/1", H5P_DEFAULT); }
static void rename_replica(hid_t f)
{
    H5Lmove(f, "checkpoint/replicas/2", f, "checkpoint/replicas/7", H5P_DEFAULT, H5P_DEFAULT);
}
static void drop_seeds(hid_t f) { H5Ldelete(f, "checkpoint/replica_seeds", H5P_DEFAULT); }

/* Replica 1's parameter v changed in place: its checksum (which covers the parameters) no
   longer matches. */
static void edit_params(hid_t f)
{
    hid_t d = H5Dopen2(f, "checkpoint/replicas/1/params", H5P_DEFAULT);
    hid_t mt = H5Tcreate(H5T_COMPOUND, sizeof(double));
    H5Tinsert(mt, "v", 0, H5T_NATIVE_DOUBLE);
    double v = 0.123;
    CHECK(d >= 0 && H5Dwrite(d, mt, H5S_ALL, H5S_ALL, H5P_DEFAULT, &v) >= 0, "edit params");
    H5Tclose(mt);
    H5Dclose(d);
}

/* Replica 2's x[0] moved a little. */
static void edit_x(hid_t f)
{
    hid_t d = H5Dopen2(f, "checkpoint/replicas/2/x", H5P_DEFAULT);
    double x[1] = {0.5};
    hsize_t one = 1, zero = 0;
    hid_t fs = H5Dget_space(d), ms = H5Screate_simple(1, &one, NULL);
    H5Sselect_hyperslab(fs, H5S_SELECT_SET, &zero, NULL, &one, NULL);
    CHECK(H5Dwrite(d, H5T_NATIVE_DOUBLE, ms, fs, H5P_DEFAULT, x) >= 0, "edit x");
    H5Sclose(ms);
    H5Sclose(fs);
    H5Dclose(d);
}

/* The scene stored changed: only the file's checksum covers it. */
static void edit_scene(hid_t f)
{
    H5Ldelete(f, "checkpoint/protocol/scene_json", H5P_DEFAULT);
    hid_t t = H5Tcopy(H5T_C_S1);
    H5Tset_size(t, 3);
    hid_t sp = H5Screate(H5S_SCALAR);
    hid_t d = H5Dcreate2(f, "checkpoint/protocol/scene_json", t, sp, H5P_DEFAULT, H5P_DEFAULT,
                         H5P_DEFAULT);
    CHECK(d >= 0 && H5Dwrite(d, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, "{}") >= 0, "edit scene");
    H5Dclose(d);
    H5Sclose(sp);
    H5Tclose(t);
}

static void expect_refused(const char *path, const char *want, const char *what)
{
    td_state *st = (td_state *)1;
    td_ckpt_meta meta;
    td_error err;
    memset(&err, 0, sizeof err);
    td_status s = td_ckpt_read_ens(path, &st, &meta, &err);
    CHECK(s != TD_OK, "%s: accepted", what);
    CHECK(st == NULL && meta.replicas == 0 && meta.scene_json == NULL, "%s: outputs not cleared",
          what);
    CHECK(strstr(err.msg, want) != NULL, "%s: message lacks '%s': %s", what, want, err.msg);
    fprintf(stderr, "%-26s -> %s\n", what, err.msg);
    if (s == TD_OK)
        td_ckpt_states_free(st, meta.replicas), td_ckpt_meta_free(&meta);
}

static int cmd_errors(void)
{
    int R = 3;
    run_of w = {build(R, 1), NULL};
    step_run(&w, 50);
    td_sim *const *sims = sims_of(&w);
    td_schedule_cursor cur = cursor_at(sims[0]);
    td_error err;
    CHECK(td_ckpt_write_ens(path_in("good.h5"), sims, R, SCENE, &cur, &err) == TD_OK, "write: %s",
          err.msg);

    /* the good file reads back with every replica, bit for bit */
    td_state *st = NULL;
    td_ckpt_meta meta;
    CHECK(td_ckpt_read_ens(path_in("good.h5"), &st, &meta, &err) == TD_OK, "read: %s", err.msg);
    CHECK(meta.replicas == R, "replicas %d", meta.replicas);
    for (int r = 0; st && r < meta.replicas; r++) {
        td_state e;
        td_sim_export_state(sims[r], &e, &err);
        CHECK(td_state_checksum(&e) == td_state_checksum(&st[r]) &&
                  memcmp(e.x, st[r].x, sizeof(double) * (size_t)e.n_vertices) == 0 &&
                  e.seed == st[r].seed && e.rng_state[0] == st[r].rng_state[0],
              "replica %d read back differs", r);
        td_state_free(&e);
    }
    td_ckpt_states_free(st, meta.replicas);
    td_ckpt_meta_free(&meta);

    /* the single-tissue readers name the ensemble instead of taking replica 0 */
    td_state one;
    CHECK(td_ckpt_read(path_in("good.h5"), &one, &meta, &err) != TD_OK, "single read accepted");
    CHECK(strstr(err.msg, "ensemble of 3 replicas") != NULL, "message: %s", err.msg);
    CHECK(td_ckpt_load_sim(path_in("good.h5"), &meta, &err) == NULL, "single load accepted");
    CHECK(strstr(err.msg, "ensemble of 3 replicas") != NULL, "message: %s", err.msg);

    /* a 1-replica ensemble checkpoint is today's format 1: the single readers take it, and
       the ensemble reader reads today's files as R = 1 */
    CHECK(td_ckpt_write_ens(path_in("one.h5"), sims, 1, SCENE, &cur, &err) == TD_OK, "write 1");
    td_sim *s1 = td_ckpt_load_sim(path_in("one.h5"), &meta, &err);
    CHECK(s1 != NULL, "single load of a 1-replica file: %s", err.msg);
    td_sim_free(s1);
    td_ckpt_meta_free(&meta);
    CHECK(td_ckpt_write_sim(path_in("single.h5"), sims[0], SCENE, &cur, &err) == TD_OK, "write");
    td_sim **back = td_ckpt_load_sims(path_in("single.h5"), &meta, &err);
    CHECK(back != NULL && meta.replicas == 1, "ensemble load of a single file: %s", err.msg);
    td_ckpt_sims_free(back, meta.replicas);
    td_ckpt_meta_free(&meta);
    hid_t f = H5Fopen(path_in("one.h5"), H5F_ACC_RDONLY, H5P_DEFAULT);
    int32_t ver = 0;
    hid_t a = H5Aopen_by_name(f, "checkpoint", "format_version", H5P_DEFAULT, H5P_DEFAULT);
    H5Aread(a, H5T_NATIVE_INT32, &ver);
    H5Aclose(a);
    CHECK(ver == 1, "a 1-replica checkpoint has format %d", ver);
    CHECK(H5Lexists(f, "checkpoint/state", H5P_DEFAULT) > 0 &&
              H5Lexists(f, "checkpoint/replicas", H5P_DEFAULT) == 0 &&
              H5Aexists_by_name(f, "checkpoint", "replicas", H5P_DEFAULT) == 0,
          "a 1-replica checkpoint is not the single-run layout");
    H5Fclose(f);

    /* replicas that disagree are refused on writing: a stray `set` on one */
    td_params p;
    td_sim_get_params(sims[1], &p);
    p.v = 0.7;
    td_sim_set_params(sims[1], &p, &err);
    CHECK(td_ckpt_write_ens(path_in("bad.h5"), sims, R, SCENE, &cur, &err) != TD_OK,
          "replicas with different parameters written");
    CHECK(strstr(err.msg, "replica 1") && strstr(err.msg, "v"), "message: %s", err.msg);
    struct stat sb;
    CHECK(stat(path_in("bad.h5"), &sb) != 0, "a refused checkpoint left a file");
    td_ens_free(w.e);

    expect_refused(damaged("more.h5", more_replicas), "replicas = 4 but", "R larger than stored");
    expect_refused(damaged("fewer.h5", fewer_replicas), "replicas = 2 but", "R smaller than stored");
    expect_refused(damaged("r1.h5", one_replica), "out of range", "R = 1 in format 2");
    expect_refused(damaged("drop.h5", drop_replica), "holds 2 groups", "replica group deleted");
    expect_refused(damaged("moved.h5", rename_replica), "missing replica group 'replicas/2'",
                   "replica group renamed");
    expect_refused(damaged("seeds.h5", drop_seeds), "replica_seeds", "seeds missing");
    expect_refused(damaged("params.h5", edit_params), "replica 1: checksum mismatch",
                   "parameters edited");
    expect_refused(damaged("x.h5", edit_x), "replica 2: checksum mismatch", "positions edited");
    expect_refused(damaged("scene.h5", edit_scene), "checksum mismatch", "scene edited");
    return check_failures ? 1 : 0;
}

/* Every 13th byte flipped in turn: each damaged file is refused, or reads back exactly what
   the good one holds (a flip in unused space). */
static int cmd_flips(void)
{
    int R = 2;
    run_of w = {build(R, 1), NULL};
    td_schedule_cursor cur = cursor_at(sims_of(&w)[0]);
    td_error err;
    CHECK(td_ckpt_write_ens(path_in("good.h5"), sims_of(&w), R, SCENE, &cur, &err) == TD_OK,
          "write: %s", err.msg);
    td_ens_free(w.e);
    td_state *good = NULL;
    td_ckpt_meta gm;
    CHECK(td_ckpt_read_ens(path_in("good.h5"), &good, &gm, &err) == TD_OK, "read: %s", err.msg);
    FILE *f = fopen(path_in("good.h5"), "rb");
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    unsigned char *bytes = malloc((size_t)n);
    fseek(f, 0, SEEK_SET);
    CHECK(fread(bytes, 1, (size_t)n, f) == (size_t)n, "read bytes");
    fclose(f);
    int refused = 0, harmless = 0;
    for (long i = 0; i < n; i += 13) {
        bytes[i] ^= 0x5a;
        FILE *o = fopen(path_in("flip.h5"), "wb");
        fwrite(bytes, 1, (size_t)n, o);
        fclose(o);
        bytes[i] ^= 0x5a;
        td_state *st = NULL;
        td_ckpt_meta m;
        if (td_ckpt_read_ens(path_in("flip.h5"), &st, &m, &err) != TD_OK) {
            refused++;
            continue;
        }
        bool same = m.replicas == gm.replicas && strcmp(m.scene_json, gm.scene_json) == 0;
        for (int r = 0; same && r < m.replicas; r++)
            same = td_state_checksum(&st[r]) == td_state_checksum(&good[r]);
        CHECK(same, "flip at byte %ld accepted with different contents", i);
        harmless++;
        td_ckpt_states_free(st, m.replicas);
        td_ckpt_meta_free(&m);
    }
    fprintf(stderr, "%ld bytes: %d flips refused, %d harmless\n", n, refused, harmless);
    CHECK(refused > 0, "no flip was refused");
    free(bytes);
    td_ckpt_states_free(good, gm.replicas);
    td_ckpt_meta_free(&gm);
    return check_failures ? 1 : 0;
}

int main(int argc, char **argv)
{
    td_h5_process_begin();
    int rc = 2;
    const char *m = argc > 1 ? argv[1] : "";
    if (strcmp(m, "record") == 0 && argc == 4)
        rc = cmd_record(argv[2], atoi(argv[3]));
    else if (strcmp(m, "straight") == 0 && argc == 6)
        rc = cmd_straight(atoi(argv[2]), atoll(argv[3]), atoi(argv[4]), argv[5]);
    else if (strcmp(m, "ckpt") == 0 && argc == 6)
        rc = cmd_ckpt(atoi(argv[2]), atoll(argv[3]), atoi(argv[4]), argv[5]);
    else if (strcmp(m, "resume") == 0 && argc == 6)
        rc = cmd_resume(argv[2], atoll(argv[3]), atoi(argv[4]), argv[5]);
    else if ((strcmp(m, "errors") == 0 || strcmp(m, "flips") == 0) && argc == 2) {
        if (test_dir_make("/tmp/td_h5_ens_XXXXXX") < 0)
            return 1;
        rc = m[0] == 'e' ? cmd_errors() : cmd_flips();
        test_dir_remove();
    } else
        fprintf(stderr, "usage: test_ens record DIR R | straight R N T OUT | ckpt R N T CKPT |"
                        " resume CKPT N T OUT | errors | flips\n");
    td_h5_process_end();
    return rc;
}
