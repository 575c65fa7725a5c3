/*
 * The ensemble layer (src/ensemble): replica r is bit for bit the single
 * run with its derived seed; T = 1 and T = 2 give identical bytes; means
 * and standard errors are those of the per-replica values; an instability
 * in one replica leaves every replica at the same, last common good step
 * with the replica named; a stage's set lands on every replica at the same
 * step; create can be cancelled; bad arguments are refused.
 * Small tissues (16 cells), short preparations: each case well under a second.
 *
 *   test_ensemble CASE   (cases: see main)
 */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tissued/ensemble.h"
#include "tissued/pool.h"

#include "check.h"

/* Two stages (a shear stage, then one at another v), so that a stage change is crossed. */
static const char *const SCENE =
    "{\"tissue\": {\"cells\": 16, \"seed\": 11, \"prepare\": {\"time\": 0.5, \"relax_time\": 0.2}},"
    " \"dynamics\": {\"v\": 0.5, \"shear_rate\": 1e-3},"
    " \"protocol\": [{\"for\": {\"steps\": 130}}, {\"set\": {\"v\": 0.8}, \"for\": {\"strain\": 0.05}}],"
    " \"observe\": {\"every\": 40}}";

/* Blows up at seed-dependent steps: dt = 0.1 at v = 0.3 on 16 cells (the move guard). At
   seed 8 the replicas' single runs fail at steps 1295, -, 1037, - (and at dt = 0.25 with
   4 sub-steps, seed 1: 102, 77, 373, 50); the test checks that it still makes the case. */
static const char *const UNSTABLE =
    "{\"tissue\": {\"cells\": 16, \"seed\": 8, \"prepare\": {\"time\": 1.0, \"relax_time\": 0.5}},"
    " \"dynamics\": {\"v\": 0.3, \"dt\": 0.1},"
    " \"protocol\": [{\"for\": {\"steps\": 3000}}]}";

static void parse(const char *json, td_scene *sc)
{
    td_error err = {0};
    if (td_scene_parse(json, sc, &err) != TD_OK) {
        fprintf(stderr, "parse: %s\n", err.msg);
        exit(1);
    }
}

static td_ens *create(const td_scene *sc, int R, int T)
{
    td_error err = {0};
    td_ens *e = td_ens_create(sc, R, T, NULL, &err);
    if (!e) {
        fprintf(stderr, "td_ens_create(R=%d, T=%d): %s\n", R, T, err.msg);
        exit(1);
    }
    return e;
}

/* The single run of replica r: the scene with tissue.seed replaced, built as `tissued run`. */
static td_sim *single(const td_scene *sc, int r)
{
    td_scene one = *sc;
    one.lattice.seed = td_ens_replica_seed(sc->lattice.seed, r);
    td_error err = {0};
    td_sim *sim = td_scene_build(&one, NULL, &err);
    if (!sim) {
        fprintf(stderr, "build replica %d: %s\n", r, err.msg);
        exit(1);
    }
    return sim;
}

static int64_t step_of(const td_sim *sim)
{
    td_view v;
    td_sim_view(sim, &v);
    return v.step;
}

