#!/usr/bin/python3
"""The paper's flow curves and DST runs under the motility-weight sum that reproduces
its DST window (section 3e of docs/VALIDATION.md: 2/7 ~ 0.2857), with 3 seeds.

  tests/validation/paper.py --work [--jobs 1]     # simulate (one worker; start several)
  tests/validation/paper.py --report              # tables, fits and figures from the cache

The campaign is one list of scenes in priority order (cheap rates first, then the
DST runs, then the slow low-rate points). Several `--work` processes can share it:
each takes the next scene that is neither cached nor locked by another worker, so
two workers on a 2-core machine keep both cores busy and never run a scene twice.
`--report` uses only cached results (a point not yet simulated is left out and the
report says so), computes the Newtonian viscosity eta(v), its VFT fit, the
thickening / thinning rates by the paper's G rules, the exponent alpha and the
eta / v^2 collapse, and writes the AUTO:paper_* blocks of the report.
"""
import argparse
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import flow  # noqa: E402
import vlib  # noqa: E402
from vlib import analysis  # noqa: E402

SUM = 0.2857  # 2/7, section 3e
SEEDS = (1, 2, 3)
P365_V = [0.0, 0.3, 0.6, 0.8, 1.0, 1.2, 1.5]
P39_V = [0.0, 0.04, 0.08, 0.12, 0.2, 0.4]
P39_V_EXTRA = [0.16, 0.3]
P40_V = [0.04, 0.08, 0.12, 0.2]  # p0 = 4.0, where the paper quotes alpha ~ 2
EXTRA_SEEDS = (4, 5, 6)
HIGH_RATES = [1e-1, 3e-2, 1e-2, 3e-3, 1e-3]
DST_RATES = flow.DST_RATES
DST_STRAIN = 10.0


def strain_for(rate):
    """(strain run, strain discarded): 10 strain units where they are cheap, fewer at
    the slow rates (there 1 strain unit is 1e4 to 1e5 time units, hundreds of the
    activity's correlation times)."""
    if rate >= 1e-3:
        return 10.0, 1.0
    if rate >= 3e-4:
        return 5.0, 1.0
    if rate >= 1e-4:
        return 4.0, 1.0
    if rate >= 3e-5:
        return 3.0, 1.0
    return 2.0, 1.0


def point_scene(p0, v, rate, seed):
    strain, _ = strain_for(rate)
    return flow.flow_scene(p0, v, rate, strain, seed=seed, mws=SUM)


def dst_scene(rate, seed):
    """As flow.full_dst: samples every strain 0.005 and an end-of-run checkpoint for
    the snapshot pictures."""
    sc = flow.flow_scene(3.9, 0.12, rate, DST_STRAIN, seed=seed, mws=SUM, ds=0.005)
    if vlib.Config.cache_dir:
        sc["checkpoint"] = {"file": os.path.join(
            vlib.Config.cache_dir, "ck-paper-dst-%g-%d.h5" % (rate, seed))}
    return sc


def extra_low(p0, v):
    """Low rates added where the Newtonian branch or the onset needs them."""
    if p0 == 3.65 and v in (0.6, 0.8):
        return [3e-5]
    if p0 == 3.9 and v in (0.04, 0.08, 0.12, 0.2):
        return [3e-5]
    return []


def plan():
    """[(priority group, key, scene)] in the order the workers take them."""
    items = []
    curves = [(3.65, v) for v in P365_V] + [(3.9, v) for v in P39_V]
    for p0, v in curves:
        for rate in HIGH_RATES:
            for s in SEEDS:
                items.append((1, ("flow", p0, v, rate, s), point_scene(p0, v, rate, s)))
    for rate in DST_RATES:
        for s in SEEDS:
            items.append((2, ("dst", 3.9, 0.12, rate, s), dst_scene(rate, s)))
    for rate in (3e-4, 1e-4):
        for p0, v in curves:
            if (p0, v, rate) == (3.9, 0.12, 1e-4):
                continue  # the DST runs at 1.1e-4 (10 strain units) stand in for it
            for s in SEEDS:
                items.append((3, ("flow", p0, v, rate, s), point_scene(p0, v, rate, s)))
    for p0, v in curves:
        for rate in extra_low(p0, v):
            for s in SEEDS:
                items.append((4, ("flow", p0, v, rate, s), point_scene(p0, v, rate, s)))
    for v in (0.12, 0.08, 0.2, 0.04):
        for s in SEEDS:
            items.append((5 if v in (0.12, 0.08) else 9, ("flow", 3.9, v, 1e-5, s),
                          point_scene(3.9, v, 1e-5, s)))
    # Group 8, added after reading the first results: two more activities at p0 = 3.9
    # for the onset law and the collapse (the thickening moves 14x in rate from v = 0.12
    # to 0.2), and 3 more seeds where the Newtonian stress at p0 = 3.65 is small and
    # noisy (v >= 1 at rate 1e-4).
    for v in P39_V_EXTRA:
        for rate in HIGH_RATES + [3e-4, 1e-4] + ([3e-5] if v < 0.2 else []):
            for s in SEEDS:
                items.append((8, ("flow", 3.9, v, rate, s), point_scene(3.9, v, rate, s)))
    for v in (1.0, 1.2, 1.5):
        for s in EXTRA_SEEDS:
            items.append((8, ("flow", 3.65, v, 1e-4, s), point_scene(3.65, v, 1e-4, s)))
    for t1len in T1_LENGTHS:
        for rate in DST_RATES:
            items.append((7, ("t1len", t1len, 0.12, rate, 1), t1len_scene(rate, t1len)))
    # Group 10: p0 = 4.0, the one p0 at which the paper gives a number for alpha
    for v in P40_V:
        for rate in HIGH_RATES + [3e-4, 1e-4, 3e-5]:
            for s in SEEDS:
                items.append((10, ("flow", 4.0, v, rate, s), point_scene(4.0, v, rate, s)))
    items.sort(key=lambda it: it[0])  # stable: the order within a group is kept
    return items


