"""Bad input of every kind: each gets the right JSON-RPC error (or, where no
reply is possible, is dropped) and the simulation goes on untouched."""
import json
import os
import random
import sys
import time

import zmq

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402

PARSE, INVALID, NOMETHOD, PARAMS, NOTLIVE, TOOLARGE = -32700, -32600, -32601, -32602, -32002, -32005


def expect(c, raw, code, id_=None):
    c.send_raw(raw)
    rep = c.recv_json()
    h.SCHEMAS.validate("error.json", rep)
    assert rep["error"]["code"] == code, "%r -> %s (wanted %d)" % (raw[:80], rep, code)
    assert rep["id"] == id_, "%r: id %r, wanted %r" % (raw[:80], rep["id"], id_)
    return rep


def req(method, params=None, id_=1, **extra):
    r = {"jsonrpc": "2.0", "id": id_, "method": method}
    if params is not None:
        r["params"] = params
    r.update(extra)
    return json.dumps(r)


def test_bad_input():
    # debug: a closed connection is a debug line (a normal disconnect is no alarm)
    with h.Server(args=["--log-level", "debug"]) as s:
        c = s.client()
        before = c.ok("get")["params"]
        step0 = c.ok("status")["step"]

        # not JSON at all
        expect(c, '{"jsonrpc": "2.0", "id": 1, "method": "status"', PARSE)
        expect(c, '{"jsonrpc":"2.0","id":1,"method":"status"} trailing', PARSE)
        c.send_raw("")  # an empty frame is a connection's hello (ZMQ_PROBE_ROUTER): no reply
        assert c.no_reply(), "an empty frame was answered"
        expect(c, "NaN", PARSE)
        expect(c, '{"jsonrpc":"2.0","id":1,"method":"set","params":{"v":NaN}}', PARSE)
        expect(c, b'{"jsonrpc":"2.0","id":"\xff\xfe","method":"status"}', PARSE)  # not UTF-8
        expect(c, b'{"jsonrpc":"2.0","id":1,"method":"st\x00atus"}', PARSE)  # NUL byte
        expect(c, '{"a":"\\ud800"}', PARSE)  # lone surrogate
        rng = random.Random(5)
        for _ in range(20):
            expect(c, bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))), PARSE)
        expect(c, "[" * 100000 + "]" * 100000, PARSE)  # deeper than the parser's nesting limit

        # JSON, but not a request
        for raw in ("42", '"status"', "null", "true", "{}"):
            expect(c, raw, INVALID)
        expect(c, json.dumps({"id": 3, "method": "status"}), INVALID, 3)  # no jsonrpc
        expect(c, json.dumps({"jsonrpc": "1.0", "id": 3, "method": "status"}), INVALID, 3)
        expect(c, json.dumps({"jsonrpc": 2.0, "id": 3, "method": "status"}), INVALID, 3)
        expect(c, json.dumps({"jsonrpc": "2.0", "id": 3, "method": 7}), INVALID, 3)
        expect(c, json.dumps({"jsonrpc": "2.0", "id": 3}), INVALID, 3)
        expect(c, req("status", "abc", 3), INVALID, 3)
        expect(c, req("status", 5, 3), INVALID, 3)
        expect(c, json.dumps({"jsonrpc": "2.0", "id": {"a": 1}, "method": "status"}), INVALID)
        expect(c, json.dumps({"jsonrpc": "2.0", "id": [1], "method": "status"}), INVALID)
        expect(c, json.dumps({"jsonrpc": "2.0", "id": True, "method": "status"}), INVALID)
        expect(c, req("status", id_=4, extra_member=1), INVALID, 4)
        expect(c, '{"jsonrpc":"2.0","id":5,"method":"status","method":"pause"}', INVALID)
        # ids of every allowed kind come back unchanged
        for i in ("abc", "ünïcödé", -17, 2.5, None):
            r = json.loads(json.dumps({"x": i}))["x"]
            c.send_raw(req("status", id_=i))
            rep = c.recv_json()
            h.validate_reply("status", rep)
            assert rep["id"] == r

        # unknown methods
        expect(c, req("no_such_method", id_=6), NOMETHOD, 6)
        expect(c, req("rpc.discover", id_=6), NOMETHOD, 6)
        expect(c, req("STATUS", id_=6), NOMETHOD, 6)

        # wrong params
        expect(c, req("status", [], 7), PARAMS, 7)  # by-position is not supported
        expect(c, req("status", {"verbose": True}, 7), PARAMS, 7)
        expect(c, req("get", {"names": "v"}, 7), PARAMS, 7)
        expect(c, req("step", {"n": "5"}, 7), PARAMS, 7)
        expect(c, req("step", {"n": 2.5}, 7), PARAMS, 7)
        expect(c, req("step", {"n": -3}, 7), PARAMS, 7)
        expect(c, req("step", {"n": 1e300}, 7), PARAMS, 7)
        expect(c, req("step", {"n": 5, "wait": "yes"}, 7), PARAMS, 7)
        expect(c, req("set", {"shear_rate": "fast"}, 7), PARAMS, 7)
        expect(c, req("set", {"shear_rate": True}, 7), PARAMS, 7)
        expect(c, req("set", {"shear_rate": None}, 7), PARAMS, 7)
        expect(c, req("set", {"shear_rate": [1]}, 7), PARAMS, 7)
        expect(c, req("set", {"max_substeps": 2.5}, 7), PARAMS, 7)
        expect(c, req("set", {"dt": 100.0}, 7), PARAMS, 7)
        expect(c, req("set", {"p0": -1.0}, 7), PARAMS, 7)
        expect(c, req("set", {"dt": 0.0}, 7), PARAMS, 7)
        expect(c, req("set", {"Shear_rate": 1e-3}, 7), PARAMS, 7)
        expect(c, req("set", {"n_cells": 100}, 7), NOTLIVE, 7)
        expect(c, '{"jsonrpc":"2.0","id":7,"method":"set","params":{"v":1e999}}', PARAMS, 7)  # inf
        expect(c, '{"jsonrpc":"2.0","id":7,"method":"set","params":{"v":-1e999}}', PARAMS, 7)
        expect(c, '{"jsonrpc":"2.0","id":7,"method":"step","params":{"n":1e999}}', PARAMS, 7)
        expect(c, '{"jsonrpc":"2.0","id":7,"method":"set","params":{"v":0.1,"v":0.2}}', PARAMS, 7)
        nested = "[" * 500 + "]" * 500
        expect(c, '{"jsonrpc":"2.0","id":8,"method":"set","params":{"v":%s}}' % nested, PARAMS, 8)
        expect(c, '{"jsonrpc":"2.0","id":8,"method":"reset","params":{"scene":{"tissue":%s}}}' % nested,
               -32004, 8)

        # too large: an error reply below the socket's limit, a dropped connection above it
        big = req("set", {"v": 0.1, "pad": "x" * (2 << 20)}, 9)
        expect(c, big, TOOLARGE)
        huge = c.request("status")
        c.send_raw(json.dumps(dict(huge, params={"pad": "y" * (20 << 20)})))
        assert c.no_reply(0.5)
        deadline = time.time() + 5
        while "a control connection closed" not in s.log():  # dropped, and logged
            assert time.time() < deadline, "the dropped connection was not logged"
            time.sleep(0.05)

        # multipart where one frame was expected
        c2 = s.client()
        c2.sock.send_multipart([req("status").encode(), req("status").encode()])
        rep = c2.recv_json()
        h.SCHEMAS.validate("error.json", rep)
        assert rep["error"]["code"] == INVALID and rep["error"]["data"]["extra_parts"] == 1

        # a REQ client (empty delimiter envelope) works too
        r = s.client(kind=zmq.REQ)
        r.send_raw(req("status", id_=77))
        rep = r.recv_json()
        h.validate_reply("status", rep)
        assert rep["id"] == 77

        # nothing of the above changed the simulation, and it kept running
        c3 = s.client()
        assert c3.ok("get")["params"] == before
        st = c3.ok("status")
        assert st["state"] == "running" and not st["unstable"] and st["step"] > step0
        h.wait_for(lambda: c3.ok("status")["step"] > st["step"], what="stepping on")
        assert s.alive()


def test_flood():
    """A client flooding requests (and never reading) neither starves the sim nor blocks others."""
    with h.Server() as s:
        c = s.client()
        flood = s.client()
        a = c.ok("status")
        garbage = [b"x" * 100, json.dumps(flood.request("status")).encode(), b"[" + b"1," * 1000 + b"1]"]
        for i in range(6000):
            flood.sock.send(garbage[i % 3])
        b = c.ok("status")
        # b may be answered in the very round after a (ROUTER queues fairly per peer, so
        # the flood does not delay it): what shows the sim was not starved is that it steps
        # on, and this client is answered, while the flood's 6000 requests are worked off
        assert b["step"] >= a["step"], (a["step"], b["step"])
        h.wait_for(lambda: c.ok("status")["step"] > b["step"], what="stepping during the flood")
        assert s.alive()


if __name__ == "__main__":
    h.run_tests([test_bad_input, test_flood])
