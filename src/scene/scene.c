/*
 * Scene parsing: JSON -> td_scene with every default filled, strict about
 * unknown keys, types and ranges (messages carry the key's path), and the
 * canonical JSON of the result (what a run or a checkpoint records).
 */
#include "tissued/scene.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "scene_json.h"
#include "tissued/pool.h"

#define DEFAULT_SIDE 10 /* 100 cells, the paper's N */
#define MAX_PREPARE_TIME 1e7
#define MAX_SCENE_BYTES (64L << 20)

static const char *const root_keys[] = {"name", "description", "tissue", "dynamics",
                                        "protocol", "observe", "threads", "ensemble",
                                        NULL};
/* The tissue section's own keys; its parameters come from the table. */
static const char *const tissue_keys[] = {"cells", "lattice", "prepare", NULL};
static const char *const lattice_keys[] = {"cols", "rows", NULL};
static const char *const prepare_keys[] = {"v", "Dr", "time", "relax_time",
                                           "motility_weight_sum", NULL};
static const char *const observe_keys[] = {"every", "snapshot_every", "stage_ends", "per_replica",
                                           "steady", NULL};
static const char *const steady_keys[] = {"min_strain", "min_time", "min_blocks", NULL};
/* The steady estimate's minimum span since a change: strain 1 under shear (the tissue's
   stress at the DST point reaches its plateau by strain 1 to 2.5, clients/README.md "Steady
   state"), time 100 at rest (50 times the polarity's persistence time 1/Dr at the paper's
   Dr = 0.5); 10 blocks in a window (Python's STEADY_BLOCKS). */
#define STEADY_MIN_STRAIN 1.0
#define STEADY_MIN_TIME 100.0
#define STEADY_MIN_BLOCKS 10
static const char *const ensemble_keys[] = {"replicas", NULL};

static td_status nomem(td_error *err, const char *what)
{
    return td_fail(err, TD_ERR_NOMEM, "%s: out of memory", what);
}

/* A parameter given in the wrong section gets a pointer to the right one. */
static const char *section_hint(const char *key, const char *here)
{
    const td_param_info *info = td_param_find(key);
    if (info && strcmp(info->section, here) != 0)
        return strcmp(info->section, "tissue") == 0 ? "it belongs in tissue"
                                                     : "it belongs in dynamics";
    return NULL;
}
static const char *tissue_hint(const char *key)
{
    return section_hint(key, "tissue");
}
static const char *dynamics_hint(const char *key)
{
    return section_hint(key, "dynamics");
}

static td_status parse_lattice_cells(const cJSON *cells, const cJSON *lattice, td_lattice *lat,
                                     td_error *err)
{
    td_status s;
    if (cells && lattice)
        return sj_fail(err, "tissue", "give either cells or lattice, not both");
    if (cells) {
        int64_t n;
        s = sj_integer(cells, "tissue.cells", 4, TD_SCENE_MAX_CELLS, &n, err);
        if (s != TD_OK)
            return s;
        int64_t k = (int64_t)llround(sqrt((double)n));
        if (k * k != n || k % 2 != 0)
            return sj_fail(err, "tissue.cells",
                           "must be k*k with k even, e.g. 16, 36, 64, 100, 144 (got %lld); "
                           "or give tissue.lattice {\"cols\": C, \"rows\": R} with R even",
                           (long long)n);
        lat->cols = lat->rows = (int)k;
        return TD_OK;
    }
    if (lattice) {
        int64_t cols = DEFAULT_SIDE, rows = DEFAULT_SIDE;
        s = sj_check_object(lattice, "tissue.lattice", lattice_keys, NULL, err);
        if (s != TD_OK)
            return s;
        const cJSON *c = cJSON_GetObjectItemCaseSensitive(lattice, "cols");
        const cJSON *r = cJSON_GetObjectItemCaseSensitive(lattice, "rows");
        if (c && (s = sj_integer(c, "tissue.lattice.cols", 2, TD_SCENE_MAX_CELLS / 2, &cols,
                                 err)) != TD_OK)
            return s;
        if (r && (s = sj_integer(r, "tissue.lattice.rows", 2, TD_SCENE_MAX_CELLS / 2, &rows,
                                 err)) != TD_OK)
            return s;
        if (rows % 2 != 0)
            return sj_fail(err, "tissue.lattice.rows",
                           "must be even for a periodic hexagonal lattice (got %lld)",
                           (long long)rows);
        if (cols * rows > TD_SCENE_MAX_CELLS)
            return sj_fail(err, "tissue.lattice", "too many cells: %lld x %lld > %d",
                           (long long)cols, (long long)rows, TD_SCENE_MAX_CELLS);
        lat->cols = (int)cols;
        lat->rows = (int)rows;
    }
    return TD_OK;
}