/* Whole state bit for bit (positions, polarities, topology, clock, generator, parameters). */
static bool same_state(const td_sim *a, const td_sim *b, const char *what)
{
    td_state x, y;
    td_error err = {0};
    if (td_sim_export_state(a, &x, &err) != TD_OK || td_sim_export_state(b, &y, &err) != TD_OK) {
        fprintf(stderr, "export: %s\n", err.msg);
        exit(1);
    }
    bool same = x.n_cells == y.n_cells && x.n_vertices == y.n_vertices &&
                x.n_cell_entries == y.n_cell_entries && x.step == y.step &&
                x.t1_count == y.t1_count && x.seed == y.seed &&
                memcmp(&x.time, &y.time, sizeof x.time) == 0 &&
                memcmp(&x.gamma, &y.gamma, sizeof x.gamma) == 0 &&
                memcmp(x.rng_state, y.rng_state, sizeof x.rng_state) == 0 &&
                memcmp(x.rng_extra, y.rng_extra, sizeof x.rng_extra) == 0;
    if (same) {
        size_t V = (size_t)x.n_vertices, N = (size_t)x.n_cells;
        same = memcmp(x.x, y.x, V * sizeof(double)) == 0 && memcmp(x.y, y.y, V * sizeof(double)) == 0 &&
               memcmp(x.theta, y.theta, N * sizeof(double)) == 0 &&
               memcmp(x.A0, y.A0, N * sizeof(double)) == 0 &&
               memcmp(x.cell_type, y.cell_type, N) == 0 &&
               memcmp(x.cell_offsets, y.cell_offsets, (N + 1) * sizeof(int)) == 0 &&
               memcmp(x.cell_indices, y.cell_indices, (size_t)x.n_cell_entries * sizeof(int)) == 0;
    }
    for (int i = 0; same && i < td_param_n_live(); i++) {
        const td_param_info *info = &td_param_table(NULL)[i];
        double u = td_param_get(info, &x.params), w = td_param_get(info, &y.params);
        same = memcmp(&u, &w, sizeof u) == 0;
    }
    if (!same)
        fprintf(stderr, "%s: states differ (steps %lld and %lld, t1 %lld and %lld)\n", what,
                (long long)x.step, (long long)y.step, (long long)x.t1_count, (long long)y.t1_count);
    td_state_free(&x);
    td_state_free(&y);
    return same;
}

static char *print_json(cJSON *o)
{
    char *s = o ? cJSON_PrintUnformatted(o) : NULL;
    cJSON_Delete(o);
    if (!s) {
        fprintf(stderr, "out of memory printing JSON\n");
        exit(1);
    }
    return s;
}

/* Run an ensemble's schedule to the end in chunks of `chunk` steps, sampling every
   `every` steps and at stage changes: the samples (printed) joined by newlines. */
static char *run_ensemble(td_ens *e, const td_scene *sc, int64_t chunk)
{
    td_error err = {0};
    td_schedule_cursor cur;
    td_ens_obs obs = {0};
    size_t cap = 1 << 16, len = 0;
    char *out = calloc(1, cap);
    CHECK(td_ens_schedule_begin(e, sc->stages, sc->n_stages, &cur, &err) == TD_OK, "%s", err.msg);
    for (int guard = 0; !td_schedule_done(sc->n_stages, &cur) && guard < 100000; guard++) {
        int64_t at = step_of(td_ens_sim(e, 0));
        int64_t n = sc->observe.every - at % sc->observe.every;
        bool changed = false;
        td_status st = td_ens_schedule_advance(e, sc->stages, sc->n_stages, &cur,
                                               n < chunk ? n : chunk, NULL, &changed, &err);
        CHECK(st == TD_OK, "advance: %s", err.msg);
        if (st != TD_OK)
            break;
        at = step_of(td_ens_sim(e, 0));
        if (at % sc->observe.every == 0 || changed) {
            CHECK(td_ens_measure(e, &obs, &err) == TD_OK, "%s", err.msg);
            char *line = print_json(td_ens_sample_json(e, &obs, &cur, true));
            size_t l = strlen(line);
            if (len + l + 2 > cap)
                out = realloc(out, cap = 2 * (cap + l));
            memcpy(out + len, line, l);
            len += l;
            out[len++] = '\n';
            out[len] = '\0';
            cJSON_free(line);
        }
    }
    td_ens_obs_free(&obs);
    return out;
}

/* ---- cases ---- */

/* r = 0 is the seed itself; r >= 1 is splitmix64's first output from state seed + (r - 1)
   * gamma, i.e. its r-th output from state seed, >> 11 (known value at seed 0, r = 1). */
