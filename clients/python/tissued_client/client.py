"""Client: one connection to a tissued server (JSON-RPC 2.0 over ZeroMQ).

The control socket is a DEALER; requests carry increasing ids and replies are
matched by id, so a reply that arrives after its request timed out is
recognised and dropped instead of being taken for the answer to the next
request.
"""
import itertools
import json
import os

import zmq

from .errors import ProtocolError, Timeout, error_from_reply
from .keys import apply_curve, curve_credentials
from .snapshot import Snapshot
from .stream import Subscription

DEFAULT_ENDPOINT = "tcp://127.0.0.1:5555"
DEFAULT_STREAM_ENDPOINT = "tcp://127.0.0.1:5556"


def _reachable(stream_ep, control_ep):
    """A server bound to every address reports tcp://0.0.0.0:PORT: use the host the
    control endpoint reached instead."""
    for wild in ("tcp://0.0.0.0:", "tcp://*:", "tcp://[::]:"):
        if stream_ep.startswith(wild) and control_ep.startswith("tcp://"):
            host = control_ep[len("tcp://"):].rsplit(":", 1)[0]
            return "tcp://%s:%s" % (host, stream_ep[len(wild):])
    return stream_ep


def _params(**kw):
    return {k: v for k, v in kw.items() if v is not None}


