"""Ensembles in the server (issue 10): a real `tissued serve` holding R replicas.

Commands land on every replica at the same step (each replica's state equals a single-run
server with that replica's seed given the same commands, bit for bit); the stress stream's
means and standard errors are numpy's over its per-replica arrays; an instability in one
replica stops the whole ensemble at its last common good step and names the replica;
snapshot {replica}; status replicas/threads; run_until {steady: true} ends steady on a
steady scene and at its cap otherwise; reset can change R; bad input leaves the ensemble as
it was; the default scene with 64 replicas serves and streams."""
import copy
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402

OBS = ["sxx", "sxy", "syy", "sxx_aw", "sxy_aw", "syy_aw", "energy", "shape_index", "area_sum",
       "min_area", "t1_count"]


def ens_scene(replicas, **over):
    sc = copy.deepcopy(h.SMALL_SCENE)
    sc["ensemble"] = {"replicas": replicas}
    sc["observe"] = {"every": 100, "per_replica": True}
    sc["threads"] = 2
    sc.update(over)
    return sc


def seeds_of(scene):
    """Replica r's seed, as `tissued run --print-seeds` lists them."""
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(scene, f)
    try:
        out = subprocess.run([h.tissued_binary(), "run", f.name, "--print-seeds"], capture_output=True,
                             text=True, timeout=h.scaled(60))
    finally:
        os.unlink(f.name)
    assert out.returncode == 0, out.stderr
    return [json.loads(line)["seed"] for line in out.stdout.splitlines()]


def single_scene(scene, seed):
    one = copy.deepcopy(scene)
    one["ensemble"] = {"replicas": 1}
    one["tissue"]["seed"] = seed
    return one


def positions(c, r=None):
    snap = c.ok("snapshot", {} if r is None else {"replica": r})
    return snap["step"], snap["x"], snap["y"], snap["params"]


def test_status_replicas_threads():
    with h.Server(scene=ens_scene(3), args=["--paused"]) as s:
        c = s.client()
        st = c.ok("status")
        assert st["replicas"] == 3 and st["threads"] == 2, st
        assert st["steady"]["samples"] == 0 and st["steady"]["steady"] is False, st["steady"]
    with h.Server(scene=ens_scene(3), args=["--paused", "--threads", "1"]) as s:
        assert s.client().ok("status")["threads"] == 1  # the flag wins over the scene


def test_commands_on_every_replica():
    """step, set, step, protocol (a stage's set), step: every replica ends bit for bit where a
    single-run server with its seed ends after the same commands, so each command reached every
    replica at the step it reached the single run."""
    scene = ens_scene(3)
    stages = [{"for": {"steps": 40}}, {"set": {"p0": 3.8, "shear_rate": 0.0}, "for": {"steps": 1e9}}]

    def drive(c):
        c.ok("step", {"n": 137, "wait": True})
        r = c.ok("set", {"v": 0.2, "shear_rate": 2e-3})
        assert r["applied_at_step"] == 137, r
        c.ok("step", {"n": 211, "wait": True})
        r = c.ok("protocol", {"action": "replace", "stages": stages})
        assert r["loaded_at_step"] == 348, r
        c.ok("step", {"n": 100, "wait": True})

    with h.Server(scene=scene, args=["--paused"]) as s:
        c = s.client()
        drive(c)
        got = [positions(c, r) for r in range(3)]
    assert len({g[0] for g in got}) == 1 and got[0][0] == 448, [g[0] for g in got]
    assert got[0][1] != got[1][1]  # the replicas differ (their seeds do)
    for r, seed in enumerate(seeds_of(scene)):
        with h.Server(scene=single_scene(scene, seed), args=["--paused"]) as s:
            c = s.client()
            drive(c)
            want = positions(c)
        assert want[0] == got[r][0]
        assert want[1] == got[r][1] and want[2] == got[r][2], "replica %d differs from its single run" % r
        assert want[3] == got[r][3], (want[3], got[r][3])
        assert got[r][3]["p0"] == 3.8 and got[r][3]["v"] == 0.2


