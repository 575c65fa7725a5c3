"""The experiment scripts (clients/step_shear, flow_curve, monitor, render) in short
modes against a real server: each produces its data and a PNG of the expected size."""
import csv
import json
import os
import subprocess

import numpy as np
import pytest

from tdserver import ROOT, find_tissued, run_script
from tissued_client import Client
from tissued_client.analysis import block_average, log_slopes, onsets

CLIENTS = os.path.join(ROOT, "clients")
PY = "/usr/bin/python3"


def script(name, *args, timeout=60):
    return run_script(name, *args, timeout=timeout)


def png_shape(path):
    import matplotlib.image as mpimg
    img = mpimg.imread(str(path))
    return img.shape[1], img.shape[0], img


@pytest.mark.parametrize("name", ["step_shear", "flow_curve", "monitor", "render"])
def test_help(name):
    p = script(name, "--help")
    assert p.returncode == 0 and p.stdout.startswith("usage: " + name)
    assert "--endpoint" in p.stdout


def test_analysis_helpers():
    rng = np.random.default_rng(1)
    x = 2.0 + rng.normal(size=10000)
    m, e, nb = block_average(x, 10)
    assert nb == 10 and abs(m - 2.0) < 0.05 and 0.002 < e < 0.03
    rates = np.geomspace(1e-5, 1e-3, 9)
    mid, G = log_slopes(rates, 3.0 * rates ** 0.7)
    assert np.allclose(G, 0.7) and len(mid) == 8
    # Newtonian, a jump (thickening), then thinning
    sigma = np.r_[rates[:4], rates[4:] * 10 * (rates[4:] / rates[4]) ** -0.5]
    mid, G = log_slopes(rates, sigma)
    on = onsets(mid, G, 0.2, 0.1)
    assert on["thickening"] and on["rate_thick"] == pytest.approx(np.sqrt(rates[3] * rates[4]))
    assert on["rate_thin"] == pytest.approx(np.sqrt(rates[4] * rates[5]))
    flat = onsets(*log_slopes(rates, rates), 0.2, 0.1)
    assert flat["rate_thick"] is None and flat["rate_thin"] is None and not flat["thickening"]


def test_render_live_png_and_svg(server, tmp_path):
    with Client(server.control, timeout=5) as c:
        c.resume()
        n_cells = c.status()["fixed"]["n_cells"]
    out = tmp_path / "t.png"
    p = script("render", "-e", server.control, "-o", out, "--size", "640x480", "--json")
    assert p.returncode == 0, p.stderr
    info = json.loads(p.stdout)
    assert info["n_polygons"] == n_cells == 16 and info["n_drawn"] == 16
    w, h, img = png_shape(out)
    assert (w, h) == (640, 480)
    rgb = img[..., :3]
    assert rgb.std() > 0.05  # not blank
    # both cell-type colours fill a good part of the picture
    from matplotlib.colors import to_rgb
    from tissued_client.draw import TYPE_COLOURS
    for col in TYPE_COLOURS:
        frac = np.mean(np.all(np.abs(rgb - np.array(to_rgb(col))) < 0.02, axis=-1))
        assert frac > 0.05, col
    svg = tmp_path / "t.svg"
    p = script("render", "-e", server.control, "-o", svg, "--color", "shape")
    assert p.returncode == 0, p.stderr
    text = svg.read_text()
    assert text.count('id="cell-') == n_cells and text.count('id="edges-') == n_cells


