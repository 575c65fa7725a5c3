#!/usr/bin/python3
"""Where a dashboard page's CPU goes, per frame it draws (a benchmark, not a test; ~30 s a window).

    /usr/bin/python3 bench/dashboard_page_cost.py [--tissued build/src/cli/tissued] [--browsers 1]
        [--fps 30] [--seconds 10] [--warmup 8] [--reps 2] [--tree DIR] [--autogroup-nice -15]

One `tissued serve` (the dashboard bench's scene: 100 cells, a snapshot every 1000 steps,
stress every 100), one gateway (--fps, --cpu-headroom 0) and --browsers headless Chromium
pages (clients/dashboard/headless.py, as the tests and bench/dashboard_bench.py run them).
After --warmup seconds, each window reports, per frame the pages drew:
  - the CPU of every Chromium thread from /proc, by process type and thread name (the
    renderer's main thread runs the page's JavaScript, layout, paint and the canvases'
    software rasterization; its Compositor thread and the GPU process' VizCompositorThread
    composite the frame; the IO threads carry the WebSocket), and the total;
  - Chromium's own counters (DevTools Performance.getMetrics: TaskDuration is the renderer
    main thread's busy wall time, ScriptDuration the JavaScript's, LayoutDuration and
    RecalcStyleDuration);
  - the page's running means of its tissue and plot draws (JavaScript only).
--tree DIR takes the gateway and the page from another checkout (a before/after in one
locked command). The machine's load average is printed; CPU per frame depends little on
the load, frames per second much (run it under flock /work/team/bench.lock).
"""
import argparse
import os
import shutil
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def process_type(pid):
    """Chromium's --type (renderer, gpu-process, utility:NetworkService, ...) or browser."""
    with open("/proc/%d/cmdline" % pid) as f:
        args = f.read().replace("\0", " ").split()  # (Chromium rewrites its title with spaces)
    if args and "chromedriver" in args[0]:
        return "chromedriver"
    typ = "browser"
    for a in args:
        if a.startswith("--type="):
            typ = a[len("--type="):]
        elif a.startswith("--utility-sub-type="):
            typ += ":" + a.rsplit(".", 1)[-1]
    return typ


def thread_ticks(pids):
    """{(process type, thread name without its digits): CPU clock ticks}"""
    out = {}
    for p in pids:
        try:
            typ = process_type(p)
            tids = os.listdir("/proc/%d/task" % p)
        except OSError:
            continue
        for t in tids:
            try:
                with open("/proc/%d/task/%s/stat" % (p, t)) as f:
                    s = f.read()
            except OSError:
                continue
            name = s[s.index("(") + 1:s.rindex(")")].rstrip("0123456789")
            fields = s.rsplit(")", 1)[1].split()
            key = (typ, name)
            out[key] = out.get(key, 0) + int(fields[11]) + int(fields[12])
    return out


