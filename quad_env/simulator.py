"""Closed-loop simulation of model (5) under a controller, for a batch of drones.

The controller is sampled every control period ``dt`` and its command held (zero-order
hold); the plant is integrated by classical RK4 with ``substeps`` steps per control
period. For the built-in controllers the whole loop runs in one compiled kernel, parallel
over the drones; the reference and the disturbance are the same for every drone of the
batch and are evaluated once, on the time grid, before the loop.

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

import numba
import numpy as np

from controllers.arptnsmc import AS_SIZE, AS_TILT, arptnsmc_block
from controllers.base import KIND_ARPTNSMC, STATUS_DIVERGED, STATUS_OK, STATUS_SINGULAR, Controller
from controllers.dispatch import controller_step
from quad_env.model import SINGULAR_TOLERANCE, omega_bar_block, omega_bar_from_input, rk4_block, rk4_step_into
from quad_env.params import PAPER_PARAMS, QuadrotorParams

STATUS_NAMES = {STATUS_OK: "ok", STATUS_DIVERGED: "diverged", STATUS_SINGULAR: "singular"}


@numba.njit(cache=True, nogil=True)
def advance_plant(pp, x, u, omega_bar, h, dist_k, n_sub, work, limit):
    """Integrate one control period (``n_sub`` RK4 steps of length h) in place.

    ``dist_k`` has shape (n_sub, 3, 6): the disturbance at the start, middle and end of each
    substep. Returns STATUS_DIVERGED if the new state is non-finite or beyond ``limit``.
    """
    for q in range(n_sub):
        rk4_step_into(pp, x, u, omega_bar, h, dist_k[q, 0], dist_k[q, 1], dist_k[q, 2], work, x)
    for j in range(12):
        if not (abs(x[j]) <= limit):  # also catches NaN
            return 1
    return 0


@numba.njit(cache=True, parallel=True)
def _closed_loop(kind, cp, pn, pp, x0, cs0, ref_table, dist, dt, n_sub, n_steps, limit,
                 rec_every, rec_x, rec_u, rec_s, final_x, status, steps):
    n = x0.shape[0]
    h = dt / n_sub
    n_rec = rec_x.shape[0]
    for i in numba.prange(n):
        x = x0[i].copy()
        cs = cs0[i].copy()
        u = np.zeros(6)
        s = np.zeros(6)
        q = np.empty(6)
        g = np.empty(6)
        work = np.empty((5, 12))
        last = np.empty(12)
        status[i] = 0
        done = n_steps
        for k in range(n_steps):
            st = controller_step(kind, cp, pn, x, ref_table[k], cs, dt, u, s, q, g)
            if st != 0:
                status[i] = st
                done = k
                break
            if rec_every > 0 and k % rec_every == 0:
                r = k // rec_every
                for j in range(12):
                    rec_x[r, i, j] = x[j]
                for j in range(6):
                    rec_u[r, i, j] = u[j]
                    rec_s[r, i, j] = s[j]
            last[:] = x
            ob = omega_bar_from_input(pp, u)
            if advance_plant(pp, x, u, ob, h, dist[k], n_sub, work, limit) != 0:
                status[i] = 1
                done = k + 1
                x[:] = last
                break
        steps[i] = done
        final_x[i] = x
        if rec_every > 0 and done < n_steps:
            # freeze the records of a stopped drone at its last finite sample
            first = (done + rec_every - 1) // rec_every
            src = first - 1
            if first > 0:
                for r in range(first, n_rec):
                    rec_x[r, i] = rec_x[src, i]
                    rec_u[r, i] = rec_u[src, i]
                    rec_s[r, i] = rec_s[src, i]
            else:
                for r in range(n_rec):
                    rec_x[r, i] = x0[i]


BLOCK_SIZE = 128
"""Largest number of drones per block of the vectorised ARPTNSMC loop (lane-wise arrays
that stay in cache); smaller batches are cut into at least four blocks per thread."""
MIN_BLOCK_DRONES = 4
"""Below this many drones the per-drone loop is faster than the lane-wise one."""


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _closed_loop_arptnsmc(cp, pn, pp, x0, cs0, ref_table, dist, dt, n_sub, n_steps, limit,
                          rec_every, rec_x, rec_u, rec_s, final_x, status, steps, block):
    """The closed loop of ARPTNSMC for blocks of drones stored lane-wise (SIMD over drones).

    Same numbers as :func:`_closed_loop` (whose per-drone ARPTNSMC kernel is the block
    kernel with one lane), several times faster per drone.
    """
    n = x0.shape[0]
    h = dt / n_sub
    n_rec = rec_x.shape[0]
    n_blocks = (n + block - 1) // block
    for ib in numba.prange(n_blocks):
        lo = ib * block
        nb = min(n, lo + block) - lo
        X = np.empty((12, nb))
        CS = np.empty((AS_SIZE, nb))
        U = np.zeros((6, nb))
        S = np.zeros((6, nb))
        REF = np.empty((18, nb))
        LAST = np.empty((12, nb))
        OB = np.empty(nb)
        W = np.empty((5, 12, nb))
        TILT = np.empty(nb)
        stopped = np.zeros(nb, dtype=np.bool_)
        done = np.full(nb, n_steps)
        code = np.zeros(nb, dtype=np.int64)
        for b in range(nb):
            for j in range(12):
                X[j, b] = x0[lo + b, j]
            for j in range(AS_SIZE):
                CS[j, b] = cs0[lo + b, j]
        alive = nb
        for k in range(n_steps):
            for r in range(18):
                value = ref_table[k, r]
                for b in range(nb):
                    REF[r, b] = value
            if arptnsmc_block(cp, pn, X, REF, CS, dt, U, S) != 0:
                for b in range(nb):
                    if not stopped[b] and abs(CS[AS_TILT, b]) < SINGULAR_TOLERANCE:
                        stopped[b] = True
                        code[b] = 2
                        done[b] = k
                        alive -= 1
            if rec_every > 0 and k % rec_every == 0:
                r = k // rec_every
                for b in range(nb):
                    if not stopped[b]:
                        for j in range(12):
                            rec_x[r, lo + b, j] = X[j, b]
                        for j in range(6):
                            rec_u[r, lo + b, j] = U[j, b]
                            rec_s[r, lo + b, j] = S[j, b]
            for j in range(12):
                for b in range(nb):
                    LAST[j, b] = X[j, b]
            omega_bar_block(pp, U, OB)
            for q in range(n_sub):
                rk4_block(pp, X, U, OB, h, dist[k, q, 0], dist[k, q, 1], dist[k, q, 2], W, TILT)
            for b in range(nb):
                if stopped[b]:
                    for j in range(12):
                        X[j, b] = LAST[j, b]  # a stopped drone stays at its last finite state
                    continue
                bad = False
                for j in range(12):
                    if not (abs(X[j, b]) <= limit):  # also catches NaN
                        bad = True
                if bad:
                    stopped[b] = True
                    code[b] = 1
                    done[b] = k + 1
                    alive -= 1
                    for j in range(12):
                        X[j, b] = LAST[j, b]
            if alive == 0:
                break
        for b in range(nb):
            i = lo + b
            status[i] = code[b]
            steps[i] = done[b]
            for j in range(12):
                final_x[i, j] = X[j, b]
            if rec_every > 0 and done[b] < n_steps:
                first = (done[b] + rec_every - 1) // rec_every
                for r in range(first, n_rec):
                    if first > 0:
                        rec_x[r, i] = rec_x[first - 1, i]
                        rec_u[r, i] = rec_u[first - 1, i]
                        rec_s[r, i] = rec_s[first - 1, i]
                    else:
                        rec_x[r, i] = x0[i]


def _block_size(n: int) -> int:
    per_thread = -(-n // (4 * numba.get_num_threads()))
    return int(min(BLOCK_SIZE, max(8, per_thread)))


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
    final_state : (N, 12) state at the end (t = duration), or at the stop.
    status : (N,) ``"ok"``, ``"diverged"`` or ``"singular"``.
    steps : (N,) control steps completed.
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


def _validate_positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def disturbance_table(disturbance, n_steps: int, dt: float, substeps: int) -> np.ndarray:
    """delta at the RK4 stage times t_k + q h + {0, h/2, h}: shape (n_steps, substeps, 3, 6)."""
    h = dt / substeps
    k = np.arange(n_steps)[:, None, None]
    q = np.arange(substeps)[None, :, None]
    stage = np.array([0.0, 0.5, 1.0])[None, None, :]
    times = k * dt + (q + stage) * h
    if disturbance is None:
        return np.zeros(times.shape + (6,))
    values = np.asarray(disturbance.values(times), dtype=np.float64)
    values = np.ascontiguousarray(np.broadcast_to(values, times.shape + (6,)))
    if not np.all(np.isfinite(values)):
        raise ValueError("the disturbance is not finite on the simulated time grid")
    return values


def prepare_initial_states(x0, reference, order: str = "interleaved") -> np.ndarray:
    """Initial states as a (N, 12) grouped array; ``None`` gives the reference's paper state."""
    from quad_env.references import initial_state_from_order

    if x0 is None:
        return initial_state_from_order(reference.paper_initial_state(), "interleaved")[None, :]
    a = np.asarray(x0, dtype=np.float64)
    if a.ndim == 1:
        return initial_state_from_order(a, order)[None, :]
    if a.ndim == 2 and a.shape[1] == 12:
        return np.stack([initial_state_from_order(row, order) for row in a])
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
    plant : QuadrotorParams
        The simulated plant (defaults to the paper's; may differ from ``controller.nominal``).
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

    duration = _validate_positive("duration", duration)
    dt = _validate_positive("dt", dt)
    if int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    substeps = int(substeps)
    if int(record_every) != record_every or record_every < 0:
        raise ValueError(f"record_every must be an integer >= 0, got {record_every!r}")
    divergence_limit = _validate_positive("divergence_limit", divergence_limit)
    n_steps = int(round(duration / dt))
    if n_steps < 1:
        raise ValueError(f"duration {duration} is shorter than one control period dt = {dt}")

    ref = make_reference(reference)
    dist = make_disturbance(disturbance, onset=onset)
    x = np.ascontiguousarray(prepare_initial_states(x0, ref, x0_order))
    n = x.shape[0]
    plant = plant or PAPER_PARAMS

    times = np.arange(n_steps) * dt
    ref_table = sample_reference_table(ref, times)
    dist_tab = disturbance_table(dist, n_steps, dt, substeps)
    controller.reset(n)

    n_rec = 0 if record_every == 0 else (n_steps + record_every - 1) // record_every
    rec_x = np.zeros((n_rec, n, 12))
    rec_u = np.zeros((n_rec, n, 6))
    rec_s = np.zeros((n_rec, n, 6))
    final_x = np.empty((n, 12))
    status = np.zeros(n, dtype=np.int64)
    steps = np.zeros(n, dtype=np.int64)

    start = time.perf_counter()
    if controller.kind == KIND_ARPTNSMC and n >= MIN_BLOCK_DRONES:
        _closed_loop_arptnsmc(controller.parameter_vector(), controller.nominal.as_array(), plant.as_array(),
                              x, np.ascontiguousarray(controller.state), ref_table, dist_tab, dt, substeps,
                              n_steps, divergence_limit, record_every, rec_x, rec_u, rec_s, final_x, status,
                              steps, _block_size(n))
    elif controller.kind >= 0:
        _closed_loop(controller.kind, controller.parameter_vector(), controller.nominal.as_array(),
                     plant.as_array(), x, np.ascontiguousarray(controller.state), ref_table, dist_tab,
                     dt, substeps, n_steps, divergence_limit, record_every, rec_x, rec_u, rec_s,
                     final_x, status, steps)
    else:
        _python_loop(controller, plant, x, ref_table, dist_tab, dt, substeps, n_steps, divergence_limit,
                     record_every, rec_x, rec_u, rec_s, final_x, status, steps)
    wall = time.perf_counter() - start

    rec_times = times[::record_every] if record_every else np.zeros(0)
    return SimulationResult(
        t=rec_times, state=rec_x, reference=ref_table[::record_every] if record_every else ref_table[:0],
        control=rec_u, sliding=rec_s, final_state=final_x,
        status=np.array([STATUS_NAMES.get(int(c), "diverged") for c in status]), steps=steps,
        dt=dt, substeps=substeps, duration=n_steps * dt, controller=controller.describe(),
        reference_name=ref.name, disturbance=dist.describe() if dist is not None else "none",
        wall_seconds=wall)


@numba.njit(cache=True)
def _advance_batch(pp, x, u, h, dist_k, n_sub, limit, status):
    work = np.empty((5, 12))
    for i in range(x.shape[0]):
        if status[i] != 0:
            continue
        ob = omega_bar_from_input(pp, u[i])
        if advance_plant(pp, x[i], u[i], ob, h, dist_k, n_sub, work, limit) != 0:
            status[i] = 1


def _python_loop(controller, plant, x, ref_table, dist_tab, dt, substeps, n_steps, limit, rec_every,
                 rec_x, rec_u, rec_s, final_x, status, steps):
    """Slow path for user controllers written in Python (``kind == -1``)."""
    pp = plant.as_array()
    h = dt / substeps
    x = x.copy()
    steps[:] = n_steps
    for k in range(n_steps):
        alive = status == 0
        u = np.ascontiguousarray(controller(x, ref_table[k], dt), dtype=np.float64)
        if u.shape != (x.shape[0], 6) or not np.all(np.isfinite(u[alive])):
            bad = alive & ~np.all(np.isfinite(u), axis=1) if u.shape == (x.shape[0], 6) else alive
            status[bad] = STATUS_DIVERGED
            steps[bad] = k
            u = np.where(np.isfinite(u), u, 0.0) if u.shape == (x.shape[0], 6) else np.zeros((x.shape[0], 6))
        if rec_every and k % rec_every == 0:
            r = k // rec_every
            rec_x[r] = x
            rec_u[r] = u
            rec_s[r] = controller.sliding_variable
        last = x.copy()
        before = status.copy()
        _advance_batch(pp, x, u, h, dist_tab[k], substeps, limit, status)
        newly = (status != 0) & (before == 0)
        x[newly] = last[newly]
        steps[newly] = k + 1
        if not np.any(status == 0):
            break
    final_x[:] = x
    if rec_every:
        for i in np.flatnonzero(status != 0):
            first = (steps[i] + rec_every - 1) // rec_every
            if first > 0:
                rec_x[first:, i] = rec_x[first - 1, i]
                rec_u[first:, i] = rec_u[first - 1, i]
                rec_s[first:, i] = rec_s[first - 1, i]
