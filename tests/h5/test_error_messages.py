"""A failing checkpoint, restore or recording reaches its user with the library's whole message,
word for word, through every front end: `tissued run` (stderr), the server (the JSON-RPC error's
message) and tissuectl (stderr).

    test_error_messages.py TISSUED TISSUECTL

- The prefix "the scene stored in the checkpoint: " (src/cli/run_h5.c): a checkpoint whose
  stored scene is out of range (the file checksum redone, so only the scene is wrong) restarts
  with exactly the message the same scene gives as a file, behind that prefix.
- The recorder's "replica K: " (src/h5/recorder.c td_rec_snapshot_ens): a two-replica run whose
  recording hits the file-size limit inside a frame (SIGXFSZ ignored, so write() fails with
  EFBIG) ends with "write failed: replica 1: record: writing a snapshot to 'PATH' failed".
- The checkpoint reader's "replica K: " (src/h5/checkpoint.c): a two-replica checkpoint whose
  replica 1 checksum is wrong gives the same message from `tissued run --restart`, from the
  server's `restore` and from `tissuectl restore`.
- A checkpoint or a recording under a regular file (ENOTDIR, from HDF5 through the library):
  the server's reply and tissuectl's line carry the same message as `tissued run
  --checkpoint/--out` on the same name (the random part of the temporary file's name masked).
"""
import os
import re
import shutil
import subprocess
import sys
import tempfile

import h5py
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "server"))
import tdharness  # noqa: E402
from h5check import check, finish  # noqa: E402

tissued = os.path.abspath(sys.argv[1])
tissuectl = os.path.abspath(sys.argv[2])
os.environ["TISSUED"] = tissued

FNV_P = 1099511628211
FNV_MASK = (1 << 64) - 1


def fnv(h, data):
    for b in data:
        h = ((h ^ b) * FNV_P) & FNV_MASK
    return h


def unfnv(h, data):
    """The FNV-1a state before data was hashed into h (the prime is odd, so invertible)."""
    inv = pow(FNV_P, -1, 1 << 64)
    for b in reversed(data):
        h = ((h * inv) & FNV_MASK) ^ b
    return h


def restore_scene(path, scene):
    """Replace a checkpoint's stored scene, redoing its file checksum (src/h5/checkpoint.c hashes
    the scene last, so the hash before it is recovered from the old scene's bytes)."""
    new = scene.encode()
    with h5py.File(path, "r+") as f:
        c = f["checkpoint"]
        old = c["protocol/scene_json"][()]
        before = unfnv(int(c.attrs["checksum"]), old)
        del c["protocol/scene_json"]
        c["protocol"].create_dataset("scene_json", data=new, dtype=h5py.string_dtype("utf-8", len(new)))
        c.attrs.modify("checksum", np.uint64(fnv(before, new)))


def run(args, cwd, limit_kb=None):
    cmd = [tissued, "run", "--quiet"] + args
    if limit_kb:  # the file-size limit, SIGXFSZ ignored: write() fails with EFBIG
        cmd = ["bash", "-c", "trap '' XFSZ; ulimit -f %d; exec \"$@\"" % limit_kb, "bash"] + cmd
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=300)


def ctl(server, *args):
    return subprocess.run([tissuectl, "--endpoint", server.control] + list(args), capture_output=True,
                          text=True, timeout=60)


def tmp_names(msg):
    """The message with the random part of an atomic write's temporary name masked."""
    return re.sub(r"\.[A-Za-z0-9]{8}\.tmp", ".XXXXXXXX.tmp", msg)


def ctl_line(method, msg):
    """tissuectl's error line for a failed METHOD: 'tissuectl: METHOD: MESSAGE (name, code)'."""
    return re.compile(r"tissuectl: %s: %s \(\w+, -?\d+\)\n" % (re.escape(method), re.escape(msg)))


def cli_message(r, name):
    """The library's message in a `tissued run` error line 'tissued run: NAME: MESSAGE'."""
    line = r.stderr.strip()
    prefix = "tissued run: %s: " % name
    check(line.startswith(prefix) and "\n" not in line, "not one line '%s...': %r" % (prefix, r.stderr))
    return line[len(prefix):]


SCENE = '{"tissue": {"cells": 16, "seed": 1, "prepare": {"time": 0.2, "relax_time": 0.1}}, ' \
        '"protocol": [{"for": {"steps": 20}}], "observe": {"every": 10}}'
ENS = SCENE.replace('"protocol"', '"ensemble": {"replicas": 2}, "protocol"')