def test_stress_means_and_se():
    with h.Server(scene=ens_scene(4), args=["--paused"]) as s:
        c = s.client()
        sub = s.subscriber("stress")
        h.wait_subscribed(c, "stress")
        c.ok("step", {"n": 500, "wait": True})
        msgs = []
        while len(msgs) < 5:
            msgs.append(sub.recv()[1])
        for m in msgs:
            assert m["replicas"] == 4, m
            for q in OBS:
                x = np.array(m["per_replica"][q], dtype=float)
                assert x.shape == (4,), (q, x)
                assert np.isclose(m[q], x.mean(), rtol=1e-13, atol=0), (q, m[q], x.mean())
                se = x.std(ddof=1) / np.sqrt(4)
                assert np.isclose(m[q + "_se"], se, rtol=1e-10, atol=1e-300), (q, m[q + "_se"], se)
            assert len(set(m["per_replica"]["sxy"])) == 4, m["per_replica"]["sxy"]  # distinct replicas
            assert m["steady"]["since_step"] == 0, m["steady"]
        # the stream's replica values are the replicas' own: replica 2's t1_count as its snapshot says
        assert msgs[-1]["step"] == 500
        assert msgs[-1]["per_replica"]["t1_count"][2] == c.ok("snapshot", {"replica": 2, "arrays": False})["t1_count"]


# A scene whose replicas blow up at seed-dependent steps (tests/ensemble/test_ensemble.c's).
UNSTABLE = {"tissue": {"cells": 16, "seed": 8, "prepare": {"time": 1.0, "relax_time": 0.5}},
            "dynamics": {"v": 0.3, "dt": 0.1}, "protocol": [{"for": {"steps": 1e9}}],
            "observe": {"every": 100}, "ensemble": {"replicas": 4}, "threads": 2}


def failing_step(scene):
    """The step a single run fails at (None: it does not within 3000 steps)."""
    one = copy.deepcopy(scene)
    one["protocol"] = [{"for": {"steps": 3000}}]
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(one, f)
    try:
        out = subprocess.run([h.tissued_binary(), "run", f.name, "-q"], capture_output=True, text=True,
                             timeout=h.scaled(60))
    finally:
        os.unlink(f.name)
    if out.returncode == 0:
        return None
    m = re.search(r"step (\d+):", out.stderr)
    assert out.returncode == 3 and m, (out.returncode, out.stderr)
    return int(m.group(1))


def test_instability_in_one_replica():
    fails = [failing_step(single_scene(UNSTABLE, seed)) for seed in seeds_of(UNSTABLE)]
    known = [(f, r) for r, f in enumerate(fails) if f is not None]
    assert known and (len(known) < len(fails) or len({f for f, _ in known}) > 1), \
        "the scene no longer fails at seed-dependent steps: %s" % fails
    first, worst = min(known)
    with h.Server(scene=UNSTABLE, args=["--paused"]) as s:
        c = s.client()
        ev = s.subscriber("event")
        h.wait_subscribed(c, "event")
        e = c.error("step", {"n": 3000, "wait": True}, code=-32000, timeout=60)
        assert e["message"].startswith("replica %d: step %d:" % (worst, first)), (e, fails)
        _, msg, _ = ev.recv_until(lambda t, m, f: m["type"] == "instability", timeout=10)
        assert msg["data"]["replica"] == worst and msg["step"] == first - 1, msg
        st = c.ok("status")
        assert st["unstable"] and st["state"] == "paused" and st["pause_reason"] == "instability", st
        assert st["step"] == first - 1 and st["last_error"].startswith("replica %d:" % worst), st
        # every replica at the last common good step; they go on once the cause is removed
        assert [c.ok("snapshot", {"replica": r, "arrays": False})["step"] for r in range(4)] == [first - 1] * 4
        c.ok("set", {"dt": 0.01})
        r = c.ok("step", {"n": 50, "wait": True})
        assert r["step"] == first + 49
        assert not c.ok("status")["unstable"]


