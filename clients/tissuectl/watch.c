/*
 * tissuectl watch TOPIC: a SUB socket on the server's stream endpoint and a
 * live view. For stress: the newest values, rates over the last seconds, a
 * sparkline of sxy over the last window of samples, and the messages lost
 * (jumps in the topic's sequence number). A server running an ensemble sends
 * means with their standard errors (<name>_se, "replicas": R): shown as
 * mean +- SE, with the replicas' own values when it sends them ("per_replica")
 * and its steady-state estimate ("steady").
 */
#include "ctl.h"

#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <zmq.h>

static volatile sig_atomic_t interrupted = 0;

static void on_sigint(int sig)
{
    (void)sig;
    interrupted = 1;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

typedef struct {
    int window;
    double *sxy;   /* ring of the last `window` sparkline columns */
    int n, head;
    /* A column is the mean sxy of the samples received between two refreshes (one
       sample per column when they come slower than the refresh). */
    double col_sum;
    int col_n;
    /* Rates are measured from a reference sample 2-4 s old: every 2 s the
       reference moves up to the sample taken 2 s before (`next`). */
    double ref_wall, ref_step, ref_strain, ref_t1, ref_count;
    double nxt_wall, nxt_step, nxt_strain, nxt_t1, nxt_count;
    double count;  /* messages received */
    double lost;   /* messages lost (sequence gaps) */
    double last_seq;
    int gaps;
    cJSON *last;   /* newest message */
} view;

static void push_column(view *w)
{
    if (w->col_n == 0)
        return;
    w->sxy[w->head] = w->col_sum / w->col_n;
    w->head = (w->head + 1) % w->window;
    if (w->n < w->window)
        w->n++;
    w->col_sum = 0;
    w->col_n = 0;
}

static double get(const cJSON *o, const char *k)
{
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, k);
    return cJSON_IsNumber(v) ? v->valuedouble : NAN;
}

/* "+0.01234 +- 0.0005" for an ensemble's mean with its standard error, "+0.01234" alone. */
static const char *mean_se(const cJSON *o, const char *k, char *buf, size_t size)
{
    char se_key[64];
    snprintf(se_key, sizeof se_key, "%s_se", k);
    double se = get(o, se_key);
    if (isnan(se))
        snprintf(buf, size, "%+.5g", get(o, k));
    else
        snprintf(buf, size, "%+.5g \u00b1 %.2g", get(o, k), se);
    return buf;
}

/* The replicas' values of one observable ("per_replica": {k: [R]}), at most `max` of them. */
static void replica_values(const cJSON *o, const char *k, int max, char *buf, size_t size)
{
    const cJSON *a = cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(o, "per_replica"), k);
    buf[0] = '\0';
    if (!cJSON_IsArray(a))
        return;
    size_t len = 0;
    int n = cJSON_GetArraySize(a), i = 0;
    double lo = INFINITY, hi = -INFINITY;
    const cJSON *v;
    cJSON_ArrayForEach(v, a)
    {
        if (!cJSON_IsNumber(v))
            continue;
        lo = v->valuedouble < lo ? v->valuedouble : lo;
        hi = v->valuedouble > hi ? v->valuedouble : hi;
        if (i++ < max && len + 16 < size)
            len += (size_t)snprintf(buf + len, size - len, "%s%+.3g", i > 1 ? " " : "", v->valuedouble);
    }
    if (n > max && len + 64 < size)
        snprintf(buf + len, size - len, " ... (%d in all, %+.3g to %+.3g)", n, lo, hi);
}

/* Eight-level sparkline of the ring, oldest first. */
static void sparkline(const view *w, char *out, size_t size, double *lo, double *hi)
{
    static const char *bars[] = {"\u2581", "\u2582", "\u2583", "\u2584", "\u2585", "\u2586", "\u2587", "\u2588"};
    *lo = INFINITY;
    *hi = -INFINITY;
    for (int i = 0; i < w->n; i++) {
        double v = w->sxy[i];
        if (v < *lo)
            *lo = v;
        if (v > *hi)
            *hi = v;
    }
    size_t len = 0;
    out[0] = '\0';
    int start = w->n < w->window ? 0 : w->head;
    for (int k = 0; k < w->n; k++) {
        double v = w->sxy[(start + k) % w->window];
        int level = (*hi > *lo) ? (int)floor((v - *lo) / (*hi - *lo) * 7.999) : 3;
        if (level < 0)
            level = 0;
        if (level > 7)
            level = 7;
        size_t bl = strlen(bars[level]);
        if (len + bl + 1 >= size)
            break;
        memcpy(out + len, bars[level], bl + 1);
        len += bl;
    }
}

