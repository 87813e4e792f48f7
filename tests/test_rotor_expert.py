"""The rotor benchmark expert's motor model: the tuning rule and the preset that carries its choice."""

import json

import pytest

from agents import rotor_expert
from quad_env.envs.presets import PRESETS


def _row(tau, lost, rmse):
    return {"expert_motor_tau": tau, "episodes": 100, "lost": lost, "lost_ci95": [0.0, 0.1], "rmse": rmse,
            "chattering": 1.0}


def test_selection_takes_the_lowest_rmse_among_models_that_lose_no_more_than_the_default():
    rows = [_row(0.01, 3, 0.08), _row(0.015, 2, 0.079), _row(0.02, 3, 0.075), _row(0.03, 4, 0.05)]
    assert rotor_expert.select(rows) == 0.02  # 0.03 tracks best but loses more than the default
    assert rotor_expert.select([_row(0.01, 0, 0.08), _row(0.02, 1, 0.01)]) == 0.01
    with pytest.raises(StopIteration):
        rotor_expert.select([_row(0.02, 0, 0.08)])  # no row of the default model to compare with


def test_the_preset_flies_the_motor_model_the_tuning_selected():
    data = json.loads(rotor_expert.DATA.read_text())
    assert data["selected"] == rotor_expert.select(data["rows"], data["default"])
    assert PRESETS["rotor-residual-benchmark"]["expert_motor_tau"] == data["selected"]
    assert data["default"] == PRESETS["rotor-residual-benchmark"]["motor_tau"][0]  # the environments' default


def test_the_doc_block_renders_the_data():
    text = rotor_expert.markdown()
    data = json.loads(rotor_expert.DATA.read_text())
    assert f"**{data['selected'] * 1000:g} ms**" in text
    if data["selected"] != data["default"]:  # (the selected model's row in both tables)
        assert text.count("(selected)") == 2 and len(data["check"]) == 2
