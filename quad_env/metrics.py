"""Tracking metrics of a closed-loop run, batched over drones.

All metrics take the records of :class:`quad_env.simulator.SimulationResult` (or plain
arrays): times ``t`` (T,), tracking errors ``error`` (T, N, 6) and inputs ``control``
(T, N, 6) sampled at the control instants.

Definitions
-----------
settling time
    The first control instant after which ``max_j |eps_j|`` stays within ``band`` (default
    the paper's epsilon_1 = 0.01) until the end of the run, for at least ``hold`` seconds
    (default :data:`DEFAULT_HOLD` = 1 s, or the whole run if it is shorter); ``None`` (NaN in
    arrays) otherwise. The hold keeps an error that oscillates through the band from
    "settling" in the last few samples of a run. Theorem 2 claims it is below T_p for delta = 0.
tail RMSE, tail max
    ``sqrt(mean ||eps||_2^2)`` and ``max ||eps||_2`` over the tail ``t >= tail_start``
    (default: half the duration).
IAE, ITAE
    ``int ||eps||_2 dt`` and ``int t ||eps||_2 dt`` over the whole run (rectangle rule at
    the control period).
control effort
    ``int ||u||_2^2 dt`` over the whole run (rectangle rule).
chattering index
    Per channel, the total variation ``sum_k |u_{k+1} - u_k|`` over the tail divided by the
    tail's duration [unit of u per second]. A smooth input has a small index; a bang-bang
    sign term at the control rate has a large one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quad_env.checks import positive_number

DEFAULT_BAND = 0.01
#: Seconds the error must stay in the band, to the end of the run, to count as settled.
DEFAULT_HOLD = 1.0


@dataclass
class TrackingMetrics:
    """Metrics of N drones; each field is an array over drones ((N,) or (N, 6))."""

    settling_time: np.ndarray
    rmse_tail: np.ndarray
    max_error_tail: np.ndarray
    iae: np.ndarray
    itae: np.ndarray
    control_effort: np.ndarray
    chattering: np.ndarray

    def for_drone(self, i: int = 0) -> dict:
        """Plain-Python metrics of drone ``i`` (JSON-ready; ``settling_time`` may be None)."""
        st = float(self.settling_time[i])
        return {
            "settling_time": None if not np.isfinite(st) else st,
            "rmse_tail": float(self.rmse_tail[i]),
            "max_error_tail": float(self.max_error_tail[i]),
            "iae": float(self.iae[i]),
            "itae": float(self.itae[i]),
            "control_effort": float(self.control_effort[i]),
            "chattering": [float(c) for c in self.chattering[i]],
        }


def _as_batch(a, name, width: int | None = 6):
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 2:
        a = a[:, None, :]
    if a.ndim != 3 or (width is not None and a.shape[-1] != width):
        raise ValueError(f"{name} must have shape (T, {width}) or (T, N, {width}), got {np.shape(a)}")
    return a


def settled_from(t, outside, hold: float = DEFAULT_HOLD) -> np.ndarray:
    """The first instant after which ``outside`` (T, N) stays False to the end of the run, when
    that lasts at least ``hold`` seconds (or the whole run, if shorter); NaN otherwise. (N,).

    A sample at ``t[k]`` stands for the control period that starts there, so the band holds
    from ``t[k]`` to the run's end ``t[-1] + dt`` (dt the spacing of ``t``).
    """
    t = np.asarray(t, dtype=np.float64)
    outside = np.asarray(outside, dtype=bool)
    if t.size == 0:
        raise ValueError("no records to settle in (a run with record_every=0 records none)")
    dt = t[1] - t[0] if t.size > 1 else 0.0
    end = t[-1] + dt
    needed = min(hold, end - t[0]) - 1e-9 * max(dt, 1.0)  # rounding of t = k dt
    result = np.full(outside.shape[1], np.nan)
    for i in range(outside.shape[1]):
        idx = np.flatnonzero(outside[:, i])
        start = 0 if idx.size == 0 else idx[-1] + 1
        if start < t.size and end - t[start] >= needed:
            result[i] = t[start]
    return result


def settling_time(t, error, band: float = DEFAULT_BAND, hold: float = DEFAULT_HOLD) -> np.ndarray:
    """First instant after which max_j |eps_j| <= band to the end, for at least ``hold`` s
    (module docstring); NaN where never. Shape (N,)."""
    band = positive_number("band", band)
    e = _as_batch(error, "error")
    return settled_from(t, np.max(np.abs(e), axis=2) > band, hold)


def tail_mask(t, tail_start: float | None = None) -> np.ndarray:
    """Boolean mask of the tail ``t >= tail_start`` (default: half of the run)."""
    t = np.asarray(t, dtype=np.float64)
    if t.size == 0:
        raise ValueError("no records to take a tail of (a run with record_every=0 records none)")
    if tail_start is None:
        tail_start = 0.5 * (t[-1] + (t[1] - t[0] if t.size > 1 else 0.0))
    mask = t >= tail_start
    if not np.any(mask):
        raise ValueError(f"tail start {tail_start} is after the end of the run ({t[-1]:g} s)")
    return mask


def chattering_index(t, control, tail_start: float | None = None) -> np.ndarray:
    """Total variation of u per second over the tail, per channel. Shape (N, channels)."""
    t = np.asarray(t, dtype=np.float64)
    u = _as_batch(control, "control", None)
    mask = tail_mask(t, tail_start)
    ut = u[mask]
    tt = t[mask]
    if ut.shape[0] < 2:
        return np.zeros((u.shape[1], u.shape[2]))
    duration = tt[-1] - tt[0]
    return np.sum(np.abs(np.diff(ut, axis=0)), axis=0) / duration


def tracking_metrics(t, error, control, *, band: float = DEFAULT_BAND,
                     tail_start: float | None = None, hold: float = DEFAULT_HOLD) -> TrackingMetrics:
    """All metrics of the module docstring for a batch of drones."""
    t = np.asarray(t, dtype=np.float64)
    e = _as_batch(error, "error")
    u = _as_batch(control, "control", None)
    if t.ndim != 1 or t.size != e.shape[0] or u.shape[:2] != e.shape[:2]:
        raise ValueError("t, error and control must share their first (time) dimension")
    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(u))):
        raise ValueError("records contain non-finite values")
    dt = t[1] - t[0] if t.size > 1 else 1.0
    norm = np.linalg.norm(e, axis=2)  # (T, N)
    mask = tail_mask(t, tail_start)
    return TrackingMetrics(
        settling_time=settling_time(t, e, band, hold),
        rmse_tail=np.sqrt(np.mean(norm[mask] ** 2, axis=0)),
        max_error_tail=np.max(norm[mask], axis=0),
        iae=np.sum(norm, axis=0) * dt,
        itae=np.sum(t[:, None] * norm, axis=0) * dt,
        control_effort=np.sum(np.sum(u * u, axis=2), axis=0) * dt,
        chattering=chattering_index(t, u, tail_start),
    )


def result_metrics(result, *, band: float = DEFAULT_BAND, tail_start: float | None = None) -> TrackingMetrics:
    """:func:`tracking_metrics` of a :class:`~quad_env.simulator.SimulationResult`."""
    return tracking_metrics(result.t, result.error, result.control, band=band, tail_start=tail_start)


def run_summary(result, *, band: float = DEFAULT_BAND, tail_start: float | None = None, drone: int = 0) -> dict:
    """The JSON-ready summary of one drone of a run, as ``quadtrack simulate --json`` prints it.

    Keys: ``diverged``, ``status``, ``settling_time`` (None if never), ``rmse_tail``,
    ``max_error_tail``, ``iae``, ``itae``, ``control_effort``, ``chattering`` (6 values),
    ``steps``, ``position_rmse_tail`` (tail RMSE of ||(eps_x, eps_y, eps_z)||) and
    ``saturation_share`` (share of the drone's control steps whose allocation saturated a
    rotor; None on model (5)). On the rotor plant ``control_effort`` and ``chattering``
    (4 values) are those of the rotor-speed commands [rad/s]. A drone that diverged has
    every metric set to None (its records stop at the divergence, so the numbers would
    mislead); ``diverged_at`` then gives the time.
    """
    status = str(result.status[drone])
    out = {"diverged": status != "ok", "status": status, "steps": int(result.steps[drone])}
    keys = ("settling_time", "rmse_tail", "max_error_tail", "iae", "itae", "control_effort", "chattering",
            "position_rmse_tail")
    rotors = getattr(result, "dynamics", "paper") == "rotors"
    share = None
    if rotors and result.control.shape[0] > 0:
        done = max(1, min(int(result.steps[drone]), result.control.shape[0]))
        share = float(np.mean(result.control[:done, drone, 4] > 0.5))
    if status != "ok":
        out.update({k: None for k in keys})
        out["saturation_share"] = share
        out["diverged_at"] = float(result.steps[drone] * result.dt)
        return out
    control = result.control[:, drone:drone + 1, :4] if rotors else result.control[:, drone:drone + 1]
    m = tracking_metrics(result.t, result.error[:, drone:drone + 1], control, band=band, tail_start=tail_start)
    out.update(m.for_drone(0))
    out["position_rmse_tail"] = float(position_rmse_tail(result.t, result.error[:, drone:drone + 1],
                                                         tail_start)[0])
    out["saturation_share"] = share
    return out


def position_rmse_tail(t, error, tail_start: float | None = None) -> np.ndarray:
    """Tail RMSE of the position error ||(eps_x, eps_y, eps_z)||, shape (N,)."""
    e = _as_batch(error, "error")
    mask = tail_mask(t, tail_start)
    return np.sqrt(np.mean(np.sum(e[mask][:, :, :3] ** 2, axis=2), axis=0))
