"""Find the tissued executable, start a private `tissued serve`, run `tissued run`.

LocalServer starts a server bound to free 127.0.0.1 ports (the kernel picks
them: no race) with a given scene, reads the endpoints it bound from its log
and always stops it on exit:

    with LocalServer(scene={"tissue": {"cells": 36}}) as srv, Client(srv.control) as c:
        ...
"""
import json
import os
import re
import shutil
import subprocess
import tempfile
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(_HERE)))  # the repository, from the source tree


def find_tissued(explicit=None):
    """The tissued executable: explicit, $TISSUED, the source tree's build dirs, then PATH."""
    if explicit:
        return explicit
    env = os.environ.get("TISSUED")
    if env:
        return env
    for b in ("build", "build-clients", "build-test"):
        p = os.path.join(_ROOT, b, "src", "cli", "tissued")
        if os.access(p, os.X_OK):
            return p
    p = shutil.which("tissued")
    if p:
        return p
    raise FileNotFoundError("tissued not found: build it (ninja -C build) or pass --tissued PATH / set TISSUED")


class LocalServer:
    """A private `tissued serve` on free 127.0.0.1 ports; .control and .stream are its endpoints."""

    def __init__(self, scene=None, tissued=None, paused=False, log_level="info", extra_args=()):
        # The endpoints are read from the server's info-level "listening" line, so the
        # log cannot be quieter than info; "debug" adds the server's debug lines.
        if log_level not in ("info", "debug"):
            raise ValueError("LocalServer log_level must be 'info' or 'debug' (got %r): the "
                             "endpoints are read from the server's info-level log" % (log_level,))
        self.tissued = find_tissued(tissued)
        self.scene = scene if scene is not None else {}
        self.paused = paused
        self.extra_args = list(extra_args)  # more `tissued serve` options
        self.log_level = log_level
        self.proc = None
        self.control = self.stream = None
        self.dir = None

    def start(self, timeout=60):
        self.dir = tempfile.mkdtemp(prefix="tissued-local-")
        scene_path = self.scene_path = os.path.join(self.dir, "scene.json")
        with open(scene_path, "w") as f:
            json.dump(self.scene, f)
        self.log_path = os.path.join(self.dir, "server.log")
        self._log = open(self.log_path, "w")
        args = [self.tissued, "serve", "--scene", scene_path, "--control", "tcp://127.0.0.1:*",
                "--stream", "tcp://127.0.0.1:*", "--log-level", self.log_level,
                "--data-dir", self.dir]
        if self.paused:
            args.append("--paused")
        args += self.extra_args
        self.proc = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT, cwd=self.dir)
        pat = re.compile(r"listening control=(\S+) stream=(\S+)")
        t0 = time.time()
        while time.time() - t0 < timeout:
            m = pat.search(self.log())
            if m:
                self.control, self.stream = m.group(1), m.group(2)
                return self
            if self.proc.poll() is not None:
                raise RuntimeError("tissued serve exited %d: %s" % (self.proc.returncode, self.log().strip()))
            time.sleep(0.02)
        self.stop()
        raise RuntimeError("tissued serve did not start within %g s" % timeout)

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
        if self.dir:
            shutil.rmtree(self.dir, ignore_errors=True)
            self.dir = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def run_scene(scene, tissued=None, timeout=None):
    """Run a scene with the headless `tissued run -` and return its samples (list of dicts).

    Raises RuntimeError with tissued's message when the run fails (exit 2: bad
    scene, 3: numerical instability).
    """
    exe = find_tissued(tissued)
    p = subprocess.run([exe, "run", "--quiet", "-"], input=json.dumps(scene), capture_output=True,
                       text=True, timeout=timeout)
    if p.returncode != 0:
        raise RuntimeError("tissued run exited %d: %s" % (p.returncode, p.stderr.strip()))
    return [json.loads(line) for line in p.stdout.splitlines() if line.strip()]
