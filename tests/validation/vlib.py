"""Shared machinery of the validation suite: run scenes through `tissued run`,
cache the results, average them.

Every simulation goes through run_scene(), which pipes a scene (a dict, in the
format of docs/SCENE.md) into `tissued run -` and parses the JSON lines. The
result is cached on disk keyed by the scene and the binary's content, so the
report can be regenerated without rerunning what has not changed.
"""
import hashlib
import json
import math
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(REPO, "clients", "python"))
from tissued_client import analysis  # noqa: E402  (the analysis code lives once, there)
from tissued_client.sweep import binary_digest  # noqa: E402

# Paper's Table I (docs/MODEL.md); every scene starts from this and overrides.
TABLE_I = {"dt": 0.01, "Dr": 0.5, "l_T1": 0.07}


class Config:
    """Run-wide settings, filled by the driver."""
    tissued = None
    cache_dir = None
    jobs = 1
    nice = 10
    verbose = True
    total_sim_wall = 0.0  # seconds spent in simulations (not cache hits)
    n_runs = 0
    n_cached = 0


def find_tissued(explicit=None):
    cands = [explicit, os.environ.get("TISSUED")]
    for d in ("build-val", "build"):
        cands.append(os.path.join(REPO, d, "src", "cli", "tissued"))
    for c in cands:
        if c and os.path.isfile(c) and os.access(c, os.X_OK):
            return os.path.abspath(c)
    raise SystemExit("tissued executable not found: pass --tissued PATH or set TISSUED")


def _binary_digest(path):
    return binary_digest(path)


class Result:
    def __init__(self, rc, samples, stderr, wall, scene):
        self.rc = rc
        self.samples = samples
        self.stderr = stderr
        self.wall = wall
        self.scene = scene

    def col(self, key):
        return [s[key] for s in self.samples]

    @property
    def last(self):
        return self.samples[-1] if self.samples else None

    def has_nonfinite(self):
        for s in self.samples:
            for v in s.values():
                if isinstance(v, float) and not math.isfinite(v):
                    return True
        return False

    def to_json(self):
        return {"rc": self.rc, "samples": self.samples, "stderr": self.stderr,
                "wall": self.wall}


def scene(cells=100, p0=3.65, seed=1, v=0.0, shear_rate=0.0, dt=0.01, stages=None,
          every=100, prepare=None, dynamics=None, name="validation"):
    """A scene dict: Table I dynamics, the paper's preparation (at dt = 0.01 unless
    prepare/dynamics override it) and the given stages."""
    dyn = dict(TABLE_I)
    dyn.update({"v": v, "shear_rate": shear_rate, "dt": dt})
    if dynamics:
        dyn.update(dynamics)
    tis = {"cells": cells, "p0": p0, "seed": seed}
    if prepare is not None:
        tis["prepare"] = prepare
    sc = {"name": name, "tissue": tis, "dynamics": dyn,
          "protocol": stages or [{"for": {"strain": 1.0}}],
          "observe": {"every": every}}
    return sc


def _key(sc):
    blob = json.dumps(sc, sort_keys=True) + "|" + _binary_digest(Config.tissued)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def is_cached(sc):
    return bool(Config.cache_dir) and os.path.exists(
        os.path.join(Config.cache_dir, _key(sc) + ".json"))


def has_h5(_memo={}):
    """Whether the binary has the HDF5 layer (checkpoints) and h5py is importable."""
    if "v" not in _memo:
        p = subprocess.run([Config.tissued, "run", "--help"], capture_output=True, text=True)
        ok = "--checkpoint" in (p.stdout + p.stderr)
        try:
            import h5py  # noqa: F401
        except ImportError:
            ok = False
        _memo["v"] = ok
    return _memo["v"]


