"""A bad key file's message reaches the user whole, word for word, through each program
that reads keys (they share keys.c's td_cert_load / td_keyring_load, whose errors are
td_error values): tissuectl (exit 2, before any connection), `tissued keygen` (exit 1) and
`tissued serve` at start (exit 2). Each message names the file and what is wrong with it,
also when the file's name is long (250 bytes).
"""
import os
import shutil
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402

NOT_A_CERT = "no valid public-key = \"<40 Z85 characters>\" line (not a ZeroMQ certificate)"


def tissuectl():
    return os.environ.get("TISSUECTL") or os.path.join(
        os.path.dirname(os.path.dirname(os.path.dirname(h.tissued_binary()))), "clients", "tissuectl")


def run(cmd):
    env = {k: v for k, v in os.environ.items() if k not in ("TISSUED_SERVER_KEY", "TISSUED_KEY")}
    return subprocess.run(cmd, capture_output=True, text=True, timeout=h.scaled(30), env=env)


def keygen(d, name):
    r = run([h.tissued_binary(), "keygen", os.path.join(d, name)])
    assert r.returncode == 0, r.stderr
    return os.path.join(d, name + ".key"), os.path.join(d, name + ".key_secret")


def test_messages():
    d = tempfile.mkdtemp(prefix="tdkeyerr-")
    try:
        srv_pub, srv_sec = keygen(d, "server")
        _, alice_sec = keygen(d, "alice")
        bad = os.path.join(d, "bad.key")
        with open(bad, "w") as f:
            f.write('curve\n    public-key = "not a z85 key"\n')

        def ctl(server_key, key, rc=2):
            r = run([tissuectl(), "-e", "tcp://127.0.0.1:9", "--timeout", "1", "--server-key", server_key,
                     "--key", key, "status"])
            assert r.returncode == rc, (r.returncode, r.stderr)
            return r.stderr
        missing = os.path.join(d, "missing.key")
        cases = [
            ((missing, alice_sec), "key file 'missing.key': No such file or directory"),
            ((bad, alice_sec), "key file 'bad.key': " + NOT_A_CERT),
            ((d, alice_sec), "key file '%s': not a regular file" % os.path.basename(d)),
            ((srv_pub, srv_pub), "key file 'server.key': no valid secret-key line (give the "
                                 "NAME.key_secret file, not NAME.key)"),
        ]
        for args, msg in cases:
            got = ctl(*args)
            assert got == "tissuectl: %s\n" % msg, (args, got)
        # a long name (250 bytes, a file deep in a long path): its message is longer than the
        # 320 bytes a td_error held, and must still arrive whole
        deep = os.path.join(d, *(["d" * 200] * 5))
        os.makedirs(deep)
        long_bad = os.path.join(deep, "k" * 246 + ".key")
        shutil.copy(bad, long_bad)
        got = ctl(long_bad, alice_sec)
        want = "tissuectl: key file '%s': %s\n" % (os.path.basename(long_bad), NOT_A_CERT)
        assert len(want) > 330 and got == want, (len(got), got)
        long_pub = os.path.join(deep, "p" * 246 + ".key")
        shutil.copy(srv_pub, long_pub)
        got = ctl(srv_pub, long_pub)
        assert got == ("tissuectl: key file '%s': no valid secret-key line (give the NAME.key_secret file, not "
                       "NAME.key)\n" % os.path.basename(long_pub)), (len(got), got)
        os.chmod(alice_sec, 0o640)
        got = ctl(srv_pub, alice_sec)
        assert got == ("tissuectl: secret key file 'alice.key_secret' is open to other users (mode 0640); "
                       "run chmod 600 on it\n"), got
        os.chmod(alice_sec, 0o600)

        r = run([h.tissued_binary(), "keygen", os.path.join(d, "alice")])
        assert r.returncode == 1 and r.stderr == (
            "tissued keygen: '%s' or its .key_secret exists already; choose another name or remove "
            "them\n" % os.path.join(d, "alice.key")), (r.returncode, r.stderr)

        ep = ["--control", "tcp://127.0.0.1:*", "--stream", "tcp://127.0.0.1:*"]
        got = h.start_fails(ep + ["--curve-secret", srv_sec], "--controllers")
        assert got == ("tissued serve: --curve-secret needs --controllers DIR (the controllers' public "
                       "NAME.key files)\n"), got
        nodir = os.path.join(d, "no-such-dir")
        got = h.start_fails(ep + ["--curve-secret", srv_sec, "--controllers", nodir], "key directory")
        assert got == "tissued serve: key directory '%s': No such file or directory\n" % nodir, got
        ctl_dir = os.path.join(d, "controllers")
        os.mkdir(ctl_dir)
        shutil.copy(bad, ctl_dir)
        got = h.start_fails(ep + ["--curve-secret", srv_sec, "--controllers", ctl_dir], "bad.key")
        assert got == "tissued serve: key file 'bad.key': %s\n" % NOT_A_CERT, got
        got = h.start_fails(ep + ["--curve-secret", missing, "--controllers", ctl_dir], "missing")
        assert got == "tissued serve: key file 'missing.key': No such file or directory\n", got
    finally:
        shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    h.run_tests([test_messages])
