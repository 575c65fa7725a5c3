"""tissuectl against a real server: every subcommand, --json, exit codes, --help."""
import json
import os
import subprocess

import pytest

from tdserver import ROOT

TISSUECTL = os.environ.get("TISSUECTL") or os.path.join(ROOT, "build-clients", "clients", "tissuectl")

SUBCOMMANDS = ["status", "get", "set", "pause", "resume", "step", "run-until", "run-for", "protocol", "snapshot",
               "checkpoint", "restore", "record", "reset", "stream", "watch", "hello", "server-help", "call", "shutdown"]


def ctl(server, *args, timeout=20, json_out=False, endpoint=None):
    cmd = [TISSUECTL, "--endpoint", endpoint or server.control]
    if json_out:
        cmd.append("--json")
    cmd += list(args)
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    return p


def jrun(server, *args, **kw):
    p = ctl(server, *args, json_out=True, **kw)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def test_help_for_every_subcommand():
    p = subprocess.run([TISSUECTL, "--help"], capture_output=True, text=True)
    assert p.returncode == 0
    for name in SUBCOMMANDS:
        assert name in p.stdout
        h = subprocess.run([TISSUECTL, name, "--help"], capture_output=True, text=True)
        assert h.returncode == 0 and h.stdout.startswith("usage: tissuectl [OPTIONS] " + name), name
        h2 = subprocess.run([TISSUECTL, "help", name], capture_output=True, text=True)
        assert h2.returncode == 0 and h2.stdout == h.stdout


def test_every_server_command_has_a_subcommand():
    """Each command spec (protocol/commands/NAME.json) is reachable by a subcommand of its name
    (run_until: run-until; help: server-help), listed in tissuectl --help."""
    folder = os.path.join(ROOT, "protocol", "commands")
    names = [f[:-5] for f in os.listdir(folder) if f.endswith(".json")]
    assert len(names) >= 17
    listed = subprocess.run([TISSUECTL, "--help"], capture_output=True, text=True).stdout
    for name in names:
        sub = "server-help" if name == "help" else name.replace("_", "-")
        assert sub in SUBCOMMANDS and ("  " + sub + " ") in listed, (name, sub)


def test_usage_errors_exit_2():
    for args in (["nonsense"], ["set"], ["set", "v"], ["step", "x"], ["run-until", "time=1", "strain=2"],
                 ["protocol"], ["protocol", "frob"], ["watch"], ["watch", "nothing"], ["--timeout", "-1", "status"],
                 ["--bogus"], []):
        p = subprocess.run([TISSUECTL] + args, capture_output=True, text=True)
        assert p.returncode == 2, (args, p.stdout, p.stderr)
        assert p.stderr


def test_no_server_exit_3(tmp_path):
    p = subprocess.run([TISSUECTL, "--endpoint", "tcp://127.0.0.1:9", "--timeout", "0.3", "status"],
                       capture_output=True, text=True, timeout=10)
    assert p.returncode == 3 and "no reply" in p.stderr


def test_status_get_set(server):
    p = ctl(server, "status")
    assert p.returncode == 0 and "state" in p.stdout and "16 cells" in p.stdout
    st = jrun(server, "status")
    assert st["fixed"]["n_cells"] == 16
    r = jrun(server, "set", "shear_rate=2e-3", "v=0.09", "integrator=heun")
    assert r["changed"] == {"shear_rate": 0.002, "v": 0.09, "integrator": "heun"}
    g = jrun(server, "get", "shear_rate", "v", "integrator", "n_cells")
    assert g["params"] == {"shear_rate": 0.002, "v": 0.09, "integrator": "heun"}
    assert g["fixed"] == {"n_cells": 16}
    p = ctl(server, "get", "v")
    assert p.returncode == 0 and p.stdout.split() == ["v", "0.09"]
    p = ctl(server, "set", "integrator=euler", "v=0.1")
    assert p.returncode == 0 and "v: 0.09 -> 0.1" in p.stdout


