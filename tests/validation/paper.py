#!/usr/bin/python3
"""The paper's flow curves and DST runs at the engine's default motility-weight sum, 2/7
(the sum that reproduces its DST window, section 3 of docs/VALIDATION.md), 3 seeds.

The campaign is a sweep spec, tests/validation/paper_campaign.json, run by the sweep tool
(here, or unchanged as a Slurm array; it resumes where it stopped):

  clients/sweep run tests/validation/paper_campaign.json --dir build-val/sweep
  clients/sweep run tests/validation/paper_campaign.json --dir build-val/sweep --executor slurm
  tests/validation/paper.py --report [--dir build-val/sweep]   # tables, fits, figures

`--report` reads the done points only (a point not yet simulated is left out and the
report says so): the pooled steady means come from `clients/sweep collect`'s code
(tissued_client.sweep.collect), the Newtonian viscosity, its VFT fit, the thickening /
thinning rates by the paper's G rules, the exponent alpha and the eta / v^2 collapse from
tissued_client.analysis; it writes the AUTO:paper_* blocks of the report.
"""
import argparse
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import flow  # noqa: E402
import vlib  # noqa: E402
from vlib import analysis  # noqa: E402
from tissued_client import sweep  # noqa: E402

SUM = 2.0 / 7.0  # the engine's default, section 3
SEEDS = (1, 2, 3)


CAMPAIGN = os.path.join(os.path.dirname(os.path.abspath(__file__)), "paper_campaign.json")
SWEEP_DIR = os.path.join(vlib.REPO, "build-val", "sweep")


class Campaign:
    """The campaign's spec and points (validated by the binary), and where they live."""

    def __init__(self, root, tissued, spec=CAMPAIGN):
        self.root = root
        self.spec = sweep.load_spec(spec)
        self.points = sweep.validate(sweep.expand(self.spec), tissued,
                                     cache=os.path.join(root, "check-cache"))
        self.part_names = [p.get("name", "") for p in self.spec["parts"]]

    def dir(self, pt):
        return sweep.point_dir(self.root, pt)

    def done(self, pt):
        return sweep.verify(self.dir(pt))[0]

    def sim_seconds(self):
        total = 0.0
        for pt in self.points:
            try:
                with open(os.path.join(self.dir(pt), "wall.json")) as f:
                    total += json.load(f)["wall_s"]
            except (OSError, ValueError, KeyError):
                pass
        return total


def collect(camp):
    """{(p0, v): [point]} with per-rate means over seeds (sweep.collect), and the points
    not yet done."""
    rows, _, _ = sweep.collect(camp.root, camp.spec, camp.points)
    out = {}
    for r in rows:
        if not r["n_runs"]:
            continue
        key = (r["tissue.p0"], r["dynamics.v"])
        out.setdefault(key, []).append({
            "rate": r["dynamics.shear_rate"], "sxy": r["mean"], "err": r["err"], "n": r["n_runs"],
            "n_points": r["n_points"], "rcs": [], "steady": r["steady"]})
    for pts in out.values():
        pts.sort(key=lambda p: p["rate"])
    missing = [pt for pt in camp.points if not camp.done(pt)]
    return out, missing


class H5Run:
    """The samples of a done point's run.h5, in the shape the DST tables read."""

    def __init__(self, d):
        from tissued_client.h5 import Recording
        with Recording(os.path.join(d, sweep.RESULT), swmr=False) as rec:
            obs = rec.observables()
        n = min(len(obs["stress_xy"]), len(obs["strain"]), len(obs["stage"]))
        self.samples = [{"sxy": float(obs["stress_xy"][i]), "sxy_aw": float(obs["stress_xy_aw"][i]),
                         "strain": float(obs["strain"][i]), "stage": int(obs["stage"][i]),
                         "t1_count": int(obs["t1_count"][i])} for i in range(n)]
        try:
            with open(os.path.join(d, "wall.json")) as f:
                self.wall = json.load(f)["wall_s"]
        except (OSError, ValueError, KeyError):
            self.wall = float("nan")

    def col(self, key):
        return [s[key] for s in self.samples]

    @property
    def last(self):
        return self.samples[-1]

    def measured(self, key="sxy"):
        return [s[key] for s in self.samples if s["stage"] == 1]


