"""Tests of the batched vector environments and the Stable-Baselines3 adapter.

The central claim: the vector environment with N drones equals N single environments
seeded as Gymnasium's SyncVectorEnv seeds them (sub-environment i gets seed + i), step for
step, autoresets included.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import quad_env  # noqa: F401
from quad_env.envs.vector import QuadTrackingResidualVectorEnv, QuadTrackingVectorEnv

KNOBS = dict(preset="residual-benchmark", drag_scale=(0.7, 1.3), substeps=2)
# ARPTNSMC diverges within a few steps under a one-step action delay at 100 Hz; CNTSMC copes.
DELAY_KNOBS = dict(KNOBS, action_delay=1, expert="cntsmc")


def sync_and_vector(env_id, n, max_steps, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", max_episode_steps=max_steps, **kwargs)
        vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                           max_episode_steps=max_steps, **kwargs)
    return sync, vec


def assert_same_step(a, b, keys):
    for x, y in zip(a[:4], b[:4]):
        np.testing.assert_array_equal(x, y)
    for key in keys:
        np.testing.assert_array_equal(a[4][key], b[4][key], err_msg=key)


@pytest.mark.parametrize("env_id, kwargs, keys", [
    ("QuadTrackingResidual-v0", KNOBS,
     ("error", "error_norm", "control", "expert_control", "residual_acceleration", "diverged", "time")),
    ("QuadTrackingResidual-v0", DELAY_KNOBS, ("error", "error_norm", "control", "expert_control", "diverged")),
    # random actions leave a small safe box: terminations at various steps, then autoresets
    ("QuadTracking-v0", dict(reference="random", initial_state="random", safe_box={"position": 0.45},
                             sensor_noise=0.01, disturbance="random-hybrid"), ("error", "control", "diverged")),
])
def test_vector_equals_sync_vector_env(env_id, kwargs, keys):
    n, max_steps = 4, 12
    sync, vec = sync_and_vector(env_id, n, max_steps, **kwargs)
    assert vec.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs_s, info_s = sync.reset(seed=42)
    obs_v, info_v = vec.reset(seed=42)
    np.testing.assert_array_equal(obs_s, obs_v)
    np.testing.assert_array_equal(info_s["error"], info_v["error"])
    rng = np.random.default_rng(0)
    ended = resets = terminated = 0
    for _ in range(40):
        actions = rng.uniform(-1, 1, (n, 6)).astype(np.float32)
        out_s = sync.step(actions)
        out_v = vec.step(actions)
        assert_same_step(out_s, out_v, keys)
        ended += int(np.sum(out_v[2] | out_v[3]))
        terminated += int(np.sum(out_v[2]))
        resets += int(np.sum(~(out_v[2] | out_v[3]) & (out_v[1] == 0)))
    assert ended >= n * 2 and resets >= n  # several episodes ended and were autoreset
    if env_id == "QuadTracking-v0":
        assert terminated >= 2  # terminations happened, not only truncations
    sync.close()
    vec.close()


def assert_same_info(sync_info, vec_info, where=""):
    """The same keys and "_" masks as SyncVectorEnv's info, and the same values where they are set."""
    assert set(vec_info) == set(sync_info), where
    for key, value in sync_info.items():
        if key.startswith("_"):
            np.testing.assert_array_equal(vec_info[key], value, err_msg=where + key)
        elif isinstance(value, dict):
            assert_same_info(value, vec_info[key], where + key + ".")
        else:
            for i in np.flatnonzero(sync_info["_" + key]):  # (the single env's plant_scales is a tuple)
                np.testing.assert_array_equal(np.asarray(vec_info[key][i]), np.asarray(value[i]),
                                              err_msg=f"{where}{key}[{i}]")


@pytest.mark.parametrize("mode", list(AutoresetMode))
@pytest.mark.parametrize("env_id, kwargs", [
    ("QuadTrackingResidual-v0", KNOBS),
    ("QuadTracking-v0", dict(reference="random", initial_state="random", safe_box={"position": 0.45},
                             sensor_noise=0.01, disturbance="random-hybrid")),
])
def test_every_info_entry_and_mask_is_sync_vector_envs_in_every_autoreset_mode(env_id, kwargs, mode):
    """Every autoreset mode: the same observations, rewards and flags as SyncVectorEnv, and the
    same info: its keys, its "_" masks and its values where they are set. A drone reset in a
    step (NextStep: the step after its end; SameStep: the step of its end) has its reset's info
    there (with ``reference`` and ``plant_scales``), its last step's in ``final_info``; a masked
    reset's info is set for the drones it reset only."""
    n, max_steps = 4, 12
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", max_episode_steps=max_steps,
                            vector_kwargs=dict(autoreset_mode=mode), **kwargs)
        vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                           max_episode_steps=max_steps, autoreset_mode=mode, **kwargs)
    assert vec.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"] == mode
    out_s, out_v = sync.reset(seed=42), vec.reset(seed=42)
    np.testing.assert_array_equal(out_s[0], out_v[0])
    assert_same_info(out_s[1], out_v[1], "reset: ")
    rng = np.random.default_rng(0)
    resets = 0
    for step in range(40):
        actions = rng.uniform(-1, 1, (n, 6)).astype(np.float32)
        out_s, out_v = sync.step(actions), vec.step(actions)
        for x, y in zip(out_s[:4], out_v[:4]):
            np.testing.assert_array_equal(x, y)
        assert_same_info(out_s[4], out_v[4], f"step {step}: ")
        done = out_v[2] | out_v[3]
        resets += int("reference" in out_v[4])
        if mode == AutoresetMode.DISABLED and done.any():
            out_s, out_v = (env.reset(options={"reset_mask": done.copy()}) for env in (sync, vec))
            np.testing.assert_array_equal(out_s[0], out_v[0])
            assert_same_info(out_s[1], out_v[1], f"masked reset after step {step}: ")
            resets += 1
    assert resets >= 3  # drones were reset in several steps
    sync.close()
    vec.close()


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_a_reset_leaves_the_arrays_the_last_step_handed_out_as_they_were(mode):
    """The step's arrays are the caller's (``DroneBatch.renew_outputs``): a reset after it, of
    some drones (the Disabled mode's way to go on) or of all, writes new ones."""
    n = 3
    vec = QuadTrackingVectorEnv(n, max_episode_steps=4, autoreset_mode=mode)
    vec.reset(seed=5)
    for full in (False, True):
        for _ in range(4):
            out = vec.step(np.full((n, 6), 0.5))
        assert out[3].all()  # (every episode truncated at this step)
        held = [out[0].copy(), out[1].copy(), out[2].copy(), out[3].copy(),
                {k: np.copy(v) for k, v in out[4].items() if not isinstance(v, dict)}]
        vec.reset(options=None if full else {"reset_mask": np.array([True, False, True])})
        for a, b in zip(out[:4], held[:4]):
            np.testing.assert_array_equal(a, b)
        for key, value in held[4].items():
            for a, b in zip(out[4][key], value):  # (final_obs: an object array of observations)
                np.testing.assert_array_equal(a, b, err_msg=key)
        if not full:
            vec.reset()


