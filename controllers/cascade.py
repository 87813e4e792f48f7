"""Cascade versions of the paper's controllers for the rotor plant (:mod:`quad_env.rotors`).

On the rotor plant only the thrust T and the torques are free; the x, y forces follow from the
attitude. The cascade turns any of the six-channel laws (ARPTNSMC explicit or implicit,
CNTSMC, FTRZNN: their own kernels, unchanged) into a rotor controller:

1. **outer loop** (channels x, y, z of the law, with the reference's x_d, y_d, z_d): the
   virtual inputs u1, u2, u3 of (5), i.e. the force ``F = (u1, u2, c_phi c_theta u3)`` the
   body should produce (u3 is divided by the current c_phi c_theta in the law);
2. **thrust and desired attitude**: ``T = F . R e3`` (the force's component along the current
   body z axis, as in Lee et al. 2010) and (phi_c, theta_c) that point the body z axis along
   F at psi_d (:func:`quad_env.rotors.attitude_from_force`; clipped to +-``max_tilt``);
3. **command filter** (below): phi_c, theta_c -> (phi_f, phi_f', phi_f''), (theta_f, ...);
4. **inner loop** (channels phi, theta, psi of the same law): the law's attitude channels
   track (phi_f, theta_f, psi_d) and give u4, u5, u6;
5. **allocation**: the inverse mixer with saturation priority
   (:func:`quad_env.rotors.allocate_lane`: roll/pitch, then thrust, then yaw);
6. **anti-windup** (conditional integration): on a step whose allocation saturated, the
   law's persistent state (its integrals) is put back to its value before the step. Without
   it the paper's laws, designed for the unbounded inputs of (5) (ARPTNSMC asks for about
   300 m/s^2 at the first step of the butterfly from the paper's initial position), wind up
   while the rotors are saturated and the vehicle tumbles.

The reference's phi_d, theta_d are *not* tracked on this plant (they follow from the position
loop); psi_d, psi_d', psi_d'' are.

The two loops are two laws (the outer one slower: :data:`OUTER_ARPTNSMC`), each run on its
channels only (:func:`controllers.kernels.control_channels`: the outer law's x, y, z, the inner
law's phi, theta, psi). The attitude command of step k drives the filter over
[t_k, t_{k+1}]; the inner law reads the filter's value, rate and acceleration at t_k and its
value and rate at t_{k+1} (the next-sample rows of the implicit discretisation), all exact for
that input. Omega_bar comes from the measured rotor speeds.

Command filter: why
-------------------
The inner loop needs phi_c, theta_c and their first two derivatives. Analytically they need
the reference's jerk and snap and the outer law's own derivatives (the fuzzy gains and p1 are
not smooth enough to differentiate twice); a differentiator of the noisy sampled command
amplifies the law's switching. A second-order command filter (Farrell, Polycarpou, Sharma &
Dong, "Command filtered backstepping", IEEE TAC 2009) gives a smooth signal with exact
derivatives: critically damped, natural frequency w_f,

    phi_f'' = -2 w_f phi_f' - w_f^2 (phi_f - phi_c),

integrated exactly over each control period with phi_c held (the closed form of the double
pole, :func:`filter_step`; stable at any w_f dt). The price is a lag of about 2 / w_f, which
the outer loop sees as a disturbance. The filter starts at the measured attitude and rates.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from controllers.compiled import CompiledController
from controllers.kernels import (
    REF_NEXT,
    REF_ROWS,
    control_channels,
    register_control,
    registered,
)
from quad_env.checks import positive_number, real_number
from quad_env.lanes import copy_lane, copy_lanes, lane_range
from quad_env.rotors import ROTOR_STATE_SIZE, RotorVehicle, allocate_lane, attitude_from_force, body_z_axis

jit = numba.njit(cache=True, nogil=True, error_model="numpy")

#: Parameters of the outer (position) law of the ARPTNSMC cascade: the paper's T_p = 2 and
#: epsilon_1 = 0.01 make p2's slope at 0 about 127 1/s, a position loop faster than any attitude
#: loop behind a command filter; T_p = 10, epsilon_1 = 0.05 give about 7 1/s (chosen on the
#: butterfly, crazyflie, 500 Hz, tau_m = 0.02 s: docs/ROTORS.md).
OUTER_ARPTNSMC = {"tp": 10.0, "eps1": 0.05}

DEFAULT_FILTER_FREQUENCY = 35.0
"""w_f [rad/s] of the command filter (lag about 2 / w_f = 57 ms)."""
DEFAULT_MAX_TILT = 1.0
"""Largest commanded roll and pitch [rad] (57 degrees)."""
MIN_LIFT = 0.2
"""The attitude command points the body z axis along (F_x, F_y, max(F_z, MIN_LIFT m g)): a
demand for a downward force (a vehicle above its reference) never turns the vehicle over."""


# --------------------------------------------------------------------------------------
# The command filter
# --------------------------------------------------------------------------------------
@jit
def filter_acceleration(x, v, r, w):
    """x'' of the critically damped filter x'' = -2 w x' - w^2 (x - r)."""
    return -2.0 * w * v - w * w * (x - r)


