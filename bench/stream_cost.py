#!/usr/bin/python3
"""What a subscriber costs the server itself, in instructions (callgrind counts every thread:
deterministic, unlike CPU time on a shared machine). A benchmark, not a test; ~1.5 min.

    /usr/bin/python3 bench/stream_cost.py [--tissued build/src/cli/tissued] [--steps 10000] [--cells 100]
        [--kinds stress,snapshot,stress+snapshot,frame,status,batch:50ms:8x]

The server (started paused, under valgrind --tool=callgrind, every thread counted apart) runs
`step N` once per kind: with no subscriber, then with each kind (stress every 100 steps, a
snapshot every 1000, the dashboard bench's scene), and `step 2N` with none (for the cost of a
step). Kinds: a topic or batch stream subscribed to (joined by +); `frame`: the dashboard's
frames, one subscribe, receive, unsubscribe after another throughout the steps (one snapshot
per frame asked for); `status`: 200 status requests (what the dashboard's gateway polls) after
the steps. Each run's total minus the first is the cost of what was published or answered;
divided by the messages (or replies), the cost of one, split into the simulation thread (the
main one) and the others (ZeroMQ's I/O thread), and against the steps' own instructions, the
share of the server's work at that cadence.
"""
import argparse
import glob
import json
import os
import sys
import tempfile
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))

import zmq  # noqa: E402

from tissued_client import Client  # noqa: E402
from tissued_client.local import LocalServer, find_tissued  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from subscriber_cost import subscribers as subscribed  # noqa: E402 (c.call as the bench Server's)


# What the server does per message or request, counted inside the function (so that the paused
# loop's and ZeroMQ's timing-dependent work between runs does not enter): the stress row and its
# message, a batch stream's message, a snapshot (the frame topic's too), a subscription message
# and a request (srv_process: parse, run, print the reply; not its send).
FUNCTIONS = ("publish_stress", "batch_send", "srv_snapshot_publish", "srv_streams_subscription", "srv_process")


