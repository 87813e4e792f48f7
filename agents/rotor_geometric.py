"""The rotor benchmark's geometric baseline with gains tuned for it.

The report (``scripts/rotor_benchmark_report.py``) flies the geometric controller (Lee et al.
2010) with the crazyflie preset gains (:data:`controllers.geometric.GAINS`: a position loop of
10 rad/s, an attitude loop of 40 rad/s), chosen for the rotor simulator's 500 Hz. At the
benchmark's 100 Hz, with a one-step delay, motor lags up to 80 ms and a wind-like disturbance,
it loses most episodes. Is that the preset's fault, or the controller's? :func:`study` tunes
the gains like the low-pass baseline's alpha (:func:`agents.baselines.tune_geometric`: a grid
of loop bandwidths on the training seeds, the smallest tail RMSE among the settings that lose
no more episodes than the expert) and flies the tuned controller on the report's 50 held-out
episodes beside the expert and the shipped residuals.

``python scripts/rotor_geometric_tuning.py`` writes :data:`DATA`; :func:`markdown` renders the
block ``rotor-benchmark-geometric`` of docs/RESIDUAL_RL.md.

References
----------
Lee, T., Leok, M. and McClamroch, N. H. (2010). Geometric tracking control of a quadrotor UAV
on SE(3). IEEE CDC.
"""

from __future__ import annotations

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "docs" / "data" / "rotor_geometric_tuning.json"
PRESET = {"position": 10.0, "attitude": 40.0, "filter": 35.0}  #: the crazyflie preset's bandwidths


def study(models: list, env_id: str, env_kwargs: dict, *, episodes: int = 50) -> dict:
    """``{"tuning": tune_geometric(...), "evaluation": evaluate_models(...)}``: the tuning on the
    training seeds and, if a setting qualified, the held-out evaluation (``episodes`` from seed
    1,000,000) of the expert, the residuals (``models``: :class:`agents.evaluate.TrainedModel`)
    and the tuned geometric controller (None if none qualified)."""
    from agents.baselines import tune_geometric
    from agents.evaluate import evaluate_models

    tuning = tune_geometric(env_id, env_kwargs)
    evaluation = None
    if tuning["gains"] is not None:
        evaluation = evaluate_models(env_id, env_kwargs, models, episodes=episodes, baselines=("geometric",),
                                     geometric_gains=tuning["gains"])
    return {"env_id": env_id, "tuning": tuning, "evaluation": evaluation}


def _setting(row: dict) -> str:
    return f"{row['position']:g} / {row['attitude']:g} / {row['filter']:g}"


def markdown() -> str:
    """The block ``rotor-benchmark-geometric`` (from :data:`DATA`)."""
    d = json.loads(DATA.read_text())
    tu = d["tuning"]
    table = tu["table"]
    n_seeds = tu["seeds"][1] - tu["seeds"][0] + 1
    rmse = lambda v: "–" if v is None else f"{v:.3f}"  # noqa: E731
    lines = [f"{len(table)} settings of the loop bandwidths (position / attitude / command filter, rad/s; critically "
             f"damped loops) on the {n_seeds} training seeds {tu['seeds'][0]}–{tu['seeds'][1]}, where the expert "
             f"loses {tu['expert_diverged']}. Per position bandwidth, the setting that loses the fewest episodes "
             "(then the lowest mean tail RMSE of the others):", "",
             f"| position bandwidth | best setting | lost of {n_seeds} | tail RMSE [m] |", "|---|---|---|---|"]
    for wp in dict.fromkeys(r["position"] for r in table):
        rows = [r for r in table if r["position"] == wp]
        best = min(rows, key=lambda r: (r["diverged"], float("inf") if r["rmse"] is None else r["rmse"]))
        lines.append(f"| {wp:g} | {_setting(best)} | {best['diverged']} | {rmse(best['rmse'])} |")
    preset = next((r for r in table if all(r[k] == v for k, v in PRESET.items())), None)
    if preset is not None:
        lines.append(f"| preset | {_setting(preset)} | {preset['diverged']} | {rmse(preset['rmse'])} |")
    ok = [r for r in table if r["rmse"] is not None and r["diverged"] <= tu["expert_diverged"]]
    lines += ["", f"{len(ok)} of the {len(table)} settings lose no more episodes than the expert."]
    if tu["gains"] is None:
        lines.append("None qualifies, so there is no tuned geometric baseline.")
        return "\n".join(lines) + "\n"
    ev = d["evaluation"]
    bw = tu["bandwidths"]
    geo, exp = ev["policies"]["geometric"], ev["policies"]["expert"]
    rc = ev["relative_change_to"]["geometric"]["rmse"]
    better = min(ok, key=lambda r: r["rmse"])
    held_out = (f"On the {ev['episodes']} held-out episodes it loses {geo['diverged_share']:.0%} (the expert "
                f"{exp['diverged_share']:.0%})")
    if rc.get("mean") is None:  # it, or the residuals, lost every held-out episode
        held_out += "; no held-out episode is flown by both it and a residual, so there is no paired comparison."
    else:
        word = "lower" if rc["mean"] < 0 else "higher"
        held_out += (f" with a tail RMSE of {geo['rmse']['mean']:.4f} m against the expert's "
                     f"{exp['rmse']['mean']:.4f} m; the residual's is {abs(rc['mean']):.1%} {word} than the tuned "
                     f"geometric controller's, paired by episode ({rc['mean']:+.1%} [{rc['ci95'][0]:+.1%}, "
                     f"{rc['ci95'][1]:+.1%}], {rc['pairs']} pairs).")
    lines += [f"The selected one is {_setting(better)} (tail RMSE {rmse(better['rmse'])} m on the training seeds, "
              f"the expert's {rmse(tu['expert_rmse'])} m). " + held_out,
              "", f"(`{d['command']}`; tuning grid: agents.baselines.GEOMETRIC_GRID, gains "
              f"kx = {bw['position']:g}², kv = 2·{bw['position']:g}, kr = {bw['attitude']:g}², "
              f"kw = 2·{bw['attitude']:g}, w_f = {bw['filter']:g}.)"]
    return "\n".join(lines) + "\n"
