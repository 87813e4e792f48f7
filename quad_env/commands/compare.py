"""``quadtrack compare``: the paper's three controllers on one scenario (Figs. 6, 10, 12).

Example::

    quadtrack compare --trajectory butterfly --disturbance 0 --out butterfly.png

Runs ARPTNSMC (18), CNTSMC and FTRZNN (Section V-A) with the paper's parameters from the
same initial state, prints a table (one row per controller, the metrics of
:mod:`quad_env.metrics`) and, with ``--out``, writes a figure like the paper's Fig. 6:
``||s(t)||_2`` and ``||eps(t)||_2`` over time, one line per controller, log y-axis.
"""

from __future__ import annotations

from controllers.registry import PAPER_COMPARISON, color, controller_names, label
from quad_env.cli import user_input
from quad_env.commands.simulate import (
    _fmt,
    _positive_for_log,
    _user_error,
    add_scenario_arguments,
    build_controller,
    check_plant,
    check_plot_path,
    check_positive,
    check_scenario,
    plant_keys,
)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("compare", help="run the paper's three controllers on one scenario",
                              description="ARPTNSMC, CNTSMC and FTRZNN on one scenario: a table and a "
                                          "figure like the paper's Fig. 6.")
    add_scenario_arguments(p)
    p.add_argument("--controllers", nargs="+", choices=controller_names(None), default=list(PAPER_COMPARISON),
                   metavar="NAME", help="controllers to compare (default: arptnsmc cntsmc ftrznn; geometric: "
                                        "--dynamics rotors only)")
    p.add_argument("--out", default=None, metavar="FIG.png", help="write the comparison figure")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def plot_comparison(results: dict, path, title: str = "") -> None:
    """Fig. 6-style figure: ||s||_2 (top) and ||eps||_2 (bottom) vs t, log y, one line per controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_s, ax_e) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for name, result in results.items():
        style = {"color": color(name), "label": label(name), "lw": 1.2}
        ax_s.semilogy(result.t, _positive_for_log(result.sliding_norm[:, 0]), **style)
        ax_e.semilogy(result.t, _positive_for_log(result.error_norm[:, 0]), **style)
    ax_s.set_ylabel(r"$\|s(t)\|_2$ (m/s, rad/s)")
    ax_e.set_ylabel(r"$\|\varepsilon(t)\|_2$ (m, rad)")
    ax_e.set_xlabel("time t [s]")
    for ax in (ax_s, ax_e):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="upper right")
    ax_s.set_title(title or "sliding variable and tracking error")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def format_table(summaries: dict, tail_start: float, band: float, rotors: bool = False) -> str:
    headers = ("controller", "status", f"settle(<{band:g}) [s]", f"RMSE tail(t>={tail_start:g})",
               "max tail", "IAE", "ITAE", "effort", "chattering sum")
    if rotors:
        headers += ("position RMSE tail", "saturation share")
    rows = []
    for name, s in summaries.items():
        chat = None if s["chattering"] is None else sum(s["chattering"])
        row = (label(name), s["status"], _fmt(s["settling_time"], "s").replace(" s", ""),
               _fmt(s["rmse_tail"]), _fmt(s["max_error_tail"]), _fmt(s["iae"]), _fmt(s["itae"]),
               _fmt(s["control_effort"]), _fmt(chat))
        if rotors:
            row += (_fmt(s["position_rmse_tail"]), _fmt(s["saturation_share"]))
        rows.append(row)
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(headers, widths)).rstrip()]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    return "\n".join(lines)


def run(args) -> int:
    import json

    import numpy as np

    from quad_env.metrics import run_summary
    from quad_env.simulator import simulate

    with user_input():
        reference, disturbance, x0 = check_scenario(args)
        dynamics, vehicle = check_plant(args)
        check_positive(args.band, "--band")
        names = list(dict.fromkeys(args.controllers))
        if not names:
            raise _user_error("--controllers needs at least one name")
        controllers = {name: build_controller(name, discretization=args.discretization, dynamics=dynamics,
                                              vehicle=vehicle, option="--controllers") for name in names}
        out_path = check_plot_path(args.out, "--out") if args.out is not None else None

    from quad_env._warmup import compile_ahead

    # First run only: a helper process compiles the other controllers' loops meanwhile.
    ahead = compile_ahead(names[1:] if dynamics == "paper" else [], args.discretization)
    results, summaries = {}, {}
    for i, (name, controller) in enumerate(controllers.items()):
        if i == 1:
            ahead.wait()
        result = simulate(controller, reference, disturbance, x0=None if x0 is None else np.asarray(x0),
                          duration=args.duration, dt=args.dt, substeps=args.substeps, x0_order=args.x0_order,
                          divergence_limit=args.divergence_limit, plant=vehicle)
        results[name] = result
        summary = {"controller_description": result.controller}
        summary.update(run_summary(result, band=args.band, tail_start=args.tail_start))
        summary["wall_seconds"] = float(result.wall_seconds)
        summaries[name] = summary
    duration = next(iter(results.values())).duration  # (the run's: a whole number of control periods)
    tail_start = args.tail_start if args.tail_start is not None else 0.5 * duration
    if out_path:
        plot_comparison(results, out_path, title=f"{reference.name}, delta = {disturbance.describe()}"
                        + (f" from t = {args.onset:g} s" if args.onset is not None else ""))
    if args.json:
        keys = plant_keys(next(iter(results.values())))
        print(json.dumps({
            **keys,
            "trajectory": reference.name,
            "disturbance": args.disturbance,
            "disturbance_description": disturbance.describe(),
            "onset": args.onset,
            "dt": args.dt,
            "duration": duration,
            "substeps": args.substeps,
            "discretization": args.discretization,
            "divergence_limit": args.divergence_limit,
            "band": args.band,
            "tail_start": tail_start,
            "controllers": summaries,
            "figure": out_path,
        }))
    else:
        print(f"{reference.name}, delta = {disturbance.describe()}"
              + (f" from t = {args.onset:g} s" if args.onset is not None else "")
              + f", dt = {args.dt:g} s, {duration:g} s")
        print(format_table(summaries, tail_start, args.band, rotors=dynamics == "rotors"))
        if out_path:
            print(f"figure written to {out_path}")
    return 0
