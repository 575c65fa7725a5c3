/*
 * Sockets and the event loop. While running: a slice of stepping, then a
 * non-blocking poll that drains every pending request and subscription. While
 * paused: the poll blocks (with a timeout, so that a signal arriving just
 * before it is still seen promptly).
 */
#include "conns.h"
#include "run.h"
#include "streams.h"
#include "server_internal.h"
#include "reset.h"

#include <errno.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <zmq.h>

#define TD_PAUSED_POLL_MS 100
/* Requests handled per poll round before stepping again (keeps a flood from starving the sim). */
#define TD_MAX_REQUESTS_PER_ROUND 64

static td_status zfail(td_error *err, const char *what, const char *ep)
{
    return td_fail(err, TD_ERR_INVALID, "%s %s: %s", what, ep ? ep : "", zmq_strerror(zmq_errno()));
}

void srv_close_sockets(td_server *srv)
{
    if (srv->monitor) {
        zmq_socket_monitor(srv->control, NULL, 0); /* stop monitoring first */
        zmq_close(srv->monitor);
    }
    srv->monitor = NULL;
    if (srv->control)
        zmq_close(srv->control);
    if (srv->stream)
        zmq_close(srv->stream);
    if (srv->zap)
        zmq_close(srv->zap);
    srv->control = srv->stream = srv->zap = NULL;
    if (srv->zctx)
        zmq_ctx_term(srv->zctx);
    srv->zctx = NULL;
}

td_status td_server_bind(td_server *srv, td_error *err)
{
    srv->zctx = zmq_ctx_new();
    if (!srv->zctx)
        return zfail(err, "zmq context", NULL);
    srv->control = zmq_socket(srv->zctx, ZMQ_ROUTER);
    srv->stream = zmq_socket(srv->zctx, ZMQ_XPUB);
    if (!srv->control || !srv->stream) {
        srv_close_sockets(srv);
        return zfail(err, "zmq socket", NULL);
    }
    int linger = SRV_LINGER_MS, hwm = SRV_STREAM_SNDHWM, one = 1;
    int64_t maxmsg = SRV_ZMQ_MAXMSGSIZE;
    if (srv->auth.curve) {
        /* The ZAP handler must exist before the first handshake: bound first, answered in
           the loop (zap.c). Both sockets are CURVE servers in the "tissued" domain. */
        int zero = 0;
        srv->zap = zmq_socket(srv->zctx, ZMQ_REP);
        if (!srv->zap || zmq_setsockopt(srv->zap, ZMQ_LINGER, &zero, sizeof zero) != 0 ||
            zmq_bind(srv->zap, "inproc://zeromq.zap.01") != 0) {
            td_status s = zfail(err, "cannot start the ZAP handler", NULL);
            srv_close_sockets(srv);
            return s;
        }
        void *socks[2] = {srv->control, srv->stream};
        for (int i = 0; i < 2; i++)
            if (zmq_setsockopt(socks[i], ZMQ_CURVE_SERVER, &one, sizeof one) != 0 ||
                zmq_setsockopt(socks[i], ZMQ_CURVE_SECRETKEY, srv->auth.server.secret_z85, 40) != 0 ||
                zmq_setsockopt(socks[i], ZMQ_ZAP_DOMAIN, "tissued", 7) != 0) {
                td_status s = zfail(err, "cannot switch CURVE on (libzmq without CURVE?)", NULL);
                srv_close_sockets(srv);
                return s;
            }
    }
    /* IPv6 endpoints (tcp://[::1]:5555) need ZMQ_IPV6; it is set only for them, since on
       an IPv4 endpoint it makes the bound address read tcp://[::ffff:127.0.0.1]:5555. */
    if (strchr(srv->control_ep_cfg, '['))
        zmq_setsockopt(srv->control, ZMQ_IPV6, &one, sizeof one);
    if (strchr(srv->stream_ep_cfg, '['))
        zmq_setsockopt(srv->stream, ZMQ_IPV6, &one, sizeof one);
    int ctl_hwm = SRV_CONTROL_SNDHWM;
    if (zmq_setsockopt(srv->control, ZMQ_MAXMSGSIZE, &maxmsg, sizeof maxmsg) != 0 ||
        zmq_setsockopt(srv->control, ZMQ_SNDHWM, &ctl_hwm, sizeof ctl_hwm) != 0 ||
        zmq_setsockopt(srv->control, ZMQ_LINGER, &linger, sizeof linger) != 0 ||
        zmq_setsockopt(srv->stream, ZMQ_LINGER, &linger, sizeof linger) != 0 ||
        zmq_setsockopt(srv->stream, ZMQ_SNDHWM, &hwm, sizeof hwm) != 0 ||
        /* every subscribe and unsubscribe reaches us: per-topic subscriber counts */
        zmq_setsockopt(srv->stream, ZMQ_XPUB_VERBOSER, &one, sizeof one) != 0) {
        srv_close_sockets(srv);
        return zfail(err, "zmq setsockopt", NULL);
    }
    if (zmq_bind(srv->control, srv->control_ep_cfg) != 0) {
        td_status s = zfail(err, "cannot bind control socket to", srv->control_ep_cfg);
        srv_close_sockets(srv);
        return s;
    }
    if (zmq_bind(srv->stream, srv->stream_ep_cfg) != 0) {
        td_status s = zfail(err, "cannot bind stream socket to", srv->stream_ep_cfg);
        srv_close_sockets(srv);
        return s;
    }
    /* Connection events of the control socket: a closed connection drops its waiters
       (handle_monitor), and what ZeroMQ drops without a reply (a message over
       ZMQ_MAXMSGSIZE closes its connection) leaves a debug line in the log. */
    if (zmq_socket_monitor(srv->control, "inproc://tissued-control-monitor",
                           ZMQ_EVENT_ACCEPTED | ZMQ_EVENT_DISCONNECTED) == 0) {
        srv->monitor = zmq_socket(srv->zctx, ZMQ_PAIR);
        int zero = 0;
        if (srv->monitor)
            zmq_setsockopt(srv->monitor, ZMQ_LINGER, &zero, sizeof zero);
        if (srv->monitor && zmq_connect(srv->monitor, "inproc://tissued-control-monitor") != 0) {
            zmq_close(srv->monitor);
            srv->monitor = NULL;
        }
    }
    size_t len = sizeof srv->control_ep;
    zmq_getsockopt(srv->control, ZMQ_LAST_ENDPOINT, srv->control_ep, &len);
    len = sizeof srv->stream_ep;
    zmq_getsockopt(srv->stream, ZMQ_LAST_ENDPOINT, srv->stream_ep, &len);
    srv_log(&srv->log, TD_LOG_INFO, "listening control=%s stream=%s", srv->control_ep, srv->stream_ep);
    return TD_OK;
}

