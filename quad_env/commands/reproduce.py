"""``quadtrack reproduce``: regenerate the paper's figures and ``docs/RESULTS.md``.

Example::

    quadtrack reproduce                      # rewrites docs/figures/ and docs/RESULTS.md
    quadtrack reproduce --quick --out /tmp/figs           # figures and RESULTS.md in /tmp/figs
    quadtrack reproduce --quick --out /tmp/figs --report /tmp/RESULTS.md

Runs every experiment of Section V (:mod:`quad_env.experiments`), writes one PNG per
figure into ``--out`` and the report (settings, choices, a verdict per claim with the
numbers that decide it, one table per experiment, the sampling study) to ``--report``.
Only the plain ``quadtrack reproduce`` (no ``--out``, no ``--quick``) writes the repository's
docs/: with ``--out DIR`` the report goes to ``DIR/RESULTS.md`` unless ``--report`` says
otherwise, and ``--quick`` alone writes into ``reproduce-quick/``.
``--quick`` uses coarser settings (dt = 2 ms, 6 s, fewer cases) and runs in well under
two minutes.
"""

from __future__ import annotations

import os
import shutil
import sys

QUICK_OUT = "reproduce-quick"


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("reproduce", help="regenerate the paper's figures and docs/RESULTS.md",
                              description="Run the paper's experiments (Section V), write every figure and a "
                                          "report with a verdict per claim.")
    p.add_argument("--out", default=None, metavar="DIR",
                   help=f"folder of the figures and, unless --report, of RESULTS.md (default docs/figures "
                        f"with the report docs/RESULTS.md; {QUICK_OUT}/ with --quick; created if missing)")
    p.add_argument("--report", default=None, metavar="FILE",
                   help="the report to write (default DIR/RESULTS.md with --out, else docs/RESULTS.md; "
                        "its folder is created if missing)")
    p.add_argument("--quick", action="store_true",
                   help="coarser settings (dt = 2 ms, 6 s, fewer T_p and sampling cases), under 2 minutes")
    p.add_argument("--quiet", action="store_true", help="print only the final summary")
    p.set_defaults(func=run)


def _check_paths(out_dir: str, report: str) -> None:
    from quad_env.cli import UserError
    from quad_env.commands.simulate import check_output_folder, check_writable

    if os.path.isdir(report):  # (refused before --out's folder is made)
        raise UserError(f"--report: {report!r} is a folder, not a file")
    # the folders these checks make, removed again if a later check refuses (refused input
    # creates nothing): the first missing folder on each path
    made = [_first_missing(out_dir), _first_missing(os.path.dirname(os.path.abspath(report)))]
    try:
        check_output_folder(out_dir, "--out")
        check_output_folder(os.path.dirname(os.path.abspath(report)), "--report")
        check_writable(report, "--report")
    except UserError:
        for folder in made:
            if folder is not None and os.path.isdir(folder) and not any(f for _, _, f in os.walk(folder)):
                shutil.rmtree(folder, ignore_errors=True)
        raise


def _first_missing(path: str) -> str | None:
    """The outermost folder of ``path`` that does not exist yet (None if it all does)."""
    path, missing = os.path.abspath(path), None
    while not os.path.exists(path) and os.path.dirname(path) != path:
        path, missing = os.path.dirname(path), path
    return missing


def run(args) -> int:
    import time

    from quad_env.experiments import ReproduceSettings
    from quad_env.experiments.reproduction import reproduce

    if args.out is None and not args.quick:
        args.out = os.path.join("docs", "figures")
        args.report = os.path.join("docs", "RESULTS.md") if args.report is None else args.report
    elif args.out is None:  # quick numbers never land in docs/
        args.out = QUICK_OUT
        args.report = os.path.join(QUICK_OUT, "RESULTS.md") if args.report is None else args.report
    elif args.report is None:
        args.report = os.path.join(args.out, "RESULTS.md")
    _check_paths(args.out, args.report)
    settings = ReproduceSettings.quick_settings() if args.quick else ReproduceSettings.full()
    start = time.perf_counter()

    def progress(message: str) -> None:
        if not args.quiet:
            print(f"[{time.perf_counter() - start:6.1f} s] {message}", flush=True)

    ctx = reproduce(settings, args.out, args.report, progress)
    counts = {}
    for v in ctx.verdicts:
        counts[v.verdict] = counts.get(v.verdict, 0) + 1
    print(f"quadtrack reproduce: {len(ctx.figure_paths)} figures in {args.out}, report {args.report}; "
          f"{len(ctx.verdicts)} claims: " + ", ".join(f"{n} {k}" for k, n in counts.items())
          + f" ({ctx.timings['total']:.1f} s)")
    sys.stdout.flush()
    return 0
