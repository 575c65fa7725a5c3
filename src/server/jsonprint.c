#include "jsonprint.h"

#include "tissued/scene.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    char *buf;
    size_t len, cap;
    bool failed;
} out_buf;

static bool reserve(out_buf *o, size_t more)
{
    if (o->failed)
        return false;
    if (o->len + more + 1 <= o->cap)
        return true;
    size_t cap = o->cap ? o->cap : 256;
    while (cap < o->len + more + 1)
        cap *= 2;
    char *b = realloc(o->buf, cap);
    if (!b) {
        o->failed = true;
        return false;
    }
    o->buf = b;
    o->cap = cap;
    return true;
}

static void put(out_buf *o, const char *s, size_t n)
{
    if (!reserve(o, n))
        return;
    memcpy(o->buf + o->len, s, n);
    o->len += n;
}

/* An integer |v| < 2^53 in decimal, as "%lld" prints it. */
static int format_integer(char *out, long long v)
{
    char rev[24];
    int n = 0, len = 0;
    unsigned long long u = v < 0 ? 0ULL - (unsigned long long)v : (unsigned long long)v;
    do {
        rev[n++] = (char)('0' + u % 10);
        u /= 10;
    } while (u);
    if (v < 0)
        out[len++] = '-';
    while (n)
        out[len++] = rev[--n];
    out[len] = '\0';
    return len;
}

static void put_number(out_buf *o, double v, bool shortest)
{
    char tmp[TD_FORMAT_G_BYTES];
    int n;
    if (!isfinite(v)) {
        put(o, "null", 4);
        return;
    }
    if (v == floor(v) && fabs(v) < 9007199254740992.0) {
        n = format_integer(tmp, (long long)v);
    } else if (shortest) {
        bool exact;
        n = td_format_g(v, 15, tmp, &exact);
        if (!exact)
            n = td_format_g(v, 17, tmp, NULL);
    } else {
        n = td_format_g(v, 17, tmp, NULL);
    }
    put(o, tmp, (size_t)n);
}

static void put_string(out_buf *o, const char *s)
{
    static const char hex[] = "0123456789abcdef";
    put(o, "\"", 1);
    const char *run = s;
    for (; *s; s++) {
        unsigned char c = (unsigned char)*s;
        if (c >= 0x20 && c != '"' && c != '\\')
            continue;
        put(o, run, (size_t)(s - run));
        char esc[6] = {'\\', 0};
        size_t n = 2;
        switch (c) {
        case '"': esc[1] = '"'; break;
        case '\\': esc[1] = '\\'; break;
        case '\n': esc[1] = 'n'; break;
        case '\r': esc[1] = 'r'; break;
        case '\t': esc[1] = 't'; break;
        case '\b': esc[1] = 'b'; break;
        case '\f': esc[1] = 'f'; break;
        default:
            esc[1] = 'u';
            esc[2] = '0';
            esc[3] = '0';
            esc[4] = hex[c >> 4];
            esc[5] = hex[c & 15];
            n = 6;
        }
        put(o, esc, n);
        run = s + 1;
    }
    put(o, run, (size_t)(s - run));
    put(o, "\"", 1);
}

static void put_item(out_buf *o, const cJSON *it, bool shortest, int depth)
{
    if (depth > 1000) { /* replies are built by the server; this only guards against a cycle */
        o->failed = true;
        return;
    }
    switch (it->type & 0xFF) {
    case cJSON_False: put(o, "false", 5); break;
    case cJSON_True: put(o, "true", 4); break;
    case cJSON_NULL: put(o, "null", 4); break;
    case cJSON_Number: put_number(o, it->valuedouble, shortest); break;
    case cJSON_String: put_string(o, it->valuestring ? it->valuestring : ""); break;
    case cJSON_Raw: put(o, it->valuestring, strlen(it->valuestring)); break;
    case cJSON_Array:
    case cJSON_Object: {
        bool obj = (it->type & 0xFF) == cJSON_Object;
        put(o, obj ? "{" : "[", 1);
        for (const cJSON *c = it->child; c; c = c->next) {
            if (c != it->child)
                put(o, ",", 1);
            if (obj) {
                put_string(o, c->string ? c->string : "");
                put(o, ":", 1);
            }
            put_item(o, c, shortest, depth + 1);
        }
        put(o, obj ? "}" : "]", 1);
        break;
    }
    default: put(o, "null", 4);
    }
}

char *srv_json_print(const cJSON *item, bool shortest)
{
    out_buf o = {0};
    put_item(&o, item, shortest, 0);
    if (o.failed || !reserve(&o, 0)) {
        free(o.buf);
        return NULL;
    }
    o.buf[o.len] = '\0';
    return o.buf;
}
