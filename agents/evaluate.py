"""Evaluation of the expert alone, the expert plus a learned residual, and pure RL.

All policies fly the same seeded episodes (episode ``k`` is reset with seed ``seed + k``,
seeds held out from training: see :mod:`agents.config`), in one batched vector environment
per policy. The episode records come from ``info``: the unnormalised tracking error
``info["error"]`` (6,) and the commanded input ``info["control"]`` (u: 6, or the four rotor
commands on the rotor plant) after every control step, and ``info["diverged"]`` at the end. The
metrics are those of :mod:`quad_env.metrics` on these records, at the environment's control
period dt:

rmse
    tail RMSE ``sqrt(mean ||eps||^2)`` over the second half of the episode;
max_error
    ``max ||eps||`` over the same tail;
chattering
    the chattering index of :func:`quad_env.metrics.chattering_index` (total variation of u
    per second over the tail) *averaged over the channels* of u (six; four rotor commands on the
    rotor plant);
control_effort
    ``int ||u||^2 dt`` over the whole episode;
diverged_share
    the share of episodes that ended with ``info["diverged"]``.

Each metric is reported as the mean and the (population) standard deviation over the
episodes that did not diverge (the records of a diverged episode stop at the divergence,
so its numbers would mislead); both are ``None`` if every episode diverged.

The expert alone is the residual environment driven with a zero action, which reproduces
the expert's closed loop exactly; pure RL is a model trained on ``QuadTracking-v0`` flying
the same episodes (the same scenario keywords and seeds; the expert's and the residual's keywords
dropped, the pure model's own action keywords kept: :func:`pure_rl_env_kwargs`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.config import HELDOUT_SEED_BASE
from agents.policy import model_policy

METRIC_KEYS = ("rmse", "max_error", "chattering", "control_effort")
PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
PRETRAINED_NAME = "residual_sac"
PURE_RL_ENV_ID = "QuadTracking-v0"


@dataclass
class Episode:
    """Records of one episode (error and control are None for an env without those info keys)."""

    seed: int
    reward: float
    length: int
    diverged: bool
    error: np.ndarray | None
    control: np.ndarray | None


def _info_rows(info: dict, key: str, index: np.ndarray):
    value = info.get(key)
    if value is None:
        return None
    mask = info.get("_" + key)
    value = np.asarray(value)
    if mask is not None and not np.all(np.asarray(mask)[index]):
        return None
    return value[index]


def control_period(env) -> float:
    """The control period dt of a (vector) environment: ``params.dt`` of the package's
    environments, else a ``dt`` attribute (Gymnasium's classic-control envs), else 1."""
    for obj in (env, getattr(env, "unwrapped", None)):
        if obj is None:
            continue
        for value in (getattr(getattr(obj, "params", None), "dt", None), getattr(obj, "dt", None)):
            if isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0:
                return float(value)
    if hasattr(env, "get_attr"):
        try:
            value = env.get_attr("dt")[0]
        except (AttributeError, IndexError):
            value = None
        if isinstance(value, (int, float)) and value > 0:
            return float(value)
    return 1.0


def run_episodes(env, seeds, policy, max_steps: int | None = None) -> list[Episode]:
    """Fly one episode per seed in the vector environment ``env`` (``env.num_envs == len(seeds)``).

    ``policy(obs) -> actions`` maps a batch of observations (n, ...) to actions (n, ...).
    Each sub-environment is recorded until its first ``terminated`` or ``truncated``.
    """
    seeds = [int(s) for s in seeds]
    n = len(seeds)
    if env.num_envs != n:
        raise ValueError(f"vector environment has {env.num_envs} sub-environments for {n} seeds")
    obs, _ = env.reset(seed=seeds)
    active = np.ones(n, dtype=bool)
    reward = np.zeros(n)
    length = np.zeros(n, dtype=int)
    diverged = np.zeros(n, dtype=bool)
    errors, controls = [], []  # one (n, 6) array per step; rows of finished episodes are ignored
    has_records = True
    all_rows = np.arange(n)
    steps = 0
    while active.any() and (max_steps is None or steps < max_steps):
        steps += 1
        action = np.asarray(policy(obs))
        obs, r, terminated, truncated, info = env.step(action)
        reward[active] += np.asarray(r, dtype=np.float64)[active]
        length[active] += 1
        err = _info_rows(info, "error", all_rows)
        ctl = _info_rows(info, "control", all_rows)
        if err is None or ctl is None:
            has_records = False
        else:
            errors.append(np.array(err, dtype=np.float64))
            controls.append(np.array(ctl, dtype=np.float64))
        done = active & (np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool))
        div = _info_rows(info, "diverged", all_rows)
        ended_diverged = np.asarray(div, dtype=bool) if div is not None else np.asarray(terminated, dtype=bool)
        diverged[done] = ended_diverged[done]
        active &= ~done
    has_records = has_records and bool(errors)
    if has_records:
        errors, controls = np.stack(errors), np.stack(controls)  # (T, n, 6)
    return [Episode(seed=seeds[i], reward=float(reward[i]), length=int(length[i]), diverged=bool(diverged[i]),
                    error=errors[:length[i], i] if has_records else None,
                    control=controls[:length[i], i] if has_records else None)
            for i in range(n)]


