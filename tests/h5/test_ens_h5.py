"""Recordings and checkpoints of R replicas read back with plain h5py, and the exact restart
of a whole ensemble across processes with T = 1 and T = 2.

    test_ens_h5.py TEST_H5_ENS TISSUED SOURCE_ROOT

TEST_H5_ENS is tests/h5/test_ens.c (see its header). Checks:
- an R = 3 recording: /provenance@replicas, replica_seeds (= each replica's own seed); per
  observable `replicas` [n, 3] equal, bit for bit, to the recordings of each replica alone,
  `value` their mean and `se` their standard error as numpy computes them; the common series
  and the parameter log as a single run's; every replica's snapshots equal its single file's,
  /particles and /tissue being replica 0's; the file opens as a SWMR reader;
- R = 1 recordings and checkpoints have exactly the structure of files written before
  ensembles existed (tests/h5/layout_r1_*.txt);
- an ensemble checkpoint's layout; the final states after N1 + N2 steps straight and after
  N1 steps, a checkpoint and a new process for N2 steps are the same bytes, across T = 1, 2.
"""
import os
import re
import subprocess
import sys
import tempfile

import h5py
import numpy as np

from h5check import check, finish
from h5layout import live_params, manifest

helper, tissued, root = (os.path.abspath(a) for a in sys.argv[1:4])
here = os.path.join(root, "tests", "h5")
sys.path.insert(0, os.path.join(root, "clients", "python"))
from tissued_client.h5 import Recording, checkpoint_replicas, read_checkpoint  # noqa: E402
R = 3
PER_REPLICA = ["stress_xx", "stress_xy", "stress_yy", "stress_xx_aw", "stress_xy_aw",
               "stress_yy_aw", "energy", "shape_index", "min_area", "area_sum", "t1_count"]
COMMON = ["strain", "shear_rate", "stage"]


def run(*args):
    r = subprocess.run([helper] + [str(a) for a in args], capture_output=True, text=True,
                       timeout=120)
    check(r.returncode == 0, "test_h5_ens %s: exit %d: %s" % (args, r.returncode, r.stderr))
    return r.stdout


def datasets(group):
    """Every dataset under group, by relative path."""
    out = {}
    group.visititems(lambda name, obj: out.__setitem__(name, obj[()])
                     if isinstance(obj, h5py.Dataset) else None)
    return out


def pinned(name):
    with open(os.path.join(here, name)) as f:
        return f.read().splitlines()


