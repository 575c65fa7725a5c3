#!/usr/bin/python3
"""What the dashboard's gateway costs the server's host, with no page and with pages that
draw at once (a benchmark, not a test; about 3 min with the defaults).

    flock /work/team/bench.lock /usr/bin/python3 bench/gateway_cost.py \\
        [--tissued build/src/cli/tissued] [--kinds none,gw:0,gw:1,gw:3] [--rounds 5]
        [--gateways new=clients/dashboard/dashboard,old=/tmp/old/clients/dashboard/dashboard]
        [--seconds 3] [--settle 1] [--fps 30] [--autogroup-nice -15]

One `tissued serve` (100 cells, stress every 100 steps, every thread on CPU 0) runs
throughout; this process and what it starts run on CPU 1 (the split layout: the server's host
pays for the gateway on its other core, the browsers stand in for laptops). Window kinds:

  none        nothing started: an on window that is an off window (the ratios' own noise)
  gw:N[@L]    the gateway (of --gateways label L, default the first) with N stand-in pages:
              WebSocket clients that acknowledge every frame at once (a page that draws in no
              time), so the gateway sends each up to --fps frames a second

Each round has, per kind (order rotated), an off window (no gateway, no page) then the kind's
window; the rounds end with an off window, so each window is compared with the mean of the off
windows on either side. A gateway window starts the gateway and its pages, waits (bounded)
until the server counts the gateway's subscriptions and every page has a frame, settles, then
times --seconds. Per kind it prints the step rate's ratio (median, +-se, extremes) and, as
medians over its windows: the server's CPU per step, its context switches a second (the
simulation thread; ZeroMQ's threads), snapshots the server built a second (snapshot + frame
sequence numbers), the gateway's CPU (cores), the frames the pages got a second (all pages),
and stream messages the gateway was sent a second (stress batches and events, counted from the
batch streams' seq numbers in `stream`).
"""
import argparse
import asyncio
import json
import os
import statistics
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dashboard_bench import built, own_autogroup, pin  # noqa: E402
from serve_bench import Server  # noqa: E402
from subscriber_cost import ctxt_switches, interleave, print_ratios  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "clients", "dashboard"))
import headless  # noqa: E402


def proc_cpu(pid):
    try:
        with open("/proc/%d/stat" % pid) as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except OSError:
        return 0.0


class Pages(threading.Thread):
    """n stand-in pages on the gateway's WebSocket: each acknowledges every frame at once."""

    def __init__(self, url, n):
        super().__init__(daemon=True)
        self.url, self.n = url.rstrip("/") + "/ws", n
        self.frames = [0] * n
        self.texts = [0] * n
        self.stopping = None
        self.loop = None
        self.error = None

    def run(self):
        asyncio.run(self.main())

    async def main(self):
        import aiohttp
        self.loop = asyncio.get_running_loop()
        self.stopping = asyncio.Event()
        try:
            async with aiohttp.ClientSession() as s:
                await asyncio.gather(*(self.page(s, i) for i in range(self.n)))
        except Exception as e:  # noqa: BLE001 -- reported by the bench
            self.error = e

    async def page(self, session, i):
        async with session.ws_connect(self.url, compress=15) as ws:  # offering deflate, as Chromium does
            stop = asyncio.ensure_future(self.stopping.wait())
            while not self.stopping.is_set():
                recv = asyncio.ensure_future(ws.receive())
                done, _ = await asyncio.wait({recv, stop}, return_when=asyncio.FIRST_COMPLETED)
                if recv not in done:
                    recv.cancel()
                    break
                msg = recv.result()
                if msg.type == 2:  # BINARY: a frame, drawn at once
                    self.frames[i] += 1
                    await ws.send_str(json.dumps({"cmd": "ack"}))
                elif msg.type == 1:  # TEXT
                    self.texts[i] += 1
                else:
                    break
            stop.cancel()

    def stop(self):
        if self.loop is not None:
            self.loop.call_soon_threadsafe(self.stopping.set)
        self.join(10)


def batch_seqs(srv):
    """({batch stream: messages sent so far}, event messages so far)."""
    st = srv.call("stream")
    b = {x["topic"]: x["seq"] for x in st.get("topics", {}).get("batch", {}).get("streams", [])}
    return b, srv.call("status")["sequences"]["event"]


def batches_between(a, b):
    """Batch messages sent between two batch_seqs: a stream opened meanwhile counts from 0 (one
    closed meanwhile is not seen: the gateway re-chooses its stride in its first seconds)."""
    return sum(n - a.get(t, 0) for t, n in b.items())


