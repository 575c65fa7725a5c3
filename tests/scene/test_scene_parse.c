/*
 * Scene parser: "{}" is the paper's Table I, every key is read, the
 * canonical JSON round-trips, each kind of mistake is an error naming the
 * key's path, and the parameter table covers td_params with ranges that
 * agree with the engine's td_params_validate.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tissued/scene.h"

#include "check.h"

static void test_defaults(void)
{
    td_scene s;
    td_error err = {0};
    CHECK_TRUE(td_scene_parse("{}", &s, &err) == TD_OK);
    /* Literal Table I values (p0 = 3.9, v = 0.12, shear rate 7.36e-5): not the engine's
       defaults, so a drift in either is caught. */
    CHECK_TRUE(s.lattice.cols == 10 && s.lattice.rows == 10);
    CHECK_TRUE(s.lattice.bidispersity == 1.4);
    CHECK_TRUE(s.lattice.seed == 1);
    CHECK_TRUE(s.params.p0 == 3.9 && s.params.kA == 0.5 && s.params.kP == 1.0);
    CHECK_TRUE(s.params.v == 0.12 && s.params.Dr == 0.5);
    CHECK_TRUE(s.params.l_T1 == 0.07 && s.params.t1_new_length == 0.105);
    CHECK_TRUE(s.params.shear_rate == 7.36e-5 && s.params.dt == 0.01 && s.params.zeta == 1.0);
    CHECK_TRUE(s.params.motility_weight_sum == 2.0 / 7.0); /* reproduces the paper */
    CHECK_TRUE(s.params.integrator == TD_INTEGRATOR_EULER);
    CHECK_TRUE(s.prepare.v == 4.0 && s.prepare.Dr == 0.25);
    CHECK_TRUE(s.prepare.time == 14.5 && s.prepare.relax_time == 5.5);
    CHECK_TRUE(s.prepare.motility_weight_sum == 1.0 / 6.0); /* the validated preparation */
    CHECK_TRUE(s.n_stages == 1 && s.stages[0].kind == TD_FOR_STRAIN && s.stages[0].amount == 1.0);
    CHECK_TRUE(s.stages[0].set_mask == 0);
    CHECK_TRUE(s.observe.every == 100 && s.observe.snapshot_every == 0 && s.observe.stage_ends);
    CHECK_TRUE(s.observe.steady_min_strain == 1.0 && s.observe.steady_min_time == 100.0 &&
               s.observe.steady_min_blocks == 10);
    CHECK_TRUE(s.json && strstr(s.json, "\"p0\":3.9"));
    CHECK_TRUE(strstr(s.json, "\"steady\":{\"min_strain\":1,\"min_time\":100,\"min_blocks\":10}"));
    /* the canonical form keeps every number exact: a 53-bit seed, a dt 15 digits cannot hold */
    td_scene ex;
    CHECK_TRUE(td_scene_parse("{\"tissue\": {\"seed\": 5103132997656651}, \"dynamics\": "
                              "{\"dt\": 0.010000000000000002}}", &ex, &err) == TD_OK);
    CHECK(strstr(ex.json, "\"seed\":5103132997656651,") && strstr(ex.json, "\"dt\":0.010000000000000002,"),
          "canonical: %s", ex.json);
    td_scene ex2;
    CHECK_TRUE(td_scene_parse(ex.json, &ex2, &err) == TD_OK);
    CHECK_TRUE(ex2.lattice.seed == 5103132997656651ull && ex2.params.dt == 0.1 * 0.1 &&
               strcmp(ex.json, ex2.json) == 0);
    td_scene_free(&ex);
    td_scene_free(&ex2);
    td_scene sd;
    CHECK_TRUE(td_scene_parse("{\"observe\": {\"steady\": {\"min_strain\": 2.5, \"min_blocks\": 4}}}", &sd,
                              &err) == TD_OK);
    CHECK_TRUE(sd.observe.steady_min_strain == 2.5 && sd.observe.steady_min_time == 100.0 &&
               sd.observe.steady_min_blocks == 4);
    td_scene_free(&sd);
    /* one replica, no per-replica output: written out in the canonical form */
    CHECK_TRUE(s.replicas == 1 && !s.observe.per_replica);
    CHECK_TRUE(strstr(s.json, "\"ensemble\":{\"replicas\":1}") &&
               strstr(s.json, "\"per_replica\":false"));
    td_scene en;
    CHECK_TRUE(td_scene_parse("{\"ensemble\": {\"replicas\": 64}, \"observe\": {\"per_replica\": true}}",
                              &en, &err) == TD_OK);
    CHECK_TRUE(en.replicas == 64 && en.observe.per_replica && en.observe.every == 100);
    CHECK_TRUE(strstr(en.json, "\"ensemble\":{\"replicas\":64}") &&
               strstr(en.json, "\"per_replica\":true"));
    /* the canonical form reads back to itself */
    td_scene again;
    CHECK_TRUE(td_scene_parse(en.json, &again, &err) == TD_OK && strcmp(again.json, en.json) == 0);
    td_scene_free(&again);
    td_scene_free(&en);
    /* the memory estimate: about 1.2 kB a cell */
    CHECK_TRUE(td_scene_replica_bytes(10000) > 1.0e7 && td_scene_replica_bytes(10000) < 1.5e7);
    CHECK_TRUE(td_scene_check_replicas(64, 100, &err) == TD_OK);
    /* no "threads": the machine's cores, and the canonical JSON leaves it out */
    CHECK_TRUE(s.threads == 0 && td_scene_threads(&s) >= 1 && !strstr(s.json, "threads"));
    td_scene t;
    CHECK_TRUE(td_scene_parse("{\"threads\": 3}", &t, &err) == TD_OK);
    CHECK_TRUE(t.threads == 3 && td_scene_threads(&t) == 3 && strstr(t.json, "\"threads\":3"));
    td_sim *sim = td_scene_build(&t, NULL, &err);
    CHECK(sim && td_sim_threads(sim) == 3, "%s", err.msg);
    td_sim_free(sim);
    td_scene_free(&t);
    int n = 0;
    CHECK_TRUE(td_threads_parse("7", "--threads", &n, &err) == TD_OK && n == 7);
    CHECK_TRUE(td_threads_parse("0", "--threads", &n, &err) == TD_ERR_INVALID && n == 7 &&
               strstr(err.msg, "--threads: must be an integer in [1, 256] (got 0)"));
    CHECK_TRUE(td_threads_parse("2x", "--threads", &n, &err) == TD_ERR_INVALID);
    CHECK_TRUE(td_threads_parse("", "--threads", &n, &err) == TD_ERR_INVALID);

    /* The default scene and "{}" are the same. */
    td_scene d;
    CHECK_TRUE(td_scene_default(&d, &err) == TD_OK);
    CHECK_TRUE(strcmp(d.json, s.json) == 0);
    td_scene_free(&d);
    td_scene_free(&s);
}