def test_vector_drone_equals_single_env_seeded_seed_plus_i():
    n = 3
    vec = QuadTrackingResidualVectorEnv(n, **DELAY_KNOBS)
    obs_v, _ = vec.reset(seed=100)
    singles = [gym.make("QuadTrackingResidual-v0", **DELAY_KNOBS) for _ in range(n)]
    obs_s = [env.reset(seed=100 + i)[0] for i, env in enumerate(singles)]
    np.testing.assert_array_equal(obs_v, np.stack(obs_s))
    assert vec.np_random_seeds == (100, 101, 102)
    rng = np.random.default_rng(1)
    live = np.ones(n, dtype=bool)
    for _ in range(30):
        a = 0.3 * rng.uniform(-1, 1, (n, 6))
        ov, rv, tv, trv, iv = vec.step(a)
        for i, env in enumerate(singles):
            if not live[i]:
                continue
            o, r, t, tr, info = env.step(a[i])
            np.testing.assert_array_equal(ov[i], o)
            assert rv[i] == r and tv[i] == t and trv[i] == tr
            assert iv["error_norm"][i] == info["error_norm"] and iv["time"][i] == info["time"]
            np.testing.assert_array_equal(iv["expert_control"][i], info["expert_control"])
            np.testing.assert_array_equal(vec.batch.x[i], env.unwrapped.state)
            live[i] = not (t or tr)
    assert live.any()


def test_partial_reset_leaves_the_other_drones_and_their_expert_as_they_were():
    """reset(options={"reset_mask": ...}) mid-episode: the compiled call runs the expert on the
    drones it leaves alone too, and must put back their expert's state (its integral, previous
    s and v), or their next steps would differ from single envs that were never reset."""
    n = 3
    vec = QuadTrackingResidualVectorEnv(n, **KNOBS)
    vec.reset(seed=7)
    singles = [gym.make("QuadTrackingResidual-v0", **KNOBS) for _ in range(n)]
    for i, env in enumerate(singles):
        env.reset(seed=7 + i)
    rng = np.random.default_rng(3)
    for step in range(12):
        if step == 5:
            vec.reset(options={"reset_mask": np.array([False, True, False])})
            singles[1].reset()
        a = 0.3 * rng.uniform(-1, 1, (n, 6))
        ov, rv, *_ , iv = vec.step(a)
        for i in (0, 2):
            o, r, *_ , info = singles[i].step(a[i])
            np.testing.assert_array_equal(ov[i], o)
            np.testing.assert_array_equal(iv["expert_control"][i], info["expert_control"])
            assert rv[i] == r


def test_same_step_autoreset_and_final_obs():
    n = 3
    vec = QuadTrackingVectorEnv(n, max_episode_steps=5, autoreset_mode="SameStep")
    single = gym.make("QuadTracking-v0", max_episode_steps=5)
    vec.reset(seed=0)
    single.reset(seed=0)
    for _ in range(5):
        obs, r, te, tr, info = vec.step(np.zeros((n, 6)))
        o1, *_, t1, i1 = single.step(np.zeros(6))
    assert tr.all() and not te.any()
    np.testing.assert_array_equal(info["final_obs"][0], o1)  # the last observation of the episode
    np.testing.assert_array_equal(info["final_info"]["error"][0], i1["error"])
    o_reset, _ = single.reset()
    np.testing.assert_array_equal(obs[0], o_reset)  # already the next episode's first observation
    assert np.all(vec.batch.step_count == 0)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_a_pickled_vector_env_steps_as_the_original_bit_for_bit(mode):
    """pickle and copy.deepcopy of the vector env mid-run: the copies take the original's steps
    from the same actions, autoresets included (drawn from the copied per-drone generators)."""
    import copy
    import pickle

    def run(env, seed, steps):
        rng = np.random.default_rng(seed)
        out = []
        for _ in range(steps):
            obs, r, te, tr, info = env.step(rng.uniform(-1, 1, (5, 6)).astype(np.float32))
            out.append((obs, r, te, tr, info["error"], info["control"], info["expert_control"]))
        return out

    env = QuadTrackingResidualVectorEnv(5, autoreset_mode=mode, max_episode_steps=30, **DELAY_KNOBS)
    env.reset(seed=8)
    run(env, 0, 13)
    twins = (pickle.loads(pickle.dumps(env)), copy.deepcopy(env))
    reference = run(env, 1, 70)  # (30-step episodes: every drone autoresets twice)
    assert sum(bool(row[3].any()) for row in reference) >= 2
    for twin in twins:
        assert twin.batch is not env.batch
        for row_a, row_b in zip(reference, run(twin, 1, 70)):
            for x, y in zip(row_a, row_b):
                assert np.array_equal(x, y)


def test_disabled_autoreset_needs_reset_mask():
    vec = QuadTrackingVectorEnv(2, max_episode_steps=2, autoreset_mode="Disabled")
    vec.reset(seed=0)
    vec.step(np.zeros((2, 6)))
    _, _, _, tr, _ = vec.step(np.zeros((2, 6)))
    assert tr.all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        vec.step(np.zeros((2, 6)))
    vec.reset(options={"reset_mask": np.array([True, True])})
    vec.step(np.zeros((2, 6)))