@jit
def filter_step(x, v, r, w, dt):
    """(x, x') after dt with r held: the exact solution ``e(t) = (e0 + (v0 + w e0) t) exp(-w t)``
    of the double pole, e = x - r."""
    return filter_step_decay(x, v, r, w, dt, math.exp(-w * dt))


@jit
def filter_step_decay(x, v, r, w, dt, decay):
    """:func:`filter_step` given ``decay = exp(-w dt)`` (computed once per call of a kernel)."""
    e0 = x - r
    c = v + w * e0
    return r + (e0 + c * dt) * decay, (v - w * c * dt) * decay


class FilterState(NamedTuple):
    """The attitude command filter of n drones (lane arrays)."""

    value: np.ndarray     #: (2, n) phi_f, theta_f
    rate: np.ndarray      #: (2, n) phi_f', theta_f'
    command: np.ndarray   #: (2, n) phi_c, theta_c of the previous step (the filter's input)
    started: np.ndarray   #: (n,) bool: initialised from the measured attitude


def filter_state(n: int) -> FilterState:
    return FilterState(np.zeros((2, n)), np.zeros((2, n)), np.zeros((2, n)), np.zeros(n, dtype=np.bool_))


@jit
def filter_start(fs, X, b):
    """Start drone b's filter at its measured roll, pitch and rates (command = value)."""
    if not fs.started[b]:
        for i in range(2):
            fs.value[i, b] = X[3 + i, b]
            fs.rate[i, b] = X[9 + i, b]
            fs.command[i, b] = X[3 + i, b]
        fs.started[b] = True


DEFAULT_SPEED_TAU = 0.001
"""tau_c [s]: the time constant the rotor-speed feedback gives the rotors (:func:`lag_gain`)."""


def check_speed_tau(value) -> float:
    return real_number("rotor-speed feedback time constant", value, bound="nonnegative")


@jit
def lag_gain(rotor, speed_tau, dt):
    """kappa of :func:`speed_commands` for the nominal rotors: ``tau_m / tau_c - 1`` (0 when
    the rotors are already that fast, or tau_c = 0), at most ``1 / a - 1`` with
    ``a = 1 - exp(-dt / tau_m)``, so the sampled speed loop never overshoots."""
    if rotor.inv_tau <= 0.0 or speed_tau <= 0.0:
        return 0.0
    a = 1.0 - math.exp(-dt * rotor.inv_tau)
    return max(0.0, min(1.0 / (rotor.inv_tau * speed_tau) - 1.0, 1.0 / a - 1.0))


@jit
def speed_commands(rotor, kappa, X, b, w1, w2, w3, w4, sat, U):
    """The rotor commands U[0:4] of drone b for the allocated speeds w1..w4, and the flag U[4].

    Rotor-speed feedback (what an ESC with speed telemetry does): ``w_cmd = w_a + kappa
    (w_a - w)`` with w the measured speed, clipped to [0, w_max]. Through the lag
    ``w' = (w_cmd - w) / tau_m`` the speed then approaches w_a with the time constant
    tau_m / (1 + kappa) (:func:`lag_gain` chooses kappa). The paper's laws switch (p1 has sign terms), and a
    switching law behind a 20 ms lag chatters between the rotor limits; the feedback shortens
    the lag it sees. Returns the flag: the allocation's, or 1.0 when a command was clipped.
    """
    top = rotor.w_max
    for i in range(4):
        wa = w1 if i == 0 else (w2 if i == 1 else (w3 if i == 2 else w4))
        c = wa + kappa * (wa - X[12 + i, b])
        if c > top:
            c, sat = top, 1.0
        elif c < 0.0:
            c, sat = 0.0, 1.0
        U[i, b] = c
    U[4, b] = sat
    return sat


# --------------------------------------------------------------------------------------
# Rotor controllers: the common part
# --------------------------------------------------------------------------------------
class RotorController(CompiledController):
    """A compiled controller of the rotor plant: state (n, 16), command (n, 5) = four rotor-speed
    commands [rad/s] and the saturation flag (:mod:`quad_env.rotors`)."""

    dynamics = "rotors"
    state_size = ROTOR_STATE_SIZE
    state_name = "state of the rotor plant"
    command_size = 5
    singular_is_error = False

    def __init__(self, vehicle: RotorVehicle):
        if not isinstance(vehicle, RotorVehicle):
            raise TypeError(f"vehicle must be a RotorVehicle, got {type(vehicle).__name__}")
        self.vehicle = vehicle
        super().__init__(vehicle.body)


