"""The plant interface: what a simulated quadrotor model provides, and one RK4 for all of them.

A plant is described by a :class:`PlantSpec`: its state size, the inputs it takes, and two
compiled lane kernels (module :mod:`quad_env.lanes` explains lanes):

``hold(p, U, held, lo, hi)``
    Called once per control period with the held command ``U`` (input_size, N); writes
    whatever the plant derives from the command and keeps constant over the period into
    ``held`` (held_size, N). Model (5) puts Omega_bar there (from the inverse mixer).
``settle(p, X, held, lo, hi)`` (optional)
    Called after ``hold``, before the integration of the period: sets the states that follow
    the command at once (the rotor plant's speeds when tau_m = 0). ``None`` for model (5).
``derivative(p, X, U, held, dsrc, q, stage, out, lo, hi)``
    The right-hand side dX/dt of the state lanes ``X`` (state_size, N) into ``out``, with
    the disturbance of substep ``q`` at RK4 stage ``stage`` (0: start, 1: middle, 2: end)
    read from ``dsrc``: :func:`disturbance_stage` once before the loop over drones, then
    :func:`stage_value` per drone.

``p`` is the plant's parameter record; its class identifies the plant (:func:`register_plant`
maps record classes to specs), so :func:`plant_hold` and :func:`plant_derivative` dispatch
when numba compiles a loop, with no run-time branch. :func:`rk4_step` and
:func:`advance` integrate any registered plant. A new plant is one new module that builds
a :class:`PlantSpec` and registers it (:mod:`quad_env.rotors` is the example); the simulator
then runs on it any controller that reads its states and writes its inputs (model (5)'s 12
and 6 for the paper's laws; tests/test_simulator.py adds a toy plant so). Controllers of its
own are its name in :data:`controllers.registry.DYNAMICS` and their factories (the registry).

Disturbance sources: :class:`SharedDisturbance` (the simulator: one table on the time grid
for every drone) and :class:`LaneDisturbance` (the environments: each drone its own values).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
from numba.extending import overload

from quad_env.lanes import lane_range

jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@dataclass(frozen=True)
class PlantSpec:
    """A simulated plant (module docstring).

    Attributes
    ----------
    name : str
        The name of the dynamics (``"paper"`` for model (5)).
    record_class : type
        Class of the parameter record its kernels read; identifies the plant in compiled code.
    state_names, input_names : tuple of str
        Names of the state components (state_size = len) and of the inputs it takes.
    held_size : int
        Rows of the per-period values of ``hold`` (at least 1).
    hold, derivative : numba dispatchers
        The two lane kernels (module docstring).
    description : str
        One line for users.
    settle : numba dispatcher or None
        The optional third lane kernel (module docstring).
    """

    name: str
    record_class: type
    state_names: tuple
    input_names: tuple
    held_size: int
    hold: Callable
    derivative: Callable
    description: str = ""
    settle: Callable | None = None

    @property
    def state_size(self) -> int:
        return len(self.state_names)

    @property
    def input_size(self) -> int:
        return len(self.input_names)


_SPECS: dict = {}


def register_plant(spec: PlantSpec) -> PlantSpec:
    """Make ``spec``'s kernels reachable from compiled loops through its record class."""
    _SPECS[spec.record_class] = spec
    return spec


def spec_of_record(record) -> PlantSpec:
    """The spec of a parameter record (Python side)."""
    try:
        return _SPECS[type(record)]
    except KeyError:
        raise ValueError(f"{type(record).__name__} is not the parameter record of a registered plant") from None


def _spec_of_type(record_type) -> PlantSpec:
    cls = getattr(record_type, "instance_class", None)
    if cls not in _SPECS:
        raise numba.core.errors.TypingError(f"{record_type} is not the parameter record of a registered plant")
    return _SPECS[cls]


# --------------------------------------------------------------------------------------
# Disturbance sources
# --------------------------------------------------------------------------------------
class SharedDisturbance(NamedTuple):
    """delta for every drone from one table (n_steps, substeps, 3, 6) of the time grid, at ``step``."""

    table: np.ndarray
    step: int


class LaneDisturbance(NamedTuple):
    """delta of each drone: ``values`` (substeps, 3, 6, N) of the current control period."""

    values: np.ndarray


def disturbance_stage(src, q, stage):
    """The disturbance of RK4 stage ``stage`` of substep ``q``, for :func:`stage_value` (compiled
    dispatch on ``src``): the six values of a :class:`SharedDisturbance`, or the (6, N) lanes of a
    :class:`LaneDisturbance`.

    Called once before a lane loop: a loop that indexed a shared table per drone loaded it
    again for every drone (the compiler cannot tell that the loop's stores leave the table
    alone), and those loads kept it from vectorising (the paper plant's right-hand side ran
    one drone at a time).
    """
    if isinstance(src, SharedDisturbance):
        return tuple(src.table[src.step, q, stage, j] for j in range(6))
    return src.values[q, stage]


