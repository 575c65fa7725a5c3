#!/usr/bin/python3
"""Does the browser dashboard slow the simulation? (a benchmark, not a test; about 2.5 min a layout)

    /usr/bin/python3 bench/dashboard_bench.py [--tissued build/src/cli/tissued] [--browsers 3]
        [--fps 30] [--seconds 8] [--reps 3] [--warmup 4] [--cells 100] [--layouts split,split-io,pinned,shared]

One `tissued serve` runs the whole time (default scene, 100 cells, a snapshot every 1000
steps and stress every 100: far more than 30 snapshots/s to choose from). Headless Chromium
pages (--browsers) stay open throughout. Four layouts of the processes on the CPUs, one after
the other, each against its own gateway-less baseline:
  split:  the server alone on CPU 0; the gateway and Chromium on the other CPUs (a server host
          with a core to spare for the gateway, the browsers standing in for laptops: what the
          server pays is its own cost of feeding the gateway);
  split-io: as split, but only the server's simulation thread on CPU 0, its ZeroMQ I/O
          threads with the gateway (on a many-core host they run on another core anyway:
          this separates the simulation's loss from the cost of the network I/O);
  pinned: the server and the gateway on CPU 0, Chromium on CPU 1 (the pages stand in for
          browsers on the user's laptop: they cost the server's host nothing but the gateway,
          which must then share the server's one core);
  shared: everything on every CPU (the pages on the server's own machine, competing).
Within a layout, timing windows of three kinds follow each other, off, gw, off, on, off,
gw, off, on, ..., off (--reps times gw and on):
  off: no gateway process (the pages on about:blank);
  gw:  the gateway alone, no page connected (what the gateway itself costs the server: its
       stress subscription and status polls);
  on:  the gateway (default settings, --fps) with every page connected and drawing; timed
       after --warmup seconds, so that its frame-rate adaptation has settled.
The step rate of each window is (step at end - step at start) / wall time, from two `status`
calls. Each gw and on window is compared with the mean of the off windows on both sides of it
(slow drifts of the machine cancel); a kind's figure is the median of its ratios, given with
their spread (min..max) and mean +- 2 standard errors, which says whether the run resolves
the 2% that matter here. The on/gw ratio of neighbouring windows is the pages' share (what
3 browsers add to the gateway's own cost). The frames each page drew are counted from the
page itself, the snapshots the server built from its sequence numbers; CPU per frame (the
pages', the gateway's) from /proc. The load average is printed: the machine may be shared.
A layout meets the target only if its on ratio's mean - 2 SE is >= 0.95 AND the pages drew at
least 0.8 x --fps frames a second each (the target is stated at 30 snapshots/s: a layout whose
pages get a few frames a second says nothing about it); it fails where mean + 2 SE < 0.95, and
an interval that spans 0.95 is reported as not resolved.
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
from dashboard_page_cost import process_type  # noqa: E402


def autogroup():
    try:
        with open("/proc/sys/kernel/sched_autogroup_enabled") as f:
            return "on" if f.read().strip() == "1" else "off"
    except OSError:
        return "unknown"


def autogroups(pids):
    """The scheduler autogroups of these processes and their descendants (niceness counts
    only between threads of one autogroup)."""
    out = set()
    for p in tree(pids):
        try:
            with open("/proc/%d/autogroup" % p) as f:
                out.add(f.read().split()[0])
        except OSError:
            pass
    return ",".join(sorted(out)) or "-"


def wait_for(cond, timeout, what):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return
        time.sleep(0.05)
    raise RuntimeError("timed out waiting for " + what)


def proc_table():
    """{pid: (ppid, cpu ticks)} of every process (/proc)."""
    out = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open("/proc/%s/stat" % d) as f:
                    st = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            out[int(d)] = (int(st[1]), int(st[11]) + int(st[12]))
    return out


def tree(pids, table=None):
    """These processes and all their descendants."""
    table = table or proc_table()
    kids = {}
    for p, (pp, _) in table.items():
        kids.setdefault(pp, []).append(p)
    out, todo = [], list(pids)
    while todo:
        q = todo.pop()
        out.append(q)
        todo.extend(kids.get(q, []))
    return out


def cpu_seconds(pids):
    """user + system CPU seconds of these processes and all their descendants."""
    table = proc_table()
    return sum(table.get(p, (0, 0))[1] for p in tree(pids, table)) / os.sysconf("SC_CLK_TCK")


def chromium_kind(roots, kind):
    """The processes of kind ("renderer", "gpu-process") of these Chromiums (neither has
    children of its own, so cpu_seconds counts each once)."""
    out = []
    for p in tree(roots):
        try:
            if process_type(p) == kind:
                out.append(p)
        except OSError:
            pass
    return out


def pin(pids, cpus):
    """Every thread of these processes and their descendants onto cpus (new children and
    threads inherit it)."""
    for p in tree(pids):
        try:
            for t in os.listdir("/proc/%d/task" % p):
                os.sched_setaffinity(int(t), cpus)
        except OSError:  # gone meanwhile
            pass


def pin_sim_thread(pid, cpus, others):
    """The server's simulation thread (its main thread) onto cpus, its other threads
    (ZeroMQ's I/O thread and reaper) onto others."""
    for t in os.listdir("/proc/%d/task" % pid):
        try:
            os.sched_setaffinity(int(t), cpus if int(t) == pid else others)
        except OSError:
            pass


def built(st):
    """Snapshots the server has built: its snapshot topic's and its frame topic's (one per
    frame asked for) sequence numbers."""
    q = st["sequences"]
    return q["snapshot"] + q.get("frame", 0)


def own_autogroup(nice):
    """Put the bench (and all it starts) in a scheduler autogroup of its own (a new session)
    at this niceness, and say how it went. With autogroup scheduling on, the kernel shares
    the CPUs first between autogroups (sessions), whatever the niceness of their threads:
    on a machine that other people's sessions load, --server-nice alone does not shield the
    experiment (the server got 0.14 of a core at nice -10 under a load average of 40). A
    group's niceness weighs it against the others; inside it the server, the gateway and the
    pages keep their niceness relative to each other."""
    try:
        os.setsid()
    except OSError:
        pass  # already a session leader: its autogroup is its own
    try:
        with open("/proc/self/autogroup", "w") as f:
            f.write(str(nice))
        with open("/proc/self/autogroup") as f:
            return f.read().strip()
    except OSError as e:
        return "autogroup niceness not set: %s" % e


def drop_raise_priority():
    """Chromium sets its threads' priorities itself (nice 0 for most, -8 for its compositor,
    display and IO threads), which it can only do here because the bench runs as root: an
    unprivileged browser keeps the niceness it was started with. Drop CAP_SYS_NICE from the
    bounding set, so that the programs started from here on (the gateway, chromedriver and
    Chromium) keep --nice-pages as a user's browser would; this process keeps its own
    capabilities (it still sets the server's niceness)."""
    import ctypes
    PR_CAPBSET_DROP, CAP_SYS_NICE = 24, 23
    if os.geteuid() != 0:
        return "not root: the pages cannot raise their priority anyway"
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_CAPBSET_DROP, CAP_SYS_NICE, 0, 0, 0) != 0:
        return "prctl(PR_CAPBSET_DROP): %s" % os.strerror(ctypes.get_errno())
    return "CAP_SYS_NICE dropped for the pages"


