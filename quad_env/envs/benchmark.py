"""Speed of the Gymnasium environments, merged into ``quadtrack bench``.

:func:`run_env_benchmarks` measures

* ``env_steps_per_s``: steps per second of ONE environment made with
  ``gym.make("QuadTrackingResidual-v0")`` (ARPTNSMC expert, 100 Hz, 1 substep, all of
  Gymnasium's default wrappers), stepping a zero residual through whole episodes
  (``reset`` included whenever an episode ends);
* ``vector_env``: for N = 64, 1024 and 4096 drones, ``gym.make_vec(...,
  vectorization_mode="vector_entry_point")`` of the same id, drone-steps per second
  (N x steps / wall time) from a fresh reset over the first episode steps (the
  transient, where ARPTNSMC works hardest, included), each run about a second long (at most
  one episode). Its runs alternate with runs of the closed loop of ``quadtrack bench`` at the
  same N (:func:`quad_env.benchmark.measure`'s horizon, about a second too), whose median is
  the entry's ``closed_loop_drone_steps_per_s``; ``ratio`` is the median of the paired
  ratios of the alternating runs (vector env / closed loop), the figure that issue 13 judges
  and the README's table shows: its two runs are taken within seconds of each other, on a
  machine whose load changes by the minute;
* ``residual_benchmark_drone_steps_per_s``: the same with 4096 drones of
  ``preset="residual-benchmark"`` (sensor noise, random disturbances, plant mismatch).

Each figure is the median of several timed runs after a warm-up (compilation excluded).
"""

from __future__ import annotations

import statistics
import time
import warnings

import numpy as np

ENV_ID = "QuadTrackingResidual-v0"


def _single_env_rate(steps: int, repeats: int) -> float:
    import gymnasium as gym

    import quad_env  # noqa: F401

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(ENV_ID)
    action = np.zeros(6, dtype=np.float32)
    env.reset(seed=0)
    for _ in range(200):  # warm-up (compiles or loads the kernels)
        env.step(action)
    rates = []
    for r in range(repeats):
        env.reset(seed=r)
        start = time.perf_counter()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        rates.append(steps / (time.perf_counter() - start))
    env.close()
    return statistics.median(rates)


def _vector_env(n: int, **kwargs):
    """(envs, zero actions): ``gym.make_vec`` of :data:`ENV_ID` with n drones, reset and stepped
    until its batch has chosen its plan (compiles or loads the kernels)."""
    import gymnasium as gym

    import quad_env  # noqa: F401
    from quad_env.envs.batch import PLAN_CALLS

    envs = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    actions = np.zeros((n, 6), dtype=np.float32)
    envs.reset(seed=0)
    for _ in range(PLAN_CALLS):  # warm-up, and the batch's timing of its plans (DroneBatch.plan)
        envs.step(actions)
    return envs, actions


def _timed_vector_run(envs, actions, steps: int, seed: int) -> float:
    """Drone-steps per second of ``steps`` steps of ``envs`` from a reset with ``seed``."""
    envs.reset(seed=seed)
    start = time.perf_counter()
    for _ in range(steps):
        envs.step(actions)
    return actions.shape[0] * steps / (time.perf_counter() - start)


def _vector_rate(n: int, steps: int, repeats: int, **kwargs) -> float:
    envs, actions = _vector_env(n, **kwargs)
    rates = [_timed_vector_run(envs, actions, steps, r) for r in range(repeats)]
    envs.close()
    return statistics.median(rates)


def _interleaved_rates(n: int, steps: int, repeats: int, target_seconds: float) -> tuple[float, float, float]:
    """(vector env, closed loop, paired ratio) drone-steps per second at N = n, their runs
    alternating: a run of the vector env from a reset (as :func:`_vector_rate`), then one
    closed-loop run of :func:`quad_env.benchmark.measure`, ``repeats`` times. Each run is
    about ``target_seconds`` long: the closed loop's horizon and the vector env's steps (at
    least ``steps``, at most one episode) are calibrated by a first, untimed run of each. The
    rates are the medians of the runs; the ratio is the median of the rounds' paired ratios
    (vector env / closed loop)."""
    from quad_env.benchmark import measure, paired_ratio

    envs, actions = _vector_env(n)
    horizon = measure(n, target_seconds=target_seconds, repeats=1)[1]  # (compiles or loads; calibrates)
    probe = _timed_vector_run(envs, actions, steps, 0)
    steps = int(np.clip(round(target_seconds * probe / n), steps, max(steps, envs.unwrapped.params.horizon - 1)))
    vector, closed = [], []
    for r in range(repeats):
        vector.append(_timed_vector_run(envs, actions, steps, r))
        closed.append(measure(n, steps=horizon, repeats=1)[0])
    envs.close()
    return statistics.median(vector), statistics.median(closed), paired_ratio(vector, closed)


def run_env_benchmarks(quick: bool = False) -> dict:
    """Environment speeds (module docstring); ``quick`` shortens every measurement.

    Returns
    -------
    dict
        ``{"env_steps_per_s": x, "vector_env": [{"n": 64, "drone_steps_per_s": x,
        "steps_per_s": x, "closed_loop_drone_steps_per_s": x, "ratio": x}, {"n": 1024, ...},
        {"n": 4096, ...}],
        "residual_benchmark_drone_steps_per_s": x}`` (rates in steps or drone-steps per second).
    """
    single_steps, repeats = (2000, 3) if quick else (10000, 5)
    out = {"env_steps_per_s": _single_env_rate(single_steps, repeats)}
    entries = []
    for n in (64, 1024, 4096):
        steps = max(20, (20000 if quick else 200000) // n)
        rate, closed, ratio = _interleaved_rates(n, steps, repeats, 0.25 if quick else 1.0)
        entries.append({"n": n, "drone_steps_per_s": rate, "steps_per_s": rate / n,
                        "closed_loop_drone_steps_per_s": closed, "ratio": ratio})
    out["vector_env"] = entries
    steps = 20 if quick else 50
    out["residual_benchmark_drone_steps_per_s"] = _vector_rate(4096, steps, repeats, preset="residual-benchmark")
    return out


if __name__ == "__main__":  # pragma: no cover
    import json
    import sys

    print(json.dumps(run_env_benchmarks(quick="--quick" in sys.argv), indent=2))
