#!/usr/bin/python3
"""Cost of recording, and bytes per snapshot (issue 4's measurement).

    /usr/bin/python3 tools/h5_bench.py [--tissued build/src/cli/tissued] [--steps 100000]
                                       [--repeat 7] [--cells 100]

1. Recording cost: the same scene (N cells, observables every 100 steps) run
   without and with `--out` (stress every 100 steps + a snapshot every 10 000
   steps), alternately, `--repeat` times each; the ratio of the median wall
   times (both runs print their JSON samples to /dev/null, so the ratio is the
   HDF5 cost alone).
   With --ops, the per-operation costs (h5_bench_ops) and the overhead they
   predict: steadier than whole-run times on a busy machine.
2. Bytes per snapshot at N = 100 and N = 10 000: a recording with 21 frames;
   on-disk (compressed) bytes of every per-frame dataset divided by the frames,
   beside the raw (uncompressed) bytes.
"""
import argparse
import json
import os
import resource
import statistics
import subprocess
import tempfile
import time

import h5py


def scene(cells, steps, snapshot_every, prep_time):
    return {"tissue": {"cells": cells, "seed": 1, "prepare": {"time": prep_time, "relax_time": 0.0}},
            "protocol": [{"for": {"steps": steps}}],
            "observe": {"every": 100, "snapshot_every": snapshot_every}}


def timed(cmd, cwd):
    """(CPU seconds, wall seconds) of one child run. CPU time (user + system, from the
    children's rusage delta) is what the ratio uses: robust on a shared, busy machine."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit("failed: %s\n%s" % (" ".join(cmd), r.stderr))
    return (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), wall


def snapshot_bytes(path):
    """(frames, compressed bytes per frame, raw bytes per frame) of the snapshot datasets."""
    with h5py.File(path, "r") as f:
        frames = f["particles/vertices/position/value"].shape[0]
        stored = raw = 0
        seen = set()

        def visit(name, obj):
            nonlocal stored, raw
            if not isinstance(obj, h5py.Dataset) or obj.id.get_offset is None:
                return
            key = obj.id.__hash__()
            if name.startswith("observables") or name.startswith("provenance") or key in seen:
                return
            if not (name.startswith("particles") or name.startswith("tissue")):
                return
            seen.add(key)
            stored += obj.id.get_storage_size()
            raw += obj.size * obj.dtype.itemsize
        f.visititems(visit)
    return frames, stored / frames, raw / frames


def main():
    ap = argparse.ArgumentParser()
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("--tissued", default=os.path.join(here, "..", "build", "src", "cli", "tissued"))
    ap.add_argument("--steps", type=int, default=100000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--cells", type=int, default=100)
    ap.add_argument("--ops", default=None,
                    help="the h5_bench_ops executable (per-operation costs), e.g. "
                         "build/tests/h5/h5_bench_ops")
    a = ap.parse_args()
    exe = os.path.abspath(a.tissued)
    with tempfile.TemporaryDirectory() as d:
        with open(os.path.join(d, "cost.json"), "w") as f:
            json.dump(scene(a.cells, a.steps, 10000, 1.0), f)
        plain, rec = [], []
        for i in range(a.repeat):
            plain.append(timed([exe, "run", "--quiet", "cost.json"], d))
            rec.append(timed([exe, "run", "--quiet", "cost.json", "--out", "rec%d.h5" % i], d))
        cp, cr = (statistics.median(x[0] for x in v) for v in (plain, rec))
        wp, wr = (statistics.median(x[1] for x in v) for v in (plain, rec))
        size = os.path.getsize(os.path.join(d, "rec0.h5"))
        print("recording cost, N = %d, %d steps, stress every 100 + snapshot every 10000 "
              "(%d runs each, medians):" % (a.cells, a.steps, a.repeat))
        print("  without --out: CPU %s s, wall %s s" % (" ".join("%.3f" % x[0] for x in plain),
                                                        " ".join("%.3f" % x[1] for x in plain)))
        print("  with --out:    CPU %s s, wall %s s" % (" ".join("%.3f" % x[0] for x in rec),
                                                        " ".join("%.3f" % x[1] for x in rec)))
        mp, mr = (min(x[0] for x in v) for v in (plain, rec))
        print("  ratio with/without: CPU %.3f (medians), %.3f (fastest runs), wall %.3f (medians); "
              "file %d bytes" % (cr / cp, mr / mp, wr / wp, size))
        if a.ops:
            for cells in (100, 10000):
                r = subprocess.run([os.path.abspath(a.ops), str(cells), "ops%d.h5" % cells],
                                   cwd=d, capture_output=True, text=True)
                print(r.stdout.rstrip())
        for cells in (100, 10000):
            name = "snap%d.json" % cells
            with open(os.path.join(d, name), "w") as f:
                json.dump(scene(cells, 200, 10, 0.5), f)
            h5 = "snap%d.h5" % cells
            timed([exe, "run", "--quiet", name, "--out", h5], d)
            frames, stored, raw = snapshot_bytes(os.path.join(d, h5))
            print("bytes per snapshot, N = %d (%d frames, randomised tissue): %.0f on disk "
                  "(gzip 4 + shuffle on chunks of 16 KiB or more), %.0f raw (%.1f per cell on disk)" %
                  (cells, frames, stored, raw, stored / cells))


if __name__ == "__main__":
    main()