def run_scene(sc, timeout=1800, use_cache=True):
    """Run one scene; returns a Result (rc, samples, stderr, wall seconds)."""
    key = _key(sc)
    path = os.path.join(Config.cache_dir, key + ".json") if Config.cache_dir else None
    if use_cache and path and os.path.exists(path):
        with open(path) as f:
            d = json.load(f)
        Config.n_cached += 1
        return Result(d["rc"], d["samples"], d["stderr"], d["wall"], sc)
    cmd = [Config.tissued, "run", "-"]
    if Config.nice:
        cmd = ["nice", "-n", str(Config.nice)] + cmd
    t0 = time.monotonic()
    try:
        p = subprocess.run(cmd, input=json.dumps(sc), capture_output=True, text=True,
                           timeout=timeout)
        rc, out, err = p.returncode, p.stdout, p.stderr
    except subprocess.TimeoutExpired as e:
        rc, out, err = "timeout", (e.stdout or b""), "timeout after %ss" % timeout
        if isinstance(out, bytes):
            out = out.decode(errors="replace")
    wall = time.monotonic() - t0
    samples = []
    bad_lines = 0
    for line in out.splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            # json accepts NaN/Infinity tokens; the finiteness check sees them.
            samples.append(json.loads(line))
        except ValueError:
            bad_lines += 1
    if bad_lines:
        err += "\n[validation] %d unparsable stdout lines" % bad_lines
    res = Result(rc, samples, err, wall, sc)
    Config.total_sim_wall += wall
    Config.n_runs += 1
    if Config.verbose:
        print("  [run] %-40s rc=%s %6.1fs %d samples" % (sc.get("name", "")[:40], rc, wall,
                                                          len(samples)), flush=True)
    if path and rc != "timeout":
        os.makedirs(Config.cache_dir, exist_ok=True)
        tmp = path + ".tmp"
        with open(tmp, "w") as f:
            json.dump(res.to_json(), f)
        os.replace(tmp, path)
    return res


def run_many(scenes, timeout=1800):
    """Run scenes, Config.jobs at a time (each is its own process); keeps order."""
    if Config.jobs <= 1:
        return [run_scene(s, timeout) for s in scenes]
    with ThreadPoolExecutor(max_workers=Config.jobs) as ex:
        return list(ex.map(lambda s: run_scene(s, timeout), scenes))


def steady_samples(res, skip_strain):
    """Samples after a strain transient (strain stage only: stage index 0)."""
    return [s for s in res.samples if s["strain"] >= skip_strain and s["stage"] == 0]


def block_mean(xs, nblocks=8):
    """Mean and its standard error from nblocks contiguous block averages."""
    m, e, _ = analysis.block_average(xs, nblocks)
    return m, e


def mean_err_over_seeds(values_errs):
    """Combine per-seed (mean, err): analysis.pool_means."""
    m, e, _ = analysis.pool_means(values_errs)
    return m, e


class Checks:
    """Collects asserted qualitative results of the short mode."""

    def __init__(self):
        self.items = []

    def check(self, name, ok, detail=""):
        self.items.append((name, bool(ok), detail))
        print("  %s %s: %s" % ("PASS" if ok else "FAIL", name, detail), flush=True)

    @property
    def ok(self):
        return all(ok for _, ok, _ in self.items)


def fmt(x, nd=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    if x == 0:
        return "0"
    if abs(x) >= 1e4 or abs(x) < 1e-3:
        return "%.*e" % (nd - 1, x)
    return "%.*g" % (nd, x)


def replace_auto(path, name, content):
    """Replace the text between <!-- BEGIN AUTO:name --> and <!-- END AUTO:name -->
    (inclusive markers kept); append the block if the markers are missing."""
    begin = "<!-- BEGIN AUTO:%s -->" % name
    end = "<!-- END AUTO:%s -->" % name
    text = open(path).read() if os.path.exists(path) else ""
    block = begin + "\n" + content.rstrip() + "\n" + end
    i = text.find(begin)
    j = text.find(end)
    if i >= 0 and j > i:
        text = text[:i] + block + text[j + len(end):]
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    with open(path, "w") as f:
        f.write(text)


def log(msg):
    print(msg, flush=True)
    sys.stdout.flush()


def version(_memo={}):
    """`tissued --version` of the configured binary (cached)."""
    if Config.tissued not in _memo:
        p = subprocess.run([Config.tissued, "--version"], capture_output=True, text=True)
        _memo[Config.tissued] = p.stdout.strip() or "unknown"
    return _memo[Config.tissued]
