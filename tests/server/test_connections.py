"""Control connections and their waits: a wait ("wait": true) whose connection has closed
is dropped, also when the server reads the request only after the connection's close
and after a new connection has reused its file descriptor (a client interrupted just
after sending, Ctrl-C in run_until wait, that reconnects at once). A live connection's
wait stays.

The ordering is forced, not hoped for: while the server steps one slice (--slice-ms
1000, its main thread reads no request), a raw ZMTP connection sends its wait request
and closes, the server's I/O thread closes its socket, and a new connection gets the
same fd. Each test checks from the server's debug log that this ordering really came
about (the request was read after the new connection was accepted on the fd) and
tries again with a fresh server if it did not (a machine too loaded for one second)."""
import json
import os
import re
import socket
import sys
import time

import zmq

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402

SLICE_ARGS = ["--slice-ms", "1000", "--log-level", "debug"]
ATTEMPTS = 5
WAIT = {"steps": 10 ** 12, "wait": True}


def zmtp_frame(body, command=False):
    flags = 0x04 if command else 0x00
    if len(body) > 255:
        return bytes([flags | 0x02]) + len(body).to_bytes(8, "big") + body
    return bytes([flags, len(body)]) + body


def zmtp_property(name, value):
    return bytes([len(name)]) + name + len(value).to_bytes(4, "big") + value


def recv_exact(s, n):
    data = b""
    while len(data) < n:
        chunk = s.recv(n - len(data))
        assert chunk, "the server closed the connection during the handshake"
        data += chunk
    return data


def send_and_close(control, payload, routing_id=None, hello=False):
    """A DEALER written by hand (ZMTP 3.0, NULL mechanism): connect, greet, READY, and once
    the server's READY is in (a message before it would be a handshake error) send one
    message, close the sending side, and return once the server has closed its end (EOF):
    its fd for this connection is free again. hello: an empty message first, as a peer with
    ZMQ_PROBE_ROUTER sends."""
    m = re.match(r"tcp://127\.0\.0\.1:(\d+)$", control)
    assert m, control
    greeting = b"\xff" + b"\x00" * 8 + b"\x7f" + b"\x03\x00" + b"NULL".ljust(20, b"\x00") + b"\x00" * 32
    ready = b"\x05READY" + zmtp_property(b"Socket-Type", b"DEALER")
    if routing_id is not None:
        ready += zmtp_property(b"Identity", routing_id)
    s = socket.create_connection(("127.0.0.1", int(m.group(1))), timeout=h.scaled(10))
    try:
        s.sendall(greeting + zmtp_frame(ready, command=True))
        recv_exact(s, 64)  # the server's greeting
        flags = recv_exact(s, 1)[0]
        size = int.from_bytes(recv_exact(s, 8 if flags & 0x02 else 1), "big")
        assert flags & 0x04 and recv_exact(s, size).startswith(b"\x05READY"), "no READY"
        s.sendall((zmtp_frame(b"") if hello else b"") + zmtp_frame(payload))
        s.shutdown(socket.SHUT_WR)
        while True:  # EOF once the server has closed the connection (bounded by the timeout)
            try:
                if not s.recv(4096):
                    break
            except ConnectionResetError:
                break
    finally:
        s.close()


def dealer(srv, probe):
    """A pyzmq DEALER; returns it once its handshake with the server has completed."""
    d = srv.ctx.socket(zmq.DEALER)
    d.setsockopt(zmq.LINGER, 0)
    if probe:
        d.setsockopt(zmq.PROBE_ROUTER, 1)
    mon = d.get_monitor_socket(zmq.EVENT_HANDSHAKE_SUCCEEDED)
    try:
        d.connect(srv.control)
        assert mon.poll(int(h.scaled(10) * 1000)), "no handshake with the server"
        mon.recv_multipart()
    finally:
        d.disable_monitor()
        mon.close(0)
    return d


def request(method, params=None, id=1):
    req = {"jsonrpc": "2.0", "id": id, "method": method}
    if params is not None:
        req["params"] = params
    return json.dumps(req).encode()


def waiters(c):
    return (c.ok("status")["goal"] or {}).get("waiters", 0)


def ordering_forced(log, wait_fd):
    """Whether the server read the stale run_until only after it had handled the close of
    its connection and accepted a new connection on the same fd."""
    lines = log.splitlines()
    at = [i for i, l in enumerate(lines) if "command run_until from fd %d" % wait_fd in l]
    closed = [i for i, l in enumerate(lines) if "connection closed (fd %d)" % wait_fd in l
              or re.search(r"closed its connection while waiting.*\(fd %d\)" % wait_fd, l)]
    accepted = [i for i, l in enumerate(lines) if "control connection accepted" in l]
    return bool(at and closed and closed[0] < at[0] and len(accepted) >= 3
                and accepted[2] < at[0])


def reply_to(d, id):
    assert d.poll(int(h.scaled(10) * 1000)), "no reply to request %d" % id
    rep = json.loads(d.recv_multipart()[-1])
    assert rep["id"] == id, rep
    return rep


def wait_dropped(w):
    """Whether the watcher sees the goal's waiters drop to 0 (a bounded wait)."""
    try:
        h.wait_for(lambda: waiters(w) == 0, 10, "the stale wait to be dropped")
        return True
    except TimeoutError:
        return False


def forced_log(srv, d):
    """The server log once the new connection d has been answered, and the stale wait's fd,
    when the ordering came about (the request read after its fd was reused), else None."""
    d.send(request("status", id=3))
    reply_to(d, 3)  # the log line of d's status was written (and flushed) before the reply
    log = srv.log()
    fds = re.findall(r"command run_until from fd (\d+)", log)
    assert fds, log
    wait_fd = int(fds[0])
    last_status = re.findall(r"command status from fd (\d+)", log)[-1]  # d's: sent last
    if not ordering_forced(log, wait_fd) or int(last_status) != wait_fd:
        return None
    return wait_fd


