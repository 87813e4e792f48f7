"""Tests of the single Gymnasium environments QuadTracking-v0 and QuadTrackingResidual-v0.

API conformance (Gymnasium's and SB3's checkers, with defaults and every realism knob on),
seeded determinism, the zero residual against the simulator, invalid actions, divergence,
the observation/reward/info contract, the counter-based noise and rendering.
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numba
import numpy as np
import pytest

import quad_env  # noqa: F401  (registers the ids)
from quad_env.envs import kernels
from quad_env.envs.core import OBS_EXPERT, OBS_PREV_ACTION, OBS_SIZE_RESIDUAL, OBS_SIZE_TRACKING, make_env_params
from quad_env.lanes import shifted

IDS = ("QuadTracking-v0", "QuadTrackingResidual-v0")

# Every realism knob on: random references, random disturbance family with onset,
# random initial state, plant mismatch ranges, sensor noise, action delay, 2 substeps.
KNOBS = dict(reference="random", disturbance="random-hybrid", onset=0.05, initial_state="random",
             mass_scale=(0.8, 1.2), inertia_scale=(0.8, 1.2), drag_scale=(0.5, 2.0),
             sensor_noise=(0.002, 0.002, 0.01, 0.01), action_delay=2, substeps=2, duration=0.5)


def make(env_id, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(env_id, **kwargs)


def rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, False, info)]
    for a in actions:
        obs, r, te, tr, info = env.step(a)
        out.append((obs, r, te, tr, info))
        if te or tr:
            break
    return out


# --------------------------------------------------------------------------------------
# API conformance
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("knobs", [{}, KNOBS], ids=["defaults", "knobs"])
def test_gymnasium_check_env(env_id, knobs):
    from gymnasium.utils.env_checker import check_env

    env = make(env_id, render_mode="rgb_array", **knobs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        # the render check makes the env again in each render mode ("human" draws off-screen on Agg)
        check_env(env.unwrapped, skip_render_check=bool(knobs))
    env.close()


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("knobs", [{}, KNOBS], ids=["defaults", "knobs"])
def test_sb3_check_env(env_id, knobs):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    env = make(env_id, **knobs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, warn=True)
    env.close()


def test_make_without_import_and_registration():
    import subprocess
    import sys

    code = ("import gymnasium as gym; e = gym.make('quad_env:QuadTracking-v0'); "
            "print(e.spec.max_episode_steps, e.observation_space.shape)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=str(__import__("pathlib").Path(quad_env.__file__).parents[1]))
    assert out.stdout.split() == ["1000", "(39,)"]
    for env_id in IDS + ("QuadResidualBenchmark-v0",):
        spec = gym.spec(env_id)
        assert spec.max_episode_steps == 1000 and spec.vector_entry_point is not None


def test_spaces_and_sizes():
    t = make("QuadTracking-v0")
    r = make("QuadTrackingResidual-v0")
    assert t.observation_space.shape == (OBS_SIZE_TRACKING,) and r.observation_space.shape == (OBS_SIZE_RESIDUAL,)
    for env in (t, r):
        assert env.observation_space.dtype == np.float32 and env.action_space.shape == (6,)
        assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
        obs, _ = env.reset(seed=0)
        assert obs.dtype == np.float32 and obs in env.observation_space


# --------------------------------------------------------------------------------------
# Determinism
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_actions_same_episode(env_id):
    rng = np.random.default_rng(7)
    actions = rng.uniform(-1, 1, (40, 6)).astype(np.float32)
    a = rollout(make(env_id, **KNOBS), 11, actions)
    b = rollout(make(env_id, **KNOBS), 11, actions)
    c = rollout(make(env_id, **KNOBS), 12, actions)
    assert len(a) == len(b)
    for (oa, ra, ta, sa, ia), (ob, rb, tb, sb, ib) in zip(a, b):
        assert np.array_equal(oa, ob) and ra == rb and ta == tb and sa == sb
        assert np.array_equal(ia["error"], ib["error"]) and np.array_equal(ia["control"], ib["control"])
    assert not np.array_equal(a[1][0], c[1][0])  # another seed, another episode


def _continue(env, seed, steps):
    """``steps`` steps of random actions from ``seed``, resetting (unseeded) where an episode ends:
    every observation, reward, flag and info array on the way."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        obs, r, te, tr, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        out.append((obs, r, te, tr, info["error"], info["control"]))
        if te or tr:
            obs, info = env.reset()
            out.append((obs, info["plant_scales"], info["reference"]))
    return out