/* Read the rest of a multipart message and throw it away; returns the number of extra parts. */
static int drain_parts(void *sock)
{
    int extra = 0, more = 1;
    size_t sz = sizeof more;
    while (zmq_getsockopt(sock, ZMQ_RCVMORE, &more, &sz) == 0 && more) {
        zmq_msg_t m;
        zmq_msg_init(&m);
        if (zmq_msg_recv(&m, sock, 0) < 0) {
            zmq_msg_close(&m);
            break;
        }
        zmq_msg_close(&m);
        extra++;
    }
    return extra;
}

static bool has_more(void *sock)
{
    int more = 0;
    size_t sz = sizeof more;
    return zmq_getsockopt(sock, ZMQ_RCVMORE, &more, &sz) == 0 && more;
}

static bool handle_monitor(td_server *srv);

/* One control message: [routing id] [optional empty delimiter] payload, or [routing id] and
   an empty frame: a peer's hello (ZMQ_PROBE_ROUTER), which has no answer. Returns false when
   none. */
static bool handle_control(td_server *srv)
{
    zmq_msg_t idm;
    zmq_msg_init(&idm);
    if (zmq_msg_recv(&idm, srv->control, ZMQ_DONTWAIT) < 0) {
        zmq_msg_close(&idm);
        return false;
    }
    srv_peer peer = {.valid = true, .fd = -1};
    size_t idlen = zmq_msg_size(&idm);
    if (idlen > sizeof peer.id)
        idlen = sizeof peer.id;
    memcpy(peer.id, zmq_msg_data(&idm), idlen);
    peer.id_len = idlen;
    zmq_msg_close(&idm);
    if (!has_more(srv->control))
        return true; /* a bare routing id: nothing to answer */

    zmq_msg_t body;
    zmq_msg_init(&body);
    if (zmq_msg_recv(&body, srv->control, 0) < 0) {
        zmq_msg_close(&body);
        return true;
    }
    if (zmq_msg_size(&body) == 0 && has_more(srv->control)) {
        /* REQ-style envelope: an empty delimiter, then the payload. */
        peer.delimiter = true;
        zmq_msg_close(&body);
        zmq_msg_init(&body);
        if (zmq_msg_recv(&body, srv->control, 0) < 0) {
            zmq_msg_close(&body);
            return true;
        }
    }
    if (has_more(srv->control)) {
        int extra = drain_parts(srv->control);
        zmq_msg_close(&body);
        srv_log(&srv->log, TD_LOG_INFO, "multipart request (%d extra parts) rejected", extra);
        cJSON *data = cJSON_CreateObject();
        cJSON_AddNumberToObject(data, "extra_parts", extra);
        srv_send_reply(srv, &peer,
                             jr_error(NULL, JR_INVALID_REQUEST, "a request must be a single frame", data));
        return true;
    }
    peer.fd = zmq_msg_get(&body, ZMQ_SRCFD); /* -1 when unknown */
    /* Connection events before this message go first: with libzmq's one I/O thread the
       accept of its connection, and the close of every earlier connection on its fd, were
       reported before it arrived, so once the monitor is drained its fd's state tells
       whether its connection has closed (conns.h). */
    while (handle_monitor(srv))
        ;
    int replaced = 0;
    bool stale = srv_conn_message(srv, &peer, &replaced);
    if (replaced > 0)
        srv_log(&srv->log, TD_LOG_INFO, "a new connection on fd %d: the closed one's wait is dropped "
                "(the goal stays)", peer.fd);
    if (zmq_msg_size(&body) == 0 && !peer.delimiter) {
        zmq_msg_close(&body);
        return true; /* a hello: nothing to answer */
    }
    /* The role comes with every message: the ZAP handler tagged the connection (zap.c). */
    const char *uid = srv->auth.curve ? zmq_msg_gets(&body, "User-Id") : NULL;
    peer.role = srv_role_of_user(uid, srv->auth.curve);
    if (uid)
        snprintf(peer.who, sizeof peer.who, "%s", uid);
    else
        snprintf(peer.who, sizeof peer.who, "fd %d", peer.fd);
    char *reply = srv_process(srv, &peer, zmq_msg_data(&body), zmq_msg_size(&body));
    zmq_msg_close(&body);
    /* A request can still be queued when its connection has closed (a client interrupted
       just after sending: Ctrl-C in run_until wait). It has run; a wait it asked for is
       dropped now, as the close would have dropped it. */
    if (stale && srv_conn_drop_stale(srv) > 0)
        srv_log(&srv->log, TD_LOG_INFO, "a request arrived from a closed connection (fd %d): its wait "
                "is dropped (the goal stays)", peer.fd);
    if (reply) {
        /* Send the text as is (srv_send_reply takes a cJSON; this path avoids re-parsing). */
        int rc = zmq_send(srv->control, peer.id, peer.id_len, ZMQ_SNDMORE | ZMQ_DONTWAIT);
        if (rc >= 0 && peer.delimiter)
            rc = zmq_send(srv->control, "", 0, ZMQ_SNDMORE | ZMQ_DONTWAIT);
        if (rc >= 0)
            rc = zmq_send(srv->control, reply, strlen(reply), ZMQ_DONTWAIT);
        if (rc < 0)
            srv_log(&srv->log, TD_LOG_WARN, "reply not sent: %s", zmq_strerror(zmq_errno()));
        free(reply);
    }
    return true;
}

