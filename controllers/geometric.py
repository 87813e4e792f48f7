"""The geometric tracking controller of Lee, Leok & McClamroch (2010) on the rotor plant.

T. Lee, M. Leok and N. H. McClamroch, "Geometric tracking control of a quadrotor UAV on
SE(3)", IEEE CDC 2010: the baseline rotor-level quadrotor papers compare against. With z up
(this package's frame; the paper's z points down) and e_x = x - x_d, e_v = x' - x_d':

    F = m (-k_x e_x - k_v e_v + x_d'' - Q_xyz),   f = F . R e3,
    b3d = F / |F|,  b1d from psi_d,  R_d = [b2d x b3d, b2d, b3d],
    e_R = 1/2 (R_d^T R - R^T R_d)^v,   e_Omega = Omega - R^T R_d Omega_d,
    M = -k_R e_R - k_Omega e_Omega + Omega x J Omega - J (Omega^ R^T R_d Omega_d - R^T R_d Omega_d'),

where Q_xyz is the drag of (3) (with g) and the gains are written per unit mass and inertia:
k_x = m kx, k_v = m kv, k_R = J kr, k_Omega = J kw (:data:`GAINS`).

Choices made here
-----------------
* b1d: the Z-Y-X attitude with yaw psi_d whose z axis is b3d (:func:`quad_env.rotors.
  attitude_from_force`), i.e. b1d is the projection of (cos psi_d, sin psi_d, 0) on the plane
  normal to b3d, Lee et al.'s construction.
* Omega_d, Omega_d': Lee et al. need the derivatives of R_d (the reference's jerk and snap).
  As in the cascade (:mod:`controllers.cascade`, which says why), phi_d, theta_d pass through
  the critically damped second-order command filter and R_d, Omega_d = E(eta_f) eta_f',
  Omega_d' = E eta_f'' + E' eta_f' come from its output eta_f = (phi_f, theta_f, psi_d).
* The plant: the rotor plant's attitude rows are those of (3), in Euler-angle rates, not
  Euler's equations. Lee's moment is realised for what it is designed to do: the angular
  acceleration Omega' = J^-1 (M - Omega x J Omega) it gives a rigid body is mapped to Euler
  angles, eta'' = E^-1 (Omega' - E' eta'), and the torques are those that give eta'' on (3)
  (u = J (eta'' - Q_attitude)). On a rigid body this is Lee's M.
* Rotor commands: the same allocation (saturation priority) and rotor-speed feedback as the
  cascade (:func:`quad_env.rotors.allocate_lane`, :func:`controllers.cascade.speed_commands`).

The controller's "sliding variable" records are (e_x, e_R).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from controllers.cascade import (
    MIN_LIFT,
    RotorController,
    check_speed_tau,
    filter_acceleration,
    filter_start,
    filter_state,
    filter_step_decay,
    lag_gain,
    speed_commands,
)
from controllers.kernels import register_control
from quad_env.checks import positive_number
from quad_env.lanes import lane_range
from quad_env.model import drift_lane
from quad_env.rotors import RotorVehicle, allocate_lane, attitude_from_force

#: Gains per vehicle preset, per unit mass (kx [1/s^2], kv [1/s]) and inertia (kr [1/s^2], kw [1/s]),
#: and the command filter's w_f [rad/s]. Crazyflie: position loop of 10 rad/s (critically
#: damped: kv^2 = 4 kx), attitude loop of 40 rad/s; paper: the pitch axis has ~14 rad/s^2 of authority at
#: T/W 2.5 (docs/ROTORS.md), so both loops are slower.
GAINS = {
    "crazyflie": {"kx": 100.0, "kv": 20.0, "kr": 1600.0, "kw": 80.0, "filter_frequency": 35.0},
    "paper": {"kx": 9.0, "kv": 6.0, "kr": 100.0, "kw": 20.0, "filter_frequency": 15.0},
}


class GeometricParams(NamedTuple):
    """The gains (per unit mass and inertia), the nominal rotor vehicle, w_f and tau_c."""

    kx: float
    kv: float
    kr: float
    kw: float
    rotor: NamedTuple
    filter_frequency: float
    speed_tau: float


class GeometricState(NamedTuple):
    attitude: NamedTuple  #: the command filter (:class:`controllers.cascade.FilterState`)
    residual: np.ndarray  #: (6, n) input: residual virtual accelerations (:data:`controllers.cascade.RESIDUAL_DOC`)
    virtual: np.ndarray   #: (6, n) output: the virtual accelerations of the step, before the residual


class Geometric(RotorController):
    """Lee, Leok & McClamroch's SE(3) controller (module docstring), rotor plant only.

    Parameters
    ----------
    vehicle : RotorVehicle
        The controller's model of the plant; :data:`GAINS` of its preset are the defaults.
    kx, kv, kr, kw : float or None
        Gains per unit mass and inertia (None: the vehicle's preset).
    filter_frequency : float or None
        w_f [rad/s] of the attitude command filter (None: the preset's).
    speed_tau : float
        tau_c [s] of the rotor-speed feedback (:func:`controllers.cascade.lag_gain`).
    """

    name = "geometric"

    def __init__(self, vehicle: RotorVehicle, kx=None, kv=None, kr=None, kw=None, filter_frequency=None,
                 speed_tau: float = 0.001):
        preset = GAINS.get(getattr(vehicle, "name", ""), GAINS["crazyflie"])
        values = {"kx": kx, "kv": kv, "kr": kr, "kw": kw, "filter_frequency": filter_frequency}
        for key, value in values.items():
            value = preset[key] if value is None else value
            setattr(self, key, positive_number(f"geometric controller gain {key}", value))
        self.speed_tau = check_speed_tau(speed_tau)
        super().__init__(vehicle)

    def record(self) -> GeometricParams:
        return GeometricParams(self.kx, self.kv, self.kr, self.kw, self.vehicle.record(), self.filter_frequency,
                               self.speed_tau)

    def initial_state(self, n: int) -> GeometricState:
        return GeometricState(filter_state(n), np.zeros((6, n)), np.zeros((6, n)))

    def describe(self) -> str:
        return (f"geometric (Lee 2010; kx={self.kx:g}, kv={self.kv:g}, kR={self.kr:g}, kOmega={self.kw:g} "
                f"per unit m, J)")


# --------------------------------------------------------------------------------------
# SO(3) helpers (Z-Y-X Euler angles; row-major 3x3 tuples)
# --------------------------------------------------------------------------------------
jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@jit
def euler_matrix(phi, theta, psi):
    """R = Rz(psi) Ry(theta) Rx(phi), row-major."""
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    sp, cp = math.sin(psi), math.cos(psi)
    return (cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf,
            sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf,
            -st, ct * sf, ct * cf)


@jit
def body_rates(phi, theta, dphi, dtheta, dpsi):
    """Omega = E(eta) eta' (body angular velocity from Euler-angle rates)."""
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    return dphi - st * dpsi, cf * dtheta + sf * ct * dpsi, -sf * dtheta + cf * ct * dpsi


@jit
def rates_drift(phi, theta, dphi, dtheta, dpsi):
    """E'(eta, eta') eta': the part of Omega' that eta'' does not give."""
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    return (-ct * dtheta * dpsi,
            -sf * dphi * dtheta + cf * ct * dphi * dpsi - sf * st * dtheta * dpsi,
            -cf * dphi * dtheta - sf * ct * dphi * dpsi - cf * st * dtheta * dpsi)


@jit
def euler_accelerations(phi, theta, w1, w2, w3):
    """eta'' = E(eta)^-1 w."""
    sf, cf = math.sin(phi), math.cos(phi)
    tt = math.tan(theta)
    a = sf * w2 + cf * w3
    return w1 + a * tt, cf * w2 - sf * w3, a / math.cos(theta)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def geometric_lanes(cp, pn, X, ref, st, dt, U, S, singular, terms, lo, hi):
    """Lane kernel of :class:`Geometric` (module docstring; see :mod:`controllers.kernels`)."""
    fs = st.attitude
    w = cp.filter_frequency
    kappa = lag_gain(cp.rotor, cp.speed_tau, dt)
    decay = math.exp(-w * dt)
    m = pn.mass
    jx, jy, jz = pn.inertia_x, pn.inertia_y, pn.inertia_z
    min_lift = MIN_LIFT * m * pn.gravity
    for b in range(*lane_range(lo, hi)):
        filter_start(fs, X, b)
        phi, theta, psi = X[3, b], X[4, b], X[5, b]
        dphi, dtheta, dpsi = X[9, b], X[10, b], X[11, b]
        singular[b] = abs(math.cos(theta)) < 1e-6
        omega_bar = X[12, b] - X[13, b] + X[14, b] - X[15, b]
        q = drift_lane(pn, b, X[6, b], X[7, b], X[8, b], dphi, dtheta, dpsi, omega_bar)
        ex0, ex1, ex2 = X[0, b] - ref[0, b], X[1, b] - ref[1, b], X[2, b] - ref[2, b]
        fx = m * (-cp.kx * ex0 - cp.kv * (X[6, b] - ref[6, b]) + ref[12, b] - q[0])
        fy = m * (-cp.kx * ex1 - cp.kv * (X[7, b] - ref[7, b]) + ref[13, b] - q[1])
        fz = m * (-cp.kx * ex2 - cp.kv * (X[8, b] - ref[8, b]) + ref[14, b] - q[2])
        st.virtual[0, b], st.virtual[1, b], st.virtual[2, b] = fx / m, fy / m, fz / m
        fx += m * st.residual[0, b]
        fy += m * st.residual[1, b]
        fz += m * st.residual[2, b]
        r = euler_matrix(phi, theta, psi)
        thrust = fx * r[2] + fy * r[5] + fz * r[8]
        phi_c, theta_c = attitude_from_force(fx, fy, max(fz, min_lift), ref[5, b])
        # the command filter: eta_f, eta_f', eta_f'' at t_k (psi from the reference)
        pf, tf = fs.value[0, b], fs.value[1, b]
        dpf, dtf = fs.rate[0, b], fs.rate[1, b]
        ddpf = filter_acceleration(pf, dpf, phi_c, w)
        ddtf = filter_acceleration(tf, dtf, theta_c, w)
        x1, v1 = filter_step_decay(pf, dpf, phi_c, w, dt, decay)
        fs.value[0, b], fs.rate[0, b], fs.command[0, b] = x1, v1, phi_c
        x1, v1 = filter_step_decay(tf, dtf, theta_c, w, dt, decay)
        fs.value[1, b], fs.rate[1, b], fs.command[1, b] = x1, v1, theta_c
        psi_d, dpsi_d, ddpsi_d = ref[5, b], ref[11, b], ref[17, b]
        rd = euler_matrix(pf, tf, psi_d)
        od = body_rates(pf, tf, dpf, dtf, dpsi_d)
        dd = rates_drift(pf, tf, dpf, dtf, dpsi_d)
        ad = body_rates(pf, tf, ddpf, ddtf, ddpsi_d)  # E(eta_f) eta_f''
        ad = (ad[0] + dd[0], ad[1] + dd[1], ad[2] + dd[2])
        # M = R_d^T R; e_R = 1/2 vee(M - M^T); R^T R_d = M^T
        mm = (rd[0] * r[0] + rd[3] * r[3] + rd[6] * r[6], rd[0] * r[1] + rd[3] * r[4] + rd[6] * r[7],
              rd[0] * r[2] + rd[3] * r[5] + rd[6] * r[8],
              rd[1] * r[0] + rd[4] * r[3] + rd[7] * r[6], rd[1] * r[1] + rd[4] * r[4] + rd[7] * r[7],
              rd[1] * r[2] + rd[4] * r[5] + rd[7] * r[8],
              rd[2] * r[0] + rd[5] * r[3] + rd[8] * r[6], rd[2] * r[1] + rd[5] * r[4] + rd[8] * r[7],
              rd[2] * r[2] + rd[5] * r[5] + rd[8] * r[8])
        er0 = 0.5 * (mm[7] - mm[5])
        er1 = 0.5 * (mm[2] - mm[6])
        er2 = 0.5 * (mm[3] - mm[1])
        # R^T R_d v = M^T v
        odb = (mm[0] * od[0] + mm[3] * od[1] + mm[6] * od[2], mm[1] * od[0] + mm[4] * od[1] + mm[7] * od[2],
               mm[2] * od[0] + mm[5] * od[1] + mm[8] * od[2])
        adb = (mm[0] * ad[0] + mm[3] * ad[1] + mm[6] * ad[2], mm[1] * ad[0] + mm[4] * ad[1] + mm[7] * ad[2],
               mm[2] * ad[0] + mm[5] * ad[1] + mm[8] * ad[2])
        om = body_rates(phi, theta, dphi, dtheta, dpsi)
        eo0, eo1, eo2 = om[0] - odb[0], om[1] - odb[1], om[2] - odb[2]
        # Omega' = J^-1 (M - Omega x J Omega) = -kr e_R - kw e_Omega - Omega x (R^T R_d Omega_d) + R^T R_d Omega_d'
        a0 = -cp.kr * er0 - cp.kw * eo0 - (om[1] * odb[2] - om[2] * odb[1]) + adb[0]
        a1 = -cp.kr * er1 - cp.kw * eo1 - (om[2] * odb[0] - om[0] * odb[2]) + adb[1]
        a2 = -cp.kr * er2 - cp.kw * eo2 - (om[0] * odb[1] - om[1] * odb[0]) + adb[2]
        ed = rates_drift(phi, theta, dphi, dtheta, dpsi)
        eta = euler_accelerations(phi, theta, a0 - ed[0], a1 - ed[1], a2 - ed[2])
        st.virtual[3, b], st.virtual[4, b], st.virtual[5, b] = eta[0] - q[3], eta[1] - q[4], eta[2] - q[5]
        w1, w2, w3, w4, sat = allocate_lane(cp.rotor, b, thrust, jx * (eta[0] - q[3] + st.residual[3, b]),
                                            jy * (eta[1] - q[4] + st.residual[4, b]),
                                            jz * (eta[2] - q[5] + st.residual[5, b]))
        speed_commands(cp.rotor, kappa, X, b, w1, w2, w3, w4, sat, U)
        S[0, b], S[1, b], S[2, b] = ex0, ex1, ex2
        S[3, b], S[4, b], S[5, b] = er0, er1, er2


register_control(GeometricParams, geometric_lanes)


def geometric_for(vehicle: RotorVehicle, **kwargs) -> Geometric:
    """The geometric controller of ``vehicle`` with the preset gains (keyword overrides)."""
    return Geometric(vehicle, **kwargs)