static void test_seed(void)
{
    CHECK_TRUE(td_ens_replica_seed(12345, 0) == 12345);
    CHECK_TRUE(td_ens_replica_seed(0, 0) == 0);
    CHECK(td_ens_replica_seed(0, 1) == (0xE220A8397B1DCDAFull >> 11), "got %llu",
          (unsigned long long)td_ens_replica_seed(0, 1));
    /* splitmix64 from state 0: second output 0x6E789E6AA1B965F4 */
    CHECK(td_ens_replica_seed(0, 2) == (0x6E789E6AA1B965F4ull >> 11), "got %llu",
          (unsigned long long)td_ens_replica_seed(0, 2));
    for (int r = 1; r < 1000; r++) {
        uint64_t s = td_ens_replica_seed(7, r);
        CHECK(s < (1ull << 53), "r %d: %llu is not below 2^53", r, (unsigned long long)s);
        CHECK(s != td_ens_replica_seed(7, r - 1), "r %d repeats r %d", r, r - 1);
        CHECK(s != td_ens_replica_seed(8, r), "seeds 7 and 8 share replica %d's seed", r);
    }
}

/* Replica r after create and after a whole schedule equals the single run with its seed. */
static void test_replica_is_single_run(void)
{
    td_scene sc;
    parse(SCENE, &sc);
    enum { R = 3 };
    td_ens *e = create(&sc, R, 2);
    CHECK_TRUE(td_ens_replicas(e) == R && td_ens_threads(e) == 2);
    td_sim *one[R];
    for (int r = 0; r < R; r++) {
        one[r] = single(&sc, r);
        CHECK(same_state(td_ens_sim(e, r), one[r], "after preparation"), "replica %d", r);
        CHECK_TRUE(td_ens_sims(e)[r] == td_ens_sim(e, r));
    }
    CHECK_TRUE(td_ens_sim(e, R) == NULL && td_ens_sim(e, -1) == NULL);
    char *lines = run_ensemble(e, &sc, 1000);
    free(lines);
    td_error err = {0};
    for (int r = 0; r < R; r++) {
        /* the single run's own schedule, in other chunks */
        td_schedule_cursor cur;
        CHECK_TRUE(td_schedule_begin(one[r], sc.stages, sc.n_stages, &cur, &err) == TD_OK);
        while (!td_schedule_done(sc.n_stages, &cur))
            if (td_schedule_advance(one[r], sc.stages, sc.n_stages, &cur, 7, NULL, NULL, &err) != TD_OK) {
                CHECK(false, "single run %d: %s", r, err.msg);
                break;
            }
        CHECK(same_state(td_ens_sim(e, r), one[r], "after the schedule"), "replica %d", r);
        td_sim_free(one[r]);
    }
    /* the replicas differ from each other (the seeds are used) */
    CHECK_TRUE(!same_state(td_ens_sim(e, 0), td_ens_sim(e, 1), "replicas 0 and 1 (expected)"));
    td_ens_free(e);
    td_scene_free(&sc);
}

/* T = 1, T = 2 and T = 4 give the same bytes (samples and states), in other chunkings too. */
static void test_threads(void)
{
    td_scene sc;
    parse(SCENE, &sc);
    enum { R = 5 };
    td_ens *a = create(&sc, R, 1), *b = create(&sc, R, 2), *c = create(&sc, R, 4);
    char *la = run_ensemble(a, &sc, 1000), *lb = run_ensemble(b, &sc, 1000),
         *lc = run_ensemble(c, &sc, 9);
    CHECK(strlen(la) > 1000, "samples too short: %zu bytes", strlen(la));
    CHECK(strcmp(la, lb) == 0, "T=1 and T=2 samples differ:\n%s\n%s", la, lb);
    CHECK(strcmp(la, lc) == 0, "T=1 and T=4 (chunks of 9) samples differ");
    for (int r = 0; r < R; r++) {
        CHECK(same_state(td_ens_sim(a, r), td_ens_sim(b, r), "T=1 vs T=2"), "replica %d", r);
        CHECK(same_state(td_ens_sim(a, r), td_ens_sim(c, r), "T=1 vs T=4"), "replica %d", r);
    }
    free(la);
    free(lb);
    free(lc);
    td_ens_free(a);
    td_ens_free(b);
    td_ens_free(c);
    td_scene_free(&sc);
}