def episode_metrics(episode: Episode, dt: float) -> dict | None:
    """Metrics of one episode (module docstring); None if it diverged or has no records."""
    from quad_env.metrics import tracking_metrics

    if episode.diverged or episode.error is None or len(episode.error) < 2:
        return None
    t = dt * np.arange(1, len(episode.error) + 1)
    m = tracking_metrics(t, episode.error, episode.control)
    return {
        "rmse": float(m.rmse_tail[0]),
        "max_error": float(m.max_error_tail[0]),
        "chattering": float(np.mean(m.chattering[0])),
        "control_effort": float(m.control_effort[0]),
    }


def summarize(episodes: list[Episode], dt: float) -> dict:
    """``{"rmse": {"mean", "std"}, ..., "diverged_share"}`` over the episodes."""
    rows = [episode_metrics(e, dt) for e in episodes]
    rows = [r for r in rows if r is not None]
    out = {}
    for key in METRIC_KEYS:
        values = np.array([r[key] for r in rows], dtype=np.float64)
        if values.size == 0:
            out[key] = {"mean": None, "std": None}
        else:
            out[key] = {"mean": float(np.mean(values)), "std": float(np.std(values))}
    out["diverged_share"] = float(np.mean([e.diverged for e in episodes])) if episodes else 0.0
    return out


def zero_policy(action_space):
    """The zero residual (the expert alone in the residual environment)."""
    shape = action_space.shape[1:] if len(action_space.shape) > 1 else action_space.shape

    def policy(obs):
        return np.zeros((len(obs),) + tuple(shape), dtype=action_space.dtype)

    return policy


def evaluate_policy_on(env_id: str, env_kwargs: dict, seeds, policy_factory) -> tuple[list[Episode], float]:
    """Episodes of ``policy_factory(env) -> policy`` on a fresh vector env of ``env_id``."""
    from agents.environments import make_vector_env

    env = make_vector_env(env_id, len(seeds), env_kwargs)
    try:
        dt = control_period(env)
        episodes = run_episodes(env, seeds, policy_factory(env))
    finally:
        env.close()
    return episodes, dt


def held_out_seeds(seed: int, episodes: int) -> list[int]:
    """Seeds ``seed .. seed + episodes - 1``; ValueError if they reach into the training ranges."""
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    if seed < HELDOUT_SEED_BASE:
        raise ValueError(f"evaluation seeds must be >= {HELDOUT_SEED_BASE} (lower seeds are used by "
                         f"training and evaluation during training); got {seed}")
    return list(range(seed, seed + episodes))


