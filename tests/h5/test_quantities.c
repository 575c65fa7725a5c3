/*
 * The recorder's observables are the sample table's (scene.h: TD_SAMPLE_N_QUANTITIES,
 * td_sample_quantity_name, td_sample_quantity): every quantity of the table has one HDF5
 * name of its own, and /observables/<name>/value holds exactly the table's value at every
 * sample (R = 1), /observables/<name>/replicas each replica's (R = 2). A quantity added to
 * the table but not to the recorder fails here (and recorder.c's static assert).
 */
#include <hdf5.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "test_dir.h"
#include "tissued/h5.h"
#include "tissued/scene.h"

#define N_SAMPLES 3

/* A small sheared active tissue from a scene (the way `tissued run` builds one). */
static td_sim *make_sim(uint64_t seed)
{
    char text[256];
    snprintf(text, sizeof text,
             "{\"tissue\": {\"cells\": 16, \"seed\": %llu, \"prepare\": {\"time\": 0.5, "
             "\"relax_time\": 0.2}}, \"dynamics\": {\"v\": 1.0, \"shear_rate\": 0.05}}",
             (unsigned long long)seed);
    td_scene sc;
    td_error err;
    td_sim *sim = NULL;
    if (td_scene_parse(text, &sc, &err) == TD_OK) {
        sim = td_scene_build(&sc, NULL, &err);
        td_scene_free(&sc);
    }
    CHECK(sim != NULL, "scene: %s", err.msg);
    if (!sim)
        exit(1);
    return sim;
}

/* Read a whole float64 dataset (any stored type converts); count values expected. */
static bool read_doubles(hid_t f, const char *path, double *out, size_t count)
{
    hid_t d = H5Dopen2(f, path, H5P_DEFAULT);
    if (d < 0)
        return false;
    hid_t sp = H5Dget_space(d);
    bool ok = sp >= 0 && (size_t)H5Sget_simple_extent_npoints(sp) == count &&
              H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, out) >= 0;
    if (sp >= 0)
        H5Sclose(sp);
    H5Dclose(d);
    return ok;
}

static void test_names(void)
{
    for (int q = 0; q < TD_SAMPLE_N_QUANTITIES; q++) {
        const char *n = td_rec_quantity_h5_name(q);
        CHECK(n != NULL, "sample quantity %s has no HDF5 name", td_sample_quantity_name(q));
        for (int p = 0; n && p < q; p++) {
            const char *m = td_rec_quantity_h5_name(p);
            CHECK(!m || strcmp(m, n) != 0, "%s and %s are both recorded as %s",
                  td_sample_quantity_name(p), td_sample_quantity_name(q), n);
        }
    }
    CHECK(td_rec_quantity_h5_name(TD_SAMPLE_N_QUANTITIES) == NULL, "a name past the table");
    /* HDF5_LAYOUT.md's naming: a stress component sXY[_aw] is stress_XY[_aw], the rest keep
       the sample's name */
    for (int q = 0; q < TD_SAMPLE_N_QUANTITIES; q++) {
        const char *s = td_sample_quantity_name(q), *n = td_rec_quantity_h5_name(q);
        char want[64];
        bool stress = s[0] == 's' && strchr("xy", s[1]) && s[1] && strchr("xy", s[2]) && s[2] &&
                      (s[3] == '\0' || strcmp(s + 3, "_aw") == 0);
        snprintf(want, sizeof want, "%s%s", stress ? "stress_" : "", stress ? s + 1 : s);
        CHECK(n && strcmp(n, want) == 0, "%s is recorded as %s, expected %s", s, n ? n : "nothing",
              want);
    }
}

/* R replicas, N_SAMPLES samples; every quantity's recorded values against the table's. */
static void test_values(int R)
{
    td_sim *sims[2];
    for (int r = 0; r < R; r++)
        sims[r] = make_sim(11 + (uint64_t)r);
    double want[N_SAMPLES][2][TD_SAMPLE_N_QUANTITIES];
    td_error err;
    const char *path = path_in(R == 1 ? "one.h5" : "two.h5");
    td_rec *rec = td_rec_create_ens(path, sims, R, NULL, &err);
    CHECK(rec != NULL, "create R = %d: %s", R, err.msg);
    if (!rec)
        return;
    for (int k = 0; k < N_SAMPLES; k++) {
        td_observables obs[2];
        for (int r = 0; r < R; r++) {
            CHECK(td_sim_step(sims[r], 40, &err) == TD_OK, "step: %s", err.msg);
            CHECK(td_sim_measure(sims[r], &obs[r], &err) == TD_OK, "measure: %s", err.msg);
            td_view v;
            td_sim_view(sims[r], &v);
            for (int q = 0; q < TD_SAMPLE_N_QUANTITIES; q++)
                want[k][r][q] = td_sample_quantity(&obs[r], &v, q);
        }
        CHECK(td_rec_sample_ens(rec, sims, R, obs, -1, &err) == TD_OK, "sample: %s", err.msg);
    }
    CHECK(td_rec_close(rec, &err) == TD_OK, "close: %s", err.msg);
    hid_t f = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
    CHECK(f >= 0, "cannot open %s", path);
    for (int q = 0; f >= 0 && q < TD_SAMPLE_N_QUANTITIES; q++) {
        const char *n = td_rec_quantity_h5_name(q);
        if (!n)
            continue;
        char ds[128];
        double got[N_SAMPLES * 2];
        snprintf(ds, sizeof ds, "observables/%s/%s", n, R == 1 ? "value" : "replicas");
        bool ok = read_doubles(f, ds, got, (size_t)(N_SAMPLES * R));
        CHECK(ok, "R = %d: %s (quantity %s) missing or of the wrong size", R, ds,
              td_sample_quantity_name(q));
        for (int k = 0; ok && k < N_SAMPLES; k++)
            for (int r = 0; r < R; r++)
                CHECK(got[k * R + r] == want[k][r][q], "R = %d: %s[%d][%d] = %.17g, the table's "
                      "%s = %.17g", R, ds, k, r, got[k * R + r], td_sample_quantity_name(q),
                      want[k][r][q]);
    }
    if (f >= 0)
        H5Fclose(f);
    for (int r = 0; r < R; r++)
        td_sim_free(sims[r]);
}

int main(void)
{
    if (test_dir_make("/tmp/tdquant-XXXXXX") != 0)
        return 1;
    test_names();
    test_values(1);
    test_values(2);
    test_dir_remove();
    return check_summary("recorder quantities");
}
