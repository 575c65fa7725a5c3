"""The speed/accuracy trade (issue 6.3): time step, integrator, sampling, size.

Every run is prepared at dt = 0.01 (the paper's), so all time steps start from
the same tissue; the stage then sets dt and the integrator. With v = 0 the
dynamics after preparation are deterministic, so case (a) compares sxy(strain)
curves point by point against the smallest dt.
"""
import math

import vlib

P0 = 3.65
RATE_A = 1e-3
DTS = [0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1]
INTEGRATORS = ["euler", "heun"]


def _det_scene(dt, integ, strain, ds, cells=100):
    every = int(round(ds / (RATE_A * dt)))
    return vlib.scene(cells=cells, p0=P0, v=0.0, shear_rate=RATE_A, every=every,
                      stages=[{"set": {"dt": dt, "integrator": integ},
                               "for": {"strain": strain}}],
                      name="det dt=%g %s S=%g" % (dt, integ, strain))


def _curve(r):
    return [(s["strain"], s["sxy"]) for s in r.samples if s["stage"] == 0]


def _interp(curve, x):
    # curve sorted by strain; linear interpolation
    lo, hi = 0, len(curve) - 1
    if x <= curve[0][0]:
        return curve[0][1]
    if x >= curve[-1][0]:
        return curve[-1][1]
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if curve[mid][0] <= x:
            lo = mid
        else:
            hi = mid
    (x0, y0), (x1, y1) = curve[lo], curve[hi]
    return y0 + (y1 - y0) * (x - x0) / (x1 - x0) if x1 > x0 else y0


def curve_errors(ref, test):
    """max |d sxy| / max |sxy_ref| and mean |d sxy| / mean |sxy_ref| over the ref grid."""
    diffs = [abs(_interp(test, x) - y) for x, y in ref]
    scale_max = max(abs(y) for _, y in ref)
    scale_mean = sum(abs(y) for _, y in ref) / len(ref)
    return max(diffs) / scale_max, (sum(diffs) / len(diffs)) / scale_mean


def _slope(xs, ys):
    lx = [math.log(x) for x in xs]
    ly = [math.log(max(y, 1e-300)) for y in ys]
    n = len(lx)
    mx, my = sum(lx) / n, sum(ly) / n
    return sum((a - mx) * (b - my) for a, b in zip(lx, ly)) / sum((a - mx) ** 2 for a in lx)


def short(checks):
    """(c) dt convergence of the deterministic case up to strain 0.1."""
    dts = [0.04, 0.02, 0.01, 0.005]
    ref_dt = 0.0025
    strain, ds = 0.1, 0.001
    ref = vlib.run_scene(_det_scene(ref_dt, "heun", strain, ds))
    checks.check("dt-convergence reference runs", ref.rc == 0 and not ref.has_nonfinite(),
                 "Heun dt=%g rc=%s" % (ref_dt, ref.rc))
    if ref.rc != 0:
        return {}
    # Compare the smooth part only: up to the first T1 of the reference or of the
    # run (a T1 is a jump whose strain shifts with dt, so it hides the order).
    refc = _curve(ref)
    out = {}
    for integ in INTEGRATORS:
        res = vlib.run_many([_det_scene(dt, integ, strain, ds) for dt in dts])
        errs = []
        for dt, r in zip(dts, res):
            if r.rc != 0:
                checks.check("dt-convergence %s dt=%g runs" % (integ, dt), False,
                             "rc=%s %s" % (r.rc, r.stderr[-200:]))
                errs.append(float("nan"))
                continue
            cut = min(first_t1(ref), first_t1(r)) - 2 * ds
            smooth = [(x, y) for x, y in refc if x < cut]
            if len(smooth) < 20:
                checks.check("dt-convergence %s dt=%g smooth part" % (integ, dt), False,
                             "a T1 at strain %.3f leaves too little smooth curve" % cut)
                errs.append(float("nan"))
                continue
            errs.append(curve_errors(smooth, _curve(r))[0])
        out[integ] = errs
        if any(not math.isfinite(e) for e in errs):
            continue
        sl = _slope(dts, errs)
        detail = "max rel. error before the first T1 " + ", ".join("dt=%g: %.1e" % (d, e) for d, e in zip(dts, errs))
        detail += "; log-log slope %.2f" % sl
        if integ == "euler":
            checks.check("dt-convergence Euler ~ first order",
                         all(a > b for a, b in zip(errs, errs[1:])) and 0.7 < sl < 1.5, detail)
        else:
            checks.check("dt-convergence Heun faster than Euler",
                         sl > 1.5 and errs[0] < 0.5 * out["euler"][0], detail)
    return out


