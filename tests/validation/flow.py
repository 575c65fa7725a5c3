"""Flow curves, yield stress and the DST signature.

Steady-state stress: mean of sxy (plain mean over cells, the paper's) over the
strain after a transient, block-averaged; runs report sxy versus strain from 0.
"""
import json
import math
import os

import vlib

# The literal weights sum w = l / (12 L_T); the engine's default is 2/7 (section 3), so the
# parts that study the literal convention name it.
LITERAL = 1.0 / 6.0


def _samples_every(rate, dt=0.01, ds=0.01):
    return max(1, int(round(ds / (rate * dt))))


def flow_scene(p0, v, rate, strain, seed=1, cells=100, ds=0.01, mws=None, name=None):
    """A steady-shear run. mws (motility_weight_sum; None: the engine's default 2/7) is set
    when the shear stage starts; the preparation has its own sum, 1/6 (with a sum of 1 the
    preparation at v = 4 inverts a cell within 40 steps at dt = 0.01, even with sub-steps;
    at 2/7 a cell collapses at p0 >= 4.0)."""
    dyn = {"max_substeps": 10}
    stage = {"for": {"strain": strain}}
    if mws is not None:
        stage["set"] = {"motility_weight_sum": mws}
    return vlib.scene(cells=cells, p0=p0, v=v, shear_rate=rate, seed=seed,
                      every=_samples_every(rate, ds=ds), dynamics=dyn,
                      stages=[stage],
                      name=name or "flow p0=%g v=%g rate=%g S=%g s=%d%s" % (
                          p0, v, rate, strain, seed, "" if mws is None else " mws=%g" % mws))


def steady(r, skip):
    ss = vlib.steady_samples(r, skip)
    return vlib.block_mean([s["sxy"] for s in ss])


def short(checks):
    """(b) yield stress at v = 0 versus a flowing active tissue, p0 = 3.65, N = 64."""
    strain, skip = 1.2, 0.6
    pas3 = vlib.run_scene(flow_scene(3.65, 0.0, 1e-3, strain, cells=64))
    pas4 = vlib.run_scene(flow_scene(3.65, 0.0, 1e-4, strain, cells=64))
    act4 = vlib.run_scene(flow_scene(3.65, 1.0, 1e-4, strain, cells=64))
    rs = {"passive 1e-3": pas3, "passive 1e-4": pas4, "active v=1 1e-4": act4}
    for k, r in rs.items():
        checks.check("yield %s runs" % k, r.rc == 0 and not r.has_nonfinite(), "rc=%s" % r.rc)
    if any(r.rc != 0 for r in rs.values()):
        return {}
    s3, s4, a4 = steady(pas3, skip)[0], steady(pas4, skip)[0], steady(act4, skip)[0]
    checks.check("yield stress plateau at v=0", s3 > 0.05 and s4 > 0.05 and 0.5 < s4 / s3 < 2.0,
                 "mean sxy over strain %g..%g: rate 1e-3 %.4f, rate 1e-4 %.4f (ratio %.2f; "
                 "Newtonian would give 0.1)" % (skip, strain, s3, s4, s4 / s3))
    checks.check("active tissue flows at low rate", a4 < 0.5 * s4,
                 "v=1.0 rate 1e-4: %.4f < 0.5 x passive %.4f" % (a4, s4))
    return {"passive_1e-3": s3, "passive_1e-4": s4, "active_1e-4": a4}


# ---------------------------------------------------------------- flow curves

FLOW_SETS = [
    # (p0, v, rates, strain per run, transient to discard)
    (3.65, 0.0, [1e-1, 1e-2, 1e-3, 1e-4], 3.0, 1.0),
    (3.65, 0.3, [1e-1, 1e-2, 1e-3, 1e-4], 3.0, 1.0),
    (3.65, 1.0, [1e-1, 1e-2, 1e-3, 1e-4], 3.0, 1.0),
    (3.9, 0.0, [1e-1, 1e-2, 1e-3, 1e-4], 3.0, 1.0),
    (3.9, 0.04, [1e-1, 1e-2, 1e-3, 1e-4], 3.0, 1.0),
    (3.9, 0.12, [1e-1, 1e-2, 1e-3, 1e-4], 3.0, 1.0),
    (3.9, 0.4, [1e-1, 1e-2, 1e-3, 1e-4], 3.0, 1.0),
]


