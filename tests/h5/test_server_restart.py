"""Server checkpoint/restore across processes, and a recording read live.

    test_server_restart.py   (TISSUED=path/to/tissued in the environment)

Server A (`tissued serve --data-dir D`): record to a.h5 (read with h5py SWMR
while A runs freely, through a protocol stage change), then 1000 steps,
checkpoint mid.h5, 1000 more, checkpoint end_a.h5. Server B, a new process built from another scene:
restore mid.h5, 1000 steps, checkpoint end_b.h5. end_a and end_b hold the same
state bit for bit. Hostile names and bad files get error replies; B carries on.
Uses the server tests' harness (tests/server/tdharness.py).
"""
import os
import sys
import tempfile
import time

import h5py
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "server"))
import tdharness  # noqa: E402
import h5check  # noqa: E402
from h5check import check, finish  # noqa: E402


SCENE = {
    "tissue": {"cells": 36, "seed": 4, "p0": 3.85, "prepare": {"time": 1.0, "relax_time": 0.2}},
    "dynamics": {"shear_rate": 0.05, "v": 1.0},
    "protocol": [{"for": {"steps": 1500}}, {"set": {"v": 1.3}, "for": {"time": 1e9}}],
    "observe": {"every": 100},
}

with tempfile.TemporaryDirectory() as d:
    with tdharness.Server(scene=SCENE, args=["--data-dir", d, "--paused"]) as a:
        c = a.client()
        r = c.ok("record", {"action": "start", "file": "a.h5", "every": 50, "snapshot_every": 500})
        check(r["recording"] and r["file"] == "a.h5", "record start: %s" % r)
        # run freely for a moment and follow the file with a SWMR reader
        c.ok("resume")

        def grown_past(ds, n, timeout=30.0):
            """Refresh the SWMR dataset until it holds more than n rows (bounded wait)."""
            deadline = time.time() + timeout
            while True:
                ds.refresh()
                if ds.shape[0] > n or time.time() > deadline:
                    return ds.shape[0]
                time.sleep(0.05)

        with h5py.File(os.path.join(d, "a.h5"), "r", libver="latest", swmr=True) as f:
            ds = f["observables/stress_xy/value"]
            n1 = grown_past(ds, 0)
            n2 = grown_past(ds, n1)
            check(n2 > n1 > 0, "live recording not growing (%d -> %d)" % (n1, n2))
        c.ok("pause")
        st = c.ok("status")
        start = st["step"]
        c.ok("step", {"n": 1000, "wait": True}, timeout=30)
        r = c.ok("checkpoint", {"file": "mid.h5"})
        check(r["step"] == start + 1000, "checkpoint step %s" % r)
        c.ok("step", {"n": 1000, "wait": True}, timeout=30)
        end_a = c.ok("checkpoint", {"file": "end_a.h5"})
        stop = c.ok("record", {"action": "stop"})
        check(stop["samples"] >= 41 and stop["closed_cleanly"], "record stop: %s" % stop)
        c.ok("shutdown")
        a.wait(10)

    with h5py.File(os.path.join(d, "a.h5"), "r") as f:  # closed cleanly: a plain open works
        steps = f["observables/stress_xy/step"][()]
        # every 50 steps, plus the step the recording stopped at (HDF5_LAYOUT.md)
        check(np.all(np.diff(steps[:-1]) == 50) and 0 < steps[-1] - steps[-2] <= 50,
              "recorded steps not every 50 (then the stop step): %s" % steps[-4:])
        check(steps[-1] == end_a["step"], "last sample %d is not the stop step %d"
              % (steps[-1], end_a["step"]))
        check(f["provenance/parameter_log"].shape[0] >= 2, "stage change not logged")

    other = dict(tdharness.SMALL_SCENE)
    with tdharness.Server(scene=other, args=["--data-dir", d, "--paused"]) as b:
        c = b.client()
        sub = b.subscriber("event")
        tdharness.wait_subscribed(c, "event")
        r = c.ok("restore", {"file": "mid.h5"})
        # the event validates against protocol/schemas/streams/event.json (the harness checks)
        _, ev, _ = sub.recv_until(lambda t, h, f: h["type"] == "restored", timeout=10)
        check(ev["data"]["file"] == "mid.h5" and ev["step"] == r["step"], "restored event %s" % ev)
        check(r["step"] == start + 1000 and r["n_cells"] == 36, "restore: %s" % r)
        c.ok("step", {"n": 1000, "wait": True}, timeout=30)
        end_b = c.ok("checkpoint", {"file": "end_b.h5"})
        check(end_a["step"] == end_b["step"] and end_a["t1_count"] == end_b["t1_count"],
              "end states differ: %s vs %s" % (end_a, end_b))
        check(end_a["t1_count"] > 0, "no T1s")
        # hostile names, bad files: errors, and the server carries on
        for method, params, why in [
            ("checkpoint", {"file": "/tmp/evil.h5"}, "absolute"),
            ("checkpoint", {"file": "../evil.h5"}, "'..'"),
            ("record", {"action": "start", "file": "sub/../../evil.h5"}, "'..'"),
            ("restore", {"file": "../../etc/passwd"}, "'..'"),
            ("checkpoint", {"file": "end_b.h5"}, "exists"),
            ("restore", {"file": "a.h5"}, "recording, not a checkpoint"),
            ("restore", {"file": "nothere.h5"}, "no such file"),
        ]:
            e = c.error(method, params, code=-32602)
            check(why in e["message"], "%s %s: %s" % (method, params, e["message"]))
            check(d not in e["message"], "the reply leaks the server's path: %s" % e["message"])
        with open(os.path.join(d, "trunc.h5"), "wb") as f:
            f.write(open(os.path.join(d, "mid.h5"), "rb").read()[:3000])
        e = c.error("restore", {"file": "trunc.h5"}, code=-32602)
        check("truncated" in e["message"], e["message"])
        check(c.ok("status")["step"] == end_b["step"], "state changed by refused commands")
        check(not os.path.exists("/tmp/evil.h5"), "a hostile file was written")

    with h5py.File(os.path.join(d, "end_a.h5"), "r") as fa, h5py.File(os.path.join(d, "end_b.h5"), "r") as fb:
        sa, sb = fa["checkpoint/state"], fb["checkpoint/state"]
        for k in sa:
            check(sa[k][()].tobytes() == sb[k][()].tobytes(), "%s differs across processes" % k)
        for k in sa.attrs:
            check(np.array_equal(sa.attrs[k], sb.attrs[k]), "attribute %s differs" % k)
        print("A and B at step %d, T1s %d: %s" % (sa.attrs["step"], sa.attrs["t1_count"],
                                                  "identical" if h5check.failures == 0 else "DIFFERENT"))

finish()