def g_slopes(pts):
    """[(rate_lo, rate_hi, G)] between neighbouring measured rates (analysis.log_slopes)."""
    r, s, _ = _good(pts)
    return [(a, b, float(g)) for a, b, g in zip(r, r[1:], analysis.log_slopes(r, s)[1])]


def _good(pts):
    good = [p for p in pts if p.get("n") and p["sxy"] > 0]
    return [p["rate"] for p in good], [p["sxy"] for p in good], [p["err"] for p in good]


def newtonian_eta(pts, tol=0.2):
    """analysis.newtonian_viscosity of a curve of points: (eta, err, rates) or None."""
    return analysis.newtonian_viscosity(*_good(pts), tol=tol)


def thick_thin(pts, eps=0.2, delta=0.1):
    """The paper's rates by analysis.onsets: (rate_thick, rate_thin, G_max)."""
    r, s, _ = _good(pts)
    on = analysis.onsets(*analysis.log_slopes(r, s), epsilon=eps, delta=delta)
    return on["rate_thick"], on["rate_thin"], on["G_max"]


vft_fit = analysis.vft_fit
power_fit = analysis.power_fit


def table_curves(curves, p0):
    vs = sorted(v for q, v in curves if q == p0)
    rates = sorted({p["rate"] for v in vs for p in curves[(p0, v)]})
    L = ["| v \\ rate | " + " | ".join("%.3g" % r for r in rates) + " |",
         "|---|" + "---|" * len(rates)]
    for v in vs:
        by = {p["rate"]: p for p in curves[(p0, v)]}
        cells = []
        for r in rates:
            p = by.get(r)
            if p is None:
                cells.append("")
            elif not p["n"]:
                cells.append("failed %s" % p["rcs"])
            else:
                cells.append("%s ± %s%s" % (vlib.fmt(p["sxy"]), vlib.fmt(p["err"], 2),
                                            "" if p["n"] == len(SEEDS) else " (%d seeds)" % p["n"]))
        L.append("| %g | %s |" % (v, " | ".join(cells)))
    return "\n".join(L)


def table_slopes(curves, p0):
    vs = sorted(v for q, v in curves if q == p0)
    L = ["| v | G between neighbouring rates (low to high) | Newtonian eta (rates) | "
         "rate_thick (G > 1.2) | rate_thin (G < 0.9) | G_max |", "|---|---|---|---|---|---|"]
    for v in vs:
        pts = curves[(p0, v)]
        g = g_slopes(pts)
        ne = newtonian_eta(pts)
        th, tn, gm = thick_thin(pts)
        L.append("| %g | %s | %s | %s | %s | %s |" % (
            v, ", ".join("%.2f" % s for _, _, s in g),
            "%s ± %s (%s)" % (vlib.fmt(ne[0]), vlib.fmt(ne[1], 2),
                              ", ".join("%.3g" % r for r in ne[2])) if ne else "none",
            vlib.fmt(th) if th else "none", vlib.fmt(tn) if tn else "none",
            "%.2f" % gm if gm is not None else ""))
    return "\n".join(L)