/* The object as a reader of the printed sample sees it (numbers are raw digits before). */
static cJSON *reparse(cJSON *o)
{
    char *text = print_json(o);
    cJSON *back = cJSON_Parse(text);
    cJSON_free(text);
    return back;
}

static double num(const cJSON *o, const char *key)
{
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(o, key);
    CHECK(cJSON_IsNumber(it), "key %s missing or not a number", key);
    return cJSON_IsNumber(it) ? it->valuedouble : NAN;
}

static bool close_to(double a, double b)
{
    return fabs(a - b) <= 1e-13 * (fabs(a) + fabs(b)) + 1e-300;
}

/* Means and standard errors against a direct computation from each replica's own
   measurement; the sample object's keys for R = 1 and R = 4. */
static void test_measure(void)
{
    td_scene sc;
    parse(SCENE, &sc);
    td_error err = {0};
    enum { R = 4 };
    td_ens *e = create(&sc, R, 2);
    CHECK_TRUE(td_ens_step(e, 150, &err) == TD_OK);
    td_ens_obs obs = {0};
    CHECK_TRUE(td_ens_measure(e, &obs, &err) == TD_OK);
    CHECK_TRUE(obs.replicas == R);
    double x[TD_ENS_N_OBS][R];
    for (int r = 0; r < R; r++) {
        td_observables o;
        td_view v;
        CHECK_TRUE(td_sim_measure(td_ens_sim(e, r), &o, &err) == TD_OK);
        td_sim_view(td_ens_sim(e, r), &v);
        double vals[TD_ENS_N_OBS] = {o.sxx,    o.sxy,         o.syy,      o.sxx_aw,
                                     o.sxy_aw, o.syy_aw,      o.energy,   o.shape_index,
                                     o.area_sum, o.min_area, (double)v.t1_count};
        for (int q = 0; q < TD_ENS_N_OBS; q++) {
            x[q][r] = vals[q];
            CHECK(memcmp(&obs.values[r * TD_ENS_N_OBS + q], &vals[q], sizeof(double)) == 0,
                  "replica %d %s", r, td_ens_quantity_name(q));
        }
    }
    cJSON *s = reparse(td_ens_sample_json(e, &obs, NULL, true));
    for (int q = 0; q < TD_ENS_N_OBS; q++) {
        /* in long double, two passes */
        long double m = 0, ss = 0;
        for (int r = 0; r < R; r++)
            m += x[q][r];
        m /= R;
        for (int r = 0; r < R; r++)
            ss += (x[q][r] - m) * (x[q][r] - m);
        double se = (double)sqrtl(ss / (R - 1) / R);
        const char *name = td_ens_quantity_name(q);
        CHECK(close_to(obs.mean[q], (double)m), "%s mean %.17g vs %.17g", name, obs.mean[q], (double)m);
        CHECK(close_to(obs.se[q], se) || fabs(obs.se[q] - se) < 1e-15 * fabs(obs.mean[q]),
              "%s se %.17g vs %.17g", name, obs.se[q], se);
        char key[40];
        snprintf(key, sizeof key, "%s_se", name);
        CHECK(num(s, name) == obs.mean[q], "%s in the sample", name);
        CHECK(num(s, key) == obs.se[q], "%s in the sample", key);
        const cJSON *arr = cJSON_GetObjectItemCaseSensitive(
            cJSON_GetObjectItemCaseSensitive(s, "per_replica"), name);
        CHECK(cJSON_GetArraySize(arr) == R, "per_replica.%s", name);
        for (int r = 0; r < cJSON_GetArraySize(arr); r++)
            CHECK(cJSON_GetArrayItem(arr, r)->valuedouble == x[q][r], "per_replica.%s[%d]", name, r);
    }
    /* some spread across replicas, else the SE check proves little */
    CHECK(obs.se[TD_ENS_SXY] > 0 && obs.se[TD_ENS_ENERGY] > 0, "se sxy %g energy %g", obs.se[TD_ENS_SXY],
          obs.se[TD_ENS_ENERGY]);
    CHECK_TRUE(num(s, "replicas") == R);
    CHECK_TRUE(obs.mean_obs.sxy == obs.mean[TD_ENS_SXY]);
    cJSON_Delete(s);
    s = td_ens_sample_json(e, &obs, NULL, false);
    CHECK_TRUE(!cJSON_GetObjectItemCaseSensitive(s, "per_replica"));
    cJSON_Delete(s);
    /* a replica's line is its own single-run object plus "replica", byte for byte */
    cJSON *rep = td_ens_replica_sample_json(e, &obs, NULL, 2);
    cJSON *own = td_sample_json(td_ens_sim(e, 2), &obs.replica[2], NULL);
    char *a = print_json(rep), *b = print_json(own), *want = malloc(strlen(b) + 20);
    snprintf(want, strlen(b) + 20, "%.*s,\"replica\":2}", (int)strlen(b) - 1, b);
    CHECK(strcmp(a, want) == 0, "replica line %s vs single %s", a, b);
    cJSON_free(a);
    cJSON_free(b);
    free(want);
    td_ens_obs_free(&obs);
    td_ens_free(e);

    /* R = 1: exactly the single run's object plus "replicas": 1, no _se keys */
    e = create(&sc, 1, 2);
    td_sim *one = single(&sc, 0);
    CHECK_TRUE(td_ens_step(e, 150, &err) == TD_OK && td_sim_step(one, 150, &err) == TD_OK);
    CHECK_TRUE(td_ens_measure(e, &obs, &err) == TD_OK);
    td_observables o1;
    CHECK_TRUE(td_sim_measure(one, &o1, &err) == TD_OK);
    a = print_json(td_ens_sample_json(e, &obs, NULL, false));
    b = print_json(td_sample_json(one, &o1, NULL));
    want = malloc(strlen(b) + 20);
    snprintf(want, strlen(b) + 20, "%.*s,\"replicas\":1}", (int)strlen(b) - 1, b);
    CHECK(strcmp(a, want) == 0, "R=1 line %s vs single %s", a, b);
    CHECK_TRUE(!strstr(a, "_se"));
    cJSON_free(a);
    cJSON_free(b);
    free(want);
    td_sim_free(one);
    td_ens_obs_free(&obs);
    td_ens_free(e);
    td_scene_free(&sc);

    /* td_ens_mean_se itself on numbers with a known answer */
    double v[4] = {1, 2, 3, 4}, m, se;
    td_ens_mean_se(v, 4, 1, &m, &se);
    CHECK(m == 2.5 && fabs(se - sqrt(5.0 / 3.0) / 2.0) < 1e-15, "mean %g se %g", m, se);
    td_ens_mean_se(v, 1, 1, &m, &se);
    CHECK_TRUE(m == 1 && se == 0);
}

