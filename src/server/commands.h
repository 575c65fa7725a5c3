/* The command table (commands.c): one row per JSON-RPC method, and its handlers' types. */
#ifndef SRV_COMMANDS_H
#define SRV_COMMANDS_H

#include "server_internal.h"
#include "zap.h"

struct td_server;
typedef struct srv_call srv_call;

/* Handler result: 0 = *result set; SRV_HANDLER_DEFERRED = reply later; else fill err. */
#define SRV_HANDLER_DEFERRED 1
typedef int (*srv_handler)(struct td_server *srv, const cJSON *params, const srv_call *call,
                          cJSON **result, srv_rpc_error *err);

typedef enum { SRV_ARG_INT, SRV_ARG_NUMBER, SRV_ARG_BOOL, SRV_ARG_STRING, SRV_ARG_OBJECT,
               SRV_ARG_ARRAY } srv_arg_type;

/* One named parameter of a command (the table-driven part of its schema). */
typedef struct {
    const char *name;
    srv_arg_type type;
    bool required;
    double min, max;            /* numbers: inclusive range (ignored when min > max) */
    const char *const *choices; /* strings: the allowed values, NULL-terminated; NULL = any */
    int min_length;             /* strings: at least this many bytes */
    const char *help;
} srv_arg;

/* When a command's reply may come later than its request (a deferred reply), which is
   refused inside a batch: never, when its "wait" param is true, or always over a socket. */
typedef enum { SRV_DEFERS_NEVER, SRV_DEFERS_WITH_WAIT, SRV_DEFERS_ALWAYS } srv_defers;

/*
 * One row of the command table. The rows are generated (commands.def, by tools/gen_tables.py)
 * from the spec files protocol/commands/NAME.json: adding a command is its spec plus its handler.
 */
typedef struct {
    const char *name;
    srv_handler handler;
    const srv_arg *args;  /* terminated by a row with name NULL; NULL = no params */
    bool open_params;    /* params are free-form names checked by the handler (set) */
    bool mutates;        /* changes the simulation or the server's configuration */
    srv_defers defers;
    const char *help;
    srv_role role;       /* the least role that may call it (zap.h): omitted = controllers only;
                            SRV_ROLE_OBSERVER = observers too */
} srv_command;

struct srv_call {
    const srv_peer *peer;
    const cJSON *id;    /* NULL for notifications */
};

const srv_command *srv_command_table(int *n);
const srv_command *srv_command_find(const char *name);

/* The quantities fixed with the tissue (the parameter table's fixed rows and the sizes)
   as a new JSON object: get, status and reset replies share it. */
cJSON *srv_fixed_json(const struct td_server *srv);
/* Add the tissue's step, time and strain to a reply object. */
void srv_add_state(cJSON *o, const struct td_server *srv);

#endif
