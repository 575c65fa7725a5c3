"""The attributes and dtypes docs/HDF5_LAYOUT.md promises, read with h5py from a real recording
and a real checkpoint, against the parameter table (`tissued run --params-json`): every
parameter row is an attribute of /parameters, a field of the parameter log and of the
checkpoint's params compound, in table order, with the dtype its type needs and the value the
run had; the documented datasets have their documented dtypes and shapes. The doc itself names
every parameter row, and its server-commands table every param of the record, checkpoint and
restore specs (protocol/commands/) and only result fields their result schemas have.

    test_layout_types.py TISSUED SOURCE_ROOT
"""
import json
import os
import re
import subprocess
import sys
import tempfile

import h5py
import numpy as np

TISSUED, ROOT = os.path.abspath(sys.argv[1]), sys.argv[2]
failures = []


def check(cond, what):
    if not cond:
        failures.append(what)
        print("FAIL:", what, file=sys.stderr)


def run(args, **kw):
    return subprocess.run([TISSUED] + args, capture_output=True, text=True, timeout=60, check=True,
                          **kw).stdout


ROWS = json.loads(run(["run", "--params-json"]))
LIVE = [r for r in ROWS if r["live"]]
FIXED = [r for r in ROWS if not r["live"]]


def row_dtype(r):
    """The dtype a parameter row is stored with: doubles as float64, the enum (integrator) as
    its int32 index, integers as int32 unless their range needs 64 bits (the seed: uint64)."""
    if r["type"] == "number":
        return np.dtype("<f8")
    if r["type"] == "string":
        return np.dtype("<i4")
    return np.dtype("<u8") if r["max"] > 2 ** 31 else np.dtype("<i4")


def stored(r, value):
    """A scene value as the file stores it."""
    return r["enum"].index(value) if "enum" in r else value


# Every live parameter away from its default where the scene allows, so a swapped field shows.
SCENE = {"tissue": {"cells": 16, "seed": 5, "p0": 3.85, "kA": 0.6, "kP": 1.1, "bidispersity": 1.3,
                    "prepare": {"time": 0.5, "relax_time": 0.1}},
         "dynamics": {"shear_rate": 0.01, "v": 0.3, "Dr": 0.4, "l_T1": 0.06, "t1_new_length": 0.09,
                      "dt": 0.009, "zeta": 1.2, "motility_weight_sum": 0.25, "max_move_fraction": 0.6,
                      "max_substeps": 3, "integrator": "heun", "vertex_temperature": 1e-6},
         "protocol": [{"for": {"steps": 200}}, {"set": {"v": 0.2}, "for": {"steps": 100}}],
         "observe": {"every": 50, "snapshot_every": 100}}

