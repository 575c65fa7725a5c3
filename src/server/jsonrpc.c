#include "jsonrpc.h"

#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

void srv_rpc_error_set(srv_rpc_error *e, int code, const char *fmt, ...)
{
    e->code = code;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(e->message, sizeof e->message, fmt, ap);
    va_end(ap);
}

bool jr_utf8_valid(const char *buf, size_t len)
{
    const unsigned char *s = (const unsigned char *)buf;
    size_t i = 0;
    while (i < len) {
        unsigned c = s[i];
        size_t n;
        uint32_t cp;
        if (c < 0x80) {
            i++;
            continue;
        } else if ((c & 0xE0) == 0xC0) {
            n = 1;
            cp = c & 0x1F;
        } else if ((c & 0xF0) == 0xE0) {
            n = 2;
            cp = c & 0x0F;
        } else if ((c & 0xF8) == 0xF0) {
            n = 3;
            cp = c & 0x07;
        } else {
            return false;
        }
        for (size_t k = 1; k <= n; k++) {
            if (i + k >= len || (s[i + k] & 0xC0) != 0x80)
                return false;
            cp = (cp << 6) | (s[i + k] & 0x3F);
        }
        /* Overlong forms, surrogates and values past U+10FFFF are not UTF-8. */
        if ((n == 1 && cp < 0x80) || (n == 2 && cp < 0x800) || (n == 3 && cp < 0x10000) ||
            (cp >= 0xD800 && cp <= 0xDFFF) || cp > 0x10FFFF)
            return false;
        i += n + 1;
    }
    return true;
}

void jr_sanitize(const char *in, char *out, size_t outsize, size_t max)
{
    size_t j = 0;
    if (outsize == 0)
        return;
    for (size_t i = 0; in && in[i] && j + 1 < outsize && i < max; i++) {
        unsigned char c = (unsigned char)in[i];
        out[j++] = (c >= 0x20 && c < 0x7F && c != '"' && c != '\\') ? (char)c : '?';
    }
    out[j] = '\0';
}

static bool valid_id(const cJSON *id)
{
    return cJSON_IsString(id) || cJSON_IsNumber(id) || cJSON_IsNull(id);
}

bool jr_check_request(const cJSON *obj, jr_request *req, const cJSON **id_for_reply,
                      srv_rpc_error *err)
{
    memset(req, 0, sizeof *req);
    *id_for_reply = NULL;
    if (!cJSON_IsObject(obj)) {
        srv_rpc_error_set(err, JR_INVALID_REQUEST, "a request must be a JSON object");
        return false;
    }
    const cJSON *id = NULL, *version = NULL, *method = NULL, *params = NULL;
    bool has_id = false;
    for (const cJSON *m = obj->child; m; m = m->next) {
        const cJSON **slot = NULL;
        if (strcmp(m->string, "id") == 0) {
            slot = &id;
            if (has_id) {
                srv_rpc_error_set(err, JR_INVALID_REQUEST, "duplicate member \"id\"");
                return false;
            }
            has_id = true;
        } else if (strcmp(m->string, "jsonrpc") == 0) {
            slot = &version;
        } else if (strcmp(m->string, "method") == 0) {
            slot = &method;
        } else if (strcmp(m->string, "params") == 0) {
            slot = &params;
        } else {
            char name[64];
            jr_sanitize(m->string, name, sizeof name, 48);
            srv_rpc_error_set(err, JR_INVALID_REQUEST, "unknown member \"%s\" in request", name);
            if (id && valid_id(id))
                *id_for_reply = id;
            return false;
        }
        if (*slot) {
            srv_rpc_error_set(err, JR_INVALID_REQUEST, "duplicate member \"%s\"", m->string);
            return false;
        }
        *slot = m;
    }
    if (has_id && !valid_id(id)) {
        srv_rpc_error_set(err, JR_INVALID_REQUEST, "\"id\" must be a string, a number or null");
        return false;
    }
    *id_for_reply = id;
    if (!version || !cJSON_IsString(version) || strcmp(version->valuestring, "2.0") != 0) {
        srv_rpc_error_set(err, JR_INVALID_REQUEST, "\"jsonrpc\" must be exactly \"2.0\"");
        return false;
    }
    if (!method || !cJSON_IsString(method)) {
        srv_rpc_error_set(err, JR_INVALID_REQUEST, "\"method\" must be a string");
        return false;
    }
    if (params && !cJSON_IsObject(params) && !cJSON_IsArray(params)) {
        srv_rpc_error_set(err, JR_INVALID_REQUEST, "\"params\" must be an object or an array");
        return false;
    }
    req->id = id;
    req->method = method->valuestring;
    req->params = params;
    return true;
}

static cJSON *envelope(const cJSON *id)
{
    cJSON *r = cJSON_CreateObject();
    if (!r)
        return NULL;
    cJSON_AddStringToObject(r, "jsonrpc", "2.0");
    cJSON *idc = id ? cJSON_Duplicate(id, 1) : cJSON_CreateNull();
    cJSON_AddItemToObject(r, "id", idc);
    return r;
}

cJSON *jr_result(const cJSON *id, cJSON *result)
{
    cJSON *r = envelope(id);
    if (!r) {
        cJSON_Delete(result);
        return NULL;
    }
    cJSON_AddItemToObject(r, "result", result ? result : cJSON_CreateObject());
    return r;
}

cJSON *jr_error(const cJSON *id, int code, const char *message, cJSON *data)
{
    cJSON *r = envelope(id);
    if (!r) {
        cJSON_Delete(data);
        return NULL;
    }
    cJSON *e = cJSON_AddObjectToObject(r, "error");
    cJSON_AddNumberToObject(e, "code", code);
    cJSON_AddStringToObject(e, "message", message);
    if (data)
        cJSON_AddItemToObject(e, "data", data);
    return r;
}

cJSON *jr_error_from(const cJSON *id, srv_rpc_error *e)
{
    cJSON *d = e->data;
    e->data = NULL;
    return jr_error(id, e->code, e->message, d);
}
