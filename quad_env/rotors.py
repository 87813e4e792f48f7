"""The rotor-level plant (``dynamics="rotors"``): the rigid body of (3) driven by four rotors.

Model (5) treats u1..u6 as six free inputs. This plant is the quadrotor those inputs stand
for: the rigid body of (3) (the same drag, friction and gyroscopic terms of Table II, the same
Euler-angle rows), with four rotor speeds w1..w4 as extra states. State layout (16, N)::

    [x, y, z, phi, theta, psi, x', y', z', phi', theta', psi', w1, w2, w3, w4]

Rotors
    Each rotor follows a first-order lag towards its command clipped to [0, w_max]:
    ``w_i' = (clip(w_cmd,i, 0, w_max) - w_i) / tau_m``; with ``tau_m = 0`` the speed *is*
    the clipped command (set at the start of each control period, :func:`rotor_settle`).
Forces and torques
    The mixer (4) of the rotor speeds: ``[T, tau_x, tau_y, tau_z] = M [w1^2, ..., w4^2]``;
    the thrust T acts along the body z axis, so the x, y, z forces are exactly the paper's
    relations ``u1 = (s_phi s_psi + c_phi s_theta c_psi) T``,
    ``u2 = (-s_phi c_psi + c_phi s_theta s_psi) T`` and ``c_phi c_theta T`` (u3 = T);
    tau_x, tau_y, tau_z enter the rotation rows of (3) as u4, u5, u6 do, and
    Omega_bar = w1 - w2 + w3 - w4 comes from the rotor states.
Disturbance
    delta enters all six acceleration rows as in (5).

So with ``tau_m = 0``, no saturation and the attitude the position loop asked for, the
accelerations are those of model (5) for the same u (tests/test_rotors.py checks this to
1e-12).

The command of this plant (the loop's ``command`` lanes, (5, N)) is the four rotor-speed
commands [rad/s] and the controller's saturation flag (1.0 when its allocation had to cut the
demanded thrust or torques, :func:`allocate_lane`; the plant ignores that row).

Vehicles
--------
:func:`make_vehicle` builds a :class:`RotorVehicle` from a preset body (:data:`BODIES`):

``paper``
    Table II (:data:`quad_env.params.PAPER_PARAMS`) with its mixer constants K_l, zeta.
``crazyflie``
    The Bitcraze Crazyflie 2.x of gym-pybullet-drones' ``cf2x.urdf`` (Panerati et al., 2021):
    m = 0.027 kg, arm l = 0.0397 m, J = diag(1.4e-5, 1.4e-5, 2.17e-5) kg m^2, thrust
    coefficient kf = 3.16e-10 N/rpm^2 and torque coefficient km = 7.94e-12 N m/rpm^2, here in
    rad/s: K_l = kf (60 / 2 pi)^2 = 2.8815e-8 N/(rad/s)^2, zeta = km (60 / 2 pi)^2 =
    7.2404e-10 N m/(rad/s)^2 (hover at 1516 rad/s = 14,476 rpm, as gym-pybullet-drones'
    HOVER_RPM). Its X layout puts the torque arm at l / sqrt(2), as the mixer (4) does.
    Neither gym-pybullet-drones (rotor-speed-dependent drag) nor RotorPy (rotor drag and
    inflow terms; its Crazyflie's parasitic drag is 0) has linear body drag, friction or a
    rotor inertia: these are 0 here. For comparison, RotorPy's Crazyflie
    (``rotorpy/vehicles/crazyflie_params.py``, checked against the repository): m = 0.03 kg,
    arm 0.043 m, J = diag(1.43e-5, 1.43e-5, 2.89e-5), k_eta = 2.3e-8 N/(rad/s)^2 (20 % below
    the value here), k_m = 7.8e-10, tau_m = 0.072 s, rotor speeds up to 2500 rad/s; the
    0.072 s of the rotor-study tables is RotorPy's motor constant.

The motor time constant ``tau_m`` (default 0.02 s) and the thrust-to-weight ratio (default
2.5, which sets ``w_max`` from ``4 K_l w_max^2 = (T/W) m g``) are options of every vehicle;
``ideal=True`` gives tau_m = 0 and no saturation (``w_max = inf``), for tests.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from quad_env.checks import real_number
from quad_env.lanes import lane, lane_range
from quad_env.model import HALF_SQRT2, STATE_NAMES, drift_numerators
from quad_env.params import PAPER_PARAMS, PlantParams, QuadrotorParams
from quad_env.plant import LaneDisturbance, PlantSpec, disturbance_stage, register_plant, stage_value

jit = numba.njit(cache=True, nogil=True, error_model="numpy")

ROTOR_STATE_NAMES = STATE_NAMES + ("w1", "w2", "w3", "w4")
ROTOR_INPUT_NAMES = ("w1_cmd", "w2_cmd", "w3_cmd", "w4_cmd", "saturated")
ROTOR_STATE_SIZE = 16

_RPM_TO_RAD_S_SQ = (60.0 / (2.0 * math.pi)) ** 2  # kf [N/rpm^2] -> [N/(rad/s)^2]

CRAZYFLIE_BODY = QuadrotorParams(
    mass=0.027, arm_length=0.0397, inertia_x=1.4e-5, inertia_y=1.4e-5, inertia_z=2.17e-5,
    friction_x=0.0, friction_y=0.0, friction_z=0.0, drag_x=0.0, drag_y=0.0, drag_z=0.0,
    lift_coefficient=3.16e-10 * _RPM_TO_RAD_S_SQ, reverse_moment=7.94e-12 * _RPM_TO_RAD_S_SQ,
    rotor_inertia=0.0, gravity=9.81)

#: The preset bodies (module docstring): name -> the rigid body and mixer constants.
BODIES = {"paper": PAPER_PARAMS, "crazyflie": CRAZYFLIE_BODY}
VEHICLE_NAMES = tuple(BODIES)


class RotorParams(NamedTuple):
    """The rotor plant as its kernels read it (built by :meth:`RotorVehicle.record`)."""

    body: PlantParams  #: the rigid body of (3) and the mixer constants of (4)
    inv_tau: float     #: 1 / tau_m (0 when tau_m = 0: the speed is set to the command); or (N,) per drone
    instant: bool      #: tau_m = 0
    w_max: float       #: largest rotor speed [rad/s] (inf: no saturation)


def inverse_tau(tau: float) -> float:
    """``RotorParams.inv_tau`` of a motor time constant: 1 / tau_m, and 0 for tau_m = 0 (an
    instant motor, whose speed is set to the command)."""
    return 0.0 if tau == 0.0 else 1.0 / tau


@dataclass(frozen=True)
class RotorVehicle:
    """A quadrotor with rotors: a body (:class:`~quad_env.params.QuadrotorParams`), a motor
    time constant and a speed limit.

    Parameters
    ----------
    name : str
        The preset it was built from (``paper``, ``crazyflie``).
    body : QuadrotorParams
        Rigid body of (3) and the mixer constants K_l, zeta, l of (4).
    motor_tau : float
        tau_m [s] of the rotor lag, >= 0 (0: speed = command).
    thrust_to_weight : float
        Thrust of four rotors at w_max over the weight m g, > 1; ``inf``: no saturation.
    """

    name: str
    body: QuadrotorParams
    motor_tau: float = 0.02
    thrust_to_weight: float = 2.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "motor_tau", real_number("motor time constant tau_m", self.motor_tau,
                                                          bound="nonnegative"))
        ratio = self.thrust_to_weight
        if not (isinstance(ratio, float) and ratio == math.inf):  # (inf: rotors that never saturate)
            ratio = real_number("thrust-to-weight ratio", ratio)
        object.__setattr__(self, "thrust_to_weight", float(ratio))
        if not (ratio > 1.0):
            raise ValueError(f"thrust-to-weight ratio must be > 1 (the rotors must lift the vehicle), "
                             f"got {self.thrust_to_weight}")

    @property
    def weight(self) -> float:
        return self.body.mass * self.body.gravity

    @property
    def hover_speed(self) -> float:
        """Rotor speed of hover, sqrt(m g / (4 K_l)) [rad/s]."""
        return math.sqrt(self.weight / (4.0 * self.body.lift_coefficient))

    @property
    def w_max(self) -> float:
        """Largest rotor speed [rad/s]: 4 K_l w_max^2 = (T/W) m g (inf without saturation)."""
        if math.isinf(self.thrust_to_weight):
            return math.inf
        return math.sqrt(self.thrust_to_weight * self.weight / (4.0 * self.body.lift_coefficient))

    def record(self) -> RotorParams:
        tau = float(self.motor_tau)
        return RotorParams(self.body.record(), inverse_tau(tau), tau == 0.0, float(self.w_max))

    def authority(self) -> dict:
        """Largest angular accelerations about each axis at hover thrust [rad/s^2], and the
        largest vertical acceleration above hover [m/s^2]: the torque that keeps all four
        w_i^2 in [0, w_max^2] with T = m g, over J (roll: l/sqrt(2) K_l, yaw: zeta)."""
        b = self.body
        share = self.weight / 4.0                      # K_l w_hover^2
        top = share * self.thrust_to_weight            # K_l w_max^2
        room = min(share, top - share)                 # thrust per rotor that may move either way
        arm = HALF_SQRT2 * b.arm_length
        yaw = b.reverse_moment / b.lift_coefficient
        return {"roll": 4.0 * arm * room / b.inertia_x, "pitch": 4.0 * arm * room / b.inertia_y,
                "yaw": 4.0 * yaw * room / b.inertia_z,
                "vertical": (self.thrust_to_weight - 1.0) * b.gravity}

    def describe(self) -> str:
        tw = "no saturation" if math.isinf(self.thrust_to_weight) else f"T/W {self.thrust_to_weight:g}"
        return f"{self.name} (tau_m = {self.motor_tau:g} s, {tw})"


def make_vehicle(name: str = "crazyflie", motor_tau: float = 0.02, thrust_to_weight: float = 2.5, *,
                 ideal: bool = False, body: QuadrotorParams | None = None) -> RotorVehicle:
    """The preset vehicle ``name`` (module docstring) with its motor lag and speed limit;
    ``ideal=True``: tau_m = 0 and no saturation. ``body`` replaces the preset's body
    (model mismatch studies)."""
    key = str(name).strip().lower()
    if key not in BODIES:
        raise ValueError(f"unknown vehicle {name!r}; choose one of {', '.join(BODIES)}")
    if ideal:
        motor_tau, thrust_to_weight = 0.0, math.inf
    return RotorVehicle(key, body or BODIES[key], motor_tau, thrust_to_weight)


def with_body(vehicle: RotorVehicle, body: QuadrotorParams) -> RotorVehicle:
    """A copy of ``vehicle`` on another body (its rotors unchanged)."""
    return dataclasses.replace(vehicle, body=body)


# --------------------------------------------------------------------------------------
# Compiled helpers shared by the plant and the rotor controllers
# --------------------------------------------------------------------------------------
@jit
def body_z_axis(phi, theta, psi):
    """R(phi, theta, psi) e3 (Z-Y-X Euler angles): the direction of the thrust, the factors of
    u3 in the paper's u1, u2 relations and c_phi c_theta."""
    sphi, cphi = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    spsi, cpsi = math.sin(psi), math.cos(psi)
    return sphi * spsi + cphi * sth * cpsi, -sphi * cpsi + cphi * sth * spsi, cphi * cth


