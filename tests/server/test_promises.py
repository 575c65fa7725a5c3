#!/usr/bin/python3
"""Behaviours protocol/PROTOCOL.md promises that no other test checked: the events
resumed, protocol_cleared, record_started, record_stopped and checkpoint_written; the batch
limit; a failed reset keeping the old tissue; restore cancelling a waiting goal. Every wait
is on a condition (a reply, an event), bounded in time."""
import json
import os
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402


def next_event(sub, kind):
    _, ev, _ = sub.recv_until(lambda t, hd, f: hd.get("type") == kind, timeout=10)
    return ev


def test_events_never_asserted_elsewhere():
    with tempfile.TemporaryDirectory() as d:
        with h.Server(args=["--paused", "--data-dir", d]) as s:
            c = s.client()
            sub = s.subscriber("event")
            h.wait_subscribed(c, "event")
            c.ok("resume")
            assert next_event(sub, "resumed")["type"] == "resumed"
            c.ok("pause")
            c.ok("protocol", {"action": "clear"})
            next_event(sub, "protocol_cleared")
            r = c.ok("record", {"action": "start", "file": "rec.h5"})
            ev = next_event(sub, "record_started")
            assert ev["data"]["file"] == "rec.h5", ev
            c.ok("step", {"n": 10, "wait": True})
            c.ok("record", {"action": "stop"})
            ev = next_event(sub, "record_stopped")
            assert ev["step"] >= r.get("step", 0) + 10, (r, ev)
            c.ok("checkpoint", {"file": "ck.h5"})
            ev = next_event(sub, "checkpoint_written")
            assert ev["data"]["file"] == "ck.h5", ev
            assert os.path.exists(os.path.join(d, "rec.h5")) and os.path.exists(os.path.join(d, "ck.h5"))
            sub.close()


def test_batch_limit():
    """A batch of 256 entries is answered; one of 257 is refused whole with -32600."""
    with h.Server(args=["--paused"]) as s:
        c = s.client()
        ok = [c.request("get", {"names": ["dt"]}) for _ in range(256)]
        c.send_raw(json.dumps(ok))
        reps = c.recv_json(timeout=30)
        assert isinstance(reps, list) and len(reps) == 256 and all("result" in r for r in reps)
        c.send_raw(json.dumps(ok + [c.request("status")]))
        rep = c.recv_json(timeout=30)
        assert isinstance(rep, dict) and rep["error"]["code"] == -32600, rep
        h.SCHEMAS.validate("error.json", rep)
        assert c.ok("status")["state"] == "paused"


def test_failed_reset_keeps_the_tissue():
    with h.Server(args=["--paused"]) as s:
        c = s.client()
        c.ok("step", {"n": 25, "wait": True})
        before = c.ok("status")
        e = c.error("reset", {"scene": {"tissue": {"cells": 16, "p0": -1}}}, code=-32004)
        assert "tissue.p0" in e["message"], e
        after = c.ok("status")
        for k in ("step", "time", "strain", "t1_count", "params", "fixed"):
            assert after[k] == before[k], (k, before[k], after[k])
        c.ok("step", {"n": 5, "wait": True})  # and it still runs
        assert c.ok("status")["step"] == before["step"] + 5


def test_restore_cancels_a_waiting_goal():
    with tempfile.TemporaryDirectory() as d:
        with h.Server(args=["--paused", "--data-dir", d]) as s:
            c, waiter = s.client(), s.client()
            c.ok("checkpoint", {"file": "start.h5"})
            req = waiter.request("step", {"n": 10 ** 9, "wait": True})
            waiter.send_raw(json.dumps(req))
            # the goal is pending once status reports it
            for _ in range(500):
                if c.ok("status")["goal"] is not None:
                    break
            else:
                raise AssertionError("the step goal never showed in status")
            c.ok("restore", {"file": "start.h5"})
            rep = waiter.recv_json(timeout=10)
            assert rep["id"] == req["id"] and rep["error"]["code"] == -32003, rep
            h.SCHEMAS.validate("error.json", rep)
            assert c.ok("status")["goal"] is None


if __name__ == "__main__":
    h.run_tests([test_events_never_asserted_elsewhere, test_batch_limit,
                 test_failed_reset_keeps_the_tissue, test_restore_cancels_a_waiting_goal])
