"""Issue 16's findings, each against a real server: pause_at_end does not survive reset,
Ctrl-C in run_until(wait=True) leaves no stale waiter, a normal disconnect is not an
alarm in the log, tissuectl's "did you mean" and reset --cells/--p0/--seed, and
tools/live refusing to watch a server that is not its own."""
import json
import os
import signal
import subprocess
import time

import pytest

from tdserver import ROOT, Server, find_tissued, run_script, small_scene
from tissued_client import Client

TISSUECTL = os.environ.get("TISSUECTL") or os.path.join(ROOT, "build", "clients", "tissuectl")
PY = "/usr/bin/python3"


def wait_for(cond, what, seconds=20.0, step=0.02):
    """Poll a condition (bounded); fail with `what` if it never holds."""
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        v = cond()
        if v:
            return v
        time.sleep(step)
    raise AssertionError("timed out waiting for " + what)


def waiters(c):
    return (c.status()["goal"] or {}).get("waiters", 0)


def ctl(server, *args, timeout=30):
    return subprocess.run([TISSUECTL, "--endpoint", server.control] + [str(a) for a in args],
                          capture_output=True, text=True, timeout=timeout)


def test_pause_at_end_does_not_survive_reset():
    with Server(cells=16, paused=True) as srv, Client(srv.control, timeout=10) as c:
        c.protocol("replace", stages=[{"for": {"steps": 5}}], pause_at_end=True)
        assert c.status()["protocol"]["pause_at_end"] is True
        c.reset()
        st = c.status()
        assert st["protocol"]["pause_at_end"] is False
        # the reset tissue runs past the end of its (short) protocol like a fresh server
        c.reset(scene=small_scene(cells=16, steps=20))
        c.resume()
        wait_for(lambda: c.status()["step"] > 40, "the reset tissue to run past its protocol's end")
        assert c.status()["state"] == "running"


INTERRUPTED = r"""
import sys
sys.path.insert(0, %(lib)r)
from tissued_client import Client
c = Client(%(ep)r, timeout=10)
c.pause()
print("waiting", flush=True)
c.run_until(steps=10**12, wait=True, timeout=None)
"""


