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

each the median of ``--repeats`` runs; then the cost of each phase of the environment kernel
(:func:`quad_env.envs.kernels.env_block`) on one block of drones that stays in the cache, each
phase called alone in a compiled loop (:func:`phase_costs`), beside the closed loop's cost per
drone-step at (1 thread, 128 drones). It writes the JSON that docs/PERFORMANCE.md's "env-cost"
block is rendered from (``python scripts/update_docs.py``). The closed loop runs a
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


def measure(threads: int, n: int, repeats: int) -> dict:
    import gymnasium as gym

    import quad_env  # noqa: F401
    from controllers import ARPTNSMC
    from quad_env.benchmark import DT, _timed_run, initial_states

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
    row = {"threads": threads, "n": n, "block": int(batch.block)}
    row.update({k: statistics.median(v) for k, v in rates.items()})
    return row


def _phase_loops():
    """Compiled loops that run one phase R times on drones lo..hi, one per phase of
    :data:`quad_env.benchmark.ENV_PHASES` and one for the whole block (the step count put back
    where a phase advances it, so the reference table is read in range)."""
    from quad_env.envs import kernels as K
    from quad_env.plant import LaneDisturbance, advance

    jit = numba.njit

    @jit
    def put_back_steps(data, k0, lo, hi):
        for i in range(lo, hi):
            data.lanes.step[i] = k0[i]

    @jit
    def block(data, reset, active, action, lo, hi, repeats):
        k0 = data.lanes.step.copy()
        for _ in range(repeats):
            K.env_block(data, reset, active, action, lo, hi)
            put_back_steps(data, k0, lo, hi)

    @jit
    def commands(data, reset, active, action, lo, hi, repeats):
        for _ in range(repeats):
            K.command_phase(data, action, reset, active, lo, hi)

    @jit
    def delay(data, reset, active, action, lo, hi, repeats):
        for _ in range(repeats):
            K._delay_and_apply(data, reset, active, lo, hi)

    @jit
    def disturbance(data, reset, active, action, lo, hi, repeats):
        for _ in range(repeats):
            K._disturbances(data, data.scratch.stepped, lo, hi)

    @jit
    def plant(data, reset, active, action, lo, hi, repeats):
        cfg, lanes, scr = data.config, data.lanes, data.scratch
        x0 = lanes.x.copy()
        for _ in range(repeats):
            advance(lanes.plant, lanes.x, scr.command, scr.held, LaneDisturbance(scr.disturbance), cfg.n_sub,
                    cfg.h, scr.work, lo, hi)
            for j in range(x0.shape[0]):
                for i in range(lo, hi):
                    lanes.x[j, i] = x0[j, i]

    @jit
    def after_plant(data, reset, active, action, lo, hi, repeats):
        k0 = data.lanes.step.copy()
        for _ in range(repeats):
            K._after_plant(data, reset, active, lo, hi)
            put_back_steps(data, k0, lo, hi)

    @jit
    def measure(data, reset, active, action, lo, hi, repeats):
        for _ in range(repeats):
            K._measure(data, data.scratch.stepped, lo, hi)

    @jit
    def expert(data, reset, active, action, lo, hi, repeats):
        for _ in range(repeats):
            K.expert_phase(data, reset, active, lo, hi)

    @jit
    def reference_rows(data, reset, active, action, lo, hi, repeats):
        for _ in range(repeats):
            K._fill_reference(data, lo, hi)

    @jit
    def observe(data, reset, active, action, lo, hi, repeats):
        for _ in range(repeats):
            K._observe(data, reset, active, lo, hi)

    loops = dict(commands=commands, delay=delay, disturbance=disturbance, plant=plant, after_plant=after_plant,
                 measure=measure, expert=expert, reference_rows=reference_rows, observe=observe)
    return block, loops


def phase_costs(repeats: int, n: int = 128, calls: int = 2000) -> dict:
    """ns per drone-step of the whole env_block and of each phase (:data:`quad_env.benchmark.ENV_PHASES`) on the first
    block of a vector env of ``n`` drones after 20 steps, one thread, median of ``repeats``."""
    import gymnasium as gym

    import quad_env  # noqa: F401

    numba.set_num_threads(1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        envs = gym.make_vec("QuadTrackingResidual-v0", num_envs=n, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    zero = np.zeros((n, 6), dtype=np.float32)
    for _ in range(20):
        envs.step(zero)
    batch = envs.unwrapped.batch
    data = batch.thread_data(1)[0]
    hi = min(n, batch.block)
    reset, active, action = np.zeros(n, dtype=np.bool_), np.ones(n, dtype=np.bool_), np.zeros((n, 6))
    block, loops = _phase_loops()
    timed = {"block": block, **loops}
    for loop in timed.values():
        loop(data, reset, active, action, 0, hi, 2)  # compile
    samples = {name: [] for name in timed}
    for _ in range(repeats):
        for name, loop in timed.items():
            start = time.perf_counter()
            loop(data, reset, active, action, 0, hi, calls)
            samples[name].append((time.perf_counter() - start) / calls / hi * 1e9)
    envs.close()
    return {"n": n, "block": int(hi), "calls": calls, "ns_per_drone_step": {k: statistics.median(v)
                                                                            for k, v in samples.items()}}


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
    phases = phase_costs(args.repeats)
    out = {**machine_facts(), "repeats": args.repeats, "closed_loop_steps": CLOSED_STEPS,
           "env_steps": ENV_STEPS, "rows": rows, "phases": phases}
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    for row in rows:
        print(f"{row['threads']} thread(s), {row['n']} drones: closed {row['closed_loop'] / 1e6:.3f} M, "
              f"kernel {row['env_kernel'] / 1e6:.3f} M ({row['env_kernel'] / row['closed_loop']:.2f}), "
              f"vector env {row['vector_env'] / 1e6:.3f} M ({row['vector_env'] / row['closed_loop']:.2f})")
    for name, ns in phases["ns_per_drone_step"].items():
        print(f"  {name:15s} {ns:7.1f} ns per drone-step")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
