"""The sweep tool with the local executor: spec and point validation before anything
runs, one directory per point, done iff the file verifies, resume after a kill, two
runs at once, failures retried. Tiny tissues (16 cells): seconds in all."""
import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest

from sweeplib import SWEEP, TISSUED, TINY_BASE, identical, results, sweep, tiny_spec


def write(path, obj):
    with open(path, "w") as f:
        json.dump(obj, f)
    return path


def summary(out):
    m = re.search(r"(\d+) were done, (\d+) run now, (\d+) failed, (\d+) busy", out)
    assert m, out
    return tuple(int(x) for x in m.groups())


@pytest.mark.parametrize("spec,message", [
    ({"base": {}, "axis": {}}, "axis: unknown key"),
    ({"base": {}, "axes": {"dynamics.shear_rate": []}}, "axes.dynamics.shear_rate: an empty list"),
    ({"base": {}, "axes": {"dynamics.shear_rate": {"log": [0, 1, 3]}}},
     "axes.dynamics.shear_rate.log: first and last must be > 0"),
    ({"base": {}, "zip": [{"dynamics.v": [1, 2], "tissue.seed": [1]}]},
     "zip[0]: zipped axes need equal lengths"),
    ({"base": {}, "axes": {"dynamics.dt": [0.01, -1]}},
     "point 1 (dynamics.dt=-1): dynamics.dt: must be > 0"),
    ({"base": {}, "axes": {"dynamics.p0": [3.9]}}, "point 0 (dynamics.p0=3.9): dynamics.p0: unknown key"),
    ({"base": {"protocol": [{"for": {"steps": 1}}]}, "axes": {"protocol[1].for.steps": [2]}},
     "protocol[1].for.steps: the base has no item [1]"),
    ({"base": {}, "run": {"transient_strain": 1}}, "run: needs both transient_strain and measure_strain"),
    ({"base": {}, "run": {"transient_strain": 1, "measure_strain":
                          {"by": "dynamics.shear_rate", "table": [[1e-3, 2], [1e-2, 1]]}}},
     "run.measure_strain.table: at_least must fall"),
])
def test_bad_spec_is_refused_before_anything_runs(tmp_path, spec, message):
    path = write(tmp_path / "bad.json", spec)
    for cmd in ("plan", "run"):
        p = sweep(cmd, path, "--dir", tmp_path / "d")
        assert p.returncode == 2, p.stdout + p.stderr
        assert message in p.stderr, p.stderr
    assert not (tmp_path / "d").exists()


