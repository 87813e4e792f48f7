"""Activation functions (10)-(12), the dynamic gain (11) and p3 of (39)."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from conftest import np_lambda, np_p1, np_p2, np_p3, np_rho
from hypothesis import assume, example, given
from hypothesis import strategies as st
from scipy import integrate

from controllers.activations import (
    SMALL_XI,
    activation_params,
    p1,
    p1_parts,
    p1_parts_small,
    p2,
    p2_in_band,
    p2_with_slope,
    p3,
    p3_coefficients,
    predefined_time_constant,
    rho,
    smoothing_coefficients,
)

alphas = st.floats(1.01, 4.0)
betas = st.floats(0.005, 0.995)
eps_values = st.floats(1e-4, 0.5)
xis = st.floats(-1e3, 1e3, allow_nan=False)
ratios = st.sampled_from([(1, 3), (1, 5), (3, 5), (3, 7), (5, 7), (1, 9), (7, 9)])


def _integral(alpha, beta):
    """int_0^inf dv / (v^alpha + v^beta) by quadrature.

    Split at v = 1; with gamma = alpha - beta, v = y^(1/gamma) on [0, 1] and v = y^(-1/gamma)
    on [1, inf) turn the two pieces into int_0^1 y^a / (1 + y) dy / gamma with
    a = (1 - beta)/gamma - 1 and a = (alpha - 1)/gamma - 1, which quad integrates with its
    algebraic weight to full precision even for alpha - beta close to 0.
    """
    gamma = alpha - beta
    f = lambda y: 1.0 / (1.0 + y)  # noqa: E731
    total = 0.0
    for a in ((1.0 - beta) / gamma - 1.0, (alpha - 1.0) / gamma - 1.0):
        value, _ = integrate.quad(f, 0.0, 1.0, weight="alg", wvar=(a, 0.0), epsabs=0, epsrel=1e-13)
        total += value / gamma
    return total


@given(alphas, betas)
@example(2.0, 0.2)
def test_lambda_equals_the_integral(alpha, beta):
    assert predefined_time_constant(alpha, beta) == pytest.approx(_integral(alpha, beta), rel=1e-8)


def test_lambda_paper_value_by_plain_quadrature():
    # the paper's alpha = 2, beta = 0.2, integrated without the change of variables
    value, _ = integrate.quad(lambda v: 1.0 / (v ** 2 + v ** 0.2), 0, np.inf, limit=500)
    assert predefined_time_constant(2.0, 0.2) == pytest.approx(value, rel=1e-7)


@pytest.mark.parametrize("alpha, beta", [(1.0, 0.5), (2.0, 0.0), (2.0, 1.0), (0.5, 0.2), (math.inf, 0.2)])
def test_lambda_refuses_bad_exponents(alpha, beta):
    with pytest.raises(ValueError):
        predefined_time_constant(alpha, beta)


# ---------------------------------------------------------------------- p2, eq. (12)
@given(alphas, betas, eps_values, st.floats(0.1, 10.0))
@example(2.0, 0.2, 0.01, 2.0)
def test_p2_is_c1_at_eps1(alpha, beta, eps1, tp):
    below = eps1  # |xi| <= eps1: the polynomial branch
    above = np.nextafter(eps1, np.inf)  # the power branch
    kw = dict(tp=tp, alpha=alpha, beta=beta, eps1=eps1)
    for sign in (1.0, -1.0):
        left, right = p2(sign * below, **kw), p2(sign * above, **kw)
        assert left == pytest.approx(right, rel=1e-9)
        assert p2(sign * below, slope=True, **kw) == pytest.approx(p2(sign * above, slope=True, **kw), rel=1e-9)
    # and the printed iota_1, iota_2 make the two branches meet (value and slope) exactly
    i1, i2 = smoothing_coefficients(alpha, beta, eps1)
    assert i1 * eps1 + i2 * eps1 ** 2 == pytest.approx(eps1 ** alpha + eps1 ** beta, rel=1e-12)
    assert i1 + 2 * i2 * eps1 == pytest.approx(alpha * eps1 ** (alpha - 1) + beta * eps1 ** (beta - 1), rel=1e-12)


@given(alphas, betas, eps_values, xis)
def test_p2_slope_is_its_derivative(alpha, beta, eps1, xi):
    h = 1e-6 * max(abs(xi), eps1)
    assume(abs(abs(xi) - eps1) > 4 * h)
    kw = dict(tp=2.0, alpha=alpha, beta=beta, eps1=eps1)
    fd = (p2(xi + h, **kw) - p2(xi - h, **kw)) / (2 * h)
    assert p2(xi, slope=True, **kw) == pytest.approx(fd, rel=1e-5)


@given(alphas, betas, eps_values, xis)
@example(2.0, 0.2, 0.01, 0.005)
@example(2.0, 0.2, 0.01, 3.0)
def test_p2_matches_the_printed_formula(alpha, beta, eps1, xi):
    kw = dict(tp=2.0, alpha=alpha, beta=beta, eps1=eps1)
    assert p2(xi, **kw) == pytest.approx(float(np_p2(xi, 2.0, alpha, beta, eps1)), rel=1e-11, abs=1e-300)
    if xi != 0:
        assert p2(xi, slope=True, **kw) == pytest.approx(float(np_p2(xi, 2.0, alpha, beta, eps1, slope=True)),
                                                         rel=1e-11)


@given(alphas, betas, eps_values, xis, xis)
def test_p2_is_odd_and_increasing(alpha, beta, eps1, a, b):
    kw = dict(tp=2.0, alpha=alpha, beta=beta, eps1=eps1)
    assert p2(-a, **kw) == -p2(a, **kw)
    lo, hi = sorted((a, b))
    assert p2(lo, **kw) <= p2(hi, **kw)
    if hi - lo > 1e-6:
        assert p2(lo, **kw) < p2(hi, **kw)
    assert p2(a, slope=True, **kw) > 0


# ---------------------------------------------------------------------- p1, eq. (10)
@given(alphas, betas, st.floats(0.1, 10.0), st.floats(0.0, 50.0), xis, xis)
def test_p1_is_odd_and_increasing(alpha, beta, mu, gain, a, b):
    kw = dict(fuzzy=gain, tp=2.0, alpha=alpha, beta=beta, mu=mu)
    assert p1(-a, **kw) == -p1(a, **kw)
    lo, hi = sorted((a, b))
    assert p1(lo, **kw) <= p1(hi, **kw)
    if hi - lo > 1e-6:
        assert p1(lo, **kw) < p1(hi, **kw)


@given(alphas, betas, st.floats(0.1, 10.0), st.floats(0.0, 50.0), xis)
@example(2.0, 0.2, 16 / math.pi, 0.0, 0.0)
def test_p1_matches_the_printed_formula(alpha, beta, mu, gain, xi):
    got = p1(xi, fuzzy=gain, tp=2.0, alpha=alpha, beta=beta, mu=mu)
    assert got == pytest.approx(float(np_p1(xi, gain, 2.0, alpha, beta, mu)), rel=1e-11, abs=1e-300)


def test_p1_jumps_by_twice_the_fuzzy_gain_at_zero():
    tiny = 1e-300
    assert p1(tiny, fuzzy=3.0) - p1(-tiny, fuzzy=3.0) == pytest.approx(6.0, rel=1e-12)
    assert p1(0.0, fuzzy=3.0) == 0.0


# ---------------------------------------------------------------------- rho, eq. (11)
@given(st.floats(-1e12, 1e12, allow_nan=False), st.floats(1e-3, 10.0))
@example(0.0, 16 / math.pi)
@example(1e12, 16 / math.pi)
@example(-1e12, 16 / math.pi)
@example(1e-300, 16 / math.pi)
def test_rho_lies_in_its_range(xi, mu):
    value = float(np.reshape(rho(xi, mu=mu), -1)[0])
    assert 1.0 <= value < math.exp(mu * math.pi / 2)
    # arcsin is ill-conditioned near 1 (|xi| large): the two roundings differ there
    assert value == pytest.approx(float(np_rho(xi, mu)), rel=1e-12 if abs(xi) < 1e4 else 1e-8)


def test_rho_at_zero_is_one_and_grows_with_abs_xi():
    xs = np.array([0.0, 1e-3, 0.1, 1.0, 10.0, 1e6])
    values = rho(xs)
    assert values[0] == 1.0
    assert np.all(np.diff(values) > 0)
    assert np.array_equal(rho(-xs), values)


def test_arccsc_identity():
    # arccsc(1/|xi| + 1) = arcsin(|xi| / (1 + |xi|)), docs/PAPER_NOTES.md
    xi = np.array([1e-6, 0.3, 2.0, 1e5])
    mu = 16 / math.pi
    assert np.allclose(np.log(rho(xi, mu=mu)) / mu, np.arcsin(xi / (1 + xi)), rtol=1e-13)


# ---------------------------------------------------------------------- p3 of (39)
@given(ratios, eps_values)
@example((3, 5), 0.01)
def test_p3_is_c1_at_eps2(c, eps2):
    c1, c2 = c
    above = np.nextafter(eps2, np.inf)
    for sign in (1.0, -1.0):
        assert p3(sign * eps2, c1, c2, eps2) == pytest.approx(p3(sign * above, c1, c2, eps2), rel=1e-9)
        assert p3(sign * eps2, c1, c2, eps2, slope=True) == pytest.approx(
            p3(sign * above, c1, c2, eps2, slope=True), rel=1e-9)
    r, l1, l2 = p3_coefficients(c1, c2, eps2)
    assert r == c1 / c2
    assert l1 == pytest.approx((2 - r) * eps2 ** (r - 1), rel=1e-14)
    assert l2 == pytest.approx((r - 1) * eps2 ** (r - 2), rel=1e-14)


@given(ratios, eps_values, xis, xis)
def test_p3_odd_increasing_and_printed(c, eps2, a, b):
    c1, c2 = c
    assert p3(-a, c1, c2, eps2) == -p3(a, c1, c2, eps2)
    lo, hi = sorted((a, b))
    assert p3(lo, c1, c2, eps2) <= p3(hi, c1, c2, eps2)
    assert p3(a, c1, c2, eps2) == pytest.approx(float(np_p3(a, c1, c2, eps2)), rel=1e-11, abs=1e-300)


@given(ratios, eps_values, xis)
def test_p3_slope_is_its_derivative(c, eps2, e):
    c1, c2 = c
    h = 1e-6 * max(abs(e), eps2)
    assume(abs(abs(e) - eps2) > 4 * h)
    fd = (p3(e + h, c1, c2, eps2) - p3(e - h, c1, c2, eps2)) / (2 * h)
    assert p3(e, c1, c2, eps2, slope=True) == pytest.approx(fd, rel=1e-5)


def test_p3_refuses_ratio_outside_unit_interval():
    with pytest.raises(ValueError):
        p3_coefficients(5.0, 3.0, 0.01)


@pytest.mark.parametrize("c1, c2, eps2, name", [(3.0, 5.0, 0.0, "eps2"), (3.0, 0.0, 0.01, "c2"),
                                                 (math.nan, 5.0, 0.01, "c1"), (3.0, 5.0, math.inf, "eps2")])
def test_p3_refuses_parameters_that_are_not_finite_and_positive(c1, c2, eps2, name):
    # (a zero eps2 or c2 divided by zero before the ratio was checked: ZeroDivisionError)
    with pytest.raises(ValueError, match=f"^{name} must be a finite number > 0"):
        p3_coefficients(c1, c2, eps2)


def test_wrappers_keep_shape():
    x = np.linspace(-2, 2, 12).reshape(3, 4)
    for f in (p1, p2, rho, p3):
        assert f(x).shape == (3, 4)
    assert np_lambda(2.0, 0.2) == pytest.approx(predefined_time_constant(2.0, 0.2), rel=1e-15)



@given(st.floats(min_value=-50.0, max_value=50.0, allow_nan=False))
def test_alpha_two_resolved_when_compiled_gives_the_general_numbers(xi):
    """activation_params(alpha=2) compiles |xi|^alpha as a product (SquarePower); the same record
    with the general form (an exponential, then selected away) gives the same bits."""
    from controllers.activations import GeneralPower, SquarePower, _map_p1, _map_p2

    act = activation_params()
    assert isinstance(act.alpha_form, SquarePower)
    assert isinstance(activation_params(alpha=2.5).alpha_form, GeneralPower)
    general = act._replace(alpha_form=GeneralPower())
    x = np.array([xi, 0.5 * xi, 1e-3 * xi])
    gains = np.full(3, 0.7)
    for slope in (False, True):
        a, b = np.empty(3), np.empty(3)
        _map_p2(x, a, act, slope)
        _map_p2(x, b, general, slope)
        np.testing.assert_array_equal(a, b)
    a, b = np.empty(3), np.empty(3)
    _map_p1(x, gains, a, act)
    _map_p1(x, gains, b, general)
    np.testing.assert_array_equal(a, b)


@numba.njit(cache=False)
def _fast_and_general_parts(x, act):
    return p1_parts(x, act), p1_parts_small(x, act), p2_with_slope(x, act), p2_in_band(x, act)


@given(st.floats(min_value=-0.99, max_value=0.99, allow_nan=False, exclude_max=True, exclude_min=True))
@example(0.0)
@example(-0.0)
@example(0.01)
def test_fast_paths_of_p1_and_p2_give_the_bits_of_the_general_ones(xi):
    """p1_parts_small = p1_parts for |xi| < SMALL_XI; p2_in_band = p2_with_slope for
    |xi| <= epsilon_1 (the ARPTNSMC kernel's block-wise fast paths rest on it)."""
    act = activation_params()
    assert abs(xi) < SMALL_XI
    general, small, p2_general, p2_band = _fast_and_general_parts(xi, act)
    assert np.array_equal(np.array(general).view(np.int64), np.array(small).view(np.int64))
    band = xi * act.eps1  # |xi| < 1, so |band| < epsilon_1
    general, small, p2_general, p2_band = _fast_and_general_parts(band, act)
    assert np.array_equal(np.array(p2_general).view(np.int64), np.array(p2_band).view(np.int64))
