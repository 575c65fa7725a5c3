#!/usr/bin/python3
"""The server's overhead when it streams ensemble stress (issue 10; a benchmark, not a test).

    /usr/bin/python3 bench/serve_ensemble_bench.py [--tissued build/src/cli/tissued]
        [--replicas 64] [--steps 2000] [--rounds 5] [--threads 1] [--callgrind]

One ensemble (the default scene, N = 100, `"ensemble": {"replicas": R}`, unprepared lattice so
that the preparation does not dominate) is stepped --steps steps, each round twice, in
alternating order:
  headless  `tissued run SCENE -q > /dev/null`: a sample line (td_ens_sample_json) every 100
            steps (the default observe.every), what a batch run of the ensemble does;
  served    `tissued serve SCENE --paused` with a subscriber on the stress topic (every 100
            steps, the default) reading every message, sent `step {"n": steps, "wait": true}`.
The figure is CPU time (user + system) of the tissued process over the stepping: for the
server, read from /proc/PID/stat just before the step command and at its reply; for
`tissued run`, its run of steps + 1 steps minus a run of 1 step (startup, building, the
first step). CPU time, not wall time: on a shared machine the wall clock measures the other
users; with --threads 1 (the default) CPU time is the work done. Prints the per-round ratios
served/headless and their median. --callgrind counts instructions instead (valgrind; the
server's only between switches around the step command, the run's as the difference of the
two runs): deterministic, the figure to compare across commits.
"""
import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import tempfile
import threading
import time

import zmq

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TICK = os.sysconf("SC_CLK_TCK")


def scene(replicas, steps, threads):
    return {"name": "bench_ens", "tissue": {"cells": 100, "seed": 1, "prepare": {"time": 0, "relax_time": 0}},
            "ensemble": {"replicas": replicas}, "threads": threads,
            "protocol": [{"for": {"steps": steps}}], "observe": {"every": 100}}


def write(obj, d, name):
    p = os.path.join(d, name)
    with open(p, "w") as f:
        json.dump(obj, f)
    return p


def callgrind_total(out_file):
    """Instructions (Ir) in a callgrind output file: its totals line."""
    with open(out_file) as f:
        for line in f:
            if line.startswith("totals:"):
                return int(line.split()[1])
    raise RuntimeError("no totals in " + out_file)


def run_instructions(exe, path, d):
    """Instructions of one `tissued run` under callgrind (deterministic)."""
    out = os.path.join(d, "cg.run.%d" % os.getpid())
    with open(os.devnull, "w") as null:
        subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=" + out, exe, "run", path, "-q"],
                       stdout=null, stderr=null, check=True)
    n = callgrind_total(out)
    os.unlink(out)
    return n


