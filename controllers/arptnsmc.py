"""ARPTNSMC: adaptive robust predefined-time nonsingular sliding mode control, eq. (18).

Sliding variable (15): ``s = eps' + P2(eps)``; approaching law (17):
``s' = -P1(s) - P1(v)`` with ``v = s + int_0^t P1(s) dtau`` (22); controller (18)::

    u = G^-1(Gamma_1) ( -dP2/deps (Gamma_1' - Gamma_d') - P1(s) - Q(Gamma_2)
                        + Gamma_d'' - P1(v) )

with p1 of (10) (fuzzy gain varrho of Section III-C and dynamic gain rho of (11)) and p2
of (12).

Open points decided here (docs/PAPER_NOTES.md)
----------------------------------------------
* The integral state ``I = int_0^t P1(s) dtau`` is controller state, advanced by forward
  Euler over each control period (``I += dt P1(s_k)``), cleared by ``reset``.
* chi_2 = |xi'| of the TSFLS needs the derivatives of xi = s and xi = v = s + I, which are
  not measured. ``derivative="designed"`` (default) uses the designed flow (17) with
  varrho = 0: s' = -P1(s) - P1(v), v' = -P1(v). ``derivative="difference"`` uses the
  backward difference over the last control period (zero at the first step). The
  difference closes a loop varrho -> s' -> chi_2 -> varrho whose gain reaches 1 in the PL
  rules (b = 1): sampled at 1 kHz it diverges from Fig. 7's smallest initial state
  Gamma_0^(1) (about 2 m off), where the designed flow converges; on the paper's own
  initial states both give the same settling times and chattering within a few per cent
  (docs/RESULTS.md).
* Omega_bar in Q(Gamma_2) comes from the previous command (one-step algebraic loop break).

The kernel
----------
:func:`arptnsmc_channels` computes, per channel, the law in a few passes over the drones
(lanes): p1's powers and rho are evaluated once per xi and shared by the designed-flow
derivative (varrho = 0) and the law (the fuzzy varrho), see :mod:`controllers.activations`.

References
----------
.. [1] The ARPTNSMC paper, eqs. (10)-(18), Sections III-C and V.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numba.extending import overload

from controllers.activations import (
    SMALL_XI,
    ActivationParams,
    activation_params,
    p1_from_parts,
    p1_parts,
    p1_parts_small,
    p2_in_band,
    p2_with_slope,
    sign,
)
from controllers.compiled import CompiledController
from controllers.fuzzy import FuzzyGainConfig, fuzzy_gain_scalar
from controllers.implicit import (
    check_discretization,
    held_acceleration,
    p1_resolve_lanes,
    p1_step_constants,
    p2_inner,
    p2_resolve_lanes,
    p2_step_constants,
    zoh_prediction,
)
from controllers.kernels import REF_NEXT, nominal_terms, register_channels
from quad_env.checks import real_number
from quad_env.lanes import lane_range
from quad_env.model import omega_bar_lane
from quad_env.params import QuadrotorParams


class ConstantGain(NamedTuple):
    """varrho replaced by a constant c3 (the ablation of Section V-B-3)."""

    c3: float


class DesignedFlow(NamedTuple):
    """chi_2 = |xi'| from the designed flow (17) with varrho = 0: s' = -P1(s) - P1(v), v' = -P1(v)."""


class BackwardDifference(NamedTuple):
    """chi_2 = |xi'| from the backward difference over the last control period (0 at the first step)."""


#: The readings of chi_2 = |xi'| (``ARPTNSMC(derivative=...)``): name -> the record class that
#: selects the kernel variant (its docstring says what it does).
DERIVATIVES = {"designed": DesignedFlow, "difference": BackwardDifference}


class ARPTNSMCParams(NamedTuple):
    """The parameters of (18) as the kernel reads them (built by :meth:`ARPTNSMC.record`).

    The classes of ``gain`` and ``chi2`` choose the variant when numba compiles the kernel
    (no run-time branch in its loops over drones; a variant compiles only when used).
    """

    activation: ActivationParams  #: T_p, alpha, beta, mu, epsilon_1 and derived constants of (10)-(12)
    gain: NamedTuple              #: the fuzzy gain's FuzzyTable (Section III-C), or a ConstantGain
    chi2: NamedTuple              #: DesignedFlow() or BackwardDifference()


class ImplicitARPTNSMCParams(NamedTuple):
    """The parameters of the implicit discretisation (:mod:`controllers.implicit`, (D4)-(D10)):
    chi_2 by the designed flow; ``gain`` a FuzzyTable or a ConstantGain as in (18)."""

    activation: ActivationParams
    gain: NamedTuple


