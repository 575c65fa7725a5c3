"""Start a real `tissued serve` for the client tests and always stop it.

    with Server(tissued, cells=16) as srv:
        srv.control, srv.stream    # the endpoints it bound (free ports, 127.0.0.1)

The server binds tcp://127.0.0.1:* (a free port chosen by the kernel, so no
race between tests) and logs the endpoints it bound; we read them from its
log. The process is killed in __exit__ whatever happened.
"""
import json
import os
import re
import shutil
import subprocess
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))


def find_tissued():
    exe = os.environ.get("TISSUED")
    if exe:
        return exe
    for b in ("build-clients", "build", "build-test"):
        p = os.path.join(ROOT, b, "src", "cli", "tissued")
        if os.access(p, os.X_OK):
            return p
    raise RuntimeError("tissued not found: set TISSUED=path")


def small_scene(cells=16, seed=3, shear_rate=1e-3, v=0.12, every=10, snapshot_every=0, steps=10**9,
                p0=3.9):
    return {"name": "client-test",
            "tissue": {"cells": cells, "seed": seed, "p0": p0,
                       "prepare": {"time": 0, "relax_time": 0}},
            "dynamics": {"shear_rate": shear_rate, "v": v},
            "protocol": [{"for": {"steps": steps}}],
            "observe": {"every": every, "snapshot_every": snapshot_every}}


class Server:
    def __init__(self, tissued=None, scene=None, paused=False, extra_args=(), **scene_kw):
        self.tissued = tissued or find_tissued()
        self.scene = scene if scene is not None else small_scene(**scene_kw)
        self.paused = paused
        self.extra_args = list(extra_args)
        self.proc = None
        self.control = self.stream = None
        self.dir = tempfile.mkdtemp(prefix="tdcl-")

    def start(self, timeout=20):
        self.scene_path = os.path.join(self.dir, "scene.json")
        with open(self.scene_path, "w") as f:
            json.dump(self.scene, f)
        self.log_path = os.path.join(self.dir, "server.log")
        self._log = open(self.log_path, "w")
        args = [self.tissued, "serve", "--scene", self.scene_path,
                "--control", "tcp://127.0.0.1:*", "--stream", "tcp://127.0.0.1:*",
                "--data-dir", self.dir]
        if self.paused:
            args.append("--paused")
        args += self.extra_args
        self.proc = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT, cwd=self.dir)
        t0 = time.time()
        pat = re.compile(r"listening control=(\S+) stream=(\S+)")
        while time.time() - t0 < timeout:
            with open(self.log_path) as f:
                m = pat.search(f.read())
            if m:
                self.control, self.stream = m.group(1), m.group(2)
                return self
            if self.proc.poll() is not None:
                raise RuntimeError("tissued serve exited %d:\n%s" % (self.proc.returncode, self.log()))
            time.sleep(0.02)
        self.stop()
        raise RuntimeError("tissued serve did not start:\n" + self.log())

    def log(self):
        try:
            with open(self.log_path) as f:
                return f.read()
        except OSError:
            return ""

    def stop(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if getattr(self, "_log", None):
            self._log.close()
            self._log = None
        if self.dir and os.path.isdir(self.dir):
            shutil.rmtree(self.dir, ignore_errors=True)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
