#!/usr/bin/python3
"""Fairness under load (issue 13): a well-behaved client's reply times while 49 others flood.

    /usr/bin/python3 bench/fairness_bench.py [--tissued build/src/cli/tissued] [--seconds 5]
                                             [--clients 50] [--inflight 32]

One `tissued serve` (100 cells, running flat out). One client sends `status` at random
moments (gaps uniform in 0-20 ms) and times each round trip; the others each keep
--inflight `status` requests outstanding and resend as soon as a reply (or a
rate_limited refusal) comes back. Two windows of --seconds each, interleaved in one run:
"quiet" (the good client alone) and "flood" (with the others), repeated --repeat times,
so load from other processes hits both alike. Prints the good client's median, p90 and
p99, the flooders' replies per second and how many of them were rate_limited (-32008),
the server's steps per second in each window, and the machine's load average. A
benchmark, not a test: no thresholds.
"""
import argparse
import json
import os
import random
import re
import statistics
import subprocess
import sys
import tempfile
import time

import zmq

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def start(tissued, tmp):
    scene = os.path.join(tmp, "scene.json")
    with open(scene, "w") as f:
        json.dump({"name": "bench", "tissue": {"cells": 100, "seed": 1,
                                               "prepare": {"time": 0, "relax_time": 0}},
                   "protocol": [{"for": {"time": 1e9}}]}, f)
    log = open(os.path.join(tmp, "server.log"), "w+")
    p = subprocess.Popen([tissued, "serve", "--scene", scene, "--control", "tcp://127.0.0.1:*",
                          "--stream", "tcp://127.0.0.1:*", "--log-level", "info"],
                         stdout=log, stderr=log)
    deadline = time.time() + 30
    while time.time() < deadline:
        log.seek(0)
        m = re.search(r"listening control=(\S+)", log.read())
        if m:
            return p, m.group(1)
        time.sleep(0.05)
    p.kill()
    raise RuntimeError("server did not start")


def window(ctx, ep, seconds, flooders, inflight, good):
    """One window: returns (good client's round trips in s, flood replies, rate_limited)."""
    poller = zmq.Poller()
    poller.register(good, zmq.POLLIN)
    req = json.dumps({"jsonrpc": "2.0", "id": 1, "method": "status"}).encode()
    for f in flooders:
        poller.register(f, zmq.POLLIN)
        for _ in range(inflight):
            f.send(req)
    lat, flood_replies, limited = [], 0, 0
    t_end = time.perf_counter() + seconds
    next_send, sent_at = time.perf_counter(), None
    while time.perf_counter() < t_end:
        now = time.perf_counter()
        if sent_at is None and now >= next_send:
            good.send(req)
            sent_at = now
        for sock, _ in poller.poll(5):
            if sock is good:
                good.recv()
                lat.append(time.perf_counter() - sent_at)
                sent_at = None
                next_send = time.perf_counter() + random.uniform(0, 0.020)
            else:
                rep = sock.recv()
                flood_replies += 1
                if b'"code":-32008' in rep:
                    limited += 1
                sock.send(req)
    if sent_at is not None:  # the last one
        if good.poll(10000):
            good.recv()
            lat.append(time.perf_counter() - sent_at)
    for f in flooders:  # drain what is still in flight, so the next window starts clean
        deadline = time.time() + 5
        while f.poll(50) and time.time() < deadline:
            f.recv()
    return lat, flood_replies, limited


def pct(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def steps(ctx, ep):
    s = ctx.socket(zmq.DEALER)
    s.setsockopt(zmq.LINGER, 0)
    s.connect(ep)
    s.send(json.dumps({"jsonrpc": "2.0", "id": 1, "method": "status"}).encode())
    s.poll(10000)
    st = json.loads(s.recv())["result"]["step"]
    s.close(0)
    return st


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tissued", default=os.path.join(ROOT, "build", "src", "cli", "tissued"))
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--inflight", type=int, default=32)
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="tdfair-")
    proc, ep = start(a.tissued, tmp)
    ctx = zmq.Context()
    try:
        def sock():
            s = ctx.socket(zmq.DEALER)
            s.setsockopt(zmq.LINGER, 0)
            s.connect(ep)
            return s
        good = sock()
        flooders = [sock() for _ in range(a.clients - 1)]
        time.sleep(0.5)
        res = {"quiet": [[], 0, 0, []], "flood": [[], 0, 0, []]}
        for _ in range(a.repeat):
            for name in ("quiet", "flood"):
                s0, t0 = steps(ctx, ep), time.perf_counter()
                lat, n, lim = window(ctx, ep, a.seconds, flooders if name == "flood" else [],
                                     a.inflight, good)
                s1, t1 = steps(ctx, ep), time.perf_counter()
                r = res[name]
                r[0] += lat
                r[1] += n
                r[2] += lim
                r[3].append((s1 - s0) / (t1 - t0))
        print("load average before/after: %s" % " ".join("%.1f" % x for x in os.getloadavg()))
        print("%d clients (1 good + %d flooding with %d in flight each), %d x %.0f s windows"
              % (a.clients, a.clients - 1, a.inflight, a.repeat, a.seconds))
        for name in ("quiet", "flood"):
            lat, n, lim, sps = res[name]
            secs = a.repeat * a.seconds
            print("%-5s good client: %4d replies, median %.2f ms, p90 %.2f ms, p99 %.2f ms, max %.2f ms;"
                  " flood replies %.0f/s (%.0f%% rate_limited); server %.0f steps/s"
                  % (name, len(lat), 1e3 * statistics.median(lat), 1e3 * pct(lat, 0.9),
                     1e3 * pct(lat, 0.99), 1e3 * max(lat), n / secs, 100.0 * lim / max(n, 1),
                     statistics.median(sps)))
        for s in [good] + flooders:
            s.close(0)
    finally:
        proc.terminate()
        proc.wait(10)
        ctx.term()


if __name__ == "__main__":
    sys.exit(main())