/* One monitor event: frame 1 = uint16 event + uint32 value, frame 2 = the endpoint. */
static bool handle_monitor(td_server *srv)
{
    unsigned char ev[6];
    if (!srv->monitor || zmq_recv(srv->monitor, ev, sizeof ev, ZMQ_DONTWAIT) < 0)
        return false;
    char addr[256] = "";
    int n = zmq_recv(srv->monitor, addr, sizeof addr - 1, 0);
    if (n > 0)
        addr[n < (int)sizeof addr - 1 ? n : (int)sizeof addr - 1] = '\0';
    uint16_t event;
    uint32_t value;
    memcpy(&event, ev, sizeof event);
    memcpy(&value, ev + 2, sizeof value);
    if (event == ZMQ_EVENT_DISCONNECTED) {
        /* Every client that exits closes its connection: routine, a debug line. What
           matters is a client that went while waiting (Ctrl-C in run_until wait): its
           wait is dropped so status shows no stale waiter. A message over
           ZMQ_MAXMSGSIZE also closes a connection; that limit is in PROTOCOL.md. */
        int fd = (int)value;
        int dropped = srv_conn_closed(srv, fd);
        if (dropped > 0)
            srv_log(&srv->log, TD_LOG_INFO,
                    "a client closed its connection while waiting for %s; its wait is dropped "
                    "(the goal stays; fd %d)", srv->goal.origin ? srv->goal.origin : "a goal", fd);
        else
            srv_log(&srv->log, TD_LOG_DEBUG, "a control connection closed (fd %d)", fd);
    } else {
        srv_conn_accepted(srv, (int)value); /* ZMQ_EVENT_ACCEPTED: the fd is a live connection */
        srv_log(&srv->log, TD_LOG_DEBUG, "control connection accepted on %s (fd %d)", addr, (int)value);
    }
    return true;
}

