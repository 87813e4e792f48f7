"""Speed measurements of the closed loop, as ``quadtrack bench`` reports them.

What is measured
----------------
The paper's loop: ARPTNSMC (18) with its default parameters on the butterfly reference,
delta = 0, the RK4 plant with one substep, control period dt = 1 ms, run through
:func:`quad_env.simulator.simulate` (the fused compiled kernel, parallel over drones).

* ``single_drone_steps_per_s``: closed-loop steps per second for one drone, without
  records (``record_every=0``); ``single_drone_recorded_steps_per_s`` is the same with
  every step recorded (what ``quadtrack simulate`` does).
* ``batch``: drone-steps per second (drones x control steps / wall time) for batches of
  N drones (default N = 64, 1024, 4096), ``record_every=0``; the drones start from the
  paper's initial state with a seeded perturbation, so they do not all follow one path.
* ``implicit_batch``: the same loop with ``ARPTNSMC(discretization="implicit")``
  (:mod:`controllers.implicit`) at N = 4096, over the same horizon as the explicit
  ``batch`` entry of that N (so that both spend the same share of the run in the transient),
  in :data:`IMPLICIT_ROUNDS` rounds alternating with the explicit loop (``"rounds"``,
  ``"explicit_rounds"``); ``"ratio"`` is the median of the rounds' paired ratios
  implicit / explicit (:func:`paired_ratio`), the README's verdict.

* ``rotor_batch``: the same for the rotor plant (:mod:`quad_env.rotors`, crazyflie,
  tau_m = 0.02 s, T/W 2.5) under the cascade ARPTNSMC with its default (explicit)
  discretisation (:mod:`controllers.cascade`), at 500 Hz (dt = 2 ms), from the butterfly's initial position
  with a level attitude plus the same noise (default N = 4096).

Each number is the median over several runs of the whole ``simulate`` call (reference
and disturbance tables, allocation and kernel), after a warm-up that compiles or loads
the JIT cache. The horizon of each run is chosen from a calibration run so that one
measurement takes about ``target_seconds``. ``peak_memory_mb`` is the process's peak
resident set size (``getrusage``), in MiB.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

DEFAULT_BATCH_SIZES = (64, 1024, 4096)
IMPLICIT_BATCH_SIZES = (4096,)
DEFAULT_ROTOR_BATCH_SIZES = (4096,)
DT = 1e-3
ROTOR_DT = 2e-3


def machine_facts() -> dict:
    """``date`` (UTC, ISO 8601), ``machine`` (the CPU model, from /proc/cpuinfo where there is
    one), ``cpu_family`` and ``cpu_model`` (its family and model numbers, where /proc/cpuinfo
    gives them), ``vector_isa`` (the widest vector instructions the CPU reports, ``AVX-512``, ``AVX2``
    or ``AVX``, which numba compiles the kernels for; where /proc/cpuinfo says), ``cpus``
    (usable CPUs) and ``load_average`` (1 min, where available) of this run."""
    import datetime
    import os
    import platform

    model = platform.processor() or platform.machine()
    flags: set = set()
    generation: dict = {}
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                key, _, value = line.partition(":")
                key, value = key.strip(), value.strip()
                if key == "model name":
                    model = value
                elif key in ("cpu family", "model") and value.isdigit():
                    generation[key] = int(value)
                elif key == "flags":
                    flags = set(value.split())
                    break
    except OSError:
        pass
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:
        cpus = os.cpu_count() or 1
    facts = {"date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
             "machine": model, "cpus": int(cpus)}
    isa = next((name for flag, name in (("avx512f", "AVX-512"), ("avx2", "AVX2"), ("avx", "AVX")) if flag in flags),
               None)
    if isa is not None:
        facts["vector_isa"] = isa
    if len(generation) == 2:  # (a virtual machine's model name can hide the generation: "AMD EPYC")
        facts["cpu_family"], facts["cpu_model"] = generation["cpu family"], generation["model"]
    if hasattr(os, "getloadavg"):
        facts["load_average"] = float(os.getloadavg()[0])
    return facts


def machine_label(facts: dict) -> str:
    """The machine of a run's JSON as the docs name it: the CPU model and, where the run
    recorded them, its vector instructions and its family and model numbers ("AMD EPYC (AVX2)",
    "AMD EPYC (AVX2, family 23 model 1)": a virtual machine's CPU name can stand for several
    generations, whose speeds differ)."""
    model = facts.get("machine", "?")
    details = [facts["vector_isa"]] if facts.get("vector_isa") else []
    if facts.get("cpu_family") is not None and facts.get("cpu_model") is not None:
        details.append(f"family {facts['cpu_family']} model {facts['cpu_model']}")
    return f"{model} ({', '.join(details)})" if details else model


#: The shared peer script (crazyflow's closed loop), beside the repository.
PEER_SCRIPT = Path(__file__).resolve().parent.parent.parent / "shared" / "bench" / "crazyflow_bench.py"
#: Control steps of each of the peer's timed runs by N: about a second each at its rates on
#: the 2-core machine of docs/PERFORMANCE.md, as long as the closed loop's runs (:func:`measure`,
#: ``target_seconds=1``), so that the two rates of a ratio are medians of runs of one length. (The
#: shared script's own sizes, 100 steps at 4096 drones, time runs of a sixth of a second, which a
#: moment of load on this shared machine decides.)
PEER_STEPS = {1: 250_000, 64: 20_000, 1024: 2_500, 4096: 700, 16384: 160}
#: Timed runs of the peer per call (their median is its rate), as many as the closed loop's.
PEER_REPEATS = 5
#: Rounds at each N of ``quadtrack bench --peer-python``: the closed loop, then the peer, in turn.
PEER_ROUNDS = 3
#: Rounds of the implicit loop's measurement, each the explicit loop then the implicit one.
IMPLICIT_ROUNDS = 3


def paired_ratio(numerators, denominators) -> float:
    """The median of the paired ratios a_i / b_i of runs taken in turn (one round each): a
    moment of load that slows one round hits both figures of its pair, and decides neither
    the median nor a rate (the ratio of the two medians would pair figures of different rounds)."""
    return statistics.median(a / b for a, b in zip(numerators, denominators, strict=True))


def peer_rate(python: str, n: int) -> float | None:
    """crazyflow's drone-steps/s at N = n by :data:`PEER_SCRIPT`, run in the interpreter
    ``python`` (where crazyflow is installed; this package installs nothing); None if it
    cannot run there. The median of :data:`PEER_REPEATS` runs of :data:`PEER_STEPS` steps,
    after the script's compiling run."""
    import re
    import subprocess
    import tempfile

    if not PEER_SCRIPT.exists():
        return None
    steps = PEER_STEPS.get(n, max(20, 2_500_000 // max(n, 1)))
    code = (f"import runpy, sys; sys.argv = ['crazyflow_bench']; "
            f"m = runpy.run_path({str(PEER_SCRIPT)!r}, run_name='peer'); "
            f"print('RATE', m['run']({n}, {steps}, reps={PEER_REPEATS}))")
    try:
        # in a temporary folder: crazyflow's MuJoCo writes a MUJOCO_LOG.TXT into its working directory
        out = subprocess.run([python, "-c", code], capture_output=True, text=True, timeout=900, check=True,
                             cwd=tempfile.gettempdir()).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    match = re.search(r"RATE ([0-9.eE+-]+)", out)
    return float(match.group(1)) if match else None


#: The JSON of the run the README's performance table shows (``quadtrack bench --save``).
BENCH_DATA = "docs/data/bench.json"


#: Earlier ``quadtrack bench --save`` runs on other machines, newest first (docs/PERFORMANCE.md's
#: table of machines): processors that the virtual machines all call "AMD EPYC", whose verdicts
#: differ from the README's run. The README shows the latest run (:data:`BENCH_DATA`); a run it
#: replaces moves here, under its processor's name.
OTHER_BENCH_DATA = ("docs/data/bench_zen1.json", "docs/data/bench_zen3.json")


def _rate(x: float) -> str:
    return f"{x / 1e6:.2f} M" if x >= 1e6 else f"{x:,.0f}"


def _by_n(entries) -> dict:
    return {int(e["n"]): e["drone_steps_per_s"] for e in entries}


def _peer_ratio(r: dict) -> tuple[float, str]:
    """(closed loop / crazyflow at 4096, how it was formed) of a saved bench run with a peer."""
    paired = {int(e["n"]): e for e in r["peer"]["batch"]}.get(4096, {})
    if "ratio" in paired:  # the median of the rounds' paired ratios (run_benchmarks)
        return paired["ratio"], f" (median of {len(paired['rounds'])} rounds in turn)"
    peer = _by_n(r["peer"]["batch"])  # one pair (a quick run, or the data of earlier runs)
    return (_by_n(r["batch"]).get(4096, 0.0) / peer[4096] if peer.get(4096) else float("nan")), ""


def _implicit_ratio(r: dict, entry: dict) -> tuple[float, str]:
    """(implicit / explicit, how it was formed) of an ``implicit_batch`` entry of a saved run."""
    if "ratio" in entry:  # the median of the paired ratios of rounds alternating with the explicit loop
        return entry["ratio"], f" (median of {len(entry['rounds'])} rounds alternating with it)"
    return entry["drone_steps_per_s"] / _by_n(r["batch"]).get(int(entry["n"]), float("nan")), ""  # (earlier runs)


def _vector_share(r: dict) -> tuple[float, str]:
    """(vector env / closed loop at 4096, how it was formed) of a saved run with a vector env."""
    vector, batch = _by_n(r["vector_env"]), _by_n(r["batch"])
    # the closed loop of the vector env's alternating runs (quad_env.envs.benchmark), where
    # the run has it (earlier runs: the batch row's, measured minutes before)
    closed = {int(e["n"]): e["closed_loop_drone_steps_per_s"] for e in r["vector_env"]
              if "closed_loop_drone_steps_per_s" in e}
    paired = {int(e["n"]): e["ratio"] for e in r["vector_env"] if "ratio" in e}
    reference = closed.get(4096, batch.get(4096))
    if 4096 in paired:  # the median of the alternating runs' paired ratios (quad_env.envs.benchmark)
        return paired[4096], f" (median of the paired ratios of runs alternating with the closed loop's, " \
                             f"{_rate(reference)})"
    # runs saved before that key: the ratio of the medians, or of the batch row
    share = vector.get(4096, 0.0) / reference if reference else float("nan")
    return share, f" (runs alternating with the closed loop's, {_rate(reference)})" if 4096 in closed else ""


def readme_table(path: str = BENCH_DATA) -> str:
    """The README's performance table, from :data:`BENCH_DATA` (a generated doc block), or the
    same table of the run saved at ``path``."""
    from quad_env import docblocks

    r = docblocks.data(path)
    rate, by_n = _rate, _by_n

    def verdict(value, target):
        return "met" if value >= target else "**not met**"

    batch = by_n(r["batch"])
    peer = by_n(r.get("peer", {}).get("batch", []))
    rows = [("closed loop, one drone (ARPTNSMC + RK4, 1 substep, dt = 1 ms)",
             rate(r["single_drone_steps_per_s"]) + " steps/s",
             f"≥ 200,000: {verdict(r['single_drone_steps_per_s'], 2e5)}")]
    target = f"≥ 2 M at 4096: {verdict(batch.get(4096, 0.0), 2e6)}"
    if batch.get(1024) and batch.get(4096):  # issue 13: no drop with N
        scaling = batch[4096] / batch[1024]
        target += f"; 4096 not below 1024: {scaling:.2f} ×, {verdict(scaling, 1.0)}"
    rows.append(("closed loop, " + " / ".join(str(n) for n in batch) + " drones",
                 " / ".join(rate(v) for v in batch.values()) + " drone-steps/s", target))
    if peer:
        ratio, how = _peer_ratio(r)
        rows.append((f"{r['peer']['name']}, same run, " + " / ".join(str(n) for n in peer) + " drones",
                     " / ".join(rate(v) for v in peer.values()) + " drone-steps/s",
                     f"closed loop ≥ 2 × crazyflow at 4096{how}: {ratio:.2f} ×, {verdict(ratio, 2.0)}"))
    elif "peer" in r:
        rows.append(("crazyflow, same run", r["peer"].get("error", "not measured"), "closed loop ≥ 2 × crazyflow"))
    for entry in r.get("implicit_batch", []):
        ratio, how = _implicit_ratio(r, entry)
        rows.append((f"closed loop, implicit ARPTNSMC, {entry['n']} drones (same horizon)",
                     f"{rate(entry['drone_steps_per_s'])} drone-steps/s ({ratio:.3f} of explicit)",
                     f"≥ 0.5 of explicit{how}: {verdict(ratio, 0.5)}"))
    for entry in r.get("rotor_batch", []):
        rows.append((f"rotor plant, cascade ARPTNSMC, {entry['n']} drones (dt = 2 ms)",
                     rate(entry["drone_steps_per_s"]) + " drone-steps/s",
                     f"≥ 1 M: {verdict(entry['drone_steps_per_s'], 1e6)}"))
    if "env_steps_per_s" in r:
        rows.append(("one `gym.make(\"QuadTrackingResidual-v0\")` env", rate(r["env_steps_per_s"]) + " steps/s",
                     f"≥ 60,000: {verdict(r['env_steps_per_s'], 6e4)}"))
    vector = by_n(r.get("vector_env", []))
    if vector:
        share, where = _vector_share(r)
        rows.append(("vector env, " + " / ".join(str(n) for n in vector) + " drones",
                     " / ".join(rate(v) for v in vector.values()) + " drone-steps/s",
                     f"≥ 0.7 × closed loop at 4096{where}: {share:.2f} ×, {verdict(share, 0.7)}"))
    rows.append(("peak memory (the whole bench run)", f"{r['peak_memory_mb']:.0f} MB", ""))
    load = f", load average {r['load_average']:.2f} at the end" if "load_average" in r else ""
    lines = [f"`quadtrack bench --save {path}` on {r.get('date', '?')}, {machine_label(r)}, "
             f"{r.get('cpus', '?')} CPUs, numba threads = {r.get('threads', '?')}{load}"
             + (" (quick)" if r.get("quick") else "") + ":", "",
             "| measurement | this run | target |", "| --- | --- | --- |"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines) + "\n"


def machines_table() -> str:
    """docs/PERFORMANCE.md's table of the bench runs on other machines (:data:`OTHER_BENCH_DATA`)
    beside the README's run: the figures its targets judge, in each (a generated doc block), then
    each other run's own table, its verdicts included."""
    from quad_env import docblocks

    runs = [docblocks.data(BENCH_DATA)] + [docblocks.data(path) for path in OTHER_BENCH_DATA]

    def figures(r):  # (the README's table's figures: _peer_ratio, _implicit_ratio, _vector_share)
        implicit = next((e for e in r.get("implicit_batch", []) if int(e["n"]) == 4096), None)
        batch = _by_n(r["batch"])
        closed = batch.get(4096, float("nan"))
        return [("closed loop, one drone [steps/s]", f"{r['single_drone_steps_per_s']:,.0f}"),
                ("closed loop, 4096 drones [drone-steps/s]", f"{closed / 1e6:.2f} M"),
                ("closed loop, 4096 / 1024 drones",
                 f"{closed / batch[1024]:.2f}" if batch.get(1024) else "–"),
                ("closed loop / crazyflow at 4096",
                 f"{_peer_ratio(r)[0]:.2f}" if r.get("peer", {}).get("batch") else "–"),
                ("implicit / explicit at 4096", f"{_implicit_ratio(r, implicit)[0]:.3f}" if implicit else "–"),
                ("one gym.make env [steps/s]", f"{r['env_steps_per_s']:,.0f}" if "env_steps_per_s" in r else "–"),
                ("vector env / closed loop at 4096", f"{_vector_share(r)[0]:.2f}" if r.get("vector_env") else "–")]

    heads = [f"{machine_label(r)}, {r.get('date', '?')}" for r in runs]
    heads[0] += " (the README's)"
    lines = ["| | " + " | ".join(heads) + " |", "| --- |" + " --- |" * len(runs)]
    columns = [figures(r) for r in runs]
    for i, (name, _) in enumerate(columns[0]):
        lines.append(f"| {name} | " + " | ".join(column[i][1] for column in columns) + " |")
    for path, r in zip(OTHER_BENCH_DATA, runs[1:]):
        lines += ["", f"The run on {machine_label(r)}, its verdicts included:", "", readme_table(path).rstrip("\n")]
    return "\n".join(lines) + "\n"


#: The JSON of ``python scripts/peer_comparison.py`` (docs/PERFORMANCE.md).
PEER_DATA = "docs/data/peer_comparison.json"


def peer_table() -> str:
    """docs/PERFORMANCE.md's side-by-side table, from :data:`PEER_DATA` (a generated doc block)."""
    from quad_env import docblocks

    r = docblocks.data(PEER_DATA)

    def cell(x):
        return "–" if x is None else (f"{x / 1e6:.2f} M" if x >= 1e6 else f"{x:,.0f}")

    lines = [f"`python scripts/peer_comparison.py --peer-python PYTHON` on {r['date']}, {machine_label(r)}, "
             f"{r['cpus']} CPUs; peer: {r['peer']}. Drone-steps per second:", "",
             "| N | quadtrack closed loop | quadtrack vector env | crazyflow | closed loop / crazyflow "
             "| vector env / closed loop |", "| --- | --- | --- | --- | --- | --- |"]
    for row in r["rows"]:
        peer = row.get("crazyflow")
        ratio = f"{row['closed_loop'] / peer:.2f}" if peer else "–"
        # the paired ratio of the vector env's alternating runs (runs saved before it: the rows' rates)
        share = row.get("vector_share", row["vector_env"] / row["closed_loop"] if row.get("vector_env") else None)
        share = "–" if share is None else f"{share:.2f}"
        lines.append(f"| {row['n']} | {cell(row['closed_loop'])} | {cell(row.get('vector_env'))} | {cell(peer)} "
                     f"| {ratio} | {share} |")
    here = next((x.get("crazyflow") for x in r["rows"] if x["n"] == 4096), None)
    bench = docblocks.data(BENCH_DATA)
    there = next((x["drone_steps_per_s"] for x in bench.get("peer", {}).get("batch", []) if x["n"] == 4096), None)
    if here and there:
        lines += ["", f"crazyflow's rate at 4096 drones in this run: {cell(here)}; in the README's `quadtrack bench` "
                  f"run ({bench['date']}): {cell(there)}. Its rate moves with the machine's load more than "
                  "quadtrack's, so a ratio from a run where it ran slower overstates the lead."]
    return "\n".join(lines) + "\n"


#: The JSON of ``python scripts/env_cost.py`` (docs/PERFORMANCE.md).
ENV_COST_DATA = "docs/data/env_cost.json"


def env_cost_table() -> str:
    """docs/PERFORMANCE.md's vector env against the closed loop by threads and drones, from
    :data:`ENV_COST_DATA` (a generated doc block)."""
    from quad_env import docblocks

    r = docblocks.data(ENV_COST_DATA)
    lines = [f"`python scripts/env_cost.py` on {r['date']}, {machine_label(r)}, {r['cpus']} CPUs (median of "
             f"{r['repeats']} interleaved runs). Drone-steps per second:", "",
             "| threads | N | plan, block | closed loop | env kernel | vector env | kernel / closed loop "
             "| vector env / closed loop |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for row in r["rows"]:
        closed = row["closed_loop"]
        plan = f"{row['plan']}, " if "plan" in row else ""  # (DroneBatch.plan; runs before 2026-12-24 have none)
        lines.append(f"| {row['threads']} | {row['n']} | {plan}{row['block']} | {closed / 1e6:.3f} M "
                     f"| {row['env_kernel'] / 1e6:.3f} M | {row['vector_env'] / 1e6:.3f} M "
                     f"| {row['env_kernel'] / closed:.2f} | {row['vector_env'] / closed:.2f} |")
    text = "\n".join(lines) + "\n\n" + env_cost_verdict(r["rows"]) + "\n"
    if r.get("plans"):
        text += "\n" + env_plan_table(r["plans"], r["repeats"]) + "\n"
    if "phases" in r:
        text += "\n" + env_phase_table(r["phases"], r["rows"]) + "\n"
    if "kernel_by_n" in r:
        text += "\n" + env_kernel_by_n_table(r["kernel_by_n"], r["repeats"]) + "\n"
    return text


#: The change of the environment kernel's cost per drone-step, from a batch whose records fit in
#: L2 to the judged 4096 drones, within which :func:`env_kernel_by_n_table` calls the cost flat.
CACHE_FLAT = 0.10

#: The batch size that ``quadtrack bench`` judges the vector env at.
JUDGED_N = 4096


def _bytes(value: float) -> str:
    return f"{value / (1 << 20):.1f} MB" if value >= 1 << 20 else f"{value / (1 << 10):.0f} KB"


def env_kernel_by_n_table(by_n: dict, repeats: int) -> str:
    """The environment kernel alone on one thread by N, with the bytes of the drones' records
    against the caches and one sentence on whether its cost grows once they leave L2
    (``kernel_by_n`` of :data:`ENV_COST_DATA`; :data:`CACHE_FLAT`)."""
    rows, l2, l3 = by_n["rows"], by_n.get("l2_bytes"), by_n.get("l3_bytes")
    caches = ", ".join(f"{name} {_bytes(size)}{where}" for name, size, where in
                       (("L2", l2, " per core"), ("L3", l3, " (CPU 0's)")) if size)
    lines = [f"The environment kernel alone (`DroneBatch.step`) on one thread by N: zero residual, from step "
             f"{by_n['start_step']} of an episode, the N in turn in each of {repeats} rounds (the median); the "
             "drones' records are what a step-wise environment brings through the caches at every step "
             "(state, measurement, the expert's state, the plant, outputs, actions)"
             + (f"; this machine's caches: {caches}:" if caches else ":"),
             "", "| N | the drones' records | ns per drone-step |", "| --- | --- | --- |"]
    for row in rows:
        total = row["n"] * row["record_bytes_per_drone"]
        lines.append(f"| {row['n']} | {_bytes(total)} ({row['record_bytes_per_drone']:,.0f} B per drone) "
                     f"| {row['ns_per_drone_step']:.0f} |")
    sentence = env_kernel_cache_verdict(rows, l2)
    return "\n".join(lines) + ("\n\n" + sentence if sentence else "")


def env_kernel_cache_verdict(rows: list, l2: int | None) -> str:
    """One sentence on :func:`env_kernel_by_n_table`'s rows: the cost per drone-step at
    :data:`JUDGED_N` against the largest N whose records fit in ``l2`` bytes, the median of the
    rounds' paired ratios ("" where no row fits, or no row is at JUDGED_N)."""
    judged = next((row for row in rows if row["n"] == JUDGED_N), None)
    fits = [row for row in rows if l2 and row["n"] * row["record_bytes_per_drone"] <= l2]
    if judged is None or not fits:
        return ""
    small = max(fits, key=lambda row: row["n"])
    change = paired_ratio(judged["rounds"], small["rounds"]) - 1.0  # the median of the rounds' paired ratios
    head = (f"From N = {small['n']}, whose records ({_bytes(small['n'] * small['record_bytes_per_drone'])}) fit in "
            f"one core's L2, to the judged N = {JUDGED_N} "
            f"({_bytes(judged['n'] * judged['record_bytes_per_drone'])}) the kernel's cost per drone-step ")
    if abs(change) <= CACHE_FLAT:
        return (head + f"changes by {change:+.0%} (within ±{CACHE_FLAT:.0%}): at the judged size most of what the "
                "kernel costs is its own work, not bringing the drones' records through the caches.")
    if change > 0:
        return head + f"rises by {change:+.0%}: that much of it is bringing the drones' records through the caches."
    return head + f"falls by {change:.0%}: the small batch's fixed costs per call, not the caches, weigh more there."


def env_plan_table(plans: list, repeats: int) -> str:
    """The vector env by plan of its batch (``plans`` of :data:`ENV_COST_DATA`: one thread, all
    threads, and the plan the batch chose by itself; :attr:`quad_env.envs.batch.DroneBatch.plan`)."""
    pool = all("pool" in entry for entry in plans)
    lines = [f"The vector env by the plan of its batch (`DroneBatch.plan`; zero residual, runs from a reset "
             f"alternating the plans, the median of {repeats} rounds). Drone-steps per second:", "",
             "| N | serial: the calling thread | parallel: all threads | faster | the batch chose |"
             + (" parallel, through a thread pool at every call | helpers / pool (paired) |" if pool else ""),
             "| --- | --- | --- | --- | --- |" + (" --- | --- |" if pool else "")]
    for entry in plans:
        serial, parallel = entry["serial"], entry["parallel"]
        faster = "serial" if serial >= parallel else "parallel"
        lines.append(f"| {entry['n']} | {serial / 1e6:.3f} M | {parallel / 1e6:.3f} M | {faster}, "
                     f"{max(serial, parallel) / min(serial, parallel):.2f} x | {entry['chosen']} |"
                     + (f" {entry['pool'] / 1e6:.3f} M | {entry['pool_ratio']:.2f} x |" if pool else ""))
    if pool:
        lines += ["", "The parallel plan hands its blocks to helper threads that serve successive calls from "
                  "inside the kernel (`DroneBatch.handoff = \"served\"`, `quad_env.parallel.ServedBlocks`); "
                  "the pool column is the hand-off before 2026-12-24, each call submitted to a thread pool "
                  "(`\"pool\"`), its runs alternating with the served ones."]
    return "\n".join(lines)


#: The phases of :data:`ENV_COST_DATA`'s breakdown (the loops of scripts/env_cost.py), in the
#: order of a step, and what each is.
ENV_PHASES = {
    "commands": "the expert's u copied out (info[\"expert_control\"]), the residual's commanded acceleration and u",
    "delay": "the action-delay buffer",
    "disturbance": "the disturbance of the period",
    "plant": "the plant (RK4)",
    "after_plant": "divergence, safe box, reward terms",
    "measure": "the measurement",
    "expert": "the expert's next command (its reference rows included; for a reset drone, its u copied out)",
    "observe": "the observation, penalty and flags",
}


def env_phase_table(phases: dict, rows: list) -> str:
    """The env kernel's cost by phase on one hot block against the closed loop's per drone-step
    (``phases`` of :data:`ENV_COST_DATA`; the closed loop from its 1-thread row of the phases' N,
    else of the smallest N)."""
    ns = phases["ns_per_drone_step"]
    one = [row for row in rows if row["threads"] == 1]
    one = [row for row in one if row["n"] == phases["n"]] or one  # the same N as the phases, where measured
    closed = 1e9 / min(one, key=lambda row: row["n"])["closed_loop"] if one else None
    if phases.get("method") == "cycle counter within steps":
        head = (f"The environment kernel by phase, within real steps: a vector env of {phases['n']} drones "
                f"(blocks of {phases['block']}), zero residual, {phases['steps']} steps from a reset on one "
                "thread, the time-stamp counter read between the phases of env_blocks; ns per drone-step:")
    else:
        head = (f"The environment kernel by phase: each phase called alone on one block of {phases['block']} "
                f"drones (a vector env of {phases['n']} after 20 steps, one thread), which stays in the cache; "
                "ns per drone-step:")
    lines = [head, "", "| phase | ns per drone-step |", "| --- | --- |"]
    for name, what in ENV_PHASES.items():
        if name in ns:
            lines.append(f"| {what} | {ns[name]:.1f} |")
    parts = sum(v for k, v in ns.items() if k in ENV_PHASES)
    what = "the whole step** (wall time" if phases.get("method") else "the whole block** (one block of env_blocks"
    lines.append(f"| **{what}; the phases sum to {parts:.0f}) | **{ns['block']:.1f}** |")
    if closed is not None:
        lines.append(f"| the closed loop, for comparison (1 thread, {min(one, key=lambda r: r['n'])['n']} drones, "
                     f"its blocks in the cache over the horizon) | {closed:.1f} |")
    return "\n".join(lines)


#: The vector env's share of the closed loop's rate that issue 13 asks for.
VECTOR_ENV_TARGET = 0.7


def env_cost_verdict(rows: list) -> str:
    """One line on the env kernel alone against :data:`VECTOR_ENV_TARGET` (rows of
    :data:`ENV_COST_DATA`), judged in the benchmark's configuration: the row of the most threads
    among the largest N (``quadtrack bench`` times the vector env at 4096 drones on every thread)."""
    shares = [row["env_kernel"] / row["closed_loop"] for row in rows]
    bench = max(range(len(rows)), key=lambda i: (rows[i].get("n", 0), rows[i].get("threads", 0)))
    judged = shares[bench]
    where = "below" if judged < VECTOR_ENV_TARGET else "at or above"
    config = (f" ({rows[bench]['threads']} threads, {rows[bench]['n']} drones)"
              if "threads" in rows[bench] and "n" in rows[bench] else "")
    low, high = f"{min(shares):.2f}", f"{max(shares):.2f}"
    spread = low if low == high else f"{low}-{high}"
    return (f"The environment kernel alone reaches {spread} of the closed loop's rate, "
            f"{judged:.2f} in the benchmark's configuration{config}: "
            f"{where} the {VECTOR_ENV_TARGET} that the whole vector env is to reach.")


#: The JSON of ``python scripts/operation_count.py`` (docs/PERFORMANCE.md).
OPERATION_DATA = "docs/data/operation_count.json"


def operation_table() -> str:
    """docs/PERFORMANCE.md's cost of a drone-step against the machine's peak, from
    :data:`OPERATION_DATA` and the closed loop's rate at 4096 drones in :data:`PEER_DATA`."""
    from quad_env import docblocks

    r = docblocks.data(OPERATION_DATA)
    peer = docblocks.data(PEER_DATA)
    blocks = r["blocks"]
    lines = [f"`python scripts/operation_count.py` on {r['date']}, {machine_label(r)}: floating-point operations "
             "(an FMA counts two) per call of each block, counted in its machine code, and per drone-step:", "",
             "| part | block | flops per call | calls per drone-step | flops per drone-step |",
             "| --- | --- | --- | --- | --- |"]
    for part, block, calls in r["calls"]:
        flops = blocks[block]["flops"]
        lines.append(f"| {part} | `{block}` | {flops:.0f} | {calls} | {calls * flops:,.0f} |")
    lines.append(f"| plant RK4 (5) | stage states and update | – | 1 | {r['rk4_update_flops']:,.0f} |")
    lines.append(f"| **total** (the general paths; a lower bound) | | | | **{r['flops_per_drone_step']:,.0f}** |")
    lines += ["", "| part | flops per drone-step | share |", "| --- | --- | --- |"]
    for part, flops in r["parts"].items():
        lines.append(f"| {part} | {flops:,.0f} | {flops / r['flops_per_drone_step']:.0%} |")
    limit = r["limit_drone_steps_per_s"]
    lines += ["", f"Transcendental kernels, flops per call: exp {blocks['fast_exp']['flops']:.0f}, "
              f"log {blocks['fast_log']['flops']:.0f}, asin {blocks['fast_asin']['flops']:.0f}, "
              f"cos {blocks['fast_cos']['flops']:.0f}.", "",
              f"Peak: {r['cores']} cores x {r['lanes']} lanes x {r['fma_pipes']} FMA pipes x 2 flops x "
              f"{r['clock_hz_estimate'] / 1e9:.2f} GHz (estimated) = {r['peak_flops'] / 1e9:.0f} GFlop/s, so at "
              f"most {limit / 1e6:.1f} M drone-steps/s."]
    row = next((x for x in peer["rows"] if x["n"] == 4096), None)
    if row is not None:
        share = row["closed_loop"] / limit
        lines.append(f"The closed loop at 4096 drones ran at {row['closed_loop'] / 1e6:.2f} M drone-steps/s "
                     f"({peer['date']}), {share:.0%} of that limit, "
                     f"{row['closed_loop'] * r['flops_per_drone_step'] / 1e9:.0f} GFlop/s counted on the general paths"
                     " (a block near the surface takes cheaper ones, below)"
                     + (f"; crazyflow at {row['crazyflow'] / 1e6:.2f} M." if row.get("crazyflow") else "."))
    return "\n".join(lines) + "\n"


def peak_memory_mb() -> float:
    """Peak resident set size of this process [MiB] (``resource.getrusage``)."""
    import resource

    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    # Linux reports KiB, macOS bytes.
    return float(rss) / (1024.0 * 1024.0 if sys.platform == "darwin" else 1024.0)


def initial_states(n: int, seed: int = 0, spread: float = 0.05) -> np.ndarray:
    """(n, 12) interleaved initial states: the paper's butterfly state plus seeded noise."""
    from quad_env.references import make_reference

    base = make_reference("butterfly").paper_initial_state()
    rng = np.random.default_rng(seed)
    x0 = np.tile(base, (n, 1))
    if n > 1:
        x0 = x0 + spread * rng.standard_normal(x0.shape)
    return x0


def _timed_run(controller, x0, duration: float, record_every: int, dt: float = DT) -> float:
    from quad_env.simulator import simulate

    start = time.perf_counter()
    result = simulate(controller, "butterfly", None, x0=x0, duration=duration, dt=dt,
                      record_every=record_every)
    wall = time.perf_counter() - start
    if np.any(result.status != "ok"):
        raise RuntimeError("benchmark run diverged; the loop is broken")
    return wall


def measure(n: int, *, record_every: int = 0, target_seconds: float = 1.0, repeats: int = 5, seed: int = 0,
            discretization: str = "explicit", steps: int | None = None, rotors: bool = False) -> tuple[float, int]:
    """(median drone-steps per second, control steps per run) of the benchmark loop for a
    batch of ``n`` drones.

    Parameters
    ----------
    n : int
        Number of drones.
    record_every : int
        Passed to ``simulate`` (0: no records, 1: every step).
    target_seconds : float
        Approximate wall time of one measured run (sets the horizon unless ``steps`` is given).
    repeats : int
        Number of measured runs (the median is returned).
    discretization : str
        Of the ARPTNSMC controller (``"explicit"`` or ``"implicit"``).
    steps : int or None
        A fixed horizon in control steps (to compare two loops over the same run).
    rotors : bool
        The rotor plant's loop (``rotor_batch`` of the module docstring) instead of the paper's.
    """
    from controllers import ARPTNSMC

    x0 = initial_states(n, seed)
    dt = DT
    if rotors:
        from controllers.registry import make_controller
        from quad_env.rotors import make_vehicle

        controller = make_controller("arptnsmc", dynamics="rotors", vehicle=make_vehicle("crazyflie"),
                                     discretization=discretization)
        x0[:, 6] = x0[:, 8] = 0.0  # level attitude (interleaved phi, theta)
        dt = ROTOR_DT
    else:
        controller = ARPTNSMC(discretization=discretization)
    _timed_run(controller, x0, 20 * dt, record_every, dt)  # JIT compile / cache load, threads up
    if steps is None:
        probe = max(50 * dt, min(2.0, 2e5 / n * dt))
        rate = n * round(probe / dt) / _timed_run(controller, x0, probe, record_every, dt)
        steps = int(np.clip(target_seconds * rate / n, 100, 5_000_000))
    duration = steps * dt
    times = [_timed_run(controller, x0, duration, record_every, dt) for _ in range(repeats)]
    return n * steps / statistics.median(times), steps


def drone_steps_per_second(n: int, **kwargs) -> float:
    """Median drone-steps per second of the benchmark loop for ``n`` drones (:func:`measure`)."""
    return measure(n, **kwargs)[0]


def run_benchmarks(quick: bool = False, batch_sizes=DEFAULT_BATCH_SIZES,
                   rotor_batch_sizes=DEFAULT_ROTOR_BATCH_SIZES, peer=None) -> dict:
    """All closed-loop measurements as the JSON-ready dict of ``quadtrack bench --json``.

    ``quick`` shortens every measurement (about 0.25 s, 3 repeats) for smoke tests; the
    full run (about 1 s, 5 repeats each) takes roughly half a minute. ``peer`` (a function of
    N giving the peer's drone-steps per second, or None where it did not run) is measured
    right after the closed loop at each batch size, so that the two figures of a ratio are
    taken within seconds of each other on a machine whose load changes by the minute; its
    rates are under ``"peer_batch"``. With a peer (and not ``quick``) each batch size runs
    :data:`PEER_ROUNDS` rounds of the two in turn: the batch's rate is the median of the
    closed loop's rounds (``"rounds"``), the peer's the median of its own, and the entry's
    ``"ratio"`` the median of the rounds' paired ratios (closed loop / peer), which a moment
    of load that hits one round does not decide.
    """
    import numba

    target, repeats = (0.25, 3) if quick else (1.0, 5)
    single = drone_steps_per_second(1, target_seconds=target, repeats=repeats)
    single_recorded = drone_steps_per_second(1, record_every=1, target_seconds=target, repeats=repeats)
    batch, horizon, peer_batch = [], {}, []
    rounds = PEER_ROUNDS if peer is not None and not quick else 1
    for n in batch_sizes:
        ours, theirs = [], []
        for _ in range(rounds):  # (the first round calibrates the horizon, the others run it too)
            rate, horizon[int(n)] = measure(int(n), target_seconds=target, repeats=repeats,
                                            steps=horizon.get(int(n)))
            ours.append(rate)
            if peer is not None:
                theirs.append(peer(int(n)))
        batch.append({"n": int(n), "drone_steps_per_s": statistics.median(ours),
                      **({"rounds": ours} if rounds > 1 else {})})
        if peer is not None:
            entry = {"n": int(n), "drone_steps_per_s": None if None in theirs else statistics.median(theirs)}
            if rounds > 1 and None not in theirs:
                entry["rounds"] = theirs
                entry["ratio"] = paired_ratio(ours, theirs)
            peer_batch.append(entry)
    implicit = []
    for n in IMPLICIT_BATCH_SIZES:  # in rounds alternating with the explicit loop over the same horizon
        ours_implicit, ours_explicit = [], []
        for _ in range(1 if quick else IMPLICIT_ROUNDS):
            ours_explicit.append(measure(int(n), repeats=repeats, steps=horizon.get(int(n)), target_seconds=target)[0])
            ours_implicit.append(measure(int(n), repeats=repeats, discretization="implicit",
                                         steps=horizon.get(int(n)), target_seconds=target)[0])
        implicit.append({"n": int(n), "drone_steps_per_s": statistics.median(ours_implicit),
                         "rounds": ours_implicit, "explicit_rounds": ours_explicit,
                         "ratio": paired_ratio(ours_implicit, ours_explicit)})
    rotor_batch = [{"n": int(n), "drone_steps_per_s": drone_steps_per_second(int(n), target_seconds=target,
                                                                              repeats=repeats, rotors=True)}
                   for n in rotor_batch_sizes]
    return {
        "single_drone_steps_per_s": single,
        "single_drone_recorded_steps_per_s": single_recorded,
        "batch": batch,
        "implicit_batch": implicit,
        "rotor_batch": rotor_batch,
        "threads": int(numba.get_num_threads()),
        "loop": "ARPTNSMC + RK4 (1 substep), butterfly, delta = 0, dt = 1 ms",
        "quick": bool(quick),
        "peak_memory_mb": peak_memory_mb(),
        **({"peer_batch": peer_batch} if peer is not None else {}),
    }
