#!/usr/bin/python3
"""What tissued_client's Snapshot.from_frames costs per stream message (the dashboard's gateway
parses every frame it forwards), against another tree's, interleaved in one process (a benchmark,
not a test; ~10 s):

    /usr/bin/python3 bench/snapshot_parse.py --base /tmp/base-tree [--cells 100] [--rounds 7]

One real frame message from a `tissued serve` of --cells cells is parsed --rounds x 300 times by
each tree's clients/python/tissued_client/snapshot.py, alternately; it prints the medians and
their ratio (this tree over the base).
"""
import argparse
import importlib.util
import json
import os
import statistics
import sys
import time

import zmq

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))

from tissued_client import Client  # noqa: E402
from tissued_client.local import LocalServer  # noqa: E402


def snapshot_class(name, tree):
    path = os.path.join(tree, "clients", "python", "tissued_client", "snapshot.py")
    spec = importlib.util.spec_from_file_location(name, path)
    m = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    return m.Snapshot


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--base", required=True, help="another checkout (e.g. git worktree add --detach DIR main)")
    p.add_argument("--tissued")
    p.add_argument("--cells", type=int, default=100)
    p.add_argument("--rounds", type=int, default=7)
    args = p.parse_args()
    kinds = (("base", snapshot_class("snap_base", args.base)), ("this", snapshot_class("snap_this", ROOT)))
    scene = {"name": "snapshot-parse", "tissue": {"cells": args.cells, "seed": 1, "prepare": {"time": 0, "relax_time": 0}},
             "protocol": [{"for": {"time": 1e12}}]}
    tissued = os.path.abspath(args.tissued) if args.tissued else None
    with LocalServer(scene=scene, tissued=tissued) as srv, Client(srv.control) as c:
        ctx = zmq.Context()
        s = ctx.socket(zmq.SUB)
        s.connect(c.stream_endpoint)
        s.subscribe(b"frame")
        if not s.poll(30000):
            sys.exit("snapshot_parse: no frame from the server")
        msg = s.recv_multipart()
        s.close(0)
        ctx.term()
    header, frames = json.loads(msg[1]), msg[2:]
    t = {k: [] for k, _ in kinds}
    for _ in range(args.rounds):
        for k, cls in kinds:
            t0 = time.perf_counter()
            for _ in range(300):
                cls.from_frames(header, frames)
            t[k].append((time.perf_counter() - t0) / 300 * 1e6)
    mb, mt = statistics.median(t["base"]), statistics.median(t["this"])
    print("Snapshot.from_frames, one %d-cell frame message (%d bytes): base %.0f us, this tree %.0f us, ratio %.2f; "
          "load average %.2f" % (args.cells, sum(len(f) for f in msg), mb, mt, mt / mb, os.getloadavg()[0]))


if __name__ == "__main__":
    main()
