"""ARPTNSMC: adaptive robust predefined-time nonsingular sliding mode control, eq. (18).

Sliding variable (15): ``s = eps' + P2(eps)``; approaching law (17):
``s' = -P1(s) - P1(s + int_0^t P1(s) dtau)``; controller (18)::

    u = G^-1(Gamma_1) ( -dP2/deps (Gamma_1' - Gamma_d') - P1(s) - Q(Gamma_2)
                        + Gamma_d'' - P1(s + int_0^t P1(s) dtau) )

with p1 of (10) (fuzzy gain varrho of Section III-C and dynamic gain rho of (11)) and p2
of (12).

Open points decided here (see NOTES.md)
---------------------------------------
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
"""

from __future__ import annotations

import math

import numpy as np

from controllers.activations import predefined_time_constant, smoothing_coefficients
from controllers.base import KIND_ARPTNSMC, Controller
from controllers.fuzzy import FZ_SIZE, FuzzyGainConfig
from quad_env.params import QuadrotorParams

# Parameter vector layout.
A_TP = 0
A_ALPHA = 1
A_BETA = 2
A_MU = 3
A_EPS1 = 4
A_LAMBDA = 5
A_IOTA1 = 6
A_IOTA2 = 7
A_USE_FUZZY = 8
A_C3 = 9
A_DERIVATIVE = 10
A_FUZZY = 11
A_SIZE = A_FUZZY + FZ_SIZE

# State layout: integral I (6), previous s (6), previous v (6), has-previous flag, Omega_bar,
# then per-step scratch of the kernel (overwritten every step, carries no information).
AS_INTEGRAL = 0
AS_PREV_S = 6
AS_PREV_V = 12
AS_HAS_PREV = 18
AS_OMEGA_BAR = 19
AS_XI = 20        # scratch: s_1..s_6, v_1..v_6
AS_XI_DOT = 32    # scratch: their derivative estimates
AS_GAIN = 44      # scratch: varrho, then P1(xi)
AS_SLOPE = 56     # scratch: dp2/deps
AS_DRIFT = 62     # scratch: Q(Gamma_2)
AS_TILT = 68      # scratch: cos(phi) cos(theta)
AS_FUZZY_M1 = 69  # scratch of the lane-wise TSFLS: memberships of chi_1 (4), chi_2 (3), sums (4)
AS_FUZZY_M2 = 73
AS_FUZZY_ACC = 76
AS_SIZE = 80

DERIVATIVE_MODES = {"difference": 0, "designed": 1}


