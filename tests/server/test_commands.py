"""Every command of the server, against a real process, replies schema-checked."""
import json
import shutil
import tempfile
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402


def test_hello_help():
    with h.Server() as s:
        c = s.client()
        r = c.ok("hello")
        assert r["server"] == "tissued" and r["protocol_version"] == "1.0"
        assert r["endpoints"]["control"] == s.control and r["endpoints"]["stream"] == s.stream
        assert set(r["topics"]) == {"stress", "snapshot", "event", "frame", "batch"}
        for t in r["topics"]:  # topic names are not prefixes of one another
            assert not any(o != t and o.startswith(t) for o in r["topics"])
        expected = {"hello", "help", "status", "get", "set", "pause", "resume", "step", "run_until",
                    "protocol", "snapshot", "reset", "shutdown", "stream"}
        assert expected <= set(r["commands"])
        hp = c.ok("help")
        assert {x["name"] for x in hp["commands"]} == set(r["commands"])
        names = {p["name"] for p in hp["parameters"]}
        assert {"shear_rate", "v", "p0", "Dr", "kA", "kP", "l_T1", "dt", "n_cells"} <= names
        assert [p for p in hp["parameters"] if p["name"] == "n_cells"][0]["live"] is False
        one = c.ok("help", {"command": "step"})["command"]
        assert one["name"] == "step" and one["mutates"] is True
        assert {p["name"] for p in one["params"]} == {"n", "wait"}
        c.error("help", {"command": "nope"}, code=-32602)


def test_status_get_set():
    with h.Server() as s:
        c = s.client()
        st = c.ok("status")
        assert st["state"] == "running"
        assert st["fixed"]["n_cells"] == 16 and st["fixed"]["n_vertices"] == 32
        g = c.ok("get")
        assert g["params"]["shear_rate"] == 1e-3 and g["params"]["v"] == 0.1
        g = c.ok("get", {"names": ["v", "n_cells"]})
        assert g["params"] == {"v": 0.1} and g["fixed"] == {"n_cells": 16}
        c.error("get", {"names": ["bogus"]}, code=-32602)
        c.error("get", {"names": [3]}, code=-32602)
        c.send_raw(json.dumps(c.request("get", {"names": ["v", "v"]})))
        raw = c.sock.recv()
        assert raw.count(b'"v":') == 1, raw  # no duplicate keys in a reply
        r = c.ok("set", {"shear_rate": 2e-3, "v": 0.05})
        assert r["changed"] == {"shear_rate": 2e-3, "v": 0.05}
        assert r["previous"] == {"shear_rate": 1e-3, "v": 0.1}
        assert r["applied_at_step"] >= st["step"]
        g = c.ok("get", {"names": ["shear_rate", "v"]})
        assert g["params"] == {"shear_rate": 2e-3, "v": 0.05}
        # all or nothing: one bad value leaves every parameter unchanged
        e = c.error("set", {"shear_rate": 5e-3, "dt": -1}, code=-32602)
        assert "dt" in e["message"]
        e = c.error("set", {"l_T1": 0.5, "t1_new_length": 0.2}, code=-32602)  # cross-field rule
        assert c.ok("get", {"names": ["shear_rate", "l_T1"]})["params"] == {"shear_rate": 2e-3, "l_T1": 0.07}
        c.error("set", {"n_cells": 36}, code=-32002)
        c.error("set", {"nonsense": 1}, code=-32602)
        c.error("set", {}, code=-32602)
        c.error("set", {"integrator": "rk4"}, code=-32602)
        assert c.ok("set", {"integrator": "heun"})["changed"] == {"integrator": "heun"}
        # the change happened at the reported step: paused, set, then step once
        c.ok("pause")
        here = c.ok("status")["step"]
        r = c.ok("set", {"shear_rate": 0.0})
        assert r["applied_at_step"] == here
        strain0 = c.ok("status")["strain"]
        c.ok("step", {"n": 10, "wait": True})
        assert c.ok("status")["strain"] == strain0  # no shear from the applied step on


