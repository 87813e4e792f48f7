"""Tabulate single-seed pilot runs of the rotor benchmark and rewrite the doc block that quotes them.

    python scripts/rotor_pilots.py [--append] LABEL=RUN_DIR [LABEL=RUN_DIR ...]

Each RUN_DIR is a ``quadtrack train`` folder (its ``config.yml`` and ``evaluations.csv``) or a
``quadtrack sweep`` folder (its ``summary.json``; the numbers are then the means over its
trials). For each run the script keeps the settings that the pilots varied (environment,
budget, gamma, residual authority and filter, smoothness weight and scale, divergence penalty,
command-variation weight, action type), the evaluation at step 0 (for a residual: the untrained zero residual, i.e. the
expert) and the evaluation ``quadtrack train`` selected as its best model
(``agents.train.selection_key``), all on the evaluation seeds (100,000 on), never the held-out
ones. Writes docs/data/rotor_pilots.json and the block ``rotor-benchmark-pilots`` of
docs/RESIDUAL_RL.md. With ``--append`` the runs are added after those the JSON already holds
(whose folders need not exist any more; ``--relabel OLD=NEW`` renames one of them), and the
recorded command gains this one.
"""

import argparse
import csv
import json
import math
import shlex
import sys
from pathlib import Path

import yaml

from agents import rotor_report
from agents.train import selection_key
from quad_env import docblocks

parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("pilots", nargs="+", metavar="LABEL=RUN_DIR")
parser.add_argument("--append", action="store_true", help="add the runs to those of docs/data/rotor_pilots.json")
parser.add_argument("--relabel", action="append", default=[], metavar="OLD=NEW",
                    help="with --append: rename a run the JSON already holds")
args = parser.parse_args()


def pilot(label: str, run: Path) -> dict:
    config = yaml.safe_load((run / "config.yml").read_text())
    with open(run / "evaluations.csv", newline="") as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    if not rows:
        raise SystemExit(f"{run}: no evaluations")
    kw = config.get("env_kwargs") or {}
    hp = config.get("hyperparams") or {}
    weights = kw.get("reward_weights") or {}
    settings = {
        "env_id": config["env_id"],
        "timesteps": int(config["timesteps"]),
        "gamma": hp.get("gamma"),
        "action_type": kw.get("action_type"),
        "residual_scale": kw.get("residual_scale"),
        "residual_filter": kw.get("residual_filter", 0.0) if "Residual" in config["env_id"] else None,
        "smoothness_weight": weights.get("smoothness"),
        "smoothness_scale": (kw.get("smoothness_scale") or [None])[0],
        "divergence_penalty": weights.get("divergence"),
        "command_variation_weight": weights.get("command_variation"),
    }
    best = min(rows, key=selection_key)
    return {"label": label, "run": str(run), "settings": settings, "step0": rows[0], "selected": best,
            "seeds": 1, "eval_episodes": int(config.get("eval_episodes", 0)), "wall_s": rows[-1]["wall_s"]}


def sweep(label: str, folder: Path) -> dict:
    """The mean over the trials of a sweep folder of :func:`pilot`'s numbers."""
    trials = json.loads((folder / "summary.json").read_text())["trials"]
    runs = [pilot(label, folder / "trials" / Path(t["run_dir"]).name) for t in trials]  # (the folder may have moved)
    keys = ("rmse_mean", "chattering_mean", "diverged_share", "steps")
    def mean_of(values):  # (RMSE and chattering are NaN where every evaluation episode diverged)
        finite = [v for v in values if math.isfinite(v)]
        return sum(finite) / len(finite) if finite else float("nan")

    mean = {part: {k: mean_of([r[part][k] for r in runs]) for k in keys} for part in ("step0", "selected")}
    return {**runs[0], "run": str(folder), **mean, "seeds": len(runs), "wall_s": max(r["wall_s"] for r in runs)}


pilots = []
for item in args.pilots:
    label, sep, path = item.partition("=")
    if Path(path, "summary.json").is_file() and not Path(path, "config.yml").is_file():
        pilots.append(sweep(label, Path(path)))
    elif sep and label and Path(path, "config.yml").is_file():
        pilots.append(pilot(label, Path(path)))
    else:
        sys.exit(f"error: expected LABEL=RUN_DIR with a quadtrack train or sweep folder, got {item!r}")
command = " ".join(["python scripts/rotor_pilots.py"] + [shlex.quote(a) for a in sys.argv[1:]])
if args.append:
    before = json.loads(rotor_report.PILOTS.read_text())
    for item in args.relabel:
        old_label, _, new_label = item.partition("=")
        matches = [p for p in before["pilots"] if p["label"] == old_label]
        if not matches or not new_label:
            sys.exit(f"error: --relabel {item!r}: no run labelled {old_label!r} (or no new label)")
        for p in matches:
            p["label"] = new_label
    pilots, command = before["pilots"] + pilots, f"{before['command']}`, then `{command}"
data = {"pilots": pilots, "command": command}
rotor_report.PILOTS.write_text(json.dumps(data, indent=1) + "\n")
print(rotor_report.pilots_markdown())
print("rewrote:", ", ".join(docblocks.update_all()) or "nothing (up to date)")
