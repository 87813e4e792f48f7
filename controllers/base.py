"""The common controller interface.

Every controller is used the same way::

    controller.reset(n)                      # n drones; clears the internal integral states
    u = controller(state, reference, dt)     # state (n, 12), reference (n, 18) or (18,)

``reference`` stacks [Gamma_d, Gamma_d', Gamma_d''] (see ``quad_env.references``).
After a call, ``controller.sliding_variable`` holds s (n, 6).

The built-in controllers (ARPTNSMC, CNTSMC, FTRZNN) are compiled: each has a ``kind``
and a flat ``parameter_vector()`` that the fused simulator and environment loops pass to
:func:`controllers.dispatch.controller_step`. A user's controller subclasses
:class:`Controller`, leaves ``kind = -1`` and overrides :meth:`Controller.compute`; the
simulator then runs it in a (slower) Python loop.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from quad_env.params import PAPER_PARAMS, QuadrotorParams

STATUS_OK = 0
STATUS_DIVERGED = 1
STATUS_SINGULAR = 2

KIND_PYTHON = -1
KIND_ARPTNSMC = 0
KIND_CNTSMC = 1
KIND_FTRZNN = 2


class SingularInputGainError(ValueError):
    """G(Gamma_1) is singular (|cos(phi) cos(theta)| ~ 0) for some drone."""


class Controller:
    """Base class of the batched controllers.

    Parameters
    ----------
    nominal : QuadrotorParams
        The controller's model of the plant (Q and G in the control law).
    """

    name: ClassVar[str] = "controller"
    kind: ClassVar[int] = KIND_PYTHON
    state_size: ClassVar[int] = 0

    def __init__(self, nominal: QuadrotorParams | None = None):
        self.nominal = nominal or PAPER_PARAMS
        self.state = np.zeros((1, self.state_size))
        self.sliding_variable = np.zeros((1, 6))

    # -- compiled controllers ------------------------------------------------------
    def parameter_vector(self) -> np.ndarray:
        """Flat float64 parameters for the compiled kernel (empty for Python controllers)."""
        return np.zeros(0)

    def initial_state(self, n: int) -> np.ndarray:
        """Internal state of ``n`` drones at t = 0 (integrals zero)."""
        return np.zeros((n, self.state_size))

    # -- the interface ---------------------------------------------------------------
    def reset(self, n: int = 1) -> None:
        """Start ``n`` drones afresh: internal integral states are cleared."""
        if int(n) < 1:
            raise ValueError(f"number of drones must be >= 1, got {n}")
        self.state = self.initial_state(int(n))
        self.sliding_variable = np.zeros((int(n), 6))

    def __call__(self, state, reference, dt: float) -> np.ndarray:
        """The control input u (n, 6) for the batch; advances the internal states by dt."""
        x = np.ascontiguousarray(np.atleast_2d(np.asarray(state, dtype=np.float64)))
        if x.shape[1:] != (12,):
            raise ValueError(f"state must have shape (n, 12), got {np.shape(state)}")
        if x.shape[0] != self.state.shape[0]:
            raise ValueError(f"controller was reset for {self.state.shape[0]} drones, got {x.shape[0]}; "
                             "call reset(n) first")
        ref = np.ascontiguousarray(np.broadcast_to(np.asarray(reference, dtype=np.float64), (x.shape[0], 18)))
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"control period dt must be a finite positive number, got {dt}")
        return self.compute(x, ref, float(dt))

    def compute(self, state: np.ndarray, reference: np.ndarray, dt: float) -> np.ndarray:
        """Compute u for contiguous (n, 12) state and (n, 18) reference. Compiled
        controllers run their kernel; a Python controller overrides this."""
        from controllers.dispatch import controller_batch

        n = state.shape[0]
        u = np.empty((n, 6))
        s = np.empty((n, 6))
        status = controller_batch(self.kind, self.parameter_vector(), self.nominal.as_array(),
                                  state, reference, self.state, dt, u, s)
        if status != STATUS_OK:
            raise SingularInputGainError(
                "G(Gamma_1) is singular: |cos(phi) cos(theta)| ~ 0 for some drone (phi or theta at +-pi/2)")
        self.sliding_variable = s
        return u

    def describe(self) -> str:
        return self.name