def run_cpu(exe, path):
    """CPU seconds of one `tissued run` (children rusage)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(os.devnull, "w") as null:
        subprocess.run([exe, "run", path, "-q"], stdout=null, check=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def proc_cpu(pid):
    with open("/proc/%d/stat" % pid) as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK  # utime, stime (fields 14, 15)


def served_cpu(exe, path, steps, log, extra=(), callgrind=None):
    """CPU seconds of the server over `step n` with a stress subscriber reading every message
    (callgrind: a file name; instructions over the step command instead, counted only between
    callgrind_control's switches)."""
    import re
    pre = ["valgrind", "--tool=callgrind", "--instr-atstart=no", "--callgrind-out-file=" + callgrind] \
        if callgrind else []
    with open(log, "w") as lf:
        proc = subprocess.Popen(pre + [exe, "serve", "--scene", path, "--paused", "--control", "tcp://127.0.0.1:*",
                                       "--stream", "tcp://127.0.0.1:*"] + list(extra), stdout=lf, stderr=lf)
    try:
        deadline = time.time() + 600
        while True:
            m = re.search(r"listening control=(\S+) stream=(\S+)", open(log).read())
            if m:
                break
            if proc.poll() is not None or time.time() > deadline:
                raise RuntimeError("server did not start: " + open(log).read()[-2000:])
            time.sleep(0.05)
        ctx = zmq.Context()
        ctl = ctx.socket(zmq.DEALER)
        ctl.connect(m.group(1))
        sub = ctx.socket(zmq.SUB)
        sub.connect(m.group(2))
        sub.setsockopt(zmq.SUBSCRIBE, b"stress")
        ident = [0]

        def call(method, params=None, timeout=600):
            ident[0] += 1
            ctl.send_json({"jsonrpc": "2.0", "id": ident[0], "method": method, "params": params or {}})
            if not ctl.poll(timeout * 1000):
                raise RuntimeError("no reply to " + method)
            return json.loads(ctl.recv_multipart()[-1])["result"]

        while call("status")["subscribers"]["stress"] < 1:
            time.sleep(0.01)
        got = [0]
        stop = threading.Event()

        def drain():
            while not stop.is_set():
                if sub.poll(50):
                    sub.recv_multipart()
                    got[0] += 1

        t = threading.Thread(target=drain)
        t.start()
        if callgrind:
            subprocess.run(["callgrind_control", "-i", "on", str(proc.pid)], stdout=subprocess.DEVNULL, check=True)
        c0 = proc_cpu(proc.pid)
        r = call("step", {"n": steps, "wait": True}, timeout=3600)
        c1 = proc_cpu(proc.pid)
        if callgrind:
            subprocess.run(["callgrind_control", "-i", "off", str(proc.pid)], stdout=subprocess.DEVNULL, check=True)
        deadline = time.time() + 10
        while got[0] < steps // 100 and time.time() < deadline:
            time.sleep(0.01)
        stop.set()
        t.join()
        assert r["step"] == steps, r
        call("shutdown")
        proc.wait(120)
        ctx.destroy(linger=0)
        if callgrind:
            return callgrind_total(callgrind), got[0]
        return c1 - c0, got[0]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tissued", default=os.path.join(ROOT, "build", "src", "cli", "tissued"))
    ap.add_argument("--replicas", type=int, default=64)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--serve-args", default="", help="extra tissued serve arguments, e.g. '--slice-ms 5'")
    ap.add_argument("--callgrind", action="store_true",
                    help="count instructions under valgrind's callgrind instead (deterministic; one round)")
    a = ap.parse_args()
    d = tempfile.mkdtemp(prefix="serve-ens-bench-")
    try:
        measure(a, d)
    finally:
        shutil.rmtree(d, ignore_errors=True)


def measure(a, d):
    full = write(scene(a.replicas, a.steps + 1, a.threads), d, "full.json")
    empty = write(scene(a.replicas, 1, a.threads), d, "empty.json")  # a protocol needs a step
    served_scene = write(scene(a.replicas, 10 ** 9, a.threads), d, "served.json")
    if a.callgrind:
        head = run_instructions(a.tissued, full, d) - run_instructions(a.tissued, empty, d)
        served, n_msgs = served_cpu(a.tissued, served_scene, a.steps, os.path.join(d, "serve.log"),
                                    a.serve_args.split(), os.path.join(d, "cg.serve"))
        print("R = %d, N = 100, %d steps, T = %d, callgrind: headless %d instructions, served %d (%d stress "
              "messages read), served/headless %.4f (overhead %+.2f%%)" % (a.replicas, a.steps, a.threads, head,
                                                                         served, n_msgs, served / head,
                                                                         100 * (served / head - 1)))
        return
    ratios, heads, serves = [], [], []
    print("R = %d, N = 100, %d steps (%d replica-steps) per window, T = %d, %d rounds" %
          (a.replicas, a.steps, a.replicas * a.steps, a.threads, a.rounds), flush=True)
    for k in range(a.rounds):
        order = ["headless", "served"] if k % 2 == 0 else ["served", "headless"]
        res = {}
        for which in order:
            if which == "headless":
                res[which] = run_cpu(a.tissued, full) - run_cpu(a.tissued, empty)
            else:
                res[which], n_msgs = served_cpu(a.tissued, served_scene, a.steps, os.path.join(d, "serve.log"),
                                                a.serve_args.split())
        heads.append(res["headless"])
        serves.append(res["served"])
        ratios.append(res["served"] / res["headless"])
        print("round %d: headless %.3f s CPU, served %.3f s CPU (%d stress messages read), served/headless %.4f"
              % (k + 1, res["headless"], res["served"], n_msgs, ratios[-1]), flush=True)
    print("median: headless %.3f s, served %.3f s, served/headless %.4f (overhead %+.1f%%); min..max ratio %.4f..%.4f"
          % (statistics.median(heads), statistics.median(serves), statistics.median(ratios),
             100 * (statistics.median(ratios) - 1), min(ratios), max(ratios)))


if __name__ == "__main__":
    main()
