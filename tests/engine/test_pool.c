/* The worker pool: every part runs exactly once per run, for any thread and
   part counts and each way of running (dynamic, static, ranges), runs do not
   overlap, and bad sizes are refused. A ranges run whose caller is held up
   in its first part has its range's other parts taken by the other threads. */
#include "check.h"
#include "tissued/pool.h"

#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef struct {
    atomic_int *hits;
    pthread_t *who;     /* per part: the thread that ran it */
    atomic_int running; /* parts of this run in flight */
    int run;            /* which run this is */
    atomic_int *last_run; /* per part: the run that last touched it */
} job;

static void part(void *arg, int k)
{
    job *j = arg;
    atomic_fetch_add(&j->running, 1);
    atomic_fetch_add(&j->hits[k], 1);
    j->who[k] = pthread_self();
    atomic_store(&j->last_run[k], j->run);
    atomic_fetch_sub(&j->running, 1);
}

/* A ranges run whose caller stalls in its first part until every other part
   has run: only the other threads can run the rest of the caller's range.
   The other threads' own parts wait until the caller is in its first part, so
   that none of them can take the caller's range before it starts. */
typedef struct {
    pthread_t caller;
    atomic_int done;     /* parts finished */
    atomic_int by_caller;
    atomic_int timed_out;
    pthread_t who[64];
    int nparts, own0;    /* parts; the caller's range is [0, own0) */
} stall_job;

static double seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Wait (bounded only so that a broken pool fails instead of hanging) until *v >= want.
   Each turn yields: the threads it waits for may share its core (a loaded machine) or,
   under valgrind, run only when it stops (valgrind runs one thread at a time); spinning
   alone made 5 threads under valgrind take more than the bound. */
static void wait_at_least(stall_job *j, atomic_int *v, int want)
{
    double t0 = seconds();
    while (atomic_load(v) < want) {
        sched_yield();
        if (seconds() - t0 > 60.0) {
            atomic_store(&j->timed_out, 1);
            return;
        }
    }
}

static void stall_part(void *arg, int k)
{
    stall_job *j = arg;
    j->who[k] = pthread_self();
    if (pthread_equal(pthread_self(), j->caller)) {
        atomic_fetch_add(&j->by_caller, 1);
        wait_at_least(j, &j->done, j->nparts - 1);
    } else if (k >= j->own0) {
        wait_at_least(j, &j->by_caller, 1);
    }
    atomic_fetch_add(&j->done, 1);
}

static void test_steal(void)
{
    char msg[200];
    int threads[] = {2, 3, 5};
    for (size_t a = 0; a < sizeof threads / sizeof threads[0]; a++) {
        td_pool *p = td_pool_create(threads[a], msg, (int)sizeof msg);
        CHECK(p != NULL, "%s", msg);
        if (!p)
            continue;
        for (int rep = 0; rep < 20; rep++) {
            int n = 4 * threads[a] + rep % 3;
            /* once on a fresh pool, whose ranges are equal: every other thread's own
               range lies past own0, so its parts wait for the caller, and nothing
               can be taken from the caller's range before it begins it; then on the
               long-lived pool, whose ranges the stalls skew (the caller runs one part
               each time): there the caller's range may shrink to one part, which an
               idle thread may rightly take before a late caller starts (seen under
               load: 11 in 200 runs), so only the counts are checked */
            td_pool *fresh = td_pool_create(threads[a], msg, (int)sizeof msg);
            CHECK(fresh != NULL, "%s", msg);
            for (int pass = fresh ? 0 : 1; pass < 2; pass++) {
                stall_job j = {.caller = pthread_self(), .nparts = n, .own0 = n / threads[a]};
                atomic_init(&j.done, 0);
                atomic_init(&j.by_caller, 0);
                atomic_init(&j.timed_out, 0);
                td_pool_run_ranges(pass == 0 ? fresh : p, stall_part, &j, j.nparts);
                CHECK(!atomic_load(&j.timed_out), "%d threads: the caller's range was not taken over",
                      threads[a]);
                CHECK(atomic_load(&j.done) == j.nparts, "%d of %d parts ran", atomic_load(&j.done),
                      j.nparts);
                CHECK(atomic_load(&j.by_caller) == 1, "the stalled caller ran %d parts",
                      atomic_load(&j.by_caller));
                if (pass == 1)
                    continue;
                CHECK(pthread_equal(j.who[0], j.caller), "the caller did not begin its range");
                for (int k = 1; k < j.own0; k++)
                    CHECK(!pthread_equal(j.who[k], j.caller), "part %d of the stalled caller's range",
                          k);
            }
            td_pool_free(fresh);
        }
        /* the stalls skewed the ranges' sizes (the caller ran 1 part each time):
           every part still runs once, for any count */
        for (int n = 0; n <= 64; n += 7) {
            atomic_int hits[64], last[64];
            for (int k = 0; k < 64; k++) {
                atomic_init(&hits[k], 0);
                atomic_init(&last[k], -1);
            }
            pthread_t who[64];
            job jb = {hits, who, 0, 0, last};
            atomic_init(&jb.running, 0);
            td_pool_run_ranges(p, part, &jb, n);
            for (int k = 0; k < 64; k++)
                CHECK(atomic_load(&hits[k]) == (k < n ? 1 : 0), "after stalls: %d parts, part %d ran %d times",
                      n, k, atomic_load(&hits[k]));
        }
        td_pool_free(p);
    }
}