# The other open conventions at the DST point: the new edge length after a T1
# (default 1.5 l_T1 = 0.105), one seed, 4 strain units per rate.
T1_LENGTHS = [None, 0.077, 0.14]  # None: the default 0.105 (the same scene as dst_seeds.py's); 0.077 = 1.1 l_T1 (it must exceed l_T1)


def t1len_scene(rate, t1len, seed=1):
    sc = flow.flow_scene(3.9, 0.12, rate, 4.0, seed=seed, mws=SUM, ds=0.01)
    if t1len is not None:
        sc["protocol"][0]["set"]["t1_new_length"] = t1len
        sc["name"] += " t1new=%g" % t1len
    return sc


def table_t1len():
    L = ["| t1_new_length | " + " | ".join("%.3g" % r for r in DST_RATES) + " |",
         "|---|" + "---|" * len(DST_RATES)]
    for t1len in T1_LENGTHS:
        cells = []
        for rate in DST_RATES:
            r = cached(t1len_scene(rate, t1len))
            if r is None or r.rc != 0 or not r.samples:
                cells.append("not run" if r is None else "rc %s" % r.rc)
                continue
            xs = [x["sxy"] for x in vlib.steady_samples(r, 1.0)]
            m, e = vlib.block_mean(xs)
            cells.append("%s ± %s (%.0f%% high)" % (vlib.fmt(m), vlib.fmt(e, 2),
                                                   100 * sum(x > 0.007 for x in xs) / len(xs)))
        L.append("| %s | %s |" % ("0.105 (default)" if t1len is None else "%g" % t1len,
                                  " | ".join(cells)))
    return "\n".join(L)


# ---------------------------------------------------------------- worker

def work(max_group):
    lockdir = os.path.join(vlib.Config.cache_dir, "locks")
    os.makedirs(lockdir, exist_ok=True)
    for group, key, sc in plan():
        if group > max_group or vlib.is_cached(sc):
            continue
        lock = os.path.join(lockdir, vlib._key(sc) + ".lock")
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            continue  # another worker has it
        try:
            os.write(fd, ("%d %s\n" % (os.getpid(), key)).encode())
            os.close(fd)
            if "checkpoint" in sc and os.path.exists(sc["checkpoint"]["file"]):
                os.unlink(sc["checkpoint"]["file"])  # a stale one from an interrupted run
            r = vlib.run_scene(sc, timeout=7200)
            vlib.log("  [paper] group %d %s rc=%s %.0f s" % (group, key, r.rc, r.wall))
        finally:
            os.unlink(lock)
    return 0


# ---------------------------------------------------------------- analysis

def cached(sc):
    return vlib.run_scene(sc) if vlib.is_cached(sc) else None


def collect():
    """{(p0, v): [point]} with per-rate means over seeds; missing runs are counted."""
    curves, missing = {}, []
    for _, key, sc in plan():
        kind, p0, v, rate, seed = key
        if kind == "t1len":
            continue
        r = cached(sc)
        if r is None:
            missing.append(key)
            continue
        curves.setdefault((p0, v), {}).setdefault(rate, []).append((seed, kind, r))
    out = {}
    for (p0, v), by_rate in curves.items():
        pts = []
        for rate, runs in sorted(by_rate.items()):
            ok = [(s, k, r) for s, k, r in runs if r.rc == 0 and r.samples]
            if not ok:
                pts.append({"rate": rate, "n": 0, "rcs": [r.rc for _, _, r in runs]})
                continue
            strain = ok[0][2].last["strain"]
            skip = 1.0
            per = [flow.steady(r, skip) for _, _, r in ok]
            m, e = vlib.mean_err_over_seeds(per)
            aw = vlib.mean_err_over_seeds([vlib.block_mean(
                [s["sxy_aw"] for s in vlib.steady_samples(r, skip)]) for _, _, r in ok]) \
                if "sxy_aw" in ok[0][2].samples[0] else (float("nan"), float("nan"))
            pts.append({"rate": rate, "sxy": m, "err": e, "n": len(ok), "strain": strain,
                        "skip": skip, "per_seed": [x[0] for x in per],
                        "sxy_area": aw[0], "rcs": [r.rc for _, _, r in runs],
                        "wall": sum(r.wall for _, _, r in runs)})
        out[(p0, v)] = pts
    return out, missing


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


