"""Small analysis helpers shared by the experiment scripts.

block_average, block_error: mean and standard error from block means (correlated
samples; the error widened by the block means' lag-1 correlation, as the server's).
log_slopes: G = dlog sigma / dlog rate between neighbouring rates.
onsets: the paper's thickening / thinning onsets (epsilon = 0.2, delta = 0.1);
onset_steepest, newtonian_viscosity, flow_curve_summary: the rest of what a flow curve
gives; pool_means: seeds pooled; power_fit, vft_fit: the paper's fits. Used by
clients/sweep collect, clients/flow_curve and the validation suite.
drift_test, steady_window: the steady-state rule of flow_curve and step_shear (a drift
test on block means; clients/README.md "Steady state").
"""
import math

import numpy as np


#: The most the block means' lag-1 correlation may widen an error: sqrt((1 + 0.6) / 0.4) = 2
#: (src/steady/steady.c's STEADY_RHO_MAX; beyond it the blocks are far too short for any
#: correction, and a longer series is what helps).
BLOCK_RHO_MAX = 0.6


def ar1_widening(resid, bias):
    """The factor (1 + rho) / (1 - rho) by which an AR(1) series' lag-1 correlation rho
    widens the variance of a slowly weighted sum of it (a mean, a fitted slope), and rho:
    the lag-1 correlation of resid (the values about what was fitted to them) + bias, the
    estimator's bias for uncorrelated values (1/k about a mean, 2/k about a line of k
    points), clamped to [0, BLOCK_RHO_MAX]. src/steady/steady.c's ar1_widening is the
    same. Returns (factor, rho)."""
    d = np.asarray(resid, dtype=np.float64)
    den = float(np.sum(d * d))
    rho = (float(np.sum(d[:-1] * d[1:])) / den if den > 0 else 0.0) + bias
    rho = min(max(rho, 0.0), BLOCK_RHO_MAX)
    return (1 + rho) / (1 - rho), rho


def block_error(blocks):
    """Standard error of the mean of k block means, widened for their correlation.

    The plain sd(blocks) / sqrt(k) assumes independent block means; blocks not yet long
    against the correlation time leave neighbours correlated and that error short (under
    AR(1) noise with 10 blocks of ~10 correlation times its 2-error interval covered a known
    mean 91 % of the time, not 95 %). As for an AR(1) series of blocks the variance is
    widened by (1 + rho) / (1 - rho), rho = the block means' lag-1 correlation about their
    mean, + 1/k for its bias, clamped to [0, BLOCK_RHO_MAX] (ar1_widening). The server's
    steady-state estimate computes the same (src/steady/steady.c window_test;
    tests/steady/test_python_rule.py checks the two agree on the same series). Returns
    (err, rho); err is nan with fewer than 2 blocks."""
    y = np.asarray(blocks, dtype=np.float64)
    k = len(y)
    if k < 2:
        return math.nan, math.nan
    d = y - y.mean()
    factor, rho = ar1_widening(d, 1.0 / k)
    return math.sqrt(float(np.sum(d * d)) / (k - 1) / k * factor), rho


