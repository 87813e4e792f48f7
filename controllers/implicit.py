r"""Implicit (backward-Euler) discretisation of the sliding-mode laws: the scalar solves.

``discretization="implicit"`` (ARPTNSMC, its constant-gain ablation, CNTSMC, FTRZNN) chooses
the held command so that the sampled loop follows an implicit-Euler step of the designed
sliding dynamics, the set-valued sign evaluated at the next sample (Acary & Brogliato 2010).
``"explicit"`` (the default) evaluates the continuous law at the sample and holds it. This
module holds the derivation and the per-channel scalar solves; the lane kernels are beside
the explicit ones (:mod:`controllers.arptnsmc`, :mod:`controllers.cntsmc`,
:mod:`controllers.ftrznn`).

Notation, per channel (index dropped): control period h, samples t_k = k h, command held on
[t_k, t_{k+1}); e = Gamma_1 - Gamma_d, e' = Gamma_2 - Gamma_d'. Paper equations keep their
numbers (10)-(18), (22), (39); this module's are (D1)-(D16).

1. What is discretised
----------------------
With s = e' + p2(e) (15), v = s + I, I = int_0^t p1(s) dtau (22), write p1 of (10) as

    p1(xi) = f(xi) + varrho sign(xi),   f(xi) = k1 (|xi|^alpha + |xi|^beta) sign(xi) + rho(xi) xi,  (D1)

k1 = 4 lambda / T_p; f is odd, continuous, strictly increasing. With the set-valued
Sign(0) = [-1, 1] p1 is maximal monotone, and the designed loop (17) is

    v' = -p1(v),   s' = -p1(s) - p1(v),   I' = p1(s).                                    (D2)

The explicit law holds (18) evaluated at t_k: s_{k+1} ~ s_k - h (p1(s_k) + p1(v_k)), a map
whose slope 1 - h p1'(s) goes to -infinity at s = 0 (the |s|^beta and sign terms): the
period-2 cycle of the sampled ARPTNSMC, and divergence from large states or at low rates.

2. The resolvent
----------------
For c, h > 0 and varrho >= 0, J(c) is the unique y with

    y + h f(y) + h varrho Sign(y)  ∋  c:                                                 (D3)

y = 0 exactly when |c| <= h varrho, else y = sign(c) z with z > 0 the root of
F(z) = z + h k1 (z^alpha + z^beta) + h rho(z) z = |c| - h varrho. J is odd, nondecreasing,
1-Lipschitz, never overshoots (|J(c)| <= max(|c| - h varrho, 0)) and is exactly 0 on the
dead zone (:func:`p1_resolvent`).

3. One implicit step of (17)
----------------------------
The fuzzy gains at the sample, explicit in varrho (the designed-flow chi_2 of the package's
default reading: s'_k = -f(s_k) - f(v_k), v'_k = -f(v_k)):

    varrho_s = TSFLS(|s_k|, |s'_k|),   varrho_v = TSFLS(|v_k|, |v'_k|)                    (D4)

(or c3 for the ablation). Backward Euler of (D2):

    v* = J_{h, varrho_v}(v_k),                                                           (D5)
    s* = J_{h, varrho_s}(s_k - (v_k - v*)),                                              (D6)
    I_{k+1} = v* - s*,                                                                   (D7)

(D5) is v* + h p1(v*) ∋ v_k; in (D6) v_k - v* = h p1(v*), so s* + h p1(s*) ∋ s_k - h p1(v*);
(D7) is I_k + h p1(s*) written as a difference (I and v - s cannot drift apart).

4. The held input that realises the step
----------------------------------------
Freezing Q and G at t_k and ignoring delta, the held acceleration a = Q + G u makes the
channel a double integrator, and with the reference known at t_{k+1} (zero-order-hold
prediction)

    e_{k+1}(a) = E0 + (h^2/2) a,   E0 = Gamma_1,k + h Gamma_2,k - Gamma_d(t_{k+1}),
    e'_{k+1}(a) = D0 + h a,        D0 = Gamma_2,k - Gamma_d'(t_{k+1}).                    (D8)

s_{k+1}(a) = D0 + h a + p2(E0 + (h^2/2) a) is strictly increasing in a, so one a puts it on
s*: with w = e_{k+1},

    w + (h/2) p2(w) = E0 + (h/2) (s* - D0),                                              (D9)
    a = 2 (w - E0) / h^2,   u = G^-1 (a - Q)                                              (D10)

(:func:`p2_resolvent`; inside the band |w| <= eps1 p2 is a quadratic: closed form). As
h -> 0, J(c) = c - h p1(c) + O(h^2) and (D9)-(D10) give a = Gamma_d'' - p2'(e) e' - p1(s) -
p1(v) + O(h): the law (18). Where |v_k| <= h varrho the implicit law uses v_k / h instead of
varrho sign(v_k): the discrete equivalent control, the chattering-free part.

On the surface (s_k = s_{k+1} = 0) (D8) makes the error follow the trapezoidal rule of
e' = -p2(e), forced by the reference's trapezoid error tau = (h^3/12) Gamma_d''' + ...: the
tail error with delta = 0 is about h^2 Gamma_d''' / (12 p2'(0)), the same for every approaching
law on the surface. With an unknown disturbance s_{k+1} = s* + d_k, d_k ~ int delta dt over
the step: v = s + I integrates it, the quasi-steady I settles where p1(I) cancels delta
(the discrete form of Theorem 3's mechanism), and s sits in a band of width O(h delta).

5. Why it does not chatter or diverge at a fixed period
-------------------------------------------------------
With an exact prediction v_{k+1} = J(v_k) and s_{k+1} = J(s_k - (v_k - v_{k+1})): resolvents
have slopes in [0, 1], so |v| never grows, never changes sign and reaches exactly 0 in
finitely many steps; a period-2 cycle needs a map slope below -1. Every quantity of step k+1
is bounded by the data of step k for every h. The predefined-time bound itself is not kept
exactly: each implicit step consumes at most h of the continuous settling-time budget, so
backward Euler is slower than the flow at coarse h (Jimenez-Rodriguez et al. 2020 keep it;
not implemented here).

6. CNTSMC and FTRZNN (surface (39), s = e' + eta3 p3(e))
--------------------------------------------------------
CNTSMC, s' = -k1 |s|^(1/2) sign(s) - k2 s - z, z' = k3 sign(s) + k4 s (z its integral), with
the sign at the next sample:

    y + h k1 |y|^(1/2) sign(y) + (h k2 + h^2 k4) y + h^2 k3 Sign(y)  ∋  s_k - h z_k,      (D11)

closed form (:func:`cntsmc_resolvent`), then z_{k+1} = z_k + h (k3 sigma + k4 y) with sigma
the selection of Sign(y). FTRZNN, s' = eta4 (-k5 exp(|s|^k6) |s|^beta sign(s) - k7 s -
k8 sign(s)), no state:

    y + h eta4 (k5 exp(|y|^k6) |y|^beta sign(y) + k7 y) + h eta4 k8 Sign(y)  ∋  s_k        (D12)

(:func:`ftrznn_resolvent`). Both realise s* by (D8)-(D10) with eta3 p3 in place of p2
(:func:`p3_resolvent`).

7. The scalar solves
--------------------
After the dead zone or band selection every solve is F(z) = r, z > 0, F a sum of positive
increasing terms. In t = ln z the power terms are exponentials of linear functions, so
L(t) = ln F(e^t) - ln r is nearly piecewise linear. Bracket: each term alone is <= r at the
root (t <= t_hi, the smallest single-term inversion); the largest of the m groups is >= r/m
(t >= t_lo). A fixed schedule, no data-dependent loop (every branch a select, so the lane
loops vectorise): Halley steps on L(t) from t_hi, clamped to the bracket, then polish steps
in z itself (Halley or Newton in relative form, the change limited to 50 %), because the log
variable cannot carry full relative precision of z when |t| is large. Counts: p1 2 + 1
(2 + 2 for control periods h > 0.1 s, where one polish step leaves relative errors up to
~1e-10), p2 2 + 1, p3 2 + 1, FTRZNN 3 + 1; their sufficiency (relative error <= 1e-12 times
max(1, |ln z|)) was verified against a bracketing root finder over |c| in [1e-60, 1e12],
h in [1e-6, 1] s (tests/test_implicit.py), not proved.
Roots below 1e-300 are returned as 0.

References
----------
.. [1] V. Acary, B. Brogliato, "Implicit Euler numerical scheme and chattering-free
   implementation of sliding mode systems", Systems & Control Letters 59(5), 2010.
.. [2] A. Polyakov, D. Efimov, B. Brogliato, "Consistent discretization of finite-time and
   fixed-time stable systems", SIAM J. Control Optim. 57(1), 2019.
.. [3] E. Jimenez-Rodriguez et al., "A consistent discretization of predefined-time
   controllers", IFAC World Congress, 2020.
.. [4] The ARPTNSMC paper, eqs. (10)-(18), (22), (39); docs/PAPER_NOTES.md.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from controllers.activations import activation_pows, alpha_power_of_log, sign
from quad_env.lanes import lane_range
from quad_env.vecmath import fast_asin, fast_exp, fast_log

inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
jit = numba.njit(cache=True, nogil=True, error_model="numpy")

#: The discretisations a controller accepts (``discretization=``).
DISCRETIZATIONS = ("explicit", "implicit")

LN2 = math.log(2.0)
LN3 = math.log(3.0)
LN_ROOT_FLOOR = math.log(1e-300)   #: roots below 1e-300 are returned as 0
TRUST = 0.5                        #: a polish step changes z by at most this fraction
LONG_PERIOD = 0.1                  #: above this control period [s] p1's solve takes a second polish step


def check_discretization(value: str) -> str:
    if value not in DISCRETIZATIONS:
        raise ValueError(f"discretization must be one of {list(DISCRETIZATIONS)}, got {value!r}")
    return value


# --------------------------------------------------------------------------------------
# The steps every solve shares (section 7)
# --------------------------------------------------------------------------------------
@inline
def _log_halley(t, f, f1, f2, lr, t_lo, t_hi):
    """A Halley step on L(t) = ln F(e^t) - ln r from F = ``f`` and its t-derivatives ``f1``,
    ``f2`` at t (Newton where Halley's denominator is small), clamped to [t_lo, t_hi]."""
    lval = fast_log(f) - lr
    l1 = f1 / f
    l2 = f2 / f - l1 * l1
    den = 2.0 * l1 * l1 - lval * l2
    halley = den > l1 * l1
    step = (2.0 * lval * l1 if halley else lval) / (den if halley else l1)
    return min(max(t - step, t_lo), t_hi)


@inline
def _trusted(z, rel):
    """z (1 - rel), the relative change ``rel`` limited to +-TRUST."""
    return z * (1.0 - min(max(rel, -TRUST), TRUST))


@inline
def _relative_halley(z, fz, f1, f2):
    """A Halley step on F(z) - r in z in relative form, from ``fz`` = F(z) - r, ``f1`` = z F'
    and ``f2`` = z^2 F'' (Newton where Halley's denominator is small)."""
    den = 2.0 * f1 * f1 - fz * f2
    halley = den > f1 * f1
    return _trusted(z, (2.0 * fz * f1 if halley else fz) / (den if halley else f1))


@inline
def _band_root(a, c):
    """The w >= 0 with qa w^2 + qb w = a >= 0 (inside the band, where p2 and p3 are quadratics:
    ``c`` a :class:`P2Step` or :class:`P3Step`)."""
    return 2.0 * a / (c.qb + math.sqrt(max(c.qb * c.qb + 4.0 * c.qa * a, 0.0)))


# --------------------------------------------------------------------------------------
# p1 of (10): (D3)
# --------------------------------------------------------------------------------------
class P1Step(NamedTuple):
    """The per-period constants of :func:`p1_resolvent` (:func:`p1_step_constants`)."""

    h: float
    hk: float          #: h k1
    lhk: float         #: ln(h k1)
    l1ph: float        #: ln(1 + h)
    l1phr: float       #: ln(1 + h rho_max)
    r_floor: float     #: below this |c| - h varrho the root is < 1e-300 (returned as 0)


@jit
def p1_step_constants(h, act):
    """:class:`P1Step` of the step h for the activation parameters ``act``."""
    k1 = 4.0 * act.lam / act.tp
    rho_max = math.exp(act.mu * math.pi / 2.0)
    hk = h * k1
    return P1Step(h, hk, math.log(hk), math.log1p(h), math.log1p(h * rho_max),
                  hk * math.exp(act.beta * LN_ROOT_FLOOR))


@inline
def _rho_terms(z, mu):
    """rho(z), g = d ln rho / dz and g' for z >= 0 (rho of (11))."""
    inv1 = 1.0 / (1.0 + z)
    q = 1.0 + 2.0 * z
    rho = fast_exp(mu * fast_asin(z * inv1))
    g = mu * inv1 / math.sqrt(q)
    return rho, g, -g * (inv1 + 1.0 / q)


@inline
def _p1_log_step(t, lr, t_lo, t_hi, c, act):
    """A Halley step on L(t) = ln F(e^t) - ln r (Newton where Halley's denominator is small)."""
    z = fast_exp(t)
    ta = c.hk * alpha_power_of_log(z, t, act)
    tb = c.hk * fast_exp(act.beta * t)
    rho, g, gp = _rho_terms(z, act.mu)
    tr = c.h * rho * z
    zg = z * g
    f = z + ta + tb + tr
    f1 = z + act.alpha * ta + act.beta * tb + tr * (1.0 + zg)
    f2 = z + act.alpha * act.alpha * ta + act.beta * act.beta * tb + tr * ((1.0 + zg) * (1.0 + zg) + z * (g + z * gp))
    return _log_halley(t, f, f1, f2, lr, t_lo, t_hi)


@inline
def _p1_polish(z, rs, c, act):
    """A Halley step on F(z) - r in z (relative form: z F' and z^2 F'' are O(r))."""
    zs = z if z > 0.0 else 1.0
    pa, pb = activation_pows(zs, act)
    ta = c.hk * pa
    tb = c.hk * pb
    rho, g, gp = _rho_terms(zs, act.mu)
    tr = c.h * rho * zs
    fz = (zs + ta + tb + tr) - rs
    f1 = zs + act.alpha * ta + act.beta * tb + tr * (1.0 + zs * g)
    f2 = (act.alpha * (act.alpha - 1.0) * ta + act.beta * (act.beta - 1.0) * tb
          + tr * zs * (2.0 * g + zs * (g * g + gp)))
    z_new = _relative_halley(zs, fz, f1, f2)
    return z_new if z > 0.0 else z


@inline
def _p1_bracket(value, gain, c, act):
    """(r, rs, ln rs, t_lo, t_hi) of :func:`p1_resolvent`: the right-hand side after the dead
    zone and the bracket of t = ln z (section 7)."""
    r = abs(value) - c.h * gain
    rs = max(r, c.r_floor)            # also a safe argument for the discarded branch
    lr = fast_log(rs)
    t_hi = min(lr - c.l1ph, (lr - c.lhk) / act.alpha, (lr - c.lhk) / act.beta)
    lr3 = lr - LN3
    t_lo = min(lr3 - c.l1phr, (lr3 - c.lhk) / act.alpha, (lr3 - c.lhk) / act.beta)
    return r, rs, lr, t_lo, t_hi


@inline
def _p1_finish(z, value, r, c):
    """The signed root: 0 below the root floor and exactly 0 on the dead zone."""
    z = z if r >= c.r_floor else 0.0
    y = z if value > 0.0 else -z
    return y if r > 0.0 else 0.0


@inline
def p1_resolvent(value, gain, c, act):
    """J of (D3): the y with ``y + h p1(y) ∋ value``, p1 of (10) with gain varrho = ``gain``
    and the set-valued sign; ``c`` the step's :class:`P1Step`. Exactly 0.0 when
    |value| <= h gain."""
    r, rs, lr, t_lo, t_hi = _p1_bracket(value, gain, c, act)
    t = _p1_log_step(t_hi, lr, t_lo, t_hi, c, act)
    t = _p1_log_step(t, lr, t_lo, t_hi, c, act)
    z = fast_exp(t)
    z = _p1_polish(z, rs, c, act)
    if c.h > LONG_PERIOD:             # the same for every lane of a call: no vector branch
        z = _p1_polish(z, rs, c, act)
    return _p1_finish(z, value, r, c)


@inline
def p1_resolve_lanes(values, gains, out, sc, index, c, act, lo, hi):
    """``out[b] = p1_resolvent(values[b], gains[b], c, act)`` for the lanes lo..hi, the same
    numbers computed differently: the lanes outside the dead zone are gathered (their solve
    costs; the others are exactly 0), then solved in passes (bracket and first step, second
    step, polish, sign), each a short loop over the gathered lanes: one pass holding the whole
    solve is a single long dependency chain per lane that the processor cannot overlap across
    lanes (about 3x slower). ``values``, ``gains`` and ``out`` are rows (``out`` may be
    ``values``); ``sc`` is scratch of at least 8 rows and ``index`` an int64 row
    (:class:`controllers.kernels.ControlScratch` ``solve`` and ``index``); a block uses only
    their columns lo..hi, so threads on other blocks do not collide."""
    end = lo
    for b in range(*lane_range(lo, hi)):
        if abs(values[b]) - c.h * gains[b] > 0.0:
            index[end] = b
            end += 1
    for k in range(*lane_range(lo, end)):
        b = index[k]
        sc[6, k] = values[b]
        sc[7, k] = gains[b]
    for k in range(*lane_range(lo, end)):
        r, rs, lr, t_lo, t_hi = _p1_bracket(sc[6, k], sc[7, k], c, act)
        sc[0, k] = r
        sc[1, k] = rs
        sc[2, k] = lr
        sc[3, k] = t_lo
        sc[4, k] = _p1_log_step(t_hi, lr, t_lo, t_hi, c, act)
        sc[5, k] = t_hi
    for k in range(*lane_range(lo, end)):
        sc[4, k] = fast_exp(_p1_log_step(sc[4, k], sc[2, k], sc[3, k], sc[5, k], c, act))
    for k in range(*lane_range(lo, end)):
        sc[4, k] = _p1_polish(sc[4, k], sc[1, k], c, act)
    if c.h > LONG_PERIOD:
        for k in range(*lane_range(lo, end)):
            sc[4, k] = _p1_polish(sc[4, k], sc[1, k], c, act)
    for k in range(*lane_range(lo, end)):
        sc[4, k] = _p1_finish(sc[4, k], sc[6, k], sc[0, k], c)
    for b in range(*lane_range(lo, hi)):
        out[b] = 0.0                   # the dead zone (values already gathered: out may be values)
    for k in range(*lane_range(lo, end)):
        out[index[k]] = sc[4, k]


# --------------------------------------------------------------------------------------
# p2 of (12): (D9)
# --------------------------------------------------------------------------------------
class P2Step(NamedTuple):
    """The per-period constants of :func:`p2_resolvent` (step hh = h/2)."""

    hk: float      #: hh k2, k2 = 2 lambda / T_p
    lhk: float
    edge: float    #: eps1 + hh p2(eps1): the right-hand side at the band's edge
    le: float      #: ln eps1
    qa: float      #: the band's quadratic: qa w^2 + qb w = |rhs|
    qb: float


@jit
def p2_step_constants(hh, act):
    k2 = 2.0 * act.lam / act.tp
    hk = hh * k2
    edge = act.eps1 + hk * (act.eps1 ** act.alpha + act.eps1 ** act.beta)
    return P2Step(hk, math.log(hk), edge, math.log(act.eps1), hk * act.iota2, 1.0 + hk * act.iota1)


@inline
def _power_log_step(t, lr, t_lo, t_hi, hk, act):
    """A Halley step on ln(z + hk (z^alpha + z^beta)) - ln r in t = ln z."""
    alpha, beta = act.alpha, act.beta
    z = fast_exp(t)
    ta = hk * alpha_power_of_log(z, t, act)
    tb = hk * fast_exp(beta * t)
    f = z + ta + tb
    f1 = z + alpha * ta + beta * tb
    f2 = z + alpha * alpha * ta + beta * beta * tb
    return _log_halley(t, f, f1, f2, lr, t_lo, t_hi)


@inline
def p2_inner(rhs, c):
    """:func:`p2_resolvent` where |rhs| <= c.edge (the root inside the band |w| <= eps1, where
    p2 is the quadratic of (12)): the closed form alone."""
    w = _band_root(abs(rhs), c)
    return w if rhs >= 0.0 else -w


@inline
def _p2_bracket(rhs, c, act):
    """(w_in, outer, ao, ln ao, t_lo, t_hi) of :func:`p2_resolvent`: the band's closed form,
    whether the root lies outside the band, and the bracket of t = ln z outside it."""
    a = abs(rhs)
    w_in = _band_root(a, c)
    outer = a > c.edge
    ao = a if outer else 2.0 * c.edge
    lr = fast_log(ao)
    t_hi = min(lr, (lr - c.lhk) / act.alpha, (lr - c.lhk) / act.beta)
    lr3 = lr - LN3
    t_lo = max(c.le, min(lr3, (lr3 - c.lhk) / act.alpha, (lr3 - c.lhk) / act.beta))
    return w_in, outer, ao, lr, t_lo, t_hi


@inline
def _p2_polish(z, ao, c, act):
    """A Halley step on z + hh (z^alpha + z^beta) - ao in z (relative form)."""
    pa, pb = activation_pows(z, act)
    ta = c.hk * pa
    tb = c.hk * pb
    fz = (z + ta + tb) - ao
    f1 = z + act.alpha * ta + act.beta * tb
    f2 = act.alpha * (act.alpha - 1.0) * ta + act.beta * (act.beta - 1.0) * tb
    return _relative_halley(z, fz, f1, f2)


@inline
def p2_resolvent(rhs, c, act):
    """The w with ``w + hh p2(w) = rhs`` (D9), p2 of (12) (odd, increasing, single-valued)."""
    w_in, outer, ao, lr, t_lo, t_hi = _p2_bracket(rhs, c, act)
    t = _power_log_step(t_hi, lr, t_lo, t_hi, c.hk, act)
    t = _power_log_step(t, lr, t_lo, t_hi, c.hk, act)
    z = _p2_polish(fast_exp(t), ao, c, act)
    w = z if outer else w_in
    return w if rhs >= 0.0 else -w


@inline
def p2_resolve_lanes(values, out, sc, index, c, act, lo, hi):
    """``out[b] = p2_resolvent(values[b], c, act)`` for the lanes lo..hi, the same numbers: the
    band's closed form for every lane, then the lanes outside the band gathered and solved in
    passes (:func:`p1_resolve_lanes` says why; the same scratch)."""
    end = lo
    for b in range(*lane_range(lo, hi)):
        if abs(values[b]) > c.edge:
            index[end] = b
            end += 1
    for k in range(*lane_range(lo, end)):
        sc[6, k] = values[index[k]]
    for b in range(*lane_range(lo, hi)):
        out[b] = p2_inner(values[b], c)
    for k in range(*lane_range(lo, end)):
        w_in, outer, ao, lr, t_lo, t_hi = _p2_bracket(sc[6, k], c, act)
        sc[1, k] = ao
        sc[2, k] = lr
        sc[3, k] = t_lo
        sc[4, k] = _power_log_step(t_hi, lr, t_lo, t_hi, c.hk, act)
        sc[5, k] = t_hi
    for k in range(*lane_range(lo, end)):
        sc[4, k] = fast_exp(_power_log_step(sc[4, k], sc[2, k], sc[3, k], sc[5, k], c.hk, act))
    for k in range(*lane_range(lo, end)):
        z = _p2_polish(sc[4, k], sc[1, k], c, act)
        sc[4, k] = z if sc[6, k] >= 0.0 else -z
    for k in range(*lane_range(lo, end)):
        out[index[k]] = sc[4, k]


# --------------------------------------------------------------------------------------
# p3 of (39) (CNTSMC, FTRZNN): (D9) with eta3 p3
# --------------------------------------------------------------------------------------
class P3Step(NamedTuple):
    """The per-period constants of :func:`p3_resolvent` (step hh = eta3 h / 2)."""

    hh: float
    lhh: float
    edge: float
    le: float
    qa: float
    qb: float


@jit
def p3_step_constants(hh, sp):
    """For the surface ``sp`` (:class:`controllers.sliding.SurfaceP3`: ratio, eps2, l1, l2)."""
    edge = sp.eps2 + hh * sp.eps2 ** sp.ratio
    return P3Step(hh, math.log(hh), edge, math.log(sp.eps2), hh * sp.l2, 1.0 + hh * sp.l1)


@inline
def _p3_log_step(t, lr, t_lo, t_hi, hh, ratio):
    """A Halley step on ln(z + hh z^ratio) - ln r in t = ln z (a convex function of t)."""
    z = fast_exp(t)
    tp = hh * fast_exp(ratio * t)
    f = z + tp
    f1 = z + ratio * tp
    f2 = z + ratio * ratio * tp
    return _log_halley(t, f, f1, f2, lr, t_lo, t_hi)


@inline
def p3_resolvent(rhs, c, sp):
    """The w with ``w + hh p3(w) = rhs`` (hh includes eta3; ``c`` from :func:`p3_step_constants`)."""
    a = abs(rhs)
    w_in = _band_root(a, c)
    outer = a > c.edge
    ao = a if outer else 2.0 * c.edge
    lr = fast_log(ao)
    ratio = sp.ratio
    t_hi = min(lr, (lr - c.lhh) / ratio)
    lr2 = lr - LN2
    t_lo = max(c.le, min(lr2, (lr2 - c.lhh) / ratio))
    t = _p3_log_step(t_hi, lr, t_lo, t_hi, c.hh, ratio)
    t = _p3_log_step(t, lr, t_lo, t_hi, c.hh, ratio)
    z = fast_exp(t)
    zp = fast_exp(ratio * fast_log(z))
    z = _trusted(z, ((z + c.hh * zp) - ao) / (z + c.hh * ratio * zp))   # Newton, relative form
    w = z if outer else w_in
    return w if rhs >= 0.0 else -w


# --------------------------------------------------------------------------------------
# CNTSMC's approaching law: (D11), closed form
# --------------------------------------------------------------------------------------
@inline
def cntsmc_resolvent(value, h, k1, k2, k3, k4):
    """(y, sigma) of (D11): ``y + h k1 |y|^(1/2) sign(y) + (h k2 + h^2 k4) y + h^2 k3 Sign(y)
    ∋ value``; sigma in Sign(y) is the selection of the set-valued sign (value / (h^2 k3) in
    the dead zone |value| <= h^2 k3)."""
    hk3 = h * h * k3
    r = abs(value) - hk3
    active = r > 0.0
    rp = r if active else 0.0
    qa = 1.0 + h * k2 + h * h * k4
    qb = h * k1
    q = 2.0 * rp / (qb + math.sqrt(qb * qb + 4.0 * qa * rp))
    y = (q * q if value > 0.0 else -(q * q)) if active else 0.0
    sigma = sign(value) if active else value / hk3
    return y, sigma


# --------------------------------------------------------------------------------------
# FTRZNN's evolution law: (D12)
# --------------------------------------------------------------------------------------
@inline
def _ftrznn_log_step(t, lr, t_lo, t_hi, cl, hc, k6, beta):
    """A Halley step on ln(cl z + hc exp(z^k6) z^beta) - ln r in t = ln z (convex in t)."""
    z = fast_exp(t)
    ek = fast_exp(k6 * t)
    tl = cl * z
    te = hc * fast_exp(ek + beta * t)
    e1 = k6 * ek + beta
    e2 = k6 * k6 * ek
    f = tl + te
    f1 = tl + te * e1
    f2 = tl + te * (e1 * e1 + e2)
    return _log_halley(t, f, f1, f2, lr, t_lo, t_hi)


@inline
def ftrznn_resolvent(value, h, eta4, k5, k6, k7, k8, beta):
    """The y with ``y + h eta4 (k5 exp(|y|^k6) |y|^beta sign(y) + k7 y) + h eta4 k8 Sign(y)
    ∋ value``; exactly 0.0 when |value| <= h eta4 k8. The bracket keeps exp(z^k6) from being
    evaluated beyond the root (no overflow for |value| <= 1e12)."""
    he = h * eta4
    r = abs(value) - he * k8
    r_floor = he * k5 * fast_exp(beta * LN_ROOT_FLOOR)
    rs = max(r, r_floor)
    lr = fast_log(rs)
    cl = 1.0 + he * k7
    lcl = fast_log(cl)
    q = lr - fast_log(he * k5)
    ue = (fast_log(max(q, 1.0)) / k6) if q >= 1.0 else q / beta
    t_hi = min(lr - lcl, ue)
    q2 = q - LN2
    le = (max(0.0, fast_log(max(q2, 1.0) / (1.0 + beta / k6)) / k6)) if q2 >= 1.0 else (q2 - 1.0) / beta
    t_lo = min(lr - LN2 - lcl, le)
    hc = he * k5
    t = _ftrznn_log_step(t_hi, lr, t_lo, t_hi, cl, hc, k6, beta)
    t = _ftrznn_log_step(t, lr, t_lo, t_hi, cl, hc, k6, beta)
    t = _ftrznn_log_step(t, lr, t_lo, t_hi, cl, hc, k6, beta)
    z = fast_exp(t)
    zs = z if z > 0.0 else 1.0
    lz = fast_log(zs)
    zk = fast_exp(k6 * lz)
    te = hc * fast_exp(zk + beta * lz)
    z_new = _trusted(zs, ((cl * zs + te) - rs) / (cl * zs + te * (k6 * zk + beta)))   # Newton, relative form
    z = z_new if z > 0.0 else z
    z = z if r >= r_floor else 0.0
    y = z if value > 0.0 else -z
    return y if r > 0.0 else 0.0


# --------------------------------------------------------------------------------------
# The zero-order-hold prediction: (D8), (D10)
# --------------------------------------------------------------------------------------
@inline
def zoh_prediction(position, velocity, ref_position_next, ref_velocity_next, h):
    """(E0, D0) of (D8): e_{k+1}(a) = E0 + h^2/2 a, e'_{k+1}(a) = D0 + h a for a held a."""
    return (position + h * velocity) - ref_position_next, velocity - ref_velocity_next


@inline
def held_acceleration(w, e0, h):
    """a of (D10): the held acceleration that puts e_{k+1} at w."""
    return 2.0 * (w - e0) / (h * h)


@inline
def p3_held_acceleration(position, velocity, ref_position_next, ref_velocity_next, s_next, h, c3, sp):
    """The held acceleration that puts the sliding variable (39) of the next sample on
    ``s_next``: (D8)-(D10) with eta3 p3 (CNTSMC and FTRZNN; ``c3`` from
    :func:`p3_step_constants` with hh = eta3 h / 2)."""
    e0, d0 = zoh_prediction(position, velocity, ref_position_next, ref_velocity_next, h)
    w = p3_resolvent(e0 + 0.5 * h * (s_next - d0), c3, sp)
    return held_acceleration(w, e0, h)


# --------------------------------------------------------------------------------------
# numpy-facing wrappers (tests, users)
# --------------------------------------------------------------------------------------
@jit
def _map_p1(values, gains, h, act, out):
    c = p1_step_constants(h, act)
    for i in range(values.size):
        out[i] = p1_resolvent(values[i], gains[i], c, act)


@jit
def _map_p2(values, hh, act, out):
    c = p2_step_constants(hh, act)
    for i in range(values.size):
        out[i] = p2_resolvent(values[i], c, act)


@jit
def _map_p3(values, hh, sp, out):
    c = p3_step_constants(hh, sp)
    for i in range(values.size):
        out[i] = p3_resolvent(values[i], c, sp)


@jit
def _map_cntsmc(values, h, k1, k2, k3, k4, out, sigma):
    for i in range(values.size):
        out[i], sigma[i] = cntsmc_resolvent(values[i], h, k1, k2, k3, k4)


@jit
def _map_ftrznn(values, h, eta4, k5, k6, k7, k8, beta, out):
    for i in range(values.size):
        out[i] = ftrznn_resolvent(values[i], h, eta4, k5, k6, k7, k8, beta)


def _flat(x):
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64)).ravel()


