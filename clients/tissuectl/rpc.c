/*
 * The control connection: a DEALER socket, one JSON-RPC request at a time,
 * the reply matched by id (a late reply to an earlier request is dropped).
 */
#include "ctl.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <zmq.h>

#include "tissued/rpc_errors.h"

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static const char *code_name(int code)
{
    return td_rpc_error_name(code);
}

void ctl_secure_socket(const ctl *c, void *sock)
{
    int one = 1;
    zmq_setsockopt(sock, ZMQ_IPV6, &one, sizeof one);
    if (!c->curve)
        return;
    zmq_setsockopt(sock, ZMQ_CURVE_SERVERKEY, c->server_key.public_z85, 40);
    zmq_setsockopt(sock, ZMQ_CURVE_PUBLICKEY, c->key.public_z85, 40);
    zmq_setsockopt(sock, ZMQ_CURVE_SECRETKEY, c->key.secret_z85, 40);
}

static int connect_once(ctl *c)
{
    if (c->sock)
        return CTL_OK;
    if (!c->zctx)
        c->zctx = zmq_ctx_new();
    c->sock = c->zctx ? zmq_socket(c->zctx, ZMQ_DEALER) : NULL;
    if (!c->sock) {
        fprintf(stderr, "tissuectl: cannot create a ZeroMQ socket: %s\n", zmq_strerror(zmq_errno()));
        return CTL_NO_REPLY;
    }
    int linger = 0, one = 1;
    zmq_setsockopt(c->sock, ZMQ_LINGER, &linger, sizeof linger);
    /* an empty hello on connecting: the server knows this connection's routing id from the
       start and drops a wait left by a closed connection on its fd (PROTOCOL.md, Connections) */
    zmq_setsockopt(c->sock, ZMQ_PROBE_ROUTER, &one, sizeof one);
    ctl_secure_socket(c, c->sock);
    if (zmq_connect(c->sock, c->endpoint) != 0) {
        fprintf(stderr, "tissuectl: bad endpoint %s: %s\n", c->endpoint, zmq_strerror(zmq_errno()));
        return CTL_USAGE;
    }
    return CTL_OK;
}

void ctl_close(ctl *c)
{
    if (c->sock)
        zmq_close(c->sock);
    c->sock = NULL;
    if (c->zctx)
        zmq_ctx_term(c->zctx);
    c->zctx = NULL;
}

static int print_error_reply(const char *method, const cJSON *err, bool json)
{
    const cJSON *code = cJSON_GetObjectItemCaseSensitive(err, "code");
    const cJSON *msg = cJSON_GetObjectItemCaseSensitive(err, "message");
    const cJSON *data = cJSON_GetObjectItemCaseSensitive(err, "data");
    int icode = cJSON_IsNumber(code) ? (int)code->valuedouble : 0;
    if (json) {
        cJSON *o = cJSON_CreateObject();
        cJSON_AddItemToObject(o, "error", cJSON_Duplicate(err, 1));
        ctl_print_json(o);
        cJSON_Delete(o);
    }
    fprintf(stderr, "tissuectl: %s: %s (%s, %d)\n", method,
            cJSON_IsString(msg) ? msg->valuestring : "(no message)", code_name(icode), icode);
    if (data && !json) {
        char *d = cJSON_PrintUnformatted(data);
        if (d)
            fprintf(stderr, "  data: %s\n", d);
        free(d);
    }
    return CTL_SERVER_ERROR;
}

