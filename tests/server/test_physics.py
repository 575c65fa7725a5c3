"""Steering changes the physics as it should, and server-side protocols switch
at the exact step asked."""
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402

SOLID = {
    "name": "solid16",
    "tissue": {"cells": 16, "p0": 3.6, "seed": 2, "prepare": {"time": 1.0, "relax_time": 1.0}},
    "dynamics": {"v": 0.0, "shear_rate": 1e-3},
    "protocol": [{"for": {"time": 1e9}}],
    "observe": {"every": 10},
}


def mean_sxy(c, sub, strain_span):
    """Run for strain_span more strain; mean sxy over the second half of it."""
    st = c.ok("status")
    start = st["strain"]
    # about 400 samples over the run: well inside the stream's queues, so none is dropped
    steps = strain_span / (st["params"]["shear_rate"] * st["params"]["dt"])
    c.ok("stream", {"topic": "stress", "every_steps": max(1, int(steps // 400))})
    c.ok("run_until", {"strain": start + strain_span, "wait": True}, timeout=30)
    vals = []
    while True:
        try:
            _, hd, _ = sub.recv(0.2)
        except TimeoutError:
            break
        if hd["strain"] >= start + strain_span / 2:
            vals.append(hd["sxy"])
    assert len(vals) > 150, len(vals)
    return sum(vals) / len(vals)


def test_shear_rate_raises_stress():
    with h.Server(scene=SOLID, args=["--paused"]) as s:
        c = s.client()
        sub = s.subscriber("stress")
        h.wait_subscribed(c, "stress")
        low = mean_sxy(c, sub, 0.4)
        c.ok("set", {"shear_rate": 5e-2})
        high = mean_sxy(c, sub, 0.4)
        print("mean sxy at shear rate 1e-3: %.5g, at 5e-2: %.5g" % (low, high))
        assert low > 0, low  # a solid sheared by positive strain carries positive stress
        assert high > low * 1.2, (low, high)


def test_step_shear_exact_steps():
    with h.Server(args=["--paused"]) as s:
        c = s.client()
        sub = s.subscriber("stress", "event")
        h.wait_subscribed(c, "stress")
        h.wait_subscribed(c, "event")
        c.ok("stream", {"topic": "stress", "every_steps": 1})
        stages = [{"set": {"shear_rate": 0.0}, "for": {"steps": 137}},
                  {"set": {"shear_rate": 0.01}, "for": {"steps": 50}},
                  {"set": {"shear_rate": 0.0}, "for": {"time": 0.5}}]
        r = c.ok("protocol", {"action": "replace", "stages": stages, "pause_at_end": True})
        L = r["loaded_at_step"]
        c.ok("resume")
        stress, stage_at = {}, {}
        deadline = time.time() + 20
        while time.time() < deadline:
            t, hd, _ = sub.recv()
            if t == "stress":
                stress[hd["step"]] = hd
            elif hd["type"] == "stage_entered":
                stage_at[hd["data"]["stage"]] = hd["step"]
            elif hd["type"] == "protocol_finished":
                end = hd["step"]
                break
        assert stage_at == {0: L, 1: L + 137, 2: L + 187}, (L, stage_at)
        assert end == L + 187 + 50
        assert sorted(stress) == list(range(L + 1, end + 1))  # every step, boundaries included
        g0 = stress[L + 1]["strain"]
        for k in range(L + 1, L + 138):
            assert stress[k]["strain"] == g0, k  # no shear in stage 0
        for k in range(L + 138, L + 188):
            assert abs(stress[k]["strain"] - g0 - (k - L - 137) * 1e-4) < 1e-12, k
        for k in range(L + 188, end + 1):
            assert stress[k]["strain"] == stress[L + 187]["strain"], k
        assert stress[L + 137]["shear_rate"] == 0.01 and stress[L + 136]["shear_rate"] == 0.0
        st = c.ok("status")
        assert st["state"] == "paused" and st["pause_reason"] == "protocol_end" and st["step"] == end


if __name__ == "__main__":
    h.run_tests([test_shear_rate_raises_stress, test_step_shear_exact_steps])