def test_pause_resume_step():
    with h.Server() as s:
        c = s.client()
        r = c.ok("pause")
        assert r["state"] == "paused" and r["changed"] is True
        r2 = c.ok("pause")
        assert r2["changed"] is False
        a = c.ok("status")
        for _ in range(20):  # 20 answered requests, each its own poll round: no step taken
            b = c.ok("status")
            assert a["step"] == b["step"] and b["state"] == "paused" and b["pause_reason"] == "user"
        r = c.ok("step", {"n": 7, "wait": True})
        assert r["reached"] and r["step"] == a["step"] + 7
        st = c.ok("status")
        assert st["step"] == a["step"] + 7 and st["state"] == "paused" and st["pause_reason"] == "goal"
        # without wait: the reply comes at once, the step count is exact afterwards
        r = c.ok("step", {"n": 1000})
        assert r["goal"]["target"] == st["step"] + 1000
        deadline = time.time() + 5
        while c.ok("status")["state"] != "paused" and time.time() < deadline:
            time.sleep(0.01)
        assert c.ok("status")["step"] == st["step"] + 1000
        r = c.ok("resume")
        assert r["state"] == "running" and r["changed"] is True
        assert c.ok("resume")["changed"] is False
        h.wait_for(lambda: c.ok("status")["step"] > st["step"] + 1000, what="stepping after resume")
        c.error("step", {"n": 0}, code=-32602)
        c.error("step", {"n": 1.5}, code=-32602)


def test_run_until():
    with h.Server() as s:
        c = s.client()
        c.ok("pause")  # so that the target is ahead of the sim when it arrives
        st = c.ok("status")
        t_target = st["time"] + 3.0
        r = c.ok("run_until", {"time": t_target, "wait": True}, timeout=10)
        assert r["reached"] and r["kind"] == "time"
        dt = 0.01
        assert t_target - 1e-9 <= r["time"] < t_target + dt
        assert c.ok("status")["state"] == "paused"
        g_target = r["strain"] + 1e-3  # shear rate 1e-3, dt 0.01: 100 steps
        r2 = c.ok("run_until", {"strain": g_target, "wait": True}, timeout=10)
        assert r2["kind"] == "strain" and r2["step"] - r["step"] in (99, 100, 101)
        assert r2["strain"] >= g_target - 1e-12
        r3 = c.ok("run_until", {"steps": r2["step"] + 55, "wait": True})
        assert r3["step"] == r2["step"] + 55
        # already reached: answered at once
        r4 = c.ok("run_until", {"steps": 0})
        assert r4["reached"] is True
        c.error("run_until", {}, code=-32602)
        c.error("run_until", {"time": 1, "steps": 3}, code=-32602)
        c.ok("set", {"shear_rate": 0.0})
        c.error("run_until", {"strain": 100.0}, code=-32602)  # unreachable without shear
        # a newer goal cancels a waiting one
        c2 = s.client()
        req = c2.request("run_until", {"time": 1e8, "wait": True})
        c2.send_raw(json.dumps(req))
        h.wait_for(lambda: (c.ok("status")["goal"] or {}).get("waiters") == 1, what="the waiter registered")
        c.ok("step", {"n": 3})
        e = c2.recv_json()
        h.validate_reply("run_until", e)
        assert e["id"] == req["id"] and e["error"]["code"] == -32003


def test_protocol_command():
    with h.Server() as s:
        c = s.client()
        c.ok("pause")
        p = c.ok("protocol", {"action": "get"})
        assert p["loaded"] and p["n_stages"] == 1  # the scene's own protocol
        e = c.error("protocol", {"action": "load", "stages": [{"for": {"steps": 10}}]}, code=-32001)
        assert "replace" in e["message"]
        stages = [{"set": {"shear_rate": 0.0}, "for": {"steps": 20}},
                  {"set": {"shear_rate": 0.01}, "for": {"steps": 30}}]
        r = c.ok("protocol", {"action": "replace", "stages": stages, "pause_at_end": True})
        assert r["protocol"]["active"] and r["protocol"]["stage"] == 0 and r["protocol"]["steps_left"] == 20
        assert r["protocol"]["stages"][1]["for"] == {"steps": 30}
        assert c.ok("get", {"names": ["shear_rate"]})["params"]["shear_rate"] == 0.0  # stage 0 entered now
        c.ok("resume")
        deadline = time.time() + 5
        while c.ok("status")["state"] == "running" and time.time() < deadline:
            time.sleep(0.01)
        st = c.ok("status")
        assert st["pause_reason"] == "protocol_end" and st["step"] == r["loaded_at_step"] + 50
        assert st["protocol"]["active"] is False
        # a finished protocol can be replaced by load
        c.ok("protocol", {"action": "load", "stages": [{"for": {"steps": 5}}]})
        assert c.ok("protocol", {"action": "clear"})["cleared"] is True
        assert c.ok("protocol", {"action": "clear"})["cleared"] is False
        assert c.ok("protocol", {"action": "get"})["loaded"] is False
        c.error("protocol", {"action": "load", "stages": []}, code=-32602)
        c.error("protocol", {"action": "load", "stages": [{"for": {"weeks": 2}}]}, code=-32602)
        c.error("protocol", {"action": "load", "stages": [{"set": {"dt": -1}, "for": {"steps": 2}}]}, code=-32602)
        c.error("protocol", {"action": "load"}, code=-32602)
        c.error("protocol", {"action": "dance"}, code=-32602)
        c.error("protocol", {}, code=-32602)