@pytest.mark.parametrize("env_id, knobs, warm", [
    ("QuadTrackingResidual-v0", KNOBS, 3),  # (its episodes end after about 6 steps: the expert's are lost)
    ("QuadTrackingResidual-v0", {}, 17),
    ("QuadTracking-v0", KNOBS, 17),
], ids=["residual-knobs", "residual-defaults", "tracking-knobs"])
@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_a_copied_or_pickled_env_steps_as_the_original_bit_for_bit(env_id, knobs, warm, how):
    """copy.deepcopy(env) and pickle (gym.make's wrappers around it): mid-episode, the copy
    takes the same steps as the original from the same actions, through the episodes that
    follow (resets drawn from the copied generator), and shares no memory with it (the original
    runs first, so a shared array would start the copy where the original ended)."""
    import copy
    import pickle

    env = make(env_id, **knobs)
    env.reset(seed=21)
    for _ in range(warm):
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    raw = env.unwrapped
    assert not raw._over  # (mid-episode: the expert's state, the delay line, the filter hold something)
    assert not raw.residual or any(np.any(a) for a in raw._batch.expert_state)
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    assert twin.unwrapped._batch is not raw._batch
    a, b = _continue(env, 1, 130), _continue(twin, 1, 130)
    assert len(a) == len(b)
    for row_a, row_b in zip(a, b):
        for x, y in zip(row_a, row_b):
            assert np.array_equal(x, y)
    assert not np.array_equal(_continue(env, 2, 5)[-1][0], _continue(twin, 3, 5)[-1][0])  # (other actions)


def test_reset_draws_only_from_np_random():
    env = make("QuadTrackingResidual-v0", **KNOBS).unwrapped
    env.reset(seed=3)
    first = env.episode
    np.random.seed(0)  # the global generator must not matter
    env.reset(seed=3)
    second = env.episode
    assert first.noise_key == second.noise_key and np.array_equal(first.initial_state, second.initial_state)
    assert first.plant_scales == second.plant_scales
    assert np.array_equal(first.dist_amplitudes, second.dist_amplitudes)
    env.reset()
    assert env.episode.noise_key != first.noise_key  # the next episode continues the generator


# --------------------------------------------------------------------------------------
# Zero residual reproduces the simulator
# --------------------------------------------------------------------------------------
def _all_finite(value) -> bool:
    return bool(np.all(np.isfinite(np.asarray(value, dtype=np.float64))))


def test_an_expert_law_that_overflows_ends_the_episode_and_no_inf_leaks_out():
    """FTRZNN's exp(|s|^k6) overflows from a fast initial state inside the safe box and the
    divergence limit: its command is treated as a singular G's (zeroed, the episode ends as
    diverged at the step that meets it), so the reset's and the step's outputs stay finite."""
    env = make("QuadTrackingResidual-v0", expert="ftrznn", initial_state=[0, 9e5] + [0] * 10,
               safe_box={"position": 1e7, "speed": 1e7})
    obs, info = env.reset(seed=0)
    assert _all_finite(obs) and all(_all_finite(v) for k, v in info.items() if k != "reference")
    obs, reward, terminated, truncated, info = env.step(np.zeros(6))
    assert terminated and not truncated and info["diverged"]
    assert _all_finite(obs) and _all_finite(reward) and all(_all_finite(v) for v in info.values())


