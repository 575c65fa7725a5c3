/*
 * Unit tests of the server's JSON-RPC envelope checks (jsonrpc.c) and its
 * JSON printer (jsonprint.c): UTF-8 validation, request validation, and that
 * every printed number reads back bit for bit.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#include "jsonprint.h"
#include "jsonrpc.h"

#include "check.h"

static void test_utf8(void)
{
    CHECK_TRUE(jr_utf8_valid("", 0));
    CHECK_TRUE(jr_utf8_valid("plain ascii", 11));
    CHECK_TRUE(jr_utf8_valid("\xc3\xa9", 2));                 /* é */
    CHECK_TRUE(jr_utf8_valid("\xe2\x82\xac", 3));             /* € */
    CHECK_TRUE(jr_utf8_valid("\xf0\x9f\x98\x80", 4));         /* emoji */
    CHECK_TRUE(!jr_utf8_valid("\xc3", 1));                    /* truncated */
    CHECK_TRUE(!jr_utf8_valid("\xe2\x82", 2));
    CHECK_TRUE(!jr_utf8_valid("\x80", 1));                    /* lone continuation */
    CHECK_TRUE(!jr_utf8_valid("\xc0\xaf", 2));                /* overlong '/' */
    CHECK_TRUE(!jr_utf8_valid("\xe0\x80\xaf", 3));            /* overlong */
    CHECK_TRUE(!jr_utf8_valid("\xed\xa0\x80", 3));            /* surrogate U+D800 */
    CHECK_TRUE(!jr_utf8_valid("\xf4\x90\x80\x80", 4));        /* > U+10FFFF */
    CHECK_TRUE(!jr_utf8_valid("\xff", 1));
    CHECK_TRUE(!jr_utf8_valid("ok\xc3\xa9\xc3", 5));
}

static int check(const char *text, const char **method)
{
    cJSON *doc = cJSON_Parse(text);
    if (!doc)
        return -1;
    jr_request req;
    const cJSON *id = NULL;
    srv_rpc_error err = {0};
    bool ok = jr_check_request(doc, &req, &id, &err);
    if (ok && method)
        *method = strcmp(req.method, "status") == 0 ? "status" : "other";
    int code = ok ? 0 : err.code;
    cJSON_Delete(doc);
    return code;
}

