"""``quadtrack simulate``: one closed-loop run of one controller on one scenario.

Example::

    quadtrack simulate --controller arptnsmc --trajectory butterfly --disturbance "3*sin(3*t)" \
        --duration 20 --json --save run.npz --plot run.png

The run is :func:`quad_env.simulator.simulate` of model (5) (or of the rotor plant, ``--dynamics rotors``)
under the chosen controller;
the printed numbers are :func:`quad_env.metrics.run_summary` (the same numbers
``quadtrack reproduce`` computes). Every input is checked before the run (names, x0, dt,
T_p, the disturbance expression, and that the ``--save``/``--plot`` files can be written),
so a bad input costs no simulation time: it prints one line and exits with status 2.

The helpers of this module (:func:`parse_x0`, :func:`check_writable`, :func:`check_output_folder`,
:func:`build_controller`, the scenario arguments and checks) are shared with ``quadtrack compare``,
which draws its own figure; the path checks with every command that writes files.
"""

from __future__ import annotations

import math
import os
import re

from controllers.implicit import DISCRETIZATIONS
from controllers.registry import controller_names
from quad_env.checks import positive_number, real_number, whole_number
from quad_env.cli import UserError, user_input

MAX_STEPS = 2e7  # plant steps of one recorded run (~4 GB of records beyond this)


# --------------------------------------------------------------------------------------
# Argument helpers (shared with ``compare``)
# --------------------------------------------------------------------------------------
def _user_error(message: str) -> UserError:
    return UserError(message)


def parse_x0(values):
    """Parse ``--x0`` into a list of 12 finite floats (or ``None`` when not given).

    ``values`` is the list argparse collected: one quoted string of 12 numbers
    (``--x0 "-0.4 0 -0.5 ..."``), or 12 separate words; commas also separate.
    """
    if values is None:
        return None
    text = " ".join(values) if isinstance(values, (list, tuple)) else str(values)
    words = [w for w in re.split(r"[\s,;]+", text.strip().strip("[]()")) if w]
    numbers = []
    for w in words:
        try:
            numbers.append(float(w))
        except ValueError:
            raise _user_error(f"--x0: {w!r} is not a number") from None
    if len(numbers) != 12:
        raise _user_error(f"--x0 needs 12 numbers, got {len(numbers)}")
    for i, v in enumerate(numbers):
        if not math.isfinite(v):
            raise _user_error(f"--x0 entry {i} is not finite ({v})")
    return numbers


def check_writable(path, option: str) -> str:
    """Make sure ``path`` can be written *before* a run; return it as a string.

    The parent folder must exist; ``path`` must not be a folder; opening it for appending
    must succeed (a file created by the check is removed again).
    """
    path = os.fspath(path)
    if not path.strip():
        raise _user_error(f"{option}: empty file name")
    if os.path.isdir(path):
        raise _user_error(f"{option}: {path!r} is a folder, not a file")
    parent = os.path.dirname(os.path.abspath(path))
    if os.path.exists(parent) and not os.path.isdir(parent):
        raise _user_error(f"{option}: {parent!r} is not a folder")
    if not os.path.isdir(parent):
        raise _user_error(f"{option}: folder {parent!r} does not exist")
    existed = os.path.exists(path)
    try:
        with open(path, "ab"):
            pass
    except OSError as exc:
        raise _user_error(f"{option}: cannot write {path!r} ({exc.strerror or exc})") from None
    if not existed:
        try:
            os.remove(path)
        except OSError:
            pass
    return path


def check_folder_name(path, option: str) -> str:
    """``path`` as a string, unless it is empty (``Path("")`` is the current folder): a one-line
    :class:`UserError` that a command gives before any other work (:func:`check_output_folder`
    comes last, and a command's other checks may compile an environment first)."""
    path = os.fspath(path)
    if not path.strip():
        raise _user_error(f"{option}: empty folder name")
    return path


