"""agents.stats: interquartile mean, bootstrap intervals (flat and over groups), Wilson, paired change."""

from __future__ import annotations

import numpy as np
import pytest

from agents.stats import aggregate, bootstrap_ci, describe, iqm, paired_relative_change, wilson_interval  # noqa: E402


def test_iqm_is_scipys_trimmed_mean():
    scipy_stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(0)
    for n in range(1, 40):
        x = rng.lognormal(size=n)
        assert iqm(x) == pytest.approx(scipy_stats.trim_mean(x, 0.25), rel=1e-14)
    assert iqm([1.0, 2.0, 3.0, 100.0]) == 2.5  # the outlier is cut
    batch = rng.normal(size=(5, 12))
    np.testing.assert_allclose(iqm(batch, axis=-1), [iqm(row) for row in batch])


def test_bootstrap_is_deterministic_and_sensible():
    rng = np.random.default_rng(1)
    x = rng.normal(10.0, 1.0, size=200)
    a, b = bootstrap_ci(x), bootstrap_ci(x)
    assert a == b  # fixed bootstrap seed
    assert a[0] < x.mean() < a[1] and a[1] - a[0] == pytest.approx(2 * 1.96 / np.sqrt(200), rel=0.2)
    assert bootstrap_ci(x, seed=1) != a
    assert bootstrap_ci([3.0, 3.0, 3.0]) == [3.0, 3.0]
    assert bootstrap_ci([]) is None and bootstrap_ci([2.0]) == [2.0, 2.0]


def test_grouped_bootstrap_keeps_the_spread_between_seeds():
    # five "seeds" far apart, many tightly clustered "episodes" each: resampling episodes
    # alone would give a narrow interval; resampling the seeds first keeps their spread
    rng = np.random.default_rng(2)
    centres = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    values = np.concatenate([c + 0.01 * rng.normal(size=50) for c in centres])
    groups = np.repeat(np.arange(5), 50)
    flat = bootstrap_ci(values, n_boot=500)
    grouped = bootstrap_ci(values, groups=groups, n_boot=500)
    assert (grouped[1] - grouped[0]) > 5 * (flat[1] - flat[0])
    with pytest.raises(ValueError):
        bootstrap_ci(values, groups=groups[:-1])


def test_describe_drops_missing_values():
    d = describe([1.0, None, 2.0, float("nan"), 3.0, 10.0], quantiles=(0.95,))
    assert d["n"] == 4 and d["mean"] == 4.0 and d["median"] == 2.5 and d["iqm"] == 2.5
    assert d["ci95"][0] <= d["mean"] <= d["ci95"][1] and "iqm_ci95" in d and d["p95"] > 3.0
    empty = describe([None, None])
    assert empty["n"] == 0 and empty["mean"] is None and empty["ci95"] is None
    assert "iqm_ci95" not in describe([1.0, 2.0], iqm_ci=False)
    agg = aggregate([{"rmse": 1.0}, {"rmse": 3.0}, {"rmse": None}], ["rmse"])
    assert agg["rmse"]["n"] == 2 and agg["rmse"]["mean"] == 2.0


def test_wilson_interval():
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)  # the textbook value
    lo, hi = wilson_interval(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    assert wilson_interval(0, 0) is None


def test_paired_relative_change():
    base = [1.0, 2.0, 4.0, None, 5.0]
    treat = [0.75, 1.5, 3.0, 1.0, None]
    d = paired_relative_change(treat, base)
    assert d["pairs"] == 3 and d["mean"] == pytest.approx(-0.25) and d["ci95"] == pytest.approx([-0.25, -0.25])
    with pytest.raises(ValueError):
        paired_relative_change([1.0], [1.0, 2.0])


def test_largest_relative_change_names_the_pair_and_the_mean_without_it():
    from agents.stats import largest_relative_change

    base = [1.0, 2.0, 4.0, None, 5.0, 0.0]
    treat = [0.75, 3.0, 3.0, 1.0, None, 1.0]
    labels = [(0, 10), (0, 11), (0, 12), (1, 10), (1, 11), (1, 12)]
    big = largest_relative_change(treat, base, labels)
    assert big["label"] == [0, 11] and big["treatment"] == 3.0 and big["baseline"] == 2.0
    assert big["change"] == pytest.approx(0.5) and big["mean_without"] == pytest.approx(-0.25)
    assert largest_relative_change([None], [1.0], [(0, 1)]) is None
    assert largest_relative_change([2.0], [1.0], [(0, 1)])["mean_without"] is None
    with pytest.raises(ValueError):
        largest_relative_change([1.0], [1.0], [(0, 1), (0, 2)])


def test_format_change_writes_a_paired_change_as_the_docs_quote_it():
    from agents.stats import format_change

    r = {"mean": -0.2641, "ci95": [-0.315, -0.1729], "pairs": 4939}
    assert format_change(r) == "-26.4% [-31.5%, -17.3%] (4,939 pairs)"
    assert format_change(r, pairs=False) == "-26.4% [-31.5%, -17.3%]"
    assert format_change({"mean": None}) == format_change(None) == "n/a"