def evaluate(env_id: str, env_kwargs: dict, model=None, *, episodes: int = 20, seed: int = HELDOUT_SEED_BASE,
             pure_rl_model=None, pure_rl_env_id: str = PURE_RL_ENV_ID, pure_rl_kwargs: dict | None = None,
             normalizer=None, pure_rl_normalizer=None) -> dict:
    """The evaluation JSON: ``{"episodes": n, "policies": {"expert": ..., "residual": ..., "pure_rl": ...}}``.

    ``model`` is the residual model (None: only the expert); ``pure_rl_model`` a model trained on
    ``pure_rl_env_id`` without expert, flown with ``pure_rl_kwargs`` (default:
    :func:`pure_rl_env_kwargs` of ``env_id`` and ``env_kwargs``).
    ``normalizer``/``pure_rl_normalizer``: their frozen observation normalisation
    (:class:`agents.policy.ObsNormalizer`), if they were trained with one.
    """
    seeds = held_out_seeds(seed, episodes)
    policies = {}
    expert_eps, dt = evaluate_policy_on(env_id, env_kwargs, seeds, lambda env: zero_policy(env.action_space))
    policies["expert"] = summarize(expert_eps, dt)
    if model is not None:
        eps, dt = evaluate_policy_on(env_id, env_kwargs, seeds,
                                     lambda env: model_policy(model, env.single_observation_space, normalizer))
        policies["residual"] = summarize(eps, dt)
    if pure_rl_model is not None:
        kwargs = pure_rl_env_kwargs(env_id, env_kwargs) if pure_rl_kwargs is None else pure_rl_kwargs
        eps, dt = evaluate_policy_on(pure_rl_env_id, kwargs, seeds,
                                     lambda env: model_policy(pure_rl_model, env.single_observation_space,
                                                              pure_rl_normalizer))
        policies["pure_rl"] = summarize(eps, dt)
    return {"episodes": len(seeds), "policies": policies}


PAIRED_KEYS = ("rmse", "chattering", "max_error")


@dataclass
class TrainedModel:
    """A model to evaluate: the SB3 model, its observation normaliser, its training seed and path."""

    model: object
    normalizer: object = None
    seed: int | None = None
    path: str | None = None


def _column(rows: list, key: str) -> list:
    return [None if r is None else r[key] for r in rows]


def _pooled(episode_sets: list, dt: float, labels: list) -> tuple[dict, list, list]:
    """summarize() of the pooled episodes plus ``"aggregate"`` (mean, IQM and their bootstrap
    intervals over seeds x episodes, resampled by seed: agents.stats), and the per-episode rows."""
    from agents.stats import aggregate

    episodes = [e for eps in episode_sets for e in eps]
    rows = [episode_metrics(e, dt) for e in episodes]
    groups = [lab for lab, eps in zip(labels, episode_sets) for _ in eps]
    summary = summarize(episodes, dt)
    kept = [(r, g) for r, g in zip(rows, groups) if r is not None]
    summary["aggregate"] = aggregate([r for r, _ in kept], METRIC_KEYS,
                                     groups=[g for _, g in kept] if len(set(groups)) > 1 else None)
    return summary, rows, groups


def check_models_fit(models: list, env_id: str, env_kwargs: dict) -> None:
    """One-line ValueError when a :class:`TrainedModel` of ``models`` does not fit the
    environment it is to fly (observation width, with frame stacking; action shape), checked on
    one environment before any episode is flown (else the mismatch surfaces only when the
    model's episodes start, after the expert's)."""
    from agents.environments import make_vector_env
    from agents.policy import frame_stack_of

    if not models:
        return
    env = make_vector_env(env_id, 1, env_kwargs)
    try:
        obs_space, action_space = env.single_observation_space, env.single_action_space
    finally:
        env.close()
    for m in models:
        try:
            frame_stack_of(m.model, obs_space)
            if tuple(m.model.action_space.shape) != tuple(action_space.shape):
                raise ValueError(f"the model's actions have shape {tuple(m.model.action_space.shape)}, "
                                 f"the environment's {tuple(action_space.shape)}")
        except ValueError as exc:
            raise ValueError(f"{m.path} does not fit {env_id}: {exc}") from None


