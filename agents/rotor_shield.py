"""Does a safety shield keep the rotor residual from losing episodes? A study of simple shields.

The rotor benchmark's residual loses a few episodes in a thousand, about as many as the expert
(:mod:`agents.rotor_divergence`), and loses them the way the expert does: the attitude swings past
the safe box's 1.2 rad while the rotors saturate. A common remedy in residual RL is a *shield*:
a rule that hands control back to the expert alone while the measured state looks dangerous. This
module flies the shipped residuals (``quadtrack evaluate --pretrained rotor``) through such rules
and counts what they change.

A :class:`Shield` watches three signals of the (unnormalised) observation, each against its own
threshold: the tilt ``max(|phi|, |theta|)`` (measured), the roll and pitch rate rows
``max(|eps'_phi|, |eps'_theta|)`` (on the rotor plant the reference's roll and pitch are not
tracked, so these are the measured rates), and the highest measured rotor speed ``w_i / w_hover - 1``
(the allocation saturates near its top). When any one exceeds its threshold the policy's action is
replaced by 0 for ``hold`` steps (the count restarts while the danger lasts). The residual then
decays through the environment's residual filter (``residual_filter``, beta = 0.95 in the shipped
policies' environment: a time constant of about 0.2 s at 100 Hz) and the expert flies alone.

:func:`study` flies the expert, the unshielded residuals and each shield of :data:`SHIELDS` on the
same episodes, seeds from :data:`SHIELD_SEED_BASE` on: never used in training, tuning, the report's
held-out evaluation (1,000,000 + k), the divergence study (from 1,000,050) or the analysis
(from 2,000,000). Its JSON:

``expert``
    lost episodes of the expert alone;
``signals``
    the 95th and 99th percentiles of the three signals over the steps of the unshielded residuals'
    episodes that were not lost, beside their values in the last 0.5 s of the lost ones (where the
    thresholds of :data:`SHIELDS` sit);
``shields``
    per rule (the first, ``"none"``, is the unshielded residual): lost runs in all and per training
    seed, the share of flown steps with the shield on, the paired difference of lost runs against
    the unshielded residual (per episode, the share of seeds that lost it; bootstrap 95 % interval
    over the episodes) and its verdict (:func:`agents.rotor_divergence.verdict`: "more", "fewer" or
    "no detectable difference"), and the tail RMSE's and the chattering's ``shielded / expert - 1``
    per episode pair (two-level bootstrap over seeds and episodes).

``python scripts/rotor_shield_study.py`` writes :data:`DATA`; :func:`markdown` renders the block
``rotor-benchmark-shield`` of docs/RESIDUAL_RL.md.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from quad_env.envs.core import OBS_ATTITUDE, OBS_RATE, OBS_ROTOR_SPEEDS, OBS_SIZE_RESIDUAL

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "docs" / "data" / "rotor_shield_study.json"
SHIELD_SEED_BASE = 3_000_000  #: first seed of the study's episodes (module docstring)
DEFAULT_EPISODES = 1000
TAIL_STEPS = 50  #: the steps before a loss whose signals the study reports (0.5 s at 100 Hz)
SIGNALS = ("tilt", "rate", "rotor_speed")  #: the keys of :func:`signals`, in its order


@dataclass(frozen=True)
class Shield:
    """Hand control to the expert alone (action 0) for ``hold`` steps once a signal exceeds its
    threshold (module docstring); ``inf`` switches a signal off."""

    name: str
    tilt: float = math.inf         #: max(|phi|, |theta|) measured [rad]
    rate: float = math.inf         #: max(|phi'|, |theta'|) measured [rad/s]
    rotor_speed: float = math.inf  #: max_i w_i / w_hover - 1 measured [1]
    hold: int = 10                 #: steps the shield is on from the last danger (that step included)

    def __post_init__(self):
        if not (isinstance(self.hold, int) and self.hold >= 1):
            raise ValueError(f"hold must be a positive integer, got {self.hold!r}")


#: The rules studied: thresholds near the 95th and 99th percentiles of the signals in the residual's
#: flown episodes (the study's ``signals``), so that each stays off most of the time.
SHIELDS = (
    Shield("any of tilt 0.85 rad, rate 6 rad/s, rotor speed +40 %, 50 steps", tilt=0.85, rate=6.0,
           rotor_speed=0.4, hold=50),
    Shield("rotor speed +40 %, 10 steps", rotor_speed=0.4, hold=10),
    Shield("tilt 0.95 rad, 20 steps", tilt=0.95, hold=20),
    Shield("rate 8 rad/s, 20 steps", rate=8.0, hold=20),
)


def signals(obs) -> dict:
    """The shield's three signals of a batch of unnormalised observations (n, size) of the rotor
    residual env: ``tilt``, ``rate``, ``rotor_speed`` (each (n,); as observed, so clipped to
    ``obs_clip``, 10 by default)."""
    obs = np.asarray(obs)
    return {"tilt": np.maximum(abs(obs[:, OBS_ATTITUDE]), abs(obs[:, OBS_ATTITUDE + 1])),
            "rate": np.maximum(abs(obs[:, OBS_RATE + 3]), abs(obs[:, OBS_RATE + 4])),
            "rotor_speed": obs[:, OBS_SIZE_RESIDUAL:OBS_SIZE_RESIDUAL + OBS_ROTOR_SPEEDS].max(axis=1)}


def danger(obs, shield: Shield):
    """Where a signal of ``obs`` exceeds the shield's threshold ((n,) bools)."""
    s = signals(obs)
    return (s["tilt"] > shield.tilt) | (s["rate"] > shield.rate) | (s["rotor_speed"] > shield.rotor_speed)


