"""FTRZNN: fixed-time robust zeroing neural network [34], Section V-A, on the sliding variable (39).

Evolution law ``s' = eta4 (-k5 exp(|s|^k6) |s|^beta sign(s) - k7 s - k8 sign(s))`` and::

    u = G^-1 ( -eta3 dP3/deps (Gamma_1' - Gamma_d') + Gamma_d''
               - eta4 (k5 exp(|s|^k6) |s|^beta sign(s) + k7 s + k8 sign(s)) - Q )

The printed controller drops eta4 (= 1 in the paper); it is kept here, as in the
evolution law. The listed "alpha > 1" appears in neither law and is not used
(docs/PAPER_NOTES.md); beta is the shared 0.2.

References
----------
.. [1] The ARPTNSMC paper, Section V-A, and its reference [34].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from controllers.activations import abs_pow, check_positive, sign
from controllers.compiled import CompiledController
from controllers.implicit import (
    check_discretization,
    ftrznn_resolvent,
    p3_held_acceleration,
    p3_step_constants,
)
from controllers.kernels import REF_NEXT, nominal_terms, register_channels
from controllers.sliding import SurfaceP3, sliding_p3, surface_p3
from quad_env.checks import real_number
from quad_env.lanes import lane_range
from quad_env.model import omega_bar_lane
from quad_env.params import QuadrotorParams


class FTRZNNParams(NamedTuple):
    """The FTRZNN law as the kernel reads it."""

    surface: SurfaceP3  #: the sliding variable (39)
    eta4: float
    k5: float
    k6: float
    k7: float
    k8: float
    beta: float


class ImplicitFTRZNNParams(NamedTuple):
    """The implicit discretisation of the FTRZNN law ((D12) of :mod:`controllers.implicit`)."""

    surface: SurfaceP3
    eta4: float
    k5: float
    k6: float
    k7: float
    k8: float
    beta: float


class FTRZNNState(NamedTuple):
    """Persistent state of n drones (lane arrays): the law itself is memoryless."""

    omega_bar: np.ndarray  #: (n,) Omega_bar of the previous command (for Q)


class FTRZNN(CompiledController):
    """Fixed-time robust ZNN controller, batched.

    Parameters
    ----------
    eta3, c1, c2, eps2 : float
        Sliding variable (39), as for CNTSMC.
    eta4, k5, k6, k7, k8, beta : float
        Evolution-law parameters. Paper: eta4 = k5 = k7 = k8 = 1, k6 = 0.5, beta = 0.2.
    nominal : QuadrotorParams
        The controller's model of the plant.
    discretization : {"explicit", "implicit"}
        The law evaluated at the sample and held (default), or the implicit-Euler step of the
        evolution law with the sign at the next sample ((D12) of :mod:`controllers.implicit`).
    """

    name = "ftrznn"

    def __init__(self, eta3: float = 2.0, c1: float = 3.0, c2: float = 5.0, eps2: float = 0.01,
                 eta4: float = 1.0, k5: float = 1.0, k6: float = 0.5, k7: float = 1.0, k8: float = 1.0,
                 beta: float = 0.2, nominal: QuadrotorParams | None = None, discretization: str = "explicit"):
        surface = surface_p3(eta3, c1, c2, eps2)
        self.discretization = check_discretization(discretization)
        for label, value in (("eta4", eta4), ("k5", k5), ("k6", k6), ("k7", k7)):
            check_positive(label, value)
        real_number("k8", k8, bound="nonnegative")
        beta = real_number("beta", beta)
        if not 0 < beta < 1:
            raise ValueError(f"beta must lie in (0, 1), got {beta}")
        super().__init__(nominal)
        self.eta3, self.c1, self.c2, self.eps2 = eta3, c1, c2, eps2
        self.eta4, self.k5, self.k6, self.k7, self.k8, self.beta = eta4, k5, k6, k7, k8, beta
        record = ImplicitFTRZNNParams if discretization == "implicit" else FTRZNNParams
        self._record = record(surface, float(eta4), float(k5), float(k6), float(k7), float(k8), float(beta))

    def record(self) -> FTRZNNParams | ImplicitFTRZNNParams:
        return self._record

    def initial_state(self, n: int) -> FTRZNNState:
        return FTRZNNState(np.zeros(n))

    def describe(self) -> str:
        return "FTRZNN" + (" (implicit)" if self.discretization == "implicit" else "")


@numba.njit(cache=True, nogil=True, error_model="numpy")
def ftrznn_channels(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi, j0, j1):
    """The FTRZNN law for drones lo..hi.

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
            a_s = abs(s)
            sg = sign(s)
            law = cp.k5 * math.exp(abs_pow(a_s, cp.k6)) * abs_pow(a_s, cp.beta) * sg + cp.k7 * s + cp.k8 * sg
            a = -sp.eta3 * slope * de + ref[12 + j, b] - cp.eta4 * law - terms.drift[j, b]
            U[j, b] = a / terms.gain[j, b]
            S[j, b] = s
    for b in range(*lane_range(lo, hi)):
        st.omega_bar[b] = omega_bar_lane(pn, b, U[2, b], U[3, b], U[4, b], U[5, b])

register_channels(FTRZNNParams, ftrznn_channels)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def implicit_ftrznn_channels(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi, j0, j1):
    """The implicit FTRZNN for drones lo..hi: the step (D12) of the evolution law and the held
    input that lands the zero-order-hold prediction on it ((D8)-(D10) with eta3 p3).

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
            s_next = ftrznn_resolvent(s, h, cp.eta4, cp.k5, cp.k6, cp.k7, cp.k8, cp.beta)
            a = p3_held_acceleration(X[j, b], X[6 + j, b], ref[REF_NEXT + j, b], ref[REF_NEXT + 6 + j, b],
                                     s_next, h, c3, sp)
            U[j, b] = (a - terms.drift[j, b]) / terms.gain[j, b]
            S[j, b] = s
    for b in range(*lane_range(lo, hi)):
        st.omega_bar[b] = omega_bar_lane(pn, b, U[2, b], U[3, b], U[4, b], U[5, b])

register_channels(ImplicitFTRZNNParams, implicit_ftrznn_channels)
