#!/usr/bin/env python3
"""The DST window at p0 = 3.9, v = 0.12 under several motility-weight sums, with
several seeds: the open convention of docs/MODEL.md measured rather than guessed.

For each weight sum and each of the paper's three rates (5.14e-5, 7.36e-5,
1.1e-4) and each seed, a steady-shear run (the paper's preparation at the default
1/6, the sum set when the shear starts); after a transient of 1 strain unit it
reports the mean sxy and the fraction of strain spent in the high-stress state
(sxy above HIGH, the geometric middle between the low branch, ~1e-3, and the
high one, ~0.05). The paper: low at 5.14e-5, bimodal at 7.36e-5, high at 1.1e-4.

  tests/validation/dst_seeds.py [--sums 0.25,0.2857,0.3333] [--seeds 1,2,3]
                                [--strain 4] [--jobs 2] [--doc docs/VALIDATION.md]
Writes the table into the AUTO:dst_seeds block of the report.
"""
import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import flow  # noqa: E402
import vlib  # noqa: E402

RATES = [5.14e-5, 7.36e-5, 1.1e-4]
HIGH = 0.007  # sqrt(1e-3 * 0.05)


def summarise(res, skip=1.0):
    if res.rc != 0 or not res.samples:
        return None
    xs = [s["sxy"] for s in vlib.steady_samples(res, skip)]
    if not xs:
        return None
    m, e = vlib.block_mean(xs)
    return {"mean": m, "err": e, "high": sum(x > HIGH for x in xs) / len(xs)}


def verdict(highs):
    """low / bimodal / high from the seeds' fractions of time in the high state."""
    f = sum(highs) / len(highs)
    if f < 0.15:
        return "low"
    if f > 0.85:
        return "high"
    return "mixed"


def run(sums, seeds, strain, doc):
    """Simulate (or read from the cache) every sum x rate x seed and write the table."""
    t0 = time.time()
    scenes, keys = [], []
    for w in sums:
        for rate in RATES:
            for s in seeds:
                scenes.append(flow.flow_scene(3.9, 0.12, rate, strain, seed=s, mws=w,
                                              ds=0.01))
                keys.append((w, rate, s))
    results = vlib.run_many(scenes, timeout=7200)
    by = {k: summarise(r) for k, r in zip(keys, results)}
    lines = ["Weights sum x rate, %d seeds (%s), %g strain units each, first strain unit "
             "discarded; per seed: mean sxy and the fraction of strain with sxy > %g (the high "
             "state). Paper: low, bimodal, high. Binary: %s; %d s on %d job(s)."
             % (len(seeds), ", ".join(map(str, seeds)), strain, HIGH, vlib.version(),
                round(time.time() - t0), vlib.Config.jobs), "",
             "| weights sum | " + " | ".join("%.3g" % r for r in RATES) + " |",
             "|---|" + "---|" * len(RATES)]
    for w in sums:
        cells = []
        for rate in RATES:
            got = [by[(w, rate, s)] for s in seeds]
            if any(g is None for g in got):
                cells.append("failed")
                continue
            per = ", ".join("%s (%.0f%%)" % (vlib.fmt(g["mean"], 2), 100 * g["high"])
                            for g in got)
            cells.append("**%s**: %s" % (verdict([g["high"] for g in got]), per))
        lines.append("| %.4g | %s |" % (w, " | ".join(cells)))
    text = "\n".join(lines)
    print(text)
    vlib.replace_auto(doc, "dst_seeds", text)
    return text


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sums", default="0.25,0.2857,0.3333")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--strain", type=float, default=4.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--tissued", default=None)
    ap.add_argument("--cache", default="build-val/vcache")
    ap.add_argument("--doc", default=os.path.join(os.path.dirname(__file__), "..", "..",
                                                  "docs", "VALIDATION.md"))
    a = ap.parse_args()
    vlib.Config.tissued = vlib.find_tissued(a.tissued)
    vlib.Config.jobs = max(1, a.jobs)
    vlib.Config.cache_dir = a.cache
    os.makedirs(a.cache, exist_ok=True)
    run([float(x) for x in a.sums.split(",")], [int(x) for x in a.seeds.split(",")],
        a.strain, a.doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
