/* The state as JSON and as binary stream frames (snapshot.c). */
#ifndef SRV_SNAPSHOT_H
#define SRV_SNAPSHOT_H

#include "server_internal.h"

/* Replica r's state as one JSON object; with_arrays adds the per-vertex and per-cell arrays.
   NULL with err filled (TD_ERR_INVALID for a replica out of range). */
cJSON *srv_snapshot_json(struct td_server *srv, int replica, bool with_arrays, td_error *err);
/* Publish a snapshot stream message (header + binary frames) of srv->snapshot_replica on
   topic t (snapshot or frame). */
void srv_snapshot_publish(struct td_server *srv, srv_topic *t);

#endif
