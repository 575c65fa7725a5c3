/*
 * In-process companion of bench/serve_bench.py: the CPU cost per step of the
 * server's stepping machinery (1 ms slices, chunks sized by the clock and cut
 * at boundaries, cadence and goal checks, the protocol cursor) against plain td_sim_step on an
 * identical tissue, alternating in one process so machine load hits both
 * alike. No sockets: what it isolates is the loop, not ZeroMQ.
 *
 * Build (from the repository root, after building into build/):
 *   cc -O2 -std=c17 -D_POSIX_C_SOURCE=200809L -Iinclude -Isrc/server -Ibuild \
 *      bench/serve_bench.c build/src/server/libtissued_server.a build/src/h5/libtissued_h5.a \
 *      build/src/scene/libtissued_scene.a build/src/engine/libtissued_engine.a \
 *      $(pkg-config --libs libzmq libcjson hdf5) -lm -o /tmp/serve_bench
 *   /tmp/serve_bench [cells] [steps per run] [runs]
 */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "server_internal.h"
#include "tissued/scene.h"

static double cpu_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    int cells = argc > 1 ? atoi(argv[1]) : 100;
    int64_t steps = argc > 2 ? atoll(argv[2]) : 100000;
    int runs = argc > 3 ? atoi(argv[3]) : 5;
    if (runs < 1 || runs > 100 || steps < 100)
        return 2;
    char scene[256];
    snprintf(scene, sizeof scene,
             "{\"tissue\": {\"cells\": %d, \"seed\": 1, \"prepare\": {\"time\": 0, \"relax_time\": 0}},"
             " \"protocol\": [{\"for\": {\"time\": 1e12}}]}", cells);
    td_error err = {0};
    td_server_config cfg = {.scene_json = scene, .log_level = TD_LOG_ERROR};
    td_server *srv = td_server_create(&cfg, &err);
    td_scene sc;
    if (!srv || td_scene_parse(scene, &sc, &err) != TD_OK) {
        fprintf(stderr, "serve_bench: %s\n", err.msg);
        return 1;
    }
    td_sim *sim = td_scene_build(&sc, NULL, &err);
    if (!sim) {
        fprintf(stderr, "serve_bench: %s\n", err.msg);
        return 1;
    }
    double *a = malloc(sizeof(double) * (size_t)runs), *b = malloc(sizeof(double) * (size_t)runs);
    for (int r = 0; r < runs; r++) {
        /* As the event loop does: 1 ms slices (the default), then a check of the clock. */
        td_view v;
        td_sim_view(srv->sim, &v);
        int64_t end = v.step + steps;
        double t0 = cpu_now();
        while (v.step < end) {
            td_run_slice(srv, srv->slice_s, end - v.step);
            td_sim_view(srv->sim, &v);
        }
        double t1 = cpu_now();
        for (int64_t done = 0; done < steps; done += 100)
            td_sim_step(sim, 100, &err);
        double t2 = cpu_now();
        a[r] = 1e6 * (t1 - t0) / (double)steps;
        b[r] = 1e6 * (t2 - t1) / (double)steps;
    }
    qsort(a, (size_t)runs, sizeof *a, cmp);
    qsort(b, (size_t)runs, sizeof *b, cmp);
    printf("%d cells, %d runs of %lld steps, CPU us/step (best / median)\n", cells, runs, (long long)steps);
    printf("  server loop (1 ms slices)         %7.3f / %7.3f\n", a[0], a[runs / 2]);
    printf("  plain td_sim_step, chunks of 100  %7.3f / %7.3f\n", b[0], b[runs / 2]);
    printf("  overhead of the loop (best)       %+6.2f%%\n", 100 * (a[0] / b[0] - 1));
    free(a);
    free(b);
    td_sim_free(sim);
    td_scene_free(&sc);
    td_server_free(srv);
    return 0;
}
