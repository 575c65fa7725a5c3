"""The Python client library against a real `tissued serve`."""
import json
import os
import time

import numpy as np
import pytest
import zmq

import tissued_client as tc
from tissued_client import Client, Snapshot


def test_hello_and_help(client, server):
    h = client.hello()
    assert h["server"] == "tissued"
    assert h["endpoints"]["stream"] == server.stream
    assert client.stream_endpoint == server.stream
    names = {c["name"] for c in client.help()["commands"]}
    # every server command has a Client method of the same name
    for name in names:
        assert callable(getattr(client, name)), name
    assert client.check_protocol()["protocol_version"].startswith("1.")
    one = client.help(command="step")["command"]
    assert one["name"] == "step" and any(p["name"] == "n" for p in one["params"])


def test_status_get_set(client):
    st = client.status()
    assert st["state"] in ("running", "paused")
    assert st["fixed"]["n_cells"] == 16
    g = client.get("v", "n_cells")
    assert set(g["params"]) == {"v"} and g["fixed"]["n_cells"] == 16
    r = client.set(v=0.07, Dr=0.4)
    assert r["changed"] == {"v": 0.07, "Dr": 0.4}
    assert client.params()["v"] == 0.07
    assert client.get("Dr")["params"]["Dr"] == 0.4


def test_error_mapping(client):
    with pytest.raises(tc.InvalidParams) as e:
        client.set(bogus=1.0)
    assert e.value.code == -32602
    assert e.value.message == 'unknown parameter "bogus"'
    assert e.value.data == {"param": "bogus"}
    with pytest.raises(tc.NotLiveSettable) as e:
        client.set(n_cells=4)
    assert e.value.code == -32002 and "fixed by the scene" in str(e.value)
    with pytest.raises(tc.MethodNotFound) as e:
        client.call("no_such_command")
    assert e.value.data == {"method": "no_such_command"}
    with pytest.raises(tc.InvalidParams):
        client.set(dt=-1.0)  # out of range: the engine refuses, all or nothing
    with pytest.raises(tc.InvalidParams):
        client.run_until(time=1.0, strain=1.0)
    with pytest.raises(tc.SceneError):
        client.reset(scene={"tissue": {"cells": 50}})
    # all of them are TissuedError with the server's code
    with pytest.raises(tc.TissuedError):
        client.help(command="nope")
    with pytest.raises(TypeError):
        client.set()


def test_pause_resume_step_run_until(client):
    p = client.pause()
    assert p["state"] == "paused"
    s0 = client.status()["step"]
    for _ in range(20):  # answered requests, each its own poll round of the server: no step
        assert client.status()["step"] == s0
    r = client.step(n=250, wait=True)
    assert r["reached"] and r["step"] == s0 + 250
    st = client.status()
    assert st["state"] == "paused" and st["step"] == s0 + 250
    r = client.run_until(steps=s0 + 400, wait=True)
    assert r["step"] == s0 + 400
    rs = client.resume()
    assert rs["state"] == "running" and rs["changed"] is True
    assert client.resume()["changed"] is False


def test_protocol(client):
    client.protocol_clear()
    stages = [{"set": {"shear_rate": 2e-3}, "for": {"steps": 100}},
              {"set": {"shear_rate": 1e-3}, "for": {"steps": 10**8}}]
    r = client.protocol_load(stages)
    assert r["protocol"]["n_stages"] == 2
    g = client.protocol_get()
    assert g["loaded"] and len(g["stages"]) == 2
    with pytest.raises(tc.Busy):
        client.protocol_load(stages)
    client.protocol_load(stages, replace=True)
    assert client.protocol_clear()["cleared"] is True


def test_snapshot_object(client):
    client.pause()
    s = client.snapshot()
    assert isinstance(s, Snapshot) and s.source == "reply"
    assert s.n_cells == 16 and s.n_vertices == 32 and s.positions.shape == (32, 2)
    assert np.all((s.x >= 0) & (s.x < s.Lx)) and np.all((s.y >= 0) & (s.y < s.Ly))
    polys = s.polygons()
    assert len(polys) == 16
    # unwrapped polygons: no edge longer than half the box, shoelace area = the server's area
    for i, p in enumerate(polys):
        d = np.diff(np.vstack([p, p[:1]]), axis=0)
        assert np.all(np.hypot(d[:, 0], d[:, 1]) < 0.5 * min(s.Lx, s.Ly))
        a = 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
        assert a == pytest.approx(s.area[i], rel=1e-9)
        c = p.mean(axis=0)
        assert 0 <= c[0] < s.Lx and 0 <= c[1] < s.Ly
    assert sum(s.area) == pytest.approx(s.Lx * s.Ly, rel=1e-9)
    pairs, cells, tension = s.edges()
    assert len(pairs) == 48 and np.all(cells >= 0)  # E = 3N on a torus, 2 cells per edge
    assert np.allclose(tension, s.tension[cells[:, 0]] + s.tension[cells[:, 1]])
    assert np.allclose(s.shape_index, s.perimeter / np.sqrt(s.area))
    head = client.snapshot(arrays=False)
    assert "x" not in head and head["n_cells"] == 16
    client.resume()


