"""Stability at the extremes (issue 6.4).

A run passes if it either finishes (exit 0) with finite output and a valid
final tissue, or stops with exit 3 and the clear instability message, with no
NaN printed before. Anything else (another exit code, a hang, a NaN, an
invalid tissue) is a failure.

The final tissue is checked from an end-of-run checkpoint (`--checkpoint`,
read with h5py) when the binary has the HDF5 layer: every cell area > 0
(computed here from the vertex positions with the Lees-Edwards minimum image),
the area sum equal to Lx*Ly, V = 2N, 6N cell entries, every vertex in exactly
3 cells. Without HDF5 only the printed observables are checked.
"""
import json
import math
import os
import subprocess
import tempfile
import time

import vlib

HERE = os.path.dirname(os.path.abspath(__file__))
REGRESS = os.path.join(HERE, "regress")

SWEEP_DT = [0.01, 0.05, 0.1, 0.2]
SWEEP_V = [0, 1, 4, 10]
SWEEP_P0 = [3.0, 3.9, 4.5, 5.5]
SWEEP_RATE = [0, 0.1, 1]


def _has_checkpoint(_memo={}):
    if "v" not in _memo:
        p = subprocess.run([vlib.Config.tissued, "run", "--help"], capture_output=True,
                           text=True)
        ok = "--checkpoint" in (p.stdout + p.stderr)
        try:
            import h5py  # noqa: F401
        except ImportError:
            ok = False
        _memo["v"] = ok
    return _memo["v"]


def tissue_check(path):
    """Validity of the tissue in a checkpoint file; returns (ok, detail)."""
    import h5py
    import numpy as np
    with h5py.File(path, "r") as f:
        st = f["checkpoint/state"]
        a = st.attrs
        Lx, Ly, gamma = float(a["Lx"]), float(a["Ly"]), float(a["gamma"])
        n, nv = int(a["n_cells"]), int(a["n_vertices"])
        x, y = st["x"][()], st["y"][()]
        off, idx = st["cell_offsets"][()], st["cell_indices"][()]
    problems = []
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        return False, "non-finite vertex positions"
    if nv != 2 * n:
        problems.append("V=%d != 2N=%d" % (nv, 2 * n))
    if len(idx) != 6 * n:
        problems.append("%d cell entries != 6N" % len(idx))
    counts = np.bincount(idx, minlength=nv)
    if np.any(counts != 3):
        problems.append("%d vertices not in exactly 3 cells" % int(np.sum(counts != 3)))
    delta = math.fmod(gamma * Ly, Lx)
    areas = []
    for c in range(n):
        vs = idx[off[c]:off[c + 1]]
        px, py = [0.0], [0.0]
        for i in range(len(vs)):
            a_, b_ = vs[i], vs[(i + 1) % len(vs)]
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
        closure = math.hypot(px[-1], py[-1])
        if closure > 1e-6:
            problems.append("cell %d edges do not close (%.2e)" % (c, closure))
            break
        A = 0.5 * sum(px[i] * py[i + 1] - px[i + 1] * py[i] for i in range(len(vs)))
        areas.append(A)
    if areas:
        if min(areas) <= 0:
            problems.append("min area %.3e <= 0" % min(areas))
        if abs(sum(areas) - Lx * Ly) > 1e-6 * Lx * Ly:
            problems.append("area sum %.9g != box %.9g" % (sum(areas), Lx * Ly))
    return not problems, "; ".join(problems) or "valid (min area %.3g)" % min(areas)


def run_checked(sc, timeout=120, use_cache=True):
    """Run a scene and classify the outcome (cached like vlib.run_scene, keyed by
    the scene and the binary; the short mode runs with no cache)."""
    cpath = None
    if use_cache and vlib.Config.cache_dir:
        cpath = os.path.join(vlib.Config.cache_dir, vlib._key(sc) + "-checked.json")
        if os.path.exists(cpath):
            with open(cpath) as f:
                vlib.Config.n_cached += 1
                return json.load(f)
    out = _run_checked(sc, timeout)
    if cpath and out["rc"] != "hang":
        os.makedirs(vlib.Config.cache_dir, exist_ok=True)
        with open(cpath + ".tmp", "w") as f:
            json.dump(out, f)
        os.replace(cpath + ".tmp", cpath)
    return out


