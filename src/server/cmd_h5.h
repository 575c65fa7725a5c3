/*
 * The HDF5 commands of the server: record, checkpoint,
 * restore, and the hooks the stepping loop calls. Files named by clients are
 * confined to the server's data directory (td_h5_safe_path).
 */
#ifndef TD_SERVER_CMD_H5_H
#define TD_SERVER_CMD_H5_H

#include <stdbool.h>
#include <stdint.h>

#include "commands.h"
#include "server_internal.h"

/* Per-server state of the HDF5 commands (the data directory, the recording). */
typedef struct srv_h5 srv_h5;

/* At server creation: data_dir NULL means the working directory; it must exist. */
td_status srv_h5_init(struct td_server *srv, const char *data_dir, td_error *err);
void srv_h5_free(struct td_server *srv);

/* Handlers of the record, checkpoint and restore commands (protocol/commands/ names them). */
int srv_cmd_record(struct td_server *srv, const cJSON *params, const srv_call *call, cJSON **result,
                  srv_rpc_error *err);
int srv_cmd_checkpoint(struct td_server *srv, const cJSON *params, const srv_call *call,
                      cJSON **result, srv_rpc_error *err);
int srv_cmd_restore(struct td_server *srv, const cJSON *params, const srv_call *call,
                   cJSON **result, srv_rpc_error *err);
/* reset's scene_file: an existing regular file inside the data directory (td_h5_safe_path). */
td_status srv_h5_scene_path(struct td_server *srv, const char *name, char *out, size_t n,
                            td_error *err);

/* Stepping hooks (run.c): steps until the recording is next due (INT64_MAX when idle), and
   the per-chunk hook that writes due samples and snapshots and logs stage changes. */
int64_t srv_h5_steps_to_due(struct td_server *srv);
void srv_h5_after_steps(struct td_server *srv, bool stage_changed);
/* A parameter change outside the protocol (set): logged in the recording. */
void srv_h5_params_changed(struct td_server *srv, const char *source);

#endif
