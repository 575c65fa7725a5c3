#!/usr/bin/python3
"""Write (or, with --check, verify) the parts of protocol/schemas that list the parameters,
from the parameter table itself (`tissued run --params-json`, i.e. TD_PARAM_ROWS in
include/tissued/engine.h).

Generated: in common.json, $defs.params (every live parameter, all required) and
$defs.params_subset (any of them); in requests/set.json, the params' properties. The rest of
those files is hand-written and left as it is.

usage: tools/gen_tables.py [--check] TISSUED_EXE [SOURCE_ROOT]
  --check   change nothing; exit 1 and name every file that is not current
After adding or changing a parameter row: ninja -C build && tools/gen_tables.py build/src/cli/tissued
"""
import json
import os
import subprocess
import sys


def param_schema(row):
    if "enum" in row:
        return {"enum": row["enum"]}
    return {"type": row["type"]}


def generate(rows, root):
    """{path: new text} for every generated file."""
    live = [r for r in rows if r["live"]]
    props = {r["name"]: param_schema(r) for r in live}
    out = {}

    path = os.path.join(root, "protocol", "schemas", "common.json")
    doc = json.load(open(path, encoding="utf-8"))
    doc["$defs"]["params"]["properties"] = props
    doc["$defs"]["params"]["required"] = [r["name"] for r in live]
    doc["$defs"]["params_subset"]["properties"] = props
    out[path] = json.dumps(doc, indent=2) + "\n"

    path = os.path.join(root, "protocol", "schemas", "requests", "set.json")
    doc = json.load(open(path, encoding="utf-8"))
    doc["properties"]["params"]["properties"] = props
    out[path] = json.dumps(doc, indent=2) + "\n"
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
    stale = []
    for path, text in generate(rows, root).items():
        old = open(path, encoding="utf-8").read()
        if old == text:
            continue
        stale.append(os.path.relpath(path, root))
        if not check:
            with open(path, "w", encoding="utf-8") as f:
                f.write(text)
    if check and stale:
        print("not current (run tools/gen_tables.py %s): %s" % (exe, ", ".join(stale)),
              file=sys.stderr)
        return 1
    print("%s: %d parameter rows; %s" % ("check" if check else "generate", len(rows),
          "all current" if not stale else ("rewrote " + ", ".join(stale))))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
