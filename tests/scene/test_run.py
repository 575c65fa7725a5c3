#!/usr/bin/python3
"""`tissued run` end to end: usage, bad scenes (exit 2 with the key's path on
stderr), determinism (same seed: byte-identical stdout; other seed: different),
stage boundaries in the output, the blow-up scene (exit 3, a message naming
the step and cause, no NaN printed), the example scenes in scenes/.

usage: test_run.py TISSUED_EXE SOURCE_ROOT
"""
import json
import math
import os
import re
import subprocess
import tempfile
import sys

EXE, ROOT = sys.argv[1], sys.argv[2]
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "include"))
from run_interrupt import interrupt_run  # noqa: E402
failures = []

SMALL = {"tissue": {"cells": 16, "prepare": {"time": 0.5, "relax_time": 0.2}}}


def run(args, stdin=None, timeout=60):
    p = subprocess.run([EXE, "run"] + args, input=stdin, capture_output=True, text=True,
                       timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def scene(extra):
    s = json.loads(json.dumps(SMALL))
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(s.get(k), dict):
            s[k].update(v)
        else:
            s[k] = v
    return json.dumps(s)


def check(cond, what):
    if not cond:
        failures.append(what)
        print("FAIL:", what, file=sys.stderr)


def samples(out):
    return [json.loads(line) for line in out.splitlines()]


def test_usage():
    rc, out, _ = run(["--help"])
    check(rc == 0 and "exit status" in out and "SCENE" in out, "--help")
    rc, _, err = run(["--bogus"])
    check(rc == 2 and "--bogus" in err, "unknown option -> 2")
    rc, _, err = run(["/nonexistent.json"])
    check(rc == 2 and "/nonexistent.json: cannot open" in err, "missing file -> 2")
    check(err.count("/nonexistent.json") == 1, "the file is named once: " + err)
    with tempfile.TemporaryDirectory() as d:
        rc, _, err = run([d])
        check(rc == 2 and "is a directory" in err, "a directory -> 2: " + err)
        empty = os.path.join(d, "empty.json")
        with open(empty, "w") as f:
            f.write("  \n")
        rc, _, err = run([empty])
        check(rc == 2 and "empty" in err, "an empty file -> 2: " + err)
    rc, _, err = run(["a.json", "b.json"])
    check(rc == 2, "two scenes -> 2")
    rc, out, _ = run(["--params"])
    check(rc == 0 and all(n in out for n in ["p0", "kA", "kP", "v", "Dr", "l_T1",
          "t1_new_length", "shear_rate", "dt", "zeta", "motility_weight_sum",
          "max_move_fraction", "max_substeps", "integrator"]), "--params lists all")
    top = subprocess.run([EXE, "--help"], capture_output=True, text=True)
    check(top.returncode == 0 and "run" in top.stdout, "tissued --help")
    top = subprocess.run([EXE, "frobnicate"], capture_output=True, text=True)
    check(top.returncode == 2 and "frobnicate" in top.stderr, "unknown command -> 2")


def test_params_json():
    """--params-json prints the table's numbers exactly: the seed's maximum is 2^53, the largest
    seed the scene parser accepts (cJSON's printer once made it 9.00719925474099e+15), and the
    integer rows' numbers are JSON integers."""
    p = subprocess.run([EXE, "run", "--params-json"], capture_output=True, text=True, timeout=30)
    check(p.returncode == 0, f"--params-json: exit {p.returncode}")
    rows = {r["name"]: r for r in json.loads(p.stdout)}
    check(rows["seed"]["max"] == 2**53 and isinstance(rows["seed"]["max"], int),
          f"seed max printed as {rows['seed']['max']!r}, the table says 2^53")
    for r in rows.values():
        if r["type"] == "integer":
            for k in ("min", "max", "default"):
                check(isinstance(r[k], int), f"{r['name']}.{k} = {r[k]!r} is not a JSON integer")
    quick = os.path.join(ROOT, "scenes", "quick.json")
    top = rows["seed"]["max"]
    rc, _, err = run(["--check", "--set", f"tissue.seed={top}", quick])
    check(rc == 0, f"seed = the printed maximum {top} refused: {err!r}")
    rc, _, err = run(["--check", "--set", f"tissue.seed={top + 2}", quick])
    check(rc == 2 and "tissue.seed" in err, f"seed above the printed maximum: exit {rc}, {err!r}")
    # and every row agrees with the --params listing's range column (%.16g there)
    rc, out, _ = run(["--params"])
    for line in out.splitlines()[1:]:
        m = re.match(r"(\S+)\s+\S+\s+([\[(]\S+, \S+[\])]|\S+)", line)
        name, rng = m.group(1), m.group(2)
        r = rows[name]
        if "enum" in r:
            check(rng == "|".join(r["enum"]), f"{name}: --params range {rng} vs {r['enum']}")
            continue
        lo, hi = (float(x) for x in rng[1:-1].split(","))
        check(lo == r["min"] and hi == r["max"], f"{name}: --params [{lo}, {hi}] vs "
              f"--params-json [{r['min']}, {r['max']}]")


BAD = [
    ('{"tissue": {"cells": 50}}', "tissue.cells: must be k*k with k even"),
    ('{"dynamics": {"dt": -1}}', "dynamics.dt: must be > 0 (got -1)"),
    ('{"dynamics": {"dt": 1e999}}', "dynamics.dt: must be finite"),
    ('{"dynamics": {"v": "fast"}}', "dynamics.v: must be a number"),
    ('{"dynamics": {"speed": 1}}', "dynamics.speed: unknown key"),
    ('{"tisue": {}}', "tisue: unknown key"),
    ('{"tissue": {"cells": 5000000}}', "tissue.cells: must be in [4, 4000000]"),
    ('{"protocol": [{"for": {"steps": 10}}, {"for": {"time": 1, "strain": 1}}]}',
     "protocol[1].for: needs exactly one of time, strain, steps"),
    ('{"protocol": [{"for": {"steps": -5}}]}', "protocol[0].for.steps: must be in [1,"),
    ('{"protocol": [{"set": {"shear_rate": 0}, "for": {"strain": 1}}]}',
     "protocol[0].for.strain: the shear rate in this stage is 0"),
    ('{"observe": {"every": -1}}', "observe.every: must be in [0,"),
    ('{"dynamics": {"l_T1": 0.5}}', "dynamics: t1_new_length: must exceed l_T1"),
    ('{"tissue": ', "scene: invalid JSON at line 1"),
]


def test_bad_scenes():
    for text, msg in BAD:
        rc, out, err = run(["-"], stdin=text)
        check(rc == 2, f"{text}: exit {rc}, expected 2")
        check(msg in err, f"{text}: stderr {err.strip()!r} lacks {msg!r}")
        check(out == "", f"{text}: printed samples")


def test_determinism():
    sc = scene({"dynamics": {"v": 0.5, "shear_rate": 1e-3},
                "protocol": [{"for": {"steps": 600}}], "observe": {"every": 50}})
    other = json.loads(sc)
    other["tissue"]["seed"] = 2
    r1, out1, _ = run(["-"], stdin=sc)
    r2, out2, _ = run(["-"], stdin=sc)
    r3, out3, _ = run(["-"], stdin=json.dumps(other))
    check(r1 == r2 == r3 == 0, "determinism runs succeed")
    check(len(samples(out1)) == 13, f"13 samples (0..600 by 50), got {len(samples(out1))}")
    check(out1 == out2, "same seed -> byte-identical stdout")
    check(out1 != out3, "different seed -> different stdout")


def test_threads():
    """--threads and the "threads" key: bad values are refused (exit 2, the key or flag
    named), the flag wins over the key, and a tissue large enough for the threaded
    passes prints byte-identical samples on 1 and 2 threads."""
    for bad in ["0", "-1", "257", "abc", "2.5", ""]:
        rc, _, err = run(["--threads", bad, "--check"])
        check(rc == 2 and "--threads: must be an integer in [1, 256]" in err,
              f"--threads {bad!r} -> 2: {err}")
    rc, _, err = run(["-"], stdin=scene({"threads": 0}))
    check(rc == 2 and "threads: must be an integer in [1, 256] (got 0)" in err, "threads 0: " + err)
    rc, _, err = run(["-", "--threads", "2"], stdin=scene({"threads": 1000}))
    check(rc == 2 and "threads" in err, "a bad key is refused even with the flag: " + err)
    big = json.dumps({"tissue": {"cells": 4096, "prepare": {"time": 0.3, "relax_time": 0}},
                      "dynamics": {"v": 1.0, "shear_rate": 0.05},
                      "protocol": [{"for": {"steps": 200}}], "observe": {"every": 50},
                      "threads": 1})
    r1, out1, e1 = run(["-", "-q"], stdin=big)
    r2, out2, e2 = run(["-", "-q", "--threads", "2"], stdin=big)
    check(r1 == r2 == 0, f"threaded runs: {e1} {e2}")
    check(len(samples(out1)) == 5 and out1 == out2,
          "1 and 2 threads (the flag over the key) give byte-identical samples")


def test_sample_fields_and_boundaries():
    sc = scene({"protocol": [{"set": {"shear_rate": 1e-3}, "for": {"steps": 250}},
                             {"set": {"shear_rate": 2e-3}, "for": {"steps": 100}}],
                "observe": {"every": 100}})
    rc, out, err = run(["-"], stdin=sc)
    check(rc == 0, f"boundary run exit {rc}: {err}")
    s = samples(out)
    check([x["step"] for x in s] == [0, 100, 200, 250, 300, 350],
          f"sample steps {[x['step'] for x in s]}")
    check([x["stage"] for x in s] == [0, 0, 0, 1, 1, 2], f"stages {[x['stage'] for x in s]}")
    check([x["shear_rate"] for x in s] == [1e-3, 1e-3, 1e-3, 2e-3, 2e-3, 2e-3], "shear rates")
    need = ["step", "time", "strain", "shear_rate", "v", "p0", "sxx", "sxy", "syy", "sxx_aw",
            "sxy_aw", "syy_aw", "energy", "shape_index", "area_sum", "min_area", "t1_count",
            "stage"]
    check(all(k in x for x in s for k in need), "every sample has every field")
    # the tissue tiles the box: the area sum is the box area at every sample, and
    # every cell keeps a positive area
    a0 = s[0]["area_sum"]
    check(all(abs(x["area_sum"] - a0) < 1e-9 * a0 for x in s) and
          all(0 < x["min_area"] < a0 / 16 for x in s),
          f"area_sum {[x['area_sum'] for x in s]}, min_area {[x['min_area'] for x in s]}")
    check(abs(s[-1]["strain"] - (250 * 1e-3 + 100 * 2e-3) * 0.01) < 1e-12, "final strain")
    check("steps/s" in err and "350 steps" in err, f"summary line: {err!r}")
    # --quiet: nothing on stderr
    rc, out_q, err_q = run(["--quiet", "-"], stdin=sc)
    check(rc == 0 and err_q == "" and out_q == out, "--quiet")
    # every = 0 with stage_ends: only the stage ends are sampled
    sc0 = json.loads(sc)
    sc0["observe"] = {"every": 0}
    rc, out0, _ = run(["-"], stdin=json.dumps(sc0))
    check([x["step"] for x in samples(out0)] == [250, 350], "every 0: stage ends only")


def test_blowup():
    path = os.path.join(ROOT, "scenes", "blowup.json")
    rc, out, err = run([path])
    check(rc == 3, f"blow-up exit {rc}, expected 3")
    check("instability" in err and "step" in err, f"blow-up message: {err!r}")
    for bad in ("nan", "NaN", "inf", "null"):
        check(bad not in out, f"blow-up printed {bad}")
    for x in samples(out):
        check(all(math.isfinite(v) for v in x.values()), "blow-up samples finite")


def test_blowup_names_p0():
    """p0 = 50 is in range, but no cell can reach it: the message blames p0, not dt or v."""
    sc = scene({"tissue": {"cells": 16, "p0": 50, "prepare": {"time": 0, "relax_time": 0}},
                "protocol": [{"for": {"steps": 1000}}]})
    rc, out, err = run(["-"], stdin=sc)
    check(rc == 3, f"p0 = 50: exit {rc}, expected 3")
    check("likely cause: p0 = 50" in err and "too large for v" not in err, f"p0 = 50 message: {err!r}")
    # the default preparation blows up the same way, and says so
    rc, out, err = run(["-"], stdin='{"tissue": {"cells": 16, "p0": 50}}')
    check(rc == 3 and "likely cause: p0 = 50" in err, f"p0 = 50 in preparation: {rc} {err!r}")


def test_set_and_length_overrides():
    """--set changes any key by path before the scene parser, which checks it as if the file
    said it; --strain/--time/--steps set the last stage's length."""
    quick = os.path.join(ROOT, "scenes", "quick.json")
    rc, out, err = run(["--check", "--set", "tissue.p0=3.8", "--set", "dynamics.integrator=heun",
                        "--set", 'tissue.prepare={"time": 0, "relax_time": 0}', quick])
    check(rc == 0, f"--set --check: {rc} {err}")
    if rc == 0:
        d = json.loads(out)
        check(d["tissue"]["p0"] == 3.8 and d["dynamics"]["integrator"] == "heun" and
              d["tissue"]["prepare"]["time"] == 0, f"--set applied: {d['tissue']} {d['dynamics']}")
    for args, msg in ((["--set", "tissue.cells=50"], "tissue.cells: must be k*k with k even"),
                      (["--set", "dynamics.speed=1"], "dynamics.speed: unknown key"),
                      (["--set", "dynamics.dt=-1"], "dynamics.dt: must be > 0 (got -1)"),
                      (["--set", "dynamics.p0=4"], "dynamics.p0: unknown key (it belongs in tissue)"),
                      (["--set", "protocol[5].for.time=1"], "the scene has no protocol"),
                      (["--set", "tissue.p0"], "--set needs KEY.PATH=VALUE"),
                      (["--steps", "0"], "protocol[0].for.steps: must be in [1,"),
                      (["--strain", "1", "--time", "2"], "give one of --strain, --time, --steps"),
                      (["--set", "dynamics.shear_rate=0", "--strain", "1"],
                       "protocol[0].for.strain: the shear rate in this stage is 0")):
        rc, out, err = run(args)
        check(rc == 2 and msg in err and out == "", f"{args}: exit {rc}, {err.strip()!r} lacks {msg!r}")
    # the length of the default scene's one stage, and of the last of several
    small = ["--set", "tissue.cells=16", "--set", 'tissue.prepare={"time": 0, "relax_time": 0}',
             "--set", "observe.every=0"]
    rc, out, err = run(small + ["--steps", "250"])
    s = samples(out)
    check(rc == 0 and [x["step"] for x in s] == [250], f"--steps 250: {[x['step'] for x in s]} {err}")
    rc, out, err = run(small + ["--set", "dynamics.shear_rate=1e-3", "--strain", "0.002"])
    s = samples(out)
    check(rc == 0 and len(s) == 1 and abs(s[0]["strain"] - 0.002) < 1e-9 and s[0]["step"] == 200,
          f"--strain 0.002 at rate 1e-3, dt 0.01: {s}")
    rc, out, err = run(small + ["--time", "1.5"])
    s = samples(out)
    check(rc == 0 and len(s) == 1 and s[0]["step"] == 150, f"--time 1.5: {s}")
    two = json.dumps({"tissue": {"cells": 16, "prepare": {"time": 0, "relax_time": 0}},
                      "protocol": [{"for": {"steps": 30}}, {"for": {"steps": 40}}],
                      "observe": {"every": 0}})
    rc, out, err = run(["--steps", "5", "-"], stdin=two)
    check(rc == 0 and [x["step"] for x in samples(out)] == [30, 35], f"--steps: the last stage: {out}")
    rc, out, err = run(["--set", "protocol[0].for.steps=10", "-"], stdin=two)
    check(rc == 0 and [x["step"] for x in samples(out)] == [10, 50], f"--set protocol[0]: {out}")


def test_edit_and_checkpoint_messages():
    """The --set and checkpoint-section errors reach the user whole (exit 2, one line naming
    the scene, the key and what is wrong; nothing on stdout). The segment a key path cannot
    be read at is named: it printed '' before (the message had lost its argument)."""
    p0 = '{"tissue": {"p0": 3.8}}'
    for args, stdin, msg in (
            (["--set", "tissue.p0[x]=1"], None, "default scene: --set tissue.p0[x]: 'p0[x]' is not a key "
                                                "path like tissue.p0 or protocol[0].for.strain"),
            (["--set", "tissue..p0=1"], None, "default scene: --set tissue..p0: '' is not a key path like "
                                              "tissue.p0 or protocol[0].for.strain"),
            (["--set", "tissue.p0.x=1", "-"], p0, "stdin: --set tissue.p0.x: the key above 'x' is not an object"),
            (["--set", "k" * 300 + "=1"], None, "default scene: --set %s: the key path is too long" % ("k" * 200)),
            (["-"], '{"checkpoint": 3}', "stdin: checkpoint: must be an object {file, every, minutes}"),
            (["-"], '{"checkpoint": {"file": ""}}', "stdin: checkpoint.file: must be a non-empty string"),
            (["-"], '{"checkpoint": {"every": -1}}', "stdin: checkpoint.every: must be a number >= 0"),
            (["-"], '{"checkpoint": {"bogus": 1}}', "stdin: checkpoint.bogus: unknown key (known: file, every, "
                                                    "minutes)"),
            (["-"], '{"checkpoint": {"every": 5}}', "stdin: periodic checkpoints need a file (--checkpoint FILE "
                                                    "or checkpoint.file)")):
        rc, out, err = run(args, stdin=stdin)
        check(rc == 2 and err == "tissued run: %s\n" % msg and out == "",
              f"{args} {stdin}: exit {rc}, {err!r}, expected {msg!r}")


def run_in_pty(args):
    """Run tissued with stderr on a pseudo-terminal; returns (exit status, what the terminal got)."""
    import pty
    master, slave = pty.openpty()
    p = subprocess.Popen([EXE, "run"] + args, stdout=subprocess.PIPE, stderr=slave)
    os.close(slave)
    got = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # EIO: the child closed its end
            break
        if not chunk:
            break
        got += chunk
    p.stdout.read()
    p.wait(timeout=120)
    os.close(master)
    return p.returncode, got.decode("utf-8", "replace")


def test_progress_line_on_a_terminal():
    # the first chunk (1000 steps: one sample) draws the line at once, then every 0.25 s
    args = ["--set", "tissue.cells=16", "--set", 'tissue.prepare={"time": 0, "relax_time": 0}',
            "--set", "observe.every=1000", "--steps", "20000"]
    rc, tty = run_in_pty(args)
    lines = [x for x in tty.split("\r") if x.startswith("tissued run: ") and "steps/s" in x and "%" in x]
    check(rc == 0 and len(lines) >= 1, f"progress line on a terminal: {rc} {tty[:300]!r}")
    for x in lines:
        check("step " in x and "of ~20000" in x and "strain " in x and ("left" in x or "100%" in x),
              f"progress line fields: {x!r}")
    check(bool(lines) and "left" in lines[0] and "  5%" in lines[0], f"the first line, at 5 %, says the time left: {lines[:1]}")
    check("tissued run: done:" in tty, "the summary follows on the terminal")
    rc, tty = run_in_pty(args + ["-q"])
    check(rc == 0 and tty == "", f"-q silences the terminal: {tty[:200]!r}")
    rc, out, err = run(args)  # stderr a pipe: no progress line, the summary only
    check(rc == 0 and "%" not in err and err.count("\n") == 1 and "done:" in err, f"no tty: {err!r}")
    rc, out, err = run(args + ["--progress"])  # asked for: drawn on a pipe too
    check(rc == 0 and "% " in err and "of ~20000" in err, f"--progress on a pipe: {err[:200]!r}")


def test_example_scenes():
    d = os.path.join(ROOT, "scenes")
    names = sorted(f for f in os.listdir(d) if f.endswith(".json"))
    check("default.json" in names and "step_shear.json" in names, "example scenes present")
    for f in names:
        rc, out, err = run(["--check", os.path.join(d, f)])
        check(rc == 0, f"scenes/{f} does not validate: {err}")
    # default.json is exactly the built-in default scene (apart from name/description)
    rc, builtin, _ = run(["--check"])
    rc2, written, _ = run(["--check", os.path.join(d, "default.json")])
    a, b = json.loads(builtin), json.loads(written)
    for k in ("name", "description"):
        a.pop(k, None)
        b.pop(k, None)
    check(a == b, "scenes/default.json equals the built-in default")
    rc, out, err = run([os.path.join(d, "quick.json")])
    check(rc == 0 and len(samples(out)) > 10, f"quick.json runs: {err}")


def test_write_error():
    """Samples that cannot be written make the run fail (exit 1) and stop it early."""
    # Linux always has /dev/full; without it this test would check nothing, so it fails
    check(os.path.exists("/dev/full"), "no /dev/full: cannot test a write error")
    with open("/dev/full", "w") as full:
        p = subprocess.run([EXE, "run", os.path.join(ROOT, "scenes", "quick.json")],
                           stdout=full, stderr=subprocess.PIPE, text=True, timeout=60)
    check(p.returncode == 1 and "error writing samples" in p.stderr,
          f"write error: exit {p.returncode}, {p.stderr!r}")


def test_interrupt():
    """SIGINT stops the run between chunks: exit 130, complete lines only, a summary."""
    # interrupt_run waits for the first line of output: the handlers are installed and the loop runs
    rc, out, err = interrupt_run([EXE, "run"], timeout=30)
    check(rc == 130, f"interrupt exit {rc}, expected 130: {err!r}")
    check("interrupted at step" in err, f"interrupt message: {err!r}")
    s = samples(out)  # every line parses: no half-written sample
    check(len(s) >= 1 and s[0]["step"] == 0, "interrupt: samples printed")


for t in [test_usage, test_params_json, test_write_error, test_interrupt, test_bad_scenes, test_determinism, test_threads, test_sample_fields_and_boundaries,
          test_blowup, test_blowup_names_p0, test_set_and_length_overrides, test_edit_and_checkpoint_messages,
          test_progress_line_on_a_terminal,
          test_example_scenes]:
    t()
if failures:
    print(f"{len(failures)} failure(s)", file=sys.stderr)
    sys.exit(1)
print("tissued run: all checks passed")