def block_average(x, n_blocks=10):
    """Mean of x and its standard error estimated from n_blocks block means.

    Consecutive samples of a time series are correlated, so the naive
    std/sqrt(n) underestimates the error; the means of long blocks are nearly
    independent, and what correlation is left between neighbours widens the error
    (block_error). Returns (mean, error, n_blocks_used); error is nan with fewer
    than 2 blocks. The mean is over every finite sample; the error over the first
    n_blocks x (len // n_blocks) of them.
    """
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return math.nan, math.nan, 0
    nb = max(1, min(int(n_blocks), len(x)))
    size = len(x) // nb
    blocks = x[:size * nb].reshape(nb, size).mean(axis=1)
    mean = float(x.mean())
    return mean, block_error(blocks)[0], nb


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
    G rises above 1 + epsilon; thin = the first rate at which G falls below
    1 - delta after an interval that was Newtonian or thickening (G >= 1 - delta), so
    that a yield-stress plateau (G ~ 0 throughout) is not called thinning. Rates are the
    interval midpoints of log_slopes. Returns a dict with rate_thick, rate_thin (None
    when absent), G_max and thickening."""
    mid = np.asarray(mid_rates)
    G = np.asarray(G)
    out = {"epsilon": epsilon, "delta": delta, "rate_thick": None, "rate_thin": None,
           "G_max": float(G.max()) if len(G) else None,
           "thickening": bool(len(G) and G.max() > 1 + epsilon)}
    above = np.nonzero(G > 1 + epsilon)[0]
    if len(above):
        out["rate_thick"] = float(mid[above[0]])
    seen = False
    for m, g in zip(mid, G):
        if g >= 1 - delta:
            seen = True
        elif seen:
            out["rate_thin"] = float(m)
            break
    return out


def onset_steepest(rates, sigma, err, epsilon=0.2):
    """An onset less sensitive to noise on tiny stresses than the first crossing: the
    midpoint of the steepest interval whose G exceeds 1 + epsilon by more than its own
    standard error (from the two stresses' errors). None when no interval qualifies."""
    best = None
    pts = [(r, s, e) for r, s, e in zip(rates, sigma, err) if s > 0 and np.isfinite(s)]
    for (r0, s0, e0), (r1, s1, e1) in zip(pts, pts[1:]):
        lr = math.log(r1 / r0)
        g = math.log(s1 / s0) / lr
        se = math.hypot(_finite(e0) / s0, _finite(e1) / s1) / lr
        if g - se > 1 + epsilon and (best is None or g > best[0]):
            best = (g, math.sqrt(r0 * r1))
    return best[1] if best else None


def _finite(x):
    return x if x is not None and np.isfinite(x) else 0.0


def newtonian_viscosity(rates, sigma, err, tol=0.2):
    """The zero-shear viscosity eta = sigma / rate at the lowest rate, accepted as
    Newtonian when G from the lowest rate to the next is within 1 +- tol; with the next
    interval Newtonian too, the mean of the two lowest rates' eta. Returns (eta, err,
    [rates used]) or None (no Newtonian branch in the measured range)."""
    pts = [(r, s, e) for r, s, e in zip(rates, sigma, err) if s > 0 and np.isfinite(s)]
    if len(pts) < 2:
        return None
    _, G = log_slopes([p[0] for p in pts], [p[1] for p in pts])
    if abs(G[0] - 1.0) > tol:
        return None
    use = pts[:2] if len(G) > 1 and abs(G[1] - 1.0) <= tol else pts[:1]
    eta = sum(s / r for r, s, _ in use) / len(use)
    e = math.sqrt(sum((_finite(x) / r) ** 2 for r, _, x in use)) / len(use)
    return eta, e, [r for r, _, _ in use]


def pool_means(per_run):
    """Pool independent runs (seeds) of one point from their (mean, err): the mean of
    the means, with the larger of the spread of the means / sqrt(n) and the propagated
    errors (the spread alone is unreliable with 2 or 3 seeds). Returns (mean, err, n)."""
    ms = [m for m, _ in per_run if np.isfinite(m)]
    n = len(ms)
    if n == 0:
        return math.nan, math.nan, 0
    m = sum(ms) / n
    prop = math.sqrt(sum(_finite(e) ** 2 for mm, e in per_run if np.isfinite(mm))) / n
    if n > 1:
        sd = math.sqrt(sum((x - m) ** 2 for x in ms) / (n - 1)) / math.sqrt(n)
        return m, max(sd, prop), n
    return m, prop, n


def flow_curve_summary(rates, sigma, err, epsilon=0.2, delta=0.1, newtonian_tol=0.2):
    """Everything the paper reads off one flow curve (rates increasing): the slopes G
    between neighbours with their midpoints, the onsets (first crossing and steepest),
    and the Newtonian viscosity."""
    mid, G = log_slopes(rates, sigma)
    on = onsets(mid, G, epsilon, delta)
    ne = newtonian_viscosity(rates, sigma, err, newtonian_tol)
    return {"G_rates": [float(x) for x in mid], "G": [float(x) for x in G],
            "rate_thick": on["rate_thick"], "rate_thin": on["rate_thin"], "G_max": on["G_max"],
            "thickening": on["thickening"],
            "rate_thick_steepest": onset_steepest(rates, sigma, err, epsilon),
            "eta": ne[0] if ne else None, "eta_err": ne[1] if ne else None,
            "eta_rates": ne[2] if ne else []}


def power_fit(xs, ys):
    """Least squares log y = log c + k log x; returns (k, c)."""
    lx, ly = np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float))
    k, lc = np.polyfit(lx, ly, 1)
    return float(k), float(math.exp(lc))


def vft_fit(vs, etas):
    """Fit log eta = a + 1 / (v - vc) (the paper's form, unit coefficient) and the
    three-parameter log eta = a + b / (v - vc) by a scan over vc < min(v); returns
    {"paper": {vc, a, b, rms}, "free": {...}} with the rms residual in log eta."""
    out = {}
    lv = np.log(np.asarray(etas, float))
    v = np.asarray(vs, float)
    vmin = float(v.min())
    n = 4000
    for form in ("paper", "free"):
        best = None
        for i in range(1, n):
            vc = vmin - 1.5 * (1 - i / n) - 1e-4
            x = 1.0 / (v - vc)
            if form == "paper":
                b = 1.0
                a = float(np.mean(lv - x))
            else:
                sxx = float(np.sum((x - x.mean()) ** 2))
                if sxx <= 0:
                    continue
                b = float(np.sum((x - x.mean()) * (lv - lv.mean())) / sxx)
                a = float(lv.mean() - b * x.mean())
                if b <= 0:
                    continue
            res = float(np.sqrt(np.mean((a + b * x - lv) ** 2)))
            if best is None or res < best["rms"]:
                best = {"vc": vc, "a": a, "b": b, "rms": res}
        out[form] = best
    return out


