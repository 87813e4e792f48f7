"""Hand-written baselines of the residual benchmarks, flown like the learned policies.

``lowpass``
    The expert plus a first-order low-pass residual: the residual is ``y_k - e_k`` where
    ``e_k`` is the expert's commanded (virtual) acceleration and ``y_k = y_{k-1} + alpha (e_k -
    y_{k-1})`` (``y_0 = e_0``), so the plant gets the low-passed expert command on the channels
    the residual may touch (``residual_scale > 0``), clipped to the residual's authority.
    ``alpha`` in (0, 1] (1: the expert alone) is tuned on *training* seeds by
    :func:`tune_lowpass` (the smallest mean tail RMSE among the values that do not diverge more
    often than the expert), never on the held-out episodes.
``geometric``
    The geometric controller (Lee et al. 2010) in the expert's place with a zero residual
    (rotor plant only; the same delay compensation as the expert's), with the vehicle's preset
    gains (:data:`controllers.geometric.GAINS`) or gains given by loop bandwidths:
    :func:`geometric_gains` (critically damped loops) and :func:`tune_geometric`, the grid
    :data:`GEOMETRIC_GRID` on the training seeds with the low-pass rule (the smallest mean tail
    RMSE among the settings that do not diverge more often than the expert).

Both are policies for :func:`agents.evaluate.run_episodes`: ``factory(env) -> policy(obs)``.
"""

from __future__ import annotations

import numpy as np

LOWPASS_ALPHAS = (0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0)
TUNING_SEEDS = tuple(range(500_000, 500_032))  #: training-range seeds (< the held-out 1,000,000)
BASELINES = ("lowpass", "geometric")


def lowpass_factory(alpha: float):
    """``factory(env) -> policy``: the low-pass residual (module docstring) on the package's
    residual vector environment ``env`` (it reads the expert's command from the env's lanes)."""
    if not (0.0 < float(alpha) <= 1.0):
        raise ValueError(f"low-pass alpha must lie in (0, 1], got {alpha}")

    def factory(env):
        batch = env.unwrapped.batch if hasattr(env, "unwrapped") else env.batch
        scale = np.asarray(batch.config.action_scale, dtype=np.float64)
        active = scale > 0
        state = {"y": None}

        def policy(obs):
            e = batch.lanes.expert_acc[:, :batch.n].T  # (N, 6), the expert's command at this instant
            if state["y"] is None:
                state["y"] = e.copy()
            y = state["y"]
            y *= 1.0 - float(alpha)  # (1 - alpha) y + alpha e: exactly e at alpha = 1
            y += float(alpha) * e
            res = np.zeros_like(e)
            res[:, active] = (y[:, active] - e[:, active]) / scale[active]
            return np.clip(res, -1.0, 1.0).astype(np.float32)

        return policy

    return factory


def geometric_env_kwargs(env_kwargs: dict, gains: dict | None = None) -> dict:
    """The keywords of the geometric baseline's episodes: the scenario with the geometric
    controller as the expert, with its preset gains or ``gains`` (its keyword arguments kx, kv,
    kr, kw, filter_frequency)."""
    return {**env_kwargs, "expert": "geometric", "expert_kwargs": dict(gains or {})}


#: Loop bandwidths [rad/s] of :func:`tune_geometric`'s grid: position, attitude, command filter.
#: It holds the crazyflie preset (10, 40, 35).
GEOMETRIC_GRID = {"position": (2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0), "attitude": (8.0, 12.0, 16.0, 24.0, 32.0, 40.0),
                  "filter": (10.0, 20.0, 35.0)}


def geometric_gains(position: float, attitude: float, filter_frequency: float) -> dict:
    """The geometric controller's gains of critically damped loops of the given bandwidths
    [rad/s] (per unit mass and inertia: kx = w_p^2, kv = 2 w_p, kr = w_a^2, kw = 2 w_a) and its
    command filter's w_f."""
    return {"kx": position ** 2, "kv": 2.0 * position, "kr": attitude ** 2, "kw": 2.0 * attitude,
            "filter_frequency": float(filter_frequency)}


def lowest_rmse_within(rows: list[dict], limit: int, lost: str = "diverged") -> dict | None:
    """The row of ``rows`` with the lowest ``"rmse"`` among those that lose (``row[lost]``) no more
    than ``limit`` episodes and have an RMSE; None if there is none. The tuning rule of this
    module's baselines and of the rotor expert's motor model (:mod:`agents.rotor_expert`)."""
    ok = [r for r in rows if r["rmse"] is not None and r[lost] <= limit]
    return min(ok, key=lambda r: r["rmse"]) if ok else None


def tune_geometric(env_id: str, env_kwargs: dict, grid: dict = GEOMETRIC_GRID, seeds=TUNING_SEEDS) -> dict:
    """``{"gains", "bandwidths", "seeds", "expert_diverged", "expert_rmse", "table": [{"position", "attitude",
    "filter", "rmse", "diverged"}]}``: the grid's best setting on the training-range ``seeds``
    (module docstring); ``gains`` None if every setting diverges more often than the expert."""
    import itertools

    from agents.evaluate import episode_metrics, evaluate_policy_on, zero_policy

    def fly(kwargs):
        eps, dt = evaluate_policy_on(env_id, kwargs, list(seeds), lambda env: zero_policy(env.action_space))
        rmse = [r["rmse"] for r in (episode_metrics(e, dt) for e in eps) if r is not None]
        return (float(np.mean(rmse)) if rmse else None), int(sum(e.diverged for e in eps))

    expert_rmse, expert_diverged = fly(env_kwargs)
    table = []
    for wp, wa, wf in itertools.product(grid["position"], grid["attitude"], grid["filter"]):
        rmse, diverged = fly(geometric_env_kwargs(env_kwargs, geometric_gains(wp, wa, wf)))
        table.append({"position": wp, "attitude": wa, "filter": wf, "rmse": rmse, "diverged": diverged})
    best = lowest_rmse_within(table, expert_diverged)
    return {"gains": geometric_gains(best["position"], best["attitude"], best["filter"]) if best else None,
            "bandwidths": None if best is None else {k: best[k] for k in ("position", "attitude", "filter")},
            "seeds": [int(seeds[0]), int(seeds[-1])], "expert_diverged": expert_diverged, "expert_rmse": expert_rmse,
            "table": table}


def tune_lowpass(env_id: str, env_kwargs: dict, alphas=LOWPASS_ALPHAS, seeds=TUNING_SEEDS) -> dict:
    """``{"alpha", "seeds", "table": [{"alpha", "rmse", "diverged"}]}``: the best alpha on the
    training-range ``seeds`` (module docstring)."""
    from agents.evaluate import episode_metrics, evaluate_policy_on

    table = []
    for a in alphas:
        eps, dt = evaluate_policy_on(env_id, env_kwargs, list(seeds), lowpass_factory(a))
        rows = [episode_metrics(e, dt) for e in eps]
        rmse = [r["rmse"] for r in rows if r is not None]
        table.append({"alpha": float(a), "rmse": float(np.mean(rmse)) if rmse else None,
                      "diverged": int(sum(e.diverged for e in eps))})
    expert = next((r for r in table if r["alpha"] == 1.0), None)
    limit = expert["diverged"] if expert is not None else min(r["diverged"] for r in table)
    best = lowest_rmse_within(table, limit) or min(table, key=lambda r: (np.inf if r["rmse"] is None else r["rmse"]))
    return {"alpha": best["alpha"], "seeds": [int(seeds[0]), int(seeds[-1])], "table": table}
