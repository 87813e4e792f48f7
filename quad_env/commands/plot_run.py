"""``quadtrack plot-run``: the learning curve of one or more run folders.

Example::

    quadtrack plot-run runs/residual-sac runs/pure-sac --labels residual "pure RL" --out docs/figures/learning_curve.png

Three panels over environment steps: the mean evaluation return, the mean tracking RMSE and
the mean chattering index of the evaluations during training (``evaluations.csv`` of each
run folder). Given a sweep folder (``quadtrack sweep --out DIR``), it draws every trial's curve
with the mean and a 95 % band over the seeds of each configuration (default
``DIR/learning_curves.png``).
"""

from __future__ import annotations


def add_parser(subparsers):
    p = subparsers.add_parser("plot-run", help="learning curve (evaluation return, tracking RMSE) of run folders",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", help="run folders (from quadtrack train), or one sweep folder")
    p.add_argument("--labels", nargs="*", default=None, help="legend labels, one per run folder")
    p.add_argument("--out", default=None, help="PNG path (default <first run>/learning_curve.png;"
                   " for a sweep folder DIR/learning_curves.png)")
    p.add_argument("--title", default=None)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from pathlib import Path

    from agents.plots import plot_learning_curves, read_runs
    from quad_env.cli import user_input
    from quad_env.commands.simulate import check_plot_path

    if len(args.runs) == 1 and (Path(args.runs[0]) / "sweep.json").exists():
        from agents.sweep_plots import plot_sweep_curves

        with user_input():
            default = str(Path(args.runs[0]) / "learning_curves.png")
            out = check_plot_path(default if args.out is None else args.out, "--out")
        path = plot_sweep_curves(args.runs[0], out, title=args.title)
        print(f"wrote {path}")
        return 0
    with user_input():
        read_runs(args.runs, args.labels)
        default = str(Path(args.runs[0]) / "learning_curve.png")
        out = check_plot_path(default if args.out is None else args.out, "--out")
    path = plot_learning_curves(args.runs, out, labels=args.labels, title=args.title)
    print(f"wrote {path}")
    return 0
