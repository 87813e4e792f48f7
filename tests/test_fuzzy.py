"""The Takagi-Sugeno fuzzy gain varrho of Section III-C."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import BASE_1, BASE_2, RULES, gauss, memberships, np_fuzzy_gain
from hypothesis import example, given
from hypothesis import strategies as st

from controllers.fuzzy import PAPER_RULE_BASE_1, PAPER_RULE_BASE_2, FuzzyGainConfig, fuzzy_gain

big_floats = st.floats(-1e12, 1e12, allow_nan=False, allow_infinity=False)
CONFIG = FuzzyGainConfig()


def scalar(x) -> float:
    return float(np.reshape(x, -1)[0])


def test_rule_bases_are_the_papers():
    assert [tuple(map(float, r)) for r in PAPER_RULE_BASE_1] == [tuple(map(float, r)) for r in BASE_1]
    assert [tuple(map(float, r)) for r in PAPER_RULE_BASE_2] == [tuple(map(float, r)) for r in BASE_2]


@given(big_floats, big_floats)
@example(0.0, 0.0)
@example(1e12, 1e12)
@example(-1e12, 1e12)
@example(1e12, 0.0)
@example(0.0, -1e12)
@example(1e-300, -1e-300)
def test_gain_is_finite_and_nonnegative(xi, xi_dot):
    value = scalar(fuzzy_gain(xi, xi_dot))
    assert math.isfinite(value)
    assert value >= 0.0


@given(big_floats, big_floats)
def test_gain_is_finite_with_narrow_memberships(xi, xi_dot):
    # memberships so narrow that every weight underflows: the documented equal-weight fallback
    config = FuzzyGainConfig(chi1_widths=(1e-3,) * 4, chi2_widths=(1e-3,) * 3,
                             chi1_centers=(10.0, 11.0, 12.0, 13.0), chi2_centers=(50.0, 60.0, 70.0))
    value = scalar(fuzzy_gain(xi, xi_dot, config))
    assert math.isfinite(value) and value >= 0.0
    assert value == pytest.approx(np_fuzzy_gain(xi, xi_dot, config), rel=1e-12, abs=1e-300)


@given(st.floats(-20, 20), st.floats(-50, 50))
@example(0.0, 0.0)
@example(0.3, -2.0)
@example(-0.7, 4.0)
@example(1e6, -1e6)
def test_gain_equals_weighted_average(xi, xi_dot):
    assert scalar(fuzzy_gain(xi, xi_dot)) == pytest.approx(np_fuzzy_gain(xi, xi_dot, CONFIG), rel=1e-12,
                                                          abs=1e-300)


def test_gain_equals_weighted_average_for_another_config():
    config = FuzzyGainConfig(chi1_centers=(0.0, 0.1, 0.3, 0.6), chi1_widths=(0.03, 0.05, 0.1, 0.2),
                             chi2_centers=(0.0, 1.0, 2.0), chi2_widths=(0.5, 0.5, 0.7), chi1_max=0.6,
                             chi2_max=2.0)
    rng = np.random.default_rng(3)
    xi = rng.normal(0, 0.5, 200)
    xd = rng.normal(0, 2, 200)
    got = fuzzy_gain(xi, xd, config)
    want = [np_fuzzy_gain(a, b, config) for a, b in zip(xi, xd)]
    assert np.allclose(got, want, rtol=1e-12, atol=0)
    assert got.shape == (200,)


def test_second_rule_base_when_xi_times_xi_dot_is_negative():
    # chi_1 = 0.9 (mostly PL), chi_2 = 4.5 (mostly PL): R1 says 2 chi1 + 1.0 chi2 in the first
    # base and 2 chi1 + 0.6 chi2 in the second, so the two bases differ clearly here.
    chi1, chi2 = 0.9, 4.5
    m1, m2 = memberships(CONFIG, chi1, chi2)
    # the hand computation of the weighted average, written out rule by rule
    w = [m1[a] * m2[b] for a, b in RULES]
    base1 = sum(wq * (a * chi1 + b * chi2) for wq, (a, b) in zip(w, BASE_1)) / sum(w)
    base2 = sum(wq * (a * chi1 + b * chi2) for wq, (a, b) in zip(w, BASE_2)) / sum(w)
    assert abs(base1 - base2) > 0.5  # a real difference to detect
    # the weights from the config's own membership function agree with (13) by hand
    deg1 = CONFIG.memberships(chi1, which=1)
    assert np.allclose(deg1, [gauss(chi1, o, w_) for o, w_ in zip(CONFIG.chi1_centers, CONFIG.chi1_widths)])
    for xi, xd, want in [(chi1, chi2, base1), (-chi1, -chi2, base1), (chi1, -chi2, base2), (-chi1, chi2, base2)]:
        assert scalar(fuzzy_gain(xi, xd)) == pytest.approx(want, rel=1e-12), (xi, xd)


def test_boundary_xi_times_xi_dot_zero_uses_the_first_base():
    # xi xi' = 0 belongs to the first base (">= 0")
    for xi, xd in [(0.0, 3.0), (0.0, -3.0), (0.5, 0.0), (-0.5, 0.0)]:
        assert scalar(fuzzy_gain(xi, xd)) == pytest.approx(np_fuzzy_gain(xi, xd, CONFIG, base=1), rel=1e-12)
    # and at xi = 0, xi' = -3 the two bases differ, so the choice matters
    assert np_fuzzy_gain(0.0, -3.0, CONFIG, base=1) != pytest.approx(np_fuzzy_gain(0.0, -3.0, CONFIG, base=2))


def test_gain_is_zero_at_rest_and_grows_with_the_inputs():
    assert scalar(fuzzy_gain(0.0, 0.0)) == 0.0
    values = fuzzy_gain(np.array([0.01, 0.1, 0.5, 1.0, 10.0]), 0.0)
    assert np.all(np.diff(values) > 0)


def test_gain_refuses_non_finite_input():
    with pytest.raises(ValueError):
        fuzzy_gain(np.nan, 0.0)
    with pytest.raises(ValueError):
        fuzzy_gain(0.0, np.inf)


@pytest.mark.parametrize("kwargs", [dict(chi1_widths=(0.1, 0.1, 0.0, 0.1)), dict(chi2_centers=(0.0, 1.0)),
                                    dict(chi1_max=0.0), dict(rule_base_1=((1.0, 1.0),) * 11)])
def test_config_refuses_bad_fields(kwargs):
    with pytest.raises(ValueError):
        FuzzyGainConfig(**kwargs)


def test_config_is_a_record_of_values_whatever_sequences_it_is_given():
    """A frozen record: lists and arrays are stored as tuples of floats, so it hashes and compares
    by value (a list made it unhashable, an array made == raise)."""
    given = FuzzyGainConfig(chi1_centers=[0, 1 / 3, 2 / 3, 1], chi2_widths=np.ones(3), chi1_max=np.array(1),
                            rule_base_1=np.array(CONFIG.rule_base_1))
    assert given == CONFIG and hash(given) == hash(CONFIG)
    assert isinstance(given.chi1_centers, tuple) and type(given.chi1_max) is float
    with pytest.raises(ValueError, match="chi1_centers needs 4 finite numbers"):
        FuzzyGainConfig(chi1_centers=("0", "1", "2", "3"))  # (text: numpy converted it)


def _extended_gain(xi, xd, config):
    """varrho of (13) and the wtaver in numpy's long double (80-bit on x86: 11 more bits)."""
    ld = np.longdouble
    c1 = np.clip(np.abs(xi), 0, config.chi1_max).astype(ld)[:, None]
    c2 = np.clip(np.abs(xd), 0, config.chi2_max).astype(ld)[:, None]
    m1 = np.exp(-(c1 - np.array(config.chi1_centers, ld)) ** 2 / (2 * np.array(config.chi1_widths, ld) ** 2))
    m2 = np.exp(-(c2 - np.array(config.chi2_centers, ld)) ** 2 / (2 * np.array(config.chi2_widths, ld) ** 2))
    first = np.asarray(xi) * np.asarray(xd) >= 0
    a1, a2 = np.abs(xi).astype(ld), np.abs(xd).astype(ld)
    num = np.zeros(len(xi), ld)
    den = np.zeros(len(xi), ld)
    index1, index2 = {"AZ": 0, "PS": 1, "PM": 2, "PL": 3}, {"PS": 0, "PM": 1, "PL": 2}
    for q, (i, j) in enumerate(RULES):
        w = m1[:, index1[i]] * m2[:, index2[j]]
        a = np.where(first, BASE_1[q][0], BASE_2[q][0])
        b = np.where(first, BASE_1[q][1], BASE_2[q][1])
        num += w * (a * a1 + b * a2)
        den += w
    return num / den