def full_flow(sets=None, seeds=(1,), strain_override=None):
    out = []
    for p0, v, rates, strain, skip in (sets or FLOW_SETS):
        if strain_override:
            strain = strain_override
        for rate in rates:
            res = vlib.run_many([flow_scene(p0, v, rate, strain, seed=s, mws=LITERAL)
                                 for s in seeds])
            ok = [r for r in res if r.rc == 0 and r.samples]
            st = vlib.mean_err_over_seeds([steady(r, skip) for r in ok]) if ok else (
                float("nan"), float("nan"))
            out.append({"p0": p0, "v": v, "rate": rate, "sxy": st[0], "err": st[1],
                        "n": len(ok), "rcs": [r.rc for r in res], "strain": strain,
                        "skip": skip, "wall": sum(r.wall for r in res)})
    return out


def slopes(points):
    """G = dlog sxy / dlog rate between neighbouring rates of one (p0, v) curve."""
    pts = sorted((p["rate"], p["sxy"]) for p in points if p["sxy"] > 0)
    return [(math.sqrt(a[0] * b[0]), math.log(b[1] / a[1]) / math.log(b[0] / a[0]))
            for a, b in zip(pts, pts[1:])]


def figure_flow(flow, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(8, 3.2))
    for i, p0 in enumerate([3.65, 3.9]):
        vs = sorted({f["v"] for f in flow if f["p0"] == p0})
        for v in vs:
            pts = sorted([f for f in flow if f["p0"] == p0 and f["v"] == v],
                         key=lambda f: f["rate"])
            ax[i].errorbar([f["rate"] for f in pts], [max(f["sxy"], 1e-6) for f in pts],
                           yerr=[f["err"] for f in pts], fmt="o-", ms=3, label="v=%g" % v)
        ax[i].set_xscale("log")
        ax[i].set_yscale("log")
        ax[i].set_xlabel("shear rate")
        ax[i].set_ylabel("steady sxy")
        ax[i].set_title("p0 = %g" % p0, fontsize=9)
        ax[i].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def table_flow(flow):
    L = ["| p0 | v | shear rate | strain run (discarded) | steady sxy ± se | eta = sxy/rate | "
         "G to next rate | exit codes | wall s |", "|---|---|---|---|---|---|---|---|---|"]
    groups = {}
    for f in flow:
        groups.setdefault((f["p0"], f["v"]), []).append(f)
    for (p0, v), pts in groups.items():
        g = dict(slopes(pts))
        pts = sorted(pts, key=lambda f: f["rate"])
        gl = [s for _, s in sorted(g.items())]
        for i, f in enumerate(pts):
            L.append("| %g | %g | %g | %g (%g) | %s ± %s | %s | %s | %s | %.0f |" % (
                p0, v, f["rate"], f["strain"], f["skip"], vlib.fmt(f["sxy"]),
                vlib.fmt(f["err"]), vlib.fmt(f["sxy"] / f["rate"]),
                "%.2f" % gl[i] if i < len(gl) else "", f["rcs"], f["wall"]))
    return "\n".join(L)


# ---------------------------------------------------------------- DST

DST_RATES = [5.14e-5, 7.36e-5, 1.1e-4]


def full_dst(strain=3.0, mws=None, seed=1):
    """Stress versus strain at the three DST rates; a checkpoint at the end of each
    run (the HDF5 layer's scene key) gives the snapshot pictures."""
    out = []
    for rate in DST_RATES:
        sc = flow_scene(3.9, 0.12, rate, strain, seed=seed, mws=mws, ds=0.005)
        ck = None
        if vlib.Config.cache_dir and vlib.has_h5():
            ck = os.path.join(vlib.Config.cache_dir, "ck-dst-%g-%s-%g-%d.h5" % (
                rate, mws, strain, seed))
            sc["checkpoint"] = {"file": ck}
            if not vlib.is_cached(sc) and os.path.exists(ck):
                os.unlink(ck)
        r = vlib.run_scene(sc, timeout=3600)
        out.append({"rate": rate, "res": r, "mws": mws,
                    "ck": ck if ck and os.path.exists(ck) else None})
    return out


def dst_stats(d, skip=1.0):
    rows = []
    for x in d:
        r = x["res"]
        if r.rc != 0 or not r.samples:
            rows.append({"rate": x["rate"], "ok": False, "rc": r.rc})
            continue
        ss = vlib.steady_samples(r, skip)
        sx = [s["sxy"] for s in ss]
        m, e = vlib.block_mean(sx)
        pos = [s for s in sx if s > 0]
        logs = [math.log10(s) for s in pos]
        lm = sum(logs) / len(logs) if logs else float("nan")
        lsd = math.sqrt(sum((l - lm) ** 2 for l in logs) / len(logs)) if logs else float("nan")
        rows.append({"rate": x["rate"], "ok": True, "mean": m, "err": e,
                     "min": min(sx), "max": max(sx), "frac_neg": 1 - len(pos) / len(sx),
                     "log_mean": lm, "log_sd": lsd, "strain": r.last["strain"],
                     "wall": r.wall, "t1": r.last["t1_count"], "mws": x["mws"]})
    return rows


