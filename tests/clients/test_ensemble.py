"""The clients over ensembles (issue 10): tissued_client.ensemble reading `tissued run`'s
ensemble output and the stream's format (ENSEMBLE.md), load_run/plot_runs with the band,
flow_curve pooling an ensemble's replicas as it pools seeds. Real `tissued run` processes;
the live-server ensemble tests are at the end."""
import csv
import json
import math
import subprocess

import numpy as np
import pytest

from tdserver import find_tissued, run_script, small_scene
from tissued_client.ensemble import (OBSERVABLES, Series, format_mean_se, mean_se, per_replica,
                                     replica_seed, split_run, standard_error)
from tissued_client.local import run_scene


def ensemble_scene(R, per_replica=True, steps=200, every=50, seed=3):
    sc = small_scene(seed=seed, every=every, steps=steps)
    sc["ensemble"] = {"replicas": R}
    sc["observe"]["per_replica"] = per_replica
    return sc


@pytest.fixture(scope="module")
def run3():
    return run_scene(ensemble_scene(3))


def test_run_output_means_and_errors_are_numpys_over_the_replicas(run3):
    s = Series.from_samples(run3)
    assert s.replicas == 3 and s.n == 5  # steps 0, 50, ..., 200
    for k in OBSERVABLES:
        pr = s.per_replica[k]
        assert pr.shape == (5, 3)
        np.testing.assert_allclose(s.mean[k], pr.mean(axis=1), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(s.se[k], [standard_error(row) for row in pr], rtol=1e-9, atol=1e-15)
    # the band is mean -+ se; a replica's series is its column
    lo, hi = s.band("sxy")
    np.testing.assert_allclose(hi - lo, 2 * s.se["sxy"])
    np.testing.assert_array_equal(s.replica_series(1), s.per_replica["sxy"][:, 1])
    m, se = mean_se(s.samples[-1], "sxy")
    assert se == s.se["sxy"][-1] and m == s.mean["sxy"][-1]
    assert format_mean_se(0.0123456, 0.00056) == "0.01235 \u00b1 0.00056"


def test_replica_r_is_the_single_run_with_its_seed(run3):
    """Replica 2's lines are bit for bit `tissued run` with replica_seed(3, 2) (docs/SCENE.md);
    replica_seed is the server's rule (tissued run --print-seeds)."""
    p = subprocess.run([find_tissued(), "run", "--print-seeds", "-"], input=json.dumps(ensemble_scene(3)),
                       capture_output=True, text=True, check=True)
    seeds = [json.loads(line)["seed"] for line in p.stdout.splitlines()]
    assert seeds == [replica_seed(3, r) for r in range(3)] and seeds[0] == 3
    single = run_scene(small_scene(seed=seeds[2], every=50, steps=200))
    _, reps = split_run(run3)
    strip = lambda rows, key: [{k: v for k, v in x.items() if k != key} for x in rows]  # noqa: E731
    assert strip(reps[2], "replica") == strip(single, "replicas")  # the same numbers, exactly


def test_a_single_tissue_has_no_errors():
    out = run_scene(small_scene(every=50, steps=100))
    s = Series.from_samples(out)
    assert s.replicas == 1 and all(k + "_se" not in out[0] for k in OBSERVABLES)
    assert np.all(np.isnan(s.se["sxy"])) and s.band() is None and s.per_replica["sxy"] is None
    assert mean_se(out[0], "sxy")[1] is None and format_mean_se(0.5, None) == "0.5"


def test_stream_messages_with_per_replica_arrays():
    """The stress stream's documented form (ENSEMBLE.md): means, _se, replicas, and
    "per_replica": {name: [R]}; event messages in the same list are ignored."""
    msgs = []
    rng = np.random.default_rng(1)
    for i in range(4):
        vals = {k: rng.normal(size=2) for k in OBSERVABLES}
        m = {"topic": "stress", "seq": i + 1, "step": 10 * i, "time": 0.1 * i, "strain": 1e-4 * i,
             "shear_rate": 1e-3, "v": 0.1, "p0": 3.9, "replicas": 2}
        for k, v in vals.items():
            m[k], m[k + "_se"] = float(v.mean()), standard_error(v)
        m["per_replica"] = {k: v.tolist() for k, v in vals.items()}
        msgs.append(m)
    msgs.insert(2, {"topic": "event", "type": "params_changed", "step": 15})
    s = Series.from_samples(msgs)
    assert s.n == 4 and s.replicas == 2 and s.per_replica["t1_count"].shape == (4, 2)
    np.testing.assert_allclose(s.per_replica["sxy"].mean(axis=1), s.mean["sxy"])
    np.testing.assert_array_equal(per_replica(msgs[0], "energy"), msgs[0]["per_replica"]["energy"])
    assert per_replica({"sxy": 1.0}, "sxy") is None


def test_load_run_takes_the_ensemble_lines_and_plots_the_band(run3, tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.collections import PolyCollection
    from tissued_client.plot import load_run, plot_runs
    path = tmp_path / "ens.jsonl"
    path.write_text("".join(json.dumps(x) + "\n" for x in run3))
    r = load_run(str(path))
    assert len(r.series["step"]) == 5 and "sxy_se" in r.series  # not the 15 per-replica lines
    np.testing.assert_array_equal(r.series["sxy"], Series.from_samples(run3).mean["sxy"])
    fig = plot_runs([r])
    assert any(isinstance(c, PolyCollection) for c in fig.axes[0].collections)


def test_flow_curve_pools_an_ensembles_replicas_as_it_pools_seeds(tmp_path):
    """--replicas 2 on seed 1 is the same two tissues as --seeds 1,S (S replica 1's seed):
    the same points, numbers and errors (pool_means over the runs)."""
    s1 = replica_seed(1, 1)
    out = {}
    for name, extra in (("ens", ["--replicas", "2"]), ("seeds", ["--seeds", "1,%d" % s1])):
        prefix = tmp_path / name
        p = run_script("flow_curve", "--quick", "-o", prefix, "--quiet", "--jobs", "2", *extra, timeout=120)
        assert p.returncode == 0, p.stderr
        out[name] = list(csv.DictReader(open(str(prefix) + ".csv")))
    assert len(out["ens"]) == 3
    for a, b in zip(out["ens"], out["seeds"]):
        assert int(a["n_runs"]) == int(b["n_runs"]) == 2 and a["replicas"] == "2"
        for k in ("rate", "sxy_mean", "sxy_err", "steady", "n_samples", "t1_per_strain"):
            assert a[k] == b[k], k
    j = json.load(open(str(tmp_path / "ens.json")))
    assert j["settings"]["replica_seeds"] == {"1": [1, s1]}
    assert math.isfinite(float(out["ens"][0]["sxy_err"]))


def fake_ensemble_stream(messages):
    """An XPUB on a free 127.0.0.1 port that publishes `messages` (stress dicts) once a
    subscriber has subscribed: the stream format of ENSEMBLE.md, for a client to parse.
    Returns (endpoint, thread); the thread ends after publishing (or 30 s without one)."""
    import threading
    import zmq
    ctx = zmq.Context.instance()
    pub = ctx.socket(zmq.XPUB)
    pub.setsockopt(zmq.LINGER, 1000)
    pub.bind("tcp://127.0.0.1:*")
    ep = pub.getsockopt_string(zmq.LAST_ENDPOINT)

    def serve():
        try:
            if pub.poll(30000):
                pub.recv()  # the subscription
                for i, m in enumerate(messages):
                    pub.send_multipart([b"stress", json.dumps(dict(m, topic="stress", seq=i + 1)).encode()])
        finally:
            pub.close()
    t = threading.Thread(target=serve)
    t.start()
    return ep, t


def ensemble_message(i, R=4):
    vals = np.array([0.01 + 0.001 * r for r in range(R)])
    m = {"step": 100 * i, "time": i, "strain": 1e-3 * i, "stage": 0, "shear_rate": 1e-3, "v": 0.1, "p0": 3.9,
         "sxx": 0.02, "syy": 0.01, "t1_count": 2.5, "sxy": float(vals.mean()), "sxy_se": standard_error(vals),
         "sxx_se": 1e-4, "syy_se": 2e-4, "replicas": R, "per_replica": {"sxy": vals.tolist()},
         "steady": {"since_step": 0, "since_strain": 0.0, "blocks": 12, "sxy_mean": 0.0115, "sxy_err": 0.0003,
                    "steady": True}}
    return m


def test_tissuectl_watch_shows_mean_and_error_of_an_ensemble():
    import os
    ep, t = fake_ensemble_stream([ensemble_message(i) for i in range(40)])
    try:
        p = subprocess.run([os.environ.get("TISSUECTL", "tissuectl"), "--endpoint", "tcp://127.0.0.1:1",
                            "--stream-endpoint", ep, "watch", "stress", "--count", "40", "--seconds", "20"],
                           capture_output=True, text=True, timeout=30)
    finally:
        t.join()
    assert p.returncode == 0, p.stderr
    last = [line for line in p.stdout.splitlines() if line.startswith("step ")][-1]
    se = standard_error([0.01, 0.011, 0.012, 0.013])
    assert "replicas 4 " in last and ("sxy +0.0115 \u00b1 %.2g " % se) in last, last
    assert "sxx +0.02 \u00b1 0.0001 " in last


# ---- a live server running an ensemble (tissued serve with "ensemble": {"replicas": 3}) ----

@pytest.fixture(scope="module")
def ens_server():
    from tdserver import Server
    sc = ensemble_scene(3, steps=10 ** 9, every=20)
    srv = Server(scene=sc)
    srv.start()
    try:
        yield srv
    finally:
        srv.stop()


def test_live_stream_carries_means_errors_and_replicas(ens_server):
    from tissued_client import Client
    with Client(ens_server.control, timeout=10) as c:
        st = c.status()
        assert st["replicas"] == 3 and st["state"] == "running"
        with c.subscribe("stress", timeout=10) as sub:
            msgs = sub.collect(n=20)
    s = Series.from_samples(msgs)
    assert s.n == 20 and s.replicas == 3
    np.testing.assert_allclose(s.mean["sxy"], s.per_replica["sxy"].mean(axis=1), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(s.se["sxy"], [standard_error(r) for r in s.per_replica["sxy"]], rtol=1e-9)
    assert "steady" in msgs[-1]  # the server's steady-state estimate rides along


def test_live_snapshot_of_a_replica_and_run_until_steady(ens_server):
    from tissued_client import Client, InvalidParams
    with Client(ens_server.control, timeout=30) as c:
        c.pause()
        a, b = c.snapshot(replica=0), c.snapshot(replica=2)
        assert a.step == b.step and not np.array_equal(a.positions, b.positions)
        with pytest.raises(InvalidParams):
            c.snapshot(replica=3)
        st = c.status()
        cap = st["strain"] + 0.02
        r = c.run_until(steady=True, strain=cap, wait=True)
        after = c.status()
        assert after["state"] == "paused"
        # stopped because the estimate said steady, or at the cap
        assert after["steady"]["steady"] or after["strain"] == pytest.approx(cap, abs=2e-5), (r, after["steady"])
        c.resume()


def test_live_tissuectl_watch_monitor_and_step_shear(ens_server, tmp_path):
    import os
    p = subprocess.run([os.environ.get("TISSUECTL", "tissuectl"), "--endpoint", ens_server.control,
                        "watch", "stress", "--count", "20", "--seconds", "20"],
                       capture_output=True, text=True, timeout=30)
    assert p.returncode == 0, p.stderr
    last = [line for line in p.stdout.splitlines() if line.startswith("step ")][-1]
    assert "replicas 3 " in last and last.count("\u00b1") == 3, last
    p = subprocess.run([os.environ.get("TISSUECTL", "tissuectl"), "--endpoint", ens_server.control, "status"],
                       capture_output=True, text=True, timeout=30)
    assert p.returncode == 0, p.stderr
    assert "ensemble    3 replicas on " in p.stdout and "\nsteady      " in p.stdout, p.stdout
    data = tmp_path / "mon.csv"
    p = run_script("monitor", "-e", ens_server.control, "--png", tmp_path / "mon.png", "--seconds", "2",
                   "--refresh", "0.5", "--data", data, "--quiet", timeout=60)
    assert p.returncode == 0, p.stderr
    rows = list(csv.DictReader(open(data)))
    assert rows and all(r["replicas"] == "3" and float(r["sxy_se"]) > 0 for r in rows)


def test_step_shear_averages_an_ensemble_with_its_band(tmp_path):
    prefix = tmp_path / "ss"
    p = run_script("step_shear", "--serve", "--quick", "--no-down", "--replicas", "3", "-o", prefix, "--quiet",
                   timeout=120)
    assert p.returncode == 0, p.stderr
    s = json.load(open(str(prefix) + ".json"))
    assert s["replicas"] == 3 and "mean of 3 replicas" in p.stdout
    rows = list(csv.DictReader(open(str(prefix) + ".csv")))
    assert rows and all(float(r["sxy_se"]) >= 0 for r in rows) and any(float(r["sxy_se"]) > 0 for r in rows)


def test_an_ensembles_recording_plots_with_its_band(tmp_path):
    """tissued run --out of 3 replicas (e6's layout): load_run gives the means and their
    _se, plot_runs the band; the same means as the run's own sample lines."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.collections import PolyCollection
    from tissued_client.plot import load_run, plot_runs
    scene = ensemble_scene(3)
    out = tmp_path / "r3.h5"
    p = subprocess.run([find_tissued(), "run", "--quiet", "--out", str(out), "-"], input=json.dumps(scene),
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    lines = Series.from_samples([json.loads(x) for x in p.stdout.splitlines()])
    r = load_run(str(out))
    np.testing.assert_array_equal(r.series["sxy"], lines.mean["sxy"])
    np.testing.assert_allclose(r.series["sxy_se"], lines.se["sxy"], rtol=1e-12)
    assert any(isinstance(c, PolyCollection) for c in plot_runs([r]).axes[0].collections)
