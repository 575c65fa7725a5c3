/* Memory per replica: the estimate a scene's ensemble.replicas is checked against. */
#include "tissued/scene.h"

#include <stdio.h>
#include <unistd.h>

/*
 * Heap of one prepared replica (sim, its scratch, the T1 lists, the state
 * the ensemble saves at each step call), measured with mallinfo2 after
 * td_ens_create with the default preparation and a step: 161 kB at 100 cells,
 * 1.22 MB at 1024 (and, with a short preparation, 11.4 MB at 10000): about
 * 1150 bytes a cell plus some 45 kB; rounded up (T1s grow the cell lists).
 */
#define BYTES_PER_CELL 1200.0
#define BYTES_FIXED 49152.0

double td_scene_replica_bytes(int n_cells)
{
    return BYTES_FIXED + BYTES_PER_CELL * (n_cells > 0 ? n_cells : 0);
}

static double physical_bytes(void)
{
    long pages = sysconf(_SC_PHYS_PAGES), size = sysconf(_SC_PAGESIZE);
    return pages > 0 && size > 0 ? (double)pages * (double)size : 0;
}

static void fmt_bytes(char *buf, size_t n, double b)
{
    static const char *const unit[] = {"bytes", "KiB", "MiB", "GiB", "TiB", "PiB"};
    int u = 0;
    while (b >= 1024.0 && u < 5) {
        b /= 1024.0;
        u++;
    }
    snprintf(buf, n, b < 10 && u > 0 ? "%.1f %s" : "%.0f %s", b, unit[u]);
}

td_status td_scene_check_replicas(int64_t replicas, int n_cells, td_error *err)
{
    if (replicas < 1 || replicas > TD_SCENE_MAX_REPLICAS)
        return td_fail(err, TD_ERR_INVALID, "ensemble.replicas: must be in [1, %d] (got %lld)",
                       TD_SCENE_MAX_REPLICAS, (long long)replicas);
    double need = (double)replicas * td_scene_replica_bytes(n_cells);
    double have = physical_bytes();
    if (have > 0 && need > have) {
        char a[32], b[32], c[32];
        fmt_bytes(a, sizeof a, need);
        fmt_bytes(b, sizeof b, have);
        fmt_bytes(c, sizeof c, td_scene_replica_bytes(n_cells));
        return td_fail(err, TD_ERR_INVALID,
                       "ensemble.replicas: %lld replicas of %d cells need about %s; this machine "
                       "has %s (about %s per replica)", (long long)replicas, n_cells, a, b, c);
    }
    return TD_OK;
}
