r"""``quadtrack train``: train a residual (or pure-RL) agent with SAC, TD3 or PPO.

Example (the shipped residual policy)::

    quadtrack train --algo sac --env QuadResidualBenchmark-v0 --timesteps 200000 --seed 0 --n-envs 4 \
        --eval-freq 5000 --eval-episodes 30 --out runs/residual-sac

Hyperparameters come from ``agents/hyperparams/<algo>.yml`` (entry of the environment id,
including its ``env_kwargs``); ``--hyperparams k=v`` overrides them and ``--env-kwargs k=v``
overrides single ``gym.make`` keyword arguments; ``--train-env-kwargs k=v`` sets them for the training
environments alone, over ``--env-kwargs`` (a wider randomisation to train on than the task is judged
on: ``motor_tau=[0.01,0.12]``); evaluation uses ``--env-kwargs``. Values are read as YAML (``3``, ``0.5``,
``[64, 64]``, ``{net_arch: [32, 32]}``), never evaluated. ``--resume`` continues the run in
``--out`` from its last checkpoint with the settings it was started with (``--timesteps`` may be
raised; the options that define a run are refused with it).
"""

from __future__ import annotations

#: options that define a run, with their defaults: given only for a new one (--resume reads
#: OUT/config.yml); argparse's default is None so that a given option is told from an absent one
DEFINITION = {"algo": "sac", "env": "QuadTrackingResidual-v0", "env_kwargs": [], "train_env_kwargs": [],
              "seed": 0, "n_envs": None, "hyperparams": [], "eval_freq": 10_000, "checkpoint_freq": 50_000,
              "eval_episodes": 5, "device": "cpu", "threads": 1}


def add_parser(subparsers):
    p = subparsers.add_parser("train", help="train a residual-RL agent (SAC, TD3, PPO)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--algo", choices=("sac", "td3", "ppo"), default=None, help="algorithm (default sac)")
    p.add_argument("--env", default=None, help="Gymnasium id (default QuadTrackingResidual-v0)")
    p.add_argument("--env-kwargs", nargs="*", default=None, metavar="K=V", help="gym.make keyword arguments")
    p.add_argument("--train-env-kwargs", nargs="*", default=None, metavar="K=V",
                   help="gym.make keyword arguments of the training environments alone, over --env-kwargs")
    p.add_argument("--timesteps", type=int, default=None,
                   help="total environment steps (default: the YAML's n_timesteps)")
    p.add_argument("--seed", type=int, default=None, help="base seed (training seeds seed + i, below 100000)")
    p.add_argument("--n-envs", type=int, default=None,
                   help="training sub-environments (default: the YAML's n_envs or 1)")
    p.add_argument("--out", default=None, help="run folder (default runs/<algo>-<env>)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint "
                   "with its own settings (only --timesteps and --no-progress go with it; unpickled: only "
                   "runs you trust)")
    p.add_argument("--hyperparams", nargs="*", default=None, metavar="K=V", help="override hyperparameters")
    p.add_argument("--eval-freq", type=int, default=None, help="steps between evaluations (default 10000)")
    p.add_argument("--checkpoint-freq", type=int, default=None,
                   help="steps between checkpoints, with the replay buffer (default 50000)")
    p.add_argument("--eval-episodes", type=int, default=None, help="episodes per evaluation (default 5)")
    p.add_argument("--device", default=None, help="torch device (default cpu)")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from pathlib import Path

    from agents.config import TrainConfig, merge_env_kwargs, parse_key_values, resolve_hyperparams
    from agents.train import check_run, train
    from quad_env.cli import UserError, user_input
    from quad_env.commands.simulate import check_folder_name, check_output_folder

    if args.resume:
        given = [f"--{name.replace('_', '-')}" for name in DEFINITION if getattr(args, name) is not None]
        if given:
            raise UserError(f"--resume continues the run as it was started (its config.yml); drop {', '.join(given)}")
    for name, default in DEFINITION.items():
        if getattr(args, name) is None:
            setattr(args, name, default)
    out = check_folder_name(args.out if args.out is not None else f"runs/{args.algo}-{args.env.split(':')[-1]}",
                            "--out")
    with user_input():  # the whole input, before training starts
        if args.resume:
            if not (Path(out) / "config.yml").exists():
                raise ValueError(f"nothing to resume in {out}: no config.yml")
            config = TrainConfig.load(Path(out) / "config.yml")
            config.out = out  # the folder may have moved since it was written
            if args.timesteps is not None:
                config.timesteps = args.timesteps
            config.progress = not args.no_progress
        else:
            hyper = resolve_hyperparams(args.algo, args.env, parse_key_values(args.hyperparams, "--hyperparams"))
            timesteps = args.timesteps if args.timesteps is not None else int(float(hyper.get("n_timesteps", 100_000)))
            n_envs = args.n_envs if args.n_envs is not None else int(hyper.get("n_envs", 1))
            env_kwargs = merge_env_kwargs(hyper, parse_key_values(args.env_kwargs, "--env-kwargs"))
            train_env_kwargs = merge_env_kwargs(hyper, parse_key_values(args.train_env_kwargs, "--train-env-kwargs"),
                                                key="train_env_kwargs")
            config = TrainConfig(algo=args.algo, env_id=args.env, env_kwargs=env_kwargs,
                                 train_env_kwargs=train_env_kwargs,
                                 timesteps=timesteps, seed=args.seed, n_envs=n_envs, out=out, hyperparams=hyper,
                                 eval_freq=args.eval_freq, eval_episodes=args.eval_episodes,
                                 checkpoint_freq=args.checkpoint_freq, device=args.device,
                                 torch_threads=args.threads, progress=not args.no_progress)
        check_run(config, resume=args.resume)
    check_output_folder(out, "--out")  # (the last check: refused input creates no folder)
    summary = train(config, resume=args.resume, command=getattr(args, "invocation", None))
    print(f"trained {summary['steps']} steps in {summary['wall_s']:.0f} s; best evaluation: return "
          f"{summary['best_return']:.4g}, diverged share {summary['best_diverged_share']:.3g}; "
          f"run folder {summary['out']}")
    return 0