def figure_dst(d, path, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    snaps = [x for x in d if x.get("ck")]
    if snaps:
        fig = plt.figure(figsize=(8, 6.2))
        ax = [fig.add_subplot(2, 2, 1), fig.add_subplot(2, 2, 2)]
        for k, x in enumerate([snaps[0], snaps[-1]]):
            a = fig.add_subplot(2, 2, 3 + k)
            try:
                draw_snapshot(x["ck"], a, "end of run, rate %.3g: edge width ~ tension"
                              % x["rate"])
            except Exception as e:  # keep the figure if a snapshot cannot be read
                a.set_title("snapshot unreadable: %s" % e, fontsize=6)
    else:
        fig, ax = plt.subplots(1, 2, figsize=(8, 3.2))
    for x, col in zip(d, ["C0", "C3", "C2"]):
        r = x["res"]
        if r.rc != 0 or not r.samples:
            continue
        ax[0].plot(r.col("strain"), r.col("sxy"), color=col, lw=0.6, label="%.3g" % x["rate"])
        pos = [s["sxy"] for s in r.samples if s["strain"] >= 1.0 and s["sxy"] > 0]
        if pos:
            import numpy as np
            ax[1].hist(np.log10(pos), bins=30, histtype="step", color=col, density=True)
    ax[0].set_xlabel("strain")
    ax[0].set_ylabel("sxy")
    ax[0].legend(fontsize=7, title="shear rate", title_fontsize=7)
    ax[1].set_xlabel("log10 sxy (strain > 1)")
    ax[1].set_ylabel("density")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=64)
    plt.close(fig)


def table_dst(rows, label):
    L = ["| convention | shear rate | strain run | mean sxy ± se (after strain 1) | min .. max | "
         "log10 sxy mean (sd) | T1s | wall s |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if not r["ok"]:
            L.append("| %s | %g | failed rc=%s | | | | | |" % (label, r["rate"], r["rc"]))
            continue
        L.append("| %s | %g | %.2f | %.4f ± %.4f | %.4f .. %.4f | %.2f (%.2f) | %d | %.0f |" % (
            label, r["rate"], r["strain"], r["mean"], r["err"], r["min"], r["max"],
            r["log_mean"], r["log_sd"], r["t1"], r["wall"]))
    return "\n".join(L)


def draw_snapshot(ck_path, ax, title):
    """Draw the tissue of a checkpoint: edge width proportional to its tension
    T_a + T_b (T = kP (P - P0), tensile > 0), compressive edges thin grey."""
    import h5py
    import numpy as np
    with h5py.File(ck_path, "r") as f:
        st = f["checkpoint/state"]
        a = st.attrs
        Lx, Ly, gamma = float(a["Lx"]), float(a["Ly"]), float(a["gamma"])
        n = int(a["n_cells"])
        x, y = st["x"][()], st["y"][()]
        off, idx = st["cell_offsets"][()], st["cell_indices"][()]
        A0 = st["A0"][()]
        scene = json.loads(f["checkpoint/protocol/scene_json"][()])
    p0 = scene.get("tissue", {}).get("p0", 3.9)
    kP = scene.get("tissue", {}).get("kP", 1.0)
    delta = math.fmod(gamma * Ly, Lx)
    polys, tension = [], np.zeros(n)
    for c in range(n):
        vs = idx[off[c]:off[c + 1]]
        px, py = [x[vs[0]]], [y[vs[0]]]
        for i in range(len(vs) - 1):
            a_, b_ = vs[i], vs[i + 1]
            dx, dy = x[b_] - x[a_], y[b_] - y[a_]
            if dy > Ly / 2:
                dy -= Ly
                dx -= delta
            elif dy < -Ly / 2:
                dy += Ly
                dx += delta
            dx -= Lx * math.floor(dx / Lx + 0.5)
            px.append(px[-1] + dx)
            py.append(py[-1] + dy)
        P = sum(math.hypot(px[(i + 1) % len(px)] - px[i], py[(i + 1) % len(py)] - py[i])
                for i in range(len(px)))
        tension[c] = kP * (P - p0 * math.sqrt(A0[c]))
        polys.append((px, py, vs))
    # edge -> the two cells it separates
    edge_cells = {}
    for c, (_, _, vs) in enumerate(polys):
        for i in range(len(vs)):
            e = tuple(sorted((int(vs[i]), int(vs[(i + 1) % len(vs)]))))
            edge_cells.setdefault(e, []).append(c)
    tmax = max(1e-12, max(sum(tension[c] for c in cs) for cs in edge_cells.values()))
    for c, (px, py, vs) in enumerate(polys):
        for i in range(len(vs)):
            e = tuple(sorted((int(vs[i]), int(vs[(i + 1) % len(vs)]))))
            t = sum(tension[k] for k in edge_cells[e])
            j = (i + 1) % len(vs)
            xs, ys = [px[i], px[j]], [py[i], py[j]]
            if t > 0:
                ax.plot(xs, ys, "k-", lw=0.2 + 3.0 * t / tmax, solid_capstyle="round")
            else:
                ax.plot(xs, ys, "-", color="0.7", lw=0.3)
    ax.set_aspect("equal")
    ax.set_xlim(-1, Lx + 1)
    ax.set_ylim(-1, Ly + 1)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=8)


