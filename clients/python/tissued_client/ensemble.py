"""Ensembles: the mean, its standard error and the per-replica values of each sample.

A server or `tissued run` over an ensemble of R replicas (scene "ensemble": {"replicas": R})
gives each observable its plain name as the ensemble mean, plus ``<name>_se`` when R >= 2:
the standard error across replicas, x.std(ddof=1) / sqrt(R). ``"replicas": R`` is in every
sample. Per-replica values (scene "observe": {"per_replica": true}) come two ways:
  - in the stress stream, ``"per_replica": {"sxy": [R numbers], ...}`` in each message;
  - in `tissued run` output, after each ensemble line, one line per replica: that
    replica's own single-run sample plus ``"replica": r``.

    from tissued_client.ensemble import mean_se, Series
    m, se = mean_se(msg, "sxy")             # se None for a single tissue
    s = Series.from_samples(run_scene(scene))   # or a list of stream messages
    s.mean["sxy"], s.se["sxy"], s.per_replica["sxy"]   # arrays [n], [n], [n, R]

Replica r's seed is tissued_client.ensemble.replica_seed(seed, r) (the rule of
docs/SCENE.md; `tissued run --print-seeds` lists them).
"""
import math

import numpy as np

#: The observables of a sample, each a mean over the replicas (and with _se when R >= 2).
OBSERVABLES = ("sxx", "sxy", "syy", "sxx_aw", "sxy_aw", "syy_aw", "energy", "shape_index",
               "area_sum", "min_area", "t1_count")


def replicas(sample):
    """R of the ensemble this sample comes from (1 for a server or run of one tissue)."""
    return int(sample.get("replicas", 1))


def mean_se(sample, name):
    """(mean, standard error) of an observable; the error is None when R = 1 (undefined)."""
    se = sample.get(name + "_se")
    return sample[name], (None if se is None else float(se))


def per_replica(sample, name):
    """The R per-replica values of an observable in a stream message, as an array, or None
    when the message has none (the server's scene has no observe.per_replica)."""
    pr = sample.get("per_replica")
    if not pr or name not in pr:
        return None
    return np.asarray(pr[name], dtype=float)


def format_mean_se(mean, se, digits=4):
    """'0.01234 ± 0.00056' (just the mean when se is None)."""
    if se is None or not math.isfinite(se):
        return "%.*g" % (digits, mean)
    return "%.*g \u00b1 %.2g" % (digits, mean, se)


def standard_error(values):
    """The rule of the ensemble's _se keys: sample standard deviation (n - 1) / sqrt(n)."""
    v = np.asarray(values, dtype=float)
    if len(v) < 2:
        return math.nan
    return float(v.std(ddof=1) / math.sqrt(len(v)))


def split_run(samples):
    """`tissued run` output (a list of sample dicts) as (ensemble lines, {r: replica r's
    lines}); the per-replica dict is empty without observe.per_replica."""
    means, reps = [], {}
    for s in samples:
        r = s.get("replica")
        if r is None:
            means.append(s)
        else:
            reps.setdefault(int(r), []).append(s)
    return means, reps


def replica_seed(seed, r):
    """Replica r's tissue seed: r = 0 gives seed itself; r >= 1 a splitmix64 mix of (seed, r)
    reduced to [0, 2^53) (docs/SCENE.md, "ensemble")."""
    if r == 0:
        return int(seed)
    m = 0xFFFFFFFFFFFFFFFF
    z = (int(seed) + (int(r) * 0x9E3779B97F4A7C15)) & m
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & m
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & m
    z ^= z >> 31
    return z >> 11


class Series:
    """A run's or a stream's samples, column-wise, with the ensemble's parts apart.

    replicas: R; n: samples; columns[name]: every numeric key as an array (step, time, strain,
    shear_rate, ... and the means); mean[name], se[name]: for each observable (se all NaN when
    R = 1); per_replica[name]: [n, R] array when the samples carry per-replica values, else
    None. Works for stream messages (per_replica arrays) and `tissued run` output
    (per-replica lines after each ensemble line)."""

    def __init__(self, samples, per_replica_rows=None):
        self.samples = samples
        self.n = len(samples)
        self.replicas = replicas(samples[0]) if samples else 1
        keys = []
        for s in samples[:1]:
            keys = [k for k, v in s.items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
        self.columns = {k: np.array([s.get(k, np.nan) for s in samples], dtype=float) for k in keys}
        self.mean = {k: self.columns[k] for k in OBSERVABLES if k in self.columns}
        self.se = {k: self.columns.get(k + "_se", np.full(self.n, np.nan)) for k in self.mean}
        self.per_replica = {k: None for k in self.mean}
        if per_replica_rows:
            R = self.replicas
            if sorted(per_replica_rows) != list(range(R)):
                raise ValueError("per-replica lines for replicas %s, expected 0..%d" % (sorted(per_replica_rows), R - 1))
            for r, rows in per_replica_rows.items():
                if [x["step"] for x in rows] != [x["step"] for x in samples]:
                    raise ValueError("replica %d's lines are not at the ensemble's steps" % r)
            for k in self.mean:
                self.per_replica[k] = np.array([[per_replica_rows[r][i][k] for r in range(R)]
                                                for i in range(self.n)], dtype=float).reshape(self.n, R)
        elif samples and samples[0].get("per_replica"):
            for k in self.mean:
                if k in samples[0]["per_replica"]:
                    self.per_replica[k] = np.array([s["per_replica"][k] for s in samples],
                                                   dtype=float).reshape(self.n, -1)

    @classmethod
    def from_samples(cls, samples):
        """From stream messages (stress topic) or `tissued run` output lines."""
        samples = [s for s in samples if s.get("topic", "stress") == "stress"]
        means, reps = split_run(samples)
        return cls(means, reps)

    def band(self, name="sxy"):
        """(mean - se, mean + se) arrays, or None for a single tissue."""
        if self.replicas < 2 or name not in self.se:
            return None
        m, e = self.mean[name], self.se[name]
        return m - e, m + e

    def replica_series(self, r, name="sxy"):
        """Replica r's values of one observable (needs per-replica values)."""
        pr = self.per_replica.get(name)
        if pr is None:
            raise ValueError("these samples carry no per-replica values (observe.per_replica)")
        return pr[:, r]

    def __repr__(self):
        return "<ensemble Series: %d samples of %d replica(s)>" % (self.n, self.replicas)
