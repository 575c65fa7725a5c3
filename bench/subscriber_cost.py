#!/usr/bin/python3
"""What one stream subscriber costs the server in wall time: its step rate with and without a
bare subscriber, windows interleaved (a benchmark, not a test; about 2 min with the defaults).

    flock /work/team/bench.lock chrt -f 10 /usr/bin/python3 bench/subscriber_cost.py \\
        [--tissued build/src/cli/tissued] [--subscribers stress,batch:50ms:1x] [--rounds 10]
        [--seconds 3] [--settle 0.5] [--cells 100] [--every 100] [--layout split|split-io|shared]
        [--server-policy other|inherit]

One `tissued serve` (the paper's 100 cells, stress every --every steps) runs throughout. Each
round has, for every subscriber kind in --subscribers (order rotated from round to round), an
"off" window (no subscriber) then an "on" window (one SUB socket in this process subscribed to
that prefix, reading every message; a batch message's rows are parsed and counted), and the
rounds end with one more off window; so every on window has an off window on either side and
its ratio is its step rate over their mean. Per kind the bench prints the median ratio, the
quartiles and the extremes of those ratios, and the median's standard error (1.25 sigma /
sqrt(n)), then per window kind: messages and rows received per second, the server's CPU per
step, and its context switches per second (voluntary + involuntary, from
/proc/PID/task/*/status) for the simulation thread (the main thread) and for its other threads
(ZeroMQ's I/O thread and reaper).

Layouts (--layout): split (default; every server thread on CPU 0, this process on CPU 1: the
layout where the dashboard bench lost most), split-io (only the simulation thread on CPU 0; the
server's other threads and this process on CPU 1), shared (no pinning).

The team runs benchmarks under `chrt -f 10`, which children inherit. A SCHED_FIFO server is
not what a user runs and not what is measured here: its I/O thread, woken on the simulation's
CPU, would wait for the simulation thread to block rather than preempt it (CFS's wake-up
preemption is the suspected cost). So by default (--server-policy other) the server is put back
to SCHED_OTHER at nice 0; this process (the subscriber and the timer) keeps the policy it was
started with.
"""
import argparse
import json
import os
import statistics
import sys
import tempfile
import time

import zmq

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dashboard_bench import pin, pin_sim_thread  # noqa: E402
from serve_bench import Server  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def ctxt_switches(pid):
    """{tid: voluntary + involuntary context switches so far} over the server's threads."""
    out = {}
    for t in os.listdir("/proc/%d/task" % pid):
        try:
            with open("/proc/%d/task/%s/status" % (pid, t)) as f:
                n = sum(int(line.split()[1]) for line in f
                        if line.split(":")[0] in ("voluntary_ctxt_switches", "nonvoluntary_ctxt_switches"))
        except OSError:
            continue
        out[int(t)] = n
    return out


def subscribers(srv, topic):
    """The server's count of subscribers that get this topic (None where it does not say)."""
    st = srv.call("status")
    if topic in st["subscribers"]:
        return st["subscribers"][topic]
    for b in srv.call("stream").get("topics", {}).get("batch", {}).get("streams", []):
        if b["topic"] == topic:
            return b["subscribers"]
    return 0


def wait_count(srv, topic, want, sock=None):
    """Wait until the server counts `want` subscribers of topic (a subscriber's socket keeps
    being drained meanwhile, so that the server never finds its queue full)."""
    deadline = time.time() + 10
    while subscribers(srv, topic) != want:
        if time.time() > deadline:
            raise RuntimeError("the server never counted %d subscriber(s) of %s" % (want, topic))
        while sock is not None and sock.poll(0):
            sock.recv_multipart()
        time.sleep(0.01)


def window(srv, seconds, sock):
    """One timed window: steps/s, messages/s and rows/s read, CPU microseconds per step and
    context switches per second of the simulation thread and of the server's other threads."""
    pid = srv.proc.pid
    cs0, c0 = ctxt_switches(pid), srv.cpu_seconds()
    a, t0 = srv.call("status"), time.perf_counter()
    msgs = rows = 0
    if sock is None:
        time.sleep(seconds)
    while sock is not None and time.perf_counter() - t0 < seconds:
        if sock.poll(50):
            while True:
                try:
                    parts = sock.recv_multipart(zmq.NOBLOCK)
                except zmq.Again:
                    break
                msgs += 1
                rows += len(json.loads(parts[1]).get("rows", ())) if parts[0].startswith(b"batch") else 1
    b, dt = srv.call("status"), time.perf_counter() - t0
    c1, cs1 = srv.cpu_seconds(), ctxt_switches(pid)
    steps = b["step"] - a["step"]
    sim = (cs1.get(pid, 0) - cs0.get(pid, 0)) / dt
    other = sum(n - cs0.get(t, n) for t, n in cs1.items() if t != pid) / dt
    return {"rate": steps / dt, "msgs": msgs / dt, "rows": rows / dt, "us_per_step": 1e6 * (c1 - c0) / max(steps, 1),
            "cs_sim": sim, "cs_other": other}


def quartiles(xs):
    xs = sorted(xs)
    q = statistics.quantiles(xs, n=4, method="inclusive") if len(xs) >= 2 else [xs[0]] * 3
    return xs[0], q[0], q[1], q[2], xs[-1]


