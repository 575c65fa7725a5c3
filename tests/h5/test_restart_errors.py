"""`tissued run --restart` refuses bad files with a clear message, never a crash.

    test_restart_errors.py TISSUED

Each kind: missing, empty, text, truncated, flipped data byte, foreign HDF5
(a recording; an unrelated h5py file), a directory, a scene given with --restart.
Exit status must be 1 or 2 (never a signal), stderr must say why.
"""
import json
import os
import subprocess
import sys
import tempfile

import h5py
import numpy as np
from h5check import check, finish

tissued = os.path.abspath(sys.argv[1])


def run(args, cwd):
    return subprocess.run([tissued, "run", "--quiet"] + args, cwd=cwd, capture_output=True,
                          text=True, timeout=60)


scene = {"tissue": {"cells": 16, "seed": 1, "prepare": {"time": 0.2, "relax_time": 0.1}},
         "dynamics": {"v": 0.5, "shear_rate": 0.01},
         "protocol": [{"for": {"steps": 200}}], "observe": {"every": 100}}

with tempfile.TemporaryDirectory() as d:
    with open(os.path.join(d, "s.json"), "w") as f:
        json.dump(scene, f)
    r = run(["s.json", "--checkpoint", "good.h5", "--out", "rec.h5"], d)
    check(r.returncode == 0, "making a good checkpoint: %s" % r.stderr)
    good = open(os.path.join(d, "good.h5"), "rb").read()
    # the good one restarts (protocol already finished: 0 steps, exit 0)
    r = run(["--restart", "good.h5"], d)
    check(r.returncode == 0, "good checkpoint refused: %s" % r.stderr)

    def write(name, data):
        with open(os.path.join(d, name), "wb") as f:
            f.write(data)

    write("empty.h5", b"")
    write("text.h5", b'{"tissue": {}}\n')
    write("trunc.h5", good[: len(good) // 2])
    with h5py.File(os.path.join(d, "good.h5"), "r") as g:
        x = g["checkpoint/state/x"][()]
    flipped = bytearray(good)
    at = bytes(good).find(x[:4].tobytes())
    check(at > 0, "positions not found in the file")
    flipped[at + 2] ^= 0x01
    write("flip.h5", bytes(flipped))
    with h5py.File(os.path.join(d, "other.h5"), "w") as g:
        g["data"] = np.arange(10)
    os.mkdir(os.path.join(d, "adir.h5"))

    # well-formed HDF5 with our tag but doctored content (h5py edits copies of the good one)
    def doctored(name, edit):
        with open(os.path.join(d, name), "wb") as f:
            f.write(good)
        with h5py.File(os.path.join(d, name), "r+") as g:
            edit(g["checkpoint/state"])

    def short_x(s):
        x = s["x"][()]
        del s["x"]
        s["x"] = x[:-1]

    def int_x(s):
        x = s["x"][()]
        del s["x"]
        s["x"] = x.astype(np.int64)

    def huge(s):
        s.attrs["n_cells"] = np.int64(10**12)

    def no_theta(s):
        del s["theta"]

    def moved(s):
        x = s["x"][()]
        x[0] += 1e-9
        s["x"][...] = x

    doctored("short.h5", short_x)
    doctored("inttype.h5", int_x)
    doctored("huge.h5", huge)
    doctored("notheta.h5", no_theta)
    doctored("moved.h5", moved)

    cases = [
        (["--restart", "missing.h5"], "No such file"),
        (["--restart", "empty.h5"], "empty file"),
        (["--restart", "text.h5"], "not an HDF5 file"),
        (["--restart", "trunc.h5"], "truncated"),
        (["--restart", "flip.h5"], "checksum mismatch"),
        (["--restart", "rec.h5"], "recording, not a checkpoint"),
        (["--restart", "other.h5"], "not a tissued checkpoint"),
        (["--restart", "adir.h5"], "not a regular file"),
        (["--restart", "short.h5"], "does not have the size its counts say"),
        (["--restart", "inttype.h5"], "wrong element type"),
        (["--restart", "huge.h5"], "out of range"),
        (["--restart", "notheta.h5"], "missing dataset 'theta'"),
        (["--restart", "moved.h5"], "checksum mismatch"),
        (["--restart", "good.h5", "s.json"], "do not also give a scene"),
        (["--restart"], "needs a value"),
    ]
    for args, why in cases:
        r = run(args, d)
        print("%-32s exit %d: %s" % (" ".join(args), r.returncode, r.stderr.strip()))
        check(r.returncode in (1, 2), "%s: exit %d (want 1 or 2)" % (args, r.returncode))
        check(why in r.stderr, "%s: stderr lacks %r: %s" % (args, why, r.stderr))
        check(r.stdout == "", "%s: printed samples" % args)
    # --out refuses to overwrite an existing file unless asked
    r = run(["s.json", "--out", "rec.h5"], d)
    check(r.returncode != 0 and "refusing to overwrite" in r.stderr, "overwrite: %s" % r.stderr)
    r = run(["s.json", "--out", "rec.h5", "--overwrite"], d)
    check(r.returncode == 0, "--overwrite: %s" % r.stderr)

finish()
