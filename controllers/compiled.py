"""Compiled controllers: a parameter record, a persistent-state record and a lane kernel.

A :class:`CompiledController` describes itself to the compiled loops by two records:

* :meth:`CompiledController.record`: its parameters (a ``NamedTuple`` whose class selects the
  lane kernel registered with :func:`controllers.kernels.register_control`, or the channel
  kernel of a six-channel law registered with :func:`controllers.kernels.register_channels`);
* :meth:`CompiledController.initial_state`: its persistent state for n drones, a ``NamedTuple``
  of lane arrays (rows: channels, columns: drones) that are all zero at t = 0, e.g. ARPTNSMC's
  integral of P1(s). Nothing else is kept between steps; scratch is the loop's business.

Calling the controller from Python (``u = controller(state, reference, dt)``) runs the same
kernel on every drone of the batch.
"""

from __future__ import annotations

from typing import ClassVar, NamedTuple

import numpy as np

from controllers.base import Controller, SingularInputGainError
from controllers.kernels import control_all, model_terms, reference_lanes, registered


class CompiledController(Controller):
    """Base class of the compiled controllers (module docstring)."""

    compiled = True

    #: Rows of the command the kernel writes (u1..u6 here).
    command_size: ClassVar[int] = 6
    #: Whether a singular G(Gamma_1) at a drone is a SingularInputGainError of the call.
    singular_is_error: ClassVar[bool] = True

    def __init__(self, nominal=None):
        super().__init__(nominal)
        self.state = self.initial_state(1)

    # -- what the compiled loops read ---------------------------------------------------
    def record(self) -> NamedTuple:
        """The parameter record of the lane kernel."""
        raise NotImplementedError

    def initial_state(self, n: int) -> NamedTuple:
        """The persistent state of ``n`` drones at t = 0 (lane arrays, all zero)."""
        raise NotImplementedError

    def kernel_record(self) -> NamedTuple:
        """:meth:`record`, checked: a TypeError if no lane kernel is registered for its class."""
        return registered(self.record())

    # -- the interface ---------------------------------------------------------------
    def reset(self, n: int = 1) -> None:
        super().reset(n)
        self.state = self.initial_state(self.n)

    def __call__(self, state, reference, dt: float, reference_next=None) -> np.ndarray:
        """u (n, 6) for the batch; ``reference_next`` (n, 12) or (12,): [Gamma_d, Gamma_d'] at
        t + dt, which the implicit discretisation predicts to (extrapolated from ``reference``
        when not given, see :func:`controllers.kernels.reference_lanes`)."""
        x, ref, dt = self._checked(state, reference, dt)
        if reference_next is not None:
            nxt = np.asarray(reference_next, dtype=np.float64)
            rows = nxt.shape[:-1]  # (a scalar: () too, caught by its ndim)
            if nxt.ndim == 0 or nxt.shape[-1] not in (12, 18) or rows not in ((), (1,), (x.shape[0],)):
                raise ValueError(f"reference_next must be (12,) or ({x.shape[0]}, 12) (or 18 columns) for "
                                 f"{x.shape[0]} drones, got shape {nxt.shape}")
            reference_next = np.broadcast_to(nxt, (x.shape[0], nxt.shape[-1]))
        return self._compute(x, ref, dt, reference_next)

    def compute(self, state: np.ndarray, reference: np.ndarray, dt: float) -> np.ndarray:
        return self._compute(state, reference, dt, None)

    def _compute(self, state, reference, dt, reference_next) -> np.ndarray:
        n = state.shape[0]
        X = np.ascontiguousarray(state.T)
        ref = reference_lanes(reference, dt, reference_next)
        U = np.empty((self.command_size, n))
        S = np.empty((6, n))
        singular = np.zeros(n, dtype=np.bool_)
        control_all(self.kernel_record(), self.nominal.record(), X, ref, self.state, dt, U, S, singular, model_terms(n))
        if self.singular_is_error and singular.any():
            raise SingularInputGainError(
                "G(Gamma_1) is singular: |cos(phi) cos(theta)| ~ 0 for some drone (phi or theta at +-pi/2)")
        self.sliding_variable = S.T.copy()
        return U.T.copy()
