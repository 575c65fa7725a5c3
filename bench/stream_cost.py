#!/usr/bin/python3
"""What a subscriber costs the server itself, in instructions (callgrind counts every thread:
deterministic, unlike CPU time on a shared machine). A benchmark, not a test; ~1.5 min.

    /usr/bin/python3 bench/stream_cost.py [--tissued build/src/cli/tissued] [--steps 10000] [--cells 100]

The server (started paused, under valgrind --tool=callgrind) runs `step N` four times over:
with no subscriber, a stress subscriber, a snapshot subscriber, both (stress every 100 steps,
a snapshot every 1000, the dashboard bench's scene). Each run's total minus the first is the
cost of what was published; divided by the messages received, the cost of one message, and
against the steps' own instructions, the share of the server's work at that cadence.
"""
import argparse
import glob
import os
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))

import zmq  # noqa: E402

from tissued_client import Client  # noqa: E402
from tissued_client.local import LocalServer, find_tissued  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tissued")
    p.add_argument("--steps", type=int, default=10000)
    p.add_argument("--cells", type=int, default=100)
    args = p.parse_args()
    tmp = tempfile.mkdtemp(prefix="stream-cost-")
    wrapper = os.path.join(tmp, "vg-tissued")
    with open(wrapper, "w") as f:
        f.write("#!/bin/sh\nexec valgrind --tool=callgrind --callgrind-out-file=%s/cg.%%p %s \"$@\"\n"
                % (tmp, os.path.abspath(find_tissued(args.tissued))))
    os.chmod(wrapper, 0o755)
    scene = {"name": "stream-cost", "tissue": {"cells": args.cells, "seed": 1, "prepare": {"time": 0, "relax_time": 0}},
             "dynamics": {"shear_rate": 1e-4}, "protocol": [{"for": {"time": 1e12}}],
             "observe": {"every": 100, "snapshot_every": 1000}}
    ctx = zmq.Context()
    res = {}
    for topics in ((), ("stress",), ("snapshot",), ("stress", "snapshot"), ("none-again",)):
        for f in glob.glob(os.path.join(tmp, "cg.*")):
            os.remove(f)
        steps = 2 * args.steps if topics == ("none-again",) else args.steps
        topics = () if topics == ("none-again",) else topics
        srv = LocalServer(scene=scene, tissued=wrapper, paused=True).start(timeout=120)
        n = 0
        try:
            with Client(srv.control, timeout=600) as c:
                s = ctx.socket(zmq.SUB)
                s.setsockopt(zmq.IPV6, 1)
                s.setsockopt(zmq.RCVHWM, 100000)
                s.connect(c.stream_endpoint)
                for t in topics:
                    s.subscribe(t.encode())
                t_end = time.monotonic() + 60
                while topics and c.status()["subscribers"][topics[-1]] < 1:
                    if time.monotonic() > t_end:
                        raise RuntimeError("the subscription never reached the server")
                    time.sleep(0.05)
                c.step(steps, wait=True, timeout=1200)
                while s.poll(1000):
                    s.recv_multipart()
                    n += 1
                s.close(0)
                c.shutdown()
            srv.proc.wait(120)
        finally:
            srv.stop()
        ir = 0
        for f in glob.glob(os.path.join(tmp, "cg.*")):
            for line in open(f):
                if line.startswith(("summary:", "totals:")):
                    ir = max(ir, int(line.split()[1]))
        res[(topics, steps)] = (ir, n)
        print("%-18s %6d steps: %d instructions, %d messages" % ("+".join(topics) or "no subscriber", steps, ir, n),
              flush=True)
    base = res[((), args.steps)][0]
    per_step = (res[((), 2 * args.steps)][0] - base) / args.steps
    print("\n%.0f instructions a step (%d cells), from the two runs without a subscriber" % (per_step, args.cells))
    for (topics, steps), (ir, n) in res.items():
        if not topics:
            continue
        extra = ir - base
        print("%-18s +%.3g instructions = %.2f%% of the steps' own; %d messages, %.0f each (%.2f steps' worth)"
              % ("+".join(topics), extra, 100.0 * extra / (per_step * args.steps), n, extra / n, extra / n / per_step))


if __name__ == "__main__":
    main()
