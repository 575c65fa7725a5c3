/* Strict JSON reading for scenes: types, ranges, unknown and duplicate keys. */
#include "scene_json.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include <strings.h>

td_status sj_fail(td_error *err, const char *path, const char *fmt, ...)
{
    if (err) {
        char msg[sizeof err->msg];
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(msg, sizeof msg, fmt, ap);
        va_end(ap);
        if (path && path[0])
            return td_fail(err, TD_ERR_INVALID, "%.150s: %.160s", path, msg);
        return td_fail(err, TD_ERR_INVALID, "%s", msg);
    }
    return TD_ERR_INVALID;
}

void sj_describe(const cJSON *item, char *buf, size_t size)
{
    if (!item)
        snprintf(buf, size, "nothing");
    else if (cJSON_IsNumber(item))
        snprintf(buf, size, "%.17g", item->valuedouble);
    else if (cJSON_IsString(item))
        snprintf(buf, size, "string \"%.40s\"", item->valuestring);
    else if (cJSON_IsBool(item))
        snprintf(buf, size, "%s", cJSON_IsTrue(item) ? "true" : "false");
    else if (cJSON_IsNull(item))
        snprintf(buf, size, "null");
    else if (cJSON_IsArray(item))
        snprintf(buf, size, "an array");
    else if (cJSON_IsObject(item))
        snprintf(buf, size, "an object");
    else
        snprintf(buf, size, "an invalid value");
}

void sj_join(char *out, const char *parent, const char *key)
{
    if (parent && parent[0])
        snprintf(out, SJ_PATH_MAX, "%s.%s", parent, key);
    else
        snprintf(out, SJ_PATH_MAX, "%s", key);
}

void sj_index(char *out, const char *parent, int index)
{
    snprintf(out, SJ_PATH_MAX, "%s[%d]", parent ? parent : "", index);
}

/* Levenshtein distance of two short strings (keys are under 64 characters). */
static int edit_distance(const char *a, const char *b)
{
    size_t la = strlen(a), lb = strlen(b);
    if (la > 63 || lb > 63)
        return 99;
    int row[64];
    for (size_t j = 0; j <= lb; j++)
        row[j] = (int)j;
    for (size_t i = 1; i <= la; i++) {
        int diag = row[0];
        row[0] = (int)i;
        for (size_t j = 1; j <= lb; j++) {
            int up = row[j];
            int sub = diag + (a[i - 1] != b[j - 1]);
            int del = row[j] + 1, ins = row[j - 1] + 1;
            row[j] = sub < del ? (sub < ins ? sub : ins) : (del < ins ? del : ins);
            diag = up;
        }
    }
    return row[lb];
}

const char *sj_suggest(const char *key, const char *const *candidates)
{
    const char *best = NULL;
    int best_d = 3;
    for (int i = 0; candidates[i]; i++) {
        if (strcasecmp(key, candidates[i]) == 0)
            return candidates[i]; /* only the case differs: "DR" for "Dr" */
        int d = edit_distance(key, candidates[i]);
        if (d < best_d && 2 * d < (int)strlen(key)) {
            best = candidates[i];
            best_d = d;
        }
    }
    return best;
}

td_status sj_check_object(const cJSON *obj, const char *path, const char *const *allowed,
                          const char *(*hint)(const char *key), td_error *err)
{
    char got[64];
    if (!cJSON_IsObject(obj)) {
        sj_describe(obj, got, sizeof got);
        return sj_fail(err, path, "must be an object (got %s)", got);
    }
    for (const cJSON *it = obj->child; it; it = it->next) {
        char sub[SJ_PATH_MAX];
        sj_join(sub, path, it->string ? it->string : "");
        bool known = false;
        for (int i = 0; allowed[i]; i++)
            if (strcmp(allowed[i], it->string) == 0)
                known = true;
        if (!known) {
            const char *extra = hint ? hint(it->string) : NULL;
            char list[200] = "";
            size_t len = 0;
            for (int i = 0; allowed[i] && len < sizeof list - 1; i++)
                len += (size_t)snprintf(list + len, sizeof list - len, "%s%s", i ? ", " : "",
                                        allowed[i]);
            if (extra)
                return sj_fail(err, sub, "unknown key (%s)", extra);
            const char *close = sj_suggest(it->string, allowed);
            if (close)
                return sj_fail(err, sub, "unknown key (did you mean %s?)", close);
            return sj_fail(err, sub, "unknown key (known: %s)", list);
        }
        for (const cJSON *prev = obj->child; prev != it; prev = prev->next)
            if (strcmp(prev->string, it->string) == 0)
                return sj_fail(err, sub, "key given twice");
    }
    return TD_OK;
}

td_status sj_number(const cJSON *item, const char *path, double *out, td_error *err)
{
    char got[64];
    if (!cJSON_IsNumber(item)) {
        sj_describe(item, got, sizeof got);
        return sj_fail(err, path, "must be a number (got %s)", got);
    }
    if (!isfinite(item->valuedouble))
        return sj_fail(err, path, "must be finite (got %g)", item->valuedouble);
    *out = item->valuedouble;
    return TD_OK;
}

td_status sj_number_range(const cJSON *item, const char *path, double min, bool min_open,
                          double max, bool max_open, double *out, td_error *err)
{
    double v;
    td_status st = sj_number(item, path, &v, err);
    if (st != TD_OK)
        return st;
    if (min_open ? !(v > min) : !(v >= min))
        return sj_fail(err, path, "must be %s %.17g (got %.17g)", min_open ? ">" : ">=", min, v);
    if (max_open ? !(v < max) : !(v <= max))
        return sj_fail(err, path, "must be %s %.17g (got %.17g)", max_open ? "<" : "<=", max, v);
    *out = v;
    return TD_OK;
}

td_status sj_integer(const cJSON *item, const char *path, int64_t min, int64_t max,
                     int64_t *out, td_error *err)
{
    double v;
    td_status st = sj_number(item, path, &v, err);
    if (st != TD_OK)
        return st;
    if (v != floor(v) || fabs(v) > 9007199254740992.0)
        return sj_fail(err, path, "must be an integer (got %.17g)", v);
    if (v < (double)min || v > (double)max)
        return sj_fail(err, path, "must be in [%lld, %lld] (got %.17g)", (long long)min,
                       (long long)max, v);
    *out = (int64_t)v;
    return TD_OK;
}

td_status sj_bool(const cJSON *item, const char *path, bool *out, td_error *err)
{
    char got[64];
    if (!cJSON_IsBool(item)) {
        sj_describe(item, got, sizeof got);
        return sj_fail(err, path, "must be true or false (got %s)", got);
    }
    *out = cJSON_IsTrue(item);
    return TD_OK;
}
