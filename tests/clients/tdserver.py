"""Start a real `tissued serve` for the client tests and always stop it.

    with Server(tissued, cells=16) as srv:
        srv.control, srv.stream    # the endpoints it bound (free ports, 127.0.0.1)

The server binds tcp://127.0.0.1:* (a free port chosen by the kernel, so no
race between tests) and logs the endpoints it bound; we read them from its
log. The process is killed in __exit__ whatever happened.
"""
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
from tissued_client.local import LocalServer  # noqa: E402
from tissued_client.local import find_tissued as _find_tissued  # noqa: E402


def run_script(name, *args, timeout=120, cwd=None):
    """Run clients/NAME with the Debian python, Agg backend and no display; a CompletedProcess."""
    import subprocess
    env = dict(os.environ, MPLBACKEND="Agg", TISSUED=find_tissued())
    env.pop("DISPLAY", None)
    return subprocess.run(["/usr/bin/python3", os.path.join(ROOT, "clients", name)] + [str(a) for a in args],
                          capture_output=True, text=True, timeout=timeout, env=env, cwd=cwd)


def find_tissued():
    """$TISSUED (meson sets it), else the source tree's build dirs."""
    return _find_tissued(None)


def small_scene(cells=16, seed=3, shear_rate=1e-3, v=0.12, every=10, snapshot_every=0, steps=10**9,
                p0=3.9):
    return {"name": "client-test",
            "tissue": {"cells": cells, "seed": seed, "p0": p0,
                       "prepare": {"time": 0, "relax_time": 0}},
            "dynamics": {"shear_rate": shear_rate, "v": v},
            "protocol": [{"for": {"steps": steps}}],
            "observe": {"every": every, "snapshot_every": snapshot_every}}


class Server(LocalServer):
    """The library's LocalServer with the tests' small default scene; its data dir is its
    private directory (srv.dir)."""

    def __init__(self, tissued=None, scene=None, paused=False, extra_args=(), **scene_kw):
        super().__init__(scene=scene if scene is not None else small_scene(**scene_kw),
                         tissued=tissued, paused=paused, extra_args=extra_args)

    def start(self, timeout=20):
        return super().start(timeout)
