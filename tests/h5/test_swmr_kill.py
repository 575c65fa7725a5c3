"""A recording is readable while it is written (SWMR) and after the writer is killed.

    test_swmr_kill.py TISSUED SOURCE_ROOT

Starts `tissued run --out` on a long protocol, follows the file with an h5py
SWMR reader, then kills the writer with SIGKILL and checks: a plain open fails
("already open for write", so h5clear -s is needed), a SWMR open works,
tools/td_h5open.py repairs it (h5clear -s) and then a plain open works, and
every sample the reader saw before the kill is still there.
"""
import json
import os
import signal
import subprocess
import sys
import tempfile
import time

import h5py
import numpy as np

tissued, root = sys.argv[1], sys.argv[2]
sys.path.insert(0, os.path.join(root, "tools"))
import td_h5open  # noqa: E402
from h5check import check, finish  # noqa: E402


scene = {
    "tissue": {"cells": 36, "seed": 5, "prepare": {"time": 0.5, "relax_time": 0.1}},
    "dynamics": {"shear_rate": 0.02, "v": 0.8},
    "protocol": [{"for": {"steps": 50000000}}],
    "observe": {"every": 100, "snapshot_every": 1000},
}

with tempfile.TemporaryDirectory() as tmp:
    sp = os.path.join(tmp, "long.json")
    out = os.path.join(tmp, "run.h5")
    with open(sp, "w") as f:
        json.dump(scene, f)
    proc = subprocess.Popen([tissued, "run", "--quiet", sp, "--out", out],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        # wait for the file and a few flushed samples
        deadline = time.time() + 20
        f = None
        while time.time() < deadline:
            if os.path.exists(out):
                try:
                    f = h5py.File(out, "r", libver="latest", swmr=True)
                    if f["observables/stress_xy/value"].shape[0] >= 20:
                        break
                    f.close()
                    f = None
                except (OSError, KeyError):
                    f = None
            time.sleep(0.1)
        check(f is not None, "the recording never became readable in SWMR mode")
        seen_step = -1
        if f is not None:
            d = f["observables/stress_xy/value"]
            s = f["observables/stress_xy/step"]
            n1 = d.shape[0]
            deadline = time.time() + 60  # the writer flushes at least once a second
            while True:  # until the reader sees samples the writer appended since
                for x in (d, s, f["particles/vertices/position/value"], f["tissue/cells/offsets"],
                          f["tissue/cells/indices"], f["tissue/cells/start"]):
                    x.refresh()
                n2 = min(d.shape[0], s.shape[0])
                if n2 > n1 or time.time() > deadline or proc.poll() is not None:
                    break
                time.sleep(0.05)
            check(n2 > n1, "no new samples seen by the reader (%d -> %d)" % (n1, n2))
            steps = s[:n2]
            check(np.all(np.diff(steps) == 100), "sample steps not every 100")
            check(np.all(np.isfinite(d[:n2])), "non-finite stress")
            # a snapshot frame rebuilt from the CSR arrays while the file grows
            nf = min(f["tissue/cells/offsets"].shape[0], f["tissue/cells/start"].shape[0])
            check(nf >= 1, "no snapshot frame yet")
            if nf >= 1:
                off = f["tissue/cells/offsets"][nf - 1]
                start = int(f["tissue/cells/start"][nf - 1])
                idx = f["tissue/cells/indices"][start:start + int(off[-1])]
                check(len(idx) == off[-1] == 6 * 36, "frame polygons incomplete")
                check(idx.min() >= 0 and idx.max() < 72, "vertex index out of range")
            seen_step = int(steps[-1])
            f.close()
        check(proc.poll() is None, "the writer stopped by itself")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    check(proc.returncode == -signal.SIGKILL, "writer exit %s" % proc.returncode)

    # after kill -9: plain open refused, SWMR open fine
    try:
        h5py.File(out, "r").close()
        check(False, "a plain open of a killed SWMR file worked: docs say h5clear -s is needed")
    except OSError as e:
        check("already open for write" in str(e), "unexpected error: %s" % e)
    with h5py.File(out, "r", libver="latest", swmr=True) as g:
        n_swmr = g["observables/stress_xy/value"].shape[0]
    # the tool repairs it in place and opens it plainly
    r = subprocess.run(["/usr/bin/python3", os.path.join(root, "tools", "td_h5open.py"), out],
                       capture_output=True, text=True)
    check(r.returncode == 0 and "repaired" in r.stdout, "tool: %s %s" % (r.stdout, r.stderr))
    with h5py.File(out, "r") as g:
        step, t, sxy = td_h5open.series(g, "stress_xy")
        check(len(step) >= 1 and int(step[-1]) >= seen_step,
              "samples lost: last step %s < %d seen before the kill" %
              (step[-1] if len(step) else None, seen_step))
        check(g["observables/stress_xy/value"].shape[0] == n_swmr, "sample count changed")
        check(np.all(np.diff(step) == 100), "steps not contiguous after the crash")
        check(np.all(np.isfinite(sxy)), "non-finite stress after the crash")
        check(g["particles/vertices/position/value"].shape[0] >= 1, "no snapshot survived")
        check(g["provenance"].attrs["format"] == b"tissued-recording", "format tag")
        print("after kill -9: %d samples (reader saw up to step %d), %d snapshots" %
              (len(step), seen_step, g["particles/vertices/position/value"].shape[0]))
    # a second run of the tool: nothing to repair
    r = subprocess.run(["/usr/bin/python3", os.path.join(root, "tools", "td_h5open.py"), out],
                       capture_output=True, text=True)
    check(r.returncode == 0 and "(plain)" in r.stdout, "second open: %s" % r.stdout)

finish()