def wait_for(what, cond, timeout=30):
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise RuntimeError("bench: timed out waiting for %s" % what)
        time.sleep(0.05)


def window(srv, seconds, gw_pid=None, pages=None):
    pid = srv.proc.pid
    cs0, c0, g0 = ctxt_switches(pid), srv.cpu_seconds(), proc_cpu(gw_pid) if gw_pid else 0.0
    f0 = sum(pages.frames) if pages else 0
    a = srv.call("status")
    t0 = time.perf_counter()
    time.sleep(seconds)
    b, dt = srv.call("status"), time.perf_counter() - t0
    c1, cs1 = srv.cpu_seconds(), ctxt_switches(pid)
    g1 = proc_cpu(gw_pid) if gw_pid else 0.0
    f1 = sum(pages.frames) if pages else 0
    steps = b["step"] - a["step"]
    return {"rate": steps / dt, "us_per_step": 1e6 * (c1 - c0) / max(steps, 1),
            "cs_sim": (cs1.get(pid, 0) - cs0.get(pid, 0)) / dt,
            "cs_other": sum(n - cs0.get(t, n) for t, n in cs1.items() if t != pid) / dt,
            "built": (built(b) - built(a)) / dt, "gw_cores": (g1 - g0) / dt, "frames": (f1 - f0) / dt}


