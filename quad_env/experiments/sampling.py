"""Where the sampled closed loop departs from the paper's continuous-time statements.

Theorems 1-4 are statements about the continuous-time closed loop. The simulator samples
the controller every control period dt (zero-order hold) and integrates the plant by RK4.
A sampled sliding-mode law is stable only while ``dt x (local gain)`` stays small: the
map ``s_{k+1} ~ s_k - dt (P1(s_k) + P1(v_k))`` overshoots once ``dt dP1/ds`` exceeds 1 and
diverges beyond 2. The local gain of p1 (10) grows without bound with |xi|: the dynamic
gain rho (11) rises to exp(mu pi / 2) = e^8 ~ 2981 and the ``|xi|^alpha`` term grows like
|xi|^(alpha - 1). Fig. 7's largest initial state (7000 x the base vector: position errors
of kilometres) puts s near 10^7, where a 1 ms period is ten million times too long.

This module measures that departure and shows what restores the claims:

* :func:`initial_state_study`: Fig. 7's initial states at fixed control periods
  (1 ms down to 1 us) for both readings of chi_2 = |xi'| of the TSFLS, and under a
  stability-limited (adaptive) control period;
* :func:`adaptive_run`: the adaptive scheme. The control period of each step is
  ``h_k = min(dt, kappa / L_k)``, where ``L_k`` bounds the local gain of ARPTNSMC's
  closed loop at the current state (:func:`arptnsmc_local_gain`); steps are aligned to
  the records at ``dt``. Far from the surface it takes nanosecond steps, near it the
  nominal dt: a few hundred extra steps instead of billions;
* :func:`control_period_study`: the paper's butterfly scenario at control rates from
  10 kHz down to 50 Hz (plant integrated at <= 1 ms), and the largest period at which
  ARPTNSMC still converges (:func:`largest_stable_period`);
* :func:`smallest_stable_tp`: the smallest T_p that converges at the nominal dt (the
  gain scales with 1/T_p).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numba
import numpy as np

from controllers.activations import abs_pow, dynamic_gain, p2_scalar
from quad_env.loop import control_step, loop_buffers, plant_step, status_names
from quad_env.model import PAPER_PLANT
from quad_env.plant import SharedDisturbance
from quad_env.simulator import SimulationResult

#: Divergence limit of the sampling study: the continuous-time solution from
#: Gamma_0^(4) reaches speeds near 10^7 m/s (eps' ~ -p2(eps)), beyond the simulator's
#: default limit of 10^6, so the study allows states up to 10^12.
LARGE_LIMIT = 1e12


@numba.njit(cache=True, nogil=True)
def _p1_local_gain(xi, tp, alpha, lam, mu):
    """Slope bound of the growing parts of p1 (10): d/dxi [4 lam/T_p |xi|^alpha + rho(xi) |xi|].

    The |xi|^beta and varrho sign(xi) parts are bounded near 0 and left out: they cause
    the bounded chattering of any sampled sliding mode, not the divergence.
    """
    a = abs(xi)
    rho = dynamic_gain(xi, mu)
    drho = rho * mu / ((1.0 + a) * math.sqrt(1.0 + 2.0 * a))
    return 4.0 * lam / tp * alpha * abs_pow(a, alpha - 1.0) + rho + a * drho


@numba.njit(cache=True, nogil=True)
def arptnsmc_local_gain(cp, x, ref, integral):
    """L_k: bound of the local gain of ARPTNSMC's sampled loop for one drone.

    ``max_j max(dp1(s_j) + dp1(v_j), dp2(eps_j))`` with the growing parts of p1 (10) and
    the |eps|^alpha part of p2 (12); ``h <= kappa / L`` keeps the per-step contraction of
    s, v and eps monotone. ``cp`` is the controller's ARPTNSMCParams, ``x`` (12,) the state,
    ``ref`` (18,) the reference row, ``integral`` (6,) the drone's integral of P1(s).
    """
    act = cp.activation
    worst = 0.0
    for j in range(6):
        e = x[j] - ref[j]
        s = x[6 + j] - ref[6 + j] + p2_scalar(e, act)
        v = s + integral[j]
        g = (_p1_local_gain(s, act.tp, act.alpha, act.lam, act.mu)
             + _p1_local_gain(v, act.tp, act.alpha, act.lam, act.mu))
        ge = 2.0 * act.lam / act.tp * act.alpha * abs_pow(abs(e), act.alpha - 1.0)
        worst = max(worst, g, ge)
    return worst


@numba.njit(cache=True)
def _batch_gain(cp, X, ref, integral, stopped):
    worst = 0.0
    x = np.empty(12)
    col = np.empty(6)
    for i in range(X.shape[1]):
        if not stopped[i]:
            for j in range(12):
                x[j] = X[j, i]
            for j in range(6):
                col[j] = integral[j, i]
            worst = max(worst, arptnsmc_local_gain(cp, x, ref, col))
    return worst


def adaptive_run(controller, reference="butterfly", disturbance=None, x0=None, *, duration=20.0, dt=1e-3,
                 kappa=0.2, limit=LARGE_LIMIT, min_period=1e-12) -> SimulationResult:
    """ARPTNSMC with a stability-limited control period; records every ``dt``.

    Each control step has length ``h_k = min(dt, kappa / L_k, time to the next record)``
    with ``L_k`` = :func:`arptnsmc_local_gain` (the largest over the batch), and one RK4
    step of the plant. The controller's integral state advances by its own ``h_k``.

    Parameters
    ----------
    controller : ARPTNSMC
    reference, disturbance, x0
        As for :func:`quad_env.simulator.simulate` (x0 interleaved, (12,) or (N, 12)).
    duration, dt : float
        Horizon and record spacing = the largest control period [s].
    kappa : float
        Safety factor (< 1).
    limit : float
        Divergence limit on |state|.
    min_period : float
        Floor on h_k (a run needing less stops as diverged).

    Returns
    -------
    SimulationResult
        Records at the multiples of dt; ``extras`` holds ``control_steps`` (steps taken),
        ``min_period`` (the shortest h_k) and ``fixed_steps_equivalent`` (duration /
        min_period: what a fixed period small enough for the whole run would cost).
    """
    from quad_env.disturbances import make_disturbance
    from quad_env.references import make_reference, sample_reference_table
    from quad_env.simulator import prepare_initial_states

    if getattr(controller, "name", "") != "arptnsmc" or controller.discretization != "explicit":
        raise ValueError("adaptive_run bounds the local gain of the explicit ARPTNSMC only")
    ref = make_reference(reference)
    dist = make_disturbance(disturbance)
    x = np.ascontiguousarray(prepare_initial_states(x0, ref, "interleaved"))
    n = x.shape[0]
    n_rec = int(round(duration / dt))
    times = np.arange(n_rec) * dt
    ref_table = sample_reference_table(ref, times)
    controller.reset(n)
    cst = controller.state
    cp = controller.kernel_record()
    pn = controller.nominal.record()
    from quad_env.params import PAPER_PARAMS

    pp = PAPER_PARAMS.record()
    X = np.ascontiguousarray(x.T)
    buf = loop_buffers(PAPER_PLANT, n, n_rec)
    rec_x = np.zeros((n_rec, n, 12))
    rec_u = np.zeros((n_rec, n, 6))
    rec_s = np.zeros((n_rec, n, 6))
    steps = np.full(n, n_rec, dtype=np.int64)
    taken = 0
    shortest = dt
    start = time.perf_counter()
    for k in range(n_rec):
        t = times[k]
        t_next = t + dt
        running_before = ~buf.stopped
        rec_x[k] = X.T
        first = True
        row = ref_table[k]
        while True:
            if first:
                r = row
            else:
                pos, vel, acc = ref.evaluate(np.array(t))
                r = np.ascontiguousarray(np.concatenate([pos, vel, acc]))
            gain = _batch_gain(cp, X, r, cst.integral, buf.stopped)
            h = dt if gain <= 0 else min(dt, kappa / gain)
            h = min(h, t_next - t)
            if t_next - t - h < 1e-9 * dt:  # land on the record instant
                h = t_next - t
            if h < min_period:
                buf.stopped[:] = True
                buf.code[running_before & (buf.code == 0)] = 1
                break
            shortest = min(shortest, h)
            # (a new, writable array whatever the disturbance returns: one numba type for plant_step)
            dk = np.array(np.broadcast_to(dist.values(np.array([t, t + 0.5 * h, t + h])), (3, 6)),
                          dtype=np.float64).reshape(1, 1, 3, 6)
            control_step(cp, pn, X, r, r, cst, h, buf, k, 0, n)  # the explicit law reads no next-sample rows
            if first:
                live = ~buf.stopped
                rec_u[k][live] = buf.command.T[live]
                rec_s[k][live] = buf.sliding.T[live]
            plant_step(pp, X, SharedDisturbance(dk, 0), 1, h, limit, buf, k, 0, n)
            taken += 1
            first = False
            t = t + h
            if t >= t_next - 1e-12 * dt or buf.stopped.all():
                break
        stopped = running_before & buf.stopped
        steps[stopped] = k
        if buf.stopped.all():
            for j in range(k + 1, n_rec):
                rec_x[j] = rec_x[k]
                rec_u[j] = rec_u[k]
                rec_s[j] = rec_s[k]
            break
    wall = time.perf_counter() - start
    # freeze the records of stopped drones at their last finite sample
    status = buf.code
    for i in np.flatnonzero(buf.stopped):
        k = max(int(steps[i]) - 1, 0)
        rec_x[k + 1:, i] = rec_x[k, i]
        rec_u[k + 1:, i] = rec_u[k, i]
        rec_s[k + 1:, i] = rec_s[k, i]
    return SimulationResult(
        t=times, state=rec_x, reference=ref_table, control=rec_u, sliding=rec_s, final_state=X.T.copy(),
        status=status_names(status), steps=steps, dt=dt,
        substeps=1, duration=n_rec * dt, controller=controller.describe() + ", adaptive period",
        reference_name=ref.name, disturbance=dist.describe(),
        wall_seconds=wall,
        extras={"control_steps": taken, "min_period": shortest,
                "fixed_steps_equivalent": duration / shortest})


# ---------------------------------------------------------------------------------
# Studies
# ---------------------------------------------------------------------------------
@dataclass
class SamplingRow:
    """One run of a sampling study (one drone)."""

    scheme: str
    case: str
    status: str
    stopped_at: float | None
    settling_time: float | None
    max_error_tail: float | None
    chattering: float | None
    wall_seconds: float
    control_steps: int
    extra: dict


def _row(scheme, case, result, drone, settings, tail_start=None, wall=None, steps=None, extra=None):
    from quad_env.metrics import run_summary

    summary = run_summary(result, band=settings.band, tail_start=tail_start, drone=drone)
    chat = summary["chattering"]
    status = summary["status"]
    return SamplingRow(scheme, case, status, summary.get("diverged_at"), summary["settling_time"],
                       summary["max_error_tail"], None if chat is None else float(sum(chat)),
                       float(result.wall_seconds if wall is None else wall),
                       int(result.steps[drone] if steps is None else steps), extra or {})


def initial_state_study(settings, initial_states, progress=None) -> dict:
    """Fig. 7's initial states under fixed and adaptive control periods.

    Parameters
    ----------
    settings : ReproduceSettings
    initial_states : sequence of 12-tuples (interleaved)

    Returns
    -------
    dict with ``fixed`` (list of SamplingRow; the fixed-period runs last
    ``settings.fine_duration``), ``adaptive`` (mode -> SimulationResult over the full
    duration) and ``adaptive_rows``.
    """
    from controllers import ARPTNSMC
    from quad_env.simulator import simulate

    x0 = np.asarray(initial_states, dtype=float)
    rows = []
    for mode in ("difference", "designed"):
        for dt in settings.fine_periods:
            every = max(1, int(round(1e-3 / dt)))
            res = simulate(ARPTNSMC(derivative=mode), "butterfly", None, x0, duration=settings.fine_duration,
                           dt=dt, record_every=every, divergence_limit=LARGE_LIMIT)
            for i in range(x0.shape[0]):
                rows.append(_row(f"fixed dt = {dt:g} s, χ2 by {mode}", f"Γ0^({i + 1})", res, i, settings,
                                 extra={"dt": dt, "mode": mode, "p": i + 1, "batch_wall": res.wall_seconds,
                                        "batch_size": x0.shape[0]}))
            if progress:
                progress(f"  fixed dt = {dt:g} s, {mode}: {list(res.status)} in {res.wall_seconds:.2f} s")
    adaptive = {}
    adaptive_rows = []
    for mode in ("difference", "designed"):
        res = adaptive_run(ARPTNSMC(derivative=mode), "butterfly", None, x0, duration=settings.duration,
                           dt=settings.dt, kappa=settings.adaptive_kappa)
        adaptive[mode] = res
        for i in range(x0.shape[0]):
            adaptive_rows.append(_row(f"adaptive period (κ = {settings.adaptive_kappa:g}), χ2 by {mode}",
                                      f"Γ0^({i + 1})", res, i, settings, tail_start=settings.tail,
                                      steps=res.extras["control_steps"],
                                      extra={"mode": mode, "p": i + 1, **res.extras}))
        if progress:
            progress(f"  adaptive period, {mode}: {list(res.status)}, {res.extras['control_steps']} steps, "
                     f"shortest {res.extras['min_period']:.2g} s, {res.wall_seconds:.2f} s")
    return {"fixed": rows, "adaptive": adaptive, "adaptive_rows": adaptive_rows}


def _converges(result, settings, drone=0) -> bool:
    from quad_env.metrics import run_summary

    summary = run_summary(result, band=settings.band, tail_start=settings.tail, drone=drone)
    return summary["status"] == "ok" and summary["settling_time"] is not None


def _substeps_for(dt: float) -> int:
    """RK4 substeps keeping the plant step <= 1 ms."""
    return max(1, int(math.ceil(dt / 1e-3 - 1e-9)))


def control_period_study(settings, controllers=None,
                         disturbance="none", progress=None) -> list:
    """The butterfly scenario at the control periods of ``settings.control_periods``."""
    from controllers import make_controller
    from controllers.registry import controller_names
    from quad_env.simulator import simulate

    rows = []
    for name in controllers or controller_names():
        for dt in settings.control_periods:
            sub = _substeps_for(dt)
            res = simulate(make_controller(name), "butterfly", disturbance, None, duration=settings.duration,
                           dt=dt, substeps=sub)
            rows.append(_row(name, f"dt = {dt:g} s", res, 0, settings, tail_start=settings.tail,
                             extra={"dt": dt, "substeps": sub, "rate_hz": 1.0 / dt}))
        if progress:
            progress(f"  control periods, {name}: {[r.status for r in rows[-len(settings.control_periods):]]}")
    return rows


def largest_stable_period(settings, controller="arptnsmc", low=1e-3, high=2e-2, iterations=7) -> dict:
    """Bisection (log scale) for the largest control period at which ``controller``
    still converges on the paper's butterfly scenario (delta = 0)."""
    from controllers import make_controller
    from quad_env.simulator import simulate

    def ok(dt):
        res = simulate(make_controller(controller), "butterfly", None, None, duration=settings.duration,
                       dt=dt, substeps=_substeps_for(dt))
        return _converges(res, settings)

    if not ok(low):
        return {"controller": controller, "stable": None, "unstable": low}
    if ok(high):
        return {"controller": controller, "stable": high, "unstable": None}
    for _ in range(iterations):
        mid = math.sqrt(low * high)
        if ok(mid):
            low = mid
        else:
            high = mid
    return {"controller": controller, "stable": low, "unstable": high}