@jit
def attitude_from_force(fx, fy, fz, psi):
    """(phi, theta) that point the body z axis along the force (fx, fy, fz) at yaw psi.

    Solves ``R(phi, theta, psi) e3 = f / |f|``: rotating f by -psi gives
    ``c_phi s_theta = (fx c_psi + fy s_psi) / |f|``, ``s_phi = (fx s_psi - fy c_psi) / |f|``,
    ``c_phi c_theta = fz / |f|``, so ``phi = asin(.)``, ``theta = atan2(c_phi s_theta,
    c_phi c_theta)`` (c_phi > 0). A zero force gives a level attitude.
    """
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    if not (norm > 0.0):
        return 0.0, 0.0
    spsi, cpsi = math.sin(psi), math.cos(psi)
    sphi = (fx * spsi - fy * cpsi) / norm
    sphi = min(1.0, max(-1.0, sphi))
    return math.asin(sphi), math.atan2((fx * cpsi + fy * spsi) / norm, fz / norm)


@jit
def _room(base, d, top):
    """Largest c in [0, inf) with 0 <= base + c d <= top."""
    if d > 0.0:
        return (top - base) / d
    if d < 0.0:
        return base / (-d)
    return math.inf


@jit
def allocate_lane(p, b, thrust, tau_x, tau_y, tau_z):
    """Rotor-speed commands for the thrust and torques of drone b, saturated with priority.

    The inverse mixer (4) splits ``w_i^2`` into a collective share ``t = T / (4 K_l)``, a
    roll/pitch part d_i and a yaw part y_i. Priority, roll/pitch first, then thrust, then yaw
    (a quadrotor that keeps its attitude can recover its thrust; one that loses it cannot):

    1. roll/pitch: d is scaled by beta = min(1, w_max^2 / (max d - min d)), so that it fits
       between 0 and w_max^2 at all (its direction is kept);
    2. thrust: t is clipped to [-min d, w_max^2 - max d], the collective range that leaves
       room for d (so at full or zero thrust the torque is still produced);
    3. yaw: y is scaled by the largest alpha in [0, 1] that keeps every w_i^2 in [0, w_max^2].

    Returns ``(w1, w2, w3, w4, saturated)``: speeds [rad/s] and 1.0 when anything was cut
    (beta < 1, t moved, or alpha < 1), else 0.0.
    """
    body = p.body
    kl = lane(body.lift_coefficient, b)
    arm = HALF_SQRT2 * lane(body.arm_length, b) * kl
    top = p.w_max * p.w_max
    rx = tau_x * (0.25 / arm)
    ry = tau_y * (0.25 / arm)
    rz = tau_z * (0.25 / lane(body.reverse_moment, b))
    d1, d2, d3, d4 = rx - ry, rx + ry, -rx + ry, -rx - ry
    span = 2.0 * (abs(rx) + abs(ry))  # max d - min d
    sat = 0.0
    if span > top:
        beta = top / span
        d1, d2, d3, d4 = beta * d1, beta * d2, beta * d3, beta * d4
        sat = 1.0
    low = -min(d1, d2, d3, d4)
    high = top - max(d1, d2, d3, d4)
    t = thrust * (0.25 / kl)
    if t < low:
        t, sat = low, 1.0
    elif t > high:
        t, sat = high, 1.0
    s1, s2, s3, s4 = t + d1, t + d2, t + d3, t + d4
    alpha = min(1.0, _room(s1, -rz, top), _room(s2, rz, top), _room(s3, -rz, top), _room(s4, rz, top))
    if alpha < 1.0:
        sat = 1.0
    s1 = min(top, max(0.0, s1 - alpha * rz))
    s2 = min(top, max(0.0, s2 + alpha * rz))
    s3 = min(top, max(0.0, s3 - alpha * rz))
    s4 = min(top, max(0.0, s4 + alpha * rz))
    return math.sqrt(s1), math.sqrt(s2), math.sqrt(s3), math.sqrt(s4), sat


