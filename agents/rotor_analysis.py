"""What the rotor benchmark's residual learned: a linear read-out of the learned policies.

The residual on the position loop's virtual accelerations (x, y, z, m/s²) could be learning
three things a controller designer would add to the cascade expert:

* **disturbance rejection**: the wind-like random hybrid disturbance δ enters the
  translational accelerations directly (model (5)), so a residual of ``-δ`` cancels it;
* **more feedback**: a stiffer position loop, a residual proportional to the position error
  ε and its rate ε';
* **lag compensation**: the motors (τ_m up to 0.08 s), the attitude loop and the one-step
  delay make the thrust direction lag the command, which a feed-forward of the reference's
  jerk (the derivative of Γ_d'') makes up for; a feed-forward of Γ_d'' itself corrects a
  gain error (the mass is off nominal by up to ±20 %).

:func:`analyse` flies each policy on its own episodes (analysis seeds, never used in training,
tuning or the held-out evaluation), records the residual and these candidate signals at each
control instant, passes the signals through the environment's ``residual_filter`` (the action
is filtered before it becomes the residual, so a policy linear in a signal gives a residual
linear in the *filtered* signal), and fits the residual of each channel by least squares:
on all signals together and on each group alone. The R² says how much of the residual each
explanation accounts for; the coefficient of δ says how much of the disturbance the residual
cancels (−1: all of it).

References
----------
Johannink, T. et al. (2019). Residual reinforcement learning for robot control. ICRA.
"""

from __future__ import annotations

import numpy as np

ANALYSIS_SEED_BASE = 2_000_000   #: first seed of the analysis episodes (not training, tuning or held-out)
CHANNELS = ("x", "y", "z")
#: The regressor groups: name -> the columns of :data:`COLUMNS` that :func:`fit` fits alone.
GROUPS = {"disturbance": ("disturbance",), "feedback": ("error", "error_rate"),
          "reference acceleration": ("acceleration",), "reference jerk": ("jerk",)}
COLUMNS = ("disturbance", "error", "error_rate", "acceleration", "jerk")


def episode_disturbance(lanes, n: int, t: np.ndarray) -> np.ndarray:
    """The random hybrid disturbance δ(t) of the first ``n`` drones at their times ``t`` (n,),
    shape (6, n): ``offset + sum_m a_m sin(w_m t + phi_m)``, 0 before the onset (the formula of
    :func:`quad_env.envs.kernels._disturbances`, evaluated directly)."""
    phase = lanes.d_frequency[:, :, :n] * t[None, None, :] + lanes.d_phase[:, :, :n]
    d = lanes.d_offset[:, :n] + np.sum(lanes.d_amplitude[:, :, :n] * np.sin(phase), axis=1)
    return np.where(t[None, :] >= lanes.d_onset[:n][None, :], d, 0.0)


def _lowpass(x: np.ndarray, beta: float) -> np.ndarray:
    """``y_k = beta y_{k-1} + (1 - beta) x_k`` along axis 0, y_{-1} = 0 (the env's residual_filter)."""
    if beta == 0.0:
        return x
    y = np.empty_like(x)
    prev = np.zeros(x.shape[1:])
    for k in range(x.shape[0]):
        prev = beta * prev + (1.0 - beta) * x[k]
        y[k] = prev
    return y


