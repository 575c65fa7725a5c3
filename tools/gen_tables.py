#!/usr/bin/python3
"""Write (or, with --check, verify) every file made from the project's tables.

Two tables feed it:
  - the parameter table, TD_PARAM_ROWS in include/tissued/engine.h, read through
    `tissued run --params-json`;
  - the command specs, protocol/commands/NAME.json: one file per JSON-RPC command (its name,
    summary, role, whether it mutates and when its reply is deferred, its params with type,
    requirement, range, choices and doc, and its result schema).

Generated from them:
  src/server/commands.def              the server's command table and its param tables
                                       (included by src/server/commands.c; handler bound by name)
  protocol/schemas/requests/NAME.json  request schema of each command
  protocol/schemas/results/NAME.json   result schema of each command
  protocol/schemas/common.json         $defs.params and $defs.params_subset (the live
                                       parameters); the rest of the file is hand-written
  protocol/PROTOCOL.md                 the command table between the "generated: commands"
                                       markers; the rest is hand-written

Adding a command = protocol/commands/NAME.json + its handler (a function with the
srv_handler signature named by the spec's "handler"), then run this script.

usage: tools/gen_tables.py [--check] TISSUED_EXE [SOURCE_ROOT]
  --check   change nothing; exit 1 and name every file that is not current
After changing a parameter row or a command spec:
  ninja -C build && tools/gen_tables.py build/src/cli/tissued && ninja -C build
"""
import json
import os
import re
import subprocess
import sys

SCHEMA_URI = "https://json-schema.org/draft/2020-12/schema"
ID_BASE = "https://tissued.invalid/protocol/1.0/"
ID_REF = {"$ref": "/protocol/1.0/common.json#/$defs/id"}

# JSON type of a param -> the C enum of src/server/commands.h
ARG_TYPES = {"integer": "SRV_ARG_INT", "number": "SRV_ARG_NUMBER", "boolean": "SRV_ARG_BOOL",
             "string": "SRV_ARG_STRING", "object": "SRV_ARG_OBJECT", "array": "SRV_ARG_ARRAY"}
ROLES = {"controller": "SRV_ROLE_CONTROLLER", "observer": "SRV_ROLE_OBSERVER"}
DEFERS = {"never": "SRV_DEFERS_NEVER", "with_wait": "SRV_DEFERS_WITH_WAIT",
          "always": "SRV_DEFERS_ALWAYS"}
PARAMS_FROM = ("live_parameters",)

SPEC_KEYS = {"name", "summary", "description", "handler", "role", "mutates", "defers", "params",
             "params_from", "params_rule", "result_description", "result"}
SPEC_REQUIRED = {"name", "summary", "description", "handler", "mutates", "params", "result"}
PARAM_KEYS = {"name", "type", "required", "min", "max", "choices", "min_length", "schema", "doc"}

DOC_BEGIN = "<!-- generated: commands (tools/gen_tables.py from protocol/commands/) -->"
DOC_END = "<!-- end generated: commands -->"


class SpecError(Exception):
    pass


def load_specs(root):
    folder = os.path.join(root, "protocol", "commands")
    specs = []
    for f in sorted(os.listdir(folder)):
        if not f.endswith(".json"):
            continue
        path = os.path.join(folder, f)
        try:
            spec = json.load(open(path, encoding="utf-8"))
        except ValueError as e:
            raise SpecError("%s: not JSON: %s" % (path, e))
        check_spec(spec, f[:-5], path)
        specs.append(spec)
    if not specs:
        raise SpecError("no command specs in " + folder)
    return specs


def check_spec(s, stem, path):
    def bad(msg):
        raise SpecError("%s: %s" % (path, msg))
    if not isinstance(s, dict):
        bad("must be an object")
    if set(s) - SPEC_KEYS:
        bad("unknown keys %s" % sorted(set(s) - SPEC_KEYS))
    if SPEC_REQUIRED - set(s):
        bad("missing keys %s" % sorted(SPEC_REQUIRED - set(s)))
    if s["name"] != stem:
        bad("name %r differs from the file name" % s["name"])
    if s.get("role", "controller") not in ROLES:
        bad("role must be one of %s" % sorted(ROLES))
    if s.get("defers", "never") not in DEFERS:
        bad("defers must be one of %s" % sorted(DEFERS))
    if s.get("params_from") not in (None,) + PARAMS_FROM:
        bad("params_from must be one of %s" % (PARAMS_FROM,))
    if not isinstance(s["mutates"], bool):
        bad("mutates must be true or false")
    if s.get("role") == "observer" and s["mutates"]:
        bad("an observer command must not mutate")
    names = set()
    for p in s["params"]:
        if set(p) - PARAM_KEYS:
            bad("param %s: unknown keys %s" % (p.get("name"), sorted(set(p) - PARAM_KEYS)))
        for k in ("name", "type", "required", "doc"):
            if k not in p:
                bad("param %s: missing %r" % (p.get("name"), k))
        if p["name"] in names:
            bad("param %s twice" % p["name"])
        names.add(p["name"])
        if p["type"] not in ARG_TYPES:
            bad("param %s: type must be one of %s" % (p["name"], sorted(ARG_TYPES)))
        if ("min" in p) != ("max" in p):
            bad("param %s: give min and max together" % p["name"])
        if "min" in p and p["type"] not in ("integer", "number"):
            bad("param %s: min/max are for numbers" % p["name"])
        if ("choices" in p or "min_length" in p) and p["type"] != "string":
            bad("param %s: choices/min_length are for strings" % p["name"])
    if s.get("defers") == "with_wait" and "wait" not in names:
        bad("defers with_wait needs a boolean param \"wait\"")