class ARPTNSMCState(NamedTuple):
    """Persistent state of n drones (lane arrays: rows channels x, y, z, phi, theta, psi)."""

    integral: np.ndarray   #: (6, n) int_0^t P1(s) dtau of (17)-(18)
    prev_s: np.ndarray     #: (6, n) s of the previous step (backward-difference chi_2)
    prev_v: np.ndarray     #: (6, n) v = s + integral of the previous step
    has_prev: np.ndarray   #: (n,) bool: a previous step exists
    omega_bar: np.ndarray  #: (n,) Omega_bar of the previous command (for Q)


class ARPTNSMC(CompiledController):
    """The paper's controller (18), batched.

    Parameters
    ----------
    tp : float
        T_p, the predetermined parameter of (10), (12): the error band is reached within
        T_p (Theorem 2). Paper: 2.
    alpha, beta : float
        Exponents of (10), (12), alpha > 1, 0 < beta < 1. Paper: 2, 0.2.
    mu : float
        mu > 0 of the dynamic gain (11). Paper: 16/pi.
    eps1 : float
        epsilon_1 of (12). Paper: 0.01.
    fuzzy : FuzzyGainConfig or None
        Memberships and rule bases of the TSFLS (Section III-C).
    constant_gain : float or None
        If given, the ablation of Section V-B-3: varrho is replaced by this constant c3
        (the paper uses 3). ``None`` (default) uses the fuzzy gain.
    derivative : {"designed", "difference"}
        How chi_2 = |xi'| is obtained (module notes); default the designed flow.
    nominal : QuadrotorParams
        The controller's model of the plant.
    discretization : {"explicit", "implicit"}
        ``"explicit"`` (default): the law (18) evaluated at the sample and held.
        ``"implicit"``: the held command that makes the sampled loop follow an implicit-Euler
        step of (17), the sign set-valued at the next sample (:mod:`controllers.implicit`);
        needs ``derivative="designed"``.
    """

    name = "arptnsmc"

    def __init__(self, tp: float = 2.0, alpha: float = 2.0, beta: float = 0.2, mu: float = 16.0 / math.pi,
                 eps1: float = 0.01, fuzzy: FuzzyGainConfig | None = None, constant_gain: float | None = None,
                 derivative: str = "designed", nominal: QuadrotorParams | None = None,
                 discretization: str = "explicit"):
        self.activation = activation_params(tp, alpha, beta, mu, eps1)
        check_discretization(discretization)
        if discretization == "implicit" and derivative != "designed":
            raise ValueError("the implicit discretization reads chi_2 from the designed flow: "
                             "derivative must be 'designed'")
        if constant_gain is not None:
            real_number("constant gain c3", constant_gain, bound="nonnegative")
        if derivative not in DERIVATIVES:
            raise ValueError(f"derivative must be one of {sorted(DERIVATIVES)}, got {derivative!r}")
        super().__init__(nominal)
        self.tp, self.alpha, self.beta, self.mu, self.eps1 = (self.activation.tp, self.activation.alpha,
                                                              self.activation.beta, self.activation.mu,
                                                              self.activation.eps1)
        self.lam = self.activation.lam
        self.fuzzy = fuzzy or FuzzyGainConfig()
        self.constant_gain = constant_gain
        self.derivative = derivative
        self.discretization = discretization
        gain = self.fuzzy.table() if constant_gain is None else ConstantGain(float(constant_gain))
        if discretization == "implicit":
            self._record = ImplicitARPTNSMCParams(self.activation, gain)
        else:
            self._record = ARPTNSMCParams(self.activation, gain, DERIVATIVES[derivative]())

    def record(self) -> ARPTNSMCParams | ImplicitARPTNSMCParams:
        return self._record

    def initial_state(self, n: int) -> ARPTNSMCState:
        return ARPTNSMCState(np.zeros((6, n)), np.zeros((6, n)), np.zeros((6, n)), np.zeros(n, dtype=np.bool_),
                             np.zeros(n))

    def describe(self) -> str:
        gain = "fuzzy" if self.constant_gain is None else f"c3={self.constant_gain:g}"
        implicit = ", implicit" if self.discretization == "implicit" else ""
        return f"ARPTNSMC(T_p={self.tp:g}, {gain}{implicit})"


def arptnsmc_constant(c3: float = 3.0, **kwargs) -> ARPTNSMC:
    """The ablation of Section V-B-3: ARPTNSMC with varrho replaced by the constant c3."""
    return ARPTNSMC(constant_gain=c3, **kwargs)


