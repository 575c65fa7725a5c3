"""Shared bits of the experiment scripts in clients/ (not part of the library API).

Makes the tissued_client package importable from the source tree, and gives
the scripts the same connection options and progress line.
"""
import argparse
import os
import sys
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(_HERE, "python"))

import tissued_client  # noqa: E402,F401


class _KeyToEnv(argparse.Action):
    """--server-key / --key: every Client the script makes reads them from the environment
    (TISSUED_SERVER_KEY, TISSUED_KEY), subscriptions included."""

    def __call__(self, parser, namespace, value, option_string=None):
        os.environ[self.const] = value
        setattr(namespace, self.dest, value)


def add_connection_args(p):
    g = p.add_argument_group("server")
    g.add_argument("--endpoint", "-e", default=os.environ.get("TISSUED_ENDPOINT") or "tcp://127.0.0.1:5555",
                   help="control endpoint of a running tissued serve (default: $TISSUED_ENDPOINT or %(default)s)")
    g.add_argument("--stream-endpoint", default=os.environ.get("TISSUED_STREAM_ENDPOINT"),
                   help="stream endpoint (default: the one the server reports)")
    g.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for a reply (default %(default)s)")
    g.add_argument("--server-key", action=_KeyToEnv, const="TISSUED_SERVER_KEY", metavar="FILE",
                   help="a CURVE server's public key, server.key (default: $TISSUED_SERVER_KEY)")
    g.add_argument("--key", action=_KeyToEnv, const="TISSUED_KEY", metavar="FILE",
                   help="your secret key, NAME.key_secret (default: $TISSUED_KEY)")
    return g


def use_agg_unless_display(want_window=False):
    """matplotlib with a window only when asked and a display exists; Agg otherwise."""
    import matplotlib
    if not (want_window and (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))):
        matplotlib.use("Agg")
    return matplotlib


class Progress:
    """A one-line progress report on stderr: redrawn in place on a terminal, a line
    every few seconds otherwise."""

    def __init__(self, total, label="", stream=sys.stderr, quiet=False):
        self.total, self.label, self.stream, self.quiet = total, label, stream, quiet
        self.t0 = time.time()
        self.last = 0.0
        self.tty = stream.isatty()

    def update(self, done, extra="", force=False):
        if self.quiet:
            return
        now = time.time()
        if not force and now - self.last < (0.2 if self.tty else 5.0):
            return
        self.last = now
        frac = min(max(done / self.total, 0.0), 1.0) if self.total else 0.0
        el = now - self.t0
        eta = el * (1 - frac) / frac if frac > 0 else float("nan")
        bar = "#" * int(frac * 24)
        line = "%s [%-24s] %5.1f%%  %ds elapsed, ~%ds left  %s" % (
            self.label, bar, 100 * frac, el, eta if eta == eta else 0, extra)
        if self.tty:
            self.stream.write("\r" + line[:160].ljust(100))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def done(self, extra=""):
        if self.quiet:
            return
        self.update(self.total, extra, force=True)
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