def first_t1(r):
    """Strain of the first sample after a T1 (inf if none)."""
    return min([s["strain"] for s in r.samples if s["stage"] == 0 and s["t1_count"] > 0]
               + [float("inf")])


def full_det(strain=1.0, ds=0.001):
    """Case (a): sxy(strain) to strain 1 for every dt x integrator."""
    ref = vlib.run_scene(_det_scene(DTS[0], "heun", strain, ds))
    refc = _curve(ref)
    rows = []
    curves = {}
    for integ in INTEGRATORS:
        res = vlib.run_many([_det_scene(dt, integ, strain, ds) for dt in DTS])
        for dt, r in zip(DTS, res):
            row = {"integ": integ, "dt": dt, "rc": r.rc, "wall_per_strain": r.wall / strain}
            if r.rc == 0 and r.samples:
                c = _curve(r)
                curves[(integ, dt)] = c
                row["max_err"], row["mean_err"] = curve_errors(refc, c)
                # error over the smooth loading: up to the first T1 of the reference or
                # of this run (the T1s are jumps whose strain shifts with dt)
                row["cut"] = min(first_t1(ref), first_t1(r)) - 2 * ds
                pre = [(x, y) for x, y in refc if x < row["cut"]]
                row["max_err_elastic"] = curve_errors(pre, c)[0] if len(pre) > 1 else \
                    float("nan")
                row["t1"] = r.last["t1_count"]
            rows.append(row)
    return {"rows": rows, "curves": curves, "ref": refc, "strain": strain}


def _act_scene(dt, integ, seed, strain, every_strain=0.01, cells=100, every=None,
               rate=1e-2, v=0.5):
    if every is None:
        every = max(1, int(round(every_strain / (rate * dt))))
    return vlib.scene(cells=cells, p0=P0, v=v, shear_rate=rate, seed=seed, every=every,
                      stages=[{"set": {"dt": dt, "integrator": integ},
                               "for": {"strain": strain}}],
                      name="act dt=%g %s s=%d N=%d ev=%d" % (dt, integ, seed, cells, every))


def _act_stats(results, skip=1.0):
    """Per-seed block means of sxy and the T1 rate (per cell per unit time) after skip."""
    sx, t1 = [], []
    for r in results:
        if r.rc != 0:
            continue
        ss = vlib.steady_samples(r, skip)
        sx.append(vlib.block_mean([s["sxy"] for s in ss]))
        n = r.scene["tissue"]["cells"]
        # T1 rate from the count over blocks of time
        rates = []
        for a, b in zip(ss, ss[1:]):
            if b["time"] > a["time"]:
                rates.append((b["t1_count"] - a["t1_count"]) / (b["time"] - a["time"]) / n)
        t1.append(vlib.block_mean(rates))
    if not sx:
        return None
    return {"sxy": vlib.mean_err_over_seeds(sx), "t1": vlib.mean_err_over_seeds(t1),
            "nseeds": len(sx)}


def full_act(seeds=(1, 2), strain=10.0, dts=None):
    """Case (b): active steady state (p0 3.65, v 0.5, rate 1e-2)."""
    dts = dts or DTS
    rows = []
    for integ in INTEGRATORS:
        for dt in dts:
            res = vlib.run_many([_act_scene(dt, integ, s, strain) for s in seeds])
            st = _act_stats(res)
            rows.append({"integ": integ, "dt": dt, "stats": st,
                         "rcs": [r.rc for r in res],
                         "wall_per_strain": sum(r.wall for r in res) / len(res) / strain})
    ref = next((r["stats"] for r in rows if r["integ"] == "heun" and r["dt"] == dts[0]), None)
    for r in rows:
        st = r["stats"]
        if st and ref:
            (m, e), (m0, e0) = st["sxy"], ref["sxy"]
            r["sxy_err"] = (m - m0) / m0
            r["sxy_err_sig"] = math.sqrt(e ** 2 + e0 ** 2) / abs(m0)
            (m, e), (m0, e0) = st["t1"], ref["t1"]
            r["t1_err"] = (m - m0) / m0 if m0 else float("nan")
            r["t1_err_sig"] = math.sqrt(e ** 2 + e0 ** 2) / abs(m0) if m0 else float("nan")
    return {"rows": rows, "seeds": list(seeds), "strain": strain}