def test_checkpoint_restore_record(client, server):
    import os
    from tissued_client.h5 import Recording, read_checkpoint
    client.pause()
    before = client.snapshot()
    r = client.checkpoint("lib.ckpt.h5")
    assert r["file"] == "lib.ckpt.h5" and r["step"] == before.step
    path = os.path.join(server.dir, "lib.ckpt.h5")
    assert os.path.exists(path)
    ck = read_checkpoint(path)
    # JSON replies carry 15-17 significant digits (cJSON), the checkpoint the exact doubles
    assert ck.step == before.step and np.allclose(ck.positions, before.positions, rtol=1e-14, atol=1e-13)
    with pytest.raises(tc.TissuedError) as e:
        client.checkpoint("lib.ckpt.h5")  # exists, no overwrite
    assert e.value.code is not None
    client.checkpoint("lib.ckpt.h5", overwrite=True)
    client.step(n=300, wait=True)
    client.restore("lib.ckpt.h5")
    after = client.snapshot()
    assert after.step == before.step and np.allclose(after.positions, before.positions, rtol=1e-14, atol=1e-13)
    client.checkpoint("lib2.ckpt.h5")  # bit for bit: the restored state is the checkpointed one
    ck2 = read_checkpoint(os.path.join(server.dir, "lib2.ckpt.h5"))
    assert np.array_equal(ck2.positions, ck.positions) and np.array_equal(ck2.polarity, ck.polarity)
    client.record_start("lib.rec.h5", every=10, snapshot_every=100)
    assert client.record_status()
    client.step(n=300, wait=True)
    client.record_stop()
    with Recording(os.path.join(server.dir, "lib.rec.h5")) as rec:
        obs = rec.observables()
        assert len(obs["step"]) >= 30 and rec.n_frames >= 3
        assert rec.snapshot(-1).n_cells == 16
    with pytest.raises(tc.TissuedError):
        client.restore("../etc/passwd")
    client.resume()


def test_reset(client, server):
    r = client.reset(seed=11)
    assert r["fixed"]["seed"] == 11 and r["step"] == 0
    r = client.reset(scene={"tissue": {"cells": 36, "prepare": {"time": 0, "relax_time": 0}}})
    assert r["fixed"]["n_cells"] == 36 and client.snapshot().n_cells == 36
    r = client.reset(scene_file=os.path.basename(server.scene_path))  # in the data directory
    assert r["fixed"]["n_cells"] == 16 and r["name"] == "client-test"
    with pytest.raises(tc.TissuedError):
        client.reset(scene_file=server.scene_path)  # absolute: outside the confinement
    with pytest.raises(tc.TissuedError):
        client.reset(scene_file="scene.json.missing")
    with pytest.raises(tc.InvalidParams):
        client.reset(scene={}, scene_file=server.scene_path)
    client.resume()


def test_stream_config(client):
    r = client.stream(topic="stress", every_steps=20)
    assert r["topics"]["stress"]["every_steps"] == 20
    assert "event" in client.stream()["topics"]
    with pytest.raises(tc.InvalidParams):
        client.stream(topic="event", every_steps=5)


def test_timeout_and_late_reply():
    # A ROUTER that reads requests but answers late: the client times out, then
    # the late reply must not be taken for the answer to the next request.
    ctx = zmq.Context()
    router = ctx.socket(zmq.ROUTER)
    port = router.bind_to_random_port("tcp://127.0.0.1")
    c = Client("tcp://127.0.0.1:%d" % port, timeout=0.2)
    try:
        t0 = time.monotonic()
        with pytest.raises(tc.Timeout) as e:
            c.status()
        # not before its timeout (a hang would be the test's own timeout, not a threshold here)
        assert 0.15 < time.monotonic() - t0 and e.value.code is None
        ident, hello = router.recv_multipart()  # the connection's empty hello (ZMQ_PROBE_ROUTER)
        assert hello == b""
        ident, body = router.recv_multipart()
        first = json.loads(body)
        router.send_multipart([ident, json.dumps(
            {"jsonrpc": "2.0", "id": first["id"], "result": {"late": True}}).encode()])
        c.timeout = 2.0
        import threading

        def answer():
            ident2, body2 = router.recv_multipart()
            req = json.loads(body2)
            router.send_multipart([ident2, json.dumps(
                {"jsonrpc": "2.0", "id": req["id"], "result": {"fresh": req["method"]}}).encode()])
        th = threading.Thread(target=answer)
        th.start()
        assert c.hello() == {"fresh": "hello"}
        th.join()
    finally:
        c.close()
        router.close(0)
        ctx.term()


