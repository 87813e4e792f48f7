"""The rotor benchmark's multi-seed results: data, verdicts and the doc block that quotes them.

``python scripts/rotor_benchmark_report.py SWEEP_RESIDUAL SWEEP_PURE`` evaluates every trial of
the two ``quadtrack sweep`` folders (the residual on ``QuadRotorResidualBenchmark-v0``, pure RL on
``QuadTracking-v0`` with the same preset) on held-out episodes with the baselines
(:func:`agents.evaluate.evaluate_models`), and writes ``docs/data/rotor_benchmark_evaluation.json``
(the evaluation, the two sweeps' ``summary.json`` trials and the command) and the learning-curve
figure (with ``--pure-from`` pure RL's results are carried over from an earlier report instead,
:func:`carry_pure_rl`). :func:`markdown` renders the block ``rotor-benchmark-results`` of docs/RESIDUAL_RL.md,
with the issue's targets judged from the numbers (:func:`verdicts`).
"""

from __future__ import annotations

import json
from pathlib import Path

from agents.stats import format_change

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "docs" / "data" / "rotor_benchmark_evaluation.json"
FIGURE = ROOT / "docs" / "figures" / "rotor_learning_curves.png"

#: The issue's targets (rotor-level residual RL, "How it will be judged").
RMSE_TARGET = -0.25          #: mean relative change of the tail RMSE against the expert, at most
RMSE_CI_UPPER = -0.10        #: the upper end of its 95 % interval, at most
CHATTERING_LIMIT = 0.05      #: relative change of the chattering, at most
MAX_STEPS = 300_000          #: training budget per seed
MAX_WALL = 45 * 60           #: seconds per seed


def carry_pure_rl(evaluation: dict, earlier: dict) -> dict:
    """``evaluation`` (of the residual and the baselines, without pure RL) with pure RL's held-out
    results taken from ``earlier``, an earlier report's JSON (``--pure-from`` of
    scripts/rotor_benchmark_report.py: pure RL flies its own environment, which a new residual
    does not change). Both must be on the same held-out episodes: a different episode count is
    a ValueError, and so is an ``evaluation`` that has pure RL already or an ``earlier`` without it."""
    before = earlier["evaluation"]
    if before["episodes"] != evaluation["episodes"]:
        raise ValueError(f"the earlier report has {before['episodes']} episodes, this one {evaluation['episodes']}")
    if "pure_rl" in evaluation["policies"] or "pure_rl_per_seed" in evaluation:
        raise ValueError("this evaluation flew pure RL already")
    if "pure_rl" not in before["policies"] or "pure_rl_per_seed" not in before:
        raise ValueError("the earlier report has no pure-RL results")
    out = {**evaluation, "policies": {**evaluation["policies"], "pure_rl": before["policies"]["pure_rl"]}}
    out["pure_rl_per_seed"] = before["pure_rl_per_seed"]
    return out


