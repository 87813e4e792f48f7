"""What one closed-loop drone-step costs, counted in the compiled code, against this machine's peak.

    python scripts/operation_count.py [--out docs/data/operation_count.json]

Floating-point operations (flops) per call of each building block are counted in its machine
code: the block is compiled in a loop over four values, and every floating-point arithmetic
instruction of that loop counts one operation per lane (two for a fused multiply-add; a
division, square root, min or max one). A block's count does not depend on whether LLVM
vectorised the loop. The drone-step's total is the blocks times how often the code calls them
(the ``CALLS`` below, read off :func:`controllers.arptnsmc.arptnsmc_channels`,
:func:`controllers.kernels.nominal_terms`, :func:`quad_env.plant.rk4_step` and
:func:`quad_env.model.paper_derivative`), plus the RK4 updates (:data:`RK4_UPDATE_FLOPS`). The
few additions and products that join the blocks in (18) and (5) (the errors, s, v, the
command, the input terms) are not counted, so the totals are lower bounds, short by a few
percent.

The peak: cores x double lanes (4 with AVX2, 8 with AVX-512, from /proc/cpuinfo's flags) x 2 FMA
pipes x 2 flops x the clock. The clock is estimated from a dependent chain of fused multiply-adds,
whose latency is 4 cycles on AMD Zen 2 to 5 and Intel since Skylake; on a machine where that is
not so, the estimate is off by the ratio. The resulting limit in drone-steps per second is the peak over the flops per
drone-step: what the closed loop could reach if every cycle of both cores retired two full
vector FMAs, which no code with divisions, selects and memory traffic does.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import sys
import time
from pathlib import Path

import numba
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

FP = re.compile(r"^\s+(v(?:fn?m(?:add|sub)\d*|add|sub|mul|div|sqrt|min|max)(?:p|s)d)\s+(.*)$")
FMA_LATENCY_CYCLES = 4
LANES = 4  # doubles per AVX2 register
FMA_PIPES = 2

# (part, block, calls per drone-step); ARPTNSMC (18): six channels, each with p2 (12) of the error,
# the parts of p1 (10) at s and at v and the fuzzy gain at both; the nominal terms once;
# the plant: four right-hand sides of (5) per RK4 step (one substep at dt = 1 ms).
CALLS = (
    ("ARPTNSMC law (18)", "p2_with_slope", 6),
    ("ARPTNSMC law (18)", "p1_parts", 12),
    ("fuzzy gain (TSFLS)", "fuzzy_gain_scalar", 12),
    ("ARPTNSMC law (18)", "nominal_terms", 1),
    ("plant RK4 (5)", "paper_rates", 4),
)
#: RK4's stage states and the update: 3 stages x 12 states x (multiply-add) + 12 x (4 adds, 3 multiplies)
RK4_UPDATE_FLOPS = 3 * 12 * 2 + 12 * 7


def count_flops(asm: str) -> tuple[int, dict]:
    total, ops = 0, collections.Counter()
    for line in asm.splitlines():
        m = FP.match(line)
        if not m:
            continue
        op, args = m.groups()
        lanes = 8 if "zmm" in args else 4 if "ymm" in args else (2 if op.endswith("pd") else 1)
        total += lanes * (2 if "fm" in op or "fnm" in op else 1)
        ops[op] += 1
    return total, dict(ops)


def block_kernels():
    """The building blocks as one-argument kernels of a value in [0.05, 0.5] (the same code the
    lane loops inline)."""
    from controllers.activations import activation_params, p1_parts, p2_with_slope
    from controllers.fuzzy import FuzzyGainConfig, fuzzy_gain_scalar
    from quad_env.model import drift_lane, omega_bar_lane
    from quad_env.params import PAPER_PARAMS
    from quad_env.vecmath import cos_product, fast_asin, fast_cos, fast_exp, fast_log

    act = activation_params()
    table = FuzzyGainConfig().table()
    pn = PAPER_PARAMS.record()
    jit = numba.njit(error_model="numpy")

    @jit
    def p2(x):
        a, s = p2_with_slope(x, act)
        return a + s

    @jit
    def p1(x):
        a, r, s = p1_parts(x, act)
        return a + r + s

    @jit
    def fuzzy(x):
        return fuzzy_gain_scalar(x, 2.0 * x, table)

    @jit
    def nominal(x):  # cos(phi) cos(theta), Q(Gamma_2), Omega_bar of the command
        q = drift_lane(pn, 0, x, x, x, x, x, x, x)
        return cos_product(x, 0.5 * x) + q[0] + q[1] + q[2] + q[3] + q[4] + q[5] + omega_bar_lane(pn, 0, x, x, x, x)

    @jit
    def rates(x):  # one right-hand side of (5): the cosines and Q(Gamma_2)
        q = drift_lane(pn, 0, x, x, x, x, x, x, x)
        return fast_cos(x) * fast_cos(0.5 * x) + q[0] + q[1] + q[2] + q[3] + q[4] + q[5]

    return {"fast_exp": fast_exp, "fast_log": fast_log, "fast_asin": fast_asin, "fast_cos": fast_cos,
            "p2_with_slope": p2, "p1_parts": p1, "fuzzy_gain_scalar": fuzzy,
            "nominal_terms": nominal, "paper_rates": rates}


def flops_per_call(kernel) -> tuple[float, dict]:
    @numba.njit(error_model="numpy")
    def harness(x, out):
        for i in range(4):
            out[i] = kernel(x[i])

    x = np.linspace(0.05, 0.5, 4)
    out = np.zeros(4)
    harness(x, out)
    asm = list(harness.inspect_asm().values())[0]
    total, ops = count_flops(asm[:asm.find("cpython")])  # the kernel, not numba's Python wrapper
    return total / 4.0, ops


def _fma_chain(n, a, b):
    from quad_env.vecmath import fma

    @numba.njit
    def chain(n, a, b):
        x = 1.0
        for _ in range(n):
            x = fma(x, a, b)
        return x
    return chain


def clock_hz(repeats: int = 7, n: int = 50_000_000) -> float:
    """The clock, from a dependent chain of n multiply-adds (FMA_LATENCY_CYCLES each)."""
    chain = _fma_chain(n, 0.999999, 1e-9)
    chain(1000, 0.999999, 1e-9)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        chain(n, 0.999999, 1e-9)
        best = min(best, time.perf_counter() - start)
    return n * FMA_LATENCY_CYCLES / best


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=str(ROOT / "docs" / "data" / "operation_count.json"))
    args = parser.parse_args()

    from quad_env.benchmark import machine_facts
    from quad_env.parallel import thread_count

    kernels = block_kernels()
    blocks = {}
    for name, kernel in kernels.items():
        flops, ops = flops_per_call(kernel)
        blocks[name] = {"flops": flops, "instructions": ops}
    parts = collections.defaultdict(float)
    for part, block, calls in CALLS:
        parts[part] += calls * blocks[block]["flops"]
    parts["plant RK4 (5)"] += RK4_UPDATE_FLOPS
    per_step = sum(parts.values())
    with open("/proc/cpuinfo", encoding="utf-8") as handle:
        flags = next((line for line in handle if line.startswith("flags")), "")
    lanes = 8 if " avx512f" in flags else LANES
    hz = clock_hz()
    cores = thread_count()
    peak = cores * lanes * FMA_PIPES * 2 * hz
    result = {**machine_facts(), "clock_hz_estimate": hz, "lanes": lanes, "fma_pipes": FMA_PIPES, "cores": cores,
              "peak_flops": peak, "blocks": blocks, "calls": [list(c) for c in CALLS],
              "rk4_update_flops": RK4_UPDATE_FLOPS, "parts": dict(parts), "flops_per_drone_step": per_step,
              "limit_drone_steps_per_s": peak / per_step}
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w", encoding="utf-8") as handle:
        json.dump(result, handle, indent=1)
        handle.write("\n")
    print(json.dumps({k: v for k, v in result.items() if k != "blocks"}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
