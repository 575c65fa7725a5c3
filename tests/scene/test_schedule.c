/*
 * Protocol stages end at the exact step: a steps stage of 250 changes stage
 * at step 250 whatever the chunking; time and strain stages end at the first
 * step where the elapsed time/strain reaches the amount; a stage's set is
 * applied on entry; a live change of dt mid-stage still ends a time stage
 * on time. Small unprepared tissue (16 cells), a few thousand steps.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tissued/scene.h"

#include "check.h"

static td_sim *load(const char *json, td_scene *sc)
{
    td_error err = {0};
    if (td_scene_parse(json, sc, &err) != TD_OK) {
        fprintf(stderr, "parse: %s\n", err.msg);
        exit(1);
    }
    td_sim *sim = td_scene_build(sc, NULL, &err);
    if (!sim) {
        fprintf(stderr, "build: %s\n", err.msg);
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

/*
 * Run the protocol in chunks of at most `chunk` steps; record the step at
 * which each stage change happened (boundary[k] = step where stage k+1 was
 * entered). Returns the number of changes.
 */
static int run_protocol(td_sim *sim, const td_scene *sc, int64_t chunk, int64_t *boundary,
                        td_schedule_cursor *cur)
{
    td_error err = {0};
    int changes = 0;
    CHECK_TRUE(td_schedule_begin(sim, sc->stages, sc->n_stages, cur, &err) == TD_OK);
    int guard = 0;
    while (!td_schedule_done(sc->n_stages, cur) && guard++ < 1000000) {
        int64_t done = -1;
        bool changed = false;
        int64_t before = step_of(sim);
        td_status st = td_schedule_advance(sim, sc->stages, sc->n_stages, cur, chunk, &done,
                                           &changed, &err);
        if (st != TD_OK) {
            fprintf(stderr, "advance: %s\n", err.msg);
            check_failures++;
            return changes;
        }
        CHECK_TRUE(done == step_of(sim) - before);
        CHECK_TRUE(done <= chunk);
        if (changed)
            boundary[changes++] = step_of(sim);
    }
    return changes;
}

static const char *steps_scene =
    "{\"tissue\": {\"cells\": 16, \"prepare\": {\"time\": 0, \"relax_time\": 0}},"
    " \"protocol\": [{\"set\": {\"shear_rate\": 1e-3}, \"for\": {\"steps\": 250}},"
    "               {\"set\": {\"shear_rate\": -2e-3, \"v\": 0.05}, \"for\": {\"steps\": 100}}]}";

static void test_steps(void)
{
    int64_t chunks[] = {1000000, 7, 1, 100};
    for (size_t c = 0; c < sizeof chunks / sizeof chunks[0]; c++) {
        td_scene sc;
        td_sim *sim = load(steps_scene, &sc);
        int64_t b[4] = {0};
        td_schedule_cursor cur;
        int changes = run_protocol(sim, &sc, chunks[c], b, &cur);
        CHECK_TRUE(changes == 2);
        CHECK_TRUE(b[0] == 250);
        CHECK_TRUE(b[1] == 350);
        CHECK_TRUE(step_of(sim) == 350);
        CHECK_TRUE(cur.stage == 2);
        td_params p;
        td_sim_get_params(sim, &p);
        CHECK_TRUE(p.shear_rate == -2e-3 && p.v == 0.05);
        /* Strain is the integral of the rate: 250 * 1e-3 * dt - 100 * 2e-3 * dt. */
        td_view v;
        td_sim_view(sim, &v);
        CHECK_TRUE(fabs(v.gamma - (250 * 1e-3 - 100 * 2e-3) * 0.01) < 1e-12);
        td_sim_free(sim);
        td_scene_free(&sc);
    }
}

/* The set is applied on entry: right after stage 0 ends, stage 1's values are in force. */
static void test_set_on_entry(void)
{
    td_scene sc;
    td_sim *sim = load(steps_scene, &sc);
    td_error err = {0};
    td_schedule_cursor cur;
    CHECK_TRUE(td_schedule_begin(sim, sc.stages, sc.n_stages, &cur, &err) == TD_OK);
    td_params p;
    td_sim_get_params(sim, &p);
    CHECK_TRUE(p.shear_rate == 1e-3 && p.v == 0.12);
    CHECK_TRUE(cur.stage == 0 && cur.stage_start_step == 0);
    CHECK_TRUE(td_schedule_steps_left(sim, sc.stages, sc.n_stages, &cur) == 250);
    int64_t done;
    bool changed = true;
    CHECK_TRUE(td_schedule_advance(sim, sc.stages, sc.n_stages, &cur, 249, &done, &changed, &err) ==
          TD_OK);
    CHECK_TRUE(done == 249 && !changed && cur.stage == 0);
    CHECK_TRUE(td_schedule_steps_left(sim, sc.stages, sc.n_stages, &cur) == 1);
    CHECK_TRUE(td_schedule_advance(sim, sc.stages, sc.n_stages, &cur, 1000, &done, &changed, &err) ==
          TD_OK);
    CHECK_TRUE(done == 1 && changed && cur.stage == 1 && cur.stage_start_step == 250);
    td_sim_get_params(sim, &p);
    CHECK_TRUE(p.shear_rate == -2e-3 && p.v == 0.05);
    td_sim_free(sim);
    td_scene_free(&sc);
}

