"""The quadrotor model (5) of the paper: Q(Gamma_2), G(Gamma_1), the mixer (4), RK4.

State layout (grouped, as in Section IV): ``state = [Gamma_1; Gamma_2]`` with
``Gamma_1 = [x, y, z, phi, theta, psi]`` and ``Gamma_2 = [x', y', z', phi', theta', psi']``,
so a batch of N drones is an array of shape ``(N, 12)``.

Each quantity has two forms:

* a compiled per-drone kernel (``*_into``, numba ``njit``) that the fused simulator and
  environment loops call without allocating, and
* a batched numpy-facing function (``drift``, ``input_gain``, ``state_derivative``,
  ``rk4_step``, ...) built on the same kernels, for users and tests.

Rotor speeds and Omega_bar
--------------------------
``Omega_bar = w1 - w2 + w3 - w4`` needs rotor speeds. They follow from u3..u6 through the
inverse of the mixer (4): ``w^2 = M^-1 [u3, u4, u5, u6]``. A negative ``w_i^2`` (a command
the rotors cannot produce) is clipped to zero before the square root (documented choice).
In the plant, u is held over the control period so Omega_bar is exact; a controller that
needs Omega_bar at time t uses the value of its previous command (the algebraic loop is
broken by one control step). J_r = 2.8e-5 makes the term tiny either way.

Singularity of G
----------------
``G(Gamma_1)`` contains ``cos(phi) cos(theta) / m``, singular at |phi| or |theta| = pi/2.
The kernels flag ``|cos(phi) cos(theta)| < SINGULAR_TOLERANCE`` (status
:data:`STATUS_SINGULAR` in the simulator); the numpy function :func:`inverse_input_gain`
raises ``ValueError``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from quad_env.params import (
    P_ARM,
    P_GRAVITY,
    P_JR,
    P_JX,
    P_JY,
    P_JZ,
    P_KDX,
    P_KDY,
    P_KDZ,
    P_KFX,
    P_KFY,
    P_KFZ,
    P_KL,
    P_MASS,
    P_PITCH_DIVISOR,
    P_ZETA,
    PAPER_PARAMS,
    QuadrotorParams,
)

SINGULAR_TOLERANCE = 1e-6
"""|cos(phi) cos(theta)| below which G(Gamma_1) is treated as singular."""

STATE_SIZE = 12
HALF_SQRT2 = math.sqrt(2.0) / 2.0

jit = numba.njit(cache=True, fastmath=False, nogil=True)


# --------------------------------------------------------------------------------------
# Compiled per-drone kernels
# --------------------------------------------------------------------------------------
@jit
def omega_bar_from_input(p, u):
    """Omega_bar = w1 - w2 + w3 - w4 from u3..u6 through the inverse mixer (4)."""
    thrust = u[2] / p[P_KL]
    roll = u[3] / (HALF_SQRT2 * p[P_ARM] * p[P_KL])
    pitch = u[4] / (HALF_SQRT2 * p[P_ARM] * p[P_KL])
    yaw = u[5] / p[P_ZETA]
    w1 = 0.25 * (thrust + roll - pitch - yaw)
    w2 = 0.25 * (thrust + roll + pitch + yaw)
    w3 = 0.25 * (thrust - roll + pitch - yaw)
    w4 = 0.25 * (thrust - roll - pitch + yaw)
    return (math.sqrt(max(w1, 0.0)) - math.sqrt(max(w2, 0.0))
            + math.sqrt(max(w3, 0.0)) - math.sqrt(max(w4, 0.0)))


@jit
def drift_into(p, velocity, omega_bar, out):
    """Q(Gamma_2) of (5) for one drone, written into ``out`` (6,)."""
    m = p[P_MASS]
    jx = p[P_JX]
    jy = p[P_JY]
    jz = p[P_JZ]
    jr = p[P_JR]
    dphi = velocity[3]
    dtheta = velocity[4]
    dpsi = velocity[5]
    out[0] = -p[P_KDX] * velocity[0] / m
    out[1] = -p[P_KDY] * velocity[1] / m
    out[2] = -p[P_KDZ] * velocity[2] / m - p[P_GRAVITY]
    out[3] = ((jy - jz) * dtheta * dpsi - jr * omega_bar * dtheta - p[P_KFX] * dphi) / jx
    out[4] = ((jz - jx) * dphi * dpsi + jr * omega_bar * dphi) / p[P_PITCH_DIVISOR] \
        - p[P_KFY] * dtheta / jy
    out[5] = ((jx - jy) * dphi * dtheta - p[P_KFZ] * dpsi) / jz


@jit
def input_gain_into(p, phi, theta, out):
    """Diagonal of G(Gamma_1) of (5) for one drone. Returns cos(phi) cos(theta)."""
    m = p[P_MASS]
    tilt = math.cos(phi) * math.cos(theta)
    out[0] = 1.0 / m
    out[1] = 1.0 / m
    out[2] = tilt / m
    out[3] = 1.0 / p[P_JX]
    out[4] = 1.0 / p[P_JY]
    out[5] = 1.0 / p[P_JZ]
    return tilt


@jit
def state_derivative_into(p, state, u, omega_bar, disturbance, out):
    """Right-hand side of (5) for one drone: d/dt [Gamma_1; Gamma_2]."""
    m = p[P_MASS]
    jr = p[P_JR]
    dphi = state[9]
    dtheta = state[10]
    dpsi = state[11]
    tilt = math.cos(state[3]) * math.cos(state[4])
    for j in range(6):
        out[j] = state[6 + j]
    out[6] = (-p[P_KDX] * state[6] + u[0]) / m + disturbance[0]
    out[7] = (-p[P_KDY] * state[7] + u[1]) / m + disturbance[1]
    out[8] = (-p[P_KDZ] * state[8] + tilt * u[2]) / m - p[P_GRAVITY] + disturbance[2]
    out[9] = ((p[P_JY] - p[P_JZ]) * dtheta * dpsi - jr * omega_bar * dtheta
              - p[P_KFX] * dphi + u[3]) / p[P_JX] + disturbance[3]
    out[10] = ((p[P_JZ] - p[P_JX]) * dphi * dpsi + jr * omega_bar * dphi) / p[P_PITCH_DIVISOR] \
        + (-p[P_KFY] * dtheta + u[4]) / p[P_JY] + disturbance[4]
    out[11] = ((p[P_JX] - p[P_JY]) * dphi * dtheta - p[P_KFZ] * dpsi + u[5]) / p[P_JZ] \
        + disturbance[5]


@jit
def rk4_step_into(p, state, u, omega_bar, h, d_start, d_mid, d_end, work, out):
    """One classical RK4 step of (5) with u held constant (zero-order hold).

    ``d_start``, ``d_mid``, ``d_end`` are the disturbance at t, t + h/2 and t + h.
    ``work`` is scratch of shape (5, 12); ``out`` may alias ``state``.
    """
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    state_derivative_into(p, state, u, omega_bar, d_start, k1)
    for j in range(12):
        tmp[j] = state[j] + 0.5 * h * k1[j]
    state_derivative_into(p, tmp, u, omega_bar, d_mid, k2)
    for j in range(12):
        tmp[j] = state[j] + 0.5 * h * k2[j]
    state_derivative_into(p, tmp, u, omega_bar, d_mid, k3)
    for j in range(12):
        tmp[j] = state[j] + h * k3[j]
    state_derivative_into(p, tmp, u, omega_bar, d_end, k4)
    for j in range(12):
        out[j] = state[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


# --------------------------------------------------------------------------------------
# Batched numpy API
# --------------------------------------------------------------------------------------
def _params(params: QuadrotorParams | None) -> np.ndarray:
    return (params or PAPER_PARAMS).as_array()


def _batch(array, width: int, name: str) -> np.ndarray:
    a = np.asarray(array, dtype=np.float64)
    if a.shape[-1] != width or a.ndim not in (1, 2):
        raise ValueError(f"{name} must have shape ({width},) or (N, {width}), got {a.shape}")
    return np.atleast_2d(a)


def mixer_matrix(params: QuadrotorParams | None = None) -> np.ndarray:
    """The 4x4 matrix M of (4): ``[u3, u4, u5, u6] = M [w1^2, w2^2, w3^2, w4^2]``."""
    p = params or PAPER_PARAMS
    a = p.lift_coefficient
    b = HALF_SQRT2 * p.arm_length * p.lift_coefficient
    z = p.reverse_moment
    return np.array([[a, a, a, a], [b, b, -b, -b], [-b, b, b, -b], [-z, z, -z, z]])


def rotor_speed_squares(u, params: QuadrotorParams | None = None) -> np.ndarray:
    """``w^2 = M^-1 [u3..u6]`` (inverse of (4)), shape (N, 4); may be negative."""
    u = _batch(u, 6, "u")
    return np.linalg.solve(mixer_matrix(params), u[:, 2:6].T).T


def rotor_speeds(u, params: QuadrotorParams | None = None) -> np.ndarray:
    """Rotor speeds w_i >= 0 [rad/s] from u3..u6; negative w_i^2 are clipped to zero."""
    return np.sqrt(np.maximum(rotor_speed_squares(u, params), 0.0))


def omega_bar(u, params: QuadrotorParams | None = None) -> np.ndarray:
    """Omega_bar = sum_i (-1)^(i+1) w_i of (3), shape (N,)."""
    w = rotor_speeds(u, params)
    return w[:, 0] - w[:, 1] + w[:, 2] - w[:, 3]


def drift(velocity, omega_bar_value=0.0, params: QuadrotorParams | None = None) -> np.ndarray:
    """Q(Gamma_2) of (5), batched: velocity (N, 6) -> (N, 6)."""
    v = _batch(velocity, 6, "velocity")
    ob = np.broadcast_to(np.asarray(omega_bar_value, dtype=np.float64), (v.shape[0],))
    p = _params(params)
    out = np.empty_like(v)
    for i in range(v.shape[0]):
        drift_into(p, v[i], ob[i], out[i])
    return out


def input_gain(attitude, params: QuadrotorParams | None = None) -> np.ndarray:
    """Diagonal of G(Gamma_1) of (5), batched: Gamma_1 (N, 6) -> (N, 6)."""
    g1 = _batch(attitude, 6, "Gamma_1")
    p = _params(params)
    out = np.empty_like(g1)
    for i in range(g1.shape[0]):
        input_gain_into(p, g1[i, 3], g1[i, 4], out[i])
    return out


def inverse_input_gain(attitude, params: QuadrotorParams | None = None) -> np.ndarray:
    """Diagonal of G^-1(Gamma_1); raises ``ValueError`` where |cos(phi) cos(theta)| is ~0."""
    g = input_gain(attitude, params)
    m = (params or PAPER_PARAMS).mass
    bad = np.abs(g[:, 2] * m) < SINGULAR_TOLERANCE
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"G(Gamma_1) is singular for drone {i}: |cos(phi) cos(theta)| < "
                         f"{SINGULAR_TOLERANCE} (phi or theta at +-pi/2)")
    return 1.0 / g


def state_derivative(state, u, params: QuadrotorParams | None = None, disturbance=None) -> np.ndarray:
    """Right-hand side of (5) for a batch: state (N, 12), u (N, 6), disturbance (N, 6) or (6,).

    Omega_bar is computed from u through the inverse mixer.
    """
    x = _batch(state, 12, "state")
    u = np.broadcast_to(_batch(u, 6, "u"), (x.shape[0], 6))
    d = np.zeros((x.shape[0], 6)) if disturbance is None else \
        np.broadcast_to(np.asarray(disturbance, dtype=np.float64), (x.shape[0], 6))
    p = _params(params)
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        ob = omega_bar_from_input(p, u[i])
        state_derivative_into(p, x[i], np.ascontiguousarray(u[i]), ob, np.ascontiguousarray(d[i]), out[i])
    return out


def rk4_step(state, u, h: float, params: QuadrotorParams | None = None, disturbance=None) -> np.ndarray:
    """One RK4 step of length h for a batch with u held constant.

    ``disturbance`` is ``None``, an array (N, 6)/(6,) held constant over the step, or a
    callable ``t -> (6,)`` evaluated at 0, h/2 and h (time measured from the step start).
    """
    x = _batch(state, 12, "state")
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"step h must be a finite positive number, got {h}")
    u = np.ascontiguousarray(np.broadcast_to(_batch(u, 6, "u"), (x.shape[0], 6)))
    if callable(disturbance):
        d = [np.broadcast_to(np.asarray(disturbance(t), dtype=np.float64), (6,)).copy()
             for t in (0.0, 0.5 * h, h)]
    else:
        dd = np.zeros(6) if disturbance is None else np.asarray(disturbance, dtype=np.float64)
        d = [dd, dd, dd]
    p = _params(params)
    out = np.empty_like(x)
    work = np.empty((5, 12))
    for i in range(x.shape[0]):
        di = [np.ascontiguousarray(np.broadcast_to(dk, (x.shape[0], 6))[i]) for dk in d]
        ob = omega_bar_from_input(p, u[i])
        rk4_step_into(p, x[i], u[i], ob, h, di[0], di[1], di[2], work, out[i])
    return out
