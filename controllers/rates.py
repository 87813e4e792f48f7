"""The body-rate loop of a flight controller: collective thrust and body rates -> rotor commands.

The interface RotorPy ("cmd_ctbr") and PyFlyt users know: the agent (or an outer controller)
asks for a collective thrust T [N] and body angular velocities Omega_c = (p, q, r) [rad/s],
and the flight controller turns them into rotor commands:

1. **rate loop** (proportional, as the rate loop of PX4 or the Crazyflie firmware without
   its integrator): the body angular acceleration ``Omega' = k_omega (Omega_c - Omega)``, with
   ``Omega = E(eta) eta'`` the measured body rates
   (:func:`controllers.geometric.body_rates`);
2. **torques**: the rotor plant's attitude rows are those of (3), in Euler-angle rates, so
   ``Omega'`` is realised as on a rigid body: ``eta'' = E^-1 (Omega' - E' eta')`` and the
   torques are those that give ``eta''`` on the nominal model, ``tau = J (eta'' - Q_attitude)``
   (the construction of the geometric controller, :mod:`controllers.geometric`);
3. **allocation** with saturation priority (:func:`quad_env.rotors.allocate_lane`: roll/pitch,
   then thrust, then yaw), and the rotor-speed feedback of the ESC
   (:func:`controllers.cascade.speed_commands`, tau_c = :data:`SPEED_TAU`) as the experts have it.

Everything uses the controller's *nominal* vehicle and the *measured* state: the loop does
not know the episode's mass, inertia or motor lag.
"""

from __future__ import annotations

import numba

from controllers.cascade import speed_commands
from controllers.geometric import body_rates, euler_accelerations, rates_drift
from quad_env.lanes import lane
from quad_env.model import drift_lane
from quad_env.rotors import allocate_lane

jit = numba.njit(cache=True, nogil=True, error_model="numpy")

#: k_omega [1/s] of the rate loop by default: a 50 ms time constant, which stays stable at
#: 100 Hz behind the benchmark's slowest motors (tau_m = 0.08 s, with the speed feedback).
DEFAULT_RATE_GAIN = 20.0
#: tau_c [s] of the rotor-speed feedback (as the geometric controller's default).
SPEED_TAU = 0.001


@jit
def rate_loop_lane(rotor, gain, kappa, X, b, thrust, p_c, q_c, r_c, U):
    """Rotor commands U[0:4] of drone b (and the saturation flag U[4]) for the collective
    thrust ``thrust`` [N] and the body rates (p_c, q_c, r_c) [rad/s] (module docstring).

    ``rotor``: the nominal :class:`~quad_env.rotors.RotorParams`; ``gain``: k_omega [1/s];
    ``kappa``: the rotor-speed feedback gain, ``controllers.cascade.lag_gain(rotor, SPEED_TAU,
    dt)`` (the same for every drone of a call); ``X``: the (16, N) measured states. Returns the flag.
    """
    body = rotor.body
    phi, theta = X[3, b], X[4, b]
    dphi, dtheta, dpsi = X[9, b], X[10, b], X[11, b]
    om = body_rates(phi, theta, dphi, dtheta, dpsi)
    ed = rates_drift(phi, theta, dphi, dtheta, dpsi)
    eta = euler_accelerations(phi, theta, gain * (p_c - om[0]) - ed[0], gain * (q_c - om[1]) - ed[1],
                              gain * (r_c - om[2]) - ed[2])
    omega_bar = X[12, b] - X[13, b] + X[14, b] - X[15, b]
    q = drift_lane(body, b, X[6, b], X[7, b], X[8, b], dphi, dtheta, dpsi, omega_bar)
    w1, w2, w3, w4, sat = allocate_lane(rotor, b, thrust, lane(body.inertia_x, b) * (eta[0] - q[3]),
                                        lane(body.inertia_y, b) * (eta[1] - q[4]),
                                        lane(body.inertia_z, b) * (eta[2] - q[5]))
    return speed_commands(rotor, kappa, X, b, w1, w2, w3, w4, sat, U)
