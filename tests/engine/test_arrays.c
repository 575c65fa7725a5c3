/* The tissue's arrays (src/engine/sim.c array_alloc): every one aligned to a
   cache line, zeroed, and every one of at least a huge page (2 MiB) aligned
   to one and, where the kernel's transparent huge pages are in "madvise" or
   "always" mode, in a mapping the kernel may back with huge pages; through a
   stride growth (the cell lists are reallocated) and a step, freed clean
   (valgrind and ASan run this test too). */
#include "check.h"
#include "../../src/engine/sim_internal.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define HUGE ((uintptr_t)2 << 20)

typedef struct {
    const char *name;
    const void *p;
    size_t bytes;
} array;

static int arrays_of(const td_sim *s, array *a)
{
    size_t N = (size_t)s->n_cells, V = (size_t)s->n_vertices, E = (size_t)s->n_edges,
           S = (size_t)s->stride;
    int n = 0;
#define A(ptr, size) a[n++] = (array){#ptr, (ptr), (size)}
    A(s->cell_nv, N * sizeof(int));
    A(s->cell_v, N * S * sizeof(int));
    A(s->cell_e, N * S * sizeof(int));
    A(s->vnbr, 3 * V * sizeof(int));
    A(s->vedge, 3 * V * sizeof(int));
    A(s->edge_v, 2 * E * sizeof(int));
    A(s->sc.len, E * sizeof(double));
    A(s->sc.es, 2 * E * sizeof(td_v2));
    A(s->sc.fe, 2 * E * sizeof(td_v2));
    A(s->sc.pt, N * sizeof(td_v2));
    A(s->xbuf[1], V * sizeof(double));
    A(s->fbuf[0].wx, V * sizeof(double));
    A(s->area, N * sizeof(double));
    A(s->type, N);
    A(s->vstamp, V * sizeof(int64_t));
#undef A
    return n;
}

/* The kernel's THP mode, from "always [madvise] never": the bracketed word. */
static void thp_mode(char *mode, size_t size)
{
    snprintf(mode, size, "unknown");
    FILE *f = fopen("/sys/kernel/mm/transparent_hugepage/enabled", "r");
    char line[128];
    if (f && fgets(line, sizeof line, f)) {
        char *a = strchr(line, '['), *b = a ? strchr(a, ']') : NULL;
        if (a && b)
            snprintf(mode, size, "%.*s", (int)(b - a - 1), a + 1);
    }
    if (f)
        fclose(f);
}

/* Whether the mapping that holds address p says THPeligible: 1 in /proc/self/smaps
   (-1: no such line, an old kernel). */
static int thp_eligible(const void *p)
{
    FILE *f = fopen("/proc/self/smaps", "r");
    if (!f)
        return -1;
    char line[512];
    int inside = 0, found = -1;
    uintptr_t a = (uintptr_t)p;
    while (fgets(line, sizeof line, f)) {
        unsigned long lo, hi;
        if (sscanf(line, "%lx-%lx ", &lo, &hi) == 2 && strchr(line, '-') < strchr(line, ' ')) {
            inside = a >= lo && a < hi;
            continue;
        }
        int v;
        if (inside && sscanf(line, "THPeligible: %d", &v) == 1) {
            found = v;
            break;
        }
    }
    fclose(f);
    return found;
}

static void check_sim(const td_sim *s, const char *when, bool want_huge)
{
    array a[32];
    int n = arrays_of(s, a);
    char mode[32];
    thp_mode(mode, sizeof mode);
    bool thp = !strcmp(mode, "madvise") || !strcmp(mode, "always");
    int huge = 0;
    for (int i = 0; i < n; i++) {
        uintptr_t p = (uintptr_t)a[i].p;
        CHECK(p % 64 == 0, "%s: %s at %p is not cache-line aligned", when, a[i].name, a[i].p);
        if (a[i].bytes < HUGE)
            continue;
        huge++;
        CHECK(p % HUGE == 0, "%s: %s (%zu bytes) at %p is not huge-page aligned", when, a[i].name,
              a[i].bytes, a[i].p);
        if (thp) {
            int e = thp_eligible(a[i].p);
            CHECK(e != 0, "%s: %s's mapping is not THP-eligible (THP mode %s)", when, a[i].name, mode);
        }
    }
    CHECK(!want_huge || huge >= 4, "%s: only %d arrays of at least 2 MiB", when, huge);
}

int main(void)
{
    td_params p;
    td_params_default(&p);
    td_error err;
    /* 200 x 200 = 40 000 cells: the edge pairs (1.9 MB each of es, fe) and the
       cell lists at stride 16 (2.6 MB) are above 2 MiB; a small tissue has none */
    td_lattice small = {8, 8, 1.4, 1}, large = {200, 200, 1.4, 1};
    td_sim *s = td_sim_create(&small, &p, &err);
    CHECK(s != NULL, "%s", err.msg);
    if (s) {
        check_sim(s, "64 cells", false);
        td_sim_free(s);
    }
    s = td_sim_create(&large, &p, &err);
    CHECK(s != NULL, "%s", err.msg);
    if (!s)
        return 1;
    /* zeroed: arrays the lattice does not fill start at zero */
    bool zeroed = true;
    for (int i = 0; i < s->n_vertices; i++)
        zeroed = zeroed && s->xp[i] == 0.0 && s->yp[i] == 0.0 && s->fpred.fx[i] == 0.0;
    CHECK(zeroed, "the Heun scratch is not zeroed");
    check_sim(s, "40 000 cells", true);
    int old = s->stride;
    CHECK(td_sim_grow_stride(s, 2 * s->stride) == TD_OK, "grow stride");
    CHECK(s->stride == 2 * old, "stride %d", s->stride);
    check_sim(s, "after the stride grew", true);
    CHECK(td_sim_step(s, 2, &err) == TD_OK, "%s", err.msg);
    char mode[32];
    thp_mode(mode, sizeof mode);
    printf("arrays: THP mode %s\n", mode);
    td_sim_free(s);
    return check_summary("engine arrays");
}