/* Steps each single run can take before failing (its failing step - 1), up to `max`. */
static int64_t good_steps(const td_scene *sc, int r, int64_t max)
{
    td_sim *sim = single(sc, r);
    td_error err = {0};
    td_sim_step(sim, max, &err);
    int64_t n = step_of(sim);
    td_sim_free(sim);
    return n;
}

/* One replica blows up: every replica ends at its last good step, each equal to its single
   run stepped that far; the message names the replica. */
static void test_instability(int max_substeps)
{
    td_scene sc;
    parse(UNSTABLE, &sc);
    sc.params.max_substeps = max_substeps;
    if (max_substeps > 1) {
        sc.params.dt = 0.25;
        sc.lattice.seed = 1;
    }
    enum { R = 4, MAX = 3000 };
    int64_t good[R], least = MAX;
    int worst = -1;
    for (int r = 0; r < R; r++) {
        good[r] = good_steps(&sc, r, MAX);
        if (good[r] < least) {
            least = good[r];
            worst = r;
        }
    }
    /* the scene must make the case: one replica fails midway, others later or never */
    int later = 0;
    for (int r = 0; r < R; r++)
        later += good[r] > least;
    CHECK(worst >= 0 && least > 10 && later >= 2,
          "scene no longer fails at seed-dependent steps (good steps %lld %lld %lld %lld)",
          (long long)good[0], (long long)good[1], (long long)good[2], (long long)good[3]);
    fprintf(stderr, "substeps %d: good steps %lld %lld %lld %lld\n", max_substeps,
            (long long)good[0], (long long)good[1], (long long)good[2], (long long)good[3]);

    for (int T = 1; T <= 2; T++) {
        td_ens *e = create(&sc, R, T);
        td_error err = {0};
        CHECK_TRUE(td_ens_step(e, 5, &err) == TD_OK); /* s0 > 0 */
        td_status st = td_ens_step(e, MAX, &err);
        CHECK(st == TD_ERR_UNSTABLE, "status %d: %s", st, err.msg);
        char want[64];
        snprintf(want, sizeof want, "replica %d: step %lld", worst, (long long)least + 1);
        CHECK(strncmp(err.msg, want, strlen(want)) == 0, "message '%s' should start '%s'", err.msg,
              want);
        for (int r = 0; r < R; r++) {
            CHECK(step_of(td_ens_sim(e, r)) == least, "T=%d replica %d at step %lld, not %lld", T,
                  r, (long long)step_of(td_ens_sim(e, r)), (long long)least);
            td_sim *one = single(&sc, r);
            CHECK_TRUE(td_sim_step(one, least, &err) == TD_OK);
            CHECK(same_state(td_ens_sim(e, r), one, "after the instability"), "T=%d replica %d", T, r);
            td_sim_free(one);
        }
        /* the ensemble goes on from there once the cause is removed */
        td_params p;
        td_ens_get_params(e, &p);
        p.dt = 0.01;
        CHECK_TRUE(td_ens_set_params(e, &p, &err) == TD_OK);
        CHECK(td_ens_step(e, 50, &err) == TD_OK, "%s", err.msg);
        for (int r = 0; r < R; r++)
            CHECK_TRUE(step_of(td_ens_sim(e, r)) == least + 50);
        td_ens_free(e);
    }

    /* Two replicas failing at the same step: the lower is named, whatever the timing
       (the same tissue twice, after one that survives longer). */
    int other = worst == 0 ? 1 : 0;
    for (int trial = 0; trial < 8; trial++) {
        td_sim *sims[3] = {single(&sc, other), single(&sc, worst), single(&sc, worst)};
        td_error err = {0};
        td_ens *e = td_ens_from_sims(sims, 3, 2, &err);
        CHECK(e != NULL, "%s", err.msg);
        if (!e)
            break;
        CHECK_TRUE(td_ens_step(e, MAX, &err) == TD_ERR_UNSTABLE);
        char want[64];
        snprintf(want, sizeof want, "replica 1: step %lld", (long long)least + 1);
        CHECK(strncmp(err.msg, want, strlen(want)) == 0, "trial %d: '%s' should start '%s'", trial,
              err.msg, want);
        for (int r = 0; r < 3; r++)
            CHECK_TRUE(step_of(td_ens_sim(e, r)) == least);
        td_ens_free(e);
    }

    /* R = 1: the engine's own behaviour and message, no prefix */
    td_ens *e = create(&sc, 1, 2);
    td_error err = {0};
    CHECK_TRUE(td_ens_step(e, MAX, &err) == TD_ERR_UNSTABLE);
    CHECK(strncmp(err.msg, "step ", 5) == 0, "R=1 message: %s", err.msg);
    CHECK_TRUE(step_of(td_ens_sim(e, 0)) == good[0]);
    td_ens_free(e);
    td_scene_free(&sc);
}

