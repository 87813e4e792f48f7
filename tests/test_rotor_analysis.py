"""agents.rotor_analysis: the read-out of what the rotor residual learned.

Claims checked: its disturbance is the one the kernels apply; the fit recovers a known linear
law through the residual filter (and not one that is absent); the recorder follows the episodes.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np

import quad_env  # noqa: F401
from agents.rotor_analysis import COLUMNS, _lowpass, episode_disturbance, fit, record
from quad_env.envs.vector import make_vector_env


def test_episode_disturbance_is_the_one_the_kernels_apply():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make("QuadRotorResidualBenchmark-v0", onset=0.05)
    env.reset(seed=11)
    batch = env.unwrapped._batch  # one drone, one block: scratch lane 0 is drone 0
    seen = []
    for _ in range(12):
        k = int(batch.lanes.step[0])
        env.step(np.zeros(6))
        applied = batch.scratch.disturbance[0, 0, :, 0]  # delta at t_k, the period's start
        np.testing.assert_allclose(episode_disturbance(batch.lanes, 1, np.array([k * 0.01]))[:, 0], applied,
                                   rtol=1e-12, atol=1e-12)
        seen.append(np.abs(applied).max())
    assert seen[0] == 0.0 and max(seen) > 0.0  # off before the onset, on after it


def test_fit_recovers_a_linear_law_through_the_residual_filter():
    rng = np.random.default_rng(0)
    t, n, beta = 400, 3, 0.9
    rec = {k: rng.normal(size=(t, n, 3)) for k in COLUMNS}
    # the policy's action is -0.5 delta + 2 jerk; the env filters it into the residual
    rec["residual"] = _lowpass(-0.5 * rec["disturbance"] + 2.0 * rec["jerk"], beta)
    rec["alive"] = np.ones((t, n), dtype=bool)
    out = fit(rec, beta)
    for ch in ("x", "y", "z"):
        c = out[ch]["coefficients"]
        assert out[ch]["r2"] > 1 - 1e-9
        np.testing.assert_allclose([c["disturbance"], c["jerk"], c["error"]], [-0.5, 2.0, 0.0], atol=1e-9)
        assert out[ch]["r2_alone"]["feedback"] < 0.05 < out[ch]["r2_alone"]["reference jerk"]
    # without the filter the same law fits worse: the filter is part of the read-out
    assert fit(rec, 0.0)["x"]["r2"] < 0.9


def test_record_follows_the_episodes_until_they_end():
    env = make_vector_env("QuadRotorResidualBenchmark-v0", 2, duration=0.2)
    rec = record(env, lambda obs: np.zeros((2, 6)), [5, 6])
    assert rec["residual"].shape == (20, 2, 3) and rec["alive"].all()
    np.testing.assert_array_equal(rec["residual"], 0.0)
    assert np.abs(rec["disturbance"]).max() > 0 and np.abs(rec["jerk"]).max() > 0
