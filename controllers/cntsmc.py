"""CNTSMC: continuous nonsingular terminal SMC [33], Section V-A, on the sliding variable (39).

``s = eps' + eta3 P3(eps)``, approaching law
``s' = -k1 |s|^(1/2) sign(s) - k2 s - int_0^t (k3 sign(s) + k4 s) dtau`` and::

    u = G^-1 ( -eta3 dP3/deps (Gamma_1' - Gamma_d') - Q + Gamma_d''
               - k1 |s|^(1/2) sign(s) - k2 s - int_0^t (k3 sign(s) + k4 s) dtau )

The parameter list of the paper prints "c1 = 3, c3 = 5"; the second is c2 (docs/PAPER_NOTES.md).

References
----------
.. [1] The ARPTNSMC paper, Section V-A, and its reference [33].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from controllers.activations import check_positive, sign
from controllers.compiled import CompiledController
from controllers.implicit import (
    check_discretization,
    cntsmc_resolvent,
    p3_held_acceleration,
    p3_step_constants,
)
from controllers.kernels import REF_NEXT, nominal_terms, register_channels
from controllers.sliding import SurfaceP3, sliding_p3, surface_p3
from quad_env.lanes import lane_range
from quad_env.model import omega_bar_lane
from quad_env.params import QuadrotorParams


class CNTSMCParams(NamedTuple):
    """The CNTSMC law as the kernel reads it."""

    surface: SurfaceP3  #: the sliding variable (39)
    k1: float
    k2: float
    k3: float
    k4: float


class ImplicitCNTSMCParams(NamedTuple):
    """The implicit discretisation of the CNTSMC law ((D11) of :mod:`controllers.implicit`)."""

    surface: SurfaceP3
    k1: float
    k2: float
    k3: float
    k4: float


class CNTSMCState(NamedTuple):
    """Persistent state of n drones (lane arrays)."""

    integral: np.ndarray   #: (6, n) int_0^t (k3 sign(s) + k4 s) dtau
    omega_bar: np.ndarray  #: (n,) Omega_bar of the previous command (for Q)


class CNTSMC(CompiledController):
    """Continuous nonsingular terminal sliding mode control, batched.

    Parameters
    ----------
    eta3, c1, c2, eps2 : float
        Sliding variable (39): eta3 = 2, c1/c2 = 3/5 (positive odd integers), epsilon_2 = 0.01.
    k1, k2, k3, k4 : float
        Approaching-law gains. Paper: 2, 2, 1, 1.
    nominal : QuadrotorParams
        The controller's model of the plant.
    discretization : {"explicit", "implicit"}
        The law evaluated at the sample and held (default), or the implicit-Euler step of the
        approaching law with the sign at the next sample ((D11) of :mod:`controllers.implicit`).
    """

    name = "cntsmc"

    def __init__(self, eta3: float = 2.0, c1: float = 3.0, c2: float = 5.0, eps2: float = 0.01,
                 k1: float = 2.0, k2: float = 2.0, k3: float = 1.0, k4: float = 1.0,
                 nominal: QuadrotorParams | None = None, discretization: str = "explicit"):
        surface = surface_p3(eta3, c1, c2, eps2)
        self.discretization = check_discretization(discretization)
        for label, value in (("k1", k1), ("k2", k2), ("k3", k3), ("k4", k4)):
            check_positive(label, value)
        super().__init__(nominal)
        self.eta3, self.c1, self.c2, self.eps2 = eta3, c1, c2, eps2
        self.k1, self.k2, self.k3, self.k4 = k1, k2, k3, k4
        record = ImplicitCNTSMCParams if discretization == "implicit" else CNTSMCParams
        self._record = record(surface, float(k1), float(k2), float(k3), float(k4))

    def record(self) -> CNTSMCParams | ImplicitCNTSMCParams:
        return self._record

    def initial_state(self, n: int) -> CNTSMCState:
        return CNTSMCState(np.zeros((6, n)), np.zeros(n))

    def describe(self) -> str:
        return "CNTSMC" + (" (implicit)" if self.discretization == "implicit" else "")


@numba.njit(cache=True, nogil=True, error_model="numpy")
def cntsmc_channels(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi, j0, j1):
    """The CNTSMC law for drones lo..hi.

    A channel kernel (:func:`controllers.kernels.register_channels`): channels j0 <= j < j1,
    all six for the controller itself, the position or the attitude ones in the cascades of
    :mod:`controllers.cascade`.
    """
    sp = cp.surface
    nominal_terms(pn, X, st.omega_bar, terms, singular, True, lo, hi)
    for j in range(j0, j1):
        for b in range(*lane_range(lo, hi)):
            de = X[6 + j, b] - ref[6 + j, b]
            s, slope = sliding_p3(X[j, b] - ref[j, b], de, sp)
            sg = sign(s)
            a = (-sp.eta3 * slope * de - terms.drift[j, b] + ref[12 + j, b]
                 - cp.k1 * math.sqrt(abs(s)) * sg - cp.k2 * s - st.integral[j, b])
            U[j, b] = a / terms.gain[j, b]
            S[j, b] = s
            st.integral[j, b] += dt * (cp.k3 * sg + cp.k4 * s)
    for b in range(*lane_range(lo, hi)):
        st.omega_bar[b] = omega_bar_lane(pn, b, U[2, b], U[3, b], U[4, b], U[5, b])

register_channels(CNTSMCParams, cntsmc_channels)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def implicit_cntsmc_channels(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi, j0, j1):
    """The implicit CNTSMC for drones lo..hi: the step (D11) of the approaching law, its
    integral advanced with the selection of the set-valued sign, and the held input that
    lands the zero-order-hold prediction on it ((D8)-(D10) with eta3 p3).

    A channel kernel (:func:`controllers.kernels.register_channels`): channels j0 <= j < j1,
    all six for the controller itself, the position or the attitude ones in the cascades of
    :mod:`controllers.cascade`.
    """
    sp = cp.surface
    h = dt
    c3 = p3_step_constants(0.5 * h * sp.eta3, sp)
    nominal_terms(pn, X, st.omega_bar, terms, singular, True, lo, hi)
    for j in range(j0, j1):
        for b in range(*lane_range(lo, hi)):
            de = X[6 + j, b] - ref[6 + j, b]
            s, _ = sliding_p3(X[j, b] - ref[j, b], de, sp)
            s_next, sigma = cntsmc_resolvent(s - h * st.integral[j, b], h, cp.k1, cp.k2, cp.k3, cp.k4)
            st.integral[j, b] += h * (cp.k3 * sigma + cp.k4 * s_next)
            a = p3_held_acceleration(X[j, b], X[6 + j, b], ref[REF_NEXT + j, b], ref[REF_NEXT + 6 + j, b],
                                     s_next, h, c3, sp)
            U[j, b] = (a - terms.drift[j, b]) / terms.gain[j, b]
            S[j, b] = s
    for b in range(*lane_range(lo, hi)):
        st.omega_bar[b] = omega_bar_lane(pn, b, U[2, b], U[3, b], U[4, b], U[5, b])

register_channels(ImplicitCNTSMCParams, implicit_cntsmc_channels)