static const char *full_scene =
    "{\"name\": \"step\", \"description\": \"a step-shear test\","
    " \"tissue\": {\"cells\": 36, \"p0\": 3.7, \"kA\": 0.6, \"kP\": 1.1, \"bidispersity\": 1.0,"
    "  \"seed\": 42, \"prepare\": {\"v\": 3.0, \"Dr\": 0.2, \"time\": 1.5, \"relax_time\": 0}},"
    " \"dynamics\": {\"dt\": 0.005, \"v\": 0.3, \"Dr\": 0.4, \"l_T1\": 0.05, \"t1_new_length\": 0.08,"
    "  \"shear_rate\": 0, \"zeta\": 2, \"motility_weight_sum\": 1, \"max_move_fraction\": 0.3,"
    "  \"max_substeps\": 4, \"integrator\": \"heun\"},"
    " \"protocol\": [{\"for\": {\"steps\": 250}},"
    "  {\"set\": {\"shear_rate\": 1e-3, \"p0\": 3.8}, \"for\": {\"strain\": 0.5}},"
    "  {\"set\": {\"shear_rate\": 0, \"integrator\": \"euler\"}, \"for\": {\"time\": 2.5}}],"
    " \"observe\": {\"every\": 10, \"snapshot_every\": 1000, \"stage_ends\": false}}";

