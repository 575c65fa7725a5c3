"""protocol/PROTOCOL.md matches the schemas and the server: every worked
example validates against protocol/schemas, every command and topic has one,
and the documented error codes and commands are the server's."""
import json
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402

sys.path.insert(0, os.path.join(h.ROOT, "clients", "python"))
from tissued_client import errors  # noqa: E402

DOC = os.path.join(h.ROOT, "protocol", "PROTOCOL.md")
H5_COMMANDS = {"record", "checkpoint", "restore"}  # documented by the HDF5 layer


def blocks(kind):
    text = open(DOC, encoding="utf-8").read()
    return re.findall(r"```%s\n(.*?)```" % kind, text, re.S)


def test_examples_validate():
    methods = set()
    for b in blocks("jsonrpc"):
        req_text, rep_text = b.split("\n← ", 1)
        assert req_text.startswith("→ ")
        req, rep = json.loads(req_text[2:]), json.loads(rep_text)
        h.SCHEMAS.validate("request.json", req)
        if "error" not in rep:  # examples of refused requests break their schema on purpose
            h.SCHEMAS.validate("requests/%s.json" % req["method"], req)
        assert rep["id"] == req["id"]
        h.validate_reply(req["method"], rep)
        methods.add(req["method"])
    with_schema = {f[:-5] for f in os.listdir(os.path.join(h.SCHEMA_DIR, "requests"))}
    assert methods <= with_schema and with_schema - H5_COMMANDS <= methods, (methods ^ with_schema)
    topics = set()
    for b in blocks("stream"):
        topic, header = b.split("\n", 1)
        h.SCHEMAS.validate("streams/%s.json" % topic, json.loads(header))
        topics.add(topic)
    assert topics == {"stress", "snapshot", "event"}


def test_event_types():
    """Every event type the server's sources publish is in the schema and in this document."""
    enum = set(h.SCHEMAS.by_name["streams/event.json"]["properties"]["type"]["enum"])
    src = os.path.join(h.ROOT, "src", "server")
    published = set()
    for f in os.listdir(src):
        if f.endswith(".c"):
            published |= set(re.findall(r'srv_stream_event\(srv, "(\w+)"', open(os.path.join(src, f)).read()))
    assert published and published <= enum, published - enum
    text = open(DOC, encoding="utf-8").read()
    for t in enum:
        assert "`%s`" % t in text, t


def test_doc_matches_server():
    with h.Server(args=["--paused"]) as s:
        c = s.client()
        hp = c.ok("help")
        served = {x["name"] for x in hp["commands"]}
        with_schema = {f[:-5] for f in os.listdir(os.path.join(h.SCHEMA_DIR, "requests"))}
        assert served - H5_COMMANDS <= with_schema <= served, served ^ with_schema
        text = open(DOC, encoding="utf-8").read()
        for name in served:
            assert "`%s`" % name in text, name
        documented = {int(m) for m in re.findall(r"^\| (-32\d\d\d) \|", text, re.M)}
        assert documented == {e["code"] for e in hp["error_codes"]}, documented
        # the error table (include/tissued/rpc_errors.h) is the one source: PROTOCOL.md's rows
        # say the same name and meaning, and the Python client knows every code by that name
        for e in hp["error_codes"]:
            row = "| %d | %s | %s |" % (e["code"], e["name"], e["doc"])
            assert row in text, "PROTOCOL.md lacks the row " + row
            cls = errors._BY_CODE.get(e["code"])
            assert cls is not None and cls.name == e["name"], (e, cls)
        assert set(errors._BY_CODE) == {e["code"] for e in hp["error_codes"]}
        # observers (read-only connections) may call only commands that change nothing
        for cmd in hp["commands"]:
            assert cmd["role"] in ("observer", "controller"), cmd
            assert cmd["role"] == "controller" or not cmd["mutates"], cmd["name"]
        schema_codes = set(h.SCHEMAS.by_name["error.json"]["properties"]["error"]["properties"]["code"]["enum"])
        assert schema_codes == documented
        for p in hp["parameters"]:
            assert "`%s`" % p["name"] in text, p["name"]


if __name__ == "__main__":
    h.run_tests([test_examples_validate, test_event_types, test_doc_matches_server])