def test_context_manager_closes(server):
    with Client(server.control, timeout=5) as c:
        sub = c.subscribe("stress", timeout=2)
        assert c.status()["state"]
    assert c.closed and sub.closed
    with pytest.raises(ValueError):
        c.status()


def test_notify(client):
    client.notify("set", {"v": 0.123})     # no reply comes, but the server acts on it
    client.notify("no_such_method")        # errors of notifications are not answered either
    t0 = time.time()
    while client.params()["v"] != 0.123 and time.time() - t0 < 5:
        time.sleep(0.01)
    assert client.params()["v"] == 0.123
    assert client.status()["state"] in ("running", "paused")  # the next reply is ours


def test_batch(client):
    out = client.batch([("get", {"names": ["v"]}), ("nope", None), ("status", None)])
    assert "v" in out[0]["params"]
    assert isinstance(out[1], tc.MethodNotFound)
    assert out[2]["fixed"]["n_cells"] == 16


def test_subscribe_stress_and_event(client):
    client.stream(topic="stress", every_steps=10)
    client.resume()
    with client.subscribe("stress", timeout=3) as sub:
        msgs = [next(sub) for _ in range(20)]
    assert all(m["topic"] == "stress" for m in msgs)
    seqs = [m["seq"] for m in msgs]
    assert seqs == list(range(seqs[0], seqs[0] + 20)) and sub.gaps == []
    steps = [m["step"] for m in msgs]
    assert all(b - a == 10 for a, b in zip(steps, steps[1:]))
    for key in ("strain", "sxy", "sxx", "syy", "t1_count", "shear_rate"):
        assert key in msgs[0]
    with client.subscribe("event", timeout=3) as ev:
        client.set(v=0.11)
        e = ev.next(3)
    assert e["type"] == "params_changed" and e["data"]["changed"] == {"v": 0.11}
    # iteration stops after the timeout without messages
    client.pause()
    with client.subscribe("stress", timeout=0.3) as quiet:
        assert list(quiet) == []
    client.resume()


def test_collect_and_arrays(client):
    client.stream(topic="stress", every_steps=10)
    client.resume()
    with client.subscribe("stress", timeout=3) as sub:
        msgs = sub.collect(n=25)
        # messages published before the window opens are there to collect, however loaded the
        # machine (the server stepping during a 0.3 s window is not guaranteed)
        _publish_far_ahead(client, sub, ahead=5)
        t0 = time.monotonic()
        more = sub.collect(seconds=0.3)
        assert 0.25 < time.monotonic() - t0 and len(more) >= 5, len(more)  # its whole window
        assert more[0]["seq"] == msgs[-1]["seq"] + 1, (msgs[-1]["seq"], more[0]["seq"])
    assert len(msgs) == 25
    a = tc.to_arrays(msgs)
    assert a["sxy"].shape == (25,) and np.all(np.diff(a["step"]) == 10) and np.all(np.diff(a["seq"]) == 1)
    client.pause()
    with client.subscribe("stress", timeout=0.2) as quiet:
        assert quiet.collect(n=3) == []
    client.resume()


def test_subscribe_snapshot(client):
    client.stream(topic="snapshot", every_steps=200)
    client.resume()
    with client.subscribe("snapshot", timeout=5) as sub:
        s = sub.next(5)
    assert isinstance(s, Snapshot) and s.source == "stream" and s.seq >= 1
    assert s.n_cells == 16 and len(s.polygons()) == 16
    assert s.area.sum() == pytest.approx(s.Lx * s.Ly, rel=1e-9)
    assert s.step % 200 == 0

def _publish_far_ahead(client, sub, ahead=20000, timeout=60.0):
    """Wait (bounded) until the server has published `ahead` stress messages past the
    subscriber's last read: far more than its receive queue, the server's send queue and the
    socket buffers hold, however slow the machine (a fixed sleep was not enough under load)."""
    read = sub.last_seq.get("stress", 0)
    deadline = time.time() + timeout
    while time.time() < deadline:
        if client.status()["sequences"]["stress"] > read + ahead:
            return
        time.sleep(0.05)
    raise AssertionError("the server did not publish %d messages in %g s" % (ahead, timeout))