static void test_full(void)
{
    td_scene s, again;
    td_error err = {0};
    CHECK_TRUE(td_scene_parse(full_scene, &s, &err) == TD_OK);
    if (err.msg[0])
        fprintf(stderr, "%s\n", err.msg);
    CHECK_TRUE(strcmp(s.name, "step") == 0);
    CHECK_TRUE(s.lattice.cols == 6 && s.lattice.rows == 6 && s.lattice.seed == 42);
    CHECK_TRUE(s.lattice.bidispersity == 1.0);
    CHECK_TRUE(s.params.p0 == 3.7 && s.params.kA == 0.6 && s.params.kP == 1.1);
    CHECK_TRUE(s.prepare.v == 3.0 && s.prepare.Dr == 0.2 && s.prepare.time == 1.5);
    CHECK_TRUE(s.prepare.relax_time == 0);
    CHECK_TRUE(s.params.dt == 0.005 && s.params.v == 0.3 && s.params.Dr == 0.4);
    CHECK_TRUE(s.params.l_T1 == 0.05 && s.params.t1_new_length == 0.08);
    CHECK_TRUE(s.params.shear_rate == 0 && s.params.zeta == 2 && s.params.motility_weight_sum == 1);
    CHECK_TRUE(s.params.max_move_fraction == 0.3 && s.params.max_substeps == 4);
    CHECK_TRUE(s.params.integrator == TD_INTEGRATOR_HEUN);
    CHECK_TRUE(s.n_stages == 3);
    CHECK_TRUE(s.stages[0].kind == TD_FOR_STEPS && s.stages[0].amount == 250 &&
          s.stages[0].set_mask == 0);
    CHECK_TRUE(s.stages[1].kind == TD_FOR_STRAIN && s.stages[1].amount == 0.5);
    CHECK_TRUE(s.stages[1].set_values.shear_rate == 1e-3 && s.stages[1].set_values.p0 == 3.8);
    CHECK_TRUE(s.stages[1].set_mask == ((1u << (td_param_find("shear_rate") - td_param_table(NULL))) |
                                   (1u << (td_param_find("p0") - td_param_table(NULL)))));
    CHECK_TRUE(s.stages[2].kind == TD_FOR_TIME && s.stages[2].amount == 2.5);
    CHECK_TRUE(s.stages[2].set_values.integrator == TD_INTEGRATOR_EULER);
    CHECK_TRUE(s.observe.every == 10 && s.observe.snapshot_every == 1000 && !s.observe.stage_ends);

    /* Canonical JSON parses back to the same canonical JSON. */
    CHECK_TRUE(td_scene_parse(s.json, &again, &err) == TD_OK);
    CHECK_TRUE(again.json && strcmp(again.json, s.json) == 0);
    td_scene_free(&again);
    td_scene_free(&s);

    /* Non-square lattice form, and its canonical form. */
    CHECK_TRUE(td_scene_parse("{\"tissue\": {\"lattice\": {\"cols\": 5, \"rows\": 4}}}", &s, &err) ==
          TD_OK);
    CHECK_TRUE(s.lattice.cols == 5 && s.lattice.rows == 4);
    CHECK_TRUE(strstr(s.json, "\"lattice\":{\"cols\":5,\"rows\":4}") != NULL);
    td_scene_free(&s);
}

