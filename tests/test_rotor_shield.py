"""agents.rotor_shield: the safety shields tried on the rotor residual.

Claims checked: each signal is read from its observation entries and trips the shield on its own;
the shield zeroes the action of exactly the drones in danger and keeps it off ``hold`` steps after
the last danger; a study on real episodes counts what a direct evaluation of the shielded policy
says; the doc block's summary follows the verdicts (which can say more, fewer or neither).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agents import rotor_shield
from agents.rotor_shield import Shield, danger, shielded_policy, signals
from quad_env.envs.core import OBS_ATTITUDE, OBS_RATE, OBS_SIZE_RESIDUAL

SIZE = OBS_SIZE_RESIDUAL + 4  # the rotor residual env's observation


def _obs(n=4):
    return np.zeros((n, SIZE), dtype=np.float32)


def test_each_signal_is_read_from_its_entries_and_trips_the_shield_alone():
    obs = _obs()
    obs[0, OBS_ATTITUDE + 1] = -0.9    # theta
    obs[1, OBS_RATE + 3] = 7.0         # phi rate
    obs[2, SIZE - 2] = 0.5             # rotor 3's speed
    obs[3, OBS_ATTITUDE + 2] = 3.0     # psi: not a signal
    obs[3, OBS_RATE + 5] = 30.0        # yaw rate: not a signal
    s = signals(obs)
    assert s["tilt"].tolist() == pytest.approx([0.9, 0, 0, 0])
    assert s["rate"].tolist() == pytest.approx([0, 7, 0, 0])
    assert s["rotor_speed"].tolist() == pytest.approx([0, 0, 0.5, 0])
    assert danger(obs, Shield("t", tilt=0.85)).tolist() == [True, False, False, False]
    assert danger(obs, Shield("r", rate=6.0)).tolist() == [False, True, False, False]
    assert danger(obs, Shield("w", rotor_speed=0.4)).tolist() == [False, False, True, False]
    assert not danger(obs, Shield("none")).any()  # every threshold inf
    assert danger(obs, Shield("all", tilt=0.85, rate=6.0, rotor_speed=0.4)).tolist() == [True, True, True, False]
    with pytest.raises(ValueError, match="hold must be"):
        Shield("bad", hold=0)
    # with observe_rotor_commands=True four command entries follow the speeds: not a signal
    wider = np.concatenate([obs, np.full((len(obs), 4), 0.9, dtype=np.float32)], axis=1)
    assert signals(wider)["rotor_speed"].tolist() == pytest.approx([0, 0, 0.5, 0])


def test_the_shield_zeroes_the_drones_in_danger_for_hold_steps_after_the_last_danger():
    record = []
    policy = shielded_policy(lambda obs: np.full((len(obs), 6), 0.5), Shield("t", tilt=0.85, hold=3), record)
    calm, tilted = _obs(2), _obs(2)
    tilted[0, OBS_ATTITUDE] = 1.0
    on = []
    for obs in (calm, tilted, calm, tilted, calm, calm, calm, calm):
        action = policy(obs)
        on.append(bool((action[0] == 0).all()))
        assert (action[1] == 0.5).all()  # drone 1 never in danger
        assert action.dtype == np.float32
    # on at the danger, and 2 more steps after the last one (hold 3 in all)
    assert on == [False, True, True, True, True, True, False, False]
    assert [r.tolist() for r in record][:3] == [[False, False], [True, False], [True, False]]


def test_a_study_counts_what_the_shielded_policy_does():
    from agents.evaluate import evaluate_policy_on, load_pretrained_rotor, model_policy

    model, spec, seed, _ = load_pretrained_rotor()[0]
    kwargs = {**spec.env_kwargs, "duration": 0.3}
    rule = Shield("tilt 0.3", tilt=0.3, hold=5)  # (on often in 0.3 s)
    out = rotor_shield.study([(seed, model, spec)], spec.env_id, kwargs, shields=(rule,), episodes=4,
                             seed=rotor_shield.SHIELD_SEED_BASE)
    assert [s["name"] for s in out["shields"]] == ["none", "tilt 0.3"]
    seeds = list(range(rotor_shield.SHIELD_SEED_BASE, rotor_shield.SHIELD_SEED_BASE + 4))
    record = []
    eps, _ = evaluate_policy_on(spec.env_id, kwargs, seeds, lambda env: shielded_policy(
        model_policy(model, env.single_observation_space, spec.normalizer()), rule, record))
    shielded = out["shields"][1]
    assert shielded["lost"] == sum(e.diverged for e in eps) and shielded["runs"] == 4
    flown = sum(e.length for e in eps)
    on = sum(int(r[np.array([k < e.length for e in eps])].sum()) for k, r in enumerate(record))
    assert shielded["shield_on_share"] == pytest.approx(on / flown)
    assert 0 < shielded["shield_on_share"] < 1
    assert shielded["verdict"] in ("more", "fewer", "no detectable difference")
    assert set(out["signals"]) == {"tilt", "rate", "rotor_speed"}


def test_the_doc_block_summary_follows_the_verdicts(tmp_path, monkeypatch):
    rel = {"mean": -0.3, "ci95": [-0.35, -0.25], "pairs": 10}
    entry = lambda name, lost, verdict=None: {  # noqa: E731
        "name": name, "rule": None if verdict is None else {"name": name}, "lost": lost, "runs": 100,
        "per_seed": [lost], "shield_on_share": 0.1, "relative_change": {"rmse": rel, "chattering": rel},
        **({} if verdict is None else {"difference": {"mean": 0.01, "ci95": [0.0, 0.02]}, "verdict": verdict})}
    data = {"episodes": 100, "seeds_from": 3_000_000, "training_seeds": [0], "expert": {"lost": 1, "runs": 100},
            "shields": [entry("none", 1), entry("a", 5, "more"), entry("b", 0, "fewer"),
                        entry("c", 1, "no detectable difference"), entry("d", 6, "more")],
            "signals": {k: {"flown_p95": 1.0, "flown_p99": 2.0, "lost_tail_median": None, "lost_tail_max": math.nan}
                        for k in ("tilt", "rate", "rotor_speed")},
            "command": "python scripts/rotor_shield_study.py"}
    path = tmp_path / "study.json"
    path.write_text(json.dumps(data))
    monkeypatch.setattr(rotor_shield, "DATA", path)
    text = rotor_shield.markdown()
    assert "1 of the 4 rules lose fewer runs than the unshielded residual, 2 lose more, and 1 cannot be told apart" \
        in text
    assert "| no shield (the shipped residual) | 1 of 100 (1.00 %) |" in text