@jit
def mixer_lane(p, b, w1, w2, w3, w4):
    """(T, tau_x, tau_y, tau_z, Omega_bar) of the mixer (4) at rotor speeds w1..w4."""
    body = p.body
    kl = lane(body.lift_coefficient, b)
    arm = HALF_SQRT2 * lane(body.arm_length, b) * kl
    zeta = lane(body.reverse_moment, b)
    s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    return (kl * (s1 + s2 + s3 + s4), arm * (s1 + s2 - s3 - s4), arm * (-s1 + s2 + s3 - s4),
            zeta * (-s1 + s2 - s3 + s4), w1 - w2 + w3 - w4)


# --------------------------------------------------------------------------------------
# The plant's lane kernels
# --------------------------------------------------------------------------------------
@jit
def rotor_hold(p, U, held, lo, hi):
    """Per control period: the rotor commands U[0:4] clipped to [0, w_max] into held[0:4]."""
    top = p.w_max
    for i in range(4):
        for b in range(*lane_range(lo, hi)):
            c = U[i, b]
            held[i, b] = top if c > top else (c if c > 0.0 else 0.0)


@jit
def rotor_settle(p, X, held, lo, hi):
    """With tau_m = 0 the rotor speeds are the clipped commands from the start of the period."""
    if p.instant:
        for i in range(4):
            for b in range(*lane_range(lo, hi)):
                X[12 + i, b] = held[i, b]


