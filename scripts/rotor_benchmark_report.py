"""Evaluate the rotor benchmark's sweeps on held-out episodes and rewrite the docs that quote them.

    python scripts/rotor_benchmark_report.py SWEEP_RESIDUAL SWEEP_PURE [--episodes 50] [--ship]
    python scripts/rotor_benchmark_report.py SWEEP_RESIDUAL --pure-from EVALUATION_JSON [...]

SWEEP_RESIDUAL: a ``quadtrack sweep`` folder of the residual on QuadRotorResidualBenchmark-v0;
SWEEP_PURE: one of pure RL on QuadTracking-v0 with preset=rotor-residual-benchmark (the commands
are in docs/RESIDUAL_RL.md). ``--pure-from`` instead carries pure RL's held-out results over
from an earlier run of this script (its docs/data/rotor_benchmark_evaluation.json): pure RL flies
its own environment, which a new residual does not change, so only the number of episodes
must match (checked); the JSON's command says where they came from.

Writes docs/data/rotor_benchmark_evaluation.json, the learning curves
docs/figures/rotor_learning_curves.png, and the generated doc blocks; ``--ship`` also
copies every residual trial's selected model (zip and JSON) to agents/pretrained/rotor/seed<S>.*
(``quadtrack evaluate --pretrained rotor``).
"""

import argparse
import json
import shlex
import sys
from pathlib import Path

import torch

from agents import rotor_report
from agents.evaluate import TrainedModel, evaluate_models, pure_rl_env_kwargs
from agents.policy import load_policy
from agents.sweep_plots import plot_sweep_curves
from quad_env import docblocks

parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("residual_sweep")
parser.add_argument("pure_sweep", nargs="?")
parser.add_argument("--pure-from", metavar="EVALUATION_JSON",
                    help="carry pure RL's results over from an earlier evaluation JSON instead of a sweep")
parser.add_argument("--episodes", type=int, default=50)
parser.add_argument("--ship", action="store_true", help="copy the residual models to agents/pretrained/rotor/")
args = parser.parse_args()
if (args.pure_sweep is None) == (args.pure_from is None):
    parser.error("give either SWEEP_PURE or --pure-from")
torch.set_num_threads(1)


def trials(sweep):
    summary = json.loads((Path(sweep) / "summary.json").read_text())
    out = []
    for t in summary["trials"]:
        if t.get("status") != "finished":
            raise SystemExit(f"{sweep}: trial seed {t.get('seed')} is {t.get('status')}; finish it (--resume) first")
        out.append(t)
    return out


def models(sweep):
    loaded = []
    for t in trials(sweep):
        model, spec = load_policy(Path(t["run_dir"]) / "best_model.zip")
        loaded.append((TrainedModel(model, spec.normalizer(), t["seed"], t["run_dir"]), spec))
    return loaded


res = models(args.residual_sweep)
spec = res[0][1]
if args.pure_from:
    earlier = json.loads(Path(args.pure_from).read_text())
    if earlier["evaluation"]["episodes"] != args.episodes:  # (before the evaluation, which takes minutes)
        sys.exit(f"error: {args.pure_from} has {earlier['evaluation']['episodes']} episodes, not {args.episodes}")
    pure_args = {}
else:
    pure = models(args.pure_sweep)
    pure_args = {"pure_rl": [m for m, _ in pure], "pure_rl_env_id": pure[0][1].env_id,
                 "pure_rl_kwargs": pure_rl_env_kwargs(spec.env_id, spec.env_kwargs, pure[0][1].env_kwargs)}
evaluation = evaluate_models(spec.env_id, spec.env_kwargs, [m for m, _ in res], episodes=args.episodes,
                             baselines=("lowpass", "geometric"), **pure_args)
if args.pure_from:
    evaluation = rotor_report.carry_pure_rl(evaluation, earlier)


def sweep_rows(sweep):
    cfg = json.loads((Path(sweep) / "sweep.json").read_text())
    return [{**{k: t.get(k) for k in ("seed", "status", "rmse", "chattering", "diverged_share", "wall_seconds",
                                       "run_dir")}, "timesteps": cfg["spec"].get("timesteps")} for t in trials(sweep)]


data = {"command": "python scripts/rotor_benchmark_report.py " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
        "env_id": spec.env_id, "evaluation": evaluation, "residual_sweep": sweep_rows(args.residual_sweep),
        "pure_sweep": earlier["pure_sweep"] if args.pure_from else sweep_rows(args.pure_sweep)}
if args.pure_from:
    data["pure_from"] = earlier.get("pure_from", earlier["command"])  # (the run that flew pure RL)
rotor_report.DATA.parent.mkdir(parents=True, exist_ok=True)
rotor_report.DATA.write_text(json.dumps(data, indent=2) + "\n")
rotor_report.FIGURE.parent.mkdir(parents=True, exist_ok=True)
plot_sweep_curves(args.residual_sweep, rotor_report.FIGURE,
                  title="rotor benchmark: expert + residual (SAC), 5 seeds (band: 95 % bootstrap interval)")
if args.ship:
    import shutil

    from agents.evaluate import ROTOR_PRETRAINED_DIR
    from agents.policy import sidecar_path

    ROTOR_PRETRAINED_DIR.mkdir(parents=True, exist_ok=True)
    for old in ROTOR_PRETRAINED_DIR.glob("seed*.*"):
        old.unlink()
    for t in trials(args.residual_sweep):
        src = Path(t["run_dir"]) / "best_model.zip"
        shutil.copyfile(src, ROTOR_PRETRAINED_DIR / f"seed{t['seed']}.zip")
        shutil.copyfile(sidecar_path(src), ROTOR_PRETRAINED_DIR / f"seed{t['seed']}.json")
    print("shipped", len(trials(args.residual_sweep)), "models to", ROTOR_PRETRAINED_DIR)
print(rotor_report.markdown())
for changed in docblocks.update_all():
    print("rewrote", changed)
