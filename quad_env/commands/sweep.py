r"""``quadtrack sweep``: train many seeds and hyperparameter settings on Ray Tune, evaluate each.

Examples::

    quadtrack sweep --algo sac --env QuadResidualBenchmark-v0 --seeds 0 100 200 300 400 \
        --timesteps 200000 --eval-episodes 50 --out runs/sweep-sac
    quadtrack sweep --algo sac --seeds 0 100 --grid learning_rate=1e-4,3e-4 batch_size=64,256 --out runs/grid
    quadtrack sweep --algo sac --seeds 0 100 --search optuna --trials 20 --space space.yml --out runs/tpe
    quadtrack sweep --resume --out runs/grid            # after Ctrl-C or a kill
    quadtrack sweep --resume --timesteps 300000 --out runs/sweep-sac   # train every trial for longer

Each trial is one ``quadtrack train`` run (same code path, run folder, checkpoints) in
``DIR/trials/<config id>-seed<seed>/``, then an evaluation of its model on held-out episodes
(seeds ``--eval-seed + k``). ``DIR/summary.json`` lists every trial and the aggregates (mean,
interquartile mean, 95 % bootstrap intervals); a table goes to stdout (``--json``: the
summary). A local Ray is started and shut down by the command; ``--address`` uses a running
cluster. ``quadtrack plot-run DIR`` draws the learning curves of all trials. See
docs/SCALING.md.
"""

from __future__ import annotations

import sys

#: options that define a sweep: given only for a new one (--resume reads DIR/sweep.json)
DEFINITION = ("algo", "env", "env_kwargs", "train_env_kwargs", "seeds", "hyperparams", "grid", "search", "trials",
              "space", "search_seed", "metric", "timesteps", "n_envs", "eval_freq", "checkpoint_freq",
              "train_eval_episodes", "eval_episodes", "eval_seed", "model", "threads")


def add_parser(subparsers):
    p = subparsers.add_parser("sweep", help="train seeds x hyperparameters on Ray Tune (grid or Optuna)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--algo", default=None, help="sac (default), td3 or ppo")
    p.add_argument("--env", default=None, help="Gymnasium id (default QuadTrackingResidual-v0)")
    p.add_argument("--env-kwargs", nargs="*", default=None, metavar="K=V", help="gym.make keyword arguments")
    p.add_argument("--train-env-kwargs", nargs="*", default=None, metavar="K=V",
                   help="gym.make keyword arguments of the training environments alone, over --env-kwargs")
    p.add_argument("--seeds", nargs="+", type=int, default=None, metavar="S",
                   help="training seeds, each a base seed as in quadtrack train (default 0)")
    p.add_argument("--hyperparams", nargs="*", default=None, metavar="K=V",
                   help="hyperparameters fixed for every trial (over the YAML's)")
    p.add_argument("--grid", nargs="*", default=None, metavar="K=V1,V2",
                   help="hyperparameters to sweep: every combination of the values, each with every seed")
    p.add_argument("--search", choices=("grid", "optuna"), default=None,
                   help="grid (default) or optuna (Tune's OptunaSearch over --space)")
    p.add_argument("--trials", type=int, default=None, help="optuna: configurations to try (each with every seed)")
    p.add_argument("--space", default=None, metavar="FILE.yml", help="optuna: the search space (docs/SCALING.md)")
    p.add_argument("--search-seed", type=int, default=None, help="optuna: seed of the TPE sampler (default 0)")
    p.add_argument("--metric", default=None, help="objective of the search, lower is better: rmse (default), "
                                                 "chattering or max_error (held-out mean)")
    p.add_argument("--timesteps", type=int, default=None, help="environment steps per trial (default: the YAML's)")
    p.add_argument("--n-envs", type=int, default=None, help="training sub-environments (default: the YAML's)")
    p.add_argument("--eval-freq", type=int, default=None, help="steps between evaluations during training (10000)")
    p.add_argument("--checkpoint-freq", type=int, default=None, help="steps between checkpoints (50000)")
    p.add_argument("--train-eval-episodes", type=int, default=None,
                   help="episodes per evaluation during training (5)")
    p.add_argument("--eval-episodes", type=int, default=None, help="held-out episodes per trial at the end (20)")
    p.add_argument("--eval-seed", type=int, default=None, help="seed of the first held-out episode (>= 1000000)")
    p.add_argument("--model", choices=("best", "final"), default=None,
                   help="model evaluated on the held-out episodes: best_model.zip (default) or final_model.zip")
    p.add_argument("--threads", type=int, default=None, help="torch threads per trial (default 1)")
    p.add_argument("--out", required=True, help="sweep folder DIR")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out (finished trials are kept; its checkpoints are "
                        "unpickled: only sweeps you trust); with --timesteps above the sweep's, every trial "
                        "continues from its last checkpoint to that many steps and is evaluated again")
    p.add_argument("--address", default=None, help="a running Ray cluster (HOST:PORT, ray://HOST:PORT, auto)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: all of this machine)")
    p.add_argument("--cpus-per-trial", type=int, default=1,
                   help="CPUs Ray reserves for each trial; its environments' compiled kernels use as many threads "
                        "(default 1)")
    p.add_argument("--json", action="store_true", help="print summary.json instead of the table")
    p.set_defaults(func=run)
    return p


