"""The quadrotor model (3)-(5): mixer (4), Q, G, state derivative, RK4, batching."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import np_G, np_mixer, np_omega_bar, np_Q
from hypothesis import given
from hypothesis import strategies as st
from scipy.linalg import expm

from quad_env import model
from quad_env.params import PAPER_PARAMS, QuadrotorParams

PRINTED = dataclasses.replace(PAPER_PARAMS, printed_pitch_row=True)
# a plant with all inertias distinct and larger friction, so every term of Q is visible
ODD = QuadrotorParams(mass=0.5, inertia_x=2e-3, inertia_y=3e-3, inertia_z=5e-3, friction_x=1e-3,
                      friction_y=2e-3, friction_z=3e-3, drag_x=0.1, drag_y=0.2, drag_z=0.3, rotor_inertia=1e-3)


def test_mixer_is_equation_4():
    assert np.allclose(model.mixer_matrix(), np_mixer(PAPER_PARAMS), rtol=1e-15, atol=0)


@given(st.lists(st.floats(0.0, 1e5), min_size=4, max_size=4))
def test_mixer_round_trip(w_squared):
    w2 = np.array(w_squared)
    u = np.zeros(6)
    u[2:6] = np_mixer(PAPER_PARAMS) @ w2
    assert np.allclose(model.rotor_speed_squares(u)[0], w2, rtol=1e-9, atol=1e-6)
    assert np.allclose(model.rotor_speeds(u)[0], np.sqrt(w2), rtol=1e-6, atol=1e-3)
    w = np.sqrt(w2)
    ob = w[0] - w[1] + w[2] - w[3]
    assert model.omega_bar(u)[0] == pytest.approx(ob, rel=1e-6, abs=1e-3)
    assert model.omega_bar_lane(PAPER_PARAMS.record(), 0, *u[2:6]) == pytest.approx(ob, rel=1e-6, abs=1e-3)


def test_omega_bar_clips_negative_squares():
    u = np.array([0.0, 0.0, 1.0, 0.5, -0.2, 0.3])  # a command with some w_i^2 < 0
    w2 = np.linalg.solve(np_mixer(PAPER_PARAMS), u[2:6])
    assert np.any(w2 < 0)
    assert np.all(model.rotor_speeds(u) >= 0)
    assert model.omega_bar(u)[0] == pytest.approx(np_omega_bar(u, PAPER_PARAMS), rel=1e-12)
    assert model.omega_bar_lane(PAPER_PARAMS.record(), 0, *u[2:6]) == pytest.approx(np_omega_bar(u, PAPER_PARAMS),
                                                                                    rel=1e-12)


@pytest.mark.parametrize("params", [PAPER_PARAMS, PRINTED, ODD], ids=["paper", "printed-row", "odd"])
def test_drift_and_gain_are_equation_5(params):
    rng = np.random.default_rng(1)
    for _ in range(20):
        vel = rng.normal(0, 3, 6)
        ob = rng.normal(0, 100)
        att = rng.uniform(-1.2, 1.2, 6)
        assert np.allclose(model.drift(vel, ob, params)[0], np_Q(vel, ob, params), rtol=1e-13, atol=1e-13)
        assert np.allclose(model.input_gain(att, params)[0], np_G(att, params), rtol=1e-14, atol=0)


def test_pitch_row_reading_matters():
    vel = np.array([0.0, 0.0, 0.0, 2.0, 0.0, 3.0])  # phi', psi' only: row 5 is (Jz - Jx) phi' psi' / divisor
    corrected = model.drift(vel, 0.0, PAPER_PARAMS)[0, 4]
    printed = model.drift(vel, 0.0, PRINTED)[0, 4]
    p = PAPER_PARAMS
    assert corrected == pytest.approx((p.inertia_z - p.inertia_x) * 6.0 / p.inertia_y, rel=1e-14)
    assert printed == pytest.approx((p.inertia_z - p.inertia_x) * 6.0 / p.inertia_x, rel=1e-14)
    # the gyroscopic term too
    vel = np.array([0.0, 0.0, 0.0, 2.0, 0.0, 0.0])
    assert model.drift(vel, 500.0, PAPER_PARAMS)[0, 4] == pytest.approx(p.rotor_inertia * 500 * 2 / p.inertia_y)
    assert model.drift(vel, 500.0, PRINTED)[0, 4] == pytest.approx(p.rotor_inertia * 500 * 2 / p.inertia_x)
    assert not PAPER_PARAMS.printed_pitch_row


@pytest.mark.parametrize("params", [PAPER_PARAMS, PRINTED, ODD], ids=["paper", "printed-row", "odd"])
def test_state_derivative_is_Q_plus_G_u_plus_delta(params):
    rng = np.random.default_rng(2)
    for _ in range(20):
        x = rng.normal(0, 1, 12)
        u = rng.normal(0, 1, 6)
        u[2] = abs(u[2]) + 1.0
        d = rng.normal(0, 2, 6)
        ob = np_omega_bar(u, params)
        want = np.concatenate([x[6:], np_Q(x[6:], ob, params) + np_G(x[:6], params) * u + d])
        got = model.state_derivative(x, u, params, disturbance=d)[0]
        assert np.allclose(got, want, rtol=1e-12, atol=1e-12)


def _linear_case():
    """A state and input on which (5) is linear: only phi' of the rates non-zero, Omega_bar = 0.

    With theta' = psi' = 0 every product of rates vanishes; u4 = u5 = u6 = 0 gives equal rotor
    speeds (Omega_bar = 0); phi, theta stay constant... except phi, which moves with phi',
    and enters only through cos(phi) cos(theta) u3 -- so take u3 = 0.
    Then each channel obeys v' = -c v + b, p' = v.
    """
    p = PAPER_PARAMS
    x0 = np.array([0.3, -0.2, 0.5, 0.1, 0.2, -0.1, 1.0, -0.5, 0.2, 0.8, 0.0, 0.0])
    u = np.array([0.05, -0.02, 0.0, 0.0, 0.0, 0.0])
    d = np.array([0.3, 0.1, -0.2, 0.4, 0.0, 0.0])
    c = np.array([p.drag_x / p.mass, p.drag_y / p.mass, p.drag_z / p.mass,
                  p.friction_x / p.inertia_x, p.friction_y / p.inertia_y, p.friction_z / p.inertia_z])
    b = np.array([u[0] / p.mass, u[1] / p.mass, -p.gravity, 0.0, 0.0, 0.0]) + d
    # augmented linear system z' = A z with z = [positions, velocities, 1]
    a = np.zeros((13, 13))
    a[:6, 6:12] = np.eye(6)
    a[6:12, 6:12] = -np.diag(c)
    a[6:12, 12] = b
    return x0, u, d, a


def test_rk4_of_a_linear_case():
    x0, u, d, a = _linear_case()
    h, n = 0.01, 100
    # RK4 of z' = A z is z_{k+1} = (I + hA + (hA)^2/2 + (hA)^3/6 + (hA)^4/24) z_k exactly
    ha = h * a
    step = np.eye(13) + ha + ha @ ha / 2 + ha @ ha @ ha / 6 + ha @ ha @ ha @ ha / 24
    z = np.append(x0, 1.0)
    x = x0.copy()
    for _ in range(n):
        z = step @ z
        x = model.rk4_step(x, u, h, disturbance=d)[0]
    assert np.allclose(x, z[:12], rtol=1e-12, atol=1e-12)
    # and RK4 is close to the exact solution expm(A t)
    exact = expm(a * h * n) @ np.append(x0, 1.0)
    assert np.allclose(x, exact[:12], rtol=1e-8, atol=1e-9)


def test_rk4_with_time_varying_disturbance_samples_start_mid_end():
    # without drag x'' = delta(t): RK4's velocity gain over one step is Simpson's rule of delta
    frictionless = dataclasses.replace(PAPER_PARAMS, drag_x=0.0)
    x = np.zeros(12)
    u = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    h = 0.1
    delta = lambda t: np.array([t ** 2, 0, 0, 0, 0, 0])  # noqa: E731
    out = model.rk4_step(x, u, h, frictionless, disturbance=delta)[0]
    assert out[6] == pytest.approx(h ** 3 / 3, rel=1e-12)  # Simpson is exact for t^2
    assert out[0] == pytest.approx(h ** 4 / 12, rel=1e-12)  # int_0^h t^3/3 dt


def test_singular_G_raises():
    att = np.array([0.0, 0.0, 0.0, 0.0, math.pi / 2, 0.0])
    with pytest.raises(ValueError, match="singular"):
        model.inverse_input_gain(att)
    att[3:5] = [math.pi / 2, 0.0]
    with pytest.raises(ValueError):
        model.inverse_input_gain(np.stack([np.zeros(6), att]))
    assert np.allclose(model.inverse_input_gain(np.zeros(6))[0], 1.0 / np_G(np.zeros(6), PAPER_PARAMS))


def test_batch_equals_single_calls():
    rng = np.random.default_rng(5)
    n = 7
    x = rng.normal(0, 1, (n, 12))
    u = rng.normal(0, 1, (n, 6))
    u[:, 2] = np.abs(u[:, 2]) + 1
    d = rng.normal(0, 1, (n, 6))
    batch_f = model.state_derivative(x, u, disturbance=d)
    batch_x = model.rk4_step(x, u, 0.01, disturbance=d)
    batch_q = model.drift(x[:, 6:], rng.normal(0, 10, n))
    batch_g = model.input_gain(x[:, :6])
    before = x.copy()
    for i in range(n):
        assert np.array_equal(batch_f[i], model.state_derivative(x[i], u[i], disturbance=d[i])[0])
        assert np.array_equal(batch_x[i], model.rk4_step(x[i], u[i], 0.01, disturbance=d[i])[0])
        assert np.array_equal(batch_g[i], model.input_gain(x[i, :6])[0])
    assert batch_q.shape == (n, 6) and batch_f.shape == (n, 12)
    assert np.array_equal(x, before)  # the inputs are never written


@pytest.mark.parametrize("bad", [np.zeros(11), np.zeros((2, 13))])
def test_shape_errors(bad):
    with pytest.raises(ValueError):
        model.state_derivative(bad, np.zeros(6))


def test_rk4_refuses_bad_step():
    with pytest.raises(ValueError):
        model.rk4_step(np.zeros(12), np.zeros(6), 0.0)
    with pytest.raises(ValueError):
        model.rk4_step(np.zeros(12), np.zeros(6), float("nan"))


def test_params_refuse_nonsense():
    with pytest.raises(ValueError):
        QuadrotorParams(mass=0.0)
    with pytest.raises(ValueError):
        QuadrotorParams(inertia_x=float("nan"))
    assert PAPER_PARAMS.inertia_x == 6.7e-5 and PAPER_PARAMS.inertia_y == 7.5e-3  # Table II as printed


def _plant_lanes(params_list):
    """A per-drone (lane) PlantParams record: one array over the drones per field."""
    records = [p.record() for p in params_list]
    return type(records[0])(*(np.array(column, dtype=np.float64) for column in zip(*records)))


_STATE = st.lists(st.floats(-3.0, 3.0), min_size=12, max_size=12)
_INPUT = st.lists(st.floats(-2.0, 2.0), min_size=6, max_size=6)
_SCALE = st.floats(0.8, 1.2)


@given(st.lists(st.tuples(_STATE, _INPUT, _SCALE, _SCALE, _SCALE), min_size=1, max_size=19), st.booleans())
def test_per_drone_parameters_give_the_shared_form_bit_for_bit(drones, printed):
    """The plant's right-hand side with per-drone parameters (the environments' form: its
    coefficients from the rows of held, :class:`quad_env.model.HeldRow`) equals, drone by drone,
    the form with parameters shared by all drones (the simulator's), to the last bit."""
    from quad_env.plant import LaneDisturbance, rk4_work

    base = dataclasses.replace(ODD, printed_pitch_row=printed)
    n = len(drones)
    X = np.ascontiguousarray(np.array([d[0] for d in drones]).T)
    U = np.ascontiguousarray(np.array([d[1] for d in drones]).T)
    plants = [base.scaled(mass=d[2], inertia=d[3], drag=d[4]) for d in drones]
    delta = np.ascontiguousarray(np.linspace(-1.0, 1.0, 3 * 6 * n).reshape(1, 3, 6, n))
    lanes = _plant_lanes(plants)
    held = np.zeros((model.HELD_SIZE, n))
    model.paper_hold(lanes, U, held, 0, n)
    out = np.empty((12, n))
    model.paper_derivative(lanes, X, U, held, LaneDisturbance(delta), 0, 1, out, 0, n)
    X_rk4 = X.copy()
    model.rk4_lanes(lanes, X_rk4, U, held, LaneDisturbance(delta), 0, 1e-3, rk4_work(12, n), 0, n)
    for b, plant in enumerate(plants):
        p = plant.record()
        Xb, Ub = np.ascontiguousarray(X[:, b:b + 1]), np.ascontiguousarray(U[:, b:b + 1])
        held_b = np.zeros((model.HELD_SIZE, 1))
        model.paper_hold(p, Ub, held_b, 0, 1)
        out_b = np.empty((12, 1))
        dsrc = LaneDisturbance(np.ascontiguousarray(delta[..., b:b + 1]))
        model.paper_derivative(p, Xb, Ub, held_b, dsrc, 0, 1, out_b, 0, 1)
        np.testing.assert_array_equal(out[:, b], out_b[:, 0])
        model.rk4_lanes(p, Xb, Ub, held_b, dsrc, 0, 1e-3, rk4_work(12, 1), 0, 1)
        np.testing.assert_array_equal(X_rk4[:, b], Xb[:, 0])


@given(st.lists(st.tuples(_STATE, _INPUT), min_size=1, max_size=19), st.lists(st.floats(-50.0, 50.0), min_size=6,
                                                                                  max_size=6), st.booleans())
def test_lane_disturbance_gives_the_shared_one_bit_for_bit(drones, delta, per_drone):
    """Each drone's own delta (:class:`LaneDisturbance`, the environments'; added in a loop of its
    own) and one delta for all (:class:`SharedDisturbance`, the simulator's; added in the loop of
    the accelerations) give the same right-hand side and RK4 step, to the last bit."""
    from quad_env.plant import LaneDisturbance, SharedDisturbance, rk4_work

    n = len(drones)
    X = np.ascontiguousarray(np.array([d[0] for d in drones]).T)
    U = np.ascontiguousarray(np.array([d[1] for d in drones]).T)
    p = _plant_lanes([ODD] * n) if per_drone else ODD.record()
    table = np.ascontiguousarray(np.broadcast_to(np.array(delta), (1, 1, 3, 6)))
    lanes = np.ascontiguousarray(np.broadcast_to(np.array(delta)[None, None, :, None], (1, 3, 6, n)))
    results = []
    for dsrc in (SharedDisturbance(table, 0), LaneDisturbance(lanes)):
        held = np.zeros((model.HELD_SIZE, n))
        model.paper_hold(p, U, held, 0, n)
        out = np.empty((12, n))
        model.paper_derivative(p, X, U, held, dsrc, 0, 1, out, 0, n)
        X_rk4 = X.copy()
        model.rk4_lanes(p, X_rk4, U, held, dsrc, 0, 1e-3, rk4_work(12, n), 0, n)
        results.append((out, X_rk4))
    np.testing.assert_array_equal(results[0][0], results[1][0])
    np.testing.assert_array_equal(results[0][1], results[1][1])
