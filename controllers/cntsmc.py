"""CNTSMC: continuous nonsingular terminal SMC [33], Section V-A, on the sliding variable (39).

``s = eps' + eta3 P3(eps)``, approaching law
``s' = -k1 |s|^(1/2) sign(s) - k2 s - int_0^t (k3 sign(s) + k4 s) dtau`` and::

    u = G^-1 ( -eta3 dP3/deps (Gamma_1' - Gamma_d') - Q + Gamma_d''
               - k1 |s|^(1/2) sign(s) - k2 s - int_0^t (k3 sign(s) + k4 s) dtau )

The parameter list of the paper prints "c1 = 3, c3 = 5"; the second is c2 (NOTES.md).
"""

from __future__ import annotations

import numpy as np

from controllers.activations import p3_coefficients
from controllers.base import KIND_CNTSMC, Controller
from quad_env.params import QuadrotorParams

C_ETA3 = 0
C_RATIO = 1
C_EPS2 = 2
C_L1 = 3
C_L2 = 4
C_K1 = 5
C_K2 = 6
C_K3 = 7
C_K4 = 8
C_SIZE = 9

CS_INTEGRAL = 0
CS_OMEGA_BAR = 6
CS_SIZE = 7


class CNTSMC(Controller):
    """Continuous nonsingular terminal sliding mode control, batched.

    Parameters
    ----------
    eta3, c1, c2, eps2 : float
        Sliding variable (39): eta3 = 2, c1/c2 = 3/5 (positive odd integers), epsilon_2 = 0.01.
    k1, k2, k3, k4 : float
        Approaching-law gains. Paper: 2, 2, 1, 1.
    nominal : QuadrotorParams
        The controller's model of the plant.
    """

    name = "cntsmc"
    kind = KIND_CNTSMC
    state_size = CS_SIZE

    def __init__(self, eta3: float = 2.0, c1: float = 3.0, c2: float = 5.0, eps2: float = 0.01,
                 k1: float = 2.0, k2: float = 2.0, k3: float = 1.0, k4: float = 1.0,
                 nominal: QuadrotorParams | None = None):
        super().__init__(nominal)
        ratio, l1, l2 = p3_coefficients(c1, c2, eps2)
        for label, value in (("eta3", eta3), ("eps2", eps2), ("k1", k1), ("k2", k2), ("k3", k3), ("k4", k4)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{label} must be a finite number > 0, got {value}")
        self.eta3, self.c1, self.c2, self.eps2 = eta3, c1, c2, eps2
        self.k1, self.k2, self.k3, self.k4 = k1, k2, k3, k4
        self._vector = np.array([eta3, ratio, eps2, l1, l2, k1, k2, k3, k4], dtype=float)

    def parameter_vector(self) -> np.ndarray:
        return self._vector

    def describe(self) -> str:
        return "CNTSMC"


# --------------------------------------------------------------------------------------
# Compiled kernel: one control step for one drone
# --------------------------------------------------------------------------------------
import math  # noqa: E402

import numba  # noqa: E402

from controllers.activations import p3_scalar, p3_slope_scalar, sign  # noqa: E402
from quad_env.model import SINGULAR_TOLERANCE, drift_into, input_gain_into, omega_bar_from_input  # noqa: E402


@numba.njit(cache=True, nogil=True)
def cntsmc_step(cp, pn, x, ref, cs, dt, u, s_out, q, g):
    """CNTSMC law for one drone. Returns a status."""
    tilt = input_gain_into(pn, x[3], x[4], g)
    if abs(tilt) < SINGULAR_TOLERANCE:
        return 2
    drift_into(pn, x[6:12], cs[CS_OMEGA_BAR], q)
    eta3 = cp[C_ETA3]
    ratio = cp[C_RATIO]
    eps2 = cp[C_EPS2]
    l1 = cp[C_L1]
    l2 = cp[C_L2]
    for j in range(6):
        e = x[j] - ref[j]
        de = x[6 + j] - ref[6 + j]
        s = de + eta3 * p3_scalar(e, ratio, eps2, l1, l2)
        sg = sign(s)
        a = (-eta3 * p3_slope_scalar(e, ratio, eps2, l1, l2) * de - q[j] + ref[12 + j]
             - cp[C_K1] * math.sqrt(abs(s)) * sg - cp[C_K2] * s - cs[CS_INTEGRAL + j])
        u[j] = a / g[j]
        s_out[j] = s
        cs[CS_INTEGRAL + j] += dt * (cp[C_K3] * sg + cp[C_K4] * s)
    cs[CS_OMEGA_BAR] = omega_bar_from_input(pn, u)
    return 0
