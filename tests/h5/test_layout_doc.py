"""The h5py read example in docs/HDF5_LAYOUT.md works on a real recording.

    test_layout_doc.py TISSUED SOURCE_ROOT

Makes a recording with T1s and snapshots, extracts the python block after the
"example: read" marker from the doc, runs it on the file and checks what it
prints (areas rebuilt from the stored polygons match the stored areas and sum
to Lx*Ly).
"""
import json
import os
import re
import subprocess
import sys
import tempfile

tissued, root = os.path.abspath(sys.argv[1]), sys.argv[2]
doc = open(os.path.join(root, "docs", "HDF5_LAYOUT.md")).read()
m = re.search(r"<!-- example: read.*?-->\s*```python\n(.*?)```", doc, re.S)
if not m:
    print("FAIL: no read example in docs/HDF5_LAYOUT.md", file=sys.stderr)
    sys.exit(1)
code = m.group(1)

scene = {"tissue": {"cells": 36, "seed": 2, "p0": 3.85, "prepare": {"time": 1.0, "relax_time": 0.2}},
         "dynamics": {"shear_rate": 0.05, "v": 1.0},
         "protocol": [{"for": {"steps": 600}}, {"set": {"v": 0.3}, "for": {"steps": 400}}],
         "observe": {"every": 50, "snapshot_every": 250}}
failures = 0
with tempfile.TemporaryDirectory() as d:
    with open(os.path.join(d, "s.json"), "w") as f:
        json.dump(scene, f)
    r = subprocess.run([tissued, "run", "--quiet", "s.json", "--out", "run.h5"], cwd=d,
                       capture_output=True, text=True, timeout=60)
    if r.returncode != 0:
        print("FAIL: tissued run:", r.stderr, file=sys.stderr)
        sys.exit(1)
    ex = os.path.join(d, "example.py")
    with open(ex, "w") as f:
        f.write(code)
    r = subprocess.run(["/usr/bin/python3", ex, os.path.join(d, "run.h5")], capture_output=True,
                       text=True, timeout=60)
    print(r.stdout)
    if r.returncode != 0:
        print("FAIL: the example failed:\n", r.stderr, file=sys.stderr)
        failures += 1
    for want in ["areas match the stored ones: True", "samples: 21 last step 1000",
                 "step 600 (stage 1): v = 0.3", "cells 36 edges 108", "at step 1000"]:
        if want not in r.stdout:
            print("FAIL: output lacks %r" % want, file=sys.stderr)
            failures += 1
    m2 = re.search(r"sum ([0-9.e+-]+) = Lx\*Ly ([0-9.e+-]+)", r.stdout)
    if not m2 or abs(float(m2.group(1)) - float(m2.group(2))) > 1e-8:
        print("FAIL: areas do not tile the box", file=sys.stderr)
        failures += 1
print("failures:", failures)
sys.exit(1 if failures else 0)
