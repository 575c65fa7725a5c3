/*
 * tissued worker pool: a fixed set of threads that run a function over
 * numbered parts, fork-join. Its own small library (src/pool/), no global
 * state: whoever creates a pool passes it to what should use it. The engine
 * runs a large tissue's passes on one (td_sim_set_threads, td_sim_attach_pool);
 * an ensemble layer can run replicas on the same pool (one part per replica)
 * and give each sim none.
 *
 * td_pool_run(pool, fn, arg, nparts) calls fn(arg, k) once for each part
 * k in [0, nparts), spread over the pool's threads and the calling thread,
 * and returns when all have returned. Which thread runs which part is not
 * fixed: callers that want results independent of the thread count make
 * each part's work depend on k alone (the engine's parts are fixed ranges).
 * One run at a time per pool; fn must not call td_pool_run on the same pool.
 */
#ifndef TISSUED_POOL_H
#define TISSUED_POOL_H

/* Most threads a pool may have; more is an error, not a silent cap. */
#define TD_POOL_MAX_THREADS 256

typedef struct td_pool td_pool;
typedef void (*td_pool_fn)(void *arg, int part);

/*
 * A pool of nthreads threads in all, the caller's included (so nthreads - 1
 * are started; 1 starts none). Returns NULL with a message in msg (of size
 * msg_size) when nthreads is out of [1, TD_POOL_MAX_THREADS] or threads
 * cannot be started.
 */
td_pool *td_pool_create(int nthreads, char *msg, int msg_size);
void td_pool_free(td_pool *pool);
int td_pool_threads(const td_pool *pool);
void td_pool_run(td_pool *pool, td_pool_fn fn, void *arg, int nparts);
/* The same with a fixed assignment: part k runs on thread k mod n (thread 0
   is the caller), so that runs which split the same data alike keep each
   range in one core's cache. For equal parts; a slow part is not shared out. */
void td_pool_run_static(td_pool *pool, td_pool_fn fn, void *arg, int nparts);
/* The same cut into n contiguous ranges of parts, range t begun by thread t
   from its front (the caller is thread 0); a thread done with its own range
   takes the parts left in the others' ranges from their back ends. Each core
   keeps its range in its cache from run to run (as static), and a core that
   runs slower, or starts late, does not hold up the run: for many small
   parts (the engine uses 32 per thread). */
void td_pool_run_ranges(td_pool *pool, td_pool_fn fn, void *arg, int nparts);

/*
 * What the pool's threads are doing, for tests and diagnostics. Read under
 * the pool's lock, which a thread holds from the moment it counts itself
 * asleep until it is in its condition wait: a worker counted in
 * workers_asleep is waiting there for the next run (not spinning), and
 * caller_sleeps has grown once the caller is waiting there for a worker to
 * finish. runs counts the runs handed to the workers (a run of one part, or
 * on a pool of one thread, is the caller's alone and not counted). Call it
 * from the pool's caller between runs, or from a part of a run.
 */
typedef struct {
    int workers_asleep;          /* workers waiting for a run now */
    unsigned long worker_sleeps; /* times a worker went to sleep waiting for a run */
    unsigned long caller_sleeps; /* times the caller went to sleep waiting for workers */
    unsigned long runs;          /* runs handed to the workers */
} td_pool_stats;
void td_pool_get_stats(td_pool *pool, td_pool_stats *stats);

/* Processors available to this process (sched affinity), at least 1. */
int td_pool_cpu_count(void);

#endif
