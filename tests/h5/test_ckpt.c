/*
 * Checkpoints: round trip bit for bit, exact restart in process, atomic
 * replacement, and every kind of bad file refused with a message.
 *   test_ckpt roundtrip | restart | errors | flips
 */
#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <hdf5.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include "check.h"
#include "test_dir.h"
#include "tissued/h5.h"

/* A small sheared active tissue that does T1s quickly. */
static td_sim *make_sim(uint64_t seed)
{
    td_lattice lat = {.cols = 6, .rows = 6, .bidispersity = 1.4, .seed = seed};
    td_params p;
    td_params_default(&p);
    p.p0 = 3.85;
    p.v = 1.0;
    p.shear_rate = 0.05;
    td_error err;
    td_sim *sim = td_sim_create(&lat, &p, &err);
    CHECK(sim != NULL, "create: %s", err.msg);
    if (!sim)
        exit(1);
    td_prepare prep;
    td_prepare_default(&prep);
    prep.time = 2.0;
    prep.relax_time = 0.5;
    CHECK(td_sim_prepare(sim, &prep, NULL, &err) == TD_OK, "prepare: %s", err.msg);
    return sim;
}

static void step(td_sim *sim, int64_t n)
{
    td_error err;
    CHECK(td_sim_step(sim, n, &err) == TD_OK, "step: %s", err.msg);
}

static bool same_bytes(const void *a, const void *b, size_t n)
{
    return memcmp(a, b, n) == 0;
}

/* Two states equal bit for bit (every field the checksum covers, and the checksum). */
static bool states_equal(const td_state *a, const td_state *b)
{
    if (a->n_cells != b->n_cells || a->n_vertices != b->n_vertices ||
        a->n_cell_entries != b->n_cell_entries)
        return false;
    size_t V = (size_t)a->n_vertices, N = (size_t)a->n_cells;
    return same_bytes(a->x, b->x, V * sizeof(double)) &&
           same_bytes(a->y, b->y, V * sizeof(double)) &&
           same_bytes(a->theta, b->theta, N * sizeof(double)) &&
           same_bytes(a->A0, b->A0, N * sizeof(double)) &&
           same_bytes(a->cell_type, b->cell_type, N) &&
           same_bytes(a->cell_offsets, b->cell_offsets, (N + 1) * sizeof(int)) &&
           same_bytes(a->cell_indices, b->cell_indices, (size_t)a->n_cell_entries * sizeof(int)) &&
           same_bytes(a->rng_state, b->rng_state, sizeof a->rng_state) &&
           same_bytes(a->rng_extra, b->rng_extra, sizeof a->rng_extra) &&
           same_bytes(&a->gamma, &b->gamma, sizeof(double)) &&
           same_bytes(&a->time, &b->time, sizeof(double)) && a->step == b->step &&
           a->t1_count == b->t1_count && td_state_checksum(a) == td_state_checksum(b);
}

static int test_roundtrip(void)
{
    td_sim *sim = make_sim(3);
    step(sim, 300);
    td_state a, b;
    td_error err;
    td_ckpt_meta meta;
    CHECK(td_sim_export_state(sim, &a, &err) == TD_OK, "export: %s", err.msg);
    td_schedule_cursor cur = {2, 250, 2.5, 0.125};
    const char *scene = "{\"name\": \"roundtrip \\u00e9\"}";
    CHECK(td_ckpt_write(path_in("a.h5"), &a, scene, &cur, &err) == TD_OK, "write: %s", err.msg);
    CHECK(access(path_in("a.h5.tmp"), F_OK) != 0, "temporary file left behind");
    CHECK(td_ckpt_read(path_in("a.h5"), &b, &meta, &err) == TD_OK, "read: %s", err.msg);
    CHECK(states_equal(&a, &b), "state differs after the round trip");
    CHECK(a.params.v == b.params.v && a.params.dt == b.params.dt &&
              a.params.integrator == b.params.integrator &&
              a.params.max_substeps == b.params.max_substeps && a.seed == b.seed &&
              a.bidispersity == b.bidispersity,
          "parameters differ");
    CHECK(meta.cursor.stage == 2 && meta.cursor.stage_start_step == 250 &&
              meta.cursor.stage_start_time == 2.5 && meta.cursor.stage_start_gamma == 0.125,
          "cursor differs");
    CHECK(meta.scene_json && strcmp(meta.scene_json, scene) == 0, "scene differs: %s",
          meta.scene_json ? meta.scene_json : "(null)");
    CHECK(meta.written_unix > 1600000000, "written_unix %lld", (long long)meta.written_unix);
    td_state_free(&b);
    td_ckpt_meta_free(&meta);

    /* Replacing a checkpoint: the new one takes its place whole. */
    step(sim, 50);
    CHECK(td_ckpt_write_sim(path_in("a.h5"), sim, scene, &cur, &err) == TD_OK, "rewrite: %s",
          err.msg);
    td_sim *back = td_ckpt_load_sim(path_in("a.h5"), &meta, &err);
    CHECK(back != NULL, "load: %s", err.msg);
    if (back) {
        td_view v;
        td_sim_view(back, &v);
        CHECK(v.step == 350, "step %lld after rewrite", (long long)v.step);
        td_sim_free(back);
    }
    td_ckpt_meta_free(&meta);
    td_state_free(&a);
    td_sim_free(sim);
    return 0;
}