def test_vector_invalid_actions_raise():
    vec = QuadTrackingResidualVectorEnv(2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"^actions must have shape \(2, 6\), got \(6,\)$"):
        vec.step(np.zeros(6))
    with pytest.raises(ValueError, match=r"^actions must be numbers of shape \(2, 6\), got str$"):
        vec.step("up")
    a = np.zeros((2, 6))
    a[1, 3] = np.nan
    with pytest.raises(ValueError, match=r"^actions has a non-finite entry nan at drone 1, channel 3$"):
        vec.step(a)
    a = np.zeros((2, 6), dtype=np.float32)  # the fast path's buffer copy, then the full check
    a[0, 5] = np.inf
    with pytest.raises(ValueError, match=r"^actions has a non-finite entry inf at drone 0, channel 5$"):
        vec.step(a)
    big = np.full((2, 6), 1e308)  # a sum that overflows, of finite entries: accepted (clipped to 1)
    with np.errstate(over="ignore"):
        vec.step(big)


def test_make_vec_vector_entry_point_and_default_mode():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        envs = gym.make_vec("QuadTrackingResidual-v0", num_envs=8, vectorization_mode="vector_entry_point")
    assert isinstance(envs.unwrapped, QuadTrackingResidualVectorEnv)
    assert envs.num_envs == 8 and envs.observation_space.shape == (8, 45) and envs.action_space.shape == (8, 6)
    assert envs.unwrapped.params.horizon == 1000  # max_episode_steps of the registration
    obs, _ = envs.reset(seed=0)
    assert obs in envs.observation_space
    obs, r, te, tr, info = envs.step(envs.action_space.sample())
    assert obs.shape == (8, 45) and r.shape == (8,) and info["error"].shape == (8, 6)
    envs.close()
    default = gym.make_vec("QuadTracking-v0", num_envs=2)  # the vector entry point is the default
    assert isinstance(default.unwrapped, QuadTrackingVectorEnv)


def test_vector_render_rgb_array():
    vec = QuadTrackingVectorEnv(2, render_mode="rgb_array")
    vec.reset(seed=0)
    for _ in range(5):
        vec.step(np.zeros((2, 6)))
    (frame,) = vec.render()
    assert frame.dtype == np.uint8 and frame.shape[2] == 3
    vec.close()


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_the_rendered_path_is_drone_0s_current_episode(mode):
    """The frame draws drone 0's path since its episode began, as a single env's does (its path
    restarts at the reset), whichever autoreset mode reset it; a video of the frames plays in
    simulated time (``render_fps``: one frame per control step)."""
    vec = QuadTrackingVectorEnv(2, render_mode="rgb_array", duration=0.1, autoreset_mode=mode)
    single = gym.make("QuadTracking-v0", render_mode="rgb_array", duration=0.1)
    assert vec.metadata["render_fps"] == single.metadata["render_fps"] == 100  # (dt = 0.01 s)
    assert gym.make("QuadTracking-v0", dt=0.02).metadata["render_fps"] == 50
    vec.reset(seed=4)
    single.reset(seed=4)
    for _ in range(25):
        vec.step(np.zeros((2, 6)))
        if mode == AutoresetMode.NEXT_STEP and single.unwrapped._over:
            single.reset()  # (NextStep: the step after the episode's end resets)
            continue
        *_, terminated, truncated, _ = single.step(np.zeros(6))
        if mode == AutoresetMode.SAME_STEP and (terminated or truncated):
            single.reset()
    assert 1 < len(vec._path) < 12  # (an episode of 10 steps)
    np.testing.assert_array_equal(np.array(vec._path), np.array(single.unwrapped._path))
    vec.close()


# --------------------------------------------------------------------------------------
# Stable-Baselines3 adapter
# --------------------------------------------------------------------------------------
def test_sb3_adapter_semantics():
    pytest.importorskip("stable_baselines3")
    from quad_env.envs.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("QuadTracking-v0", num_envs=3, max_episode_steps=4)
    venv.seed(7)
    obs = venv.reset()
    single = gym.make("QuadTracking-v0", max_episode_steps=4)
    o0, _ = single.reset(seed=7)
    np.testing.assert_array_equal(obs[0], o0)
    for _ in range(4):
        obs, rew, done, infos = venv.step(np.zeros((3, 6), dtype=np.float32))
        o1, r1, *_ = single.step(np.zeros(6))
        assert rew.dtype == np.float32 and rew[0] == np.float32(r1)
    assert done.all()
    assert all(i["TimeLimit.truncated"] for i in infos)
    np.testing.assert_array_equal(infos[0]["terminal_observation"], o1)
    assert infos[0]["episode"]["l"] == 4
    assert infos[0]["diverged"] is False and "error_norm" not in infos[0]
    assert venv.get_attr("render_mode") == [None] * 3
    venv.close()
    full = make_sb3_vec_env("QuadTrackingResidual-v0", num_envs=2, full_info=True)
    full.reset()
    _, _, _, infos = full.step(np.zeros((2, 6), dtype=np.float32))
    assert isinstance(infos[1]["error_norm"], float) and infos[1]["expert_control"].shape == (6,)
    assert infos[1]["TimeLimit.truncated"] is False


def test_sb3_adapter_hands_out_a_finished_drones_last_step_info():
    """SB3's convention (DummyVecEnv): a finished sub-environment's info is its last step's, with
    ``terminal_observation``; the vector env under the adapter puts that step's info in
    ``final_info`` and its new episode's in the info."""
    pytest.importorskip("stable_baselines3")
    from quad_env.envs.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("QuadTracking-v0", num_envs=2, full_info=True)
    venv.seed(3)
    venv.reset()
    single = gym.make("QuadTracking-v0")
    single.reset(seed=3)
    action = np.ones((2, 6), dtype=np.float32)
    for _ in range(1000):
        _, _, done, infos = venv.step(action)
        o1, _, terminated, truncated, i1 = single.step(action[0])
        if done[0]:
            break
    assert terminated and not truncated and i1["diverged"]
    d = infos[0]
    assert d["diverged"] is True and d["TimeLimit.truncated"] is False
    np.testing.assert_array_equal(d["terminal_observation"], o1)
    np.testing.assert_array_equal(d["error"], i1["error"])
    np.testing.assert_array_equal(d["control"], i1["control"])
    assert d["error_norm"] == i1["error_norm"]
    venv.close()