/* Each kind of mistake: the scene, then the exact start of the message. */
static const struct {
    const char *scene, *msg;
} bad[] = {
    {"[]", "scene: must be a JSON object"},
    {"{\"tissue\": ", "scene: invalid JSON at line 1"},
    {"{} x", "scene: invalid JSON"},
    {"{\"foo\": 1}", "foo: unknown key"},
    {"{\"tissue\": {\"cels\": 16}}", "tissue.cels: unknown key (did you mean cells?)"},
    {"{\"dynamics\": {\"DR\": 0.1}}", "dynamics.DR: unknown key (did you mean Dr?)"},
    {"{\"dynamics\": {\"speed\": 0.1}}", "dynamics.speed: unknown key (known: v, Dr,"},
    {"{\"protocl\": []}", "protocl: unknown key (did you mean protocol?)"},
    {"{\"protocol\": [{\"set\": {\"shear_rat\": 1}, \"for\": {\"steps\": 1}}]}",
     "protocol[0].set.shear_rat: unknown parameter (did you mean shear_rate?)"},
    {"{\"dynamics\": {\"p0\": 3.8}}", "dynamics.p0: unknown key (it belongs in tissue)"},
    {"{\"tissue\": {\"dt\": 0.1}}", "tissue.dt: unknown key (it belongs in dynamics)"},
    {"{\"dynamics\": {\"dt\": 0.1, \"dt\": 0.2}}", "dynamics.dt: key given twice"},
    {"{\"tissue\": 3}", "tissue: must be an object"},
    {"{\"dynamics\": {\"dt\": \"fast\"}}", "dynamics.dt: must be a number (got string"},
    {"{\"dynamics\": {\"dt\": -1}}", "dynamics.dt: must be > 0 (got -1)"},
    {"{\"dynamics\": {\"dt\": 0}}", "dynamics.dt: must be > 0 (got 0)"},
    {"{\"dynamics\": {\"v\": 1e999}}", "dynamics.v: must be finite"},
    {"{\"dynamics\": {\"shear_rate\": -1e999}}", "dynamics.shear_rate: must be finite"},
    {"{\"dynamics\": {\"Dr\": -0.1}}", "dynamics.Dr: must be >= 0 (got -0.10000000000000001)"},
    {"{\"dynamics\": {\"max_substeps\": 2.5}}", "dynamics.max_substeps: must be an integer"},
    {"{\"dynamics\": {\"max_substeps\": 0}}", "dynamics.max_substeps: must be in [1, 1000]"},
    {"{\"dynamics\": {\"integrator\": \"rk4\"}}", "dynamics.integrator: must be \"euler\" or"},
    {"{\"dynamics\": {\"l_T1\": 0.2}}", "dynamics: t1_new_length: must exceed l_T1"},
    {"{\"tissue\": {\"p0\": 0}}", "tissue.p0: must be > 0 (got 0)"},
    {"{\"tissue\": {\"kA\": null}}", "tissue.kA: must be a number (got null)"},
    {"{\"tissue\": {\"cells\": 50}}", "tissue.cells: must be k*k with k even"},
    {"{\"tissue\": {\"cells\": 81}}", "tissue.cells: must be k*k with k even"},
    {"{\"tissue\": {\"cells\": 16.5}}", "tissue.cells: must be an integer"},
    {"{\"tissue\": {\"cells\": 0}}", "tissue.cells: must be in [4, 4000000]"},
    {"{\"threads\": 0}", "threads: must be an integer in [1, 256] (got 0)"},
    {"{\"threads\": -4}", "threads: must be an integer in [1, 256] (got -4)"},
    {"{\"threads\": 257}", "threads: must be an integer in [1, 256] (got 257)"},
    {"{\"threads\": 1e300}", "threads: must be an integer in [1, 256] (got 1e+300)"},
    {"{\"threads\": 2.5}", "threads: must be an integer in [1, 256] (got 2.5)"},
    {"{\"threads\": \"all\"}", "threads: must be an integer in [1, 256] (got a string)"},
    {"{\"tissue\": {\"cells\": 16000000}}", "tissue.cells: must be in [4, 4000000]"},
    {"{\"tissue\": {\"cells\": 16, \"lattice\": {\"cols\": 4, \"rows\": 4}}}",
     "tissue: give either cells or lattice, not both"},
    {"{\"tissue\": {\"lattice\": {\"cols\": 4, \"rows\": 5}}}", "tissue.lattice.rows: must be even"},
    {"{\"tissue\": {\"lattice\": {\"cols\": 4000, \"rows\": 4000}}}",
     "tissue.lattice: too many cells"},
    {"{\"tissue\": {\"lattice\": {\"cols\": 4, \"depth\": 2}}}", "tissue.lattice.depth: unknown key"},
    {"{\"tissue\": {\"bidispersity\": 0.5}}", "tissue.bidispersity: must be >= 1"},
    {"{\"tissue\": {\"seed\": -1}}", "tissue.seed: must be in [0, "},
    {"{\"tissue\": {\"seed\": \"1\"}}", "tissue.seed: must be a number"},
    {"{\"tissue\": {\"prepare\": {\"time\": -2}}}", "tissue.prepare.time: must be >= 0 (got -2)"},
    {"{\"tissue\": {\"prepare\": {\"temp\": 2}}}", "tissue.prepare.temp: unknown key"},
    {"{\"protocol\": {}}", "protocol: must be an array of stages"},
    {"{\"protocol\": []}", "protocol: needs at least one stage"},
    {"{\"protocol\": [3]}", "protocol[0]: must be an object"},
    {"{\"protocol\": [{\"for\": {\"steps\": 10}}, {\"set\": {}}]}",
     "protocol[1].for: missing (needs exactly one of time, strain, steps)"},
    {"{\"protocol\": [{\"for\": {\"steps\": 10}}, {\"for\": {}}]}",
     "protocol[1].for: needs exactly one of time, strain, steps"},
    {"{\"protocol\": [{\"for\": {\"steps\": 10, \"time\": 1}}]}",
     "protocol[0].for: needs exactly one of time, strain, steps"},
    {"{\"protocol\": [{\"for\": {\"hours\": 1}}]}", "protocol[0].for.hours: unknown key"},
    {"{\"protocol\": [{\"for\": {\"steps\": 0}}]}", "protocol[0].for.steps: must be in [1, "},
    {"{\"protocol\": [{\"for\": {\"steps\": 2.5}}]}", "protocol[0].for.steps: must be an integer"},
    {"{\"protocol\": [{\"for\": {\"time\": -1}}]}", "protocol[0].for.time: must be > 0 (got -1)"},
    {"{\"protocol\": [{\"for\": {\"strain\": 0}}]}", "protocol[0].for.strain: must be > 0 (got 0)"},
    {"{\"protocol\": [{\"for\": {\"time\": 1e999}}]}", "protocol[0].for.time: must be finite"},
    {"{\"protocol\": [{\"set\": {\"shear_rate\": 0}, \"for\": {\"strain\": 1}}]}",
     "protocol[0].for.strain: the shear rate in this stage is 0"},
    {"{\"dynamics\": {\"shear_rate\": 0}}", "protocol[0].for.strain: the shear rate in this stage is 0"},
    {"{\"protocol\": [{\"set\": {\"speed\": 1}, \"for\": {\"steps\": 1}}]}",
     "protocol[0].set.speed: unknown parameter"},
    {"{\"protocol\": [{\"set\": {\"dt\": -0.1}, \"for\": {\"steps\": 1}}]}",
     "protocol[0].set.dt: must be > 0 (got -0.10000000000000001)"},
    {"{\"protocol\": [{\"for\": {\"steps\": 1}}, {\"set\": {\"l_T1\": 0.5}, \"for\": {\"steps\": 1}}]}",
     "protocol[1]: parameters in force are invalid: t1_new_length"},
    {"{\"protocol\": [{\"for\": {\"steps\": 1}, \"repeat\": 2}]}", "protocol[0].repeat: unknown key"},
    {"{\"observe\": {\"every\": -1}}", "observe.every: must be in [0, "},
    {"{\"observe\": {\"every\": 1.5}}", "observe.every: must be an integer"},
    {"{\"observe\": {\"stage_ends\": 1}}", "observe.stage_ends: must be true or false"},
    {"{\"observe\": {\"stress\": true}}", "observe.stress: unknown key"},
    {"{\"observe\": {\"steady\": {\"min_blocks\": 3}}}",
     "observe.steady.min_blocks: must be in [4, 1000] (got 3)"},
    {"{\"observe\": {\"steady\": {\"min_blocks\": 10.5}}}",
     "observe.steady.min_blocks: must be an integer"},
    {"{\"observe\": {\"steady\": {\"min_strain\": -0.5}}}", "observe.steady.min_strain: must be >= 0"},
    {"{\"observe\": {\"steady\": {\"min_time\": 1e10}}}", "observe.steady.min_time: must be <= 1000000000 (got 10000000000)"},
    {"{\"observe\": {\"steady\": {\"min_time\": null}}}", "observe.steady.min_time: must be a number"},
    {"{\"observe\": {\"steady\": {\"strain\": 1}}}", "observe.steady.strain: unknown key"},
    {"{\"observe\": {\"steady\": true}}", "observe.steady: must be an object"},
    {"{\"name\": 3}", "name: must be a string"},
    {"{\"ensemble\": {\"replicas\": 0}}", "ensemble.replicas: must be in [1, 1000000] (got 0)"},
    {"{\"ensemble\": {\"replicas\": -4}}", "ensemble.replicas: must be in [1, 1000000] (got -4)"},
    {"{\"ensemble\": {\"replicas\": 2.5}}", "ensemble.replicas: must be an integer (got 2.5)"},
    {"{\"ensemble\": {\"replicas\": \"8\"}}", "ensemble.replicas: must be a number"},
    {"{\"ensemble\": {\"replicas\": 1e7}}", "ensemble.replicas: must be in [1, 1000000]"},
    {"{\"ensemble\": {\"replicas\": 1e999}}", "ensemble.replicas: must be finite"},
    {"{\"ensemble\": 8}", "ensemble: must be an object"},
    {"{\"ensemble\": {\"replica\": 8}}", "ensemble.replica: unknown key"},
    /* 10^6 cells need ~1.2 GB a replica: 100000 of them are refused with the figure */
    {"{\"tissue\": {\"cells\": 1000000}, \"ensemble\": {\"replicas\": 100000}}",
     "ensemble.replicas: 100000 replicas of 1000000 cells need about 109 TiB; this machine has "},
    {"{\"observe\": {\"per_replica\": 1}}", "observe.per_replica: must be true or false"},
    {"{\"threads\": 0}", "threads: must be an integer in [1, 256] (got 0)"},
    {"{\"threads\": 100000}", "threads: must be an integer in [1, 256] (got 100000)"},
    {"{\"threads\": 1.5}", "threads: must be an integer in [1, 256] (got 1.5)"},
};