/* 2000 straight vs 1000 + checkpoint + load + 1000 (the multi-process version is
   test_restart.py). */
static int test_restart(void)
{
    td_error err;
    td_sim *straight = make_sim(11), *first = make_sim(11);
    step(straight, 2000);
    step(first, 1000);
    td_schedule_cursor cur = {0, 0, 0, 0};
    CHECK(td_ckpt_write_sim(path_in("mid.h5"), first, "", &cur, &err) == TD_OK, "write: %s",
          err.msg);
    td_sim_free(first);
    td_ckpt_meta meta;
    td_sim *second = td_ckpt_load_sim(path_in("mid.h5"), &meta, &err);
    CHECK(second != NULL, "load: %s", err.msg);
    if (!second)
        return 1;
    td_ckpt_meta_free(&meta);
    step(second, 1000);
    td_state a, b;
    td_sim_export_state(straight, &a, &err);
    td_sim_export_state(second, &b, &err);
    CHECK(states_equal(&a, &b), "restarted run differs from the straight run");
    CHECK(a.t1_count > 0, "the test tissue made no T1s (%lld): too easy",
          (long long)a.t1_count);
    td_observables oa, ob;
    td_sim_measure(straight, &oa, &err);
    td_sim_measure(second, &ob, &err);
    CHECK(same_bytes(&oa, &ob, sizeof oa), "stress differs: %.17g vs %.17g", oa.sxy, ob.sxy);
    fprintf(stderr, "restart: step %lld, T1s %lld, sxy %.17g\n", (long long)a.step,
            (long long)a.t1_count, oa.sxy);
    td_state_free(&a);
    td_state_free(&b);
    td_sim_free(straight);
    td_sim_free(second);
    return 0;
}

static void write_bytes(const char *p, const void *buf, size_t n)
{
    FILE *f = fopen(p, "wb");
    if (!f)
        return;
    if (n)
        fwrite(buf, 1, n, f);
    fclose(f);
}

static unsigned char *read_bytes(const char *p, size_t *n)
{
    FILE *f = fopen(p, "rb");
    if (!f)
        return NULL;
    fseek(f, 0, SEEK_END);
    long len = ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *b = malloc((size_t)len);
    if (b && fread(b, 1, (size_t)len, f) != (size_t)len) {
        free(b);
        b = NULL;
    }
    fclose(f);
    *n = (size_t)len;
    return b;
}

/* No HDF5 object may stay open after a call, refused or not. */
static void no_open_ids(const char *label)
{
    ssize_t n = H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL);
    CHECK(n == 0, "%s: %zd HDF5 objects left open", label, n);
}

static void expect_refused(const char *p, const char *why, const char *label)
{
    td_state st;
    td_ckpt_meta meta;
    td_error err = {0};
    td_status s = td_ckpt_read(p, &st, &meta, &err);
    CHECK(s != TD_OK, "%s: accepted", label);
    CHECK(strstr(err.msg, why) != NULL, "%s: message '%s' lacks '%s'", label, err.msg, why);
    CHECK(st.x == NULL && meta.scene_json == NULL, "%s: output not zeroed", label);
    fprintf(stderr, "%-22s -> %s\n", label, err.msg);
    td_sim *sim = td_ckpt_load_sim(p, &meta, &err);
    CHECK(sim == NULL, "%s: load_sim accepted", label);
    no_open_ids(label);
}

