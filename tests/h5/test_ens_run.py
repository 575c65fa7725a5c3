"""`tissued run` of an ensemble with --out and checkpoints, end to end.

    test_ens_run.py TISSUED TEST_H5_ENS SOURCE_ROOT

Scene: 3 replicas, per-replica lines, a time-based stage that the checkpoint at step 1000
falls inside, snapshots.
A: 2000 steps straight on 1 thread, --out a.h5, final checkpoint.
A2: the same on 2 threads: identical lines.
B: 2 threads with periodic checkpoints every 1000 steps (ck_{step}.h5).
C: a new process on 1 thread: --restart ck_1000.h5 --out r.h5 runs the last 1000.
Checks: the lines of B and C from step 1000 on are A's, byte for byte; C's final checkpoint
holds A's final states (every array of every replica) bit for bit; a.h5's means and
standard errors are the ensemble lines' numbers, its per-replica columns the replica lines';
the Python client's Recording gives the same; a SWMR reader follows a live ensemble
recording; a checkpoint whose replica count is not its scene's is refused.
"""
import json
import os
import subprocess
import sys
import tempfile
import time

import h5py
import numpy as np

from h5check import check, finish

tissued, helper, root = (os.path.abspath(a) for a in sys.argv[1:4])
sys.path.insert(0, os.path.join(root, "clients", "python"))
from tissued_client.h5 import Recording  # noqa: E402

R = 3
QUANT = {"sxx": "stress_xx", "sxy": "stress_xy", "syy": "stress_yy", "sxx_aw": "stress_xx_aw",
         "sxy_aw": "stress_xy_aw", "syy_aw": "stress_yy_aw", "energy": "energy",
         "shape_index": "shape_index", "area_sum": "area_sum", "min_area": "min_area",
         "t1_count": "t1_count"}
scene = {
    "tissue": {"cells": 36, "seed": 7, "p0": 3.85, "prepare": {"time": 1.0, "relax_time": 0.2}},
    "dynamics": {"shear_rate": 0.05, "v": 1.0},
    "ensemble": {"replicas": R},
    "protocol": [{"for": {"time": 15.0}},
                 {"set": {"v": 1.2, "shear_rate": 0.1}, "for": {"strain": 0.5}}],
    "observe": {"every": 100, "snapshot_every": 500, "per_replica": True},
}


def run(args, cwd, ok=True):
    r = subprocess.run([tissued, "run", "--quiet"] + args, cwd=cwd, capture_output=True,
                       text=True, timeout=120)
    if ok:
        check(r.returncode == 0, "tissued run %s: exit %d: %s" % (args, r.returncode, r.stderr))
    return r


def lines_from(text, step):
    return [l for l in text.splitlines() if json.loads(l)["step"] >= step]


def states(path):
    with h5py.File(path, "r") as f:
        c = f["checkpoint"]
        return [{k: c["replicas/%d/%s" % (r, k)][()].tobytes() for k in c["replicas/%d" % r]}
                for r in range(int(c.attrs["replicas"]))]


