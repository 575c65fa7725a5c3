"""The dashboard gateway against a server with CURVE keys (tissued serve --curve-secret):
with a controller's key it watches and steers, with an observer's key it watches and the
server's refusal of a `set` reaches the page word for word, without keys it reports the
server as not answering. The page side is exercised in test_dashboard.py; here a plain
WebSocket client (aiohttp) reads what the gateway sends a page."""
import asyncio
import json
import os
import shutil
import subprocess
import sys
import tempfile

import aiohttp
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
sys.path.insert(0, os.path.join(ROOT, "clients", "dashboard"))

from tissued_client import Client, TissuedError  # noqa: E402
from tissued_client.local import LocalServer, find_tissued  # noqa: E402

from headless import Gateway  # noqa: E402

WAIT = 40  # seconds: the bound on every wait

SCENE = {"name": "dashboard-keys", "tissue": {"cells": 16, "seed": 2, "prepare": {"time": 0, "relax_time": 0}},
         "dynamics": {"shear_rate": 1e-3}, "protocol": [{"for": {"steps": 10 ** 10}}],
         "observe": {"every": 50, "snapshot_every": 500}}


def keygen(d, name):
    out = subprocess.run([find_tissued(), "keygen", os.path.join(d, name)], capture_output=True, text=True,
                         timeout=30)
    assert out.returncode == 0, out.stderr
    return os.path.join(d, name + ".key"), os.path.join(d, name + ".key_secret")


@pytest.fixture(scope="module")
def keyed():
    d = tempfile.mkdtemp(prefix="dashboard-keys-")
    k = {}
    for name in ("server", "alice", "bob"):
        k[name] = keygen(d, name)
    for role, who in (("controllers", "alice"), ("observers", "bob")):
        os.mkdir(os.path.join(d, role))
        shutil.copy(k[who][0], os.path.join(d, role))
    srv = LocalServer(scene=SCENE, extra_args=["--curve-secret", k["server"][1],
                                               "--controllers", os.path.join(d, "controllers"),
                                               "--observers", os.path.join(d, "observers")])
    srv.start()
    try:
        yield srv, k
    finally:
        srv.stop()
        shutil.rmtree(d, ignore_errors=True)


def page_session(url, steps):
    """Connect as a page; steps: list of (message to send or None, predicate on the messages
    so far); each predicate is awaited (bounded) before the next step. Returns the messages."""
    async def run():
        got = []
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(url + "ws", origin=url.rstrip("/")) as ws:
                for send, done in steps:
                    if send is not None:
                        await ws.send_str(json.dumps(send))
                    while not done(got):
                        msg = await ws.receive()
                        if msg.type == aiohttp.WSMsgType.TEXT:
                            got.append(json.loads(msg.data))
                        elif msg.type == aiohttp.WSMsgType.BINARY:
                            got.append({"type": "frame", "bytes": len(msg.data)})
                            await ws.send_str('{"cmd": "ack"}')
                        else:
                            raise AssertionError("the gateway closed the page's connection: %r" % (msg,))
        return got
    return asyncio.run(asyncio.wait_for(run(), WAIT))


def has(kind, cond=lambda m: True):
    return lambda got: any(m["type"] == kind and cond(m) for m in got)


def gateway(srv, *key_args):
    return Gateway(srv.control, extra_args=["--nice", "0"] + list(key_args))


def test_controller_key_watches_and_steers(keyed):
    srv, k = keyed
    with gateway(srv, "--server-key", k["server"][0], "--key", k["alice"][1]) as gw:
        got = page_session(gw.url, [
            (None, lambda g: has("status", lambda m: m["server_ok"])(g) and has("frame")(g)
             and has("stress", lambda m: len(m["rows"]) > 0)(g)),
            ({"id": 1, "cmd": "set", "params": {"v": 0.11}}, has("reply", lambda m: m["id"] == 1)),
        ])
    reply = [m for m in got if m["type"] == "reply"][0]
    assert reply["ok"] and reply["result"]["changed"] == {"v": 0.11}
    with Client(srv.control, server_key=k["server"][0], client_key=k["alice"][1], timeout=10) as c:
        assert c.status()["params"]["v"] == 0.11


def test_observer_key_watches_and_is_refused_in_the_servers_words(keyed):
    srv, k = keyed
    with Client(srv.control, server_key=k["server"][0], client_key=k["bob"][1], timeout=10) as c:
        with pytest.raises(TissuedError) as refused:
            c.set(v=0.2)
    with gateway(srv, "--server-key", k["server"][0], "--key", k["bob"][1]) as gw:
        got = page_session(gw.url, [
            (None, has("status", lambda m: m["server_ok"])),
            ({"id": 7, "cmd": "set", "params": {"v": 0.2}}, has("reply", lambda m: m["id"] == 7)),
        ])
    reply = [m for m in got if m["type"] == "reply"][0]
    assert not reply["ok"]
    assert (reply["error"]["code"], reply["error"]["message"]) == (refused.value.code, refused.value.message)


def test_without_keys_the_server_does_not_answer(keyed):
    srv, _ = keyed
    with Gateway(srv.control, extra_args=["--nice", "0", "--timeout", "1"]) as gw:
        got = page_session(gw.url, [(None, has("server", lambda m: not m["ok"]))])
    assert not any(m["type"] == "status" and m.get("server_ok") for m in got)


def test_a_missing_key_file_is_a_usage_error(keyed):
    srv, k = keyed
    p = subprocess.run(["/usr/bin/python3", os.path.join(ROOT, "clients", "dashboard", "dashboard"),
                        "--endpoint", srv.control, "--server-key", k["server"][0], "--key", "/nonexistent.key_secret"],
                       capture_output=True, text=True, timeout=WAIT)
    assert p.returncode == 2 and "nonexistent.key_secret" in p.stderr