def test_snapshot_replica():
    with h.Server(scene=ens_scene(3), args=["--paused"]) as s:
        c = s.client()
        c.ok("step", {"n": 20, "wait": True})
        snaps = [c.ok("snapshot", {"replica": r}) for r in range(3)]
        assert [x["replica"] for x in snaps] == [0, 1, 2] and all(x["replicas"] == 3 for x in snaps)
        assert snaps[0]["x"] == c.ok("snapshot")["x"]  # default: replica 0
        assert snaps[0]["x"] != snaps[1]["x"] != snaps[2]["x"]
        e = c.error("snapshot", {"replica": 3}, code=-32602)
        assert "out of range" in e["message"] and "0 to 2" in e["message"], e
        assert e["data"]["param"] == "replica"
        e = c.error("snapshot", {"replica": -1}, code=-32602)
        assert "replica" in e["message"], e
        sub = s.subscriber("snapshot")
        h.wait_subscribed(c, "snapshot")
        c.ok("stream", {"topic": "snapshot", "every_steps": 10})
        c.ok("step", {"n": 10, "wait": True})
        _, hdr, frames = sub.recv()
        assert hdr["replica"] == 0 and hdr["replicas"] == 3 and len(frames) == 11
        # the stream shows the replica asked for: its positions are that replica's snapshot's
        r = c.ok("stream", {"topic": "snapshot", "replica": 2})
        assert r["topics"]["snapshot"]["replica"] == 2, r
        e = c.error("stream", {"topic": "snapshot", "replica": 3}, code=-32602)
        assert "0 to 2" in e["message"], e
        e = c.error("stream", {"topic": "stress", "replica": 1}, code=-32602)
        assert "snapshot topic" in e["message"], e
        c.ok("step", {"n": 10, "wait": True})
        _, hdr, frames = sub.recv()
        xy = np.frombuffer(frames[0], dtype="<f8").reshape(-1, 2)
        snap = c.ok("snapshot", {"replica": 2})
        assert hdr["replica"] == 2 and hdr["step"] == snap["step"] == 40, hdr
        assert list(xy[:, 0]) == snap["x"] and list(xy[:, 1]) == snap["y"]
        c.ok("reset", {"scene": ens_scene(2)}, timeout=60)  # fewer replicas: back to 0
        assert c.ok("stream", {"topic": "snapshot"})["topics"]["snapshot"]["replica"] == 0
        assert c.ok("status")["step"] == 0


# A small sheared tissue: its stress creeps up from ~0.05 near strain 1 to ~0.095 by strain 10
# (the estimate must not stop on the way); the minimum strain (1) takes 10^4 steps.
STEADY = {"tissue": {"cells": 16, "seed": 5, "prepare": {"time": 1.0, "relax_time": 0.5}},
          "dynamics": {"v": 0.05, "shear_rate": 0.01}, "protocol": [{"for": {"time": 1e9}}],
          "observe": {"every": 20}, "ensemble": {"replicas": 4}, "threads": 2}