def niceness(pids):
    """{niceness: number of threads} over these processes and their descendants."""
    out = {}
    for p in tree(pids):
        try:
            for t in os.listdir("/proc/%d/task" % p):
                n = os.getpriority(os.PRIO_PROCESS, int(t))
                out[n] = out.get(n, 0) + 1
        except OSError:
            pass
    return dict(sorted(out.items()))


def window(c, seconds, groups):
    """steps/s of the server over a window, the CPU share (cores) of each group of pids,
    and the snapshots the server built per second."""
    c0 = [cpu_seconds(g()) for g in groups]
    st0, t0 = c.status(), time.perf_counter()
    time.sleep(seconds)
    st1, t1 = c.status(), time.perf_counter()
    c1 = [cpu_seconds(g()) for g in groups]
    dt = t1 - t0
    return ((st1["step"] - st0["step"]) / dt, [(b - a) / dt for a, b in zip(c0, c1)],
            (built(st1) - built(st0)) / dt)


def spread(xs):
    """'median (min..max; mean +- 2 SE)' of ratios."""
    if not xs:
        return "-"
    med = statistics.median(xs)
    if len(xs) < 2:
        return "%.3f (one window)" % med
    se = statistics.stdev(xs) / len(xs) ** 0.5
    return "%.3f (%.3f..%.3f; mean %.3f +- %.3f)" % (med, min(xs), max(xs), statistics.mean(xs), 2 * se)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tissued")
    p.add_argument("--browsers", type=int, default=3)
    p.add_argument("--fps", type=float, default=30)
    p.add_argument("--seconds", type=float, default=8, help="length of each timing window")
    p.add_argument("--reps", "--pairs", type=int, default=3,
                   help="gw and on windows per layout, each between two off windows")
    p.add_argument("--warmup", type=float, default=4, help="seconds of an on window before it is timed")
    p.add_argument("--cells", type=int, default=100)
    p.add_argument("--snapshot-every", type=int, default=1000)
    p.add_argument("--layouts", default="split,split-io,pinned,shared")
    p.add_argument("--nice-pages", type=int, default=10,
                   help="niceness of the pages (Chromium), as the gateway's own --nice (0: compete "
                        "with the simulation at its priority)")
    p.add_argument("--server-nice", type=int, default=0,
                   help="run the server at this niceness and everything else that much higher too "
                        "(the pages at it + --nice-pages, the gateway + its --nice): on a machine "
                        "others load, -10 shields the whole experiment from them without changing "
                        "its priorities relative to the server (needs root; default 0)")
    p.add_argument("--gateway-args", default="--cpu-headroom 0",
                   help="more arguments for the gateway (default %(default)s: the pages at the rate they "
                        "draw, up to --fps, as the target states; the gateway's own default lowers every "
                        "page to --min-fps while less than 10%% of the host's CPU is idle, which a busy "
                        "server and 3 pages cause on 2 cores)")
    p.add_argument("--autogroup-nice", type=int, default=None,
                   help="run the whole experiment in an autogroup of its own at this niceness (e.g. "
                        "-15 on a machine others load: with autogroup scheduling on, only this shields "
                        "it; default: the caller's autogroup, as it is). Needs root for < 0; the bench "
                        "then starts a session of its own (Ctrl-C from the terminal no longer reaches it)")
    p.add_argument("--pages-may-raise-priority", action="store_true",
                   help="let Chromium (run as root) set its threads to nice 0 and -8 as it likes, "
                        "instead of keeping --nice-pages")
    args = p.parse_args()
    if args.tissued:
        args.tissued = os.path.abspath(args.tissued)
    layouts = args.layouts.split(",")
    ncpu = os.cpu_count()
    all_cpus = set(range(ncpu))
    if set(layouts) & {"pinned", "split", "split-io"} and ncpu < 2:
        sys.exit("dashboard_bench: the pinned and split layouts need 2 CPUs")
    unknown = set(layouts) - {"split", "split-io", "pinned", "shared"}
    if unknown:
        sys.exit("dashboard_bench: unknown layout(s) %s (use split, split-io, pinned, shared)" % ",".join(sorted(unknown)))

    scene = {"name": "dashboard-bench", "tissue": {"cells": args.cells, "seed": 1},
             "protocol": [{"for": {"time": 1e12}}],
             "observe": {"every": 100, "snapshot_every": args.snapshot_every}}
    gw_args = ["--fps", str(args.fps)] + args.gateway_args.split()
    tmp = tempfile.mkdtemp(prefix="dashboard-bench-")
    browsers, gw = [], None
    results = {}
    print("machine: %d CPUs, load average %.2f %.2f %.2f at the start; server niceness %d, pages %d, "
          "gateway %d + its --nice; gateway args: %s; autogroup scheduling %s"
          % ((ncpu,) + os.getloadavg() + (args.server_nice, args.server_nice + args.nice_pages,
                                          args.server_nice, " ".join(gw_args), autogroup())))
    if args.autogroup_nice is not None:
        print("autogroup: %s" % own_autogroup(args.autogroup_nice))
    t_start = time.monotonic()
    try:
        with LocalServer(scene=scene, tissued=args.tissued) as srv, Client(srv.control) as c:
            # what starts from here on (gateway, Chromium) inherits this niceness; the
            # server, started above, keeps its own
            if args.server_nice:
                for t in os.listdir("/proc/%d/task" % srv.proc.pid):
                    os.setpriority(os.PRIO_PROCESS, int(t), args.server_nice)
            os.setpriority(os.PRIO_PROCESS, 0, args.server_nice + args.nice_pages)
            if not args.pages_may_raise_priority:
                print("pages' priority: %s" % drop_raise_priority())
            for _ in range(args.browsers):
                browsers.append(chromium(tmp))
            c.resume()
            page_pids = lambda: [d.service.process.pid for d in browsers]  # noqa: E731
            groups = [lambda: [srv.proc.pid], lambda: [gw.proc.pid] if gw is not None else [], page_pids,
                      lambda: chromium_kind(page_pids(), "renderer"), lambda: chromium_kind(page_pids(), "gpu-process")]
            for layout in layouts:
                server_cpus, gw_cpus, page_cpus = {
                    "split": ({0}, all_cpus - {0}, all_cpus - {0}),
                    "split-io": ({0}, all_cpus - {0}, all_cpus - {0}),
                    "pinned": ({0}, {0}, all_cpus - {0}),
                    "shared": (all_cpus, all_cpus, all_cpus)}[layout]
                pin([srv.proc.pid], server_cpus)
                if layout == "split-io":
                    pin_sim_thread(srv.proc.pid, server_cpus, all_cpus - {0})
                pin(page_pids(), page_cpus)
                load0 = os.getloadavg()
                r = results[layout] = {"off": [], "gw": [], "on": [], "cpu_off": [], "cpu_gw": [], "cpu_on": [],
                                       "fps": [], "cap": [], "ms": [], "snaps": [], "recv": [], "sent": [],
                                       "order": [], "load0": load0}
                print("\n%s: server on CPU %s, gateway on CPU %s, pages on CPU %s; load average %.2f" % (
                    layout, ",".join(map(str, sorted(server_cpus))), ",".join(map(str, sorted(gw_cpus))),
                    ",".join(map(str, sorted(page_cpus))), load0[0]), flush=True)
                for k in range(4 * args.reps + 1):
                    kind = ("off", "gw", "off", "on")[k % 4]
                    if kind == "off":  # no gateway, pages on a blank page
                        if gw is not None:
                            gw.stop()
                            gw = None
                        for d in browsers:
                            d.get("about:blank")
                        rate, cpu, snaps = window(c, args.seconds, groups)
                        r["off"].append(rate)
                        r["cpu_off"].append(cpu)
                        print("  off  %9.0f steps/s   CPU (cores) server %.2f, pages %.2f" % (rate, cpu[0], cpu[2]),
                              flush=True)
                        continue
                    # the gateway starts at the server's niceness and lowers itself by its --nice
                    # (10), as from the user's shell (it inherited the pages' niceness before
                    # session 6, so ran at 19)
                    os.setpriority(os.PRIO_PROCESS, 0, args.server_nice)
                    try:
                        gw = Gateway(srv.control, 0, gw_args)
                        gw.start()
                    finally:
                        os.setpriority(os.PRIO_PROCESS, 0, args.server_nice + args.nice_pages)
                    pin([gw.proc.pid], gw_cpus)
                    if kind == "gw":  # the gateway alone: its stress subscription and status polls
                        # (its event subscription: its stress rows may come by a batch stream)
                        wait_for(lambda: c.status()["subscribers"]["event"] >= 1, 30, "the gateway to subscribe")
                        time.sleep(args.warmup / 2)
                        rate, cpu, snaps = window(c, args.seconds, groups)
                        r["gw"].append(rate)
                        r["cpu_gw"].append(cpu)
                        r["order"].append("gw")
                        print("  gw   %9.0f steps/s   CPU (cores) server %.2f, gateway %.2f (no page)"
                              % (rate, cpu[0], cpu[1]), flush=True)
                        continue
                    # on: gateway + every page connected and drawing
                    for d in browsers:
                        d.get(gw.url)
                    wait_for(lambda: all(stats(d)["ws"] == "open" for d in browsers), 60, "pages to connect")
                    f0 = [stats(d)["framesDrawn"] for d in browsers]
                    wait_for(lambda: all(stats(d)["framesDrawn"] >= f + 3 for d, f in zip(browsers, f0)),
                             60, "pages to draw")
                    time.sleep(args.warmup)
                    s0 = [stats(d) for d in browsers]
                    f0 = [s["framesDrawn"] for s in s0]
                    g0 = [s["framesReceived"] for s in s0]
                    t0 = time.perf_counter()
                    rate, cpu, snaps = window(c, args.seconds, groups)
                    dt = time.perf_counter() - t0
                    r["on"].append(rate)
                    r["cpu_on"].append(cpu)
                    r["order"].append("on")
                    r["snaps"].append(snaps)
                    ss = [stats(d) for d in browsers]
                    r["fps"].append([(s["framesDrawn"] - f) / dt for s, f in zip(ss, f0)])
                    r["recv"].append(sum(s["framesReceived"] - g for s, g in zip(ss, g0)) / dt)
                    r["cap"].append([s["fps"] for s in ss])
                    r["ms"].append([(s["tissueMs"], s["plotMs"]) for s in ss])
                    print("  on   %9.0f steps/s   CPU (cores) server %.2f, gateway %.2f, pages %.2f; "
                          "frames/s per page %s (gateway's cap now %s); server built %.1f snapshots/s, "
                          "pages received %.1f frames/s in all"
                          % (rate, cpu[0], cpu[1], cpu[2], " ".join("%.1f" % x for x in r["fps"][-1]),
                             " ".join("%g" % x for x in r["cap"][-1]), snaps, r["recv"][-1]), flush=True)
                    if k == 3:
                        print("       threads by niceness: server %s, gateway %s, pages %s; autogroups: "
                              "server %s, gateway %s, pages %s"
                              % (niceness([srv.proc.pid]), niceness([gw.proc.pid]), niceness(page_pids()),
                                 autogroups([srv.proc.pid]), autogroups([gw.proc.pid]),
                                 autogroups(page_pids())))
                r["load1"] = os.getloadavg()
            if gw is not None:
                gw.stop()
                gw = None
            status = c.status()
    finally:
        for d in browsers:
            d.quit()
        if gw is not None:
            gw.stop()
        shutil.rmtree(tmp, ignore_errors=True)

    per_step = lambda rate, cpu: cpu[0] / rate if rate > 0 else float("nan")  # noqa: E731
    med = statistics.median
    print("\n%d cells, snapshot every %d steps, stress every 100; %d pages, --fps %g; windows of %g s, "
          "%d each of gw and on per layout; %.0f s in all"
          % (args.cells, args.snapshot_every, args.browsers, args.fps, args.seconds, args.reps,
             time.monotonic() - t_start))
    for layout, r in results.items():
        off = r["off"]
        # window i of kind gw/on sits between off[i] and off[i + 1] (i counts gw and on together)
        ratios = {"gw": [], "on": []}
        cpu_ratios = {"gw": [], "on": []}
        seen = {"gw": 0, "on": 0}
        for i, kind in enumerate(r["order"]):
            j = seen[kind]
            seen[kind] += 1
            rate, cpu = r[kind][j], r["cpu_" + kind][j]
            ratios[kind].append(rate / ((off[i] + off[i + 1]) / 2))
            cpu_ratios[kind].append(per_step(rate, cpu) / ((per_step(off[i], r["cpu_off"][i]) +
                                                              per_step(off[i + 1], r["cpu_off"][i + 1])) / 2))
        allf = [x for row in r["fps"] for x in row]
        # each page's CPU per frame it drew; the gateway's per frame it sent (the gw windows' CPU off)
        page_ms = [1e3 * cpu[2] / sum(f) for cpu, f in zip(r["cpu_on"], r["fps"]) if sum(f) > 0]
        # of which the renderers (the page's JavaScript, layout, paint, canvas rasterization,
        # its compositor thread) and the GPU processes (the display compositor, in software here)
        split_ms = [[1e3 * cpu[k] / sum(f) for cpu, f in zip(r["cpu_on"], r["fps"]) if sum(f) > 0] for k in (3, 4)]
        gw_idle = med(x[1] for x in r["cpu_gw"]) if r["cpu_gw"] else 0.0
        gw_ms = [1e3 * (cpu[1] - gw_idle) / recv for cpu, recv in zip(r["cpu_on"], r["recv"]) if recv > 0]
        print("\n[%s] load average %.2f at its start, %.2f at its end" % (layout, r["load0"][0], r["load1"][0]))
        print("  step rate on/off per window: %s" % " ".join("%.3f" % x for x in ratios["on"]))
        print("  step rate gw/off per window: %s" % " ".join("%.3f" % x for x in ratios["gw"]))
        print("  step rate, median (spread; mean +- 2 SE): gateway alone %s; gateway + %d pages %s"
              % (spread(ratios["gw"]), args.browsers, spread(ratios["on"])))
        if ratios["gw"] and ratios["on"]:
            print("  so the gateway itself costs %.1f%% of the step rate, the %d pages %.1f%% more (medians)"
                  % (100 * (1 - med(ratios["gw"])), args.browsers, 100 * (med(ratios["gw"]) - med(ratios["on"]))))
        print("  server CPU per step vs off: gateway alone %s; + pages %s"
              % (spread(cpu_ratios["gw"]), spread(cpu_ratios["on"])))
        print("  step rate: off median %.0f, gw median %.0f, on median %.0f steps/s"
              % (med(off), med(r["gw"]) if r["gw"] else float("nan"), med(r["on"])))
        print("  CPU (cores, median): server off %.2f / gw %.2f / on %.2f; gateway alone %.3f, with pages %.3f; "
              "pages on %.2f"
              % (med(x[0] for x in r["cpu_off"]), med(x[0] for x in r["cpu_gw"]) if r["cpu_gw"] else float("nan"),
                 med(x[0] for x in r["cpu_on"]), gw_idle, med(x[1] for x in r["cpu_on"]),
                 med(x[2] for x in r["cpu_on"])))
        nan = float("nan")
        print("  CPU per frame: a page %.1f ms per frame it draws (renderer %.1f, GPU process %.1f, the rest %.1f), "
              "the gateway %.2f ms more per frame it sends"
              % (med(page_ms) if page_ms else nan, med(split_ms[0]) if page_ms else nan,
                 med(split_ms[1]) if page_ms else nan,
                 med(a - b - c for a, b, c in zip(page_ms, *split_ms)) if page_ms else nan,
                 med(gw_ms) if gw_ms else nan))
        print("  frames drawn per page per second: median %.1f (min %.1f, max %.1f); gateway's cap at the end: %s"
              % (med(allf), min(allf), max(allf), " ".join("%g" % x for x in r["cap"][-1])))
        print("  snapshots the server built per second while on: median %.1f; frames the pages received "
              "per second, all pages together: median %.1f (one snapshot can go to several pages)"
              % (med(r["snaps"]), med(r["recv"])))
        print("  JavaScript per draw in a page (running mean): tissue %.1f ms, plots %.1f ms"
              % (med(x[0] for row in r["ms"] for x in row), med(x[1] for row in r["ms"] for x in row)))
        fast = med(allf) >= 0.8 * args.fps
        # The verdict takes the on/off ratio's mean +- 2 SE, not its median alone: on this kind of
        # VM the off windows drift by tens of per cent, and a median of a dozen such ratios lands
        # on either side of 0.95 by chance. Only an interval wholly on one side decides.
        on = ratios["on"]
        m = statistics.mean(on)
        se2 = 2 * statistics.stdev(on) / len(on) ** 0.5 if len(on) > 1 else float("inf")
        if m + se2 < 0.95:
            verdict = "not met (on/off %.3f +- %.3f)" % (m, se2)
        elif m - se2 < 0.95:
            verdict = ("not resolved: on/off %.3f +- %.3f (mean +- 2 SE) spans 0.95; more windows or a "
                       "quieter machine" % (m, se2))
        elif fast:
            verdict = "MET (on/off %.3f +- %.3f)" % (m, se2)
        else:
            verdict = ("not shown: on/off %.3f +- %.3f but the pages drew %.1f frames/s, not >= %.0f"
                       % (m, se2, med(allf), 0.8 * args.fps))
        print("  target (on/off >= 0.95 with each page drawing >= 0.8 x --fps): %s" % verdict)
    print("\nserver subscribers at the end: %s" % json.dumps(status["subscribers"]))


if __name__ == "__main__":
    main()
