"""What the gateway asks of the server while no page is open, and what it sends a page: a
real `tissued serve` (debug log: every request is a line) and the gateway, no browser.

With no page open nobody sees status, so the gateway polls it only every IDLE_STATUS_S (it
polled at --status-hz, 2 a second, whether or not a page was open), and a page that connects
gets it at once. Frames go to a page without per-message deflate unless --compress is given
(zlib at its fastest cost the host about 0.15 ms per 6 KB frame per page).
"""
import asyncio
import importlib.machinery
import importlib.util
import os
import re
import sys
import time
from datetime import datetime

import aiohttp

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
sys.path.insert(0, os.path.join(ROOT, "clients", "dashboard"))

from tissued_client.local import LocalServer  # noqa: E402

from headless import DASHBOARD, Gateway  # noqa: E402

loader = importlib.machinery.SourceFileLoader("dashboard_gateway_idle", DASHBOARD)
spec = importlib.util.spec_from_loader(loader.name, loader)
gwmod = importlib.util.module_from_spec(spec)
loader.exec_module(gwmod)

WAIT = 60  # seconds: the bound on every wait, never a measured threshold
SCENE = {"name": "gateway-idle", "tissue": {"cells": 16, "seed": 3, "prepare": {"time": 0, "relax_time": 0}},
         "dynamics": {"shear_rate": 1e-3}, "protocol": [{"for": {"steps": 10 ** 10}}],
         "observe": {"every": 50, "snapshot_every": 200}}
LINE = re.compile(r"^(\S+)Z DEBUG command status from ")


def status_times(srv):
    """When the server logged each status request (every one here is the gateway's: the test
    sends none)."""
    out = []
    for line in srv.log().splitlines():
        m = LINE.match(line)
        if m:
            out.append(datetime.fromisoformat(m.group(1)).timestamp())
    return out


def wait_until(cond, what):
    deadline = time.monotonic() + WAIT
    while not cond():
        assert time.monotonic() < deadline, "timed out waiting for " + what
        time.sleep(0.05)


async def first_messages(url, n_frames=1):
    """Connect as a page: (the compression the handshake agreed, the types of the text
    messages before n_frames binary frames came), acknowledging each frame."""
    types = []
    async with aiohttp.ClientSession() as s:
        # offering permessage-deflate, as Chromium does
        async with s.ws_connect(url.rstrip("/") + "/ws", timeout=WAIT, compress=15) as ws:
            frames = 0
            while frames < n_frames or "status" not in types:
                msg = await asyncio.wait_for(ws.receive(), WAIT)
                if msg.type == aiohttp.WSMsgType.BINARY:
                    frames += 1
                    await ws.send_str('{"cmd": "ack"}')
                elif msg.type == aiohttp.WSMsgType.TEXT:
                    types.append(msg.json().get("type"))
                else:
                    raise AssertionError("the gateway closed the page: %s" % (msg,))
            return ws.compress, types


def test_no_page_status_is_polled_slowly_and_a_page_gets_it_at_once():
    with LocalServer(scene=SCENE, log_level="debug") as srv, Gateway(srv.control) as gw:
        # the gateway's streams are up once the server counts its event subscription
        wait_until(lambda: "topic event: 1 subscriber(s)" in srv.log(), "the gateway's subscriptions")
        wait_until(lambda: len(status_times(srv)) >= 3, "three status requests with no page open")
        t = status_times(srv)
        gaps = [b - a for a, b in zip(t[1:], t[2:])]  # after the first (made at start)
        # a lower bound only: a loaded machine makes the gaps longer, never shorter
        assert min(gaps) > 0.8 * gwmod.IDLE_STATUS_S, (gaps, t)
        before = len(status_times(srv))
        compress, types = asyncio.run(first_messages(gw.url))
        assert len(status_times(srv)) > before  # asked when the page came, not at the next idle poll
        assert "status" in types, types
        assert compress == 0  # no per-message deflate by default


def test_compress_deflates_on_request():
    with LocalServer(scene=SCENE) as srv, Gateway(srv.control, extra_args=["--compress"]) as gw:
        compress, _ = asyncio.run(first_messages(gw.url))
        assert compress == 15