int ctl_call(ctl *c, const char *method, cJSON *params, double timeout_s, cJSON **result)
{
    *result = NULL;
    int rc = connect_once(c);
    if (rc != CTL_OK) {
        cJSON_Delete(params);
        return rc;
    }
    if (timeout_s < 0)
        timeout_s = c->timeout_s;
    int id = ++c->next_id;
    cJSON *req = cJSON_CreateObject();
    cJSON_AddStringToObject(req, "jsonrpc", "2.0");
    cJSON_AddStringToObject(req, "method", method);
    if (params)
        cJSON_AddItemToObject(req, "params", params);
    cJSON_AddNumberToObject(req, "id", id);
    char *text = cJSON_PrintUnformatted(req);
    cJSON_Delete(req);
    if (!text) {
        fprintf(stderr, "tissuectl: out of memory\n");
        return CTL_FILE_ERROR;
    }
    rc = zmq_send(c->sock, text, strlen(text), 0);
    free(text);
    if (rc < 0) {
        fprintf(stderr, "tissuectl: cannot send to %s: %s\n", c->endpoint, zmq_strerror(zmq_errno()));
        return CTL_NO_REPLY;
    }
    double deadline = timeout_s > 0 ? now_s() + timeout_s : INFINITY;
    for (;;) {
        double left = deadline - now_s();
        if (left <= 0) {
            fprintf(stderr, "tissuectl: %s: no reply from %s within %g s (is tissued serve running there?)\n",
                    method, c->endpoint, timeout_s);
            return CTL_NO_REPLY;
        }
        zmq_pollitem_t it = {c->sock, 0, ZMQ_POLLIN, 0};
        long ms = isfinite(left) ? (long)ceil(left * 1000) : -1;
        int n = zmq_poll(&it, 1, ms);
        if (n < 0) {
            if (zmq_errno() == EINTR) {
                fprintf(stderr, "tissuectl: %s: interrupted\n", method);
                return CTL_NO_REPLY;
            }
            continue;
        }
        if (n == 0)
            continue;
        zmq_msg_t m;
        zmq_msg_init(&m);
        if (zmq_msg_recv(&m, c->sock, 0) < 0) {
            zmq_msg_close(&m);
            continue;
        }
        cJSON *reply = cJSON_ParseWithLength(zmq_msg_data(&m), zmq_msg_size(&m));
        zmq_msg_close(&m);
        if (!cJSON_IsObject(reply)) {
            cJSON_Delete(reply);
            fprintf(stderr, "tissuectl: %s: the reply is not a JSON-RPC object\n", method);
            return CTL_BAD_REPLY;
        }
        const cJSON *rid = cJSON_GetObjectItemCaseSensitive(reply, "id");
        const cJSON *err = cJSON_GetObjectItemCaseSensitive(reply, "error");
        bool ours = cJSON_IsNumber(rid) && (int)rid->valuedouble == id;
        bool unreadable = cJSON_IsNull(rid) && err; /* the server could not read the request */
        if (!ours && !unreadable) {
            cJSON_Delete(reply);
            continue;
        }
        if (err) {
            rc = print_error_reply(method, err, c->json);
            cJSON_Delete(reply);
            return rc;
        }
        cJSON *res = cJSON_DetachItemFromObjectCaseSensitive(reply, "result");
        cJSON_Delete(reply);
        if (!res) {
            fprintf(stderr, "tissuectl: %s: the reply has neither result nor error\n", method);
            return CTL_BAD_REPLY;
        }
        *result = res;
        return CTL_OK;
    }
}

char *ctl_read_file(const char *path)
{
    FILE *f = strcmp(path, "-") == 0 ? stdin : fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "tissuectl: cannot open %s: %s\n", path, strerror(errno));
        return NULL;
    }
    size_t cap = 4096, len = 0;
    char *buf = malloc(cap);
    while (buf) {
        size_t got = fread(buf + len, 1, cap - len - 1, f);
        len += got;
        if (len + 1 < cap)
            break;
        char *nb = realloc(buf, cap * 2);
        if (!nb) {
            free(buf);
            buf = NULL;
            break;
        }
        buf = nb;
        cap *= 2;
    }
    bool bad = ferror(f);
    if (f != stdin)
        fclose(f);
    if (!buf || bad) {
        free(buf);
        fprintf(stderr, "tissuectl: cannot read %s\n", path);
        return NULL;
    }
    buf[len] = '\0';
    return buf;
}
