"""The environments on the rotor plant (``dynamics="rotors"``) and QuadRotorResidualBenchmark-v0.

Claims checked: both checkers pass with every knob on; the vector environment equals single
environments seeded seed + i (autoresets included); a zero residual reproduces the simulator's
closed loop of the same rotor controller bit for bit; the tracking env's four rotor commands
reach the plant; the residual enters the cascade's virtual accelerations; bad keywords are
one-line errors.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import quad_env  # noqa: F401
from controllers import make_controller
from quad_env.envs.vector import QuadTrackingResidualVectorEnv, QuadTrackingVectorEnv
from quad_env.rotors import make_vehicle
from quad_env.simulator import simulate

# every knob of the rotor benchmark on, plus drag mismatch; short episodes
ROTOR_KNOBS = dict(preset="rotor-residual-benchmark", drag_scale=(0.7, 1.3), duration=0.5)
TRACKING_KNOBS = dict(ROTOR_KNOBS)


def make(env_id, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(env_id, **kwargs)


@pytest.mark.parametrize("env_id, knobs", [
    ("QuadTrackingResidual-v0", dict(dynamics="rotors", expert_kwargs={"discretization": "implicit"})),
    ("QuadTracking-v0", dict(dynamics="rotors")),
    ("QuadRotorResidualBenchmark-v0", dict(drag_scale=(0.7, 1.3), duration=0.5, residual_filter=0.5,
                                           observe_rotor_commands=True)),
    ("QuadTracking-v0", TRACKING_KNOBS),
    ("QuadTracking-v0", dict(TRACKING_KNOBS, action_type="thrust-rates", observe_rotor_commands=True)),
], ids=["residual", "tracking", "benchmark", "tracking-benchmark", "tracking-thrust-rates"])
def test_checkers_on_rotor_envs(env_id, knobs):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = make(env_id, **knobs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)
    env.close()


@pytest.mark.parametrize("env_id", ["QuadTrackingResidual-v0", "QuadTracking-v0"])
def test_a_pickled_rotor_env_steps_as_the_original_bit_for_bit(env_id):
    """pickle of a rotor env with every knob on (random tau_m and plant, delay and its
    compensation, noise, wind), mid-episode, single and vector: the same steps from the same
    actions, resets included."""
    import pickle

    def run(env, seed, steps, shape):
        rng = np.random.default_rng(seed)
        out = []
        for _ in range(steps):
            obs, r, te, tr, info = env.step(rng.uniform(-1, 1, shape).astype(np.float32))
            out.append((obs, r, te, tr, info["error"], info["control"]))
            if np.ndim(te) == 0 and (te or tr):
                out.append(env.reset()[0])
        return out

    knobs = ROTOR_KNOBS if env_id == "QuadTrackingResidual-v0" else TRACKING_KNOBS
    single = make(env_id, **knobs)
    vector = (QuadTrackingResidualVectorEnv if env_id == "QuadTrackingResidual-v0" else QuadTrackingVectorEnv)(
        3, max_episode_steps=1000, **knobs)
    for env, shape in ((single, single.action_space.shape), (vector, vector.action_space.shape)):
        env.reset(seed=4)
        run(env, 0, 9, shape)
        twin = pickle.loads(pickle.dumps(env))
        for row_a, row_b in zip(run(env, 1, 60, shape), run(twin, 1, 60, shape)):  # (50-step episodes)
            for x, y in zip(row_a, row_b):
                assert np.array_equal(x, y)


def test_spaces_on_rotors():
    res = make("QuadRotorResidualBenchmark-v0")
    trk = make("QuadTracking-v0", preset="rotor-residual-benchmark")
    assert res.action_space.shape == (6,) and res.observation_space.shape == (49,)
    assert trk.action_space.shape == (4,) and trk.observation_space.shape == (43,)
    obs, info = res.reset(seed=0)
    assert info["control"].shape == (4,) and info["expert_control"].shape == (4,)
    assert res.unwrapped.state.shape == (16,)
    p = trk.unwrapped.params
    assert p.dynamics == "rotors" and p.expert is None and p.action_delay == 1  # the same scenario, no expert


@pytest.mark.parametrize("extra", [{}, {"residual_filter": 0.7}, {"observe_rotor_commands": True}],
                         ids=["unfiltered", "residual-filter", "rotor-commands"])
def test_vector_drone_equals_single_env_seeded_seed_plus_i_on_rotors(extra):
    n = 3
    kwargs = dict(ROTOR_KNOBS, duration=0.2, **extra)  # 20 steps: every drone ends and is autoreset
    vec = QuadTrackingResidualVectorEnv(n, **kwargs)
    singles = [make("QuadTrackingResidual-v0", **kwargs) for _ in range(n)]
    obs_v, _ = vec.reset(seed=7)
    obs_s = [env.reset(seed=7 + i)[0] for i, env in enumerate(singles)]
    np.testing.assert_array_equal(obs_v, np.stack(obs_s))
    rng = np.random.default_rng(3)
    resets = 0
    for _ in range(45):
        a = 0.5 * rng.uniform(-1, 1, (n, 6))
        ov, rv, tv, trv, iv = vec.step(a)
        for i, env in enumerate(singles):
            if getattr(env, "_done", False):
                o, info = env.reset()
                env._done = False
                resets += 1
                np.testing.assert_array_equal(ov[i], o)
                continue
            o, r, t, tr, info = env.step(a[i])
            np.testing.assert_array_equal(ov[i], o)
            assert rv[i] == r and tv[i] == t and trv[i] == tr
            np.testing.assert_array_equal(iv["control"][i], info["control"])
            np.testing.assert_array_equal(iv["expert_control"][i], info["expert_control"])
            np.testing.assert_array_equal(vec.batch.x[i], env.unwrapped.state)
            env._done = t or tr
    assert resets >= n


@pytest.mark.parametrize("extra", [{}, {"action_type": "thrust-rates", "action_delay": 1, "mass_scale": (0.8, 1.2)}],
                         ids=["rotor-speeds", "thrust-rates"])
def test_tracking_vector_equals_single_on_rotors(extra):
    n = 2
    kwargs = dict(dynamics="rotors", motor_tau=(0.01, 0.05), sensor_noise=0.001, **extra)
    vec = QuadTrackingVectorEnv(n, **kwargs)
    singles = [make("QuadTracking-v0", **kwargs) for _ in range(n)]
    vec.reset(seed=11)
    for i, env in enumerate(singles):
        env.reset(seed=11 + i)
    rng = np.random.default_rng(0)
    for _ in range(10):
        a = 0.05 * rng.uniform(-1, 1, (n, 4))
        ov = vec.step(a)[0]
        for i, env in enumerate(singles):
            np.testing.assert_array_equal(ov[i], env.step(a[i])[0])


@pytest.mark.parametrize("expert, kwargs", [
    ("arptnsmc", {"discretization": "implicit"}),  # the benchmark's expert (a cascade)
    ("geometric", {}),                             # a rotor controller of its own
])
def test_zero_residual_reproduces_the_simulators_rotor_run(expert, kwargs):
    dt, duration, tau = 0.002, 0.6, 0.03
    env = make("QuadTrackingResidual-v0", dynamics="rotors", vehicle="crazyflie", motor_tau=tau, dt=dt,
               duration=duration, expert=expert, expert_kwargs=kwargs, reference="lissajous", disturbance=0.5,
               initial_state=[0.05, 0, 0.02, 0, 0, 0, 0, 0, 0, 0, 0, 0], initial_state_order="grouped",
               safe_box={"position": 10.0, "rate": 500.0, "speed": 100.0, "attitude": 3.0})
    env.reset(seed=0)
    states = [env.unwrapped.state]
    for _ in range(int(round(duration / dt))):
        *_, term, trunc, _ = env.step(np.zeros(6))
        states.append(env.unwrapped.state)
        assert not term
    vehicle = make_vehicle("crazyflie", tau, 2.5)
    law_kwargs = {"derivative": "designed", **kwargs} if expert.startswith("arptnsmc") else kwargs
    controller = make_controller(expert, dynamics="rotors", vehicle=vehicle, **law_kwargs)
    res = simulate(controller, "lissajous", 0.5, x0=[0.05, 0, 0.02, 0, 0, 0, 0, 0, 0, 0, 0, 0], x0_order="grouped",
                   duration=duration, dt=dt, plant=vehicle)
    n = res.state.shape[0]
    np.testing.assert_array_equal(np.array(states)[:n], res.state[:, 0, :])


def test_rotor_commands_reach_the_plant_and_zero_action_is_hover():
    env = make("QuadTracking-v0", dynamics="rotors", motor_tau=0.0, reference="butterfly",
               initial_state="random", initial_spread=0.0)
    env.reset(seed=0)
    p = env.unwrapped.params
    hover = p.vehicle.hover_speed
    _, _, _, _, info = env.step(np.zeros(4))
    np.testing.assert_allclose(info["control"], hover)
    np.testing.assert_allclose(env.unwrapped.state[12:], hover)  # tau_m = 0: the speeds are the commands
    _, _, _, _, info = env.step(np.array([1.0, -1.0, 0.5, 0.0]))
    span = p.vehicle.w_max - hover
    np.testing.assert_allclose(info["control"], hover + span * np.array([1.0, -1.0, 0.5, 0.0]))
    np.testing.assert_allclose(env.unwrapped.state[12:], np.clip(info["control"], 0, p.vehicle.w_max))


def _body_rates(state):
    from controllers.geometric import body_rates

    return np.array(body_rates(state[3], state[4], state[9], state[10], state[11]))


def test_thrust_rates_hover_at_zero_action_and_the_rate_loop_tracks_body_rates():
    """action_type="thrust-rates": a = 0 (T = m g, zero rates) holds a hover exactly; a rate
    command is reached with the rate loop's time constant (1 / k_omega = 50 ms, behind the
    motor lag); the thrust entry sets the collective thrust."""
    hover_state = [0.1, -0.2, 0.5, 0, 0, 0.3, 0, 0, 0, 0, 0, 0]
    kwargs = dict(dynamics="rotors", action_type="thrust-rates", motor_tau=0.02, initial_state=hover_state,
                  initial_state_order="grouped", dt=0.005)
    env = make("QuadTracking-v0", **kwargs)
    env.reset(seed=0)
    u = env.unwrapped
    x0 = u.state.copy()
    for _ in range(100):
        *_, info = env.step(np.zeros(4))
    np.testing.assert_allclose(u.state, x0, atol=1e-9)
    np.testing.assert_allclose(info["control"], u.params.vehicle.hover_speed)
    command = np.array([0.2, -0.1, 0.3])  # x 5 rad/s: p = 1, q = -0.5, r = 1.5
    rates = []
    for _ in range(60):  # 0.3 s
        env.step(np.concatenate([[0.0], command]))
        rates.append(_body_rates(u.state))
    rates = np.array(rates)
    np.testing.assert_allclose(rates[-1], 5.0 * command, rtol=0.01)
    assert np.all(np.abs(rates[9] - 5.0 * command) > 0.2 * np.abs(5.0 * command))  # not yet at 50 ms
    up = make("QuadTracking-v0", **kwargs)
    up.reset(seed=0)
    for _ in range(40):
        up.step(np.array([0.5, 0.0, 0.0, 0.0]))  # T = 1.5 m g: about g / 2 up
    z = up.unwrapped.state[2] - x0[2]
    assert 0.4 * 0.5 * 9.81 / 2 * 0.2 ** 2 < z < 0.5 * 9.81 / 2 * 0.2 ** 2


def test_thrust_rates_uses_the_nominal_vehicle():
    """The rate loop knows the nominal vehicle only: a heavier plant sinks at a = 0."""
    env = make("QuadTracking-v0", dynamics="rotors", action_type="thrust-rates", mass_scale=1.2,
               initial_state=[0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0], initial_state_order="grouped")
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.zeros(4))
    assert env.unwrapped.state[2] < 1.0 - 0.01


@pytest.mark.parametrize("env_id, kwargs, match", [
    ("QuadTracking-v0", dict(dynamics="rotors", action_type="thrust"), "action_type must be one of"),
    ("QuadTracking-v0", dict(action_type="thrust-rates"), "applies to dynamics='rotors' only"),
    ("QuadTracking-v0", dict(dynamics="rotors", rate_gain=10.0), "applies to action_type='thrust-rates' only"),
    ("QuadTracking-v0", dict(dynamics="rotors", action_type="thrust-rates", rate_gain=-1.0),
     "rate_gain must be a finite number > 0"),
    ("QuadTrackingResidual-v0", dict(dynamics="rotors", action_type="thrust-rates"), "belongs to QuadTracking-v0"),
])
def test_bad_thrust_rates_keywords(env_id, kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(env_id, **kwargs)


def test_residual_enters_the_virtual_accelerations():
    """A residual on z raises the thrust (so z rises against the zero-residual run); one on psi
    turns the yaw; phi, theta errors are not tracked (0) on the rotor plant."""
    kwargs = dict(dynamics="rotors", motor_tau=0.0, dt=0.002, duration=0.2, reference="butterfly",
                  initial_state="random", initial_spread=0.0, expert_kwargs={"discretization": "implicit"})
    runs = {}
    for name, action in (("zero", np.zeros(6)), ("up", np.array([0, 0, 1.0, 0, 0, 0])),
                         ("yaw", np.array([0, 0, 0, 0, 0, 1.0]))):
        env = make("QuadTrackingResidual-v0", **kwargs)
        env.reset(seed=0)
        for _ in range(50):
            *_, info = env.step(action)
        runs[name] = (env.unwrapped.state, info)
    assert runs["up"][0][2] > runs["zero"][0][2] + 1e-3
    assert runs["yaw"][0][5] > runs["zero"][0][5] + 1e-4  # (the yaw law resists it)
    assert runs["zero"][1]["error"][3] == 0.0 and runs["zero"][1]["error"][4] == 0.0
    np.testing.assert_array_equal(runs["up"][1]["residual_acceleration"], [0, 0, 5.0, 0, 0, 0])


@pytest.mark.parametrize("dynamics", ["paper", "rotors"])
def test_residual_filter_is_a_first_order_low_pass_restarted_per_episode(dynamics):
    """residual_filter = beta: a constant action 1 gives the residual scale (1 - beta^k) after k
    steps, the observed previous action is that filtered action, and a reset restarts it at 0."""
    beta, scale = 0.8, 2.0
    env = make("QuadTrackingResidual-v0", dynamics=dynamics, residual_filter=beta, residual_scale=scale,
               duration=0.05)
    for episode in range(2):
        obs, _ = env.reset(seed=episode)
        np.testing.assert_array_equal(obs[33:39], np.zeros(6))
        for k in range(1, 4):
            obs, *_, info = env.step(np.ones(6))
            filtered = 1.0 - beta ** k
            np.testing.assert_allclose(info["residual_acceleration"], scale * filtered, rtol=1e-12)
            np.testing.assert_allclose(obs[33:39], filtered, rtol=1e-6)  # float32 observation
    # beta = 0 is the unfiltered env, bit for bit
    a = np.random.default_rng(0).uniform(-1, 1, (5, 6))
    runs = []
    for kw in ({}, {"residual_filter": 0.0}):
        e = make("QuadTrackingResidual-v0", dynamics=dynamics, **kw)
        e.reset(seed=3)
        runs.append([e.step(x)[0] for x in a])
    np.testing.assert_array_equal(runs[0], runs[1])


@pytest.mark.parametrize("env_id, value, match", [
    ("QuadTrackingResidual-v0", 1.0, r"residual_filter must be in \[0, 1\)"),
    ("QuadTrackingResidual-v0", -0.1, "residual_filter must be a finite number >= 0"),
    ("QuadTracking-v0", 0.5, "belongs to QuadTrackingResidual-v0"),
])
def test_bad_residual_filter(env_id, value, match):
    with pytest.raises(ValueError, match=match):
        make(env_id, residual_filter=value)


def test_observation_holds_rotor_speeds_and_expert_virtual_accelerations():
    env = make("QuadTrackingResidual-v0", dynamics="rotors", motor_tau=0.05,
               expert_kwargs={"discretization": "implicit"})  # (the benchmark's kernel: one compilation less)
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    hover = u.params.vehicle.hover_speed
    np.testing.assert_allclose(obs[45:49], u.state[12:] / hover - 1.0, atol=1e-6)
    assert np.all(np.isfinite(obs)) and np.any(obs[39:45] != 0.0)


@pytest.mark.parametrize("env_id, extra", [
    ("QuadRotorResidualBenchmark-v0", {}),
    ("QuadTracking-v0", {"preset": "rotor-residual-benchmark", "action_type": "thrust-rates"}),
], ids=["residual", "tracking-thrust-rates"])
def test_observed_rotor_commands_are_the_applied_ones_and_change_nothing_else(env_id, extra):
    plain = make(env_id, **extra)
    env = make(env_id, observe_rotor_commands=True, **extra)
    size = plain.observation_space.shape[0]
    assert env.observation_space.shape == (size + 4,)
    assert env.unwrapped.params.obs_names[size:] == [f"rotor_command_{i}" for i in range(1, 5)]
    hover = env.unwrapped.params.vehicle.hover_speed
    rng = np.random.default_rng(2)
    for episode in range(2):
        o0, _ = plain.reset(seed=40 + episode)
        o1, _ = env.reset(seed=40 + episode)
        np.testing.assert_array_equal(o1[:size], o0)
        assert np.all(o1[size:] == 0.0)  # a reset: no command applied yet
        for _ in range(30):
            a = rng.uniform(-1, 1, plain.action_space.shape)
            o0, r0, t0, tr0, _ = plain.step(a)
            o1, r1, t1, tr1, info = env.step(a)
            np.testing.assert_array_equal(o1[:size], o0)
            assert (r1, t1, tr1) == (r0, t0, tr0)
            expected = np.clip(info["control"] / hover - 1.0, -10.0, 10.0).astype(np.float32)
            np.testing.assert_allclose(o1[size:], expected, rtol=1e-6, atol=1e-6)
            if t1 or tr1:
                break
    assert np.any(o1[size:] != 0.0)


def test_rotor_commands_are_observed_on_the_rotor_plant_only():
    with pytest.raises(ValueError, match="applies to dynamics='rotors' only"):
        make("QuadTrackingResidual-v0", observe_rotor_commands=True)
    with pytest.raises(ValueError, match="observe_rotor_commands must be True or False"):
        make("QuadRotorResidualBenchmark-v0", observe_rotor_commands="yes")


@pytest.mark.parametrize("kwargs, match", [
    (dict(dynamics="wings"), "dynamics must be one of"),
    (dict(vehicle="crazyflie"), "applies to dynamics='rotors' only"),
    (dict(dynamics="rotors", vehicle="hexacopter"), "vehicle must be one of"),
    (dict(dynamics="rotors", motor_tau=-0.1), "motor_tau"),
    (dict(dynamics="rotors", motor_tau=(0.0, 0.05)), "must not include 0"),
    (dict(dynamics="rotors", thrust_to_weight=0.5), "thrust-to-weight"),
    (dict(dynamics="rotors", expert="nope"), "unknown controller"),
])
def test_bad_rotor_keywords(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make("QuadTrackingResidual-v0", **kwargs)


def test_geometric_is_a_rotor_expert_only():
    with pytest.raises(ValueError, match="rotor plant only|runs on dynamics"):
        make("QuadTrackingResidual-v0", expert="geometric")
    env = make("QuadTrackingResidual-v0", dynamics="rotors", expert="geometric")
    env.reset(seed=0)
    assert np.all(np.isfinite(env.step(np.zeros(6))[0]))


def test_motor_tau_is_drawn_per_episode_and_divergence_is_reported():
    env = make("QuadRotorResidualBenchmark-v0", residual_scale=100.0)
    taus = []
    for seed in range(5):
        env.reset(seed=seed)
        taus.append(env.unwrapped.episode.motor_tau)
        for _ in range(1000):
            obs, r, term, trunc, info = env.step(np.ones(6))  # a large residual on every channel crashes
            assert np.all(np.isfinite(obs)) and np.isfinite(r)
            if term or trunc:
                break
        assert term and info["diverged"]
    assert len(set(taus)) == 5 and all(0.01 <= t <= 0.08 for t in taus)


def test_the_presets_expert_parameters_stay_with_its_expert():
    same = make("QuadRotorResidualBenchmark-v0", expert="arptnsmc").unwrapped.params.expert
    assert same.inner.discretization == "implicit" and same.inner.tp == 10.0 and same.outer.tp == 40.0
    assert same.filter_frequency == 20.0
    other = make("QuadRotorResidualBenchmark-v0", expert="cntsmc").unwrapped.params.expert
    assert other.name == "cntsmc"


def _fly(n, seed, **kwargs):
    env = QuadTrackingResidualVectorEnv(n, **kwargs)
    env.reset(seed=seed)
    states, diverged, done = [], np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    for _ in range(env.params.horizon):
        _, _, term, trunc, info = env.step(np.zeros((n, 6)))
        states.append(env.batch.x.copy())
        diverged |= term & ~done
        done |= term | trunc
    return np.array(states), diverged


def test_delay_compensation_is_nothing_without_a_delay():
    base = dict(preset="rotor-residual-benchmark", action_delay=0, duration=0.5)
    a, _ = _fly(3, 5, **base, delay_compensation=False)
    b, _ = _fly(3, 5, **base, delay_compensation=True)
    np.testing.assert_array_equal(a, b)


def test_delay_compensation_keeps_the_expert_flying_under_the_delay():
    """The claim behind the benchmark's expert: with the one-step delay it loses most episodes
    without the predictor and few with it (docs/RESIDUAL_RL.md has the 128-episode numbers)."""
    _, without = _fly(16, 900_000, preset="rotor-residual-benchmark", delay_compensation=False, duration=3.0)
    _, with_prediction = _fly(16, 900_000, preset="rotor-residual-benchmark", duration=3.0)
    assert without.sum() >= 8 and with_prediction.sum() <= 2


def test_bad_delay_compensation_keyword():
    with pytest.raises(ValueError, match="delay_compensation must be True or False"):
        make("QuadTrackingResidual-v0", dynamics="rotors", delay_compensation="yes")
    with pytest.raises(ValueError, match="applies to dynamics='rotors' only"):
        make("QuadTrackingResidual-v0", delay_compensation=True)