def check_output_folder(path, option: str) -> str:
    """Make sure ``path`` is a folder a command can write in *before* it runs; return it as a string.

    A missing folder is created with its parents (the command would create it anyway); a path
    that exists and is not a folder, a folder that cannot be created (a file on the way, no
    permission) or one that cannot be written in is refused with a one-line :class:`UserError`.
    Shared by every command that writes into a folder (``reproduce``, ``train``, ``sweep``,
    ``montecarlo``); call it last among a command's checks, so that refused input creates nothing.
    """
    path = check_folder_name(path, option)
    if os.path.exists(path) and not os.path.isdir(path):
        raise _user_error(f"{option}: {path!r} exists and is not a folder")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise _user_error(f"{option}: cannot create folder {path!r} ({exc.strerror or exc})") from None
    probe = os.path.join(path, ".quadtrack-write-test")
    try:
        with open(probe, "w"):
            pass
        os.remove(probe)
    except OSError as exc:
        raise _user_error(f"{option}: cannot write in folder {path!r} ({exc.strerror or exc})") from None
    return path


def check_plot_path(path, option: str = "--plot") -> str:
    """:func:`check_writable` plus a check that matplotlib knows the file's extension; a name
    without one gets ``.png`` (what matplotlib writes then), and that is the path returned."""
    path = os.fspath(path)
    if path.strip() and not os.path.splitext(path)[1] and not os.path.isdir(path):
        path += ".png"
    path = check_writable(path, option)
    ext = os.path.splitext(path)[1].lower().lstrip(".")
    if ext:
        from matplotlib.backend_bases import FigureCanvasBase

        supported = FigureCanvasBase.get_supported_filetypes()
        if ext not in supported:
            raise _user_error(f"{option}: unknown image format {ext!r}; use one of "
                              f"{', '.join(sorted(supported))}")
    return path


def check_positive(value, option: str) -> float:
    """A numeric option's value, > 0 and finite (:func:`quad_env.checks.positive_number`), or a
    one-line :class:`UserError`."""
    return positive_number(option, value, error=_user_error)


def _taking(option: str) -> str:
    from controllers.registry import REGISTRY

    return " and ".join(n for n, s in REGISTRY.items() if option in s.options)


def build_controller(name: str, tp=None, c3=None, discretization: str = "explicit", dynamics: str = "paper",
                     vehicle=None, option: str = "--controller"):
    """The registered controller ``name`` with ``--tp``, ``--c3`` and ``--discretization`` where
    its spec takes them, for ``dynamics`` (``vehicle``: the rotor plant's
    :class:`~quad_env.rotors.RotorVehicle`); ``option``: the flag that named it, for the messages."""
    from controllers.registry import spec

    entry = spec(name)
    if dynamics not in entry.dynamics:
        raise _user_error(f"{option} {name} runs on --dynamics {' and '.join(entry.dynamics)} only, "
                          f"not {dynamics}")
    kwargs = {}
    if tp is not None:
        if "tp" not in entry.options:
            raise _user_error(f"--tp applies to {_taking('tp')}, not {name}")
        kwargs["tp"] = check_positive(tp, "--tp (T_p)")
    if c3 is not None:
        if "c3" not in entry.options:
            raise _user_error(f"--c3 applies to {_taking('c3')} only, not {name}")
        kwargs["c3"] = real_number("--c3", c3, bound="nonnegative", error=_user_error)
    if discretization != "explicit":
        if "discretization" not in entry.options:
            raise _user_error(f"--discretization applies to {_taking('discretization')}, not {name}")
        kwargs["discretization"] = discretization
    return entry.make(dynamics, vehicle, **kwargs)


def check_plant(args):
    """Validate ``--dynamics``, ``--vehicle``, ``--motor-tau``, ``--thrust-to-weight``: returns
    ``(dynamics, vehicle)`` with vehicle a RotorVehicle on the rotor plant, else None."""
    dynamics = getattr(args, "dynamics", "paper")
    given = [opt for opt, value in (("--vehicle", args.vehicle), ("--motor-tau", args.motor_tau),
                                    ("--thrust-to-weight", args.thrust_to_weight)) if value is not None]
    if dynamics == "paper":
        if given:
            raise _user_error(f"{given[0]} applies to --dynamics rotors only")
        return dynamics, None
    from quad_env.rotors import make_vehicle

    tau = 0.02 if args.motor_tau is None else args.motor_tau
    ratio = 2.5 if args.thrust_to_weight is None else args.thrust_to_weight
    tau = real_number("--motor-tau", tau, bound="nonnegative", error=_user_error)
    if not (1.0 < ratio < math.inf):
        raise _user_error(f"--thrust-to-weight must be a finite number > 1 (the rotors must lift the vehicle), "
                          f"got {ratio:g}")
    return dynamics, make_vehicle(args.vehicle or "crazyflie", tau, ratio)


