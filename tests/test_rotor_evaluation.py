"""Multi-seed evaluation (relative_change, per_seed), the hand-written baselines and the rotor
benchmark's verdicts."""

from __future__ import annotations

import copy
from types import SimpleNamespace

import numpy as np
import pytest

from agents.baselines import lowpass_factory
from agents.evaluate import TrainedModel, evaluate_models, format_table
from agents.rotor_report import verdicts

ENV = "QuadRotorResidualBenchmark-v0"
SHORT = {"duration": 1.0}


class ConstantModel:
    """An SB3-like model whose deterministic action is a constant."""

    def __init__(self, value, width=49):
        self.value = np.asarray(value, dtype=np.float32)
        self.observation_space = SimpleNamespace(shape=(width,))

    def predict(self, obs, deterministic=True):
        return np.broadcast_to(self.value, (len(obs), self.value.size)).copy(), None


def test_zero_residual_models_change_nothing_and_every_key_is_there():
    models = [TrainedModel(ConstantModel(np.zeros(6)), None, s, f"m{s}") for s in (0, 100)]
    res = evaluate_models(ENV, SHORT, models, episodes=4, seed=1_000_000, baselines=("lowpass", "geometric"),
                          lowpass_alpha=1.0)
    assert set(res) >= {"episodes", "policies", "relative_change", "relative_change_to", "per_seed", "lowpass"}
    assert [r["seed"] for r in res["per_seed"]] == [0, 100]
    for key in ("rmse", "chattering", "max_error"):
        rc = res["relative_change"][key]
        assert rc["mean"] == 0.0 and rc["ci95"] == [0.0, 0.0] and rc["pairs"] == 2 * 4 - 2 * _diverged(res)
        assert res["relative_change_to"]["lowpass"][key]["mean"] == 0.0  # alpha = 1 is the expert
    assert res["policies"]["residual"]["rmse"]["mean"] == pytest.approx(res["policies"]["expert"]["rmse"]["mean"])
    assert "aggregate" in res["policies"]["residual"] and "iqm" in res["policies"]["residual"]["aggregate"]["rmse"]
    assert "residual / expert - 1" in format_table(res)


def _diverged(res):
    return int(round(res["policies"]["expert"]["diverged_share"] * res["episodes"]))


def test_a_harmful_residual_shows_a_positive_relative_change():
    models = [TrainedModel(ConstantModel([0.0, 0.0, 1.0, 0, 0, 0]), None, 0, "up")]
    res = evaluate_models(ENV, {"duration": 2.0, "residual_scale": 10.0}, models, episodes=3, seed=1_000_000)
    rc = res["relative_change"]["rmse"]
    assert rc["mean"] > 0.5 and rc["ci95"][0] > 0.0  # pushing up at 10 m/s^2 all the time: much worse
    big = res["largest_rmse_change"]  # one of the flown pairs, its change at least the mean
    assert big["label"][0] == 0 and big["label"][1] in range(1_000_000, 1_000_003) and big["change"] >= rc["mean"]
    assert big["change"] == pytest.approx(big["treatment"] / big["baseline"] - 1.0)


def test_lowpass_filters_the_expert_command():
    import gymnasium as gym

    import quad_env  # noqa: F401

    env = gym.make_vec(ENV, num_envs=2, vectorization_mode="vector_entry_point", **SHORT)
    obs, _ = env.reset(seed=3)
    policy = lowpass_factory(0.5)(env)
    scale = env.unwrapped.batch.config.action_scale
    first = policy(obs)
    np.testing.assert_array_equal(first, 0.0)  # y_0 = e_0
    e0 = env.unwrapped.batch.lanes.expert_acc.T.copy()
    obs, *_ = env.step(first)
    e1 = env.unwrapped.batch.lanes.expert_acc.T.copy()
    a = policy(obs)
    expected = np.clip((0.5 * e0 + 0.5 * e1 - e1) / scale, -1, 1)  # every channel has authority here
    np.testing.assert_allclose(a, expected, rtol=1e-6, atol=1e-7)
    assert np.any(a != 0.0)
    env.close()
    env = gym.make_vec(ENV, num_envs=1, vectorization_mode="vector_entry_point", residual_scale=[3, 3, 3, 0, 0, 0],
                       **SHORT)
    obs, _ = env.reset(seed=3)
    policy = lowpass_factory(0.5)(env)
    policy(obs)
    obs, *_ = env.step(np.zeros((1, 6)))
    np.testing.assert_array_equal(policy(obs)[:, 3:], 0.0)  # no authority: untouched
    env.close()


