"""The common controller interface.

Every controller is used the same way::

    controller.reset(n)                      # n drones; clears the internal integral states
    u = controller(state, reference, dt)     # state (n, 12), reference (n, 18) or (18,)

``reference`` stacks [Gamma_d, Gamma_d', Gamma_d''] (see ``quad_env.references``).
After a call, ``controller.sliding_variable`` holds s (n, 6).

Two kinds of controllers exist:

* compiled ones (:class:`controllers.compiled.CompiledController`: ARPTNSMC, CNTSMC, FTRZNN),
  whose law is a lane kernel that the fused simulator and environment loops call;
* a user's controller in Python: subclass :class:`Controller` and override
  :meth:`Controller.compute`; the simulator then runs it in a (slower) Python loop
  (``quad_env.simulator``), with the same divergence detection and records.

This module imports no kernels (the compiled layer builds on it, not the other way round).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from quad_env.checks import positive_number, whole_number
from quad_env.params import PAPER_PARAMS, QuadrotorParams


class SingularInputGainError(ValueError):
    """G(Gamma_1) is singular (|cos(phi) cos(theta)| ~ 0) for some drone."""


class Controller:
    """Base class of the batched controllers.

    Parameters
    ----------
    nominal : QuadrotorParams
        The controller's model of the plant (Q and G in the control law).

    Notes
    -----
    Subclasses set ``name`` (the registry's name of their law) and implement :meth:`compute`;
    :meth:`__call__` checks the arguments first. A registry entry that configures a class
    (``arptnsmc-const``: ARPTNSMC with a constant gain c3) keeps the class's ``name``;
    :meth:`describe` says which configuration it is.
    """

    name: ClassVar[str] = "controller"
    compiled: ClassVar[bool] = False
    #: Columns of the state a call takes, and how its errors name that state.
    state_size: ClassVar[int] = 12
    state_name: ClassVar[str] = "state"

    def __init__(self, nominal: QuadrotorParams | None = None):
        if nominal is not None and not isinstance(nominal, QuadrotorParams):
            raise TypeError(f"nominal must be a QuadrotorParams, got {type(nominal).__name__}")
        self.nominal = PAPER_PARAMS if nominal is None else nominal
        self.n = 1
        self.sliding_variable = np.zeros((1, 6))

    # -- the interface ---------------------------------------------------------------
    def reset(self, n: int = 1) -> None:
        """Start ``n`` drones afresh: internal integral states are cleared."""
        self.n = whole_number("number of drones", n, minimum=1)
        self.sliding_variable = np.zeros((self.n, 6))

    def __call__(self, state, reference, dt: float) -> np.ndarray:
        """The control input u (n, 6) for the batch; advances the internal states by dt."""
        return self.compute(*self._checked(state, reference, dt))

    def _checked(self, state, reference, dt) -> tuple[np.ndarray, np.ndarray, float]:
        """The arguments of a call, validated: contiguous (n, state_size) state, (n, 18) reference, dt."""
        x = np.ascontiguousarray(np.atleast_2d(np.asarray(state, dtype=np.float64)))
        if x.shape[1:] != (self.state_size,):
            raise ValueError(f"{self.state_name} must have shape (n, {self.state_size}), got {np.shape(state)}")
        if x.shape[0] != self.n:
            raise ValueError(f"controller was reset for {self.n} drones, got {x.shape[0]}; call reset(n) first")
        ref = np.ascontiguousarray(np.broadcast_to(np.asarray(reference, dtype=np.float64), (x.shape[0], 18)))
        return x, ref, positive_number("control period dt", dt)

    def compute(self, state: np.ndarray, reference: np.ndarray, dt: float) -> np.ndarray:
        """u (n, 6) for contiguous (n, 12) state and (n, 18) reference; sets ``sliding_variable``.

        A Python controller overrides this (and ``reset`` if it keeps state).
        """
        raise NotImplementedError(f"{type(self).__name__} must implement compute(state, reference, dt)")

    def describe(self) -> str:
        return self.name
