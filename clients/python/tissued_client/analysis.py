"""Small analysis helpers shared by the experiment scripts.

block_average: mean and standard error from block means (correlated samples).
log_slopes: G = dlog sigma / dlog rate between neighbouring rates.
onsets: the paper's thickening / thinning onsets (epsilon = 0.2, delta = 0.1).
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
