#!/usr/bin/python3
"""docs/SCENE.md stays true: every parameter of `tissued run --params` (the
live-parameter table) has a row in its section's table with the same default
and range, and the documented defaults of the other keys match the canonical
form of the empty scene (`tissued run --check` of {}).

usage: test_docs.py TISSUED_EXE SOURCE_ROOT
"""
import json
import re
import subprocess
import sys
from fractions import Fraction

EXE, ROOT = sys.argv[1], sys.argv[2]
failures = []


def check(cond, what):
    if not cond:
        failures.append(what)
        print("FAIL:", what, file=sys.stderr)


def number(text):
    text = text.strip().strip("`").replace(" ", "")
    if "/" in text:
        return float(Fraction(text))
    if "^" in text:
        base, exp = text.split("^")
        return float(int(base) ** int(exp))
    return float(text)


def doc_tables():
    """{section: {key: (default, range)}} from the '## `section`' tables."""
    tables, section = {}, None
    with open(f"{ROOT}/docs/SCENE.md") as f:
        for line in f:
            m = re.match(r"^## `([\w.]+)`", line)
            if m:
                section = m.group(1)
                tables.setdefault(section, {})
                continue
            if line.startswith("## "):
                section = None
            m = re.match(r"^\| `(\w+)` \| ([^|]*) \| ([^|]*) \|", line)
            if section and m and m.group(1) not in tables[section]:
                tables[section][m.group(1)] = (m.group(2).strip(), m.group(3).strip())
    return tables


def parse_range(text):
    m = re.search(r"([\[(])\s*([-\d.e+^ ]+?),\s*([-\d.e+^ ]+?)\s*([\])])", text)
    if not m:
        return None
    return m.group(1), number(m.group(2)), number(m.group(3)), m.group(4)


tables = doc_tables()
out = subprocess.run([EXE, "run", "--params"], capture_output=True, text=True, check=True).stdout
rows = 0
for line in out.splitlines()[1:]:
    m = re.match(r"^(\S+)\s+(tissue|dynamics)\s+(\S+, \S+|euler\|heun)\s+(\S+)\s", line)
    check(m is not None, f"--params line not understood: {line!r}")
    if not m:
        continue
    rows += 1
    name, section, rng, default = m.groups()
    doc = tables.get(section, {}).get(name)
    check(doc is not None, f"docs/SCENE.md: {section}.{name} is not documented")
    if not doc:
        continue
    doc_default, doc_range = doc
    if name == "integrator":
        check(default in doc_default and "heun" in doc_range, f"{name}: {doc}")
        continue
    check(abs(number(doc_default) - float(default)) <= 1e-5 * abs(float(default)),
          f"{section}.{name}: docs default {doc_default}, table {default}")
    check(parse_range(doc_range) == parse_range(rng),
          f"{section}.{name}: docs range {doc_range}, table {rng}")
check(rows == len(out.splitlines()) - 1 and rows >= 16, f"{rows} parameters understood")

# The other documented defaults against the canonical empty scene.
canon = json.loads(subprocess.run([EXE, "run", "--check", "-"], input="{}", capture_output=True,
                                  text=True, check=True).stdout)
t = tables.get("tissue", {})
check(number(t["cells"][0]) == canon["tissue"]["cells"], "tissue.cells default")
check(number(t["bidispersity"][0]) == canon["tissue"]["bidispersity"], "bidispersity default")
check(number(t["seed"][0]) == canon["tissue"]["seed"], "seed default")
for key in ("every", "snapshot_every"):
    check(number(tables["observe"][key][0]) == canon["observe"][key], f"observe.{key} default")
check(tables["observe"]["stage_ends"][0] == "true" and canon["observe"]["stage_ends"] is True,
      "observe.stage_ends default")
check(canon["protocol"] == [{"set": {}, "for": {"strain": 1}}], "default protocol")
check(tables["observe"]["per_replica"][0] == "false" and canon["observe"]["per_replica"] is False,
      "observe.per_replica default")
check(number(tables["ensemble"]["replicas"][0]) == canon["ensemble"]["replicas"] == 1,
      "ensemble.replicas default")
# observe.steady: every key documented with the canonical default, and its range's ends are
# what the parser takes (the ends accepted, just past them refused)
st = tables.get("observe.steady", {})
check(set(st) == set(canon["observe"].get("steady", {})),
      f"observe.steady keys: docs {sorted(st)}, scene {sorted(canon['observe'].get('steady', {}))}")
for key, (doc_default, doc_range) in st.items():
    check(number(doc_default) == canon["observe"]["steady"].get(key), f"observe.steady.{key} default")
    rng = parse_range(doc_range)
    check(rng is not None and rng[0] == "[" and rng[3] == "]", f"observe.steady.{key} range {doc_range}")
    if not rng:
        continue
    step = 1 if "integer" in doc_range else 1e-9 * max(1.0, abs(rng[2]))
    for value, ok in ((rng[1], True), (rng[2], True), (rng[1] - step, False), (rng[2] + 10 * step, False)):
        v = int(value) if "integer" in doc_range else value
        p = subprocess.run([EXE, "run", "--check", "-"], capture_output=True, text=True,
                           input=json.dumps({"observe": {"steady": {key: v}}}))
        check((p.returncode == 0) == ok and (ok or f"observe.steady.{key}" in p.stderr),
              f"observe.steady.{key} = {v!r}: exit {p.returncode} {p.stderr.strip()}")
# prepare: its table is the one whose keys are v, Dr, time, relax_time with the prepare
# defaults; read it from the lines after the prepare paragraph.
with open(f"{ROOT}/docs/SCENE.md") as f:
    text = f.read()
prep = text[text.index("`prepare` (the paper's preparation"):]
for key in ("v", "Dr", "time", "relax_time", "motility_weight_sum"):
    m = re.search(r"^\| `%s` \| ([^|]*) \|" % key, prep, re.M)
    check(m and number(m.group(1)) == canon["tissue"]["prepare"][key], f"prepare.{key} default")

if failures:
    print(f"{len(failures)} failure(s)", file=sys.stderr)
    sys.exit(1)
print(f"docs/SCENE.md: {rows} parameters and the other defaults agree with the code")
