/*
 * The HDF5 layer's server commands (h5 engineer's file): record, checkpoint,
 * restore, and the hooks the stepping loop calls. Files named by clients are
 * confined to the server's data directory (td_h5_safe_path).
 */
#ifndef TD_SERVER_CMD_H5_H
#define TD_SERVER_CMD_H5_H

#include <stdbool.h>
#include <stdint.h>

#include "server_internal.h"

/* Per-server state of the HDF5 commands (the data directory, the recording). */
typedef struct td_h5_server td_h5_server;

/* At server creation: data_dir NULL means the working directory; it must exist. */
td_status td_h5_server_init(struct td_server *srv, const char *data_dir, td_error *err);
void td_h5_server_free(struct td_server *srv);

/* Command table rows' handlers and params (commands.c lists them). */
int td_cmd_record(struct td_server *srv, const cJSON *params, const td_call *call, cJSON **result,
                  td_rpc_error *err);
int td_cmd_checkpoint(struct td_server *srv, const cJSON *params, const td_call *call,
                      cJSON **result, td_rpc_error *err);
int td_cmd_restore(struct td_server *srv, const cJSON *params, const td_call *call,
                   cJSON **result, td_rpc_error *err);
extern const td_arg td_record_args[];
extern const td_arg td_checkpoint_args[];
extern const td_arg td_restore_args[];

/* Stepping hooks (run.c): steps until the recording is next due (INT64_MAX when idle), and
   the per-chunk hook that writes due samples and snapshots and logs stage changes. */
int64_t td_h5_steps_to_due(struct td_server *srv);
void td_h5_after_steps(struct td_server *srv, bool stage_changed);
/* A parameter change outside the protocol (set): logged in the recording. */
void td_h5_params_changed(struct td_server *srv, const char *source);

#endif