def full_sampling(strain=10.0):
    rows = []
    for every in [1, 10, 100, 1000]:
        res = vlib.run_many([_act_scene(0.01, "euler", 1, strain, every=every)])
        st = _act_stats(res)
        rows.append({"every": every, "stats": st, "wall": res[0].wall,
                     "nsamples": len(res[0].samples)})
    return rows


def full_size(strain=5.0):
    rows = []
    for n in [100, 400, 1600]:
        res = vlib.run_many([_act_scene(0.01, "euler", 1, strain, cells=n)])
        st = _act_stats(res)
        steps = res[0].last["step"] if res[0].samples else 0
        rows.append({"cells": n, "stats": st, "wall": res[0].wall, "steps": steps,
                     "wall_per_strain": res[0].wall / strain})
    return rows


def recommend(det, act):
    """Largest dt (per integrator) whose error stays under 1% and 5%."""
    out = {}
    for integ in INTEGRATORS:
        for tol in (0.01, 0.05):
            ok_det = [r["dt"] for r in det["rows"] if r["integ"] == integ and
                      r.get("mean_err") is not None and r["mean_err"] < tol]
            ok_det_max = [r["dt"] for r in det["rows"] if r["integ"] == integ and
                          r.get("max_err") is not None and r["max_err"] < tol]
            ok_act = []
            if act:
                # an active point passes if its deviation is below tol within one sigma
                ok_act = [r["dt"] for r in act["rows"] if r["integ"] == integ and
                          r.get("sxy_err") is not None and
                          abs(r["sxy_err"]) - r["sxy_err_sig"] < tol and
                          (not math.isfinite(r.get("t1_err", float("nan"))) or
                           abs(r["t1_err"]) - r["t1_err_sig"] < tol)]
            # largest dt such that it and every smaller dt pass
            def largest(ok, dts):
                best = None
                for d in sorted(dts):
                    if d in ok:
                        best = d
                    else:
                        break
                return best
            dts_all = sorted({r["dt"] for r in det["rows"] if r["integ"] == integ})
            out[(integ, tol)] = {
                "det_mean": largest(ok_det, dts_all),
                "det_max": largest(ok_det_max, dts_all),
                "act": largest(ok_act, sorted({r["dt"] for r in act["rows"]
                                               if r["integ"] == integ})) if act else None}
    return out


