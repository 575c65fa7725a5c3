/* Memory per replica: the estimate a scene's ensemble.replicas is checked against. */
#include "tissued/ensemble.h"

#include <stdio.h>
#include <unistd.h>

/*
 * Heap of one prepared replica (sim, its scratch, the T1 lists, the state
 * saved by each td_ens_step), measured with mallinfo2 after td_ens_create and
 * 20 steps: 1720 bytes per cell at 16 cells, 1225 at 100, 1134-1144 from 1024 to
 * 40000, i.e. about 1140 per cell plus 9 KiB; rounded up (T1s grow cell lists).
 */
#define BYTES_PER_CELL 1200.0
#define BYTES_FIXED 10240.0

double td_ens_bytes_per_replica(int n_cells)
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
    if (b >= 1024.0 * 1024 * 1024)
        snprintf(buf, n, "%.3g GiB", b / (1024.0 * 1024 * 1024));
    else
        snprintf(buf, n, "%.3g MiB", b / (1024.0 * 1024));
}

td_status td_ens_check_memory(int replicas, int n_cells, td_error *err)
{
    double need = (double)replicas * td_ens_bytes_per_replica(n_cells);
    double have = physical_bytes();
    if (have > 0 && need > have) {
        char a[32], b[32];
        fmt_bytes(a, sizeof a, need);
        fmt_bytes(b, sizeof b, have);
        return td_fail(err, TD_ERR_INVALID,
                       "ensemble.replicas: %d replicas of %d cells need about %s; this machine "
                       "has %s", replicas, n_cells, a, b);
    }
    return TD_OK;
}
