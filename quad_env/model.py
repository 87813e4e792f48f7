"""The quadrotor model (5) of the paper: Q(Gamma_2), G(Gamma_1), the mixer (4), the plant.

State layout (grouped, as in Section IV): ``state = [Gamma_1; Gamma_2]`` with
``Gamma_1 = [x, y, z, phi, theta, psi]`` and ``Gamma_2 = [x', y', z', phi', theta', psi']``,
so a batch of N drones is an array of shape ``(N, 12)`` (the compiled kernels hold it
lane-major, (12, N): see :mod:`quad_env.lanes`).

Two layers:

* compiled kernels: the physics terms of (3) written once (:func:`drift_numerators`, shared by
  the controllers' model Q and the plant's right-hand side), Q, G, Omega_bar, and the lane
  kernels of the plant (:data:`PAPER_PLANT`, integrated by :mod:`quad_env.plant`);
* a batched numpy API (``drift``, ``input_gain``, ``state_derivative``, ``rk4_step``, ...)
  built on the same kernels, for users and tests.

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
The controllers flag ``|cos(phi) cos(theta)| < SINGULAR_TOLERANCE`` (status ``"singular"``
in the simulator); the numpy function :func:`inverse_input_gain` raises ``ValueError``.

References
----------
.. [1] The ARPTNSMC paper, eqs. (3)-(5) and Table II.
"""

from __future__ import annotations

import enum
import math

import numba
import numpy as np
from numba.extending import overload

from quad_env.checks import positive_number
from quad_env.lanes import lane, lane_range
from quad_env.params import PAPER_PARAMS, PlantParams, QuadrotorParams
from quad_env.plant import PlantSpec, SharedDisturbance, disturbance_stage, register_plant, rk4_work
from quad_env.plant import rk4_step as rk4_lanes
from quad_env.vecmath import cos_product, cos_product_lanes

SINGULAR_TOLERANCE = 1e-6
"""|cos(phi) cos(theta)| below which G(Gamma_1) is treated as singular."""

STATE_SIZE = 12
STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "dx", "dy", "dz", "dphi", "dtheta", "dpsi")
INPUT_NAMES = ("u1", "u2", "u3", "u4", "u5", "u6")
HALF_SQRT2 = math.sqrt(2.0) / 2.0

jit = numba.njit(cache=True, nogil=True, error_model="numpy")


# --------------------------------------------------------------------------------------
# The physics terms of (3), written once
# --------------------------------------------------------------------------------------
@jit
def drift_numerators(p, b, vx, vy, vz, dphi, dtheta, dpsi, omega_bar):
    """The terms of (3) without the inputs, before their division by m or J, for drone b.

    Returns ``(n_x, n_y, n_z, n_phi, n_theta, n_psi)`` with ``n_x = -K_dx x'``, ...,
    ``n_phi = (J_y - J_z) theta' psi' - J_r Omega_bar theta' - K_fx phi'``,
    ``n_theta = (J_z - J_x) phi' psi' + J_r Omega_bar phi'`` (its friction term is divided
    by J_y, the rest by the pitch divisor), ``n_psi = (J_x - J_y) phi' theta' - K_fz psi'``.
    Q(Gamma_2) (:func:`drift_lane`) and the plant's right-hand side (:func:`paper_derivative`)
    are both built from them. ``p`` is a :class:`~quad_env.params.PlantParams` of scalars or
    of arrays over drones (read through :func:`quad_env.lanes.lane`).
    """
    return numerators(lane(p.drag_x, b), lane(p.drag_y, b), lane(p.drag_z, b),
                      lane(p.inertia_y, b) - lane(p.inertia_z, b), lane(p.inertia_z, b) - lane(p.inertia_x, b),
                      lane(p.inertia_x, b) - lane(p.inertia_y, b), lane(p.rotor_inertia, b), lane(p.friction_x, b),
                      lane(p.friction_z, b), vx, vy, vz, dphi, dtheta, dpsi, omega_bar)


