#!/usr/bin/env python3
"""The JSON samples of `tissued run` carry exact doubles: each equals, bit for
bit, the value the same run records in HDF5 (which stores binary float64)."""
import json
import os
import subprocess
import sys
import tempfile

import h5py

tissued = sys.argv[1]
scene = {"tissue": {"cells": 36, "prepare": {"time": 1.0, "relax_time": 0.5}},
         "dynamics": {"v": 0.3, "shear_rate": 0.01},
         "protocol": [{"for": {"steps": 2000}}], "observe": {"every": 50}}
with tempfile.TemporaryDirectory() as d:
    sp = os.path.join(d, "scene.json")
    with open(sp, "w") as f:
        json.dump(scene, f)
    out = subprocess.run([tissued, "run", sp, "--out", os.path.join(d, "r.h5"), "--quiet"],
                         check=True, capture_output=True, text=True).stdout
    samples = [json.loads(line) for line in out.splitlines()]
    pairs = {"sxy": "stress_xy", "sxx": "stress_xx", "syy": "stress_yy", "energy": "energy",
             "shape_index": "shape_index", "strain": "strain", "sxy_aw": "stress_xy_aw"}
    with h5py.File(os.path.join(d, "r.h5"), "r") as f:
        steps = list(f["observables/stress_xy/step"][:])
        bad = 0
        for key, name in pairs.items():
            vals = f["observables/%s/value" % name][:]
            for s in samples:
                k = steps.index(s["step"])
                if float(vals[k]) != s[key]:
                    bad += 1
                    if bad < 5:
                        print("step %d %s: JSON %r != HDF5 %r" % (s["step"], key, s[key],
                                                                 float(vals[k])))
    assert len(samples) == 41, len(samples)
    if bad:
        sys.exit("%d JSON values differ from the recorded doubles" % bad)
print("ok: %d samples x %d fields exact" % (len(samples), len(pairs)))

# The scene stored in the recording and in the checkpoint keeps every number exact: a 53-bit
# seed (as --print-seeds gives for an ensemble's replicas) and a dt that 15 digits cannot hold
# (cJSON's printer once stored 5103132997656650 and 0.01).
seed, dt = 5103132997656651, 0.1 * 0.1
with tempfile.TemporaryDirectory() as d:
    rec, ck = os.path.join(d, "s.h5"), os.path.join(d, "c.h5")
    subprocess.run([tissued, "run", "-", "--out", rec, "--checkpoint", ck, "--quiet",
                    "--set", "tissue.seed=%d" % seed, "--set", "dynamics.dt=%r" % dt],
                   input=json.dumps(dict(scene, protocol=[{"for": {"steps": 20}}])),
                   check=True, capture_output=True, text=True)
    with h5py.File(rec, "r") as f:
        sj = json.loads(f["provenance/scene_json"][()].decode())
        assert int(f["provenance"].attrs["seed"]) == seed, f["provenance"].attrs["seed"]
    assert sj["tissue"]["seed"] == seed and sj["dynamics"]["dt"] == dt, (sj["tissue"], sj["dynamics"])
    with h5py.File(ck, "r") as f:
        cj = json.loads(f["checkpoint/protocol/scene_json"][()].decode())
    assert cj["tissue"]["seed"] == seed and cj["dynamics"]["dt"] == dt, (cj["tissue"], cj["dynamics"])
print("ok: the stored scenes keep seed %d and dt %r" % (seed, dt))
