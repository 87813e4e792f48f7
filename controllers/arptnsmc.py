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
  not measured. ``derivative="difference"`` (default) uses the backward difference over
  the last control period (zero at the first step); ``derivative="designed"`` uses the
  designed flow with varrho = 0: s' = -P1(s) - P1(v), v' = -P1(v).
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

# State layout: integral I (6), previous s (6), previous v (6), has-previous flag, Omega_bar.
AS_INTEGRAL = 0
AS_PREV_S = 6
AS_PREV_V = 12
AS_HAS_PREV = 18
AS_OMEGA_BAR = 19
AS_SIZE = 20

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
    derivative : {"difference", "designed"}
        How chi_2 = |xi'| is obtained (module notes).
    nominal : QuadrotorParams
        The controller's model of the plant.
    """

    name = "arptnsmc"
    kind = KIND_ARPTNSMC
    state_size = AS_SIZE

    def __init__(self, tp: float = 2.0, alpha: float = 2.0, beta: float = 0.2, mu: float = 16.0 / math.pi,
                 eps1: float = 0.01, fuzzy: FuzzyGainConfig | None = None, constant_gain: float | None = None,
                 derivative: str = "difference", nominal: QuadrotorParams | None = None):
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
# Compiled kernel: one control step for one drone
# --------------------------------------------------------------------------------------
import numba  # noqa: E402

from controllers.activations import p1_scalar, p2_scalar, p2_slope_scalar  # noqa: E402
from controllers.fuzzy import fuzzy_gain_scalar  # noqa: E402
from quad_env.model import SINGULAR_TOLERANCE, drift_into, input_gain_into, omega_bar_from_input  # noqa: E402


@numba.njit(cache=True, nogil=True)
def arptnsmc_step(cp, pn, x, ref, cs, dt, u, s_out, q, g):
    """Control law (18) for one drone. ``q``, ``g`` are (6,) scratch. Returns a status."""
    tilt = input_gain_into(pn, x[3], x[4], g)
    if abs(tilt) < SINGULAR_TOLERANCE:
        return 2
    drift_into(pn, x[6:12], cs[AS_OMEGA_BAR], q)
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
    has_prev = cs[AS_HAS_PREV] > 0.5
    table = cp[A_FUZZY:]
    for j in range(6):
        e = x[j] - ref[j]
        de = x[6 + j] - ref[6 + j]
        s = de + p2_scalar(e, tp, alpha, beta, lam, eps1, iota1, iota2)
        v = s + cs[AS_INTEGRAL + j]
        if use_fuzzy:
            if designed:
                p1v0 = p1_scalar(v, 0.0, tp, alpha, beta, lam, mu)
                ds = -p1_scalar(s, 0.0, tp, alpha, beta, lam, mu) - p1v0
                dv = -p1v0
            elif has_prev:
                ds = (s - cs[AS_PREV_S + j]) / dt
                dv = (v - cs[AS_PREV_V + j]) / dt
            else:
                ds = 0.0
                dv = 0.0
            gain_s = fuzzy_gain_scalar(s, ds, table)
            gain_v = fuzzy_gain_scalar(v, dv, table)
        else:
            gain_s = c3
            gain_v = c3
        p1s = p1_scalar(s, gain_s, tp, alpha, beta, lam, mu)
        p1v = p1_scalar(v, gain_v, tp, alpha, beta, lam, mu)
        a = (-p2_slope_scalar(e, tp, alpha, beta, lam, eps1, iota1, iota2) * de
             - p1s - q[j] + ref[12 + j] - p1v)
        u[j] = a / g[j]
        s_out[j] = s
        cs[AS_INTEGRAL + j] += dt * p1s
        cs[AS_PREV_S + j] = s
        cs[AS_PREV_V + j] = v
    cs[AS_HAS_PREV] = 1.0
    cs[AS_OMEGA_BAR] = omega_bar_from_input(pn, u)
    return 0