def shielded_policy(policy, shield: Shield, record: list | None = None):
    """``policy(obs) -> actions`` with ``shield``: the action rows of the drones whose shield is on
    are 0. The shield of a drone turns on at a danger and stays on for ``hold`` steps from the last
    one (that step included). ``record`` (a list) gets each call's (n,) bools of the shield being on. One batch of
    episodes per returned policy (the hold counts are its state)."""
    state = {"hold": None}

    def shielded(obs):
        action = np.array(policy(obs), dtype=np.float32)
        hold = state["hold"]
        if hold is None:
            hold = state["hold"] = np.zeros(len(action), dtype=np.int64)
        hold[:] = np.where(danger(obs, shield), shield.hold, np.maximum(hold - 1, 0))
        on = hold > 0
        action[on] = 0.0
        if record is not None:
            record.append(on)
        return action

    return shielded


def _recorded(policy_factory, record: list):
    """A policy factory whose policies also append each call's :func:`signals` ((n, 3): tilt,
    rate, rotor speed) to ``record``."""
    def factory(env):
        policy = policy_factory(env)

        def recording(obs):
            record.append(np.stack(list(signals(obs).values()), axis=1).astype(np.float32))
            return policy(obs)
        return recording
    return factory


def study(models: list, env_id: str, env_kwargs: dict, *, shields=SHIELDS, episodes: int = DEFAULT_EPISODES,
          seed: int = SHIELD_SEED_BASE) -> dict:
    """The study's JSON (module docstring). ``models``: ``[(seed, model, spec)]``, rearranged from the
    ``(model, spec, seed, path)`` of :func:`agents.evaluate.load_pretrained_rotor`; every policy flies the episodes
    ``seed .. seed + episodes - 1``."""
    from agents.evaluate import episode_metrics, evaluate_policy_on, held_out_seeds, model_policy, zero_policy
    from agents.rotor_divergence import paired_changes, verdict
    from agents.stats import bootstrap_ci

    seeds = held_out_seeds(seed, episodes)
    expert_eps, dt = evaluate_policy_on(env_id, env_kwargs, seeds, lambda env: zero_policy(env.action_space))
    expert_rows = [episode_metrics(e, dt) for e in expert_eps]
    result = {"episodes": len(seeds), "seeds_from": seeds[0], "env_id": env_id,
              "training_seeds": [s for s, _, _ in models],
              "expert": {"lost": int(sum(e.diverged for e in expert_eps)), "runs": len(seeds)}}
    rules, baseline_lost, signal_runs = [None, *shields], None, []
    result["shields"] = []
    for rule in rules:
        lost, rows, groups, on_steps, flown_steps = [], [], [], 0, 0
        for train_seed, model, spec in models:
            record, signal_rows = [], []

            def factory(env, m=model, s=spec, rule=rule, record=record):
                policy = model_policy(m, env.single_observation_space, s.normalizer())
                return policy if rule is None else shielded_policy(policy, rule, record)
            eps, _ = evaluate_policy_on(env_id, env_kwargs, seeds,
                                        _recorded(factory, signal_rows) if rule is None else factory)
            lengths = np.array([e.length for e in eps])
            flying = np.arange(max(lengths))[:, None] < lengths[None, :]  # (T, episodes): steps flown
            flown_steps += int(flying.sum())
            if rule is not None:
                on_steps += int((np.stack(record)[:len(flying)] & flying).sum())
            else:
                signal_runs.append((np.stack(signal_rows)[:len(flying)], flying,
                                    np.array([e.diverged for e in eps]), lengths))
            lost.append([e.diverged for e in eps])
            rows += [episode_metrics(e, dt) for e in eps]
            groups += [train_seed] * len(eps)
        lost = np.array(lost, dtype=bool)  # (seeds, episodes)
        entry = {"name": "none" if rule is None else rule.name, "rule": None if rule is None else asdict(rule),
                 "lost": int(lost.sum()), "runs": int(lost.size),
                 "per_seed": [int(row.sum()) for row in lost],
                 "shield_on_share": on_steps / flown_steps}
        if rule is None:
            baseline_lost = lost
        else:
            diff = lost.mean(axis=0) - baseline_lost.mean(axis=0)
            entry["difference"] = {"mean": float(diff.mean()), "ci95": bootstrap_ci(diff)}
            entry["verdict"] = verdict(entry["difference"])
        entry["relative_change"] = paired_changes(rows, expert_rows, groups, len(models))
        result["shields"].append(entry)
    result["signals"] = _signal_percentiles(signal_runs)
    return result