with tempfile.TemporaryDirectory() as tmp:
    dirs = {k: os.path.join(tmp, k) for k in ("a", "a2", "b", "c")}
    for k, d in dirs.items():
        os.mkdir(d)
        with open(os.path.join(d, "s.json"), "w") as f:
            json.dump(dict(scene, checkpoint={"file": "ck_{step}.h5", "every": 1000})
                      if k == "b" else scene, f)
    a = run(["s.json", "--threads", "1", "--out", "a.h5", "--checkpoint", "final.h5"],
            dirs["a"]).stdout
    a2 = run(["s.json", "--threads", "2"], dirs["a2"]).stdout
    b = run(["s.json", "--threads", "2"], dirs["b"]).stdout
    os.link(os.path.join(dirs["b"], "ck_1000.h5"), os.path.join(dirs["c"], "ck_1000.h5"))
    c = run(["--restart", "ck_1000.h5", "--threads", "1", "--out", "r.h5", "--checkpoint",
             "final.h5"], dirs["c"]).stdout

    rows = [json.loads(l) for l in a.splitlines()]
    ens_rows = [r for r in rows if "replica" not in r]
    check(ens_rows[-1]["step"] == 2000 and ens_rows[-1]["replicas"] == R,
          "the protocol should end at step 2000: %s" % ens_rows[-1])
    check(ens_rows[-1]["t1_count"] > 0, "no T1s: the restart would not cross topology changes")
    check(a == a2, "T = 2 lines differ from T = 1's")
    check(a == b, "periodic checkpoints changed the run")
    check(lines_from(c, 1000) == lines_from(a, 1000) and len(lines_from(c, 1000)) > R + 1,
          "the restarted run's lines differ from the straight run's from step 1000")
    sa, sc_ = states(os.path.join(dirs["a"], "final.h5")), states(os.path.join(dirs["c"], "final.h5"))
    check(len(sa) == R and sa == sc_, "final states after the restart differ from the straight run's")

    # the recording holds what the lines say
    with h5py.File(os.path.join(dirs["a"], "a.h5"), "r") as f:
        check(int(f["provenance"].attrs["replicas"]) == R, "replicas attribute")
        seeds = [json.loads(l)["seed"] for l in
                 run(["s.json", "--print-seeds"], dirs["a"]).stdout.splitlines()]
        check([int(s) for s in f["provenance/replica_seeds"][()]] == seeds,
              "replica_seeds are not --print-seeds'")
        steps = list(f["observables/stress_xy/step"][()])
        check(steps == [r["step"] for r in ens_rows], "sample steps differ from the lines'")
        for key, name in QUANT.items():
            g = f["observables/" + name]
            check(list(g["value"][()]) == [r[key] for r in ens_rows], "%s: means differ" % key)
            check(list(g["se"][()]) == [r[key + "_se"] for r in ens_rows], "%s: se differ" % key)
            for rep in range(R):
                mine = [x[key] for x in rows if x.get("replica") == rep]
                check(list(g["replicas"][:, rep]) == mine, "%s: replica %d differs" % (key, rep))
        check(f["replicas/2/particles/vertices/position/value"].shape[0] == 5,
              "frames at 0, 500, 1000, 1500, 2000")
    with Recording(os.path.join(dirs["c"], "r.h5")) as rec:
        obs = rec.observables()
        tail = [r for r in ens_rows if r["step"] >= 1000]
        check(list(obs["step"]) == [r["step"] for r in tail], "restart recording's steps")
        check(list(obs["sxy_se"]) == [r["sxy_se"] for r in tail], "reader: sxy_se")
        check(rec.replicas == R and rec.frames(1) == 3, "restart recording frames")
        run_ = rec.run()  # what plot_runs draws: the means with their error band
        check(np.array_equal(run_.series["sxy_se"], obs["sxy_se"]), "Recording.run() lacks sxy_se")

    # a SWMR reader follows a live ensemble recording (bounded polling, not sleeps as waits)
    live = dict(scene, protocol=[{"for": {"steps": 10 ** 7}}], observe={"every": 10})
    with open(os.path.join(dirs["a"], "live.json"), "w") as f:
        json.dump(live, f)
    p = subprocess.Popen([tissued, "run", "--quiet", "live.json", "--threads", "1", "--out",
                          "live.h5"], cwd=dirs["a"], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE)
    try:
        path = os.path.join(dirs["a"], "live.h5")
        deadline = time.time() + 60
        while not os.path.exists(path) and time.time() < deadline and p.poll() is None:
            time.sleep(0.02)
        seen = []
        with h5py.File(path, "r", libver="latest", swmr=True) as f:
            g = f["observables/stress_xy"]
            while time.time() < deadline and len(seen) < 3:
                for k in ("step", "value", "se", "replicas"):
                    g[k].refresh()
                n = min(g[k].shape[0] for k in ("step", "value", "se", "replicas"))
                if not seen or n > seen[-1]:
                    seen.append(n)
                time.sleep(0.02)
            n = seen[-1] if seen else 0
            x = g["replicas"][:n]
            check(len(seen) >= 3 and seen[-1] > seen[0], "the live recording did not grow: %s" % seen)
            check(x.shape == (n, R) and np.allclose(g["value"][:n], x.mean(axis=1), rtol=1e-14,
                                                    atol=0), "live rows are not consistent")
    finally:
        p.terminate()
        p.wait(30)
    check(p.returncode in (0, 130, 143, -15), "the live run ended with %s: %s"
          % (p.returncode, p.stderr.read()))

    # refusals: replicas against the stored scene, the single-tissue reader
    d = dirs["c"]
    subprocess.run([helper, "ckpt", "2", "10", "1", os.path.join(d, "noscene.h5")], check=True,
                   timeout=60)
    r = run(["--restart", "noscene.h5"], d, ok=False)
    check(r.returncode != 0 and "holds 2 replicas but its scene's ensemble.replicas is 1"
          in r.stderr, "replica count vs scene: %d %s" % (r.returncode, r.stderr))
finish()