static void draw_stress(const view *w, bool tty, double wall, const char *ep)
{
    const cJSON *m = w->last;
    if (!m) {
        if (tty) {
            printf("\033[H\033[2Jwaiting for stress messages from %s ...\n", ep);
            fflush(stdout);
        }
        return;
    }
    double dt = wall - w->ref_wall;
    double rate_msg = dt > 0 ? (w->count - w->ref_count) / dt : NAN;
    double rate_step = dt > 0 ? (get(m, "step") - w->ref_step) / dt : NAN;
    double rate_strain = dt > 0 ? (get(m, "strain") - w->ref_strain) / dt : NAN;
    double rate_t1 = dt > 0 ? (get(m, "t1_count") - w->ref_t1) / dt : NAN;
    char spark[1024];
    double lo, hi;
    sparkline(w, spark, sizeof spark, &lo, &hi);
    double R = get(m, "replicas");
    bool ens = R >= 2;
    char bxy[64], bxx[64], byy[64], reps[512];
    mean_se(m, "sxy", bxy, sizeof bxy);
    mean_se(m, "sxx", bxx, sizeof bxx);
    mean_se(m, "syy", byy, sizeof byy);
    replica_values(m, "sxy", 8, reps, sizeof reps);
    const cJSON *steady = cJSON_GetObjectItemCaseSensitive(m, "steady");
    if (tty) {
        printf("\033[H\033[2J");
        printf("tissued %s   stress   (Ctrl-C to stop)\n\n", ep);
        printf("  step %-12.0f time %-12.6g strain %-10.6g stage %.0f\n", get(m, "step"), get(m, "time"),
               get(m, "strain"), get(m, "stage"));
        if (ens)
            printf("  ensemble of %.0f replicas: means \u00b1 standard error\n", R);
        printf("  sxy  %-*s sxx  %-*s syy    %s\n", ens ? 22 : 12, bxy, ens ? 22 : 12, bxx, byy);
        if (reps[0])
            printf("  sxy of each replica: %s\n", reps);
        if (cJSON_IsObject(steady)) {
            const cJSON *flag = cJSON_GetObjectItemCaseSensitive(steady, "steady");
            const cJSON *at = cJSON_GetObjectItemCaseSensitive(steady, "reached_strain");
            char reached[48] = "";
            if (cJSON_IsTrue(flag) && cJSON_IsNumber(at))
                snprintf(reached, sizeof reached, " (reached at strain %.4g)", at->valuedouble);
            printf("  steady: %s%s, estimate since strain %.4g, sxy %+.5g \u00b1 %.2g (%.0f blocks)\n",
                   cJSON_IsTrue(flag) ? "yes" : "not yet", reached, get(steady, "since_strain"),
                   get(steady, "sxy_mean"), get(steady, "sxy_err"), get(steady, "blocks"));
        }
        printf("  shear_rate %-10.4g v %-8.4g p0 %-8.4g shape index %.4f  energy %.5g\n",
               get(m, "shear_rate"), get(m, "v"), get(m, "p0"), get(m, "shape_index"), get(m, "energy"));
        printf("  T1 count %.0f\n\n", get(m, "t1_count"));
        printf("  rate  %.1f samples/s   %.0f steps/s   strain %.4g /s   T1 %.3g /s\n", rate_msg, rate_step,
               rate_strain, rate_t1);
        printf("  lost  %.0f message(s) in %d gap(s)   received %.0f\n\n", w->lost, w->gaps, w->count);
        printf("  sxy over the last %d refreshes (mean per refresh): [%+.4g, %+.4g]\n  %s\n", w->n, lo, hi, spark);
    } else {
        char rs[32] = "";
        if (ens)
            snprintf(rs, sizeof rs, "replicas %.0f ", R);
        printf("step %.0f strain %.6g %ssxy %s sxx %s syy %s t1 %.0f | %.1f samples/s %.0f steps/s | "
               "lost %.0f | %s\n",
               get(m, "step"), get(m, "strain"), rs, bxy, bxx, byy, get(m, "t1_count"), rate_msg, rate_step,
               w->lost, spark);
    }
    fflush(stdout);
}

static void line_for(const char *topic, const cJSON *h)
{
    if (strcmp(topic, "event") == 0) {
        const cJSON *type = cJSON_GetObjectItemCaseSensitive(h, "type");
        const cJSON *data = cJSON_GetObjectItemCaseSensitive(h, "data");
        char *d = data ? cJSON_PrintUnformatted(data) : NULL;
        printf("step %.0f  %s  %s\n", get(h, "step"), cJSON_IsString(type) ? type->valuestring : "?", d ? d : "");
        free(d);
    } else {
        printf("snapshot seq %.0f  step %.0f  strain %.6g  %.0f cells  %.0f vertices  T1 %.0f\n", get(h, "seq"),
               get(h, "step"), get(h, "strain"), get(h, "n_cells"), get(h, "n_vertices"), get(h, "t1_count"));
    }
    fflush(stdout);
}

