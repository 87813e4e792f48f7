"""Monte Carlo robustness studies of the expert controllers (``quadtrack montecarlo``), on Ray.

The episodes ``k = 0 .. episodes - 1`` are split into chunks of ``chunk`` consecutive
episodes; each (controller, chunk) is one Ray task (:func:`fly_chunk`) that flies the whole
chunk in ONE batched vector environment (``gym.make_vec(env_id, num_envs=len(chunk),
vectorization_mode="vector_entry_point", expert=NAME, **env_kwargs)``) with a zero residual,
so the controller alone flies (the residual environment with a zero action reproduces the
expert's closed loop exactly). No per-drone Python runs per step: one compiled call steps the
chunk's drones.

Seeding: episode ``k`` is drone ``k - start`` of its chunk, reset with seed ``seed + k``
(``reset(seed=[...])`` seeds each sub-environment, as a ``gym.make`` env reset with that seed),
so the episodes do not depend on the chunking, the number of workers or the machine. The
per-episode metrics are :func:`agents.evaluate.episode_metrics` (tail RMSE, tail max error,
chattering index averaged over the channels of u, control effort; None for a diverged
episode), each computed on that episode's own contiguous records, and the aggregation
(:mod:`agents.stats`, fixed bootstrap seed) runs on the driver over the episodes in episode
order: the ``"controllers"`` block of the result is identical for any ``workers`` and
``chunk`` (tested).

At most ``workers`` tasks are in flight at a time; each asks Ray for ``threads`` CPUs and
runs the vector environment's compiled kernel on that many numba threads. Memory per task:
the chunk's error and control records, ``2 x chunk x steps x 6 x 8`` bytes (98 MB for 1024
episodes of 1000 steps).
"""

from __future__ import annotations

import csv
import json
import math
import os
import socket
import time
from pathlib import Path

import numpy as np

from agents.evaluate import METRIC_KEYS, Episode, control_period, episode_metrics
from agents.stats import describe, wilson_interval
from controllers.registry import controller_names

CONTROLLERS = controller_names(None)  # all plants: the environment refuses a controller its plant cannot run
DEFAULT_ENV = "QuadResidualBenchmark-v0"
DEFAULT_CHUNK = 1024
#: quantiles reported beside the mean, std and 95 % interval of each metric
QUANTILES = (0.05, 0.95)


