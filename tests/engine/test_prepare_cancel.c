/* td_sim_prepare_cancellable: a set flag stops the preparation with TD_ERR_CANCELLED and
   leaves a sim that frees cleanly; an unset flag changes no number. The same for
   td_sim_create_cancellable (a 4,000,000-cell tissue takes seconds to build). */
#include "check.h"
#include "tissued/engine.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>

static td_sim *make(int cols, int rows)
{
    td_params p;
    td_params_default(&p);
    td_lattice lat = {cols, rows, 1.4, 5};
    td_error err;
    td_sim *s = td_sim_create(&lat, &p, &err);
    if (!s) {
        fprintf(stderr, "create failed: %s\n", err.msg);
        exit(2);
    }
    return s;
}

/* Flag set before the call: no step is taken. */
static void test_preset(void)
{
    td_sim *s = make(4, 4);
    td_prepare prep;
    td_prepare_default(&prep);
    prep.time = 1e7; /* ~1e9 steps: only a working flag lets this test end */
    atomic_int cancel;
    atomic_init(&cancel, 1);
    td_error err = {0};
    int64_t t1 = -7;
    td_status st = td_sim_prepare_cancellable(s, &prep, &cancel, &t1, &err);
    CHECK(st == TD_ERR_CANCELLED && strcmp(err.msg, "cancelled") == 0 &&
          err.code == TD_ERR_CANCELLED, "status %d (%s): %s", st, td_status_name(st), err.msg);
    CHECK(strcmp(td_status_name(TD_ERR_CANCELLED), "cancelled") == 0, "name %s",
          td_status_name(TD_ERR_CANCELLED));
    CHECK(t1 == -7, "no T1 count reported for a cancelled preparation (%lld)", (long long)t1);
    td_view v;
    td_sim_view(s, &v);
    CHECK(v.step == 0, "no step taken with the flag already set (%lld)", (long long)v.step);
    td_params p, d;
    td_sim_get_params(s, &p);
    td_params_default(&d);
    CHECK(p.v == d.v && p.max_substeps == d.max_substeps, "the sim's own parameters restored");
    td_sim_free(s);
}

typedef struct {
    td_sim *s;
    td_prepare prep;
    atomic_int *cancel;
    td_status st;
    td_error err;
} job;

static void *run(void *arg)
{
    job *j = arg;
    j->st = td_sim_prepare_cancellable(j->s, &j->prep, j->cancel, NULL, &j->err);
    return NULL;
}

/* Flag set from another thread while a preparation far too long to finish runs: the
   join returns (a broken flag would hang the test until meson's timeout). */
static void test_from_thread(void)
{
    atomic_int cancel;
    atomic_init(&cancel, 0);
    job j = {.s = make(6, 6), .cancel = &cancel};
    td_prepare_default(&j.prep);
    j.prep.time = 1e7;
    pthread_t t;
    CHECK(pthread_create(&t, NULL, run, &j) == 0, "thread");
    atomic_store(&cancel, 1);
    pthread_join(t, NULL);
    CHECK(j.st == TD_ERR_CANCELLED && strcmp(j.err.msg, "cancelled") == 0, "status %d: %s",
          j.st, j.err.msg);
    td_sim_free(j.s);
}

/* An unset flag: the same tissue, bit for bit, as td_sim_prepare (the chunked stepping
   changes nothing), over more steps than one chunk. */
static void test_unset_same(void)
{
    td_prepare prep;
    td_prepare_default(&prep);
    prep.time = 3.0;
    prep.relax_time = 1.0;
    td_sim *a = make(6, 6), *b = make(6, 6);
    td_error err;
    int64_t ta = -1, tb = -2;
    CHECK(td_sim_prepare(a, &prep, &ta, &err) == TD_OK, "%s", err.msg);
    atomic_int cancel;
    atomic_init(&cancel, 0);
    CHECK(td_sim_prepare_cancellable(b, &prep, &cancel, &tb, &err) == TD_OK, "%s", err.msg);
    td_view va, vb;
    td_sim_view(a, &va);
    td_sim_view(b, &vb);
    CHECK(va.n_vertices == vb.n_vertices && ta == tb, "T1s %lld vs %lld", (long long)ta,
          (long long)tb);
    bool same = va.n_vertices == vb.n_vertices;
    for (int i = 0; same && i < va.n_vertices; i++)
        same = va.x[i] == vb.x[i] && va.y[i] == vb.y[i];
    CHECK(same, "positions identical");
    td_sim_free(a);
    td_sim_free(b);
}

