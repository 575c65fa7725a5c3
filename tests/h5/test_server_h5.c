/*
 * The server's record / checkpoint / restore commands, in process:
 * exact restart across servers (a second server restores a checkpoint and
 * ends bit for bit where the first one did), recording, hostile file names
 * and bad files refused with an error reply while the server carries on.
 */
#define _XOPEN_SOURCE 700
#include <hdf5.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cjson/cJSON.h>

#include "check.h"
#include "server.h"
#include "server_call.h"
#include "tissued/h5.h"

static char dir[64];

static const char *scene_json =
    "{\"tissue\": {\"cells\": 36, \"seed\": 9, \"p0\": 3.85,"
    "  \"prepare\": {\"time\": 1.0, \"relax_time\": 0.2}},"
    " \"dynamics\": {\"shear_rate\": 0.05, \"v\": 1.0},"
    " \"protocol\": [{\"for\": {\"steps\": 1500}}, {\"set\": {\"v\": 1.3}, \"for\": {\"steps\": 100000}}],"
    " \"observe\": {\"every\": 100}}";

static bool ok(cJSON *r) { return r && cJSON_GetObjectItem(r, "result") != NULL; }

static void expect_ok(td_server *srv, const char *method, const char *params)
{
    cJSON *r = call(srv, method, params);
    CHECK(ok(r), "%s %s: %s", method, params, error_msg(r));
    cJSON_Delete(r);
}

static void expect_error(td_server *srv, const char *method, const char *params, const char *why)
{
    cJSON *r = call(srv, method, params);
    CHECK(!ok(r), "%s %s: accepted", method, params);
    CHECK(strstr(error_msg(r), why) != NULL, "%s %s: message '%s' lacks '%s'", method, params,
          error_msg(r), why);
    fprintf(stderr, "%-10s %-40s -> %s\n", method, params, error_msg(r));
    cJSON_Delete(r);
}

static void run_steps(td_server *srv, int n)
{
    char p[64];
    snprintf(p, sizeof p, "{\"n\": %d}", n);
    expect_ok(srv, "step", p);
    td_server_advance(srv, n);
}

static td_server *make_server(const char *scene)
{
    td_server *srv = make_data_server(scene, dir);
    if (!srv)
        exit(1);
    return srv;
}

static int64_t step_of(td_server *srv)
{
    cJSON *r = call(srv, "status", NULL);
    cJSON *res = cJSON_GetObjectItem(r, "result");
    cJSON *s = res ? cJSON_GetObjectItem(res, "step") : NULL;
    int64_t v = cJSON_IsNumber(s) ? (int64_t)s->valuedouble : -1;
    cJSON_Delete(r);
    return v;
}

static const char *in_dir(const char *name)
{
    static char b[4][256];
    static int k;
    k = (k + 1) % 4;
    snprintf(b[k], sizeof b[k], "%s/%s", dir, name);
    return b[k];
}

static bool same_state_files(const char *a, const char *b)
{
    td_state sa, sb;
    td_ckpt_meta ma, mb;
    td_error e;
    if (td_ckpt_read(a, &sa, &ma, &e) != TD_OK || td_ckpt_read(b, &sb, &mb, &e) != TD_OK) {
        fprintf(stderr, "read: %s\n", e.msg);
        return false;
    }
    bool same = td_state_checksum(&sa) == td_state_checksum(&sb) && sa.step == sb.step &&
                sa.t1_count == sb.t1_count &&
                memcmp(sa.x, sb.x, sizeof(double) * (size_t)sa.n_vertices) == 0 &&
                memcmp(&ma.cursor, &mb.cursor, sizeof ma.cursor) == 0;
    fprintf(stderr, "%s vs %s: step %lld/%lld, T1 %lld/%lld, stage %d/%d: %s\n", a, b,
            (long long)sa.step, (long long)sb.step, (long long)sa.t1_count,
            (long long)sb.t1_count, ma.cursor.stage, mb.cursor.stage, same ? "same" : "DIFFERENT");
    CHECK(sa.t1_count > 0, "no T1s: the test would not exercise topology changes");
    td_state_free(&sa);
    td_state_free(&sb);
    td_ckpt_meta_free(&ma);
    td_ckpt_meta_free(&mb);
    return same;
}