static void test_time_and_strain(void)
{
    /* dt = 0.01: time 1.0 -> 100 steps, time 0.995 -> 100 (first step reaching it),
       time 0.5 -> 50; strain 0.01 at rate 1e-3 -> 1000 steps; strain 0.0025 at a
       negative rate -5e-3 (|gamma| counts) -> 50 steps. */
    const char *scene =
        "{\"tissue\": {\"cells\": 16, \"prepare\": {\"time\": 0, \"relax_time\": 0}},"
        " \"protocol\": [{\"for\": {\"time\": 1.0}}, {\"for\": {\"time\": 0.995}},"
        "               {\"set\": {\"dt\": 0.02}, \"for\": {\"time\": 1.0}},"
        "               {\"set\": {\"dt\": 0.01, \"shear_rate\": 1e-3}, \"for\": {\"strain\": 0.01}},"
        "               {\"set\": {\"shear_rate\": -5e-3}, \"for\": {\"strain\": 0.0025}}]}";
    int64_t chunks[] = {1000000, 3};
    for (size_t c = 0; c < sizeof chunks / sizeof chunks[0]; c++) {
        td_scene sc;
        td_sim *sim = load(scene, &sc);
        int64_t b[8] = {0};
        td_schedule_cursor cur;
        int changes = run_protocol(sim, &sc, chunks[c], b, &cur);
        CHECK_TRUE(changes == 5);
        CHECK_TRUE(b[0] == 100);
        CHECK_TRUE(b[1] == 200);
        CHECK_TRUE(b[2] == 250);
        CHECK_TRUE(b[3] == 1250);
        CHECK_TRUE(b[4] == 1300);
        if (b[3] != 1250 || b[4] != 1300)
            fprintf(stderr, "boundaries %lld %lld %lld %lld %lld\n", (long long)b[0],
                    (long long)b[1], (long long)b[2], (long long)b[3], (long long)b[4]);
        td_sim_free(sim);
        td_scene_free(&sc);
    }
}

/* One step before the end, the amount is not reached yet; at the end it is. */
static void test_strain_exactness(void)
{
    const char *scene =
        "{\"tissue\": {\"cells\": 16, \"prepare\": {\"time\": 0, \"relax_time\": 0}},"
        " \"dynamics\": {\"shear_rate\": 3e-3},"
        " \"protocol\": [{\"for\": {\"strain\": 0.0123}}]}";
    td_scene sc;
    td_sim *sim = load(scene, &sc);
    td_error err = {0};
    td_schedule_cursor cur;
    CHECK_TRUE(td_schedule_begin(sim, sc.stages, sc.n_stages, &cur, &err) == TD_OK);
    /* 0.0123 / (3e-3 * 0.01) = 410 steps. */
    CHECK_TRUE(td_schedule_steps_left(sim, sc.stages, sc.n_stages, &cur) == 410);
    int64_t done;
    bool changed;
    CHECK_TRUE(td_schedule_advance(sim, sc.stages, sc.n_stages, &cur, 409, &done, &changed, &err) ==
          TD_OK);
    td_view v;
    td_sim_view(sim, &v);
    CHECK_TRUE(!changed && v.gamma < 0.0123);
    CHECK_TRUE(td_schedule_advance(sim, sc.stages, sc.n_stages, &cur, 409, &done, &changed, &err) ==
          TD_OK);
    td_sim_view(sim, &v);
    CHECK_TRUE(changed && done == 1 && v.step == 410 && fabs(v.gamma - 0.0123) < 1e-12);
    CHECK_TRUE(td_schedule_done(sc.n_stages, &cur));
    /* Finished: advancing does nothing. */
    CHECK_TRUE(td_schedule_advance(sim, sc.stages, sc.n_stages, &cur, 10, &done, &changed, &err) ==
          TD_OK);
    CHECK_TRUE(done == 0 && !changed && step_of(sim) == 410);
    td_sim_free(sim);
    td_scene_free(&sc);
}

