"""Predefined-time activation functions (10)-(12) and p3 of (39).

Each function exists as a compiled scalar kernel (used inside the fused loops) and as a
vectorised numpy-facing wrapper of the same kernel (used by users and tests).

Symbols: T_p (``tp``), alpha > 1, 0 < beta < 1, mu > 0, epsilon_1 (``eps1``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from controllers.vecmath import fast_asin, fast_exp, fast_log

# Inlined and with numpy's error model (no zero-division checks), so that loops over a
# block of drones vectorise; fast_exp/fast_log/fast_asin are vectorisable ~1 ulp versions.
jit = numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")


def predefined_time_constant(alpha: float, beta: float) -> float:
    """lambda = pi csc((1 - beta) pi / (alpha - beta)) / (alpha - beta), below (10).

    Notes
    -----
    lambda equals the integral of dv / (v^alpha + v^beta) over (0, inf), which makes the
    settling-time bound (25) equal T_p / 4.
    """
    if not (alpha > 1.0 and 0.0 < beta < 1.0):
        raise ValueError(f"need alpha > 1 and 0 < beta < 1, got alpha={alpha}, beta={beta}")
    return math.pi / math.sin((1.0 - beta) * math.pi / (alpha - beta)) / (alpha - beta)


def smoothing_coefficients(alpha: float, beta: float, eps1: float) -> tuple[float, float]:
    """iota_1, iota_2 of (12), which make p2 C^1 at |xi| = epsilon_1."""
    iota1 = (2.0 - alpha) * eps1 ** (alpha - 1.0) + (2.0 - beta) * eps1 ** (beta - 1.0)
    iota2 = (alpha - 1.0) * eps1 ** (alpha - 2.0) + (beta - 1.0) * eps1 ** (beta - 2.0)
    return iota1, iota2


@jit
def abs_pow(a, exponent):
    """|a|^exponent for a >= 0 with the common exponent 2 special-cased."""
    if exponent == 2.0:
        return a * a
    if exponent == 1.0:
        return a
    value = fast_exp(exponent * fast_log(a))  # fast_log(0) is finite (about -746); selected away below
    return value if a > 0.0 else 0.0


@jit
def sign(x):
    return (1.0 if x > 0.0 else 0.0) - (1.0 if x < 0.0 else 0.0)


@jit
def dynamic_gain(xi, mu):
    """rho(xi) = exp(mu arccsc(1/|xi| + 1)) = exp(mu arcsin(|xi| / (1 + |xi|))), eq. (11).

    rho lies in [1, exp(mu pi / 2)); rho(0) = 1.
    """
    a = abs(xi)
    return fast_exp(mu * fast_asin(a / (1.0 + a)))


@jit
def p2_scalar(xi, tp, alpha, beta, lam, eps1, iota1, iota2):
    """Differentiable PTAF p2 of (12)."""
    a = abs(xi)
    k = 2.0 * lam / tp
    if a > eps1:
        return k * (abs_pow(a, alpha) + abs_pow(a, beta)) * sign(xi)
    return k * (iota1 * xi + iota2 * xi * a)


@jit
def p2_slope_scalar(xi, tp, alpha, beta, lam, eps1, iota1, iota2):
    """d p2 / d xi, the diagonal of dP2/d epsilon in (16) and (18)."""
    a = abs(xi)
    k = 2.0 * lam / tp
    if a > eps1:
        return k * (alpha * abs_pow(a, alpha - 1.0) + beta * abs_pow(a, beta) / a)
    return k * (iota1 + 2.0 * iota2 * a)


@jit
def p2_with_slope(xi, tp, alpha, beta, lam, eps1, iota1, iota2):
    """(p2(xi), p2'(xi)) of (12) together, sharing the powers of |xi|."""
    a = abs(xi)
    k = 2.0 * lam / tp
    if a > eps1:
        pa = abs_pow(a, alpha)
        pb = abs_pow(a, beta)
        return k * (pa + pb) * sign(xi), k * (alpha * pa + beta * pb) / a
    return k * (iota1 * xi + iota2 * xi * a), k * (iota1 + 2.0 * iota2 * a)


@jit
def p1_scalar(xi, fuzzy, tp, alpha, beta, lam, mu):
    """Fuzzy adaptive PTAF p1 of (10), given the fuzzy adaptive parameter varrho."""
    a = abs(xi)
    s = sign(xi)
    return (4.0 * lam / tp * (abs_pow(a, alpha) + abs_pow(a, beta)) * s
            + fuzzy * s + dynamic_gain(xi, mu) * xi)


@jit
def p3_scalar(e, ratio, eps2, l1, l2):
    """p3 of (39): |e|^(c1/c2) sign(e) outside epsilon_2, C^1 polynomial inside."""
    a = abs(e)
    if a > eps2:
        return abs_pow(a, ratio) * sign(e)
    return l1 * e + l2 * e * a


@jit
def p3_slope_scalar(e, ratio, eps2, l1, l2):
    """d p3 / d e (the diagonal of dP3/d epsilon)."""
    a = abs(e)
    if a > eps2:
        return ratio * abs_pow(a, ratio) / a
    return l1 + 2.0 * l2 * a


# --------------------------------------------------------------------------------------
# Vectorised wrappers (numpy in, numpy out)
# --------------------------------------------------------------------------------------
@numba.njit(cache=True, error_model="numpy")
def _map_p2(x, out, tp, alpha, beta, lam, eps1, iota1, iota2, slope):
    for i in range(x.size):
        if slope:
            out[i] = p2_slope_scalar(x[i], tp, alpha, beta, lam, eps1, iota1, iota2)
        else:
            out[i] = p2_scalar(x[i], tp, alpha, beta, lam, eps1, iota1, iota2)


@numba.njit(cache=True, error_model="numpy")
def _map_p1(x, fuzzy, out, tp, alpha, beta, lam, mu):
    for i in range(x.size):
        out[i] = p1_scalar(x[i], fuzzy[i], tp, alpha, beta, lam, mu)


@numba.njit(cache=True, error_model="numpy")
def _map_rho(x, out, mu):
    for i in range(x.size):
        out[i] = dynamic_gain(x[i], mu)


@numba.njit(cache=True, error_model="numpy")
def _map_p3(x, out, ratio, eps2, l1, l2, slope):
    for i in range(x.size):
        if slope:
            out[i] = p3_slope_scalar(x[i], ratio, eps2, l1, l2)
        else:
            out[i] = p3_scalar(x[i], ratio, eps2, l1, l2)


def _flat(x):
    shape = np.shape(x)
    return np.ascontiguousarray(x, dtype=np.float64).reshape(-1), shape


def p2(xi, tp=2.0, alpha=2.0, beta=0.2, eps1=0.01, slope=False):
    """p2 of (12) (or its slope with ``slope=True``), elementwise on an array."""
    lam = predefined_time_constant(alpha, beta)
    i1, i2 = smoothing_coefficients(alpha, beta, eps1)
    x, shape = _flat(xi)
    out = np.empty_like(x)
    _map_p2(x, out, float(tp), float(alpha), float(beta), lam, float(eps1), i1, i2, bool(slope))
    return out.reshape(shape)


def p1(xi, fuzzy=0.0, tp=2.0, alpha=2.0, beta=0.2, mu=16.0 / math.pi):
    """p1 of (10), elementwise, with the fuzzy adaptive parameter ``fuzzy`` (varrho >= 0)."""
    lam = predefined_time_constant(alpha, beta)
    x, shape = _flat(xi)
    f = np.ascontiguousarray(np.broadcast_to(np.asarray(fuzzy, dtype=np.float64), shape)).reshape(-1)
    out = np.empty_like(x)
    _map_p1(x, f, out, float(tp), float(alpha), float(beta), lam, float(mu))
    return out.reshape(shape)


def rho(xi, mu=16.0 / math.pi):
    """The dynamic adaptive parameter rho(xi) of (11), elementwise."""
    x, shape = _flat(xi)
    out = np.empty_like(x)
    _map_rho(x, out, float(mu))
    return out.reshape(shape)


def p3_coefficients(c1: float, c2: float, eps2: float) -> tuple[float, float, float]:
    """(ratio, l1, l2) of p3: ratio = c1/c2, l1 = (2 - r) eps2^(r-1), l2 = (r - 1) eps2^(r-2).

    The paper misprints both coefficients as "epsilon^2 = ..."; this is the reading by
    analogy with iota_1, iota_2 of (12), which makes p3 C^1 at |e| = epsilon_2.
    """
    r = c1 / c2
    if not 0.0 < r < 1.0:
        raise ValueError(f"need 0 < c1/c2 < 1, got c1={c1}, c2={c2}")
    return r, (2.0 - r) * eps2 ** (r - 1.0), (r - 1.0) * eps2 ** (r - 2.0)


def p3(e, c1=3.0, c2=5.0, eps2=0.01, slope=False):
    """p3 of (39) (or its slope), elementwise."""
    r, l1, l2 = p3_coefficients(c1, c2, eps2)
    x, shape = _flat(e)
    out = np.empty_like(x)
    _map_p3(x, out, r, float(eps2), l1, l2, bool(slope))
    return out.reshape(shape)
