"""The loop stays responsive while `reset` builds a new tissue (issue 13, finding 1).

A reset whose preparation takes minutes used to freeze the server: no reply to
anyone and SIGTERM ignored. Now the tissue is built on a worker thread: status
answers meanwhile, the reset can be cancelled (its caller gets -32003), SIGTERM
stops the server at once (exit 0, the caller gets -32006), a second reset while
one builds is refused (busy), and an ordinary reset still replies with the new
tissue.
"""
import json
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402

# 16 cells prepared for 1e6 time units: about two minutes of stepping on this machine
SLOW = {"tissue": {"cells": 16, "seed": 3, "prepare": {"time": 1e6, "relax_time": 0}}}


def test_status_and_cancel_during_reset():
    with h.Server() as s:
        a, b = s.client(), s.client()
        a.send_raw(json.dumps(a.request("reset", {"scene": SLOW})))
        st = b.ok("status", timeout=10)  # answered while the tissue is built
        assert st["fixed"]["n_cells"] == 16
        e = b.error("reset", {}, code=-32001)
        assert "being built" in e["message"]
        e = b.error("reset", {"cancel": True, "seed": 3}, code=-32602)
        r = b.ok("reset", {"cancel": True})
        assert r["cancelled"] is True
        rep = a.recv_json(10)
        assert rep["error"]["code"] == -32003, rep
        h.SCHEMAS.validate("error.json", rep)
        assert b.ok("reset", {"cancel": True})["cancelled"] is False  # nothing to cancel
        # an ordinary reset still gives the new tissue, over the socket
        r = b.ok("reset", {"scene": dict(h.SMALL_SCENE, name="again"), "seed": 5}, timeout=30)
        assert r["name"] == "again" and r["fixed"]["seed"] == 5 and r["step"] == 0
        assert b.ok("status")["fixed"]["seed"] == 5
        batch = [{"jsonrpc": "2.0", "id": 7, "method": "reset"}]
        b.send_raw(json.dumps(batch))
        reps = b.recv_json(10)
        assert reps[0]["error"]["code"] == -32602 and "batch" in reps[0]["error"]["message"]


def test_sigterm_during_reset():
    s = h.Server()
    try:
        a, b = s.client(), s.client()
        a.send_raw(json.dumps(a.request("reset", {"scene": SLOW})))
        b.ok("status", timeout=10)  # the build has started: its request was handled
        s.proc.terminate()
        assert s.wait(30) == 0, s.log()[-2000:]
        rep = a.recv_json(5)
        assert rep["error"]["code"] == -32006, rep
    finally:
        s.kill()


def test_batch_reply_bounded():
    """256 snapshots of a 10 000-cell tissue in one batch: 646 MB and 70 s before; now the
    replies stop at the 32 MiB limit and the rest are refused, each by its id."""
    big = {"name": "big", "tissue": {"cells": 10000, "seed": 1, "prepare": {"time": 0, "relax_time": 0}},
           "protocol": [{"for": {"time": 1e9}}]}
    with h.Server(scene=big, args=["--paused"]) as s:
        c = s.client()
        batch = [{"jsonrpc": "2.0", "id": i, "method": "snapshot"} for i in range(255)]
        batch.append({"jsonrpc": "2.0", "method": "snapshot"})  # a notification: never answered
        c.send_raw(json.dumps(batch))
        if not c.sock.poll(60000):
            raise TimeoutError("no reply to the batch")
        raw = c.sock.recv_multipart()[-1]
        assert len(raw) <= 32 * 2**20, len(raw)
        reps = json.loads(raw)
        assert isinstance(reps, list), raw[:500]
        assert [r["id"] for r in reps] == list(range(255))
        ok = [r for r in reps if "result" in r]
        refused = [r for r in reps if "error" in r]
        assert 1 <= len(ok) < 255 and len(ok) + len(refused) == 255
        assert all(r["error"]["code"] == -32005 for r in refused)
        assert all(r["id"] > ok[-1]["id"] for r in refused)  # in order: the first ones ran
        h.SCHEMAS.validate("error.json", refused[0])
        assert ok[0]["result"]["n_cells"] == 10000 and len(ok[0]["result"]["x"]) > 0
        assert c.ok("status")["fixed"]["n_cells"] == 10000
        print("batch: %d snapshots answered, %d refused, %.1f MB" % (len(ok), len(refused), len(raw) / 1e6))


def test_rate_limit_per_connection():
    """A connection sending far more than its share (20 batches of 256 at once) gets
    -32008 for what exceeds its bucket; another connection is served as usual."""
    with h.Server() as s:
        flood, other = s.client(), s.client()
        batch = [{"jsonrpc": "2.0", "id": i, "method": "get", "params": {"names": ["v"]}}
                 for i in range(256)]
        for _ in range(20):
            flood.send_raw(json.dumps(batch))
        assert "fixed" in other.ok("status")
        served = limited = 0
        for _ in range(20):
            rep = flood.recv_json(30)
            if isinstance(rep, list):
                served += 1
                assert all("result" in r for r in rep)
            else:
                limited += 1
                assert rep["error"]["code"] == -32008, rep
                assert rep["error"]["data"]["retry_after_ms"] > 0
                h.SCHEMAS.validate("error.json", rep)
        assert served >= 3 and limited >= 1, (served, limited)
        assert "fixed" in other.ok("status")
        assert re.search(r"WARN\s+rate limit: fd \d+ sends faster than 500 requests a second", s.log())
        print("flood: %d batches served, %d refused" % (served, limited))


if __name__ == "__main__":
    h.run_tests([test_status_and_cancel_during_reset, test_sigterm_during_reset,
                 test_batch_reply_bounded, test_rate_limit_per_connection])