def p1_step(values, h, gain=0.0, act=None):
    """J of (D3) elementwise: the y with ``y + h p1(y) ∋ values`` (gain varrho >= 0, scalar or
    one per value; ``act`` the activation parameters, default the paper's)."""
    from controllers.activations import activation_params

    v = _flat(values)
    g = np.ascontiguousarray(np.broadcast_to(np.asarray(gain, dtype=np.float64), np.shape(values))).ravel()
    out = np.empty_like(v)
    _map_p1(v, g, float(h), act or activation_params(), out)
    return out.reshape(np.shape(values))


def p2_step(values, hh, act=None):
    """The w with ``w + hh p2(w) = values`` elementwise (D9)."""
    from controllers.activations import activation_params

    v = _flat(values)
    out = np.empty_like(v)
    _map_p2(v, float(hh), act or activation_params(), out)
    return out.reshape(np.shape(values))


def p3_step(values, hh, c1=3.0, c2=5.0, eps2=0.01):
    """The w with ``w + hh p3(w) = values`` elementwise (hh includes eta3)."""
    from controllers.sliding import surface_p3

    v = _flat(values)
    out = np.empty_like(v)
    _map_p3(v, float(hh), surface_p3(1.0, c1, c2, eps2), out)
    return out.reshape(np.shape(values))


def cntsmc_step(values, h, k1=2.0, k2=2.0, k3=1.0, k4=1.0):
    """(y, sigma) of (D11) elementwise."""
    v = _flat(values)
    out, sigma = np.empty_like(v), np.empty_like(v)
    _map_cntsmc(v, float(h), float(k1), float(k2), float(k3), float(k4), out, sigma)
    return out.reshape(np.shape(values)), sigma.reshape(np.shape(values))


def ftrznn_step(values, h, eta4=1.0, k5=1.0, k6=0.5, k7=1.0, k8=1.0, beta=0.2):
    """The y of (D12) elementwise."""
    v = _flat(values)
    out = np.empty_like(v)
    _map_ftrznn(v, float(h), float(eta4), float(k5), float(k6), float(k7), float(k8), float(beta), out)
    return out.reshape(np.shape(values))
