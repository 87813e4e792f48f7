"""The vectorisable exp/log/asin against numpy (libm), to within 1 ulp."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_env.vecmath import apply


def ulps(a, b):
    return np.abs(a - b) / np.spacing(np.maximum(np.abs(b), np.finfo(float).tiny))


def test_exp_dense_grid_within_one_ulp():
    x = np.linspace(-708.0, 709.0, 200_001)
    assert np.max(ulps(apply("exp", x), np.exp(x))) <= 1.0


def test_exp_saturates_instead_of_overflowing():
    out = apply("exp", np.array([-1e4, 1e4]))
    assert np.all(np.isfinite(out)) and out[0] < 1e-300 and out[1] > 1e307


def test_log_over_all_magnitudes_within_one_ulp():
    x = np.concatenate([np.exp(np.linspace(-744.0, 709.0, 200_001)), [5e-324, 1e-310, 1.0, 2.0, np.sqrt(2.0)]])
    ref = np.log(x)
    got = apply("log", x)
    assert got[np.flatnonzero(x == 1.0)[0]] == 0.0
    assert np.max(ulps(got, ref)[ref != 0]) <= 1.0


def test_asin_on_unit_interval_within_one_ulp():
    x = np.concatenate([np.linspace(0.0, 1.0, 200_001), [0.4999999999, 0.5, 0.9749999999, 0.975, 1.0]])
    assert np.max(ulps(apply("asin", x), np.arcsin(x))) <= 1.0


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-700, max_value=700))
def test_exp_property(x):
    assert ulps(apply("exp", np.array([x])), np.exp(np.array([x])))[0] <= 1.0


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=1e-300, max_value=1e300))
def test_log_property(x):
    ref = np.log(np.array([x]))
    got = apply("log", np.array([x]))
    assert abs(got[0] - ref[0]) <= np.spacing(abs(ref[0])) or ref[0] == got[0]
