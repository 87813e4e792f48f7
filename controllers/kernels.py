"""Compiled dispatch of the controllers, and the kernels they share.

A compiled controller is a *lane kernel* (see :mod:`quad_env.lanes`)::

    kernel(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi)

``cp``: the controller's parameter record (its class identifies the controller); ``pn``: the
nominal plant (:class:`~quad_env.params.PlantParams`); ``X`` (12, N) states; ``ref`` the
reference lanes (:data:`REF_ROWS`, N): rows 0-17 [Gamma_d; Gamma_d'; Gamma_d''] at the sample
t_k, rows :data:`REF_NEXT`.. [Gamma_d; Gamma_d'] at the next sample t_k + dt (what the
implicit discretisation predicts to; the explicit laws read rows 0-17 only);
``st`` the controller's persistent state record (lane arrays, updated); ``U`` (6, N) and
``S`` (6, N) outputs (control input, sliding variable); ``singular`` (N,) bool output (G
singular for that drone: its u is not usable); ``terms`` a :class:`ControlScratch` (scratch:
whatever a kernel writes there means nothing after the call); drones ``lo <= b < hi``.

Each controller module registers its kernel with :func:`register_control` (a law whose six
channels are independent registers its *channel kernel*, the same with ``j0, j1`` appended,
with :func:`register_channels`, and that serves for all six channels too); loops call
:func:`control_lanes`, which numba resolves to the registered kernel when it compiles the
loop (no run-time branch, and only the controllers a loop is used with get compiled).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numba
import numpy as np
from numba.extending import overload

from quad_env._numba_cache import OVERLOAD_OPTIONS, implementation
from quad_env.lanes import borrowed, lane_range
from quad_env.model import SINGULAR_TOLERANCE, drift_lane, input_gain_lane
from quad_env.vecmath import cos_product_lanes

jit = numba.njit(cache=True, nogil=True, error_model="numpy")

_KERNELS: dict = {}


def register_control(record_class: type, kernel: Callable) -> None:
    """Make ``kernel`` the compiled law of controllers whose parameter record is ``record_class``."""
    _KERNELS[record_class] = kernel


def registered(record) -> NamedTuple:
    """``record`` itself, after checking that a lane kernel is registered for its class
    (a clear TypeError here, rather than a numba typing error deep in a loop's compilation)."""
    if type(record) not in _KERNELS and type(record) not in _CHANNELS:
        raise TypeError(f"{type(record).__name__} is not the parameter record of a registered controller: "
                        "register its lane kernel with controllers.kernels.register_control(record_class, kernel)")
    return record


def control_lanes(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi):
    """One control step of drones lo..hi (module docstring); dispatched on the type of ``cp``:
    its lane kernel (:func:`register_control`), or its channel kernel on all six channels
    (:func:`register_channels`)."""
    if type(cp) in _KERNELS:
        _KERNELS[type(cp)](cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi)
    else:
        _CHANNELS[type(cp)](cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi, 0, 6)


# (Not inline="always": numba's IR inlining of this dispatch into the environments' expert
# phases, whose records are read from structrefs (EnvRecords, ExpertRecords), dropped the stores of the loops
# after it: the residual env's expert never wrote its command. A plain overload is a small
# function that LLVM inlines.)
@overload(control_lanes, jit_options=OVERLOAD_OPTIONS)
def _control_lanes(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi):
    cls = getattr(cp, "instance_class", None)
    if cls in _KERNELS:
        kernel = _KERNELS[cls]

        def impl(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi):
            kernel(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi)
        return implementation(kernel, impl)  # (the kernel's own function, not a wrapper around it)
    if cls in _CHANNELS:
        channels = _CHANNELS[cls]

        def impl_channels(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi):
            channels(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi, 0, 6)
        return impl_channels
    raise numba.core.errors.TypingError(f"{cp} is not the parameter record of a registered controller")


_CHANNELS: dict = {}


def register_channels(record_class: type, kernel: Callable) -> None:
    """Make ``kernel(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi, j0, j1)`` the law of
    ``record_class`` on the channels j0 <= j < j1 (what the rotor cascades call); on all six it
    is also the law's lane kernel (:func:`control_lanes`), unless one is registered."""
    _CHANNELS[record_class] = kernel


def control_channels(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi, j0, j1):
    """The registered channel kernel of ``cp``'s class (:func:`register_channels`)."""
    _CHANNELS[type(cp)](cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi, j0, j1)


@overload(control_channels, jit_options=OVERLOAD_OPTIONS)
def _control_channels(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi, j0, j1):
    cls = getattr(cp, "instance_class", None)
    if cls not in _CHANNELS:
        raise numba.core.errors.TypingError(f"{cp} is not the parameter record of a law with a channel kernel")
    kernel = _CHANNELS[cls]

    def impl(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi, j0, j1):
        kernel(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi, j0, j1)
    return implementation(kernel, impl)


#: Rows of the reference lanes a kernel reads, and where the next sample's rows start.
REF_ROWS = 30
REF_NEXT = 18


def reference_lanes(reference: np.ndarray, dt: float, reference_next: np.ndarray | None = None) -> np.ndarray:
    """The (REF_ROWS, n) reference lanes of a Python call: ``reference`` (n, 18) at the sample
    and ``reference_next`` (n, >= 12) at the next one; without it the next sample's position and
    velocity are extrapolated from the reference's derivatives (Gamma_d + dt Gamma_d' +
    dt^2/2 Gamma_d'', Gamma_d' + dt Gamma_d''), an O(dt^3) / O(dt^2) approximation that only the
    implicit discretisation reads (the simulator and the environments pass the exact rows)."""
    n = reference.shape[0]
    lanes = np.empty((REF_ROWS, n))
    lanes[:18] = reference.T
    if reference_next is None:
        position, velocity, acceleration = reference[:, :6], reference[:, 6:12], reference[:, 12:18]
        lanes[REF_NEXT:REF_NEXT + 6] = (position + dt * velocity + 0.5 * dt * dt * acceleration).T
        lanes[REF_NEXT + 6:REF_NEXT + 12] = (reference[:, 6:12] + dt * reference[:, 12:18]).T
    else:
        lanes[REF_NEXT:REF_NEXT + 12] = reference_next[:, :12].T
    return lanes


class ControlScratch(NamedTuple):
    """Scratch lanes of the controllers: the nominal model at the current state,
    cos(phi) cos(theta) (N,), Q(Gamma_2) (6, N) and the diagonal of G(Gamma_1) (6, N), and
    for the implicit kernels (4, 6, N) for their stages and (8, N) for the iterates of the
    staged scalar solves (:func:`controllers.implicit.p1_resolve_lanes`) with (N,) int64 for
    the indices of the lanes they gather, and (9, N) for what the passes of the explicit
    ARPTNSMC hand on to each other (:func:`controllers.arptnsmc.arptnsmc_channels`)."""

    tilt: np.ndarray
    drift: np.ndarray
    gain: np.ndarray
    work: np.ndarray
    solve: np.ndarray
    index: np.ndarray
    stage: np.ndarray


def model_terms(n: int) -> ControlScratch:
    """Allocate the :class:`ControlScratch` of ``n`` drones."""
    return ControlScratch(np.empty(n), np.empty((6, n)), np.empty((6, n)), np.empty((4, 6, n)),
                          np.empty((8, n)), np.empty(n, dtype=np.int64), np.empty((9, n)))


@jit
def nominal_terms(pn, X, omega_bar, terms, singular, with_gain, lo, hi):
    """tilt, Q(Gamma_2) (with the previous command's Omega_bar) and, if ``with_gain``, G(Gamma_1)
    of the nominal model at X, and the singular flags, for drones lo..hi."""
    cos_product_lanes(X[3], X[4], terms.tilt, lo, hi)
    for b in range(*lane_range(lo, hi)):
        tilt = terms.tilt[b]
        singular[b] = abs(tilt) < SINGULAR_TOLERANCE
        q = drift_lane(pn, b, X[6, b], X[7, b], X[8, b], X[9, b], X[10, b], X[11, b], omega_bar[b])
        for j in range(6):
            terms.drift[j, b] = q[j]
        if with_gain:
            g = input_gain_lane(pn, b, tilt)
            for j in range(6):
                terms.gain[j, b] = g[j]


@numba.njit(cache=True, error_model="numpy")
def control_all(cp, pn, X, ref, st, dt, U, S, singular, terms):
    """:func:`control_lanes` for every drone of the batch (``Controller.__call__``), on borrowed
    arrays (:func:`quad_env.lanes.borrowed`) as the closed loop and the environments call it,
    so that all three use one compiled law."""
    control_lanes(cp, pn, borrowed(X), borrowed(ref), borrowed(st), dt, borrowed(U), borrowed(S), borrowed(singular),
                  borrowed(terms), 0, X.shape[1])