def test_run_until_steady():
    with h.Server(scene=STEADY, args=["--paused"]) as s:
        c = s.client()
        # capped before the minimum strain: stops at the cap, not steady
        r = c.ok("run_until", {"steady": True, "strain": 0.5, "wait": True}, timeout=120)
        assert r["until_steady"] and not r["steady_reached"] and r["kind"] == "strain", r
        assert abs(r["strain"] - 0.5) < 1e-9 and not r["steady"]["steady"], r
        assert "not yet strain 1" in r["steady"]["reason"], r["steady"]
        # the same goal with room: ends steady, before the cap
        r = c.ok("run_until", {"steady": True, "strain": 60, "wait": True}, timeout=300)
        assert r["steady_reached"] and r["steady"]["steady"], r
        assert r["strain"] < 60 and r["strain"] >= 1.0, r
        est = r["steady"]
        assert est["since_step"] == 0 and est["blocks"] >= 10, est
        # where it was reached: this sample (the goal stops at the first steady one)
        assert est["steady_now"] and est["reached_step"] == r["step"], (r["step"], est)
        assert est["reached_strain"] == r["strain"] and est["reached_strain"] >= 1.0, est
        assert est["sxy_err"] > 0 and abs(est["drift"]) <= 2 * est["drift_err"] + 0.02 * abs(est["sxy_mean"]) + 1e-12
        # steady means it stays: strain 8 later the estimate (same parameters, a later window)
        # agrees with the mean it stopped at
        c.ok("run_until", {"strain": r["strain"] + 8, "wait": True}, timeout=300)
        later = c.ok("status")["steady"]
        assert later["since_step"] == 0 and later["samples"] > est["samples"], later
        # sticky: still steady since the same sample, whatever the latest window says
        assert later["steady"] and later["reached_step"] == est["reached_step"], (est, later)
        tol = 3 * np.hypot(est["sxy_err"], later["sxy_err"]) + 0.02 * abs(est["sxy_mean"])
        assert abs(later["sxy_mean"] - est["sxy_mean"]) <= tol, (est, later)
        st = c.ok("status")
        assert st["state"] == "paused" and st["pause_reason"] == "goal" and st["steady"]["steady"], st
        # a stage entered with the same parameters re-arms the flag and keeps the samples
        n = later["samples"]
        c.ok("protocol", {"action": "replace", "stages": [{"for": {"strain": 0.5}}, {"for": {"time": 1e9}}]})
        st = c.ok("status")["steady"]
        assert not st["steady"] and st["reached_step"] is None and st["reached_strain"] is None, st
        assert st["since_step"] == 0 and st["samples"] == n, st
        # ... and it is earned again at a sample after the stage began (stage 1 here)
        start = c.ok("status")
        r = c.ok("run_until", {"strain": start["strain"] + 0.7, "wait": True}, timeout=300)
        st = c.ok("status")
        assert st["protocol"]["stage"] == 1 and st["steady"]["since_step"] == 0, st
        entered = st["protocol"]["stage_start_step"]
        assert entered > start["step"], (start, st)
        assert st["steady"]["reached_step"] is None or st["steady"]["reached_step"] > entered, (entered, st)
        # a parameter change starts the estimate over: the next steady goal runs again
        r = c.ok("set", {"shear_rate": 0.02})
        st = c.ok("status")["steady"]
        assert st["since_step"] == r["applied_at_step"] and st["samples"] == 0 and not st["steady"], st
        assert not st["steady_now"] and st["reached_step"] is None, st
        g = c.ok("run_until", {"steady": True, "steps": r["applied_at_step"] + 100})
        assert g["goal"]["until_steady"] and not g["reached"], g
        e = c.error("run_until", {"steady": True}, code=-32602)
        assert "needs a cap" in e["message"], e


def test_steady_minimums_from_the_scene():
    """observe.steady's minimums (docs/SCENE.md) are the estimate's: min_strain under shear,
    min_time at rest, min_blocks in the reason; a reset's scene brings its own; the run ends
    steady only past the scene's min_strain."""
    sc = copy.deepcopy(STEADY)
    sc["observe"] = {"every": 20, "steady": {"min_strain": 0.25, "min_time": 7, "min_blocks": 6}}
    with h.Server(scene=sc, args=["--paused"]) as s:
        c = s.client()
        st = c.ok("status")["steady"]
        assert st["min_strain"] == 0.25 and st["min_time"] == 0, st
        assert "of 6 blocks" in st["reason"], st
        r = c.ok("run_until", {"steady": True, "strain": 60, "wait": True}, timeout=300)
        assert r["steady_reached"] and r["strain"] >= 0.25, r
        c.ok("set", {"shear_rate": 0})
        st = c.ok("status")["steady"]
        assert st["min_strain"] == 0 and st["min_time"] == 7, st
        sc2 = ens_scene(2)
        sc2["observe"]["steady"] = {"min_strain": 4}
        c.ok("reset", {"scene": sc2}, timeout=60)
        st = c.ok("status")["steady"]
        assert st["min_strain"] == 4 and "of 10 blocks" in st["reason"], st
        e = c.error("reset", {"scene": dict(sc2, observe={"steady": {"min_blocks": 2}})}, code=-32004)
        assert "observe.steady.min_blocks: must be in [4, 1000]" in e["message"], e
        assert c.ok("status")["steady"]["min_strain"] == 4


