"""The rotor-level plant (quad_env.rotors), the cascades (controllers.cascade) and the geometric
controller (controllers.geometric)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.cascade import filter_acceleration, filter_step
from controllers.geometric import body_rates, euler_accelerations, euler_matrix, rates_drift
from controllers.registry import make_controller
from quad_env import model
from quad_env.metrics import run_summary
from quad_env.plant import LaneDisturbance, advance, rk4_work
from quad_env.rotors import (
    allocate,
    attitude_from_force,
    body_z_axis,
    hover_state,
    make_vehicle,
    mixer_lane,
    rotor_state_derivative,
)
from quad_env.simulator import simulate

#: The paper's butterfly initial position with a level attitude (grouped: Gamma_1, Gamma_2).
LEVEL_X0 = np.array([-0.4, -0.5, 0.3, 0.0, 0.0, 0.4, 0, 0, 0, 0, 0, 0])


def _wrench(vehicle, w):
    r = mixer_lane(vehicle.record(), 0, *w)
    return np.array(r[:4])


# --------------------------------------------------------------------------------------
# The plant
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["paper", "crazyflie"])
def test_ideal_actuators_give_model_5(name):
    """tau_m = 0, no saturation, u1 and u2 those of the attitude: the accelerations of (5)."""
    vehicle = make_vehicle(name, ideal=True)
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = np.concatenate([rng.normal(size=3), rng.uniform(-1.2, 1.2, 2), rng.normal(size=1), rng.normal(size=6)])
        w = vehicle.hover_speed * rng.uniform(0.5, 1.5, 4)
        thrust, tx, ty, tz = _wrench(vehicle, w)
        ez = body_z_axis(x[3], x[4], x[5])
        u = np.array([ez[0] * thrust, ez[1] * thrust, thrust, tx, ty, tz])
        d = rng.normal(size=6)
        expected = model.state_derivative(x, u, vehicle.body, d)[0]
        got = rotor_state_derivative(np.concatenate([x, np.zeros(4)]), w, vehicle, d)[0]
        np.testing.assert_allclose(got[:12], expected, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(got[12:], 0.0)  # the speeds are the commands at once


def test_rotor_lag_and_clip():
    vehicle = make_vehicle("crazyflie", motor_tau=0.02, thrust_to_weight=2.5)
    top = vehicle.w_max
    w = np.array([1000.0, 1500.0, 2000.0, 500.0])
    command = np.array([1200.0, 3 * top, -50.0, 500.0])
    x = np.concatenate([np.zeros(12), w])
    dw = rotor_state_derivative(x, command, vehicle)[0, 12:]
    np.testing.assert_allclose(dw, (np.clip(command, 0.0, top) - w) / 0.02, rtol=1e-14)
    # one control period through the integrator: the exact first-order response, to RK4's accuracy
    p = vehicle.record()
    X = np.ascontiguousarray(x[:, None])
    U = np.zeros((5, 1))
    U[:4, 0] = command
    dt, n_sub = 0.01, 10
    dsrc = LaneDisturbance(np.zeros((n_sub, 3, 6, 1)))
    advance(p, X, U, np.zeros((4, 1)), dsrc, n_sub, dt / n_sub, rk4_work(16, 1), 0, 1)
    target = np.clip(command, 0.0, top)
    np.testing.assert_allclose(X[12:, 0], target + (w - target) * math.exp(-dt / 0.02), rtol=1e-7)
    # tau_m = 0: the speeds are the clipped commands from the start of the period
    ideal = make_vehicle("crazyflie", motor_tau=0.0)
    X = np.ascontiguousarray(x[:, None])
    advance(ideal.record(), X, U, np.zeros((4, 1)), dsrc, n_sub, dt / n_sub, rk4_work(16, 1), 0, 1)
    np.testing.assert_array_equal(X[12:, 0], np.clip(command, 0.0, ideal.w_max))


def test_vehicle_presets():
    cf = make_vehicle("crazyflie")
    assert cf.body.mass == 0.027 and cf.body.arm_length == 0.0397
    assert cf.body.lift_coefficient == pytest.approx(3.16e-10 * (60 / (2 * math.pi)) ** 2)
    assert cf.hover_speed * 60 / (2 * math.pi) == pytest.approx(14476, rel=1e-3)  # gym-pybullet-drones' HOVER_RPM
    assert 4 * cf.body.lift_coefficient * cf.w_max ** 2 == pytest.approx(2.5 * cf.weight)
    paper = make_vehicle("paper", thrust_to_weight=2.5)
    assert paper.authority()["pitch"] == pytest.approx(14.43, rel=1e-3)
    assert make_vehicle("paper", ideal=True).w_max == math.inf
    with pytest.raises(ValueError):
        make_vehicle("crazyflie", thrust_to_weight=0.9)
    with pytest.raises(ValueError):
        make_vehicle("bebop")


# --------------------------------------------------------------------------------------
# Allocation
# --------------------------------------------------------------------------------------
def test_allocation_inverts_the_mixer_when_it_fits():
    vehicle = make_vehicle("crazyflie")
    wrench = np.array([[vehicle.weight, 1e-4, -2e-4, 3e-5], [1.5 * vehicle.weight, -5e-4, 1e-4, -1e-4]])
    out = allocate(wrench, vehicle)
    assert np.all(out[:, 4] == 0.0)
    for row, w in zip(wrench, out):
        np.testing.assert_allclose(_wrench(vehicle, w[:4]), row, rtol=1e-12, atol=1e-15)


def test_allocation_priority():
    vehicle = make_vehicle("crazyflie")
    top = vehicle.w_max
    # too much thrust: the roll/pitch torque is kept, the thrust is cut
    wrench = np.array([4.0 * vehicle.weight, 2e-3, -1e-3, 0.0])
    w = allocate(wrench, vehicle)[0]
    assert w[4] == 1.0 and np.all(w[:4] <= top + 1e-9)
    got = _wrench(vehicle, w[:4])
    np.testing.assert_allclose(got[1:3], wrench[1:3], rtol=1e-10)
    assert got[0] < wrench[0]
    # too much yaw: thrust and roll/pitch kept exactly, yaw scaled down (same sign)
    wrench = np.array([vehicle.weight, 1e-3, 0.0, 1e-2])
    w = allocate(wrench, vehicle)[0]
    got = _wrench(vehicle, w[:4])
    assert w[4] == 1.0
    np.testing.assert_allclose(got[:3], wrench[:3], rtol=1e-10, atol=1e-15)
    assert 0.0 < got[3] < wrench[3]
    # too much roll: scaled with its direction kept
    wrench = np.array([vehicle.weight, 1.0, 0.5, 0.0])
    w = allocate(wrench, vehicle)[0]
    got = _wrench(vehicle, w[:4])
    assert w[4] == 1.0 and got[1] / got[2] == pytest.approx(2.0)
    assert np.all(w[:4] >= 0.0) and np.all(w[:4] <= top * (1 + 1e-12))


@settings(max_examples=200, deadline=None)
@given(st.floats(-1.0, 3.0), st.floats(-3e-2, 3e-2), st.floats(-3e-2, 3e-2), st.floats(-3e-3, 3e-3))
def test_allocation_bounds_property(thrust_share, tx, ty, tz):
    vehicle = make_vehicle("crazyflie")
    w = allocate([thrust_share * vehicle.weight, tx, ty, tz], vehicle)[0]
    assert np.all(np.isfinite(w))
    assert np.all(w[:4] >= 0.0) and np.all(w[:4] <= vehicle.w_max * (1 + 1e-12))
    if w[4] == 0.0:
        np.testing.assert_allclose(_wrench(vehicle, w[:4]), [thrust_share * vehicle.weight, tx, ty, tz],
                                   rtol=1e-9, atol=1e-12)


# --------------------------------------------------------------------------------------
# Attitude extraction, the command filter and the kinematics, against finite differences
# --------------------------------------------------------------------------------------
def test_attitude_from_force_inverts_the_body_axis():
    rng = np.random.default_rng(5)
    for _ in range(200):
        phi, theta, psi = rng.uniform(-1.4, 1.4), rng.uniform(-1.4, 1.4), rng.uniform(-3, 3)
        thrust = rng.uniform(0.1, 10.0)
        f = thrust * np.array(body_z_axis(phi, theta, psi))
        got = attitude_from_force(f[0], f[1], f[2], psi)
        np.testing.assert_allclose(got, (phi, theta), atol=1e-12)
    assert attitude_from_force(0.0, 0.0, 0.0, 0.3) == (0.0, 0.0)
    # the third column of R is the body z axis
    r = euler_matrix(0.3, -0.2, 1.1)
    np.testing.assert_allclose((r[2], r[5], r[8]), body_z_axis(0.3, -0.2, 1.1), rtol=1e-15)


def test_command_filter_derivatives():
    w, c = 35.0, 0.4
    x, v = -0.1, 2.0
    h = 1e-6
    x1, v1 = filter_step(x, v, c, w, h)
    x0, v0 = filter_step(x, v, c, w, -h)  # the closed form runs backwards too: central differences
    assert (x1 - x0) / (2 * h) == pytest.approx(v, rel=1e-7)
    assert (v1 - v0) / (2 * h) == pytest.approx(filter_acceleration(x, v, c, w), rel=1e-6)
    # exact over any step: two halves are one whole
    xa, va = filter_step(x, v, c, w, 0.01)
    xb, vb = filter_step(*filter_step(x, v, c, w, 0.005), c, w, 0.005)
    assert xa == pytest.approx(xb, abs=1e-14) and va == pytest.approx(vb, abs=1e-12)
    # and a long step ends at the command (stable at any w dt)
    assert filter_step(x, v, c, w, 10.0)[0] == pytest.approx(c, abs=1e-12)


def test_body_rates_derivative_against_finite_differences():
    def eta(t):
        return np.array([0.3 + 0.5 * t + 0.2 * t * t, -0.2 + 0.4 * t - 0.3 * t * t, 0.1 - 0.7 * t + 0.1 * t * t])

    def deta(t):
        return np.array([0.5 + 0.4 * t, 0.4 - 0.6 * t, -0.7 + 0.2 * t])

    dd = np.array([0.4, -0.6, 0.2])
    t, h = 0.3, 1e-6
    e, de = eta(t), deta(t)
    omega = lambda s: np.array(body_rates(*eta(s)[:2], *deta(s)))  # noqa: E731
    numeric = (omega(t + h) - omega(t - h)) / (2 * h)
    analytic = np.array(body_rates(e[0], e[1], *dd)) + np.array(rates_drift(e[0], e[1], *de))
    np.testing.assert_allclose(numeric, analytic, rtol=1e-7, atol=1e-8)
    # E^-1 inverts E
    back = euler_accelerations(e[0], e[1], *body_rates(e[0], e[1], *dd))
    np.testing.assert_allclose(back, dd, atol=1e-13)


# --------------------------------------------------------------------------------------
# Closed loops
# --------------------------------------------------------------------------------------
def _run(name, vehicle, reference="butterfly", x0=LEVEL_X0, duration=20.0, dt=0.002, disturbance=0, **kwargs):
    controller = make_controller(name, dynamics="rotors", vehicle=vehicle, **kwargs)
    return simulate(controller, reference, disturbance, x0=x0, x0_order="grouped", duration=duration, dt=dt,
                    plant=vehicle)


def test_geometric_hover_and_circle():
    vehicle = make_vehicle("crazyflie")
    r = _run("geometric", vehicle, "hover", x0=np.array([0.3, -0.2, 0.1, 0, 0, 0.1, 0, 0, 0, 0, 0, 0]), duration=4)
    s = run_summary(r)
    assert s["status"] == "ok" and s["position_rmse_tail"] < 1e-5
    np.testing.assert_allclose(r.final_state[0, 12:], vehicle.hover_speed, rtol=1e-6)
    r = _run("geometric", vehicle, "circle", x0=np.zeros(12), duration=10)
    s = run_summary(r)
    assert s["status"] == "ok" and s["position_rmse_tail"] < 1e-3
    assert not r.saturated[r.t >= 1.0].any()


@pytest.mark.parametrize("name,options", [("arptnsmc", {"discretization": "implicit"}), ("geometric", {})])
def test_butterfly_crazyflie_500hz(name, options):
    """The issue's scenario: butterfly, crazyflie, 500 Hz, tau_m = 0.02 s, T/W 2.5, delta = 0,
    the paper's initial position with a level attitude."""
    vehicle = make_vehicle("crazyflie", motor_tau=0.02, thrust_to_weight=2.5)
    r = _run(name, vehicle, **options)
    s = run_summary(r)
    assert s["status"] == "ok"
    assert s["position_rmse_tail"] <= 0.01
    assert not r.saturated[r.t >= 1.0].any()
    assert np.all(r.rotor_speeds <= vehicle.w_max * (1 + 1e-12)) and np.all(r.rotor_speeds >= 0.0)


