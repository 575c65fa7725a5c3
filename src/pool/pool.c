/*
 * Fork-join worker pool (pthreads). A run writes (fn, arg, nparts, how) and
 * the run's number into each worker's slot, one cache line per thread that
 * its worker spins on, so that starting a run moves one line to each worker.
 * Every worker takes part in every run: dynamic runs claim parts from a
 * shared counter until none are left. A worker checks out by writing the
 * run's number into its slot's `done`; the caller runs parts too and
 * returns once every worker has checked out, so runs cannot overlap.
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
 * uses no CPU. Locks are taken only by a thread about to sleep and by one
 * that wakes a sleeper: a run whose threads all saw each other spinning
 * takes none (measured: an empty 2-thread run cost 0.53 us static and 1.0
 * to 1.8 us ranged with a lock on each side of every run).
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

/* Weight of the last run in a thread's running share of the ranged runs (a
   few runs to follow a change of a core's speed, enough to smooth one run). */
#define POOL_SHARE_GAIN 0.25

enum { POOL_DYNAMIC, POOL_STATIC, POOL_RANGES };
enum { POOL_POSTED = 0, POOL_JOINED = 1, POOL_SKIPPED = 2 };

/*
 * Thread t's slot: what the caller tells it about the current run (written
 * before `go`), its range of a ranged run as (front << 32) | back, back
 * exclusive (the owner takes the front, the others the back), and what it
 * reports (`ran`, written before `done`). One cache line.
 */
typedef struct {
    /* The run this thread is to join, as run << 2 | state: POOL_POSTED by the
       caller, POOL_JOINED by the thread as it starts, or POOL_SKIPPED by the
       caller when it has run every part before the thread started (a core the
       host took away for a while): one of the two wins the exchange. */
    _Alignas(64) atomic_uint go;
    atomic_uint done;            /* the last run it finished (run << 2) */
    bool skipped;                /* caller's: the thread sat out the current run */
    atomic_ullong fb;
    td_pool_fn fn;
    void *arg;
    int nparts, mode;
    int ran;                     /* parts it ran in its last ranged run */
    double share;                /* caller's: its running share of the ranged runs */
} pool_slot;

typedef struct {
    struct td_pool *pool;
    int index;              /* 1 .. n - 1: the caller is thread 0 */
} worker_arg;

struct td_pool {
    int n;                  /* threads in all, the caller's included */
    pthread_t *threads;     /* n - 1 workers */
    worker_arg *args;
    int started;
    unsigned gen;           /* the caller's: number of the last run */
    pool_slot *slots;       /* n */
    pthread_mutex_t mu;
    pthread_cond_t wake, done;
    _Alignas(64) atomic_int next; /* dynamic runs: next unclaimed part */
    _Alignas(64) atomic_int sleepers; /* workers waiting on `wake` (or about to) */
    atomic_int caller_waits;      /* the caller waits on `done` (or is about to) */
    atomic_bool stop;
    /* td_pool_get_stats: counted under mu, just before the condition waits */
    unsigned long worker_sleeps, caller_sleeps;
};

static inline void cpu_relax(void)
{
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
}

/* Take the front (own) or back (other's) part of a range; -1 when it is empty. */
static int range_take(pool_slot *r, bool front)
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

/* Thread t's share of the current run, as its slot describes it. */
static void run_share(td_pool *p, int t)
{
    pool_slot *s = &p->slots[t];
    td_pool_fn fn = s->fn;
    void *arg = s->arg;
    int nparts = s->nparts;
    if (s->mode == POOL_STATIC) {
        for (int k = t; k < nparts; k += p->n)
            fn(arg, k);
    } else if (s->mode == POOL_RANGES) {
        int k, ran = 0;
        while ((k = range_take(s, true)) >= 0) {
            fn(arg, k);
            ran++;
        }
        for (int i = 1; i < p->n; i++) {
            pool_slot *r = &p->slots[(t + i) % p->n];
            while ((k = range_take(r, false)) >= 0) {
                fn(arg, k);
                ran++;
            }
        }
        s->ran = ran;
    } else {
        for (;;) {
            int k = atomic_fetch_add(&p->next, 1);
            if (k >= nparts)
                break;
            fn(arg, k);
        }
    }
}

