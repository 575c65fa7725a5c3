/*
 * The full state: as JSON (the snapshot command) and as a stream message
 * (a JSON header naming the binary frames that follow, little-endian).
 */
#include "snapshot.h"
#include "streams.h"
#include "server_internal.h"

#include <stdlib.h>
#include <string.h>

typedef struct {
    int n_cells, n_vertices, n_entries;
    double *area, *perimeter, *pressure, *tension;
    int *offsets, *indices;
} cell_data;

static void cell_data_free(cell_data *c)
{
    free(c->area);
    free(c->perimeter);
    free(c->pressure);
    free(c->tension);
    free(c->offsets);
    free(c->indices);
}

static td_status cell_data_get(td_sim *sim, cell_data *c, td_error *err)
{
    memset(c, 0, sizeof *c);
    td_view v;
    td_sim_view(sim, &v);
    c->n_cells = v.n_cells;
    c->n_vertices = v.n_vertices;
    c->n_entries = td_sim_total_cell_vertices(sim);
    size_t n = (size_t)v.n_cells;
    c->area = malloc(sizeof(double) * n);
    c->perimeter = malloc(sizeof(double) * n);
    c->pressure = malloc(sizeof(double) * n);
    c->tension = malloc(sizeof(double) * n);
    c->offsets = malloc(sizeof(int) * (n + 1));
    c->indices = malloc(sizeof(int) * (size_t)c->n_entries);
    if (!c->area || !c->perimeter || !c->pressure || !c->tension || !c->offsets || !c->indices) {
        cell_data_free(c);
        return td_fail(err, TD_ERR_NOMEM, "out of memory for a snapshot");
    }
    td_cell_fields f = {.area = c->area, .perimeter = c->perimeter, .pressure = c->pressure,
                        .tension = c->tension};
    td_status st = td_sim_cell_fields(sim, &f, err);
    if (st != TD_OK) {
        cell_data_free(c);
        return st;
    }
    td_sim_cells_csr(sim, c->offsets, c->indices);
    return TD_OK;
}

/* The common header of replica r's snapshot (command reply and stream message). */
static cJSON *header_fields(td_server *srv, td_sim *sim, int r)
{
    td_view v;
    td_sim_view(sim, &v);
    cJSON *o = cJSON_CreateObject();
    cJSON_AddNumberToObject(o, "step", (double)v.step);
    cJSON_AddNumberToObject(o, "time", v.time);
    cJSON_AddNumberToObject(o, "strain", v.gamma);
    cJSON_AddNumberToObject(o, "offset", v.delta);
    cJSON *box = cJSON_AddObjectToObject(o, "box");
    cJSON_AddNumberToObject(box, "Lx", v.Lx);
    cJSON_AddNumberToObject(box, "Ly", v.Ly);
    cJSON_AddNumberToObject(o, "n_cells", v.n_cells);
    cJSON_AddNumberToObject(o, "n_vertices", v.n_vertices);
    cJSON_AddNumberToObject(o, "n_cell_entries", td_sim_total_cell_vertices(sim));
    cJSON_AddNumberToObject(o, "t1_count", (double)v.t1_count);
    cJSON_AddNumberToObject(o, "replica", r);
    cJSON_AddNumberToObject(o, "replicas", td_ens_replicas(srv->ens));
    return o;
}

cJSON *srv_snapshot_json(td_server *srv, int replica, bool with_arrays, td_error *err)
{
    td_sim *sim = td_ens_sim(srv->ens, replica);
    if (!sim) {
        td_fail(err, TD_ERR_INVALID, "replica %d out of range [0, %d]", replica, td_ens_replicas(srv->ens) - 1);
        return NULL;
    }
    cJSON *o = header_fields(srv, sim, replica);
    td_params p;
    srv_params(srv, &p);
    cJSON_AddItemToObject(o, "params", td_params_to_json(&p));
    cJSON_AddItemToObject(o, "sequences", srv_sequences_json(srv));
    if (!with_arrays)
        return o;
    cell_data c;
    if (cell_data_get(sim, &c, err) != TD_OK) {
        cJSON_Delete(o);
        return NULL;
    }
    td_view v;
    td_sim_view(sim, &v);
    cJSON_AddItemToObject(o, "x", cJSON_CreateDoubleArray(v.x, v.n_vertices));
    cJSON_AddItemToObject(o, "y", cJSON_CreateDoubleArray(v.y, v.n_vertices));
    cJSON_AddItemToObject(o, "cell_offsets", cJSON_CreateIntArray(c.offsets, c.n_cells + 1));
    cJSON_AddItemToObject(o, "cell_indices", cJSON_CreateIntArray(c.indices, c.n_entries));
    cJSON_AddItemToObject(o, "area", cJSON_CreateDoubleArray(c.area, c.n_cells));
    cJSON_AddItemToObject(o, "perimeter", cJSON_CreateDoubleArray(c.perimeter, c.n_cells));
    cJSON_AddItemToObject(o, "A0", cJSON_CreateDoubleArray(v.A0, c.n_cells));
    cJSON_AddItemToObject(o, "P0", cJSON_CreateDoubleArray(v.P0, c.n_cells));
    cJSON_AddItemToObject(o, "tension", cJSON_CreateDoubleArray(c.tension, c.n_cells));
    cJSON_AddItemToObject(o, "pressure", cJSON_CreateDoubleArray(c.pressure, c.n_cells));
    cJSON_AddItemToObject(o, "polarity", cJSON_CreateDoubleArray(v.theta, c.n_cells));
    cJSON *types = cJSON_AddArrayToObject(o, "cell_type");
    for (int i = 0; i < c.n_cells; i++)
        cJSON_AddItemToArray(types, cJSON_CreateNumber(v.cell_type[i]));
    cell_data_free(&c);
    return o;
}