params = live_params(tissued)
with tempfile.TemporaryDirectory() as d:
    run("record", d, R)
    ens = h5py.File(os.path.join(d, "ens.h5"), "r", libver="latest", swmr=True)
    singles = [h5py.File(os.path.join(d, "single_%d.h5" % r), "r") for r in range(R)]

    # provenance: R and the seeds
    prov = ens["provenance"]
    check(int(prov.attrs["replicas"]) == R, "replicas attribute %s" % prov.attrs.get("replicas"))
    seeds = prov["replica_seeds"][()]
    check(seeds.dtype == np.uint64 and seeds.shape == (R,), "replica_seeds %s %s"
          % (seeds.dtype, seeds.shape))
    for r in range(R):
        s = int(singles[r]["provenance"].attrs["seed"])
        check(int(seeds[r]) == s, "replica %d's seed %d, its own run's %d" % (r, seeds[r], s))
        check(int(ens["replicas/%d" % r].attrs["seed"]) == s, "replicas/%d@seed" % r)
    check(int(seeds[0]) == int(prov.attrs["seed"]), "replica 0's seed is the scene's")
    check(len(set(int(x) for x in seeds)) == R, "replica seeds not distinct: %s" % seeds)

    # observables: per-replica columns are the single runs, bit for bit; mean and SE
    n = ens["observables/stress_xy/step"].shape[0]
    check(n == 10, "samples %d" % n)
    for name in PER_REPLICA:
        g = ens["observables/" + name]
        rep, val, se = g["replicas"][()], g["value"][()], g["se"][()]
        check(rep.shape == (n, R), "%s replicas shape %s" % (name, rep.shape))
        check(rep.dtype == (np.int64 if name == "t1_count" else np.float64),
              "%s replicas dtype %s" % (name, rep.dtype))
        check(val.dtype == np.float64 and se.dtype == np.float64, "%s mean/se dtypes" % name)
        for r in range(R):
            alone = singles[r]["observables/%s/value" % name][()]
            check(np.array_equal(rep[:, r], alone),
                  "%s: replica %d differs from its single run" % (name, r))
        x = rep.astype(np.float64)
        check(np.allclose(val, x.mean(axis=1), rtol=1e-14, atol=0), "%s: value is not the mean"
              % name)
        check(np.allclose(se, x.std(axis=1, ddof=1) / np.sqrt(R), rtol=1e-12, atol=1e-300),
              "%s: se is not std(ddof=1)/sqrt(R)" % name)
        check(np.array_equal(g["step"][()], singles[0]["observables/%s/step" % name][()]),
              "%s: steps" % name)
    check(ens["observables/t1_count/replicas"][()].max() > 0, "no T1s in the recording")
    check(np.any(ens["observables/stress_xy/se"][()] > 0), "the replicas do not differ")
    for name in COMMON:
        g = ens["observables/" + name]
        check(set(g) == {"step", "time", "value"}, "%s has %s" % (name, sorted(g)))
        check(np.array_equal(g["value"][()], singles[0]["observables/%s/value" % name][()]),
              "%s differs from a single run's" % name)
    log, log1 = prov["parameter_log"][()], singles[0]["provenance/parameter_log"][()]
    check(len(log) == 2 and log[1]["step"] == 120 and log[1]["v"] == 0.4, "parameter log %s" % log)
    check(np.array_equal(log[["step", "v", "shear_rate"]], log1[["step", "v", "shear_rate"]]),
          "parameter log differs from a single run's")

    # snapshots: replica r's groups hold its single run's frames; /particles is replica 0's
    check(ens["particles"] == ens["replicas/0/particles"] and ens["tissue"] == ens["replicas/0/tissue"],
          "/particles and /tissue are not replica 0's")
    for r in range(R):
        for top in ("particles", "tissue"):
            mine, alone = datasets(ens["replicas/%d/%s" % (r, top)]), datasets(singles[r][top])
            check(sorted(mine) == sorted(alone), "replica %d %s: datasets %s vs %s"
                  % (r, top, sorted(mine), sorted(alone)))
            for k in alone:
                check(k in mine and np.array_equal(mine[k], alone[k]),
                      "replica %d %s/%s differs from its single run" % (r, top, k))
    check(ens["replicas/1/particles/vertices/position/value"].shape[0] == 3, "3 frames")
    ens.close()

    # the doc's ensemble example runs on this file
    doc = open(os.path.join(root, "docs", "HDF5_LAYOUT.md")).read()
    m = re.search(r"<!-- example: ensemble.*?-->\s*```python\n(.*?)```", doc, re.S)
    check(m is not None, "no ensemble example in docs/HDF5_LAYOUT.md")
    if m:
        r = subprocess.run(["/usr/bin/python3", "-c", m.group(1)], cwd=d, capture_output=True,
                           text=True, timeout=60)
        check(r.returncode == 0 and "R 3 seeds" in r.stdout and "samples 10 vertices 72" in r.stdout,
              "the doc's example: %s %s" % (r.stdout, r.stderr))

    # the Python client's reader: means with _se, one replica's series, frames per replica
    with Recording(os.path.join(d, "ens.h5")) as rec:
        check(rec.replicas == R and np.array_equal(rec.replica_seeds, seeds), "reader R, seeds")
        obs = rec.observables()
        check(np.array_equal(obs["sxy"], obs["stress_xy"]) and "sxy_se" in obs and
              "t1_count_se" in obs and "strain_se" not in obs, "reader keys %s" % sorted(obs))
        check(rec.per_replica("stress_xy").shape == (10, R), "per_replica shape")
        for r in range(R):
            with Recording(os.path.join(d, "single_%d.h5" % r)) as one:
                mine, alone = rec.observables(replica=r), one.observables()
                check(one.replicas == 1 and sorted(mine) == sorted(alone),
                      "replica %d keys %s vs %s" % (r, sorted(mine), sorted(alone)))
                for k in alone:
                    check(np.array_equal(mine[k], alone[k]), "reader: replica %d %s" % (r, k))
                a, b = rec.snapshot(-1, replica=r), one.snapshot(-1)
                check(np.array_equal(a.positions, b.positions) and a.t1_count == b.t1_count and
                      rec.frames(r) == one.n_frames == 3, "reader: replica %d's last frame" % r)
        try:
            rec.snapshot(0, replica=R)
            check(False, "replica R accepted")
        except IndexError as e:
            check("0 to 2" in str(e), "message: %s" % e)

    # R = 1 keeps the single-run layout exactly
    check(manifest(os.path.join(d, "single_0.h5"), params) == pinned("layout_r1_recording.txt"),
          "a 1-replica recording's structure differs from the single-run layout")
    for f in singles:
        f.close()
    run("ckpt", 1, 10, 1, os.path.join(d, "one.h5"))
    check(manifest(os.path.join(d, "one.h5"), params) == pinned("layout_r1_checkpoint.txt"),
          "a 1-replica checkpoint's structure differs from the single-run layout")

    # an ensemble checkpoint, with h5py
    ck = os.path.join(d, "ck_t1.h5")
    run("ckpt", R, 400, 1, ck)
    with h5py.File(ck, "r") as f:
        c = f["checkpoint"]
        check(int(c.attrs["format_version"]) == 2 and int(c.attrs["replicas"]) == R,
              "format %s replicas %s" % (c.attrs["format_version"], c.attrs["replicas"]))
        check(np.array_equal(c["replica_seeds"][()], seeds), "checkpoint seeds")
        check(sorted(c["replicas"]) == [str(r) for r in range(R)], "groups %s" % sorted(c["replicas"]))
        check("state" not in c, "an ensemble checkpoint has a single /checkpoint/state")
        for r in range(R):
            g = c["replicas/%d" % r]
            check(int(g.attrs["seed"]) == int(seeds[r]) and int(g.attrs["step"]) == 400,
                  "replica %d seed/step" % r)
            check(g["x"].shape == (int(g.attrs["n_vertices"]),), "replica %d x" % r)
            snap = read_checkpoint(ck, replica=r)
            check(np.array_equal(snap.positions[:, 0], g["x"][()]) and snap.step == 400,
                  "read_checkpoint replica %d" % r)
    check(checkpoint_replicas(ck) == R and checkpoint_replicas(os.path.join(d, "one.h5")) == 1,
          "checkpoint_replicas")

    # restart of the whole ensemble across processes, T = 1 and 2: the same bytes
    outs = {}
    for t in (1, 2):
        outs["straight T=%d" % t] = os.path.join(d, "straight_%d.bin" % t)
        text = run("straight", R, 1000, t, outs["straight T=%d" % t])
    t1 = [int(l.split(" t1 ")[1].split()[0]) for l in text.splitlines() if " t1 " in l]
    check(len(t1) == R and max(t1) > 0, "no replica did a T1 in 1000 steps: %s" % t1)
    run("ckpt", R, 400, 2, os.path.join(d, "ck_t2.h5"))
    for a, b in ((1, 2), (2, 1), (1, 1)):
        out = os.path.join(d, "resume_%d_%d.bin" % (a, b))
        run("resume", os.path.join(d, "ck_t%d.h5" % a), 600, b, out)
        outs["checkpoint T=%d, resume T=%d" % (a, b)] = out
    ref = open(outs["straight T=1"], "rb").read()
    check(len(ref) > 1000, "dump of %d bytes" % len(ref))
    for k, p in outs.items():
        check(open(p, "rb").read() == ref, "%s differs from straight T=1" % k)
    print("compared:", ", ".join(sorted(outs)))
finish()