static td_status parse_prepare(const cJSON *obj, td_prepare *prep, td_error *err)
{
    td_status s = sj_check_object(obj, "tissue.prepare", prepare_keys, NULL, err);
    if (s != TD_OK)
        return s;
    struct {
        const char *key;
        double *field, max;
    } rows[] = {
        {"v", &prep->v, 1e4},
        {"Dr", &prep->Dr, 1e6},
        {"time", &prep->time, MAX_PREPARE_TIME},
        {"relax_time", &prep->relax_time, MAX_PREPARE_TIME},
        {"motility_weight_sum", &prep->motility_weight_sum, 10.0},
    };
    for (size_t i = 0; i < sizeof rows / sizeof rows[0]; i++) {
        const cJSON *it = cJSON_GetObjectItemCaseSensitive(obj, rows[i].key);
        char path[SJ_PATH_MAX];
        sj_join(path, "tissue.prepare", rows[i].key);
        if (it && (s = sj_number_range(it, path, 0, false, rows[i].max, false, rows[i].field,
                                       err)) != TD_OK)
            return s;
    }
    return TD_OK;
}

/* The parameter table's rows that live in this section: live rows into the params,
   fixed rows into the lattice. */
static void *row_base(const td_param_info *info, td_scene *sc)
{
    return info->live ? (void *)&sc->params : (void *)&sc->lattice;
}

static td_status parse_section_params(const cJSON *obj, const char *section, td_scene *sc,
                                      td_error *err)
{
    int n;
    const td_param_info *tab = td_param_table(&n);
    for (int i = 0; i < n; i++) {
        if (strcmp(tab[i].section, section) != 0)
            continue;
        const cJSON *it = cJSON_GetObjectItemCaseSensitive(obj, tab[i].name);
        char path[SJ_PATH_MAX];
        sj_join(path, section, tab[i].name);
        td_status s;
        if (it && (s = td_param_from_json(&tab[i], it, path, row_base(&tab[i], sc), err)) != TD_OK)
            return s;
    }
    return TD_OK;
}

/* A section's allowed keys: its own (may be NULL) and the table's rows in it. */
static void section_keys(const char *section, const char *const *own, const char **keys, int cap)
{
    int n, k = 0;
    const td_param_info *tab = td_param_table(&n);
    for (; own && *own && k < cap - 1; own++)
        keys[k++] = *own;
    for (int i = 0; i < n && k < cap - 1; i++)
        if (strcmp(tab[i].section, section) == 0)
            keys[k++] = tab[i].name;
    keys[k] = NULL;
}

static td_status parse_tissue(const cJSON *t, td_scene *sc, td_error *err)
{
    const char *keys[48];
    section_keys("tissue", tissue_keys, keys, 48);
    td_status s = sj_check_object(t, "tissue", keys, tissue_hint, err);
    if (s != TD_OK)
        return s;
    s = parse_lattice_cells(cJSON_GetObjectItemCaseSensitive(t, "cells"),
                            cJSON_GetObjectItemCaseSensitive(t, "lattice"), &sc->lattice, err);
    if (s != TD_OK)
        return s;
    if ((s = parse_section_params(t, "tissue", sc, err)) != TD_OK)
        return s;
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(t, "prepare");
    if (it && (s = parse_prepare(it, &sc->prepare, err)) != TD_OK)
        return s;
    return TD_OK;
}

static td_status parse_dynamics(const cJSON *d, td_scene *sc, td_error *err)
{
    const char *keys[48];
    section_keys("dynamics", NULL, keys, 48);
    td_status s = sj_check_object(d, "dynamics", keys, dynamics_hint, err);
    if (s != TD_OK)
        return s;
    return parse_section_params(d, "dynamics", sc, err);
}