# --------------------------------------------------------------------------------------
# The lane kernel
# --------------------------------------------------------------------------------------
def adaptive_gain(gain, xi, xi_dot):
    """varrho of (10) at (xi, xi'): the TSFLS of a FuzzyTable, or a ConstantGain's c3."""


@overload(adaptive_gain, jit_options={"cache": True, "nogil": True, "error_model": "numpy"})
def _adaptive_gain(gain, xi, xi_dot):
    if getattr(gain, "instance_class", None) is ConstantGain:
        return lambda gain, xi, xi_dot: gain.c3
    return lambda gain, xi, xi_dot: fuzzy_gain_scalar(xi, xi_dot, gain)


def chi2_rates(mode, s, v, p1s0, p1v0, prev_s, prev_v, has_prev, inv_dt):
    """(s', v') for chi_2 of the TSFLS: the designed flow (17) with varrho = 0, given p1(s; 0)
    and p1(v; 0), or the backward difference from the previous step's s and v."""


@overload(chi2_rates, jit_options={"cache": True, "nogil": True, "error_model": "numpy"})
def _chi2_rates(mode, s, v, p1s0, p1v0, prev_s, prev_v, has_prev, inv_dt):
    if getattr(mode, "instance_class", None) is DesignedFlow:
        return lambda mode, s, v, p1s0, p1v0, prev_s, prev_v, has_prev, inv_dt: (-p1v0 - p1s0, -p1v0)

    def difference(mode, s, v, p1s0, p1v0, prev_s, prev_v, has_prev, inv_dt):
        return ((s - prev_s) * inv_dt if has_prev else 0.0), ((v - prev_v) * inv_dt if has_prev else 0.0)
    return difference


# Rows of ControlScratch.stage that the passes of arptnsmc_channels hand on to each other
_S, _V, _SLOPE = 0, 1, 2           # s (15), v (22), p2'(eps)
_P1_S, _RHO_S = 3, 4               # p1's A of s, then p1(s) with the fuzzy gain; rho(s) s
_P1_V, _RHO_V = 5, 6               # likewise for v
_RATE_S, _RATE_V = 7, 8            # s' and v' for chi_2


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _surface_pass(X, ref, integral, w, act, j, lo, hi):
    """s (15), v (22) and p2'(eps) of channel j into the rows of w, drones lo..hi; where every
    |eps| of the block lies in p2's band (tracking: most steps) by its polynomial alone
    (:func:`controllers.activations.p2_in_band`), the same values without the powers."""
    largest = 0.0
    for b in range(*lane_range(lo, hi)):
        largest = max(largest, abs(X[j, b] - ref[j, b]))
    if largest <= act.eps1:
        for b in range(*lane_range(lo, hi)):
            p2e, slope = p2_in_band(X[j, b] - ref[j, b], act)
            s = X[6 + j, b] - ref[6 + j, b] + p2e
            w[_S, b] = s
            w[_V, b] = s + integral[j, b]
            w[_SLOPE, b] = slope
    else:
        for b in range(*lane_range(lo, hi)):
            p2e, slope = p2_with_slope(X[j, b] - ref[j, b], act)
            s = X[6 + j, b] - ref[6 + j, b] + p2e
            w[_S, b] = s
            w[_V, b] = s + integral[j, b]
            w[_SLOPE, b] = slope


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _p1_parts_pass(w, row, row_a, row_rho, act, lo, hi):
    """p1's parts (A, rho(xi) xi) of xi = w[row] into w[row_a], w[row_rho], drones lo..hi; where
    every |xi| of the block is below SMALL_XI (near the surface: nearly always after the first
    steps) by :func:`controllers.activations.p1_parts_small`, the same values at less cost."""
    largest = 0.0
    for b in range(*lane_range(lo, hi)):
        largest = max(largest, abs(w[row, b]))
    if largest < SMALL_XI:
        for b in range(*lane_range(lo, hi)):
            a, r, _ = p1_parts_small(w[row, b], act)
            w[row_a, b] = a
            w[row_rho, b] = r
    else:
        for b in range(*lane_range(lo, hi)):
            a, r, _ = p1_parts(w[row, b], act)
            w[row_a, b] = a
            w[row_rho, b] = r