def metrics(d):
    return {m["name"]: m["value"] for m in d.execute_cdp_cmd("Performance.getMetrics", {})["metrics"]}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tissued")
    p.add_argument("--browsers", type=int, default=1)
    p.add_argument("--fps", type=float, default=30)
    p.add_argument("--seconds", type=float, default=10, help="length of each window")
    p.add_argument("--warmup", type=float, default=8)
    p.add_argument("--reps", type=int, default=2, help="windows")
    p.add_argument("--cells", type=int, default=100)
    p.add_argument("--tree", default=ROOT, help="the checkout whose gateway and page to run (default: this one)")
    p.add_argument("--top", type=int, default=8, help="threads listed (the rest summed by process type)")
    p.add_argument("--autogroup-nice", type=int, default=None,
                   help="run in a scheduler autogroup of its own at this niceness (as dashboard_bench.py)")
    args = p.parse_args()
    if args.tissued:
        args.tissued = os.path.abspath(args.tissued)
    sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
    sys.path.insert(0, os.path.join(os.path.abspath(args.tree), "clients", "dashboard"))
    from tissued_client import Client
    from tissued_client.local import LocalServer
    from headless import Gateway, chromium, stats  # (first: the --tree's, not the one dashboard_bench takes)
    from dashboard_bench import tree
    if args.autogroup_nice is not None:
        try:
            os.setsid()
        except OSError:
            pass
        with open("/proc/self/autogroup", "w") as f:
            f.write(str(args.autogroup_nice))
    scene = {"name": "dashboard-bench", "tissue": {"cells": args.cells, "seed": 1},
             "protocol": [{"for": {"time": 1e12}}], "observe": {"every": 100, "snapshot_every": 1000}}
    tck = os.sysconf("SC_CLK_TCK")
    tmp = tempfile.mkdtemp(prefix="dashboard-page-cost-")
    print("tree %s; %d page(s) at --fps %g; load average %.2f %.2f %.2f"
          % ((os.path.abspath(args.tree), args.browsers, args.fps) + os.getloadavg()))
    browsers = []
    try:
        with LocalServer(scene=scene, tissued=args.tissued) as srv, Client(srv.control) as c, \
                Gateway(srv.control, 0, ["--fps", str(args.fps), "--cpu-headroom", "0"]) as gw:
            c.resume()
            for _ in range(args.browsers):
                browsers.append(chromium(tmp))
            for d in browsers:
                d.execute_cdp_cmd("Performance.enable", {})
                d.get(gw.url)
            time.sleep(args.warmup)
            totals = []
            for _ in range(args.reps):
                pids = tree([d.service.process.pid for d in browsers])
                th0, m0, s0 = thread_ticks(pids), [metrics(d) for d in browsers], [stats(d) for d in browsers]
                t0 = time.perf_counter()
                time.sleep(args.seconds)
                dt = time.perf_counter() - t0
                th1, m1, s1 = thread_ticks(pids), [metrics(d) for d in browsers], [stats(d) for d in browsers]
                frames = sum(b["framesDrawn"] - a["framesDrawn"] for a, b in zip(s0, s1))
                if frames == 0:
                    print("window %.1f s: no frame drawn" % dt)
                    continue
                ms = lambda ticks: 1e3 * ticks / tck / frames  # noqa: E731
                cpu = {k: v - th0.get(k, 0) for k, v in th1.items()}
                total = sum(cpu.values())
                totals.append(ms(total))
                print("\nwindow %.1f s: %.1f frames/s per page; load average %.2f; CPU per frame drawn %.2f ms "
                      "(%.3f cores in all)" % (dt, frames / dt / len(browsers), os.getloadavg()[0], ms(total),
                                               total / tck / dt))
                by_type = {}
                for (typ, _), v in cpu.items():
                    by_type[typ] = by_type.get(typ, 0) + v
                print("  by process: " + ", ".join("%s %.2f" % (t, ms(v)) for t, v in
                                                   sorted(by_type.items(), key=lambda kv: -kv[1]) if v > 0))
                print("  by thread:  " + ", ".join("%s/%s %.2f" % (t, n, ms(v)) for (t, n), v in
                                                   sorted(cpu.items(), key=lambda kv: -kv[1])[:args.top] if v > 0))
                d_m = {k: sum(b.get(k, 0) - a.get(k, 0) for a, b in zip(m0, m1)) for k in m1[0]}
                print("  renderer main thread (DevTools), ms per frame: task %.2f, script %.2f, layout %.2f "
                      "(%.2f layouts), style %.2f"
                      % tuple([1e3 * d_m.get(k, 0) / frames for k in ("TaskDuration", "ScriptDuration", "LayoutDuration")]
                              + [d_m.get("LayoutCount", 0) / frames, 1e3 * d_m.get("RecalcStyleDuration", 0) / frames]))
                print("  the page's own running means (JavaScript): tissue %.2f ms a frame, plots %.2f ms a redraw; "
                      "%d samples" % (s1[0]["tissueMs"], s1[0]["plotMs"], s1[0]["samples"]))
            if totals:
                print("\nCPU per frame drawn, per window: %s ms" % " ".join("%.2f" % x for x in totals))
    finally:
        for d in browsers:
            d.quit()
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