def inclusive(files):
    """{function: inclusive instructions} of FUNCTIONS over callgrind files (callgrind_annotate)."""
    import re
    import subprocess
    out = {}
    for f in files:
        text = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--auto=no", "--threshold=100", f],
                              capture_output=True, text=True).stdout
        for line in text.splitlines():
            m = re.match(r"\s*([\d,]+) .*:(\w+) \[", line)
            if m and m.group(2) in FUNCTIONS:
                out[m.group(2)] = out.get(m.group(2), 0) + int(m.group(1).replace(",", ""))
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tissued")
    p.add_argument("--steps", type=int, default=10000)
    p.add_argument("--cells", type=int, default=100)
    p.add_argument("--kinds", default="stress,snapshot,stress+snapshot")
    p.add_argument("--status-requests", type=int, default=200)
    args = p.parse_args()
    tmp = tempfile.mkdtemp(prefix="stream-cost-")
    wrapper = os.path.join(tmp, "vg-tissued")
    with open(wrapper, "w") as f:
        f.write("#!/bin/sh\nexec valgrind --tool=callgrind --separate-threads=yes --callgrind-out-file=%s/cg.%%p %s \"$@\"\n"
                % (tmp, os.path.abspath(find_tissued(args.tissued))))
    os.chmod(wrapper, 0o755)
    scene = {"name": "stream-cost", "tissue": {"cells": args.cells, "seed": 1, "prepare": {"time": 0, "relax_time": 0}},
             "dynamics": {"shear_rate": 1e-4}, "protocol": [{"for": {"time": 1e12}}],
             "observe": {"every": 100, "snapshot_every": 1000}}
    ctx = zmq.Context()
    res = {}
    kinds = [()] + [tuple(k.split("+")) for k in args.kinds.split(",") if k] + [("none-again",)]
    for topics in kinds:
        for f in glob.glob(os.path.join(tmp, "cg.*")):
            os.remove(f)
        steps = 2 * args.steps if topics == ("none-again",) else args.steps
        topics = () if topics == ("none-again",) else topics
        special = topics if topics in (("frame",), ("status",)) else ()
        subs = () if special else topics
        srv = LocalServer(scene=scene, tissued=wrapper, paused=True).start(timeout=120)
        n = rows = 0
        try:
            with Client(srv.control, timeout=600) as c:
                s = ctx.socket(zmq.SUB)
                s.setsockopt(zmq.IPV6, 1)
                s.setsockopt(zmq.RCVHWM, 100000)
                s.connect(c.stream_endpoint)
                for t in subs:
                    s.subscribe(t.encode())
                t_end = time.monotonic() + 60
                while subs and subscribed(c, subs[-1]) < 1:
                    if time.monotonic() > t_end:
                        raise RuntimeError("the subscription never reached the server")
                    time.sleep(0.05)
                if special == ("frame",):
                    done = threading.Event()

                    def stepper():
                        with Client(srv.control, timeout=1200) as c2:
                            c2.step(steps, wait=True, timeout=1200)
                        done.set()
                    th = threading.Thread(target=stepper)
                    th.start()
                    while not done.is_set():
                        s.subscribe(b"frame")
                        while not done.is_set() and not s.poll(200):
                            pass
                        while s.poll(0):
                            s.recv_multipart()
                            n += 1
                        s.unsubscribe(b"frame")
                    th.join()
                else:
                    c.step(steps, wait=True, timeout=1200)
                if special == ("status",):
                    for _ in range(args.status_requests):
                        c.status()
                    n = args.status_requests
                while not special and s.poll(1000):
                    parts = s.recv_multipart()
                    n += 1
                    if parts[0].startswith(b"batch:"):
                        rows += len(json.loads(parts[1]).get("rows", ()))
                    elif parts[0] == b"stress":
                        rows += 1
                while special == ("frame",) and s.poll(1000):
                    s.recv_multipart()
                    n += 1
                s.close(0)
                c.shutdown()
            srv.proc.wait(120)
        finally:
            srv.stop()
        ir = main_ir = 0
        for f in glob.glob(os.path.join(tmp, "cg.*")):
            t = 0
            for line in open(f):
                if line.startswith(("summary:", "totals:")):
                    t = max(t, int(line.split()[1]))
            ir += t
            if f.endswith("-01"):
                main_ir = t
        res[(topics, steps)] = (ir, n, main_ir)
        print("%-18s %6d steps: %d instructions (%d on the simulation thread), %d messages"
              % ("+".join(topics) or "no subscriber", steps, ir, main_ir, n), flush=True)
        if topics and n:
            inc = inclusive(glob.glob(os.path.join(tmp, "cg.*-01")))
            print("    on the simulation thread, inclusive, per message or reply (publish_stress: per row, "
                  "%d rows): %s" % (rows, ", ".join("%s %.0f" % (fn, inc[fn] / (rows if fn == "publish_stress" and rows
                                                                                 else n))
                                                    for fn in FUNCTIONS if inc.get(fn))), flush=True)
    base, _, base_main = res[((), args.steps)]
    per_step = (res[((), 2 * args.steps)][0] - base) / args.steps
    print("\n%.0f instructions a step (%d cells), from the two runs without a subscriber" % (per_step, args.cells))
    for (topics, steps), (ir, n, main_ir) in res.items():
        if not topics:
            continue
        extra = ir - base
        print("%-18s +%.3g instructions = %.2f%% of the steps' own; %d messages, %.0f each (%.2f steps' worth; "
              "%.0f on the simulation thread)" % ("+".join(topics), extra, 100.0 * extra / (per_step * args.steps), n,
                                                  extra / max(n, 1), extra / max(n, 1) / per_step,
                                                  (main_ir - base_main) / max(n, 1)))


if __name__ == "__main__":
    main()