def verdicts(data: dict) -> list[tuple[str, str, str]]:
    """``(target, measured, "met" | "not met")`` for each judged target (``data``: the report's
    JSON, plus ``"tuned_geometric"``, the RMSE change against the tuned geometric baseline, where
    that study has been run: :func:`markdown` adds it)."""
    ev = data["evaluation"]
    pol = ev["policies"]
    rc = ev.get("relative_change", {})
    out = []
    r = rc.get("rmse", {})
    ok = r.get("mean") is not None and r["mean"] <= RMSE_TARGET and r["ci95"] and r["ci95"][1] <= RMSE_CI_UPPER
    out.append((f"tail RMSE vs expert <= {RMSE_TARGET:+.0%}, CI upper <= {RMSE_CI_UPPER:+.0%}",
                format_change(r), "met" if ok else "not met"))
    res_div, exp_div = pol["residual"]["diverged_share"], pol["expert"]["diverged_share"]
    out.append(("no more diverged episodes than the expert", f"{res_div:.1%} vs {exp_div:.1%}",
                "met" if res_div <= exp_div else "not met"))
    c = rc.get("chattering", {})
    out.append((f"chattering not worse by more than {CHATTERING_LIMIT:.0%}", format_change(c),
                "met" if c.get("mean") is not None and c["mean"] <= CHATTERING_LIMIT else "not met"))
    for name in ("lowpass", "geometric"):
        rr = ev.get("relative_change_to", {}).get(name, {}).get("rmse", {})
        out.append((f"RMSE below the {name} baseline's (paired, episodes both fly)", format_change(rr),
                    "met" if rr.get("mean") is not None and rr["mean"] < 0 else "not met"))
    tuned = data.get("tuned_geometric")
    if tuned is not None:
        beaten = tuned.get("mean") is not None and tuned["mean"] < 0  # (None: no episode both fly)
        out.append(("RMSE below the geometric baseline's with gains tuned on training seeds "
                    "(scripts/rotor_geometric_tuning.py)", format_change(tuned), "met" if beaten else "not met"))
    for sweep in ("residual_sweep", "pure_sweep"):
        trials = data.get(sweep, [])
        steps = max((t.get("timesteps") or 0 for t in trials), default=0)
        wall = max((t.get("wall_seconds") or 0 for t in trials), default=0)
        out.append((f"{sweep.split('_')[0]} budget <= {MAX_STEPS:,} steps and <= 45 min per seed",
                    f"{steps:,} steps, at most {wall / 60:.1f} min", "met" if steps <= MAX_STEPS and wall <= MAX_WALL
                    else "not met"))
    return out


def _tuned_geometric() -> dict | None:
    """The residual's paired RMSE change against the tuned geometric baseline
    (agents.rotor_geometric), if that study has been run and a setting qualified."""
    from agents.rotor_geometric import DATA as GEOMETRIC

    if not GEOMETRIC.exists():
        return None
    ev = json.loads(GEOMETRIC.read_text()).get("evaluation")
    return None if ev is None else ev["relative_change_to"]["geometric"]["rmse"]


def _stat(s: dict) -> str:
    return "–" if s["mean"] is None else f"{s['mean']:.4g} ± {s['std']:.2g}"


def markdown() -> str:
    """The block ``rotor-benchmark-results`` (from :data:`DATA`)."""
    data = json.loads(DATA.read_text())
    data["tuned_geometric"] = _tuned_geometric()
    ev = data["evaluation"]
    seeds = len(ev.get("per_seed", []))
    lines = [f"{ev['episodes']} held-out episodes (seeds from 1,000,000), residual and pure RL over "
             f"{seeds} and {len(ev.get('pure_rl_per_seed', []))} training seeds; mean ± std over the episodes "
             "that did not diverge (pooled over seeds x episodes for the learned policies).", "",
             "| policy | tail RMSE [m] | max error [m] | chattering [rad/s²] | diverged |", "|---|---|---|---|---|"]
    lowpass_alpha = ev.get("lowpass", {}).get("alpha", "?")
    labels = {"expert": "expert (cascade ARPTNSMC, implicit, delay compensation)",
              "residual": "expert + residual (SAC)", "pure_rl": "pure RL (SAC on QuadTracking-v0)",
              "geometric": "geometric (Lee 2010)",
              "lowpass": f"expert + low-pass residual (alpha {lowpass_alpha}, tuned on training seeds)"}
    for name, s in ev["policies"].items():
        lines.append(f"| {labels.get(name, name)} | {_stat(s['rmse'])} | {_stat(s['max_error'])} | "
                     f"{_stat(s['chattering'])} | {s['diverged_share']:.0%} |")
    lines += ["", "Relative change of the residual per episode pair (residual / other − 1; 95 % bootstrap "
              "interval over training seeds and episodes):", "",
              "| against | tail RMSE | chattering | max error |", "|---|---|---|---|"]
    rows = [("expert", ev.get("relative_change", {}))] + list(ev.get("relative_change_to", {}).items())
    for name, rc in rows:
        lines.append(f"| {name} | {format_change(rc.get('rmse'))} | {format_change(rc.get('chattering'))} | "
                     f"{format_change(rc.get('max_error'))} |")
    lines += ["", "Per training seed (residual / expert − 1 of the tail RMSE):", "",
              "| seed | residual RMSE | relative change | diverged |", "|---|---|---|---|"]
    for row in ev.get("per_seed", []):
        change = format_change(row['relative_change']['rmse'])
        lines.append(f"| {row['seed']} | {_stat(row['residual']['rmse'])} | {change} "
                     f"| {row['residual']['diverged_share']:.0%} |")
    lines += ["", _summary_sentence(ev)]
    lines += ["", "| target | measured | verdict |", "|---|---|---|"]
    lines += [f"| {t} | {m} | **{v}** |" for t, m, v in verdicts(data)]
    lines += ["", f"(`{data['command']}`; learning curves: docs/figures/{FIGURE.name}.)"]
    return "\n".join(lines) + "\n"


