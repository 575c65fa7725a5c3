"""Subscriptions to the server's stream topics (XPUB/SUB).

Each stream message is multipart: [topic, JSON header, binary frames...].
The header carries the topic's sequence number ``seq``, which grows by one
per message the server publishes on that topic. A subscriber that falls
behind the server's queue loses messages; the Subscription notices the jump
in ``seq`` and records it (or raises SequenceGap when on_gap="raise").
"""
import json
import time
import warnings

import zmq

from .errors import ProtocolError, SequenceGap, Timeout
from .keys import apply_curve
from .snapshot import Snapshot

TOPICS = ("stress", "snapshot", "event", "frame")


def decode(parts):
    """Decode one multipart stream message into (topic, message).

    stress and event messages become dicts (the JSON header, with "topic" and
    "seq"); snapshot and frame messages become Snapshot objects.
    """
    if len(parts) < 2:
        raise ProtocolError("a stream message of %d part(s)" % len(parts))
    topic = parts[0].decode("utf-8", "replace")
    try:
        header = json.loads(parts[1])
    except ValueError as e:
        raise ProtocolError("%s message header is not JSON: %s" % (topic, e))
    if topic in ("snapshot", "frame"):
        return topic, Snapshot.from_frames(header, parts[2:])
    return topic, header


class Gap:
    """One detected gap: `lost` messages of `topic` between seq `expected` and `got`."""
    __slots__ = ("topic", "expected", "got", "lost", "at")

    def __init__(self, topic, expected, got):
        self.topic, self.expected, self.got = topic, expected, got
        self.lost = got - expected
        self.at = time.time()

    def __repr__(self):
        return "Gap(topic=%r, expected=%d, got=%d, lost=%d)" % (self.topic, self.expected,
                                                               self.got, self.lost)


class Subscription:
    """An iterator over decoded messages of one or more topics.

    Use as ``for msg in sub: ...`` or ``sub.next(timeout=1.0)``; close with
    ``sub.close()`` or a ``with`` block. Iteration ends (StopIteration) after
    ``timeout`` seconds without a message when a timeout was given, otherwise
    it blocks.

    Gap detection: ``sub.gaps`` lists the Gap records, ``sub.lost`` counts the
    lost messages, ``sub.received`` the messages delivered. on_gap:
    "record" (default), "warn" (also a RuntimeWarning) or "raise" (raise
    SequenceGap from next(); the message after the gap is delivered by the
    following call).
    """

    def __init__(self, context, endpoint, topics, timeout=None, on_gap="record", rcvhwm=None,
                 connect_wait=0.2, curve=None):
        if on_gap not in ("record", "warn", "raise"):
            raise ValueError("on_gap must be record, warn or raise")
        for t in topics:
            if t not in TOPICS:
                raise ValueError("unknown topic %r (topics: %s)" % (t, ", ".join(TOPICS)))
        self.topics = tuple(topics)
        self.endpoint = endpoint
        self.timeout = timeout
        self.on_gap = on_gap
        self.gaps = []
        self.lost = 0
        self.received = 0
        self.last_seq = {}
        self._pending = None
        self._sock = context.socket(zmq.SUB)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.setsockopt(zmq.IPV6, 1)
        apply_curve(self._sock, curve)  # (client public, secret, server public) or None
        if rcvhwm is not None:
            self._sock.setsockopt(zmq.RCVHWM, int(rcvhwm))
        for t in self.topics:
            self._sock.setsockopt(zmq.SUBSCRIBE, t.encode())
        self._sock.connect(endpoint)
        # ZeroMQ subscriptions take a moment to reach the publisher; messages
        # published before that are simply not delivered (not a gap).
        if connect_wait:
            time.sleep(connect_wait)

    @property
    def closed(self):
        return self._sock is None

    def close(self):
        """Unsubscribe and close the socket (idempotent)."""
        if self._sock is not None:
            self._sock.close(0)
            self._sock = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    def __iter__(self):
        return self

    def __next__(self):
        try:
            return self.next(self.timeout)
        except Timeout:
            raise StopIteration

    def poll(self, timeout=0):
        """True when a message is ready within timeout seconds."""
        if self._pending is not None:
            return True
        return bool(self._sock.poll(None if timeout is None else int(timeout * 1000)))

    def next(self, timeout=None):
        """The next decoded message; raises Timeout after timeout seconds (None: wait)."""
        if self._sock is None:
            raise ValueError("subscription is closed")
        if self._pending is not None:
            msg, self._pending = self._pending, None
            return msg
        if timeout is not None and not self._sock.poll(int(max(timeout, 0) * 1000)):
            raise Timeout("no %s message within %g s" % ("/".join(self.topics), timeout))
        parts = self._sock.recv_multipart()
        topic, msg = decode(parts)
        seq = msg.seq if isinstance(msg, Snapshot) else msg.get("seq")
        self.received += 1
        gap = self._track(topic, seq)
        if gap is not None:
            if self.on_gap == "warn":
                warnings.warn(str(SequenceGap(gap.topic, gap.expected, gap.got)), RuntimeWarning)
            elif self.on_gap == "raise":
                self._pending = msg
                raise SequenceGap(gap.topic, gap.expected, gap.got)
        return msg

    def _track(self, topic, seq):
        if seq is None:
            return None
        seq = int(seq)
        prev = self.last_seq.get(topic)
        self.last_seq[topic] = seq
        if prev is None or seq == prev + 1:
            return None
        if seq <= prev:
            # The server restarted its counters (a new server on the same endpoint).
            return None
        gap = Gap(topic, prev + 1, seq)
        self.gaps.append(gap)
        self.lost += gap.lost
        return gap

    def collect(self, n=None, seconds=None):
        """Messages until n have arrived or `seconds` have passed (at least one limit),
        as a list; stops early, without error, when the subscription's timeout passes
        with no message."""
        if n is None and seconds is None:
            raise ValueError("collect needs n or seconds")
        out = []
        t_end = None if seconds is None else time.monotonic() + seconds
        while n is None or len(out) < n:
            wait = self.timeout
            if t_end is not None:
                left = t_end - time.monotonic()
                if left <= 0:
                    break
                wait = left if wait is None else min(wait, left)
            try:
                out.append(self.next(wait))
            except Timeout:  # the subscription's timeout passed quietly, or the time is up
                break
        return out

    def drain(self, max_messages=None):
        """All messages ready now (without waiting), as a list."""
        out = []
        while (max_messages is None or len(out) < max_messages) and self.poll(0):
            out.append(self.next(0))
        return out


def to_arrays(messages, keys=None):
    """A list of stress (or event) dicts as a dict of numpy arrays, one per key
    (default: the keys of the first message with numeric values)."""
    import numpy as np
    if not messages:
        return {}
    if keys is None:
        keys = [k for k, v in messages[0].items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    return {k: np.array([m.get(k, np.nan) for m in messages], dtype=np.float64) for k in keys}