class Client:
    """A connection to ``tissued serve``.

    Client(endpoint=None, stream_endpoint=None, timeout=10.0, server_key=None, client_key=None)

    endpoint: the control endpoint (default $TISSUED_ENDPOINT or
    tcp://127.0.0.1:5555); stream_endpoint: the stream endpoint (default
    $TISSUED_STREAM_ENDPOINT, else the one the server reports in ``hello``,
    else tcp://127.0.0.1:5556); timeout: seconds to wait for each reply
    (None: forever). Every method takes an optional ``timeout=`` too.
    server_key, client_key: for a CURVE server (``tissued serve --curve-secret``):
    the server's public certificate (server.key) and your secret one
    (NAME.key_secret), files or Z85 strings; default $TISSUED_SERVER_KEY and
    $TISSUED_KEY. Subscriptions use them too. See tissued_client.keys.

    Errors from the server raise TissuedError subclasses carrying the code,
    the server's message and data; no reply in time raises Timeout.

        with Client() as c:
            c.set(shear_rate=1e-4, v=0.1)
            print(c.status()["strain"])
            for s in c.subscribe("stress", timeout=5):
                print(s["strain"], s["sxy"])
    """

    def __init__(self, endpoint=None, stream_endpoint=None, timeout=10.0, context=None,
                 server_key=None, client_key=None):
        self.endpoint = endpoint or os.environ.get("TISSUED_ENDPOINT") or DEFAULT_ENDPOINT
        self._curve = curve_credentials(server_key, client_key)
        self._stream_endpoint = stream_endpoint or os.environ.get("TISSUED_STREAM_ENDPOINT")
        self.timeout = timeout
        self._own_context = context is None
        self._ctx = context or zmq.Context()
        self._sock = None
        self._ids = itertools.count(1)
        self._subs = []
        self._connect()

    def _connect(self):
        self._sock = self._ctx.socket(zmq.DEALER)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.setsockopt(zmq.IPV6, 1)
        # an empty hello on connecting: the server learns at once that this connection owns
        # its fd, and drops a wait left by a closed one that had it (PROTOCOL.md, Connections)
        self._sock.setsockopt(zmq.PROBE_ROUTER, 1)
        apply_curve(self._sock, self._curve)
        self._sock.connect(self.endpoint)

    # ---- lifetime ----

    def close(self):
        """Close the control socket and every open subscription (idempotent)."""
        for s in self._subs:
            s.close()
        self._subs = []
        if self._sock is not None:
            self._sock.close(0)
            self._sock = None
        if self._own_context and self._ctx is not None:
            self._ctx.term()
            self._ctx = None

    @property
    def closed(self):
        return self._sock is None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return "<tissued Client %s%s>" % (self.endpoint, " closed" if self.closed else "")

    # ---- raw calls ----

    def call(self, method, params=None, timeout="default"):
        """Send one request and return its result; raise TissuedError on an error reply.

        params: a dict (named parameters) or None. timeout: seconds, None for no
        limit, "default" for the client's.
        """
        if self._sock is None:
            raise ValueError("client is closed")
        if timeout == "default":
            timeout = self.timeout
        rid = next(self._ids)
        req = {"jsonrpc": "2.0", "method": method, "id": rid}
        if params is not None:
            req["params"] = params
        data = json.dumps(req, allow_nan=False).encode("utf-8")
        return self._result(self._send_and_wait(data, rid, method, timeout))

    def _send_and_wait(self, data, rid, method, timeout):
        """Send, then _wait_reply, where Ctrl-C (KeyboardInterrupt) closes the connection, so
        the server drops a pending wait (no stale waiter in status), and opens a fresh one:
        the client stays usable and a late reply cannot be mistaken for another. The send is
        inside: a Ctrl-C can land while pyzmq returns from it, after the server has the
        request."""
        try:
            self._sock.send(data)
            return self._wait_reply(rid, method, timeout)
        except KeyboardInterrupt:
            self._sock.close(0)
            self._connect()
            raise KeyboardInterrupt(
                "interrupted while waiting for the reply to %s; the connection was closed, "
                "so the server forgets the wait (a goal stays: pause() stops the tissue)" % method) from None

    def notify(self, method, params=None):
        """Send a notification (no id): the server acts on it and sends nothing back."""
        req = {"jsonrpc": "2.0", "method": method}
        if params is not None:
            req["params"] = params
        self._sock.send(json.dumps(req, allow_nan=False).encode("utf-8"))

    def batch(self, calls, timeout="default"):
        """Send several calls as one JSON-RPC batch: calls is a list of (method, params).

        Returns a list with, per call in order, its result or the TissuedError it got
        (errors are returned, not raised, so one failure does not hide the others).
        """
        if timeout == "default":
            timeout = self.timeout
        ids, reqs = [], []
        for method, params in calls:
            rid = next(self._ids)
            ids.append(rid)
            r = {"jsonrpc": "2.0", "method": method, "id": rid}
            if params is not None:
                r["params"] = params
            reqs.append(r)
        replies = self._send_and_wait(json.dumps(reqs, allow_nan=False).encode("utf-8"), ids,
                                      "batch", timeout)
        if isinstance(replies, dict):  # the whole batch was refused
            raise error_from_reply(replies.get("error", {}))
        by_id = {r.get("id"): r for r in replies}
        out = []
        for rid in ids:
            r = by_id.get(rid)
            if r is None:
                out.append(ProtocolError("no reply for request %d of the batch" % rid))
            elif "error" in r:
                out.append(error_from_reply(r["error"]))
            else:
                out.append(r.get("result"))
        return out

    def _wait_reply(self, rid, method, timeout):
        want = set(rid) if isinstance(rid, list) else {rid}
        deadline_ms = None if timeout is None else int(timeout * 1000)
        import time as _t
        t0 = _t.monotonic()
        while True:
            left = None
            if deadline_ms is not None:
                left = deadline_ms - int((_t.monotonic() - t0) * 1000)
                if left <= 0 or not self._sock.poll(left):
                    raise Timeout("no reply to %s from %s within %g s" % (method, self.endpoint, timeout),
                                  {"method": method, "endpoint": self.endpoint})
            frames = self._sock.recv_multipart()
            payload = frames[-1]
            try:
                reply = json.loads(payload)
            except ValueError:
                raise ProtocolError("reply is not JSON: %r" % payload[:200])
            if isinstance(reply, list):
                got = {r.get("id") for r in reply if isinstance(r, dict)}
                if got & want:
                    return reply
                continue  # a late reply to an earlier batch
            if not isinstance(reply, dict):
                raise ProtocolError("reply is not a JSON object: %r" % payload[:200])
            rid_got = reply.get("id")
            if rid_got in want:
                return reply
            if rid_got is None and "error" in reply:
                # The server could not read the request at all (parse error, too large, batch refused).
                return reply
            # Otherwise: a late reply to a request that timed out; drop it.

    @staticmethod
    def _result(reply):
        if "error" in reply:
            raise error_from_reply(reply["error"])
        if "result" not in reply:
            raise ProtocolError("reply has neither result nor error: %r" % (reply,))
        return reply["result"]

    # ---- commands (one method per server command; see protocol/PROTOCOL.md) ----

    def hello(self, timeout="default"):
        """Server and protocol version, endpoints, topics, command names, capabilities."""
        return self.call("hello", timeout=timeout)

    def check_protocol(self, timeout="default"):
        """hello, and raise ProtocolError unless the server speaks protocol major version 1
        (the one this client implements). Returns the hello result."""
        h = self.hello(timeout=timeout)
        v = str(h.get("protocol_version", ""))
        if v.split(".")[0] != "1":
            raise ProtocolError("server %s speaks protocol %r; this client speaks 1.x" % (self.endpoint, v),
                                {"protocol_version": v})
        return h

    def help(self, command=None, timeout="default"):
        """The commands with their params, the live parameters with ranges, the topics and
        the error codes; with command=NAME, only that command."""
        return self.call("help", _params(command=command) or None, timeout=timeout)

    def status(self, timeout="default"):
        """State ("running"/"paused", pause_reason), step, time, strain, offset, t1_count,
        steps_per_second, params, fixed quantities, subscribers, sequences, goal, protocol."""
        return self.call("status", timeout=timeout)

    def get(self, *names, timeout="default"):
        """Read parameters: all, or only the named ones, e.g. get("v", "shear_rate").

        Returns {"step", "time", "strain", "params": {...}, "fixed": {...}}.
        """
        return self.call("get", {"names": list(names)} if names else None, timeout=timeout)

    def params(self, timeout="default"):
        """The live parameters now in force, as one flat dict."""
        return self.get(timeout=timeout)["params"]

    def set(self, timeout="default", **params):
        """Set live parameters, all or nothing, from the next step: set(shear_rate=1e-4, v=0.1).

        Returns {"applied_at_step", "time", "changed", "previous"}. An unknown name
        raises InvalidParams; a scene-fixed one (n_cells, seed, ...) NotLiveSettable.
        """
        if not params:
            raise TypeError("set needs at least one parameter, e.g. set(v=0.1)")
        return self.call("set", params, timeout=timeout)

    def pause(self, timeout="default"):
        """Stop stepping (idempotent). Returns {"state", "changed", "step", "time", "strain"}."""
        return self.call("pause", timeout=timeout)

    def resume(self, timeout="default"):
        """Start stepping (idempotent). Returns {"state", "changed", "step", "time", "strain"}."""
        return self.call("resume", timeout=timeout)

    def step(self, n=None, wait=False, timeout="default"):
        """Run n steps (default 1), then pause. wait=True: reply when done (then the
        timeout applies to the whole run). Returns {"step", "time", "strain", "goal", "reached"}."""
        return self.call("step", _params(n=n, wait=True if wait else None) or None, timeout=timeout)

    def run_until(self, time=None, strain=None, steps=None, wait=False, steady=None, timeout="default"):
        """Run until the time, the strain or the step counter reaches a target (give exactly
        one), then pause. wait=True: reply when reached. steady=True: stop as soon as the
        server's steady-state estimate says steady (status "steady"), the target being the
        cap: run_until(steady=True, strain=st["strain"] + 2) (protocol/PROTOCOL.md)."""
        return self.call("run_until",
                         _params(time=time, strain=strain, steps=steps, wait=True if wait else None,
                                 steady=True if steady else None),
                         timeout=timeout)

    def run_for(self, time=None, strain=None, steps=None, wait=False, timeout="default"):
        """Run for an amount from now (give exactly one): a time, a strain (accumulated in
        the direction of the present shear rate) or a number of steps, then pause.

        Built from status + run_until (steps: step); while the tissue runs, "now" is the
        moment of the status reply."""
        given = [k for k, v in (("time", time), ("strain", strain), ("steps", steps)) if v is not None]
        if len(given) != 1:
            raise TypeError("run_for needs exactly one of time, strain, steps")
        if steps is not None:
            return self.step(n=int(steps), wait=wait, timeout=timeout)
        st = self.status(timeout=timeout)
        if time is not None:
            return self.run_until(time=st["time"] + float(time), wait=wait, timeout=timeout)
        rate = st["params"]["shear_rate"]
        sign = -1.0 if rate < 0 else 1.0
        return self.run_until(strain=st["strain"] + sign * abs(float(strain)), wait=wait, timeout=timeout)

    def protocol(self, action, stages=None, pause_at_end=None, timeout="default"):
        """The server-side protocol: action "load" (refused while one runs), "replace",
        "get" or "clear"; stages in the scene format, e.g.
        [{"set": {"shear_rate": 1e-4}, "for": {"strain": 0.5}}]."""
        return self.call("protocol", _params(action=action, stages=stages, pause_at_end=pause_at_end),
                         timeout=timeout)

    def protocol_load(self, stages, pause_at_end=None, replace=False, timeout="default"):
        """Load a list of stages (replace=True: even while another protocol runs)."""
        return self.protocol("replace" if replace else "load", stages=stages,
                             pause_at_end=pause_at_end, timeout=timeout)

    def protocol_get(self, timeout="default"):
        """The protocol in force, with its stages and where it is."""
        return self.protocol("get", timeout=timeout)

    def protocol_clear(self, timeout="default"):
        """Drop the protocol (the parameters it set stay)."""
        return self.protocol("clear", timeout=timeout)

    def snapshot(self, arrays=True, raw=False, replica=None, timeout="default"):
        """The full configuration now: a Snapshot (numpy arrays, polygons), or with
        arrays=False / raw=True the reply dict (header, params, sequences). replica: which
        replica of an ensemble (default 0).

        JSON numbers carry about 15 significant digits; the binary snapshots of the
        "snapshot" stream (subscribe("snapshot")) and checkpoints are exact."""
        r = self.call("snapshot", _params(arrays=bool(arrays), replica=replica), timeout=timeout)
        if raw or not arrays:
            return r
        return Snapshot.from_reply(r)

    def reset(self, scene=None, scene_file=None, seed=None, cancel=None, timeout="default"):
        """Build a new tissue: from a scene dict, a scene file on the server, or (neither)
        the current scene again; seed overrides the scene's seed. cancel=True (alone, from
        another client) abandons the reset being built; its caller gets Cancelled."""
        return self.call("reset", _params(scene=scene, scene_file=scene_file, seed=seed,
                                          cancel=cancel) or None, timeout=timeout)

    def shutdown(self, timeout="default"):
        """Ask the server to stop at the step boundary and exit 0."""
        return self.call("shutdown", timeout=timeout)

    def stream(self, topic=None, every_steps=None, every_time=None, enabled=None, replica=None,
               timeout="default"):
        """What each topic publishes and how often; with topic, configure it: every_steps or
        every_time (cadence), enabled (on/off), replica (snapshot topic: which replica of an
        ensemble it shows). Returns {"topics": {...}, ...}."""
        return self.call("stream", _params(topic=topic, every_steps=every_steps,
                                           every_time=every_time, enabled=enabled, replica=replica) or None,
                         timeout=timeout)

    # The HDF5 layer's commands (file names are relative to the server's --data-dir).

    def checkpoint(self, file, overwrite=None, timeout="default"):
        """Write the full state (exact restart: sim, scene, protocol and its cursor) to an
        HDF5 checkpoint FILE in the server's data directory (overwrite=True replaces one)."""
        return self.call("checkpoint", _params(file=file, overwrite=overwrite), timeout=timeout)

    def restore(self, file, timeout="default"):
        """Replace the tissue by the one in checkpoint FILE; it continues bit for bit."""
        return self.call("restore", {"file": file}, timeout=timeout)

    def record(self, action, file=None, every=None, snapshot_every=None, overwrite=None, timeout="default"):
        """HDF5 recording on the server: action "start" (file, every, snapshot_every,
        overwrite), "stop" or "status". The file follows docs/HDF5_LAYOUT.md; read it with
        tissued_client.h5.Recording."""
        return self.call("record", _params(action=action, file=file, every=every,
                                           snapshot_every=snapshot_every, overwrite=overwrite),
                         timeout=timeout)

    def record_start(self, file, every=None, snapshot_every=None, overwrite=None, timeout="default"):
        """Start recording observables (every N steps) and snapshots to FILE."""
        return self.record("start", file=file, every=every, snapshot_every=snapshot_every,
                           overwrite=overwrite, timeout=timeout)

    def record_stop(self, timeout="default"):
        """Stop the recording (the file is flushed and closed)."""
        return self.record("stop", timeout=timeout)

    def record_status(self, timeout="default"):
        """Whether a recording runs, its file and counts."""
        return self.record("status", timeout=timeout)

    # ---- streams ----

    @property
    def stream_endpoint(self):
        """The stream endpoint: given, or as the server reports it in hello."""
        if self._stream_endpoint is None:
            try:
                self._stream_endpoint = _reachable(self.hello()["endpoints"]["stream"],
                                                   self.endpoint)
            except Exception:
                self._stream_endpoint = DEFAULT_STREAM_ENDPOINT
        return self._stream_endpoint

    def subscribe(self, *topics, timeout=None, on_gap="record", rcvhwm=None):
        """Subscribe to one or more topics ("stress", "snapshot", "event", "frame": one
        snapshot per subscription, for a viewer that asks for each frame; see PROTOCOL.md).

        Returns a Subscription: iterate it for decoded messages (stress and event:
        dicts; snapshot: Snapshot objects). timeout: iteration stops after that many
        seconds without a message (None: block). Sequence gaps are recorded in
        .gaps / .lost (on_gap="warn" or "raise" to be told). Close it, or use with.
        """
        if not topics:
            topics = ("stress",)
        sub = Subscription(self._ctx, self.stream_endpoint, topics, timeout=timeout,
                           on_gap=on_gap, rcvhwm=rcvhwm, curve=self._curve)
        self._subs = [s for s in self._subs if not s.closed] + [sub]
        return sub
