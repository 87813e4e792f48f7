"""What the expert alone does on the residual benchmark: the statistics its docs quote.

:func:`measure` flies ARPTNSMC (the default expert, a zero residual) on many seeded episodes of
``QuadResidualBenchmark-v0`` and of four variants (no sensor noise; the paper's printed
initial states instead of the benchmark's random ones; the wider disturbance ranges of
``sample_hybrid_disturbance``'s defaults; the implicit discretisation of the expert), and
returns medians, diverged shares and the metrics of ``quadtrack evaluate``.
``python scripts/preset_statistics.py`` writes them to :data:`DATA` and rewrites the blocks
of ``quad_env/envs/presets.py`` and ``docs/ENVIRONMENTS.md`` that quote them
(:mod:`quad_env.docblocks`); :func:`markdown` and :func:`docstring` render those blocks.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

ENV_ID = "QuadResidualBenchmark-v0"
DATA = Path(__file__).resolve().parent.parent / "docs" / "data" / "residual_benchmark_statistics.json"
#: A plant this much lighter than nominal (or more) counts as "light" in the divergence split.
LIGHT_MASS = 0.88

#: The variants measured besides the benchmark itself (name: environment keywords).
VARIANTS = {
    "benchmark": {},
    "no_noise": {"sensor_noise": 0.0},
    "paper_initial_states": {"initial_state": "paper"},
    "default_disturbance_ranges": {"disturbance_ranges": {"offset_range": (0.0, 6.0),
                                                          "amplitude_range": (0.0, 8.0)}},
    "implicit_expert": {"expert_kwargs": {"discretization": "implicit"}},
}


def _fly(kwargs: dict, episodes: int, seed: int) -> dict:
    from agents.environments import make_vector_env
    from agents.evaluate import control_period, run_episodes, summarize, zero_policy
    from quad_env.metrics import tracking_metrics

    env = make_vector_env(ENV_ID, episodes, kwargs)
    _, info = env.reset(seed=[seed + k for k in range(episodes)])
    mass = np.array([row[0] for row in info["plant_scales"]])
    dt = control_period(env)
    runs = run_episodes(env, [seed + k for k in range(episodes)], zero_policy(env.action_space))
    env.close()
    rmse, chattering = [], []
    for run in runs:
        if run.diverged:
            continue
        t = dt * np.arange(1, len(run.error) + 1)
        m = tracking_metrics(t, run.error, run.control)
        rmse.append(float(m.rmse_tail[0]))
        chattering.append(float(np.mean(m.chattering[0][:3])))
    diverged = np.array([r.diverged for r in runs])
    lengths = np.array([r.length for r in runs])
    light = mass <= LIGHT_MASS
    return {
        "episodes": episodes,
        "rmse_tail_median": float(np.median(rmse)),
        "chattering_u123_median": float(np.median(chattering)),
        "diverged_share": float(diverged.mean()),
        "diverged_latest_s": float(lengths[diverged].max() * dt) if diverged.any() else None,
        "diverged_light_share": float(light[diverged].mean()) if diverged.any() else None,
        "evaluation": summarize(runs, dt),   # the metrics of quadtrack evaluate (agents.evaluate)
    }


def measure(episodes: int = 1024, seed: int = 1) -> dict:
    """The statistics (:data:`VARIANTS`, ``episodes`` episodes seeded ``seed + k`` each)."""
    return {"env_id": ENV_ID, "seed": seed, "light_mass_scale": LIGHT_MASS,
            "variants": {name: _fly(kwargs, episodes, seed) for name, kwargs in VARIANTS.items()}}


def load() -> dict:
    """The statistics last written by ``scripts/preset_statistics.py``."""
    return json.loads(DATA.read_text())


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _sentences(d: dict) -> list[str]:
    v = d["variants"]
    b, quiet = v["benchmark"], v["no_noise"]
    detail = []
    if b["diverged_latest_s"] is not None:
        detail.append(f"the latest at {b['diverged_latest_s']:.2f} s")
    if b["diverged_light_share"] is not None:
        detail.append(f"{_pct(b['diverged_light_share'])} of them plants lighter than nominal by "
                      f"{100 * (1 - d['light_mass_scale']):.0f} % or more")
    return [
        f"ARPTNSMC alone (a zero residual) over {b['episodes']} episodes (seeds {d['seed']} to "
        f"{d['seed'] + b['episodes'] - 1}): the tail (t >= 5 s) tracking RMSE of the six-channel error has a "
        f"median of {b['rmse_tail_median']:.2g} ({quiet['rmse_tail_median']:.2g} without the sensor noise) "
        f"and the chattering index on u1..u3 a median of {b['chattering_u123_median']:.3g} N/s "
        f"({quiet['chattering_u123_median']:.3g} N/s without the noise).",
        f"{_pct(b['diverged_share'])} of the episodes diverge" + (f" ({'; '.join(detail)})." if detail else "."),
        f"From the paper's printed initial states instead of the random ones around the "
        f"reference's start, {_pct(v['paper_initial_states']['diverged_share'])} diverge; with "
        f"the wider disturbance ranges of sample_hybrid_disturbance's defaults (offsets up to 6, "
        f"amplitudes up to 8), {_pct(v['default_disturbance_ranges']['diverged_share'])}.",
    ]


def markdown() -> str:
    """The block of docs/ENVIRONMENTS.md."""
    return " ".join(_sentences(load())) + "\n\n(`python scripts/preset_statistics.py` measures and writes this.)"


def docstring() -> str:
    """The block of quad_env/envs/presets.py's docstring (plain text, wrapped)."""
    import textwrap

    text = " ".join(_sentences(load())) + " (Measured by scripts/preset_statistics.py.)"
    return textwrap.fill(text, width=88)


