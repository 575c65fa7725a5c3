"""CURVE keys and roles (issue 13), against a real `tissued serve`.

Keys made by `tissued keygen` and by pyzmq's zmq.auth.create_certificates work
with each other; with --curve-secret an unlisted key and a plaintext client get
nothing (and the refusal is logged with the public key, never a secret); an
observer reads and subscribes but cannot steer (-32007, logged); a controller
does everything; a non-loopback endpoint without keys, a secret file open to
others and malformed key files stop the server at start with exit 2.
"""
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time

import zmq
import zmq.auth

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402

sys.path.insert(0, os.path.join(h.ROOT, "clients", "python"))
import tissued_client as tc  # noqa: E402

FORBIDDEN = -32007


def keygen(dirpath, name):
    out = subprocess.run([h.tissued_binary(), "keygen", os.path.join(dirpath, name)],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    return os.path.join(dirpath, name + ".key"), os.path.join(dirpath, name + ".key_secret")


class Keys:
    """A server key pair, controller/observer/stranger client keys, made by both tools."""

    def __init__(self):
        self.dir = tempfile.mkdtemp(prefix="tdkeys-")
        for sub in ("controllers", "observers", "own"):
            os.mkdir(os.path.join(self.dir, sub))
        own = os.path.join(self.dir, "own")
        # the server's pair from pyzmq, the clients' from tissued keygen and pyzmq
        self.server_pub, self.server_sec = zmq.auth.create_certificates(own, "server")
        self.ctl_pub, self.ctl_sec = keygen(own, "alice")
        self.obs_pub, self.obs_sec = zmq.auth.create_certificates(own, "bob")
        self.str_pub, self.str_sec = keygen(own, "mallory")
        for sec in (self.server_sec, self.obs_sec):
            os.chmod(sec, 0o600)  # pyzmq leaves the mode to the umask
        shutil.copy(self.ctl_pub, os.path.join(self.dir, "controllers"))
        shutil.copy(self.obs_pub, os.path.join(self.dir, "observers"))

    def args(self):
        return ["--curve-secret", self.server_sec,
                "--controllers", os.path.join(self.dir, "controllers"),
                "--observers", os.path.join(self.dir, "observers")]

    def close(self):
        shutil.rmtree(self.dir, ignore_errors=True)


def curve_socket(server, kind, secret_file, server_pub):
    pub, sec = zmq.auth.load_certificate(secret_file)
    spub, _ = zmq.auth.load_certificate(server_pub)
    s = server.ctx.socket(kind)
    s.setsockopt(zmq.LINGER, 0)
    s.curve_publickey, s.curve_secretkey, s.curve_serverkey = pub, sec, spub
    return s


def rpc(sock, method, params=None, id=1, timeout=5.0):
    req = {"jsonrpc": "2.0", "id": id, "method": method}
    if params is not None:
        req["params"] = params
    sock.send(json.dumps(req).encode())
    if not sock.poll(int(timeout * 1000)):
        return None
    return json.loads(sock.recv_multipart()[-1])


def wait_log(server, pattern, timeout=10.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        m = re.search(pattern, server.log())
        if m:
            return m
        time.sleep(0.05)
    raise AssertionError("log never matched %r:\n%s" % (pattern, server.log()[-3000:]))


def test_keygen_format_both_ways():
    d = tempfile.mkdtemp(prefix="tdkeygen-")
    try:
        pub, sec = keygen(d, "k")
        assert os.stat(sec).st_mode & 0o777 == 0o600
        p1, s1 = zmq.auth.load_certificate(sec)
        p2, s2 = zmq.auth.load_certificate(pub)
        assert p1 == p2 and s2 is None and len(p1) == 40 and len(s1) == 40
        assert zmq.curve_public(s1) == p1  # the pair belongs together
        again = subprocess.run([h.tissued_binary(), "keygen", os.path.join(d, "k")],
                               capture_output=True, text=True, timeout=30)
        assert again.returncode != 0 and "exists" in again.stderr  # never overwritten
        assert zmq.auth.load_certificate(sec) == (p1, s1)
    finally:
        shutil.rmtree(d, ignore_errors=True)


def test_roles():
    keys = Keys()
    try:
        with h.Server(args=keys.args()) as s:
            wait_log(s, r"CURVE on: server key \S+, 1 controller key\(s\), 1 observer key\(s\)")
            ctl = curve_socket(s, zmq.DEALER, keys.ctl_sec, keys.server_pub)
            ctl.connect(s.control)
            obs = curve_socket(s, zmq.DEALER, keys.obs_sec, keys.server_pub)
            obs.connect(s.control)
            # a controller does everything
            r = rpc(ctl, "status")
            assert r and "result" in r, r
            h.validate_reply("status", r)
            r = rpc(ctl, "set", {"v": 0.2}, id=2)
            assert r and "result" in r, r
            r = rpc(ctl, "pause", id=3)
            assert r and "result" in r, r
            wait_log(s, r"command set from controller:alice")
            # an observer reads...
            for i, (m, p) in enumerate([("hello", None), ("help", None), ("status", None),
                                        ("get", {"names": ["v"]}), ("snapshot", {"arrays": False})]):
                r = rpc(obs, m, p, id=10 + i)
                assert r and "result" in r, (m, r)
                h.validate_reply(m, r)
            assert rpc(obs, "get", {"names": ["v"]}, id=20)["result"]["params"]["v"] == 0.2
            # what an observer may read names no scene, data directory or key path
            seen = json.dumps([rpc(obs, m, id=21) for m in ("hello", "help", "status", "snapshot")])
            for path in (keys.dir, s.tmp, os.getcwd(), os.path.realpath(os.getcwd())):
                assert path not in seen, path
            # ...but never steers: each refusal is -32007, documented, and logged
            for i, (m, p) in enumerate([("set", {"v": 0.5}), ("resume", None), ("shutdown", None),
                                        ("reset", None), ("record", {"action": "status"}),
                                        ("checkpoint", {"file": "x.h5"}), ("stream", None)]):
                r = rpc(obs, m, p, id=30 + i)
                assert r and r.get("error", {}).get("code") == FORBIDDEN, (m, r)
                h.SCHEMAS.validate("error.json", r)
            batch = [{"jsonrpc": "2.0", "id": 50, "method": "status"},
                     {"jsonrpc": "2.0", "id": 51, "method": "set", "params": {"v": 0.9}}]
            obs.send(json.dumps(batch).encode())
            assert obs.poll(5000)
            reps = {x["id"]: x for x in json.loads(obs.recv_multipart()[-1])}
            assert "result" in reps[50] and reps[51]["error"]["code"] == FORBIDDEN
            wait_log(s, r"WARN\s+set refused: observer:bob is an observer")
            assert rpc(ctl, "get", {"names": ["v"]}, id=60)["result"]["params"]["v"] == 0.2
            assert s.alive()
            # both may subscribe (the stream socket is CURVE too)
            for sec in (keys.obs_sec, keys.ctl_sec):
                sub = curve_socket(s, zmq.SUB, sec, keys.server_pub)
                sub.setsockopt(zmq.SUBSCRIBE, b"stress")
                sub.connect(s.stream)
                deadline = time.time() + 10
                while not sub.poll(100):
                    assert time.time() < deadline, "no stress message for a CURVE subscriber"
                    rpc(ctl, "step", {"n": 100}, id=70)
                frames = sub.recv_multipart()
                assert frames[0] == b"stress"
                sub.close(0)
            ctl.close(0)
            obs.close(0)
    finally:
        keys.close()


def test_strangers_get_nothing():
    keys = Keys()
    try:
        with h.Server(args=keys.args()) as s:
            stranger = curve_socket(s, zmq.DEALER, keys.str_sec, keys.server_pub)
            stranger.connect(s.control)
            assert rpc(stranger, "status", timeout=1.0) is None
            str_pub = zmq.auth.load_certificate(keys.str_pub)[0].decode()
            wait_log(s, r"refused a connection from \S+: key not authorized \(public key %s\)"
                     % re.escape(str_pub))
            plain = s.ctx.socket(zmq.DEALER)
            plain.setsockopt(zmq.LINGER, 0)
            plain.connect(s.control)
            assert rpc(plain, "status", timeout=1.0) is None
            plain_sub = s.ctx.socket(zmq.SUB)
            plain_sub.setsockopt(zmq.LINGER, 0)
            plain_sub.setsockopt(zmq.SUBSCRIBE, b"")
            plain_sub.connect(s.stream)
            # a client with the right server key but the server's own key as its key: refused
            ctl = curve_socket(s, zmq.DEALER, keys.ctl_sec, keys.server_pub)
            ctl.connect(s.control)
            assert "result" in rpc(ctl, "resume")
            r = rpc(ctl, "status", id=2)
            assert r["result"]["subscribers"]["stress"] == 0  # the plaintext SUB never got in
            assert not plain_sub.poll(300)
            log = s.log()
            for f in (keys.server_sec, keys.ctl_sec, keys.obs_sec, keys.str_sec):
                secret = zmq.auth.load_certificate(f)[1].decode()
                assert secret not in log, "a secret key reached the log"
            for sock in (stranger, plain, plain_sub, ctl):
                sock.close(0)
    finally:
        keys.close()


def test_python_client_keys():
    keys = Keys()
    try:
        with h.Server(args=keys.args()) as s:
            with tc.Client(s.control, s.stream, timeout=5, server_key=keys.server_pub,
                           client_key=keys.ctl_sec) as ctl:
                ctl.set(v=0.3)
                assert ctl.get()["params"]["v"] == 0.3
            # the environment variables, and subscriptions through the same keys
            os.environ["TISSUED_SERVER_KEY"] = keys.server_pub
            os.environ["TISSUED_KEY"] = keys.obs_sec
            try:
                with tc.Client(s.control, s.stream, timeout=5) as obs:
                    assert obs.status()["params"]["v"] == 0.3
                    try:
                        obs.set(v=0.9)
                        raise AssertionError("an observer could set")
                    except tc.Forbidden as e:
                        assert e.code == FORBIDDEN
                    with obs.subscribe("stress", timeout=10) as sub:
                        with tc.Client(s.control, s.stream, timeout=5, server_key=keys.server_pub,
                                       client_key=keys.ctl_sec) as ctl:
                            ctl.resume()
                            msg = next(iter(sub))
                        assert "sxy" in msg
            finally:
                del os.environ["TISSUED_SERVER_KEY"], os.environ["TISSUED_KEY"]
            try:
                tc.Client(s.control, server_key=keys.server_pub)
                raise AssertionError("a server key without a client key was accepted")
            except ValueError as e:
                assert "TISSUED_KEY" in str(e)
            with tc.Client(s.control, timeout=1, server_key=keys.server_pub,
                           client_key=keys.str_sec) as stranger:
                try:
                    stranger.status()
                    raise AssertionError("an unlisted key got an answer")
                except tc.Timeout:
                    pass
            # a secret key file others may read is refused before any connection, as the
            # server refuses its own: with its path and the fix in the message
            loose = os.path.join(keys.dir, "own", "loose.key_secret")
            shutil.copy(keys.ctl_sec, loose)
            for mode in (0o644, 0o640, 0o604):
                os.chmod(loose, mode)
                for how in ("argument", "environment"):
                    try:
                        if how == "argument":
                            tc.Client(s.control, server_key=keys.server_pub, client_key=loose)
                        else:
                            os.environ["TISSUED_SERVER_KEY"], os.environ["TISSUED_KEY"] = keys.server_pub, loose
                            try:
                                tc.Client(s.control)
                            finally:
                                del os.environ["TISSUED_SERVER_KEY"], os.environ["TISSUED_KEY"]
                        raise AssertionError("a secret key of mode %o was accepted (%s)" % (mode, how))
                    except PermissionError as e:
                        assert loose in str(e) and "chmod 600" in str(e) and "%04o" % mode in str(e), e
            os.chmod(loose, 0o400)  # owner-only, read-only: fine
            with tc.Client(s.control, timeout=5, server_key=keys.server_pub, client_key=loose) as ok:
                assert ok.get()["params"]["v"] == 0.3
    finally:
        keys.close()


def test_tissuectl_keys():
    ctl_exe = os.environ.get("TISSUECTL") or os.path.join(
        os.path.dirname(os.path.dirname(os.path.dirname(h.tissued_binary()))), "clients", "tissuectl")
    keys = Keys()
    try:
        with h.Server(args=keys.args()) as s:
            def run(args, env=None):
                e = dict(os.environ)
                e.pop("TISSUED_SERVER_KEY", None)
                e.pop("TISSUED_KEY", None)
                e.update(env or {})
                return subprocess.run([ctl_exe, "-e", s.control, "--timeout", "2"] + args,
                                      capture_output=True, text=True, timeout=30, env=e)
            with_keys = ["--server-key", keys.server_pub, "--key", keys.ctl_sec]
            r = run(with_keys + ["set", "v=0.25"])
            assert r.returncode == 0, r.stderr
            r = run(["get", "v"], env={"TISSUED_SERVER_KEY": keys.server_pub,
                                       "TISSUED_KEY": keys.obs_sec})
            assert r.returncode == 0 and "0.25" in r.stdout, (r.stdout, r.stderr)
            r = run(["pause"], env={"TISSUED_SERVER_KEY": keys.server_pub, "TISSUED_KEY": keys.obs_sec})
            assert r.returncode == 1 and "forbidden" in r.stderr, (r.returncode, r.stderr)
            r = run(["status"])  # plaintext: no answer (exit 3)
            assert r.returncode == 3, (r.returncode, r.stderr)
            r = run(["--server-key", keys.server_pub, "--key", keys.server_pub, "status"])
            assert r.returncode == 2 and "secret-key" in r.stderr, r.stderr
            r = run(["--server-key", keys.server_pub, "status"])
            assert r.returncode == 2 and "--key" in r.stderr, r.stderr
    finally:
        keys.close()


def test_refused_at_start():
    loop = ["--stream", "tcp://127.0.0.1:*"]
    err = h.start_fails(["--control", "tcp://0.0.0.0:*"] + loop, "without CURVE")
    # the whole message, word for word (it is the user's only guide to making keys)
    assert err == ("tissued serve: refusing tcp://0.0.0.0:* without CURVE (anyone reaching it "
                   "could steer this server): make keys with tissued keygen server and tissued "
                   "keygen NAME, put NAME.key in DIR, start with --curve-secret "
                   "server.key_secret --controllers DIR; or keep loopback and use an SSH tunnel; "
                   "--insecure overrides\n"), err
    h.start_fails(["--control", "tcp://*:*"] + loop, "without CURVE")
    h.start_fails(["--control", "tcp://127.0.0.1:*", "--stream", "tcp://192.0.2.1:*"], "without CURVE")
    keys = Keys()
    try:
        ctl_dir = os.path.join(keys.dir, "controllers")
        ep = ["--control", "tcp://127.0.0.1:*"] + loop
        os.chmod(keys.server_sec, 0o644)
        h.start_fails(ep + keys.args(), "chmod 600")
        os.chmod(keys.server_sec, 0o600)
        h.start_fails(ep + ["--curve-secret", keys.server_pub, "--controllers", ctl_dir],
                    "no valid secret-key")
        h.start_fails(ep + ["--curve-secret", keys.server_sec], "--controllers")
        h.start_fails(ep + ["--observers", ctl_dir],
                      "tissued serve: --observers goes with --curve-secret and --controllers\n")
        bad = os.path.join(ctl_dir, "broken.key")
        with open(bad, "w") as f:
            f.write('curve\n    public-key = "not a z85 key"\n')
        h.start_fails(ep + keys.args(), "broken.key")
        os.unlink(bad)
        with open(keys.server_sec) as f:
            text = f.read()
        mixed = os.path.join(keys.dir, "mixed.key_secret")
        other_pub = zmq.auth.load_certificate(keys.ctl_pub)[0].decode()
        with open(mixed, "w") as f:
            f.write(re.sub(r'public-key = "[^"]*"', 'public-key = "%s"' % other_pub, text))
        os.chmod(mixed, 0o600)
        h.start_fails(ep + ["--curve-secret", mixed, "--controllers", ctl_dir], "does not belong")
    finally:
        keys.close()


def have_ipv6_loopback():
    try:
        with socket.socket(socket.AF_INET6, socket.SOCK_STREAM) as t:
            t.bind(("::1", 0))
        return True
    except OSError:
        return False


def test_ipv6_endpoint():
    s = h.Server(start=False, args=[])
    s.args = ["--control", "tcp://[::1]:*", "--stream", "tcp://[::1]:*"]
    try:
        s.start()
        c = s.ctx.socket(zmq.DEALER)
        c.setsockopt(zmq.LINGER, 0)
        c.setsockopt(zmq.IPV6, 1)
        assert s.control.startswith("tcp://[::1]:"), s.control
        c.connect(s.control)
        r = rpc(c, "hello")
        assert r and r["result"]["endpoints"]["control"] == s.control, r
        assert r["result"]["endpoints"]["stream"] == s.stream, r
        rpc(c, "stream", {"topic": "stress", "every_steps": 1}, id=2)
        c.close(0)
        sub = s.ctx.socket(zmq.SUB)  # the stream socket serves over IPv6 too
        sub.setsockopt(zmq.LINGER, 0)
        sub.setsockopt(zmq.IPV6, 1)
        sub.setsockopt(zmq.SUBSCRIBE, b"stress")
        sub.connect(s.stream)
        assert sub.poll(int(h.scaled(10) * 1000)), "no stress message over IPv6"
        assert sub.recv_multipart()[0] == b"stress"
        sub.close(0)
    finally:
        s.kill()


if __name__ == "__main__":
    if sys.argv[1:] == ["ipv6"]:  # its own meson test: a machine without ::1 is a counted SKIP
        if not have_ipv6_loopback():
            print("this machine has no IPv6 loopback (::1): skipped")
            sys.exit(77)
        h.run_tests([test_ipv6_endpoint])
    h.run_tests([test_keygen_format_both_ways, test_roles, test_strangers_get_nothing,
                 test_python_client_keys, test_tissuectl_keys, test_refused_at_start])
