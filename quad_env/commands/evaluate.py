"""``quadtrack evaluate``: the expert alone, expert + residual and pure RL on the same seeded episodes.

Examples::

    quadtrack evaluate --pretrained                      # the shipped policy on the residual benchmark
    quadtrack evaluate --pretrained rotor --baselines lowpass geometric   # the rotor benchmark's five seeds
    quadtrack evaluate --model runs/residual-sac/best_model.zip --pure-rl runs/pure-sac/best_model.zip --json
    quadtrack evaluate --model runs/residual-sac/best_model.zip --record   # into best_model.json

The environment is the model's (from the JSON beside its zip, written by ``quadtrack train``,
or ``config.yml`` of its run folder; with several models, that of the first that has one: the
others with one must agree, one without is flown on it as a plain Stable-Baselines3 model);
``--env-kwargs k=v`` overrides single keyword arguments of it. The pure-RL model flies
``QuadTracking-v0`` (its own id) with the same scenario keywords and seeds (the expert's
keywords dropped, its own action_scale kept). A model whose observations or actions do not fit
the environment it flies is refused before any episode is flown. Episode k is
seeded ``seed + k`` with ``seed >= 1000000`` (held out from training). Metrics: see
:mod:`agents.evaluate` (tail RMSE, tail max error, chattering index averaged over the channels
of u (six; the four rotor commands on the rotor plant), control effort, diverged share; mean and
std over episodes).
"""

from __future__ import annotations


