/*
 * tissued run --set / --strain / --time / --steps: edits of the scene's JSON tree
 * before the scene parser (see run_edit.h). The parser is the only judge of the
 * values; here we only find the place a path names.
 */
#include "run_edit.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

bool run_edit_any(const run_edits *e)
{
    return e->n_sets > 0 || e->length_kind != NULL;
}

int run_edit_parse_arg(run_edits *e, int argc, char **argv, int *i)
{
    const char *a = argv[*i];
    bool set = strcmp(a, "--set") == 0;
    const char *kind = strcmp(a, "--strain") == 0  ? "strain"
                       : strcmp(a, "--time") == 0  ? "time"
                       : strcmp(a, "--steps") == 0 ? "steps"
                                                   : NULL;
    if (!set && !kind)
        return 0;
    if (*i + 1 >= argc) {
        fprintf(stderr, "tissued run: %s needs a value\n", a);
        return -1;
    }
    const char *v = argv[++*i];
    if (set) {
        const char *eq = strchr(v, '=');
        if (!eq || eq == v) {
            fprintf(stderr, "tissued run: --set needs KEY.PATH=VALUE, e.g. --set tissue.p0=4.0 "
                            "(got '%s')\n", v);
            return -1;
        }
        if (e->n_sets >= RUN_EDIT_MAX_SETS) {
            fprintf(stderr, "tissued run: at most %d --set options\n", RUN_EDIT_MAX_SETS);
            return -1;
        }
        e->sets[e->n_sets++] = v;
        return 1;
    }
    if (e->length_kind) {
        fprintf(stderr, "tissued run: give one of --strain, --time, --steps (got --%s and %s)\n",
                e->length_kind, a);
        return -1;
    }
    char *end = NULL;
    errno = 0;
    double d = strtod(v, &end);
    if (errno || end == v || *end || !isfinite(d)) {
        fprintf(stderr, "tissued run: %s: expected a number, got '%s'\n", a, v);
        return -1;
    }
    /* the range (> 0, whole steps) is the scene parser's to check */
    e->length_kind = kind;
    e->length = d;
    return 1;
}

/* One path segment "name" or "name[k]": the name (copied into buf) and the index (-1: none). */
static bool split_segment(const char *seg, size_t len, char *buf, size_t n, long *index)
{
    *index = -1;
    const char *br = memchr(seg, '[', len);
    size_t name_len = br ? (size_t)(br - seg) : len;
    if (name_len == 0 || name_len >= n)
        return false;
    memcpy(buf, seg, name_len);
    buf[name_len] = '\0';
    if (br) {
        char *end = NULL;
        long k = strtol(br + 1, &end, 10);
        if (end == br + 1 || *end != ']' || (size_t)(end + 1 - seg) != len || k < 0)
            return false;
        *index = k;
    }
    return true;
}

static td_status apply_set(const char *arg, cJSON *root, td_error *err)
{
    const char *eq = strchr(arg, '=');
    char path[256];
    size_t plen = (size_t)(eq - arg);
    if (plen >= sizeof path)
        return td_fail(err, TD_ERR_INVALID, "--set %.200s: the key path is too long", arg);
    memcpy(path, arg, plen);
    path[plen] = '\0';
    const char *text = eq + 1;
    cJSON *value = cJSON_Parse(text);
    if (!value)
        value = cJSON_CreateString(text); /* a bare word: integrator=heun */
    if (!value)
        return td_fail(err, TD_ERR_NOMEM, "--set: out of memory");

    cJSON *node = root;
    const char *seg = path;
    for (;;) {
        const char *dot = strchr(seg, '.');
        size_t len = dot ? (size_t)(dot - seg) : strlen(seg);
        char name[128];
        long index;
        if (!split_segment(seg, len, name, sizeof name, &index)) {
            cJSON_Delete(value);
            return td_fail(err, TD_ERR_INVALID, "--set %.120s: '%.*s' is not a key path like tissue.p0 or "
                           "protocol[0].for.strain", path, (int)(len < 60 ? len : 60), seg);
        }
        bool last = dot == NULL;
        if (!cJSON_IsObject(node)) {
            cJSON_Delete(value);
            return td_fail(err, TD_ERR_INVALID, "--set %.120s: the key above '%.60s' is not an object", path,
                           name);
        }
        cJSON *child = cJSON_GetObjectItemCaseSensitive(node, name);
        if (index >= 0) {
            if (!cJSON_IsArray(child) || index >= cJSON_GetArraySize(child)) {
                cJSON_Delete(value);
                return td_fail(err, TD_ERR_INVALID,
                               "--set %.120s: the scene has no %.60s (a list index is for an existing element)",
                               path, name);
            }
            if (last) {
                cJSON_ReplaceItemInArray(child, (int)index, value);
                return TD_OK;
            }
            node = cJSON_GetArrayItem(child, (int)index);
        } else if (last) {
            if (child)
                cJSON_ReplaceItemInObjectCaseSensitive(node, name, value);
            else
                cJSON_AddItemToObject(node, name, value);
            return TD_OK;
        } else {
            if (!child)
                child = cJSON_AddObjectToObject(node, name);
            node = child;
        }
        seg = dot + 1;
    }
}

/* The length: the last stage's "for" becomes {kind: amount}; no protocol: one stage. */
static td_status apply_length(const run_edits *e, cJSON *root, td_error *err)
{
    cJSON *proto = cJSON_GetObjectItemCaseSensitive(root, "protocol");
    if (!proto) {
        proto = cJSON_AddArrayToObject(root, "protocol");
        cJSON_AddItemToArray(proto, cJSON_CreateObject());
    }
    int n = cJSON_IsArray(proto) ? cJSON_GetArraySize(proto) : 0;
    if (n == 0)
        return TD_OK; /* the scene parser words what is wrong with it */
    cJSON *stage = cJSON_GetArrayItem(proto, n - 1);
    if (!cJSON_IsObject(stage))
        return TD_OK;
    cJSON *f = cJSON_CreateObject();
    cJSON_AddNumberToObject(f, e->length_kind, e->length);
    if (cJSON_GetObjectItemCaseSensitive(stage, "for"))
        cJSON_ReplaceItemInObjectCaseSensitive(stage, "for", f);
    else
        cJSON_AddItemToObject(stage, "for", f);
    (void)err;
    return TD_OK;
}

td_status run_edit_apply(const run_edits *e, cJSON *root, td_error *err)
{
    if (!cJSON_IsObject(root))
        return TD_OK; /* the scene parser says the scene must be an object */
    for (int k = 0; k < e->n_sets; k++) {
        td_status s = apply_set(e->sets[k], root, err);
        if (s != TD_OK)
            return s;
    }
    return e->length_kind ? apply_length(e, root, err) : TD_OK;
}