def evaluate_models(env_id: str, env_kwargs: dict, models: list, *, episodes: int = 20,
                    seed: int = HELDOUT_SEED_BASE, pure_rl: list = (), pure_rl_env_id: str = PURE_RL_ENV_ID,
                    pure_rl_kwargs: dict | None = None, baselines: tuple = (), lowpass_alpha: float | None = None,
                    geometric_gains: dict | None = None) -> dict:
    """The evaluation JSON of a set of trained residual models (training seeds) on the same
    held-out episodes: :func:`evaluate`'s ``{"episodes", "policies"}``, the residual and pure RL
    pooled over seeds x episodes (each policy's ``"aggregate"``), plus

    ``"relative_change"``
        ``{"rmse" | "chattering" | "max_error": {"mean", "ci95", "iqm", "iqm_ci95", "pairs"}}``
        of ``residual / expert - 1`` per (model, episode) pair (so -0.25 is 25 % better), the
        interval a two-level bootstrap over training seeds and episodes (:mod:`agents.stats`);
        pairs where either diverged are left out (the diverged shares say how many);
    ``"relative_change_to"``
        the same against each baseline of ``baselines`` (:mod:`agents.baselines`);
    ``"per_seed"``
        per model: its seed, path, summary and relative change to the expert;
    ``"largest_rmse_change"``
        the (model, episode) pair of ``relative_change["rmse"]`` with the largest change:
        ``{"label": [training seed, episode seed], "treatment", "baseline", "change",
        "mean_without"}`` (:func:`agents.stats.largest_relative_change`);
    ``"pure_rl_per_seed"``
        per pure-RL model: its seed, path and summary;
    ``"lowpass"``
        the tuned alpha and its tuning table (when the low-pass baseline is flown; only
        ``{"alpha": x}`` when the alpha was given);
    ``"geometric"``
        ``{"gains": ...}``, the geometric baseline's gains (None: its vehicle's preset; else
        ``geometric_gains``, e.g. :func:`agents.baselines.tune_geometric`'s).
    """
    from agents.baselines import geometric_env_kwargs, lowpass_factory, tune_lowpass
    from agents.stats import largest_relative_change, paired_relative_change

    seeds = held_out_seeds(seed, episodes)
    expert_eps, dt = evaluate_policy_on(env_id, env_kwargs, seeds, lambda env: zero_policy(env.action_space))
    expert_rows = [episode_metrics(e, dt) for e in expert_eps]
    result: dict = {"episodes": len(seeds), "policies": {"expert": summarize(expert_eps, dt)}}

    def fly(model: TrainedModel, eid, kwargs):
        return evaluate_policy_on(eid, kwargs, seeds, lambda env: model_policy(
            model.model, env.single_observation_space, model.normalizer))[0]

    residual_sets, per_seed = [], []
    for m in models:
        eps = fly(m, env_id, env_kwargs)
        rows = [episode_metrics(e, dt) for e in eps]
        residual_sets.append(eps)
        per_seed.append({"seed": m.seed, "model": m.path, "residual": summarize(eps, dt),
                         "relative_change": {k: paired_relative_change(_column(rows, k), _column(expert_rows, k))
                                             for k in PAIRED_KEYS}})
    labels = [m.seed if m.seed is not None else i for i, m in enumerate(models)]
    residual_rows, groups = [], []
    if models:
        result["policies"]["residual"], residual_rows, groups = _pooled(residual_sets, dt, labels)
        paired_groups = groups if len(set(groups)) > 1 else None
        result["relative_change"] = {
            k: paired_relative_change(_column(residual_rows, k), _column(expert_rows, k) * len(models),
                                      groups=paired_groups) for k in PAIRED_KEYS}
        result["per_seed"] = per_seed
        result["largest_rmse_change"] = largest_relative_change(  # (training seed, episode seed) of the pair
            _column(residual_rows, "rmse"), _column(expert_rows, "rmse") * len(models),
            [(g, s) for g in labels for s in seeds])
    if pure_rl:
        kwargs = pure_rl_env_kwargs(env_id, env_kwargs) if pure_rl_kwargs is None else pure_rl_kwargs
        pure_sets = [fly(m, pure_rl_env_id, kwargs) for m in pure_rl]
        result["policies"]["pure_rl"], _, _ = _pooled(pure_sets, dt, [m.seed for m in pure_rl])
        result["pure_rl_per_seed"] = [{"seed": m.seed, "model": m.path, "pure_rl": summarize(eps, dt)}
                                      for m, eps in zip(pure_rl, pure_sets)]
    baseline_rows = {}
    for name in baselines:
        if name == "lowpass":
            tuning = tune_lowpass(env_id, env_kwargs) if lowpass_alpha is None else {"alpha": float(lowpass_alpha)}
            result["lowpass"] = tuning
            eps, _ = evaluate_policy_on(env_id, env_kwargs, seeds, lowpass_factory(tuning["alpha"]))
        elif name == "geometric":
            result["geometric"] = {"gains": None if geometric_gains is None else dict(geometric_gains)}
            eps, _ = evaluate_policy_on(env_id, geometric_env_kwargs(env_kwargs, geometric_gains), seeds,
                                        lambda env: zero_policy(env.action_space))
        else:
            raise ValueError(f"unknown baseline {name!r}")
        result["policies"][name] = summarize(eps, dt)
        baseline_rows[name] = [episode_metrics(e, dt) for e in eps]
    if models and baseline_rows:
        paired_groups = groups if len(set(groups)) > 1 else None
        result["relative_change_to"] = {
            name: {k: paired_relative_change(_column(residual_rows, k), _column(rows, k) * len(models),
                                             groups=paired_groups) for k in PAIRED_KEYS}
            for name, rows in baseline_rows.items()}
    return result


