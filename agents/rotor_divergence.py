"""How often the rotor benchmark's residual loses an episode, on enough episodes to tell.

The issue's target "no more diverged episodes than the expert" is judged on the 50 held-out
episodes of ``scripts/rotor_benchmark_report.py``. The expert loses about one episode in a few
hundred there, so 50 episodes (and 250 residual runs: 5 seeds x 50) cannot separate two rates of
that size: one lost episode more or less decides the verdict. :func:`study` flies the expert
and every shipped residual (``quadtrack evaluate --pretrained rotor``) on many more held-out
episodes, seeds from :data:`STUDY_SEED_BASE` on (after the report's 50; never used in training,
tuning or analysis), and compares the two rates on the same episodes:

``expert`` / ``residual``
    lost episodes, their share and its Wilson 95 % interval (the residual's pooled over seeds x
    episodes: the five seeds fly the same episodes, so its interval treats correlated runs as
    independent and is narrower than it should be; the paired difference below does not);
``difference``
    per episode, the share of the seeds whose residual lost it minus 1 if the expert lost it, 0
    if not; its mean (residual rate - expert rate) with a bootstrap 95 % interval over the
    episodes (:func:`agents.stats.bootstrap_ci`);
``overlap``
    (seed, episode) runs lost by both, by the residual only, and episodes lost by the expert
    that every seed's residual flew;
``relative_change``
    the tail RMSE's and the chattering's ``residual / expert - 1`` per episode pair, as in the
    report (two-level bootstrap over seeds and episodes): the headline numbers on 20 times more
    episodes.

``python scripts/rotor_divergence_study.py`` writes :data:`DATA`; :func:`markdown` renders the
block ``rotor-benchmark-divergence`` of docs/RESIDUAL_RL.md, its sentence computed from the
interval (so it can say "more", "fewer" or "no detectable difference").
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from agents.stats import format_change

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "docs" / "data" / "rotor_divergence_study.json"
EVALUATION = ROOT / "docs" / "data" / "rotor_benchmark_evaluation.json"  # (the report's: its episodes and seeds)
STUDY_SEED_BASE = 1_000_050  #: first seed: after the report's 50 held-out episodes (1,000,000 + k)
DEFAULT_EPISODES = 1000
SLOW_SHARE = 0.25  #: lost episodes "are the slow motors" when at most this share of all draws is as slow


def study(models: list, env_id: str, env_kwargs: dict, *, episodes: int = DEFAULT_EPISODES,
          seed: int = STUDY_SEED_BASE) -> dict:
    """The study's JSON (module docstring). ``models``: ``[(seed, model, spec)]``, rearranged from the
    ``(model, spec, seed, path)`` of :func:`agents.evaluate.load_pretrained_rotor`
    (``spec.normalizer()`` their observation
    normalisation); every policy flies the same episodes ``seed .. seed + episodes - 1``."""
    from agents.evaluate import (
        PAIRED_KEYS,
        episode_metrics,
        evaluate_policy_on,
        held_out_seeds,
        zero_policy,
    )

    seeds = held_out_seeds(seed, episodes)
    expert_eps, dt = evaluate_policy_on(env_id, env_kwargs, seeds, lambda env: zero_policy(env.action_space))
    expert_lost = np.array([e.diverged for e in expert_eps])
    expert_rows = [episode_metrics(e, dt) for e in expert_eps]
    lost, rows, groups = fly_residuals(models, env_id, env_kwargs, seeds)
    result = {"episodes": len(seeds), "seeds_from": seeds[0], "env_id": env_id,
              "training_seeds": [s for s, _, _ in models]}
    result.update(compare(expert_lost, lost, [s for s, _, _ in models], seeds))
    result["draws"] = lost_draws(expert_lost, lost, *episode_draws(env_id, env_kwargs, seeds))
    result["relative_change"] = paired_changes(rows, expert_rows, groups, len(models),
                                               [k for k in PAIRED_KEYS if k != "max_error"])
    return result


def fly_residuals(models: list, env_id: str, env_kwargs: dict, seeds) -> tuple[np.ndarray, list, list]:
    """Every policy of ``models`` (``[(training seed, model, spec)]``) on the episodes ``seeds``:
    (lost, a (policies, episodes) bool array; the episodes' metrics, one policy after the other
    (:func:`agents.evaluate.episode_metrics`, None where lost); each row's training seed)."""
    from agents.evaluate import episode_metrics, evaluate_policy_on, model_policy

    lost, rows, groups = [], [], []
    for train_seed, model, spec in models:
        eps, dt = evaluate_policy_on(env_id, env_kwargs, seeds, lambda env, m=model, s=spec: model_policy(
            m, env.single_observation_space, s.normalizer()))
        lost.append([e.diverged for e in eps])
        rows += [episode_metrics(e, dt) for e in eps]
        groups += [train_seed] * len(eps)
    return np.array(lost, dtype=bool).reshape(len(models), len(seeds)), rows, groups


def episode_draws(env_id: str, env_kwargs: dict, seeds) -> tuple[np.ndarray, np.ndarray]:
    """The motor time constant tau_m [s] and the reference's name that each episode seeded
    ``seeds[i]`` draws (the plant's, as the vector env draws it for drone i)."""
    from agents.environments import make_vector_env

    env = make_vector_env(env_id, len(seeds), env_kwargs)
    try:
        _, info = env.reset(seed=[int(s) for s in seeds])
        inv_tau = np.array(env.unwrapped.batch.lanes.plant.inv_tau[:len(seeds)], dtype=np.float64)
        tau = np.divide(1.0, inv_tau, out=np.zeros_like(inv_tau), where=inv_tau != 0)
        return tau, np.array(info["reference"], dtype=object)
    finally:
        env.close()


def lost_draws(expert_lost, residual_lost, tau, reference) -> dict:
    """``draws`` of the study's JSON: the tau_m and references of the lost episodes (the expert's)
    and runs (the residual's, every seed), and the share of all the episodes whose tau_m is at
    least the smallest tau_m of a lost one (how far into the slow end of the range the losses are)."""
    e = np.asarray(expert_lost, dtype=bool)
    r = np.asarray(residual_lost, dtype=bool)
    tau = np.asarray(tau, dtype=np.float64)
    runs = np.nonzero(r)[1]  # (the episode of each lost run)
    lost_tau = np.concatenate([tau[e], tau[runs]])
    refs = list(reference[e]) + list(reference[runs])
    return {"expert_lost_motor_tau": [float(t) for t in tau[e]],
            "residual_lost_motor_tau": [float(t) for t in tau[runs]],
            "lost_references": {str(name): refs.count(name) for name in sorted(set(refs))},
            "motor_tau_range": [float(tau.min()), float(tau.max())],
            "share_at_least_lost_min": (float(np.mean(tau >= lost_tau.min())) if lost_tau.size else None)}


def compare(expert_lost, residual_lost, training_seeds: list, episode_seeds: list) -> dict:
    """The counting part of :func:`study`: ``expert_lost`` (E,) and ``residual_lost`` (S, E)
    bools of the same episodes -> ``expert``, ``residual``, ``per_seed``, ``difference``,
    ``overlap`` (module docstring)."""
    from agents.stats import bootstrap_ci, wilson_interval

    e = np.asarray(expert_lost, dtype=bool)
    r = np.asarray(residual_lost, dtype=bool)
    if r.ndim != 2 or r.shape[1] != e.size:
        raise ValueError(f"residual_lost must be (seeds, {e.size}), got {r.shape}")
    n_seeds, n = r.shape
    k_e, k_r = int(e.sum()), int(r.sum())
    diff = r.mean(axis=0) - e
    return {
        "expert": {"lost": k_e, "runs": n, "share": k_e / n, "wilson95": wilson_interval(k_e, n)},
        "residual": {"lost": k_r, "runs": n_seeds * n, "share": k_r / (n_seeds * n),
                     "wilson95": wilson_interval(k_r, n_seeds * n)},
        "per_seed": [{"seed": s, "lost": int(row.sum()), "share": float(row.mean())}
                     for s, row in zip(training_seeds, r)],
        "difference": {"mean": float(diff.mean()), "ci95": bootstrap_ci(diff)},
        "overlap": {"both": int((r & e[None, :]).sum()), "residual_only": int((r & ~e[None, :]).sum()),
                    "expert_only_saved_by_every_seed": int((e & ~r.any(axis=0)).sum()),
                    "expert_lost_seeds": [int(s) for s, lost in zip(episode_seeds, e) if lost]},
    }


def verdict(difference: dict) -> str:
    """``"more"``, ``"fewer"`` or ``"no detectable difference"``: the residual's rate of lost
    episodes against the expert's, from the interval of their difference."""
    lo, hi = difference["ci95"]
    if lo > 0:
        return "more"
    if hi < 0:
        return "fewer"
    return "no detectable difference"


def chance_of_no_more_lost(rate: float, episodes: int, runs: int) -> float:
    """The probability that ``runs`` residual runs lose no larger share than the expert's
    ``episodes`` episodes, every run and episode lost independently with probability ``rate``.

    How often the target "no more diverged episodes than the expert", judged as the report
    judges it (shares, X / runs <= Y / episodes), holds for a residual exactly as safe as the
    expert: a sum over the expert's binomial count Y of the chance that the residual's count X
    is at most Y runs / episodes.
    """
    def pmf(n: int, k: int) -> float:
        return math.comb(n, k) * rate ** k * (1.0 - rate) ** (n - k)

    return sum(pmf(episodes, y) * sum(pmf(runs, x) for x in range(min(runs, y * runs // episodes) + 1))
               for y in range(episodes + 1))


def markdown() -> str:
    """The block ``rotor-benchmark-divergence`` (from :data:`DATA`)."""
    d = json.loads(DATA.read_text())
    ex, res, diff = d["expert"], d["residual"], d["difference"]
    pct = lambda v: f"{100 * v:.2f} %"  # noqa: E731
    ci = lambda c: f"[{pct(c[0])}, {pct(c[1])}]"  # noqa: E731
    word = verdict(diff)
    lines = [f"{d['episodes']:,} more held-out episodes (seeds from {d['seeds_from']:,}), the expert and the "
             f"{len(d['training_seeds'])} shipped residuals on the same episodes:", "",
             "| policy | lost episodes | share | Wilson 95 % |", "|---|---|---|---|",
             f"| expert | {ex['lost']} of {ex['runs']:,} | {pct(ex['share'])} | {ci(ex['wilson95'])} |",
             f"| expert + residual (pooled over seeds) | {res['lost']} of {res['runs']:,} | {pct(res['share'])} | "
             f"{ci(res['wilson95'])} |"]
    lines += [f"| residual, seed {s['seed']} | {s['lost']} of {ex['runs']:,} | {pct(s['share'])} | |"
              for s in d["per_seed"]]
    ov = d["overlap"]
    rc = d["relative_change"]
    sentence = {"more": "the residual loses more episodes than the expert",
                "fewer": "the residual loses fewer episodes than the expert",
                "no detectable difference": "the two rates are not distinguishable at this sample size"}[word]
    lines += ["", f"Residual rate − expert rate, paired by episode: {pct(diff['mean'])}, 95 % bootstrap interval "
              f"{ci(diff['ci95'])}: **{sentence}**. Of the residual's {res['lost']} lost runs (seed, episode), "
              f"{ov['both']} are on episodes the expert loses too and {ov['residual_only']} on episodes it flies; "
              f"{ov['expert_only_saved_by_every_seed']} of the expert's {ex['lost']} lost episodes are flown by "
              "every seed's residual.",
              _chance_sentence(ex["share"]),
              f"On the same episodes the residual's tail RMSE changes by {format_change(rc['rmse'])} and its "
              f"chattering by {format_change(rc['chattering'])} against the expert (two-level bootstrap over seeds "
              "and episodes).",
              *([_draws_sentence(d["draws"])] if "draws" in d else []),
              "", f"(`{d['command']}`; data: docs/data/{DATA.name}.)"]
    return "\n".join(lines) + "\n"


def _draws_sentence(dr: dict) -> str:
    """Where the lost episodes are in the benchmark's draws (:func:`lost_draws`)."""
    taus = dr["expert_lost_motor_tau"] + dr["residual_lost_motor_tau"]
    if not taus:
        return "No episode is lost."
    lo, hi = dr["motor_tau_range"]
    refs = ", ".join(f"{name} {k}" for name, k in dr["lost_references"].items())
    share = dr["share_at_least_lost_min"]
    where = ("they are the slow motors, against which the expert's one motor model, near the fast end of the "
             "range, is most wrong (the expert statistics' last rows)" if share <= SLOW_SHARE else
             "the losses are not confined to the slow end of the range")
    return (f"The lost episodes and runs all have a motor time constant tau_m of {min(taus):.3f} s or more "
            f"(the episodes draw tau_m in [{lo:.3f}, {hi:.3f}] s; {share:.0%} of them draw that much): {where}. "
            f"Their references: {refs}.")


def _chance_sentence(rate: float) -> str:
    """What the report's sample decides at the expert's measured rate (:func:`chance_of_no_more_lost`)."""
    ev = json.loads(EVALUATION.read_text())["evaluation"]
    episodes = int(ev["episodes"])
    runs = episodes * len(ev["per_seed"])
    chance = chance_of_no_more_lost(rate, episodes, runs)
    none = (1.0 - rate) ** runs
    return (f"A residual exactly as safe as the expert, both losing an episode independently with the expert's "
            f"rate here ({100 * rate:.2f} %), would meet the target \"no more diverged episodes than the expert\" "
            f"on the report's {episodes} episodes and {runs} runs with probability {chance:.0%} (when the expert "
            f"loses none of its {episodes}, the residual must lose none of {runs}: probability {none:.0%}).")


def paired_changes(rows: list, expert_rows: list, groups: list, n_models: int, keys=("rmse", "chattering")) -> dict:
    """``{key: treatment / expert - 1 per episode pair}`` (:func:`agents.stats.paired_relative_change`)
    of ``rows``, the episode metrics of ``n_models`` policies on the expert's episodes one after the
    other (``groups``: each row's training seed; a two-level bootstrap over seeds and episodes when
    there are several)."""
    from agents.stats import paired_relative_change

    column = lambda rs, k: [None if r is None else r[k] for r in rs]  # noqa: E731
    return {k: paired_relative_change(column(rows, k), column(expert_rows, k) * n_models,
                                      groups=groups if n_models > 1 else None)
            for k in keys}