@pytest.mark.parametrize("expert, disturbance, substeps, reference, discretization", [
    ("arptnsmc", "hybrid", 1, "butterfly", "explicit"),
    ("cntsmc", "sine", 2, "lissajous", "explicit"),
    ("ftrznn", "5*sin(3*t)*cos(t)", 1, "circle", "explicit"),
    ("arptnsmc-const", "constant", 3, "butterfly", "explicit"),
    ("arptnsmc", "hybrid", 2, "butterfly", "implicit"),
    ("cntsmc", "sine", 1, "lissajous", "implicit"),
    ("ftrznn", "constant", 1, "circle", "implicit"),
])
def test_zero_residual_reproduces_simulator(expert, disturbance, substeps, reference, discretization):
    from controllers import make_controller
    from quad_env.simulator import simulate

    duration = 2.0
    env = make("QuadTrackingResidual-v0", expert=expert, disturbance=disturbance, substeps=substeps,
               reference=reference, duration=duration, onset=0.5,
               expert_kwargs={"discretization": discretization})
    obs, info = env.reset(seed=0)
    states, controls = [env.unwrapped.state], []
    while True:
        obs, r, te, tr, info = env.step(np.zeros(6, dtype=np.float32))
        assert not te
        controls.append(info["control"])
        assert np.array_equal(info["control"], info["expert_control"])
        if tr:
            break
        states.append(env.unwrapped.state)
    kw = {"derivative": "designed"} if expert.startswith("arptnsmc") else {}
    res = simulate(make_controller(expert, discretization=discretization, **kw), reference, disturbance,
                   duration=duration, dt=0.01,
                   substeps=substeps, onset=0.5)
    assert res.status[0] == "ok"
    assert len(states) == res.state.shape[0] == 200
    np.testing.assert_allclose(np.array(states), res.state[:, 0], rtol=0, atol=1e-11)
    np.testing.assert_allclose(np.array(controls), res.control[:, 0], rtol=1e-11, atol=1e-9)


def test_tracking_env_zero_action_hovers_against_gravity():
    env = make("QuadTracking-v0", reference="hover", initial_state=[0, 0, 0, 0, 0.5, 0, 0, 0, 0, 0, 0, 0],
               initial_state_order="interleaved")
    env.reset(seed=0)
    for _ in range(50):
        _, _, te, tr, info = env.step(np.zeros(6))
    # a = 0 commands a_z = g: z is held (only drag acts), the other channels stay at rest
    np.testing.assert_allclose(env.unwrapped.state[:6], [0, 0, 0.5, 0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(info["control"][2], 0.12 * 9.81, rtol=1e-12)


# --------------------------------------------------------------------------------------
# Actions, divergence, observation and reward contract
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("bad", [np.full(6, np.nan), [0, 0, np.inf, 0, 0, 0], np.zeros(5), np.zeros((1, 6)),
                                 "up", None])
def test_invalid_action_raises(env_id, bad):
    env = make(env_id)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.unwrapped.step(bad)
    env.unwrapped.step(np.zeros(6))  # the env is still usable


def test_step_before_reset_and_after_end():
    env = make("QuadTracking-v0", duration=0.03).unwrapped
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(6))
    env.reset(seed=0)
    for _ in range(3):
        *_, tr, _ = env.step(np.zeros(6))
    assert tr
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(6))


def test_out_of_range_action_is_clipped():
    a = make("QuadTrackingResidual-v0")
    b = make("QuadTrackingResidual-v0")
    a.reset(seed=0)
    b.reset(seed=0)
    oa, *_ = a.step(np.full(6, 5.0))
    ob, *_ = b.step(np.ones(6))
    assert np.array_equal(oa, ob) and np.all(oa[OBS_PREV_ACTION:OBS_PREV_ACTION + 6] == 1)


@pytest.mark.parametrize("kwargs", [
    dict(safe_box={"position": 0.6}),                                   # leaves the safe box
    dict(action_scale=1e7, safe_box={"position": 1e9, "attitude": 1e9, "speed": 1e9, "rate": 1e9}),  # blows up
])
def test_divergence_terminates_with_finite_output(kwargs):
    env = make("QuadTracking-v0", **kwargs)
    obs, _ = env.reset(seed=0)
    for _ in range(1000):
        obs, r, te, tr, info = env.step(np.ones(6))
        assert np.all(np.isfinite(obs)) and math.isfinite(r) and obs in env.observation_space
        if te or tr:
            break
    assert te and not tr and info["diverged"]
    assert r < -50  # the divergence penalty
    assert np.all(np.isfinite(info["error"])) and np.all(np.isfinite(env.unwrapped.state))