@jit
def numerators(drag_x, drag_y, drag_z, inertia_yz, inertia_zx, inertia_xy, rotor_inertia, friction_x, friction_z,
               vx, vy, vz, dphi, dtheta, dpsi, omega_bar):
    """The six terms of :func:`drift_numerators` from the coefficients themselves (inertia_yz =
    J_y - J_z, inertia_zx = J_z - J_x, inertia_xy = J_x - J_y): the one place their formulas are
    written, for parameters read from a record or from the rows of :class:`HeldRow`."""
    return (-drag_x * vx,
            -drag_y * vy,
            -drag_z * vz,
            inertia_yz * dtheta * dpsi - rotor_inertia * omega_bar * dtheta - friction_x * dphi,
            inertia_zx * dphi * dpsi + rotor_inertia * omega_bar * dphi,
            inertia_xy * dphi * dtheta - friction_z * dpsi)


@jit
def drift_lane(p, b, vx, vy, vz, dphi, dtheta, dpsi, omega_bar):
    """The six rows of Q(Gamma_2) of (5) for drone b."""
    n = drift_numerators(p, b, vx, vy, vz, dphi, dtheta, dpsi, omega_bar)
    m = lane(p.mass, b)
    return (n[0] / m,
            n[1] / m,
            n[2] / m - lane(p.gravity, b),
            n[3] / lane(p.inertia_x, b),
            n[4] / lane(p.pitch_divisor, b) - lane(p.friction_y, b) * dtheta / lane(p.inertia_y, b),
            n[5] / lane(p.inertia_z, b))


@jit
def omega_bar_lane(p, b, u3, u4, u5, u6):
    """Omega_bar = w1 - w2 + w3 - w4 from u3..u6 through the inverse mixer (4); a negative
    w_i^2 is clipped to 0."""
    lift = lane(p.lift_coefficient, b)
    thrust = u3 * (1.0 / lift)
    inv_arm = 1.0 / (HALF_SQRT2 * lane(p.arm_length, b) * lift)
    roll = u4 * inv_arm
    pitch = u5 * inv_arm
    yaw = u6 * (1.0 / lane(p.reverse_moment, b))
    w1 = 0.25 * (thrust + roll - pitch - yaw)
    w2 = 0.25 * (thrust + roll + pitch + yaw)
    w3 = 0.25 * (thrust - roll + pitch - yaw)
    w4 = 0.25 * (thrust - roll - pitch + yaw)
    return (math.sqrt(max(w1, 0.0)) - math.sqrt(max(w2, 0.0))
            + math.sqrt(max(w3, 0.0)) - math.sqrt(max(w4, 0.0)))


@jit
def input_gain_lane(p, b, tilt):
    """Diagonal of G(Gamma_1) of (5) for drone b, given tilt = cos(phi) cos(theta)."""
    m = lane(p.mass, b)
    return (1.0 / m, 1.0 / m, tilt / m, 1.0 / lane(p.inertia_x, b), 1.0 / lane(p.inertia_y, b),
            1.0 / lane(p.inertia_z, b))


# --------------------------------------------------------------------------------------
# The plant: lane kernels of model (5)
# --------------------------------------------------------------------------------------
class HeldRow(enum.IntEnum):
    """Rows of model (5)'s per-period values ``held`` (:func:`paper_hold`): Omega_bar, then, where
    the parameters differ per drone (the environments' plant), the coefficients of the
    right-hand side per drone: the differences of inertias, the reciprocals of m, J and
    the pitch divisor, and the parameters read as they are."""

    OMEGA_BAR = 0
    DRAG_X = 1
    DRAG_Y = 2
    DRAG_Z = 3
    INV_MASS = 4
    GRAVITY = 5
    INERTIA_YZ = 6  #: J_y - J_z
    ROTOR_INERTIA = 7
    FRICTION_X = 8
    INV_INERTIA_X = 9
    INERTIA_ZX = 10  #: J_z - J_x
    INV_PITCH_DIVISOR = 11
    FRICTION_Y = 12
    INV_INERTIA_Y = 13
    INERTIA_XY = 14  #: J_x - J_y
    FRICTION_Z = 15
    INV_INERTIA_Z = 16


HELD_SIZE = len(HeldRow)
"""Rows of model (5)'s ``held`` (:class:`HeldRow`)."""


def _lane_coefficients(p, held, lo, hi):
    """Per-drone parameters: the coefficients of :class:`HeldRow` into ``held``; shared
    parameters: nothing (:func:`paper_derivative` reads them from ``p``)."""


