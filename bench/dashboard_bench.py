#!/usr/bin/python3
"""Does the browser dashboard slow the simulation? (a benchmark, not a test)

    /usr/bin/python3 bench/dashboard_bench.py [--tissued build/src/cli/tissued] [--browsers 3]
        [--fps 30] [--seconds 6] [--pairs 5] [--cells 100]

One `tissued serve` runs the whole time (default scene, 100 cells, a snapshot every 1000
steps and stress every 100, i.e. well over 30 snapshots/s to choose from). Headless
Chromium pages (--browsers) stay open throughout. Timing windows alternate:
  off: no gateway process (the pages sit in their reconnect loop, doing nothing);
  on:  the gateway runs with every page connected and drawing, at most --fps frames/s each.
The step rate of each window is (step at end - step at start) / wall time, from two
`status` calls. Each "on" window is paired with the "off" windows on both sides of it, so
slow drifts of the machine's speed cancel; the figure is the median of the ratios. The
frames each page drew during its window are counted from the page itself. The load
average is printed: the machine may be shared.
"""
import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
sys.path.insert(0, os.path.join(ROOT, "clients", "dashboard"))

from tissued_client import Client  # noqa: E402
from tissued_client.local import LocalServer  # noqa: E402

from headless import Gateway, chromium, stats  # noqa: E402


def wait_for(cond, timeout, what):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return
        time.sleep(0.05)
    raise RuntimeError("timed out waiting for " + what)