def expert_discretizations() -> str:
    """The block of docs/RESIDUAL_RL.md: the expert alone, explicit and implicit, in the
    metrics of the residual evaluation, and what the implicit one changes."""
    d = load()
    explicit, implicit = d["variants"]["benchmark"], d["variants"]["implicit_expert"]
    rows = [("ARPTNSMC, explicit (the benchmark's expert)", explicit),
            ("ARPTNSMC, implicit (`expert_kwargs={\"discretization\": \"implicit\"}`)", implicit)]
    lines = [f"The expert alone (zero residual) on {explicit['episodes']} episodes of the residual benchmark "
             f"(seeds {d['seed']} to {d['seed'] + explicit['episodes'] - 1}), mean ± std over the episodes that "
             "did not diverge (`python scripts/preset_statistics.py`):", "",
             "| expert | tracking RMSE | max error | chattering index | control effort | diverged |",
             "|---|---|---|---|---|---|"]
    for label, v in rows:
        e = v["evaluation"]
        cells = [f"{e[k]['mean']:.4g} ± {e[k]['std']:.2g}" for k in ("rmse", "max_error", "chattering",
                                                                   "control_effort")]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {100 * e['diverged_share']:.1f} % |")
    ex, im = explicit["evaluation"], implicit["evaluation"]

    def change(key):
        return (im[key]["mean"] - ex[key]["mean"]) / ex[key]["mean"]

    chat, rmse = change("chattering"), change("rmse")
    lines += ["", f"Against the explicit expert, the implicit one changes the chattering index by "
                  f"{100 * chat:+.0f} % and the tracking RMSE by {100 * rmse:+.0f} %; the diverged share goes from "
                  f"{100 * ex['diverged_share']:.1f} % to {100 * im['diverged_share']:.1f} %."]
    if chat < 0 and rmse > 0:
        lines[-1] += (" The discretisation alone removes chattering that the residual was trained to remove, but "
                      "it tracks worse: the explicit law's period-2 switching acts as a very high gain against the "
                      "disturbance and the plant's mismatch, which the one-step implicit law does not have.")
    return "\n".join(lines)
