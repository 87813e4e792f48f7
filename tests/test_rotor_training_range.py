"""agents.rotor_training_range: residuals trained on a wider randomisation against the shipped ones.

Claims checked: every policy flies the same episodes of each set, with the set's tau_m range; a
policy compared with itself differs by exactly nothing; the doc block's verdicts follow the
intervals; the script refuses bad input with exit status 2.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from agents import rotor_training_range as range_study

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "rotor_training_range_study.py"


def test_a_policy_against_itself_differs_by_nothing_on_every_set():
    from agents.evaluate import evaluate_policy_on, load_pretrained_rotor, zero_policy
    from agents.rotor_divergence import episode_draws

    model, spec, seed, _ = load_pretrained_rotor()[0]
    kwargs = {**spec.env_kwargs, "duration": 0.3}
    out = range_study.study([(seed, model, spec)], [(seed, model, spec)], spec.env_id, kwargs, episodes=(3, 3, 3))
    assert [s["name"] for s in out["sets"]] == [name for name, _, _ in range_study.SETS]
    for s, (_, first, changed) in zip(out["sets"], range_study.SETS):
        assert s["episodes"] == 3 and s["seeds_from"] == first and s["changed"] == changed
        assert s["shipped"]["lost"] == s["wider"]["lost"] and s["shipped"]["runs"] == 3
        assert s["difference"] == {"mean": 0.0, "ci95": [0.0, 0.0]}
        assert s["shipped"]["relative_change"] == s["wider"]["relative_change"]
        seeds = list(range(first, first + 3))
        tau, _ = episode_draws(spec.env_id, {**kwargs, **changed}, seeds)
        low, high = changed.get("motor_tau", (0.01, 0.08))
        assert ((tau >= low) & (tau <= high)).all()  # (the set's episodes draw its range)
        expert, _ = evaluate_policy_on(spec.env_id, {**kwargs, **changed}, seeds,
                                       lambda env: zero_policy(env.action_space))
        assert s["expert"]["lost"] == sum(e.diverged for e in expert)


def test_the_block_reads_fewer_more_or_no_difference_from_the_intervals(tmp_path, monkeypatch):
    change = {"rmse": {"mean": -0.3, "ci95": [-0.32, -0.28], "pairs": 10},
              "chattering": {"mean": 0.01, "ci95": [-0.02, 0.04], "pairs": 10}}
    group = {"lost": 1, "runs": 20, "wilson95": [0.0, 0.2], "per_seed": [], "relative_change": change}
    sets = [{"name": name, "seeds_from": first, "episodes": 10, "changed": changed, "expert": {"lost": 2},
             "shipped": group, "wider": group, "difference": {"mean": m, "ci95": ci}}
            for (name, first, changed), (m, ci) in zip(range_study.SETS, [(-0.1, [-0.2, -0.05]), (0.0, [-0.1, 0.1]),
                                                                            (0.1, [0.05, 0.2])])]
    data = tmp_path / "range.json"
    data.write_text(json.dumps({"sets": sets, "wider_seeds": [0, 100], "shipped_seeds": [0, 100],
                                "train_env_kwargs": {"motor_tau": [0.01, 0.12]}, "wider_steps": 300000,
                                "command": "python scripts/rotor_training_range_study.py --runs a b"}))
    monkeypatch.setattr(range_study, "DATA", data)
    rows = [line for line in range_study.markdown().splitlines() if line.startswith("| ") and "from seed" in line]
    assert len(rows) == 3
    for row, word in zip(rows, ["fewer", "no detectable difference", "more"]):
        assert f"]: {word} |" in row
    text = range_study.markdown()
    assert "motor_tau = [0.01, 0.12]" in text and "a way towards the lost-episodes target" in text  # (benchmark: fewer)
    sets[0]["difference"] = {"mean": 0.0, "ci95": [-0.1, 0.1]}
    data.write_text(json.dumps({**json.loads(data.read_text()), "sets": sets}))
    assert "does not bring the lost-episodes target nearer" in range_study.markdown()


@pytest.mark.parametrize("args, message", [(["--runs", "/nonexistent/run"], "not a finished run folder"),
                                           (["--runs", "x", "--episodes", "1", "5", "5"], "at least 2")])
def test_the_script_refuses_bad_input_with_status_2(args, message):
    proc = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr
