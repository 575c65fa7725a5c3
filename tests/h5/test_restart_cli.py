"""Exact restart across processes with `tissued run`.

    test_restart_cli.py TISSUED

A: 2000 steps straight, no checkpoints.
B: the same scene with periodic checkpoints every 1000 steps (ck_{step}.h5).
C: a new process: `tissued run --restart ck_1000.h5 --out r.h5` runs the last 1000.
The final sample (positions via the final checkpoint, stress, T1 count) of A, B
and C are bitwise identical; the protocol cursor survives a checkpoint taken in
the middle of a time-based stage.
"""
import json
import os
import subprocess
import sys
import tempfile

import h5py
from h5check import check, finish

tissued = os.path.abspath(sys.argv[1])


def run(args, cwd):
    r = subprocess.run([tissued, "run", "--quiet"] + args, cwd=cwd, capture_output=True,
                       text=True, timeout=120)
    check(r.returncode == 0, "tissued run %s: exit %d: %s" % (args, r.returncode, r.stderr))
    return [json.loads(l) for l in r.stdout.splitlines() if l.strip()], r.stdout.splitlines()


# stage 0 is time based and ends at step 1500, after the checkpoint at 1000: the
# restarted run must know how far into it it is; stage 1 is strain based.
scene = {
    "tissue": {"cells": 64, "seed": 7, "p0": 3.85, "prepare": {"time": 2.0, "relax_time": 0.5}},
    "dynamics": {"shear_rate": 0.05, "v": 1.0},
    "protocol": [{"for": {"time": 15.0}},
                 {"set": {"v": 1.2, "shear_rate": 0.1}, "for": {"strain": 0.5}}],
    "observe": {"every": 100},
}

with tempfile.TemporaryDirectory() as tmp:
    da, db, dc = (os.path.join(tmp, d) for d in "abc")
    for d in (da, db, dc):
        os.mkdir(d)
    with open(os.path.join(da, "s.json"), "w") as f:
        json.dump(scene, f)
    a, a_lines = run(["s.json", "--checkpoint", "final.h5"], da)
    scene_ck = dict(scene, checkpoint={"file": "ck_{step}.h5", "every": 1000})
    with open(os.path.join(db, "s.json"), "w") as f:
        json.dump(scene_ck, f)
    b, b_lines = run(["s.json"], db)
    check(os.path.exists(os.path.join(db, "ck_1000.h5")), "no checkpoint at step 1000")
    check(not os.path.exists(os.path.join(db, "ck_1000.h5.tmp")), "temporary file left")
    os.link(os.path.join(db, "ck_1000.h5"), os.path.join(dc, "ck_1000.h5"))
    c, c_lines = run(["--restart", "ck_1000.h5", "--out", "r.h5"], dc)

    final_step = a[-1]["step"]
    check(final_step == 2000, "the protocol should end at step 2000 (got %s)" % final_step)
    check(a[-1]["t1_count"] > 0, "no T1s: the test would not exercise topology changes")
    # the JSON numbers print with 17 significant digits: equal text = equal bits
    check(a_lines[-1] == b_lines[-1], "checkpointing changed the run:\n%s\n%s" %
          (a_lines[-1], b_lines[-1]))
    check(a_lines[-1] == c_lines[-1], "restarted run differs:\n%s\n%s" % (a_lines[-1], c_lines[-1]))
    # every sample after the restart point is the same
    tail_a = [l for l, o in zip(a_lines, a) if o["step"] >= 1000]
    check(tail_a == c_lines, "samples after the restart differ (%d vs %d lines)" %
          (len(tail_a), len(c_lines)))
    # positions and every other state array, bit for bit (final checkpoints of A, B, C)
    fa, fb, fc = (os.path.join(da, "final.h5"), os.path.join(db, "ck_2000.h5"),
                  os.path.join(dc, "ck_{step}.h5".replace("{step}", "2000")))
    for p in (fa, fb, fc):
        check(os.path.exists(p), "missing final checkpoint %s" % p)
    if all(os.path.exists(p) for p in (fa, fb, fc)):
        with h5py.File(fa, "r") as A, h5py.File(fb, "r") as B, h5py.File(fc, "r") as C:
            sa, sb, sc = (X["checkpoint/state"] for X in (A, B, C))
            for k in sa:
                va = sa[k][()]
                for other, name in ((sb, "B"), (sc, "C")):
                    vo = other[k][()]
                    check(va.tobytes() == vo.tobytes(), "%s differs in %s" % (k, name))
            for k in ("step", "t1_count", "gamma", "time"):
                check(sa.attrs[k] == sc.attrs[k], "attr %s differs" % k)
            ca, cc = A["checkpoint/protocol"], C["checkpoint/protocol"]
            for k in ca.attrs:
                check(ca.attrs[k] == cc.attrs[k], "cursor %s differs" % k)
            check(int(ca.attrs["stage"]) == 2, "the protocol should be finished")
            print("final: step %d, T1s %d, sxy %r, x[0] %r" %
                  (sa.attrs["step"], sa.attrs["t1_count"], a[-1]["sxy"], sa["x"][0]))
    # the restarted run's recording starts at the checkpoint and logs the stage change
    with h5py.File(os.path.join(dc, "r.h5"), "r") as r:
        steps = r["observables/stress_xy/step"][()]
        check(steps[0] == 1000 and steps[-1] == 2000, "recorded steps %s..%s" % (steps[0], steps[-1]))
        sxy = r["observables/stress_xy/value"][()]
        check(sxy[-1] == c[-1]["sxy"], "recorded stress differs from the printed one")
        log = r["provenance/parameter_log"][()]
        check(log[0]["step"] == 1000 and log[1]["step"] == 1500 and abs(log[1]["v"] - 1.2) < 1e-15,
              "parameter log %s" % log)
        sj = json.loads(r["provenance/scene_json"][()].decode())
        check(sj["checkpoint"]["every"] == 1000, "scene in the recording lacks its checkpoint section")

finish()