/* td_sim_create_cancellable: a set flag returns NULL with TD_ERR_CANCELLED (and frees what
   it had made: ASan and valgrind check), on a tissue small and one over the look stride. */
static void test_create_preset(void)
{
    td_params p;
    td_params_default(&p);
    const int sizes[][2] = {{4, 4}, {300, 300}};
    for (int i = 0; i < 2; i++) {
        td_lattice lat = {sizes[i][0], sizes[i][1], 1.4, 5};
        atomic_int cancel;
        atomic_init(&cancel, 1);
        td_error err = {0};
        td_sim *s = td_sim_create_cancellable(&lat, &p, &cancel, &err);
        CHECK(!s && err.code == TD_ERR_CANCELLED && strcmp(err.msg, "cancelled") == 0,
              "%d x %d: %p, %s", lat.cols, lat.rows, (void *)s, err.msg);
        td_sim_free(s);
        /* a bad lattice is still refused as such, not as cancelled */
        td_lattice bad = {sizes[i][0], 3, 1.4, 5};
        CHECK(!td_sim_create_cancellable(&bad, &p, &cancel, &err) && err.code == TD_ERR_INVALID,
              "%s", err.msg);
    }
}

/* An unset flag: the same tissue as td_sim_create, on 90 000 cells (the flag is looked at). */
static void test_create_unset_same(void)
{
    td_params p;
    td_params_default(&p);
    td_lattice lat = {300, 300, 1.4, 5};
    atomic_int cancel;
    atomic_init(&cancel, 0);
    td_error err = {0};
    td_sim *a = td_sim_create(&lat, &p, &err);
    td_sim *b = td_sim_create_cancellable(&lat, &p, &cancel, &err);
    CHECK(a && b, "%s", err.msg);
    if (!a || !b) {
        td_sim_free(a);
        td_sim_free(b);
        return;
    }
    td_view va, vb;
    td_sim_view(a, &va);
    td_sim_view(b, &vb);
    bool same = va.n_vertices == vb.n_vertices && va.n_cells == vb.n_cells && va.n_cells == 90000;
    for (int i = 0; same && i < va.n_vertices; i++)
        same = va.x[i] == vb.x[i] && va.y[i] == vb.y[i] &&
               memcmp(va.vertex_neighbors + 3 * i, vb.vertex_neighbors + 3 * i, 3 * sizeof(int)) == 0 &&
               memcmp(va.vertex_cells + 3 * i, vb.vertex_cells + 3 * i, 3 * sizeof(int)) == 0;
    for (int c = 0; same && c < va.n_cells; c++)
        same = va.theta[c] == vb.theta[c] && va.A0[c] == vb.A0[c] && va.cell_type[c] == vb.cell_type[c];
    CHECK(same, "the same tissue with and without the flag");
    td_sim_free(a);
    td_sim_free(b);
}

int main(int argc, char **argv)
{
    static const struct {
        const char *name;
        void (*fn)(void);
    } tests[] = {{"preset", test_preset}, {"from_thread", test_from_thread},
                 {"unset_same", test_unset_same}, {"create_preset", test_create_preset},
                 {"create_unset_same", test_create_unset_same}};
    int ran = 0;
    for (size_t i = 0; i < sizeof tests / sizeof tests[0]; i++) {
        if (argc > 1 && strcmp(argv[1], tests[i].name) != 0)
            continue;
        int before = check_failures;
        tests[i].fn();
        printf("%s %s\n", check_failures == before ? "ok" : "FAIL", tests[i].name);
        ran++;
    }
    if (!ran) {
        fprintf(stderr, "no test named %s\n", argc > 1 ? argv[1] : "");
        return 2;
    }
    return check_summary("prepare_cancel");
}