def test_expert_keeps_default_episode_alive_and_rewards_are_sane():
    env = make("QuadTrackingResidual-v0")
    env.reset(seed=0)
    rewards, errors = [], []
    while True:
        _, r, te, tr, info = env.step(np.zeros(6))
        rewards.append(r)
        errors.append(info["error_norm"])
        if te or tr:
            break
    assert tr and not te and len(rewards) == 1000
    # converged; what is left of the alive bonus is paid for ARPTNSMC's period-2 chattering at 100 Hz
    assert errors[-1] < 1e-3 and 0.9 < rewards[-1] < 1.0
    w = env.unwrapped.params.weights
    lower = (w["alive"] - w["position"] * 3 * math.sqrt(3) - w["attitude"] * 1.2 * math.sqrt(3)
             - w["effort"] - w["smoothness"] * 100)
    assert min(rewards) >= lower  # bounded: errors clipped to the safe box, changes to 10 scales


def test_observation_contents_match_state():
    env = make("QuadTrackingResidual-v0", sensor_noise=0.0)
    obs, info = env.reset(seed=0)
    u = env.unwrapped
    ref = u.reference_row
    np.testing.assert_allclose(obs[:6], (u.state[:6] - ref[:6]).astype(np.float32), rtol=1e-6)
    np.testing.assert_allclose(obs[6:12], (u.state[6:] - ref[6:12]).astype(np.float32), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(obs[18:21], u.state[3:6], rtol=1e-6)
    np.testing.assert_allclose(obs[21:27], ref[6:12], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(obs[27:33], ref[12:18] / 10, rtol=1e-6, atol=1e-7)
    from quad_env.model import input_gain

    accel = input_gain(u.state[:6])[0] * info["expert_control"] - np.array([0, 0, 9.81, 0, 0, 0])
    np.testing.assert_allclose(obs[OBS_EXPERT:], accel / 50, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("steps", [0, 1, 300])
def test_the_expert_command_is_observed_gravity_removed_and_unclipped(steps):
    # From the paper's initial state (the first command reaches ~375 m/s^2) and in flight, the
    # entries 39-44 are (G u_expert - [0, 0, g, 0, 0, 0]) / 50, inside the +-10 clip.
    from quad_env.model import input_gain

    env = make("QuadTrackingResidual-v0", sensor_noise=0.0, initial_spread=0.0)
    obs, info = env.reset(seed=0)
    for _ in range(steps):
        obs, _, _, _, info = env.step(np.zeros(6, dtype=np.float32))
    state = env.unwrapped.state.copy()
    # the observed command is the one the next step applies (the residual is added to it)
    _, _, _, _, info = env.step(np.zeros(6, dtype=np.float32))
    accel = input_gain(state[:6])[0] * info["expert_control"] - np.array([0, 0, 9.81, 0, 0, 0])
    expert = obs[OBS_EXPERT:]
    assert np.all(np.abs(expert) < 10), expert  # not at the clip
    assert np.abs(expert).max() > (1.0 if steps == 0 else 0.01)  # and not squashed to nothing
    np.testing.assert_allclose(expert, accel / 50, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("env_id, kwargs", [("QuadTrackingResidual-v0", {}),
                                             ("QuadTrackingResidual-v0", {"expert": "cntsmc", "tp": None}),
                                             ("QuadTracking-v0", {"tp": 1.5})])
def test_sliding_variable_in_observation_is_eq15(env_id, kwargs):
    from conftest import np_p2

    tp = kwargs.pop("tp", 2.0)
    env = make(env_id, tp=tp, **kwargs) if tp is not None else make(env_id, **kwargs)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(np.zeros(6))
    u = env.unwrapped
    e = u.state[:6] - u.reference_row[:6]
    de = u.state[6:] - u.reference_row[6:12]
    s = de + np_p2(e, tp or 2.0, 2.0, 0.2, 0.01)  # (15) with (12)
    np.testing.assert_allclose(obs[12:18], np.clip(s, -10, 10), rtol=1e-6, atol=1e-6)


def test_reward_terms_and_weights():
    base = dict(reference="hover", initial_state=[0.3, 0, 0, 0, 0.5, 0, 0.1, 0, 0.1, 0, 0.1, 0])
    env = make("QuadTracking-v0", reward_weights={"alive": 0, "position": 1, "attitude": 0, "effort": 0,
                                                  "smoothness": 0}, **base)
    env.reset(seed=0)
    _, r, *_ , info = env.step(np.zeros(6))
    assert r == pytest.approx(-np.linalg.norm(info["error"][:3]), rel=1e-12)
    env = make("QuadTracking-v0", reward_weights={"alive": 0, "position": 0, "attitude": 0, "effort": 1,
                                                  "smoothness": 0}, **base)
    env.reset(seed=0)
    _, r, *_ = env.step(np.full(6, 0.5))
    assert r == pytest.approx(-0.25)
    env = make("QuadTracking-v0", reward_weights={"alive": 0, "position": 0, "attitude": 0, "effort": 0,
                                                  "smoothness": 1}, smoothness_scale=10.0, **base)
    env.reset(seed=0)
    _, r0, *_ = env.step(np.zeros(6))
    _, r1, *_ = env.step(np.full(6, 0.5))  # a_cmd changes by 20 * 0.5 = 10 on each channel
    assert r0 == 0.0 and r1 == pytest.approx(-1.0)


def test_action_delay_shifts_the_applied_command():
    delay = 3
    env = make("QuadTracking-v0", action_delay=delay)
    env.reset(seed=0)
    applied = []
    actions = np.linspace(-1, 1, 10)[:, None] * np.ones(6)
    for a in actions:
        *_, info = env.step(a)
        applied.append(info["control"])
    ref = make("QuadTracking-v0")
    ref.reset(seed=0)
    # u of step k (k >= delay) is the command issued at k - delay (its G^-1 at that attitude)
    u_first = None
    for k, a in enumerate(actions):
        *_, info = ref.step(a)
        if k == 0:
            u_first = info["control"]
    np.testing.assert_array_equal(applied[0], u_first)
    np.testing.assert_array_equal(applied[1], u_first)  # the first command is held until k = D
    assert not np.allclose(applied[delay + 1], applied[delay])


def test_plant_mismatch_scales_match_params_scaled():
    from quad_env.params import QuadrotorParams

    for base in (None, QuadrotorParams(printed_pitch_row=True)):
        kwargs = {} if base is None else {"plant": base, "nominal": base}
        env = make("QuadTrackingResidual-v0", mass_scale=(0.8, 1.2), inertia_scale=1.1, drag_scale=(0.5, 1.5),
                   **kwargs)
        _, info = env.reset(seed=5)
        m, i, d = info["plant_scales"]
        assert 0.8 <= m <= 1.2 and i == 1.1 and 0.5 <= d <= 1.5
        expected = env.unwrapped.params.plant.scaled(mass=m, inertia=i, drag=d).record()
        lanes = env.unwrapped._batch.lanes.plant
        for name, value in zip(expected._fields, expected):
            assert getattr(lanes, name)[0] == value, name  # the flown plant is QuadrotorParams.scaled
        assert lanes.mass[0] == pytest.approx(0.12 * m)


def test_random_families_vary_per_episode():
    env = make("QuadTrackingResidual-v0", reference=["butterfly", "lissajous"], disturbance="random-hybrid",
               initial_state="random")
    seen, x0s, amps = set(), [], []
    _, info = env.reset(seed=0)
    for _ in range(8):
        seen.add(info["reference"])
        x0s.append(env.unwrapped.state)
        amps.append(env.unwrapped.episode.dist_amplitudes.copy())
        _, info = env.reset()
    assert seen == {"butterfly", "lissajous"}
    assert len({tuple(x) for x in x0s}) == 8 and len({a.tobytes() for a in amps}) == 8
    spread = np.array([0.5] * 3 + [0.3] * 3 + [0.2] * 6)
    for x in x0s:  # drawn around the reference's start
        assert np.all(np.abs(x[:3]) < 3)
    env2 = make("QuadTrackingResidual-v0", initial_state="random", reference="hover")
    env2.reset(seed=1)
    start = env2.unwrapped.reference_row[:12]
    assert np.all(np.abs(env2.unwrapped.state - start) <= spread)


@pytest.mark.parametrize("ranges", [{}, {"per_channel": True}, {"n_terms": 2, "offset_range": (1.0, 2.0)},
                                    {"amplitude_range": (0.0, 4.0), "frequency_range_hz": (0.5, 5.0)}])
def test_random_hybrid_draws_are_those_of_sample_hybrid_disturbance(ranges):
    # the documented draw order: (one reference: no draw), mass scale, then the disturbance
    from gymnasium.utils import seeding

    from quad_env.disturbances import sample_hybrid_disturbance

    env = make("QuadTrackingResidual-v0", disturbance="random-hybrid", disturbance_ranges=ranges,
               mass_scale=(0.9, 1.1))
    for seed in range(5):
        env.reset(seed=seed)
        rng, _ = seeding.np_random(seed)
        rng.uniform(0.9, 1.1)
        d = sample_hybrid_disturbance(rng, **ranges)
        expected = d.as_arrays()
        ep = env.unwrapped.episode
        got = (ep.dist_offset, ep.dist_amplitudes, ep.dist_frequencies, ep.dist_phases)
        for x, y in zip(expected, got):
            np.testing.assert_array_equal(x, y[..., :x.shape[-1]] if x.ndim == 2 else y)
        assert ep.dist_shared == (not ranges.get("per_channel", False))


@pytest.mark.parametrize("per_channel, substeps, onset", [(False, 1, None), (True, 2, 0.3)])
def test_random_disturbance_applied_by_kernel_is_the_drawn_sum_of_sinusoids(per_channel, substeps, onset):
    from quad_env.disturbances import SinusoidSumDisturbance
    from quad_env.envs.vector import QuadTrackingResidualVectorEnv

    vec = QuadTrackingResidualVectorEnv(3, disturbance="random-hybrid", onset=onset, substeps=substeps,
                                        disturbance_ranges={"per_channel": per_channel})
    vec.reset(seed=4)
    b, i = vec.batch, 2
    lanes = b.lanes
    d = SinusoidSumDisturbance(lanes.d_offset[:, i], lanes.d_amplitude[:, :, i], lanes.d_frequency[:, :, i],
                               lanes.d_phase[:, :, i])
    assert bool(lanes.d_shared[i]) == (not per_channel)
    h = 0.01 / substeps
    select = np.zeros(3, dtype=np.bool_)
    select[i] = True
    for k in range(240):  # several re-synchronisations of the rotated sines
        lanes.step[i] = k
        _disturbances_of_drone(b.records, select, i)
        times = k * 0.01 + (np.arange(substeps)[:, None] + np.array([0.0, 0.5, 1.0])) * h
        expected = d.values(times) * (times >= (onset or 0.0))[..., None]
        # the scratch lanes are one block wide: drone i's values sit in column 0 (shifted to i)
        np.testing.assert_allclose(b.scratch.disturbance[..., 0], expected, rtol=0, atol=1e-12)


@numba.njit
def _disturbances_of_drone(data, select, i):
    """kernels._disturbances for drone i alone (``data``: the batch's kernels.EnvRecords), its
    scratch addressed from drone i on."""
    base = data.scratch
    data.scratch = shifted(base, i)
    kernels._disturbances(data, select, i, i + 1)
    data.scratch = base


def test_sensor_noise_reaches_expert_and_agent_but_not_reward():
    clean = make("QuadTrackingResidual-v0")
    noisy = make("QuadTrackingResidual-v0", sensor_noise=(0.01, 0.01, 0.05, 0.05))
    oc, ic = clean.reset(seed=0)
    on, inn = noisy.reset(seed=0)
    assert np.array_equal(clean.unwrapped.state, noisy.unwrapped.state)  # same true start
    assert not np.array_equal(oc, on)  # the agent sees the noise
    assert not np.array_equal(ic["expert_control"], inn["expert_control"])  # so does the expert
    np.testing.assert_array_equal(ic["error"], inn["error"])  # info errors are true errors
    meas = noisy.unwrapped.measured_state - noisy.unwrapped.state
    from quad_env.envs.noise import gaussian_reference

    key = noisy.unwrapped.episode.noise_key
    std = np.repeat([0.01, 0.01, 0.05, 0.05], 3)
    np.testing.assert_allclose(meas, gaussian_reference(key, 0) * std, rtol=1e-9, atol=1e-15)
    for k in range(1, 6):  # and after every step: the noise of step k of the episode's key
        noisy.step(np.zeros(6, dtype=np.float32))
        meas = noisy.unwrapped.measured_state - noisy.unwrapped.state
        np.testing.assert_allclose(meas, gaussian_reference(key, k) * std, rtol=1e-9, atol=1e-15)


def test_counter_based_noise_definition_and_statistics():
    from quad_env.envs.noise import gaussian_noise, gaussian_reference, reference_uniforms

    scipy_special = pytest.importorskip("scipy.special")
    for key in (0, 1, 2**63 + 12345, 2**64 - 1):
        table = gaussian_noise(key, 4, first_step=10)
        for k in range(4):
            np.testing.assert_array_equal(table[k], gaussian_reference(key, 10 + k))
            # the definition: Phi^-1 of the SplitMix64 uniforms (independent Phi^-1 from scipy)
            np.testing.assert_allclose(table[k], scipy_special.ndtri(reference_uniforms(key, 10 + k)),
                                       rtol=1e-14, atol=1e-15)
    big = gaussian_noise(2024, 100000).ravel()  # 1.2 million normals; bounds at about 5 standard errors
    assert abs(big.mean()) < 0.005 and abs(big.std() - 1) < 0.0035 and abs(np.mean(big**4) - 3) < 0.045
    assert abs(np.corrcoef(big[:-1], big[1:])[0, 1]) < 0.005
    from scipy.stats import kstest

    assert kstest(big, "norm").pvalue > 1e-4
    assert np.all(np.isfinite(big))


def test_inverse_normal_cdf_accuracy():
    from quad_env.envs.noise import inverse_normal_cdf

    scipy_special = pytest.importorskip("scipy.special")
    p = np.concatenate([np.linspace(1e-6, 1 - 1e-6, 20001), np.geomspace(1e-300, 0.1, 400),
                        [0.075, 0.0749999, 0.925, 1 - 2.0**-53, 2.0**-54]])
    mine = np.array([inverse_normal_cdf(x) for x in p])
    ref = scipy_special.ndtri(p)
    assert np.max(np.abs(mine - ref) / np.maximum(np.abs(ref), 1e-300)) < 5e-15


# --------------------------------------------------------------------------------------
# Keywords and presets
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    (dict(dt=-1), "dt"), (dict(substeps=0), "substeps"), (dict(reference="nope"), "reference"),
    (dict(disturbance="sin(t"), "missing"), (dict(sensor_noise=[1, 2]), "sensor_noise"),
    (dict(action_delay=-1), "delay"),
    (dict(mass_scale=(1.2, 0.8)), "mass_scale"), (dict(reward_weights={"foo": 1}), "reward_weights"),
    (dict(bogus=1), "unknown keyword"), (dict(residual_scale=2), "QuadTrackingResidual-v0"),
    (dict(preset="nope"), "preset"), (dict(initial_state=[0] * 11), "12"),
])
def test_bad_keywords_raise_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_env_params(False, kwargs)


@pytest.mark.parametrize("residual, kwargs, match", [
    # values of the wrong type: a ValueError that names the keyword (they were TypeErrors, or
    # ValueErrors that did not say which keyword)
    (False, dict(disturbance={"a": 1}), "^disturbance: cannot make a disturbance from dict"),
    (False, dict(disturbance="random-hybrid", disturbance_ranges=[1, 2]), "^disturbance_ranges must be a dict"),
    (True, dict(expert_kwargs=[1]), "^expert_kwargs must be a dict"),
    (False, dict(sensor_noise={"a": 1}), "^sensor_noise must be numbers"),
    (False, dict(sensor_noise=["a"] * 4), "^sensor_noise must be numbers"),
    (False, dict(preset=["residual-benchmark"]), "^unknown preset"),
    (True, dict(expert="cntsmc", expert_kwargs={"k1": "x"}), "k1 must be a finite number > 0, got 'x'"),
    (True, dict(expert="cntsmc", expert_kwargs={"eps2": 0}), "eps2 must be a finite number > 0"),  # (ZeroDivisionError)
    (False, dict(initial_state_order="bogus"), "^initial_state_order must be 'interleaved' or 'grouped'"),
    (True, dict(preset="rotor-residual-benchmark", dynamics="paper"),
     "^preset 'rotor-residual-benchmark' is a scenario of the rotor plant"),
])
def test_keywords_of_the_wrong_kind_are_named_in_a_value_error(residual, kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_env_params(residual, kwargs)


def test_preset_residual_benchmark_and_overrides():
    p = make_env_params(True, {"preset": "residual-benchmark"})
    assert p.reference_names == ("butterfly", "lissajous") and p.dt == 0.01 and p.random_disturbance
    assert p.mass_scale == (0.8, 1.2) and p.inertia_scale == (0.8, 1.2) and p.noise_on
    q = make_env_params(True, {"preset": "residual-benchmark", "sensor_noise": None, "reference": "circle"})
    assert not q.noise_on and q.reference_names == ("circle",) and q.random_disturbance
    env = make("QuadResidualBenchmark-v0")
    assert env.unwrapped.params.preset == "residual-benchmark"


def test_expert_choice_and_parameters():
    p = make_env_params(True, {"expert": "cntsmc", "expert_kwargs": {"k1": 3.0}})
    assert p.expert.name == "cntsmc" and p.expert.k1 == 3.0
    p = make_env_params(True, {"tp": 1.5})
    assert p.expert.tp == 1.5 and p.surface[0] == 1.5 and p.expert.derivative == "designed"
    p = make_env_params(True, {"expert_kwargs": {"derivative": "difference"}})
    assert p.expert.derivative == "difference"
    with pytest.raises(ValueError):
        make_env_params(True, {"expert": "cntsmc", "tp": 1.0})
    from controllers import make_controller
    from controllers.base import Controller

    p = make_env_params(True, {"expert": make_controller("ftrznn", k8=0.5)})
    assert p.expert.k8 == 0.5
    with pytest.raises(ValueError, match="compiled"):
        make_env_params(True, {"expert": Controller()})


def test_an_expert_instance_keeps_its_parameters_and_contradicting_keywords_are_refused():
    """tp and nominal configure the expert the env builds by name; an expert given as a Controller
    is used as it is, so a tp or nominal that is not its own is refused, not dropped (tp=3 with
    ARPTNSMC() once gave an env whose expert and observed surface had T_p = 2)."""
    from controllers import ARPTNSMC, CNTSMC
    from quad_env.params import PAPER_PARAMS

    law = ARPTNSMC(tp=1.5)
    p = make_env_params(True, {"expert": law, "tp": 1.5, "nominal": PAPER_PARAMS})  # its own: accepted
    assert p.expert is law and p.surface[0] == 1.5 and p.nominal == PAPER_PARAMS
    with pytest.raises(ValueError, match=r"^tp=3 is not the expert's own T_p \(1.5\)"):
        make_env_params(True, {"expert": law, "tp": 3.0})
    with pytest.raises(ValueError, match="^tp applies to the ARPTNSMC experts only, not to CNTSMC"):
        make_env_params(True, {"expert": CNTSMC(), "tp": 2.0})  # as for expert="cntsmc"
    heavier = PAPER_PARAMS.scaled(mass=2.0)
    with pytest.raises(ValueError, match="^nominal is not the expert's own nominal model"):
        make_env_params(True, {"expert": CNTSMC(), "nominal": heavier})
    assert make_env_params(True, {"expert": CNTSMC(nominal=heavier), "nominal": heavier}).nominal == heavier


def test_describe_params_is_json_ready():
    import json

    from quad_env.envs.core import describe_params

    text = json.dumps(describe_params(make_env_params(True, {"preset": "residual-benchmark"})))
    assert '"random-hybrid"' in text and '"lissajous"' in text


# --------------------------------------------------------------------------------------
# Rendering
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", IDS)
def test_render_rgb_array(env_id):
    env = make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(20):
        env.step(env.action_space.sample() * 0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] > 100 and frame.shape[1] > 100 and frame.std() > 5  # something is drawn
    env.close()
    env.close()  # closing twice is allowed


def test_the_phases_records_do_not_depend_on_the_expert():
    """The phases that do not use the expert take kernels.EnvRecords: its numba type must be the
    same for every expert and discretisation (those phases then compile once per plant, and an
    environment with another expert compiles its expert's phase and the block loop only)."""
    from numba import typeof

    batches = [make("QuadTrackingResidual-v0").unwrapped._batch,
               make("QuadTrackingResidual-v0", expert="cntsmc",
                    expert_kwargs={"discretization": "implicit"}).unwrapped._batch,
               make("QuadTracking-v0").unwrapped._batch]
    assert len({typeof(b.records) for b in batches}) == 1
    assert len({typeof(b.data) for b in batches}) == 3  # (the block loop's data: one type per expert)