def check_scenario(args):
    """Validate the scenario options shared by simulate and compare.

    Returns ``(reference, disturbance, x0)`` with x0 in the user's order (or None).
    """
    from quad_env.disturbances import make_disturbance
    from quad_env.references import initial_state_from_order, make_reference

    check_positive(args.duration, "--duration")
    check_positive(args.dt, "--dt")
    check_positive(args.divergence_limit, "--divergence-limit")
    whole_number("--substeps", args.substeps, minimum=1, error=_user_error)
    n_steps = int(round(args.duration / args.dt))  # (the run's control steps: quad_env.simulator.simulate)
    if n_steps < 2:
        raise _user_error(f"--duration {args.duration:g} s holds fewer than two control periods "
                          f"of --dt {args.dt:g} s")
    if args.duration / args.dt * args.substeps > MAX_STEPS:
        raise _user_error(f"--duration / --dt x --substeps = {args.duration / args.dt * args.substeps:.3g} "
                          f"plant steps is more than the {MAX_STEPS:.0e} one run may record")
    last = (n_steps - 1) * args.dt  # (the last control instant: the tail's metrics need one sample)
    if args.tail_start is not None and not (0.0 <= args.tail_start <= last):
        raise _user_error(f"--tail-start must lie in [0, {last:g}] (the last control instant of "
                          f"--duration {args.duration:g} s), got {args.tail_start:g}")
    reference = make_reference(args.trajectory)
    disturbance = make_disturbance(args.disturbance, onset=args.onset)
    # an expression of t that is not finite somewhere on the run's time grid (1/t, log(t)) is
    # refused here, as one that is not finite at all is when it is parsed
    from quad_env.simulator import disturbance_table

    disturbance_table(disturbance, n_steps, args.dt, args.substeps)
    x0 = parse_x0(args.x0)
    if x0 is not None:
        initial_state_from_order(x0, args.x0_order)  # raises on a bad order
    return reference, disturbance, x0


def add_scenario_arguments(parser, *, tail: bool = True) -> None:
    """The options that describe a scenario (shared by simulate and compare)."""
    parser.add_argument("--trajectory", default="butterfly", metavar="NAME",
                        help="reference: butterfly, lissajous, hover, circle, figure-eight, helix "
                             "(default: butterfly)")
    parser.add_argument("--disturbance", default="0", metavar="EXPR",
                        help="delta(t) on all six channels: a number, a paper name (none, constant, sine, "
                             "hybrid, lissajous-hybrid), an expression of t such as '3*sin(3*t)', or "
                             "'[e1, ..., e6]' per channel (default: 0)")
    parser.add_argument("--onset", type=float, default=None, metavar="T",
                        help="switch the disturbance on at T seconds (Heaviside)")
    parser.add_argument("--x0", nargs="+", default=None, metavar="X",
                        help="initial state, 12 numbers (one quoted string or 12 words); "
                             "default: the paper's initial state for the trajectory")
    parser.add_argument("--x0-order", choices=("interleaved", "grouped"), default="interleaved",
                        help="order of --x0: interleaved [x, x', y, y', ...] as printed in the paper "
                             "(default) or grouped [x, y, z, phi, theta, psi, x', ...]")
    parser.add_argument("--duration", type=float, default=20.0, metavar="S", help="horizon [s] (default 20)")
    parser.add_argument("--dt", type=float, default=1e-3, metavar="S", help="control period [s] (default 0.001)")
    parser.add_argument("--substeps", type=int, default=1, metavar="K",
                        help="RK4 plant steps per control period (default 1)")
    parser.add_argument("--discretization", choices=DISCRETIZATIONS, default="explicit",
                        help="explicit: the continuous law evaluated at the sample and held (default); "
                             "implicit: the held command that follows an implicit-Euler step of the "
                             "sliding dynamics (controllers.implicit)")
    parser.add_argument("--dynamics", choices=("paper", "rotors"), default="paper",
                        help="paper: model (5), six free virtual inputs (default); rotors: the rigid body "
                             "with four lagged, saturated rotors (quad_env.rotors), the paper's laws as cascades")
    parser.add_argument("--vehicle", choices=("paper", "crazyflie"), default=None,
                        help="with --dynamics rotors: Table II's airframe or the Crazyflie 2.x (default)")
    parser.add_argument("--motor-tau", type=float, default=None, metavar="S",
                        help="with --dynamics rotors: rotor time constant tau_m [s] (default 0.02; 0: none)")
    parser.add_argument("--thrust-to-weight", type=float, default=None, metavar="R",
                        help="with --dynamics rotors: thrust at full rotor speed over the weight (default 2.5)")
    parser.add_argument("--divergence-limit", type=float, default=1e6, metavar="L",
                        help="a state entry beyond L stops the run as diverged (default 1e6; Fig. 7's "
                             "largest initial state moves at ~4e6 m/s under the designed flow)")
    if tail:
        parser.add_argument("--tail-start", type=float, default=None, metavar="T",
                            help="start of the tail for tail RMSE / max / chattering (default: half the duration)")
        parser.add_argument("--band", type=float, default=0.01, metavar="B",
                            help="settling band on max_j |eps_j| (default: the paper's eps1 = 0.01)")


