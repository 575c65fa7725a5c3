/*
 * JSON-RPC 2.0 envelopes (https://www.jsonrpc.org/specification), strictly:
 * request validation, result and error replies. No I/O here.
 */
#ifndef TD_SERVER_JSONRPC_H
#define TD_SERVER_JSONRPC_H

#include <stdbool.h>
#include <stddef.h>

#include <cjson/cJSON.h>

/* The error codes (JR_* from the specification, TD_RPC_* the server's): one table. */
#include "tissued/rpc_errors.h"

/* An error to send back: code, message, optional data (owned). */
typedef struct {
    int code;
    char message[384];
    cJSON *data;
} srv_rpc_error;

void srv_rpc_error_set(srv_rpc_error *e, int code, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* One validated request; pointers into the parsed document. */
typedef struct {
    const cJSON *id;     /* NULL for a notification (no "id" member); may be a JSON null */
    const char *method;
    const cJSON *params; /* NULL when absent; otherwise an object or an array */
} jr_request;

/*
 * Check that obj is a Request object: exactly the members jsonrpc ("2.0"),
 * method (string), optional params (object or array), optional id (string,
 * number or null), no others, no duplicates. On failure returns false, fills
 * err (JR_INVALID_REQUEST) and sets *id_for_reply to the id when it was
 * valid (else NULL: the reply carries "id": null).
 */
bool jr_check_request(const cJSON *obj, jr_request *req, const cJSON **id_for_reply,
                      srv_rpc_error *err);

/* true when buf[0..len) is well-formed UTF-8 (JSON text must be). */
bool jr_utf8_valid(const char *buf, size_t len);

/* Reply objects. id NULL means "id": null. result/data are taken over. */
cJSON *jr_result(const cJSON *id, cJSON *result);
cJSON *jr_error(const cJSON *id, int code, const char *message, cJSON *data);
/* From a srv_rpc_error (its data is taken over, e->data becomes NULL). */
cJSON *jr_error_from(const cJSON *id, srv_rpc_error *e);

/* Copy an untrusted string for a message: printable ASCII only, at most max chars. */
void jr_sanitize(const char *in, char *out, size_t outsize, size_t max);

#endif
