"""Lifecycle: SIGTERM/SIGINT and shutdown under load exit 0 at a step boundary;
a numerical instability pauses the sim, publishes an event and keeps the last
good (finite) state."""
import json
import math
import os
import signal
import sys
import threading
import time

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

    def hammer():
        c2 = s.client()
        while not stop.is_set():
            try:
                c2.call("status", timeout=1.0)
            except Exception:
                return

    t = threading.Thread(target=hammer, daemon=True)
    t.start()
    time.sleep(0.3)
    return c, subs, t


def stop_with_signal(sig):
    with h.Server() as s:
        stop = threading.Event()
        c, subs, t = load(s, stop)
        assert c.ok("status")["state"] == "running"
        t0 = time.time()
        s.proc.send_signal(sig)
        rc = s.wait(10)
        took = time.time() - t0
        stop.set()
        assert rc == 0, rc
        assert took < 3.0, took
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
        t0 = time.time()
        s.proc.send_signal(signal.SIGINT)
        assert s.wait(5) == 0 and time.time() - t0 < 2.0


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
        time.sleep(0.1)
        s.client().ok("shutdown")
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
        # it stays paused at the last good state
        time.sleep(0.1)
        assert c.ok("status")["step"] == st["step"]
        # fix the parameters and go on
        c.ok("set", {"dt": 0.01, "v": 0.1})
        r = c.ok("step", {"n": 50, "wait": True})
        assert r["step"] == st["step"] + 50
        st2 = c.ok("status")
        assert st2["unstable"] is False and st2["state"] == "paused"
        c.ok("resume")
        time.sleep(0.1)
        assert c.ok("status")["step"] > r["step"]


if __name__ == "__main__":
    h.run_tests([test_sigterm_under_load, test_sigint_under_load, test_sigint_while_paused,
                 test_shutdown_under_load, test_shutdown_answers_waiters, test_instability_pauses])
