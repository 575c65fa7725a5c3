"""The server's record / checkpoint / restore with an ensemble, across processes.

    test_server_ens.py   (TISSUED=path/to/tissued in the environment)

Server A (3 replicas, 2 threads): record to a.h5, 1000 steps, checkpoint mid.h5, 1000 more,
checkpoint end_a.h5, stop the recording. Server B, a new process from a one-tissue scene on
1 thread: restore mid.h5 (it becomes the 3-replica ensemble), 1000 steps, checkpoint
end_b.h5. end_a and end_b hold every replica's state bit for bit. a.h5 holds every replica
(means, standard errors, per-replica series and frames), and nothing overwrites it while it
is being recorded.
"""
import os
import sys
import tempfile

import h5py
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "server"))
import tdharness  # noqa: E402
from h5check import check, finish  # noqa: E402

R = 3
SCENE = {
    "tissue": {"cells": 36, "seed": 4, "p0": 3.85, "prepare": {"time": 1.0, "relax_time": 0.2}},
    "dynamics": {"shear_rate": 0.05, "v": 1.0},
    "ensemble": {"replicas": R},
    "protocol": [{"for": {"steps": 1500}}, {"set": {"v": 1.3}, "for": {"time": 1e9}}],
    "observe": {"every": 100},
}

with tempfile.TemporaryDirectory() as d:
    with tdharness.Server(scene=SCENE, args=["--data-dir", d, "--paused", "--threads", "2"]) as a:
        c = a.client()
        r = c.ok("record", {"action": "start", "file": "a.h5", "every": 50, "snapshot_every": 500})
        check(r["recording"] and r["file"] == "a.h5", "record start: %s" % r)
        start = c.ok("status")["step"]
        c.ok("step", {"n": 1000, "wait": True}, timeout=60)
        e = c.error("checkpoint", {"file": "a.h5", "overwrite": True})
        check("being recorded" in e["message"], "checkpoint over the open recording: %s" % e)
        r = c.ok("checkpoint", {"file": "mid.h5"})
        check(r["step"] == start + 1000, "checkpoint step %s" % r)
        c.ok("step", {"n": 1000, "wait": True}, timeout=60)
        end_a = c.ok("checkpoint", {"file": "end_a.h5"})
        stop = c.ok("record", {"action": "stop"})
        check(stop["samples"] >= 41 and stop["snapshots"] >= 5 and stop["closed_cleanly"],
              "record stop: %s" % stop)
        c.ok("shutdown")
        a.wait(10)

    with h5py.File(os.path.join(d, "a.h5"), "r") as f:
        check(int(f["provenance"].attrs["replicas"]) == R, "a.h5 replicas")
        g = f["observables/stress_xy"]
        x = g["replicas"][()]
        check(x.shape[1] == R and x.shape[0] == g["step"].shape[0] >= 41, "per-replica shape %s"
              % (x.shape,))
        check(np.allclose(g["value"][()], x.mean(axis=1), rtol=1e-14, atol=0), "means")
        check(np.allclose(g["se"][()], x.std(axis=1, ddof=1) / np.sqrt(R), rtol=1e-12, atol=0),
              "standard errors")
        check(len(set(x[-1])) == R, "the replicas are not different tissues: %s" % x[-1])
        frames = [f["replicas/%d/particles/vertices/position/value" % k].shape[0] for k in range(R)]
        check(frames == [stop["snapshots"]] * R, "frames per replica %s" % frames)
        check(f["provenance/parameter_log"].shape[0] >= 2, "stage change not logged")

    with tdharness.Server(scene=tdharness.SMALL_SCENE,
                          args=["--data-dir", d, "--paused", "--threads", "1"]) as b:
        c = b.client()
        r = c.ok("restore", {"file": "mid.h5"})
        check(r["step"] == start + 1000 and r["n_cells"] == 36, "restore: %s" % r)
        st = c.ok("status")
        check(st["replicas"] == R, "after restore the server holds %s replicas" % st.get("replicas"))
        c.ok("step", {"n": 1000, "wait": True}, timeout=60)
        end_b = c.ok("checkpoint", {"file": "end_b.h5"})
        check(end_a["step"] == end_b["step"], "end steps %s vs %s" % (end_a, end_b))
        c.ok("shutdown")
        b.wait(10)

    with h5py.File(os.path.join(d, "end_a.h5"), "r") as fa, \
            h5py.File(os.path.join(d, "end_b.h5"), "r") as fb:
        ca, cb = fa["checkpoint"], fb["checkpoint"]
        check(int(ca.attrs["replicas"]) == R == int(cb.attrs["replicas"]), "checkpoint replicas")
        t1 = 0
        for k in range(R):
            sa, sb = ca["replicas/%d" % k], cb["replicas/%d" % k]
            for name in sa:
                check(sa[name][()].tobytes() == sb[name][()].tobytes(),
                      "replica %d %s differs across processes" % (k, name))
            for name in sa.attrs:
                check(np.array_equal(sa.attrs[name], sb.attrs[name]),
                      "replica %d attribute %s differs" % (k, name))
            t1 += int(sa.attrs["t1_count"])
        check(t1 > 0, "no T1s")
        print("A and B at step %d, T1s %d over %d replicas" % (end_a["step"], t1, R))
finish()