static void test_errors(void)
{
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        td_scene s;
        td_error err = {0};
        td_status st = td_scene_parse(bad[i].scene, &s, &err);
        bool ok = st == TD_ERR_INVALID && err.code == TD_ERR_INVALID &&
                  strncmp(err.msg, bad[i].msg, strlen(bad[i].msg)) == 0;
        if (!ok) {
            fprintf(stderr, "scene %s\n  expected: %s...\n  got (%d): %s\n", bad[i].scene,
                    bad[i].msg, (int)st, err.msg);
            check_failures++;
        }
        if (st == TD_OK)
            td_scene_free(&s);
        /* A failed parse leaves nothing to free: *out zeroed. */
        CHECK_TRUE(st == TD_OK || (s.stages == NULL && s.json == NULL && s.name == NULL));
    }
}

static void test_load_file(void)
{
    td_scene s;
    td_error err = {0};
    CHECK_TRUE(td_scene_load_file("/nonexistent/scene.json", &s, &err) == TD_ERR_INVALID);
    CHECK_TRUE(strncmp(err.msg, "/nonexistent/scene.json: cannot open", 36) == 0);
    CHECK_TRUE(td_scene_load_file("/tmp", &s, &err) == TD_ERR_INVALID);
    CHECK_TRUE(strcmp(err.msg, "/tmp: is a directory, not a scene file") == 0);
    char path[] = "/tmp/tissued_scene_test_XXXXXX";
    FILE *f = NULL;
    int fd = mkstemp(path);
    if (fd >= 0)
        f = fdopen(fd, "w");
    CHECK_TRUE(f != NULL);
    if (!f)
        return;
    fputs(" \n", f);
    fflush(f);
    CHECK_TRUE(td_scene_load_file(path, &s, &err) == TD_ERR_INVALID);
    CHECK_TRUE(strstr(err.msg, ": empty (the scene with every default is {})") != NULL);
    fputs("{\"tissue\": {\"cells\": 16},\n \"dynamics\": {\"dt\": \n -3}}\n", f);
    fclose(f);
    CHECK_TRUE(td_scene_load_file(path, &s, &err) == TD_ERR_INVALID);
    CHECK_TRUE(strcmp(err.msg, "dynamics.dt: must be > 0 (got -3)") == 0);
    remove(path);
}

