#!/usr/bin/python3
"""Server latency and overhead benchmark (a benchmark, not a test).

    /usr/bin/python3 bench/serve_bench.py [--tissued build/src/cli/tissued] [--cells 100] [--seconds 3]

Prints, for one tissue (default: the paper's 100 cells, unprepared lattice,
default dynamics):
  1. headless throughput: `tissued run` over a fixed number of steps, with no
     samples and with a sample every 100 steps;
  2. server throughput (steps per second of wall time, from two `status`
     calls `--seconds` apart) with no subscriber, with a stress subscriber
     every 100 steps, and with stress every 100 + snapshot every 1000;
  3. command round-trip latency while running at full speed (median, p90,
     p99, max of `status`, `get` and `set` requests sent at random moments),
     with a stress subscriber every 100 steps.
Each throughput figure is the median of --repeat runs, interleaved so that
load from other processes on the machine hits every variant alike.
"""
import argparse
import json
import os
import random
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import zmq

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def scene(cells, protocol):
    return {"name": "bench", "tissue": {"cells": cells, "seed": 1, "prepare": {"time": 0, "relax_time": 0}},
            "protocol": protocol, "observe": {"every": 100}}


def headless(exe, cells, steps, every, tmp):
    sc = scene(cells, [{"for": {"steps": steps}}])
    sc["observe"]["every"] = every
    path = os.path.join(tmp, "headless.json")
    with open(path, "w") as f:
        json.dump(sc, f)
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([exe, "run", "--quiet", path], stdout=subprocess.DEVNULL, check=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return steps / wall, 1e6 * cpu / steps


class Server:
    def __init__(self, exe, cells, tmp, slice_ms=None):
        path = os.path.join(tmp, "serve.json")
        with open(path, "w") as f:
            json.dump(scene(cells, [{"for": {"time": 1e12}}]), f)
        self.log_path = os.path.join(tmp, "serve.log")
        self.log = open(self.log_path, "w")
        self.proc = subprocess.Popen([exe, "serve", "--scene", path, "--paused", "--control", "tcp://127.0.0.1:*",
                                      "--stream", "tcp://127.0.0.1:*"]
                                     + (["--slice-ms", str(slice_ms)] if slice_ms else []), stderr=self.log)
        deadline = time.time() + 30
        while True:
            with open(self.log_path) as f:
                m = re.search(r"listening control=(\S+) stream=(\S+)", f.read())
            if m:
                break
            if time.time() > deadline or self.proc.poll() is not None:
                self.proc.kill()
                raise RuntimeError("server did not start")
            time.sleep(0.02)
        self.control, self.stream = m.group(1), m.group(2)
        self.ctx = zmq.Context()
        self.sock = self.ctx.socket(zmq.DEALER)
        self.sock.connect(self.control)
        self.n = 0

    def call(self, method, params=None):
        self.n += 1
        req = {"jsonrpc": "2.0", "id": self.n, "method": method}
        if params:
            req["params"] = params
        self.sock.send_string(json.dumps(req))
        if not self.sock.poll(10000):
            raise RuntimeError("no reply to " + method)
        rep = json.loads(self.sock.recv())
        if "error" in rep:
            raise RuntimeError(rep)
        return rep["result"]

    def cpu_seconds(self):
        """User + system CPU time of the server process (all its threads) so far."""
        with open("/proc/%d/stat" % self.proc.pid) as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def subscribe(self, topic):
        s = self.ctx.socket(zmq.SUB)
        s.connect(self.stream)
        s.setsockopt(zmq.SUBSCRIBE, topic.encode())
        deadline = time.time() + 5
        while self.call("status")["subscribers"][topic] < 1:
            if time.time() > deadline:
                raise RuntimeError("subscription not seen")
            time.sleep(0.01)
        return s

    def throughput(self, seconds, subs=()):
        """Steps per wall second while running, the subscribers reading everything."""
        self.call("resume")
        a = self.call("status")
        c0 = self.cpu_seconds()
        t0 = time.perf_counter()
        got = {id(s): 0 for s in subs}
        poller = zmq.Poller()
        for s in subs:
            poller.register(s, zmq.POLLIN)
        if not subs:
            time.sleep(seconds)  # (a Poller with no sockets would return at once and spin)
        while subs and time.perf_counter() - t0 < seconds:
            for s, _ in poller.poll(50):
                s.recv_multipart()
                got[id(s)] += 1
        b = self.call("status")
        dt = time.perf_counter() - t0
        cpu = self.cpu_seconds() - c0
        self.call("pause")
        for s in subs:  # drain
            while s.poll(0):
                s.recv_multipart()
        steps = b["step"] - a["step"]
        return (steps / dt, 1e6 * cpu / steps), list(got.values())

    def close(self):
        try:
            self.call("shutdown")
            self.proc.wait(10)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
            self.ctx.destroy(0)


def pct(xs, p):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(p / 100 * (len(xs) - 1))))]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tissued", default=os.path.join(ROOT, "build", "src", "cli", "tissued"))
    ap.add_argument("--cells", type=int, default=100)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--latency-requests", type=int, default=2000)
    ap.add_argument("--slice-ms", type=float, default=None, help="passed to tissued serve")
    args = ap.parse_args()
    exe = args.tissued
    tmp = tempfile.mkdtemp(prefix="serve-bench-")
    print("tissued serve benchmark: %d cells, %.1f s per throughput run, median of %d runs"
          % (args.cells, args.seconds, args.repeat))
    print("machine: %d CPUs, load average %.2f %.2f %.2f at start" % ((os.cpu_count(),) + os.getloadavg()))

    # size the headless runs to about the same wall time as a server run
    rate0 = headless(exe, args.cells, 20000, 0, tmp)[0]
    steps = max(20000, int(rate0 * args.seconds))

    srv = Server(exe, args.cells, tmp, args.slice_ms)
    try:
        srv.call("stream", {"topic": "stress", "every_steps": 100})
        srv.call("stream", {"topic": "snapshot", "every_steps": 1000})
        runs = {k: [] for k in ("headless", "headless_samples", "serve", "serve_stress", "serve_stress_snap")}
        msgs = {}
        for _ in range(args.repeat):
            runs["headless"].append(headless(exe, args.cells, steps, 0, tmp))
            runs["headless_samples"].append(headless(exe, args.cells, steps, 100, tmp))
            runs["serve"].append(srv.throughput(args.seconds)[0])
            st = srv.subscribe("stress")
            r, got = srv.throughput(args.seconds, [st])
            runs["serve_stress"].append(r)
            msgs["serve_stress"] = got
            sn = srv.subscribe("snapshot")
            r, got = srv.throughput(args.seconds, [st, sn])
            runs["serve_stress_snap"].append(r)
            msgs["serve_stress_snap"] = got
            st.close(0)
            sn.close(0)
            time.sleep(0.2)
        rate = {k: statistics.median(x[0] for x in v) for k, v in runs.items()}
        cpu = {k: statistics.median(x[1] for x in v) for k, v in runs.items()}
        best = {k: min(x[1] for x in v) for k, v in runs.items()}
        print("\nthroughput: steps per wall second (median) and CPU microseconds per step, all threads of the")
        print("process (median and best of the runs: on a shared machine, load only ever adds time, so the")
        print("best is the closest to the intrinsic cost); overhead = best CPU per step vs headless, no samples")
        print("  %-48s %10s %9s %9s %9s %9s" % ("", "steps/s", "vs head.", "us/step", "best", "overhead"))
        labels = {"headless": "headless `tissued run`, no samples",
                  "headless_samples": "headless `tissued run`, sample every 100 steps",
                  "serve": "serve, no subscriber",
                  "serve_stress": "serve, stress every 100 steps",
                  "serve_stress_snap": "serve, stress /100 + snapshot /1000"}
        for k, label in labels.items():
            print("  %-48s %10.0f %+8.1f%% %9.2f %9.2f %+8.1f%%   (us/step runs: %s)"
                  % (label, rate[k], 100 * (rate[k] / rate["headless"] - 1), cpu[k], best[k],
                     100 * (best[k] / best["headless"] - 1),
                     ", ".join("%.2f" % x[1] for x in runs[k])))
        print("  messages received in the last run: stress %s, stress+snapshot %s"
              % (msgs.get("serve_stress"), msgs.get("serve_stress_snap")))

        # latency while running at full speed with a stress subscriber; requests at random
        # moments (uniform gaps of 0-4 ms), as from a user's script, not in lock-step with the loop
        st = srv.subscribe("stress")
        srv.call("resume")
        rng = random.Random(1)
        lat = {"status": [], "get": [], "set": []}
        t_end = time.time() + 120
        for i in range(args.latency_requests):
            if time.time() > t_end:
                break
            while st.poll(0):
                st.recv_multipart()
            time.sleep(rng.uniform(0, 0.004))
            method = ("status", "get", "set")[i % 3]
            params = {"v": 0.12 if i % 2 else 0.121} if method == "set" else None
            t0 = time.perf_counter()
            srv.call(method, params)
            lat[method].append(1e3 * (time.perf_counter() - t0))
        running = srv.call("status")
        srv.call("pause")
        allv = [x for v in lat.values() for x in v]
        print("\ncommand round trip while running (ms; %d requests at random moments, sim at %.0f steps/s; "
              "longest stepping slice %.2f ms)" % (len(allv), running["steps_per_second"], running["slice_max_ms"]))
        for k, v in list(lat.items()) + [("all", allv)]:
            print("  %-8s median %6.3f   p90 %6.3f   p99 %6.3f   max %6.3f   (n=%d)"
                  % (k, statistics.median(v), pct(v, 90), pct(v, 99), max(v), len(v)))
        st.close(0)
    finally:
        srv.close()
    print("load average %.2f %.2f %.2f at the end" % os.getloadavg())


if __name__ == "__main__":
    main()
