#!/usr/bin/python3
"""`tissued run` over an ensemble, end to end:
- each replica's per-replica lines are byte for byte the single run with its seed
  (from --print-seeds, which follows the documented rule, recomputed here);
- the ensemble lines' means and standard errors equal numpy's over those lines
  (mean, std(ddof=1)/sqrt(R)); common keys equal replica 0's; R = 1 has no _se keys;
- --threads 1 and 2 give identical bytes;
- a replica that blows up stops the run (exit 3) at the last common good step, naming it;
- bad ensemble input is refused with the key's path (exit 2); HDF5 output with R > 1 is
  written (its contents are checked in tests/h5/test_ens_run.py).

usage: test_run_ensemble.py TISSUED_EXE
"""
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

EXE = sys.argv[1]
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "include"))
from run_interrupt import interrupt_run  # noqa: E402
failures = []
M64 = (1 << 64) - 1
QUANTITIES = ["sxx", "sxy", "syy", "sxx_aw", "sxy_aw", "syy_aw", "energy", "shape_index",
              "area_sum", "min_area", "t1_count"]
COMMON = ["step", "time", "strain", "stage", "shear_rate", "v", "p0"]

SCENE = {"tissue": {"cells": 16, "seed": 5, "prepare": {"time": 0.5, "relax_time": 0.2}},
         "dynamics": {"v": 0.4, "shear_rate": 1e-3},
         "protocol": [{"for": {"steps": 250}}, {"set": {"v": 0.8}, "for": {"strain": 0.002}}],
         "observe": {"every": 60}}


def check(cond, what):
    if not cond:
        failures.append(what)
        print("FAIL:", what, file=sys.stderr)


