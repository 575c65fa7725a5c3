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


if __name__ == "__main__":
    h.run_tests([test_status_and_cancel_during_reset, test_sigterm_during_reset])
