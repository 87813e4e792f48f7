"""The rotor benchmark's expert: its model of the motors, tuned on episodes of its own.

The expert of ``QuadRotorResidualBenchmark-v0`` (the cascade ARPTNSMC with delay compensation)
models the motors with one time constant, ``expert_motor_tau``: its delay compensation predicts
the rotor speeds with it, and its rotor-speed feedback is built on it. The benchmark draws the
plant's tau_m per episode in [0.01, 0.08] s, so no fixed model is right for every episode. The
environments' default is the low end of the range (a rotor-speed feedback that is never too
strong for the plant's motors); the expert's lost episodes are the slow motors, where that model
is most wrong (docs/RESIDUAL_RL.md, the expert statistics).

:func:`tune` flies the expert with each model of :data:`MOTOR_TAUS` on :data:`TUNING_EPISODES`
episodes seeded from :data:`TUNING_SEED` (used by nothing else) and selects, like the baselines'
tuning (:mod:`agents.baselines`), the lowest mean tail RMSE among the models that lose no more
episodes than the default one (:data:`DEFAULT_TAU`). It then flies the default and the selected
model on :data:`CHECK_EPISODES` more episodes from :data:`CHECK_SEED`, a check of the choice on
episodes it was not made on. ``python scripts/rotor_expert_tuning.py`` writes :data:`DATA`;
:func:`markdown` renders the block ``rotor-benchmark-expert`` of docs/RESIDUAL_RL.md. The preset
``rotor-residual-benchmark`` carries the selected model (a test checks that it is the one
:data:`DATA` selects).
"""

from __future__ import annotations

import json
from pathlib import Path

from agents.baselines import lowest_rmse_within
from quad_env.envs.presets import PRESETS

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "docs" / "data" / "rotor_expert_tuning.json"
ENV_ID = "QuadRotorResidualBenchmark-v0"

#: The expert's motor models tried [s].
MOTOR_TAUS = (0.01, 0.0125, 0.015, 0.0175, 0.02, 0.025, 0.03, 0.045)
#: The environments' default model: the low end of the benchmark's tau_m range.
DEFAULT_TAU = float(PRESETS["rotor-residual-benchmark"]["motor_tau"][0])
TUNING_SEED, TUNING_EPISODES = 4_000_000, 2000
CHECK_SEED, CHECK_EPISODES = 5_000_000, 4000


def _fly(tau: float, seed: int, episodes: int) -> dict:
    from agents.montecarlo import controller_summary, fly_chunk

    s = controller_summary(fly_chunk(ENV_ID, {"expert_motor_tau": float(tau)}, "arptnsmc", seed, 0, episodes))
    return {"expert_motor_tau": float(tau), "episodes": int(episodes), "lost": int(s["diverged"]),
            "lost_ci95": list(s["diverged_share_ci95"]), "rmse": s["rmse"].get("mean"),
            "chattering": s["chattering"].get("mean")}


def _default_lost(rows: list[dict], default: float) -> int:
    """The episodes that ``default``'s row of ``rows`` loses."""
    return next(r["lost"] for r in rows if r["expert_motor_tau"] == default)


def select(rows: list[dict], default: float = DEFAULT_TAU) -> float:
    """The model of ``rows`` with the lowest mean tail RMSE among those losing no more episodes
    than ``default``'s row."""
    best = lowest_rmse_within(rows, _default_lost(rows, default), lost="lost")
    if best is None:
        raise ValueError("no motor model loses no more episodes than the default and has an RMSE")
    return best["expert_motor_tau"]


def tune(taus=MOTOR_TAUS) -> dict:
    """The tuning rows, the selected model and the check rows (module docstring); JSON-ready."""
    rows = [_fly(tau, TUNING_SEED, TUNING_EPISODES) for tau in taus]
    chosen = select(rows)
    check = [_fly(tau, CHECK_SEED, CHECK_EPISODES) for tau in sorted({DEFAULT_TAU, chosen})]
    return {"env_id": ENV_ID, "tuning_seed": TUNING_SEED, "check_seed": CHECK_SEED, "rows": rows,
            "selected": chosen, "default": DEFAULT_TAU, "check": check}


def save(data: dict, path: Path = DATA) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")


def _row(r: dict, note: str = "") -> str:
    lo, hi = r["lost_ci95"]
    return (f"| {r['expert_motor_tau'] * 1000:g} ms{note} | {r['lost']} of {r['episodes']:,} "
            f"({r['lost'] / r['episodes']:.2%}; {lo:.2%}–{hi:.2%}) | {r['rmse']:.4f} | {r['chattering']:.0f} |")


def markdown() -> str:
    """The block ``rotor-benchmark-expert`` of docs/RESIDUAL_RL.md (from :data:`DATA`)."""
    d = json.loads(DATA.read_text())
    n = d["rows"][0]["episodes"]
    chosen, default = d["selected"], d["default"]

    def note(r):
        tau = r["expert_motor_tau"]
        return " (selected)" if tau == chosen else (" (the default)" if tau == default else "")

    lines = [f"The expert flown alone with each motor model on {n:,} episodes (seeds from {d['tuning_seed']:,}, "
             "used by nothing else); lost: diverged episodes (Wilson 95 %); RMSE: mean tail RMSE of the "
             "episodes flown [m]; chattering: of the rotor commands [rad/s²].", "",
             "| expert_motor_tau | lost | RMSE | chattering |", "|---|---|---|---|"]
    lines += [_row(r, note(r)) for r in d["rows"]]
    limit = _default_lost(d["rows"], default)
    lines += ["", f"Rule: the lowest RMSE among the models that lose no more than the default's {limit}: "
              f"**{chosen * 1000:g} ms**, the preset's. On {d['check'][0]['episodes']:,} more episodes "
              f"(seeds from {d['check_seed']:,}):", "",
              "| expert_motor_tau | lost | RMSE | chattering |", "|---|---|---|---|"]
    lines += [_row(r, note(r)) for r in d["check"]]
    lines += ["", "(`python scripts/rotor_expert_tuning.py`; data: docs/data/rotor_expert_tuning.json.)"]
    return "\n".join(lines) + "\n"