@overload(_lane_coefficients, jit_options={"cache": True})
def _lane_coefficients_impl(p, held, lo, hi):
    if not isinstance(p.types[p.fields.index("mass")], numba.types.Array):
        return lambda p, held, lo, hi: None

    def impl(p, held, lo, hi):
        r = HeldRow
        _copy_row(held[r.DRAG_X], p.drag_x, lo, hi)
        _copy_row(held[r.DRAG_Y], p.drag_y, lo, hi)
        _copy_row(held[r.DRAG_Z], p.drag_z, lo, hi)
        _reciprocal_row(held[r.INV_MASS], p.mass, lo, hi)
        _copy_row(held[r.GRAVITY], p.gravity, lo, hi)
        _difference_row(held[r.INERTIA_YZ], p.inertia_y, p.inertia_z, lo, hi)
        _copy_row(held[r.ROTOR_INERTIA], p.rotor_inertia, lo, hi)
        _copy_row(held[r.FRICTION_X], p.friction_x, lo, hi)
        _reciprocal_row(held[r.INV_INERTIA_X], p.inertia_x, lo, hi)
        _difference_row(held[r.INERTIA_ZX], p.inertia_z, p.inertia_x, lo, hi)
        _reciprocal_row(held[r.INV_PITCH_DIVISOR], p.pitch_divisor, lo, hi)
        _copy_row(held[r.FRICTION_Y], p.friction_y, lo, hi)
        _reciprocal_row(held[r.INV_INERTIA_Y], p.inertia_y, lo, hi)
        _difference_row(held[r.INERTIA_XY], p.inertia_x, p.inertia_y, lo, hi)
        _copy_row(held[r.FRICTION_Z], p.friction_z, lo, hi)
        _reciprocal_row(held[r.INV_INERTIA_Z], p.inertia_z, lo, hi)
    return impl


# one loop per coefficient row: a loop over the whole record did not vectorise
@jit
def _copy_row(out, a, lo, hi):
    for b in range(*lane_range(lo, hi)):
        out[b] = a[b]


@jit
def _reciprocal_row(out, a, lo, hi):
    for b in range(*lane_range(lo, hi)):
        out[b] = 1.0 / a[b]


@jit
def _difference_row(out, a, c, lo, hi):
    for b in range(*lane_range(lo, hi)):
        out[b] = a[b] - c[b]


@jit
def paper_hold(p, U, held, lo, hi):
    """Per control period: Omega_bar of the held command U (6, N) into held[0] and, for
    per-drone parameters, the coefficients of the right-hand side (:class:`HeldRow`)."""
    for b in range(*lane_range(lo, hi)):
        held[0, b] = omega_bar_lane(p, b, U[2, b], U[3, b], U[4, b], U[5, b])
    _lane_coefficients(p, held, lo, hi)


def _derivative_rows(p, X, U, held, delta, out, lo, hi):
    """Rows 6..11 of the right-hand side of (5) (the accelerations), lanes lo..hi, with
    cos(phi) cos(theta) in out[0]."""


@jit
def _accelerations_held(p, X, U, held, tilt, b):
    """Q + G u of (5) for drone b with per-drone parameters, from the coefficient rows of held
    (:class:`HeldRow`; ``p`` is not read), without delta: the same numbers in the same
    operations as :func:`_accelerations_shared`."""
    r = HeldRow
    dtheta = X[10, b]
    n = numerators(held[r.DRAG_X, b], held[r.DRAG_Y, b], held[r.DRAG_Z, b], held[r.INERTIA_YZ, b],
                   held[r.INERTIA_ZX, b], held[r.INERTIA_XY, b], held[r.ROTOR_INERTIA, b],
                   held[r.FRICTION_X, b], held[r.FRICTION_Z, b], X[6, b], X[7, b], X[8, b], X[9, b],
                   dtheta, X[11, b], held[r.OMEGA_BAR, b])
    inv_m = held[r.INV_MASS, b]
    return ((n[0] + U[0, b]) * inv_m, (n[1] + U[1, b]) * inv_m,
            (n[2] + tilt * U[2, b]) * inv_m - held[r.GRAVITY, b],
            (n[3] + U[3, b]) * held[r.INV_INERTIA_X, b],
            (n[4] * held[r.INV_PITCH_DIVISOR, b]
             + (-held[r.FRICTION_Y, b] * dtheta + U[4, b]) * held[r.INV_INERTIA_Y, b]),
            (n[5] + U[5, b]) * held[r.INV_INERTIA_Z, b])