static td_status parse_observe(const cJSON *o, td_observe *obs, td_error *err)
{
    td_status s = sj_check_object(o, "observe", observe_keys, NULL, err);
    if (s != TD_OK)
        return s;
    int64_t v;
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(o, "every");
    if (it) {
        if ((s = sj_integer(it, "observe.every", 0, 1000000000, &v, err)) != TD_OK)
            return s;
        obs->every = (int)v;
    }
    it = cJSON_GetObjectItemCaseSensitive(o, "snapshot_every");
    if (it) {
        if ((s = sj_integer(it, "observe.snapshot_every", 0, 1000000000, &v, err)) != TD_OK)
            return s;
        obs->snapshot_every = (int)v;
    }
    it = cJSON_GetObjectItemCaseSensitive(o, "stage_ends");
    if (it && (s = sj_bool(it, "observe.stage_ends", &obs->stage_ends, err)) != TD_OK)
        return s;
    it = cJSON_GetObjectItemCaseSensitive(o, "per_replica");
    if (it && (s = sj_bool(it, "observe.per_replica", &obs->per_replica, err)) != TD_OK)
        return s;
    const cJSON *st = cJSON_GetObjectItemCaseSensitive(o, "steady");
    if (!st)
        return TD_OK;
    if ((s = sj_check_object(st, "observe.steady", steady_keys, NULL, err)) != TD_OK)
        return s;
    if ((it = cJSON_GetObjectItemCaseSensitive(st, "min_strain")) &&
        (s = sj_number_range(it, "observe.steady.min_strain", 0, false, 1e6, false,
                             &obs->steady_min_strain, err)) != TD_OK)
        return s;
    if ((it = cJSON_GetObjectItemCaseSensitive(st, "min_time")) &&
        (s = sj_number_range(it, "observe.steady.min_time", 0, false, 1e9, false,
                             &obs->steady_min_time, err)) != TD_OK)
        return s;
    if ((it = cJSON_GetObjectItemCaseSensitive(st, "min_blocks"))) {
        if ((s = sj_integer(it, "observe.steady.min_blocks", 4, 1000, &v, err)) != TD_OK)
            return s;
        obs->steady_min_blocks = (int)v;
    }
    return TD_OK;
}

/* "ensemble": {"replicas": R}; R is checked against memory once the tissue's size is known. */
static td_status parse_ensemble(const cJSON *o, td_scene *sc, td_error *err)
{
    td_status s = sj_check_object(o, "ensemble", ensemble_keys, NULL, err);
    if (s != TD_OK)
        return s;
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(o, "replicas");
    int64_t r;
    if (it) {
        if ((s = sj_integer(it, "ensemble.replicas", 1, TD_SCENE_MAX_REPLICAS, &r, err)) != TD_OK)
            return s;
        sc->replicas = (int)r;
    }
    return td_scene_check_replicas(sc->replicas, sc->lattice.cols * sc->lattice.rows, err);
}

static void set_defaults(td_scene *sc)
{
    memset(sc, 0, sizeof *sc);
    sc->lattice.cols = DEFAULT_SIDE;
    sc->lattice.rows = DEFAULT_SIDE;
    int n;
    const td_param_info *tab = td_param_table(&n);
    for (int i = td_param_n_live(); i < n; i++)
        td_param_put(&tab[i], &sc->lattice, tab[i].def);
    td_prepare_default(&sc->prepare);
    td_params_default(&sc->params);
    sc->observe.every = 100;
    sc->observe.snapshot_every = 0;
    sc->observe.stage_ends = true;
    sc->observe.per_replica = false;
    sc->observe.steady_min_strain = STEADY_MIN_STRAIN;
    sc->observe.steady_min_time = STEADY_MIN_TIME;
    sc->observe.steady_min_blocks = STEADY_MIN_BLOCKS;
    sc->replicas = 1;
}

/* Every number below item becomes its exact text (td_sample_number's raw item). */
static bool exact_numbers(cJSON *item)
{
    for (cJSON *c = item ? item->child : NULL; c; c = c->next) {
        if (cJSON_IsNumber(c)) {
            cJSON *n = td_sample_number(c->valuedouble);
            if (!n)
                return false;
            /* the key moves to the new item (ReplaceItemViaPointer keeps none) */
            n->string = c->string;
            n->type |= c->type & cJSON_StringIsConst;
            c->string = NULL;
            cJSON_ReplaceItemViaPointer(item, c, n); /* cannot fail: c is item's child */
            c = n;
        } else if (!exact_numbers(c)) {
            return false;
        }
    }
    return true;
}