def figure_det(det, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(8, 3.2))
    ax[0].plot([x for x, _ in det["ref"]], [y for _, y in det["ref"]], "k-", lw=1.5,
               label="Heun dt=0.001 (ref)")
    for dt, col in [(0.01, "C0"), (0.05, "C1"), (0.1, "C3")]:
        c = det["curves"].get(("euler", dt))
        if c:
            ax[0].plot([x for x, _ in c], [y for _, y in c], color=col, lw=0.8,
                       label="Euler dt=%g" % dt)
    ax[0].set_xlabel("strain")
    ax[0].set_ylabel("sxy")
    ax[0].legend(fontsize=7)
    for integ, m in [("euler", "o"), ("heun", "s")]:
        rs = [r for r in det["rows"] if r["integ"] == integ and r.get("mean_err") is not None
              and r["dt"] > 0.001]
        ax[1].loglog([r["dt"] for r in rs], [max(r["mean_err"], 1e-12) for r in rs], m + "-",
                     ms=3, label="%s mean" % integ)
        ax[1].loglog([r["dt"] for r in rs], [max(r["max_err_elastic"], 1e-12) for r in rs],
                     m + ":", ms=3, label="%s max, before the first T1" % integ)
    ax[1].axhline(0.01, color="gray", lw=0.5)
    ax[1].axhline(0.05, color="gray", lw=0.5)
    ax[1].set_xlabel("dt")
    ax[1].set_ylabel("relative error vs ref")
    ax[1].legend(fontsize=6)
    fig.suptitle("Deterministic case: v=0, p0=3.65, rate 1e-3, N=100", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def tables(det, act, sampling, size, rec):
    L = []
    L.append("Case (a), deterministic (v = 0, p0 = 3.65, shear rate 1e-3, N = 100, strain 0 to %g; "
             "reference Heun dt = 0.001; errors relative: max |d sxy| / max |sxy_ref|, "
             "mean |d sxy| / mean |sxy_ref|):" % det["strain"])
    L.append("")
    L.append("| integrator | dt | wall s / strain unit | max error | max error before the first "
             "T1 (strain) | mean error | T1s |")
    L.append("|---|---|---|---|---|---|---|")
    for r in det["rows"]:
        if r.get("max_err") is None:
            L.append("| %s | %g | %.2f | rc=%s | | | |" % (r["integ"], r["dt"],
                                                          r["wall_per_strain"], r["rc"]))
            continue
        L.append("| %s | %g | %.2f | %s | %s | %s | %d |" % (
            r["integ"], r["dt"], r["wall_per_strain"], vlib.fmt(r["max_err"]),
            "%s (%.3f)" % (vlib.fmt(r["max_err_elastic"]), r["cut"]), vlib.fmt(r["mean_err"]),
            r["t1"]))
    if act:
        L.append("")
        L.append("Case (b), active steady state (p0 = 3.65, v = 0.5, shear rate 1e-2, N = 100, "
                 "strain %g per seed, first strain unit discarded, seeds %s; reference Heun dt = %g; "
                 "± is the standard error from block averages and seeds):"
                 % (act["strain"], act["seeds"], act["rows"][0]["dt"]))
        L.append("")
        L.append("| integrator | dt | wall s / strain unit | mean sxy | rel. dev. | T1 rate /cell/time "
                 "| rel. dev. | exit codes |")
        L.append("|---|---|---|---|---|---|---|---|")
        for r in act["rows"]:
            st = r["stats"]
            if not st:
                L.append("| %s | %g | %.2f | failed | | | | %s |" % (
                    r["integ"], r["dt"], r["wall_per_strain"], r["rcs"]))
                continue
            L.append("| %s | %g | %.2f | %.4f ± %.4f | %+.1f%% ± %.1f%% | %.4f ± %.4f | "
                     "%+.1f%% ± %.1f%% | %s |" % (
                         r["integ"], r["dt"], r["wall_per_strain"], st["sxy"][0], st["sxy"][1],
                         100 * r.get("sxy_err", float("nan")),
                         100 * r.get("sxy_err_sig", float("nan")),
                         st["t1"][0], st["t1"][1], 100 * r.get("t1_err", float("nan")),
                         100 * r.get("t1_err_sig", float("nan")), r["rcs"]))
    if sampling:
        L.append("")
        L.append("Sampling cost (case (b) at dt = 0.01, Euler, seed 1, strain 10): the stress is "
                 "computed only on sampled steps.")
        L.append("")
        L.append("| sample every | samples | wall s | mean sxy (after strain 1) |")
        L.append("|---|---|---|---|")
        for r in sampling:
            st = r["stats"]
            L.append("| %d | %d | %.2f | %s |" % (
                r["every"], r["nsamples"], r["wall"],
                "%.4f ± %.4f" % st["sxy"] if st else "failed"))
    if size:
        L.append("")
        L.append("System size (case (b) at dt = 0.01, Euler, seed 1, strain 5, samples every "
                 "strain 0.01):")
        L.append("")
        L.append("| N | wall s / strain unit | steps/s | mean sxy (after strain 1) | "
                 "T1 rate /cell/time |")
        L.append("|---|---|---|---|---|")
        for r in size:
            st = r["stats"]
            L.append("| %d | %.2f | %.0f | %s | %s |" % (
                r["cells"], r["wall_per_strain"], r["steps"] / r["wall"] if r["wall"] else 0,
                "%.4f ± %.4f" % st["sxy"] if st else "failed",
                "%.4f ± %.4f" % st["t1"] if st else ""))
    if rec:
        L.append("")
        L.append("Recommendation: the largest dt for which this and every smaller dt stay under "
                 "the tolerance (case (a) mean error, case (a) max error, case (b) mean stress "
                 "and T1 rate deviation less one standard error):")
        L.append("")
        L.append("| integrator | tolerance | (a) mean error | (a) max error | (b) steady state |")
        L.append("|---|---|---|---|---|")
        for (integ, tol), v in sorted(rec.items()):
            L.append("| %s | %g%% | %s | %s | %s |" % (
                integ, 100 * tol, v["det_mean"], v["det_max"], v["act"]))
    return "\n".join(L)
