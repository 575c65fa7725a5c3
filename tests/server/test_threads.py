"""tissued serve --threads (issue 12): bad values are refused at start (exit 2, the flag
named), a server on 2 threads steps and resets, and a reset scene whose "threads" key is
bad is refused with the key named, leaving the tissue as it was."""
import json
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402


def test_bad_flag():
    with tempfile.TemporaryDirectory() as d:
        scene = os.path.join(d, "scene.json")
        with open(scene, "w") as f:
            json.dump(h.SMALL_SCENE, f)
        for bad in ["0", "-2", "257", "many", "1.5"]:
            out = subprocess.run([h.tissued_binary(), "serve", "--scene", scene, "--threads", bad,
                                  "--control", "tcp://127.0.0.1:*", "--stream", "tcp://127.0.0.1:*"],
                                 capture_output=True, text=True, timeout=60)
            assert out.returncode == 2, (bad, out.returncode, out.stderr)
            assert "--threads: must be an integer in [1, 256]" in out.stderr, out.stderr


def test_two_threads():
    with h.Server(args=["--threads", "2", "--paused"]) as s:
        c = s.client()
        r = c.ok("step", {"n": 50, "wait": True})
        assert r["step"] == 50, r
        bad = dict(h.SMALL_SCENE, threads=0)
        e = c.error("reset", {"scene": bad})
        assert "threads: must be an integer in [1, 256] (got 0)" in e["message"], e
        assert c.ok("status")["step"] == 50
        c.ok("reset", {"scene": dict(h.SMALL_SCENE, threads=3)})
        assert c.ok("status")["step"] == 0


if __name__ == "__main__":
    h.run_tests([test_bad_flag, test_two_threads])