def record(env, policy, seeds) -> dict:
    """Fly ``policy`` in the vector residual env ``env`` (one drone per seed) until every episode
    has ended; returns per channel x, y, z the arrays (T, n) ``residual``, ``disturbance``,
    ``error``, ``error_rate``, ``acceleration`` (Γ_d''), ``jerk`` and the mask ``alive`` (T, n)
    of the steps each episode flew."""
    batch = env.unwrapped.batch
    lanes, cfg, dt = batch.lanes, batch.config, float(batch.params.dt)
    n = len(seeds)
    obs, _ = env.reset(seed=[int(s) for s in seeds])
    active = np.ones(n, dtype=bool)
    rows = {k: [] for k in ("residual", "alive") + COLUMNS}
    tables = cfg.ref_tables
    last = tables.shape[1] - 1
    while active.any():
        k = lanes.step[:n].copy()
        r = lanes.reference[:n]
        ref = tables[r, k]                                   # (n, 18)
        ref_next = tables[r, np.minimum(k + 1, last)]
        rows["disturbance"].append(episode_disturbance(lanes, n, k * dt)[:3].T)
        rows["error"].append(lanes.meas[:3, :n].T - ref[:, :3])
        rows["error_rate"].append(lanes.meas[6:9, :n].T - ref[:, 6:9])
        rows["acceleration"].append(ref[:, 12:15].copy())
        rows["jerk"].append((ref_next[:, 12:15] - ref[:, 12:15]) / dt)
        obs, _, terminated, truncated, info = env.step(np.asarray(policy(obs)))
        rows["residual"].append(np.asarray(info["residual_acceleration"])[:, :3].copy())
        rows["alive"].append(active.copy())
        active &= ~(np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool))
    return {k: np.stack(v) for k, v in rows.items()}


def _r2(y: np.ndarray, design: np.ndarray) -> tuple[float, np.ndarray]:
    """R² of the least-squares fit of y on [design, 1] and its coefficients (without the intercept)."""
    a = np.column_stack([design, np.ones(len(y))])
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    resid = y - a @ coef
    total = np.sum((y - y.mean()) ** 2)
    return (float(1.0 - np.sum(resid ** 2) / total) if total > 0 else float("nan")), coef[:-1]


def fit(recorded: dict, beta: float) -> dict:
    """Per channel: ``rms_residual``, ``rms_disturbance``, the full fit's ``r2`` and
    ``coefficients`` (of COLUMNS), and ``r2_alone`` per group of :data:`GROUPS`."""
    alive = recorded["alive"]
    out = {}
    for c, name in enumerate(CHANNELS):
        feats = {k: _lowpass(recorded[k][:, :, c], beta)[alive] for k in COLUMNS}
        y = recorded["residual"][:, :, c][alive]
        r2, coef = _r2(y, np.column_stack([feats[k] for k in COLUMNS]))
        out[name] = {
            "rms_residual": float(np.sqrt(np.mean(y ** 2))),
            "rms_disturbance": float(np.sqrt(np.mean(recorded["disturbance"][:, :, c][alive] ** 2))),
            "r2": r2, "coefficients": dict(zip(COLUMNS, (float(v) for v in coef))),
            "r2_alone": {g: _r2(y, np.column_stack([feats[k] for k in cols]))[0] for g, cols in GROUPS.items()},
        }
    return out


def analyse(models, env_id: str, env_kwargs: dict, episodes: int = 20) -> dict:
    """:func:`fit` of each trained model (``[(seed, model, spec)]``) on ``episodes`` analysis
    episodes (seeds ANALYSIS_SEED_BASE + i), and of all of them pooled (the rows joined)."""
    from agents.policy import model_policy
    from quad_env.envs.vector import make_vector_env

    seeds = [ANALYSIS_SEED_BASE + i for i in range(episodes)]
    per_seed, pooled = [], []
    beta = 0.0
    for seed, model, spec in models:
        env = make_vector_env(env_id, len(seeds), **env_kwargs)
        beta = float(env.unwrapped.params.residual_filter)
        rec = record(env, model_policy(model, env.single_observation_space, spec.normalizer()), seeds)
        env.close()
        per_seed.append({"seed": int(seed), **fit(rec, beta)})
        pooled.append(rec)
    joined = {k: np.concatenate([r[k] for r in pooled], axis=1) for k in pooled[0]}
    return {"episodes": episodes, "seeds_from": ANALYSIS_SEED_BASE, "residual_filter": beta,
            "pooled": fit(joined, beta), "per_seed": per_seed}
