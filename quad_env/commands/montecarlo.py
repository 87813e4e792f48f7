r"""``quadtrack montecarlo``: robustness of the expert controllers over many seeded episodes, on Ray.

Example (the residual benchmark's random disturbances, plant mismatch, noise and initial states)::

    quadtrack montecarlo --controllers arptnsmc cntsmc ftrznn --episodes 10000 --seed 0 --out runs/mc

The episodes are split into chunks (``--chunk``, default 1024); each (controller, chunk) is one
Ray task flying the chunk in one batched vector environment with the controller as the expert
and a zero residual. Episode k is seeded ``seed + k`` whatever the chunking, so the same seed
gives the same ``"controllers"`` block for any ``--workers`` and ``--chunk``. Writes
``DIR/montecarlo.json``, ``DIR/episodes.csv`` (one row per controller and episode) and
``DIR/montecarlo.png`` (CDFs per metric, diverged share); ``--json`` prints the JSON. A local
Ray is started and shut down by the command; ``--address`` uses a running cluster instead.
See docs/SCALING.md.
"""

from __future__ import annotations

import sys


def add_parser(subparsers):
    p = subparsers.add_parser("montecarlo", help="Monte Carlo robustness study of controllers on Ray",
                              description=__doc__.split("\n\n")[0])
    from controllers.registry import PAPER_COMPARISON, controller_names

    p.add_argument("--controllers", nargs="+", default=list(PAPER_COMPARISON), metavar="NAME",
                   help=f"experts to fly ({', '.join(controller_names(None))}; default the paper's three)")
    p.add_argument("--env", default=None, help="residual environment id (default QuadResidualBenchmark-v0)")
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="K=V", help="gym.make keyword arguments")
    p.add_argument("--episodes", type=int, required=True, help="episodes per controller")
    p.add_argument("--seed", type=int, required=True, help="episode k is seeded seed + k")
    p.add_argument("--out", required=True, help="output folder (montecarlo.json, episodes.csv, montecarlo.png)")
    p.add_argument("--address", default=None, help="a running Ray cluster (HOST:PORT, ray://HOST:PORT, auto)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: all of this machine)")
    p.add_argument("--workers", type=int, default=None,
                   help="tasks in flight at a time (default: the cluster's CPUs / --threads)")
    p.add_argument("--threads", type=int, default=None,
                   help="CPUs (threads of the compiled kernels) per task "
                        "(default: the cluster's CPUs / --workers, at least 1)")
    p.add_argument("--chunk", type=int, default=1024, help="episodes per task (default 1024)")
    p.add_argument("--no-plot", action="store_true", help="do not draw montecarlo.png")
    p.add_argument("--json", action="store_true", help="print montecarlo.json on stdout")
    p.set_defaults(func=run)
    return p


def _positive(name: str, value) -> None:
    from quad_env.cli import UserError

    if value is not None and value < 1:
        raise UserError(f"{name} must be a positive integer, got {value}")


def validate(args) -> tuple[str, dict]:
    """Check the whole input (nothing is started); returns (env id, env kwargs)."""
    from agents.config import parse_key_values
    from agents.environments import env_spec
    from agents.montecarlo import CONTROLLERS, DEFAULT_ENV, make_chunk_env
    from quad_env.cli import UserError

    for name in args.controllers:
        if name not in CONTROLLERS:
            raise UserError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}")
    if len(set(args.controllers)) != len(args.controllers):
        raise UserError("--controllers lists a controller twice")
    _positive("--episodes", args.episodes)
    _positive("--chunk", args.chunk)
    _positive("--workers", args.workers)
    _positive("--threads", args.threads)
    _positive("--num-cpus", args.num_cpus)
    if args.seed < 0:
        raise UserError(f"--seed must be >= 0, got {args.seed}")
    if args.address and args.num_cpus:
        raise UserError("--num-cpus sets the local Ray's CPUs; a cluster given with --address has its own")
    env_id = args.env or DEFAULT_ENV
    env_kwargs = parse_key_values(args.env_kwargs, "--env-kwargs")
    if "expert" in env_kwargs:
        raise UserError("the experts are given with --controllers, not --env-kwargs expert=...")
    spec = env_spec(env_id)
    if spec.vector_entry_point is None:
        raise UserError(f"{env_id} has no batched vector_entry_point; montecarlo needs one")
    for name in args.controllers:  # bad keywords, or an environment without an expert, fail here
        try:
            make_chunk_env(env_id, env_kwargs, name, 1).close()
        except (TypeError, ValueError) as exc:
            raise UserError(f"{env_id} with expert={name}: {str(exc).splitlines()[0]}") from None
    return env_id, env_kwargs


def run(args) -> int:
    import json
    from pathlib import Path

    from agents.cluster import check_address, cluster_cpus, local_cpu_count, ray_session, require
    from quad_env.cli import UserError, user_input
    from quad_env.commands.simulate import check_folder_name, check_output_folder

    check_folder_name(args.out, "--out")  # (before validate() makes an environment for each controller)
    with user_input():
        require("ray")
        env_id, env_kwargs = validate(args)
    with user_input():
        address = check_address(args.address) if args.address else None  # before anything starts
        local = args.num_cpus or local_cpu_count()
        if address is None and args.threads is not None and args.threads > local:  # (a cluster's: once it is up)
            raise UserError(f"--threads {args.threads} is more than the {local} CPUs of the local Ray")
    out = Path(check_output_folder(args.out, "--out"))  # (the last check: refused input creates no folder)

    import time

    from agents.montecarlo import format_table, plot_distributions, run_montecarlo, write_episodes_csv, write_json

    started = time.perf_counter()
    with ray_session(address, args.num_cpus or (None if address else local_cpu_count())) as ray:
        ray_seconds = time.perf_counter() - started
        total, largest = cluster_cpus(ray)
        workers, threads = args.workers, args.threads
        if workers is None:
            workers = max(1, total // (threads or 1))
        if threads is None:
            threads = max(1, min(largest, total // workers))
        if threads > largest:
            raise UserError(f"--threads {threads} is more than the largest node's {largest} CPUs")
        if workers * threads > total:
            print(f"quadtrack montecarlo: note: {workers} workers x {threads} threads exceed the cluster's "
                  f"{total} CPUs; Ray runs at most {max(1, total // threads)} tasks at once", file=sys.stderr)
        try:
            result, per_episode = run_montecarlo(args.controllers, env_id, env_kwargs, episodes=args.episodes,
                                                 seed=args.seed, workers=workers, chunk=args.chunk,
                                                 threads=threads, ray=ray)
        except ValueError as exc:  # the input was checked: a failure now is internal, not the user's
            raise RuntimeError(f"montecarlo failed: {exc}") from exc
    result["ray_start_seconds"] = ray_seconds
    result["cluster"] = {"address": args.address or "local", "cpus": total}
    result["arguments"] = {k: v for k, v in vars(args).items() if k not in ("func", "command")}
    try:
        write_episodes_csv(out / "episodes.csv", per_episode, args.seed)
        if not args.no_plot:
            result["figure"] = str(plot_distributions(per_episode, result, out / "montecarlo.png"))
        write_json(out / "montecarlo.json", result)
    except ValueError as exc:
        raise RuntimeError(f"montecarlo could not write its results: {exc}") from exc
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(format_table(result))
        print(f"results in {out}/ (montecarlo.json, episodes.csv" + ("" if args.no_plot else ", montecarlo.png")
              + ")")
    return 0