def figures(curves, figdir):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for i, p0 in enumerate([3.65, 3.9]):
        vs = sorted(v for q, v in curves if q == p0)
        cmap = plt.get_cmap("coolwarm")
        for j, v in enumerate(vs):
            pts = [p for p in curves[(p0, v)] if p.get("n") and p["sxy"] > 0]
            ax[i].errorbar([p["rate"] for p in pts], [p["sxy"] for p in pts],
                           yerr=[min(p["err"], 0.9 * p["sxy"]) for p in pts], fmt="o-", ms=3,
                           color=cmap(j / max(1, len(vs) - 1)), label="v=%g" % v)
            th, tn, _ = thick_thin(curves[(p0, v)])
            for x, mk in ((th, "ks"), (tn, "k^")):
                if x:
                    y = math.exp(sum(math.log(p["sxy"]) for p in pts) / len(pts))
                    ax[i].plot([x], [interp_log(pts, x) or y], mk, ms=5, mfc="none")
        ax[i].set_xscale("log")
        ax[i].set_yscale("log")
        ax[i].set_xlabel("shear rate")
        ax[i].set_ylabel("steady sxy (3 seeds)")
        ax[i].set_title("p0 = %g, weights sum %.4g (squares: thick, triangles: thin)"
                        % (p0, SUM), fontsize=8)
        ax[i].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(os.path.join(figdir, "paper_flow_curves.png"), dpi=80)
    plt.close(fig)