@jit
def rotor_derivative(p, X, U, held, dsrc, q, stage, out, lo, hi):
    """Right-hand side of the rotor plant (module docstring) for drones lo..hi."""
    body = p.body
    for b in range(*lane_range(lo, hi)):  # the body z axis first, in out[0:3] (libm: scalar loop)
        e = body_z_axis(X[3, b], X[4, b], X[5, b])
        out[0, b] = e[0]
        out[1, b] = e[1]
        out[2, b] = e[2]
    delta = disturbance_stage(dsrc, q, stage)
    for b in range(*lane_range(lo, hi)):
        w1, w2, w3, w4 = X[12, b], X[13, b], X[14, b], X[15, b]
        thrust, tau_x, tau_y, tau_z, omega_bar = mixer_lane(p, b, w1, w2, w3, w4)
        dtheta = X[10, b]
        n = drift_numerators(body, b, X[6, b], X[7, b], X[8, b], X[9, b], dtheta, X[11, b], omega_bar)
        inv_m = 1.0 / lane(body.mass, b)
        out[6, b] = (n[0] + out[0, b] * thrust) * inv_m + stage_value(delta, 0, b)
        out[7, b] = (n[1] + out[1, b] * thrust) * inv_m + stage_value(delta, 1, b)
        out[8, b] = ((n[2] + out[2, b] * thrust) * inv_m - lane(body.gravity, b)
                     + stage_value(delta, 2, b))
        out[9, b] = (n[3] + tau_x) * (1.0 / lane(body.inertia_x, b)) + stage_value(delta, 3, b)
        out[10, b] = (n[4] * (1.0 / lane(body.pitch_divisor, b))
                      + (-lane(body.friction_y, b) * dtheta + tau_y) * (1.0 / lane(body.inertia_y, b))
                      + stage_value(delta, 4, b))
        out[11, b] = (n[5] + tau_z) * (1.0 / lane(body.inertia_z, b)) + stage_value(delta, 5, b)
        inv_tau = lane(p.inv_tau, b)
        out[12, b] = (held[0, b] - w1) * inv_tau
        out[13, b] = (held[1, b] - w2) * inv_tau
        out[14, b] = (held[2, b] - w3) * inv_tau
        out[15, b] = (held[3, b] - w4) * inv_tau
    for j in range(6):
        for b in range(*lane_range(lo, hi)):
            out[j, b] = X[6 + j, b]


