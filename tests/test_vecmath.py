"""The vectorisable exp/log/asin against numpy (libm), to within 1 ulp."""

import numba
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_env.vecmath import apply, cos_product, cos_product_lanes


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


@numba.njit
def _cos_lanes_and_products(a, b, out, ref):
    """cos_product_lanes over all of a, b into out, and cos_product lane by lane into ref."""
    cos_product_lanes(a, b, out, 0, a.size)
    for i in range(a.size):
        ref[i] = cos_product(a[i], b[i])


def test_cos_product_lanes_equals_the_scalar_product_lane_by_lane():
    from quad_env.vecmath import COS_LIMIT

    rng = np.random.default_rng(1)
    a = rng.uniform(-3.0, 3.0, 1001)
    b = rng.uniform(-3.0, 3.0, 1001)
    a[::50] = rng.uniform(-4 * COS_LIMIT, 4 * COS_LIMIT, a[::50].size)  # some lanes need libm
    out, ref = np.empty_like(a), np.empty_like(a)
    _cos_lanes_and_products(a, b, out, ref)
    np.testing.assert_array_equal(out, ref)


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-1e6, max_value=1e6))
def test_cos_property(x):
    assert ulps(apply("cos", np.array([x])), np.cos(np.array([x])))[0] <= 1.0


def _bits(a):
    return np.ascontiguousarray(a).view(np.int64)


def test_fast_paths_give_the_bits_of_the_functions_they_stand_for():
    """fast_cos_small = fast_cos on [-SMALL_ANGLE, SMALL_ANGLE] and fast_asin_below_half =
    fast_asin on [0, 0.5), bit for bit (the kernels' block-wise fast paths rest on it)."""
    import numba

    from quad_env.vecmath import SMALL_ANGLE, fast_asin, fast_asin_below_half, fast_cos, fast_cos_small

    @numba.njit
    def both(x, y, c1, c2, a1, a2):
        for i in range(x.size):
            c1[i] = fast_cos(x[i])
            c2[i] = fast_cos_small(x[i])
            a1[i] = fast_asin(y[i])
            a2[i] = fast_asin_below_half(y[i])

    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-SMALL_ANGLE, SMALL_ANGLE, 400_000), rng.uniform(-1e-6, 1e-6, 10_000),
                        SMALL_ANGLE - rng.uniform(0.0, 1e-9, 1000), [0.0, -0.0, 5e-324, SMALL_ANGLE, -SMALL_ANGLE]])
    y = np.concatenate([rng.uniform(0.0, 0.5, x.size - 4), [0.0, 5e-324, np.nextafter(0.5, 0.0), 0.25]])
    out = [np.empty_like(x) for _ in range(4)]
    both(x, y, *out)
    np.testing.assert_array_equal(_bits(out[0]), _bits(out[1]))
    np.testing.assert_array_equal(_bits(out[2]), _bits(out[3]))


def test_cos_product_lanes_small_angle_path_equals_the_scalar_product():
    from quad_env.vecmath import SMALL_ANGLE

    rng = np.random.default_rng(4)
    # the small-angle path; one lane beyond pi/4 (where the reduction takes n = 1): the general one
    for top in (SMALL_ANGLE, 0.79, 0.85, 1.0, 1.5, 3.0):
        a = rng.uniform(-SMALL_ANGLE, SMALL_ANGLE, 1001)
        b = rng.uniform(-SMALL_ANGLE, SMALL_ANGLE, 1001)
        a[500] = top
        out, ref = np.empty_like(a), np.empty_like(a)
        _cos_lanes_and_products(a, b, out, ref)
        np.testing.assert_array_equal(_bits(out), _bits(ref))