static bool handle_subscription(td_server *srv)
{
    zmq_msg_t m;
    zmq_msg_init(&m);
    if (zmq_msg_recv(&m, srv->stream, ZMQ_DONTWAIT) < 0) {
        zmq_msg_close(&m);
        return false;
    }
    srv_streams_subscription(srv, zmq_msg_data(&m), zmq_msg_size(&m));
    zmq_msg_close(&m);
    drain_parts(srv->stream);
    return true;
}

int td_server_run(td_server *srv, volatile sig_atomic_t *stop_flag)
{
    if (!srv->control) {
        srv_log(&srv->log, TD_LOG_ERROR, "td_server_run: sockets not bound");
        return 1;
    }
    zmq_pollitem_t items[4] = {
        {srv->control, 0, ZMQ_POLLIN, 0},
        {srv->stream, 0, ZMQ_POLLIN, 0},
    };
    int n_items = 2;
    if (srv->monitor)
        items[n_items++] = (zmq_pollitem_t){srv->monitor, 0, ZMQ_POLLIN, 0};
    if (srv->zap)
        items[n_items++] = (zmq_pollitem_t){srv->zap, 0, ZMQ_POLLIN, 0};
    while (!srv->stop_requested && !(stop_flag && *stop_flag)) {
        if (srv->running)
            srv_run_slice(srv, srv->slice_s, INT64_MAX);
        if (srv->stop_requested || (stop_flag && *stop_flag))
            break;
        long timeout = srv->running ? 0 : TD_PAUSED_POLL_MS;
        int rc = zmq_poll(items, n_items, timeout);
        if (rc < 0) {
            if (zmq_errno() == EINTR)
                continue;
            srv_log(&srv->log, TD_LOG_ERROR, "zmq_poll: %s", zmq_strerror(zmq_errno()));
            break;
        }
        /* A tissue built off the loop (reset.c) goes in at a step boundary. */
        srv_reset_poll(srv);
        /* Handshakes wait for the ZAP handler: answer them every round. */
        for (int k = 0; srv->zap && k < TD_MAX_REQUESTS_PER_ROUND; k++)
            if (!srv_zap_handle(srv->zap, &srv->auth, &srv->log))
                break;
        /* Connection events first: a closed connection's waiters go before a request from
           a new connection that may reuse its fd is read. */
        while (handle_monitor(srv))
            ;
        /* Stream messages made before a request's reply go out before it. */
        if (items[0].revents & ZMQ_POLLIN)
            srv_streams_flush(srv, true);
        for (int k = 0; k < TD_MAX_REQUESTS_PER_ROUND && !srv->stop_requested; k++)
            if (!handle_control(srv))
                break;
        for (int k = 0; k < TD_MAX_REQUESTS_PER_ROUND; k++)
            if (!handle_subscription(srv))
                break;
        /* Queued stream messages go out within SRV_STREAM_FLUSH_S, at once while paused. */
        srv_streams_flush(srv, !srv->running);
    }
    if (stop_flag && *stop_flag)
        srv_log(&srv->log, TD_LOG_INFO, "signal received: stopping");
    td_view v;
    srv_view(srv, &v);
    srv_log(&srv->log, TD_LOG_INFO, "stopped at step %lld; closing sockets", (long long)v.step);
    srv_goal_cancel(srv, TD_RPC_SHUTTING_DOWN, "the server is stopping");
    srv_reset_abandon(srv, TD_RPC_SHUTTING_DOWN, "the server is stopping");
    srv_stream_event(srv, "shutdown", NULL, NULL);
    srv_streams_flush(srv, true);
    srv_close_sockets(srv);
    return 0;
}
