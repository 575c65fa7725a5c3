"""Rigidity transition at zero activity and zero shear (paper: p0* ~ 3.81).

After the paper's preparation the tissue relaxes at v = 0 with no shear; below
p0* cells cannot reach their target shape (energy stays finite, the mean shape
index q is pinned near 3.81), above it they do (energy -> 0, q -> p0).

max_substeps > 1 is set because at p0 >= ~4.05 the very first preparation step
from the regular lattice exceeds the default move guard at dt = 0.01 (a finding
reported in docs/VALIDATION.md); sub-stepping only acts on steps that need it.
"""
import vlib

SHORT_P0 = [3.6, 3.7, 3.75, 3.85, 3.95, 4.05]
FULL_P0 = [3.5, 3.55, 3.6, 3.65, 3.7, 3.75, 3.78, 3.8, 3.82, 3.84, 3.86, 3.88, 3.9, 3.95,
           4.0, 4.05, 4.1]
FULL_SEEDS = [1, 2, 3]


def _scene(p0, seed, relax, cells=100):
    return vlib.scene(cells=cells, p0=p0, seed=seed, v=0.0, shear_rate=0.0,
                      stages=[{"for": {"time": relax}}], every=int(relax / 0.01 / 10),
                      dynamics={"max_substeps": 10},
                      name="rigidity p0=%g seed=%d T=%g" % (p0, seed, relax))


def short(checks):
    relax = 200.0
    res = vlib.run_many([_scene(p0, 1, relax) for p0 in SHORT_P0])
    rows = []
    for p0, r in zip(SHORT_P0, res):
        if r.rc != 0 or not r.samples:
            checks.check("rigidity p0=%g runs" % p0, False, "rc=%s %s" % (r.rc, r.stderr[-200:]))
            continue
        e, q = r.last["energy"], r.last["shape_index"]
        rows.append((p0, e, q))
        if p0 < 3.81:
            checks.check("rigidity solid p0=%g" % p0, e > 1e-3 and 3.78 < q < 3.84,
                         "energy/cell %.2e > 1e-3 and q %.4f pinned in (3.78, 3.84)" % (e, q))
        elif p0 > 3.9:
            checks.check("rigidity fluid p0=%g" % p0, e < 1e-4 and abs(q - p0) < 0.01,
                         "energy/cell %.2e < 1e-4 and |q - p0| = %.4f < 0.01" % (e, abs(q - p0)))
    # Monotone: the energy falls as p0 rises through the transition.
    es = [e for _, e, _ in rows]
    checks.check("rigidity energy decreases with p0", all(a > b for a, b in zip(es, es[1:])),
                 "energies " + ", ".join("%.1e" % e for e in es))
    return rows


def full():
    """3 seeds x FULL_P0, relaxation 1000 time units, samples along the way."""
    relax = 1000.0
    scenes, keys = [], []
    for p0 in FULL_P0:
        for s in FULL_SEEDS:
            scenes.append(_scene(p0, s, relax))
            keys.append((p0, s))
    res = vlib.run_many(scenes)
    data = {}
    for (p0, s), r in zip(keys, res):
        data.setdefault(p0, []).append(r)
    rows = []
    for p0 in FULL_P0:
        rs = [r for r in data[p0] if r.rc == 0 and r.samples]
        es = [r.last["energy"] for r in rs]
        qs = [r.last["shape_index"] for r in rs]
        # energy at half the relaxation: shows whether it is still falling
        half = [r.samples[len(r.samples) // 2]["energy"] for r in rs]
        e_m, e_err = vlib.mean_err_over_seeds([(e, 0.0) for e in es])
        q_m, q_err = vlib.mean_err_over_seeds([(q, 0.0) for q in qs])
        h_m = sum(half) / len(half)
        rows.append({"p0": p0, "n": len(rs), "energy": e_m, "energy_err": e_err,
                     "q": q_m, "q_err": q_err, "energy_half": h_m,
                     "fails": len(data[p0]) - len(rs),
                     "wall": sum(r.wall for r in data[p0])})
    # p0*: first p0 where the mean energy per cell drops below 1e-4 (fluid criterion)
    # and where q leaves its plateau (q - p0 > 0 below, ~0 above)
    pstar_e = next((r["p0"] for r in rows if r["energy"] < 1e-4), None)
    pstar_q = next((r["p0"] for r in rows if abs(r["q"] - r["p0"]) < 0.01), None)
    return {"rows": rows, "pstar_energy": pstar_e, "pstar_q": pstar_q, "relax": relax}


def figure(d, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = d["rows"]
    p = [r["p0"] for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(8, 3.2))
    ax[0].errorbar(p, [r["q"] for r in rows], yerr=[r["q_err"] for r in rows], fmt="o-", ms=3)
    ax[0].plot([3.5, 4.1], [3.5, 4.1], "k--", lw=0.8, label="q = p0")
    ax[0].axvline(3.81, color="r", lw=0.8, ls=":", label="paper p0* 3.81")
    ax[0].set_xlabel("p0")
    ax[0].set_ylabel("mean shape index q")
    ax[0].legend(fontsize=7)
    ax[1].errorbar(p, [max(r["energy"], 1e-12) for r in rows],
                   yerr=[r["energy_err"] for r in rows], fmt="o-", ms=3, label="t = %g" % d["relax"])
    ax[1].plot(p, [max(r["energy_half"], 1e-12) for r in rows], "x:", ms=3,
               label="t = %g" % (d["relax"] / 2))
    ax[1].set_yscale("log")
    ax[1].axvline(3.81, color="r", lw=0.8, ls=":")
    ax[1].set_xlabel("p0")
    ax[1].set_ylabel("energy per cell")
    ax[1].legend(fontsize=7)
    fig.suptitle("Rigidity transition, v = 0, no shear, N = 100, 3 seeds", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def table(d):
    lines = ["| p0 | q (mean ± se, 3 seeds) | energy/cell at t=%g | at t=%g | failed runs |"
             % (d["relax"], d["relax"] / 2), "|---|---|---|---|---|"]
    for r in d["rows"]:
        lines.append("| %.2f | %.4f ± %.4f | %s ± %s | %s | %d |" % (
            r["p0"], r["q"], r["q_err"], vlib.fmt(r["energy"]), vlib.fmt(r["energy_err"]),
            vlib.fmt(r["energy_half"]), r["fails"]))
    lines.append("")
    lines.append("First p0 with energy/cell < 1e-4: **%s**; first p0 with |q - p0| < 0.01: **%s** "
                 "(paper: p0* ~ 3.81)." % (d["pstar_energy"], d["pstar_q"]))
    return "\n".join(lines)