def test_server_errors_as_worded(server):
    p = ctl(server, "set", "bogus=1")
    assert p.returncode == 1
    assert 'unknown parameter "bogus"' in p.stderr and "-32602" in p.stderr
    p = ctl(server, "set", "n_cells=4")
    assert p.returncode == 1
    assert "n_cells is fixed by the scene and cannot change live; use reset" in p.stderr
    # --json: the error object on stdout, still exit 1
    p = ctl(server, "set", "dt=-1", json_out=True)
    assert p.returncode == 1
    e = json.loads(p.stdout)["error"]
    assert e["code"] == -32602 and "dt" in e["message"]
    p = ctl(server, "call", "no_such")
    assert p.returncode == 1 and "method not found" in p.stderr
    # the hint lists the server's own commands (from its help)
    names = [c["name"] for c in jrun(server, "server-help")["commands"]]
    hint = [l for l in p.stderr.splitlines() if "the server's commands:" in l]
    assert len(hint) == 1 and hint[0].split("commands:", 1)[1].split("(")[0].split() == names, p.stderr
    # a known command refused for its params gets no list
    p = ctl(server, "call", "step", '{"n": 0}')
    assert p.returncode == 1 and "-32602" in p.stderr and "the server's commands" not in p.stderr


def test_server_help_one_command(server):
    """server-help COMMAND shows what the server's table says: role, reply, ranges, choices."""
    p = ctl(server, "server-help", "record")
    assert p.returncode == 0, p.stderr
    assert "role: controller; reply: at once" in p.stdout, p.stdout
    assert "start|stop|status" in p.stdout and "[1, 1e+12]" in p.stdout, p.stdout
    p = ctl(server, "server-help", "step")
    assert "reply: when done if wait is true" in p.stdout, p.stdout


def test_pause_resume_step_run_until(server):
    r = jrun(server, "pause")
    assert r["state"] == "paused"
    s0 = r["step"]
    r = jrun(server, "step", "300", "--wait")
    assert r["reached"] is True and r["step"] == s0 + 300
    st = jrun(server, "status")
    assert st["state"] == "paused" and st["step"] == s0 + 300
    r = jrun(server, "run-until", "steps=%d" % (s0 + 500), "--wait")
    assert r["step"] == s0 + 500
    st = jrun(server, "status")
    r = jrun(server, "run-for", "strain=0.005", "--wait")
    assert r["strain"] == pytest.approx(st["strain"] + 0.005, abs=2e-5)
    r = jrun(server, "run-for", "steps=40", "--wait")
    assert r["step"] == jrun(server, "status")["step"]
    assert ctl(server, "run-for", "strain=-1").returncode == 2
    p = ctl(server, "step", "5")
    assert p.returncode == 0
    r = jrun(server, "resume")
    assert r["state"] == "running"


def test_protocol(server, tmp_path):
    jrun(server, "protocol", "clear")
    f = tmp_path / "p.json"
    f.write_text(json.dumps([{"set": {"shear_rate": 1e-3}, "for": {"steps": 50}},
                             {"for": {"steps": 10**8}}]))
    r = jrun(server, "protocol", "load", str(f))
    assert r["protocol"]["n_stages"] == 2
    p = ctl(server, "protocol", "load", str(f))
    assert p.returncode == 1 and "a protocol is running" in p.stderr
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"protocol": [{"for": {"steps": 10**8}}]}))
    r = jrun(server, "protocol", "load", str(scene), "--replace")
    assert r["protocol"]["n_stages"] == 1
    p = ctl(server, "protocol", "get")
    assert p.returncode == 0 and "1 stage(s)" in p.stdout
    bad = tmp_path / "bad.json"
    bad.write_text("[{")
    assert ctl(server, "protocol", "load", str(bad)).returncode == 4
    assert ctl(server, "protocol", "load", str(tmp_path / "missing.json")).returncode == 4
    bad.write_text(json.dumps([{"for": {"steps": 0}}]))
    p = ctl(server, "protocol", "load", str(bad), "--replace")
    assert p.returncode == 1 and "protocol[0]" in p.stderr
    assert jrun(server, "protocol", "clear")["cleared"] is True


def test_snapshot_to_file(server, tmp_path):
    out = tmp_path / "snap.json"
    p = ctl(server, "snapshot", "-o", str(out))
    assert p.returncode == 0 and "16 cells" in p.stdout
    s = json.loads(out.read_text())
    assert s["n_cells"] == 16 and len(s["x"]) == 32 and len(s["cell_offsets"]) == 17
    # readable by the Python library into a Snapshot
    from tissued_client import Snapshot
    snap = Snapshot.from_reply(s)
    assert len(snap.polygons()) == 16
    assert ctl(server, "snapshot", "-o", str(tmp_path / "no" / "dir.json")).returncode == 4
    head = jrun(server, "snapshot", "--no-arrays")
    assert "x" not in head and head["n_vertices"] == 32