@numba.njit(cache=True, nogil=True, error_model="numpy")
def arptnsmc_channels(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi, j0, j1):
    """Control law (18) for drones lo..hi.

    Per channel, passes over the drones, each a loop that the compiler vectorises, handing
    their results on in the rows of ``terms.stage``: s (15), v (22) and p2'; p1's parts of s
    (its powers and rho, shared by the designed-flow chi_2 with varrho = 0 and the law), then
    those of v; the rates of chi_2; the fuzzy gain of s and p1(s), then of v; the command
    (18) and the state update. One pass holding all of it is longer than the processor's
    window of instructions in flight and spills registers: its chains of exponentials and
    divisions, one drone-vector after the other, leave most of the arithmetic units idle.
    The passes compute the same operations in the same order (the same numbers).

    A channel kernel (:func:`controllers.kernels.register_channels`): channels j0 <= j < j1,
    all six for the controller itself, the position or the attitude ones in the cascades of
    :mod:`controllers.cascade`.
    """
    act = cp.activation
    inv_dt = 1.0 / dt
    nominal_terms(pn, X, st.omega_bar, terms, singular, False, lo, hi)
    m = pn.mass
    w = terms.stage
    for j in range(j0, j1):
        # G^-1 = diag(m, m, m / tilt, J_x, J_y, J_z)
        inverse_gain = m if j < 3 else (pn.inertia_x if j == 3 else (pn.inertia_y if j == 4 else pn.inertia_z))
        _surface_pass(X, ref, st.integral, w, act, j, lo, hi)
        _p1_parts_pass(w, _S, _P1_S, _RHO_S, act, lo, hi)
        _p1_parts_pass(w, _V, _P1_V, _RHO_V, act, lo, hi)
        for b in range(*lane_range(lo, hi)):
            s = w[_S, b]
            v = w[_V, b]
            ds, dv = chi2_rates(cp.chi2, s, v, p1_from_parts(w[_P1_S, b], w[_RHO_S, b], sign(s), 0.0),
                                p1_from_parts(w[_P1_V, b], w[_RHO_V, b], sign(v), 0.0), st.prev_s[j, b],
                                st.prev_v[j, b], st.has_prev[b], inv_dt)
            w[_RATE_S, b] = ds
            w[_RATE_V, b] = dv
        for b in range(*lane_range(lo, hi)):
            s = w[_S, b]
            w[_P1_S, b] = p1_from_parts(w[_P1_S, b], w[_RHO_S, b], sign(s), adaptive_gain(cp.gain, s, w[_RATE_S, b]))
        for b in range(*lane_range(lo, hi)):
            v = w[_V, b]
            w[_P1_V, b] = p1_from_parts(w[_P1_V, b], w[_RHO_V, b], sign(v), adaptive_gain(cp.gain, v, w[_RATE_V, b]))
        for b in range(*lane_range(lo, hi)):
            de = X[6 + j, b] - ref[6 + j, b]
            p1s = w[_P1_S, b]
            factor = inverse_gain / terms.tilt[b] if j == 2 else inverse_gain
            U[j, b] = (-w[_SLOPE, b] * de - p1s - terms.drift[j, b] + ref[12 + j, b] - w[_P1_V, b]) * factor  # (18)
            S[j, b] = w[_S, b]
            st.integral[j, b] += dt * p1s
            st.prev_s[j, b] = w[_S, b]
            st.prev_v[j, b] = w[_V, b]
    for b in range(*lane_range(lo, hi)):
        st.has_prev[b] = True
        st.omega_bar[b] = omega_bar_lane(pn, b, U[2, b], U[3, b], U[4, b], U[5, b])