def _run_checked(sc, timeout):
    cmd = ["nice", "-n", str(vlib.Config.nice), vlib.Config.tissued, "run"]
    ck = None
    if _has_checkpoint():
        fd, ck = tempfile.mkstemp(suffix=".h5", prefix="tdval-")
        os.close(fd)
        os.unlink(ck)
        cmd += ["--checkpoint", ck]
    cmd.append("-")
    t0 = time.monotonic()
    try:
        p = subprocess.run(cmd, input=json.dumps(sc), capture_output=True, text=True,
                           timeout=timeout)
        rc, out, err = p.returncode, p.stdout, p.stderr
    except subprocess.TimeoutExpired:
        rc, out, err = "hang", "", "no exit within %ss" % timeout
    wall = time.monotonic() - t0
    nan = False
    nlines = 0
    last_t1 = 0
    for line in out.splitlines():
        if not line.strip():
            continue
        nlines += 1
        if "nan" in line.lower() or "inf" in line.lower():
            nan = True
        else:
            try:
                d = json.loads(line)
                if any(isinstance(v, float) and not math.isfinite(v) for v in d.values()):
                    nan = True
                last_t1 = d.get("t1_count", last_t1)
            except ValueError:
                nan = True
    tissue = None
    if ck and os.path.exists(ck):
        try:
            tissue = tissue_check(ck)
        except Exception as e:  # a corrupt checkpoint is a finding, not a crash of the suite
            tissue = (False, "checkpoint unreadable: %s" % e)
        os.unlink(ck)
    # the instability message is the stderr line naming the step (a summary line follows it)
    lines = [l for l in err.strip().splitlines() if l.strip()]
    msg = next((l for l in lines if "step " in l and ("instab" in l or "cannot build" in l
                                                       or "cause" in l)),
               lines[-1] if lines else "")
    if rc == 0:
        ok = not nan and nlines > 0 and (tissue is None or tissue[0])
        kind = "ok" if ok else "INVALID"
    elif rc == 3:
        clear = "step" in msg and ("cause" in msg or "unstable" in msg.lower())
        ok = not nan and clear
        kind = "unstable-prep" if "cannot build" in msg or "prepar" in msg else "unstable"
        if not ok:
            kind = "UNCLEAR-3"
    else:
        ok, kind = False, "CRASH rc=%s" % rc
    if nan:
        kind += "+NaN"
    vlib.Config.total_sim_wall += wall
    vlib.Config.n_runs += 1
    return {"rc": rc, "ok": ok, "kind": kind, "nan": nan, "msg": msg[:300],
            "tissue": tissue, "wall": wall, "lines": nlines, "last_t1": last_t1}


def sweep_scene(dt, v, p0, rate, cells=16, steps=3000, seed=1, substeps=1, prep_substeps=10):
    """Preparation at the paper's dt = 0.01, with sub-steps allowed (else the paper's
    preparation itself stops at p0 >= ~4.05, see regress/); the extreme parameters and
    the stage's max_substeps are set when the stage starts."""
    st = {"set": {"dt": dt, "v": v, "shear_rate": rate, "max_substeps": substeps},
          "for": {"steps": steps}}
    return vlib.scene(cells=cells, p0=p0, seed=seed, v=0.0, shear_rate=0.0, dt=0.01,
                      stages=[st], every=100, dynamics={"max_substeps": prep_substeps},
                      name="stab dt=%g v=%g p0=%g rate=%g N=%d ms=%d" % (
                          dt, v, p0, rate, cells, substeps))


SHORT_EXTREMES = [
    ("dt 0.2, v 10", sweep_scene(0.2, 10, 3.9, 0.0)),
    ("p0 5.5", sweep_scene(0.01, 0.12, 5.5, 0.0, prep_substeps=1)),
    ("shear rate 1", sweep_scene(0.01, 0.12, 3.9, 1.0)),
    ("N 16 default", vlib.scene(cells=16, p0=3.9, v=0.12, shear_rate=7.36e-5,
                                stages=[{"for": {"steps": 3000}}], name="N16")),
    ("p0 5.5, sub-steps", sweep_scene(0.01, 0.12, 5.5, 0.0, substeps=10)),
    ("shear rate 1, v 4 (negative area)", sweep_scene(0.01, 4, 3.9, 1.0)),
    ("prep at dt 0.2", vlib.scene(cells=16, p0=3.9, v=0.12, dt=0.2,
                                  stages=[{"for": {"steps": 500}}], name="prep dt0.2")),
]


def regress_scenes():
    exp_path = os.path.join(REGRESS, "expected.json")
    if not os.path.exists(exp_path):
        return []
    with open(exp_path) as f:
        expected = json.load(f)
    out = []
    for name in sorted(expected):
        with open(os.path.join(REGRESS, name)) as f:
            out.append((name, json.load(f), expected[name]))
    return out