def test_ctrl_c_in_run_until_wait_leaves_no_waiter():
    with Server(cells=16, paused=True) as srv, Client(srv.control, timeout=10) as c:
        code = INTERRUPTED % {"lib": os.path.join(ROOT, "clients", "python"), "ep": srv.control}
        p = subprocess.Popen([PY, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            assert p.stdout.readline().strip() == "waiting"
            wait_for(lambda: waiters(c) == 1, "the client's wait to reach the server")
            p.send_signal(signal.SIGINT)
            out, err = p.communicate(timeout=30)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
        assert p.returncode != 0
        # a short message from the client, not a traceback through pyzmq
        assert "KeyboardInterrupt: interrupted while waiting for the reply to run_until" in err, err
        assert "zmq" not in err, err
        wait_for(lambda: waiters(c) == 0, "the server to drop the stale waiter")
        assert "while waiting for run_until; its wait is dropped" in srv.log()
        c.pause()


def test_client_still_usable_after_interrupt():
    """The KeyboardInterrupt path replaces the socket: the next call gets its own reply."""
    with Server(cells=16, paused=True) as srv, Client(srv.control, timeout=10) as c:
        real = c._wait_reply
        calls = {"n": 0}

        def interrupted(*a, **kw):
            calls["n"] += 1
            if calls["n"] == 1:
                raise KeyboardInterrupt
            return real(*a, **kw)

        c._wait_reply = interrupted
        with pytest.raises(KeyboardInterrupt, match="interrupted while waiting for the reply to step"):
            c.step(n=10 ** 9, wait=True)
        # (the request may or may not have left before the socket closed: no claim on the goal)
        assert c.pause()["state"] == "paused"
        assert c.get("v")["params"]["v"] == pytest.approx(0.12)
        # A wait that did reach the server is dropped when the server sees the old
        # connection's close, which is not ordered with the new connection's requests:
        # zmq_close hands the old socket to libzmq's reaper, so its TCP close can come after
        # the new socket has connected and been answered. Wait for the drop (bounded).
        wait_for(lambda: waiters(c) == 0, "the server to drop the interrupted call's waiter")


class _SendThenInterrupt:
    """A socket whose send delivers the message and then raises KeyboardInterrupt, as pyzmq
    does when a Ctrl-C lands while zmq_send returns (the server already has the request)."""

    def __init__(self, sock):
        self._sock = sock

    def send(self, data, *a, **kw):
        self._sock.send(data, *a, **kw)
        raise KeyboardInterrupt

    def __getattr__(self, name):
        return getattr(self._sock, name)


def test_ctrl_c_as_send_returns_is_the_short_message_and_drops_the_wait():
    with Server(cells=16, paused=True) as srv, Client(srv.control, timeout=10) as c, \
            Client(srv.control, timeout=10) as watcher:
        c._sock = _SendThenInterrupt(c._sock)
        with pytest.raises(KeyboardInterrupt, match="interrupted while waiting for the reply to run_until"):
            c.run_until(steps=10 ** 12, wait=True, timeout=None)
        # the connection that carried the wait was closed: the server drops its waiter
        wait_for(lambda: waiters(watcher) == 0,
                 "the server to drop the interrupted client's waiter")
        assert c.pause()["state"] == "paused"  # the client works on its fresh socket


def test_normal_disconnect_is_not_an_alarm():
    with Server(cells=16, paused=True) as srv:
        for _ in range(3):
            assert ctl(srv, "status").returncode == 0
        with Client(srv.control) as c:
            c.status()
        # the server has handled every disconnect once a later request is answered
        with Client(srv.control) as c:
            c.status()
        log = srv.log()
        assert "client gone" not in log and "16777216" not in log
        assert " WARN " not in log and " ERROR " not in log, log


def test_tissuectl_did_you_mean_and_help():
    p = subprocess.run([TISSUECTL, "--help"], capture_output=True, text=True)
    assert p.returncode == 0 and "\n  shutdown " in p.stdout
    for typo, meant in (("stauts", "status"), ("shutdwn", "shutdown"), ("run_untl", "run-until"),
                        ("snapshto", "snapshot")):
        p = subprocess.run([TISSUECTL, typo], capture_output=True, text=True)
        assert p.returncode == 2 and 'did you mean "%s"?' % meant in p.stderr, (typo, p.stderr)
    p = subprocess.run([TISSUECTL, "frobnicate"], capture_output=True, text=True)
    assert p.returncode == 2 and "did you mean" not in p.stderr
    p = subprocess.run([TISSUECTL, "help", "stauts"], capture_output=True, text=True)
    assert p.returncode == 2 and 'did you mean "status"?' in p.stderr


def test_tissuectl_reset_cells_p0_seed():
    with Server(cells=16, paused=True, v=0.07) as srv, Client(srv.control, timeout=30) as c:
        p = ctl(srv, "reset", "--cells", 36, "--p0", 3.8, "--seed", 5)
        assert p.returncode == 0, p.stderr
        g = c.get()
        assert g["fixed"]["n_cells"] == 36 and g["fixed"]["seed"] == 5
        assert g["params"]["p0"] == pytest.approx(3.8)
        assert g["params"]["v"] == pytest.approx(0.07)  # the rest of the server's scene kept
        p = ctl(srv, "reset", "--p0", 3.85)
        assert p.returncode == 0, p.stderr
        g = c.get()
        assert g["fixed"]["n_cells"] == 36 and g["params"]["p0"] == pytest.approx(3.85)
        # the scene parser's own checks apply
        p = ctl(srv, "reset", "--cells", 50)
        assert p.returncode == 1 and "tissue.cells: must be k*k" in p.stderr, p.stderr
        assert c.get()["fixed"]["n_cells"] == 36  # nothing lost
        assert ctl(srv, "reset", "--p0", "fast").returncode == 2


def _build_dir():
    return os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(find_tissued()))))


