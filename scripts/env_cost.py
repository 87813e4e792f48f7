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

each the median of ``--repeats`` runs, and writes the JSON that docs/PERFORMANCE.md's
"env-cost" block is rendered from (``python scripts/update_docs.py``). The closed loop runs a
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
    out = {**machine_facts(), "repeats": args.repeats, "closed_loop_steps": CLOSED_STEPS,
           "env_steps": ENV_STEPS, "rows": rows}
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    for row in rows:
        print(f"{row['threads']} thread(s), {row['n']} drones: closed {row['closed_loop'] / 1e6:.3f} M, "
              f"kernel {row['env_kernel'] / 1e6:.3f} M ({row['env_kernel'] / row['closed_loop']:.2f}), "
              f"vector env {row['vector_env'] / 1e6:.3f} M ({row['vector_env'] / row['closed_loop']:.2f})")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