def add_parser(subparsers):
    p = subparsers.add_parser("evaluate", help="evaluate expert, expert + residual and pure RL",
                              description=__doc__.split("\n\n")[0])
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--model", nargs="+", metavar="PATH",
                       help="residual model zip(s) (from quadtrack train or sweep; several: one per training "
                       "seed, reported per seed and pooled); unpickled: load only files you trust")
    which.add_argument("--pretrained", nargs="?", const="paper", default=None, choices=("paper", "rotor"),
                       help="the residual policies shipped with the package: paper (default; the residual "
                            "benchmark) or rotor (the rotor benchmark, one policy per training seed)")
    p.add_argument("--pure-rl", nargs="+", default=None, metavar="PATH",
                   help="model(s) trained on QuadTracking-v0 without expert (unpickled: only files you trust)")
    p.add_argument("--baselines", nargs="*", default=[], metavar="NAME",
                   help="hand-written baselines on the same episodes: lowpass (the expert through a first-order "
                        "low-pass residual, alpha tuned on training seeds), geometric (rotor plant)")
    p.add_argument("--lowpass-alpha", type=float, default=None,
                   help="the low-pass baseline's alpha in (0, 1] (default: tuned on training seeds)")
    p.add_argument("--episodes", type=int, default=20, help="episodes (default 20)")
    p.add_argument("--seed", type=int, default=1_000_000,
                   help="seed of the first episode (>= 1000000; default 1000000)")
    p.add_argument("--env", default=None, help="environment id (default: the model's)")
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="K=V", help="override gym.make keyword arguments")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--record", action="store_true",
                   help="also write the result, with this command line, into the JSON beside --model "
                        "(its held_out_evaluation block: what scripts/ship_pretrained.py publishes)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    import json

    import torch

    from agents.baselines import BASELINES, geometric_env_kwargs
    from agents.config import parse_key_values
    from agents.environments import check_env_kwargs
    from agents.evaluate import (
        PURE_RL_ENV_ID,
        TrainedModel,
        check_models_fit,
        evaluate_models,
        format_table,
        held_out_seeds,
        load_pretrained,
        load_pretrained_rotor,
        pure_rl_env_kwargs,
    )
    from agents.policy import load_policy
    from quad_env.cli import user_input

    torch.set_num_threads(1)
    with user_input():  # the whole input, before any episode is flown
        if args.record and not args.model:
            raise ValueError("--record writes into the JSON beside --model; the shipped policy's is "
                             "written by scripts/ship_pretrained.py")
        if args.record and len(args.model) > 1:
            raise ValueError("--record writes into the JSON beside one --model; give one model")
        for name in args.baselines:
            if name not in BASELINES:
                raise ValueError(f"unknown baseline {name!r}; choose from {', '.join(BASELINES)}")
        if args.lowpass_alpha is not None and not (0.0 < args.lowpass_alpha <= 1.0):
            raise ValueError(f"--lowpass-alpha must lie in (0, 1], got {args.lowpass_alpha}")
        overrides = parse_key_values(args.env_kwargs, "--env-kwargs")
        held_out_seeds(args.seed, args.episodes)  # (before the models load: seconds for the rotor set)
        if args.pretrained == "rotor":
            models = []
            for model, spec, seed, path in load_pretrained_rotor():
                models.append(TrainedModel(model, spec.normalizer(), seed, path))
        elif args.pretrained:
            model, spec, _ = load_pretrained()
            models = [TrainedModel(model, spec.normalizer() if spec else None, None, "pretrained")]
        else:
            models, spec, described = [], None, None  # (spec: that of the first model that has one)
            for path in args.model:
                model, spec_i = load_policy(path)
                if spec is not None and spec_i is not None and \
                        (spec_i.env_id, spec_i.env_kwargs) != (spec.env_id, spec.env_kwargs):
                    raise ValueError(f"{path} was trained on another environment than {described}")
                if spec is None and spec_i is not None:
                    spec, described = spec_i, path
                models.append(TrainedModel(model, spec_i.normalizer() if spec_i else None,
                                           _training_seed(path, len(models)), str(path)))
        env_id = args.env or (spec.env_id if spec else "QuadTrackingResidual-v0")
        env_kwargs = dict(spec.env_kwargs) if spec else {}
        env_kwargs.update(overrides)
        check_env_kwargs(env_id, env_kwargs)
        if "geometric" in args.baselines:  # (the geometric controller flies the rotor plant only)
            try:
                check_env_kwargs(env_id, geometric_env_kwargs(env_kwargs))
            except ValueError as exc:
                raise ValueError(f"--baselines geometric on {env_id}: {exc}") from None
        pure, pure_spec = [], None
        for path in args.pure_rl or []:
            model, pure_spec = load_policy(path)
            pure.append(TrainedModel(model, pure_spec.normalizer() if pure_spec else None,
                                     _training_seed(path, len(pure)), str(path)))
        pure_env_id = pure_spec.env_id if pure_spec else PURE_RL_ENV_ID
        pure_kwargs = pure_rl_env_kwargs(env_id, env_kwargs, pure_spec.env_kwargs if pure_spec else None)
        check_models_fit(models, env_id, env_kwargs)  # (a model flown on an environment it does not fit)
        check_models_fit(pure, pure_env_id, pure_kwargs)
    result = evaluate_models(env_id, env_kwargs, models, episodes=args.episodes, seed=args.seed, pure_rl=pure,
                             pure_rl_env_id=pure_env_id, pure_rl_kwargs=pure_kwargs,
                             baselines=tuple(args.baselines), lowpass_alpha=args.lowpass_alpha)
    if args.record:
        from agents.policy import sidecar_path, update_sidecar

        def training_of(path):  # the training block quadtrack train wrote beside a model, if any
            side = sidecar_path(path)
            return json.loads(side.read_text()).get("training") if side.exists() else None

        trained = {"residual": training_of(args.model[0])}
        if args.pure_rl:
            trained["pure_rl"] = training_of(args.pure_rl[0])
        update_sidecar(args.model[0], held_out_evaluation={"command": getattr(args, "invocation", None),
                                                        "env_id": env_id, "seed": args.seed,
                                                        "models": trained, "result": result})
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        described = ", ".join(f"{k}={v}" for k, v in env_kwargs.items())
        print(f"environment: {env_id}" + (f" ({described})" if described else ""))
        print(format_table(result))
    return 0


def _training_seed(path, index: int):
    """The training seed of a model: its sweep trial folder's ``seed<S>`` or its run's config.yml, else the index."""
    import re
    from pathlib import Path

    for part in reversed(Path(path).resolve().parts):
        m = re.search(r"seed(-?\d+)$", part)
        if m:
            return int(m.group(1))
    config = Path(path).resolve().parent / "config.yml"
    if config.exists():
        import yaml

        seed = (yaml.safe_load(config.read_text()) or {}).get("seed")
        if isinstance(seed, int):
            return seed
    return index