def test_checkpoint_restore_record(server):
    st = jrun(server, "pause")
    p = ctl(server, "checkpoint", "ctl.ckpt.h5")
    assert p.returncode == 0, p.stderr
    assert os.path.exists(os.path.join(server.dir, "ctl.ckpt.h5"))
    p = ctl(server, "checkpoint", "ctl.ckpt.h5")
    assert p.returncode == 1 and p.stderr  # exists: refused, in the server's words
    assert ctl(server, "checkpoint", "ctl.ckpt.h5", "--overwrite").returncode == 0
    p = ctl(server, "checkpoint", "../outside.h5")
    assert p.returncode == 1 and ".." in p.stderr
    jrun(server, "step", "100", "--wait")
    r = jrun(server, "restore", "ctl.ckpt.h5")
    assert jrun(server, "status")["step"] == st["step"]
    assert ctl(server, "restore", "missing.h5").returncode == 1
    r = jrun(server, "record", "start", "ctl.rec.h5", "every=10", "snapshot_every=50")
    assert r["recording"] is True and r["file"] == "ctl.rec.h5"
    jrun(server, "step", "200", "--wait")
    assert ctl(server, "record", "status").returncode == 0
    jrun(server, "record", "stop")
    from tissued_client.h5 import Recording
    with Recording(os.path.join(server.dir, "ctl.rec.h5")) as rec:
        assert rec.n_frames >= 4 and len(rec.observables()["step"]) >= 20
    assert ctl(server, "checkpoint").returncode == 2
    assert ctl(server, "record", "frob").returncode == 2
    jrun(server, "resume")


def test_reset_and_stream(server, tmp_path):
    r = jrun(server, "reset", "--seed", "5")
    assert r["fixed"]["seed"] == 5 and r["step"] == 0
    sc = tmp_path / "s.json"
    sc.write_text(json.dumps({"tissue": {"cells": 36, "prepare": {"time": 0, "relax_time": 0}}}))
    r = jrun(server, "reset", "--scene", str(sc))
    assert r["fixed"]["n_cells"] == 36
    sc.write_text(json.dumps({"tissue": {"cells": 50}}))
    p = ctl(server, "reset", "--scene", str(sc))
    assert p.returncode == 1 and "tissue.cells" in p.stderr
    r = jrun(server, "reset", "--scene", server.scene_path)
    assert r["fixed"]["n_cells"] == 16
    r = jrun(server, "stream", "stress", "every_steps=20")
    assert r["topics"]["stress"]["every_steps"] == 20
    p = ctl(server, "stream")
    assert p.returncode == 0 and "every 20 steps" in p.stdout
    jrun(server, "stream", "stress", "every_steps=10")
    jrun(server, "resume")


def test_watch_stress(server):
    jrun(server, "resume")
    p = ctl(server, "watch", "stress", "--seconds", "1.5", "--interval", "0.1", "--window", "8")
    assert p.returncode == 0, p.stderr
    lines = [l for l in p.stdout.splitlines() if l.startswith("step ")]
    assert len(lines) >= 5 and "sxy" in lines[-1] and "steps/s" in lines[-1]
    # the sparkline: one block character per refresh, at most --window of them
    sparks = [l.split("| ")[-1] for l in lines]
    assert [len(x) for x in sparks[:3]] == [1, 2, 3] and len(sparks[-1]) == min(8, len(sparks))
    assert set(sparks[-1]) <= set("\u2581\u2582\u2583\u2584\u2585\u2586\u2587\u2588")
    p = ctl(server, "watch", "stress", "--count", "30", "--seconds", "10")
    assert p.returncode == 0 and "step " in p.stdout
    p = ctl(server, "watch", "stress", "--count", "5", "--seconds", "10", json_out=True)
    msgs = [json.loads(l) for l in p.stdout.splitlines()]
    assert p.returncode == 0 and len(msgs) == 5
    seqs = [m["seq"] for m in msgs]
    assert seqs == list(range(seqs[0], seqs[0] + 5))


def test_watch_nothing_exit_3(server):
    jrun(server, "pause")
    p = ctl(server, "watch", "stress", "--seconds", "0.5")
    assert p.returncode == 3 and "no stress message" in p.stderr
    jrun(server, "resume")


def test_shutdown():
    from tdserver import Server
    with Server(cells=16) as srv:
        p = ctl(srv, "shutdown")
        assert p.returncode == 0
        srv.proc.wait(10)
        assert srv.proc.returncode == 0
