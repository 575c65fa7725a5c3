"""HDF5 reading (tissued_client.h5) against files written by the real `tissued run`."""
import json
import os
import subprocess

import numpy as np
import pytest

from tdserver import find_tissued
from tissued_client import Snapshot
from tissued_client.h5 import Recording, read_checkpoint, read_snapshot

SCENE = {"name": "h5-client-test",
         "tissue": {"cells": 36, "seed": 4, "prepare": {"time": 1.0, "relax_time": 0.5}},
         "dynamics": {"shear_rate": 2e-3, "v": 0.3},
         "protocol": [{"for": {"steps": 1500}}, {"set": {"v": 0.1}, "for": {"steps": 1500}}],
         "observe": {"every": 50, "snapshot_every": 500}}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("h5")
    scene = d / "scene.json"
    scene.write_text(json.dumps(SCENE))
    rec, ck = d / "run.h5", d / "ck.h5"
    p = subprocess.run([find_tissued(), "run", str(scene), "--out", str(rec), "--checkpoint", str(ck),
                        "--quiet"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    samples = [json.loads(l) for l in p.stdout.splitlines()]
    return rec, ck, samples


def test_observables_match_the_run(files):
    rec, _, samples = files
    with Recording(str(rec)) as r:
        obs = r.observables()
        assert r.scene["name"] == "h5-client-test"
        assert r.parameters["n_cells"] == 36
        log = r.parameter_log
        assert log[0]["source"] == "start" and any(row["v"] == 0.1 for row in log)
    by_step = {s["step"]: s for s in samples}
    common = [i for i, st in enumerate(obs["step"]) if int(st) in by_step]
    assert len(common) >= 50
    for i in common:
        s = by_step[int(obs["step"][i])]
        # tissued run's JSON prints 15 significant digits (cJSON), so compare to ~1e-14
        assert obs["sxy"][i] == pytest.approx(s["sxy"], rel=1e-13, abs=1e-300)
        assert obs["strain"][i] == pytest.approx(s["strain"], rel=1e-13)
        assert obs["t1_count"][i] == s["t1_count"]


def test_snapshots_are_snapshot_objects(files):
    rec, _, _ = files
    with Recording(str(rec)) as r:
        n = r.n_frames
        assert n >= 7  # steps 0, 500, ..., 3000
        snaps = list(r.snapshots())
        t = r.f["tissue"]
        k = n - 1
        e0, ne = int(t["edges/start"][k]), int(t["edges/count"][k])
        file_edges = t["edges/vertices"][e0:e0 + ne]
        file_tension = t["edges/tension"][e0:e0 + ne]
    assert len(snaps) == n and all(isinstance(s, Snapshot) and s.source == "hdf5" for s in snaps)
    assert [s.step for s in snaps] == sorted(s.step for s in snaps)
    last = snaps[-1]
    assert last.step == 3000 and last.n_cells == 36 and last.params["v"] == 0.1
    polys = last.polygons()
    areas = [0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]) for p in polys]
    assert np.allclose(areas, last.area) and sum(areas) == pytest.approx(last.Lx * last.Ly)
    # our edge list and tensions equal the ones the HDF5 layer stored
    pairs, _, tension = last.edges()
    fe = np.sort(file_edges, axis=1)
    order = np.lexsort((fe[:, 1], fe[:, 0]))
    assert np.array_equal(pairs, fe[order]) and np.allclose(tension, file_tension[order])
    assert read_snapshot(str(rec)).step == 3000
    assert read_snapshot(str(rec), 0).step == snaps[0].step
    with pytest.raises(IndexError):
        read_snapshot(str(rec), 99)


def test_checkpoint_equals_last_frame(files):
    rec, ck, _ = files
    c = read_checkpoint(str(ck))
    s = read_snapshot(str(rec))
    assert c.step == s.step and c.n_cells == s.n_cells
    assert np.array_equal(c.positions, s.positions)
    for name in ("area", "perimeter", "P0", "tension", "pressure", "A0"):
        assert np.allclose(getattr(c, name), getattr(s, name)), name
    assert c.offset == pytest.approx(s.offset)


def test_wrong_files_refused(files, tmp_path):
    rec, ck, _ = files
    with pytest.raises(ValueError):
        Recording(str(ck))
    with pytest.raises(ValueError):
        read_checkpoint(str(rec))
    bad = tmp_path / "not.h5"
    bad.write_text("hello")
    with pytest.raises(OSError):
        Recording(str(bad))


def test_follow_a_live_server_recording(tmp_path):
    """A recording the server is still writing opens (SWMR) and grows after refresh()."""
    import time
    from tdserver import Server
    from tissued_client import Client
    with Server(cells=16, every=10) as srv, Client(srv.control, timeout=5) as c:
        c.pause()
        c.record_start("live.h5", every=10, snapshot_every=100)
        c.step(n=300, wait=True)
        path = os.path.join(srv.dir, "live.h5")
        with Recording(path) as rec:
            n0, f0 = len(rec.observables()["step"]), rec.n_frames
            assert n0 >= 1 and f0 >= 1
            c.step(n=2000, wait=True)
            t_end = time.time() + 10
            while time.time() < t_end:  # the writer flushes every 100 samples or 1 s
                rec.refresh()
                if rec.n_frames > f0 and len(rec.observables()["step"]) > n0:
                    break
                time.sleep(0.2)
            assert rec.n_frames > f0 and len(rec.observables()["step"]) > n0
            assert rec.snapshot(-1).n_cells == 16
        c.record_stop()