char *td_json_print_exact(const cJSON *item)
{
    cJSON *copy = cJSON_Duplicate(item, true);
    char *text = copy && exact_numbers(copy) ? cJSON_PrintUnformatted(copy) : NULL;
    cJSON_Delete(copy);
    if (!text)
        return NULL;
    char *out = strdup(text); /* cJSON's allocator may not be malloc */
    cJSON_free(text);
    return out;
}

/* The canonical JSON: every key, defaults filled, in a fixed order; malloc'd. */
static char *canonical_json(const td_scene *sc, const char *description)
{
    cJSON *root = cJSON_CreateObject();
    if (!root)
        return NULL;
    cJSON_AddStringToObject(root, "name", sc->name);
    if (description)
        cJSON_AddStringToObject(root, "description", description);

    cJSON *t = cJSON_AddObjectToObject(root, "tissue");
    cJSON *d = cJSON_AddObjectToObject(root, "dynamics");
    if (t && sc->lattice.cols == sc->lattice.rows) {
        cJSON_AddNumberToObject(t, "cells", (double)sc->lattice.cols * sc->lattice.rows);
    } else if (t) {
        cJSON *l = cJSON_AddObjectToObject(t, "lattice");
        cJSON_AddNumberToObject(l, "cols", sc->lattice.cols);
        cJSON_AddNumberToObject(l, "rows", sc->lattice.rows);
    }
    int n;
    const td_param_info *tab = td_param_table(&n);
    for (int i = 0; i < n; i++) {
        cJSON *sec = strcmp(tab[i].section, "tissue") == 0 ? t : d;
        if (sec)
            cJSON_AddItemToObject(sec, tab[i].name,
                                  td_param_to_json(&tab[i], tab[i].live ? (const void *)&sc->params
                                                                        : (const void *)&sc->lattice));
    }
    if (t) {
        cJSON *p = cJSON_AddObjectToObject(t, "prepare");
        cJSON_AddNumberToObject(p, "v", sc->prepare.v);
        cJSON_AddNumberToObject(p, "Dr", sc->prepare.Dr);
        cJSON_AddNumberToObject(p, "time", sc->prepare.time);
        cJSON_AddNumberToObject(p, "relax_time", sc->prepare.relax_time);
        cJSON_AddNumberToObject(p, "motility_weight_sum", sc->prepare.motility_weight_sum);
    }
    cJSON *proto = td_schedule_to_json(sc->stages, sc->n_stages);
    if (proto)
        cJSON_AddItemToObject(root, "protocol", proto);
    cJSON *o = cJSON_AddObjectToObject(root, "observe");
    if (o) {
        cJSON_AddNumberToObject(o, "every", sc->observe.every);
        cJSON_AddNumberToObject(o, "snapshot_every", sc->observe.snapshot_every);
        cJSON_AddBoolToObject(o, "stage_ends", sc->observe.stage_ends);
        cJSON_AddBoolToObject(o, "per_replica", sc->observe.per_replica);
        cJSON *st = cJSON_AddObjectToObject(o, "steady");
        if (st) {
            cJSON_AddNumberToObject(st, "min_strain", sc->observe.steady_min_strain);
            cJSON_AddNumberToObject(st, "min_time", sc->observe.steady_min_time);
            cJSON_AddNumberToObject(st, "min_blocks", sc->observe.steady_min_blocks);
        }
    }
    cJSON *en = cJSON_AddObjectToObject(root, "ensemble");
    if (en)
        cJSON_AddNumberToObject(en, "replicas", sc->replicas);
    /* only when given: its default is the machine's, and it changes no result */
    if (sc->threads > 0)
        cJSON_AddNumberToObject(root, "threads", sc->threads);
    char *text = td_json_print_exact(root); /* the seed and every value read back exactly */
    cJSON_Delete(root);
    return text;
}

/* cJSON allocates with malloc by default; copy so td_scene_free can use free(). */
static char *dup_string(const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = malloc(n);
    if (d)
        memcpy(d, s, n);
    return d;
}