def test_snapshot_command():
    with h.Server() as s:
        c = s.client()
        c.ok("pause")
        snap = c.ok("snapshot")
        nv, nc = snap["n_vertices"], snap["n_cells"]
        assert nc == 16 and nv == 32 and len(snap["x"]) == nv and len(snap["y"]) == nv
        assert len(snap["cell_offsets"]) == nc + 1 and snap["cell_offsets"][-1] == len(snap["cell_indices"])
        assert all(0 <= i < nv for i in snap["cell_indices"])
        Lx, Ly = snap["box"]["Lx"], snap["box"]["Ly"]
        assert all(0 <= x < Lx for x in snap["x"]) and all(0 <= y < Ly for y in snap["y"])
        assert abs(sum(snap["area"]) - Lx * Ly) < 1e-8 * Lx * Ly
        for k in ("area", "perimeter", "A0", "P0", "tension", "pressure", "polarity"):
            assert len(snap[k]) == nc and all(math.isfinite(v) for v in snap[k])
        kP = snap["params"]["kP"]
        for P, P0, T in zip(snap["perimeter"], snap["P0"], snap["tension"]):
            assert abs(T - kP * (P - P0)) < 1e-9
        assert set(snap["sequences"]) == {"stress", "snapshot", "event", "frame"}
        head = c.ok("snapshot", {"arrays": False})
        assert "x" not in head and head["step"] == snap["step"]


def test_reset_command():
    data = tempfile.mkdtemp(prefix="tdreset-")
    with h.Server(args=["--data-dir", data]) as s:
        c = s.client()
        h.wait_for(lambda: c.ok("status")["step"] > 0, what="the first steps")
        r = c.ok("reset")
        assert r["step"] == 0 and r["fixed"]["n_cells"] == 16 and r["name"] == "test16"
        scene = dict(h.SMALL_SCENE, name="bigger", tissue={"cells": 36, "prepare": {"time": 0, "relax_time": 0}})
        r = c.ok("reset", {"scene": scene, "seed": 11})
        assert r["fixed"]["n_cells"] == 36 and r["fixed"]["seed"] == 11 and r["name"] == "bigger"
        assert c.ok("status")["fixed"]["n_cells"] == 36
        e = c.error("reset", {"scene": {"tissue": {"cells": 50}}}, code=-32004)
        assert "tissue.cells" in e["message"]
        c.error("reset", {"scene_file": "/nonexistent/scene.json"}, code=-32004)
        # never stdin, a device, a directory, or anything outside the data directory
        os.mkdir(os.path.join(data, "sub"))
        for bad in ("-", "/dev/zero", "/tmp", "sub", "missing.json", "../x.json", s.scene_path or "/etc/passwd"):
            c.error("reset", {"scene_file": bad}, code=-32004)
        path = os.path.join(data, "other.json")
        with open(path, "w") as f:
            json.dump(dict(h.SMALL_SCENE, name="from_file"), f)
        c.error("reset", {"scene_file": path}, code=-32004)  # absolute: refused even inside
        assert c.ok("reset", {"scene_file": "other.json"})["name"] == "from_file"
        c.ok("reset", {"scene": scene})
        c.error("reset", {"scene": {}, "scene_file": "x"}, code=-32602)
        assert c.ok("status")["fixed"]["n_cells"] == 36  # a failed reset keeps the tissue
    shutil.rmtree(data, ignore_errors=True)