class ARPTNSMC(Controller):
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
    """

    name = "arptnsmc"
    kind = KIND_ARPTNSMC
    state_size = AS_SIZE

    def __init__(self, tp: float = 2.0, alpha: float = 2.0, beta: float = 0.2, mu: float = 16.0 / math.pi,
                 eps1: float = 0.01, fuzzy: FuzzyGainConfig | None = None, constant_gain: float | None = None,
                 derivative: str = "designed", nominal: QuadrotorParams | None = None):
        for label, value in (("T_p", tp), ("mu", mu), ("eps1", eps1)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{label} must be a finite number > 0, got {value}")
        if constant_gain is not None and not (np.isfinite(constant_gain) and constant_gain >= 0):
            raise ValueError(f"constant gain c3 must be a finite number >= 0, got {constant_gain}")
        if derivative not in DERIVATIVE_MODES:
            raise ValueError(f"derivative must be one of {sorted(DERIVATIVE_MODES)}, got {derivative!r}")
        self.lam = predefined_time_constant(alpha, beta)
        super().__init__(nominal)
        self.tp, self.alpha, self.beta, self.mu, self.eps1 = float(tp), float(alpha), float(beta), float(mu), float(eps1)
        self.fuzzy = fuzzy or FuzzyGainConfig()
        self.constant_gain = constant_gain
        self.derivative = derivative
        self._vector = self._build_vector()

    def _build_vector(self) -> np.ndarray:
        v = np.zeros(A_SIZE)
        v[A_TP], v[A_ALPHA], v[A_BETA], v[A_MU], v[A_EPS1] = self.tp, self.alpha, self.beta, self.mu, self.eps1
        v[A_LAMBDA] = self.lam
        v[A_IOTA1], v[A_IOTA2] = smoothing_coefficients(self.alpha, self.beta, self.eps1)
        v[A_USE_FUZZY] = 0.0 if self.constant_gain is not None else 1.0
        v[A_C3] = 0.0 if self.constant_gain is None else float(self.constant_gain)
        v[A_DERIVATIVE] = DERIVATIVE_MODES[self.derivative]
        v[A_FUZZY:] = self.fuzzy.as_array()
        return v

    def parameter_vector(self) -> np.ndarray:
        return self._vector

    def describe(self) -> str:
        gain = "fuzzy" if self.constant_gain is None else f"c3={self.constant_gain:g}"
        return f"ARPTNSMC(T_p={self.tp:g}, {gain})"


def arptnsmc_constant(c3: float = 3.0, **kwargs) -> ARPTNSMC:
    """The ablation of Section V-B-3: ARPTNSMC with varrho replaced by the constant c3."""
    return ARPTNSMC(constant_gain=c3, **kwargs)


# --------------------------------------------------------------------------------------
# Compiled kernels
# --------------------------------------------------------------------------------------
import math  # noqa: E402

import numba  # noqa: E402

from controllers.activations import p1_scalar, p2_with_slope  # noqa: E402
from controllers.fuzzy import fuzzy_gain_lanes, fuzzy_gain_scalar  # noqa: E402
from quad_env.model import (SINGULAR_TOLERANCE, drift_block, drift_into, omega_bar_block,  # noqa: E402
                            omega_bar_from_input)


inline = numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")


# The law (18) channel by channel, as small inlined pieces shared by the block kernel
# (loops over drones, vectorised) and the per-drone kernel (loops over channels).
@inline
def _sliding_variable(e, de, tp, alpha, beta, lam, eps1, iota1, iota2):
    """s = eps' + p2(eps) of (15) and the slope dp2/deps, for one channel."""
    p2e, slope = p2_with_slope(e, tp, alpha, beta, lam, eps1, iota1, iota2)
    return de + p2e, slope


@inline
def _derivative_estimate(xi, prev, has_prev, inv_dt):
    """Backward difference of xi over the last control period (0 at the first step)."""
    return (xi - prev) * inv_dt if has_prev > 0.5 else 0.0


@inline
def _designed_derivative(xi, v, is_s, tp, alpha, beta, lam, mu):
    """Designed flow with varrho = 0: s' = -P1(s) - P1(v), v' = -P1(v)."""
    p1v0 = p1_scalar(v, 0.0, tp, alpha, beta, lam, mu)
    return -p1v0 - (p1_scalar(xi, 0.0, tp, alpha, beta, lam, mu) if is_s else 0.0)


@inline
def _command(slope, de, p1s, p1v, q, ref_acc, inverse_gain):
    """u_j of (18): G^-1 (-dP2/deps eps' - P1(s) - Q + Gamma_d'' - P1(v))."""
    return (-slope * de - p1s - q + ref_acc - p1v) * inverse_gain