@overload(disturbance_stage, jit_options={"cache": True})
def _disturbance_stage(src, q, stage):
    cls = getattr(src, "instance_class", None)
    if cls is SharedDisturbance:
        def shared(src, q, stage):
            row = src.table[src.step, q, stage]
            return row[0], row[1], row[2], row[3], row[4], row[5]
        return shared
    if cls is LaneDisturbance:
        return lambda src, q, stage: src.values[q, stage]
    raise numba.core.errors.TypingError(f"not a disturbance source: {src}")


def stage_value(delta, j, b):
    """delta_j of drone b from a :func:`disturbance_stage`."""
    return delta[j, b] if hasattr(delta, "shape") else delta[j]


@overload(stage_value, jit_options={"cache": True})
def _stage_value(delta, j, b):
    if isinstance(delta, numba.types.Array):
        return lambda delta, j, b: delta[j, b]
    return lambda delta, j, b: delta[j]


# --------------------------------------------------------------------------------------
# Dispatch and the integrator
# --------------------------------------------------------------------------------------
def plant_hold(p, U, held, lo, hi):
    """The registered ``hold`` kernel of the plant whose record is ``p``."""
    spec_of_record(p).hold(p, U, held, lo, hi)


@overload(plant_hold, inline="always", jit_options={"cache": True})
def _plant_hold(p, U, held, lo, hi):
    kernel = _spec_of_type(p).hold

    def impl(p, U, held, lo, hi):
        kernel(p, U, held, lo, hi)
    return impl


def plant_settle(p, X, held, lo, hi):
    """The registered ``settle`` kernel of the plant whose record is ``p`` (nothing if it has none)."""
    kernel = spec_of_record(p).settle
    if kernel is not None:
        kernel(p, X, held, lo, hi)


@overload(plant_settle, inline="always", jit_options={"cache": True})
def _plant_settle(p, X, held, lo, hi):
    kernel = _spec_of_type(p).settle
    if kernel is None:
        return lambda p, X, held, lo, hi: None

    def impl(p, X, held, lo, hi):
        kernel(p, X, held, lo, hi)
    return impl


def plant_derivative(p, X, U, held, dsrc, q, stage, out, lo, hi):
    """The registered ``derivative`` kernel of the plant whose record is ``p``."""
    spec_of_record(p).derivative(p, X, U, held, dsrc, q, stage, out, lo, hi)


@overload(plant_derivative, inline="always", jit_options={"cache": True})
def _plant_derivative(p, X, U, held, dsrc, q, stage, out, lo, hi):
    kernel = _spec_of_type(p).derivative

    def impl(p, X, U, held, dsrc, q, stage, out, lo, hi):
        kernel(p, X, U, held, dsrc, q, stage, out, lo, hi)
    return impl


class RK4Work(NamedTuple):
    """Scratch lanes of :func:`rk4_step`: the four slopes and the stage state, each (state_size, N)."""

    k1: np.ndarray
    k2: np.ndarray
    k3: np.ndarray
    k4: np.ndarray
    stage: np.ndarray


def rk4_work(state_size: int, n: int) -> RK4Work:
    """Allocate the scratch of :func:`rk4_step` for ``n`` drones."""
    return RK4Work(*(np.empty((state_size, n)) for _ in range(5)))


@jit
def rk4_step(p, X, U, held, dsrc, q, h, work, lo, hi):
    """One classical RK4 step of length h of substep ``q``, in place on the lanes lo..hi of X,
    with U held constant (zero-order hold)."""
    n_state = X.shape[0]
    tmp = work.stage
    plant_derivative(p, X, U, held, dsrc, q, 0, work.k1, lo, hi)
    for j in range(n_state):
        for b in range(*lane_range(lo, hi)):
            tmp[j, b] = X[j, b] + 0.5 * h * work.k1[j, b]
    plant_derivative(p, tmp, U, held, dsrc, q, 1, work.k2, lo, hi)
    for j in range(n_state):
        for b in range(*lane_range(lo, hi)):
            tmp[j, b] = X[j, b] + 0.5 * h * work.k2[j, b]
    plant_derivative(p, tmp, U, held, dsrc, q, 1, work.k3, lo, hi)
    for j in range(n_state):
        for b in range(*lane_range(lo, hi)):
            tmp[j, b] = X[j, b] + h * work.k3[j, b]
    plant_derivative(p, tmp, U, held, dsrc, q, 2, work.k4, lo, hi)
    for j in range(n_state):
        for b in range(*lane_range(lo, hi)):
            X[j, b] = X[j, b] + h / 6.0 * (work.k1[j, b] + 2.0 * work.k2[j, b] + 2.0 * work.k3[j, b]
                                           + work.k4[j, b])


@jit
def advance(p, X, U, held, dsrc, n_sub, h, work, lo, hi):
    """Integrate one control period: ``hold``, ``settle``, then ``n_sub`` RK4 steps of length h, in place."""
    plant_hold(p, U, held, lo, hi)
    plant_settle(p, X, held, lo, hi)
    for q in range(n_sub):
        rk4_step(p, X, U, held, dsrc, q, h, work, lo, hi)