def test_gap_detection_real(client):
    """A subscriber that does not read while the server publishes fast loses messages."""
    client.stream(topic="stress", every_steps=1)
    client.resume()
    sub = client.subscribe("stress", timeout=2, rcvhwm=10)
    try:
        sub.next(2)
        _publish_far_ahead(client, sub)
        for _ in range(30000):
            if sub.gaps:
                break
            sub.next(2)
        assert sub.gaps, "no gap after 20000 messages unread"
        g = sub.gaps[0]
        assert g.lost == g.got - g.expected > 0 and sub.lost >= g.lost
    finally:
        sub.close()
        client.stream(topic="stress", every_steps=10)


def test_gap_raise_mode(client):
    client.stream(topic="stress", every_steps=1)
    client.resume()
    sub = client.subscribe("stress", timeout=2, rcvhwm=10, on_gap="raise")
    try:
        sub.next(2)
        _publish_far_ahead(client, sub)
        with pytest.raises(tc.SequenceGap) as e:
            for _ in range(30000):
                sub.next(2)
        assert e.value.lost > 0 and e.value.topic == "stress"
        m = sub.next(2)  # the message after the gap is still delivered
        assert m["seq"] == e.value.got
    finally:
        sub.close()
        client.stream(topic="stress", every_steps=10)


def test_gap_logic_unit():
    from tissued_client.stream import Subscription
    s = Subscription.__new__(Subscription)
    s.gaps, s.lost, s.last_seq = [], 0, {}
    for q in (5, 6, 7, 10, 11):
        s._track("stress", q)
    s._track("event", 1)
    s._track("event", 2)
    assert [(g.expected, g.got, g.lost) for g in s.gaps] == [(8, 10, 2)] and s.lost == 2


def test_shutdown():
    from tdserver import Server
    with Server(cells=16) as srv:
        with Client(srv.control, timeout=5) as c:
            assert c.shutdown()["stopping"] is True
        srv.proc.wait(10)
        assert srv.proc.returncode == 0
        with Client(srv.control, timeout=0.3) as c2:
            with pytest.raises(tc.Timeout):
                c2.status()


def test_local_server_log_level():
    from tissued_client.local import LocalServer
    # quieter than info would hide the "listening" line the endpoints are read from
    with pytest.raises(ValueError, match="info"):
        LocalServer(log_level="warn")
    with LocalServer(scene={"tissue": {"cells": 16}}, paused=True, log_level="debug") as srv:
        with Client(srv.control, timeout=5) as c:
            assert c.status()["state"] == "paused"
        log = srv.log()
        # the debug level reaches the server: read-only commands are logged at debug
        assert "listening" in log and "command status" in log, log


def test_methods_cover_the_command_specs():
    """Every command (protocol/commands/NAME.json) has a Client method of its name that
    accepts each of its params by name, or takes the live parameters (set)."""
    import inspect
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    folder = os.path.join(root, "protocol", "commands")
    specs = [json.load(open(os.path.join(folder, f))) for f in sorted(os.listdir(folder)) if f.endswith(".json")]
    assert len(specs) >= 17
    for spec in specs:
        method = getattr(Client, spec["name"], None)
        assert callable(method), "Client has no method %s" % spec["name"]
        sig = inspect.signature(method).parameters
        if spec.get("params_from"):
            assert any(p.kind == p.VAR_KEYWORD for p in sig.values()), spec["name"]
        for p in spec["params"]:
            assert p["name"] in sig, "Client.%s does not take %s" % (spec["name"], p["name"])


def test_reset_cancel_from_another_client(client, server):
    """Client.reset(cancel=True) abandons a reset another client is waiting for (Cancelled)."""
    import threading
    slow = {"tissue": {"cells": 16, "prepare": {"time": 1e6}}}  # minutes: only a cancel ends it
    got = {}

    def waiting():
        with Client(server.control, timeout=60) as other:
            try:
                other.reset(scene=slow)
            except tc.TissuedError as e:
                got["error"] = e

    t = threading.Thread(target=waiting)
    t.start()
    deadline = time.time() + 30
    while True:  # until the other client's reset is there to cancel ("cancelled": false before)
        r = client.reset(cancel=True)
        if r["cancelled"] or time.time() > deadline:
            break
        time.sleep(0.01)
    t.join(60)
    assert r["cancelled"] is True and isinstance(got.get("error"), tc.Cancelled), (r, got)
    assert r["fixed"]["n_cells"] == 16 and client.status()["fixed"]["n_cells"] == 16  # the old tissue
