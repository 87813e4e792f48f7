"""FTRZNN: fixed-time robust zeroing neural network [34], Section V-A, on the sliding variable (39).

Evolution law ``s' = eta4 (-k5 exp(|s|^k6) |s|^beta sign(s) - k7 s - k8 sign(s))`` and::

    u = G^-1 ( -eta3 dP3/deps (Gamma_1' - Gamma_d') + Gamma_d''
               - eta4 (k5 exp(|s|^k6) |s|^beta sign(s) + k7 s + k8 sign(s)) - Q )

The printed controller drops eta4 (= 1 in the paper); it is kept here, as in the
evolution law. The listed "alpha > 1" appears in neither law and is not used (NOTES.md);
beta is the shared 0.2.
"""

from __future__ import annotations

import numpy as np

from controllers.activations import p3_coefficients
from controllers.base import KIND_FTRZNN, Controller
from quad_env.params import QuadrotorParams

F_ETA3 = 0
F_RATIO = 1
F_EPS2 = 2
F_L1 = 3
F_L2 = 4
F_ETA4 = 5
F_K5 = 6
F_K6 = 7
F_K7 = 8
F_K8 = 9
F_BETA = 10
F_SIZE = 11

FS_OMEGA_BAR = 0
FS_SIZE = 1


class FTRZNN(Controller):
    """Fixed-time robust ZNN controller, batched.

    Parameters
    ----------
    eta3, c1, c2, eps2 : float
        Sliding variable (39), as for CNTSMC.
    eta4, k5, k6, k7, k8, beta : float
        Evolution-law parameters. Paper: eta4 = k5 = k7 = k8 = 1, k6 = 0.5, beta = 0.2.
    nominal : QuadrotorParams
        The controller's model of the plant.
    """

    name = "ftrznn"
    kind = KIND_FTRZNN
    state_size = FS_SIZE

    def __init__(self, eta3: float = 2.0, c1: float = 3.0, c2: float = 5.0, eps2: float = 0.01,
                 eta4: float = 1.0, k5: float = 1.0, k6: float = 0.5, k7: float = 1.0, k8: float = 1.0,
                 beta: float = 0.2, nominal: QuadrotorParams | None = None):
        super().__init__(nominal)
        ratio, l1, l2 = p3_coefficients(c1, c2, eps2)
        for label, value in (("eta3", eta3), ("eta4", eta4), ("k5", k5), ("k6", k6), ("k7", k7)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{label} must be a finite number > 0, got {value}")
        if not (np.isfinite(k8) and k8 >= 0):
            raise ValueError(f"k8 must be a finite number >= 0, got {k8}")
        if not 0 < beta < 1:
            raise ValueError(f"beta must lie in (0, 1), got {beta}")
        self.eta3, self.c1, self.c2, self.eps2 = eta3, c1, c2, eps2
        self.eta4, self.k5, self.k6, self.k7, self.k8, self.beta = eta4, k5, k6, k7, k8, beta
        self._vector = np.array([eta3, ratio, eps2, l1, l2, eta4, k5, k6, k7, k8, beta], dtype=float)

    def parameter_vector(self) -> np.ndarray:
        return self._vector

    def describe(self) -> str:
        return "FTRZNN"


# --------------------------------------------------------------------------------------
# Compiled kernel: one control step for one drone
# --------------------------------------------------------------------------------------
import math  # noqa: E402

import numba  # noqa: E402

from controllers.activations import abs_pow, p3_scalar, p3_slope_scalar, sign  # noqa: E402
from quad_env.model import SINGULAR_TOLERANCE, drift_into, input_gain_into, omega_bar_from_input  # noqa: E402


@numba.njit(cache=True, nogil=True)
def ftrznn_step(cp, pn, x, ref, cs, dt, u, s_out, q, g):
    """FTRZNN law for one drone. Returns a status."""
    tilt = input_gain_into(pn, x[3], x[4], g)
    if abs(tilt) < SINGULAR_TOLERANCE:
        return 2
    drift_into(pn, x[6:12], cs[FS_OMEGA_BAR], q)
    eta3 = cp[F_ETA3]
    ratio = cp[F_RATIO]
    eps2 = cp[F_EPS2]
    l1 = cp[F_L1]
    l2 = cp[F_L2]
    for j in range(6):
        e = x[j] - ref[j]
        de = x[6 + j] - ref[6 + j]
        s = de + eta3 * p3_scalar(e, ratio, eps2, l1, l2)
        a_s = abs(s)
        sg = sign(s)
        law = (cp[F_K5] * math.exp(abs_pow(a_s, cp[F_K6])) * abs_pow(a_s, cp[F_BETA]) * sg
               + cp[F_K7] * s + cp[F_K8] * sg)
        a = -eta3 * p3_slope_scalar(e, ratio, eps2, l1, l2) * de + ref[12 + j] - cp[F_ETA4] * law - q[j]
        u[j] = a / g[j]
        s_out[j] = s
    cs[FS_OMEGA_BAR] = omega_bar_from_input(pn, u)
    return 0
