"""Residuals trained on a wider randomisation (``quadtrack train --train-env-kwargs``) against the
shipped rotor residuals of the same training seeds (agents/rotor_training_range.py), into the docs.

    python scripts/rotor_training_range_study.py --runs RUN_DIR [RUN_DIR ...] [--episodes 1000 2000 1000]

Each RUN_DIR is a ``quadtrack train`` run folder of the rotor benchmark (its best_model.zip and
config.yml, whose ``train_env_kwargs`` say how it was trained; every run the same); the shipped
residual of each run's training seed is its partner. Writes docs/data/rotor_training_range.json
and rewrites the block ``rotor-benchmark-training-range`` of docs/RESIDUAL_RL.md.
"""

import argparse
import json
import shlex
import sys
from pathlib import Path


def main(argv=None) -> int:
    from agents import rotor_training_range as study

    parser = argparse.ArgumentParser(prog="rotor_training_range_study.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", nargs="+", required=True, metavar="RUN_DIR")
    parser.add_argument("--episodes", nargs=3, type=int, default=list(study.DEFAULT_EPISODES),
                        metavar=("BENCHMARK", "SLOW_END", "BEYOND"))
    args = parser.parse_args(argv)
    if min(args.episodes) < 2:
        parser.error("--episodes must be at least 2 each")
    import torch

    from agents.config import TrainConfig
    from agents.evaluate import load_pretrained_rotor
    from agents.policy import load_policy
    from quad_env import docblocks

    torch.set_num_threads(1)
    shipped = {seed: (model, spec) for model, spec, seed, _ in load_pretrained_rotor()}
    wider, kinds = [], set()
    for run in map(Path, args.runs):
        if not (run / "best_model.zip").exists() or not (run / "config.yml").exists():
            parser.error(f"{run} is not a finished run folder (no best_model.zip or config.yml)")
        config = TrainConfig.load(run / "config.yml")
        if config.seed not in shipped:
            parser.error(f"{run}: no shipped residual of training seed {config.seed}")
        model, spec = load_policy(run / "best_model.zip")
        if spec is None or spec.env_id != shipped[config.seed][1].env_id or spec.env_kwargs != shipped[
                config.seed][1].env_kwargs:
            parser.error(f"{run}: its policy's environment is not the shipped residuals'")
        kinds.add((json.dumps(config.train_env_kwargs, sort_keys=True), config.timesteps))
        wider.append((config.seed, model, spec))
    if len(kinds) != 1 or kinds == {("{}", config.timesteps)}:
        parser.error("the runs must share one non-empty train_env_kwargs and their number of steps")
    spec = wider[0][2]
    result = study.study([(s, *shipped[s]) for s, _, _ in wider], wider, spec.env_id, dict(spec.env_kwargs),
                         episodes=args.episodes)
    train_env_kwargs, steps = next(iter(kinds))
    given = sys.argv[1:] if argv is None else list(argv)
    result.update(train_env_kwargs=json.loads(train_env_kwargs), wider_steps=steps, runs=[str(r) for r in args.runs],
                  command=" ".join(["python scripts/rotor_training_range_study.py"] + [shlex.quote(a) for a in given]))
    study.DATA.write_text(json.dumps(result, indent=1) + "\n")
    print(study.markdown())
    print("rewrote:", ", ".join(docblocks.update_all()) or "nothing (up to date)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