@numba.njit(cache=True, nogil=True, error_model="numpy")
def arptnsmc_block(cp, pn, X, REF, CS, dt, U, S):
    """Control law (18) for a block of B drones stored lane-wise (structure of arrays).

    Parameters
    ----------
    cp : (A_SIZE,) parameter vector; pn : (16,) nominal plant parameters.
    X : (12, B) states, REF : (18, B) [Gamma_d; Gamma_d'; Gamma_d''], CS : (AS_SIZE, B)
        controller states (updated), U, S : (6, B) outputs u and s.

    Returns
    -------
    int
        0, or 2 if G(Gamma_1) is singular for some lane (its u is then not finite).

    Notes
    -----
    Every loop runs over the lanes b, so the compiler vectorises it (SIMD). It performs the
    same operations as the per-drone kernel :func:`arptnsmc_step`, so both give identical
    numbers (tested).
    """
    n = X.shape[1]
    tp = cp[A_TP]
    alpha = cp[A_ALPHA]
    beta = cp[A_BETA]
    mu = cp[A_MU]
    lam = cp[A_LAMBDA]
    eps1 = cp[A_EPS1]
    iota1 = cp[A_IOTA1]
    iota2 = cp[A_IOTA2]
    use_fuzzy = cp[A_USE_FUZZY] > 0.5
    c3 = cp[A_C3]
    designed = cp[A_DERIVATIVE] > 0.5
    table = cp[A_FUZZY:]
    inv_dt = 1.0 / dt
    status = 0
    tilt = CS[AS_TILT]
    for b in range(n):
        tilt[b] = math.cos(X[3, b]) * math.cos(X[4, b])
    for b in range(n):
        if abs(tilt[b]) < SINGULAR_TOLERANCE:
            status = 2
    drift_block(pn, X, CS[AS_OMEGA_BAR], CS[AS_DRIFT:AS_DRIFT + 6])
    for j in range(6):
        xs = CS[AS_XI + j]
        xv = CS[AS_XI + 6 + j]
        slope = CS[AS_SLOPE + j]
        integral = CS[AS_INTEGRAL + j]
        for b in range(n):
            xs[b], slope[b] = _sliding_variable(X[j, b] - REF[j, b], X[6 + j, b] - REF[6 + j, b],
                                                tp, alpha, beta, lam, eps1, iota1, iota2)
            xv[b] = xs[b] + integral[b]
    for k in range(12):
        xi = CS[AS_XI + k]
        if not use_fuzzy:
            break
        xi_dot = CS[AS_XI_DOT + k]
        if designed:
            # P1 with varrho = 0 of xi_k and of v: s' = -P1(v) - P1(s), v' = -P1(v)
            v = CS[AS_XI + 6 + (k % 6)]
            p1v0 = CS[AS_GAIN + 6 + (k % 6)]  # scratch until the fuzzy gains are written
            p1s0 = CS[AS_GAIN + k]
            if k < 6:
                for b in range(n):
                    p1v0[b] = p1_scalar(v[b], 0.0, tp, alpha, beta, lam, mu)
                    p1s0[b] = p1_scalar(xi[b], 0.0, tp, alpha, beta, lam, mu)
                for b in range(n):
                    xi_dot[b] = -p1v0[b] - p1s0[b]
                    CS[AS_XI_DOT + 6 + k, b] = -p1v0[b]
        else:
            prev = CS[AS_PREV_S + k]  # AS_PREV_V follows AS_PREV_S: rows k = 0..11
            has_prev = CS[AS_HAS_PREV]
            for b in range(n):
                xi_dot[b] = _derivative_estimate(xi[b], prev[b], has_prev[b], inv_dt)
    for k in range(12):
        gain = CS[AS_GAIN + k]
        if use_fuzzy:
            fuzzy_gain_lanes(CS[AS_XI + k], CS[AS_XI_DOT + k], table, gain, CS[AS_FUZZY_M1:AS_FUZZY_M1 + 4],
                             CS[AS_FUZZY_M2:AS_FUZZY_M2 + 3], CS[AS_FUZZY_ACC:AS_FUZZY_ACC + 4])
        else:
            for b in range(n):
                gain[b] = c3
    for k in range(12):
        xi = CS[AS_XI + k]
        gain = CS[AS_GAIN + k]
        for b in range(n):
            gain[b] = p1_scalar(xi[b], gain[b], tp, alpha, beta, lam, mu)  # now P1(xi_k)
    m = pn[0]
    inverse_gain = (m, m, m, pn[2], pn[3], pn[4])  # G^-1 = diag(m, m, m / tilt, J_x, J_y, J_z)
    for j in range(6):
        p1s = CS[AS_GAIN + j]
        p1v = CS[AS_GAIN + 6 + j]
        slope = CS[AS_SLOPE + j]
        q = CS[AS_DRIFT + j]
        xs = CS[AS_XI + j]
        for b in range(n):
            factor = inverse_gain[j] / tilt[b] if j == 2 else inverse_gain[j]
            U[j, b] = _command(slope[b], X[6 + j, b] - REF[6 + j, b], p1s[b], p1v[b], q[b], REF[12 + j, b], factor)
            S[j, b] = xs[b]
            CS[AS_INTEGRAL + j, b] += dt * p1s[b]
            CS[AS_PREV_S + j, b] = xs[b]
            CS[AS_PREV_V + j, b] = CS[AS_XI + 6 + j, b]
    for b in range(n):
        CS[AS_HAS_PREV, b] = 1.0
    omega_bar_block(pn, U, CS[AS_OMEGA_BAR])
    return status


