"""Streams: cadences, sequence numbers, binary snapshots, events, subscriber
counts, two clients at once, and a slow subscriber that must not stall the sim."""
import json
import os
import sys
import threading
import time

import numpy as np
import zmq

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402


def drain(sub, timeout=0.3, limit=100000):
    out = []
    while len(out) < limit:
        try:
            out.append(sub.recv(timeout))
        except TimeoutError:
            return out
    raise AssertionError("the stream did not stop")


def test_stress_cadence():
    with h.Server() as s:
        c = s.client()
        c.ok("pause")
        st = c.ok("status")
        assert st["subscribers"]["stress"] == 0
        sub = s.subscriber("stress")
        h.wait_subscribed(c, "stress")
        c.ok("stream", {"topic": "stress", "every_steps": 50})
        start = c.ok("status")["step"]
        c.ok("step", {"n": 500, "wait": True})
        msgs = drain(sub)
        steps = [m[1]["step"] for m in msgs]
        first = (start // 50 + 1) * 50
        assert steps == list(range(first, start + 501, 50)), steps
        seqs = [m[1]["seq"] for m in msgs]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
        assert all(m[2] == [] for m in msgs)  # stress has no binary frames
        # every_time: dt = 0.01, every 0.25 time units = 25 steps
        c.ok("stream", {"topic": "stress", "every_time": 0.25})
        t0 = c.ok("status")["time"]
        c.ok("run_until", {"time": t0 + 2.0, "wait": True})
        msgs = drain(sub)
        times = [m[1]["time"] for m in msgs]
        assert len(times) == 8, times
        for t in times:
            assert abs(t / 0.25 - round(t / 0.25)) < 1e-6, times
        assert msgs[0][1]["seq"] == seqs[-1] + 1  # one sequence per topic, no gap
        snap = c.ok("snapshot", {"arrays": False})
        assert snap["sequences"]["stress"] == msgs[-1][1]["seq"]


def test_nothing_published_without_subscribers():
    with h.Server() as s:
        c = s.client()
        c.ok("stream", {"topic": "stress", "every_steps": 1})
        # wait (bounded) until a thousand steps have run, however slow the machine
        for _ in range(3000):
            st = c.ok("status")
            if st["step"] > 1000:
                break
        assert st["step"] > 1000 and st["sequences"] == {"stress": 0, "snapshot": 0, "event": 0, "frame": 0}
        sub = s.subscriber("stress")
        h.wait_subscribed(c, "stress")
        sub.recv()
        assert c.ok("status")["sequences"]["snapshot"] == 0
        sub.close()
        deadline = time.time() + 5
        while c.ok("status")["subscribers"]["stress"] != 0:
            assert time.time() < deadline, "unsubscription not seen"
            time.sleep(0.02)
        st = c.ok("status")
        # a hundred more steps at every_steps=1 with nobody subscribed publish nothing
        h.wait_for(lambda: c.ok("status")["step"] > st["step"] + 100, what="100 more steps")
        assert c.ok("status")["sequences"]["stress"] == st["sequences"]["stress"]


def test_snapshot_stream_binary():
    with h.Server() as s:
        c = s.client()
        c.ok("pause")
        sub = s.subscriber("snapshot")
        h.wait_subscribed(c, "snapshot")
        c.ok("stream", {"topic": "snapshot", "every_steps": 10})
        st = c.ok("status")
        c.ok("step", {"n": 10 - st["step"] % 10, "wait": True})
        topic, hdr, frames = sub.recv()
        ref = c.ok("snapshot")
        assert hdr["step"] == ref["step"] and hdr["strain"] == ref["strain"] and hdr["offset"] == ref["offset"]
        assert hdr["box"] == ref["box"]
        assert len(frames) == len(hdr["frames"]) == 11
        arr = {}
        for desc, data in zip(hdr["frames"], frames):
            a = np.frombuffer(data, dtype=np.dtype(desc["dtype"]))
            assert a.size == int(np.prod(desc["shape"])), desc
            arr[desc["name"]] = a.reshape(desc["shape"])
        # JSON replies carry every double exactly (shortest round-trip form), as do the binary frames
        close = np.array_equal
        assert close(arr["positions"][:, 0], ref["x"]) and close(arr["positions"][:, 1], ref["y"])
        assert np.array_equal(arr["cell_offsets"], ref["cell_offsets"])
        assert np.array_equal(arr["cell_indices"], ref["cell_indices"])
        assert np.array_equal(arr["cell_type"], ref["cell_type"])
        for k in ("area", "perimeter", "A0", "P0", "tension", "pressure", "polarity"):
            assert close(arr[k], ref[k]), k
        assert ref["sequences"]["snapshot"] == hdr["seq"]
        # cell vertex lists are counter-clockwise: shoelace areas (minimum image) match
        Lx, Ly, d = hdr["box"]["Lx"], hdr["box"]["Ly"], hdr["offset"]
        pos = arr["positions"]
        off, idx = arr["cell_offsets"], arr["cell_indices"]
        for cell in range(hdr["n_cells"]):
            vs = idx[off[cell]:off[cell + 1]]
            p = [pos[vs[0]].copy()]
            for a, b in zip(vs, list(vs[1:]) + [vs[0]]):
                dx, dy = pos[b] - pos[a]
                if dy > Ly / 2:
                    dy -= Ly; dx -= d
                elif dy < -Ly / 2:
                    dy += Ly; dx += d
                dx -= Lx * np.floor(dx / Lx + 0.5)
                p.append(p[-1] + (dx, dy))
            p = np.array(p[:-1])
            area = 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
            assert abs(area - arr["area"][cell]) < 1e-9, (cell, area, arr["area"][cell])


def test_events():
    with h.Server() as s:
        c = s.client()
        sub = s.subscriber("event")
        h.wait_subscribed(c, "event")
        r = c.ok("set", {"v": 0.2})
        _, ev, _ = sub.recv_until(lambda t, hd, f: hd["type"] == "params_changed")
        assert ev["data"]["applied_at_step"] == r["applied_at_step"] and ev["data"]["changed"] == {"v": 0.2}
        c.ok("pause")
        _, ev, _ = sub.recv_until(lambda t, hd, f: hd["type"] == "paused")
        assert ev["data"]["reason"] == "user"
        r = c.ok("run_until", {"steps": c.ok("status")["step"] + 20})
        _, ev, _ = sub.recv_until(lambda t, hd, f: hd["type"] == "run_until_reached")
        assert ev["step"] == r["goal"]["target"] and ev["data"]["origin"] == "run_until"
        c.ok("protocol", {"action": "replace", "stages": [{"set": {"v": 0.0}, "for": {"steps": 5}}]})
        _, ev, _ = sub.recv_until(lambda t, hd, f: hd["type"] == "stage_entered")
        assert ev["data"]["stage"] == 0 and ev["data"]["params"]["v"] == 0.0
        c.ok("resume")
        _, ev2, _ = sub.recv_until(lambda t, hd, f: hd["type"] == "protocol_finished")
        assert ev2["step"] == ev["step"] + 5
        c.ok("reset")
        sub.recv_until(lambda t, hd, f: hd["type"] == "reset")
        # a subscriber with thousands of odd prefixes: the server caps them and warns
        # (two sockets: a SUB socket queues at most 1000 subscriptions before it connects)
        junk = [s.subscriber(*["zz%d_%04d" % (k, i) for i in range(600)]) for k in range(2)]
        _, w, _ = sub.recv_until(lambda t, hd, f: hd["type"] == "warning")
        assert "subscription prefixes" in w["message"]
        for j in junk:
            j.close()
        assert c.ok("status")["subscribers"]["event"] == 1
        c.ok("shutdown")
        sub.recv_until(lambda t, hd, f: hd["type"] == "shutdown")
        assert s.wait(5) == 0


def test_two_clients():
    with h.Server() as s:
        results = {}

        def worker(name):
            c = s.client()
            ok = 0
            for i in range(150):
                rep = c.call("status" if i % 2 else "get")
                assert "result" in rep
                ok += 1
            results[name] = ok

        threads = [threading.Thread(target=worker, args=(n,)) for n in ("a", "b")]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
        assert results == {"a": 150, "b": 150}
        # a client that never reads its replies does not block the others
        lazy = s.client()
        for i in range(200):
            lazy.send_raw(json.dumps(lazy.request("snapshot")))
        c = s.client()
        c.ok("status")  # answered (within the call's bound) while the lazy one's replies queue


def test_slow_subscriber():
    """A subscriber that never reads: snapshots every step (a few kB each) overflow its
    queues within seconds; the sim and the command socket must not notice."""
    with h.Server() as s:
        c = s.client()
        c.ok("stream", {"topic": "snapshot", "every_steps": 1})
        slow = s.subscriber("snapshot", rcvhwm=10)
        h.wait_subscribed(c, "snapshot")
        a = c.ok("status")
        answered = 0
        deadline = time.time() + h.scaled(15)
        while True:
            b = c.ok("status")  # the command socket keeps answering (within the call's bound)
            answered += 1
            published = b["sequences"]["snapshot"] - a["sequences"]["snapshot"]
            # far more than the socket queues (1000 + 10 messages) and TCP buffers can hold
            if published > 20000 and answered >= 20:
                break
            assert time.time() < deadline, "only %d snapshots published: the sim stalled" % published
            time.sleep(0.05)  # poll interval of this condition wait
        c.ok("pause")
        assert b["step"] - a["step"] >= published
        msgs = drain(slow, 0.3)
        seqs = [m[1]["seq"] for m in msgs]
        assert 0 < len(msgs) < published, (len(msgs), published)
        assert seqs == sorted(seqs)
        # the messages past the high-water mark were dropped: the next one shows the gap
        c.ok("resume")
        _, nxt, frames = slow.recv()
        assert nxt["seq"] > seqs[-1] + 1, (seqs[-1], nxt["seq"])
        assert len(frames) == 11


def vm_rss_mb(pid):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise AssertionError("no VmRSS for pid %d" % pid)


# PROTOCOL.md "Streams": snapshots queued per subscriber are bounded to 32 MiB.
SNAPSHOT_QUEUE_MB = 32.0


def test_idle_snapshot_subscriber_memory():
    """An idle subscriber to `snapshot` on a 3600-cell tissue (~0.43 MB a snapshot) while
    300 snapshots are published (~130 MB; under the 1000-message queue alone the server
    kept every one): the server's RSS grows by at most the 32 MiB byte bound plus slack
    for the snapshot being built and sent. A subscriber that reads loses none of a
    burst that fits the bound, and the idle one sees the gap in seq."""
    scene = dict(h.SMALL_SCENE, name="rss3600", threads=1,
                 tissue={"cells": 3600, "seed": 3, "prepare": {"time": 0.05, "relax_time": 0.05}})
    # Under AddressSanitizer freed blocks sit in its quarantine (256 MB by default) and count
    # in RSS: switch it off for this server, which measures what the server holds.
    asan = os.environ.get("ASAN_OPTIONS")
    os.environ["ASAN_OPTIONS"] = (asan + ":" if asan else "") + "quarantine_size_mb=0"
    try:
        server = h.Server(scene)
    finally:
        if asan is None:
            del os.environ["ASAN_OPTIONS"]
        else:
            os.environ["ASAN_OPTIONS"] = asan
    with server as s:
        c = s.client()
        c.ok("pause")
        reader = s.subscriber("snapshot")
        idle = s.subscriber("snapshot", rcvhwm=1)  # never read; its own process holds ~1
        h.wait_subscribed(c, "snapshot", 2)
        c.ok("stream", {"topic": "snapshot", "every_steps": 1})
        # a burst within the bound reaches the reader whole, in order, without a gap
        seq0 = c.ok("status")["sequences"]["snapshot"]
        c.ok("step", {"n": 20, "wait": True}, timeout=60)
        got = [reader.recv(30) for _ in range(20)]
        assert [m[1]["seq"] for m in got] == list(range(seq0 + 1, seq0 + 21)), [m[1]["seq"] for m in got]
        size_mb = sum(len(f) for f in got[0][2]) / 2**20
        assert size_mb > 0.3, size_mb
        reader.sock.close()
        deadline = time.time() + 10
        while c.ok("status")["subscribers"]["snapshot"] > 1:
            assert time.time() < deadline, "the reader's unsubscribe never arrived"
            time.sleep(0.02)
        rss0 = vm_rss_mb(s.proc.pid)
        c.ok("resume")
        target = seq0 + 20 + 300
        peak = rss0
        deadline = time.time() + 120
        while True:
            st = c.ok("status")
            peak = max(peak, vm_rss_mb(s.proc.pid))
            if st["sequences"]["snapshot"] >= target:
                break
            assert time.time() < deadline, "only %d snapshots published" % (st["sequences"]["snapshot"] - seq0)
            time.sleep(0.02)
        c.ok("pause")
        peak = max(peak, vm_rss_mb(s.proc.pid))
        bound = SNAPSHOT_QUEUE_MB + 6 * size_mb + 16
        assert peak - rss0 < bound, "RSS grew %.0f MB (bound %.0f MB): snapshots queued past the byte bound" % (
            peak - rss0, bound)
        # the idle subscriber got a bounded prefix, then the gap
        msgs = drain(idle, 1.0)
        seqs = [m[1]["seq"] for m in msgs]
        assert 0 < len(seqs) < 300 and seqs == sorted(seqs), seqs
        c.ok("step", {"n": 1, "wait": True}, timeout=60)
        _, nxt, _ = idle.recv(30)
        assert nxt["seq"] > seqs[-1] + 1, (seqs[-1], nxt["seq"])


def test_frame_on_request():
    """frame: each subscribe message asks for one snapshot; a subscriber that stays
    subscribed (its unsubscription late, as an on-demand viewer's may be) gets no
    other, so the server builds one snapshot per frame asked for."""
    with h.Server() as s:
        c = s.client()
        c.ok("pause")
        c.ok("stream", {"topic": "snapshot", "every_steps": 1})  # the cadence topic is not involved
        assert c.error("stream", {"topic": "frame", "every_steps": 10}, code=-32602)
        sub = s.subscriber("frame")
        h.wait_subscribed(c, "frame")
        assert c.ok("status")["sequences"]["frame"] == 0  # paused: the request waits
        start = c.ok("status")["step"]
        c.ok("step", {"n": 300, "wait": True})
        seq = c.ok("status")["sequences"]
        assert seq["frame"] == 1 and seq["snapshot"] == 0, seq  # 300 steps subscribed: one frame
        topic, hdr, frames = sub.recv()
        assert topic == "frame" and hdr["seq"] == 1 and start <= hdr["step"] <= start + 300
        assert len(frames) == len(hdr["frames"]) == 11
        ref = c.ok("snapshot")
        assert hdr["n_cells"] == ref["n_cells"] and hdr["n_vertices"] == ref["n_vertices"]

        def ask(*subs):
            """Unsubscribe (seen by the server), then subscribe again: a new request each."""
            for x in subs:
                x.sock.setsockopt(zmq.UNSUBSCRIBE, b"frame")
            h.wait_for(lambda: c.ok("status")["subscribers"]["frame"] == 0)
            for x in subs:
                x.sock.setsockopt(zmq.SUBSCRIBE, b"frame")
            h.wait_subscribed(c, "frame", n=len(subs))

        ask(sub)
        c.ok("step", {"n": 300, "wait": True})
        assert c.ok("status")["sequences"]["frame"] == 2
        assert sub.recv()[1]["seq"] == 2
        # two viewers asking at once share one frame
        sub2 = s.subscriber("frame")
        ask(sub, sub2)
        c.ok("step", {"n": 300, "wait": True})
        assert c.ok("status")["sequences"]["frame"] == 3
        assert sub.recv()[1]["seq"] == 3 and sub2.recv()[1]["seq"] == 3
        # switched off: a request is answered by nothing
        c.ok("stream", {"topic": "frame", "enabled": False})
        ask(sub, sub2)
        c.ok("step", {"n": 300, "wait": True})
        assert c.ok("status")["sequences"]["frame"] == 3
        sub.close()
        sub2.close()



if __name__ == "__main__":
    h.run_tests([test_stress_cadence, test_nothing_published_without_subscribers, test_snapshot_stream_binary,
                 test_events, test_two_clients, test_slow_subscriber,
                 test_idle_snapshot_subscriber_memory, test_frame_on_request])
