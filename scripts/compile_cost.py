"""What a first ``gym.make`` of an environment compiles, and how long each compiled function takes.

    python scripts/compile_cost.py [--env-id QuadTrackingResidual-v0] [--top 20]

Makes the environment in a fresh process with an empty numba cache (a temporary folder, removed
afterwards), resets and steps it once, and prints the wall time of that, the time LLVM held its
lock (optimising and emitting machine code), and the compiled functions by their own compile
time (numba's ``numba:compile`` events; a function's time without that of the functions it
compiled on the way). numba optimises and emits every compiled function over everything it
calls, so a thin function above a large one (a wrapper, a dispatch) shows a large time of its
own: what the kernels' layout avoids (:func:`quad_env._numba_cache.implementation`,
:func:`quad_env.envs.kernels.env_blocks`). The figures move with the machine's load.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def own_compile_times(events) -> tuple:
    """(own seconds by function, compiles by function, seconds LLVM held its lock) from numba's
    events in order, ``(stamp, kind, is_start, name)`` each (``kind`` ``"numba:compile"`` or
    ``"numba:llvm_lock"``): a compile's own time is its span less the spans of the compiles
    that started and ended within it, one level down."""
    own, count, stack, llvm, locked = collections.Counter(), collections.Counter(), [], 0.0, None
    for stamp, kind, is_start, name in events:
        if kind == "numba:llvm_lock":
            if is_start:
                locked = stamp
            else:
                llvm += stamp - locked
            continue
        if is_start:
            stack.append([name, stamp, 0.0])
            continue
        name, began, inner = stack.pop()
        own[name] += stamp - began - inner
        count[name] += 1
        if stack:
            stack[-1][2] += stamp - began
    return own, count, llvm


def _child(env_id: str) -> None:
    """Make, reset and step ``env_id`` here, recording numba's events; print the figures as JSON."""
    import gymnasium as gym
    from numba.core import event

    import quad_env  # noqa: F401

    recorder = event.RecordingListener()
    event.register("numba:compile", recorder)
    event.register("numba:llvm_lock", recorder)
    start = time.perf_counter()
    env = gym.make(env_id)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    wall = time.perf_counter() - start
    events = [(stamp, ev.kind, ev.is_start,
               ev.data["dispatcher"].py_func.__qualname__ if ev.kind == "numba:compile" else "")
              for stamp, ev in recorder.buffer]
    own, count, llvm = own_compile_times(events)
    print(json.dumps({"wall": wall, "llvm": llvm, "functions": [[n, t, count[n]] for n, t in own.most_common()]}))


def measure(env_id: str) -> dict:
    """The figures of ``env_id`` (module docstring), compiled in a fresh process into an empty cache."""
    cache = tempfile.mkdtemp(prefix="quadtrack-compile-cost-")
    try:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        done = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", env_id], cwd=ROOT, env=env,
                              capture_output=True, text=True, check=False)
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    if done.returncode != 0:
        raise RuntimeError(f"the measuring process failed:\n{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="QuadTrackingResidual-v0", help="a registered environment id")
    parser.add_argument("--top", type=int, default=20, help="functions to list (default 20)")
    parser.add_argument("--child", metavar="ENV_ID", help=argparse.SUPPRESS)  # (the measuring process)
    args = parser.parse_args(argv)
    if args.child:
        _child(args.child)
        return 0
    import gymnasium as gym

    import quad_env  # noqa: F401  (registers the ids)

    if args.env_id not in gym.registry:
        ids = ", ".join(sorted(k for k in gym.registry if k.startswith("Quad")))
        print(f"error: --env-id {args.env_id!r} is not registered; quadtrack's ids: {ids}", file=sys.stderr)
        return 2
    if args.top < 1:
        print(f"error: --top must be >= 1, got {args.top}", file=sys.stderr)
        return 2
    r = measure(args.env_id)
    total = sum(t for _, t, _ in r["functions"])
    print(f"{args.env_id}: first make + reset + step on an empty cache {r['wall']:.1f} s; "
          f"LLVM held its lock {r['llvm']:.1f} s; {len(r['functions'])} functions compiled, {total:.1f} s in all")
    print(f"{'own s':>8}  {'times':>5}  function")
    for name, seconds, times in r["functions"][:args.top]:
        print(f"{seconds:8.1f}  {times:5d}  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