RESIDUAL_DOC = """Residual input of the rotor controllers (``QuadTrackingResidual-v0`` on the rotor plant).

The state record of :class:`Cascade` and of :class:`controllers.geometric.Geometric` has two
(6, n) lanes: ``residual`` (an input, zero unless an environment writes it) and ``virtual``
(an output). The controller's *virtual accelerations* are the force it asks of the body
over the nominal mass, ``(F_x, F_y, F_z) / m`` [m/s^2], and the torques over the nominal
inertias, ``(tau_x / J_x, tau_y / J_y, tau_z / J_z)`` [rad/s^2]. ``virtual`` receives them as the
laws computed them; then ``m residual[0:3]`` is added to the force *before* the thrust and the
attitude command are derived from it, and ``J residual[3:6]`` to the torques *before* the
allocation. So a residual on x, y, z moves the position loop's demand (thrust and tilt follow),
one on phi, theta, psi the attitude loop's, and a zero residual changes nothing."""


# --------------------------------------------------------------------------------------
# The cascade
# --------------------------------------------------------------------------------------
class CascadeParams(NamedTuple):
    """The cascade as its kernel reads it: the records of the outer and inner laws, the nominal
    vehicle (mixer, w_max), w_f, the tilt limit and tau_c of the rotor-speed feedback."""

    outer: NamedTuple
    inner: NamedTuple
    rotor: NamedTuple
    filter_frequency: float
    max_tilt: float
    speed_tau: float


class CascadeState(NamedTuple):
    """Persistent state of n drones; ``ref``, ``u``, ``s`` and ``thrust`` are scratch lanes;
    ``residual`` is an input and ``virtual`` an output (:data:`RESIDUAL_DOC`)."""

    outer: NamedTuple          #: the outer law's state
    inner: NamedTuple          #: the inner law's state
    outer_before: NamedTuple   #: their values before the step (anti-windup)
    inner_before: NamedTuple
    attitude: FilterState      #: the command filter
    ref: np.ndarray            #: (REF_ROWS, n) the reference with the filtered attitude
    u: np.ndarray              #: (6, n) a law's u1..u6
    s: np.ndarray              #: (6, n) the inner law's sliding variable
    thrust: np.ndarray         #: (n,) T of the step
    residual: np.ndarray       #: (6, n) input: residual virtual accelerations (0 outside the environments)
    virtual: np.ndarray        #: (6, n) output: the laws' virtual accelerations of the step, before the residual


class Cascade(RotorController):
    """Two six-channel laws (ARPTNSMC, CNTSMC, FTRZNN) as a rotor controller (module docstring).

    Parameters
    ----------
    outer, inner : CompiledController
        The laws of the position loop (its x, y, z channels) and of the attitude loop (its
        phi, theta, psi channels), built with ``nominal=vehicle.body``; usually the same law
        with slower parameters outside (:data:`controllers.registry` builds them).
    vehicle : RotorVehicle
        The controller's model of the rotor plant (its body is the laws' nominal model).
    filter_frequency : float
        w_f [rad/s] of the attitude command filter.
    max_tilt : float
        Largest commanded |phi|, |theta| [rad], in (0, pi/2).
    speed_tau : float
        tau_c [s] the rotor-speed feedback aims at (:func:`lag_gain`); 0: the allocated
        speeds are commanded as they are.
    """

    def __init__(self, outer: CompiledController, inner: CompiledController, vehicle: RotorVehicle,
                 filter_frequency: float = DEFAULT_FILTER_FREQUENCY, max_tilt: float = DEFAULT_MAX_TILT,
                 speed_tau: float = DEFAULT_SPEED_TAU):
        for law in (outer, inner):
            if not isinstance(law, CompiledController) or isinstance(law, RotorController):
                raise TypeError("the cascade's laws must be compiled six-channel controllers (ARPTNSMC, CNTSMC, "
                                "FTRZNN)")
        positive_number("command filter frequency", filter_frequency)
        if not (0.0 < real_number("max_tilt", max_tilt) < 0.5 * math.pi):
            raise ValueError(f"max_tilt must lie in (0, pi/2), got {max_tilt}")
        self.outer, self.inner = outer, inner
        self.filter_frequency = float(filter_frequency)
        self.max_tilt = float(max_tilt)
        self.speed_tau = check_speed_tau(speed_tau)
        self.name = inner.name
        super().__init__(vehicle)

    def record(self) -> CascadeParams:
        return CascadeParams(registered(self.outer.record()), registered(self.inner.record()), self.vehicle.record(),
                             self.filter_frequency, self.max_tilt, self.speed_tau)

    def initial_state(self, n: int) -> CascadeState:
        return CascadeState(self.outer.initial_state(n), self.inner.initial_state(n), self.outer.initial_state(n),
                            self.inner.initial_state(n), filter_state(n), np.zeros((REF_ROWS, n)), np.zeros((6, n)),
                            np.zeros((6, n)), np.zeros(n), np.zeros((6, n)), np.zeros((6, n)))

    def describe(self) -> str:
        return f"cascade {self.inner.describe()} (outer {self.outer.describe()})"


