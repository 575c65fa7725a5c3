/*
 * Fork-join worker pool (pthreads). A run publishes (fn, arg, nparts) and
 * bumps a generation counter; every worker takes part in every generation:
 * it claims parts from a shared counter until none are left, then checks
 * out. The caller claims parts too and returns once every worker has
 * checked out, so the next run cannot overlap this one.
 *
 * td_pool_run_static instead gives part k to thread k mod n (the caller is
 * thread 0): a caller whose runs split the same data the same way keeps
 * each range in one core's cache from run to run.
 *
 * td_pool_run_ranges cuts the parts into n contiguous ranges, range t begun
 * by thread t from its front; a thread done with its own range takes the
 * other ranges' parts from their back ends. Each thread keeps its range in
 * its cache from run to run, and a core that runs slower (this project's
 * 2-core VM has one vCPU at 0.55 to 1.0 of the other's speed, changing over
 * seconds) is relieved of its range's tail instead of holding up the run.
 * The ranges' sizes follow the parts each thread ran in the last runs, so
 * that in a steady state few parts change core.
 *
 * Waiting spins briefly (a step of a large tissue is a few fork-joins
 * hundreds of microseconds apart, and waking a sleeping thread costs tens
 * of microseconds), then sleeps on a condition variable, so an idle pool
 * uses no CPU. A worker that saw the run while spinning takes no lock, and
 * the caller takes one to wake workers only when one sleeps.
 */
#define _GNU_SOURCE
#include "tissued/pool.h"

#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Spins before sleeping (each a load and a pause: some tens of microseconds). */
#define POOL_SPINS 2000

/* One thread's range of a ranges run: (front << 32) | back, back exclusive;
   the owner takes the front, others the back; and how many parts the thread
   ran in the last run (its own or taken). A cache line of its own. */
typedef struct {
    _Alignas(64) atomic_ullong fb;
    int ran;
    double share;  /* the caller's running estimate of the thread's share of the work */
} pool_range;

/* Weight of the last run in the running share (a few runs to follow a change
   of a core's speed, enough to smooth one run's noise). */
#define POOL_SHARE_GAIN 0.25

typedef struct {
    struct td_pool *pool;
    int index;              /* 1 .. n - 1: the caller is thread 0 */
} worker_arg;

struct td_pool {
    int n;                  /* threads in all, the caller's included */
    pthread_t *threads;     /* n - 1 workers */
    worker_arg *args;
    int started;
    pthread_mutex_t mu;
    pthread_cond_t wake, done;
    atomic_uint gen;        /* bumped by each run */
    atomic_int next;        /* next unclaimed part */
    atomic_int active;      /* workers not yet checked out of this generation */
    atomic_int sleepers;    /* workers waiting on `wake` (or about to) */
    td_pool_fn fn;
    void *arg;
    int nparts;
    int mode;               /* this run: POOL_DYNAMIC, POOL_STATIC or POOL_RANGES */
    pool_range *ranges;     /* n, for POOL_RANGES */
    atomic_bool stop;
};

static inline void cpu_relax(void)
{
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
}

enum { POOL_DYNAMIC, POOL_STATIC, POOL_RANGES };

static void claim_parts(td_pool *p);

/* Take the front (own) or back (other's) part of range r; -1 when it is empty. */
static int range_take(pool_range *r, bool front)
{
    unsigned long long old = atomic_load(&r->fb);
    for (;;) {
        unsigned f = (unsigned)(old >> 32), b = (unsigned)(old & 0xffffffffu);
        if (f >= b)
            return -1;
        unsigned long long nw = front ? ((unsigned long long)(f + 1) << 32) | b
                                      : ((unsigned long long)f << 32) | (b - 1);
        if (atomic_compare_exchange_weak(&r->fb, &old, nw))
            return (int)(front ? f : b - 1);
    }
}