def test_reset_changes_replicas_and_bad_input():
    with h.Server(scene=ens_scene(3), args=["--paused"]) as s:
        c = s.client()
        c.ok("step", {"n": 30, "wait": True})
        for bad, why in [(0, "ensemble.replicas"), (-2, "ensemble.replicas"), (2.5, "ensemble.replicas"),
                         (10 ** 6, "this machine has")]:
            sc = ens_scene(bad, tissue={"cells": 10000, "seed": 1}) if why == "this machine has" else ens_scene(bad)
            e = c.error("reset", {"scene": sc}, code=-32004)
            assert why in e["message"], (bad, e)
            st = c.ok("status")
            assert st["replicas"] == 3 and st["step"] == 30, st  # untouched
        r = c.ok("reset", {"scene": ens_scene(2)}, timeout=60)
        assert r["replicas"] == 2 and r["step"] == 0, r
        st = c.ok("status")
        assert st["replicas"] == 2 and st["steady"]["samples"] == 0
        sub = s.subscriber("stress")
        h.wait_subscribed(c, "stress")
        c.ok("step", {"n": 100, "wait": True})
        m = sub.recv()[1]
        assert m["replicas"] == 2 and len(m["per_replica"]["sxy"]) == 2, m


def test_record_checkpoint_restore():
    """record holds every replica (the stream's per-replica sxy, sample for sample); a checkpoint
    of R = 3 restores every replica, and the ensemble then continues bit for bit."""
    import h5py
    data = tempfile.mkdtemp(prefix="tdens-")
    try:
        with h.Server(scene=ens_scene(3), args=["--paused", "--data-dir", data]) as s:
            c = s.client()
            sub = s.subscriber("stress")
            h.wait_subscribed(c, "stress")
            c.ok("record", {"action": "start", "file": "ens.h5", "every": 100})
            c.ok("step", {"n": 300, "wait": True})
            streamed = [sub.recv()[1] for _ in range(3)]
            c.ok("checkpoint", {"file": "ens.ckpt.h5"})
            r = c.ok("record", {"action": "stop"})
            assert r["samples"] == 4, r  # steps 0, 100, 200, 300
            c.ok("step", {"n": 150, "wait": True})
            after = [positions(c, k) for k in range(3)]
            r = c.ok("restore", {"file": "ens.ckpt.h5"})
            assert r["step"] == 300 and c.ok("status")["replicas"] == 3, r
            c.ok("step", {"n": 150, "wait": True})
            again = [positions(c, k) for k in range(3)]
            assert again == after, "the restored ensemble did not continue bit for bit"
            # a checkpoint of another R restores that R
            c.ok("reset", {"scene": ens_scene(2)}, timeout=60)
            c.ok("restore", {"file": "ens.ckpt.h5"})
            assert c.ok("status")["replicas"] == 3
        with h5py.File(os.path.join(data, "ens.h5"), "r") as f:
            assert int(f["provenance"].attrs["replicas"]) == 3
            g = f["observables/stress_xy"]
            rec = g["replicas"][()]
            assert rec.shape == (4, 3), rec.shape
            for m in streamed:
                k = list(g["step"][()]).index(m["step"])
                assert list(rec[k]) == m["per_replica"]["sxy"], (rec[k], m["per_replica"]["sxy"])
                assert g["value"][k] == m["sxy"] and g["se"][k] == m["sxy_se"]
    finally:
        shutil.rmtree(data, ignore_errors=True)


def test_default_scene_64_replicas():
    """The brief's "done when": the default scene with 64 replicas serves and streams means with
    their errors (and nothing per replica unless asked)."""
    scene = {"ensemble": {"replicas": 64}, "threads": 2}
    with h.Server(scene=scene) as s:
        c = s.client()
        st = c.ok("status", timeout=10)
        assert st["replicas"] == 64 and st["fixed"]["n_cells"] == 100, st
        sub = s.subscriber("stress")
        h.wait_subscribed(c, "stress")
        _, m, _ = sub.recv(timeout=120)
        assert m["replicas"] == 64 and "per_replica" not in m, m
        assert all(m[q + "_se"] >= 0 for q in OBS) and m["sxy_se"] > 0, m
        assert "steady" in m and m["steady"]["min_strain"] == 1
        c.ok("shutdown")
        assert s.wait(30) == 0


if __name__ == "__main__":
    h.run_tests([test_status_replicas_threads, test_commands_on_every_replica, test_stress_means_and_se,
                 test_instability_in_one_replica, test_snapshot_replica, test_run_until_steady,
                 test_steady_minimums_from_the_scene,
                 test_reset_changes_replicas_and_bad_input, test_record_checkpoint_restore,
                 test_default_scene_64_replicas])
