/*
 * In-process companion of bench/serve_bench.py: the CPU cost per step of the
 * server's stepping machinery (1 ms slices, chunks sized by the clock and cut
 * at boundaries, cadence and goal checks, the protocol cursor) against plain td_sim_step on an
 * identical tissue, alternating in one process so machine load hits both
 * alike. No sockets: what it isolates is the loop, not ZeroMQ.
 *
 * Built with the tree (bench/meson.build):
 *   build/bench/serve_bench [cells] [steps per run] [runs]
 */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include <zmq.h>

#include "run.h"
#include "streams.h"
#include "server_internal.h"
#include "tissued/scene.h"

static double cpu_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* Steps through the server's slices as the event loop does (1 ms slices by default); with
   stress on, drains the subscriber between slices. Returns CPU us per step. */
static double loop_run(td_server *srv, int64_t steps, bool stress, void *sub, int64_t *received)
{
    srv->topics[SRV_TOPIC_STRESS].enabled = stress;
    td_view v;
    srv_view(srv, &v);
    int64_t end = v.step + steps;
    char buf[4096];
    double t0 = cpu_now();
    while (v.step < end) {
        srv_run_slice(srv, srv->slice_s, end - v.step);
        srv_streams_flush(srv, false); /* as the event loop does after each poll round */
        srv_view(srv, &v);
        while (sub && zmq_recv(sub, buf, sizeof buf, ZMQ_DONTWAIT) >= 0) {
            int more = 0;
            size_t sz = sizeof more;
            zmq_getsockopt(sub, ZMQ_RCVMORE, &more, &sz);
            *received += !more;
        }
    }
    return 1e6 * (cpu_now() - t0) / (double)steps;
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
    td_server_config cfg = {.scene_json = scene, .log_level = TD_LOG_ERROR,
                            .control_ep = "inproc://bench-control", .stream_ep = "inproc://bench-stream"};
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
    /* A stress subscriber on an inproc socket (same process: its reading is counted too, a few us
       per message), every 100 steps as in the target "stress every 100 steps costs < 5%". */
    if (td_server_bind(srv, &err) != TD_OK) {
        fprintf(stderr, "serve_bench: %s\n", err.msg);
        return 1;
    }
    void *sub = zmq_socket(srv->zctx, ZMQ_SUB);
    zmq_connect(sub, "inproc://bench-stream");
    zmq_setsockopt(sub, ZMQ_SUBSCRIBE, "stress", 6);
    char buf[4096];
    while (srv->topics[SRV_TOPIC_STRESS].subscribers == 0) {
        int n = zmq_recv(srv->stream, buf, sizeof buf, 0);
        if (n > 0)
            srv_streams_subscription(srv, (unsigned char *)buf, (size_t)n);
    }
    srv->topics[SRV_TOPIC_STRESS].every_steps = 100;
    srv_streams_reschedule(srv);
    int64_t received = 0;

    double *a = malloc(sizeof(double) * (size_t)runs), *b = malloc(sizeof(double) * (size_t)runs);
    double *c = malloc(sizeof(double) * (size_t)runs);
    for (int r = 0; r < runs; r++) {
        a[r] = loop_run(srv, steps, false, NULL, &received);
        c[r] = loop_run(srv, steps, true, sub, &received);
        double t0 = cpu_now();
        for (int64_t done = 0; done < steps; done += 100)
            td_sim_step(sim, 100, &err);
        b[r] = 1e6 * (cpu_now() - t0) / (double)steps;
    }
    qsort(a, (size_t)runs, sizeof *a, cmp);
    qsort(b, (size_t)runs, sizeof *b, cmp);
    qsort(c, (size_t)runs, sizeof *c, cmp);
    printf("%d cells, %d runs of %lld steps, CPU us/step (best / median)\n", cells, runs, (long long)steps);
    printf("  server loop (1 ms slices)         %7.3f / %7.3f\n", a[0], a[runs / 2]);
    printf("  plain td_sim_step, chunks of 100  %7.3f / %7.3f\n", b[0], b[runs / 2]);
    printf("  server loop + stress every 100    %7.3f / %7.3f   (%lld messages received)\n", c[0], c[runs / 2],
           (long long)received);
    printf("  overhead of the loop (best)       %+6.2f%%\n", 100 * (a[0] / b[0] - 1));
    printf("  overhead with stress /100 (best)  %+6.2f%%\n", 100 * (c[0] / b[0] - 1));
    free(a);
    free(b);
    free(c);
    zmq_close(sub);
    td_sim_free(sim);
    td_scene_free(&sc);
    td_server_free(srv);
    return 0;
}
