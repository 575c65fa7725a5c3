"""clients/plot, render's fixed tension scale, legend, contrast and movies, and the
notebook objects (Recording.plot, Snapshot.plot), on real tissued run output."""
import json
import os
import re
import subprocess

import numpy as np
import pytest

from tdserver import ROOT, find_tissued, run_script

CLIENTS = os.path.join(ROOT, "clients")
PY = "/usr/bin/python3"
SCENE = {"tissue": {"cells": 36, "seed": 2, "prepare": {"time": 1.0, "relax_time": 0.5}},
         "dynamics": {"shear_rate": 2e-3},
         "protocol": [{"for": {"strain": 0.1}}],
         "observe": {"every": 50, "snapshot_every": 1000}}


script = run_script


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two runs: an HDF5 recording (with frames) and tissued run's JSON lines at another rate."""
    d = tmp_path_factory.mktemp("runs")
    (d / "s.json").write_text(json.dumps(SCENE))
    r = subprocess.run([find_tissued(), "run", str(d / "s.json"), "--out", str(d / "run.h5"), "-q"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    (d / "run.jsonl").write_text(r.stdout)
    r = subprocess.run([find_tissued(), "run", str(d / "s.json"), "--set", "dynamics.shear_rate=4e-3", "-q"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    (d / "fast.jsonl").write_text(r.stdout)
    return d


def test_t1_rate_known_answer():
    from tissued_client.plot import t1_rate
    t = np.arange(0, 10, 0.5)
    assert np.allclose(t1_rate(t, 3 * t, window=4), 3.0)


def test_plot_overlays_runs_with_parameters(runs, tmp_path):
    from tissued_client.plot import load_run, plot_runs
    a, b, c = (load_run(str(runs / f)) for f in ("run.h5", "run.jsonl", "fast.jsonl"))
    # the HDF5 recording and the JSON lines of the same run hold the same series
    assert np.allclose(a.series["sxy"], b.series["sxy"]) and np.allclose(a.n1, b.series["sxx"] - b.series["syy"])
    fig = plot_runs([b, c])
    ax_s, ax_n, ax_t = fig.axes
    assert [len(ax.lines) for ax in fig.axes] == [3, 3, 3]  # two runs + the zero line each
    assert np.allclose(ax_s.lines[0].get_xdata(), b.series["strain"])
    assert np.allclose(ax_n.lines[1].get_ydata(), c.series["sxx"] - c.series["syy"])
    assert ax_s.get_ylabel() and ax_n.get_ylabel().startswith("$N_1") and "T1 rate" in ax_t.get_ylabel()
    assert "strain" in ax_t.get_xlabel()
    title = ax_s.get_title()
    assert "p0 3.9" in title and "v 0.12" in title and "shear rate" not in title  # shared only
    legend = [t.get_text() for t in ax_s.get_legend().get_texts()]
    assert legend == ["run.jsonl (shear rate 0.002)", "fast.jsonl (shear rate 0.004)"]

    out = tmp_path / "p.png"
    p = script("plot", runs / "run.h5", runs / "fast.jsonl", "-o", out)
    assert p.returncode == 0, p.stderr
    import matplotlib.image as mpimg
    img = mpimg.imread(str(out))
    assert img.shape[:2] == (850, 800) and img[..., :3].std() > 0.05
    p = script("plot", runs / "run.jsonl", "--x", "time", "-o", tmp_path / "t.svg")
    assert p.returncode == 0, p.stderr
    p = script("plot", runs / "s.json", "-o", tmp_path / "x.png")
    assert p.returncode == 1 and "plot:" in p.stderr
    assert script("plot", runs / "run.jsonl", "-o", tmp_path / "x.gif").returncode == 2


def _luminance(rgb):
    c = np.asarray(rgb[:3], dtype=float)
    c = np.where(c <= 0.03928, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]


def test_fixed_tension_scale_and_contrast(runs):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.colors import to_rgb
    from tissued_client.draw import draw_tissue
    from tissued_client.h5 import read_snapshot
    snap = read_snapshot(str(runs / "run.h5"), -1)
    tmax = float(np.max(np.concatenate(snap.cell_edge_tensions())))
    for scale, widest in ((tmax / 2, 4.0), (2 * tmax, 2.0)):
        fig, ax = plt.subplots()
        info = draw_tissue(ax, snap, tension_max=scale, max_width=4.0)
        lws = np.concatenate([c.get_linewidths() for c in ax.collections if isinstance(c, LineCollection)])
        assert info["tension_scale"] == scale and info["max_tension"] == pytest.approx(tmax)
        assert lws.max() == pytest.approx(widest)  # saturated at half the scale, half as wide at twice
        plt.close(fig)
    # shape colouring: every cell light enough that the dark tension lines stand out (WCAG's
    # 3:1 for graphics; viridis itself goes down to 1.3:1 against them)
    fig, ax = plt.subplots()
    draw_tissue(ax, snap, color_by="shape")
    faces = [c.get_facecolor()[0] for c in ax.collections if isinstance(c, PolyCollection)]
    edge = _luminance(to_rgb("#202020"))
    ratios = [(_luminance(f) + 0.05) / (edge + 0.05) for f in faces]
    assert len(faces) == snap.n_cells and min(ratios) >= 3.0, min(ratios)
    plt.close(fig)


def test_render_title_legend_and_scale(runs, tmp_path):
    p = script("render", "--h5", runs / "run.h5", "--frame", "0", "--tension-max", "0.3", "-o", tmp_path / "a.png",
               "--json")
    assert p.returncode == 0, p.stderr
    info = json.loads(p.stdout)
    assert info["tension_scale"] == 0.3
    assert script("render", "--h5", runs / "run.h5", "--tension-max", "-1", "-o", tmp_path / "b.png").returncode == 2
    # the title carries the parameters and the legend the tension scale: check the text drawn
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import importlib.machinery
    import importlib.util
    import sys
    sys.path.insert(0, CLIENTS)  # render imports clients/_common
    loader = importlib.machinery.SourceFileLoader("render_script", os.path.join(CLIENTS, "render"))
    spec = importlib.util.spec_from_loader("render_script", loader)
    render = importlib.util.module_from_spec(spec)
    loader.exec_module(render)
    from tissued_client.h5 import read_snapshot
    snap = read_snapshot(str(runs / "run.h5"), -1)
    args = render.main.__globals__["argparse"].Namespace(color="shape", no_tension=False, tile=False, max_width=4.0,
                                                         title=None)
    fig = plt.figure()
    render.draw_frame(fig, snap, args, 0.3, None)
    ax = fig.axes[0]
    assert "p0 3.9" in ax.get_title() and "shear rate 0.002" in ax.get_title() and "dt 0.01" in ax.get_title()
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert texts == ["T = 0.075", "T = 0.15", "T = 0.3 or more"]
    plt.close(fig)


def test_movie_gif_and_mp4(runs, tmp_path):
    from tissued_client.h5 import Recording
    with Recording(str(runs / "run.h5")) as rec:
        n = rec.n_frames
    assert n >= 3
    gif = tmp_path / "m.gif"
    p = script("render", "--h5", runs / "run.h5", "--color", "shape", "--movie", gif, "--json", "--fps", 5)
    assert p.returncode == 0, p.stderr
    info = json.loads(p.stdout)
    from PIL import Image
    with Image.open(str(gif)) as im:
        assert im.n_frames == n == info["frames"]
    assert info["tension_scale"] > 0 and info["shape_range"][0] < info["shape_range"][1]
    mp4 = tmp_path / "m.mp4"
    p = script("render", "--h5", runs / "run.h5", "--movie", mp4, "--every", 2, "--json")
    assert p.returncode == 0, p.stderr  # tools/setup installs ffmpeg
    probe = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries",
                            "stream=nb_read_frames", "-of", "json", str(mp4)], capture_output=True, text=True)
    assert int(json.loads(probe.stdout)["streams"][0]["nb_read_frames"]) == len(range(0, n, 2))
    assert script("render", "--movie", tmp_path / "x.gif").returncode == 2  # needs --h5


def test_notebook_example_runs(runs, tmp_path):
    """The example in clients/README.md ("Notebooks") runs as written, next to a run.h5."""
    text = open(os.path.join(CLIENTS, "README.md")).read()
    block = re.search(r"## Notebooks.*?```python\n(.*?)```", text, re.S).group(1)
    os.symlink(str(runs / "run.h5"), str(tmp_path / "run.h5"))
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=os.path.join(ROOT, "clients", "python"))
    p = subprocess.run([PY, "-c", block], cwd=str(tmp_path), capture_output=True, text=True, timeout=120, env=env)
    assert p.returncode == 0, p.stderr
    assert re.search(r"\d+ samples, final strain 0\.1", p.stdout) and "36 cells, mean shape index" in p.stdout
    assert (tmp_path / "run.png").stat().st_size > 10000 and (tmp_path / "last.png").stat().st_size > 10000
