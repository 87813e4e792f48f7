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
    (rotor plant only; the same delay compensation as the expert's).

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


def geometric_env_kwargs(env_kwargs: dict) -> dict:
    """The keywords of the geometric baseline's episodes: the scenario with the geometric
    controller as the expert (its own gains)."""
    return {**env_kwargs, "expert": "geometric", "expert_kwargs": {}}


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
    ok = [r for r in table if r["rmse"] is not None and r["diverged"] <= limit] or table
    best = min(ok, key=lambda r: (np.inf if r["rmse"] is None else r["rmse"]))
    return {"alpha": best["alpha"], "seeds": [int(seeds[0]), int(seeds[-1])], "table": table}
