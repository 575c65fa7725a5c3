#!/usr/bin/python3
"""Checks of the validation suite's analysis on synthetic data with known answers:
the Newtonian viscosity, the paper's G rules for the thickening / thinning rates, the
VFT fit, the power-law fit, the switch counter, the bimodality test and block means.
No simulation: a wrong fit or rule here would silently corrupt the report."""
import math
import os
import random
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import paper  # noqa: E402
import vlib  # noqa: E402

checks = vlib.Checks()
check = checks.check


def curve(rates, fn):
    return [{"rate": r, "sxy": fn(r), "err": 0.01 * fn(r), "n": 3} for r in rates]


RATES = [1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 1e-2, 1e-1]

# Newtonian then DST-like jump then thinning: eta = 40 below 5e-5, a jump to 0.05
# between 1e-4 and 3e-4, then a slow rise (G ~ 0.2).
def dst_like(r):
    if r < 2e-4:
        return 40.0 * r
    return 0.05 * (r / 3e-4) ** 0.2


pts = curve(RATES, dst_like)
ne = paper.newtonian_eta(pts)
check("newtonian eta of a Newtonian branch", ne is not None and abs(ne[0] - 40.0) < 1e-9,
      str(ne))
th, tn, gm = paper.thick_thin(pts)
check("thickening interval found", th is not None and 1e-4 < th < 3e-4, str(th))
check("thinning interval after the jump", tn is not None and 3e-4 < tn < 1e-3, str(tn))
check("G_max is the jump's slope", gm is not None and gm > 1.2, str(gm))

# A yield stress (G ~ 0): no Newtonian branch, no thickening, no thinning
pts = curve(RATES, lambda r: 0.2 * (1 + 0.01 * math.log(r / 1e-5)))
check("yield stress has no Newtonian eta", paper.newtonian_eta(pts) is None)
th, tn, _ = paper.thick_thin(pts)
check("yield stress: no thick / thin rate", th is None and tn is None, "%s %s" % (th, tn))

# Newtonian then thinning (p0 = 3.65, high v): thin found, thick not. Here
# G = 1 - 0.6 x / (1 + x) with x = (rate / 3e-3)^0.6 falls below 0.9 at rate 2.05e-4,
# so the first grid interval with a chord slope under 0.9 is (3e-4, 1e-3).
pts = curve(RATES, lambda r: 35 * r / (1 + (r / 3e-3) ** 0.6))
th, tn, _ = paper.thick_thin(pts)
check("Newtonian then thinning", th is None and tn is not None and 3e-4 < tn < 1e-3,
      "%s %s" % (th, tn))

# VFT: eta = exp(a + 1/(v - vc)) with vc = 0.42, a = 1.3 is recovered by both forms
vs = [0.6, 0.8, 1.0, 1.2, 1.5]
etas = [math.exp(1.3 + 1.0 / (v - 0.42)) for v in vs]
fit = paper.vft_fit(vs, etas)
check("VFT (paper's form) recovers v_c", abs(fit["paper"]["vc"] - 0.42) < 2e-3, str(fit["paper"]))
check("VFT (free) recovers v_c and B", abs(fit["free"]["vc"] - 0.42) < 2e-3 and
      abs(fit["free"]["b"] - 1.0) < 1e-2, str(fit["free"]))
etas = [math.exp(0.5 + 0.3 / (v - 0.2)) for v in vs]
fit = paper.vft_fit(vs, etas)
check("VFT (free) recovers B = 0.3, v_c = 0.2", abs(fit["free"]["vc"] - 0.2) < 5e-3 and
      abs(fit["free"]["b"] - 0.3) < 1e-2, str(fit["free"]))

k, c = paper.power_fit([0.04, 0.08, 0.12, 0.2], [3e-4 * v ** 2.3 for v in [0.04, 0.08, 0.12, 0.2]])
check("power-law exponent", abs(k - 2.3) < 1e-9 and abs(c - 3e-4) < 1e-12, "%g %g" % (k, c))

# switches: noise around one threshold is not a switch; low -> high -> low is two
rnd = random.Random(1)
noise = [paper.LOW_T * (1 + 0.2 * rnd.uniform(-1, 1)) for _ in range(500)]
check("noise at a threshold is no switch", paper.switches(noise) == 0, str(paper.switches(noise)))
seq = [0.001] * 100 + [0.05] * 100 + [0.001] * 100
check("low-high-low is two switches", paper.switches(seq) == 2, str(paper.switches(seq)))

# bimodality: two well-separated normal modes in log10 sxy versus one
two = [rnd.gauss(-2.8, 0.15) for _ in range(3000)] + [rnd.gauss(-1.4, 0.15) for _ in range(2000)]
one = [rnd.gauss(-2.0, 0.3) for _ in range(5000)]
bm = paper.bimodality(two)
check("two modes found", bm is not None and abs(bm[0] + 2.8) < 0.15 and abs(bm[1] + 1.4) < 0.15,
      str(bm))
check("one mode is not bimodal", paper.bimodality(one) is None, str(paper.bimodality(one)))

# block means: exact mean; error of iid noise close to sd / sqrt(n)
xs = [rnd.gauss(1.0, 0.5) for _ in range(8000)]
m, e = vlib.block_mean(xs)
check("block mean", abs(m - sum(xs) / len(xs)) < 1e-12 and 0.5 * 0.5 / math.sqrt(8000) < e <
      2.0 * 0.5 / math.sqrt(8000), "%g %g" % (m, e))

n_fail = sum(1 for _, ok, _ in checks.items if not ok)
print("%d checks, %d failed" % (len(checks.items), n_fail))
sys.exit(0 if checks.ok else 1)