def chunk_bounds(episodes: int, chunk: int) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` covering ``0 .. episodes`` in pieces of at most ``chunk``."""
    return [(start, min(start + chunk, episodes)) for start in range(0, episodes, chunk)]


def make_chunk_env(env_id: str, env_kwargs: dict, expert: str, n: int):
    """The batched vector environment of one chunk (``vector_entry_point``, ``expert=NAME``)."""
    import gymnasium as gym

    import quad_env  # noqa: F401  (registers the ids)

    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", expert=expert,
                        **dict(env_kwargs or {}))


def fly_zero_residual(env, seeds) -> tuple[list[Episode], int]:
    """One episode per seed with a zero action; returns (episodes, vector steps taken).

    The records are the same as :func:`agents.evaluate.run_episodes` gives (tested), written
    into preallocated ``(n, steps, 6)`` arrays (control: ``(n, steps, 4)`` on the rotor
    plant) so that each episode's records are contiguous
    and nothing is copied per step beyond the environment's own info arrays.
    """
    seeds = [int(s) for s in seeds]
    n = len(seeds)
    if env.num_envs != n:
        raise ValueError(f"vector environment has {env.num_envs} sub-environments for {n} seeds")
    horizon = getattr(getattr(env, "params", None), "horizon", None) or 1000
    env.reset(seed=seeds)
    space = env.single_action_space
    action = np.zeros((n,) + tuple(space.shape), dtype=space.dtype)
    err = np.empty((n, horizon, 6))
    ctl = np.empty((n, horizon, getattr(getattr(env, "params", None), "control_size", 6)))  # 4 on the rotor plant
    reward = np.zeros(n)
    length = np.zeros(n, dtype=int)
    diverged = np.zeros(n, dtype=bool)
    active = np.ones(n, dtype=bool)
    k = 0
    while active.any():
        _, r, terminated, truncated, info = env.step(action)
        if k == err.shape[1]:  # an episode longer than the horizon: grow the records
            err = np.concatenate([err, np.empty_like(err)], axis=1)
            ctl = np.concatenate([ctl, np.empty_like(ctl)], axis=1)
        err[:, k] = info["error"]
        ctl[:, k] = info["control"]
        reward[active] += np.asarray(r, dtype=np.float64)[active]
        length[active] += 1
        done = active & (np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool))
        ended = np.asarray(info["diverged"], dtype=bool) if "diverged" in info else np.asarray(terminated, bool)
        diverged[done] = ended[done]
        active &= ~done
        k += 1
    episodes = [Episode(seed=seeds[i], reward=float(reward[i]), length=int(length[i]), diverged=bool(diverged[i]),
                        error=err[i, :length[i]], control=ctl[i, :length[i]]) for i in range(n)]
    return episodes, k


def fly_chunk(env_id: str, env_kwargs: dict, expert: str, seed: int, start: int, stop: int,
              threads: int | None = None) -> dict:
    """Episodes ``start .. stop - 1`` (seeds ``seed + k``) of ``expert``: the Ray task's body.

    Returns per-episode arrays (``rmse``, ``max_error``, ``chattering``, ``control_effort``:
    NaN where the episode diverged; ``diverged``, ``length``) and timings.
    """
    if threads:
        import numba

        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    t0 = time.perf_counter()
    env = make_chunk_env(env_id, env_kwargs, expert, stop - start)
    try:
        dt = control_period(env)
        episodes, steps = fly_zero_residual(env, range(seed + start, seed + stop))
    finally:
        env.close()
    t1 = time.perf_counter()
    rows = [episode_metrics(e, dt) for e in episodes]
    out = {key: np.array([np.nan if r is None else r[key] for r in rows], dtype=np.float64) for key in METRIC_KEYS}
    out.update({
        "controller": expert, "start": int(start), "stop": int(stop),
        "diverged": np.array([e.diverged for e in episodes], dtype=bool),
        "length": np.array([e.length for e in episodes], dtype=np.int64),
        "drone_steps": int(steps * (stop - start)),
        "fly_seconds": t1 - t0, "metric_seconds": time.perf_counter() - t1,
        "pid": os.getpid(), "node": socket.gethostname(),
    })
    return out


def controller_summary(arrays: dict) -> dict:
    """``{"rmse": {...describe...}, "max_error", "chattering", "control_effort", "diverged_share",
    "diverged", "diverged_share_ci95"}`` of one controller's per-episode arrays (episode order)."""
    out = {key: describe(arrays[key], quantiles=QUANTILES, iqm_ci=False) for key in METRIC_KEYS}
    n = int(arrays["diverged"].size)
    k = int(np.count_nonzero(arrays["diverged"]))
    out["diverged"] = k
    out["diverged_share"] = k / n if n else 0.0
    out["diverged_share_ci95"] = wilson_interval(k, n)
    return out


def merge_chunks(results: list[dict], controllers, episodes: int) -> dict:
    """Per controller, the chunks' arrays put back in episode order (every episode exactly once)."""
    merged = {}
    for name in controllers:
        mine = sorted((r for r in results if r["controller"] == name), key=lambda r: r["start"])
        covered = [(r["start"], r["stop"]) for r in mine]
        if not mine or covered[0][0] != 0 or covered[-1][1] != episodes or any(
                a[1] != b[0] for a, b in zip(covered, covered[1:])):
            raise RuntimeError(f"chunks of {name} do not cover the episodes exactly: {covered}")
        merged[name] = {key: np.concatenate([r[key] for r in mine])
                        for key in (*METRIC_KEYS, "diverged", "length")}
    return merged


def run_chunks(ray, tasks, workers: int, threads: int, progress=None) -> list[dict]:
    """Run ``fly_chunk(*task)`` for each task on Ray, at most ``workers`` in flight."""
    remote = ray.remote(fly_chunk).options(num_cpus=threads)
    pending = list(tasks)
    inflight = {}
    results = []
    while pending or inflight:
        while pending and len(inflight) < workers:
            task = pending.pop(0)
            inflight[remote.remote(*task, threads)] = task
        done, _ = ray.wait(list(inflight), num_returns=1)
        for ref in done:
            inflight.pop(ref)
            try:
                results.append(ray.get(ref))
            except ray.exceptions.RayTaskError as exc:  # an internal failure, never a user error
                raise RuntimeError(f"a Monte Carlo task failed: {exc}") from None
            if progress is not None:
                progress(results[-1])
    return results


def run_montecarlo(controllers, env_id: str = DEFAULT_ENV, env_kwargs: dict | None = None, *, episodes: int,
                   seed: int, workers: int, chunk: int = DEFAULT_CHUNK, threads: int = 1, ray=None,
                   progress=None) -> tuple[dict, dict]:
    """The study on an initialised Ray (``ray``: the module, see :func:`agents.cluster.ray_session`).

    Returns ``(result, per_episode)``: the JSON of ``montecarlo.json`` and, per controller,
    the per-episode arrays in episode order.
    """
    env_kwargs = dict(env_kwargs or {})
    bounds = chunk_bounds(episodes, chunk)
    tasks = [(env_id, env_kwargs, name, seed, a, b) for (a, b) in bounds for name in controllers]
    started = time.perf_counter()
    results = run_chunks(ray, tasks, workers, threads, progress)
    wall = time.perf_counter() - started
    per_episode = merge_chunks(results, controllers, episodes)
    drone_steps = sum(r["drone_steps"] for r in results)
    result = {
        "episodes": episodes,
        "seed": seed,
        "env": env_id,
        "env_kwargs": env_kwargs,
        "controllers": {name: controller_summary(per_episode[name]) for name in controllers},
        "workers": workers,
        "threads_per_worker": threads,
        "chunk": chunk,
        "chunks": len(bounds),
        "wall_seconds": wall,
        "throughput": {
            "episodes_per_s": episodes * len(controllers) / wall,
            "drone_steps": drone_steps,
            "drone_steps_per_s": drone_steps / wall,
            "task_fly_seconds": sum(r["fly_seconds"] for r in results),
            "task_metric_seconds": sum(r["metric_seconds"] for r in results),
            "processes": len({(r["node"], r["pid"]) for r in results}),
            "nodes": len({r["node"] for r in results}),
        },
    }
    return result, per_episode


def write_episodes_csv(path, per_episode: dict, seed: int) -> Path:
    """One row per (controller, episode): seed, diverged, length and the metrics (empty if diverged)."""
    path = Path(path)
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["controller", "episode", "seed", "diverged", "length", *METRIC_KEYS])
        for name, arrays in per_episode.items():
            for k in range(arrays["diverged"].size):
                values = ["" if not math.isfinite(arrays[key][k]) else repr(float(arrays[key][k]))
                          for key in METRIC_KEYS]
                writer.writerow([name, k, seed + k, int(arrays["diverged"][k]), int(arrays["length"][k]), *values])
    return path


def plot_distributions(per_episode: dict, result: dict, out) -> Path:
    """Empirical CDFs of tail RMSE, tail max error and chattering (log x; one line per
    controller, diverged episodes left out) and the diverged share with its Wilson interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (("rmse", "tail RMSE [m]"), ("max_error", "tail max error [m]"), ("chattering", "chattering index"))
    fig, axes = plt.subplots(1, 4, figsize=(17, 3.8))
    names = list(per_episode)
    for c, (key, label) in enumerate(panels):
        ax = axes[c]
        for i, name in enumerate(names):
            v = np.sort(per_episode[name][key][np.isfinite(per_episode[name][key])])
            if v.size == 0:
                continue
            ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", color=f"C{i}", label=name)
        ax.set_xscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel("share of episodes")
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=8)
    ax = axes[3]
    shares = [result["controllers"][n]["diverged_share"] for n in names]
    ci = [result["controllers"][n]["diverged_share_ci95"] or [s, s] for n, s in zip(names, shares)]
    err = np.clip(np.array([[s - lo for s, (lo, _) in zip(shares, ci)], [hi - s for s, (_, hi) in zip(shares, ci)]]),
                  0.0, None)
    ax.bar(names, [100 * s for s in shares], yerr=100 * err, color=[f"C{i}" for i in range(len(names))], capsize=4)
    ax.set_ylabel("diverged episodes [%] (95 % Wilson)")
    ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(f"{result['env']}: {result['episodes']} episodes per controller, seeds {result['seed']}.."
                 f"{result['seed'] + result['episodes'] - 1}")
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def write_json(path, data: dict) -> Path:
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)
    return path


def _fmt_stat(stat: dict) -> str:
    if stat.get("mean") is None:
        return "n/a"
    lo, hi = stat["ci95"]
    return f"{stat['mean']:.4g} [{lo:.4g}, {hi:.4g}]"


def format_table(result: dict) -> str:
    """The study as a plain-text table: mean [95 % CI] per metric, diverged share."""
    t = result["throughput"]
    head = (f"{result['episodes']} episodes x {len(result['controllers'])} controllers of {result['env']} "
            f"(seeds {result['seed']}..{result['seed'] + result['episodes'] - 1}), {result['workers']} worker(s) x "
            f"{result['threads_per_worker']} thread(s), chunks of {result['chunk']}: {result['wall_seconds']:.1f} s, "
            f"{t['episodes_per_s']:.0f} episodes/s, {t['drone_steps_per_s']:,.0f} drone-steps/s")
    header = ("controller", "RMSE mean [95% CI]", "max error mean [95% CI]", "chattering mean [95% CI]",
              "diverged")
    rows = []
    for name, s in result["controllers"].items():
        rows.append((name, _fmt_stat(s["rmse"]), _fmt_stat(s["max_error"]), _fmt_stat(s["chattering"]),
                     f"{100 * s['diverged_share']:.2f} % ({s['diverged']})"))
    widths = [max(len(str(r[i])) for r in (header, *rows)) for i in range(len(header))]
    lines = [head, "  ".join(c.ljust(w) for c, w in zip(header, widths)), "  ".join("-" * w for w in widths)]
    lines += ["  ".join(str(c).ljust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(lines)