def spec_from_args(args):
    """The :class:`agents.sweep.SweepSpec` of a new sweep (checked by :func:`agents.sweep.validate_spec`)."""
    from pathlib import Path

    from agents.config import parse_key_values
    from agents.sweep import SweepSpec, parse_grid, parse_space
    from quad_env.cli import UserError

    space = None
    if args.space is not None:
        path = Path(args.space)
        try:
            text = path.read_text()
        except OSError as exc:
            raise UserError(f"cannot read --space {path}: {exc.strerror or exc}") from None
        space = parse_space(text, f"--space {path}")
    defaults = SweepSpec()
    return SweepSpec(
        algo=args.algo or defaults.algo, env_id=args.env or defaults.env_id,
        env_kwargs=parse_key_values(args.env_kwargs, "--env-kwargs"),
        train_env_kwargs=parse_key_values(args.train_env_kwargs, "--train-env-kwargs"),
        seeds=list(args.seeds) if args.seeds is not None else defaults.seeds,
        hyperparams=parse_key_values(args.hyperparams, "--hyperparams"), grid=parse_grid(args.grid),
        search=args.search or "grid", trials=args.trials, space=space,
        space_file=str(Path(args.space).resolve()) if args.space else None,
        search_seed=args.search_seed if args.search_seed is not None else 0,
        metric=args.metric or defaults.metric, timesteps=args.timesteps, n_envs=args.n_envs,
        eval_freq=args.eval_freq if args.eval_freq is not None else defaults.eval_freq,
        checkpoint_freq=args.checkpoint_freq if args.checkpoint_freq is not None else defaults.checkpoint_freq,
        train_eval_episodes=(args.train_eval_episodes if args.train_eval_episodes is not None
                             else defaults.train_eval_episodes),
        eval_episodes=args.eval_episodes if args.eval_episodes is not None else defaults.eval_episodes,
        eval_seed=args.eval_seed if args.eval_seed is not None else defaults.eval_seed,
        model=args.model or defaults.model,
        torch_threads=args.threads if args.threads is not None else defaults.torch_threads,
    )


