"""Shared helpers of the sweep tests: the CLI, tiny specs, result comparison."""
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
SWEEP = os.path.join(REPO, "clients", "sweep")
TISSUED = os.environ.get("TISSUED") or os.path.join(REPO, "build", "src", "cli", "tissued")
sys.path.insert(0, os.path.join(REPO, "clients", "python"))

# 16 cells, a short preparation: every point takes a fraction of a second
TINY_BASE = {"tissue": {"cells": 16, "p0": 3.9, "prepare": {"time": 1.0, "relax_time": 0.0}},
             "dynamics": {"v": 0.1}}


def tiny_spec(path, rates=(1e-2, 3e-2, 1e-1), seeds=(1, 2), measure=0.2, **extra):
    spec = {"name": "tiny", "base": TINY_BASE,
            "axes": {"dynamics.shear_rate": list(rates), "tissue.seed": list(seeds)},
            "run": {"transient_strain": 0.05, "measure_strain": measure, "sample_strain": 0.005}}
    spec.update(extra)
    with open(path, "w") as f:
        json.dump(spec, f)
    return path


def sweep(*args, check=False, **kw):
    p = subprocess.run([sys.executable, SWEEP] + [str(a) for a in args] + ["--tissued", TISSUED],
                       capture_output=True, text=True, **kw)
    if check and p.returncode != 0:
        raise AssertionError("sweep %s: exit %d\n%s\n%s" % (args, p.returncode, p.stdout, p.stderr))
    return p


def results(root):
    """{point key: {dataset path: numpy array}} of every run.h5 under root/points."""
    import h5py
    out = {}
    pdir = os.path.join(root, "points")
    for key in sorted(os.listdir(pdir)):
        path = os.path.join(pdir, key, "run.h5")
        if not os.path.exists(path):
            continue
        data = {}
        with h5py.File(path, "r") as f:
            def visit(name, obj):
                if isinstance(obj, h5py.Dataset) and name.startswith(("observables", "particles", "tissue")):
                    data[name] = obj[()]
            f.visititems(visit)
        out[key] = data
    return out


def identical(a, b):
    """The keys and every dataset of two results() bit for bit (NaN-free by design)."""
    if sorted(a) != sorted(b):
        return False
    for k in a:
        if sorted(a[k]) != sorted(b[k]):
            return False
        for name in a[k]:
            x, y = a[k][name], b[k][name]
            if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
                return False
    return True