@jit
def _accelerations_shared(p, X, U, held, tilt, b):
    """Q + G u of (5) for drone b (``tilt``: its cos(phi) cos(theta)), parameters read from
    ``p``, without delta."""
    dtheta = X[10, b]
    n = drift_numerators(p, b, X[6, b], X[7, b], X[8, b], X[9, b], dtheta, X[11, b], held[0, b])
    inv_m = 1.0 / lane(p.mass, b)
    return ((n[0] + U[0, b]) * inv_m, (n[1] + U[1, b]) * inv_m,
            (n[2] + tilt * U[2, b]) * inv_m - lane(p.gravity, b),
            (n[3] + U[3, b]) * (1.0 / lane(p.inertia_x, b)),
            (n[4] * (1.0 / lane(p.pitch_divisor, b))
             + (-lane(p.friction_y, b) * dtheta + U[4, b]) * (1.0 / lane(p.inertia_y, b))),
            (n[5] + U[5, b]) * (1.0 / lane(p.inertia_z, b)))


@overload(_derivative_rows, jit_options={"cache": True})
def _derivative_rows_impl(p, X, U, held, delta, out, lo, hi):
    # Per-drone parameters are read from the coefficient rows of held (the same numbers in the
    # same operations as from p): read from 16 parameter arrays, the loop needed more run-time
    # overlap checks than LLVM makes and ran one drone at a time; from held it vectorises.
    per_drone = isinstance(p.types[p.fields.index("mass")], numba.types.Array)
    accelerations = _accelerations_held if per_drone else _accelerations_shared

    if isinstance(delta, numba.types.Array):
        # each drone's delta (the environments): added in a loop of its own. Read in the loop of
        # the accelerations, its six rows were too many arrays for LLVM's overlap checks again,
        # and that loop ran one drone at a time (the plant step cost about 45 % more). t + delta is the
        # same addition either way, so the numbers are the same.
        def lane_delta(p, X, U, held, delta, out, lo, hi):
            for b in range(*lane_range(lo, hi)):
                a = accelerations(p, X, U, held, out[0, b], b)
                for j in range(6):
                    out[6 + j, b] = a[j]
            for j in range(6):
                for b in range(*lane_range(lo, hi)):
                    out[6 + j, b] = out[6 + j, b] + delta[j, b]
        return lane_delta

    def shared_delta(p, X, U, held, delta, out, lo, hi):
        for b in range(*lane_range(lo, hi)):
            a = accelerations(p, X, U, held, out[0, b], b)
            for j in range(6):
                out[6 + j, b] = a[j] + delta[j]
    return shared_delta


@jit
def paper_derivative(p, X, U, held, dsrc, q, stage, out, lo, hi):
    """Right-hand side of (5), d/dt [Gamma_1; Gamma_2] = [Gamma_2; Q + G u + delta], lanes lo..hi."""
    cos_product_lanes(X[3], X[4], out[0], lo, hi)  # cos(phi) cos(theta) first, in out[0]
    _derivative_rows(p, X, U, held, disturbance_stage(dsrc, q, stage), out, lo, hi)
    for j in range(6):
        for b in range(*lane_range(lo, hi)):
            out[j, b] = X[6 + j, b]


PAPER_PLANT = register_plant(PlantSpec(
    name="paper", record_class=PlantParams, state_names=STATE_NAMES, input_names=INPUT_NAMES, held_size=HELD_SIZE,
    hold=paper_hold, derivative=paper_derivative,
    description="model (5): the paper's fully actuated virtual-input form (six free inputs u1..u6)"))


# --------------------------------------------------------------------------------------
# Batched numpy API
# --------------------------------------------------------------------------------------
def _params(params: QuadrotorParams | None) -> PlantParams:
    return (params or PAPER_PARAMS).record()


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


@numba.njit(cache=True, error_model="numpy")
def _drift_rows(p, v, ob, out):
    for i in range(v.shape[0]):
        q = drift_lane(p, 0, v[i, 0], v[i, 1], v[i, 2], v[i, 3], v[i, 4], v[i, 5], ob[i])
        for j in range(6):
            out[i, j] = q[j]


