"""Lifecycle: SIGTERM/SIGINT and shutdown under load exit 0 at a step boundary;
a numerical instability pauses the sim, publishes an event and keeps the last
good (finite) state."""
import json
import math
import os
import signal
import socket
import sys
import threading

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402

BLOWUP = {
    "name": "blowup16",
    "tissue": {"cells": 16, "prepare": {"time": 0, "relax_time": 0}},
    "dynamics": {"dt": 1.0, "v": 50.0},
    "protocol": [{"for": {"time": 1e9}}],
}


def load(s, stop):
    """Hammer the server: every-step stress and snapshot subscribers plus a client."""
    c = s.client()
    c.ok("stream", {"topic": "stress", "every_steps": 1})
    c.ok("stream", {"topic": "snapshot", "every_steps": 10})
    subs = [s.subscriber("stress"), s.subscriber("snapshot", rcvhwm=5)]
    h.wait_subscribed(c, "snapshot")

    answered = threading.Event()

    def hammer():
        c2 = s.client()
        while not stop.is_set():
            try:
                c2.call("status", timeout=1.0)
                answered.set()
            except Exception:
                return

    t = threading.Thread(target=hammer, daemon=True)
    t.start()
    # under load = the hammering client has been answered and both topics are flowing
    assert answered.wait(h.scaled(5)), "the hammering client got no reply"
    for sub in subs:
        sub.recv()
    return c, subs, t


def stop_with_signal(sig):
    with h.Server() as s:
        stop = threading.Event()
        c, subs, t = load(s, stop)
        assert c.ok("status")["state"] == "running"
        s.proc.send_signal(sig)
        rc = s.wait(10)  # a bound on the exit, not a latency check (that is bench/)
        stop.set()
        assert rc == 0, rc
        log = s.log()
        assert "signal received" in log and "closing sockets" in log, log[-2000:]


def test_sigterm_under_load():
    stop_with_signal(signal.SIGTERM)


def test_sigint_under_load():
    stop_with_signal(signal.SIGINT)


def test_sigint_while_paused():
    with h.Server(args=["--paused"]) as s:
        c = s.client()
        assert c.ok("status")["state"] == "paused"
        s.proc.send_signal(signal.SIGINT)
        assert s.wait(5) == 0
        assert "signal received" in s.log()


def test_shutdown_under_load():
    with h.Server() as s:
        stop = threading.Event()
        c, subs, t = load(s, stop)
        ev = s.subscriber("event")
        h.wait_subscribed(c, "event")
        r = c.ok("shutdown")
        assert r["stopping"]
        assert s.wait(10) == 0
        stop.set()
        _, hd, _ = ev.recv_until(lambda tp, hd, f: hd["type"] == "shutdown", timeout=3)
        assert hd["step"] >= r["step"]


def test_shutdown_answers_waiters():
    with h.Server() as s:
        waiter = s.client()
        req = waiter.request("run_until", {"time": 1e9, "wait": True})
        waiter.send_raw(json.dumps(req))
        other = s.client()
        h.wait_for(lambda: (other.ok("status")["goal"] or {}).get("waiters") == 1, what="the waiter registered")
        other.ok("shutdown")
        rep = waiter.recv_json()
        h.validate_reply("run_until", rep)
        assert rep["id"] == req["id"] and rep["error"]["code"] == -32006
        assert s.wait(5) == 0