/* The server may change dt mid-stage: the time stage still ends when its time is reached. */
static void test_live_change(void)
{
    const char *scene =
        "{\"tissue\": {\"cells\": 16, \"prepare\": {\"time\": 0, \"relax_time\": 0}},"
        " \"protocol\": [{\"for\": {\"time\": 2.0}}, {\"for\": {\"steps\": 5}}]}";
    td_scene sc;
    td_sim *sim = load(scene, &sc);
    td_error err = {0};
    td_schedule_cursor cur;
    int64_t done;
    bool changed;
    CHECK_TRUE(td_schedule_begin(sim, sc.stages, sc.n_stages, &cur, &err) == TD_OK);
    CHECK_TRUE(td_schedule_advance(sim, sc.stages, sc.n_stages, &cur, 50, &done, &changed, &err) ==
          TD_OK);
    td_params p;
    td_sim_get_params(sim, &p);
    p.dt = 0.005; /* 1.5 time units left: 300 steps */
    CHECK_TRUE(td_sim_set_params(sim, &p, &err) == TD_OK);
    CHECK_TRUE(td_schedule_steps_left(sim, sc.stages, sc.n_stages, &cur) == 300);
    CHECK_TRUE(td_schedule_advance(sim, sc.stages, sc.n_stages, &cur, 100000, &done, &changed, &err) ==
          TD_OK);
    td_view v;
    td_sim_view(sim, &v);
    CHECK_TRUE(changed && done == 300 && v.step == 350 && fabs(v.time - 2.0) < 1e-9);
    td_sim_free(sim);
    td_scene_free(&sc);
}

/* A strain stage whose shear rate was set to 0 live can never end: an error, not a hang. */
static void test_strain_zero_rate_live(void)
{
    const char *scene =
        "{\"tissue\": {\"cells\": 16, \"prepare\": {\"time\": 0, \"relax_time\": 0}},"
        " \"protocol\": [{\"for\": {\"strain\": 0.1}}]}";
    td_scene sc;
    td_sim *sim = load(scene, &sc);
    td_error err = {0};
    td_schedule_cursor cur;
    int64_t done;
    bool changed;
    CHECK_TRUE(td_schedule_begin(sim, sc.stages, sc.n_stages, &cur, &err) == TD_OK);
    td_params p;
    td_sim_get_params(sim, &p);
    p.shear_rate = 0;
    CHECK_TRUE(td_sim_set_params(sim, &p, &err) == TD_OK);
    CHECK_TRUE(td_schedule_steps_left(sim, sc.stages, sc.n_stages, &cur) == -1);
    CHECK_TRUE(td_schedule_advance(sim, sc.stages, sc.n_stages, &cur, 10, &done, &changed, &err) ==
          TD_ERR_INVALID);
    CHECK_TRUE(strstr(err.msg, "protocol[0]") != NULL && done == 0);
    td_sim_free(sim);
    td_scene_free(&sc);
}

/* The protocol command's path: parse an array, check against params, JSON round trip. */
static void test_protocol_json(void)
{
    const char *text = "[{\"set\": {\"shear_rate\": 1e-4, \"integrator\": \"heun\"},"
                       " \"for\": {\"strain\": 0.5}}, {\"for\": {\"steps\": 10}}]";
    cJSON *arr = cJSON_Parse(text);
    td_stage *st = NULL;
    int n = 0;
    td_error err = {0};
    CHECK_TRUE(td_schedule_from_cjson(arr, &st, &n, &err) == TD_OK && n == 2);
    td_params p;
    td_params_default(&p);
    p.shear_rate = 0;
    CHECK_TRUE(td_schedule_check(st, n, &p, &err) == TD_OK);
    cJSON *back = td_schedule_to_json(st, n);
    char *s = cJSON_PrintUnformatted(back);
    CHECK_TRUE(strcmp(s, "[{\"set\":{\"shear_rate\":0.0001,\"integrator\":\"heun\"},"
                    "\"for\":{\"strain\":0.5}},{\"set\":{},\"for\":{\"steps\":10}}]") == 0);
    cJSON_free(s);
    cJSON_Delete(back);
    free(st);
    cJSON_Delete(arr);
}

int main(void)
{
    test_steps();
    test_set_on_entry();
    test_time_and_strain();
    test_strain_exactness();
    test_live_change();
    test_strain_zero_rate_live();
    test_protocol_json();
    return check_summary("protocol");
}