# ---- the C table ----

def c_str(s):
    return json.dumps(s, ensure_ascii=True)


def c_num(x):
    return repr(float(x))


def gen_c(specs):
    out = ["/* Generated by tools/gen_tables.py from protocol/commands/NAME.json: do not edit.",
           "   Included once, by commands.c after its handlers: the params of each command and",
           "   the command table, one row per spec file. */", ""]
    for s in specs:
        if not s["params"]:
            continue
        for p in s["params"]:
            if "choices" in p:
                out.append("static const char *const %s_%s_choices[] = {%s, NULL};" % (
                    s["name"], p["name"], ", ".join(c_str(c) for c in p["choices"])))
        out.append("static const srv_arg %s_args[] = {" % s["name"])
        for p in s["params"]:
            lo, hi = (c_num(p["min"]), c_num(p["max"])) if "min" in p else ("1", "0")
            out.append("    {.name = %s, .type = %s, .required = %s, .min = %s, .max = %s," % (
                c_str(p["name"]), ARG_TYPES[p["type"]], "true" if p["required"] else "false", lo, hi))
            out.append("     .choices = %s, .min_length = %d," % (
                "%s_%s_choices" % (s["name"], p["name"]) if "choices" in p else "NULL",
                p.get("min_length", 0)))
            out.append("     .help = %s}," % c_str(p["doc"]))
        out.append("    {.name = NULL},")
        out.append("};")
        out.append("")
    out.append("static const srv_command commands[] = {")
    for s in specs:
        out.append("    {.name = %s, .handler = %s, .args = %s, .open_params = %s," % (
            c_str(s["name"]), s["handler"], "%s_args" % s["name"] if s["params"] else "NULL",
            "true" if s.get("params_from") else "false"))
        out.append("     .mutates = %s, .defers = %s, .role = %s," % (
            "true" if s["mutates"] else "false", DEFERS[s.get("defers", "never")],
            ROLES[s.get("role", "controller")]))
        out.append("     .help = %s}," % c_str(s["summary"]))
    out.append("};")
    return "\n".join(out) + "\n"


# ---- the schemas ----

def param_schema(row):
    """Schema of one parameter-table row."""
    if "enum" in row:
        return {"enum": row["enum"]}
    return {"type": row["type"]}


def arg_schema(p):
    """Schema of one command param, from its spec."""
    if "choices" in p:
        s = {"enum": p["choices"]}
    else:
        s = {"type": p["type"]}
    if "min" in p:
        s["minimum"] = p["min"]
        s["maximum"] = p["max"]
    if p.get("min_length"):
        s["minLength"] = p["min_length"]
    s.update(p.get("schema", {}))
    s["description"] = p["doc"]
    return s


def request_schema(s, live_props):
    params = {"type": "object"}
    if s.get("params_from") == "live_parameters":
        params["properties"] = live_props
        params["additionalProperties"] = False
    elif s["params"]:
        params["properties"] = {p["name"]: arg_schema(p) for p in s["params"]}
        params["additionalProperties"] = False
        params["required"] = [p["name"] for p in s["params"] if p["required"]]
    else:
        params["maxProperties"] = 0
    if "params_rule" in s:
        params.update(s["params_rule"].get("schema", {}))
    required = ["jsonrpc", "method"]
    if any(p["required"] for p in s["params"]):
        required.append("params")
    return {
        "$schema": SCHEMA_URI,
        "$id": ID_BASE + "requests/%s.json" % s["name"],
        "title": "%s request" % s["name"],
        "description": s["description"],
        "type": "object",
        "properties": {"jsonrpc": {"const": "2.0"}, "id": ID_REF,
                       "method": {"const": s["name"]}, "params": params},
        "required": required,
        "additionalProperties": False,
    }


