"""Test harness for the tissued server: start a real `tissued serve` on free
ports, talk JSON-RPC 2.0 over a DEALER socket, subscribe to streams, and
validate every request, reply and stream header against protocol/schemas.

Every Server is killed at exit (context manager + atexit), whatever happens.
"""
import atexit
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import jsonschema
import zmq

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
SCHEMA_DIR = os.path.join(ROOT, "protocol", "schemas")

# Every wait below is a bound on a condition, never a pause: a slower build (sanitizers,
# valgrind; tools/test sets TD_TIMEOUT_SCALE) widens the bounds, not the checks.
TIMEOUT_SCALE = float(os.environ.get("TD_TIMEOUT_SCALE", "1"))


def scaled(seconds):
    return seconds * TIMEOUT_SCALE


def wait_for(pred, timeout=5.0, what="condition"):
    """Poll pred() until it returns a true value (returned); TimeoutError after timeout
    (scaled) seconds."""
    deadline = time.time() + scaled(timeout)
    while True:
        v = pred()
        if v:
            return v
        if time.time() > deadline:
            raise TimeoutError("%s not met within %.1f s" % (what, scaled(timeout)))
        time.sleep(0.01)

# A 16-cell tissue, prepared briefly, running a never-ending stage.
SMALL_SCENE = {
    "name": "test16",
    "tissue": {"cells": 16, "seed": 3, "prepare": {"time": 0.5, "relax_time": 0.5}},
    "dynamics": {"v": 0.1, "shear_rate": 1e-3},
    "protocol": [{"for": {"time": 1e9}}],
    "observe": {"every": 100},
}


def tissued_binary():
    exe = os.environ.get("TISSUED")
    if exe:
        return exe
    for cand in ("build/src/cli/tissued", "build-server/src/cli/tissued"):
        p = os.path.join(ROOT, cand)
        if os.path.exists(p):
            return p
    raise RuntimeError("set TISSUED to the tissued executable")


# ---------------------------------------------------------------- schemas

class Schemas:
    def __init__(self):
        self.by_name = {}
        store = {}
        for dirpath, _, files in os.walk(SCHEMA_DIR):
            for f in files:
                if f.endswith(".json"):
                    path = os.path.join(dirpath, f)
                    with open(path) as fh:
                        s = json.load(fh)
                    rel = os.path.relpath(path, SCHEMA_DIR)
                    self.by_name[rel] = s
                    store[s["$id"]] = s
        self.store = store
        self.validators = {}
        for name, s in self.by_name.items():
            jsonschema.Draft202012Validator.check_schema(s)
            resolver = jsonschema.RefResolver.from_schema(s, store=store)
            self.validators[name] = jsonschema.Draft202012Validator(s, resolver=resolver)
        self.checked = {}

    def validate(self, name, doc):
        v = self.validators[name]
        errors = sorted(v.iter_errors(doc), key=lambda e: list(e.path))
        if errors:
            msg = "; ".join("%s at %s" % (e.message, list(e.absolute_path)) for e in errors[:3])
            raise AssertionError("%s does not validate: %s\ndoc: %s" % (name, msg, json.dumps(doc)[:2000]))
        self.checked[name] = self.checked.get(name, 0) + 1


SCHEMAS = Schemas()


def validate_reply(method, reply):
    """A reply is a result of `method` or an error."""
    if "error" in reply:
        SCHEMAS.validate("error.json", reply)
    else:
        SCHEMAS.validate("results/%s.json" % method, reply)


# ---------------------------------------------------------------- server

_live = []


@atexit.register
def _kill_all():
    for s in list(_live):
        s.kill()


