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


def test_cos_within_one_ulp_up_to_its_limit_and_libm_beyond():
    from quad_env.vecmath import COS_LIMIT

    rng = np.random.default_rng(0)
    k = np.arange(-20000, 20000)
    near_zeros = (k + 0.5) * np.pi  # where cos is tiny: the reduction by pi/2 must be exact
    x = np.concatenate([np.linspace(-10.0, 10.0, 200_001), rng.uniform(-COS_LIMIT, COS_LIMIT, 200_000),
                        near_zeros, np.nextafter(near_zeros, np.inf), [0.0, -0.0, 1e-300, np.pi / 4, COS_LIMIT]])
    assert np.max(ulps(apply("cos", x), np.cos(x))) <= 1.0
    beyond = np.array([np.nextafter(COS_LIMIT, np.inf), -3e6, 1e300])
    np.testing.assert_array_equal(apply("cos", beyond), np.cos(beyond))  # libm takes over
    with np.errstate(invalid="ignore"):
        assert np.all(np.isnan(apply("cos", np.array([np.inf, -np.inf, np.nan]))))


def test_cos_product_lanes_equals_the_scalar_product_lane_by_lane():
    import numba

    from quad_env.vecmath import COS_LIMIT, cos_product, cos_product_lanes

    @numba.njit
    def both(a, b, out, ref):
        cos_product_lanes(a, b, out, 0, a.size)
        for i in range(a.size):
            ref[i] = cos_product(a[i], b[i])

    rng = np.random.default_rng(1)
    a = rng.uniform(-3.0, 3.0, 1001)
    b = rng.uniform(-3.0, 3.0, 1001)
    a[::50] = rng.uniform(-4 * COS_LIMIT, 4 * COS_LIMIT, a[::50].size)  # some lanes need libm
    out, ref = np.empty_like(a), np.empty_like(a)
    both(a, b, out, ref)
    np.testing.assert_array_equal(out, ref)


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-1e6, max_value=1e6))
def test_cos_property(x):
    assert ulps(apply("cos", np.array([x])), np.cos(np.array([x])))[0] <= 1.0