def census(args, kinds, gateways, first, tmp):
    """What each gateway kind asks of the server, from the log of a server at debug level (a
    server of its own, not timed): requests a second by command and stream subscription
    changes a second by topic, over --census seconds after the kind has settled."""
    wrapper = os.path.join(tmp, "tissued-debug")
    with open(wrapper, "w") as f:
        f.write("#!/bin/sh\nexec %s \"$@\" --log-level debug\n" % os.path.abspath(args.tissued))
    os.chmod(wrapper, 0o755)
    print("\ncensus: what the gateway asks the server, a second (a server at --log-level debug, %.0f s a kind)"
          % args.census)
    for k in kinds:
        if k == "none":
            continue
        srv = Server(wrapper, 100, tempfile.mkdtemp(prefix="census-", dir=tmp))
        gw = pages = None
        try:
            srv.call("stream", {"topic": "stress", "every_steps": args.every})
            srv.call("resume")
            n = int(k[3:].split("@")[0])
            label = k.split("@")[1] if "@" in k else first
            gw = headless.Gateway(srv.control, extra_args=["--cpu-headroom", "0", "--fps", str(args.fps)],
                                  script=gateways[label]).start()
            wait_for("the gateway's subscriptions", lambda: srv.call("status")["subscribers"]["event"] >= 1)
            if n:
                pages = Pages(gw.url, n)
                pages.start()
                wait_for("a frame on every page", lambda: pages.error is not None or min(pages.frames) > 0)
            time.sleep(2 * args.settle)
            with open(srv.log_path) as f:
                f.seek(0, 2)
                start = f.tell()
            time.sleep(args.census)
            with open(srv.log_path) as f:
                f.seek(start)
                lines = f.read().splitlines()
        finally:
            if pages is not None:
                pages.stop()
            if gw is not None:
                gw.stop()
            srv.close()
        cmds, subs = {}, {}
        for line in lines:
            if "command " in line and " from " in line:
                c = line.split("command ", 1)[1].split()[0]
                cmds[c] = cmds.get(c, 0) + 1
            elif "topic " in line and "subscriber(s)" in line:
                t = line.split("topic ", 1)[1].split(":")[0]
                subs[t] = subs.get(t, 0) + 1
            elif "batch stream " in line:
                subs["batch (new stream)"] = subs.get("batch (new stream)", 0) + 1
        print("  %-10s requests/s: %s;  subscription changes/s: %s" % (
            k, ", ".join("%s %.2f" % (c, v / args.census) for c, v in sorted(cmds.items())) or "none",
            ", ".join("%s %.2f" % (t, v / args.census) for t, v in sorted(subs.items())) or "none"), flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tissued", default=os.path.join(ROOT, "build", "src", "cli", "tissued"))
    p.add_argument("--kinds", default="none,gw:0,gw:1,gw:3")
    p.add_argument("--gateways", default="new=" + headless.DASHBOARD,
                   help="label=path of a gateway script, comma-separated (gw:N@label picks one)")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--settle", type=float, default=1.0)
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--every", type=int, default=100, help="stress every this many steps")
    p.add_argument("--autogroup-nice", type=int, default=None)
    p.add_argument("--census", type=float, default=5.0,
                   help="seconds per gateway kind of the untimed census of requests (0: none)")
    args = p.parse_args()
    gateways = dict(kv.split("=", 1) for kv in args.gateways.split(","))
    first = args.gateways.split(",")[0].split("=", 1)[0]
    kinds = [k for k in args.kinds.split(",") if k]
    for k in kinds:
        if k != "none" and not (k.startswith("gw:") and k[3:].split("@")[0].isdigit()
                                and (k.split("@")[1] if "@" in k else first) in gateways):
            sys.exit("gateway_cost: unknown kind %r (none, gw:N, gw:N@label of --gateways)" % k)
    if os.cpu_count() < 2:
        sys.exit("gateway_cost: needs 2 CPUs")
    if args.autogroup_nice is not None:
        print("autogroup:", own_autogroup(args.autogroup_nice))
    print("gateway cost: 100 cells, stress every %d steps, split layout, %d rounds of %.1f s windows, kinds %s"
          % (args.every, args.rounds, args.seconds, ", ".join(kinds)))
    print("gateways: %s" % ", ".join("%s=%s" % kv for kv in gateways.items()))
    print("machine: %d CPUs, load average %.2f %.2f %.2f at start" % ((os.cpu_count(),) + os.getloadavg()))
    os.sched_setaffinity(0, set(range(os.cpu_count())) - {0})
    tmp = tempfile.mkdtemp(prefix="gateway-cost-")
    if args.census > 0:
        census(args, kinds, gateways, first, tmp)
    srv = Server(args.tissued, 100, tmp)
    try:
        pid = srv.proc.pid
        for t in os.listdir("/proc/%d/task" % pid):  # a user's server, whatever the bench runs under
            os.sched_setscheduler(int(t), os.SCHED_OTHER, os.sched_param(0))
        pin([pid], {0})
        srv.call("stream", {"topic": "stress", "every_steps": args.every})
        srv.call("resume")
        res = {k: [] for k in ["off"] + kinds}

        def off():
            time.sleep(args.settle)
            r = window(srv, args.seconds)
            res["off"].append(r)
            return r["rate"]

        def run_kind(k):
            if k == "none":
                time.sleep(args.settle)
                return window(srv, args.seconds)
            n = int(k[3:].split("@")[0])
            label = k.split("@")[1] if "@" in k else first
            gw = headless.Gateway(srv.control, extra_args=["--cpu-headroom", "0", "--fps", str(args.fps)],
                                  script=gateways[label])
            gw.start()
            pages = None
            try:
                wait_for("the gateway's subscriptions", lambda: srv.call("status")["subscribers"]["event"] >= 1)
                if n:
                    pages = Pages(gw.url, n)
                    pages.start()
                    wait_for("a frame on every page", lambda: pages.error is not None or min(pages.frames) > 0)
                    if pages.error:
                        raise RuntimeError("pages: %s" % pages.error)
                time.sleep(args.settle)
                m0 = batch_seqs(srv)
                t0 = time.perf_counter()
                r = window(srv, args.seconds, gw.proc.pid, pages)
                m1, dt = batch_seqs(srv), time.perf_counter() - t0
                r["batches"], r["events"] = batches_between(m0[0], m1[0]) / dt, (m1[1] - m0[1]) / dt
                return r
            finally:
                if pages is not None:
                    pages.stop()
                gw.stop()
                wait_for("the gateway's unsubscription", lambda: srv.call("status")["subscribers"]["event"] == 0)

        def on(k):
            r = run_kind(k)
            res[k].append(r)
            return r["rate"]

        ratios = interleave(kinds, args.rounds, off, on, lambda: "   (load %.2f)" % os.getloadavg()[0])
        print("\nstep rate in the kind's windows / in the off windows either side")
        print_ratios(kinds, ratios, "kind")
        print("\nper window kind (medians): steps/s, server CPU us/step, its context switches/s (simulation thread,"
              " other threads), snapshots built/s, gateway cores, frames/s to all pages, batch and event messages/s")
        for k, rs in res.items():
            m = {f: statistics.median(r.get(f, 0) for r in rs) for f in rs[0]}
            print("  %-14s %8.0f %6.3f us  cs %5.0f %5.0f  built %5.1f  gw %.3f  frames %5.1f  batches %5.1f events %4.1f"
                  % (k, m["rate"], m["us_per_step"], m["cs_sim"], m["cs_other"], m["built"], m["gw_cores"],
                     m["frames"], m.get("batches", 0), m.get("events", 0)))
    finally:
        srv.close()
    print("load average %.2f %.2f %.2f at the end" % os.getloadavg())


if __name__ == "__main__":
    main()