@numba.njit(cache=True, error_model="numpy")
def _gain_rows(p, g1, out):
    for i in range(g1.shape[0]):
        g = input_gain_lane(p, 0, cos_product(g1[i, 3], g1[i, 4]))
        for j in range(6):
            out[i, j] = g[j]


def drift(velocity, omega_bar_value=0.0, params: QuadrotorParams | None = None) -> np.ndarray:
    """Q(Gamma_2) of (5), batched: velocity (N, 6) -> (N, 6)."""
    v = _batch(velocity, 6, "velocity")
    ob = np.ascontiguousarray(np.broadcast_to(np.asarray(omega_bar_value, dtype=np.float64), (v.shape[0],)))
    out = np.empty_like(v)
    _drift_rows(_params(params), v, ob, out)
    return out


def input_gain(attitude, params: QuadrotorParams | None = None) -> np.ndarray:
    """Diagonal of G(Gamma_1) of (5), batched: Gamma_1 (N, 6) -> (N, 6)."""
    g1 = _batch(attitude, 6, "Gamma_1")
    out = np.empty_like(g1)
    _gain_rows(_params(params), g1, out)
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


def _lanes(a: np.ndarray) -> np.ndarray:
    """A lane-major copy (never a view: the kernels write into it)."""
    return np.array(a.T, dtype=np.float64, order="C")


def state_derivative(state, u, params: QuadrotorParams | None = None, disturbance=None) -> np.ndarray:
    """Right-hand side of (5) for a batch: state (N, 12), u (N, 6), disturbance (N, 6) or (6,).

    Omega_bar is computed from u through the inverse mixer.
    """
    from quad_env.plant import LaneDisturbance

    x = _batch(state, 12, "state")
    n = x.shape[0]
    u = np.broadcast_to(_batch(u, 6, "u"), (n, 6))
    d = np.zeros((n, 6)) if disturbance is None else np.broadcast_to(np.asarray(disturbance, dtype=np.float64), (n, 6))
    p = _params(params)
    held = np.empty((HELD_SIZE, n))
    U = _lanes(u)
    paper_hold(p, U, held, 0, n)
    out = np.empty((12, n))
    dsrc = LaneDisturbance(np.ascontiguousarray(np.broadcast_to(d.T[None, None], (1, 3, 6, n))))
    paper_derivative(p, _lanes(x), U, held, dsrc, 0, 0, out, 0, n)
    return out.T.copy()


@numba.njit(cache=True, error_model="numpy")
def _rk4_lanes(p, X, U, held, dsrc, h, work, n):
    paper_hold(p, U, held, 0, n)
    rk4_lanes(p, X, U, held, dsrc, 0, h, work, 0, n)


def rk4_step(state, u, h: float, params: QuadrotorParams | None = None, disturbance=None) -> np.ndarray:
    """One RK4 step of length h for a batch with u held constant.

    ``disturbance`` is ``None``, an array (N, 6)/(6,) held constant over the step, or a
    callable ``t -> (6,)`` evaluated at 0, h/2 and h (time measured from the step start).
    """
    x = _batch(state, 12, "state")
    positive_number("step h", h)
    n = x.shape[0]
    u = np.broadcast_to(_batch(u, 6, "u"), (n, 6))
    if callable(disturbance):
        stages = [np.broadcast_to(np.asarray(disturbance(t), dtype=np.float64), (6,)) for t in (0.0, 0.5 * h, h)]
        table = np.ascontiguousarray(np.stack(stages)[None, None])  # (1, 1, 3, 6)
        dsrc = SharedDisturbance(table, 0)
        X = _lanes(x)
        _rk4_lanes(_params(params), X, _lanes(u), np.empty((HELD_SIZE, n)), dsrc, float(h), rk4_work(12, n), n)
        return X.T.copy()
    from quad_env.plant import LaneDisturbance

    d = np.zeros((n, 6)) if disturbance is None else np.broadcast_to(np.asarray(disturbance, dtype=np.float64), (n, 6))
    dsrc = LaneDisturbance(np.ascontiguousarray(np.broadcast_to(d.T[None, None], (1, 3, 6, n))))
    X = _lanes(x)
    _rk4_lanes(_params(params), X, _lanes(u), np.empty((HELD_SIZE, n)), dsrc, float(h), rk4_work(12, n), n)
    return X.T.copy()