# ---------------------------------------------------------------- DST window vs convention

WINDOW_EXTRA = {LITERAL: [1.5e-5, 3e-5, 3e-4, 1e-3], 1.0: [2e-4, 5e-4, 1e-3, 3e-3]}


def full_window(dst_strain=3.0, extra_strain=2.0):
    """Flow curve at p0 = 3.9, v = 0.12 under both motility_weight_sum conventions:
    the three DST runs (reused from the dst parts) plus extra rates."""
    out = {}
    for mws in (LITERAL, 1.0):
        pts = []
        for x in dst_stats(full_dst(strain=dst_strain, mws=mws)):
            if x["ok"]:
                pts.append({"rate": x["rate"], "sxy": x["mean"], "err": x["err"],
                            "strain": x["strain"], "log_sd": x["log_sd"]})
        for rate in WINDOW_EXTRA[mws]:
            r = vlib.run_scene(flow_scene(3.9, 0.12, rate, extra_strain, mws=mws, ds=0.005),
                               timeout=3600)
            if r.rc == 0 and r.samples:
                m, e = steady(r, 1.0)
                pos = [s["sxy"] for s in vlib.steady_samples(r, 1.0) if s["sxy"] > 0]
                logs = [math.log10(s) for s in pos]
                lm = sum(logs) / len(logs) if logs else float("nan")
                lsd = math.sqrt(sum((l - lm) ** 2 for l in logs) / len(logs)) if logs else \
                    float("nan")
                pts.append({"rate": rate, "sxy": m, "err": e, "strain": r.last["strain"],
                            "log_sd": lsd})
        out[mws] = sorted(pts, key=lambda p: p["rate"])
    return out


def figure_window(w, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    for mws, m in [(LITERAL, "o-"), (1.0, "s-")]:
        pts = w[mws]
        ax.errorbar([p["rate"] for p in pts], [max(p["sxy"], 1e-6) for p in pts],
                    yerr=[p["err"] for p in pts], fmt=m, ms=3,
                    label="weights sum %s" % ("1/6" if mws == LITERAL else "1"))
    for r in DST_RATES:
        ax.axvline(r, color="gray", lw=0.5, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("shear rate")
    ax.set_ylabel("steady sxy (strain > 1)")
    ax.set_title("p0=3.9, v=0.12, N=100 (dotted: paper's DST rates)", fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def table_window(w):
    L = ["| weights sum | shear rate | strain run | steady sxy ± se (strain > 1) | eta | "
         "log10 sxy sd | G to next rate |", "|---|---|---|---|---|---|---|"]
    for mws in (LITERAL, 1.0):
        pts = w[mws]
        g = slopes([{"rate": p["rate"], "sxy": p["sxy"]} for p in pts])
        for i, p in enumerate(pts):
            L.append("| %s | %.3g | %.1f | %s ± %s | %s | %.2f | %s |" % (
                "1/6" if mws == LITERAL else "1", p["rate"], p["strain"], vlib.fmt(p["sxy"]),
                vlib.fmt(p["err"]), vlib.fmt(p["sxy"] / p["rate"]), p["log_sd"],
                "%.2f" % g[i][1] if i < len(g) else ""))
    return "\n".join(L)
