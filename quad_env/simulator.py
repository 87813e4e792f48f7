"""Closed-loop simulation of a plant under a controller, for a batch of drones.

The controller is sampled every control period ``dt`` and its command held (zero-order
hold); the plant is integrated by classical RK4 with ``substeps`` steps per control
period. For the compiled controllers the whole loop runs in one compiled kernel
(:func:`quad_env.loop.closed_loop`), parallel over blocks of drones; the reference and the
disturbance are the same for every drone of the batch and are evaluated once, on the time
grid, before the loop. A controller written in Python (``controllers.base.Controller``) runs
in a Python loop over the same compiled steps.

Divergence
----------
After every control period the state is checked: a non-finite entry or one larger than
``divergence_limit`` in magnitude stops that drone with status ``"diverged"``; a singular
G(Gamma_1) (|cos(phi) cos(theta)| ~ 0) stops it with status ``"singular"``. The records of a
stopped drone keep its last finite sample from then on, so no NaN or inf leaves the
simulator; ``SimulationResult.steps`` says how many control steps each drone completed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from controllers.base import Controller
from quad_env.checks import positive_number, whole_number
from quad_env.loop import (
    STATUS_DIVERGED,
    block_size,
    closed_loop,
    freeze_records,
    lane_width,
    loop_buffers,
    plant_step,
    record_step,
    records,
    status_names,
)
from quad_env.parallel import run_blocks
from quad_env.params import PAPER_PARAMS, QuadrotorParams
from quad_env.plant import SharedDisturbance


@dataclass
class SimulationResult:
    """Records of a closed-loop run.

    Attributes
    ----------
    t : (T,) control instants [s] of the records.
    state : (T, N, 12) state at each control instant (grouped layout).
    reference : (T, 18) [Gamma_d, Gamma_d', Gamma_d''] at the same instants.
    control : (T, N, 6) u applied from that instant (zero-order hold).
    sliding : (T, N, 6) the controller's sliding variable s.
    final_state : (N, 12) state at the end (t = duration), or at the stop ((N, 16) on the rotor plant).
    status : (N,) ``"ok"``, ``"diverged"`` or ``"singular"``.
    steps : (N,) control steps completed.
    extras : dict
        ``"dynamics"`` (``"paper"`` or ``"rotors"``) and, on the rotor plant, the vehicle. On
        the rotor plant ``state`` is (T, N, 16) (rotor speeds last) and ``control`` (T, N, 5):
        four rotor-speed commands and the saturation flag (:mod:`quad_env.rotors`).
    """

    t: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    control: np.ndarray
    sliding: np.ndarray
    final_state: np.ndarray
    status: np.ndarray
    steps: np.ndarray
    dt: float
    substeps: int
    duration: float
    controller: str = ""
    reference_name: str = ""
    disturbance: str = ""
    wall_seconds: float = 0.0
    extras: dict = field(default_factory=dict)

    @property
    def error(self) -> np.ndarray:
        """Tracking error eps = Gamma_1 - Gamma_d, eq. (6), shape (T, N, 6)."""
        return self.state[:, :, :6] - self.reference[:, None, :6]

    @property
    def error_norm(self) -> np.ndarray:
        """||eps||_2, shape (T, N)."""
        return np.linalg.norm(self.error, axis=-1)

    @property
    def sliding_norm(self) -> np.ndarray:
        """||s||_2, shape (T, N)."""
        return np.linalg.norm(self.sliding, axis=-1)

    @property
    def dynamics(self) -> str:
        return self.extras.get("dynamics", "paper")

    @property
    def rotor_speeds(self) -> np.ndarray | None:
        """(T, N, 4) rotor speeds [rad/s] on the rotor plant (None on model (5))."""
        return self.state[:, :, 12:16] if self.dynamics == "rotors" else None

    @property
    def saturated(self) -> np.ndarray | None:
        """(T, N) bool: the controller's allocation saturated a rotor (None on model (5))."""
        return self.control[:, :, 4] > 0.5 if self.dynamics == "rotors" else None

    @property
    def diverged(self) -> np.ndarray:
        """(N,) True where the drone stopped (diverged or singular G)."""
        return self.status != "ok"

    def save(self, path) -> None:
        """Save the records to a ``.npz`` file."""
        np.savez_compressed(path, t=self.t, state=self.state, reference=self.reference,
                            control=self.control, sliding=self.sliding, final_state=self.final_state,
                            status=self.status.astype(str), steps=self.steps, dt=self.dt,
                            substeps=self.substeps, duration=self.duration, controller=self.controller,
                            reference_name=self.reference_name, disturbance=self.disturbance)


def disturbance_table(disturbance, n_steps: int, dt: float, substeps: int) -> np.ndarray:
    """delta at the RK4 stage times t_k + q h + {0, h/2, h}: shape (n_steps, substeps, 3, 6).

    Always a new, writable, C-contiguous array, whatever shape the disturbance returns (values
    at every time, whose broadcast view is read-only, or one row to broadcast, which a copy
    makes writable): the closed loop is compiled for the table's numba type, read-only or not,
    so one type means one compiled loop per controller for every disturbance."""
    h = dt / substeps
    k = np.arange(n_steps)[:, None, None]
    q = np.arange(substeps)[None, :, None]
    stage = np.array([0.0, 0.5, 1.0])[None, None, :]
    times = k * dt + (q + stage) * h
    values = np.asarray(disturbance.values(times), dtype=np.float64)
    values = np.array(np.broadcast_to(values, times.shape + (6,)), dtype=np.float64, order="C", copy=True)
    if not np.all(np.isfinite(values)):
        raise ValueError("the disturbance is not finite on the simulated time grid")
    return values


def prepare_initial_states(x0, reference, order: str = "interleaved") -> np.ndarray:
    """Initial states as a (N, 12) grouped array; ``None`` gives the reference's paper state."""
    from quad_env.references import initial_state_from_order, initial_states_from_order

    if x0 is None:
        return initial_state_from_order(reference.paper_initial_state(), "interleaved")[None, :]
    try:
        a = np.asarray(x0, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"x0 must be 12 numbers or an (N, 12) array of them, got {x0!r}") from None
    if a.ndim == 1:
        return initial_state_from_order(a, order)[None, :]
    if a.ndim == 2 and a.shape[1] == 12:
        return initial_states_from_order(a, order)
    raise ValueError(f"x0 must have 12 numbers or shape (N, 12), got shape {a.shape}")


def simulate(controller: Controller, reference="butterfly", disturbance=None, x0=None, *,
             duration: float = 20.0, dt: float = 1e-3, substeps: int = 1, plant: QuadrotorParams | None = None,
             onset: float | None = None, x0_order: str = "interleaved", record_every: int = 1,
             divergence_limit: float = 1e6) -> SimulationResult:
    """Run the closed loop of ``controller`` on model (5).

    Parameters
    ----------
    controller : Controller
        A controller (its internal state is reset for the batch).
    reference : str or Reference
        Name (``quad_env.references.reference_names()``) or instance.
    disturbance : None, number, str or Disturbance
        Anything ``quad_env.disturbances.make_disturbance`` accepts; ``onset`` switches it
        on at that time (Heaviside).
    x0 : None, (12,) or (N, 12)
        Initial state(s) in ``x0_order`` (``"interleaved"`` [x, x', y, y', ...] as printed in
        the paper, or ``"grouped"`` [Gamma_1; Gamma_2]); ``None`` takes the paper's initial
        state of the reference. N rows simulate N drones in one call.
    duration, dt, substeps : float, float, int
        Horizon [s], control period [s], RK4 substeps per control period.
    plant : QuadrotorParams or RotorVehicle
        The simulated plant: a :class:`~quad_env.params.QuadrotorParams` is model (5) (default
        the paper's; may differ from ``controller.nominal``), a
        :class:`~quad_env.rotors.RotorVehicle` the rotor plant (``dynamics="rotors"``), which
        needs a rotor controller (:class:`controllers.cascade.RotorController`; its vehicle
        is the default there); any object with a ``record()`` of a registered plant
        (:func:`quad_env.plant.register_plant`) whose states and inputs the controller's are.
        On the rotor plant x0 gives the 12 rigid-body states and every rotor starts at hover
        speed; the records then hold 16 states (the rotor speeds last) and 5 command rows (four
        rotor-speed commands and the saturation flag).
    record_every : int
        Record every k-th control step (1 = all; 0 = none, only the final state).
    divergence_limit : float
        Magnitude beyond which a state entry counts as divergence.

    Returns
    -------
    SimulationResult
    """
    from quad_env.disturbances import make_disturbance
    from quad_env.references import make_reference, sample_reference_table

    if not isinstance(controller, Controller):
        raise TypeError(f"controller must be a Controller (controllers.registry.make_controller(name) makes one), "
                        f"got {type(controller).__name__}")
    duration = positive_number("duration", duration)
    dt = positive_number("dt", dt)
    substeps = whole_number("substeps", substeps, minimum=1)
    record_every = whole_number("record_every", record_every)
    divergence_limit = positive_number("divergence_limit", divergence_limit)
    n_steps = int(round(duration / dt))
    if n_steps < 1:
        raise ValueError(f"duration {duration} is shorter than one control period dt = {dt}")

    ref = make_reference(reference)
    dist = make_disturbance(disturbance, onset=onset)
    x = np.ascontiguousarray(prepare_initial_states(x0, ref, x0_order))
    n = x.shape[0]
    plant, plant_spec = _plant_of(controller, plant)
    if plant_spec.name == "rotors":
        from quad_env.rotors import hover_state

        x = np.ascontiguousarray(hover_state(x, plant))

    times = np.arange(n_steps) * dt
    ref_table = sample_reference_table(ref, np.arange(n_steps + 1) * dt)  # + the sample after the last
    dist_tab = disturbance_table(dist, n_steps, dt, substeps)
    controller.reset(n)

    rec = records(plant_spec, n, n_steps, record_every)
    start = time.perf_counter()
    if controller.compiled:
        # lane arrays wider than n (lane_width: their rows then spread over the cache sets); the
        # fused loop steps the first n lanes only, the others stay zero
        width = lane_width(n)
        buf = loop_buffers(plant_spec, n, n_steps, width)
        X = np.zeros((x.shape[1], width))
        X[:, :n] = x.T
        block = block_size(n)
        run_blocks(closed_loop, -(-n // block), block, controller.kernel_record(), controller.nominal.record(),
                   plant.record(), X, X.copy(), controller.state, ref_table, dist_tab, dt, substeps, n_steps,
                   divergence_limit, rec, buf)
        X = X[:, :n]
    else:
        buf = loop_buffers(plant_spec, n, n_steps)
        X = np.ascontiguousarray(x.T)
        _python_loop(controller, plant.record(), X, ref_table, dist_tab, dt, substeps, n_steps, divergence_limit,
                     rec, buf)
    wall = time.perf_counter() - start

    rec_times = times[::record_every] if record_every else np.zeros(0)
    return SimulationResult(
        t=rec_times, state=rec.state, reference=ref_table[:n_steps:record_every] if record_every else ref_table[:0],
        control=rec.command, sliding=rec.sliding, final_state=X.T.copy(),
        status=status_names(buf.code), steps=buf.done.copy(),
        dt=dt, substeps=substeps, duration=n_steps * dt, controller=controller.describe(),
        reference_name=ref.name, disturbance=dist.describe(),
        wall_seconds=wall, extras=_plant_extras(plant, plant_spec))


def _plant_of(controller, plant):
    """(plant, its PlantSpec), checking that the controller runs on that plant."""
    from quad_env.plant import spec_of_record

    dynamics = getattr(controller, "dynamics", "paper")
    if plant is None:
        plant = PAPER_PARAMS if dynamics == "paper" else getattr(controller, "vehicle", None)
        if plant is None:
            raise ValueError(f"controller {controller.describe()} (dynamics {dynamics!r}) needs its plant: "
                             f"pass plant=")
    if not callable(getattr(plant, "record", None)):
        raise TypeError(f"plant must be a registered plant's parameters (QuadrotorParams, a RotorVehicle), "
                        f"got {type(plant).__name__}")
    spec = spec_of_record(plant.record())
    # a controller runs on the plant of its dynamics, or on another registered plant that has
    # the states it reads and takes the inputs it writes (model (5)'s sizes for the paper's laws)
    sizes = (getattr(controller, "state_size", 12), getattr(controller, "command_size", 6))
    if spec.name != dynamics and (spec.state_size, spec.input_size) != sizes:
        needs = "a rotor controller" if spec.name == "rotors" else f"a controller of dynamics {spec.name!r}"
        runs = "the rotor plant (dynamics 'rotors')" if dynamics == "rotors" else f"the {dynamics} plant"
        raise ValueError(f"the {spec.name} plant ({spec.state_size} states, {spec.input_size} inputs) needs "
                         f"{needs}, not {controller.describe()}, which runs on {runs} ({sizes[0]} states, "
                         f"{sizes[1]} inputs)")
    return plant, spec


def _plant_extras(plant, spec) -> dict:
    if spec.name != "rotors":
        return {"dynamics": spec.name}
    return {"dynamics": spec.name, "vehicle": plant.name, "vehicle_description": plant.describe(),
            "motor_tau": plant.motor_tau, "thrust_to_weight": plant.thrust_to_weight, "w_max": plant.w_max}


def _python_loop(controller, pp, X, ref_table, dist_tab, dt, substeps, n_steps, limit, rec, buf):
    """The loop of a controller written in Python: its command each step, the compiled plant step.

    A drone whose command or sliding variable is not finite (or of the wrong shape) stops as
    diverged at that step, as in the compiled loop (:func:`quad_env.loop.control_step`).
    """
    n = X.shape[1]
    h = dt / substeps
    x0 = X.copy()
    for k in range(n_steps):
        u = np.asarray(controller(np.ascontiguousarray(X.T), ref_table[k], dt), dtype=np.float64)
        s = np.asarray(controller.sliding_variable, dtype=np.float64)
        running = ~buf.stopped
        if u.shape != (n, 6) or s.shape != (n, 6):
            bad = running
            u, s = np.zeros((n, 6)), np.zeros((n, 6))
        else:
            ok = np.isfinite(u).all(axis=1) & np.isfinite(s).all(axis=1)
            bad = running & ~ok
            u, s = np.where(ok[:, None], u, 0.0), np.where(ok[:, None], s, 0.0)
        buf.stopped[bad] = True
        buf.code[bad] = STATUS_DIVERGED
        buf.done[bad] = k
        buf.command[...] = u.T
        buf.sliding[...] = s.T
        record_step(rec, k, X, buf, 0, n)
        if plant_step(pp, X, SharedDisturbance(dist_tab, k), substeps, h, limit, buf, k, 0, n) == 0:
            break
    freeze_records(rec, x0, buf, n_steps, 0, n)

