"""Predefined-time activation functions (10)-(12) and p3 of (39).

Each function exists as a compiled scalar kernel (called inside the lane loops of the
controllers, where LLVM inlines and vectorises it) and as a numpy-facing wrapper of the same
kernel (for users and tests).

The parameters of (10)-(12) travel as one named record, :class:`ActivationParams`
(T_p, alpha > 1, 0 < beta < 1, mu > 0, epsilon_1 and the derived lambda, iota_1, iota_2).

p1 of (10) is assembled from two parts that do not depend on the fuzzy gain varrho::

    p1(xi; varrho) = (A(xi) + varrho sign(xi)) + R(xi),
    A(xi) = 4 lambda / T_p (|xi|^alpha + |xi|^beta) sign(xi),   R(xi) = rho(xi) xi,

so a controller that needs p1 at the same xi with two gains (the designed-flow derivative
uses varrho = 0, the law the fuzzy varrho) evaluates the powers and rho once. The sum is
formed in the same order as the formula, so the result is bit for bit the one-shot value.

References
----------
.. [1] The ARPTNSMC paper, eqs. (10)-(12), Section V-A (p3 of (39)); docs/PAPER_NOTES.md.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numba.extending import overload

from quad_env.checks import positive_number, real_number
from quad_env.vecmath import fast_asin, fast_asin_below_half, fast_exp, fast_log

# Plain compiled functions with numpy's error model (no zero-division checks), so that the
# loops calling them vectorise; LLVM inlines them there.
jit = numba.njit(cache=True, nogil=True, error_model="numpy")


def check_positive(label: str, value) -> float:
    """``value`` as a float if it is a finite real number > 0; else a one-line ValueError that
    names the parameter ``label`` (the controllers' check of their parameters:
    :func:`quad_env.checks.positive_number`, which says which types count as numbers)."""
    return positive_number(label, value)


def predefined_time_constant(alpha: float, beta: float) -> float:
    """lambda = pi csc((1 - beta) pi / (alpha - beta)) / (alpha - beta), below (10).

    Notes
    -----
    lambda equals the integral of dv / (v^alpha + v^beta) over (0, inf), which makes the
    settling-time bound (25) equal T_p / 4.
    """
    if not (1.0 < alpha < math.inf and 0.0 < beta < 1.0):
        raise ValueError(f"need a finite alpha > 1 and 0 < beta < 1, got alpha={alpha}, beta={beta}")
    return math.pi / math.sin((1.0 - beta) * math.pi / (alpha - beta)) / (alpha - beta)


def smoothing_coefficients(alpha: float, beta: float, eps1: float) -> tuple[float, float]:
    """iota_1, iota_2 of (12), which make p2 C^1 at |xi| = epsilon_1."""
    iota1 = (2.0 - alpha) * eps1 ** (alpha - 1.0) + (2.0 - beta) * eps1 ** (beta - 1.0)
    iota2 = (alpha - 1.0) * eps1 ** (alpha - 2.0) + (beta - 1.0) * eps1 ** (beta - 2.0)
    return iota1, iota2


class SquarePower(NamedTuple):
    """alpha = 2 (the paper's): |xi|^alpha is xi * xi, known to the kernels when they compile."""


class GeneralPower(NamedTuple):
    """Any other alpha: |xi|^alpha = exp(alpha log |xi|)."""


class ActivationParams(NamedTuple):
    """Parameters of the activation functions (10)-(12), as the kernels read them.

    Build it with :func:`activation_params`, which checks the inputs and derives
    ``lam``, ``iota1``, ``iota2`` and ``alpha_form``.
    """

    tp: float       #: T_p, the predetermined parameter of (10), (12)
    alpha: float    #: alpha > 1
    beta: float     #: 0 < beta < 1
    mu: float       #: mu > 0 of the dynamic gain (11)
    eps1: float     #: epsilon_1 of (12)
    lam: float      #: lambda below (10)
    iota1: float    #: iota_1 of (12)
    iota2: float    #: iota_2 of (12)
    #: :class:`SquarePower` for alpha = 2, else :class:`GeneralPower`: the kernels are compiled
    #: for the form, so that alpha = 2 costs a product rather than an exponential they would
    #: evaluate and then discard (same values either way)
    alpha_form: SquarePower | GeneralPower = GeneralPower()


def activation_params(tp: float = 2.0, alpha: float = 2.0, beta: float = 0.2, mu: float = 16.0 / math.pi,
                      eps1: float = 0.01) -> ActivationParams:
    """The :class:`ActivationParams` of (10)-(12) (paper defaults), validated."""
    for label, value in (("T_p", tp), ("mu", mu), ("eps1", eps1)):
        check_positive(label, value)
    alpha, beta = real_number("alpha", alpha), real_number("beta", beta)  # (their bounds: below)
    lam = predefined_time_constant(alpha, beta)
    iota1, iota2 = smoothing_coefficients(alpha, beta, eps1)
    form = SquarePower() if float(alpha) == 2.0 else GeneralPower()
    return ActivationParams(float(tp), float(alpha), float(beta), float(mu), float(eps1), lam, iota1, iota2, form)


# --------------------------------------------------------------------------------------
# Compiled scalar kernels
# --------------------------------------------------------------------------------------
@jit
def abs_pow(a, exponent):
    """|a|^exponent for a >= 0 with the common exponents 2 and 1 special-cased."""
    if exponent == 2.0:
        return a * a
    if exponent == 1.0:
        return a
    value = fast_exp(exponent * fast_log(a))  # fast_log(0) is finite (about -746); selected away below
    return value if a > 0.0 else 0.0


@jit
def abs_pows(a, alpha, beta):
    """(|a|^alpha, |a|^beta) for a >= 0, sharing one logarithm (same values as two abs_pow)."""
    log_a = fast_log(a)
    pa = a * a if alpha == 2.0 else (a if alpha == 1.0 else fast_exp(alpha * log_a))
    pb = a * a if beta == 2.0 else (a if beta == 1.0 else fast_exp(beta * log_a))
    positive = a > 0.0
    return (pa if (positive or alpha == 2.0 or alpha == 1.0) else 0.0,
            pb if (positive or beta == 2.0 or beta == 1.0) else 0.0)


def activation_pows(a, act):
    """(|a|^alpha, |a|^beta) of ``act`` for a >= 0: :func:`abs_pows`, with alpha = 2 resolved
    when the kernel compiles (``act.alpha_form``)."""
    return abs_pows(a, act.alpha, act.beta)


def _square_power(act_type) -> bool:
    """Whether the numba type of an :class:`ActivationParams` has alpha_form SquarePower."""
    form = act_type.types[act_type.fields.index("alpha_form")]
    return getattr(form, "instance_class", None) is SquarePower


@overload(activation_pows, jit_options={"cache": True, "nogil": True, "error_model": "numpy"})
def _activation_pows(a, act):
    if _square_power(act):
        return lambda a, act: abs_pows(a, 2.0, act.beta)
    return lambda a, act: abs_pows(a, act.alpha, act.beta)


def alpha_power_of_log(z, t, act):
    """z^alpha given t = ln z: z z for alpha = 2 (resolved when compiled), else exp(alpha t)."""
    return z * z if act.alpha == 2.0 else fast_exp(act.alpha * t)


@overload(alpha_power_of_log, jit_options={"cache": True, "nogil": True, "error_model": "numpy"})
def _alpha_power_of_log(z, t, act):
    if _square_power(act):
        return lambda z, t, act: z * z
    return lambda z, t, act: z * z if act.alpha == 2.0 else fast_exp(act.alpha * t)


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


#: |xi| below which the argument xi / (1 + |xi|) of rho's arcsine is certainly below 1/2
#: (0.99 / 1.99 = 0.4975): :func:`p1_parts_small` holds there.
SMALL_XI = 0.99


@jit
def dynamic_gain_small(xi, mu):
    """rho(xi) of (11) for |xi| < :data:`SMALL_XI`: the same value as :func:`dynamic_gain`, its
    arcsine evaluated by the one branch that argument takes."""
    a = abs(xi)
    return fast_exp(mu * fast_asin_below_half(a / (1.0 + a)))


@jit
def p2_with_slope(xi, act):
    """(p2(xi), p2'(xi)) of (12) together, sharing the powers of |xi|.

    p2' is the diagonal of dP2/d epsilon in (16) and (18).
    """
    a = abs(xi)
    k = 2.0 * act.lam / act.tp
    if a > act.eps1:
        pa, pb = activation_pows(a, act)
        return k * (pa + pb) * sign(xi), k * (act.alpha * pa + act.beta * pb) / a
    return p2_in_band(xi, act)


@jit
def p2_in_band(xi, act):
    """(p2(xi), p2'(xi)) of (12) for |xi| <= epsilon_1: its C^1 polynomial (what
    :func:`p2_with_slope` gives there)."""
    a = abs(xi)
    k = 2.0 * act.lam / act.tp
    return k * (act.iota1 * xi + act.iota2 * xi * a), k * (act.iota1 + 2.0 * act.iota2 * a)


@jit
def p2_scalar(xi, act):
    """Differentiable PTAF p2 of (12)."""
    return p2_with_slope(xi, act)[0]


@jit
def _p1_power_term(xi, act):
    """(A, sign(xi)) of p1 (10): A = 4 lambda / T_p (|xi|^alpha + |xi|^beta) sign(xi)."""
    s = sign(xi)
    pa, pb = activation_pows(abs(xi), act)
    return 4.0 * act.lam / act.tp * (pa + pb) * s, s


@jit
def p1_parts(xi, act):
    """(A, R, sign) of p1 (10) at xi: A = 4 lambda / T_p (|xi|^alpha + |xi|^beta) sign(xi),
    R = rho(xi) xi (module docstring)."""
    big_a, s = _p1_power_term(xi, act)
    return big_a, dynamic_gain(xi, act.mu) * xi, s


@jit
def p1_parts_small(xi, act):
    """:func:`p1_parts` for |xi| < :data:`SMALL_XI` (the same values, a cheaper rho there)."""
    big_a, s = _p1_power_term(xi, act)
    return big_a, dynamic_gain_small(xi, act.mu) * xi, s


@jit
def p1_from_parts(big_a, r, s, varrho):
    """p1 (10) from its parts and the fuzzy adaptive parameter varrho >= 0."""
    return big_a + varrho * s + r


@jit
def p1_scalar(xi, varrho, act):
    """Fuzzy adaptive PTAF p1 of (10), given the fuzzy adaptive parameter varrho."""
    big_a, r, s = p1_parts(xi, act)
    return p1_from_parts(big_a, r, s, varrho)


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
def _map_p2(x, out, act, slope):
    for i in range(x.size):
        value, derivative = p2_with_slope(x[i], act)
        out[i] = derivative if slope else value


@numba.njit(cache=True, error_model="numpy")
def _map_p1(x, fuzzy, out, act):
    for i in range(x.size):
        out[i] = p1_scalar(x[i], fuzzy[i], act)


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
    act = activation_params(tp, alpha, beta, 16.0 / math.pi, eps1)
    x, shape = _flat(xi)
    out = np.empty_like(x)
    _map_p2(x, out, act, bool(slope))
    return out.reshape(shape)


def p1(xi, fuzzy=0.0, tp=2.0, alpha=2.0, beta=0.2, mu=16.0 / math.pi):
    """p1 of (10), elementwise, with the fuzzy adaptive parameter ``fuzzy`` (varrho >= 0)."""
    act = activation_params(tp, alpha, beta, mu)
    x, shape = _flat(xi)
    f = np.ascontiguousarray(np.broadcast_to(np.asarray(fuzzy, dtype=np.float64), shape)).reshape(-1)
    out = np.empty_like(x)
    _map_p1(x, f, out, act)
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
    for name, value in (("c1", c1), ("c2", c2), ("eps2", eps2)):
        check_positive(name, value)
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
