"""The Python rule's errors (tissued_client.analysis.drift_test / block_error) are the
server's (src/steady/steady.c) on the same numbers: for each series the C estimate's
window (its start, block count and block length) is cut out and given to drift_test with
that many blocks; mean, err, drift and drift_err must agree to rounding. The series cover
white noise, correlated noise whose block means' lag-1 correlation (about their mean for
err, about the fitted line for drift_err) is clamped (at 0 and at the maximum) and not, and a relaxation whose window starts late. Fixed seeds."""
import os
import subprocess
import sys

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(HERE)), "clients", "python"))

from tissued_client import analysis  # noqa: E402

SERIES = os.environ["STEADY_SERIES"]


def ar1(rng, n, phi, sigma):
    e = np.empty(n)
    e[0] = sigma * rng.normal()
    w = sigma * np.sqrt(1 - phi * phi) * rng.normal(size=n)
    for i in range(1, n):
        e[i] = phi * e[i - 1] + w[i]
    return e


def c_estimate(x):
    p = subprocess.run([SERIES], input="\n".join(repr(float(v)) for v in x), capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    f = p.stdout.split()
    return {"blocks": int(f[0]), "block_samples": int(f[1]), "window_step": int(f[2]), "samples": int(f[3]),
            "mean": float(f[4]), "err": float(f[5]), "drift": float(f[6]), "drift_err": float(f[7])}


def cases():
    rng = np.random.default_rng(2026)
    out = []
    for phi in (0.0, 0.9, 0.95, 0.99, 0.999):
        for n in (3000, 4100, 6000):
            out.append(("ar1 phi %g n %d" % (phi, n), 0.03 + ar1(rng, n, phi, 0.02)))
    t = np.arange(5000)
    out.append(("relaxation", 1.0 - np.exp(-t / 400.0) + 0.05 * rng.normal(size=5000)))
    return out


def test_python_errors_are_the_servers():
    rhos, drhos, late = [], [], 0
    for name, x in cases():
        c = c_estimate(x)
        assert c["samples"] == len(x) and c["blocks"] >= 10, (name, c)
        w = x[c["window_step"]:c["window_step"] + c["blocks"] * c["block_samples"]]
        assert len(w) == c["blocks"] * c["block_samples"], (name, c)
        late += c["window_step"] > 0
        d = analysis.drift_test(w, n_blocks=c["blocks"])
        assert d["n_blocks"] == c["blocks"]
        for k in ("mean", "err", "drift", "drift_err"):
            assert d[k] == pytest.approx(c[k], rel=1e-9, abs=1e-15), (name, k, d[k], c[k])
        blocks = w.reshape(c["blocks"], -1).mean(axis=1)
        rhos.append(analysis.block_error(blocks)[1])
        pos = (np.arange(c["blocks"]) + 0.5) / c["blocks"]
        drhos.append(analysis.ar1_widening(blocks - np.polyval(np.polyfit(pos, blocks, 1), pos),
                                           2.0 / c["blocks"])[1])
    # the cases reach both clamps and the unclamped middle, and a window that starts late
    assert min(rhos) == 0.0 and max(rhos) == analysis.BLOCK_RHO_MAX, rhos
    assert any(0.0 < r < analysis.BLOCK_RHO_MAX for r in rhos), rhos
    # and so do the drift's (the residuals about the line), so its widening is compared too
    assert min(drhos) == 0.0 and max(drhos) == analysis.BLOCK_RHO_MAX, drhos
    assert any(0.0 < r < analysis.BLOCK_RHO_MAX for r in drhos), drhos
    assert late >= 1