ROTOR_PLANT = register_plant(PlantSpec(
    name="rotors", record_class=RotorParams, state_names=ROTOR_STATE_NAMES, input_names=ROTOR_INPUT_NAMES,
    held_size=4, hold=rotor_hold, derivative=rotor_derivative, settle=rotor_settle,
    description="the rigid body of (3) with four lagged, saturated rotors through the mixer (4)"))


# --------------------------------------------------------------------------------------
# numpy API (tests, users)
# --------------------------------------------------------------------------------------
def _rows(value, width: int, name: str, n: int | None = None) -> np.ndarray:
    """``value`` as float64 rows (N, width) (one row (width,) gives N = 1), or ``n`` rows by
    broadcasting; a clear ValueError otherwise (the compiled kernels behind the helpers below
    do not check their indices)."""
    a = np.atleast_2d(np.asarray(value, dtype=np.float64))
    if a.ndim != 2 or a.shape[1] != width or (n is not None and a.shape[0] not in (1, n)):
        rows = "N" if n is None else str(n)
        raise ValueError(f"{name} must have shape ({rows}, {width}) or ({width},), got {np.shape(value)}")
    return a if n is None else np.broadcast_to(a, (n, width))


def rotor_state_derivative(state, command, vehicle: RotorVehicle, disturbance=None) -> np.ndarray:
    """d/dt of the rotor plant's state (N, 16) under rotor commands (N, 4) [rad/s], after the
    period's hold and settle (with tau_m = 0 the speeds are first set to the commands);
    disturbance (N, 6) or (6,)."""
    x = _rows(state, ROTOR_STATE_SIZE, "state")
    n = x.shape[0]
    c = _rows(command, 4, "command", n)
    d = np.zeros((n, 6)) if disturbance is None else _rows(disturbance, 6, "disturbance", n)
    p = vehicle.record()
    X = np.array(x.T, order="C")
    U = np.zeros((5, n))
    U[:4] = c.T
    held = np.empty((4, n))
    rotor_hold(p, U, held, 0, n)
    rotor_settle(p, X, held, 0, n)
    out = np.empty((16, n))
    dsrc = LaneDisturbance(np.ascontiguousarray(np.broadcast_to(d.T[None, None], (1, 3, 6, n))))
    rotor_derivative(p, X, U, held, dsrc, 0, 0, out, 0, n)
    return out.T.copy()


def hover_state(state12, vehicle: RotorVehicle) -> np.ndarray:
    """(N, 16) states: the rigid-body states (N, 12) with every rotor at hover speed."""
    x = _rows(state12, 12, "state12")
    return np.concatenate([x, np.full((x.shape[0], 4), vehicle.hover_speed)], axis=1)


@numba.njit(cache=True, error_model="numpy")
def _allocate_rows(p, wrench, out):
    for i in range(wrench.shape[0]):
        r = allocate_lane(p, 0, wrench[i, 0], wrench[i, 1], wrench[i, 2], wrench[i, 3])
        for j in range(5):
            out[i, j] = r[j]


def allocate(wrench, vehicle: RotorVehicle) -> np.ndarray:
    """:func:`allocate_lane` for rows (T, tau_x, tau_y, tau_z) (N, 4): (N, 5) speeds and flag."""
    w = np.ascontiguousarray(_rows(wrench, 4, "wrench"))
    out = np.empty((w.shape[0], 5))
    _allocate_rows(vehicle.record(), w, out)
    return out