def run(args) -> int:
    import json
    from pathlib import Path

    from agents.cluster import check_address, local_cpu_count, ray_session, require
    from agents.sweep import (
        SPEC_FILE,
        SweepSpec,
        check_extension,
        create_sweep,
        extend_sweep,
        format_summary,
        run_sweep,
        training_seed_overlaps,
        validate_spec,
        work_left,
        write_summary,
    )
    from quad_env.cli import UserError, user_input
    from quad_env.commands.simulate import check_folder_name, check_output_folder

    out = Path(check_folder_name(args.out, "--out"))
    # 1. The whole input, before anything starts.
    with user_input():
        require("ray", "optuna")
    if args.cpus_per_trial < 1:
        raise UserError(f"--cpus-per-trial must be a positive integer, got {args.cpus_per_trial}")
    if args.num_cpus is not None and args.num_cpus < 1:
        raise UserError(f"--num-cpus must be a positive integer, got {args.num_cpus}")
    if args.address and args.num_cpus:
        raise UserError("--num-cpus sets the local Ray's CPUs; a cluster given with --address has its own")
    if args.resume:
        given = [f"--{name.replace('_', '-')}" for name in DEFINITION
                 if getattr(args, name) is not None and name != "timesteps"]
        if given:
            raise UserError(f"--resume continues the sweep defined in {out / SPEC_FILE}; "
                            f"drop {', '.join(given)}")
        with user_input():
            spec = SweepSpec.load(out)
            if args.timesteps is not None:  # train for longer: the finished trials are continued
                check_extension(spec, out, args.timesteps)
    else:
        with user_input():
            spec = spec_from_args(args)
        if (out / SPEC_FILE).exists():
            raise UserError(f"{out} already holds a sweep; continue it with --resume or pick another --out")
    with user_input():
        validate_spec(spec)
    local_cpus = args.num_cpus or local_cpu_count()
    if not args.address and args.cpus_per_trial > local_cpus:
        raise UserError(f"--cpus-per-trial {args.cpus_per_trial} is more than the local Ray's {local_cpus} CPUs")
    with user_input():
        address = check_address(args.address) if args.address else None  # reachable, before anything starts
    check_output_folder(out, "--out")  # (the last check: refused input creates no folder)
    overlaps = training_seed_overlaps(spec)
    if overlaps and not args.resume:
        a, b = overlaps[0]
        print(f"quadtrack sweep: warning: seeds {a} and {b}{' (and more)' if len(overlaps) > 1 else ''} share "
              f"training episodes (seed s trains on episode seeds s .. s + n_envs - 1); space the seeds by "
              f"at least n_envs for independent runs", file=sys.stderr)

    # 2. The sweep folder, then Ray (only if a trial is left to run).
    if not args.resume:
        create_sweep(out, spec)
    elif args.timesteps is not None:
        reopened = extend_sweep(out, args.timesteps)
        spec = SweepSpec.load(out)
        print(f"quadtrack sweep: {len(reopened)} finished trial(s) continue to {args.timesteps:,} steps "
              f"(their held-out results kept as heldout-<steps>.json)", file=sys.stderr)
    out = out.resolve()
    interrupted = False
    if work_left(spec, out):
        try:
            with ray_session(address, None if address else local_cpus) as ray:
                if address:
                    total = int(ray.cluster_resources().get("CPU", 0))
                    if args.cpus_per_trial > total:
                        raise UserError(f"--cpus-per-trial {args.cpus_per_trial} is more than the cluster's "
                                        f"{total} CPUs")
                run_sweep(out, ray=ray, cpus_per_trial=args.cpus_per_trial)
        except KeyboardInterrupt:
            interrupted = True
        except ValueError as exc:  # the input was checked: a failure now is internal, not the user's
            raise RuntimeError(f"sweep failed: {exc}") from exc
    summary = write_summary(out, spec)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_summary(summary))
        print(f"summary in {out / 'summary.json'}")
    counts = summary["counts"]
    if interrupted or counts["unfinished"] or counts["pending"]:
        print(f"quadtrack sweep: {counts['unfinished'] + counts['pending']} trial(s) unfinished; "
              f"continue with: quadtrack sweep --resume --out {args.out}", file=sys.stderr)
        return 130 if interrupted else 1
    if counts["error"]:
        print(f"quadtrack sweep: {counts['error']} trial(s) failed (error.txt in their folders); "
              f"--resume runs them again", file=sys.stderr)
        return 1
    return 0
