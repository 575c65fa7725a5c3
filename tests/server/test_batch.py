"""batch streams (PROTOCOL.md, "batch"): a subscriber of batch:<interval>ms:<keep>x gets every
keep-th stress row, in order and without gaps, many rows to a message (far fewer messages
than the stress topic's one a row); the stress topic's own subscribers get what they got
before; a malformed subscription gets its error on its own topic frame; the form and limits
the server parses are the ones PROTOCOL.md and the schema state."""
import json
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402

DOC = os.path.join(h.ROOT, "protocol", "PROTOCOL.md")


def drain(sub, timeout=0.5):
    out = []
    while True:
        try:
            out.append(sub.recv(timeout))
        except TimeoutError:
            return out


def batch_info(c):
    return c.ok("stream")["topics"]["batch"]


def wait_streams(c, n):
    return h.wait_for(lambda: len(batch_info(c)["streams"]) == n or None, what="%d batch stream(s)" % n)


def paused(s, every):
    """A client of server s, the tissue paused, stress every `every` steps."""
    c = s.client()
    c.ok("pause")
    c.ok("stream", {"topic": "stress", "every_steps": every})
    return c


def test_batch_fewer_messages_same_rows():
    """Paused, `step 2000` at stress every 10 steps: 200 rows. The stress subscriber gets 200
    messages as before; the batch subscriber the same 200 rows (the stress messages' fields,
    in their order, without topic and seq) in a few messages, each under the byte bound.
    Without batch streams the batch subscriber gets nothing (this test then times out)."""
    with h.Server() as s:
        c = paused(s, 10)
        st = s.subscriber("stress")
        b = s.subscriber("batch:10000ms:1x")
        h.wait_subscribed(c, "stress")
        wait_streams(c, 1)
        seq0 = c.ok("status")["sequences"]["stress"]
        start = c.ok("status")["step"]
        c.ok("step", {"n": 2000, "wait": True})
        plain = [m[1] for m in drain(st)]
        assert [m["seq"] for m in plain] == list(range(seq0 + 1, seq0 + 201)), [m["seq"] for m in plain]
        first = (start // 10 + 1) * 10
        assert [m["step"] for m in plain] == list(range(first, start + 2001, 10))
        msgs = []
        while sum(len(m[1]["rows"]) for m in msgs) < 200:
            msgs.append(b.recv())
        assert not drain(b, 0.3)
        assert [m[0] for m in msgs] == ["batch:10000ms:1x"] * len(msgs)
        assert [m[1]["seq"] for m in msgs] == list(range(1, len(msgs) + 1))
        rows = [r for m in msgs for r in m[1]["rows"]]
        want = [{k: v for k, v in m.items() if k not in ("topic", "seq")} for m in plain]
        assert rows == want and [list(r) for r in rows] == [list(w) for w in want]
        # one message per 32 KiB of rows (a row is about 1 kB here), not one per row
        assert len(msgs) <= 200 // 10, len(msgs)
        sizes = [len(json.dumps(m[1], separators=(",", ":"))) for m in msgs]
        assert max(sizes) <= 32 * 1024 + 2 * max(len(json.dumps(r)) for r in rows), sizes
        info = batch_info(c)["streams"]
        assert info == [{"topic": "batch:10000ms:1x", "subscribers": 1, "interval_ms": 10000, "keep": 1,
                         "seq": len(msgs), "rows": 200}], info
        st.close()
        b.close()


def test_batch_keep_and_interval_while_running():
    """Running freely: a batch:20ms:1x subscriber gets contiguous steps and seqs, in messages
    sent as the interval passes (far below the byte bound, before any pause: a 16-cell tissue
    steps about 1.2 M times a second on this machine, so at stress every 500 steps a row of
    ~1 KB came 50 times in 20 ms and the 32 KiB bound, not the interval, sent each message;
    every 10000 steps it is 2 to 4 rows); a batch:20ms:3x
    one every third of the same rows; the stress topic itself, with no subscriber, is not
    published (its seq stays); unsubscribing ends a stream."""
    EVERY = 10000
    with h.Server() as s:
        c = paused(s, EVERY)
        b1 = s.subscriber("batch:20ms:1x")
        b3 = s.subscriber("batch:20ms:3x")
        wait_streams(c, 2)
        seq0 = c.ok("status")["sequences"]["stress"]
        c.ok("resume")
        got = []
        while sum(len(m[1]["rows"]) for m in got) < 30 or len(got) < 3:
            got.append(b1.recv())
        c.ok("pause")
        running = list(got)
        got += drain(b1)
        got3 = drain(b3)
        assert c.ok("status")["sequences"]["stress"] == seq0
        assert max(len(json.dumps(m[1])) for m in running) < 16 * 1024, [len(m[1]["rows"]) for m in running]
        assert [m[1]["seq"] for m in got] == list(range(1, len(got) + 1))
        steps = [r["step"] for m in got for r in m[1]["rows"]]
        assert steps == list(range(steps[0], steps[0] + EVERY * len(steps), EVERY)), steps[:20]
        steps3 = [r["step"] for m in got3 for r in m[1]["rows"]]
        assert [m[1]["seq"] for m in got3] == list(range(1, len(got3) + 1))
        assert len(steps3) >= 2 and steps3 == list(range(steps3[0], steps3[0] + 3 * EVERY * len(steps3), 3 * EVERY)), steps3
        assert set(steps3) <= set(steps), (steps3, steps)
        b3.close()
        wait_streams(c, 1)
        assert [x["topic"] for x in batch_info(c)["streams"]] == ["batch:20ms:1x"]
        b1.close()
        wait_streams(c, 0)


BAD = [
    ("batch:0ms:1x", "interval 0 out of range 1..10000"),
    ("batch:10001ms:1x", "interval 10001 out of range 1..10000"),
    ("batch:50ms:0x", "keep 0 out of range 1..1000000"),
    ("batch:50ms:1000001x", "keep 1000001 out of range 1..1000000"),
    ("batch:99999999999999999999ms:1x", "interval 99999999999999999999 out of range"),
    ("batch:050ms:1x", "expected interval: a decimal without sign or leading zero"),
    ("batch:-5ms:1x", "expected interval"),
    ("batch:50s:1x", "expected interval: a decimal without sign or leading zero, then \"ms\""),
    ("batch:50ms", "expected \":\" after interval"),
    ("batch:50ms:1", "expected keep"),
    ("batch:50ms:1xx", "unexpected characters after keep"),
    ("batch:", "expected interval"),
]


def test_batch_bad_subscriptions():
    """Each malformed batch subscription gets one message on its own topic frame: seq 0 and
    error -32602 saying what is wrong and the form; a warning event says the same; no stream
    opens; the server keeps stepping and a good subscription still works."""
    with h.Server() as s:
        c = s.client()
        c.ok("pause")
        ev = s.subscriber("event")
        h.wait_subscribed(c, "event")
        for topic, why in BAD:
            sub = s.subscriber(topic)
            t, hdr, frames = sub.recv()
            assert t == topic and hdr["seq"] == 0 and "rows" not in hdr and not frames, hdr
            assert hdr["error"]["code"] == -32602, hdr
            msg = hdr["error"]["message"]
            assert why in msg and "the form is batch:<interval>ms:<keep>x" in msg, (topic, msg)
            _, e, _ = ev.recv_until(lambda t, hd, f: hd["type"] == "warning")
            assert e["message"] == msg, (e, msg)
            sub.close()
        assert batch_info(c)["streams"] == []
        good = s.subscriber("batch:5ms:1x")
        wait_streams(c, 1)
        c.ok("step", {"n": 500, "wait": True})
        t, hdr, _ = good.recv()
        assert t == "batch:5ms:1x" and hdr["seq"] == 1 and hdr["rows"], hdr
        # prefixes that are not of the batch form are plain subscriptions, not refused
        plain = s.subscriber("batc")
        c.ok("step", {"n": 500, "wait": True})
        got = drain(plain)
        assert got and all(m[0] == "batch:5ms:1x" for m in got), [m[0] for m in got]
        ev.close()
        good.close()
        plain.close()


def test_form_is_documented():
    """The form and each field's unit and range, as the server parses them (its `stream`
    reply), are what PROTOCOL.md and the batch schema say."""
    with h.Server(args=["--paused"]) as s:
        info = batch_info(s.client())
    text = open(DOC, encoding="utf-8").read()
    section = text.split("\n### batch\n", 1)[1].split("\n## ", 1)[0]
    assert "`%s`" % info["form"] in section, info["form"]
    for f in info["fields"]:
        row = "| `%s` | `%s` | %d | %d | %s |" % (f["name"], f["unit"], f["min"], f["max"], f["doc"])
        assert row in section, "PROTOCOL.md's batch section lacks the row " + row
    pattern = h.SCHEMAS.by_name["common.json"]["$defs"]["batch_topic"]["properties"]["streams"]["items"][
        "properties"]["topic"]["pattern"]
    example = "batch:" + ":".join("%d%s" % (f["max"], f["unit"]) for f in info["fields"])
    assert re.match(pattern, example), (pattern, example)
    assert h.SCHEMAS.by_name["common.json"]["$defs"]["batch_topic"]["properties"]["form"]["const"] == info["form"]


if __name__ == "__main__":
    h.run_tests([test_batch_fewer_messages_same_rows, test_batch_keep_and_interval_while_running,
                 test_batch_bad_subscriptions, test_form_is_documented])