static void *worker(void *arg)
{
    const worker_arg *wa = arg;
    td_pool *p = wa->pool;
    pool_slot *slot = &p->slots[wa->index];
    unsigned seen = 0;
    for (;;) {
        int spins = 0;
        while (atomic_load(&slot->go) == seen && spins < POOL_SPINS) {
            cpu_relax();
            spins++;
        }
        if (atomic_load(&slot->go) == seen) {
            /* sleepers is raised before go is checked again under the lock, and
               the caller reads it after writing go (both seq_cst): either this
               thread sees the new run or the caller sees it sleeping and
               broadcasts under the same lock; no wake-up is lost */
            pthread_mutex_lock(&p->mu);
            atomic_fetch_add(&p->sleepers, 1);
            if (atomic_load(&slot->go) == seen && !atomic_load(&p->stop))
                p->worker_sleeps++;
            while (atomic_load(&slot->go) == seen && !atomic_load(&p->stop))
                pthread_cond_wait(&p->wake, &p->mu);
            atomic_fetch_sub(&p->sleepers, 1);
            pthread_mutex_unlock(&p->mu);
        }
        if (atomic_load(&p->stop))
            return NULL;
        unsigned posted = atomic_load(&slot->go);
        seen = posted;
        if ((posted & 3u) != POOL_POSTED)
            continue; /* the caller ran this one without us */
        if (!atomic_compare_exchange_strong(&slot->go, &seen, posted | POOL_JOINED))
            continue; /* skipped just now: seen holds the skipped value */
        seen = posted | POOL_JOINED;
        run_share(p, wa->index);
        atomic_store(&slot->done, posted);
        /* the same handshake the other way: the caller raises caller_waits
           before it looks at done under the lock */
        if (atomic_load(&p->caller_waits)) {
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
        !(p->slots = aligned_alloc(sizeof(pool_slot), (size_t)nthreads * sizeof(pool_slot)))) {
        if (p) {
            free(p->threads);
            free(p->args);
        }
        free(p);
        snprintf(msg, (size_t)msg_size, "threads: out of memory for a pool of %d", nthreads);
        return NULL;
    }
    p->n = nthreads;
    memset(p->slots, 0, (size_t)nthreads * sizeof(pool_slot));
    for (int t = 0; t < nthreads; t++) {
        atomic_init(&p->slots[t].go, 0);
        atomic_init(&p->slots[t].done, 0);
        atomic_init(&p->slots[t].fb, 0);
        p->slots[t].share = 1.0 / nthreads;
    }
    pthread_mutex_init(&p->mu, NULL);
    pthread_cond_init(&p->wake, NULL);
    pthread_cond_init(&p->done, NULL);
    atomic_init(&p->next, 0);
    atomic_init(&p->sleepers, 0);
    atomic_init(&p->caller_waits, 0);
    atomic_init(&p->stop, false);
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
    for (int t = 1; t < p->n; t++)
        atomic_fetch_add(&p->slots[t].go, 4); /* spinning workers see it too */
    pthread_cond_broadcast(&p->wake);
    pthread_mutex_unlock(&p->mu);
    for (int i = 0; i < p->started; i++)
        pthread_join(p->threads[i], NULL);
    pthread_mutex_destroy(&p->mu);
    pthread_cond_destroy(&p->wake);
    pthread_cond_destroy(&p->done);
    free(p->threads);
    free(p->args);
    free(p->slots);
    free(p);
}

int td_pool_threads(const td_pool *p)
{
    return p ? p->n : 1;
}

/* Cut nparts into ranges sized by the threads' shares: a core that ran more
   parts of the last runs (it is faster, or the other started late) begins
   with more, so that few parts change core, and those at the ranges' ends. */
static void ranges_begin(td_pool *p, int nparts)
{
    double acc = 0.0;
    unsigned long long f = 0;
    for (int t = 0; t < p->n; t++) {
        acc += p->slots[t].share;
        unsigned long long b = t == p->n - 1 ? (unsigned long long)nparts
                                              : (unsigned long long)(acc * nparts + 0.5);
        if (b < f)
            b = f;
        if (b > (unsigned long long)nparts)
            b = (unsigned long long)nparts;
        atomic_store(&p->slots[t].fb, (f << 32) | b);
        f = b;
    }
}

/* After a ranged run: each thread's share moves toward the part of the run it did. */
static void ranges_end(td_pool *p, int nparts)
{
    double sum = 0.0;
    for (int t = 0; t < p->n; t++) {
        pool_slot *s = &p->slots[t];
        s->share += POOL_SHARE_GAIN * ((double)s->ran / nparts - s->share);
        sum += s->share;
    }
    for (int t = 0; t < p->n; t++)
        p->slots[t].share /= sum;
}

static bool all_done(td_pool *p, unsigned posted)
{
    for (int t = 1; t < p->n; t++)
        if (!p->slots[t].skipped && atomic_load(&p->slots[t].done) != posted)
            return false;
    return true;
}

static void run(td_pool *p, td_pool_fn fn, void *arg, int nparts, int mode)
{
    if (!p || p->n == 1 || nparts <= 1) {
        for (int k = 0; k < nparts; k++)
            fn(arg, k);
        return;
    }
    unsigned posted = ++p->gen << 2 | POOL_POSTED;
    if (mode == POOL_RANGES)
        ranges_begin(p, nparts);
    else if (mode == POOL_DYNAMIC)
        atomic_store(&p->next, 0);
    for (int t = 0; t < p->n; t++) {
        pool_slot *s = &p->slots[t];
        s->fn = fn;
        s->arg = arg;
        s->nparts = nparts;
        s->mode = mode;
        s->skipped = false;
    }
    /* every slot is written before any worker starts: thieves read the others' ranges */
    for (int t = 1; t < p->n; t++)
        atomic_store(&p->slots[t].go, posted);
    if (atomic_load(&p->sleepers) > 0) {
        pthread_mutex_lock(&p->mu);
        pthread_cond_broadcast(&p->wake);
        pthread_mutex_unlock(&p->mu);
    }
    run_share(p, 0);
    int spins = 0;
    while (!all_done(p, posted) && spins < POOL_SPINS) {
        cpu_relax();
        spins++;
    }
    /* every part of a dynamic or ranged run is taken once the caller's share
       returns: a thread that has not started yet (its core taken away by the
       host, or asleep) has nothing left to do, and waiting for it to be
       scheduled would stall the run. Looked at only after the spin: in the
       common case the check would move each slot's line once more. */
    for (int t = 1; t < p->n && mode != POOL_STATIC && !all_done(p, posted); t++) {
        unsigned expect = posted;
        if (atomic_compare_exchange_strong(&p->slots[t].go, &expect, posted | POOL_SKIPPED)) {
            p->slots[t].skipped = true;
            p->slots[t].ran = 0;
        }
    }
    if (!all_done(p, posted)) {
        atomic_store(&p->caller_waits, 1);
        pthread_mutex_lock(&p->mu);
        if (!all_done(p, posted))
            p->caller_sleeps++;
        while (!all_done(p, posted))
            pthread_cond_wait(&p->done, &p->mu);
        pthread_mutex_unlock(&p->mu);
        atomic_store(&p->caller_waits, 0);
    }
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

void td_pool_get_stats(td_pool *p, td_pool_stats *st)
{
    memset(st, 0, sizeof *st);
    if (!p)
        return;
    pthread_mutex_lock(&p->mu);
    st->workers_asleep = atomic_load(&p->sleepers);
    st->worker_sleeps = p->worker_sleeps;
    st->caller_sleeps = p->caller_sleeps;
    st->runs = p->gen; /* the caller's; a part reads it after the run's go */
    pthread_mutex_unlock(&p->mu);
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