from quad_env.envs.presets import OBSERVATION_ONLY as OBSERVATION_ONLY_KWARGS  # noqa: E402
from quad_env.envs.presets import RESIDUAL_ONLY as RESIDUAL_ONLY_KWARGS  # noqa: E402  (one list)
from quad_env.envs.presets import TRACKING_ONLY as TRACKING_ONLY_KWARGS  # noqa: E402


def pure_rl_env_kwargs(env_id: str, env_kwargs: dict, pure_rl_trained_kwargs: dict | None = None) -> dict:
    """The keyword arguments of the pure-RL episodes: the residual evaluation's scenario (the
    registration keywords of ``env_id``, e.g. the benchmark preset of
    ``QuadResidualBenchmark-v0``, then ``env_kwargs``) without the expert's keywords and the
    residual's observation keywords (``observe_rotor_commands``), with the pure-RL model's own
    action mapping (``action_scale``, ``action_offset``, ``action_type``, ``rate_gain``) and
    observation keywords as it was trained."""
    from agents.environments import env_spec

    scenario = {**dict(env_spec(env_id).kwargs or {}), **env_kwargs}
    out = {k: v for k, v in scenario.items() if k not in RESIDUAL_ONLY_KWARGS and k not in OBSERVATION_ONLY_KWARGS}
    for k in TRACKING_ONLY_KWARGS + OBSERVATION_ONLY_KWARGS:
        if pure_rl_trained_kwargs and k in pure_rl_trained_kwargs:
            out[k] = pure_rl_trained_kwargs[k]
    return out


def pretrained_paths(name: str = PRETRAINED_NAME) -> tuple[Path, Path]:
    """The shipped model zip and its JSON description."""
    return PRETRAINED_DIR / f"{name}.zip", PRETRAINED_DIR / f"{name}.json"


ROTOR_PRETRAINED_DIR = PRETRAINED_DIR / "rotor"
PRETRAINED_SETS = ("paper", "rotor")


def load_pretrained_rotor() -> list:
    """The shipped residual policies of the rotor benchmark, one per training seed:
    ``[(model, spec, seed, path)]`` (agents/pretrained/rotor/seed<S>.zip, written by
    scripts/rotor_benchmark_report.py --ship)."""
    import re

    from agents.policy import load_policy

    zips = sorted(ROTOR_PRETRAINED_DIR.glob("seed*.zip"), key=lambda p: int(re.findall(r"\d+", p.stem)[0]))
    if not zips:
        raise ValueError(f"no pretrained rotor policies shipped in {ROTOR_PRETRAINED_DIR}")
    out = []
    for path in zips:
        model, spec = load_policy(path)
        out.append((model, spec, int(re.findall(r"\d+", path.stem)[0]), str(path.relative_to(PRETRAINED_DIR.parent))))
    return out


