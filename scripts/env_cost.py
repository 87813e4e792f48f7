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
(:func:`quad_env.envs.kernels.env_block`) within real steps of 4096 drones on one thread, by the
processor's time-stamp counter read between the phases (:func:`phase_profile`), beside the
closed loop's cost per drone-step at (1 thread, 4096 drones). It writes the JSON that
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


def _profiled_blocks():
    """A compiled copy of :func:`quad_env.envs.kernels.env_blocks` (one thread) whose block runs
    the phases of :func:`quad_env.envs.kernels.env_block` in its order, the processor's
    time-stamp counter read between them and the counts summed per phase into ``acc``."""
    import llvmlite.ir as ir
    from numba import types
    from numba.extending import intrinsic

    from quad_env.envs import kernels as K
    from quad_env.lanes import lane_range, shifted
    from quad_env.model import SINGULAR_TOLERANCE
    from quad_env.parallel import claim_block
    from quad_env.plant import LaneDisturbance, advance

    @intrinsic
    def cycle_counter(typingctx):
        def codegen(context, builder, signature, args):
            fn = builder.module.declare_intrinsic("llvm.readcyclecounter", fnty=ir.FunctionType(ir.IntType(64), []))
            return builder.call(fn, [])
        return types.uint64(), codegen

    @numba.njit
    def block(data, reset, active, action, lo, hi, acc):
        cfg, lanes, out, scr = data.config, data.lanes, data.outputs, data.scratch
        t0 = cycle_counter()
        any_reset = False
        for b in range(*lane_range(lo, hi)):
            scr.bad[b] = False
            scr.expert_ran[b] = False
            if reset[b]:
                any_reset = True
                K._reset_lane(cfg, lanes, out, b)
        if any_reset:
            K._measure(data, reset, lo, hi)
        if cfg.residual:
            K._expert_control(lanes, out, reset, False, lo, hi)
        K.command_phase(data, action, reset, active, lo, hi)
        t1 = cycle_counter()
        K._delay_and_apply(data, reset, active, lo, hi)
        K.rate_phase(data, reset, active, lo, hi)
        for b in range(*lane_range(lo, hi)):
            scr.stepped[b] = K._stepped(reset, active, b)
            if not scr.stepped[b]:
                for j in range(6):
                    scr.command[j, b] = 0.0
        t2 = cycle_counter()
        K._disturbances(data, scr.stepped, lo, hi)
        t3 = cycle_counter()
        for j in range(lanes.x.shape[0]):
            for b in range(*lane_range(lo, hi)):
                scr.last[j, b] = lanes.x[j, b]
        advance(lanes.plant, lanes.x, scr.command, scr.held, LaneDisturbance(scr.disturbance), cfg.n_sub, cfg.h,
                scr.work, lo, hi)
        for j in range(lanes.x.shape[0]):
            for b in range(*lane_range(lo, hi)):
                if not scr.stepped[b]:
                    lanes.x[j, b] = scr.last[j, b]
        t4 = cycle_counter()
        K._after_plant(data, reset, active, lo, hi)
        t5 = cycle_counter()
        K._measure(data, scr.stepped, lo, hi)
        if not cfg.residual:
            for b in range(*lane_range(lo, hi)):
                if scr.stepped[b] and not scr.bad[b] and abs(lanes.tilt[b]) < SINGULAR_TOLERANCE:
                    scr.bad[b] = True
        t6 = cycle_counter()
        K.expert_phase(data, reset, active, lo, hi)
        if cfg.residual and any_reset:
            K._expert_control(lanes, out, reset, True, lo, hi)
        t7 = cycle_counter()
        K._observe(data, reset, active, lo, hi)
        t8 = cycle_counter()
        for i, (a, b) in enumerate(((t0, t1), (t1, t2), (t2, t3), (t3, t4), (t4, t5), (t5, t6), (t6, t7), (t7, t8))):
            acc[i] += b - a

    @numba.njit
    def blocks(blocks_, n_block, reset, active, action, data, acc):
        n = reset.shape[0]
        scratch, saved = data.scratch, data.expert_saved
        ib = claim_block(blocks_)
        while ib >= 0:
            lo = ib * n_block
            data.scratch = shifted(scratch, lo)
            data.expert_saved = shifted(saved, lo)
            block(data, reset, active, action, lo, min(n, lo + n_block), acc)
            ib = claim_block(blocks_)
        data.scratch = scratch
        data.expert_saved = saved

    return blocks


#: The phases of the profile, in the order of a step (:data:`quad_env.benchmark.ENV_PHASES` names them).
PROFILE_PHASES = ("commands", "delay", "disturbance", "plant", "after_plant", "measure", "expert", "observe")


def phase_profile(repeats: int, n: int = 4096, steps: int = 200) -> dict:
    """ns per drone-step of each phase of the environment kernel within real steps: a vector env of
    ``n`` drones, zero residual, ``steps`` steps from a reset on one thread, run through
    :func:`_profiled_blocks`; the run with the least wall time of ``repeats``. The time-stamp
    counter's cycles are turned into ns by the run's total count over its wall time."""
    import gymnasium as gym

    import quad_env  # noqa: F401

    numba.set_num_threads(1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        envs = gym.make_vec("QuadTrackingResidual-v0", num_envs=n, vectorization_mode="vector_entry_point")
    batch = envs.unwrapped.batch
    data = batch.thread_data(1)[0]
    reset, active, action = np.zeros(n, dtype=np.bool_), np.ones(n, dtype=np.bool_), np.zeros((n, 6))
    acc = np.zeros(len(PROFILE_PHASES), dtype=np.uint64)
    counter = np.array([0, batch.n_blocks], dtype=np.int64)
    blocks = _profiled_blocks()
    envs.reset(seed=0)
    blocks(counter, batch.block, reset, active, action, data, acc)  # compile
    best = None
    for r in range(repeats):
        envs.reset(seed=r)
        acc[:] = 0
        start = time.perf_counter()
        for _ in range(steps):
            counter[0] = 0
            blocks(counter, batch.block, reset, active, action, data, acc)
        wall = time.perf_counter() - start
        if best is None or wall < best[0]:
            best = (wall, acc.astype(np.float64))
    envs.close()
    wall, cycles = best
    ns_per_cycle = wall * 1e9 / cycles.sum()
    per = {name: float(c * ns_per_cycle / (steps * n)) for name, c in zip(PROFILE_PHASES, cycles)}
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
    phases = phase_profile(args.repeats)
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
