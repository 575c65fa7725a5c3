/*
 * The JSON-RPC error codes of the tissued protocol, defined once: the server,
 * tissuectl and (checked by a test) the Python client and protocol/PROTOCOL.md
 * all read this list.
 *
 *   X(symbol, code, name, meaning)
 *
 * -32700..-32603 are JSON-RPC 2.0's own; -32000..-32099 is the range the
 * specification leaves to servers.
 */
#ifndef TISSUED_RPC_ERRORS_H
#define TISSUED_RPC_ERRORS_H

#include <stddef.h>

#define TD_RPC_ERROR_ROWS(X)                                                                     \
    X(JR_PARSE_ERROR, -32700, "parse_error",                                                     \
      "not JSON, not UTF-8, a NUL byte, trailing garbage, nesting deeper than 1000")             \
    X(JR_INVALID_REQUEST, -32600, "invalid_request",                                             \
      "not a Request object (see above), empty or over-long batch, multipart")                   \
    X(JR_METHOD_NOT_FOUND, -32601, "method_not_found",                                           \
      "no such command (names are case-sensitive)")                                              \
    X(JR_INVALID_PARAMS, -32602, "invalid_params",                                               \
      "unknown, missing, duplicate, wrong-typed, non-finite or out-of-range params; rule "       \
      "broken (e.g. `t1_new_length` must exceed `l_T1`); positional params")                     \
    X(JR_INTERNAL_ERROR, -32603, "internal_error", "out of memory and the like")                 \
    X(TD_RPC_UNSTABLE, -32000, "unstable",                                                       \
      "a numerical instability stopped the stepping (given to `wait`ers; the sim is paused at "  \
      "its last good step)")                                                                     \
    X(TD_RPC_BUSY, -32001, "busy",                                                               \
      "conflicts with something in progress (`protocol load` while one runs)")                   \
    X(TD_RPC_NOT_LIVE, -32002, "not_live_settable",                                              \
      "the quantity exists but is fixed by the scene (`n_cells`, `Lx`, `seed`, ...): use "       \
      "`reset`")                                                                                 \
    X(TD_RPC_CANCELLED, -32003, "cancelled",                                                     \
      "a waited-for `step`/`run_until` was replaced by a newer one, or the tissue was reset")    \
    X(TD_RPC_SCENE, -32004, "scene_error",                                                       \
      "`reset` with a scene (or file) that does not parse or build; the message starts with "    \
      "the key's path")                                                                          \
    X(TD_RPC_TOO_LARGE, -32005, "too_large", "request over 1 MiB (`data.limit_bytes`)")          \
    X(TD_RPC_SHUTTING_DOWN, -32006, "shutting_down",                                             \
      "a waiter was still waiting when the server stopped")                                      \
    X(TD_RPC_FORBIDDEN, -32007, "forbidden",                                                     \
      "an observer (CURVE key in `--observers`) called a command only controllers may call "     \
      "(see [Authentication and roles](#authentication-and-roles))")                             \
    X(TD_RPC_RATE_LIMITED, -32008, "rate_limited",                                               \
      "this connection sent requests faster than its share (by default 500 a second, bursts "    \
      "of 1000, see [Limits](#limits); a batch entry counts as one); not run; "                  \
      "`data.retry_after_ms`, `data.limit_per_s`, `data.burst`")

#define TD_RPC_ERROR_ENUM(sym, code, name, doc) sym = (code),
enum { TD_RPC_ERROR_ROWS(TD_RPC_ERROR_ENUM) };
#undef TD_RPC_ERROR_ENUM

typedef struct {
    int code;
    const char *name;
    const char *doc;
} td_rpc_error_info;

#define TD_RPC_ERROR_INFO(sym, code, name, doc) {(code), name, doc},
/* The rows as data (a static copy per file that includes this header; it is small). */
static const td_rpc_error_info td_rpc_error_table[] = {TD_RPC_ERROR_ROWS(TD_RPC_ERROR_INFO)};
#undef TD_RPC_ERROR_INFO
#define TD_RPC_N_ERRORS (sizeof td_rpc_error_table / sizeof td_rpc_error_table[0])

/* The code's short name ("invalid_params"), "error" for a code not in the table. */
static inline const char *td_rpc_error_name(int code)
{
    for (size_t i = 0; i < TD_RPC_N_ERRORS; i++)
        if (td_rpc_error_table[i].code == code)
            return td_rpc_error_table[i].name;
    return "error";
}

#endif
