"""Aggregate statistics over training seeds and episodes: mean, interquartile mean, bootstrap CIs.

Used by ``quadtrack sweep`` (over the trials of a sweep), ``quadtrack montecarlo`` (over
episodes) and meant for any evaluation over several trained models (seeds x episodes). Plain
numpy; every random draw comes from ``numpy.random.default_rng(seed)`` with a fixed default
seed, so the same values in the same order always give the same numbers.

Definitions
-----------
interquartile mean (IQM)
    the mean of the middle 50 % of the sorted values: ``floor(0.25 n)`` values are cut from
    each end (``scipy.stats.trim_mean(x, 0.25)``, the convention of Agarwal et al., "Deep RL at
    the edge of the statistical precipice", 2021, and their ``rliable`` library). For n < 4 it
    is the plain mean.
95 % bootstrap interval
    the percentile interval (2.5 % and 97.5 % quantiles) of the statistic over ``n_boot``
    resamples with replacement. With ``groups`` (e.g. the training seed of each value) the
    resampling is two-level: first the groups, with replacement, then the values within each
    drawn group, with replacement; the statistic is taken over the pooled resample. This keeps
    the between-seed spread in the interval, which a flat resample of seeds x episodes would
    understate.
Wilson interval
    the 95 % score interval of a share k / n (diverged episodes): never outside [0, 1], sensible
    for k = 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

BOOTSTRAP_SEED = 0
N_BOOT = 2000
CONFIDENCE = 0.95
_BATCH = 256  # resamples drawn at a time (bounds the memory of a flat bootstrap)


def iqm(values, axis=None) -> float | np.ndarray:
    """Interquartile mean (module docstring); NaN for no values. ``axis`` as in numpy."""
    a = np.asarray(values, dtype=np.float64)
    if axis is None:
        a = a.ravel()
        axis = 0
    a = np.moveaxis(a, axis, -1)
    n = a.shape[-1]
    if n == 0:
        return float("nan") if a.ndim == 1 else np.full(a.shape[:-1], np.nan)
    cut = int(0.25 * n)
    s = np.sort(a, axis=-1)[..., cut:n - cut]
    m = np.mean(s, axis=-1)
    return float(m) if np.ndim(m) == 0 else m


def _percentile_interval(samples: np.ndarray, confidence: float) -> list[float]:
    alpha = 0.5 * (1.0 - confidence)
    lo, hi = np.quantile(samples, [alpha, 1.0 - alpha])
    return [float(lo), float(hi)]


def bootstrap_ci(values, statistic: Callable = np.mean, *, groups=None, n_boot: int = N_BOOT,
                 confidence: float = CONFIDENCE, seed: int = BOOTSTRAP_SEED) -> list[float] | None:
    """Percentile bootstrap interval ``[lo, hi]`` of ``statistic`` (module docstring).

    ``statistic(a, axis=-1)`` must reduce the last axis (``np.mean``, ``np.median``,
    :func:`iqm`); ``groups`` (one label per value) switches to the two-level resample. Returns
    None for no values; ``[x, x]`` for a single value.
    """
    a = np.asarray(values, dtype=np.float64).ravel()
    if a.size == 0:
        return None
    if a.size == 1:
        return [float(a[0]), float(a[0])]
    rng = np.random.default_rng(seed)
    if groups is None:
        stats = np.empty(n_boot)
        for start in range(0, n_boot, _BATCH):
            b = min(_BATCH, n_boot - start)
            idx = rng.integers(0, a.size, size=(b, a.size))
            stats[start:start + b] = statistic(a[idx], axis=-1)
        return _percentile_interval(stats, confidence)
    labels = np.asarray(groups).ravel()
    if labels.size != a.size:
        raise ValueError(f"{labels.size} group labels for {a.size} values")
    members = [a[labels == g] for g in dict.fromkeys(labels.tolist())]
    stats = np.empty(n_boot)
    for k in range(n_boot):
        chosen = rng.integers(0, len(members), size=len(members))
        pooled = np.concatenate([members[g][rng.integers(0, members[g].size, size=members[g].size)]
                                 for g in chosen])
        stats[k] = statistic(pooled[None, :], axis=-1)[0]
    return _percentile_interval(stats, confidence)


def describe(values, *, groups=None, n_boot: int = N_BOOT, seed: int = BOOTSTRAP_SEED,
             quantiles: Sequence[float] = (), iqm_ci: bool = True) -> dict:
    """``{"n", "mean", "std", "median", "iqm", "ci95", "iqm_ci95"}`` of the finite values.

    ``ci95`` is the bootstrap interval of the mean, ``iqm_ci95`` that of the IQM (both with the
    fixed ``seed``; ``iqm_ci=False`` leaves the latter out, it sorts every resample and is slow
    for tens of thousands of values); ``std`` is the population standard deviation. ``quantiles`` adds
    ``"p50"``-style keys (e.g. ``(0.95,)`` gives ``"p95"``). Every number is None when there
    are no values (all episodes diverged). ``groups`` as in :func:`bootstrap_ci` (None and NaN
    values are dropped together with their labels).
    """
    raw = np.array([np.nan if v is None else v for v in np.ravel(np.asarray(values, dtype=object))],
                   dtype=np.float64)
    keep = np.isfinite(raw)
    a = raw[keep]
    labels = None if groups is None else np.asarray(groups).ravel()[keep]
    out = {"n": int(a.size)}
    if a.size == 0:
        out.update({"mean": None, "std": None, "median": None, "iqm": None, "ci95": None})
        if iqm_ci:
            out["iqm_ci95"] = None
        for q in quantiles:
            out[_qkey(q)] = None
        return out
    out.update({
        "mean": float(np.mean(a)),
        "std": float(np.std(a)),
        "median": float(np.median(a)),
        "iqm": iqm(a),
        "ci95": bootstrap_ci(a, np.mean, groups=labels, n_boot=n_boot, seed=seed),
    })
    if iqm_ci:
        out["iqm_ci95"] = bootstrap_ci(a, iqm, groups=labels, n_boot=n_boot, seed=seed)
    for q in quantiles:
        out[_qkey(q)] = float(np.quantile(a, q))
    return out


def _qkey(q: float) -> str:
    return f"p{100 * q:g}".replace(".", "_")


def wilson_interval(k: int, n: int, confidence: float = CONFIDENCE) -> list[float] | None:
    """Wilson score interval of the share ``k / n`` (None for n = 0)."""
    if n <= 0:
        return None
    z = _normal_quantile(0.5 + 0.5 * confidence)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if k == 0 else max(0.0, centre - half)  # exactly 0 and 1 at the ends (not 1e-17 off)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return [lo, hi]


def _normal_quantile(p: float) -> float:
    """Inverse of the standard normal CDF (bisection on erf; exact to ~1e-12)."""
    lo, hi = -10.0, 10.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if 0.5 * (1.0 + math.erf(mid / math.sqrt(2.0))) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _pairs(treatment, baseline) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The two sides of paired values as float arrays (None: NaN) and the mask of the pairs kept:
    both finite and a nonzero baseline. ValueError if the sides differ in length."""
    t = np.array([np.nan if v is None else v for v in treatment], dtype=np.float64)
    b = np.array([np.nan if v is None else v for v in baseline], dtype=np.float64)
    if t.shape != b.shape:
        raise ValueError(f"{t.size} treatment values for {b.size} baseline values")
    return t, b, np.isfinite(t) & np.isfinite(b) & (b != 0)