def result_schema(s):
    return {
        "$schema": SCHEMA_URI,
        "$id": ID_BASE + "results/%s.json" % s["name"],
        "title": "%s result" % s["name"],
        "description": s.get("result_description", "Successful reply to " + s["name"]),
        "type": "object",
        "properties": {"jsonrpc": {"const": "2.0"}, "id": ID_REF, "result": s["result"]},
        "required": ["jsonrpc", "id", "result"],
        "additionalProperties": False,
    }


def dumps(doc):
    return json.dumps(doc, indent=2) + "\n"


# ---- PROTOCOL.md's command table ----

def slug(heading):
    """GitHub's anchor of a heading."""
    return re.sub(r"[^a-z0-9 _-]", "", heading.strip().lower()).replace(" ", "-")


def anchor(name, text):
    """The anchor of the first ### heading naming the command (e.g. "### pause, resume")."""
    for h in re.findall(r"^### (.+)$", text, re.M):
        if name in re.split(r"[ ,:]+", h):
            return slug(h)
    raise SpecError("protocol/PROTOCOL.md has no ### heading for the command %s" % name)


def doc_table(specs, text):
    lines = [DOC_BEGIN, "",
             "| command | role | mutates | reply | params | what |",
             "|---|---|---|---|---|---|"]
    reply = {"never": "at once", "with_wait": "with `wait`: when done",
             "always": "over a socket: when done"}
    for s in specs:
        if s.get("params_from") == "live_parameters":
            ps = "live parameter names"
        else:
            ps = ", ".join("`%s%s`" % (p["name"], "" if p["required"] else "?")
                           for p in s["params"]) or "none"
        if "params_rule" in s:
            ps += " (%s)" % s["params_rule"]["doc"]
        lines.append("| [`%s`](#%s) | %s | %s | %s | %s | %s |" % (
            s["name"], anchor(s["name"], text), s.get("role", "controller"),
            "yes" if s["mutates"] else "no", reply[s.get("defers", "never")], ps, s["summary"]))
    lines += ["", DOC_END]
    return "\n".join(lines)


def splice_doc(text, table, path):
    a, b = text.find(DOC_BEGIN), text.find(DOC_END)
    if a < 0 or b < a:
        raise SpecError("%s lacks the markers %r ... %r" % (path, DOC_BEGIN, DOC_END))
    return text[:a] + table + text[b + len(DOC_END):]


def generate(rows, specs, root):
    """{path: new text or None (to delete)} for every generated file."""
    live = [r for r in rows if r["live"]]
    props = {r["name"]: param_schema(r) for r in live}
    out = {}
    join = os.path.join

    path = join(root, "protocol", "schemas", "common.json")
    doc = json.load(open(path, encoding="utf-8"))
    doc["$defs"]["params"]["properties"] = props
    doc["$defs"]["params"]["required"] = [r["name"] for r in live]
    doc["$defs"]["params_subset"]["properties"] = props
    out[path] = dumps(doc)

    out[join(root, "src", "server", "commands.def")] = gen_c(specs)
    names = {s["name"] for s in specs}
    for kind, make in (("requests", lambda s: request_schema(s, props)), ("results", result_schema)):
        folder = join(root, "protocol", "schemas", kind)
        for s in specs:
            out[join(folder, s["name"] + ".json")] = dumps(make(s))
        for f in os.listdir(folder):  # a schema whose command is gone
            if f.endswith(".json") and f[:-5] not in names:
                out[join(folder, f)] = None

    path = join(root, "protocol", "PROTOCOL.md")
    text = open(path, encoding="utf-8").read()
    out[path] = splice_doc(text, doc_table(specs, text), path)
    return out


def main(argv):
    check = "--check" in argv
    args = [a for a in argv if a != "--check"]
    if not args:
        print(__doc__, file=sys.stderr)
        return 2
    exe = args[0]
    root = args[1] if len(args) > 1 else os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    rows = json.loads(subprocess.run([exe, "run", "--params-json"], capture_output=True,
                                     text=True, check=True).stdout)
    try:
        specs = load_specs(root)
        files = generate(rows, specs, root)
    except SpecError as e:
        print("gen_tables: %s" % e, file=sys.stderr)
        return 1
    stale = []
    for path, text in files.items():
        old = open(path, encoding="utf-8").read() if os.path.exists(path) else None
        if old == text:
            continue
        stale.append(os.path.relpath(path, root) + (" (to delete)" if text is None else ""))
        if check:
            continue
        if text is None:
            os.remove(path)
        else:
            with open(path, "w", encoding="utf-8") as f:
                f.write(text)
    if check and stale:
        print("not current (run tools/gen_tables.py %s): %s" % (exe, ", ".join(stale)),
              file=sys.stderr)
        return 1
    print("%s: %d parameter rows, %d commands; %s" % (
        "check" if check else "generate", len(rows), len(specs),
        "all current" if not stale else ("rewrote " + ", ".join(stale))))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