def _fmt(value, unit: str = "") -> str:
    if value is None:
        return "never" if unit == "s" else "n/a"
    text = f"{value:.4g}"
    return f"{text} {unit}".rstrip()


# --------------------------------------------------------------------------------------
# Plot
# --------------------------------------------------------------------------------------
def _positive_for_log(values):
    import numpy as np

    return np.maximum(np.asarray(values, dtype=float), 1e-300)


def plot_run(result, path, title: str = "") -> None:
    """A figure of one run (drone 0): norms over time, the 3D path and its x-y view.

    Left: ``||eps(t)||_2`` and ``||s(t)||_2`` on a log scale. Middle: the 3D path of
    (x, y, z). Right: the x-y plane. The reference is dashed red, drawn over the path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(15, 4.6))
    ax = fig.add_subplot(1, 3, 1)
    ax.semilogy(result.t, _positive_for_log(result.error_norm[:, 0]), label=r"$\|\varepsilon(t)\|_2$")
    ax.semilogy(result.t, _positive_for_log(result.sliding_norm[:, 0]), label=r"$\|s(t)\|_2$", alpha=0.8)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(r"norm (m, rad; m/s, rad/s)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax.set_title("tracking error and sliding variable")
    pos = result.state[:, 0, :3]
    ref = result.reference[:, :3]
    ax3 = fig.add_subplot(1, 3, 2, projection="3d")
    ax3.plot(pos[:, 0], pos[:, 1], pos[:, 2], "b-", lw=1.0, label="drone")
    ax3.plot(ref[:, 0], ref[:, 1], ref[:, 2], "r--", lw=1.4, label="reference")
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.legend()
    ax3.set_title("3D path")
    ax2 = fig.add_subplot(1, 3, 3)
    ax2.plot(pos[:, 0], pos[:, 1], "b-", lw=1.0, label="drone")
    ax2.plot(ref[:, 0], ref[:, 1], "r--", lw=1.4, label="reference")
    ax2.plot(pos[:1, 0], pos[:1, 1], "ko", ms=4, label="start")
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.grid(True, alpha=0.3)
    ax2.legend()
    ax2.set_title("x-y plane")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------
def add_parser(subparsers) -> None:
    p = subparsers.add_parser("simulate", help="run one controller on one scenario",
                              description="Closed-loop simulation of model (5), or of the rotor plant, "
                                          "under one controller.")
    p.add_argument("--controller", choices=controller_names(None), default="arptnsmc",
                   help="controller (default arptnsmc; geometric: --dynamics rotors only)")
    add_scenario_arguments(p)
    p.add_argument("--tp", type=float, default=None, metavar="T_P",
                   help="T_p of ARPTNSMC and arptnsmc-const (default: the paper's 2)")
    p.add_argument("--c3", type=float, default=None,
                   help="constant gain c3 of arptnsmc-const (default: the paper's 3)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--save", default=None, metavar="FILE.npz", help="save the records (.npz)")
    p.add_argument("--plot", default=None, metavar="FILE.png", help="write a figure of the run")
    p.set_defaults(func=run)


def summary_dict(args, result, reference_name: str, disturbance) -> dict:
    from quad_env.metrics import run_summary

    summary = run_summary(result, band=args.band, tail_start=args.tail_start)
    out = {
        "controller": args.controller,
        "controller_description": result.controller,
        "trajectory": reference_name,
        "disturbance": args.disturbance,
        "disturbance_description": disturbance.describe(),
        "onset": args.onset,
        "dt": result.dt,
        "duration": result.duration,
        "substeps": result.substeps,
        "discretization": args.discretization,
        "divergence_limit": args.divergence_limit,
        "band": args.band,
        "tail_start": args.tail_start if args.tail_start is not None else 0.5 * result.duration,
    }
    out.update(plant_keys(result))
    out.update(summary)
    out["wall_seconds"] = float(result.wall_seconds)
    return out


def plant_keys(result) -> dict:
    """The plant's keys of a JSON summary: ``dynamics`` and, on the rotor plant, the vehicle."""
    extras = result.extras
    out = {"dynamics": extras.get("dynamics", "paper")}
    for key in ("vehicle", "motor_tau", "thrust_to_weight"):
        if key in extras:
            out[key] = extras[key]
    return out


