"""The dashboard against a server from before the `frame` topic and the batch streams: the
gateway must still show the tissue live (the snapshot topic, subscribed while a page waits)
and the stress (the stress topic, thinned in the gateway), and say which way it gets them,
in its log and on the page. Real headless Chromium, a real `tissued serve` behind a small
proxy that makes it look like an older server: its hello and help list no `frame` or
`batch` topic and no subscription to either ever reaches it.
"""
import json
import os
import shutil
import sys
import tempfile
import threading

import zmq

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from test_dashboard import WAIT, shot, until  # noqa: E402
from tissued_client import Client  # noqa: E402
from tissued_client.local import LocalServer  # noqa: E402

from headless import Gateway, chromium, stats  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402

SCENE = {"name": "dashboard-old-server",
         "tissue": {"cells": 16, "seed": 3, "prepare": {"time": 0, "relax_time": 0}},
         "dynamics": {"shear_rate": 1e-3}, "protocol": [{"for": {"steps": 10 ** 10}}],
         "observe": {"every": 50, "snapshot_every": 200}}


NEW_TOPICS = ("frame", "batch")
NEW_TOPICS_B = tuple(t.encode() for t in NEW_TOPICS)


class WithoutFrameTopic(threading.Thread):
    """A proxy in front of a server: control requests are passed on with ids of its own (the
    server takes one payload frame, no envelope) and their replies back; a reply listing
    topics (hello, help, stream) lists no `frame` or `batch`, and hello's endpoints are the
    proxy's. Stream: every
    message passed on, every subscription too except to `frame` and `batch:...` (a server
    without those never hears of them, so it sends none)."""

    def __init__(self, control, stream):
        super().__init__(daemon=True, name="old-server-proxy")
        self.ctx = zmq.Context()
        self.front = self.ctx.socket(zmq.ROUTER)
        cport = self.front.bind_to_random_port("tcp://127.0.0.1")
        self.back = self.ctx.socket(zmq.DEALER)
        self.back.connect(control)
        self.xpub = self.ctx.socket(zmq.XPUB)
        self.xpub.setsockopt(zmq.XPUB_VERBOSER, 1)  # every (un)subscription, each time
        sport = self.xpub.bind_to_random_port("tcp://127.0.0.1")
        self.xsub = self.ctx.socket(zmq.XSUB)
        self.xsub.connect(stream)
        self.control, self.stream = "tcp://127.0.0.1:%d" % cport, "tcp://127.0.0.1:%d" % sport
        self.pending = {}  # proxy id -> (envelope, the client's id)
        self.new_subscriptions = 0
        self.stopping = threading.Event()

    def old(self, reply):
        r = reply.get("result")
        if isinstance(r, dict) and isinstance(r.get("topics"), list):  # hello, help
            r["topics"] = [t for t in r["topics"] if t not in NEW_TOPICS]
            if "endpoints" in r:
                r["endpoints"] = {"control": self.control, "stream": self.stream}
        if isinstance(r, dict) and isinstance(r.get("topics"), dict):  # stream
            r["topics"] = {k: v for k, v in r["topics"].items() if k not in NEW_TOPICS}
        return reply

    def run(self):
        poller = zmq.Poller()
        for s in (self.front, self.back, self.xpub, self.xsub):
            poller.register(s, zmq.POLLIN)
        n = 0
        while not self.stopping.is_set():
            for s, _ in poller.poll(100):
                msg = s.recv_multipart()
                if s is self.front:
                    if not msg[-1]:
                        continue  # a connection's hello (ZMQ_PROBE_ROUTER): nothing to pass on
                    req = json.loads(msg[-1])
                    n += 1
                    self.pending[n] = (msg[:-1], req.get("id"))
                    req["id"] = n
                    self.back.send(json.dumps(req).encode())
                elif s is self.back:
                    reply = json.loads(msg[-1])
                    envelope, rid = self.pending.pop(reply.get("id"))
                    reply["id"] = rid
                    self.front.send_multipart(envelope + [json.dumps(self.old(reply)).encode()])
                elif s is self.xpub:  # b"\x01topic" subscribes, b"\x00topic" unsubscribes
                    if msg[0][1:].startswith(NEW_TOPICS_B):
                        self.new_subscriptions += msg[0][0] == 1
                    else:
                        self.xsub.send_multipart(msg)
                else:
                    self.xpub.send_multipart(msg)

    def stop(self):
        self.stopping.set()
        self.join(WAIT)
        for s in (self.front, self.back, self.xpub, self.xsub):
            s.close(0)
        self.ctx.term()


def test_a_server_without_the_frame_topic_is_shown_live_by_the_snapshot_topic():
    tmp = tempfile.mkdtemp(prefix="dashboard-old-")
    d = gw = proxy = None
    try:
        with LocalServer(scene=SCENE) as srv, Client(srv.control, timeout=10) as c:
            proxy = WithoutFrameTopic(srv.control, srv.stream)
            proxy.start()
            with Client(proxy.control, timeout=10) as old:
                assert not set(NEW_TOPICS) & set(old.hello()["topics"])  # the proxy does what it says
            gw = Gateway(proxy.control, extra_args=["--nice", "0", "--cpu-headroom", "0"]).start()
            d = chromium(tmp)
            d.get(gw.url)
            st = until(d, lambda s: s["framesDrawn"] >= 3, "three frames drawn")
            assert (st["framesMode"], st["stressMode"], st["cellsDrawn"]) == ("snapshot", "stress", 16)
            # live: newer frames keep coming from the running tissue (not only the one the
            # gateway fetches with the snapshot command when a page joins)
            first = st["frameStep"]
            until(d, lambda s: s["frameStep"] > first and s["framesDrawn"] >= st["framesDrawn"] + 3,
                  "newer frames of the running tissue")
            WebDriverWait(d, WAIT).until(
                lambda drv: "no frame topic" in drv.find_element(By.ID, "events").text
                and "no batch streams" in drv.find_element(By.ID, "events").text
                and "snapshot topic" in drv.find_element(By.ID, "server-line").text,
                message="the page says frames come by the snapshot topic")
            shot(d, "old-server")
            q = c.status()["sequences"]
            assert q["frame"] == 0 and q["snapshot"] > 0  # the server was never asked for a frame
            # the stress by the stress topic: the plot grows
            until(d, lambda s: s["samples"] > 2, "stress samples on the page")
            x0 = stats(d)["plotXmax"]
            until(d, lambda s: s["plotXmax"] is not None and (x0 is None or s["plotXmax"] > x0), "the plot grows")
            assert proxy.new_subscriptions == 0  # it never asked this server for what it has not
        gw.stop()
        assert "frames: this server has no frame topic" in gw.stderr
        assert "stress: the stress topic, thinned here (this server has no batch streams)" in gw.stderr
        gw = None
    finally:
        if d is not None:
            d.quit()
        if gw is not None:
            gw.stop()
        if proxy is not None:
            proxy.stop()
        shutil.rmtree(tmp, ignore_errors=True)