static void test_requests(void)
{
    const char *m = NULL;
    CHECK_TRUE(check("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"status\"}", &m) == 0 && m && !strcmp(m, "status"));
    CHECK_TRUE(check("{\"jsonrpc\":\"2.0\",\"method\":\"status\"}", NULL) == 0);              /* notification */
    CHECK_TRUE(check("{\"jsonrpc\":\"2.0\",\"id\":null,\"method\":\"x\",\"params\":[]}", NULL) == 0);
    CHECK_TRUE(check("{\"jsonrpc\":\"2.0\",\"id\":\"a\",\"method\":\"x\",\"params\":{}}", NULL) == 0);
    CHECK_TRUE(check("[]", NULL) == JR_INVALID_REQUEST);
    CHECK_TRUE(check("{\"id\":1,\"method\":\"x\"}", NULL) == JR_INVALID_REQUEST);
    CHECK_TRUE(check("{\"jsonrpc\":\"2\",\"id\":1,\"method\":\"x\"}", NULL) == JR_INVALID_REQUEST);
    CHECK_TRUE(check("{\"jsonrpc\":\"2.0\",\"id\":{},\"method\":\"x\"}", NULL) == JR_INVALID_REQUEST);
    CHECK_TRUE(check("{\"jsonrpc\":\"2.0\",\"id\":true,\"method\":\"x\"}", NULL) == JR_INVALID_REQUEST);
    CHECK_TRUE(check("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":5}", NULL) == JR_INVALID_REQUEST);
    CHECK_TRUE(check("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"x\",\"params\":3}", NULL) == JR_INVALID_REQUEST);
    CHECK_TRUE(check("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"x\",\"extra\":3}", NULL) == JR_INVALID_REQUEST);
    CHECK_TRUE(check("{\"jsonrpc\":\"2.0\",\"id\":1,\"id\":2,\"method\":\"x\"}", NULL) == JR_INVALID_REQUEST);
    char out[16];
    jr_sanitize("a\"b\\c\x01\xc3\xa9", out, sizeof out, 100);
    CHECK_TRUE(strcmp(out, "a?b?c???") == 0);
    jr_sanitize("abcdefghijklmnopqrstuvwxyz", out, sizeof out, 100);
    CHECK_TRUE(strlen(out) == sizeof out - 1);
}

/* Print a one-number array, parse it back with strtod (as JSON readers do), compare bits. */
static bool number_round_trips(double v, bool shortest)
{
    cJSON *a = cJSON_CreateArray();
    cJSON_AddItemToArray(a, cJSON_CreateNumber(v));
    char *text = srv_json_print(a, shortest);
    cJSON_Delete(a);
    if (!text)
        return false;
    double back = strtod(text + 1, NULL);
    bool ok = memcmp(&back, &v, sizeof v) == 0 || (v == 0 && back == 0);
    if (!ok)
        fprintf(stderr, "  %.17g printed as %s\n", v, text);
    free(text);
    return ok;
}

/* The printer's number rules as they were written with snprintf/strtod (the printer now
   formats without them): the same bytes, in both modes. */
static void reference_number(double v, bool shortest, char *buf, size_t size)
{
    if (!isfinite(v))
        snprintf(buf, size, "null");
    else if (v == floor(v) && fabs(v) < 9007199254740992.0)
        snprintf(buf, size, "%lld", (long long)v);
    else if (shortest) {
        snprintf(buf, size, "%.15g", v);
        if (strtod(buf, NULL) != v)
            snprintf(buf, size, "%.17g", v);
    } else
        snprintf(buf, size, "%.17g", v);
}

static bool number_as_before(double v, bool shortest)
{
    cJSON *a = cJSON_CreateArray();
    cJSON_AddItemToArray(a, cJSON_CreateNumber(v));
    char *text = srv_json_print(a, shortest);
    cJSON_Delete(a);
    char want[48], wrapped[52];
    reference_number(v, shortest, want, sizeof want);
    snprintf(wrapped, sizeof wrapped, "[%s]", want);
    bool ok = text && strcmp(text, wrapped) == 0;
    if (!ok)
        fprintf(stderr, "  %a printed as %s, before %s\n", v, text ? text : "(null)", wrapped);
    free(text);
    return ok;
}

static uint64_t xorshift(uint64_t *x)
{
    *x ^= *x << 13;
    *x ^= *x >> 7;
    *x ^= *x << 17;
    return *x;
}

static void test_numbers_as_before(void)
{
    uint64_t x = 0x2545f4914f6cdd1dull;
    int bad = 0;
    for (int i = 0; i < 200000; i++) {
        xorshift(&x);
        double v;
        if (i % 4 == 0) { /* any bit pattern */
            memcpy(&v, &x, sizeof v);
        } else if (i % 4 == 1) { /* integers, both signs, up to and past 2^53 */
            v = (double)(int64_t)(x >> (x % 64)) * ((x & 1) ? -1 : 1);
        } else { /* what replies and headers hold: magnitudes 1e-9 to 1e22 */
            v = ldexp(1.0 + (double)(x >> 11) * 0x1p-53, (int)(x % 103) - 30) * ((x & 2) ? -1 : 1);
        }
        bad += !number_as_before(v, true) + !number_as_before(v, false);
    }
    const double edge[] = {0.0, -0.0, 0.1, 0.5, 1e15 + 0.5, 123456789012345.5, 9007199254740991.0,
                           9007199254740992.0, -9007199254740993.0, 1e300, 5e-324, 1e-5, 1e21, INFINITY};
    for (size_t i = 0; i < sizeof edge / sizeof edge[0]; i++)
        bad += !number_as_before(edge[i], true) + !number_as_before(edge[i], false);
    CHECK(bad == 0, "%d numbers printed differently from before", bad);
}

static void test_numbers(void)
{
    const double fixed[] = {0.0, 1.0, -1.0, 0.1, 1.0 / 3.0, 1e-300, 5e-324, 1.7976931348623157e308,
                            9007199254740993.0, 9007199254740992.0, -123456789012.0, 7.36e-5,
                            0.16666666666666666, 2.2250738585072014e-308, 6.92820323027551};
    for (size_t i = 0; i < sizeof fixed / sizeof fixed[0]; i++) {
        CHECK_TRUE(number_round_trips(fixed[i], true));
        CHECK_TRUE(number_round_trips(fixed[i], false));
    }
    uint64_t x = 88172645463325252ull; /* xorshift: random bit patterns, all finite doubles */
    int bad = 0;
    for (int i = 0; i < 100000; i++) {
        xorshift(&x);
        double v;
        memcpy(&v, &x, sizeof v);
        if (!isfinite(v))
            continue;
        bad += !number_round_trips(v, (i & 1) != 0);
    }
    CHECK_TRUE(bad == 0);
    /* readable where it can be: 0.1 stays 0.1 in replies */
    cJSON *o = cJSON_CreateObject();
    cJSON_AddNumberToObject(o, "a", 0.1);
    cJSON_AddNumberToObject(o, "n", 42);
    cJSON_AddNumberToObject(o, "inf", INFINITY);
    char *t = srv_json_print(o, true);
    CHECK_TRUE(t && strcmp(t, "{\"a\":0.1,\"n\":42,\"inf\":null}") == 0);
    free(t);
    cJSON_Delete(o);
}

static void test_strings(void)
{
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "s", "q\"b\\n\n\t\x01 \xc3\xa9");
    cJSON *arr = cJSON_AddArrayToObject(o, "a");
    cJSON_AddItemToArray(arr, cJSON_CreateTrue());
    cJSON_AddItemToArray(arr, cJSON_CreateNull());
    cJSON_AddItemToArray(arr, cJSON_CreateObject());
    char *t = srv_json_print(o, true);
    CHECK_TRUE(t != NULL);
    cJSON *back = t ? cJSON_Parse(t) : NULL;
    CHECK_TRUE(back && cJSON_Compare(o, back, 1));
    CHECK_TRUE(t && strstr(t, "\\u0001") && strstr(t, "\\n") && strstr(t, "\\\""));
    free(t);
    cJSON_Delete(back);
    cJSON_Delete(o);
}

int main(void)
{
    test_utf8();
    test_requests();
    test_numbers();
    test_numbers_as_before();
    test_strings();
    return check_summary("test_jsonrpc");
}
