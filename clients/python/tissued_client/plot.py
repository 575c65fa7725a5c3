"""Plots of what a run recorded: shear stress, first normal stress difference and T1 rate
against strain (or time), several runs overlaid, parameters in the title.

    from tissued_client.plot import load_run, plot_runs
    runs = [load_run("a.h5"), load_run("b.jsonl")]     # an HDF5 recording or tissued run's JSON lines
    fig = plot_runs(runs)                               # matplotlib Figure; fig.savefig("runs.png")

Recording.plot() (tissued_client.h5) draws one recording the same way. Units are the
simulation's: lengths in units of sqrt(mean A0), times in units of zeta / (kA A0), stresses
in kA A0 (docs/MODEL.md).
"""
import json
import os

import numpy as np

#: Parameters shown in a title or legend, in this order, with their labels.
PARAM_LABELS = (("n_cells", "cells"), ("p0", "p0"), ("v", "v"), ("shear_rate", "shear rate"),
                ("motility_weight_sum", "w sum"), ("Dr", "Dr"), ("dt", "dt"), ("seed", "seed"))


def t1_rate(time, t1, window=5):
    """T1 transitions per unit time over a trailing window of samples (same length as time)."""
    time = np.asarray(time, dtype=float)
    t1 = np.asarray(t1, dtype=float)
    if len(time) < 2:
        return np.zeros(len(time))
    k = max(1, min(int(window), len(time) - 1))
    r = np.zeros(len(time))
    dt = time[k:] - time[:-k]
    with np.errstate(divide="ignore", invalid="ignore"):
        r[k:] = np.where(dt > 0, (t1[k:] - t1[:-k]) / dt, 0.0)
    r[:k] = r[k]
    return r


class Run:
    """One run's time series (numpy arrays: step, time, strain, sxx, sxy, syy, t1_count, ...),
    its parameters (a dict) and a label."""

    def __init__(self, series, params, label):
        self.series, self.params, self.label = series, params, label

    @property
    def n1(self):
        """First normal stress difference N1 = sxx - syy."""
        return self.series["sxx"] - self.series["syy"]

    def __repr__(self):
        return "<Run %s: %d samples>" % (self.label, len(self.series.get("step", ())))


def _jsonl(path):
    rows = []
    with open(path) as f:
        for i, line in enumerate(f):
            line = line.strip()
            if not line:
                continue
            try:
                rows.append(json.loads(line))
            except ValueError as e:
                raise ValueError("%s line %d is not JSON: %s" % (path, i + 1, e))
    # an ensemble's per-replica lines ("replica": r after each ensemble line): the Run is the
    # ensemble's (its means, and <name>_se); tissued_client.ensemble.Series has the replicas
    rows = [r for r in rows if "replica" not in r]
    if not rows:
        raise ValueError("%s has no samples" % path)
    need = ("time", "strain", "sxx", "sxy", "syy", "t1_count")
    missing = [k for k in need if k not in rows[0]]
    if missing:
        raise ValueError("%s: samples lack %s (is it tissued run's output?)" % (path, ", ".join(missing)))
    keys = [k for k, v in rows[0].items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    series = {k: np.array([r.get(k, np.nan) for r in rows], dtype=float) for k in keys}
    # parameters that stay the same over the run (the JSON lines carry shear_rate, v, p0)
    params = {k: rows[0][k] for k in ("shear_rate", "v", "p0") if k in rows[0]
              and all(r.get(k) == rows[0][k] for r in rows)}
    return series, params


def load_run(path, label=None):
    """A Run from an HDF5 recording (by its content) or a file of tissued run's JSON lines."""
    with open(path, "rb") as f:
        head = f.read(8)
    if head.startswith(b"\x89HDF"):
        from .h5 import Recording
        with Recording(path, swmr=False) as rec:
            return rec.run(label=label)
    series, params = _jsonl(path)
    return Run(series, params, label or os.path.basename(path))


def _fmt(v):
    return "%.4g" % v if isinstance(v, float) else str(v)


def _describe(params, keys):
    lab = dict(PARAM_LABELS)
    return ", ".join("%s %s" % (lab[k], _fmt(params[k])) for k, _ in PARAM_LABELS if k in keys and k in params)


def title_and_labels(runs):
    """The parameters every run shares (for the title) and, per run, those that differ."""
    keys = [k for k, _ in PARAM_LABELS]
    common = [k for k in keys if all(k in r.params for r in runs)
              and all(r.params[k] == runs[0].params[k] for r in runs)]
    differ = [k for k in keys if any(k in r.params for r in runs) and k not in common]
    title = _describe(runs[0].params, common) if runs else ""
    labels = []
    for r in runs:
        extra = _describe(r.params, differ)
        labels.append(r.label + (" (%s)" % extra if extra else ""))
    return title, labels


def plot_runs(runs, x="strain", title=None, t1_window=5, fig=None):
    """Three panels sharing the x axis (strain, or time): sxy (with its band, mean +- standard
    error, for an ensemble's run), N1 = sxx - syy, T1 rate.
    x="strain" falls back to time when no run's strain changes. Returns the Figure."""
    import matplotlib.pyplot as plt
    if not runs:
        raise ValueError("nothing to plot")
    if x not in ("strain", "time"):
        raise ValueError("x must be 'strain' or 'time'")
    if x == "strain" and all(np.ptp(r.series["strain"]) == 0 for r in runs):
        x = "time"
    if fig is None:
        fig = plt.figure(figsize=(8, 8.5), dpi=100)
    axes = fig.subplots(3, 1, sharex=True)
    common, labels = title_and_labels(runs)
    for i, (r, lab) in enumerate(zip(runs, labels)):
        s = r.series
        xs = s[x]
        col = "C%d" % (i % 10)
        axes[0].plot(xs, s["sxy"], lw=1, color=col, label=lab)
        if "sxy_se" in s:  # an ensemble: the mean with its standard error
            axes[0].fill_between(xs, s["sxy"] - s["sxy_se"], s["sxy"] + s["sxy_se"], color=col, alpha=0.25,
                                 lw=0)
        axes[1].plot(xs, r.n1, lw=1, color=col)
        axes[2].plot(xs, t1_rate(s["time"], s["t1_count"], t1_window), lw=1, color=col)
    axes[0].set_ylabel(r"shear stress $\sigma_{xy}$")
    axes[1].set_ylabel(r"$N_1 = \sigma_{xx} - \sigma_{yy}$")
    axes[2].set_ylabel("T1 rate (per unit time)")
    axes[2].set_xlabel(r"strain $\gamma$" if x == "strain" else "time")
    for a in axes:
        a.axhline(0, color="0.7", lw=0.5)
        a.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    axes[0].set_title(title if title is not None else common, fontsize=9)
    fig.tight_layout()
    return fig