# ---- steady state: a drift test over the window, on block means ----

#: The documented steady-state rule's defaults (docs: clients/README.md "Steady state").
STEADY_BLOCKS = 10
STEADY_Z = 2.0
STEADY_REL_TOL = 0.02
STEADY_RESOLVE = 0.5
STEADY_Z_END = 3.0


def _end_block(blocks, j, z_end):
    """Block j against the others: its deviation from their mean and the tolerance
    z_end x their sd x sqrt(1 + 1/(k-1)) (src/steady/steady.c end_block)."""
    others = np.delete(blocks, j)
    k = len(blocks)
    return float(blocks[j] - others.mean()), z_end * float(others.std(ddof=1)) * math.sqrt(1 + 1 / (k - 1))


def drift_test(x, n_blocks=STEADY_BLOCKS, z=STEADY_Z, rel_tol=STEADY_REL_TOL, resolve=STEADY_RESOLVE,
               z_end=STEADY_Z_END):
    """Is the series x (evenly spaced samples of one window) steady? A drift test on
    block means.

    The window is cut into n_blocks equal blocks; a straight line is fitted to the
    block means against the block's position, and drift = slope x window length is the
    change of the mean across the window, with its standard error from the scatter of
    the block means about the line, widened by the lag-1 correlation of that scatter
    (ar1_widening, + 2/k for its bias about a line), as the mean's error is by the block
    means' (block_error) and as the server's estimate does. The window is steady when

        |drift| <= z * drift_err + rel_tol * |mean|   and   z * drift_err <= resolve * |mean|

    i.e. any trend is either not significant (z standard errors) or smaller than
    rel_tol of the mean, and the window is long enough to have seen a drift of
    resolve (half) of the mean: a window too noisy to tell is not called steady; and
    neither the first nor the last block is more than z_end x the others' sd off their
    mean (x sqrt(1 + 1/(k-1))): a transient left at the start or a jump at the end hides
    itself from the line fit by its residual, the more so as that residual's correlation
    widens drift_err (as in the server's estimate). Block means, not samples, carry the errors because samples of
    a time series are correlated (blocks much longer than the correlation time are
    nearly independent; what correlation is left between neighbours widens both errors).
    Returns a dict: steady, mean, err (block-average standard error), drift,
    drift_err, rel_drift (drift / |mean|), n_blocks, n, reason.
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
    s2 = float(np.sum(resid ** 2) / (nb - 2)) * ar1_widening(resid, 2.0 / nb)[0]
    slope_err = math.sqrt(s2 / float(np.sum((pos - pos.mean()) ** 2)))
    drift, drift_err = float(slope), float(slope_err)  # pos spans 1 window: slope = drift
    allowed = z * drift_err + rel_tol * abs(mean)
    out.update(mean=mean, err=err, drift=drift, drift_err=drift_err, n_blocks=nb,
               rel_drift=drift / abs(mean) if mean else math.inf)
    resolved = z * drift_err <= resolve * abs(mean)
    flat = abs(drift) <= allowed
    last_dev, last_tol = _end_block(blocks, nb - 1, z_end)
    first_dev, first_tol = _end_block(blocks, 0, z_end)
    ends = abs(last_dev) <= last_tol and abs(first_dev) <= first_tol
    out["steady"] = bool(flat and resolved and ends)
    if not resolved:
        out["reason"] = ("NOT steady: too noisy to tell (drift %.3g +- %.3g across the window, mean %.3g): "
                         "a longer window is needed" % (drift, drift_err, mean))
    elif flat and not ends:
        out["reason"] = ("NOT steady: the window's last block is %.3g off the others' mean (allowed %.3g)" % (
            last_dev, last_tol) if abs(last_dev) > last_tol else
            "NOT steady: the window's first block is %.3g off the others' mean (allowed %.3g)" % (
                first_dev, first_tol))
    else:
        out["reason"] = ("steady: drift %.3g +- %.3g across the window (allowed %.3g)" if out["steady"] else
                         "NOT steady: the mean drifts by %.3g +- %.3g across the window (allowed %.3g)") % (
            drift, drift_err, allowed)
    return out


def steady_window(x, n_blocks=STEADY_BLOCKS, z=STEADY_Z, rel_tol=STEADY_REL_TOL, resolve=STEADY_RESOLVE,
                  max_discard=0.5, step=0.1, z_end=STEADY_Z_END):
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
        res = drift_test(x[start:], n_blocks, z, rel_tol, resolve, z_end)
        res["start"], res["discarded"] = start, frac
        if res["steady"] or frac >= max_discard - 1e-12:
            return res
        k += 1