def test_stream_command():
    with h.Server() as s:
        c = s.client()
        r = c.ok("stream")
        assert r["topics"]["stress"]["every_steps"] == 100  # the scene's observe.every
        r = c.ok("stream", {"topic": "stress", "every_time": 0.5})
        assert r["topics"]["stress"]["every_time"] == 0.5 and r["topics"]["stress"]["every_steps"] is None
        r = c.ok("stream", {"topic": "snapshot", "every_steps": 7, "enabled": False})
        assert r["topics"]["snapshot"] == dict(r["topics"]["snapshot"], every_steps=7, enabled=False)
        c.error("stream", {"topic": "event", "every_steps": 3}, code=-32602)
        c.error("stream", {"topic": "stresss"}, code=-32602)
        c.error("stream", {"every_steps": 3}, code=-32602)
        c.error("stream", {"topic": "stress", "every_steps": 3, "every_time": 1.0}, code=-32602)
        c.error("stream", {"topic": "stress", "every_steps": 0}, code=-32602)
        c.error("stream", {"topic": "stress", "every_time": -1.0}, code=-32602)


def test_notifications_and_batch():
    with h.Server() as s:
        c = s.client()
        # a notification is executed and gets no reply
        c.send_raw(json.dumps({"jsonrpc": "2.0", "method": "pause"}))
        assert c.no_reply(0.3)
        assert c.ok("status")["state"] == "paused"
        c.send_raw(json.dumps({"jsonrpc": "2.0", "method": "no_such"}))  # no reply even for errors
        assert c.no_reply(0.2)
        batch = [c.request("status"), {"jsonrpc": "2.0", "method": "resume"}, c.request("nope"),
                 c.request("get", {"names": ["v"]}), 5]
        c.send_raw(json.dumps(batch))
        reps = c.recv_json()
        h.SCHEMAS.validate("batch_reply.json", reps)
        assert len(reps) == 4
        by_id = {r["id"]: r for r in reps}
        h.validate_reply("status", by_id[batch[0]["id"]])
        assert by_id[batch[2]["id"]]["error"]["code"] == -32601
        assert by_id[batch[3]["id"]]["result"]["params"] == {"v": 0.1}
        assert by_id[None]["error"]["code"] == -32600
        assert c.ok("status")["state"] == "running"  # the notification in the batch ran
        c.send_raw(json.dumps([{"jsonrpc": "2.0", "method": "pause"}]))  # all notifications: no reply
        assert c.no_reply(0.3)
        c.send_raw("[]")
        e = c.recv_json()
        h.SCHEMAS.validate("error.json", e)
        assert e["error"]["code"] == -32600 and e["id"] is None
        # wait inside a batch is refused
        c.send_raw(json.dumps([c.request("step", {"n": 2, "wait": True})]))
        reps = c.recv_json()
        assert reps[0]["error"]["code"] == -32602


def test_answers_while_running():
    """Commands are answered between slices while a 100-cell tissue runs flat out: every
    request gets its reply and the tissue keeps stepping between them. How fast the replies
    come is a benchmark's question (bench/serve_bench.py), not a test's: a wall-clock bound
    here fails on a loaded machine."""
    scene = dict(h.SMALL_SCENE, tissue={"cells": 100, "prepare": {"time": 0, "relax_time": 0}})
    with h.Server(scene=scene) as s:
        c = s.client()
        sub = s.subscriber("stress")
        h.wait_subscribed(c, "stress")
        steps = []
        for _ in range(150):
            st = c.ok("status")
            assert st["state"] == "running", st["state"]
            steps.append(st["step"])
            if len(set(steps)) >= 3:
                break
        assert steps == sorted(steps), steps
        # bounded in count: 150 replies without 3 distinct steps means the loop starves stepping
        assert len(set(steps)) >= 3, steps
        sub.close()


def test_shutdown_command():
    with h.Server() as s:
        c = s.client()
        r = c.ok("shutdown")
        assert r["stopping"] is True
        assert s.wait(5) == 0
        assert "closing sockets" in s.log()


if __name__ == "__main__":
    h.run_tests([test_hello_help, test_status_get_set, test_pause_resume_step, test_run_until,
                 test_protocol_command, test_snapshot_command, test_reset_command, test_stream_command,
                 test_notifications_and_batch, test_answers_while_running, test_shutdown_command])