/* Find the offset of a byte pattern (the x array) to corrupt the data, not the metadata. */
static long find(const unsigned char *hay, size_t n, const void *needle, size_t m)
{
    for (size_t i = 0; i + m <= n; i++)
        if (memcmp(hay + i, needle, m) == 0)
            return (long)i;
    return -1;
}

static int test_errors(void)
{
    td_error err;
    td_sim *sim = make_sim(5);
    step(sim, 100);
    td_state st;
    td_sim_export_state(sim, &st, &err);
    td_schedule_cursor cur = {0, 0, 0, 0};
    CHECK(td_ckpt_write(path_in("good.h5"), &st, "{}", &cur, &err) == TD_OK, "write: %s",
          err.msg);
    size_t n = 0;
    unsigned char *good = read_bytes(path_in("good.h5"), &n);
    CHECK(good && n > 1000, "read back %zu bytes", n);
    if (!good)
        return 1;

    expect_refused(path_in("missing.h5"), "No such file", "missing");
    write_bytes(path_in("empty.h5"), "", 0);
    expect_refused(path_in("empty.h5"), "empty file", "empty");
    const char *text = "{\"this is\": \"a scene, not a checkpoint\"}\n";
    write_bytes(path_in("text.h5"), text, strlen(text));
    expect_refused(path_in("text.h5"), "not an HDF5 file", "text file");
    expect_refused(test_dir, "not a regular file", "directory");
    for (size_t cut = 0; cut < 3; cut++) {
        size_t len = cut == 0 ? n / 2 : cut == 1 ? n - 1 : 600;
        write_bytes(path_in("trunc.h5"), good, len);
        expect_refused(path_in("trunc.h5"), "checkpoint", "truncated");
    }
    /* flip a byte in the vertex positions (raw data: only our checksum can tell) */
    long at = find(good, n, st.x, sizeof(double) * 4);
    CHECK(at > 0, "x array not found in the file");
    if (at > 0) {
        unsigned char *bad = malloc(n);
        memcpy(bad, good, n);
        bad[at + 3] ^= 0x10;
        write_bytes(path_in("flip_data.h5"), bad, n);
        expect_refused(path_in("flip_data.h5"), "checksum mismatch", "flipped data byte");
        free(bad);
    }
    /* foreign HDF5 files: one with unrelated content, one a tissued recording */
    hid_t f = H5Fcreate(path_in("foreign.h5"), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    hsize_t d = 3;
    hid_t sp = H5Screate_simple(1, &d, NULL);
    hid_t ds = H5Dcreate2(f, "data", H5T_NATIVE_DOUBLE, sp, H5P_DEFAULT, H5P_DEFAULT,
                          H5P_DEFAULT);
    double v[3] = {1, 2, 3};
    H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v);
    H5Dclose(ds);
    H5Gclose(H5Gcreate2(f, "checkpoint_not", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT));
    H5Sclose(sp);
    H5Fclose(f);
    expect_refused(path_in("foreign.h5"), "not a tissued checkpoint", "foreign HDF5");
    /* a /checkpoint group without our tag */
    f = H5Fcreate(path_in("foreign2.h5"), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    H5Gclose(H5Gcreate2(f, "checkpoint", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT));
    H5Fclose(f);
    expect_refused(path_in("foreign2.h5"), "format tag", "foreign /checkpoint");
    td_rec_options ro;
    td_rec_options_default(&ro);
    td_rec *rec = td_rec_create(path_in("rec.h5"), sim, &ro, &err);
    CHECK(rec != NULL, "recorder: %s", err.msg);
    CHECK(td_rec_close(rec, &err) == TD_OK, "close: %s", err.msg);
    expect_refused(path_in("rec.h5"), "recording", "a recording");

    /* a newer format version */
    char cmd[512];
    snprintf(cmd, sizeof cmd, "cp '%s' '%s'", path_in("good.h5"), path_in("newer.h5"));
    CHECK(system(cmd) == 0, "cp");
    f = H5Fopen(path_in("newer.h5"), H5F_ACC_RDWR, H5P_DEFAULT);
    hid_t g = H5Gopen2(f, "checkpoint", H5P_DEFAULT);
    hid_t a = H5Aopen(g, "format_version", H5P_DEFAULT);
    int32_t ver = 99;
    H5Awrite(a, H5T_NATIVE_INT32, &ver);
    H5Aclose(a);
    H5Gclose(g);
    H5Fclose(f);
    expect_refused(path_in("newer.h5"), "version 99", "newer version");

    /* a consistent file whose state breaks the engine's invariants: caught by
       td_sim_from_state (checksum recomputed so only the topology is wrong) */
    td_state broken;
    td_sim_export_state(sim, &broken, &err);
    broken.cell_indices[0] = broken.cell_indices[1];
    CHECK(td_ckpt_write(path_in("broken.h5"), &broken, "{}", &cur, &err) == TD_OK, "write");
    td_ckpt_meta meta;
    td_sim *bs = td_ckpt_load_sim(path_in("broken.h5"), &meta, &err);
    CHECK(bs == NULL, "a broken topology was accepted");
    CHECK(strstr(err.msg, "inconsistent state") != NULL, "message: %s", err.msg);
    fprintf(stderr, "%-22s -> %s\n", "broken topology", err.msg);
    td_sim_free(bs);
    td_state_free(&broken);

    /* never replace something that is not a regular file: a device (a FIFO stands in for
       /dev/null here, so that a regression cannot break the machine), a directory, a link */
    const char *fifo = path_in("fifo.h5");
    CHECK(mkfifo(fifo, 0644) == 0, "mkfifo");
    CHECK(td_ckpt_write(fifo, &st, "", &cur, &err) != TD_OK &&
              strstr(err.msg, "not a regular file"),
          "a checkpoint replaced a FIFO: %s", err.msg);
    struct stat dn;
    CHECK(lstat(fifo, &dn) == 0 && S_ISFIFO(dn.st_mode), "the FIFO was replaced");
    CHECK(access(path_in("fifo.h5.tmp"), F_OK) != 0, "a temporary file was made");
    CHECK(td_ckpt_write(test_dir, &st, "", &cur, &err) != TD_OK, "a checkpoint replaced a directory");
    char link[300];
    snprintf(link, sizeof link, "%s", path_in("link.h5"));
    CHECK(symlink(path_in("good.h5"), link) == 0, "symlink");
    CHECK(td_ckpt_write(link, &st, "", &cur, &err) != TD_OK, "a checkpoint replaced a symlink");
    td_rec_options ro2;
    td_rec_options_default(&ro2);
    ro2.overwrite = true;
    td_rec *rdev = td_rec_create(fifo, sim, &ro2, &err);
    CHECK(rdev == NULL && strstr(err.msg, "not a regular file"), "recording onto a FIFO");
    td_rec_close(rdev, NULL);
    /* writing where it cannot: the old checkpoint is untouched */
    CHECK(td_ckpt_write("/nonexistent_dir/x.h5", &st, "", &cur, &err) != TD_OK,
          "write to a missing dir succeeded");
    /* a planted file or link at the old fixed temporary name no longer matters: temporaries
       are fresh, exclusive names, and what was planted is left alone */
    char tmpdir[300];
    snprintf(tmpdir, sizeof tmpdir, "%s.tmp", path_in("good.h5"));
    CHECK(mkdir(tmpdir, 0755) == 0, "mkdir");
    CHECK(td_ckpt_write(path_in("planted.h5"), &st, "", &cur, &err) == TD_OK,
          "a directory at NAME.tmp blocked the write: %s", err.msg);
    struct stat tsb;
    CHECK(stat(tmpdir, &tsb) == 0 && S_ISDIR(tsb.st_mode), "the planted NAME.tmp was touched");
    rmdir(tmpdir);
    /* a write that fails half way (here: the file-size limit, so write() fails with EFBIG)
       leaves the previous checkpoint in place, whole, and no temporary file behind */
    td_sim *later = make_sim(6);
    struct rlimit old_fsize, small = {2048, 2048};
    getrlimit(RLIMIT_FSIZE, &old_fsize);
    small.rlim_max = old_fsize.rlim_max;
    void (*old_xfsz)(int) = signal(SIGXFSZ, SIG_IGN);
    CHECK(setrlimit(RLIMIT_FSIZE, &small) == 0, "setrlimit");
    td_status ws = td_ckpt_write_sim(path_in("good.h5"), later, "{}", &cur, &err);
    setrlimit(RLIMIT_FSIZE, &old_fsize);
    signal(SIGXFSZ, old_xfsz);
    CHECK(ws != TD_OK, "a write over the file-size limit succeeded");
    CHECK(strstr(err.msg, "good.h5") && !strstr(err.msg, test_dir), "message '%s' should name the file "
          "and not its directory", err.msg);
    td_sim_free(later);
    DIR *dd = opendir(test_dir);
    int leftovers = 0;
    for (struct dirent *de; dd && (de = readdir(dd));)
        if (strstr(de->d_name, ".tmp"))
            leftovers++, fprintf(stderr, "left behind: %s\n", de->d_name);
    if (dd)
        closedir(dd);
    CHECK(leftovers == 0, "%d temporary files left behind by a failed write", leftovers);
    td_state again;
    td_ckpt_meta m3;
    CHECK(td_ckpt_read(path_in("good.h5"), &again, &m3, &err) == TD_OK, "old one: %s", err.msg);
    CHECK(states_equal(&again, &st), "the previous checkpoint changed");
    td_state_free(&again);
    td_ckpt_meta_free(&m3);
    free(good);
    td_state_free(&st);
    td_sim_free(sim);
    return 0;
}

/*
 * Damage a checkpoint one byte at a time (every 31st byte; TD_FLIP_STRIDE, TD_FLIP_FROM and
 * TD_FLIP_TO choose others): HDF5's metadata checksums or our checks must refuse each, or
 * the flip hit unused space and the content read is identical. (HDF5 1.10.8 itself leaks
 * about 424 bytes when H5Fopen meets a damaged root object header; meson.build gives this
 * test an LSan suppression for libhdf5 only.)
 */
static int test_flips(void)
{
    td_error err;
    td_sim *sim = make_sim(5);
    step(sim, 100);
    td_state st;
    td_sim_export_state(sim, &st, &err);
    td_schedule_cursor cur = {0, 0, 0, 0};
    CHECK(td_ckpt_write(path_in("good.h5"), &st, "{}", &cur, &err) == TD_OK, "write: %s",
          err.msg);
    size_t n = 0;
    unsigned char *good = read_bytes(path_in("good.h5"), &n);
    CHECK(good && n > 1000, "read back %zu bytes", n);
    if (!good)
        return 1;
    /* damage the file one byte at a time, every 31st byte: HDF5's metadata checksums or
       our checks must refuse it, or the flip hit unused space and the content is intact */
    int caught = 0, tried = 0;
    size_t stride = getenv("TD_FLIP_STRIDE") ? (size_t)atoi(getenv("TD_FLIP_STRIDE")) : 31;
    size_t from = getenv("TD_FLIP_FROM") ? (size_t)atol(getenv("TD_FLIP_FROM")) : 0;
    size_t to = getenv("TD_FLIP_TO") ? (size_t)atol(getenv("TD_FLIP_TO")) : n;
    for (size_t off = from; off < n && off < to; off += stride ? stride : 31) {
        unsigned char *bad = malloc(n);
        memcpy(bad, good, n);
        bad[off] ^= 0xff;
        write_bytes(path_in("flip_meta.h5"), bad, n);
        free(bad);
        td_state s2;
        td_ckpt_meta m2;
        td_error e2;
        tried++;
        if (getenv("TD_TEST_VERBOSE"))
            fprintf(stderr, "flip %zu\n", off);
        char label[64];
        snprintf(label, sizeof label, "flip at %zu", off);
        if (td_ckpt_read(path_in("flip_meta.h5"), &s2, &m2, &e2) != TD_OK) {
            caught++;
            no_open_ids(label);
        } else {
            /* a flip in padding or unused space is harmless: the content must then be intact */
            CHECK(states_equal(&s2, &st), "byte %zu flipped: accepted with a different state",
                  off);
            td_state_free(&s2);
            td_ckpt_meta_free(&m2);
        }
    }
    fprintf(stderr, "metadata flips: %d of %d refused, the rest harmless\n", caught, tried);
    CHECK(caught > 0, "no metadata flip was caught");

    free(good);
    td_state_free(&st);
    td_sim_free(sim);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: test_ckpt roundtrip|restart|errors|flips\n");
        return 2;
    }
    if (test_dir_make("/tmp/td_h5_ckpt_XXXXXX") < 0)
        return 1;
    int rc = 2;
    if (strcmp(argv[1], "roundtrip") == 0)
        rc = test_roundtrip();
    else if (strcmp(argv[1], "restart") == 0)
        rc = test_restart();
    else if (strcmp(argv[1], "errors") == 0)
        rc = test_errors();
    else if (strcmp(argv[1], "flips") == 0)
        rc = test_flips();
    else
        fprintf(stderr, "unknown test '%s'\n", argv[1]);
    test_dir_remove();
    int s = check_summary("checkpoint");
    return rc ? rc : s;
}
