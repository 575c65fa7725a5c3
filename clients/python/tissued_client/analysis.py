"""Small analysis helpers shared by the experiment scripts.

block_average: mean and standard error from block means (correlated samples).
log_slopes: G = dlog sigma / dlog rate between neighbouring rates.
onsets: the paper's thickening / thinning onsets (epsilon = 0.2, delta = 0.1).
drift_test, steady_window: the steady-state rule of flow_curve and step_shear (a drift
test on block means; clients/README.md "Steady state").
"""
import math

import numpy as np


def block_average(x, n_blocks=10):
    """Mean of x and its standard error estimated from n_blocks block means.

    Consecutive samples of a time series are correlated, so the naive
    std/sqrt(n) underestimates the error; the means of long blocks are nearly
    independent. Returns (mean, error, n_blocks_used); error is nan with
    fewer than 2 blocks.
    """
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return math.nan, math.nan, 0
    nb = max(1, min(int(n_blocks), len(x)))
    size = len(x) // nb
    blocks = x[:size * nb].reshape(nb, size).mean(axis=1)
    mean = float(x.mean())
    if nb < 2:
        return mean, math.nan, nb
    return mean, float(blocks.std(ddof=1) / math.sqrt(nb)), nb


def log_slopes(rates, sigma):
    """G = dlog(sigma)/dlog(rate) between neighbouring points of a flow curve.

    rates must be increasing; points with sigma <= 0 are skipped (no logarithm).
    Returns (midpoint rates (geometric means), G), both numpy arrays.
    """
    r = np.asarray(rates, dtype=np.float64)
    s = np.asarray(sigma, dtype=np.float64)
    ok = (r > 0) & (s > 0) & np.isfinite(s)
    r, s = r[ok], s[ok]
    if len(r) < 2:
        return np.array([]), np.array([])
    lr, ls = np.log(r), np.log(s)
    G = np.diff(ls) / np.diff(lr)
    mid = np.exp(0.5 * (lr[1:] + lr[:-1]))
    return mid, G


def onsets(mid_rates, G, epsilon=0.2, delta=0.1):
    """The paper's onsets (Hertaeg, Fielding & Bi): thick = the first rate at which
    G rises above 1 + epsilon; thin = the first rate after that at which G falls
    below 1 - delta (shear thinning again). With no thickening, thin is the first
    rate with G < 1 - delta. Returns a dict with rate_thick, rate_thin (None when
    absent) and G_max."""
    mid = np.asarray(mid_rates)
    G = np.asarray(G)
    out = {"epsilon": epsilon, "delta": delta, "rate_thick": None, "rate_thin": None,
           "G_max": float(G.max()) if len(G) else None,
           "thickening": bool(len(G) and G.max() > 1 + epsilon)}
    start = 0
    above = np.nonzero(G > 1 + epsilon)[0]
    if len(above):
        out["rate_thick"] = float(mid[above[0]])
        start = above[0] + 1
    below = np.nonzero(G[start:] < 1 - delta)[0]
    if len(below):
        out["rate_thin"] = float(mid[start + below[0]])
    return out


# ---- steady state: a drift test over the window, on block means ----

#: The documented steady-state rule's defaults (docs: clients/README.md "Steady state").
STEADY_BLOCKS = 10
STEADY_Z = 2.0
STEADY_REL_TOL = 0.02
STEADY_RESOLVE = 0.5


def drift_test(x, n_blocks=STEADY_BLOCKS, z=STEADY_Z, rel_tol=STEADY_REL_TOL, resolve=STEADY_RESOLVE):
    """Is the series x (evenly spaced samples of one window) steady? A drift test on
    block means.

    The window is cut into n_blocks equal blocks; a straight line is fitted to the
    block means against the block's position, and drift = slope x window length is the
    change of the mean across the window, with its standard error from the scatter of
    the block means about the line. The window is steady when

        |drift| <= z * drift_err + rel_tol * |mean|   and   z * drift_err <= resolve * |mean|

    i.e. any trend is either not significant (z standard errors) or smaller than
    rel_tol of the mean, and the window is long enough to have seen a drift of
    resolve (half) of the mean: a window too noisy to tell is not called steady. Block means, not samples, carry the errors because samples of
    a time series are correlated (blocks much longer than the correlation time are
    nearly independent). Returns a dict: steady, mean, err (block-average standard
    error), drift, drift_err, rel_drift (drift / |mean|), n_blocks, n, reason.
    """
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    out = {"steady": False, "mean": math.nan, "err": math.nan, "drift": math.nan,
           "drift_err": math.nan, "rel_drift": math.nan, "n_blocks": 0, "n": int(len(x)), "reason": ""}
    nb = int(n_blocks)
    if nb < 4 or len(x) < 2 * nb:
        out["reason"] = "too few samples for the drift test (%d samples, %d blocks of at least 2)" % (len(x), nb)
        if len(x):
            out["mean"] = float(x.mean())
        return out
    size = len(x) // nb
    blocks = x[:size * nb].reshape(nb, size).mean(axis=1)
    pos = (np.arange(nb) + 0.5) / nb  # block centres as fractions of the window
    mean, err, _ = block_average(x[:size * nb], nb)
    slope, icept = np.polyfit(pos, blocks, 1)
    resid = blocks - (slope * pos + icept)
    s2 = float(np.sum(resid ** 2) / (nb - 2))
    slope_err = math.sqrt(s2 / float(np.sum((pos - pos.mean()) ** 2)))
    drift, drift_err = float(slope), float(slope_err)  # pos spans 1 window: slope = drift
    allowed = z * drift_err + rel_tol * abs(mean)
    out.update(mean=mean, err=err, drift=drift, drift_err=drift_err, n_blocks=nb,
               rel_drift=drift / abs(mean) if mean else math.inf)
    resolved = z * drift_err <= resolve * abs(mean)
    out["steady"] = bool(abs(drift) <= allowed and resolved)
    if not resolved:
        out["reason"] = ("NOT steady: too noisy to tell (drift %.3g +- %.3g across the window, mean %.3g): "
                         "a longer window is needed" % (drift, drift_err, mean))
    else:
        out["reason"] = ("steady: drift %.3g +- %.3g across the window (allowed %.3g)" if out["steady"] else
                         "NOT steady: the mean drifts by %.3g +- %.3g across the window (allowed %.3g)") % (
            drift, drift_err, allowed)
    return out


def steady_window(x, n_blocks=STEADY_BLOCKS, z=STEADY_Z, rel_tol=STEADY_REL_TOL, resolve=STEADY_RESOLVE,
                  max_discard=0.5, step=0.1):
    """The steady part of a series: drop the first 0, 10, 20 ... 50 % (max_discard, step)
    of it until the rest passes drift_test; the earliest such start wins (the longest
    steady window). Returns drift_test's dict for that window plus start (the index of its
    first sample) and discarded (the fraction dropped). When no start passes, the dict of
    the last half is returned with steady False: the caller must flag the point."""
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    res = None
    k = 0
    while True:
        frac = min(k * step, max_discard)
        start = int(round(frac * n))
        res = drift_test(x[start:], n_blocks, z, rel_tol, resolve)
        res["start"], res["discarded"] = start, frac
        if res["steady"] or frac >= max_discard - 1e-12:
            return res
        k += 1