def report(doc, figdir):
    curves, missing = collect()
    sim_s = sum(r.wall for _, _, sc in plan() for r in [cached(sc)] if r is not None)
    os.makedirs(figdir, exist_ok=True)
    if curves:
        figures(curves, figdir)
        figure_viscosity(curves, os.path.join(figdir, "paper_viscosity.png"))
    n_all = len(plan())
    head = ("Weights sum %.4g set when the shear starts (preparation at 1/6), N = 100, Table I, "
            "seeds %s; mean of the per-seed steady means (strain after 1 discarded), ± the larger "
            "of the seed spread / sqrt(3) and the propagated block error. Runs: %d of %d in the "
            "campaign done%s, %.1f core-hours of simulation in all (t1_new_length runs included). "
            "Binary: %s."
            % (SUM, ", ".join(map(str, SEEDS)), n_all - len(missing), n_all,
               "" if not missing else " (missing: %s)" % "; ".join(
                   "%s p0=%g v=%g rate=%g seed %d" % k for k in missing[:12]) +
               (" ..." if len(missing) > 12 else ""), sim_s / 3600, vlib.version()))
    strains = ("Strain per run: 10 at rates >= 1e-3, 5 at 3e-4, 4 at 1e-4, 3 at 3e-5, 2 at 1e-5; "
               "10 for the three DST rates (v = 0.12; the run at 1.1e-4 stands in for 1e-4). "
               "A point with other than 3 seeds says so.")
    for p0, name in ((3.65, "paper_flow_365"), (3.9, "paper_flow_39"), (4.0, "paper_flow_40")):
        if any(q == p0 for q, _ in curves):
            vlib.replace_auto(doc, name, head + " " + strains + "\n\n" +
                              table_curves(curves, p0) + "\n\n" + table_slopes(curves, p0))
    rows = dst_rows()
    if any(r["ok"] for r in rows):
        figure_dst(rows, os.path.join(figdir, "paper_dst.png"))
        vlib.replace_auto(doc, "paper_dst", "Binary: %s.\n\n" % vlib.version() + table_dst(rows))
    vlib.replace_auto(doc, "paper_t1len", "Seed 1, 4 strain units per rate, first discarded, "
                      "weights sum %.4g; mean sxy ± se and the strain fraction with sxy > "
                      "0.007.\n\n" % SUM + table_t1len())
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


def dst_rows():
    rows = []
    for rate in DST_RATES:
        for s in SEEDS:
            sc = dst_scene(rate, s)
            r = cached(sc)
            if r is None or r.rc != 0 or not r.samples:
                rows.append({"rate": rate, "seed": s, "ok": False,
                             "rc": None if r is None else r.rc})
                continue
            xs = [x["sxy"] for x in vlib.steady_samples(r, 1.0)]
            m, e = vlib.block_mean(xs)
            aw = vlib.block_mean([x["sxy_aw"] for x in vlib.steady_samples(r, 1.0)])
            pos = [x for x in xs if x > 0]
            rows.append({"rate": rate, "seed": s, "ok": True, "mean": m, "err": e, "aw": aw,
                         "high": sum(x > 0.007 for x in xs) / len(xs), "switches": switches(xs),
                         "log": [math.log10(x) for x in pos], "strain": r.last["strain"],
                         "t1": r.last["t1_count"], "wall": r.wall, "res": r,
                         "ck": sc.get("checkpoint", {}).get("file")})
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
    for rate in DST_RATES:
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
    cols = {DST_RATES[0]: "C0", DST_RATES[1]: "C3", DST_RATES[2]: "C2"}
    for rate in DST_RATES:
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
    lo = min((r for r in snaps if r["rate"] == DST_RATES[0]), key=lambda r: r["res"].last["sxy"],
             default=None)
    hi = max((r for r in snaps if r["rate"] == DST_RATES[-1]), key=lambda r: r["res"].last["sxy"],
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
    ap.add_argument("--work", action="store_true", help="simulate the campaign's scenes")
    ap.add_argument("--report", action="store_true", help="write the tables from the cache")
    ap.add_argument("--max-group", type=int, default=99, help="stop after this priority group")
    ap.add_argument("--tissued", default=None)
    ap.add_argument("--cache", default=os.path.join(vlib.REPO, "build-val", "vcache"))
    ap.add_argument("--doc", default=os.path.join(vlib.REPO, "docs", "VALIDATION.md"))
    ap.add_argument("--figdir", default=os.path.join(vlib.REPO, "docs", "validation"))
    a = ap.parse_args()
    vlib.Config.tissued = vlib.find_tissued(a.tissued)
    vlib.Config.cache_dir = a.cache
    os.makedirs(a.cache, exist_ok=True)
    t0 = time.time()
    rc = 0
    if a.work:
        rc = work(a.max_group)
    if a.report:
        report(a.doc, a.figdir)
    vlib.log("paper.py: %.0f s" % (time.time() - t0))
    return rc


if __name__ == "__main__":
    sys.exit(main())