static int watch_usage(const char *msg, const char *arg)
{
    int n;
    const ctl_command *t = ctl_commands(&n);
    for (int i = 0; i < n; i++)
        if (strcmp(t[i].name, "watch") == 0)
            return ctl_usage_error(&t[i], msg, arg);
    return CTL_USAGE;
}

int ctl_watch(ctl *c, int argc, char **argv)
{
    const char *topic = NULL;
    int window = 60;
    double max_count = 0, seconds = 0, interval = 0.2;
    for (int i = 1; i < argc; i++) {
        char *end = NULL;
        const char *a = argv[i];
        if (i + 1 < argc && strcmp(a, "--window") == 0) {
            window = (int)strtol(argv[++i], &end, 10);
            if (*end || window < 2 || window > 400)
                return watch_usage("--window needs an integer in [2, 400], got %s", argv[i]);
        } else if (i + 1 < argc && strcmp(a, "--count") == 0) {
            max_count = strtod(argv[++i], &end);
            if (*end || !(max_count >= 1))
                return watch_usage("--count needs a positive integer, got %s", argv[i]);
        } else if (i + 1 < argc && strcmp(a, "--seconds") == 0) {
            seconds = strtod(argv[++i], &end);
            if (*end || !(seconds > 0))
                return watch_usage("--seconds needs a positive number, got %s", argv[i]);
        } else if (i + 1 < argc && strcmp(a, "--interval") == 0) {
            interval = strtod(argv[++i], &end);
            if (*end || !(interval > 0))
                return watch_usage("--interval needs a positive number, got %s", argv[i]);
        } else if (strcmp(a, "--json") == 0) {
            c->json = true;
        } else if (!topic && (strcmp(a, "stress") == 0 || strcmp(a, "event") == 0 || strcmp(a, "snapshot") == 0)) {
            topic = a;
        } else {
            return watch_usage("unexpected argument \"%s\" (topics: stress, event, snapshot)", a);
        }
    }
    if (!topic)
        return watch_usage("%s", "needs a topic: stress, event or snapshot");

    char ep[512];
    if (c->stream_endpoint) {
        snprintf(ep, sizeof ep, "%s", c->stream_endpoint);
    } else {
        cJSON *h;
        int rc = ctl_call(c, "hello", NULL, -1, &h);
        if (rc)
            return rc;
        const cJSON *s = cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(h, "endpoints"), "stream");
        snprintf(ep, sizeof ep, "%s", cJSON_IsString(s) ? s->valuestring : "tcp://127.0.0.1:5556");
        cJSON_Delete(h);
    }
    if (!c->zctx)
        c->zctx = zmq_ctx_new();
    /* a server bound to every address reports tcp://0.0.0.0:PORT: use the control host */
    static const char *const wild[] = {"tcp://0.0.0.0:", "tcp://*:", "tcp://[::]:"};
    for (int w = 0; w < 3; w++) {
        size_t wl = strlen(wild[w]);
        const char *colon = strrchr(c->endpoint, ':');
        if (strncmp(ep, wild[w], wl) == 0 && strncmp(c->endpoint, "tcp://", 6) == 0 && colon) {
            char port[64];
            snprintf(port, sizeof port, "%s", ep + wl);
            snprintf(ep, sizeof ep, "%.*s:%s", (int)(colon - c->endpoint), c->endpoint, port);
            break;
        }
    }
    void *sub = zmq_socket(c->zctx, ZMQ_SUB);
    int linger = 0;
    zmq_setsockopt(sub, ZMQ_LINGER, &linger, sizeof linger);
    ctl_secure_socket(c, sub);
    if (zmq_connect(sub, ep) != 0) {
        fprintf(stderr, "tissuectl: bad stream endpoint %s: %s\n", ep, zmq_strerror(zmq_errno()));
        zmq_close(sub);
        return CTL_USAGE;
    }
    zmq_setsockopt(sub, ZMQ_SUBSCRIBE, topic, strlen(topic));

    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_sigint;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);

    bool tty = isatty(STDOUT_FILENO) && !c->json;
    bool stress_view = strcmp(topic, "stress") == 0 && !c->json;
    view w = {.window = window, .last_seq = -1};
    w.sxy = calloc((size_t)window, sizeof *w.sxy);
    double t0 = now_s(), last_draw = 0;
    bool dirty = true;
    int rc = CTL_OK;
    while (!interrupted && w.sxy) {
        double t = now_s();
        if (seconds > 0 && t - t0 >= seconds)
            break;
        if (max_count > 0 && w.count >= max_count)
            break;
        zmq_pollitem_t it = {sub, 0, ZMQ_POLLIN, 0};
        double until_draw = stress_view ? interval - (t - last_draw) : interval;
        long ms = (long)(1000 * (until_draw > 0 ? until_draw : 0));
        if (seconds > 0 && (t0 + seconds - t) * 1000 < ms)
            ms = (long)((t0 + seconds - t) * 1000);
        int n = zmq_poll(&it, 1, ms < 0 ? 0 : ms);
        if (n < 0 && zmq_errno() != EINTR)
            break;
        /* Read what is ready, but no more than --count, and only until the next refresh is
           due: a stream faster than we can read must not freeze the view (the server then
           drops messages for us, which shows as lost). */
        double drain_until = (stress_view ? last_draw : now_s()) + interval;
        if (seconds > 0 && t0 + seconds < drain_until)
            drain_until = t0 + seconds;
        bool first = true; /* at least one message per round */
        while (n > 0 && !interrupted && !(max_count > 0 && w.count >= max_count) &&
               (first || now_s() < drain_until)) {
            first = false;
            zmq_msg_t parts[2];
            zmq_msg_init(&parts[0]);
            zmq_msg_init(&parts[1]);
            if (zmq_msg_recv(&parts[0], sub, ZMQ_DONTWAIT) < 0) {
                zmq_msg_close(&parts[0]);
                zmq_msg_close(&parts[1]);
                break;
            }
            int more = 0;
            size_t sz = sizeof more;
            zmq_getsockopt(sub, ZMQ_RCVMORE, &more, &sz);
            cJSON *h = NULL;
            if (more && zmq_msg_recv(&parts[1], sub, 0) >= 0)
                h = cJSON_ParseWithLength(zmq_msg_data(&parts[1]), zmq_msg_size(&parts[1]));
            /* drop the binary frames of snapshots */
            zmq_getsockopt(sub, ZMQ_RCVMORE, &more, &sz);
            while (more) {
                zmq_msg_t f;
                zmq_msg_init(&f);
                zmq_msg_recv(&f, sub, 0);
                zmq_msg_close(&f);
                zmq_getsockopt(sub, ZMQ_RCVMORE, &more, &sz);
            }
            zmq_msg_close(&parts[0]);
            zmq_msg_close(&parts[1]);
            if (!h)
                continue;
            double seq = get(h, "seq");
            if (w.last_seq >= 0 && seq > w.last_seq + 1) {
                w.lost += seq - w.last_seq - 1;
                w.gaps++;
            }
            w.last_seq = seq;
            w.count++;
            double wall = now_s();
            if (c->json) {
                ctl_print_json(h);
                fflush(stdout);
            } else if (!stress_view) {
                line_for(topic, h);
            }
            if (stress_view) {
                w.col_sum += get(h, "sxy");
                w.col_n++;
                if (!w.last) {
                    w.ref_wall = w.nxt_wall = wall;
                    w.ref_step = w.nxt_step = get(h, "step");
                    w.ref_strain = w.nxt_strain = get(h, "strain");
                    w.ref_t1 = w.nxt_t1 = get(h, "t1_count");
                    w.ref_count = w.nxt_count = w.count;
                } else if (wall - w.nxt_wall >= 2.0) {
                    w.ref_wall = w.nxt_wall, w.ref_step = w.nxt_step, w.ref_strain = w.nxt_strain;
                    w.ref_t1 = w.nxt_t1, w.ref_count = w.nxt_count;
                    w.nxt_wall = wall;
                    w.nxt_step = get(h, "step");
                    w.nxt_strain = get(h, "strain");
                    w.nxt_t1 = get(h, "t1_count");
                    w.nxt_count = w.count;
                }
                dirty = true;
            }
            cJSON_Delete(w.last);
            w.last = h;
            n = zmq_poll(&it, 1, 0);
        }
        t = now_s();
        if (stress_view && (t - last_draw >= interval) && (dirty || tty)) {
            push_column(&w);
            draw_stress(&w, tty, t, ep);
            last_draw = t;
            dirty = false;
        }
    }
    if (stress_view && w.last && w.col_n > 0) {
        push_column(&w);
        draw_stress(&w, tty, now_s(), ep);
    }
    if (w.count == 0 && !interrupted) {
        fprintf(stderr, "tissuectl: watch: no %s message from %s%s\n", topic, ep,
                seconds > 0 ? " in the time given" : "");
        rc = CTL_NO_REPLY;
    }
    if (w.lost > 0)
        fprintf(stderr, "tissuectl: watch: %.0f %s message(s) lost in %d gap(s)\n", w.lost, topic, w.gaps);
    cJSON_Delete(w.last);
    free(w.sxy);
    zmq_close(sub);
    return rc;
}