def test_sb3_adapter_says_it_monitors_and_acts_on_all_drones_at_once():
    """env_is_wrapped(Monitor) is what monitor=True makes true (SB3's evaluate_policy then reads
    the episode records); set_attr / env_method act on the one batched environment, so indices
    that select only some drones are refused; set_options reaches the vector env's reset."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.monitor import Monitor

    from quad_env.envs.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("QuadTracking-v0", num_envs=3, max_episode_steps=4)
    assert venv.env_is_wrapped(Monitor) == [True] * 3 and venv.env_is_wrapped(Monitor, indices=[1]) == [True]
    assert venv.env_is_wrapped(gym.wrappers.RecordEpisodeStatistics) == [False] * 3
    assert make_sb3_vec_env("QuadTracking-v0", num_envs=2, monitor=False).env_is_wrapped(Monitor) == [False] * 2
    venv.set_attr("label", "all", indices=[0, 1, 2])
    assert venv.get_attr("label") == ["all"] * 3
    assert venv.env_method("__getattribute__", "label") == ["all"] * 3
    with pytest.raises(ValueError, match="select only some"):
        venv.set_attr("label", "one", indices=[1])
    with pytest.raises(ValueError, match="select only some"):
        venv.env_method("__getattribute__", "label", indices=1)
    assert venv.get_attr("label") == ["all"] * 3
    # options: drone 1 alone is reset; the others go on with their episodes (and their counts)
    venv.seed(7)
    first = venv.reset()
    for _ in range(2):
        obs, *_ = venv.step(np.full((3, 6), 0.3, dtype=np.float32))
    assert not np.array_equal(obs[0], first[0])
    venv.set_options({"reset_mask": np.array([False, True, False])})
    venv.seed(7)
    again = venv.reset()
    np.testing.assert_array_equal(again[1], first[1])
    np.testing.assert_array_equal(again[[0, 2]], obs[[0, 2]])
    for _ in range(2):
        _, _, done, infos = venv.step(np.zeros((3, 6), dtype=np.float32))
    assert done.tolist() == [True, False, True] and infos[0]["episode"]["l"] == 4
    venv.set_options([{"reset_mask": np.array([True, False, False])}, {}, {}])
    with pytest.raises(ValueError, match="one options dict"):
        venv.reset()
    venv.close()


def test_sb3_sac_learns_on_adapter_smoke(tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecMonitor

    from quad_env.envs.sb3 import make_sb3_vec_env

    venv = VecMonitor(make_sb3_vec_env("QuadTrackingResidual-v0", num_envs=4, monitor=False,
                                       preset="residual-benchmark", max_episode_steps=50))
    model = SAC("MlpPolicy", venv, learning_starts=50, batch_size=32, train_freq=1, gradient_steps=1,
                policy_kwargs={"net_arch": [32, 32]}, seed=0, verbose=0)
    model.set_logger(configure(str(tmp_path), []))  # (SB3's default logger makes a folder in /tmp per learn)
    model.learn(200)
    assert model.num_timesteps >= 200
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (4, 6) and np.all(np.abs(action) <= 1)
    assert len(model.ep_info_buffer) > 0


def test_env_benchmark_returns_the_documented_fields(monkeypatch):
    from quad_env.envs import benchmark

    assert benchmark._single_env_rate(50, 1) > 0 and benchmark._vector_rate(8, 3, 1) > 0  # they run
    monkeypatch.setattr(benchmark, "_single_env_rate", lambda steps, repeats: 5.0e4)
    monkeypatch.setattr(benchmark, "_vector_rate", lambda n, steps, repeats, **kw: 1.0e6 + n)
    monkeypatch.setattr(benchmark, "_interleaved_rates",
                        lambda n, steps, repeats, target: (1.0e6 + n, 3.0e6 + n, 0.3 + n))
    out = benchmark.run_env_benchmarks(quick=True)
    assert out["env_steps_per_s"] == 5.0e4
    assert [e["n"] for e in out["vector_env"]] == [64, 1024, 4096]
    assert out["vector_env"][2]["drone_steps_per_s"] == 1.0e6 + 4096
    assert out["vector_env"][2]["closed_loop_drone_steps_per_s"] == 3.0e6 + 4096
    assert out["vector_env"][2]["ratio"] == 0.3 + 4096
    assert out["residual_benchmark_drone_steps_per_s"] > 0


def test_the_env_benchmark_alternates_vector_env_and_closed_loop_runs(monkeypatch):
    """The vector env's runs and the closed loop's alternate, so their ratio (issue 13) is taken
    in the same minute: after one calibration run of each, each of the vector env's runs is
    followed by one of the closed loop over the calibrated horizon; the ratio is the median of
    the rounds' paired ratios."""
    import quad_env.benchmark
    from quad_env.envs import benchmark

    order = []
    closed_rates = iter([9.9e6, 2.0e6, 1.0e6, 4.0e6])  # calibration, then the three rounds

    def fake_measure(n, *, steps=None, **kw):
        order.append(("closed", n, steps))
        return next(closed_rates), 77

    step = QuadTrackingResidualVectorEnv.step

    def counted_step(self, actions):
        order.append(("vector", self.num_envs))
        return step(self, actions)

    monkeypatch.setattr(quad_env.benchmark, "measure", fake_measure)
    monkeypatch.setattr(QuadTrackingResidualVectorEnv, "step", counted_step)
    timed = iter([1.0e6, 3.0e6, 1.0e6, 2.0e6])  # the vector env's calibration run, then its rounds
    monkeypatch.setattr(benchmark, "_timed_vector_run", lambda envs, actions, steps, seed: (
        order.append(("vector run", steps)), next(timed))[1])
    from quad_env.envs.batch import PLAN_TRIALS

    vector, closed, ratio = benchmark._interleaved_rates(8, 2, 3, 1e-5)
    assert vector == 2.0e6 and closed == 2.0e6
    assert ratio == pytest.approx(1.0)  # median of 3/2, 1/1, 2/4 (the medians' ratio would say 1 too)
    warm = 2 * (PLAN_TRIALS + 1)  # warm-up steps, in which the batch times its plans (DroneBatch.plan)
    assert order[:warm] == [("vector", 8)] * warm and order[warm] == ("closed", 8, None)  # then calibration
    assert order[warm + 1] == ("vector run", 2)  # the vector env's calibration, at the given steps
    # 1e-5 s at 1e6 drone-steps/s is a step and a bit: the given 2 steps are the least
    assert order[warm + 2:] == [("vector run", 2), ("closed", 8, 77)] * 3
    # runs of about target seconds, at most one episode (10 s at 100 Hz: 999 steps)
    order.clear()
    closed_rates = iter([1.0] * 4)
    timed = iter([8.0e3, 1.0, 1.0, 1.0])  # 8e3 drone-steps/s = 1e3 steps/s of 8 drones
    benchmark._interleaved_rates(8, 2, 3, 0.5)
    assert [o[1] for o in order if o[0] == "vector run"] == [2, 500, 500, 500]
    order.clear()
    closed_rates = iter([1.0] * 4)
    timed = iter([8.0e3, 1.0, 1.0, 1.0])
    benchmark._interleaved_rates(8, 2, 3, 5.0)
    assert [o[1] for o in order if o[0] == "vector run"] == [2, 999, 999, 999]