def format_table(summary: dict) -> str:
    chat = summary["chattering"]
    rows = [
        ("controller", summary["controller_description"]),
        ("trajectory", summary["trajectory"]),
        ("disturbance", summary["disturbance_description"]
         + (f" from t = {summary['onset']:g} s" if summary["onset"] is not None else "")),
        ("dt / duration", f"{summary['dt']:g} s / {summary['duration']:g} s ({summary['steps']} steps)"),
        ("status", summary["status"] + (f" at t = {summary['diverged_at']:g} s" if summary["diverged"] else "")),
        (f"settling time (band {summary['band']:g})", _fmt(summary["settling_time"], "s")),
        (f"tail RMSE ||eps|| (t >= {summary['tail_start']:g} s)", _fmt(summary["rmse_tail"])),
        ("tail max ||eps||", _fmt(summary["max_error_tail"])),
        ("IAE", _fmt(summary["iae"])),
        ("ITAE", _fmt(summary["itae"])),
        ("control effort int ||u||^2 dt", _fmt(summary["control_effort"])),
        ("chattering (per channel, 1/s)", "n/a" if chat is None else " ".join(f"{c:.3g}" for c in chat)),
        ("wall time", f"{summary['wall_seconds']:.3f} s"),
    ]
    if summary.get("dynamics") == "rotors":
        share = summary["saturation_share"]
        rows[1:1] = [("plant", f"rotors, {summary['vehicle']} (tau_m = {summary['motor_tau']:g} s, "
                               f"T/W {summary['thrust_to_weight']:g})")]
        rows[-1:-1] = [("tail RMSE ||(eps_x, eps_y, eps_z)||", _fmt(summary["position_rmse_tail"])),
                       ("saturation share", "n/a" if share is None else f"{share:.3g}")]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def run(args) -> int:
    import json

    import numpy as np

    from quad_env.simulator import simulate

    # ---- every check before the run ------------------------------------------------
    with user_input():
        reference, disturbance, x0 = check_scenario(args)
        dynamics, vehicle = check_plant(args)
        check_positive(args.band, "--band")
        controller = build_controller(args.controller, tp=args.tp, c3=args.c3, discretization=args.discretization,
                                      dynamics=dynamics, vehicle=vehicle)
        save_path = check_writable(args.save, "--save") if args.save is not None else None
        plot_path = check_plot_path(args.plot) if args.plot is not None else None
        if save_path and plot_path and os.path.realpath(save_path) == os.path.realpath(plot_path):
            raise ValueError(f"--save and --plot name the same file, {plot_path}: the figure would overwrite "
                             "the records")

    # ---- the run ----------------------------------------------------------------------
    result = simulate(controller, reference, disturbance, x0=None if x0 is None else np.asarray(x0),
                      duration=args.duration, dt=args.dt, substeps=args.substeps,
                      x0_order=args.x0_order, divergence_limit=args.divergence_limit, plant=vehicle)
    summary = summary_dict(args, result, reference.name, disturbance)
    if save_path:
        with open(save_path, "wb") as handle:
            result.save(handle)
    if plot_path:
        plot_run(result, plot_path, title=f"{result.controller}, {reference.name}, "
                                           f"delta = {disturbance.describe()}")
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_table(summary))
        if save_path:
            print(f"records saved to {save_path}")
        if plot_path:
            print(f"figure written to {plot_path}")
    return 0