with tempfile.TemporaryDirectory() as d:
    with open(os.path.join(d, "s.json"), "w") as f:
        json.dump(SCENE, f)
    canon = json.loads(run(["run", "--check", "s.json"], cwd=d))
    run(["run", "-q", "s.json", "--out", "r.h5", "--checkpoint", "c.h5"], cwd=d)
    start = {r["name"]: stored(r, canon[r["section"]][r["name"]]) for r in ROWS}
    end = dict(start, v=0.2)
    for name, value in start.items():  # the scene really moves every row off its default
        row = next(r for r in ROWS if r["name"] == name)
        check(value != stored(row, row["default"]), "the scene leaves %s at its default" % name)

    with h5py.File(os.path.join(d, "r.h5"), "r") as f:
        check(list(f["h5md"].attrs["version"]) == [1, 1], "h5md version")
        check(f["provenance"].attrs["format"] == b"tissued-recording", "recording format")
        pa = f["parameters"].attrs
        for r in ROWS:
            check(r["name"] in pa, "/parameters lacks @" + r["name"])
            if r["name"] in pa:
                a = np.asarray(pa[r["name"]])
                check(a.dtype == row_dtype(r), "@%s is %s, not %s" % (r["name"], a.dtype, row_dtype(r)))
                check(a == start[r["name"]], "@%s = %s, the run had %s" % (r["name"], a, start[r["name"]]))
        check(pa["integrator_name"] == b"heun", "@integrator_name")
        check(pa["n_cells"] == 16 and pa["n_cells"].dtype == np.int64, "@n_cells")
        check(pa["n_vertices"] == 32 and pa["n_vertices"].dtype == np.int64, "@n_vertices")
        check(pa["box"].dtype == np.float64 and pa["box"].shape == (2,), "@box")
        log = f["provenance/parameter_log"]
        names = list(log.dtype.names)
        check(names == ["step", "time", "source"] + [r["name"] for r in LIVE],
              "parameter_log fields %s" % names)
        for r in LIVE:
            if r["name"] in names:
                check(log.dtype[r["name"]] == row_dtype(r), "parameter_log.%s dtype" % r["name"])
        check(log.dtype["step"] == np.int64 and log.dtype["time"] == np.float64, "log step/time")
        rows = log[()]
        check(len(rows) >= 2 and rows[0]["source"] == b"start" and rows[1]["source"] == b"stage 1",
              "parameter_log sources %s" % [x["source"] for x in rows])
        for r in LIVE:
            check(rows[0][r["name"]] == start[r["name"]], "log row 0 %s" % r["name"])
            check(rows[1][r["name"]] == end[r["name"]], "log row 1 %s" % r["name"])
        obs = f["observables"]
        for name in obs:
            want = {"t1_count": np.int64, "stage": np.int32}.get(name, np.float64)
            check(obs[name]["value"].dtype == want, "observable %s is %s" % (name, obs[name]["value"].dtype))
            check(obs[name]["step"].dtype == np.int64 and obs[name]["time"].dtype == np.float64,
                  "observable %s step/time dtypes" % name)
        frames = f["particles/vertices/position/value"]
        check(frames.dtype == np.float64 and frames.shape[1:] == (32, 2), "position %s" % (frames.shape,))
        nf = frames.shape[0]
        for field in ("A0", "P0", "area", "perimeter", "polarity", "tension", "pressure", "type"):
            ds = f["particles/cells/%s/value" % field]
            check(ds.dtype == (np.uint8 if field == "type" else np.float64) and ds.shape == (nf, 16),
                  "cells/%s %s %s" % (field, ds.dtype, ds.shape))
        t = f["tissue"]
        for path, dt in (("cells/indices", np.int32), ("cells/offsets", np.int32), ("cells/start", np.int64),
                         ("cells/count", np.int64), ("edges/vertices", np.int32), ("edges/cells", np.int32),
                         ("edges/tension", np.float64), ("edges/start", np.int64), ("edges/count", np.int64),
                         ("lees_edwards/strain", np.float64), ("lees_edwards/offset", np.float64)):
            check(t[path].dtype == dt, "tissue/%s is %s" % (path, t[path].dtype))
        check(t["cells/offsets"].shape == (nf, 17), "offsets shape")
        box = f["particles/vertices/box"].attrs
        check(box["boundary"] == b"lees-edwards periodic" and box["dimension"] == 2, "box attrs")

    with h5py.File(os.path.join(d, "c.h5"), "r") as f:
        c = f["checkpoint"].attrs
        check(c["format"] == b"tissued-checkpoint" and c["format_version"] == 1, "checkpoint format")
        check(c["checksum"].dtype == np.uint64, "checksum dtype")
        s = f["checkpoint/state"]
        for k, dt in (("n_cells", np.int64), ("n_vertices", np.int64), ("n_cell_entries", np.int64),
                      ("step", np.int64), ("t1_count", np.int64), ("Lx", np.float64), ("Ly", np.float64),
                      ("gamma", np.float64), ("time", np.float64)):
            check(s.attrs[k].dtype == dt, "state @%s is %s" % (k, s.attrs[k].dtype))
        check(s.attrs["step"] == 300, "state @step")
        for r in FIXED:  # the fixed rows are state attributes
            a = np.asarray(s.attrs[r["name"]])
            check(a.dtype == row_dtype(r) and a == start[r["name"]], "state @%s %s %s" % (r["name"], a.dtype, a))
        p = s["params"]
        check(p.shape == () and list(p.dtype.names) == [r["name"] for r in LIVE],
              "checkpoint params fields %s" % (p.dtype.names,))
        v = p[()]
        for r in LIVE:
            check(p.dtype[r["name"]] == row_dtype(r) and v[r["name"]] == end[r["name"]],
                  "checkpoint params.%s" % r["name"])
        for k, dt, n in (("x", np.float64, 32), ("y", np.float64, 32), ("theta", np.float64, 16),
                         ("A0", np.float64, 16), ("cell_type", np.uint8, 16), ("cell_offsets", np.int32, 17),
                         ("cell_indices", np.int32, 96), ("rng_state", np.uint64, 4), ("rng_extra", np.uint64, 2)):
            check(s[k].dtype == dt and s[k].shape == (n,), "state/%s %s %s" % (k, s[k].dtype, s[k].shape))
        pr = f["checkpoint/protocol"].attrs
        check(pr["stage"].dtype == np.int32 and pr["stage"] == 2, "protocol @stage")
        check(pr["stage_start_step"].dtype == np.int64, "protocol @stage_start_step")

# The doc names what the files hold.
doc = open(os.path.join(ROOT, "docs", "HDF5_LAYOUT.md"), encoding="utf-8").read()
block = doc[doc.index("/parameters "):doc.index("/provenance ")]
for r in ROWS:
    check(re.search(r"@%s(?!\w)" % r["name"], block), "HDF5_LAYOUT.md's /parameters lacks @" + r["name"])
table = doc[doc.index("## Server commands"):]
for name in ("record", "checkpoint", "restore"):
    spec = json.load(open(os.path.join(ROOT, "protocol", "commands", name + ".json"), encoding="utf-8"))
    m = re.search(r"^\| `%s` \| ([^|]*) \|" % name, table, re.M)
    check(m is not None, "HDF5_LAYOUT.md has no row for " + name)
    for p in spec["params"] if m else []:
        check("`%s`" % p["name"] in m.group(1), "HDF5_LAYOUT.md's %s row lacks `%s`" % (name, p["name"]))
    # every result field the row names is one the command's result schema has
    m = re.search(r"^\| `%s` \| [^|]* \| ([^|]*) \|" % name, table, re.M)
    fields = set()
    stack = [spec["result"]]
    while stack:
        s = stack.pop()
        if isinstance(s, dict):
            fields |= set(s.get("properties", {}))
            stack += [v for k, v in s.items() if k in ("oneOf", "anyOf", "allOf")]
        elif isinstance(s, list):
            stack += s
    for word in re.findall(r"`(\w+)`", m.group(1) if m else ""):
        check(word in fields, "HDF5_LAYOUT.md's %s result `%s` is not in its result schema" % (name, word))

if failures:
    print("%d failure(s)" % len(failures), file=sys.stderr)
    sys.exit(1)
print("recording and checkpoint: %d parameter rows, every documented attribute and dtype as promised"
      % len(ROWS))
