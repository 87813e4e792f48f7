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

jit = numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")


# --------------------------------------------------------------------------------------
# Compiled per-drone kernels
# --------------------------------------------------------------------------------------
inline = numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")


@inline
def _omega_bar(p, u3, u4, u5, u6):
    """Omega_bar = w1 - w2 + w3 - w4 from u3..u6 through the inverse mixer (4); a negative
    w_i^2 is clipped to 0. Shared by the per-drone and the block kernels."""
    thrust = u3 * (1.0 / p[P_KL])
    inv_arm = 1.0 / (HALF_SQRT2 * p[P_ARM] * p[P_KL])
    roll = u4 * inv_arm
    pitch = u5 * inv_arm
    yaw = u6 * (1.0 / p[P_ZETA])
    w1 = 0.25 * (thrust + roll - pitch - yaw)
    w2 = 0.25 * (thrust + roll + pitch + yaw)
    w3 = 0.25 * (thrust - roll + pitch - yaw)
    w4 = 0.25 * (thrust - roll - pitch + yaw)
    return (math.sqrt(max(w1, 0.0)) - math.sqrt(max(w2, 0.0))
            + math.sqrt(max(w3, 0.0)) - math.sqrt(max(w4, 0.0)))


@inline
def _drift(p, vx, vy, vz, dphi, dtheta, dpsi, omega_bar):
    """The six rows of Q(Gamma_2) of (5). Shared by the per-drone and the block kernels."""
    m = p[P_MASS]
    jx = p[P_JX]
    jy = p[P_JY]
    jz = p[P_JZ]
    jr = p[P_JR]
    return (-p[P_KDX] * vx / m,
            -p[P_KDY] * vy / m,
            -p[P_KDZ] * vz / m - p[P_GRAVITY],
            ((jy - jz) * dtheta * dpsi - jr * omega_bar * dtheta - p[P_KFX] * dphi) / jx,
            ((jz - jx) * dphi * dpsi + jr * omega_bar * dphi) / p[P_PITCH_DIVISOR] - p[P_KFY] * dtheta / jy,
            ((jx - jy) * dphi * dtheta - p[P_KFZ] * dpsi) / jz)


@jit
def omega_bar_from_input(p, u):
    """Omega_bar = w1 - w2 + w3 - w4 from u3..u6 through the inverse mixer (4)."""
    return _omega_bar(p, u[2], u[3], u[4], u[5])


@jit
def drift_into(p, velocity, omega_bar, out):
    """Q(Gamma_2) of (5) for one drone, written into ``out`` (6,)."""
    q = _drift(p, velocity[0], velocity[1], velocity[2], velocity[3], velocity[4], velocity[5], omega_bar)
    for j in range(6):
        out[j] = q[j]


@jit
def input_gain_from_tilt_into(p, tilt, out):
    """Diagonal of G(Gamma_1) of (5) given tilt = cos(phi) cos(theta)."""
    m = p[P_MASS]
    out[0] = 1.0 / m
    out[1] = 1.0 / m
    out[2] = tilt / m
    out[3] = 1.0 / p[P_JX]
    out[4] = 1.0 / p[P_JY]
    out[5] = 1.0 / p[P_JZ]


@jit
def input_gain_into(p, phi, theta, out):
    """Diagonal of G(Gamma_1) of (5) for one drone. Returns cos(phi) cos(theta)."""
    tilt = math.cos(phi) * math.cos(theta)
    input_gain_from_tilt_into(p, tilt, out)
    return tilt


@jit
def state_derivative_into(p, state, u, omega_bar, disturbance, out):
    """Right-hand side of (5) for one drone: d/dt [Gamma_1; Gamma_2].

    Same operations, in the same order, as :func:`state_derivative_block`, so the
    per-drone and the block integrators give identical numbers.
    """
    inv_m = 1.0 / p[P_MASS]
    inv_jx = 1.0 / p[P_JX]
    inv_jy = 1.0 / p[P_JY]
    inv_jz = 1.0 / p[P_JZ]
    inv_pitch = 1.0 / p[P_PITCH_DIVISOR]
    jr = p[P_JR]
    dphi = state[9]
    dtheta = state[10]
    dpsi = state[11]
    tilt = math.cos(state[3]) * math.cos(state[4])
    for j in range(6):
        out[j] = state[6 + j]
    out[6] = (-p[P_KDX] * state[6] + u[0]) * inv_m + disturbance[0]
    out[7] = (-p[P_KDY] * state[7] + u[1]) * inv_m + disturbance[1]
    out[8] = (-p[P_KDZ] * state[8] + tilt * u[2]) * inv_m - p[P_GRAVITY] + disturbance[2]
    out[9] = ((p[P_JY] - p[P_JZ]) * dtheta * dpsi - jr * omega_bar * dtheta
              - p[P_KFX] * dphi + u[3]) * inv_jx + disturbance[3]
    out[10] = ((p[P_JZ] - p[P_JX]) * dphi * dpsi + jr * omega_bar * dphi) * inv_pitch \
        + (-p[P_KFY] * dtheta + u[4]) * inv_jy + disturbance[4]
    out[11] = ((p[P_JX] - p[P_JY]) * dphi * dtheta - p[P_KFZ] * dpsi + u[5]) * inv_jz + disturbance[5]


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
# Compiled block kernels: B drones stored lane-wise (structure of arrays), vectorisable
# --------------------------------------------------------------------------------------
@jit
def omega_bar_block(p, U, out):
    """Omega_bar for each lane of U (6, B), written into out (B,)."""
    for b in range(U.shape[1]):
        out[b] = _omega_bar(p, U[2, b], U[3, b], U[4, b], U[5, b])


