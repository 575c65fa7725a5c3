/* Control connections told apart by fd and routing id (conns.h). */
#include "conns.h"
#include "run.h"

#include <stdlib.h>
#include <string.h>

/* fds beyond this are not tracked (their waits are dropped at no close): a bound on memory */
#define SRV_MAX_TRACKED_FD (1 << 20)

/* libzmq's own routing id: [0][uint32 big-endian]; *n its counter. Ids starting with a zero
   byte are reserved for libzmq (zmq_setsockopt(3), ZMQ_ROUTING_ID). */
static bool auto_id(const srv_peer *p, uint32_t *n)
{
    if (p->id_len != 5 || p->id[0] != 0)
        return false;
    *n = (uint32_t)p->id[1] << 24 | (uint32_t)p->id[2] << 16 | (uint32_t)p->id[3] << 8 | p->id[4];
    return true;
}

/* Whether counter a was taken after b. The counter starts at a random value and wraps, so
   the difference is read modulo 2^32 (ids on one fd are far less than 2^31 apart). */
static bool later(uint32_t a, uint32_t b)
{
    uint32_t d = a - b;
    return d != 0 && d < 0x80000000u;
}

static srv_fdconn *entry(td_server *srv, int fd)
{
    if (fd < 0 || fd >= SRV_MAX_TRACKED_FD)
        return NULL;
    if (fd >= srv->n_fdconn) {
        int n = srv->n_fdconn ? srv->n_fdconn : 64;
        while (n <= fd)
            n *= 2;
        srv_fdconn *t = realloc(srv->fdconn, sizeof *t * (size_t)n);
        if (!t)
            return NULL;
        memset(t + srv->n_fdconn, 0, sizeof *t * (size_t)(n - srv->n_fdconn));
        srv->fdconn = t;
        srv->n_fdconn = n;
    }
    return &srv->fdconn[fd];
}

static const srv_fdconn *lookup(const td_server *srv, int fd)
{
    return fd >= 0 && fd < srv->n_fdconn ? &srv->fdconn[fd] : NULL;
}

/* A waiter's connection is known closed: its fd closed since the last accept, or a
   connection that attached later has been seen on its fd. */
static bool waiter_gone(const td_server *srv, const srv_peer *peer)
{
    const srv_fdconn *e = peer->valid ? lookup(srv, peer->fd) : NULL;
    if (!e)
        return false;
    uint32_t n;
    return e->closed || (e->owned && auto_id(peer, &n) && later(e->owner, n));
}

int srv_conn_drop_stale(td_server *srv)
{
    return srv_goal_drop_waiters(srv, waiter_gone);
}

void srv_conn_accepted(td_server *srv, int fd)
{
    srv_fdconn *e = entry(srv, fd);
    if (e)
        e->closed = false;
}

int srv_conn_closed(td_server *srv, int fd)
{
    srv_fdconn *e = entry(srv, fd);
    if (!e)
        return 0;
    e->closed = true;
    return srv_conn_drop_stale(srv);
}

bool srv_conn_message(td_server *srv, const srv_peer *peer, int *replaced)
{
    *replaced = 0;
    srv_fdconn *e = peer->valid ? entry(srv, peer->fd) : NULL;
    if (!e)
        return false;
    uint32_t n;
    if (auto_id(peer, &n) && (!e->owned || later(n, e->owner))) {
        bool had_owner = e->owned;
        e->owner = n;
        e->owned = true;
        if (had_owner)
            *replaced = srv_conn_drop_stale(srv);
    }
    /* Every monitor event before this message has been handled, its connection's accept
       among them: a close seen since is its own connection's (or a later one's). */
    return waiter_gone(srv, peer);
}

void srv_conns_free(td_server *srv)
{
    free(srv->fdconn);
    srv->fdconn = NULL;
    srv->n_fdconn = 0;
}