/* The sleeping paths, each reached by waiting on the pool's own counters
   (td_pool_get_stats), not on time: before each run every worker is asleep
   (it has spun out and waits on its condition variable), so the run must
   wake them; and the workers' parts do not return until the caller, having
   spun out waiting for them, is asleep too, so the last worker must wake it.
   The caller's own part waits until the other parts have started, so that
   it cannot run them itself (a ranges run would let it). */
typedef struct {
    td_pool *pool;
    pthread_t caller;
    unsigned long caller_sleeps;  /* the count before the run */
    atomic_int started;           /* parts begun by workers */
    atomic_int done, by_caller, timed_out;
    pthread_t who[8];
    int nparts;
} sleep_job;

/* Bounded (60 s, only so that a broken pool fails instead of hanging), yielding each
   turn: under valgrind the thread waited for runs only when this one stops. */
static bool wait_for(bool (*cond)(sleep_job *), sleep_job *j)
{
    double t0 = seconds();
    while (!cond(j)) {
        sched_yield();
        if (seconds() - t0 > 60.0) {
            atomic_store(&j->timed_out, 1);
            return false;
        }
    }
    return true;
}

static bool workers_asleep(sleep_job *j)
{
    td_pool_stats st;
    td_pool_get_stats(j->pool, &st);
    return st.workers_asleep == td_pool_threads(j->pool) - 1;
}

static bool caller_asleep(sleep_job *j)
{
    td_pool_stats st;
    td_pool_get_stats(j->pool, &st);
    return st.caller_sleeps > j->caller_sleeps;
}

static bool others_started(sleep_job *j)
{
    return atomic_load(&j->started) >= j->nparts - 1;
}

static void sleep_part(void *arg, int k)
{
    sleep_job *j = arg;
    j->who[k] = pthread_self();
    if (pthread_equal(pthread_self(), j->caller)) {
        atomic_fetch_add(&j->by_caller, 1);
        wait_for(others_started, j);
    } else {
        atomic_fetch_add(&j->started, 1);
        wait_for(caller_asleep, j);
    }
    atomic_fetch_add(&j->done, 1);
}

static void test_sleep(void)
{
    char msg[200];
    for (int T = 2; T <= 3; T++) {
        td_pool *p = td_pool_create(T, msg, (int)sizeof msg);
        CHECK(p != NULL, "%s", msg);
        if (!p)
            continue;
        for (int rep = 0; rep < 4; rep++) {
            sleep_job j = {.pool = p, .caller = pthread_self(), .nparts = T};
            atomic_init(&j.started, 0);
            atomic_init(&j.done, 0);
            atomic_init(&j.by_caller, 0);
            atomic_init(&j.timed_out, 0);
            td_pool_stats asleep, after;
            /* every worker ran a part of the last run: those counted now slept since */
            CHECK(wait_for(workers_asleep, &j), "%d threads, run %d: the workers did not fall asleep",
                  T, rep);
            td_pool_get_stats(p, &asleep);
            j.caller_sleeps = asleep.caller_sleeps;
            if (rep % 2)
                td_pool_run_ranges(p, sleep_part, &j, T);
            else
                td_pool_run_static(p, sleep_part, &j, T);
            td_pool_get_stats(p, &after);
            CHECK(!atomic_load(&j.timed_out), "%d threads, run %d: a wait in a part timed out", T,
                  rep);
            CHECK(atomic_load(&j.done) == T, "%d threads: %d of %d parts", T,
                  atomic_load(&j.done), T);
            CHECK(atomic_load(&j.by_caller) == 1, "%d threads: the caller ran %d parts", T,
                  atomic_load(&j.by_caller));
            CHECK(after.caller_sleeps > asleep.caller_sleeps,
                  "%d threads: the caller never slept waiting for the workers", T);
            CHECK(after.runs == asleep.runs + 1, "%d threads: runs %lu -> %lu", T, asleep.runs,
                  after.runs);
            for (int k = 0; rep % 2 == 0 && k < T; k++)
                CHECK(pthread_equal(j.who[k], j.caller) == (k == 0), "static part %d", k);
        }
        td_pool_stats st;
        td_pool_get_stats(p, &st);
        CHECK(st.worker_sleeps >= 4 * (unsigned long)(T - 1), "%d threads: %lu worker sleeps in 4 runs",
              T, st.worker_sleeps);
        td_pool_free(p);
    }
    /* no pool, or one thread: nothing asleep, nothing counted */
    td_pool_stats st;
    td_pool_get_stats(NULL, &st);
    CHECK(st.workers_asleep == 0 && st.runs == 0, "stats of no pool");
    td_pool *one = td_pool_create(1, msg, (int)sizeof msg);
    CHECK(one != NULL, "%s", msg);
    if (one) {
        sleep_job j = {.pool = one, .caller = pthread_self(), .nparts = 1};
        atomic_init(&j.started, 0);
        atomic_init(&j.done, 0);
        atomic_init(&j.by_caller, 0);
        atomic_init(&j.timed_out, 0);
        td_pool_run(one, sleep_part, &j, 1);
        td_pool_get_stats(one, &st);
        CHECK(st.workers_asleep == 0 && st.runs == 0 && st.caller_sleeps == 0,
              "one thread: %d asleep, %lu runs", st.workers_asleep, st.runs);
        td_pool_free(one);
    }
}

