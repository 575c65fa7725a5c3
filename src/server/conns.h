/*
 * Control connections told apart (conns.c), so that a wait ("wait": true) is dropped once
 * its connection has closed, and only then.
 *
 * Two sources, not ordered with each other: the socket monitor says when a file
 * descriptor is accepted and closed; each request carries its fd (ZMQ_SRCFD) and its
 * routing id. A closed connection's fd is reused at once by the next one, and a request
 * can still be queued when its connection's close and the next accept on its fd have
 * both been seen (a client interrupted just after sending, Ctrl-C in run_until wait, that
 * reconnects at once). So an fd alone does not name a connection. The routing id does:
 * libzmq gives each peer that does not choose its own a 5-byte id, a zero byte then a
 * 32-bit counter (big-endian) taken as the connection attaches, so of two such ids seen
 * on one fd the later-taken is the live connection and the other one is closed. The
 * project's clients set ZMQ_PROBE_ROUTER: a connection's first message is an empty
 * one, and the server learns the fd's new owner before any stale request is read.
 *
 * A peer that sets its own routing id (any bytes, no order) is known by its fd only: its
 * stale wait stays until that fd's connection closes (PROTOCOL.md, Connections).
 */
#ifndef SRV_CONNS_H
#define SRV_CONNS_H

#include <stdbool.h>
#include <stdint.h>

#include "server_internal.h"

/* One fd's connections: what the monitor said last and the newest libzmq id seen on it. */
typedef struct srv_fdconn {
    bool closed;    /* DISCONNECTED seen since the last ACCEPTED */
    bool owned;     /* owner is set */
    uint32_t owner; /* the counter of the newest libzmq-assigned routing id seen on the fd */
} srv_fdconn;

/* Monitor events. Each returns the number of waiters it dropped. */
void srv_conn_accepted(struct td_server *srv, int fd);
int srv_conn_closed(struct td_server *srv, int fd);
/* A message from peer has been read, and every monitor event before it handled (the caller
   drains the monitor first). Records the fd's newest routing id; *replaced: the waiters of
   older connections on its fd this dropped. Returns whether peer's connection is known to
   be closed (its request is run, but a wait of it must not be kept). */
bool srv_conn_message(struct td_server *srv, const srv_peer *peer, int *replaced);
/* Drop the waiters whose connection is known to be closed; returns how many. */
int srv_conn_drop_stale(struct td_server *srv);
void srv_conns_free(struct td_server *srv);

#endif