/* A stage's set lands on every replica at the same step; the schedule's failure on
   the common step is reported as the schedule's. */
static void test_schedule(void)
{
    td_scene sc;
    parse(SCENE, &sc);
    td_ens *e = create(&sc, 3, 2);
    td_error err = {0};
    td_schedule_cursor cur;
    CHECK_TRUE(td_ens_schedule_begin(e, sc.stages, sc.n_stages, &cur, &err) == TD_OK);
    CHECK_TRUE(td_ens_schedule_steps_left(e, sc.stages, sc.n_stages, &cur) == 130);
    int64_t done = 0;
    bool changed = false;
    CHECK_TRUE(td_ens_schedule_advance(e, sc.stages, sc.n_stages, &cur, 100, &done, &changed, &err) == TD_OK);
    CHECK_TRUE(done == 100 && !changed && cur.stage == 0);
    CHECK_TRUE(td_ens_schedule_advance(e, sc.stages, sc.n_stages, &cur, 100, &done, &changed, &err) == TD_OK);
    CHECK(done == 30 && changed && cur.stage == 1, "done %lld changed %d stage %d", (long long)done,
          changed, cur.stage);
    CHECK_TRUE(cur.stage_start_step == 130);
    for (int r = 0; r < 3; r++) {
        td_params p;
        td_sim_get_params(td_ens_sim(e, r), &p);
        CHECK(p.v == 0.8 && step_of(td_ens_sim(e, r)) == 130, "replica %d: v %g at step %lld", r, p.v,
              (long long)step_of(td_ens_sim(e, r)));
    }
    /* strain 0.05 at 1e-3 * 0.01 per step: 5000 steps, counted on the shared clock */
    CHECK_TRUE(td_ens_schedule_steps_left(e, sc.stages, sc.n_stages, &cur) == 5000);
    td_ens_free(e);
    td_scene_free(&sc);
}