def run(args, scene, timeout=120):
    p = subprocess.run([EXE, "run", "-q", "-"] + args, input=json.dumps(scene),
                       capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def replica_seed(seed, r):
    """The rule of docs/SCENE.md, written again: splitmix64 at seed + r * gamma, >> 11."""
    if r == 0:
        return seed
    z = (seed + r * 0x9E3779B97F4A7C15) & M64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & M64
    return (z ^ (z >> 31)) >> 11


def with_key(scene, section, key, value):
    s = json.loads(json.dumps(scene))
    s.setdefault(section, {})[key] = value
    return s


def test_replicas_and_stats():
    R = 4
    ens = with_key(with_key(SCENE, "ensemble", "replicas", R), "observe", "per_replica", True)
    rc, seeds_out, err = run(["--print-seeds"], ens)
    seeds = [json.loads(line) for line in seeds_out.splitlines()]
    check(rc == 0 and seeds == [{"replica": r, "seed": replica_seed(5, r)} for r in range(R)],
          f"--print-seeds: {seeds_out} {err}")

    rc, out, err = run(["--threads", "2"], ens)
    check(rc == 0, f"ensemble run: {rc} {err}")
    lines = out.splitlines()
    check(len(lines) % (R + 1) == 0 and len(lines) >= 6 * (R + 1), f"{len(lines)} lines")
    blocks = [lines[i:i + R + 1] for i in range(0, len(lines), R + 1)]

    # per-replica lines: the single runs' own lines, byte for byte, plus "replica": r
    for r in range(R):
        rc1, single, err1 = run([], with_key(SCENE, "tissue", "seed", replica_seed(5, r)))
        check(rc1 == 0, f"single run {r}: {err1}")
        want = [line[:-len(',"replicas":1}')] + f',"replica":{r}}}' for line in single.splitlines()]
        got = [b[1 + r] for b in blocks]
        check(all(line.endswith(',"replicas":1}') for line in single.splitlines()),
              "single-run lines end with \"replicas\": 1")
        check(got == want, f"replica {r}: per-replica lines differ from its single run")

    # ensemble lines: numpy's mean and standard error over the per-replica lines
    saw_spread = False
    for b in blocks:
        mean_line = json.loads(b[0])
        reps = [json.loads(x) for x in b[1:]]
        check(mean_line["replicas"] == R and [x["replica"] for x in reps] == list(range(R)),
              "replica numbering")
        for k in COMMON:
            check(mean_line[k] == reps[0][k], f"common key {k} is replica 0's")
        for q in QUANTITIES:
            x = np.array([rep[q] for rep in reps], dtype=float)
            m, se = x.mean(), x.std(ddof=1) / np.sqrt(R)
            check(abs(mean_line[q] - m) <= 1e-12 * max(1e-300, abs(m)) + 1e-15,
                  f"step {mean_line['step']} {q}: mean {mean_line[q]!r} vs numpy {m!r}")
            check(abs(mean_line[q + "_se"] - se) <= 1e-9 * max(abs(se), 1e-12 * abs(m)) + 1e-15,
                  f"step {mean_line['step']} {q}_se: {mean_line[q + '_se']!r} vs numpy {se!r}")
            saw_spread |= q == "sxy" and se > 0
    check(saw_spread, "the replicas differ (sxy_se > 0)")
    stages = {json.loads(b[0])["stage"] for b in blocks}
    check(stages == {0, 1, 2}, f"both stages and the end sampled: {stages}")

    # --threads 1 gives the same bytes
    rc, out1, err = run(["--threads", "1"], ens)
    check(rc == 0 and out1 == out, "--threads 1 and 2: identical output")

    # R = 1: no _se keys, "replicas": 1, per_replica adds replica 0's line
    rc, one, err = run([], with_key(SCENE, "observe", "per_replica", True))
    ls = one.splitlines()
    check(rc == 0 and len(ls) % 2 == 0, f"R=1 per_replica: {err}")
    check(all("_se" not in line for line in ls), "R=1: no _se keys")
    check(all(ls[i][:-len(',"replicas":1}')] == ls[i + 1][:-len(',"replica":0}')]
              for i in range(0, len(ls), 2)), "R=1: the replica line repeats the sample")


def test_instability():
    # dt = 0.1 at v = 0.3 on 16 cells: the move guard fires at seed-dependent steps
    unstable = {"tissue": {"cells": 16, "seed": 8, "prepare": {"time": 1.0, "relax_time": 0.5}},
                "dynamics": {"v": 0.3, "dt": 0.1}, "protocol": [{"for": {"steps": 3000}}],
                "observe": {"every": 1}}
    R = 4
    last = []
    for r in range(R):
        rc, out, err = run([], with_key(unstable, "tissue", "seed", replica_seed(8, r)))
        last.append((json.loads(out.splitlines()[-1])["step"], rc))
    first_fail = min((s for s, rc in last if rc == 3), default=None)
    check(first_fail is not None and sum(s > first_fail for s, _ in last) >= 1,
          f"the scene still fails at seed-dependent steps: {last}")
    worst = [s for s, _ in last].index(first_fail)
    rc, out, err = run(["--threads", "2"], with_key(unstable, "ensemble", "replicas", R))
    check(rc == 3, f"ensemble instability: exit {rc}")
    check(f"numerical instability: replica {worst}: step {first_fail + 1}:" in err, err)
    lines = [json.loads(line) for line in out.splitlines()]
    check(lines and lines[-1]["step"] == first_fail and "null" not in out and "nan" not in out.lower(),
          f"last line at the last good step {first_fail}")


def test_bad_input():
    cases = [({"ensemble": {"replicas": 0}}, "ensemble.replicas: must be in [1, 1000000] (got 0)"),
             ({"ensemble": {"replicas": -1}}, "ensemble.replicas: must be in [1, 1000000]"),
             ({"ensemble": {"replicas": 1.5}}, "ensemble.replicas: must be an integer"),
             ({"ensemble": {"replicas": "4"}}, "ensemble.replicas: must be a number"),
             ({"tissue": {"cells": 40000}, "ensemble": {"replicas": 900000}},
              "ensemble.replicas: 900000 replicas of 40000 cells need about"),
             ({"observe": {"per_replica": "yes"}}, "observe.per_replica: must be true or false"),
             ({"threads": 0}, "threads: must be an integer in [1, 256] (got 0)")]
    for scene, msg in cases:
        rc, out, err = run(["--check"], scene)
        check(rc == 2 and msg in err and out == "", f"{scene}: exit {rc}, {err!r}")
    rc, _, err = run(["--threads", "0"], {})
    check(rc == 2 and "--threads: must be an integer in [1, 256] (got 0)" in err, err)
    # HDF5 output with R > 1 works (its contents: tests/h5/test_ens_run.py)
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "ens.h5")
        rc, _, err = run(["--out", out], with_key(SCENE, "ensemble", "replicas", 2))
        check(rc == 0 and os.path.getsize(out) > 0, f"--out with R > 1: {rc} {err}")
    # --threads wins over the scene's "threads" (the summary line names the count)
    two = with_key(SCENE, "ensemble", "replicas", 2)
    two["threads"] = 2
    p = subprocess.run([EXE, "run", "-", "--threads", "1", "--no-progress"], input=json.dumps(two),
                       capture_output=True, text=True, timeout=120)
    check(p.returncode == 0 and "2 replicas of 16 cells on 1 thread," in p.stderr, p.stderr)
    p = subprocess.run([EXE, "run", "-", "--no-progress"], input=json.dumps(two),
                       capture_output=True, text=True, timeout=120)
    check(p.returncode == 0 and "2 replicas of 16 cells on 2 threads" in p.stderr, p.stderr)
    rc, out, _ = run(["--check"], with_key(SCENE, "ensemble", "replicas", 3))
    canon = json.loads(out)
    check(rc == 0 and canon["ensemble"] == {"replicas": 3} and canon["observe"]["per_replica"] is False,
          f"canonical form has the ensemble keys: {out}")


def test_interrupt():
    """SIGINT stops an ensemble between chunks: exit 130, whole groups of lines."""
    R = 3
    long = with_key(with_key(SCENE, "ensemble", "replicas", R), "observe", "per_replica", True)
    long["protocol"] = [{"for": {"steps": 10 ** 9}}]
    long["observe"]["every"] = 10
    rc, out, err = interrupt_run([EXE, "run", "-", "--no-progress"], json.dumps(long))
    lines = [json.loads(line) for line in out.splitlines()]  # every line parses
    check(rc == 130 and "interrupted at step" in err, f"interrupt: {rc} {err!r}")
    check(len(lines) >= R + 1 and len(lines) % (R + 1) == 0 and "replicas" in lines[-R - 1],
          f"interrupt: {len(lines)} lines, not whole groups of {R + 1}")


test_replicas_and_stats()
test_instability()
test_bad_input()
test_interrupt()
print(f"{len(failures)} failure(s)" if failures else "run over an ensemble: all checks passed")
sys.exit(1 if failures else 0)