def short(checks):
    for label, sc in SHORT_EXTREMES:
        r = run_checked(sc)
        checks.check("extreme '%s'" % label, r["ok"],
                     "rc=%s kind=%s %s%s" % (r["rc"], r["kind"], r["msg"][:120],
                                            " tissue: " + r["tissue"][1] if r["tissue"] else ""))
    for name, sc, exp in regress_scenes():
        r = run_checked(sc)
        ok = r["ok"] and r["rc"] == exp["rc"]
        if "max_t1_count" in exp and r["rc"] == 0:
            # a known silent-wrong-result bug: reported, not asserted (see expected.json)
            t1 = r.get("last_t1", 0)
            still = t1 <= exp["max_t1_count"]
            print("  %s regress %s: %s (t1_count %d)" % (
                "XFAIL" if still else "XPASS", name, exp["why"], t1), flush=True)
            if not still:
                print("       the bug looks fixed: update regress/expected.json", flush=True)
            continue
        checks.check("regress %s" % name, ok, "rc=%s (expected %s: %s) kind=%s %s" % (
            r["rc"], exp["rc"], exp["why"], r["kind"], r["msg"][:100]))


def full_sweep(cells=16, steps=3000, substeps=1):
    rows = []
    for dt in SWEEP_DT:
        for v in SWEEP_V:
            for p0 in SWEEP_P0:
                for rate in SWEEP_RATE:
                    r = run_checked(sweep_scene(dt, v, p0, rate, cells, steps,
                                                substeps=substeps))
                    r.update({"dt": dt, "v": v, "p0": p0, "rate": rate})
                    rows.append(r)
    return rows


def table_sweep(rows, cells, steps, substeps=1):
    L = ["Each cell: outcome for shear rate 0 / 0.1 / 1 (N = %d, prepared at dt 0.01 with "
         "sub-steps allowed, then %d steps with the given dt, v, shear rate and max_substeps = "
         "%d). ok = finished, valid tissue (checked from the final checkpoint); U = exit 3 with "
         "the instability message; P = exit 3 in preparation; anything else is a failure."
         % (cells, steps, substeps), "", "| dt | v | p0=3.0 | p0=3.9 | p0=4.5 | p0=5.5 |",
         "|---|---|---|---|---|---|"]
    abbrev = {"ok": "ok", "unstable": "U", "unstable-prep": "P"}
    for dt in SWEEP_DT:
        for v in SWEEP_V:
            cells_ = []
            for p0 in SWEEP_P0:
                outs = [abbrev.get(r["kind"], "**%s**" % r["kind"]) for r in rows
                        if r["dt"] == dt and r["v"] == v and r["p0"] == p0]
                cells_.append(" / ".join(outs))
            L.append("| %g | %g | %s |" % (dt, v, " | ".join(cells_)))
    n = len(rows)
    nfail = sum(1 for r in rows if not r["ok"])
    kinds = {}
    for r in rows:
        kinds[r["kind"]] = kinds.get(r["kind"], 0) + 1
    L.append("")
    L.append("%d runs: %s; failures (crash, hang, NaN, invalid tissue, unclear exit 3): **%d**; "
             "total wall %.0f s." % (n, ", ".join("%s %d" % kv for kv in sorted(kinds.items())),
                                     nfail, sum(r["wall"] for r in rows)))
    msgs = {}
    for r in rows:
        if r["rc"] == 3:
            key = r["msg"].split("likely cause:")[-1].strip()[:90] if "likely cause" in r["msg"] \
                else r["msg"][:90]
            msgs.setdefault(key, r)
    if msgs:
        L.append("")
        L.append("Instability messages seen (one example each):")
        L.append("")
        for r in list(msgs.values())[:8]:
            L.append("- dt=%g v=%g p0=%g rate=%g: `%s`" % (r["dt"], r["v"], r["p0"], r["rate"],
                                                          r["msg"][:240]))
    return "\n".join(L)


def long_run(steps):
    """The default scene (the paper's DST point) for many steps: must finish with
    finite output and a valid tissue."""
    sc = vlib.scene(cells=100, p0=3.9, v=0.12, shear_rate=7.36e-5,
                    stages=[{"for": {"steps": steps}}], every=max(1, steps // 200),
                    dynamics={}, name="long run %d steps" % steps)
    r = run_checked(sc, timeout=3600)
    t = r["tissue"][1] if r["tissue"] else "not checked (no HDF5)"
    return ("Default scene (N = 100, p0 = 3.9, v = 0.12, shear rate 7.36e-5, dt = 0.01) for "
            "%d steps: exit %s, outcome **%s**, %d samples, NaN: %s, final tissue: %s, wall "
            "%.0f s (%.0f steps/s), T1s %d." % (steps, r["rc"], r["kind"], r["lines"], r["nan"],
                                                t, r["wall"], steps / r["wall"], r["last_t1"]))
