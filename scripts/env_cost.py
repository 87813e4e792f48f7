"""Where the vector env loses speed against the closed loop: by thread count and batch size.

    python scripts/env_cost.py [--out docs/data/env_cost.json] [--repeats 5]

For each configuration (threads, N drones) it measures, interleaved in one process so that the
machine's noise hits all three alike, the drone-steps per second of

* the closed loop (``quadtrack bench``'s: ARPTNSMC + RK4, :func:`quad_env.simulator.simulate`,
  300 steps from a fresh start);
* the environment kernel alone (``DroneBatch.step``: :func:`quad_env.envs.kernels.env_blocks`
  over the batch's blocks on its threads, without the vector env's Python part);
* the vector env's ``step`` (``gym.make_vec("QuadTrackingResidual-v0", ...,
  vectorization_mode="vector_entry_point")``, zero residual, 50 steps from a reset),

each the median of ``--repeats`` runs; then the vector env at a few N by each plan of its batch
(``DroneBatch.plan``: one thread, or all threads; the latter also through a thread pool,
``DroneBatch.handoff``) and the plan the batch chose by itself (:func:`plans`); then the cost
of each phase of the environment kernel (:func:`quad_env.envs.kernels.env_blocks`) within real
steps of 4096 drones on one thread, by the processor's time-stamp counter read between the
phases (:func:`phase_profile`), beside the closed loop's cost per drone-step at (1 thread,
4096 drones); then the environment kernel alone on one thread at N from 256 (its drones' records
within one core's L2 cache) to 16384, beside the bytes of those records (:func:`kernel_by_n`).
It writes the JSON that
docs/PERFORMANCE.md's "env-cost" block is rendered from (``python scripts/update_docs.py``). The closed loop runs a
block of drones over the whole horizon, so the block's state stays in the cache; a step-wise
environment has to bring every drone's state through the cache at every step, and its
threads meet once per step.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import warnings
from pathlib import Path

import numba
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CONFIGS = ((1, 128), (1, 4096), (2, 4096))  # (threads, drones)
CLOSED_STEPS = 300
ENV_STEPS = 50
PLAN_SIZES = (64, 256, 1024, 4096)  # drones of plans()
BY_N_SIZES = (256, 1024, 4096, 16384)  # drones of kernel_by_n()
BY_N_START = 30       # steps from a reset before kernel_by_n() times (past the first steps' transient)
BY_N_DRONE_STEPS = 1_600_000  # drone-steps per timed run of kernel_by_n(), in episodes of at most BY_N_MAX_STEPS
BY_N_MAX_STEPS = 800


def measure(threads: int, n: int, repeats: int) -> dict:
    import gymnasium as gym

    import quad_env  # noqa: F401
    from controllers import ARPTNSMC
    from quad_env.benchmark import DT, _timed_run, initial_states
    from quad_env.envs.batch import PLAN_CALLS

    numba.set_num_threads(threads)
    controller = ARPTNSMC()
    x0 = initial_states(n, 0)
    _timed_run(controller, x0, 20 * DT, 0)  # warm-up (compiles or loads)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        envs = gym.make_vec("QuadTrackingResidual-v0", num_envs=n, vectorization_mode="vector_entry_point")
    actions = np.zeros((n, 6), dtype=np.float32)
    raw = envs.unwrapped
    batch = raw.batch
    envs.reset(seed=0)
    for _ in range(PLAN_CALLS):  # (and the batch times its plans: DroneBatch.plan)
        envs.step(actions)
    rates = {"closed_loop": [], "env_kernel": [], "vector_env": []}
    for r in range(repeats):
        rates["closed_loop"].append(n * CLOSED_STEPS / _timed_run(controller, x0, CLOSED_STEPS * DT, 0))
        envs.reset(seed=r)
        start = time.perf_counter()
        for _ in range(ENV_STEPS):
            batch.step(raw._action)  # the kernel call of a vector env step, without its Python part
        rates["env_kernel"].append(n * ENV_STEPS / (time.perf_counter() - start))
        envs.reset(seed=r)
        start = time.perf_counter()
        for _ in range(ENV_STEPS):
            envs.step(actions)
        rates["vector_env"].append(n * ENV_STEPS / (time.perf_counter() - start))
    envs.close()
    plan = batch.plan or "serial"  # (None: one thread, nothing to time)
    block = batch.parallel_block(threads) if plan == "parallel" else batch.block
    row = {"threads": threads, "n": n, "block": int(block), "plan": plan}
    row.update({k: statistics.median(v) for k, v in rates.items()})
    return row


def plans(n: int, repeats: int) -> dict:
    """Drone-steps per second of the vector env (``QuadTrackingResidual-v0``, zero residual) of
    ``n`` drones by each plan of its batch (``DroneBatch.plan`` set to ``"serial"``, then
    ``"parallel"``, in turn; runs of about a third of a second from a reset), the median of
    ``repeats`` rounds each, and the plan the batch chose by itself over its first calls; with
    the parallel plan's runs alternate runs of it handing its blocks to a thread pool at every
    call (``DroneBatch.handoff = "pool"``, the hand-off before 2026-12-24), and ``"pool_ratio"``
    is the median of the rounds' paired ratios (served helpers / pool)."""
    import gymnasium as gym

    import quad_env  # noqa: F401
    from quad_env.envs.batch import PLAN_CALLS, PLANS

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        envs = gym.make_vec("QuadTrackingResidual-v0", num_envs=n, vectorization_mode="vector_entry_point")
    actions = np.zeros((n, 6), dtype=np.float32)
    batch = envs.unwrapped.batch
    envs.reset(seed=0)
    for _ in range(PLAN_CALLS):
        envs.step(actions)
    chosen = batch.plan
    steps = max(ENV_STEPS, 300_000 // n)
    runs = (*PLANS, "pool")
    rates = {name: [] for name in runs}
    for r in range(repeats):
        for name in runs:
            batch.plan = "parallel" if name == "pool" else name
            batch.handoff = "pool" if name == "pool" else "served"
            envs.reset(seed=r)
            start = time.perf_counter()
            for _ in range(steps):
                envs.step(actions)
            rates[name].append(n * steps / (time.perf_counter() - start))
    envs.close()
    pool_ratio = statistics.median(p / q for p, q in zip(rates["parallel"], rates["pool"]))
    return {"n": n, "steps": steps, "chosen": chosen, **{name: statistics.median(v) for name, v in rates.items()},
            "pool_ratio": pool_ratio}


def record_bytes(record) -> int:
    """Bytes of the arrays of a record (a NamedTuple of arrays and records, nested)."""
    from quad_env.lanes import record_arrays

    return sum(int(a.nbytes) for a in record_arrays(record))


def cache_bytes(level: int) -> int | None:
    """The size of this machine's level-``level`` data or unified cache of CPU 0 in bytes
    (from /sys/devices/system/cpu; None where it does not say)."""
    base = Path("/sys/devices/system/cpu/cpu0/cache")
    for index in sorted(base.glob("index*")):
        try:
            if int((index / "level").read_text()) != level or (index / "type").read_text().strip() == "Instruction":
                continue
            size = (index / "size").read_text().strip()
        except (OSError, ValueError):
            continue
        units = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30}
        return int(size[:-1]) * units[size[-1]] if size[-1] in units else int(size)
    return None


