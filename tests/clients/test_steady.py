"""The steady-state rule (tissued_client.analysis.drift_test / steady_window) on synthetic
series whose answer is known: white and correlated noise about a constant are steady, a
ramp is not (and its drift is measured), a relaxation is steady only once its transient
is dropped, and the mean of the window kept is the plateau."""
import numpy as np
import pytest

from tissued_client.analysis import drift_test, steady_window

N = 4000


def test_white_noise_is_steady():
    for seed in range(5):
        x = 2.0 + 0.3 * np.random.default_rng(seed).normal(size=N)
        d = drift_test(x)
        assert d["steady"], d["reason"]
        assert abs(d["mean"] - 2.0) < 3 * d["err"] and d["n_blocks"] == 10
        w = steady_window(x)
        assert w["steady"] and w["start"] == 0 and w["discarded"] == 0


def test_correlated_noise_is_steady():
    """AR(1) noise of coefficient 0.98 (correlation time ~100 samples, sd a quarter of the
    mean), 400 fixed-seed series: drift_test calls the whole series steady in 90.25 % (a
    false drift, a block at either end 3 sd off, or, with blocks of only 4 correlation times,
    too noisy to tell: each the honest verdict now and then), and steady_window, which then
    drops the start, finds a steady window in 99.75 %."""
    rng = np.random.default_rng(5)
    e = np.zeros((400, N))
    w = 0.05 * rng.normal(size=(400, N))
    for i in range(1, N):
        e[:, i] = 0.98 * e[:, i - 1] + w[:, i]
    whole = np.mean([drift_test(1.0 + row)["steady"] for row in e])
    kept = np.mean([steady_window(1.0 + row)["steady"] for row in e])
    assert whole >= 0.85 and kept >= 0.98, (whole, kept)


def test_ramp_is_not_steady_and_its_drift_is_measured():
    for seed in range(5):
        x = np.linspace(0.5, 1.5, N) + 0.1 * np.random.default_rng(seed).normal(size=N)
        d = drift_test(x)
        assert not d["steady"] and d["reason"].startswith("NOT steady")
        # 10 blocks: the block centres span 0.9 of the window, the fitted slope is the drift
        assert d["drift"] == pytest.approx(1.0, abs=3 * d["drift_err"] + 0.01)
        w = steady_window(x)
        assert not w["steady"] and w["discarded"] == pytest.approx(0.5)


def test_a_small_significant_drift_within_tolerance_is_steady():
    # a 1 % drift of the mean, below rel_tol (2 %), with little noise: steady; 5 %: not
    rng = np.random.default_rng(7)
    noise = 0.001 * rng.normal(size=N)
    assert drift_test(1.0 + np.linspace(0, 0.01, N) + noise)["steady"]
    assert not drift_test(1.0 + np.linspace(0, 0.05, N) + noise)["steady"]


def test_relaxation_is_steady_after_its_transient():
    for seed in range(5):
        t = np.arange(N)
        x = 1.0 - np.exp(-t / 300.0) + 0.05 * np.random.default_rng(seed).normal(size=N)
        assert not drift_test(x)["steady"]
        w = steady_window(x)
        assert w["steady"] and w["discarded"] >= 0.1
        assert w["mean"] == pytest.approx(1.0, abs=0.01)  # the plateau, not the transient


def test_a_short_transient_is_dropped():
    """A relaxation whose transient lies in the first block or two (time constant 100 or 200
    samples, blocks of 400) leaves a residual about the line that hides it from the drift
    test; the first-block check sees it, so steady_window drops it and keeps the plateau's
    mean (1.0): within 0.2 % here; without the check (the line fit alone) the whole window
    passed with the mean 2.6 % (tau 100) and 5.1 % (tau 200) low (the test fails on it)."""
    t = np.arange(N)
    for tau in (100.0, 200.0):
        for seed in range(5):
            x = 1.0 - np.exp(-t / tau) + 0.05 * np.random.default_rng(seed).normal(size=N)
            w = steady_window(x)
            assert w["steady"] and w["discarded"] >= 0.1, (tau, seed, w["reason"])
            assert w["mean"] == pytest.approx(1.0, abs=0.002), (tau, seed, w["mean"])
        assert "first block" in drift_test(x)["reason"]