def test_the_readme_table_judges_the_vector_env_against_the_closed_loop_of_its_alternating_runs(
        monkeypatch, tmp_path):
    import json

    import quad_env.benchmark
    import quad_env.docblocks

    run = {"single_drone_steps_per_s": 3.0e5, "batch": [{"n": 4096, "drone_steps_per_s": 5.0e6}],
           "peak_memory_mb": 100.0, "threads": 2, "env_steps_per_s": 7.0e4,
           "vector_env": [{"n": 4096, "drone_steps_per_s": 3.0e6, "closed_loop_drone_steps_per_s": 4.0e6}]}
    saved = tmp_path / quad_env.benchmark.BENCH_DATA
    saved.parent.mkdir(parents=True)
    saved.write_text(json.dumps(run))
    monkeypatch.setattr(quad_env.docblocks, "ROOT", tmp_path)
    table = quad_env.benchmark.readme_table()
    assert "alternating with the closed loop's, 4.00 M): 0.75 ×, met" in table  # 3 M / 4 M, not 3 M / 5 M
    run["vector_env"][0]["ratio"] = 0.69  # the median of the paired ratios, where the run has it
    saved.write_text(json.dumps(run))
    assert ("median of the paired ratios of runs alternating with the closed loop's, 4.00 M): 0.69 ×, "
            "**not met**") in quad_env.benchmark.readme_table()
    del run["vector_env"][0]["ratio"]
    del run["vector_env"][0]["closed_loop_drone_steps_per_s"]  # a run before the key: the batch row's
    saved.write_text(json.dumps(run))
    assert "at 4096: 0.60 ×, **not met**" in quad_env.benchmark.readme_table()


