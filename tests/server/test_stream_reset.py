"""A reset that changes the tissue's size while a subscriber's snapshot queue is full (issue 13).

The stream socket's queue per subscriber (ZMQ_SNDHWM) follows the snapshot size (32 MiB /
snapshot bytes, streams.c): a reset from 16 to 10 000 cells moves it from 1000 messages to a
few dozen while a subscriber that stopped reading has 1000 small snapshots queued. The server
must keep stepping and answering meanwhile, and when the subscriber reads again it must get
the new tissue's snapshots, not stay asleep behind a limit that changed under its queue.
"""
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402

BIG = {"name": "big", "tissue": {"cells": 10000, "prepare": {"time": 0, "relax_time": 0}},
       "protocol": [{"for": {"time": 1e9}}]}


def test_reset_with_a_full_snapshot_queue():
    with h.Server() as s:
        c = s.client()
        c.ok("stream", {"topic": "snapshot", "every_steps": 1})
        slow = s.subscriber("snapshot", rcvhwm=10)
        h.wait_subscribed(c, "snapshot")
        _, first, _ = slow.recv()  # it is connected and receiving; now it stops reading
        assert first["n_cells"] == 16, first
        a = c.ok("status")
        # far more than its queue (1000), its RCVHWM and the TCP buffers hold
        h.wait_for(lambda: c.ok("status")["sequences"]["snapshot"] > a["sequences"]["snapshot"] + 20000,
                   timeout=60, what="20000 snapshots published")
        r = c.ok("reset", {"scene": BIG}, timeout=60)
        assert r["fixed"]["n_cells"] == 10000, r
        c.ok("stream", {"topic": "snapshot", "every_steps": 5})
        # the loop goes on: it steps the new tissue and answers (each call its own round)
        st = c.ok("status")
        h.wait_for(lambda: c.ok("status")["step"] >= st["step"] + 50, timeout=60,
                   what="50 steps of the new tissue")
        seq_before_read = c.ok("status")["sequences"]["snapshot"]
        # the subscriber reads again: what was queued (small), then the new tissue's snapshots
        # in order, with a seq gap where its full queue dropped them
        big, last_small = [], None
        while len(big) < 3:
            _, hd, frames = slow.recv(timeout=30)
            if hd["n_cells"] == 16:
                assert not big, "a small snapshot after a big one"
                last_small = hd["seq"]
                continue
            assert hd["n_cells"] == 10000 and len(frames) == 11, hd
            assert frames[0] and len(frames[0]) == 16 * hd["n_vertices"], len(frames[0])  # x, y float64
            big.append(hd["seq"])
        assert last_small is not None and big == sorted(big) and big[0] > last_small, (last_small, big)
        assert big[-1] > seq_before_read - 1000, (big, seq_before_read)  # recent, not an old queue
        assert c.ok("status")["state"] == "running"


if __name__ == "__main__":
    h.run_tests([test_reset_with_a_full_snapshot_queue])