with tempfile.TemporaryDirectory() as d:
    for name, text in (("s.json", SCENE), ("ens.json", ENS)):
        with open(os.path.join(d, name), "w") as f:
            f.write(text)

    # the scene stored in the checkpoint
    r = run(["s.json", "--checkpoint", "good.h5"], d)
    check(r.returncode == 0, "a good checkpoint: %s" % r.stderr)
    bad_scene = '{"tissue": {"cells": 2}}'
    with open(os.path.join(d, "bad.json"), "w") as f:
        f.write(bad_scene)
    shutil.copy(os.path.join(d, "good.h5"), os.path.join(d, "badscene.h5"))
    restore_scene(os.path.join(d, "badscene.h5"), bad_scene)
    as_file = cli_message(run(["bad.json"], d), "bad.json")
    r = run(["--restart", "badscene.h5"], d)
    print("restart with a bad stored scene: exit %d: %s" % (r.returncode, r.stderr.strip()))
    check(r.returncode == 2, "exit %d" % r.returncode)
    check(cli_message(r, "badscene.h5") == "the scene stored in the checkpoint: " + as_file,
          "got %r, want the prefix + %r" % (r.stderr, as_file))
    shutil.copy(os.path.join(d, "good.h5"), os.path.join(d, "same.h5"))
    with h5py.File(os.path.join(d, "good.h5"), "r") as f:
        restore_scene(os.path.join(d, "same.h5"), f["checkpoint/protocol/scene_json"][()].decode())
    r = run(["--restart", "same.h5"], d)
    check(r.returncode == 0, "the same scene rewritten (checksum redone) is refused: %s" % r.stderr)

    # the recorder's replica prefix: 2 replicas of 40000 cells, a frame every 5 steps, 24 MB
    big = ('{"tissue": {"cells": 40000, "prepare": {"time": 0, "relax_time": 0}}, "ensemble": {"replicas": 2},'
           ' "protocol": [{"for": {"steps": 20}}], "observe": {"every": 10, "snapshot_every": 5}}')
    with open(os.path.join(d, "big.json"), "w") as f:
        f.write(big)
    r = run(["big.json", "--out", "big.h5"], d, limit_kb=24000)
    print("recording past the file-size limit: exit %d: %s" % (r.returncode, r.stderr.strip()))
    check(r.returncode == 1, "exit %d" % r.returncode)
    check(r.stderr == "tissued run: write failed: replica 1: record: writing a snapshot to 'big.h5' failed\n",
          "got %r" % r.stderr)

    # the checkpoint reader's replica prefix
    r = run(["ens.json", "--checkpoint", "ens.h5"], d)
    check(r.returncode == 0, "an ensemble checkpoint: %s" % r.stderr)
    shutil.copy(os.path.join(d, "ens.h5"), os.path.join(d, "enscorrupt.h5"))
    with h5py.File(os.path.join(d, "enscorrupt.h5"), "r+") as f:
        a = f["checkpoint/replicas/1"].attrs
        a.modify("checksum", np.uint64(int(a["checksum"]) ^ 1))
    r = run(["--restart", "enscorrupt.h5"], d)
    print("restart, replica 1 corrupt: exit %d: %s" % (r.returncode, r.stderr.strip()))
    corrupt = cli_message(r, "enscorrupt.h5")
    check(re.fullmatch(r"checkpoint 'enscorrupt\.h5': .*replica 1: checksum mismatch: the file is corrupt",
                       corrupt) is not None, "message %r" % corrupt)

    # a checkpoint and a recording under a regular file (not a directory), from the CLI
    with open(os.path.join(d, "afile"), "w") as f:
        f.write("{}")
    lines = {}
    for what, args, lead in (("checkpoint", ["--checkpoint", "afile/c.h5"], "tissued run: write failed: "),
                             ("record", ["--out", "afile/r.h5"], "tissued run: invalid: ")):
        r = run(["s.json"] + args, d)
        print("%s under a file (run): exit %d: %s" % (what, r.returncode, r.stderr.strip()))
        check(r.stderr.startswith(lead + what + ": ") and r.stderr.endswith("\n") and r.stderr.count("\n") == 1,
              "%s: %r" % (what, r.stderr))
        lines[what] = tmp_names(r.stderr[len(lead):-1])

    # the same through the server and tissuectl (the data directory holds the same files)
    with tdharness.Server(scene=None, args=["--data-dir", d, "--paused"]) as srv:
        c = srv.client()
        e = c.error("restore", {"file": "enscorrupt.h5"})
        print("restore, replica 1 corrupt (server): %s" % e["message"])
        check(e["message"] == corrupt, "server %r, run %r" % (e["message"], corrupt))
        p = ctl(srv, "restore", "enscorrupt.h5")
        check(p.returncode == 1 and ctl_line("restore", corrupt).fullmatch(p.stderr),
              "tissuectl exit %d: %r" % (p.returncode, p.stderr))
        for method, params, ctl_args in (
                ("checkpoint", {"file": "afile/c.h5"}, ["checkpoint", "afile/c.h5"]),
                ("record", {"action": "start", "file": "afile/r.h5"}, ["record", "start", "afile/r.h5"])):
            e = c.error(method, params)
            print("%s under a file (server): %s" % (method, e["message"]))
            check(tmp_names(e["message"]) == lines[method], "%s: server %r, run %r" % (method, e["message"],
                                                                                       lines[method]))
            p = ctl(srv, *ctl_args)
            check(p.returncode == 1 and ctl_line(method, lines[method]).fullmatch(tmp_names(p.stderr)),
                  "tissuectl %s exit %d: %r" % (method, p.returncode, p.stderr))

finish()