def figure_viscosity(curves, path):
    """(a) eta(v) at p0 = 3.65 with the VFT fits; (b) p0 = 3.9 flow curves against the
    scaled rate rate * eta / v^2 (the paper's Fig. 5a)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4))
    vs, etas, errs = [], [], []
    for (p0, v), pts in sorted(curves.items()):
        ne = newtonian_eta(pts) if p0 == 3.65 and v > 0 else None
        if ne:
            vs.append(v)
            etas.append(ne[0])
            errs.append(ne[1])
    if vs:
        ax[0].errorbar(vs, etas, yerr=errs, fmt="ko", ms=4, label="measured (3 to 6 seeds)")
    if len(vs) >= 3:
        fit = vft_fit(vs, etas)
        for form, ls in (("paper", "-"), ("free", "--")):
            f = fit[form]
            if not f:
                continue
            top = math.log(100 * max(etas))  # draw the divergence only up to 100x the data
            xs = [f["vc"] + 1e-3 + i * (max(vs) + 0.1 - f["vc"]) / 400 for i in range(401)]
            xs = [x for x in xs if f["a"] + f["b"] / (x - f["vc"]) < top]
            ax[0].plot(xs, [math.exp(f["a"] + f["b"] / (x - f["vc"])) for x in xs], "C0" + ls,
                       lw=1, label="VFT %s: v_c = %.2f" % (
                           "exp[1/(v-v_c)]" if form == "paper" else "exp[B/(v-v_c)]", f["vc"]))
    ax[0].set_yscale("log")
    ax[0].set_xlim(0, max(vs + [1.0]) + 0.15)
    ax[0].set_xlabel("v")
    ax[0].set_ylabel("Newtonian eta")
    ax[0].set_title("p0 = 3.65", fontsize=8)
    ax[0].legend(fontsize=7)
    cmap = plt.get_cmap("coolwarm")
    v39 = sorted(v for q, v in curves if q == 3.9 and v > 0)
    for j, v in enumerate(v39):
        ne = newtonian_eta(curves[(3.9, v)])
        if not ne:
            continue
        pts = [p for p in curves[(3.9, v)] if p.get("n") and p["sxy"] > 0]
        ax[1].plot([p["rate"] * ne[0] / v ** 2 for p in pts], [p["sxy"] for p in pts], "o-",
                   ms=3, color=cmap(j / max(1, len(v39) - 1)), label="v=%g" % v)
    ax[1].set_xscale("log")
    ax[1].set_yscale("log")
    ax[1].set_xlabel("shear rate x eta / v^2")
    ax[1].set_ylabel("steady sxy")
    ax[1].set_title("p0 = 3.9: collapse of the thickening onset", fontsize=8)
    if v39:
        ax[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def interp_log(pts, x):
    for a, b in zip(pts, pts[1:]):
        if a["rate"] <= x <= b["rate"]:
            t = math.log(x / a["rate"]) / math.log(b["rate"] / a["rate"])
            return math.exp(math.log(a["sxy"]) * (1 - t) + math.log(b["sxy"]) * t)
    return None


def report(doc, figdir, camp):
    curves, missing = collect(camp)
    sim_s = camp.sim_seconds()
    os.makedirs(figdir, exist_ok=True)
    if curves:
        figures(curves, figdir)
        figure_viscosity(curves, os.path.join(figdir, "paper_viscosity.png"))
    n_all = len(camp.points)
    head = ("Weights sum 2/7 (the default; preparation at 1/6), N = 100, Table I, seeds %s; mean "
            "of the per-seed steady means (the measured stage, after strain 1), ± the larger of "
            "the seed spread / sqrt(n) and the propagated block error (tissued_client.sweep."
            "collect). Points: %d of %d in the sweep %s done%s, %.1f "
            "core-hours of simulation. Binary: %s."
            % (", ".join(map(str, SEEDS)), n_all - len(missing), n_all, camp.spec["name"],
               "" if not missing else " (missing: %s)" % "; ".join(
                   pt.label() for pt in missing[:12]) + (" ..." if len(missing) > 12 else ""),
               sim_s / 3600, vlib.version()))
    strains = ("Strain per run: 1 transient + 9 at rates >= 1e-3, 4 at 3e-4, 3 at 1e-4, 2 at "
               "3e-5, 1 at 1e-5; 1 + 9 at the three DST rates (v = 0.12; the run at 1.1e-4 "
               "stands in for 1e-4). A point with other than 3 seeds says so.")
    for p0, name in ((3.65, "paper_flow_365"), (3.9, "paper_flow_39"), (4.0, "paper_flow_40")):
        if any(q == p0 for q, _ in curves):
            vlib.replace_auto(doc, name, head + " " + strains + "\n\n" +
                              table_curves(curves, p0) + "\n\n" + table_slopes(curves, p0))
    rows = dst_rows(camp)
    if any(r["ok"] for r in rows):
        figure_dst(rows, os.path.join(figdir, "paper_dst.png"))
        vlib.replace_auto(doc, "paper_dst", "Binary: %s.\n\n" % vlib.version() + table_dst(rows))
    derived = derived_text(curves)
    vlib.replace_auto(doc, "paper_derived", derived)
    print(derived)
    return curves


def derived_text(curves):
    L = []
    # eta(v) at p0 = 3.65 and the VFT fit
    vs, etas = [], []
    for (p0, v), pts in sorted(curves.items()):
        if p0 == 3.65 and v > 0:
            ne = newtonian_eta(pts)
            if ne:
                vs.append(v)
                etas.append(ne[0])
    if len(vs) >= 3:
        fit = vft_fit(vs, etas)
        L.append("Newtonian viscosity at p0 = 3.65 (from the table above): " + ", ".join(
            "eta(%g) = %s" % (v, vlib.fmt(e)) for v, e in zip(vs, etas)) + ".")
        fp, ff = fit["paper"], fit["free"]
        L.append("")
        L.append("VFT fits of log eta versus v: the paper's form eta ~ exp[1/(v - v_c)]: "
                 "**v_c = %.3f** (rms residual %.2f in ln eta); with a free coefficient, "
                 "eta ~ exp[B/(v - v_c)]: v_c = %.3f, B = %.3f (rms %.2f)."
                 % (fp["vc"], fp["rms"], ff["vc"], ff["b"], ff["rms"]) if fp and ff else
                 "VFT fit failed.")
    else:
        L.append("Newtonian viscosity at p0 = 3.65: a Newtonian branch at %d activities "
                 "only (%s); a VFT fit needs 3." % (len(vs), vs))
    for q in (3.9, 4.0):
        if any(p0 == q for p0, _ in curves):
            onset_text(curves, q, L)
    return "\n".join(L)


def onset_text(curves, q, L):
    """Onset rates at one p0, alpha and the eta/v^2 collapse."""
    rows = []
    for (p0, v), pts in sorted(curves.items()):
        if p0 == q and v > 0:
            th, tn, gm = thick_thin(pts)
            ne = newtonian_eta(pts)
            rows.append((v, th, tn, gm, ne[0] if ne else None))
    L.append("")
    L.append("| p0 = %g: v | rate_thick | rate_thin | G_max | Newtonian eta | eta / v^2 | "
             "rate_thick x eta / v^2 |" % q)
    L.append("|---|---|---|---|---|---|---|")
    for v, th, tn, gm, eta in rows:
        sc = eta / v ** 2 if eta else None
        L.append("| %g | %s | %s | %s | %s | %s | %s |" % (
            v, vlib.fmt(th) if th else "none", vlib.fmt(tn) if tn else "none",
            "%.2f" % gm if gm is not None else "", vlib.fmt(eta) if eta else "none",
            vlib.fmt(sc) if sc else "", vlib.fmt(th * sc) if (th and sc) else ""))
    pv = [(v, th) for v, th, _, _, _ in rows if th]
    if len(pv) >= 2:
        k, _ = power_fit([v for v, _ in pv], [t for _, t in pv])
        L.append("")
        L.append("p0 = %g: power law rate_thick ~ v^alpha over v = %s: **alpha = %.2f** (paper: "
                 "alpha decreasing with p0, ~2 at p0 = 4.0)."
                 % (q, ", ".join("%g" % v for v, _ in pv), k))
    # A second estimator, less sensitive to noise in the lowest (smallest-stress) interval
    # than the first-crossing rule: the middle of the interval of steepest slope, for the
    # curves that thicken there (G_max > 1.2).
    # An interval counts only where G exceeds 1.2 by more than its own standard error
    # (from the two stresses' errors), so that noise on a tiny stress is not an onset.
    steep = []
    for (p0, v), pts in sorted(curves.items()):
        if p0 == q and v > 0:
            th = analysis.onset_steepest(*_good(pts), epsilon=0.2)
            if th:
                steep.append((v, th))
    if len(steep) >= 2:
        k, _ = power_fit([v for v, _ in steep], [t for _, t in steep])
        L.append("")
        L.append("p0 = %g: the steepest interval whose G exceeds 1.2 by more than its standard "
                 "error, as the onset: %s: alpha = %.2f."
                 % (q, ", ".join("%s at v = %g" % (vlib.fmt(t), v) for v, t in steep), k))
    col = [th * eta / v ** 2 for v, th, _, _, eta in rows if th and eta]
    pairs = [(eta / v ** 2, 1.0 / th) for v, th, _, _, eta in rows if th and eta]
    if len(pairs) >= 3:
        k, _ = power_fit([x for x, _ in pairs], [y for _, y in pairs])
        L.append("")
        L.append("p0 = %g: 1/rate_thick against eta/v^2 over %d activities: a power law with exponent "
                 "**%.2f** (the paper: 1, i.e. 1/rate_thick proportional to eta/v^2)."
                 % (q, len(pairs), k))
    if len(col) >= 2:
        L.append("")
        L.append("p0 = %g: collapse: rate_thick x eta / v^2 = %s (constant if 1/rate_thick ~ eta/v^2; "
                 "spread max/min = %.2f; the rate_thick grid itself has a resolution of a factor "
                 "~3)." % (q, ", ".join(vlib.fmt(c) for c in col), max(col) / min(col)))


# ---------------------------------------------------------------- DST at the reproducing sum

LOW_T, HIGH_T = 0.003, 0.015  # hysteresis thresholds for counting switches (low ~1e-3, high ~0.05)


def switches(xs):
    """Transitions between the low (sxy < LOW_T) and the high (sxy > HIGH_T) state, counted
    with hysteresis so that noise about one threshold is not a switch."""
    state, n = None, 0
    for x in xs:
        new = "low" if x < LOW_T else "high" if x > HIGH_T else state
        if state is not None and new != state:
            n += 1
        state = new
    return n


def dst_rows(camp):
    """One row per run of the campaign's "dst" part, from its run.h5."""
    rows = []
    dst = camp.part_names.index("dst")
    for pt in camp.points:
        if pt.part != dst:
            continue
        rate, s = pt.axes["dynamics.shear_rate"], pt.axes["tissue.seed"]
        if not camp.done(pt):
            rows.append({"rate": rate, "seed": s, "ok": False,
                         "rc": sweep.point_state(camp.dir(pt))})
            continue
        r = H5Run(camp.dir(pt))
        xs = r.measured("sxy")
        m, e = vlib.block_mean(xs)
        aw = vlib.block_mean(r.measured("sxy_aw"))
        pos = [x for x in xs if x > 0]
        rows.append({"rate": rate, "seed": s, "ok": True, "mean": m, "err": e, "aw": aw,
                     "high": sum(x > 0.007 for x in xs) / len(xs), "switches": switches(xs),
                     "log": [math.log10(x) for x in pos], "strain": r.last["strain"],
                     "t1": r.last["t1_count"], "wall": r.wall, "res": r, "ck": None})
    rows.sort(key=lambda r: (r["rate"], r["seed"]))
    return rows