def stale_wait_then_new_connection(probe, new_sends_first, routing_id, hello):
    """One try: the watcher's reply starts a slice; inside it the stale wait is sent and its
    connection closed, and a new DEALER connects (reusing the fd). Returns None when the
    ordering did not come about, else (whether the watcher saw the stale wait dropped
    before the new connection's last request, the fd, whether it was dropped by the end)."""
    with h.Server(args=SLICE_ARGS) as srv:
        w = srv.client()
        assert w.ok("status")["state"] == "running"  # the reply comes just before a slice
        send_and_close(srv.control, request("run_until", WAIT, id=7), routing_id, hello)
        d = dealer(srv, probe)
        try:
            if new_sends_first:
                d.send(request("status", id=2))
                reply_to(d, 2)
            h.wait_for(lambda: w.ok("status")["goal"], 10, "the stale run_until to be read")
            dropped = wait_dropped(w) if routing_id is None else None
            fd = forced_log(srv, d)
        finally:
            d.close(0)
        if fd is None:
            return None
        return dropped, fd, wait_dropped(w), srv.log()


def hello_read_late(log, fd):
    """Whether the new connection's hello was read only after the stale request (which then
    had its wait kept until that hello dropped it): the server read the stale request before
    the slice, in the same turn as the watcher's status, ahead of the new handshake."""
    return "a new connection on fd %d: the closed one's wait is dropped" % fd in log


def forced(probe, new_sends_first, routing_id=None, hello=False, hello_read_first=False):
    """hello_read_first: the ordering also needs the new connection's hello read before the
    stale request (a try where it came after is retried)."""
    for attempt in range(ATTEMPTS):
        r = stale_wait_then_new_connection(probe, new_sends_first, routing_id, hello)
        if r is not None and hello_read_first and hello_read_late(r[3], r[1]):
            r = None
        if r is not None:
            if attempt:
                print("(the ordering came about at try %d)" % (attempt + 1), flush=True)
            return r
    raise AssertionError("could not force the ordering in %d tries (stale request read after "
                         "its fd was reused)" % ATTEMPTS)


def test_stale_wait_dropped_when_a_probing_connection_reuses_its_fd():
    """The new connection announces itself (ZMQ_PROBE_ROUTER, as the project's clients do):
    the stale wait goes before it sends any request."""
    dropped, fd, _, _ = forced(probe=True, new_sends_first=False)
    assert dropped, "the stale wait on fd %d was kept for the new connection" % fd


def test_stale_wait_dropped_when_a_plain_connection_reuses_its_fd():
    """A new connection without the probe: its first request shows the fd's new owner."""
    dropped, fd, _, _ = forced(probe=False, new_sends_first=True)
    assert dropped, "the stale wait on fd %d was kept for the new connection" % fd


def test_stale_request_read_after_the_new_connections_hello():
    """The other order: both connections said hello, the ROUTER reads one message of each in
    turn, so the new connection's hello is read before the stale request, which then comes
    from a connection older than its fd's owner: it runs, its wait is not kept."""
    dropped, fd, _, log = forced(probe=True, new_sends_first=False, hello=True, hello_read_first=True)
    assert dropped, "the stale wait on fd %d was kept for the new connection" % fd
    assert "a request arrived from a closed connection (fd %d)" % fd in log, log


def test_live_wait_is_kept_and_dropped_at_its_close():
    """A wait from a live connection stays while a later connection comes and goes, and is
    dropped when its own connection closes."""
    with h.Server() as srv:
        w = srv.client()
        a = dealer(srv, probe=True)
        a.send(request("run_until", WAIT, id=1))
        h.wait_for(lambda: waiters(w) == 1, 10, "the wait to reach the server")
        for _ in range(3):
            b = dealer(srv, probe=True)
            b.send(request("status", id=2))
            assert b.poll(int(h.scaled(10) * 1000))
            b.recv_multipart()
            b.close(0)
        send_and_close(srv.control, request("status", id=3))
        assert w.ok("status")["goal"]["waiters"] == 1
        a.close(0)
        h.wait_for(lambda: waiters(w) == 0, 10, "the closed connection's wait to be dropped")


def test_probe_gets_no_reply():
    """ZMQ_PROBE_ROUTER's empty message is a connection's hello, not a request."""
    with h.Server() as srv:
        d = dealer(srv, probe=True)
        d.send(request("status", id=5))
        assert d.poll(int(h.scaled(10) * 1000))
        rep = json.loads(d.recv_multipart()[-1])
        assert rep["id"] == 5 and "result" in rep, rep
        assert not d.poll(300), "an unasked reply: %r" % d.recv_multipart()
        d.close(0)
        assert "parse error" not in srv.log()


def test_own_routing_id_falls_back_to_the_fd():
    """A peer that names itself (ZMQ_ROUTING_ID) has no order: its stale wait stays while
    the fd's new connection is open and is dropped when that closes (PROTOCOL.md)."""
    _, fd, dropped_at_close, _ = forced(probe=True, new_sends_first=False, routing_id=b"alice")
    assert dropped_at_close, "the stale wait on fd %d outlived the fd's connection" % fd


if __name__ == "__main__":
    h.run_tests([test_stale_wait_dropped_when_a_probing_connection_reuses_its_fd,
                 test_stale_wait_dropped_when_a_plain_connection_reuses_its_fd,
                 test_stale_request_read_after_the_new_connections_hello,
                 test_live_wait_is_kept_and_dropped_at_its_close,
                 test_probe_gets_no_reply,
                 test_own_routing_id_falls_back_to_the_fd])