@pytest.mark.skipif(np.finfo(np.longdouble).nmant < 60, reason="needs an extended long double (x86)")
def test_factored_memberships_are_accurate():
    # the evenly spaced sets (UniformSets) leave out the factor common to an input's sets, which
    # the weighted average cancels: varrho stays within a few ulp of the exact value, as the
    # general path (GaussianSets, one exponential per set) does with the same Gaussians
    from controllers.fuzzy import GaussianSets, UniformSets, _map_fuzzy

    table = CONFIG.table()
    assert isinstance(table.chi1_sets, UniformSets) and isinstance(table.chi2_sets, UniformSets)
    # the same Gaussians on the general path
    general = table._replace(
        chi1_sets=GaussianSets(CONFIG.chi1_centers, tuple(-0.5 / w ** 2 for w in CONFIG.chi1_widths)),
        chi2_sets=GaussianSets(CONFIG.chi2_centers, tuple(-0.5 / w ** 2 for w in CONFIG.chi2_widths)))
    rng = np.random.default_rng(7)
    xi = np.concatenate([rng.uniform(-1.5, 1.5, 20000), rng.normal(0, 1e-3, 5000), rng.uniform(-50, 50, 5000)])
    xd = np.concatenate([rng.uniform(-7, 7, 20000), rng.normal(0, 1e-2, 5000), rng.uniform(-80, 80, 5000)])
    exact = _extended_gain(xi, xd, CONFIG)
    got = fuzzy_gain(xi, xd)
    ulps = np.abs((got - exact) / np.spacing(np.abs(got)).astype(np.longdouble)).astype(float)
    assert ulps.max() <= 12.0 and ulps.mean() <= 1.5, (ulps.max(), ulps.mean())
    # and the factored path agrees with the general one to the same few ulp
    other = np.empty_like(xi)
    _map_fuzzy(xi, xd, general, other)
    assert np.allclose(got, other, rtol=2e-15, atol=0)
    ulps_general = np.abs((other - exact) / np.spacing(np.abs(other)).astype(np.longdouble)).astype(float)
    assert ulps_general.max() <= 12.0 and ulps_general.mean() <= 1.5