/* Thread t of a ranges run: its own range, then the others' from their ends. */
static void run_ranges(td_pool *p, int t)
{
    int k, ran = 0;
    while ((k = range_take(&p->ranges[t], true)) >= 0) {
        p->fn(p->arg, k);
        ran++;
    }
    for (int i = 1; i < p->n; i++) {
        pool_range *r = &p->ranges[(t + i) % p->n];
        while ((k = range_take(r, false)) >= 0) {
            p->fn(p->arg, k);
            ran++;
        }
    }
    p->ranges[t].ran = ran; /* read by the caller after this thread checks out */
}

/* Cut nparts into ranges sized by the threads' shares: a core that ran more
   parts of the last runs (it is faster, or the other started late) begins
   with more, so that few parts change core, and those at the ranges' ends. */
static void ranges_begin(td_pool *p, int nparts)
{
    double acc = 0.0;
    unsigned long long f = 0;
    for (int t = 0; t < p->n; t++) {
        acc += p->ranges[t].share;
        unsigned long long b = t == p->n - 1 ? (unsigned long long)nparts
                                              : (unsigned long long)(acc * nparts + 0.5);
        if (b < f)
            b = f;
        if (b > (unsigned long long)nparts)
            b = (unsigned long long)nparts;
        atomic_store(&p->ranges[t].fb, (f << 32) | b);
        f = b;
    }
}

/* After a ranges run: each thread's share moves toward the part of the run it did. */
static void ranges_end(td_pool *p, int nparts)
{
    double sum = 0.0;
    for (int t = 0; t < p->n; t++) {
        pool_range *r = &p->ranges[t];
        r->share += POOL_SHARE_GAIN * ((double)r->ran / nparts - r->share);
        sum += r->share;
    }
    for (int t = 0; t < p->n; t++)
        p->ranges[t].share /= sum;
}

/* Thread t's share of the current run. */
static void run_share(td_pool *p, int t)
{
    if (p->mode == POOL_STATIC)
        for (int k = t; k < p->nparts; k += p->n)
            p->fn(p->arg, k);
    else if (p->mode == POOL_RANGES)
        run_ranges(p, t);
    else
        claim_parts(p);
}

static void claim_parts(td_pool *p)
{
    for (;;) {
        int k = atomic_fetch_add(&p->next, 1);
        if (k >= p->nparts)
            return;
        p->fn(p->arg, k);
    }
}

static void *worker(void *arg)
{
    const worker_arg *wa = arg;
    td_pool *p = wa->pool;
    unsigned seen = 0;
    for (;;) {
        int spins = 0;
        while (atomic_load(&p->gen) == seen && spins < POOL_SPINS) {
            cpu_relax();
            spins++;
        }
        if (atomic_load(&p->gen) == seen) {
            /* sleepers is raised before gen is checked again under the lock, and
               the caller reads it after raising gen (both seq_cst): either this
               thread sees the new gen or the caller sees it sleeping and
               broadcasts under the same lock; no wake-up is lost */
            pthread_mutex_lock(&p->mu);
            atomic_fetch_add(&p->sleepers, 1);
            while (atomic_load(&p->gen) == seen && !atomic_load(&p->stop))
                pthread_cond_wait(&p->wake, &p->mu);
            atomic_fetch_sub(&p->sleepers, 1);
            pthread_mutex_unlock(&p->mu);
        }
        if (atomic_load(&p->stop))
            return NULL;
        seen = atomic_load(&p->gen);
        run_share(p, wa->index);
        if (atomic_fetch_sub(&p->active, 1) == 1) {
            pthread_mutex_lock(&p->mu);
            pthread_cond_signal(&p->done);
            pthread_mutex_unlock(&p->mu);
        }
    }
}