def test_live_refuses_a_port_it_did_not_bind():
    """tools/live on a taken port: its own server's bind error, exit 2, and no watching."""
    if not os.access(TISSUECTL, os.X_OK):
        pytest.fail("tissuectl not built at %s" % TISSUECTL)
    with Server(cells=16) as other:
        port = other.control.rsplit(":", 1)[1]  # (the server may report an IPv4-mapped address)
        env = dict(os.environ, BUILD_DIR=_build_dir(), CONTROL="tcp://127.0.0.1:" + port,
                   STREAM="tcp://127.0.0.1:*")
        p = subprocess.run([os.path.join(ROOT, "tools", "live")], env=env, capture_output=True, text=True,
                           timeout=120, stdin=subprocess.DEVNULL)
    assert p.returncode == 2, p.stderr
    assert "cannot bind control socket" in p.stderr and "did not start" in p.stderr, p.stderr
    assert "step" not in p.stdout  # it never watched the other server's stress


def test_live_runs_on_free_ports_and_stops_on_ctrl_c():
    env = dict(os.environ, BUILD_DIR=_build_dir(), CONTROL="tcp://127.0.0.1:*", STREAM="tcp://127.0.0.1:*")
    scene = os.path.join(ROOT, "scenes", "quick.json")
    p = subprocess.Popen([os.path.join(ROOT, "tools", "live"), scene], env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        line = p.stdout.readline()  # watch's first line: the stress of our own server
        assert "step" in line and "sxy" in line, line
        os.killpg(p.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 0, err
    assert "server stopped (exit 0)" in err and "tools/live: server on tcp://" in err


script = run_script


def test_flow_curve_marks_unsteady_points_and_takes_a_base_scene(tmp_path):
    import csv
    base = tmp_path / "base.json"
    base.write_text(json.dumps({"tissue": {"p0": 3.8}, "dynamics": {"v": 0.1}}))
    prefix = tmp_path / "fc"
    p = script("flow_curve", "--quick", "--scene", base, "--set", "tissue.bidispersity=1.2",
               "--set", "dynamics.Dr=0.4", "-o", prefix, "--quiet", "--jobs", "2")
    assert p.returncode == 0, p.stderr
    rows = list(csv.DictReader(open(str(prefix) + ".csv")))
    j = json.load(open(str(prefix) + ".json"))
    sc = j["settings"]["base_scene"]
    assert sc["tissue"]["p0"] == 3.8 and sc["tissue"]["bidispersity"] == 1.2 and sc["dynamics"]["Dr"] == 0.4
    assert [float(r["v"]) for r in rows] == [0.1] * 3  # the scene's v, not the script's default
    unsteady = [r for r in rows if r["steady"] == "False"]
    # --quick's windows (strain 0.1 on 16 cells) are far too short: flagged, loudly
    assert unsteady, rows
    assert "WARNING: %d of 3 points are NOT steady" % len(unsteady) in p.stderr
    assert len(j["settings"]["unsteady_points"]) == len(unsteady)
    for r in unsteady:
        assert "rate %.4g: NOT STEADY" % float(r["rate"]) in p.stderr
    # --set goes through the scene parser's own checks
    p = script("flow_curve", "--quick", "--set", "tissue.kA=-1", "-o", prefix, "--quiet")
    assert p.returncode == 2 and "tissue.kA: must be >= 0" in p.stderr, p.stderr
    p = script("flow_curve", "--quick", "--set", "dynamics.speed=1", "-o", prefix, "--quiet")
    assert p.returncode == 2 and "dynamics.speed: unknown key" in p.stderr, p.stderr


def test_step_shear_says_whether_it_was_steady_before_the_step(tmp_path):
    prefix = tmp_path / "ss"
    p = script("step_shear", "--serve", "--quick", "--no-down", "-o", prefix, "--quiet")
    assert p.returncode == 0, p.stderr
    s = json.load(open(str(prefix) + ".json"))
    assert isinstance(s["steady_before_step"], bool) and s["steady_rule"]
    assert ("WARNING: the tissue was NOT steady before the step" in p.stderr) == (not s["steady_before_step"])