/* Parameters change on every replica or on none. */
static void test_params(void)
{
    td_scene sc;
    parse(SCENE, &sc);
    td_ens *e = create(&sc, 3, 2);
    td_error err = {0};
    td_params p, q;
    td_ens_get_params(e, &p);
    q = p;
    q.l_T1 = 0.2; /* above t1_new_length: invalid as a whole */
    CHECK_TRUE(td_ens_set_params(e, &q, &err) == TD_ERR_INVALID);
    for (int r = 0; r < 3; r++) {
        td_params x;
        td_sim_get_params(td_ens_sim(e, r), &x);
        CHECK(x.l_T1 == p.l_T1, "replica %d changed by a refused set", r);
    }
    q = p;
    q.p0 = 3.7;
    CHECK_TRUE(td_ens_set_params(e, &q, &err) == TD_OK);
    for (int r = 0; r < 3; r++) {
        td_params x;
        td_sim_get_params(td_ens_sim(e, r), &x);
        CHECK_TRUE(x.p0 == 3.7);
    }
    td_ens_free(e);
    td_scene_free(&sc);
}

/* Cancelled before it starts and bad sizes: an error, nothing leaked. */
static void test_create_errors(void)
{
    td_scene sc;
    parse(SCENE, &sc);
    td_error err = {0};
    atomic_int cancel;
    atomic_init(&cancel, 1);
    for (int R = 1; R <= 4; R += 3) {
        td_ens *e = td_ens_create(&sc, R, 2, &cancel, &err);
        CHECK(!e && err.code == TD_ERR_CANCELLED && strcmp(err.msg, "cancelled") == 0,
              "R=%d: %d %s", R, err.code, err.msg);
        td_ens_free(e);
    }
    atomic_store(&cancel, 0);
    td_ens *e = td_ens_create(&sc, 2, 2, &cancel, &err);
    CHECK(e != NULL, "an unset flag cancels nothing: %s", err.msg);
    td_ens_free(e);
    CHECK_TRUE(!td_ens_create(&sc, 0, 2, NULL, &err) && err.code == TD_ERR_INVALID &&
               strstr(err.msg, "ensemble.replicas"));
    CHECK_TRUE(!td_ens_create(&sc, -3, 2, NULL, &err) && err.code == TD_ERR_INVALID);
    CHECK_TRUE(!td_ens_create(&sc, 2, 0, NULL, &err) && err.code == TD_ERR_INVALID &&
               strstr(err.msg, "threads"));
    CHECK_TRUE(!td_ens_create(&sc, 2, TD_POOL_MAX_THREADS + 1, NULL, &err) &&
               err.code == TD_ERR_INVALID);
    /* a preparation that blows up names its replica */
    td_scene bad = sc;
    bad.prepare.v = 1e3;
    bad.prepare.time = 1.0;
    e = td_ens_create(&bad, 3, 2, NULL, &err);
    CHECK(!e && err.code == TD_ERR_UNSTABLE && strncmp(err.msg, "replica ", 8) == 0, "%d %s",
          err.code, err.msg);
    td_ens_free(e);
    td_scene_free(&sc);
}