class Server:
    def __init__(self, scene=None, scene_path=None, args=(), start=True):
        self.scene = SMALL_SCENE if (scene is None and scene_path is None) else scene
        self.scene_path = scene_path
        self.args = list(args)
        self.proc = None
        self.tmp = tempfile.mkdtemp(prefix="tdserver-")
        self.log_path = os.path.join(self.tmp, "server.log")
        self.ctx = zmq.Context()
        self.log_file = None
        self.control = self.stream = None
        if start:
            self.start()

    def start(self):
        path = self.scene_path
        if path is None:
            path = os.path.join(self.tmp, "scene.json")
            with open(path, "w") as f:
                json.dump(self.scene, f)
        cmd = [tissued_binary(), "serve", "--scene", path, "--control", "tcp://127.0.0.1:*",
               "--stream", "tcp://127.0.0.1:*"] + self.args
        self.log_file = open(self.log_path, "w")
        self.proc = subprocess.Popen(cmd, stdout=self.log_file, stderr=self.log_file)
        _live.append(self)
        deadline = time.time() + scaled(30)
        while time.time() < deadline:
            m = re.search(r"listening control=(\S+) stream=(\S+)", self.log())
            if m:
                self.control, self.stream = m.group(1), m.group(2)
                return self
            if self.proc.poll() is not None:
                break
            time.sleep(0.02)
        self.kill()
        raise RuntimeError("server did not start:\n" + self.log())

    def log(self):
        with open(self.log_path) as f:
            return f.read()

    def client(self, **kw):
        return Client(self, **kw)

    def subscriber(self, *topics, **kw):
        return Subscriber(self, topics, **kw)

    def alive(self):
        return self.proc is not None and self.proc.poll() is None

    def wait(self, timeout):
        return self.proc.wait(scaled(timeout))

    def kill(self):
        """SIGTERM (a clean exit, so leak checkers can report), then SIGKILL if it lingers."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            # scaled: under a sanitizer on a loaded machine a big tissue's exit (and even its
            # teardown after SIGKILL) took more than 3 + 5 s (server_stream_reset, ASan)
            try:
                self.proc.wait(scaled(3))
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(scaled(5))
        if self in _live:
            _live.remove(self)
        self.ctx.destroy(linger=0)
        if self.log_file:
            self.log_file.close()
            self.log_file = None
        shutil.rmtree(self.tmp, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, et, ev, tb):
        if et is not None:
            sys.stderr.write("---- server log ----\n" + self.log()[-6000:] + "\n")
        self.kill()
        return False


class Client:
    def __init__(self, server, kind=zmq.DEALER):
        self.sock = server.ctx.socket(kind)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.connect(server.control)
        self.next_id = 1

    def send_raw(self, data):
        if isinstance(data, str):
            data = data.encode()
        self.sock.send(data)

    def recv_json(self, timeout=5.0):
        if not self.sock.poll(int(scaled(timeout) * 1000)):
            raise TimeoutError("no reply within %.1f s" % timeout)
        frames = self.sock.recv_multipart()
        return json.loads(frames[-1])

    def no_reply(self, timeout=0.3):
        return not self.sock.poll(int(timeout * 1000))

    def request(self, method, params=None, id=None):
        if id is None:
            id = self.next_id
            self.next_id += 1
        req = {"jsonrpc": "2.0", "id": id, "method": method}
        if params is not None:
            req["params"] = params
        return req

    def call(self, method, params=None, timeout=5.0, validate_request=True):
        """Send a request, return the reply (validated against the schemas)."""
        req = self.request(method, params)
        if validate_request:
            SCHEMAS.validate("request.json", req)
            if os.path.exists(os.path.join(SCHEMA_DIR, "requests", method + ".json")):
                SCHEMAS.validate("requests/%s.json" % method, req)
        self.send_raw(json.dumps(req))
        rep = self.recv_json(timeout)
        assert rep.get("id") == req["id"], (req, rep)
        if os.path.exists(os.path.join(SCHEMA_DIR, "results", method + ".json")):
            validate_reply(method, rep)
        else:
            if "error" in rep:
                SCHEMAS.validate("error.json", rep)
        return rep

    def ok(self, method, params=None, **kw):
        rep = self.call(method, params, **kw)
        assert "result" in rep, "%s failed: %s" % (method, rep)
        return rep["result"]

    def error(self, method, params=None, code=None, **kw):
        rep = self.call(method, params, validate_request=False, **kw)
        assert "error" in rep, "%s should have failed: %s" % (method, rep)
        if code is not None:
            assert rep["error"]["code"] == code, "expected %d, got %s" % (code, rep)
        return rep["error"]


def stream_schema(topic):
    """The schema of a stream message: streams/<topic>.json; a batch stream's topic frame is
    its subscription, batch:<interval>ms:<keep>x."""
    return "streams/%s.json" % topic.split(":")[0]


class Subscriber:
    def __init__(self, server, topics, rcvhwm=None):
        self.sock = server.ctx.socket(zmq.SUB)
        self.sock.setsockopt(zmq.LINGER, 0)
        if rcvhwm is not None:
            self.sock.setsockopt(zmq.RCVHWM, rcvhwm)
        self.sock.connect(server.stream)
        for t in topics:
            self.sock.setsockopt(zmq.SUBSCRIBE, t.encode())

    def recv(self, timeout=5.0):
        """(topic, header, binary frames), header validated against its schema."""
        if not self.sock.poll(int(scaled(timeout) * 1000)):
            raise TimeoutError("no stream message within %.1f s" % scaled(timeout))
        frames = self.sock.recv_multipart()
        topic = frames[0].decode()
        header = json.loads(frames[1])
        SCHEMAS.validate(stream_schema(topic), header)
        assert header["topic"] == topic
        return topic, header, frames[2:]

    def recv_until(self, pred, timeout=10.0):
        deadline = time.time() + scaled(timeout)
        while True:
            left = deadline - time.time()
            if left <= 0:
                raise TimeoutError("condition not met on the stream")
            msg = self.recv(left / TIMEOUT_SCALE)
            if pred(*msg):
                return msg

    def close(self):
        self.sock.close(0)


def wait_subscribed(client, topic, n=1, timeout=5.0):
    """Wait until the server counts n subscribers on topic (subscriptions travel asynchronously)."""
    deadline = time.time() + scaled(timeout)
    while time.time() < deadline:
        st = client.ok("status")
        if st["subscribers"][topic] >= n:
            return st
        time.sleep(0.02)
    raise TimeoutError("server never saw %d subscriber(s) on %s" % (n, topic))


def start_fails(args, expect, scene=None):
    """`tissued serve --scene S ARGS` exits 2 at start, saying `expect` on stderr (returned)."""
    d = tempfile.mkdtemp(prefix="tdstart-")
    try:
        path = os.path.join(d, "scene.json")
        with open(path, "w") as f:
            json.dump(SMALL_SCENE if scene is None else scene, f)
        cmd = [tissued_binary(), "serve", "--scene", path] + args
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=scaled(60))
        assert out.returncode == 2, (args, out.returncode, out.stderr)
        assert expect in out.stderr, (expect, out.stderr)
        return out.stderr
    finally:
        shutil.rmtree(d, ignore_errors=True)


def run_tests(tests):
    """Run test functions in order; print a summary; exit non-zero on any failure."""
    failed = 0
    for t in tests:
        t0 = time.time()
        try:
            t()
            print("ok   %-40s %.2fs" % (t.__name__, time.time() - t0), flush=True)
        except Exception:
            failed += 1
            import traceback
            print("FAIL %s" % t.__name__, flush=True)
            traceback.print_exc()
    print("schema validations: " + ", ".join("%s x%d" % kv for kv in sorted(SCHEMAS.checked.items())))
    sys.exit(1 if failed else 0)