td_status td_scene_from_cjson(const cJSON *root, td_scene *out, td_error *err)
{
    td_scene sc;
    td_status s;
    set_defaults(&sc);
    memset(out, 0, sizeof *out);
    if (!cJSON_IsObject(root))
        return sj_fail(err, "scene", "must be a JSON object");
    if ((s = sj_check_object(root, "", root_keys, NULL, err)) != TD_OK)
        return s;

    const char *name = "", *description = NULL;
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(root, "name");
    if (it) {
        if (!cJSON_IsString(it))
            return sj_fail(err, "name", "must be a string");
        name = it->valuestring;
    }
    it = cJSON_GetObjectItemCaseSensitive(root, "description");
    if (it) {
        if (!cJSON_IsString(it))
            return sj_fail(err, "description", "must be a string");
        description = it->valuestring;
    }
    if ((it = cJSON_GetObjectItemCaseSensitive(root, "tissue")) &&
        (s = parse_tissue(it, &sc, err)) != TD_OK)
        return s;
    if ((it = cJSON_GetObjectItemCaseSensitive(root, "dynamics")) &&
        (s = parse_dynamics(it, &sc, err)) != TD_OK)
        return s;
    td_error e = {0};
    if (td_params_validate(&sc.params, &e) != TD_OK)
        return sj_fail(err, "dynamics", "%s", e.msg);
    if ((it = cJSON_GetObjectItemCaseSensitive(root, "observe")) &&
        (s = parse_observe(it, &sc.observe, err)) != TD_OK)
        return s;
    if ((it = cJSON_GetObjectItemCaseSensitive(root, "ensemble")) &&
        (s = parse_ensemble(it, &sc, err)) != TD_OK)
        return s;

    if ((it = cJSON_GetObjectItemCaseSensitive(root, "threads"))) {
        if (!cJSON_IsNumber(it))
            return sj_fail(err, "threads", "must be an integer in [1, %d] (got a %s)",
                           TD_POOL_MAX_THREADS, cJSON_IsString(it) ? "string" : "non-number");
        if (it->valuedouble != floor(it->valuedouble) || !(fabs(it->valuedouble) < 1e9))
            return sj_fail(err, "threads", "must be an integer in [1, %d] (got %g)",
                           TD_POOL_MAX_THREADS, it->valuedouble);
        if ((s = td_threads_check((long)it->valuedouble, "threads", err)) != TD_OK)
            return s;
        sc.threads = (int)it->valuedouble;
    }

    it = cJSON_GetObjectItemCaseSensitive(root, "protocol");
    if (it) {
        if ((s = td_schedule_from_cjson(it, &sc.stages, &sc.n_stages, err)) != TD_OK)
            return s;
    } else {
        sc.stages = calloc(1, sizeof *sc.stages);
        if (!sc.stages)
            return nomem(err, "protocol");
        sc.n_stages = 1;
        td_params_default(&sc.stages[0].set_values);
        sc.stages[0].kind = TD_FOR_STRAIN;
        sc.stages[0].amount = 1.0;
    }
    if ((s = td_schedule_check(sc.stages, sc.n_stages, &sc.params, err)) != TD_OK) {
        free(sc.stages);
        return s;
    }
    sc.name = dup_string(name);
    sc.json = sc.name ? canonical_json(&sc, description) : NULL; /* malloc'd */
    if (!sc.json) {
        free(sc.stages);
        free(sc.name);
        return nomem(err, "scene");
    }
    *out = sc;
    return TD_OK;
}

/* Line and column of a byte offset, for syntax errors. */
static void line_col(const char *text, const char *at, int *line, int *col)
{
    *line = 1;
    *col = 1;
    for (const char *c = text; c < at && *c; c++) {
        if (*c == '\n') {
            ++*line;
            *col = 1;
        } else {
            ++*col;
        }
    }
}

td_status td_scene_parse(const char *json_text, td_scene *out, td_error *err)
{
    memset(out, 0, sizeof *out);
    const char *end = NULL;
    cJSON *root = cJSON_ParseWithOpts(json_text, &end, true);
    if (!root) {
        int line, col;
        line_col(json_text, end ? end : json_text, &line, &col);
        return sj_fail(err, "scene", "invalid JSON at line %d, column %d", line, col);
    }
    td_status s = td_scene_from_cjson(root, out, err);
    cJSON_Delete(root);
    return s;
}

td_status td_scene_default(td_scene *out, td_error *err)
{
    return td_scene_parse("{}", out, err);
}

/* Whole stream into a NUL-terminated buffer. */
static td_status read_all(FILE *f, const char *path, char **text, td_error *err)
{
    size_t cap = 4096, len = 0;
    char *buf = malloc(cap);
    if (!buf)
        return nomem(err, path);
    for (;;) {
        if (len + 1 >= cap) {
            if (cap >= (size_t)MAX_SCENE_BYTES) {
                free(buf);
                return sj_fail(err, path, "scene file larger than %ld bytes", MAX_SCENE_BYTES);
            }
            char *nb = realloc(buf, cap * 2);
            if (!nb) {
                free(buf);
                return nomem(err, path);
            }
            buf = nb;
            cap *= 2;
        }
        size_t got = fread(buf + len, 1, cap - 1 - len, f);
        len += got;
        if (got == 0)
            break;
    }
    if (ferror(f)) {
        free(buf);
        return sj_fail(err, path, "read error");
    }
    buf[len] = '\0';
    if (strlen(buf) != len) {
        free(buf);
        return sj_fail(err, path, "contains a NUL byte (not a JSON text)");
    }
    *text = buf;
    return TD_OK;
}

td_status td_scene_read_text(const char *path, char **text, td_error *err)
{
    *text = NULL;
    bool is_stdin = strcmp(path, "-") == 0;
    const char *name = is_stdin ? "stdin" : path;
    FILE *f = is_stdin ? stdin : fopen(path, "rb");
    if (!f)
        return sj_fail(err, path, "cannot open: %s", strerror(errno));
    struct stat sb;
    if (!is_stdin && fstat(fileno(f), &sb) == 0 && S_ISDIR(sb.st_mode)) {
        fclose(f);
        return sj_fail(err, path, "is a directory, not a scene file");
    }
    char *buf = NULL;
    td_status s = read_all(f, name, &buf, err);
    if (!is_stdin)
        fclose(f);
    if (s != TD_OK)
        return s;
    if (strspn(buf, " \t\r\n") == strlen(buf)) {
        free(buf);
        return sj_fail(err, name, "empty (the scene with every default is {})");
    }
    *text = buf;
    return TD_OK;
}

td_status td_scene_load_file(const char *path, td_scene *out, td_error *err)
{
    memset(out, 0, sizeof *out);
    char *text = NULL;
    td_status s = td_scene_read_text(path, &text, err);
    if (s != TD_OK)
        return s;
    s = td_scene_parse(text, out, err);
    free(text);
    return s;
}

void td_scene_free(td_scene *s)
{
    if (!s)
        return;
    free(s->stages);
    free(s->name);
    free(s->json);
    memset(s, 0, sizeof *s);
}

td_status td_threads_check(long threads, const char *what, td_error *err)
{
    if (threads < 1 || threads > TD_POOL_MAX_THREADS) {
        if (err) {
            td_fail(err, TD_ERR_INVALID, "%s: must be an integer in [1, %d] (got %ld)", what, TD_POOL_MAX_THREADS, threads);
        }
        return TD_ERR_INVALID;
    }
    return TD_OK;
}

td_status td_threads_parse(const char *text, const char *what, int *out, td_error *err)
{
    char *end = NULL;
    errno = 0;
    long v = strtol(text, &end, 10);
    if (!*text || *end || errno) {
        if (err) {
            td_fail(err, TD_ERR_INVALID, "%s: must be an integer in [1, %d] (got '%.40s')", what, TD_POOL_MAX_THREADS, text);
        }
        return TD_ERR_INVALID;
    }
    td_status st = td_threads_check(v, what, err);
    if (st == TD_OK)
        *out = (int)v;
    return st;
}

int td_scene_threads(const td_scene *s)
{
    return s->threads > 0 ? s->threads : td_pool_cpu_count();
}

td_sim *td_scene_build(const td_scene *s, int64_t *t1_during_prepare, td_error *err)
{
    return td_scene_build_cancellable(s, NULL, t1_during_prepare, err);
}

td_sim *td_scene_build_cancellable(const td_scene *s, const atomic_int *cancel,
                                   int64_t *t1_during_prepare, td_error *err)
{
    td_sim *sim = td_sim_create_cancellable(&s->lattice, &s->params, cancel, err);
    if (!sim)
        return NULL;
    /* before the preparation, which is most of the steps of a short run */
    if (td_sim_set_threads(sim, td_scene_threads(s), err) != TD_OK) {
        td_sim_free(sim);
        return NULL;
    }
    if (td_sim_prepare_cancellable(sim, &s->prepare, cancel, t1_during_prepare, err) != TD_OK) {
        td_sim_free(sim);
        return NULL;
    }
    return sim;
}