def _data(rmse_mean, ci, res_div=0.0, exp_div=0.0, chat=0.0, lowpass=-0.1, geometric=-0.1, wall=600):
    rel = {"mean": rmse_mean, "ci95": ci, "pairs": 50}
    return {"evaluation": {
        "policies": {"expert": {"diverged_share": exp_div}, "residual": {"diverged_share": res_div}},
        "relative_change": {"rmse": rel, "chattering": {"mean": chat, "ci95": [chat, chat], "pairs": 50}},
        "relative_change_to": {"lowpass": {"rmse": {"mean": lowpass, "ci95": [lowpass, lowpass]}},
                               "geometric": {"rmse": {"mean": geometric, "ci95": [geometric, geometric]}}}},
        "residual_sweep": [{"timesteps": 40000, "wall_seconds": wall}],
        "pure_sweep": [{"timesteps": 40000, "wall_seconds": wall}]}


def test_verdicts_can_come_out_either_way():
    good = {t: v for t, _, v in verdicts(_data(-0.3, [-0.35, -0.2]))}
    assert set(good.values()) == {"met"}
    bad = verdicts(_data(-0.3, [-0.4, -0.05], res_div=0.1, chat=0.2, lowpass=0.1, geometric=0.3, wall=3000))
    assert [v for _, _, v in bad] == ["not met"] * 7
    tuned = {t: v for t, _, v in verdicts({**_data(-0.3, [-0.35, -0.2]), "tuned_geometric": {
        "mean": 0.2, "ci95": [0.1, 0.3], "pairs": 50}})}
    assert len(tuned) == 8 and [v for t, v in tuned.items() if "tuned" in t] == ["not met"]
    unpaired = {t: v for t, _, v in verdicts({**_data(-0.3, [-0.35, -0.2]), "tuned_geometric": {
        "mean": None, "ci95": [None, None], "pairs": 0}})}  # no episode flown by both
    assert [v for t, v in unpaired.items() if "tuned" in t] == ["not met"]
    d = _data(-0.2, [-0.3, -0.15])
    assert verdicts(d)[0][2] == "not met"  # -20 % misses -25 %
    d2 = copy.deepcopy(d)
    d2["evaluation"]["relative_change"]["rmse"]["mean"] = None
    assert verdicts(d2)[0][2] == "not met"