def test_render_from_files(server, tmp_path):
    snap = tmp_path / "snap.json"
    with Client(server.control, timeout=5) as c:
        snap.write_text(json.dumps(c.snapshot(raw=True)))
    out = tmp_path / "tiled.png"
    p = script("render", "--snapshot", snap, "--tile", "-o", out, "--json")
    assert p.returncode == 0, p.stderr
    info = json.loads(p.stdout)
    assert info["n_polygons"] == 16 and info["n_drawn"] == 16 * 9
    # default size: 800 wide, as high as the (non-square) box needs
    assert png_shape(out)[:2] == (800, info["height"]) and 600 < info["height"] < 800
    # an HDF5 recording
    scene = tmp_path / "s.json"
    scene.write_text(json.dumps({"tissue": {"cells": 36, "prepare": {"time": 0.5, "relax_time": 0}},
                                 "protocol": [{"for": {"steps": 200}}],
                                 "observe": {"every": 100, "snapshot_every": 100}}))
    rec = tmp_path / "r.h5"
    r = subprocess.run([find_tissued(), "run", str(scene), "--out", str(rec), "--quiet"], capture_output=True)
    assert r.returncode == 0
    p = script("render", "--h5", rec, "--frame", "-1", "-o", tmp_path / "h.svg", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["n_polygons"] == 36
    assert (tmp_path / "h.svg").read_text().count('id="cell-') == 36
    p = script("render", "--h5", tmp_path / "missing.h5", "-o", tmp_path / "x.png")
    assert p.returncode == 1 and "render:" in p.stderr
    assert script("render", "-o", tmp_path / "x.gif").returncode == 2


def test_monitor_png(server, tmp_path):
    with Client(server.control, timeout=5) as c:
        c.resume()
    png, data = tmp_path / "m.png", tmp_path / "m.csv"
    p = script("monitor", "-e", server.control, "--png", png, "--seconds", "2.5", "--refresh", "0.5",
               "--data", data, "--every-steps", "50", "--size", "600x400")
    assert p.returncode == 0, p.stderr
    assert png_shape(png)[:2] == (600, 400)
    rows = list(csv.DictReader(open(data)))
    assert len(rows) > 10
    steps = [int(float(r["step"])) for r in rows]
    assert steps == sorted(steps) and all(s % 50 == 0 for s in steps)
    with Client(server.control, timeout=5) as c:
        c.stream(topic="stress", every_steps=10)


def test_monitor_nothing_exit_3(server, tmp_path):
    with Client(server.control, timeout=5) as c:
        c.pause()
        p = script("monitor", "-e", server.control, "--png", tmp_path / "m.png", "--seconds", "0.8")
        c.resume()
    assert p.returncode == 3


def test_step_shear_live(server, tmp_path):
    prefix = tmp_path / "ss"
    p = script("step_shear", "-e", server.control, "--quick", "-o", prefix, "--quiet")
    assert p.returncode == 0, p.stderr
    s = json.load(open(str(prefix) + ".json"))
    assert set(s["phases"]) == {"steady", "up", "down"}
    assert all(ph["n"] > 50 for ph in s["phases"].values())
    assert s["phases"]["up"]["shear_rate"] == pytest.approx(3e-3)
    rows = list(csv.DictReader(open(str(prefix) + ".csv")))
    up = [r for r in rows if r["phase"] == "up"]
    since = [float(r["strain_since_step"]) for r in up]
    assert since[0] < 0.002 and 0.028 < since[-1] <= 0.0301  # strain since the step runs 0 .. 0.03
    assert png_shape(str(prefix) + ".png")[:2] == (1100, 420)
    with Client(server.control, timeout=5) as c:
        st = c.status()
        assert st["protocol"]["loaded"] is False  # cleaned up
        assert st["state"] == "running"           # as it was before


def test_step_shear_private_server(tmp_path):
    prefix = tmp_path / "sp"
    p = script("step_shear", "--serve", "--quick", "--no-down", "-o", prefix, "--quiet")
    assert p.returncode == 0, p.stderr
    s = json.load(open(str(prefix) + ".json"))
    assert set(s["phases"]) == {"steady", "up"}
    assert os.path.getsize(str(prefix) + ".png") > 10000


def test_flow_curve_headless(tmp_path):
    prefix = tmp_path / "fc"
    p = script("flow_curve", "--quick", "--seeds", "1,2", "-o", prefix, "--quiet", "--jobs", "2")
    assert p.returncode == 0, p.stderr
    rows = list(csv.DictReader(open(str(prefix) + ".csv")))
    assert [float(r["rate"]) for r in rows] == pytest.approx([1e-3, 10 ** -2.5, 1e-2])
    for r in rows:
        assert float(r["sxy_mean"]) > 0 and float(r["sxy_err"]) > 0 and int(r["n_seeds"]) == 2
        assert int(r["n_runs"]) == 2  # the two seeds, pooled by pool_means
    j = json.load(open(str(prefix) + ".json"))
    c = j["curves"]["0.12"]
    assert len(c["G"]) == 2 and set(c["onsets"]) >= {"rate_thick", "rate_thin", "G_max"}
    assert "headless" in j["settings"]["engine"]
    assert png_shape(str(prefix) + ".png")[:2] == (700, 750)


def test_run_for(server):
    with Client(server.control, timeout=5) as c:
        c.pause()
        st = c.status()
        r = c.run_for(strain=0.01, wait=True)
        assert r["reached"] and r["strain"] == pytest.approx(st["strain"] + 0.01, abs=2e-5)
        r = c.run_for(steps=7, wait=True)
        assert r["step"] == c.status()["step"]
        with pytest.raises(TypeError):
            c.run_for(time=1, steps=2)
        c.resume()


def test_flow_curve_server_mode(server, tmp_path):
    prefix = tmp_path / "fs"
    p = script("flow_curve", "--quick", "--server", "-e", server.control, "-o", prefix, "--quiet")
    assert p.returncode == 0, p.stderr
    rows = list(csv.DictReader(open(str(prefix) + ".csv")))
    # n_samples: those averaged, after the steady-state rule dropped up to half as transient
    assert len(rows) == 3 and all(int(r["n_samples"]) >= 90 * (1 - float(r["discarded"])) for r in rows)
    assert png_shape(str(prefix) + ".png")[:2] == (700, 750)
    with Client(server.control, timeout=5) as c:
        c.stream(topic="stress", every_steps=10)
        c.resume()