def test_instability_pauses():
    with h.Server(scene=BLOWUP, args=["--paused"]) as s:
        c = s.client()
        ev = s.subscriber("event")
        h.wait_subscribed(c, "event")
        e = c.error("step", {"n": 100, "wait": True}, code=-32000)
        _, hd, _ = ev.recv_until(lambda tp, hd, f: hd["type"] == "instability")
        assert hd["message"] and hd["data"]["status"]
        st = c.ok("status")
        assert st["state"] == "paused" and st["pause_reason"] == "instability" and st["unstable"] is True
        assert st["last_error"] == hd["message"] == e["message"]
        snap = c.ok("snapshot")
        for k in ("x", "y", "area", "perimeter", "tension", "pressure", "polarity"):
            assert all(math.isfinite(v) for v in snap[k]), k
        assert snap["step"] == hd["step"]  # the last good step
        # it stays paused at the last good state: a running server steps in every poll round,
        # and each of these requests is answered in a round of its own
        for _ in range(20):
            assert c.ok("status")["step"] == st["step"]
        # fix the parameters and go on
        c.ok("set", {"dt": 0.01, "v": 0.1})
        r = c.ok("step", {"n": 50, "wait": True})
        assert r["step"] == st["step"] + 50
        st2 = c.ok("status")
        assert st2["unstable"] is False and st2["state"] == "paused"
        c.ok("resume")
        h.wait_for(lambda: c.ok("status")["step"] > r["step"], what="stepping after resume")


def test_exit_2_at_start():
    """Every way `tissued serve` cannot start is exit 2 with a message naming the cause
    (PROTOCOL.md, Lifecycle: bad arguments, scene or endpoint)."""
    loop = ["--control", "tcp://127.0.0.1:*", "--stream", "tcp://127.0.0.1:*"]
    h.start_fails(loop + ["--bogus"], "unexpected argument --bogus")
    h.start_fails(loop + ["--log-level"], "unexpected argument --log-level (or its value is missing)")
    h.start_fails(loop + ["--log-level", "loud"], "unknown log level loud")
    h.start_fails(loop + ["--slice-ms", "0"], "--slice-ms needs a number in (0, 1000]")
    h.start_fails(loop + ["--peer-rate", "0"], "--peer-rate 0: needs requests a second in (0, 1e9]")
    h.start_fails(loop + ["--peer-rate", "fast"], "--peer-rate fast: needs requests a second")
    h.start_fails(loop + ["--peer-burst", "255"], "--peer-burst 255: needs a number of requests "
                  "in [256, 1e9] (a whole batch of 256 must fit)")
    h.start_fails(loop + ["--peer-burst", "1e10"], "--peer-burst 1e10: needs a number of requests")
    h.start_fails(loop + ["--data-dir", "/nonexistent/tissued-data"], "does not exist")
    h.start_fails(loop + ["--scene", "/nonexistent/scene.json"], "/nonexistent/scene.json: cannot open")
    h.start_fails(loop, "tissue.cells: must be k*k with k even", scene={"tissue": {"cells": 7}})
    h.start_fails(["--control", "tcp://127.0.0.1:notaport", "--stream", "tcp://127.0.0.1:*"],
                  "cannot bind control socket to tcp://127.0.0.1:notaport")
    # a transport the server cannot serve is named as such (not refused as non-loopback), with
    # the accepted ones
    accepted = "(use tcp://HOST:PORT or ipc://PATH)"
    err = h.start_fails(["--control", "foo://x", "--stream", "tcp://127.0.0.1:*"],
                        "--control foo://x: unknown transport foo:// " + accepted)
    assert "CURVE" not in err and "loopback" not in err, err
    h.start_fails(["--control", "tcp://127.0.0.1:*", "--stream", "pgm://eth0;239.1.1.1:5555"],
                  "--stream pgm://eth0;239.1.1.1:5555: unknown transport pgm:// " + accepted)
    h.start_fails(["--control", "5555"], "--control 5555: not an endpoint " + accepted)
    h.start_fails(["--control", "inproc://x"], "inproc:// reaches only this process")
    # a port another process holds, for either socket
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        ep = "tcp://127.0.0.1:%d" % taken.getsockname()[1]
        err = h.start_fails(["--control", ep, "--stream", "tcp://127.0.0.1:*"],
                            "cannot bind control socket to %s: Address already in use" % ep)
        assert "listening" not in err, err
        h.start_fails(["--control", "tcp://127.0.0.1:*", "--stream", ep],
                      "cannot bind stream socket to %s: Address already in use" % ep)


if __name__ == "__main__":
    h.run_tests([test_sigterm_under_load, test_sigint_under_load, test_sigint_while_paused,
                 test_shutdown_under_load, test_shutdown_answers_waiters, test_instability_pauses,
                 test_exit_2_at_start])
