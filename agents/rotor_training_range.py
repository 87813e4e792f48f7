"""Does training on a wider randomisation than the benchmark's make the rotor residual lose fewer
episodes? A pilot study of ``quadtrack train --train-env-kwargs`` (issue 12).

The benchmark's lost episodes are the slow motors (docs/RESIDUAL_RL.md, the lost-episodes
section): tau_m near the top of the range [0.01, 0.08] s that its episodes draw, where the
expert's one motor model is most wrong; the residual, trained on the benchmark's own draw, meets a
lost episode rarely (a fraction of a percent of its episodes), too rarely to learn to avoid one. A policy
trained on tau_m up to beyond the range (``--train-env-kwargs motor_tau=[0.01,0.12]``) meets such
episodes far more often. :func:`study` flies the expert, the shipped residuals and residuals
trained that way (the same configuration and training seeds otherwise) on three sets of episodes
that nothing else uses:

``benchmark``
    the benchmark as judged (seeds from 7,000,000): lost episodes, and the tail RMSE and the
    chattering against the expert, per episode pair (as the report computes them);
``slow end``
    the benchmark with tau_m drawn in [0.064, 0.08] s (seeds from 7,100,000), the slice where
    its lost episodes are: lost episodes;
``beyond``
    tau_m drawn in [0.08, 0.12] s (seeds from 7,200,000), outside the benchmark, inside the
    wider training range: lost episodes (what the wider training should help at the least).

Per set: each policy's lost episodes, pooled over its training seeds; and, paired by episode,
the share of the wider-trained seeds that lost it minus the share of the shipped seeds that lost
it, with a bootstrap 95 % interval over the episodes (:func:`agents.stats.bootstrap_ci`), read as
"fewer", "more" or "no detectable difference" (:func:`agents.rotor_divergence.verdict`).

``python scripts/rotor_training_range_study.py --runs DIR ...`` writes :data:`DATA`;
:func:`markdown` renders the block ``rotor-benchmark-training-range`` of docs/RESIDUAL_RL.md.
"""

from __future__ import annotations

import json
from pathlib import Path

from agents.stats import format_change

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "docs" / "data" / "rotor_training_range.json"

#: (name, first seed, the benchmark's keywords changed) of the study's episode sets
SETS = (("benchmark", 7_000_000, {}),
        ("slow end", 7_100_000, {"motor_tau": [0.064, 0.08]}),
        ("beyond", 7_200_000, {"motor_tau": [0.08, 0.12]}))
DEFAULT_EPISODES = (1000, 2000, 1000)  #: episodes of each set


def study(shipped: list, wider: list, env_id: str, env_kwargs: dict, *, episodes=DEFAULT_EPISODES) -> dict:
    """The study's JSON (module docstring). ``shipped`` and ``wider``: ``[(training seed, model,
    spec)]`` (:func:`agents.evaluate.load_pretrained_rotor`, :func:`agents.policy.load_policy`);
    every policy flies the same episodes of each set."""
    from agents.evaluate import episode_metrics, evaluate_policy_on, held_out_seeds, zero_policy
    from agents.rotor_divergence import fly_residuals, paired_changes
    from agents.stats import bootstrap_ci, wilson_interval

    out = {"env_id": env_id, "sets": []}
    for (name, first, changed), n in zip(SETS, episodes):
        seeds = held_out_seeds(first, int(n))
        kwargs = {**env_kwargs, **changed}
        expert, dt = evaluate_policy_on(env_id, kwargs, seeds, lambda env: zero_policy(env.action_space))
        expert_rows = [episode_metrics(e, dt) for e in expert]
        entry = {"name": name, "seeds_from": first, "episodes": len(seeds), "changed": changed,
                 "expert": {"lost": int(sum(e.diverged for e in expert))}}
        lost = {}
        for label, models in (("shipped", shipped), ("wider", wider)):
            lost[label], rows, groups = fly_residuals(models, env_id, kwargs, seeds)
            k, runs = int(lost[label].sum()), int(lost[label].size)
            entry[label] = {"lost": k, "runs": runs, "wilson95": wilson_interval(k, runs),
                            "per_seed": [{"seed": m[0], "lost": int(r.sum())} for m, r in zip(models, lost[label])],
                            "relative_change": paired_changes(rows, expert_rows, groups, len(models))}
        diff = lost["wider"].mean(axis=0) - lost["shipped"].mean(axis=0)
        entry["difference"] = {"mean": float(diff.mean()), "ci95": bootstrap_ci(diff)}
        out["sets"].append(entry)
    out["shipped_seeds"] = [s for s, _, _ in shipped]
    out["wider_seeds"] = [s for s, _, _ in wider]
    return out


_RATE_WORDS = {"fewer": "fewer episodes than", "more": "more episodes than",
               "no detectable difference": "about as many episodes as (no detectable difference from)"}


def markdown() -> str:
    """The block ``rotor-benchmark-training-range`` (from :data:`DATA`)."""
    from agents.rotor_divergence import verdict

    d = json.loads(DATA.read_text())
    pct = lambda v: f"{100 * v:.2f} %"  # noqa: E731
    seeds = ", ".join(map(str, d["wider_seeds"]))
    trained = ", ".join(f"{k} = {v}" for k, v in d["train_env_kwargs"].items())
    lines = [f"Residuals trained with `--train-env-kwargs` ({trained}) against the shipped ones of the same "
             f"training seeds ({seeds}), everything else as shipped ({d['wider_steps']:,} steps each); "
             "each set's episodes are flown by every policy (seeds used by nothing else):", "",
             "| episodes | expert lost | shipped: lost runs | wider training: lost runs | wider − shipped, per episode "
             "(95 %) | tail RMSE vs. expert: shipped / wider | chattering vs. expert: shipped / wider |",
             "|---|---|---|---|---|---|---|"]
    for s in d["sets"]:
        what = (f"{s['name']}: {s['episodes']:,} from seed {s['seeds_from']:,}"
                + (f", {', '.join(f'{k} in {v}' for k, v in s['changed'].items())}" if s["changed"] else ""))
        sh, wi, diff = s["shipped"], s["wider"], s["difference"]
        change = {key: " / ".join(format_change(g["relative_change"][key], pairs=False) for g in (sh, wi))
                  for key in ("rmse", "chattering")}
        lines.append(f"| {what} | {s['expert']['lost']} | {sh['lost']} of {sh['runs']:,} | {wi['lost']} of "
                     f"{wi['runs']:,} | {pct(diff['mean'])} [{pct(diff['ci95'][0])}, {pct(diff['ci95'][1])}]: "
                     f"{verdict(diff)} | {change['rmse']} | {change['chattering']} |")
    judged = next(s for s in d["sets"] if not s["changed"])
    word = verdict(judged["difference"])
    lines += ["", f"On the benchmark's own draw, the one the report's held-out episodes come from, the wider-trained "
              f"residuals lose {_RATE_WORDS[word]} the shipped ones"
              + (": the wider training is a way towards the lost-episodes target." if word == "fewer" else
                 ": at this sample size the wider training does not bring the lost-episodes target nearer.")]
    lines += ["", f"(`{d['command']}`; data: docs/data/{DATA.name}. The wider-trained policies are not shipped; "
              "their training commands are in issue 12's closing notes.)"]
    return "\n".join(lines) + "\n"