def interleave(kinds, rounds, off, on, note=""):
    """Rounds of windows: per kind (the order rotated each round) an off window, off() -> its
    step rate, then the kind's, on(kind) -> its step rate; one more off window at the end. So each
    kind's window has an off window on either side: {kind: [its rate / the mean of those two]}.
    Prints each round's ratios (note(): what to add to the line)."""
    ratios = {k: [] for k in kinds}
    last_off = off()
    pending = []  # (kind, rate, the off rate before it) waiting for the off window after
    for rnd in range(rounds):
        order = kinds[rnd % len(kinds):] + kinds[:rnd % len(kinds)]
        for i, k in enumerate(order):
            if i > 0:
                last_off = off()
                for kk, rate, before in pending:
                    ratios[kk].append(rate / ((before + last_off) / 2))
                pending = []
            pending.append((k, on(k), last_off))
        last_off = off()
        for kk, rate, before in pending:
            ratios[kk].append(rate / ((before + last_off) / 2))
        print("  round %d: %s%s" % (rnd + 1, "  ".join("%s %.3f" % (k, ratios[k][-1]) for k in kinds),
                                    note() if note else ""), flush=True)
    return ratios


def print_ratios(kinds, ratios, label):
    """Per kind: the number of ratios, their median, its standard error (1.25 sigma / sqrt n),
    the extremes and quartiles."""
    print("  %-18s %4s %8s %8s   %s" % (label, "n", "median", "+-se", "min q1 q3 max"))
    for k in kinds:
        xs = ratios[k]
        lo, q1, med, q3, hi = quartiles(xs)
        se = 1.25 * statistics.stdev(xs) / len(xs) ** 0.5 if len(xs) > 1 else float("nan")
        print("  %-18s %4d %8.3f %8.3f   %.3f %.3f %.3f %.3f" % (k, len(xs), med, se, lo, q1, q3, hi))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tissued", default=os.path.join(ROOT, "build", "src", "cli", "tissued"))
    p.add_argument("--subscribers", default="stress", help="comma-separated subscription prefixes to compare")
    p.add_argument("--rounds", type=int, default=10)
    p.add_argument("--seconds", type=float, default=3.0, help="length of each timed window")
    p.add_argument("--settle", type=float, default=0.5, help="seconds after a (un)subscription before timing")
    p.add_argument("--cells", type=int, default=100)
    p.add_argument("--every", type=int, default=100, help="stress every this many steps")
    p.add_argument("--layout", default="split", choices=("split", "split-io", "shared"))
    p.add_argument("--server-policy", default="other", choices=("other", "inherit"))
    args = p.parse_args()
    kinds = [k for k in args.subscribers.split(",") if k]
    ncpu = os.cpu_count()
    if args.layout != "shared" and ncpu < 2:
        sys.exit("subscriber_cost: the %s layout needs 2 CPUs" % args.layout)
    tmp = tempfile.mkdtemp(prefix="subscriber-cost-")
    print("subscriber cost: %d cells, stress every %d steps, layout %s, %d rounds of %.1f s windows, kinds %s"
          % (args.cells, args.every, args.layout, args.rounds, args.seconds, ", ".join(kinds)))
    print("machine: %d CPUs, load average %.2f %.2f %.2f at start; this process's policy %s"
          % ((ncpu,) + os.getloadavg() + ({os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO"}
                                         .get(os.sched_getscheduler(0), str(os.sched_getscheduler(0))),)))
    everything = set(range(ncpu))
    if args.layout != "shared":
        # before this process's ZeroMQ context exists, so that its I/O thread (which reads
        # the subscriber's messages) inherits it; the server is pinned once started
        os.sched_setaffinity(0, everything - {0})
    srv = Server(args.tissued, args.cells, tmp)
    try:
        pid = srv.proc.pid
        if args.server_policy == "other":
            for t in os.listdir("/proc/%d/task" % pid):
                os.sched_setscheduler(int(t), os.SCHED_OTHER, os.sched_param(0))
        if args.layout == "split":
            pin([pid], {0})
        elif args.layout == "split-io":
            pin_sim_thread(pid, {0}, everything - {0})
        print("affinity: server threads %s; this process's threads %s" % (
            sorted({tuple(sorted(os.sched_getaffinity(int(t)))) for t in os.listdir("/proc/%d/task" % pid)}),
            sorted({tuple(sorted(os.sched_getaffinity(int(t)))) for t in os.listdir("/proc/self/task")})))
        srv.call("stream", {"topic": "stress", "every_steps": args.every})
        srv.call("stream", {"topic": "snapshot", "enabled": False})
        srv.call("resume")
        res = {k: [] for k in ["off"] + kinds}

        def off():
            time.sleep(args.settle)
            r = window(srv, args.seconds, None)
            res["off"].append(r)
            return r["rate"]

        def on(k):
            sock = srv.ctx.socket(zmq.SUB)
            sock.setsockopt(zmq.LINGER, 0)
            sock.connect(srv.stream)
            sock.setsockopt(zmq.SUBSCRIBE, k.encode())
            wait_count(srv, k, 1, sock)
            time.sleep(args.settle)
            while sock.poll(0):
                sock.recv_multipart()
            r = window(srv, args.seconds, sock)
            res[k].append(r)
            sock.close(0)
            wait_count(srv, k, 0)
            return r["rate"]

        ratios = interleave(kinds, args.rounds, off, on)
        print("\nstep rate with the subscriber / without (each on window against the mean of the off windows"
              " on either side)")
        print_ratios(kinds, ratios, "subscriber")
        print("\nper window kind (medians): steps/s, messages/s and rows/s read, server CPU us/step, context "
              "switches/s of the simulation thread and of the server's other threads")
        for k, rs in res.items():
            m = {f: statistics.median(r[f] for r in rs) for f in rs[0]}
            print("  %-18s %9.0f steps/s %7.0f msg/s %7.0f rows/s %6.2f us/step   cs/s sim %6.0f  other %6.0f"
                  % (k, m["rate"], m["msgs"], m["rows"], m["us_per_step"], m["cs_sim"], m["cs_other"]))
    finally:
        srv.close()
    print("load average %.2f %.2f %.2f at the end" % os.getloadavg())


if __name__ == "__main__":
    main()
