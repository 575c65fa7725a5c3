#!/usr/bin/python3
"""The validation report made from a sweep: tests/validation/mini_campaign.json (the shape
of paper_campaign.json on 16 cells) run by the sweep tool, then paper.py --report into a
copy of the report. Checks that every AUTO block of the campaign is rewritten from the
sweep's points and that the pooled numbers are the sweep's own collect."""
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)
import vlib  # noqa: E402

tissued = vlib.find_tissued(os.environ.get("TISSUED"))
spec = os.path.join(HERE, "mini_campaign.json")
checks = vlib.Checks()
tmp = tempfile.mkdtemp(prefix="tissued-report-")
try:
    d = os.path.join(tmp, "sweep")
    run = subprocess.run([sys.executable, os.path.join(REPO, "clients", "sweep"), "run", spec,
                          "--dir", d, "--tissued", tissued, "--quiet"], capture_output=True, text=True)
    checks.check("the campaign runs", run.returncode == 0 and "27 points" in run.stdout,
                 run.stdout + run.stderr)
    doc = os.path.join(tmp, "VALIDATION.md")
    shutil.copy(os.path.join(REPO, "docs", "VALIDATION.md"), doc)
    rep = subprocess.run([sys.executable, os.path.join(HERE, "paper.py"), "--report", "--spec", spec,
                          "--dir", d, "--tissued", tissued, "--doc", doc,
                          "--figdir", os.path.join(tmp, "fig")],
                         capture_output=True, text=True, env=dict(os.environ, MPLBACKEND="Agg"))
    checks.check("paper.py --report", rep.returncode == 0, rep.stderr[-2000:])
    text = open(doc).read()

    def block(name):
        m = re.search(r"<!-- BEGIN AUTO:%s -->\n(.*?)<!-- END AUTO:%s -->" % (name, name), text, re.S)
        return m.group(1) if m else ""
    b39 = block("paper_flow_39")
    checks.check("p0 = 3.9 table from the sweep", "Points: 27 of 27 in the sweep mini_campaign done" in b39
                 and re.search(r"^\| 0\.3 \| ", b39, re.M), b39[:300])
    # the table's v = 0.3 row is the sweep's pooled mean (collect)
    col = subprocess.run([sys.executable, os.path.join(REPO, "clients", "sweep"), "collect", spec,
                          "--dir", d, "--tissued", tissued, "--out", os.path.join(tmp, "c"),
                          "--no-plot"], capture_output=True, text=True)
    import csv
    rows = [r for r in csv.DictReader(open(os.path.join(tmp, "c.csv")))
            if float(r["tissue.p0"]) == 3.9 and float(r["dynamics.v"]) == 0.3]
    want = [vlib.fmt(float(r["mean"])) for r in sorted(rows, key=lambda r: float(r["dynamics.shear_rate"]))]
    row = re.search(r"^\| 0\.3 \| (.*) \|$", b39, re.M)
    got = [c.split(" ± ")[0] for c in row.group(1).split(" | ") if c.strip()] if row else []
    checks.check("pooled means are collect's", got == want, "%s vs %s" % (got, want))
    b365 = block("paper_flow_365")
    checks.check("p0 = 3.65 table", re.search(r"^\| 1 \| ", b365, re.M) is not None, b365[:200])
    dst = block("paper_dst")
    checks.check("DST table: 9 runs and 3 verdicts",
                 len(re.findall(r"^\| (0\.0514|0\.0736|0\.11) \|", dst, re.M)) == 12, dst)
    checks.check("derived block", "p0 = 3.9: v | rate_thick" in block("paper_derived"))
    checks.check("figures", all(os.path.getsize(os.path.join(tmp, "fig", f)) > 1000 for f in
                                ("paper_flow_curves.png", "paper_viscosity.png", "paper_dst.png")))
finally:
    shutil.rmtree(tmp, ignore_errors=True)
n_fail = sum(1 for _, ok, _ in checks.items if not ok)
print("%d checks, %d failed" % (len(checks.items), n_fail))
sys.exit(0 if checks.ok else 1)