def paired_relative_change(treatment, baseline, *, groups=None, n_boot: int = N_BOOT,
                           seed: int = BOOTSTRAP_SEED) -> dict:
    """``treatment / baseline - 1`` per pair (e.g. residual vs. expert on the same episode),
    described as by :func:`describe` (so ``-0.25`` is 25 % lower). Pairs where either value is
    missing (a diverged episode) or the baseline is 0 are dropped; ``"pairs"`` counts the rest."""
    t, b, ok = _pairs(treatment, baseline)
    labels = None if groups is None else np.asarray(groups).ravel()[ok]
    out = describe(t[ok] / b[ok] - 1.0, groups=labels, n_boot=n_boot, seed=seed)
    out["pairs"] = out.pop("n")
    return out


def largest_relative_change(treatment, baseline, labels) -> dict | None:
    """The pair of :func:`paired_relative_change`'s with the largest ``treatment / baseline - 1``
    and what the mean over the pairs would be without it (how much one episode moves the mean):
    ``{"label", "treatment", "baseline", "change", "mean_without"}``, ``label`` the pair's entry
    of ``labels`` (e.g. (training seed, episode seed)); None when no pair is left. Pairs are
    dropped as there (a missing value or a zero baseline)."""
    t, b, kept = _pairs(treatment, baseline)
    if t.size != len(labels):
        raise ValueError(f"{t.size} pairs and {len(labels)} labels")
    ok = np.flatnonzero(kept)
    if ok.size == 0:
        return None
    change = t[ok] / b[ok] - 1.0
    k = int(np.argmax(change))
    rest = np.delete(change, k)
    i = int(ok[k])
    return {"label": list(labels[i]) if isinstance(labels[i], tuple) else labels[i], "treatment": float(t[i]),
            "baseline": float(b[i]), "change": float(change[k]),
            "mean_without": float(rest.mean()) if rest.size else None}


def format_change(r: dict | None, pairs: bool = True) -> str:
    """A relative change of :func:`paired_relative_change` as the docs write it: mean [95 %
    interval] and, with ``pairs`` (where ``r`` counts them), its number of pairs, e.g.
    ``-26.4% [-31.5%, -17.3%] (248 pairs)``; ``"n/a"`` where there is none."""
    if not r or r.get("mean") is None:
        return "n/a"
    text = f"{r['mean']:+.1%} [{r['ci95'][0]:+.1%}, {r['ci95'][1]:+.1%}]"
    return f"{text} ({r['pairs']:,} pairs)" if pairs and r.get("pairs") is not None else text


def aggregate(rows: Sequence[dict], keys: Sequence[str], *, groups=None, n_boot: int = N_BOOT,
              seed: int = BOOTSTRAP_SEED, quantiles: Sequence[float] = (), iqm_ci: bool = True) -> dict:
    """``{key: describe([row[key] for row in rows])}`` for each key (missing/None values dropped)."""
    return {k: describe([r.get(k) for r in rows], groups=groups, n_boot=n_boot, seed=seed, quantiles=quantiles,
                        iqm_ci=iqm_ci)
            for k in keys}