@numba.njit(cache=True, nogil=True, error_model="numpy")
def arptnsmc_step(cp, pn, x, ref, cs, dt, u, s_out, q, g):
    """Control law (18) for one drone, channel by channel (same operations as the block
    kernel). ``q`` is (6,) scratch; ``g`` is unused. Returns a status (0, or 2 if singular)."""
    tp = cp[A_TP]
    alpha = cp[A_ALPHA]
    beta = cp[A_BETA]
    mu = cp[A_MU]
    lam = cp[A_LAMBDA]
    eps1 = cp[A_EPS1]
    iota1 = cp[A_IOTA1]
    iota2 = cp[A_IOTA2]
    use_fuzzy = cp[A_USE_FUZZY] > 0.5
    c3 = cp[A_C3]
    designed = cp[A_DERIVATIVE] > 0.5
    table = cp[A_FUZZY:]
    inv_dt = 1.0 / dt
    tilt = math.cos(x[3]) * math.cos(x[4])
    status = 2 if abs(tilt) < SINGULAR_TOLERANCE else 0
    drift_into(pn, x[6:12], cs[AS_OMEGA_BAR], q)
    m = pn[0]
    inverse_gain = (m, m, m / tilt, pn[2], pn[3], pn[4])
    for j in range(6):
        de = x[6 + j] - ref[6 + j]
        s, slope = _sliding_variable(x[j] - ref[j], de, tp, alpha, beta, lam, eps1, iota1, iota2)
        v = s + cs[AS_INTEGRAL + j]
        if not use_fuzzy:
            gain_s = c3
            gain_v = c3
        else:
            if designed:
                ds = _designed_derivative(s, v, True, tp, alpha, beta, lam, mu)
                dv = _designed_derivative(v, v, False, tp, alpha, beta, lam, mu)
            else:
                ds = _derivative_estimate(s, cs[AS_PREV_S + j], cs[AS_HAS_PREV], inv_dt)
                dv = _derivative_estimate(v, cs[AS_PREV_V + j], cs[AS_HAS_PREV], inv_dt)
            gain_s = fuzzy_gain_scalar(s, ds, table)
            gain_v = fuzzy_gain_scalar(v, dv, table)
        p1s = p1_scalar(s, gain_s, tp, alpha, beta, lam, mu)
        p1v = p1_scalar(v, gain_v, tp, alpha, beta, lam, mu)
        u[j] = _command(slope, de, p1s, p1v, q[j], ref[12 + j], inverse_gain[j])
        s_out[j] = s
        cs[AS_INTEGRAL + j] += dt * p1s
        cs[AS_PREV_S + j] = s
        cs[AS_PREV_V + j] = v
    cs[AS_HAS_PREV] = 1.0
    cs[AS_OMEGA_BAR] = omega_bar_from_input(pn, u)
    return status