@numba.njit(cache=True, nogil=True, error_model="numpy")
def cascade_lanes(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi):
    """Lane kernel of :class:`Cascade` (module docstring; see :mod:`controllers.kernels`)."""
    fs = st.attitude
    w = cp.filter_frequency
    rr = st.ref
    tilt_max = cp.max_tilt
    min_lift = MIN_LIFT * pn.mass * pn.gravity
    kappa = lag_gain(cp.rotor, cp.speed_tau, dt)
    decay = math.exp(-w * dt)
    for b in range(*lane_range(lo, hi)):
        filter_start(fs, X, b)
        omega_bar = X[12, b] - X[13, b] + X[14, b] - X[15, b]
        st.outer.omega_bar[b] = omega_bar
        st.inner.omega_bar[b] = omega_bar
    copy_lanes(st.outer_before, st.outer, lo, hi)
    copy_lanes(st.inner_before, st.inner, lo, hi)
    # 1. the outer loop: u1, u2, u3 (and S rows 0-2)
    control_channels(cp.outer, pn, X, ref, st.outer, dt, st.u, S, singular, terms, lo, hi, 0, 3)
    for r in range(REF_ROWS):
        for b in range(*lane_range(lo, hi)):
            rr[r, b] = ref[r, b]
    # 2.-3. thrust, attitude command, the filter at t_k and t_k + dt with that command
    m = pn.mass
    for b in range(*lane_range(lo, hi)):
        ez = body_z_axis(X[3, b], X[4, b], X[5, b])
        fx = st.u[0, b]
        fy = st.u[1, b]
        fz = ez[2] * st.u[2, b]
        st.virtual[0, b] = fx / m
        st.virtual[1, b] = fy / m
        st.virtual[2, b] = fz / m
        fx += m * st.residual[0, b]
        fy += m * st.residual[1, b]
        fz += m * st.residual[2, b]
        st.thrust[b] = fx * ez[0] + fy * ez[1] + fz * ez[2]
        phi_c, theta_c = attitude_from_force(fx, fy, max(fz, min_lift), ref[5, b])
        phi_c = min(tilt_max, max(-tilt_max, phi_c))
        theta_c = min(tilt_max, max(-tilt_max, theta_c))
        for i in range(2):
            c = phi_c if i == 0 else theta_c
            x, v = fs.value[i, b], fs.rate[i, b]
            x1, v1 = filter_step_decay(x, v, c, w, dt, decay)
            rr[3 + i, b] = x
            rr[9 + i, b] = v
            rr[15 + i, b] = filter_acceleration(x, v, c, w)
            rr[REF_NEXT + 3 + i, b] = x1
            rr[REF_NEXT + 9 + i, b] = v1
            fs.value[i, b] = x1
            fs.rate[i, b] = v1
            fs.command[i, b] = c
    # 4. the inner loop: u4, u5, u6
    control_channels(cp.inner, pn, X, rr, st.inner, dt, st.u, st.s, singular, terms, lo, hi, 3, 6)
    # the residual on the torques (RESIDUAL_DOC)
    for j in range(3, 6):
        inertia = pn.inertia_x if j == 3 else (pn.inertia_y if j == 4 else pn.inertia_z)
        for b in range(*lane_range(lo, hi)):
            st.virtual[j, b] = st.u[j, b] / inertia
            st.u[j, b] += inertia * st.residual[j, b]
    # 5.-6. allocation, rotor commands, anti-windup
    for b in range(*lane_range(lo, hi)):
        for j in range(3, 6):
            S[j, b] = st.s[j, b]
        w1, w2, w3, w4, sat = allocate_lane(cp.rotor, b, st.thrust[b], st.u[3, b], st.u[4, b], st.u[5, b])
        sat = speed_commands(cp.rotor, kappa, X, b, w1, w2, w3, w4, sat, U)
        if sat > 0.0:  # conditional integration: the laws' states do not advance on a saturated step
            copy_lane(st.outer, st.outer_before, b)
            copy_lane(st.inner, st.inner_before, b)


register_control(CascadeParams, cascade_lanes)