def bimodality(logs, bins=40, sep=0.5):
    """Two modes in the distribution of log10 sxy: the highest peak of a histogram
    (between the 1st and 99th percentiles, smoothed over 3 bins) and the highest one at
    least `sep` decades away, accepted when the lowest point between them is below 0.6
    of the smaller peak. Returns (mode 1, mode 2, dip / smaller peak) or None."""
    if len(logs) < 50:
        return None
    xs = sorted(logs)
    lo, hi = xs[len(xs) // 100], xs[-1 - len(xs) // 100]
    if hi - lo < sep:
        return None
    h = [0] * bins
    for x in xs:
        if lo <= x <= hi:
            h[min(bins - 1, int((x - lo) / (hi - lo) * bins))] += 1
    sm = [sum(h[max(0, i - 1):i + 2]) / len(h[max(0, i - 1):i + 2]) for i in range(bins)]
    width = (hi - lo) / bins
    centre = lambda i: lo + (i + 0.5) * width  # noqa: E731
    a = max(range(bins), key=lambda i: sm[i])
    far = [i for i in range(bins) if abs(i - a) * width >= sep]
    if not far:
        return None
    b = max(far, key=lambda i: sm[i])
    i0, i1 = min(a, b), max(a, b)
    # b must be a local maximum, not the shoulder of a's peak
    if not (b == 0 or sm[b] >= sm[b - 1]) or not (b == bins - 1 or sm[b] >= sm[b + 1]):
        return None
    dip = min(sm[i0:i1 + 1])
    if sm[b] <= 0 or dip > 0.6 * sm[b]:
        return None
    return (centre(i0), centre(i1), dip / sm[b])


def table_dst(rows):
    L = ["| shear rate | seed | strain run | mean sxy ± se (strain > 1) | strain fraction high "
         "(sxy > 0.007) | switches low<->high | T1s | wall s |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if not r["ok"]:
            L.append("| %g | %d | not run (rc %s) | | | | | |" % (r["rate"], r["seed"], r["rc"]))
            continue
        L.append("| %g | %d | %.1f | %s ± %s | %.0f%% | %d | %d | %.0f |" % (
            r["rate"], r["seed"], r["strain"], vlib.fmt(r["mean"]), vlib.fmt(r["err"], 2),
            100 * r["high"], r["switches"], r["t1"], r["wall"]))
    L.append("")
    L.append("| shear rate | mean sxy over seeds | area-weighted mean (sxy_aw) | log10 sxy: modes "
             "(dip / smaller peak) | verdict |")
    L.append("|---|---|---|---|---|")
    for rate in sorted({r["rate"] for r in rows}):
        rs = [r for r in rows if r["rate"] == rate and r["ok"]]
        if not rs:
            continue
        m, e = vlib.mean_err_over_seeds([(r["mean"], r["err"]) for r in rs])
        logs = [x for r in rs for x in r["log"]]
        bm = bimodality(logs)
        f = sum(r["high"] for r in rs) / len(rs)
        verdict = "low" if f < 0.15 else "high" if f > 0.85 else "switching"
        ma, ea = vlib.mean_err_over_seeds([r["aw"] for r in rs])
        L.append("| %g | %s ± %s | %s ± %s | %s | **%s** (%.0f%% high, %d switches over %d "
                 "seeds) |" % (
            rate, vlib.fmt(m), vlib.fmt(e, 2), vlib.fmt(ma), vlib.fmt(ea, 2),
            "%.2f and %.2f (%.2f)" % bm if bm else "one mode",
            verdict, 100 * f, sum(r["switches"] for r in rs), len(rs)))
    return "\n".join(L)


def figure_dst(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    fig = plt.figure(figsize=(9, 6.6))
    ax0 = fig.add_subplot(2, 2, 1)
    ax1 = fig.add_subplot(2, 2, 2)
    rates = sorted({r["rate"] for r in rows})
    cols = dict(zip(rates, ("C0", "C3", "C2", "C1", "C4")))
    for rate in rates:
        rs = [r for r in rows if r["rate"] == rate and r["ok"]]
        for k, r in enumerate(rs):
            ax0.plot(r["res"].col("strain"), r["res"].col("sxy"), color=cols[rate],
                     lw=0.4, alpha=1.0 if k == 0 else 0.45,
                     label="%.3g" % rate if k == 0 else None)
        logs = [x for r in rs for x in r["log"]]
        if logs:
            ax1.hist(np.array(logs), bins=40, histtype="step", color=cols[rate], density=True,
                     label="%.3g" % rate)
    ax0.set_yscale("symlog", linthresh=1e-3)
    ax0.set_xlabel("strain")
    ax0.set_ylabel("sxy (3 seeds)")
    ax0.legend(fontsize=7, title="shear rate", title_fontsize=7)
    ax1.set_xlabel("log10 sxy (strain > 1, 3 seeds pooled)")
    ax1.set_ylabel("density")
    ax1.legend(fontsize=7)
    snaps = [r for r in rows if r["ok"] and r["ck"] and os.path.exists(r["ck"])]
    lo = min((r for r in snaps if r["rate"] == rates[0]), key=lambda r: r["res"].last["sxy"],
             default=None)
    hi = max((r for r in snaps if r["rate"] == rates[-1]), key=lambda r: r["res"].last["sxy"],
             default=None)
    for k, r in enumerate((lo, hi)):
        a = fig.add_subplot(2, 2, 3 + k)
        if r is None:
            a.set_axis_off()
            continue
        try:
            flow.draw_snapshot(r["ck"], a, "rate %.3g, seed %d, end of run (sxy %.3g): "
                               "edge width ~ tension" % (r["rate"], r["seed"],
                                                         r["res"].last["sxy"]))
        except Exception as e:  # keep the figure if a snapshot cannot be read
            a.set_title("snapshot unreadable: %s" % e, fontsize=6)
    fig.suptitle("p0 = 3.9, v = 0.12, N = 100, weights sum %.4g, 3 seeds" % SUM, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=64)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--report", action="store_true",
                    help="write the tables from the done points of the campaign")
    ap.add_argument("--dir", default=SWEEP_DIR, help="the sweep directory (default %(default)s)")
    ap.add_argument("--spec", default=CAMPAIGN, help="the campaign (default %(default)s)")
    ap.add_argument("--tissued", default=None)
    ap.add_argument("--doc", default=os.path.join(vlib.REPO, "docs", "VALIDATION.md"))
    ap.add_argument("--figdir", default=os.path.join(vlib.REPO, "docs", "validation"))
    a = ap.parse_args()
    vlib.Config.tissued = vlib.find_tissued(a.tissued)
    t0 = time.time()
    if not a.report:
        print("paper.py: the campaign runs with the sweep tool:\n  clients/sweep run %s --dir %s\n"
              "then: tests/validation/paper.py --report --dir %s" % (CAMPAIGN, a.dir, a.dir))
        return 0
    try:
        camp = Campaign(a.dir, vlib.Config.tissued, a.spec)
    except sweep.SpecError as e:
        print("paper.py: %s" % e, file=sys.stderr)
        return 2
    report(a.doc, a.figdir, camp)
    vlib.log("paper.py: %.0f s" % (time.time() - t0))
    return 0


if __name__ == "__main__":
    sys.exit(main())