def _signal_percentiles(runs: list) -> dict:
    """``signals`` of the JSON from the unshielded runs' recorded signals ``[(values (T, E, 3),
    flying (T, E), lost (E,), lengths (E,))]``."""
    flown, tails = {k: [] for k in SIGNALS}, {k: [] for k in SIGNALS}
    for values, flying, lost, lengths in runs:
        T = flying.shape[0]
        tail = (np.arange(T)[:, None] >= lengths[None, :] - TAIL_STEPS) & flying & lost[None, :]
        for i, k in enumerate(SIGNALS):
            v = values[:, :, i]
            flown[k].append(v[flying & ~lost[None, :]])
            tails[k].append(v[tail])
    out = {}
    for k in flown:
        f, t = np.concatenate(flown[k]), np.concatenate(tails[k])
        out[k] = {"flown_p95": float(np.percentile(f, 95)), "flown_p99": float(np.percentile(f, 99)),
                  "lost_tail_median": float(np.median(t)) if t.size else None,
                  "lost_tail_max": float(t.max()) if t.size else None}
    return out


def markdown() -> str:
    """The block ``rotor-benchmark-shield`` (from :data:`DATA`)."""
    from agents.stats import format_change

    d = json.loads(DATA.read_text())
    ex = d["expert"]
    pct = lambda v: f"{100 * v:.2f} %"  # noqa: E731
    lines = [f"{d['episodes']:,} episodes (seeds from {d['seeds_from']:,}, used by nothing else), the "
             f"{len(d['training_seeds'])} shipped residuals through each rule; the expert alone loses "
             f"{ex['lost']} of them ({pct(ex['lost'] / ex['runs'])}).", "",
             "| rule | lost runs | per seed | shield on | lost vs. no shield (95 %) | tail RMSE vs. expert | "
             "chattering vs. expert |", "|---|---|---|---|---|---|---|"]
    for s in d["shields"]:
        vs = ("–" if "difference" not in s else
              f"{pct(s['difference']['mean'])} [{pct(s['difference']['ci95'][0])}, "
              f"{pct(s['difference']['ci95'][1])}]: {s['verdict']}")
        lines.append(f"| {'no shield (the shipped residual)' if s['rule'] is None else s['name']} | "
                     f"{s['lost']} of {s['runs']:,} ({pct(s['lost'] / s['runs'])}) | "
                     f"{', '.join(str(k) for k in s['per_seed'])} | {pct(s['shield_on_share'])} | {vs} | "
                     f"{format_change(s['relative_change']['rmse'], pairs=False)} | "
                     f"{format_change(s['relative_change']['chattering'], pairs=False)} |")
    sig = d["signals"]
    names = {"tilt": "tilt [rad]", "rate": "roll/pitch rate [rad/s]", "rotor_speed": "rotor speed w/w_hover − 1"}
    lines += ["", "The signals over the unshielded residuals' steps (flown episodes), and in the last "
              f"{TAIL_STEPS} steps of the lost ones:", "",
              "| signal | flown, 95th pct. | flown, 99th pct. | lost, last 0.5 s: median | lost, last 0.5 s: max |",
              "|---|---|---|---|---|"]
    for k, v in sig.items():
        f = lambda x: "–" if x is None else f"{x:.3g}"  # noqa: E731
        lines.append(f"| {names[k]} | {f(v['flown_p95'])} | {f(v['flown_p99'])} | {f(v['lost_tail_median'])} | "
                     f"{f(v['lost_tail_max'])} |")
    shielded = d["shields"][1:]
    more = [s for s in shielded if s["verdict"] == "more"]
    fewer = [s for s in shielded if s["verdict"] == "fewer"]
    summary = (f"{len(fewer)} of the {len(shielded)} rules lose fewer runs than the unshielded residual, "
               f"{len(more)} lose more, and {len(shielded) - len(fewer) - len(more)} cannot be told apart from it "
               "(paired by episode).")
    lines += ["", summary, "", f"(`{d['command']}`; data: docs/data/{DATA.name}.)"]
    return "\n".join(lines) + "\n"