/* The table as data: live rows are distinct fields of td_params, fixed rows fields of
   td_lattice; defaults are the rows' and pass the engine's validation. */
static void test_table_covers_params(void)
{
    int n, n_live = td_param_n_live();
    const td_param_info *tab = td_param_table(&n);
    CHECK(n_live >= 14 && n_live < n, "%d live of %d rows", n_live, n);
    for (int i = 0; i < n; i++) {
        CHECK(tab[i].live == (i < n_live), "%s: live rows first", tab[i].name);
        size_t limit = tab[i].live ? sizeof(td_params) : sizeof(td_lattice);
        CHECK(tab[i].offset < limit, "%s: offset %zu", tab[i].name, tab[i].offset);
        for (int k = 0; k < i; k++)
            CHECK(tab[k].live != tab[i].live || tab[k].offset != tab[i].offset,
                  "%s and %s share a field", tab[k].name, tab[i].name);
        CHECK_TRUE(td_param_find(tab[i].name) == &tab[i]);
        CHECK_TRUE(tab[i].doc && tab[i].doc[0]);
        CHECK_TRUE(strcmp(tab[i].section, "tissue") == 0 || strcmp(tab[i].section, "dynamics") == 0);
    }
    CHECK_TRUE(td_param_find("nope") == NULL);
    td_params p;
    td_error err = {0};
    td_params_default(&p);
    CHECK(td_params_validate(&p, &err) == TD_OK, "defaults: %s", err.msg);
    for (int i = 0; i < n_live; i++)
        CHECK(td_param_get(&tab[i], &p) == tab[i].def, "%s default", tab[i].name);
    CHECK_TRUE(p.p0 == 3.9 && p.dt == 0.01 && p.max_substeps == 1 &&
               p.integrator == TD_INTEGRATOR_EULER);
    td_scene sc;
    CHECK_TRUE(td_scene_default(&sc, &err) == TD_OK);
    CHECK_TRUE(sc.lattice.bidispersity == td_param_find("bidispersity")->def &&
               sc.lattice.seed == 1);
    td_scene_free(&sc);
}