typedef struct {
    const td_scene *sc;
    const atomic_int *cancel;
    td_ens *e;
    td_error err;
} create_job;

static void *create_thread(void *arg)
{
    create_job *j = arg;
    j->e = td_ens_create(j->sc, 4, 2, j->cancel, &j->err);
    return NULL;
}

/* The flag set from another thread while replicas prepare far too long to finish: create
   returns cancelled (a flag not passed on would hang the test until meson's timeout). */
static void test_cancel_from_thread(void)
{
    td_scene sc;
    parse(SCENE, &sc);
    sc.prepare.time = 1e7;
    atomic_int cancel;
    atomic_init(&cancel, 0);
    create_job j = {.sc = &sc, .cancel = &cancel};
    pthread_t t;
    CHECK_TRUE(pthread_create(&t, NULL, create_thread, &j) == 0);
    atomic_store(&cancel, 1);
    pthread_join(t, NULL);
    CHECK(!j.e && j.err.code == TD_ERR_CANCELLED && strcmp(j.err.msg, "cancelled") == 0, "%d %s",
          j.err.code, j.err.msg);
    td_ens_free(j.e);
    td_scene_free(&sc);
}

/* Sims taken over: same step required; R = 1 gets the pool, R > 1 none. */
static void test_from_sims(void)
{
    td_scene sc;
    parse(SCENE, &sc);
    td_error err = {0};
    td_sim *s[3] = {single(&sc, 0), single(&sc, 1), single(&sc, 2)};
    CHECK_TRUE(td_sim_step(s[1], 3, &err) == TD_OK);
    CHECK_TRUE(!td_ens_from_sims(s, 3, 2, &err) && err.code == TD_ERR_STATE &&
               strstr(err.msg, "replica 1"));
    CHECK_TRUE(td_sim_step(s[0], 3, &err) == TD_OK && td_sim_step(s[2], 3, &err) == TD_OK);
    td_ens *e = td_ens_from_sims(s, 3, 2, &err);
    CHECK(e != NULL, "%s", err.msg);
    if (e) {
        for (int r = 0; r < 3; r++)
            CHECK_TRUE(td_ens_sim(e, r) == s[r] && td_sim_threads(s[r]) == 1);
        CHECK_TRUE(td_ens_step(e, 10, &err) == TD_OK && step_of(s[2]) == 13);
        td_ens_free(e);
    }
    td_sim *lone = single(&sc, 0);
    e = td_ens_from_sims(&lone, 1, 2, &err);
    CHECK_TRUE(e && td_sim_threads(lone) == 2);
    td_ens_free(e);
    td_scene_free(&sc);
}

int main(int argc, char **argv)
{
    const char *c = argc > 1 ? argv[1] : "";
    if (strcmp(c, "seed") == 0)
        test_seed();
    else if (strcmp(c, "replica_is_single_run") == 0)
        test_replica_is_single_run();
    else if (strcmp(c, "threads") == 0)
        test_threads();
    else if (strcmp(c, "measure") == 0)
        test_measure();
    else if (strcmp(c, "instability") == 0)
        test_instability(1);
    else if (strcmp(c, "instability_substeps") == 0)
        test_instability(4);
    else if (strcmp(c, "schedule") == 0)
        test_schedule();
    else if (strcmp(c, "params") == 0)
        test_params();
    else if (strcmp(c, "create_errors") == 0)
        test_create_errors();
    else if (strcmp(c, "cancel_from_thread") == 0)
        test_cancel_from_thread();
    else if (strcmp(c, "from_sims") == 0)
        test_from_sims();
    else {
        fprintf(stderr, "unknown case '%s'\n", c);
        return 2;
    }
    return check_summary("ensemble");
}
