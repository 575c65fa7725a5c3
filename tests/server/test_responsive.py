"""The loop stays responsive while `reset` builds a new tissue (issue 13, finding 1).

A reset whose preparation takes minutes used to freeze the server: no reply to
anyone and SIGTERM ignored. Now the tissue is built on a worker thread: status
answers meanwhile, the reset can be cancelled (its caller gets -32003), SIGTERM
stops the server at once (exit 0, the caller gets -32006), a cancelled build stops
stepping within a few hundred steps and its thread is joined, a second reset while
one builds is refused (busy), and an ordinary reset still replies with the new
tissue.
"""
import json
import os
import re
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402

# 16 cells prepared for 1e6 time units: about two minutes of stepping on this machine
SLOW = {"tissue": {"cells": 16, "seed": 3, "prepare": {"time": 1e6, "relax_time": 0}}}
# 400 cells for the largest allowed preparation, 1e7, passive (v = 0: no cell collapses):
# hours of stepping, so only a build that stops on cancel ends within the bounded waits
ENDLESS = {"tissue": {"cells": 400, "seed": 3,
                       "prepare": {"time": 1e7, "relax_time": 0, "v": 0}}}


def test_status_and_cancel_during_reset():
    with h.Server() as s:
        a, b = s.client(), s.client()
        a.send_raw(json.dumps(a.request("reset", {"scene": SLOW})))
        st = b.ok("status", timeout=10)  # answered while the tissue is built
        assert st["fixed"]["n_cells"] == 16
        e = b.error("reset", {}, code=-32001)
        assert "being built" in e["message"]
        # a restore now would be overwritten by the build when it finishes: refused alike
        e = b.error("restore", {"file": "none.h5"}, code=-32001)
        assert "being built" in e["message"]
        e = b.error("reset", {"cancel": True, "seed": 3}, code=-32602)
        r = b.ok("reset", {"cancel": True})
        assert r["cancelled"] is True
        rep = a.recv_json(10)
        assert rep["error"]["code"] == -32003, rep
        h.SCHEMAS.validate("error.json", rep)
        assert b.ok("reset", {"cancel": True})["cancelled"] is False  # nothing to cancel
        # an ordinary reset still gives the new tissue, over the socket
        r = b.ok("reset", {"scene": dict(h.SMALL_SCENE, name="again"), "seed": 5}, timeout=30)
        assert r["name"] == "again" and r["fixed"]["seed"] == 5 and r["step"] == 0
        assert b.ok("status")["fixed"]["seed"] == 5
        batch = [{"jsonrpc": "2.0", "id": 7, "method": "reset"}]
        b.send_raw(json.dumps(batch))
        reps = b.recv_json(10)
        assert reps[0]["error"]["code"] == -32602 and "batch" in reps[0]["error"]["message"]


def _cpu_ticks(pid):
    """utime + stime of the whole process, in clock ticks."""
    with open("/proc/%d/stat" % pid) as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])


def _threads(pid):
    with open("/proc/%d/status" % pid) as f:
        return int(re.search(r"^Threads:\s+(\d+)", f.read(), re.M).group(1))


def _cpu_share(pid, client, ticks=None, window=None):
    """CPU seconds per wall second over a window: until `ticks` ticks were used, or until
    `window` seconds passed (a status call every 50 ms meanwhile); both bounded."""
    hz = os.sysconf("SC_CLK_TCK")
    c0, t0 = _cpu_ticks(pid), time.monotonic()
    for _ in range(1000):
        client.ok("status")
        dc, dt = _cpu_ticks(pid) - c0, time.monotonic() - t0
        if (ticks is not None and dc >= ticks) or (window is not None and dt >= window):
            return dc / hz / dt, dt
        time.sleep(0.05)
    raise AssertionError("no CPU use measured: %d ticks in %.1f s" % (dc, dt))


def test_cancelled_build_stops():
    """A cancelled build stops stepping at once (its thread ends, the server's CPU time
    stops growing), rather than running its preparation to the end; and a second
    cancelled build does the same while the next small reset completes."""
    with h.Server() as s:
        pid = s.proc.pid
        a, b = s.client(), s.client()
        b.ok("pause")  # the old tissue idles: what CPU the server uses is the build's
        base = _threads(pid)
        for round_ in range(2):
            a.send_raw(json.dumps(a.request("reset", {"scene": ENDLESS})))
            busy, took = _cpu_share(pid, b, ticks=20)  # the build is stepping
            assert _threads(pid) > base
            assert b.ok("reset", {"cancel": True})["cancelled"] is True
            assert a.recv_json(10)["error"]["code"] == -32003
            for _ in range(1500):  # the worker (and its pool) ends and is joined
                if _threads(pid) == base:
                    break
                b.ok("status")
                time.sleep(0.02)
            assert _threads(pid) == base, "build thread still alive: %d vs %d threads" % (
                _threads(pid), base)
            idle, _ = _cpu_share(pid, b, window=max(took, 1.0))
            assert idle < busy / 3, "CPU share after cancel %.2f vs %.2f building" % (idle, busy)
            print("round %d: CPU share building %.2f, after cancel %.2f" % (round_, busy, idle))
        r = b.ok("reset", {"scene": dict(h.SMALL_SCENE, name="after"), "seed": 6}, timeout=30)
        assert r["name"] == "after" and r["fixed"]["seed"] == 6 and r["step"] == 0
        assert "reset abandoned" in s.log()