def test_run_skips_done_and_redoes_what_does_not_verify(tmp_path):
    spec = tiny_spec(tmp_path / "s.json")
    d = tmp_path / "d"
    p = sweep("plan", spec, "--dir", d, check=True)
    assert "6 points (6 distinct scenes), 0 done" in p.stdout, p.stdout
    p = sweep("run", spec, "--dir", d, "-j", "2", check=True)
    assert summary(p.stdout) == (0, 6, 0, 0)
    keys = sorted(os.listdir(d / "points"))
    assert len(keys) == 6
    for k in keys:
        names = set(os.listdir(d / "points" / k))
        assert {"scene.json", "point.json", "run.h5"} <= names, names
        assert not [n for n in names if n.startswith("part-")]
        pj = json.load(open(d / "points" / k / "point.json"))
        assert set(pj["axes"]) == {"dynamics.shear_rate", "tissue.seed"}
    first = results(d)
    p = sweep("run", spec, "--dir", d, check=True)
    assert summary(p.stdout) == (6, 0, 0, 0)
    assert "6 done" in sweep("status", spec, "--dir", d, check=True).stdout
    # a truncated file is not done: status says so and run redoes that point alone
    victim = d / "points" / keys[2] / "run.h5"
    data = open(victim, "rb").read()
    with open(victim, "wb") as f:
        f.write(data[:len(data) // 2])
    assert "5 done, 1 pending" in sweep("status", spec, "--dir", d).stdout
    mtimes = {k: os.path.getmtime(d / "points" / k / "run.h5") for k in keys if k != keys[2]}
    p = sweep("run", spec, "--dir", d, check=True)
    assert summary(p.stdout) == (5, 1, 0, 0)
    assert all(os.path.getmtime(d / "points" / k / "run.h5") == t for k, t in mtimes.items())
    assert identical(first, results(d))  # deterministic: the redone point is the same


def test_points_are_named_by_their_scene_and_shared(tmp_path):
    """The same scene reached through another spec (other axes, a label) is the same point."""
    d = tmp_path / "d"
    sweep("run", tiny_spec(tmp_path / "a.json"), "--dir", d, check=True)
    other = {"name": "other", "description": "same physics", "base": dict(TINY_BASE, name="x"),
             "zip": [{"dynamics.shear_rate": [1e-2, 1e-1], "tissue.seed": [2, 1]}],
             "run": {"transient_strain": 0.05, "measure_strain": 0.2, "sample_strain": 0.005}}
    p = sweep("run", write(tmp_path / "b.json", other), "--dir", d, check=True)
    assert summary(p.stdout) == (2, 0, 0, 0), p.stdout


def test_kill_mid_run_then_resume(tmp_path):
    spec = tiny_spec(tmp_path / "s.json", rates=(1e-3,), seeds=(1,), measure=8.0)
    d = tmp_path / "d"
    proc = subprocess.Popen([sys.executable, SWEEP, "run", str(spec), "--dir", str(d),
                             "--tissued", TISSUED, "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    part = None
    for _ in range(2000):  # until the output file under its temporary name exists
        if (d / "points").exists():
            for k in os.listdir(d / "points"):
                names = os.listdir(d / "points" / k)
                if any(n.startswith("part-") for n in names):
                    part = k
        if part or proc.poll() is not None:
            break
        time.sleep(0.01)
    assert part, "no temporary output appeared"
    assert not (d / "points" / part / "run.h5").exists()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    st = sweep("status", spec, "--dir", d).stdout
    # the simulation was killed with its parent (no orphan holds on)
    for _ in range(500):
        if "interrupted" in st:
            break
        time.sleep(0.01)
        st = sweep("status", spec, "--dir", d).stdout
    assert "1 interrupted" in st, st
    p = sweep("run", spec, "--dir", d, check=True)
    assert summary(p.stdout) == (0, 1, 0, 0)
    names = os.listdir(d / "points" / part)
    assert "run.h5" in names and not [n for n in names if n.startswith("part-")], names


def test_two_runs_at_once_share_the_points(tmp_path):
    spec = tiny_spec(tmp_path / "s.json", rates=(1e-2, 2e-2, 3e-2, 5e-2), seeds=(1, 2))
    d = tmp_path / "d"
    sweep("plan", spec, "--dir", d, check=True)
    cmd = [sys.executable, SWEEP, "run", str(spec), "--dir", str(d), "--tissued", TISSUED,
           "-j", "1", "--quiet"]
    a = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    b = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    oa, ea = a.communicate()
    ob, eb = b.communicate()
    assert a.returncode == 0 and b.returncode == 0, ea + eb
    sa, sb = summary(oa), summary(ob)
    assert sa[1] + sb[1] == 8, (oa, ob)  # every point simulated exactly once
    assert "8 done" in sweep("status", spec, "--dir", d).stdout


def test_failed_point_is_reported_and_retried(tmp_path):
    spec = {"name": "blowup", "base": {"tissue": {"cells": 16, "prepare": {"time": 0, "relax_time": 0}},
                                       "dynamics": {"dt": 0.2, "v": 10}},
            "axes": {"tissue.seed": [1]}, "base_note": None}
    del spec["base_note"]
    spec["base"]["protocol"] = [{"for": {"steps": 100}}]
    path = write(tmp_path / "f.json", spec)
    d = tmp_path / "d"
    p = sweep("run", path, "--dir", d)
    assert p.returncode == 1 and summary(p.stdout) == (0, 0, 1, 0), p.stdout
    st = sweep("status", path, "--dir", d)
    assert st.returncode == 1 and "1 failed" in st.stdout and "exit 3" in st.stdout, st.stdout
    assert "numerical instability" in st.stdout
    p = sweep("run", path, "--dir", d)
    assert summary(p.stdout) == (0, 0, 1, 0)  # tried again, not skipped


def test_slurm_print_only_writes_the_array_script(tmp_path):
    spec = tiny_spec(tmp_path / "s.json")
    d = tmp_path / "d"
    p = sweep("run", spec, "--dir", d, "--executor", "slurm", "--print-only", "--per-task", "4",
              "--throttle", "3", "--sbatch-arg=--partition=big", check=True)
    assert "6 points in 2 array tasks" in p.stdout, p.stdout
    script = [n for n in os.listdir(d / "slurm") if n.endswith(".sbatch")]
    assert len(script) == 1
    text = open(d / "slurm" / script[0]).read()
    assert "#SBATCH --array=0-1%3" in text and "#SBATCH --partition=big" in text, text
    assert re.search(r"#SBATCH --time=0-00:\d\d:00", text), text
    tasks = json.load(open([str(d / "slurm" / n) for n in os.listdir(d / "slurm")
                            if n.startswith("tasks-")][0]))
    assert sorted(len(t) for t in tasks["points"]) == [3, 3]
    assert not os.path.exists(d / "slurm" / "jobs.json")  # nothing submitted


def test_collect_pools_seeds_and_reads_the_flow_curve(tmp_path):
    import csv
    import math

    import h5py
    import numpy as np
    spec = tiny_spec(tmp_path / "s.json", rates=(1e-2, 3e-2, 1e-1), seeds=(1, 2, 3))
    d = tmp_path / "d"
    sweep("run", spec, "--dir", d, check=True)
    p = sweep("collect", spec, "--dir", d, "--out", tmp_path / "c", check=True)
    assert "9 of 9 points done; 3 pooled rows (pool: tissue.seed), 1 curves" in p.stdout, p.stdout
    # the expected numbers, from the files directly: measurement stage (1), 10 blocks
    per_rate = {}
    for k in os.listdir(d / "points"):
        pj = json.load(open(d / "points" / k / "point.json"))
        with h5py.File(d / "points" / k / "run.h5", "r") as f:
            st = f["observables/stage/value"][()]
            x = f["observables/stress_xy/value"][()][st == 1]
        size = len(x) // 10
        blocks = x[:size * 10].reshape(10, size).mean(axis=1)
        # the block error widened by the block means' lag-1 correlation (+ 1/10, clamped to
        # [0, 0.6]): clients/README.md "Steady state"
        b = blocks - blocks.mean()
        rho = min(max(float(np.sum(b[:-1] * b[1:]) / np.sum(b * b)) + 0.1, 0.0), 0.6)
        per_rate.setdefault(pj["axes"]["dynamics.shear_rate"], []).append(
            (x.mean(), blocks.std(ddof=1) / math.sqrt(10) * math.sqrt((1 + rho) / (1 - rho))))
    rows = list(csv.DictReader(open(tmp_path / "c.csv")))
    assert [float(r["dynamics.shear_rate"]) for r in rows] == [1e-2, 3e-2, 1e-1]
    means = []
    for r in rows:
        runs = per_rate[float(r["dynamics.shear_rate"])]
        ms = [m for m, _ in runs]
        m = sum(ms) / 3
        spread = math.sqrt(sum((v - m) ** 2 for v in ms) / 2) / math.sqrt(3)
        prop = math.sqrt(sum(e * e for _, e in runs)) / 3
        assert float(r["mean"]) == pytest.approx(m, rel=1e-12)
        assert float(r["err"]) == pytest.approx(max(spread, prop), rel=1e-9)
        assert int(r["n_runs"]) == 3
        means.append(m)
    with h5py.File(tmp_path / "c.h5", "r") as f:
        G = f["curves/0/G"][()]
        assert np.allclose(f["table/mean"][()], means, rtol=1e-12)
    assert np.allclose(G, np.diff(np.log(means)) / np.diff(np.log([1e-2, 3e-2, 1e-1])))
    assert os.path.getsize(tmp_path / "c.png") > 1000


def test_a_status_probe_is_not_a_claim(tmp_path, monkeypatch):
    """`status` probes a point's lock with a shared flock: a worker that meets only a
    probe waits for it instead of skipping the point; a real claim still excludes."""
    from tissued_client import sweep as sw
    probe = sw.Claim(tmp_path, probe=True)
    other = sw.Claim(tmp_path, probe=True)
    assert probe.held and other.held  # probes share the lock
    other.close()
    waits = []

    def sleep(s):  # the claim retries while the probe is held: the probe ends now
        waits.append(s)
        probe.close()
    monkeypatch.setattr(sw.time, "sleep", sleep)
    claim = sw.Claim(tmp_path)
    assert claim.held and len(waits) == 1
    assert not sw.Claim(tmp_path).held and len(waits) == 1  # claimed: no retry
    assert not sw.Claim(tmp_path, probe=True).held
    assert sw.point_state(str(tmp_path)) == "running"
    claim.close()
    assert sw.point_state(str(tmp_path)) == "pending"


def test_parse_squeue_states():
    """squeue -h -r -o '%F %K %T': one line per array task; a COMPLETING task has run its
    points (finishing, not waiting), like the finished states; PENDING, RUNNING and the
    other states still to run or running are active."""
    from tissued_client import sweep as sw
    text = ("101 0 COMPLETING\n101 1 RUNNING\n101 2 PENDING\n7 N/A RUNNING\n999 0 RUNNING\n"
            "\nsqueue: a warning line\n101 3 SUSPENDED\n")
    assert sw.parse_squeue(text, ["101", "7", "55"]) == {
        "101": [(0, "COMPLETING"), (1, "RUNNING"), (2, "PENDING"), (3, "SUSPENDED")],
        "7": [(None, "RUNNING")], "55": []}
    for st in ("COMPLETING", "COMPLETED", "CANCELLED", "FAILED", "TIMEOUT", "STAGE_OUT"):
        assert not sw.squeue_active(st), st
    for st in ("PENDING", "CONFIGURING", "RUNNING", "SUSPENDED", "REQUEUED", "RESIZING"):
        assert sw.squeue_active(st), st


def fake_slurm(tmp_path):
    """sbatch and squeue stand-ins on PATH: sbatch numbers the jobs 101, 102, ...; squeue
    prints the tasks the test wrote to squeue.out ("job task state" lines) in the format
    asked. Returns (env, squeue.out path)."""
    b = tmp_path / "bin"
    b.mkdir()
    n, out = tmp_path / "jobs.n", tmp_path / "squeue.out"
    (b / "sbatch").write_text('#!/bin/sh\nn=$(cat "%s" 2>/dev/null || echo 100)\nn=$((n + 1))\n'
                              'echo $n > "%s"\necho "$n;cluster"\n' % (n, n))
    # squeue prints the fields its -o asks for (%F job, %K task, %T state) of each line
    (b / "squeue").write_text(
        "#!/usr/bin/python3\nimport sys\nfmt = sys.argv[sys.argv.index('-o') + 1]\n"
        "for line in open(%r):\n    f, k, t = line.split()\n"
        "    print(fmt.replace('%%F', f).replace('%%K', k).replace('%%T', t))\n" % str(out))
    for f in ("sbatch", "squeue"):
        os.chmod(b / f, 0o755)
    out.write_text("")
    return dict(os.environ, PATH="%s:%s" % (b, os.environ["PATH"])), out


def test_a_completing_task_is_not_queued(tmp_path):
    """A point of an array task that squeue shows COMPLETING is not queued: `status` says
    pending, `run` submits it again, `--wait` does not wait for the task (all three counted
    the task as queued before: 6 queued, nothing to submit, and a wait to the deadline)."""
    env, out = fake_slurm(tmp_path)
    spec = tiny_spec(tmp_path / "s.json")  # 6 points
    d = tmp_path / "d"
    p = sweep("run", spec, "--dir", d, "--executor", "slurm", "--per-task", "2", check=True, env=env)
    assert "6 points in 3 array tasks" in p.stdout and "submitted job 101" in p.stdout, p.stdout
    def tasks(i):  # the points of each array task of the i-th job submitted
        return json.load(open(json.load(open(d / "slurm" / "jobs.json"))[i]["tasks"]))["points"]
    n0 = len(tasks(0)[0])  # the tasks are balanced by predicted cost: 1 to 4 points
    out.write_text("101 0 COMPLETING\n101 1 RUNNING\n101 2 PENDING\n")
    st = sweep("status", spec, "--dir", d, env=env).stdout
    assert "6 points: %d queued, %d pending" % (6 - n0, n0) in st, st
    assert "slurm job 101: 1 COMPLETING, 1 RUNNING, 1 PENDING" in st, st
    p = sweep("run", spec, "--dir", d, "--executor", "slurm", check=True, env=env)
    assert "%d points in 1 array tasks" % n0 in p.stdout and "submitted job 102" in p.stdout, p.stdout
    assert tasks(1) == [tasks(0)[0]]  # the COMPLETING task's points, again
    # every task finishing: nothing is queued, and --wait returns at once (not at 60 s)
    out.write_text("101 1 COMPLETING\n101 2 COMPLETING\n102 0 COMPLETING\n")
    assert "6 points: 6 pending" in sweep("status", spec, "--dir", d, env=env).stdout
    p = sweep("run", spec, "--dir", d, "--executor", "slurm", "--wait", "60", check=True, env=env)
    assert "6 points in " in p.stdout and "submitted job 103" in p.stdout, p.stdout
    # a task still running is waited for, up to --wait
    out.write_text("103 0 RUNNING\n")
    p = sweep("run", spec, "--dir", d, "--executor", "slurm", "--wait", "2", env=env)
    assert p.returncode == 1 and "still in the queue" in p.stderr, (p.stdout, p.stderr)