def test_pretrained_rotor_policies_are_the_five_seeds(capsys):
    import json

    from quad_env.cli import main

    code = main(["evaluate", "--pretrained", "rotor", "--episodes", "2", "--json", "--env-kwargs", "duration=1.0"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert [r["seed"] for r in result["per_seed"]] == [0, 100, 200, 300, 400]
    assert set(result["relative_change"]) == {"rmse", "chattering", "max_error"}
    with pytest.raises(SystemExit) as exc:  # argparse's choices: usage line and status 2
        main(["evaluate", "--pretrained", "moon"])
    assert exc.value.code == 2


def test_geometric_gains_are_critically_damped_loops_and_the_preset_is_on_the_grid():
    from agents.baselines import GEOMETRIC_GRID, geometric_env_kwargs, geometric_gains
    from agents.rotor_geometric import PRESET
    from controllers.geometric import GAINS

    assert geometric_gains(PRESET["position"], PRESET["attitude"], PRESET["filter"]) == GAINS["crazyflie"]
    assert all(PRESET[k] in GEOMETRIC_GRID[k] for k in PRESET)
    g = geometric_gains(3.0, 12.0, 20.0)
    assert g["kv"] ** 2 == 4 * g["kx"] and g["kw"] ** 2 == 4 * g["kr"]
    assert geometric_env_kwargs({"duration": 1.0}, g) == {"duration": 1.0, "expert": "geometric", "expert_kwargs": g}
    assert geometric_env_kwargs({})["expert_kwargs"] == {}


def test_tune_geometric_applies_the_lowpass_rule():
    from agents.baselines import geometric_gains, tune_geometric

    grid = {"position": (2.0, 10.0), "attitude": (40.0,), "filter": (35.0,)}
    out = tune_geometric(ENV, SHORT, grid=grid, seeds=(500_000, 500_001, 500_002))
    assert [(r["position"], r["attitude"], r["filter"]) for r in out["table"]] == [(2.0, 40.0, 35.0),
                                                                                   (10.0, 40.0, 35.0)]
    ok = [r for r in out["table"] if r["rmse"] is not None and r["diverged"] <= out["expert_diverged"]]
    if ok:
        best = min(ok, key=lambda r: r["rmse"])
        assert out["gains"] == geometric_gains(best["position"], best["attitude"], best["filter"])
    else:
        assert out["gains"] is None and out["bandwidths"] is None
    assert out["seeds"] == [500_000, 500_002]


def test_evaluate_models_flies_the_given_geometric_gains():
    from agents.baselines import geometric_gains

    models = [TrainedModel(ConstantModel(np.zeros(6)), None, 0, "m0")]
    slow = geometric_gains(2.0, 16.0, 20.0)
    a = evaluate_models(ENV, SHORT, models, episodes=2, seed=1_000_000, baselines=("geometric",))
    b = evaluate_models(ENV, SHORT, models, episodes=2, seed=1_000_000, baselines=("geometric",),
                        geometric_gains=slow)
    assert a["geometric"] == {"gains": None} and b["geometric"] == {"gains": slow}
    assert a["policies"]["geometric"] != b["policies"]["geometric"]


def test_geometric_study_block_says_when_nothing_qualifies(tmp_path, monkeypatch):
    import json

    from agents import rotor_geometric

    row = {"position": 10.0, "attitude": 40.0, "filter": 35.0, "rmse": 0.02, "diverged": 9}
    data = {"tuning": {"gains": None, "bandwidths": None, "seeds": [500_000, 500_031], "expert_diverged": 1,
                       "expert_rmse": 0.08, "table": [row]}, "evaluation": None, "command": "x"}
    path = tmp_path / "g.json"
    path.write_text(json.dumps(data))
    monkeypatch.setattr(rotor_geometric, "DATA", path)
    text = rotor_geometric.markdown()
    assert "0 of the 1 settings lose no more episodes" in text and "None qualifies" in text
    assert "| preset | 10 / 40 / 35 | 9 | 0.020 |" in text
    # a setting qualifies, but no held-out episode is flown by both it and a residual
    good = {"position": 2.0, "attitude": 16.0, "filter": 20.0, "rmse": 0.4, "diverged": 1}
    data["tuning"].update(gains={"kx": 4.0}, bandwidths={"position": 2.0, "attitude": 16.0, "filter": 20.0},
                          table=[row, good])
    data["evaluation"] = {"episodes": 50, "policies": {"geometric": {"diverged_share": 1.0, "rmse": {"mean": None}},
                                                       "expert": {"diverged_share": 0.0, "rmse": {"mean": 0.08}}},
                          "relative_change_to": {"geometric": {"rmse": {"mean": None, "ci95": [None, None],
                                                                        "pairs": 0}}}}
    path.write_text(json.dumps(data))
    text = rotor_geometric.markdown()
    assert "The selected one is 2 / 16 / 20" in text and "it loses 100% (the expert 0%)" in text
    assert "there is no paired comparison" in text


def test_carry_pure_rl_takes_pure_rl_from_an_earlier_report_on_the_same_episodes_only():
    """scripts/rotor_benchmark_report.py --pure-from: pure RL's policy row and per-seed rows come
    from the earlier report unchanged, the residual's and the baselines' from the new evaluation;
    a different episode count, an evaluation with pure RL already, or an earlier report without
    it are errors."""
    from agents.rotor_report import carry_pure_rl

    earlier = {"evaluation": {"episodes": 50,
                              "policies": {"expert": {"rmse": 1.0}, "residual": {"rmse": 0.5},
                                           "pure_rl": {"rmse": 9.0}},
                              "pure_rl_per_seed": [{"seed": 0, "pure_rl": {"rmse": 9.0}}]}}
    new = {"episodes": 50, "policies": {"expert": {"rmse": 1.0}, "residual": {"rmse": 0.4}},
           "relative_change": {"rmse": {"mean": -0.6}}}
    out = carry_pure_rl(new, earlier)
    assert out["policies"]["residual"] == {"rmse": 0.4} and out["relative_change"] == new["relative_change"]
    assert out["policies"]["pure_rl"] == {"rmse": 9.0}
    assert out["pure_rl_per_seed"] == earlier["evaluation"]["pure_rl_per_seed"]
    assert "pure_rl" not in new["policies"]  # (the new evaluation is not changed in place)
    with pytest.raises(ValueError, match="episodes"):
        carry_pure_rl({**new, "episodes": 20}, earlier)
    with pytest.raises(ValueError, match="already"):
        carry_pure_rl(out, earlier)
    bare = copy.deepcopy(earlier)
    del bare["evaluation"]["policies"]["pure_rl"]
    with pytest.raises(ValueError, match="no pure-RL"):
        carry_pure_rl(new, bare)