def cpu_seconds(pids):
    """user + system CPU seconds of these processes and all their descendants (/proc)."""
    kids, ticks = {}, {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open("/proc/%s/stat" % d) as f:
                    st = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            kids.setdefault(int(st[1]), []).append(int(d))
            ticks[int(d)] = int(st[11]) + int(st[12])
    total, todo = 0, list(pids)
    while todo:
        q = todo.pop()
        total += ticks.get(q, 0)
        todo.extend(kids.get(q, []))
    return total / os.sysconf("SC_CLK_TCK")


def window(c, seconds, groups):
    """steps/s of the server over a window, and the CPU share (cores) of each group of pids."""
    c0 = [cpu_seconds(g()) for g in groups]
    s0, t0 = c.status()["step"], time.perf_counter()
    time.sleep(seconds)
    s1, t1 = c.status()["step"], time.perf_counter()
    c1 = [cpu_seconds(g()) for g in groups]
    return (s1 - s0) / (t1 - t0), [(b - a) / (t1 - t0) for a, b in zip(c0, c1)]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tissued")
    p.add_argument("--browsers", type=int, default=3)
    p.add_argument("--fps", type=float, default=30)
    p.add_argument("--seconds", type=float, default=6, help="length of each timing window")
    p.add_argument("--pairs", type=int, default=5, help="on windows (each between two off windows)")
    p.add_argument("--cells", type=int, default=100)
    p.add_argument("--snapshot-every", type=int, default=1000)
    p.add_argument("--nice-pages", type=int, default=10,
                   help="niceness of the pages (Chromium), as the gateway's own --nice: the pages "
                        "stand in for browsers on other machines (0: compete with the simulation)")
    args = p.parse_args()
    if args.tissued:
        args.tissued = os.path.abspath(args.tissued)

    scene = {"name": "dashboard-bench", "tissue": {"cells": args.cells, "seed": 1},
             "protocol": [{"for": {"time": 1e12}}],
             "observe": {"every": 100, "snapshot_every": args.snapshot_every}}
    tmp = tempfile.mkdtemp(prefix="dashboard-bench-")
    browsers, gw = [], None
    load0 = os.getloadavg()
    print("machine: %d CPUs, load average %.2f %.2f %.2f at the start" % ((os.cpu_count(),) + load0))
    try:
        with LocalServer(scene=scene, tissued=args.tissued) as srv, Client(srv.control) as c:
            # what starts from here on (gateway, Chromium) inherits this niceness; the
            # server, started above, keeps its own
            if args.nice_pages > 0:
                os.nice(args.nice_pages)
            gw = Gateway(srv.control, extra_args=["--fps", str(args.fps)]).start()
            port = gw.port
            for _ in range(args.browsers):
                d = chromium(tmp)
                d.get(gw.url)
                browsers.append(d)
            c.resume()
            groups = [lambda: [srv.proc.pid], lambda: [gw.proc.pid] if gw is not None else [],
                      lambda: [d.service.process.pid for d in browsers]]
            off, on, fps, cpu_off, cpu_on, ms = [], [], [], [], [], []
            for k in range(2 * args.pairs + 1):
                if k % 2 == 0:  # off: no gateway
                    if gw is not None:
                        gw.stop()
                        gw = None
                        wait_for(lambda: all(stats(d)["ws"] != "open" for d in browsers), 30, "pages to notice")
                    rate, cpu = window(c, args.seconds, groups)
                    off.append(rate)
                    cpu_off.append(cpu)
                    print("off  %9.0f steps/s   CPU (cores) server %.2f, pages %.2f" % (rate, cpu[0], cpu[2]),
                          flush=True)
                else:  # on: gateway + every page connected and drawing
                    gw = Gateway(srv.control, port, ["--fps", str(args.fps)]).start()
                    f0 = [stats(d)["framesDrawn"] for d in browsers]
                    wait_for(lambda: all(stats(d)["ws"] == "open" and stats(d)["framesDrawn"] >= f + 3
                                         for d, f in zip(browsers, f0)), 60, "pages to draw")
                    f0 = [stats(d)["framesDrawn"] for d in browsers]
                    t0 = time.perf_counter()
                    rate, cpu = window(c, args.seconds, groups)
                    dt = time.perf_counter() - t0
                    on.append(rate)
                    cpu_on.append(cpu)
                    fps.append([(stats(d)["framesDrawn"] - f) / dt for d, f in zip(browsers, f0)])
                    ms.append([(stats(d)["tissueMs"], stats(d)["plotMs"]) for d in browsers])
                    print("on   %9.0f steps/s   CPU (cores) server %.2f, gateway %.2f, pages %.2f;"
                          "  frames/s per page: %s" % (rate, cpu[0], cpu[1], cpu[2],
                                                       " ".join("%.1f" % x for x in fps[-1])), flush=True)
            status = c.status()
    finally:
        for d in browsers:
            d.quit()
        if gw is not None:
            gw.stop()
        shutil.rmtree(tmp, ignore_errors=True)
    ratios = [on[i] / ((off[i] + off[i + 1]) / 2) for i in range(len(on))]
    # The server's own CPU per step: what the gateway costs the server itself, whatever share
    # of the machine the scheduler gives it (a shared machine moves the step rate far more).
    per_step = lambda rate, cpu: cpu[0] / rate if rate > 0 else float("nan")  # noqa: E731
    cpu_ratios = [per_step(on[i], cpu_on[i]) / ((per_step(off[i], cpu_off[i]) + per_step(off[i + 1], cpu_off[i + 1])) / 2)
                  for i in range(len(on))]
    load1 = os.getloadavg()
    print("\nratios on/off (each on window over the mean of its two off neighbours): %s" %
          " ".join("%.3f" % r for r in ratios))
    print("median ratio %.3f  (min %.3f, max %.3f)" % (statistics.median(ratios), min(ratios), max(ratios)))
    print("server CPU per step, on/off: %s; median %.3f" % (" ".join("%.3f" % r for r in cpu_ratios),
                                                             statistics.median(cpu_ratios)))
    print("step rate: off median %.0f, on median %.0f steps/s; %d cells, snapshot every %d steps"
          % (statistics.median(off), statistics.median(on), args.cells, args.snapshot_every))
    allf = [x for row in fps for x in row]
    print("frames drawn per page per second while on: median %.1f (min %.1f, max %.1f), cap %g"
          % (statistics.median(allf), min(allf), max(allf), args.fps))
    print("JavaScript time per draw in a page (running mean, median over pages and windows): "
          "tissue %.1f ms, plots %.1f ms" % (statistics.median(x[0] for row in ms for x in row),
                                             statistics.median(x[1] for row in ms for x in row)))
    med = lambda rows, k: statistics.median(r[k] for r in rows)  # noqa: E731
    print("CPU (cores, median): server off %.2f / on %.2f; gateway on %.2f; pages off %.2f / on %.2f"
          % (med(cpu_off, 0), med(cpu_on, 0), med(cpu_on, 1), med(cpu_off, 2), med(cpu_on, 2)))
    print("load average at the end: %.2f %.2f %.2f; server subscribers at the end: %s"
          % (load1 + (json.dumps(status["subscribers"]),)))


if __name__ == "__main__":
    main()