def pretrained_rotor_study(script: str, description: str, default_episodes: int, run, data: Path, markdown,
                           argv=None) -> None:
    """The command line of the scripts that study the shipped rotor residuals
    (scripts/rotor_residual_analysis.py, rotor_divergence_study.py, rotor_geometric_tuning.py,
    rotor_shield_study.py).

    Reads ``--episodes`` (at least 2; a smaller value is refused with exit status 2), runs
    ``run(loaded, episodes)`` on :func:`load_pretrained_rotor`'s policies (torch on one thread),
    records the command that ran it under ``"command"``, writes the result to ``data`` as JSON,
    prints ``markdown()`` and rewrites the generated doc blocks.
    """
    import argparse
    import shlex
    import sys

    import torch

    from quad_env import docblocks

    parser = argparse.ArgumentParser(prog=script, description=description)
    parser.add_argument("--episodes", type=int, default=default_episodes)
    args = parser.parse_args(argv)
    if args.episodes < 2:
        parser.error("--episodes must be at least 2")  # (exit status 2)
    torch.set_num_threads(1)
    result = run(load_pretrained_rotor(), args.episodes)
    given = sys.argv[1:] if argv is None else list(argv)
    result["command"] = " ".join([f"python scripts/{script}"] + [shlex.quote(a) for a in given])
    data.write_text(json.dumps(result, indent=1) + "\n")
    print(markdown())
    print("rewrote:", ", ".join(docblocks.update_all()) or "nothing (up to date)")


def load_pretrained(name: str = PRETRAINED_NAME):
    """(model, spec, description) of the shipped residual policy (the JSON has the spec's keys
    plus its evaluation and the command that trained it)."""
    from agents.policy import load_policy

    zip_path, json_path = pretrained_paths(name)
    if not zip_path.exists() or not json_path.exists():
        raise ValueError(f"no pretrained policy {name!r} shipped in {PRETRAINED_DIR}")
    model, spec = load_policy(zip_path)
    return model, spec, json.loads(json_path.read_text())


def _fmt(stat: dict) -> str:
    mean, std = stat.get("mean"), stat.get("std")
    if mean is None or not math.isfinite(mean):
        return "n/a"
    return f"{mean:.4g} ± {std:.2g}"


def format_table(result: dict) -> str:
    """The evaluation as a plain-text table (one row per policy), with changes vs. the expert."""
    header = ("policy", "RMSE", "max error", "chattering", "control effort", "diverged")
    rows = []
    for name, stats in result["policies"].items():
        rows.append((name, *(_fmt(stats[k]) for k in METRIC_KEYS), f"{100 * stats['diverged_share']:.0f} %"))
    expert = result["policies"].get("expert")
    for name, stats in result["policies"].items():
        if name == "expert" or expert is None:
            continue
        cells = []
        for k in METRIC_KEYS:
            a, b = expert[k]["mean"], stats[k]["mean"]
            cells.append(f"{100 * (b - a) / a:+.1f} %" if a and b is not None else "n/a")
        rows.append((f"{name} vs expert", *cells, ""))
    widths = [max(len(str(r[i])) for r in (header, *rows)) for i in range(len(header))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(header, widths))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(str(c).ljust(w) for c, w in zip(r, widths)) for r in rows]
    n_seeds = len(result.get("per_seed", [])) or 1
    out = f"{result['episodes']} episodes (mean ± std over episodes that did not diverge)"
    if n_seeds > 1:
        out += f", residual and pure RL pooled over {n_seeds} training seeds"
    out += "\n" + "\n".join(lines)
    blocks = [("residual / expert - 1", result.get("relative_change"))]
    blocks += [(f"residual / {name} - 1", rc) for name, rc in result.get("relative_change_to", {}).items()]
    for title, rc in blocks:
        if rc:
            cells = [f"{k} {_pct(v['mean'])} [{_pct(v['ci95'][0]) if v['ci95'] else 'n/a'}, "
                     f"{_pct(v['ci95'][1]) if v['ci95'] else 'n/a'}]" for k, v in rc.items()]
            out += f"\n{title} per episode pair, mean [95 % CI]: " + "; ".join(cells)
    return out


def _pct(x) -> str:
    return "n/a" if x is None else f"{100 * x:+.1f} %"
