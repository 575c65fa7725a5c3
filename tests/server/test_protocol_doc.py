"""protocol/PROTOCOL.md matches the schemas and the server: every worked
example validates against protocol/schemas, every command and topic has one,
and the documented error codes and commands are the server's. The command specs
(protocol/commands/NAME.json) are what the server serves and enforces."""
import json
import os
import re
import subprocess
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
        h.SCHEMAS.validate(h.stream_schema(topic), json.loads(header))
        topics.add(topic.split(":")[0])
    assert topics == {"stress", "snapshot", "event", "frame", "batch"}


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
        # the lists that name parameters, fixed quantities and roles say exactly what the tables do
        live = [p["name"] for p in hp["parameters"] if p["live"]]
        fixed = [p["name"] for p in hp["parameters"] if not p["live"]]
        m = re.search(r"Every parameter of the engine is live\s*\(([^)]*)\); the scene-fixed ones \(([^)]*)\)",
                      text)
        assert m, "PROTOCOL.md's set section lost its lists"
        assert re.findall(r"`(\w+)`", m.group(1)) == live, (m.group(1), live)
        assert sorted(re.findall(r"`(\w+)`", m.group(2))) == sorted(fixed), (m.group(2), fixed)
        fx = h.SCHEMAS.by_name["common.json"]["$defs"]["fixed"]
        assert sorted(fx["properties"]) == sorted(fx["required"]) == sorted(fixed), fx
        assert sorted(h.SCHEMAS.by_name["common.json"]["$defs"]["fixed_subset"]["properties"]) == sorted(fixed)
        observers = sorted(c["name"] for c in hp["commands"] if c["role"] == "observer")
        m = re.search(r"^\| observer \| ([^|]*) \|", text, re.M)
        assert m and sorted(re.findall(r"`(\w+)`", m.group(1))) == observers, (m and m.group(1), observers)


SPEC_DIR = os.path.join(h.ROOT, "protocol", "commands")


def specs():
    return [json.load(open(os.path.join(SPEC_DIR, f), encoding="utf-8"))
            for f in sorted(os.listdir(SPEC_DIR)) if f.endswith(".json")]


def test_help_is_the_specs():
    """help (read from the server's compiled table) says exactly what the spec files say."""
    with h.Server(args=["--paused"]) as s:
        served = {c["name"]: c for c in s.client().ok("help")["commands"]}
    want = {}
    for sp in specs():
        params = []
        for p in sp["params"]:
            q = {"name": p["name"], "type": p["type"], "required": p["required"], "help": p["doc"]}
            for k in ("min", "max", "choices", "min_length"):
                if k in p:
                    q[k] = p[k]
            params.append(q)
        want[sp["name"]] = {"name": sp["name"], "mutates": sp["mutates"],
                            "role": sp.get("role", "controller"), "defers": sp.get("defers", "never"),
                            "help": sp["summary"], "params": params}
        if sp.get("params_from"):
            want[sp["name"]]["params_note"] = served.get(sp["name"], {}).get("params_note")
            assert want[sp["name"]]["params_note"], sp["name"]
    assert set(served) == set(want), set(served) ^ set(want)
    for name in want:
        assert served[name] == want[name], (name, served[name], want[name])


def bad_values(p):
    """Values of param p that its spec refuses, each with the reason."""
    out = []
    if "min" in p:
        out.append((p["min"] - max(1, abs(p["min"])), "below min"))
        out.append((p["max"] * 2 + 1, "above max"))
    if "choices" in p:
        out.append(("not-" + p["choices"][0], "not a choice"))
    if p.get("min_length"):
        out.append(("x" * (p["min_length"] - 1), "too short"))
    wrong = {"integer": "1", "number": "1", "boolean": 1, "string": 1, "object": [], "array": {}}
    out.append((wrong[p["type"]], "wrong type"))
    if p["type"] == "integer":
        out.append((1.5, "not an integer"))
    return out


def valid_value(p):
    if "choices" in p:
        return p["choices"][0]
    if "min" in p:
        return p["min"]
    return {"integer": 1, "number": 1.0, "boolean": False, "string": "x" * max(1, p.get("min_length", 1)),
            "object": {}, "array": []}[p["type"]]


def test_dispatcher_enforces_specs():
    """Every constraint a spec declares is refused with -32602 naming the param, before the
    handler runs (the tissue does not move, nothing is written), for every command."""
    with h.Server(args=["--paused"]) as s:
        c = s.client()
        step0 = c.ok("status")["step"]
        n = 0
        for sp in specs():
            req = {p["name"]: valid_value(p) for p in sp["params"] if p["required"]}
            for p in sp["params"]:
                for value, why in bad_values(p):
                    params = dict(req)
                    params[p["name"]] = value
                    e = c.error(sp["name"], params, code=-32602)
                    assert p["name"] in e["message"], (sp["name"], p["name"], why, e)
                    n += 1
                if p["required"]:
                    params = {k: v for k, v in req.items() if k != p["name"]}
                    e = c.error(sp["name"], params, code=-32602)
                    assert p["name"] in e["message"], (sp["name"], p["name"], "missing", e)
                    n += 1
            if not sp["params"] and not sp.get("params_from"):
                e = c.error(sp["name"], {"x": 1}, code=-32602)
                assert "x" in e["message"], (sp["name"], e)
                n += 1
            # a deferred reply cannot be one of a batch's replies
            if sp.get("defers", "never") != "never":
                params = dict(req)
                if sp["defers"] == "with_wait":
                    params.update({"wait": True, **({"steps": 10**9} if sp["name"] == "run_until" else {})})
                s_req = c.request(sp["name"], params)
                c.send_raw(json.dumps([s_req]))
                rep = c.recv_json(5.0)
                assert isinstance(rep, list) and rep[0]["error"]["code"] == -32602, (sp["name"], rep)
                assert "batch" in rep[0]["error"]["message"], rep
                n += 1
        assert n >= sum(len(sp["params"]) for sp in specs()), n  # at least a wrong type each
        st = c.ok("status")
        assert st["step"] == step0 and st["state"] == "paused", st


def test_usage_is_serve_help():
    """The usage block at the top of this document is `tissued serve --help`'s synopsis, and
    that synopsis names every option the help describes (with the same argument)."""
    out = subprocess.run([h.tissued_binary(), "serve", "--help"], capture_output=True, text=True,
                         timeout=h.scaled(30))
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("usage: tissued serve "), lines[0]
    n = next(i for i, l in enumerate(lines) if l.startswith("  --"))
    synopsis = re.findall(r"\[([^\]]+)\]", " ".join(lines[:n]))
    described = [m.group(1) + (" " + m.group(2) if m.group(2) else "")
                 for m in (re.match(r"  (--[\w-]+)(?: ([A-Z]+))?", l) for l in lines[n:]) if m]
    for opt in described:  # "--log-level debug|info|..." is described as "--log-level"
        assert any(g == opt or g.startswith(opt + " ") for g in synopsis), \
            "tissued serve --help describes %s but its synopsis leaves it out" % opt
    m = re.search(r"^```\n(tissued serve .*?)^```", open(DOC, encoding="utf-8").read(), re.S | re.M)
    assert m, "PROTOCOL.md has no usage block of tissued serve"
    assert re.findall(r"\[([^\]]+)\]", m.group(1)) == synopsis, (m.group(1), synopsis)


if __name__ == "__main__":
    h.run_tests([test_examples_validate, test_event_types, test_doc_matches_server,
                 test_help_is_the_specs, test_dispatcher_enforces_specs, test_usage_is_serve_help])