td_pool *td_pool_create(int nthreads, char *msg, int msg_size)
{
    if (nthreads < 1 || nthreads > TD_POOL_MAX_THREADS) {
        snprintf(msg, (size_t)msg_size, "threads: must be in [1, %d] (got %d)",
                 TD_POOL_MAX_THREADS, nthreads);
        return NULL;
    }
    td_pool *p = calloc(1, sizeof *p);
    if (!p || (nthreads > 1 && (!(p->threads = calloc((size_t)nthreads - 1, sizeof(pthread_t))) ||
                                !(p->args = calloc((size_t)nthreads - 1, sizeof(worker_arg))))) ||
        !(p->ranges = aligned_alloc(sizeof(pool_range), (size_t)nthreads * sizeof(pool_range)))) {
        if (p) {
            free(p->threads);
            free(p->args);
        }
        free(p);
        snprintf(msg, (size_t)msg_size, "threads: out of memory for a pool of %d", nthreads);
        return NULL;
    }
    p->n = nthreads;
    for (int t = 0; t < nthreads; t++) {
        p->ranges[t].share = 1.0 / nthreads;
        p->ranges[t].ran = 0;
    }
    pthread_mutex_init(&p->mu, NULL);
    pthread_cond_init(&p->wake, NULL);
    pthread_cond_init(&p->done, NULL);
    atomic_init(&p->gen, 0);
    atomic_init(&p->next, 0);
    atomic_init(&p->active, 0);
    atomic_init(&p->sleepers, 0);
    for (int i = 0; i < nthreads - 1; i++) {
        p->args[i].pool = p;
        p->args[i].index = i + 1;
        int rc = pthread_create(&p->threads[i], NULL, worker, &p->args[i]);
        if (rc) {
            snprintf(msg, (size_t)msg_size, "threads: could not start thread %d of %d: %s",
                     i + 2, nthreads, strerror(rc));
            td_pool_free(p);
            return NULL;
        }
        p->started++;
    }
    return p;
}

void td_pool_free(td_pool *p)
{
    if (!p)
        return;
    pthread_mutex_lock(&p->mu);
    atomic_store(&p->stop, true);
    atomic_fetch_add(&p->gen, 1); /* spinning workers see it too */
    pthread_cond_broadcast(&p->wake);
    pthread_mutex_unlock(&p->mu);
    for (int i = 0; i < p->started; i++)
        pthread_join(p->threads[i], NULL);
    pthread_mutex_destroy(&p->mu);
    pthread_cond_destroy(&p->wake);
    pthread_cond_destroy(&p->done);
    free(p->threads);
    free(p->args);
    free(p->ranges);
    free(p);
}

int td_pool_threads(const td_pool *p)
{
    return p ? p->n : 1;
}

static void run(td_pool *p, td_pool_fn fn, void *arg, int nparts, int mode)
{
    if (!p || p->n == 1 || nparts <= 1) {
        for (int k = 0; k < nparts; k++)
            fn(arg, k);
        return;
    }
    p->fn = fn;
    p->arg = arg;
    p->nparts = nparts;
    p->mode = mode;
    if (mode == POOL_RANGES)
        ranges_begin(p, nparts);
    atomic_store(&p->next, 0);
    atomic_store(&p->active, p->n - 1);
    atomic_fetch_add(&p->gen, 1);
    if (atomic_load(&p->sleepers) > 0) {
        pthread_mutex_lock(&p->mu);
        pthread_cond_broadcast(&p->wake);
        pthread_mutex_unlock(&p->mu);
    }
    run_share(p, 0);
    int spins = 0;
    while (atomic_load(&p->active) != 0 && spins < POOL_SPINS) {
        cpu_relax();
        spins++;
    }
    pthread_mutex_lock(&p->mu);
    while (atomic_load(&p->active) != 0)
        pthread_cond_wait(&p->done, &p->mu);
    pthread_mutex_unlock(&p->mu);
    if (mode == POOL_RANGES)
        ranges_end(p, nparts);
}

void td_pool_run(td_pool *p, td_pool_fn fn, void *arg, int nparts)
{
    run(p, fn, arg, nparts, POOL_DYNAMIC);
}

void td_pool_run_static(td_pool *p, td_pool_fn fn, void *arg, int nparts)
{
    run(p, fn, arg, nparts, POOL_STATIC);
}

void td_pool_run_ranges(td_pool *p, td_pool_fn fn, void *arg, int nparts)
{
    run(p, fn, arg, nparts, POOL_RANGES);
}

int td_pool_cpu_count(void)
{
    cpu_set_t set;
    if (sched_getaffinity(0, sizeof set, &set) == 0) {
        int n = CPU_COUNT(&set);
        if (n >= 1)
            return n;
    }
    return 1;
}