register_channels(ARPTNSMCParams, arptnsmc_channels)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def implicit_arptnsmc_channels(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi, j0, j1):
    """The implicit discretisation of (17)-(18) for drones lo..hi (:mod:`controllers.implicit`).

    Passes over the drones per channel, each a simple loop that vectorises (one pass holding
    all the solves would spill): s_k and v_k, p1's parts of each and the gains (D4), by the
    passes of :func:`arptnsmc_channels` with their block-wise cheaper paths (the same numbers);
    the v-step (D5); the s-step (D6)-(D7) and the right-hand side of (D9); the held input
    (D9)-(D10). A pass whose lanes all sit in the dead zone of their solve (|c| <= h varrho:
    the solution is exactly 0, as on the surface in steady state), or inside the band of p2,
    is replaced by its closed form for the whole block: the same numbers, without the
    iterations.
    ``ref`` rows REF_NEXT.. hold Gamma_d and Gamma_d' at the next sample.

    A channel kernel (:func:`controllers.kernels.register_channels`): channels j0 <= j < j1,
    all six for the controller itself, the position or the attitude ones in the cascades of
    :mod:`controllers.cascade`.
    """
    act = cp.activation
    h = dt
    c1 = p1_step_constants(h, act)
    c2 = p2_step_constants(0.5 * h, act)
    nominal_terms(pn, X, st.omega_bar, terms, singular, False, lo, hi)
    work = terms.work  # rows: 0 s_k then the s-step's argument, 1 v_k then v*, 2 varrho_s then rhs, 3 varrho_v then E0
    stage = terms.stage  # the explicit law's passes: s, v and p1's parts, then the rates of chi_2
    m = pn.mass
    for j in range(j0, j1):
        _surface_pass(X, ref, st.integral, stage, act, j, lo, hi)  # (15), (22)
        _p1_parts_pass(stage, _S, _P1_S, _RHO_S, act, lo, hi)
        _p1_parts_pass(stage, _V, _P1_V, _RHO_V, act, lo, hi)
        for b in range(*lane_range(lo, hi)):
            s = stage[_S, b]
            v = stage[_V, b]
            p1s0 = p1_from_parts(stage[_P1_S, b], stage[_RHO_S, b], sign(s), 0.0)
            p1v0 = p1_from_parts(stage[_P1_V, b], stage[_RHO_V, b], sign(v), 0.0)
            stage[_RATE_S, b] = -p1v0 - p1s0  # the designed flow's s' and v' (D4)
            stage[_RATE_V, b] = -p1v0
            work[0, j, b] = s
            work[1, j, b] = v
            S[j, b] = s
        for b in range(*lane_range(lo, hi)):
            work[2, j, b] = adaptive_gain(cp.gain, stage[_S, b], stage[_RATE_S, b])  # (D4)
        active = 0
        for b in range(*lane_range(lo, hi)):
            gain_v = adaptive_gain(cp.gain, stage[_V, b], stage[_RATE_V, b])
            work[3, j, b] = gain_v
            active += 1 if abs(stage[_V, b]) - h * gain_v > 0.0 else 0
        # (D5) v* = J(v_k), then the argument s_k - (v_k - v*) of (D6)
        if active > 0:
            p1_resolve_lanes(work[1, j], work[3, j], work[1, j], terms.solve, terms.index, c1, act, lo, hi)
        else:
            for b in range(*lane_range(lo, hi)):
                work[1, j, b] = 0.0
        active = 0
        for b in range(*lane_range(lo, hi)):
            v = work[0, j, b] + st.integral[j, b]
            c = work[0, j, b] - (v - work[1, j, b])
            work[0, j, b] = c
            active += 1 if abs(c) - h * work[2, j, b] > 0.0 else 0
        # (D6) s* = J(c), (D7) I = v* - s*, and the right-hand side of (D9)
        if active > 0:
            p1_resolve_lanes(work[0, j], work[2, j], work[0, j], terms.solve, terms.index, c1, act, lo, hi)
        else:
            for b in range(*lane_range(lo, hi)):
                work[0, j, b] = 0.0
        outer = 0
        for b in range(*lane_range(lo, hi)):
            s_next = work[0, j, b]
            st.integral[j, b] = work[1, j, b] - s_next
            e0, d0 = zoh_prediction(X[j, b], X[6 + j, b], ref[REF_NEXT + j, b], ref[REF_NEXT + 6 + j, b], h)
            rhs = e0 + 0.5 * h * (s_next - d0)
            work[2, j, b] = rhs
            work[3, j, b] = e0
            outer += 1 if abs(rhs) > c2.edge else 0
        # (D9)-(D10): the next error w, the held acceleration and the command
        inverse_gain = m if j < 3 else (pn.inertia_x if j == 3 else (pn.inertia_y if j == 4 else pn.inertia_z))
        if outer > 0:
            p2_resolve_lanes(work[2, j], work[2, j], terms.solve, terms.index, c2, act, lo, hi)
            for b in range(*lane_range(lo, hi)):
                factor = inverse_gain / terms.tilt[b] if j == 2 else inverse_gain
                U[j, b] = (held_acceleration(work[2, j, b], work[3, j, b], h) - terms.drift[j, b]) * factor
        else:
            for b in range(*lane_range(lo, hi)):
                w = p2_inner(work[2, j, b], c2)
                factor = inverse_gain / terms.tilt[b] if j == 2 else inverse_gain
                U[j, b] = (held_acceleration(w, work[3, j, b], h) - terms.drift[j, b]) * factor
    for b in range(*lane_range(lo, hi)):
        st.omega_bar[b] = omega_bar_lane(pn, b, U[2, b], U[3, b], U[4, b], U[5, b])

register_channels(ImplicitARPTNSMCParams, implicit_arptnsmc_channels)
