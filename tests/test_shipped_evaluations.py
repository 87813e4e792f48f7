"""The shipped evaluations reproduce: ``quadtrack evaluate`` on the shipped policies gives the
figures that the docs' tables are rendered from (agents/pretrained/residual_sac.json, the paper's
residual benchmark; docs/data/rotor_benchmark_evaluation.json, the rotor benchmark's five seeds).

The runs are subprocesses with NumPy's AVX-512 functions turned off (``NPY_DISABLE_CPU_FEATURES``;
a no-op on a processor without them). NumPy picks its vectorised functions by processor, and
their last bits differ between AVX2 and AVX-512; the shipped evaluations ran on AVX2 machines,
and on the rotor plant the closed loop and the policies amplify such a difference into the
printed digits (docs/RESIDUAL_RL.md, "Reproduce"). With those functions off, an AVX-512 machine
(Zen 5, 2026-12-25) gave the rotor evaluation bit for bit and the paper's within the tolerance
below (the last bits of NumPy's sums).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from quad_env import docblocks

METRICS = ("rmse", "max_error", "chattering", "control_effort")


def _avx512_targets() -> str:
    """The AVX-512 targets among NumPy's dispatched ones (NumPy 2.4: X86_V4 AVX512_ICL AVX512_SPR;
    NumPy 2.0: AVX512F AVX512_SKX ...), as NPY_DISABLE_CPU_FEATURES takes them."""
    from numpy._core._multiarray_umath import __cpu_dispatch__

    return " ".join(f for f in __cpu_dispatch__ if f.startswith("AVX512") or f == "X86_V4")


def _evaluate(*args: str) -> dict:
    env = {**os.environ, "NPY_DISABLE_CPU_FEATURES": _avx512_targets()}
    run = subprocess.run([sys.executable, "-m", "quad_env.cli", "evaluate", *args, "--json"],
                         env=env, cwd=docblocks.ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def _assert_same_figures(got: dict, shipped: dict) -> None:
    assert got["episodes"] == shipped["episodes"]
    for policy in ("expert", "residual"):
        for metric in METRICS:
            for stat in ("mean", "std"):
                assert got["policies"][policy][metric][stat] == pytest.approx(
                    shipped["policies"][policy][metric][stat], rel=1e-9), (policy, metric, stat)
        assert got["policies"][policy]["diverged_share"] == shipped["policies"][policy]["diverged_share"]
    for metric in ("rmse", "chattering", "max_error"):
        assert got["relative_change"][metric]["mean"] == pytest.approx(
            shipped["relative_change"][metric]["mean"], rel=1e-9), metric


def test_the_paper_benchmarks_shipped_evaluation_reproduces():
    shipped = docblocks.data("agents/pretrained/residual_sac.json")["held_out_evaluation"]["result"]
    _assert_same_figures(_evaluate("--pretrained", "paper", "--episodes", str(shipped["episodes"])), shipped)


def test_the_rotor_benchmarks_shipped_evaluation_reproduces():
    shipped = docblocks.data("docs/data/rotor_benchmark_evaluation.json")["evaluation"]
    got = _evaluate("--pretrained", "rotor", "--episodes", str(shipped["episodes"]))
    _assert_same_figures(got, shipped)
    assert [r["seed"] for r in got["per_seed"]] == [r["seed"] for r in shipped["per_seed"]]