/* ---- binary frames ---- */

static bool host_is_little_endian(void)
{
    const uint16_t one = 1;
    unsigned char b;
    memcpy(&b, &one, 1);
    return b == 1;
}

/* Copy n items of size sz to out in little-endian byte order. */
static void to_le(void *out, const void *in, size_t n, size_t sz)
{
    if (host_is_little_endian()) {
        memcpy(out, in, n * sz);
        return;
    }
    const unsigned char *s = in;
    unsigned char *d = out;
    for (size_t i = 0; i < n; i++)
        for (size_t k = 0; k < sz; k++)
            d[i * sz + k] = s[i * sz + sz - 1 - k];
}

enum { F_POS, F_OFF, F_IDX, F_AREA, F_PERIM, F_A0, F_P0, F_TENS, F_PRES, F_POL, F_TYPE, F_COUNT };

static void add_frame_desc(cJSON *frames, const char *name, const char *dtype, int count, int width)
{
    cJSON *f = cJSON_CreateObject();
    cJSON_AddStringToObject(f, "name", name);
    cJSON_AddStringToObject(f, "dtype", dtype);
    cJSON *shape = cJSON_AddArrayToObject(f, "shape");
    cJSON_AddItemToArray(shape, cJSON_CreateNumber(count));
    if (width > 1)
        cJSON_AddItemToArray(shape, cJSON_CreateNumber(width));
    cJSON_AddItemToArray(frames, f);
}

void srv_snapshot_publish(td_server *srv, srv_topic *t)
{
    td_error err = {0};
    int r = srv_snapshot_replica(srv);
    td_sim *sim = td_ens_sim(srv->ens, r);
    cell_data c;
    if (cell_data_get(sim, &c, &err) != TD_OK) {
        srv_warn(srv, "snapshot not published: %s", err.msg);
        return;
    }
    td_view v;
    td_sim_view(sim, &v);
    size_t nv = (size_t)v.n_vertices, nc = (size_t)c.n_cells;
    void *buf[F_COUNT] = {0};
    size_t size[F_COUNT];
    size[F_POS] = 16 * nv;
    size[F_OFF] = 4 * (nc + 1);
    size[F_IDX] = 4 * (size_t)c.n_entries;
    for (int k = F_AREA; k <= F_POL; k++)
        size[k] = 8 * nc;
    size[F_TYPE] = nc;
    bool ok = true;
    for (int k = 0; k < F_COUNT; k++)
        ok = ok && (buf[k] = malloc(size[k] ? size[k] : 1)) != NULL;
    if (ok) {
        double *xy = malloc(16 * nv);
        int32_t *i32 = malloc(4 * ((nc + 1) > (size_t)c.n_entries ? nc + 1 : (size_t)c.n_entries));
        ok = xy && i32;
        if (ok) {
            for (size_t i = 0; i < nv; i++) {
                xy[2 * i] = v.x[i];
                xy[2 * i + 1] = v.y[i];
            }
            to_le(buf[F_POS], xy, 2 * nv, 8);
            for (size_t i = 0; i <= nc; i++)
                i32[i] = c.offsets[i];
            to_le(buf[F_OFF], i32, nc + 1, 4);
            for (int i = 0; i < c.n_entries; i++)
                i32[i] = c.indices[i];
            to_le(buf[F_IDX], i32, (size_t)c.n_entries, 4);
            to_le(buf[F_AREA], c.area, nc, 8);
            to_le(buf[F_PERIM], c.perimeter, nc, 8);
            to_le(buf[F_A0], v.A0, nc, 8);
            to_le(buf[F_P0], v.P0, nc, 8);
            to_le(buf[F_TENS], c.tension, nc, 8);
            to_le(buf[F_PRES], c.pressure, nc, 8);
            to_le(buf[F_POL], v.theta, nc, 8);
            memcpy(buf[F_TYPE], v.cell_type, nc);
        }
        free(xy);
        free(i32);
    }
    if (ok) {
        cJSON *h = header_fields(srv, sim, r);
        cJSON *frames = cJSON_AddArrayToObject(h, "frames");
        add_frame_desc(frames, "positions", "<f8", v.n_vertices, 2);
        add_frame_desc(frames, "cell_offsets", "<i4", c.n_cells + 1, 1);
        add_frame_desc(frames, "cell_indices", "<i4", c.n_entries, 1);
        static const char *names[] = {"area", "perimeter", "A0", "P0", "tension", "pressure", "polarity"};
        for (int k = 0; k < 7; k++)
            add_frame_desc(frames, names[k], "<f8", c.n_cells, 1);
        add_frame_desc(frames, "cell_type", "|u1", c.n_cells, 1);
        srv_stream_send(srv, t, h, F_COUNT, buf, size);
    } else {
        srv_warn(srv, "snapshot not published: out of memory");
    }
    for (int k = 0; k < F_COUNT; k++)
        free(buf[k]);
    cell_data_free(&c);
}