def kernel_by_n(repeats: int) -> dict:
    """The environment kernel alone (``DroneBatch.step``) on one thread at each N of
    :data:`BY_N_SIZES`: ns per drone-step from step :data:`BY_N_START` of an episode on, runs of
    about :data:`BY_N_DRONE_STEPS` drone-steps (a small batch's over several episodes, only their
    steps timed), the N in turn (forth, then back) in each of ``repeats`` rounds (the median),
    with the bytes of the drones' records per drone (state, measurement, the expert's state, the
    plant's parameters, outputs and actions: what a step-wise environment brings through the
    caches at every step; the thread's scratch, one block wide, is not counted) and the sizes of
    this machine's L2 and L3 caches. If the caches were what the kernel pays for,
    its cost per drone-step would grow once the records no longer fit in L2."""
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        return _kernel_by_n(repeats)
    finally:
        numba.set_num_threads(threads)


def _kernel_by_n(repeats: int) -> dict:
    import gymnasium as gym

    import quad_env  # noqa: F401

    batches = {}
    for n in BY_N_SIZES:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            envs = gym.make_vec("QuadTrackingResidual-v0", num_envs=n, vectorization_mode="vector_entry_point")
        envs.reset(seed=0)
        raw = envs.unwrapped
        batch = raw.batch
        batch.step(raw._action)  # (compiles or loads)
        size = sum(record_bytes(r) for r in (batch.lanes, batch.outputs, batch.expert_state)) + batch.actions.nbytes
        batches[n] = (envs, raw, batch, size)
    ns: dict = {n: [] for n in BY_N_SIZES}
    for r in range(repeats):
        order = list(batches.items())
        for n, (envs, raw, batch, _) in order if r % 2 == 0 else order[::-1]:  # (the order turns each round)
            steps = max(10, min(BY_N_MAX_STEPS, BY_N_DRONE_STEPS // n))
            episodes = max(1, -(-BY_N_DRONE_STEPS // (n * steps)))  # (a small batch: several episodes)
            wall = 0.0
            for episode in range(episodes):
                envs.reset(seed=r * episodes + episode)
                for _ in range(BY_N_START):
                    batch.step(raw._action)
                start = time.perf_counter()
                for _ in range(steps):
                    batch.step(raw._action)
                wall += time.perf_counter() - start
            ns[n].append(wall * 1e9 / (n * steps * episodes))
    rows = [{"n": n, "record_bytes_per_drone": batches[n][3] / n, "ns_per_drone_step": statistics.median(v),
             "rounds": v} for n, v in ns.items()]
    for envs, *_ in batches.values():
        envs.close()
    return {"rows": rows, "start_step": BY_N_START, "l2_bytes": cache_bytes(2), "l3_bytes": cache_bytes(3)}


def phase_profile(repeats: int, n: int = 4096, steps: int = 200) -> dict:
    """ns per drone-step of each phase of the environment kernel within real steps: a vector env of
    ``n`` drones, zero residual, ``steps`` steps from a reset on one thread, run through
    :func:`quad_env.envs.kernels.env_blocks` (the environment kernel, with the time-stamp
    counter read between the phases of :data:`~quad_env.envs.kernels.CLOCK_PHASES`); the run
    with the least wall time of ``repeats``. The counter's cycles are turned into ns by the
    run's total count over its wall time."""
    import gymnasium as gym

    import quad_env  # noqa: F401
    from quad_env.envs.kernels import CLOCK_PHASES, env_blocks

    numba.set_num_threads(1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        envs = gym.make_vec("QuadTrackingResidual-v0", num_envs=n, vectorization_mode="vector_entry_point")
    batch = envs.unwrapped.batch
    data = batch.thread_data(1)[0]
    reset, active, action = np.zeros(n, dtype=np.bool_), np.ones(n, dtype=np.bool_), np.zeros((n, 6))
    clock = np.zeros(len(CLOCK_PHASES) + 1, dtype=np.uint64)  # (the last slot: the last reading)
    counter = np.array([0, batch.n_blocks], dtype=np.int64)
    envs.reset(seed=0)
    env_blocks(counter, batch.block, reset, active, action, clock, data, 0)  # compile
    best = None
    for r in range(repeats):
        envs.reset(seed=r)
        clock[:] = 0
        start = time.perf_counter()
        for _ in range(steps):
            counter[0] = 0
            env_blocks(counter, batch.block, reset, active, action, clock, data, 0)
        wall = time.perf_counter() - start
        if best is None or wall < best[0]:
            best = (wall, clock[:-1].astype(np.float64))
    envs.close()
    wall, cycles = best
    ns_per_cycle = wall * 1e9 / cycles.sum()
    per = {name: float(c * ns_per_cycle / (steps * n)) for name, c in zip(CLOCK_PHASES, cycles)}
    per["block"] = wall * 1e9 / (steps * n)
    return {"n": n, "block": int(batch.block), "steps": steps, "method": "cycle counter within steps",
            "ns_per_drone_step": per}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "docs" / "data" / "env_cost.json"))
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    if args.repeats < 1:
        print("env_cost.py: --repeats must be at least 1", file=sys.stderr)
        return 2
    from quad_env.benchmark import machine_facts

    available = numba.config.NUMBA_NUM_THREADS
    rows = [measure(threads, n, args.repeats) for threads, n in CONFIGS if threads <= available]
    numba.set_num_threads(available)
    by_plan = [plans(n, args.repeats) for n in PLAN_SIZES] if available >= 2 else []
    phases = phase_profile(args.repeats)
    by_n = kernel_by_n(args.repeats)
    out = {**machine_facts(), "repeats": args.repeats, "closed_loop_steps": CLOSED_STEPS,
           "env_steps": ENV_STEPS, "rows": rows, "plans": by_plan, "phases": phases, "kernel_by_n": by_n}
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    for row in rows:
        print(f"{row['threads']} thread(s), {row['n']} drones: closed {row['closed_loop'] / 1e6:.3f} M, "
              f"kernel {row['env_kernel'] / 1e6:.3f} M ({row['env_kernel'] / row['closed_loop']:.2f}), "
              f"vector env {row['vector_env'] / 1e6:.3f} M ({row['vector_env'] / row['closed_loop']:.2f})")
    for entry in by_plan:
        print(f"vector env, {entry['n']} drones: serial {entry['serial'] / 1e6:.3f} M, parallel "
              f"{entry['parallel'] / 1e6:.3f} M drone-steps/s (through the pool {entry['pool'] / 1e6:.3f} M, "
              f"paired {entry['pool_ratio']:.2f} x); the batch chose {entry['chosen']}")
    for name, ns in phases["ns_per_drone_step"].items():
        print(f"  {name:15s} {ns:7.1f} ns per drone-step")
    for row in by_n["rows"]:
        print(f"env kernel, 1 thread, {row['n']} drones ({row['record_bytes_per_drone']:.0f} B of records per drone): "
              f"{row['ns_per_drone_step']:.0f} ns per drone-step")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