def test_padded_lane_arrays_change_no_drone():
    """From 505 drones the lane arrays are wider than N (quad_env.loop.lane_width): the drones'
    numbers are those of single environments all the same, the views N rows long."""
    from quad_env.loop import lane_width

    n = 520
    assert lane_width(n) > n and (lane_width(n) // 8) % 64 == 16
    vec = QuadTrackingResidualVectorEnv(n, **DELAY_KNOBS)
    assert vec.batch.width == lane_width(n) and vec.batch.lanes.x.shape[1] == lane_width(n)
    obs_v, _ = vec.reset(seed=7)
    picks = (0, 257, n - 1)
    singles = {i: gym.make("QuadTrackingResidual-v0", **DELAY_KNOBS) for i in picks}
    for i, env in singles.items():
        np.testing.assert_array_equal(obs_v[i], env.reset(seed=7 + i)[0])
    rng = np.random.default_rng(2)
    for _ in range(5):
        a = 0.3 * rng.uniform(-1, 1, (n, 6))
        ov, rv, *_ = vec.step(a)
        assert vec.batch.x.shape[0] == n and vec.batch.uexp.shape[0] == n
        for i, env in singles.items():
            o, r, *_ = env.step(a[i])
            np.testing.assert_array_equal(ov[i], o)
            assert rv[i] == r
            np.testing.assert_array_equal(vec.batch.x[i], env.unwrapped.state)


def test_vector_env_numbers_do_not_depend_on_the_threads():
    """Each thread has its own block-wide scratch (DroneBatch.thread_data): one or two threads,
    the same numbers, bit for bit (blocks of 65 drones, several per thread)."""
    import numba

    n, runs = 520, []
    before = numba.get_num_threads()
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            vec = QuadTrackingResidualVectorEnv(n, **DELAY_KNOBS)
            out = [vec.reset(seed=3)[0]]
            rng = np.random.default_rng(4)
            for _ in range(6):
                out.extend(vec.step(0.3 * rng.uniform(-1, 1, (n, 6)))[:2])
            out.append(vec.batch.x.copy())
            runs.append(out)
            assert len(vec.batch.thread_data(threads)) == threads
    finally:
        numba.set_num_threads(before)
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


def _recorded_run(env_id, kwargs, plan=None, handoff="served", pause_every=0, **config_fields) -> list:
    """What a vector env of 40 drones hands out over 150 steps of random actions from a seeded
    reset (episodes of 60 steps, so autoresets included), and its final states; its kernel
    record (EnvConfig) must have the values ``config_fields`` give; ``plan`` fixes its batch's
    plan (DroneBatch.plan; None: the batch times the two), ``handoff`` the parallel plan's
    hand-off (DroneBatch.handoff); with ``pause_every`` k, every k-th step waits until the
    helper threads of the parallel plan have returned to the pool (they are woken again)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vec = gym.make_vec(env_id, num_envs=40, vectorization_mode="vector_entry_point", max_episode_steps=60,
                           **kwargs)
    for field, value in config_fields.items():
        assert getattr(vec.unwrapped.batch.config, field) is value, field
    batch = vec.unwrapped.batch
    if plan is not None:
        batch.plan = plan
    batch.handoff = handoff
    out = [vec.reset(seed=11)[0]]
    rng = np.random.default_rng(5)
    for k in range(150):
        if pause_every and k % pause_every == 0 and batch._served is not None:
            _wait_for_helpers(batch._served[1])
        obs, reward, terminated, truncated, info = vec.step(rng.uniform(-1.2, 1.2, vec.action_space.shape))
        out += [obs, reward, terminated, truncated, info["error"], info["control"]]
    out.append(vec.unwrapped.batch.x.copy())
    vec.close()
    return out


@pytest.mark.parametrize("env_id, kwargs", [
    ("QuadTrackingResidual-v0", dict(mass_scale=1.1, drag_scale=0.9, sensor_noise=(0.01, 0.01, 0.02, 0.02),
                                     disturbance="random-hybrid", residual_filter=0.5)),
    ("QuadTracking-v0", dict(dynamics="rotors", vehicle="crazyflie", dt=0.01, motor_tau=0.03)),
])
def test_a_plant_shared_by_all_drones_steps_as_one_plant_per_drone(env_id, kwargs, monkeypatch):
    """Where the configuration draws none of the plant's parameters the plant step reads one
    record of scalars for all drones (quad_env.envs.episode.fixed_plant, EnvConfig.plant), the
    closed loop's fast path: the same numbers, bit for bit, as the drones' own records,
    autoresets included."""
    import quad_env.envs.episode as episode_module

    runs = []
    for shared in (True, False):
        if not shared:
            monkeypatch.setattr(episode_module, "fixed_plant", lambda params: None)
        runs.append(_recorded_run(env_id, kwargs, shared_plant=shared))
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("env_id, kwargs", [
    ("QuadTrackingResidual-v0", {}),
    ("QuadTracking-v0", dict(dynamics="rotors", vehicle="crazyflie", dt=0.01, motor_tau=0.03, action_delay=1)),
])
def test_an_undisturbed_env_skips_the_disturbance_phase_with_the_same_numbers(env_id, kwargs, monkeypatch):
    """Without a disturbance (the environments' default) the kernel skips the disturbance phase
    (EnvConfig.disturbed is False) and the plant adds the zeros its scratch was made with: the
    same numbers, bit for bit, as the phase writing the all-zero table at every step."""
    import quad_env.envs.batch as batch_module

    build = batch_module.build_config
    runs = []
    for disturbed in (False, True):
        if disturbed:
            monkeypatch.setattr(batch_module, "build_config", lambda params: build(params)._replace(disturbed=True))
        runs.append(_recorded_run(env_id, kwargs, disturbed=disturbed))
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("env_id, kwargs", [
    ("QuadTrackingResidual-v0", DELAY_KNOBS),
    ("QuadTracking-v0", dict(dynamics="rotors", vehicle="crazyflie", dt=0.01, motor_tau=(0.01, 0.05),
                             action_delay=1, sensor_noise=(0.01, 0.01, 0.02, 0.02))),
])
def test_the_serial_and_the_parallel_plan_give_the_same_numbers(env_id, kwargs):
    """A vector env's batch runs serially (one thread, blocks of up to 128 drones) or in parallel
    (all threads, narrower blocks: 10 drones here, in a scratch 40 wide), whichever it timed
    faster (DroneBatch.plan), and in parallel hands its blocks to helper threads that serve
    successive calls or to a thread pool at every call (DroneBatch.handoff): the same numbers,
    bit for bit, autoresets included, also when the helpers return to the pool between steps
    and are woken again."""
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("the parallel plan needs two threads")
    serial = _recorded_run(env_id, kwargs, plan="serial")
    for handoff, pause_every in (("served", 0), ("served", 7), ("pool", 0)):
        run = _recorded_run(env_id, kwargs, plan="parallel", handoff=handoff, pause_every=pause_every)
        for a, b in zip(serial, run):
            np.testing.assert_array_equal(a, b)


def _wait_for_helpers(served, timeout=10.0):
    """Until every helper of ``served`` (quad_env.parallel.ServedBlocks) has returned to the pool
    (an error if one has not within ``timeout`` seconds, or failed)."""
    for future in served._helpers.values():
        future.result(timeout=timeout)


def test_an_invalid_handoff_is_an_error():
    vec = QuadTrackingResidualVectorEnv(4)
    with pytest.raises(ValueError, match="handoff must be one of served, pool"):
        vec.batch.handoff = "threads"
    vec.close()


def test_a_vector_env_times_both_plans_then_keeps_the_faster(monkeypatch):
    import numba

    import quad_env.envs.batch as batch_module

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("the plans differ only with two threads")
    before = numba.get_num_threads()
    numba.set_num_threads(2)
    try:
        vec = QuadTrackingResidualVectorEnv(40)
        batch = vec.batch
        assert batch.plan is None and batch.block == 40 and batch.parallel_block(2) == 10
        ran = []
        run = batch._run
        monkeypatch.setattr(batch, "_run", lambda plan, *args: (ran.append(plan), run(plan, *args)))
        monkeypatch.setattr(batch_module, "faster_plan", lambda trials: "parallel")
        vec.reset(seed=0)
        calls = 2 * (batch_module.PLAN_TRIALS + 1)
        for _ in range(calls + 3):
            vec.step(np.zeros((40, 6)))
        assert ran[:calls] == ["serial"] * (calls // 2) + ["parallel"] * (calls // 2)  # a run of each
        assert ran[calls:] == ["parallel"] * 4 and batch.plan == "parallel"
        assert {len(t) for t in batch._trials.values()} == {batch_module.PLAN_TRIALS + 1}
        batch.plan = "serial"
        vec.step(np.zeros((40, 6)))
        assert ran[-1] == "serial"
        with pytest.raises(ValueError, match="plan must be one of serial, parallel or None"):
            batch.plan = "fast"
    finally:
        numba.set_num_threads(before)


def test_a_large_batch_runs_in_parallel_without_timing_the_plans():
    import numba

    from quad_env.envs.batch import PARALLEL_BLOCKS

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("the plans differ only with two threads")
    before = numba.get_num_threads()
    numba.set_num_threads(2)
    try:
        vec = QuadTrackingResidualVectorEnv(128 * PARALLEL_BLOCKS)
        assert vec.batch.n_blocks == PARALLEL_BLOCKS and vec.batch.plan is None
        vec.reset(seed=0)
        assert vec.batch.plan == "parallel" and not any(vec.batch._trials.values())
        small = QuadTrackingResidualVectorEnv(128 * (PARALLEL_BLOCKS - 1))  # (7 blocks)
        small.reset(seed=0)
        assert small.batch.plan is None and sum(map(len, small.batch._trials.values())) == 1
    finally:
        numba.set_num_threads(before)


def test_the_faster_plan_is_the_one_of_the_smaller_median():
    from quad_env.envs.batch import faster_plan

    assert faster_plan({"serial": [3.0, 1.0, 9.0], "parallel": [2.0, 2.5, 0.1]}) == "parallel"
    assert faster_plan({"serial": [1.0, 1.0, 9.0], "parallel": [2.0, 2.5, 0.1]}) == "serial"


def test_a_single_environment_and_a_batch_of_one_thread_run_serially():
    import numba

    env = gym.make("QuadTrackingResidual-v0")
    batch = env.unwrapped._batch
    assert batch.plan == "serial"
    with pytest.raises(ValueError, match="runs serially"):
        batch.plan = "parallel"
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        vec = QuadTrackingResidualVectorEnv(40)
        vec.reset(seed=0)
        for _ in range(20):
            vec.step(np.zeros((40, 6)))
        assert vec.batch.plan is None and not any(vec.batch._trials.values())  # (one thread: nothing to time)
    finally:
        numba.set_num_threads(before)


@pytest.mark.parametrize("plan", ["serial", "parallel"])
def test_a_strided_reset_mask_resets_as_its_contiguous_copy(plan):
    """A caller's strided mask is copied into a C-contiguous one before the kernel runs: the
    same result as its contiguous copy, and no kernel compiled for the strided layout (which
    would cost a compile of a minute or more)."""
    from quad_env.envs.kernels import env_blocks

    outs = []
    for strided in (False, True):
        vec = QuadTrackingResidualVectorEnv(12, autoreset_mode="Disabled")  # (more than 8: two blocks)
        vec.batch.plan = plan
        vec.reset(seed=1)
        for _ in range(3):
            vec.step(np.full((12, 6), 0.2))
        wide = np.zeros(24, dtype=np.bool_)
        wide[[0, 6]] = True  # drones 0 and 3 of wide[::2]
        mask = wide[::2] if strided else wide[::2].copy()
        assert mask.flags.c_contiguous is not strided
        compiled = len(env_blocks.overloads)
        obs, _ = vec.reset(seed=9, options={"reset_mask": mask})
        assert len(env_blocks.overloads) == compiled
        outs.append((obs, vec.batch.x.copy()))
    np.testing.assert_array_equal(outs[0][0], outs[1][0])
    np.testing.assert_array_equal(outs[0][1], outs[1][1])


@pytest.mark.parametrize("plan", ["serial", "parallel"])
def test_the_batch_takes_float32_actions_and_integer_masks_as_their_float64_and_bool_copies(plan):
    """DroneBatch.run converts actions and masks of another type as it copies strided ones (the
    serial plan handed them to numba, which refused float32 actions with "can't unbox array",
    and the parallel plan's copy refused 0/1 int8 masks), compiles no kernel for them, and
    refuses arrays of another shape with a ValueError (the kernel does not check its bounds)."""
    from quad_env.envs.kernels import env_blocks

    states = []
    for converted in (False, True):
        vec = QuadTrackingResidualVectorEnv(12, autoreset_mode="Disabled")  # (more than 8: two blocks)
        batch = vec.batch
        batch.plan = plan
        vec.reset(seed=2)
        action = np.linspace(-0.5, 0.5, 72).reshape(12, 6)
        active = np.ones(12, dtype=np.bool_)
        active[[1, 7]] = False
        compiled = len(env_blocks.overloads)
        for _ in range(3):
            if converted:
                batch.run(active=active.astype(np.int8), action=action.astype(np.float32))
            else:
                batch.run(active=active, action=action.astype(np.float32).astype(np.float64))
        assert len(env_blocks.overloads) == compiled
        states.append(batch.x.copy())
    np.testing.assert_array_equal(states[0], states[1])
    with pytest.raises(ValueError, match="actions of shape"):
        batch.run(active=active, action=np.zeros((12, 4)))
    with pytest.raises(ValueError, match="masks of shape"):
        batch.run(reset=np.ones(11, dtype=np.bool_))


def test_the_disturbance_phase_runs_exactly_where_a_disturbance_acts():
    for kwargs, disturbed in (({}, False), (dict(disturbance="none"), False), (dict(disturbance="hybrid"), True),
                              (dict(disturbance="random-hybrid"), True), (dict(preset="residual-benchmark"), True)):
        assert QuadTrackingResidualVectorEnv(4, **kwargs).batch.config.disturbed is disturbed, kwargs


def test_the_plant_is_shared_exactly_when_no_episode_draws_it():
    from quad_env.envs.core import make_env_params
    from quad_env.envs.episode import fixed_plant

    def make_params(kwargs):
        return make_env_params(True, kwargs)

    assert fixed_plant(make_params({})) is not None
    plant, tau = fixed_plant(make_params(dict(mass_scale=1.2, inertia_scale=0.8)))
    assert plant.mass == 1.2 * make_params({}).plant.mass and tau == 0.0
    for drawn in (dict(mass_scale=(0.9, 1.1)), dict(inertia_scale=(0.9, 1.1)), dict(drag_scale=(0.9, 1.1)),
                  dict(dynamics="rotors", motor_tau=(0.01, 0.02))):
        assert fixed_plant(make_params(drawn)) is None, drawn
    assert fixed_plant(make_params(dict(dynamics="rotors", motor_tau=0.02)))[1] == 0.02
    assert QuadTrackingResidualVectorEnv(4).batch.config.shared_plant
    assert not QuadTrackingResidualVectorEnv(4, preset="residual-benchmark").batch.config.shared_plant
    # the kernel's shared record is every episode's plant
    config = QuadTrackingResidualVectorEnv(4, mass_scale=1.2).batch.config
    assert config.plant == fixed_plant(make_params(dict(mass_scale=1.2)))[0].record()


def test_the_saturation_term_costs_its_weight_on_each_step_whose_rotor_command_was_cut():
    """reward_weights["saturation"] (rotor plant): the reward drops by the weight on exactly the
    steps whose applied rotor command the allocation cut, and the flight is the same; a weight of
    0 (the default) leaves every reward as it was, and on model (5) the term does nothing."""
    runs = []
    for weight in (0.0, 7.0):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            vec = gym.make_vec("QuadRotorResidualBenchmark-v0", num_envs=16, vectorization_mode="vector_entry_point",
                               reward_weights={"saturation": weight})
        vec.reset(seed=3)
        rng = np.random.default_rng(2)
        rewards, flags, states = [], [], []
        for _ in range(80):
            _, reward, *_ = vec.step(rng.uniform(-1, 1, vec.action_space.shape))
            rewards.append(reward.copy())
            flags.append(vec.unwrapped.batch.outputs.control[:, 4].copy())
            states.append(vec.unwrapped.batch.x.copy())
        runs.append((np.array(rewards), np.array(flags), np.array(states)))
        vec.close()
    (r0, f0, x0), (r7, f7, x7) = runs
    np.testing.assert_array_equal(x0, x7)
    np.testing.assert_array_equal(f0, f7)
    assert set(np.unique(f0)) == {0.0, 1.0}  # both kinds of step occur
    np.testing.assert_allclose(r0 - r7, 7.0 * f0, rtol=0, atol=1e-9)
    paper = []
    for weight in (0.0, 7.0):
        vec = QuadTrackingResidualVectorEnv(8, reward_weights={"saturation": weight})
        vec.reset(seed=1)
        paper.append([vec.step(np.full((8, 6), 0.9, dtype=np.float32))[1].copy() for _ in range(20)])
    np.testing.assert_array_equal(*paper)


@pytest.mark.parametrize("env_id, kwargs", [
    ("QuadRotorResidualBenchmark-v0", {}),
    ("QuadTracking-v0", dict(dynamics="rotors", vehicle="crazyflie", dt=0.01, action_type="thrust-rates")),
    ("QuadTrackingResidual-v0", {}),
])
def test_the_command_variation_term_costs_the_l1_change_of_the_applied_command(env_id, kwargs):
    """reward_weights["command_variation"]: the reward drops by the weight times the mean over the
    entries of info["control"] of |u_k - u_k-1| / control_scale (w_max on rotors, so after the
    rate loop too; smoothness_scale m or J on model (5)), nothing on an episode's first step, and
    the flight is the same; the default weight 0 leaves every reward as it was."""
    from quad_env.envs.core import control_scale

    runs = []
    for weight in (0.0, 3.0):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            vec = gym.make_vec(env_id, num_envs=8, vectorization_mode="vector_entry_point",
                               reward_weights={"command_variation": weight}, **kwargs)
        vec.reset(seed=5)
        rng = np.random.default_rng(4)
        rewards, controls, ended = [], [], []
        for _ in range(60):
            _, reward, terminated, truncated, info = vec.step(rng.uniform(-1, 1, vec.action_space.shape))
            rewards.append(reward.copy())
            controls.append(info["control"].copy())
            ended.append(terminated | truncated)
        scale = control_scale(vec.unwrapped.params)
        runs.append((np.array(rewards), np.array(controls), np.array(ended)))
        vec.close()
    (r0, c0, e0), (r3, c3, e3) = runs
    np.testing.assert_array_equal(c0, c3)
    np.testing.assert_array_equal(e0, e3)
    # the steps of a first episode after its first (no drone has ended before them)
    alive = np.cumsum(e0, axis=0) == 0
    change = np.mean(np.minimum(np.abs(np.diff(c0, axis=0)) / scale, 10.0), axis=2)
    expected = 3.0 * change
    rows = alive[1:]
    assert np.count_nonzero(expected[rows]) > 100  # (with an action delay the first command is held)
    np.testing.assert_allclose((r0 - r3)[1:][rows], expected[rows], rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(r0[0], r3[0])  # the first step counts no change


@pytest.mark.parametrize("env_id, kwargs, mode", [
    ("QuadTrackingResidual-v0", dict(sensor_noise=(0.01, 0.01, 0.02, 0.02), disturbance="random-hybrid"), "NextStep"),
    ("QuadTracking-v0", {}, "SameStep"),
    ("QuadTracking-v0", dict(dynamics="rotors", vehicle="crazyflie", dt=0.01), "NextStep"),
    ("QuadTrackingResidual-v0", dict(dynamics="rotors", vehicle="crazyflie", dt=0.01), "SameStep"),
])
def test_a_step_hands_out_outputs_its_call_wrote_in_full_and_never_writes_them_again(env_id, kwargs, mode,
                                                                                      monkeypatch):
    """The vector env's step hands out the arrays its kernel call wrote, new ones at every step
    (DroneBatch.renew_outputs), not copies of the batch's. So the call must write every entry of
    them: with the new arrays filled with 0 / False and then with NaN / True before each call,
    the steps hand out the same numbers, terminations and autoresets included. And what a step
    handed out stays as it was over the later steps."""
    from quad_env.envs.batch import DroneBatch

    runs = []
    for fill in (0, 1):
        monkeypatch.setattr(DroneBatch, "_empty", staticmethod(
            lambda a, fill=fill: np.full_like(a, (np.nan if a.dtype.kind == "f" else True) if fill else 0)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            vec = gym.make_vec(env_id, num_envs=24, vectorization_mode="vector_entry_point", max_episode_steps=40,
                               autoreset_mode=mode, **kwargs)
        vec.reset(seed=3)
        rng = np.random.default_rng(2)
        handed, kept, ends = [], [], 0
        for _ in range(120):
            obs, reward, terminated, truncated, info = vec.step(rng.uniform(-1.2, 1.2, vec.action_space.shape))
            ends += int(np.sum(terminated | truncated))
            out = [obs, reward, terminated, truncated] + [v for k, v in info.items()
                                                          if isinstance(v, np.ndarray) and v.dtype != object]
            handed += out
            kept += [a.copy() for a in out]
        assert ends > 24  # (episodes ended and were reset along the way)
        for a, b in zip(handed, kept):  # not written again
            np.testing.assert_array_equal(a, b)
        assert not any(np.isnan(a).any() for a in kept if a.dtype.kind == "f")
        runs.append(kept)
        vec.close()
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)