def smallest_stable_tp(settings, low=0.05, high=1.0, iterations=7) -> dict:
    """Bisection (log scale) for the smallest T_p at which ARPTNSMC converges at ``settings.dt``."""
    from controllers import ARPTNSMC
    from quad_env.simulator import simulate

    def ok(tp):
        res = simulate(ARPTNSMC(tp=tp), "butterfly", None, None, duration=settings.duration, dt=settings.dt,
                       substeps=settings.substeps)
        return _converges(res, settings)

    if not ok(high):
        return {"stable": None, "unstable": high}
    if ok(low):
        return {"stable": low, "unstable": None}
    for _ in range(iterations):
        mid = math.sqrt(low * high)
        if ok(mid):
            high = mid
        else:
            low = mid
    return {"stable": high, "unstable": low}


def tp_at_fine_period(settings, tp, dt=1e-4) -> SamplingRow:
    """ARPTNSMC with a small T_p at a finer control period (does it converge there?)."""
    from controllers import ARPTNSMC
    from quad_env.simulator import simulate

    res = simulate(ARPTNSMC(tp=tp), "butterfly", None, None, duration=settings.duration, dt=dt,
                   record_every=max(1, int(round(1e-3 / dt))))
    return _row(f"T_p = {tp:g} s", f"dt = {dt:g} s", res, 0, settings, tail_start=settings.tail,
                extra={"tp": tp, "dt": dt})