def _summary_sentence(ev: dict) -> str:
    """What the numbers say, in words (computed, so it cannot disagree with the table)."""
    rc = ev.get("relative_change", {}).get("rmse", {})
    pol = ev["policies"]
    parts = []
    if rc.get("mean") is not None:
        word = "lower" if rc["mean"] < 0 else "higher"
        parts.append(f"Pooled over the seeds, the residual's tail RMSE is {abs(rc['mean']):.1%} {word} than the "
                     f"expert's on the episodes both fly")
    parts.append(f"it diverges in {pol['residual']['diverged_share']:.0%} of the episodes against the expert's "
                 f"{pol['expert']['diverged_share']:.0%}")
    unchanged = [r["seed"] for r in ev.get("per_seed", [])
                 if r["relative_change"]["rmse"].get("std") == 0.0 and r["relative_change"]["rmse"]["mean"] == 0.0]
    text = "; ".join(parts) + "."
    big = ev.get("largest_rmse_change")
    if big is not None and big.get("mean_without") is not None:
        seed, episode = big["label"]
        text += (f" The pair that changes most: seed {seed}'s residual on episode {episode:,}, a tail RMSE of "
                 f"{big['treatment']:.3g} m against the expert's {big['baseline']:.3g} m ({big['change']:+.0%}); "
                 f"without that one pair the mean change would be {big['mean_without']:+.1%}.")
    if unchanged:
        text += (f" {len(unchanged)} of {len(ev['per_seed'])} seeds ({', '.join(map(str, unchanged))}) never beat "
                 "the untrained zero residual in their evaluations during training, so their selected model is "
                 "that start: the expert itself.")
    return text


PILOTS = ROOT / "docs" / "data" / "rotor_pilots.json"