def test_plants_and_controllers_must_match():
    vehicle = make_vehicle("crazyflie")
    with pytest.raises(ValueError, match="rotors"):
        make_controller("geometric")
    with pytest.raises(ValueError, match="rotor controller"):
        simulate(make_controller("arptnsmc"), "hover", 0, duration=0.01, plant=vehicle)
    with pytest.raises(ValueError, match="rotor plant"):
        simulate(make_controller("geometric", dynamics="rotors", vehicle=vehicle), "hover", 0, duration=0.01,
                 plant=vehicle.body)


# --------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------
def test_cli_geometric_on_paper_is_a_user_error(capsys):
    from quad_env.cli import main

    assert main(["simulate", "--controller", "geometric"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "rotors" in err
    assert main(["simulate", "--motor-tau", "0.01"]) == 2
    assert "--dynamics rotors" in capsys.readouterr().err


def test_cli_rotor_json(capsys):
    from quad_env.cli import main

    rc = main(["simulate", "--dynamics", "rotors", "--controller", "geometric", "--trajectory", "hover",
               "--duration", "2", "--dt", "0.002", "--thrust-to-weight", "3", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["dynamics"] == "rotors" and out["vehicle"] == "crazyflie" and out["thrust_to_weight"] == 3.0
    assert out["position_rmse_tail"] < 1e-3 and 0.0 <= out["saturation_share"] <= 1.0
    assert len(out["chattering"]) == 4


@pytest.mark.parametrize("call, message", [
    (lambda v: rotor_state_derivative(np.zeros((2, 12)), np.zeros(4), v), r"^state must have shape \(N, 16\)"),
    (lambda v: rotor_state_derivative(np.zeros((2, 20)), np.zeros(4), v), r"^state must have shape \(N, 16\)"),
    (lambda v: rotor_state_derivative(np.zeros((2, 16)), np.zeros((3, 4)), v), r"^command must have shape \(2, 4\)"),
    (lambda v: rotor_state_derivative(np.zeros((2, 16)), np.zeros(4), v, np.zeros(5)), "^disturbance must"),
    (lambda v: hover_state(np.zeros((2, 16)), v), r"^state12 must have shape \(N, 12\)"),
    (lambda v: allocate(np.zeros((2, 3)), v), r"^wrench must have shape \(N, 4\)"),
])
def test_the_numpy_helpers_refuse_arrays_of_the_wrong_shape(call, message):
    """Their compiled kernels do not check indices: a (2, 12) state read past its rows (a
    segmentation fault with the ideal vehicle), a (2, 3) wrench past its columns."""
    with pytest.raises(ValueError, match=message):
        call(make_vehicle(ideal=True))


def test_the_registry_takes_a_vehicle_or_its_name_on_the_rotor_plant():
    by_name = make_controller("cntsmc", dynamics="rotors", vehicle="paper")
    assert by_name.vehicle == make_vehicle("paper")
    with pytest.raises(TypeError, match="^vehicle must be a RotorVehicle or a vehicle's name, got int$"):
        make_controller("cntsmc", dynamics="rotors", vehicle=3)
    with pytest.raises(ValueError, match="^unknown vehicle 'nope'"):
        make_controller("geometric", dynamics="rotors", vehicle="nope")
    with pytest.raises(ValueError, match="takes its nominal model from the vehicle's body"):
        make_controller("arptnsmc", dynamics="rotors", nominal=model.PAPER_PARAMS)
