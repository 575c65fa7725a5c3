"""Periodic checkpoints by wall time, and the checkpoint written on an interrupt.

    test_periodic.py TISSUED

1. --checkpoint 'p_{step}.h5' --checkpoint-minutes 0.002 (0.12 s) on an endless run,
   stopped once three files exist: checkpoints at different steps, each a valid one, the
   last at the step the interrupt stopped it.
2. A scene's "checkpoint" section with "every": steps at multiples only.
3. SIGTERM mid-run: exit 130 and a final checkpoint at the step where it stopped,
   from which --restart continues.
"""
import glob
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time

import h5py
from h5check import check, finish

tissued = os.path.abspath(sys.argv[1])


def interrupted(args, cwd, lines):
    """Run `tissued run ARGS`, send it SIGTERM once it has printed `lines` sample lines (so it
    is stepping, its handlers installed, however slow the machine); (rc, stdout, stderr)."""
    p = subprocess.Popen([tissued, "run"] + args, cwd=cwd, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    head = "".join(p.stdout.readline() for _ in range(lines))
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=30)
    return p.returncode, head + out, err


def ckpt_step(path):
    with h5py.File(path, "r") as f:
        check(f["checkpoint"].attrs["format"] == b"tissued-checkpoint", "%s: format" % path)
        return int(f["checkpoint/state"].attrs["step"])


def scene(steps, **extra):
    s = {"tissue": {"cells": 36, "seed": 2, "prepare": {"time": 0.2, "relax_time": 0.0}},
         "dynamics": {"v": 0.5, "shear_rate": 0.01},
         "protocol": [{"for": {"steps": steps}}], "observe": {"every": 1000}}
    s.update(extra)
    return s


with tempfile.TemporaryDirectory() as d:
    # an endless run with a checkpoint every 0.12 s of wall time, stopped once three are there
    # (a wait on the files, not on the clock: a loaded machine only makes it take longer)
    with open(os.path.join(d, "wall.json"), "w") as f:
        json.dump(scene(100000000), f)
    p = subprocess.Popen([tissued, "run", "-q", "wall.json", "--checkpoint", "p_{step}.h5",
                          "--checkpoint-minutes", "0.002"], cwd=d, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while len(glob.glob(os.path.join(d, "p_*.h5"))) < 3 and p.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=30)
    check(p.returncode == 130, "wall-clock run exit %s: %s" % (p.returncode, err))
    files = sorted(glob.glob(os.path.join(d, "p_*.h5")))
    got = sorted(ckpt_step(p) for p in files)
    print("time-based checkpoints at steps", got)
    check(len(got) >= 3, "expected several time-based checkpoints, got %s" % got)
    m = re.search(r"interrupted at step (\d+)", err)
    check(m is not None and got and got[-1] == int(m.group(1)),
          "the last checkpoint (%s) is not at the interrupt (%s)" % (got[-1:], err))
    check(len(set(got)) == len(got), "duplicate steps")

    with open(os.path.join(d, "every.json"), "w") as f:
        json.dump(scene(5000, checkpoint={"file": "e_{step}.h5", "every": 2000}), f)
    r = subprocess.run([tissued, "run", "-q", "every.json"], cwd=d, capture_output=True, text=True)
    check(r.returncode == 0, "every run: %s" % r.stderr)
    got = sorted(ckpt_step(p) for p in glob.glob(os.path.join(d, "e_*.h5")))
    check(got == [2000, 4000, 5000], "step-based checkpoints at %s, want [2000, 4000, 5000]" % got)

    # an interrupt writes a final checkpoint
    with open(os.path.join(d, "long.json"), "w") as f:
        json.dump(scene(100000000), f)
    rc, out, err = interrupted(["long.json", "--checkpoint", "int.h5"], d, 2)  # steps 0, 1000
    check(rc == 130, "interrupted run exit %s: %s" % (rc, err))
    m = re.search(r"interrupted at step (\d+)", err)
    check(m is not None, "no 'interrupted at step' in %r" % err)
    if m and os.path.exists(os.path.join(d, "int.h5")):
        s = ckpt_step(os.path.join(d, "int.h5"))
        check(s == int(m.group(1)) and s > 0, "interrupt checkpoint at %d, stopped at %s" % (s, m.group(1)))
        # the protocol is endless: run the restart a moment, interrupt it, and check it
        # started where the checkpoint was
        qrc, qout, qerr = interrupted(["-q", "--restart", "int.h5"], d, 1)
        check(qrc == 130, "restart exit %s: %s" % (qrc, qerr))
        first = json.loads(qout.splitlines()[0]) if qout.strip() else {}
        check(first.get("step") == s, "restart began at %s, checkpoint at %d" % (first.get("step"), s))
    else:
        check(False, "no checkpoint after the interrupt")

finish()
