/* The state as JSON and as binary stream frames (snapshot.c). */
#ifndef SRV_SNAPSHOT_H
#define SRV_SNAPSHOT_H

#include "server_internal.h"

/* The state as one JSON object; with_arrays adds the per-vertex and per-cell arrays. */
cJSON *srv_snapshot_json(struct td_server *srv, bool with_arrays, td_error *err);
/* Publish a snapshot stream message (header + binary frames). */
void srv_snapshot_publish(struct td_server *srv);

#endif