def test_too_noisy_to_tell_is_not_steady():
    # noise 3x the mean in 400 samples: the drift error exceeds half the mean
    x = 0.1 + 0.3 * np.random.default_rng(11).normal(size=400)
    d = drift_test(x)
    assert not d["steady"] and "too noisy to tell" in d["reason"]
    assert drift_test(0.1 + 0.3 * np.random.default_rng(11).normal(size=400000))["steady"]


def test_too_short_is_not_called_steady():
    d = drift_test([1.0, 1.0, 1.0])
    assert not d["steady"] and "too few samples" in d["reason"]


def _ar1_trials(rng, trials, n, phi, sigma):
    """trials independent stationary AR(1) series of n samples (sd sigma), as rows."""
    e = np.empty((trials, n))
    e[:, 0] = sigma * rng.normal(size=trials)
    w = sigma * np.sqrt(1 - phi * phi) * rng.normal(size=(trials, n))
    for i in range(1, n):
        e[:, i] = phi * e[:, i - 1] + w[:, i]
    return e


@pytest.mark.parametrize("phi, lo, hi", [(0.95, 0.925, 0.97), (0.0, 0.93, 0.975)])
def test_error_covers_the_mean(phi, lo, hi):
    """drift_test's err is a standard error: mean +- 2 err covers the known mean in ~95 % of
    fixed-seed trials. AR(1) noise of coefficient 0.95 (correlation time ~39 samples), 4000
    samples in 10 blocks (~10 correlation times each): 93.4 % with the lag-1 widening
    (block_error), 91.75 % with the plain sd / sqrt(k) it replaced (below the bound: the
    test fails on it); white noise: 93.55 %, plain 91.55 % (the t distribution's tails at
    9 dof), and not over-covered. 2000 trials: the binomial sd is 0.005."""
    rng = np.random.default_rng(4242)
    c, trials = 0.03, 2000
    x = c + _ar1_trials(rng, trials, 4000, phi, 0.02)
    cover = 0
    for row in x:
        d = drift_test(row)
        assert d["n_blocks"] == 10 and d["err"] > 0
        cover += abs(d["mean"] - c) <= 2 * d["err"]
    f = cover / trials
    assert lo <= f <= hi, "phi %g: 2-error coverage %.4f outside [%g, %g]" % (phi, f, lo, hi)


@pytest.mark.parametrize("phi, lo, hi", [(0.99, 0.90, 0.96), (0.95, 0.915, 0.96), (0.0, 0.915, 0.96)])
def test_drift_error_covers_zero_drift(phi, lo, hi):
    """drift_test's drift_err is a standard error too: with no drift, |drift| <= 2 drift_err
    as often as a 2-error interval of a slope with 8 degrees of freedom should (10 blocks:
    91.95 % for the t distribution; the rule's z = 2 does not correct for it). 4000 samples,
    fixed seed, 2000 trials (binomial sd 0.006). AR(1) noise of coefficient 0.99
    (correlation time ~200 samples, blocks of 2): the plain slope error from the residuals
    covered 87.95 %, widened by the residuals' lag-1 correlation (ar1_widening) 91.1 %;
    coefficient 0.95: 90.85 % -> 93.1 %; white noise 91.75 % -> 93.75 %. The first two fail
    on the plain error."""
    rng = np.random.default_rng(4343)
    trials = 2000
    x = 0.03 + _ar1_trials(rng, trials, 4000, phi, 0.02)
    cover = 0
    for row in x:
        d = drift_test(row)
        assert d["n_blocks"] == 10 and d["drift_err"] > 0
        cover += abs(d["drift"]) <= 2 * d["drift_err"]
    f = cover / trials
    assert lo <= f <= hi, "phi %g: 2-error drift coverage %.4f outside [%g, %g]" % (phi, f, lo, hi)