/* Set one row from a number through the table; returns the table's verdict. */
static td_status set_row(const td_param_info *info, double value, td_params *p)
{
    cJSON *num = cJSON_CreateNumber(value);
    td_error err = {0};
    td_status st = td_param_from_json(info, num, "x", p, &err);
    cJSON_Delete(num);
    return st;
}

/* The table's ranges agree with the engine: outside rejected by both, the
   bounds themselves accepted by both (unless a cross-field rule applies). */
static void test_table_matches_engine(void)
{
    int n = td_param_n_live();
    const td_param_info *tab = td_param_table(NULL);
    for (int i = 0; i < n; i++) {
        const td_param_info *info = &tab[i];
        if (info->type == TD_PTYPE_INTEGRATOR)
            continue;
        bool cross = strcmp(info->name, "l_T1") == 0 || strcmp(info->name, "t1_new_length") == 0;
        double bounds[2] = {info->min, info->max};
        bool open[2] = {info->min_open, info->max_open};
        for (int b = 0; b < 2; b++) {
            double dir = b == 0 ? -1.0 : 1.0;
            double step = info->type == TD_PTYPE_INT ? 1.0 : fmax(1e-9, fabs(bounds[b]) * 1e-9);
            double outside = open[b] ? bounds[b] : bounds[b] + dir * step;
            double inside = open[b] ? bounds[b] - dir * step : bounds[b];
            td_params p, raw;
            td_params_default(&p);
            td_error err = {0};
            /* Outside: table rejects, and the engine would too. */
            raw = p;
            CHECK_TRUE(set_row(info, outside, &p) == TD_ERR_INVALID);
            if (info->type == TD_PTYPE_INT)
                *(int *)((char *)&raw + info->offset) = (int)outside;
            else
                *(double *)((char *)&raw + info->offset) = outside;
            if (td_params_validate(&raw, &err) == TD_OK) {
                fprintf(stderr, "%s = %g: engine accepts what the table rejects\n", info->name,
                        outside);
                check_failures++;
            }
            /* Inside: table accepts, and (without cross-field rules) so does the engine. */
            td_params_default(&p);
            CHECK_TRUE(set_row(info, inside, &p) == TD_OK);
            if (!cross && td_params_validate(&p, &err) != TD_OK) {
                fprintf(stderr, "%s = %g: table accepts what the engine rejects: %s\n",
                        info->name, inside, err.msg);
                check_failures++;
            }
        }
    }
}