def pilots_markdown() -> str:
    """The block ``rotor-benchmark-pilots`` (from :data:`PILOTS`, ``scripts/rotor_pilots.py``):
    per pilot (or sweep), what it set and its selected evaluation against its step 0 (a sweep's
    RMSE and chattering: the mean over its trials whose selected evaluation has any episode flown)."""
    data = json.loads(PILOTS.read_text())

    def change(p, key):
        base, sel = p["step0"][key], p["selected"][key]
        return f" ({sel / base - 1:+.0%})" if p["settings"]["residual_filter"] is not None and base else ""

    def value(p, key, spec):
        v = p["selected"][key]
        return "–" if v != v else f"{v:{spec}}{change(p, key)}"  # (NaN: every episode diverged)

    def fmt(v):
        if v is None:
            return "–"
        if isinstance(v, list):
            return "/".join(f"{x:g}" for x in v[:3])
        return f"{v:g}" if isinstance(v, (int, float)) else str(v)

    lines = ["Pilots (seed 0) and sweeps (the mean over their seeds 0, 100, ..., 400), judged on the "
             "evaluation episodes of training (seeds from 100,000; never the held-out ones). For a "
             "residual, step 0 is the untrained zero residual, i.e. the expert; the change is the "
             "selected evaluation's against it.", "",
             "| run | env | seeds | eval episodes | steps | γ | residual x/y/z [m/s²] | residual filter "
             "| smoothness weight, scale | command variation weight | divergence penalty "
             "| diverged at step 0 | selected at | eval RMSE [m] "
             "| eval chattering | diverged |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for p in data["pilots"]:
        s, sel = p["settings"], p["selected"]
        env = s["env_id"] + (f" ({s['action_type']})" if s["action_type"] else "")
        lines.append(
            f"| {p['label']} | {env} | {p['seeds']} | {p['eval_episodes']} | {s['timesteps']:,} | {fmt(s['gamma'])} | "
            f"{fmt(s['residual_scale'])} | "
            f"{fmt(s['residual_filter'])} | {fmt(s['smoothness_weight'])}, {fmt(s['smoothness_scale'])} | "
            f"{fmt(s.get('command_variation_weight'))} | "
            f"{fmt(s['divergence_penalty'])} | {p['step0']['diverged_share']:.0%} | {sel['steps']:,.0f} | "
            f"{value(p, 'rmse_mean', '.4f')} | {value(p, 'chattering_mean', '.0f')} | {sel['diverged_share']:.0%} |")
    lines += ["", f"(`{data['command']}`.)"]
    return "\n".join(lines) + "\n"


LEARNED = ROOT / "docs" / "data" / "rotor_residual_analysis.json"


def learned_markdown() -> str:
    """The block ``rotor-benchmark-learned`` (from :data:`LEARNED`, scripts/rotor_residual_analysis.py):
    how much of each channel's residual the disturbance, the position feedback and the reference
    jerk explain (:mod:`agents.rotor_analysis`)."""
    from agents.rotor_analysis import COLUMNS, GROUPS

    UNITS = {"disturbance": "1", "error": "1/s²", "error_rate": "1/s", "acceleration": "1", "jerk": "s"}

    data = json.loads(LEARNED.read_text())
    lines = [f"The {len(data['per_seed'])} shipped residuals, {data['episodes']} analysis episodes each "
             f"(seeds from {data['seeds_from']:,}); signals through the residual filter "
             f"(β = {data['residual_filter']:g}); least squares on the steps flown, pooled over the seeds. R²: "
             "the share of the residual's variance a fit explains; δ coefficient −1 would cancel the "
             "disturbance exactly.", "",
             "| channel | RMS residual [m/s²] | RMS disturbance [m/s²] | R² all | "
             + " | ".join(f"R² {g} alone" for g in GROUPS) + " | "
             + " | ".join(f"coef. {c} [{UNITS[c]}]" for c in COLUMNS) + " |",
             "|---|---|---|---|" + "---|" * (len(GROUPS) + len(COLUMNS))]
    for ch, f in data["pooled"].items():
        lines.append(f"| {ch} | {f['rms_residual']:.3g} | {f['rms_disturbance']:.3g} | {f['r2']:.2f} | "
                     + " | ".join(f"{f['r2_alone'][g]:.2f}" for g in GROUPS) + " | "
                     + " | ".join(f"{f['coefficients'][c]:+.3g}" for c in COLUMNS) + " |")
    words = []
    for ch, f in data["pooled"].items():
        best = max(f["r2_alone"], key=f["r2_alone"].get)
        text = f"on {ch}, {best} explains the most alone (R² {f['r2_alone'][best]:.2f} of {f['r2']:.2f})"
        if best == "reference jerk":
            text += (f"; its coefficient, {1000 * f['coefficients']['jerk']:.0f} ms, is a lead of that much on "
                     "the reference acceleration")
        words.append(text)
    lines += ["", "Read-out: " + "; ".join(words) + "."]
    lines += ["", "Per seed, x channel: " + "; ".join(
        f"seed {s['seed']}: R² {s['x']['r2']:.2f} (jerk alone {s['x']['r2_alone']['reference jerk']:.2f}, "
        f"δ alone {s['x']['r2_alone']['disturbance']:.2f})"
        for s in data["per_seed"]) + ".", "", f"(`{data['command']}`.)"]
    return "\n".join(lines) + "\n"
