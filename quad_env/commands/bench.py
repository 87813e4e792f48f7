"""``quadtrack bench``: closed-loop speed (and, when installed, environment speed).

Example::

    quadtrack bench            # about half a minute
    quadtrack bench --quick --json

The measurements are :func:`quad_env.benchmark.run_benchmarks` (its docstring says what
is measured and how). When ``quad_env.envs.benchmark`` exists, its
``run_env_benchmarks(quick)`` results are merged in (Gymnasium environment steps per
second, vectorised environment drone-steps per second).
"""

from __future__ import annotations


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("bench", help="measure closed-loop steps per second",
                              description="Closed-loop steps per second (ARPTNSMC + RK4 plant, butterfly, "
                                          "dt = 1 ms) for one drone and for batches, with peak memory.")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="short measurements (a smoke test, noisier)")
    p.add_argument("--save", metavar="FILE", help="also write the JSON object to FILE (the README's performance "
                   "table is rendered from docs/data/bench.json: python scripts/update_docs.py)")
    p.add_argument("--peer-python", metavar="PYTHON",
                   help="also measure crazyflow (../shared/bench/crazyflow_bench.py) at the batch sizes, in this "
                        "interpreter, where crazyflow is installed (quadtrack installs nothing)")
    p.set_defaults(func=run)


def _env_results(quick: bool) -> dict:
    try:
        from quad_env.envs.benchmark import run_env_benchmarks
    except ImportError:
        return {}
    return dict(run_env_benchmarks(quick))


def _rate(x: float) -> str:
    return f"{x:,.0f}"


def format_table(results: dict) -> str:
    from quad_env.benchmark import machine_label

    lines = [f"closed loop: {results.get('loop', '')}, {results.get('threads', '?')} threads"
             + (" (quick)" if results.get("quick") else "")]
    rows = [("single drone, no records", _rate(results["single_drone_steps_per_s"]) + " steps/s")]
    if "single_drone_recorded_steps_per_s" in results:
        rows.append(("single drone, every step recorded",
                     _rate(results["single_drone_recorded_steps_per_s"]) + " steps/s"))
    for entry in results["batch"]:
        rows.append((f"batch of {entry['n']} drones", _rate(entry["drone_steps_per_s"]) + " drone-steps/s"))
    for entry in results.get("implicit_batch", []):
        rows.append((f"batch of {entry['n']} drones, implicit ARPTNSMC", _rate(entry["drone_steps_per_s"])
                     + " drone-steps/s"))
    for entry in results.get("rotor_batch", []):
        rows.append((f"rotor plant, cascade, batch of {entry['n']}",
                     _rate(entry["drone_steps_per_s"]) + " drone-steps/s"))
    for entry in results.get("peer", {}).get("batch", []):
        rows.append((f"crazyflow, batch of {entry['n']} drones", _rate(entry["drone_steps_per_s"]) + " drone-steps/s"))
        if "ratio" in entry:  # the median of the rounds' paired ratios (quad_env.benchmark.run_benchmarks)
            rows.append((f"  closed loop / crazyflow, {entry['n']}, {len(entry['rounds'])} rounds",
                         f"{entry['ratio']:.2f} x"))
    if "env_steps_per_s" in results:
        rows.append(("gymnasium env (one drone)", _rate(results["env_steps_per_s"]) + " steps/s"))
    for entry in results.get("vector_env", []):
        rows.append((f"vector env of {entry['n']} drones", _rate(entry["drone_steps_per_s"]) + " drone-steps/s"))
        if "closed_loop_drone_steps_per_s" in entry:  # (its runs alternate with these: quad_env.envs.benchmark)
            rows.append((f"  closed loop, alternating runs, {entry['n']}",
                         _rate(entry["closed_loop_drone_steps_per_s"]) + " drone-steps/s"))
    known = {"single_drone_steps_per_s", "single_drone_recorded_steps_per_s", "batch", "threads", "loop",
             "quick", "peak_memory_mb", "env_steps_per_s", "vector_env", "implicit_batch", "rotor_batch", "peer"}
    for key, value in results.items():
        if key not in known and isinstance(value, (int, float)):
            rows.append((key.replace("_", " "), f"{value:,.4g}"))
    rows.append(("peak memory", f"{results['peak_memory_mb']:.0f} MB"))
    if "machine" in results:
        rows.append(("machine", machine_label(results)))
    width = max(len(k) for k, _ in rows)
    lines += [f"  {k:<{width}}  {v:>26}" for k, v in rows]
    if "error" in results.get("peer", {}):  # --peer-python given, crazyflow not measured: say why
        lines.append(f"  {results['peer']['error']}")
    return "\n".join(lines)


def readme_console() -> str:
    """The README's example of ``quadtrack bench``'s output: :func:`format_table` of the run saved
    in :data:`quad_env.benchmark.BENCH_DATA` (a generated doc block)."""
    from quad_env import docblocks
    from quad_env.benchmark import BENCH_DATA

    results = docblocks.data(BENCH_DATA)
    return ("```\n$ quadtrack bench --save docs/data/bench.json --peer-python PYTHON\n" + format_table(results)
            + f"\n```\n\n({results['date']}, the run of the table under Performance.)\n")


def run(args) -> int:
    import json
    import os
    import shutil

    from quad_env.benchmark import PEER_SCRIPT, machine_facts, peak_memory_mb, peer_rate, run_benchmarks
    from quad_env.cli import UserError
    from quad_env.commands.simulate import check_writable

    peer_python = args.peer_python
    if peer_python is not None and shutil.which(peer_python) is None and not os.access(peer_python, os.X_OK):
        raise UserError(f"--peer-python: {peer_python} is not an executable Python")
    if args.save is not None:  # before the measurements, which take minutes
        check_writable(args.save, "--save")
    peer = None if peer_python is None else (lambda n: peer_rate(peer_python, n))
    results = run_benchmarks(quick=args.quick, peer=peer)  # the peer right after each batch size
    if peer_python is not None:
        entries = results.pop("peer_batch")
        if all(e["drone_steps_per_s"] for e in entries):
            results["peer"] = {"name": f"crazyflow, {PEER_SCRIPT.name}", "python": peer_python, "batch": entries}
        else:
            results["peer"] = {"error": f"crazyflow did not run in {peer_python} (is it installed there, and "
                                        f"{PEER_SCRIPT} present?)"}
    env = _env_results(args.quick)
    if env:
        results.update(env)
        results["peak_memory_mb"] = peak_memory_mb()
    results.update(machine_facts())
    if args.save is not None:
        with open(args.save, "w", encoding="utf-8") as handle:
            json.dump(results, handle, indent=1)
            handle.write("\n")
    if args.json:
        print(json.dumps(results))
    else:
        print(format_table(results))
    return 0
