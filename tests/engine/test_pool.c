/* The worker pool: every part runs exactly once per run, for any thread and
   part counts, runs do not overlap, and bad sizes are refused. */
#include "check.h"
#include "tissued/pool.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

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
                bool fixed = rep % 2 == 1;
                if (fixed)
                    td_pool_run_static(p, part, &j, n);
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
    printf("%s pool\n", check_failures ? "FAIL" : "ok");
    return check_failures ? 1 : 0;
}