static void test_param_json(void)
{
    td_params p;
    td_params_default(&p);
    cJSON *all = td_params_to_json(&p);
    CHECK_TRUE(all != NULL);
    CHECK_TRUE(cJSON_GetArraySize(all) == td_param_n_live());
    const cJSON *integ = cJSON_GetObjectItemCaseSensitive(all, "integrator");
    CHECK_TRUE(cJSON_IsString(integ) && strcmp(integ->valuestring, "euler") == 0);
    CHECK_TRUE(cJSON_GetObjectItemCaseSensitive(all, "dt")->valuedouble == 0.01);
    cJSON_Delete(all);

    cJSON *heun = cJSON_CreateString("heun");
    td_error err = {0};
    CHECK_TRUE(td_param_from_json(td_param_find("integrator"), heun, "set integrator", &p, &err) ==
          TD_OK);
    CHECK_TRUE(p.integrator == TD_INTEGRATOR_HEUN);
    cJSON_Delete(heun);
    cJSON *neg = cJSON_CreateNumber(-1);
    td_params before = p;
    CHECK_TRUE(td_param_from_json(td_param_find("dt"), neg, "set dt", &p, &err) == TD_ERR_INVALID);
    CHECK_TRUE(strcmp(err.msg, "set dt: must be > 0 (got -1)") == 0);
    CHECK_TRUE(memcmp(&before, &p, sizeof p) == 0); /* unchanged on error */
    cJSON_Delete(neg);
}

int main(void)
{
    test_defaults();
    test_full();
    test_errors();
    test_load_file();
    test_table_covers_params();
    test_table_matches_engine();
    test_param_json();
    printf("scene parse: %zu bad scenes tried\n", sizeof bad / sizeof bad[0]);
    return check_summary("scene parse");
}
