"""What the experts do on the rotor benchmark (``QuadRotorResidualBenchmark-v0``), measured.

:func:`measure` flies every (scenario variant, controller) pair of :data:`VARIANTS` x
:data:`CONTROLLERS` with a zero residual on the same seeded episodes (in-process, through
:func:`agents.montecarlo.fly_chunk`, the Monte Carlo study's task body) and returns the
per-controller summaries (:func:`agents.montecarlo.controller_summary`: diverged share with a
95 % interval, tail RMSE of the error, chattering of the rotor commands). ``python
scripts/rotor_benchmark_statistics.py`` writes ``docs/data/rotor_benchmark_statistics.json``;
:func:`markdown` renders the block ``rotor-benchmark-statistics`` of docs/RESIDUAL_RL.md from it.
"""

from __future__ import annotations

import json
from pathlib import Path

from quad_env.envs.presets import PRESETS

ENV_ID = "QuadRotorResidualBenchmark-v0"
DATA = Path(__file__).resolve().parent.parent / "docs" / "data" / "rotor_benchmark_statistics.json"

#: (name, what it is, the environment keywords over the preset's, the controllers flown: None for all of
#: :data:`CONTROLLERS`). The last three ask where the expert's lost episodes come from: one fixed model of
#: the motors (``expert_motor_tau``; the preset's 0.015 s, tuned by :mod:`agents.rotor_expert`) for
#: motors drawn in [0.01, 0.08] s.
VARIANTS = (
    ("benchmark", "the benchmark as specified", {}, None),
    ("no-delay", "without the one-step action delay", {"action_delay": 0}, None),
    ("nominal-motors", "without the delay, tau_m = 0.02 s fixed, no mass/inertia mismatch",
     {"action_delay": 0, "motor_tau": 0.02, "mass_scale": 1.0, "inertia_scale": 1.0}, None),
    ("slow-motors", "tau_m = 0.08 s fixed (the slow end of the range), the expert's motor model at "
     f"{PRESETS['rotor-residual-benchmark']['expert_motor_tau']:g} s (as in the benchmark)", {"motor_tau": 0.08},
     ("arptnsmc",)),
    ("slow-motors-matched", "tau_m = 0.08 s fixed, the expert's motor model at 0.08 s (matched)",
     {"motor_tau": 0.08, "expert_motor_tau": 0.08}, ("arptnsmc",)),
    ("middle-motor-model", "the benchmark with the expert's motor model at 0.045 s (the middle of the range)",
     {"expert_motor_tau": 0.045}, ("arptnsmc",)),
)

#: (name, label, expert, environment keywords over the variant's; None: the preset's expert)
CONTROLLERS = (
    ("arptnsmc", "the expert: cascade ARPTNSMC, implicit, the preset's laws, delay compensation", "arptnsmc", None),
    ("arptnsmc-no-prediction", "the expert without delay compensation", "arptnsmc", {"delay_compensation": False}),
    ("arptnsmc-default", "cascade ARPTNSMC, implicit, the rotor simulator's laws (inner T_p 2, eps_1 0.01; "
     "outer 10, 0.05; w_f 35), delay compensation", "arptnsmc", {"expert_kwargs": {"discretization": "implicit"}}),
    ("cntsmc", "cascade CNTSMC, delay compensation", "cntsmc", {"expert_kwargs": {}}),
    ("geometric", "geometric (Lee 2010), crazyflie gains, delay compensation", "geometric", {"expert_kwargs": {}}),
)


def measure(episodes: int = 512, seed: int = 900_000) -> dict:
    """Fly every variant and controller on episodes seeded ``seed + k``; JSON-ready."""
    from agents.montecarlo import controller_summary, fly_chunk

    out = {"env": ENV_ID, "episodes": int(episodes), "seed": int(seed), "variants": {}}
    for name, what, overrides, flown in VARIANTS:
        rows = {}
        for cname, label, expert, extra in CONTROLLERS:
            if flown is not None and cname not in flown:
                continue
            kwargs = {**overrides, **(extra or {})}
            arrays = fly_chunk(ENV_ID, kwargs, expert, seed, 0, episodes)
            summary = controller_summary(arrays)
            rows[cname] = {"label": label, "expert": expert, "keywords": extra,
                           "diverged_share": summary["diverged_share"],
                           "diverged_share_ci95": summary["diverged_share_ci95"],
                           "rmse": summary["rmse"], "chattering": summary["chattering"],
                           "median_length": float(sorted(arrays["length"])[len(arrays["length"]) // 2])}
        out["variants"][name] = {"description": what, "overrides": overrides, "controllers": rows}
    return out


def save(data: dict, path: Path = DATA) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")


def _fmt(x, digits=3):
    return "–" if x is None else f"{x:.{digits}g}"


def markdown() -> str:
    """The block ``rotor-benchmark-statistics`` of docs/RESIDUAL_RL.md (from :data:`DATA`)."""
    d = json.loads(DATA.read_text())
    lines = [f"{d['episodes']} episodes per row (seeds {d['seed']} to {d['seed'] + d['episodes'] - 1}), "
             "zero residual; RMSE: tail (t >= 5 s) RMSE of the error (x, y, z, psi) over the episodes that "
             "did not diverge; chattering: total variation of the rotor commands per second, mean of the "
             "four [rad/s^2]; steps: median episode length (1000 = the full 10 s).", "",
             "| scenario | controller | diverged (95 % CI) | RMSE [m] | chattering | steps |",
             "|---|---|---|---|---|---|"]
    order = [name for name, *_ in VARIANTS if name in d["variants"]]  # (the JSON's keys are sorted)
    for variant in (d["variants"][name] for name in order):
        for row in variant["controllers"].values():
            lo, hi = row["diverged_share_ci95"]
            lines.append(f"| {variant['description']} | {row['label']} | {row['diverged_share']:.0%} "
                         f"({lo:.0%}–{hi:.0%}) | {_fmt(row['rmse'].get('mean'))} | "
                         f"{_fmt(row['chattering'].get('mean'))} | {row['median_length']:.0f} |")
    lines += ["", "(Measured by `python scripts/rotor_benchmark_statistics.py`.)"]
    return "\n".join(lines) + "\n"