int main(void)
{
    snprintf(dir, sizeof dir, "/tmp/td_h5_server_XXXXXX");
    if (!mkdtemp(dir))
        return 1;

    /* A: record, 1000 steps, checkpoint, 1000 more (across a stage change), checkpoint */
    td_server *a = make_server(scene_json);
    expect_ok(a, "record", "{\"action\": \"start\", \"file\": \"a.h5\", \"every\": 50, "
                           "\"snapshot_every\": 500}");
    expect_error(a, "record", "{\"action\": \"start\", \"file\": \"b.h5\"}", "already recording");
    run_steps(a, 1000);
    CHECK(step_of(a) == 1000, "step %lld", (long long)step_of(a));
    expect_ok(a, "checkpoint", "{\"file\": \"mid.h5\"}");
    expect_ok(a, "set", "{\"Dr\": 0.4}"); /* a live change is logged... */
    expect_ok(a, "set", "{\"Dr\": 0.5}"); /* ...and undone, so both runs see the same physics */
    run_steps(a, 1000);
    expect_ok(a, "checkpoint", "{\"file\": \"end_a.h5\"}");
    cJSON *r = call(a, "record", "{\"action\": \"stop\"}");
    cJSON *res = cJSON_GetObjectItem(r, "result");
    cJSON *ns = res ? cJSON_GetObjectItem(res, "samples") : NULL;
    CHECK(cJSON_IsNumber(ns) && ns->valuedouble == 41, "samples %g (want 0..2000 every 50 = 41)",
          cJSON_IsNumber(ns) ? ns->valuedouble : -1.0);
    cJSON_Delete(r);

    /* the recording: 41 samples, 5 frames, parameter log start + set + set + stage 1 */
    hid_t f = H5Fopen(in_dir("a.h5"), H5F_ACC_RDONLY, H5P_DEFAULT);
    CHECK(f >= 0, "recording does not open");
    if (f >= 0) {
        hsize_t n = 0;
        hid_t d = H5Dopen2(f, "/observables/stress_xy/value", H5P_DEFAULT);
        hid_t sp = H5Dget_space(d);
        H5Sget_simple_extent_dims(sp, &n, NULL);
        CHECK(n == 41, "stress samples %llu", (unsigned long long)n);
        H5Sclose(sp);
        H5Dclose(d);
        d = H5Dopen2(f, "/tissue/cells/start", H5P_DEFAULT);
        sp = H5Dget_space(d);
        H5Sget_simple_extent_dims(sp, &n, NULL);
        CHECK(n == 5, "frames %llu (want 0, 500, 1000, 1500, 2000)", (unsigned long long)n);
        H5Sclose(sp);
        H5Dclose(d);
        d = H5Dopen2(f, "/provenance/parameter_log", H5P_DEFAULT);
        sp = H5Dget_space(d);
        H5Sget_simple_extent_dims(sp, &n, NULL);
        CHECK(n == 4, "parameter log rows %llu (start, set, set, stage 1)", (unsigned long long)n);
        H5Sclose(sp);
        H5Dclose(d);
        H5Fclose(f);
    }

    /* B: a different server (other scene) restores mid.h5 and runs the last 1000 steps */
    td_server *b = make_server("{\"tissue\": {\"cells\": 16, \"prepare\": {\"time\": 0, \"relax_time\": 0}}}");
    r = call(b, "restore", "{\"file\": \"mid.h5\"}");
    CHECK(ok(r), "restore: %s", error_msg(r));
    res = cJSON_GetObjectItem(r, "result");
    cJSON *nc = res ? cJSON_GetObjectItem(res, "n_cells") : NULL;
    CHECK(cJSON_IsNumber(nc) && nc->valuedouble == 36, "restored n_cells");
    cJSON_Delete(r);
    CHECK(step_of(b) == 1000, "restored at step %lld", (long long)step_of(b));
    run_steps(b, 1000);
    expect_ok(b, "checkpoint", "{\"file\": \"end_b.h5\"}");
    CHECK(same_state_files(in_dir("end_a.h5"), in_dir("end_b.h5")),
          "restore did not continue bit for bit");

    /* hostile names and bad files: refused, the server carries on */
    char p[PATH_MAX], q[PATH_MAX + 32];
    snprintf(p, sizeof p, "%s/out", dir);
    expect_error(b, "checkpoint", "{\"file\": \"/tmp/evil.h5\"}", "absolute");
    expect_error(b, "checkpoint", "{\"file\": \"../evil.h5\"}", "'..'");
    expect_error(b, "record", "{\"action\": \"start\", \"file\": \"../../etc/x.h5\"}", "'..'");
    expect_error(b, "restore", "{\"file\": \"/etc/passwd\"}", "absolute");
    snprintf(q, sizeof q, "%s/link", dir);
    CHECK(symlink("/tmp", q) == 0, "symlink");
    expect_error(b, "checkpoint", "{\"file\": \"link/evil.h5\"}", "outside the data directory");
    expect_error(b, "checkpoint", "{\"file\": \"end_b.h5\"}", "exists");
    expect_ok(b, "checkpoint", "{\"file\": \"end_b.h5\", \"overwrite\": true}");
    expect_error(b, "record", "{\"action\": \"start\", \"file\": \"a.h5\"}", "exists");
    expect_error(b, "restore", "{\"file\": \"missing.h5\"}", "no such file");
    FILE *t = fopen(in_dir("text.h5"), "w");
    fputs("not hdf5\n", t);
    fclose(t);
    expect_error(b, "restore", "{\"file\": \"text.h5\"}", "not an HDF5 file");
    expect_error(b, "restore", "{\"file\": \"a.h5\"}", "recording, not a checkpoint");
    expect_error(b, "record", "{\"action\": \"stop\"}", "not recording");
    expect_error(b, "record", "{\"action\": \"jump\"}", "one of start, stop, status");
    CHECK(step_of(b) == 2000, "the server lost its state after refusals");
    expect_ok(b, "record", "{\"action\": \"status\"}");
    CHECK(access("/tmp/evil.h5", F_OK) != 0, "a hostile file was created");

    /* a reset replaces the tissue: the recording stops instead of mixing two tissues */
    expect_ok(b, "record", "{\"action\": \"start\", \"file\": \"c.h5\", \"every\": 10}");
    run_steps(b, 30);
    expect_ok(b, "reset", "{}");
    run_steps(b, 20);
    r = call(b, "record", "{\"action\": \"status\"}");
    res = cJSON_GetObjectItem(r, "result");
    CHECK(res && cJSON_IsFalse(cJSON_GetObjectItem(res, "recording")),
          "still recording after a reset");
    cJSON_Delete(r);
    f = H5Fopen(in_dir("c.h5"), H5F_ACC_RDONLY, H5P_DEFAULT);
    CHECK(f >= 0, "the recording stopped by the reset does not open plainly");
    if (f >= 0)
        H5Fclose(f);

    /* stopping a recording between cadences still records its last step: sample and frame */
    expect_ok(a, "record", "{\"action\": \"start\", \"file\": \"d.h5\", \"every\": 10, "
                           "\"snapshot_every\": 100}");
    int64_t d0 = step_of(a);
    run_steps(a, 255);
    expect_ok(a, "record", "{\"action\": \"stop\"}");
    f = H5Fopen(in_dir("d.h5"), H5F_ACC_RDONLY, H5P_DEFAULT);
    CHECK(f >= 0, "d.h5 does not open");
    if (f >= 0) {
        hid_t d = H5Dopen2(f, "/tissue/step", H5P_DEFAULT);
        hid_t sp = H5Dget_space(d);
        hsize_t n = 0;
        H5Sget_simple_extent_dims(sp, &n, NULL);
        int64_t steps[16] = {0};
        if (n <= 16)
            H5Dread(d, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, steps);
        CHECK(n == 4 && steps[0] == d0 && steps[3] == d0 + 255,
              "frames %llu, first %lld, last %lld (want 4: start, +100, +200, stop at +255)",
              (unsigned long long)n, (long long)steps[0], (long long)(n ? steps[n - 1] : -1));
        H5Sclose(sp);
        H5Dclose(d);
        d = H5Dopen2(f, "/observables/stress_xy/step", H5P_DEFAULT);
        sp = H5Dget_space(d);
        H5Sget_simple_extent_dims(sp, &n, NULL);
        CHECK(n == 27, "samples %llu (want every 10 over 255 steps plus the stop = 27)",
              (unsigned long long)n);
        H5Sclose(sp);
        H5Dclose(d);
        H5Fclose(f);
    }

    td_server_free(a);
    td_server_free(b);
    char cmd[128];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd) != 0)
        fprintf(stderr, "cleanup failed\n");
    return check_summary("server h5");
}
