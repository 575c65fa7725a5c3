/*
 * Per-connection fairness (ratelimit.c): each client connection (ROUTER routing id) has a
 * token bucket of requests, srv->peer_rate a second sustained and srv->peer_burst at once
 * (tissued serve --peer-rate/--peer-burst; defaults TD_SERVER_PEER_RATE/_BURST in server.h);
 * a request (each entry of a batch counts) beyond it gets -32008 rate_limited with
 * data.retry_after_ms, without being run. ZeroMQ's ROUTER already queues fairly per
 * connection and the loop answers at most 64 messages per round, so one client cannot
 * starve the others or the simulation; the bucket keeps one from taking the whole round.
 */
#ifndef SRV_RATELIMIT_H
#define SRV_RATELIMIT_H

#include <stdbool.h>

#include "server_internal.h"

#define SRV_PEER_TABLE 512 /* connections tracked; the longest idle one is forgotten first */

typedef struct srv_bucket {
    unsigned char id[256];
    size_t id_len;
    double tokens, last;
    bool used;
} srv_bucket;

/* Take n requests' worth from the peer's bucket: true if allowed; else *retry_ms says when. */
bool srv_limits_take(struct td_server *srv, const srv_peer *peer, int n, double *retry_ms);

#endif