int main(void)
{
    char msg[200];
    int bad[] = {0, -3, TD_POOL_MAX_THREADS + 1};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        msg[0] = 0;
        td_pool *p = td_pool_create(bad[i], msg, (int)sizeof msg);
        CHECK(p == NULL, "a pool of %d threads was created", bad[i]);
        CHECK(strstr(msg, "threads") != NULL, "message: '%s'", msg);
        td_pool_free(p);
    }
    CHECK(td_pool_cpu_count() >= 1, "cpu count %d", td_pool_cpu_count());
    int threads[] = {1, 2, 3, 5};
    int parts[] = {0, 1, 2, 3, 7, 64};
    for (size_t a = 0; a < sizeof threads / sizeof threads[0]; a++) {
        td_pool *p = td_pool_create(threads[a], msg, (int)sizeof msg);
        CHECK(p != NULL, "%s", msg);
        if (!p)
            continue;
        CHECK(td_pool_threads(p) == threads[a], "threads %d", td_pool_threads(p));
        for (int rep = 0; rep < 50; rep++) {
            for (size_t b = 0; b < sizeof parts / sizeof parts[0]; b++) {
                int n = parts[b];
                atomic_int hits[64], last[64];
                for (int k = 0; k < 64; k++) {
                    atomic_init(&hits[k], 0);
                    atomic_init(&last[k], -1);
                }
                pthread_t who[64];
                job j = {hits, who, 0, rep, last};
                atomic_init(&j.running, 0);
                bool fixed = rep % 3 == 1;
                if (fixed)
                    td_pool_run_static(p, part, &j, n);
                else if (rep % 3 == 2)
                    td_pool_run_ranges(p, part, &j, n);
                else
                    td_pool_run(p, part, &j, n);
                /* on return every part has run once and none is still running */
                CHECK(atomic_load(&j.running) == 0, "parts still running after the run");
                for (int k = 0; k < 64; k++) {
                    int want = k < n ? 1 : 0;
                    if (atomic_load(&hits[k]) != want) {
                        CHECK(0, "%d threads, %d parts: part %d ran %d times", threads[a], n, k,
                              atomic_load(&hits[k]));
                        break;
                    }
                }
                /* static runs: part k on thread k mod n, the caller's thread 0 */
                for (int k = 0; fixed && k < n; k++) {
                    int T = threads[a];
                    bool same = k < T ? (k == 0 ? pthread_equal(who[k], pthread_self()) != 0
                                                : pthread_equal(who[k], pthread_self()) == 0)
                                      : pthread_equal(who[k], who[k % T]) != 0;
                    if (!same) {
                        CHECK(0, "%d threads, %d parts: static part %d on the wrong thread", T, n, k);
                        break;
                    }
                }
                for (int k = 1; fixed && k < n && k < threads[a]; k++)
                    for (int i = 1; i < k; i++)
                        CHECK(!pthread_equal(who[k], who[i]), "static parts %d and %d share a thread",
                              i, k);
            }
        }
        td_pool_free(p);
    }
    test_steal();
    test_sleep();
    return check_summary("pool");
}