@jit
def drift_block(p, X, omega_bar, Q):
    """Q(Gamma_2) of (5) for each lane: X (>= 12, B) states, omega_bar (B,), Q (6, B) out."""
    for b in range(X.shape[1]):
        q = _drift(p, X[6, b], X[7, b], X[8, b], X[9, b], X[10, b], X[11, b], omega_bar[b])
        for j in range(6):
            Q[j, b] = q[j]


@jit
def state_derivative_block(p, X, U, omega_bar, d, tilt, out):
    """Right-hand side of (5) for each lane: X (12, B), U (6, B), omega_bar (B,), a shared
    disturbance d (6,), scratch tilt (B,); out (12, B)."""
    n = X.shape[1]
    inv_m = 1.0 / p[P_MASS]
    inv_jx = 1.0 / p[P_JX]
    inv_jy = 1.0 / p[P_JY]
    inv_jz = 1.0 / p[P_JZ]
    inv_pitch = 1.0 / p[P_PITCH_DIVISOR]
    jr = p[P_JR]
    for b in range(n):
        tilt[b] = math.cos(X[3, b]) * math.cos(X[4, b])
    for b in range(n):
        dphi = X[9, b]
        dtheta = X[10, b]
        dpsi = X[11, b]
        ob = omega_bar[b]
        for j in range(6):
            out[j, b] = X[6 + j, b]
        out[6, b] = (-p[P_KDX] * X[6, b] + U[0, b]) * inv_m + d[0]
        out[7, b] = (-p[P_KDY] * X[7, b] + U[1, b]) * inv_m + d[1]
        out[8, b] = (-p[P_KDZ] * X[8, b] + tilt[b] * U[2, b]) * inv_m - p[P_GRAVITY] + d[2]
        out[9, b] = ((p[P_JY] - p[P_JZ]) * dtheta * dpsi - jr * ob * dtheta
                     - p[P_KFX] * dphi + U[3, b]) * inv_jx + d[3]
        out[10, b] = ((p[P_JZ] - p[P_JX]) * dphi * dpsi + jr * ob * dphi) * inv_pitch \
            + (-p[P_KFY] * dtheta + U[4, b]) * inv_jy + d[4]
        out[11, b] = ((p[P_JX] - p[P_JY]) * dphi * dtheta - p[P_KFZ] * dpsi + U[5, b]) * inv_jz + d[5]


@jit
def rk4_block(p, X, U, omega_bar, h, d_start, d_mid, d_end, work, tilt):
    """One RK4 step of (5) in place for each lane of X (12, B); work (5, 12, B), tilt (B,)."""
    n = X.shape[1]
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    state_derivative_block(p, X, U, omega_bar, d_start, tilt, k1)
    for j in range(12):
        for b in range(n):
            tmp[j, b] = X[j, b] + 0.5 * h * k1[j, b]
    state_derivative_block(p, tmp, U, omega_bar, d_mid, tilt, k2)
    for j in range(12):
        for b in range(n):
            tmp[j, b] = X[j, b] + 0.5 * h * k2[j, b]
    state_derivative_block(p, tmp, U, omega_bar, d_mid, tilt, k3)
    for j in range(12):
        for b in range(n):
            tmp[j, b] = X[j, b] + h * k3[j, b]
    state_derivative_block(p, tmp, U, omega_bar, d_end, tilt, k4)
    for j in range(12):
        for b in range(n):
            X[j, b] = X[j, b] + h / 6.0 * (k1[j, b] + 2.0 * k2[j, b] + 2.0 * k3[j, b] + k4[j, b])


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