def test_sigterm_during_reset():
    s = h.Server()
    try:
        a, b = s.client(), s.client()
        a.send_raw(json.dumps(a.request("reset", {"scene": SLOW})))
        b.ok("status", timeout=10)  # the build has started: its request was handled
        s.proc.terminate()
        assert s.wait(30) == 0, s.log()[-2000:]
        rep = a.recv_json(5)
        assert rep["error"]["code"] == -32006, rep
    finally:
        s.kill()


def test_batch_reply_bounded():
    """256 snapshots of a 10 000-cell tissue in one batch: 646 MB and 70 s before; now the
    replies stop at the 32 MiB limit and the rest are refused, each by its id."""
    big = {"name": "big", "tissue": {"cells": 10000, "seed": 1, "prepare": {"time": 0, "relax_time": 0}},
           "protocol": [{"for": {"time": 1e9}}]}
    with h.Server(scene=big, args=["--paused"]) as s:
        c = s.client()
        batch = [{"jsonrpc": "2.0", "id": i, "method": "snapshot"} for i in range(255)]
        batch.append({"jsonrpc": "2.0", "method": "snapshot"})  # a notification: never answered
        c.send_raw(json.dumps(batch))
        if not c.sock.poll(60000):
            raise TimeoutError("no reply to the batch")
        raw = c.sock.recv_multipart()[-1]
        assert len(raw) <= 32 * 2**20, len(raw)
        reps = json.loads(raw)
        assert isinstance(reps, list), raw[:500]
        assert [r["id"] for r in reps] == list(range(255))
        ok = [r for r in reps if "result" in r]
        refused = [r for r in reps if "error" in r]
        assert 1 <= len(ok) < 255 and len(ok) + len(refused) == 255
        assert all(r["error"]["code"] == -32005 for r in refused)
        assert all(r["id"] > ok[-1]["id"] for r in refused)  # in order: the first ones ran
        h.SCHEMAS.validate("error.json", refused[0])
        assert ok[0]["result"]["n_cells"] == 10000 and len(ok[0]["result"]["x"]) > 0
        assert c.ok("status")["fixed"]["n_cells"] == 10000
        print("batch: %d snapshots answered, %d refused, %.1f MB" % (len(ok), len(refused), len(raw) / 1e6))


def test_rate_limit_per_connection():
    """A connection sending far more than its share (20 batches of 256 at once) gets
    -32008 for what exceeds its bucket; another connection is served as usual.

    The bucket refills with wall-clock time, so at the default 500 a second a loaded
    server that takes > 8 s to read the 5120 requests refuses none. With --peer-rate 1
    the refill during the test is at most RATE x the elapsed time measured here, so the
    counts follow from the burst: 1000 // 256 = 3 batches served, the rest refused."""
    RATE, BURST, N, SIZE = 1, 1000, 20, 256
    with h.Server(args=["--peer-rate", str(RATE), "--peer-burst", str(BURST)]) as s:
        flood, other = s.client(), s.client()
        batch = [{"jsonrpc": "2.0", "id": i, "method": "get", "params": {"names": ["v"]}}
                 for i in range(SIZE)]
        t0 = time.monotonic()  # the bucket is made (full) at the first batch, after this
        for _ in range(N):
            flood.send_raw(json.dumps(batch))
        assert "fixed" in other.ok("status")
        served = limited = 0
        for _ in range(N):
            rep = flood.recv_json(30)
            if isinstance(rep, list):
                served += 1
                assert all("result" in r for r in rep)
            else:
                limited += 1
                assert rep["error"]["code"] == -32008, rep
                assert rep["error"]["data"]["retry_after_ms"] > 0
                assert rep["error"]["data"]["limit_per_s"] == RATE
                assert rep["error"]["data"]["burst"] == BURST
                h.SCHEMAS.validate("error.json", rep)
        elapsed = time.monotonic() - t0
        # tokens ever available: the full bucket plus at most RATE x elapsed of refill
        most = int((BURST + RATE * elapsed) // SIZE)
        assert BURST // SIZE <= served <= most and served + limited == N, (served, limited, elapsed)
        assert "fixed" in other.ok("status")
        # at a rate of 1, "1 request a second" (not "1 requests"), and "1 refusal" when one
        assert re.search(r"WARN\s+rate limit: fd \d+ sends faster than 1 request a second "
                         r"\((1 refusal|([02-9]|\d\d+) refusals) in the last second\)", s.log()), s.log()
        print("flood: %d batches served, %d refused in %.1f s" % (served, limited, elapsed))

if __name__ == "__main__":
    h.run_tests([test_status_and_cancel_during_reset, test_cancelled_build_stops,
                 test_sigterm_during_reset,
                 test_batch_reply_bounded, test_rate_limit_per_connection])
