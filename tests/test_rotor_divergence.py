"""agents.rotor_divergence: lost episodes of the rotor residual against the expert.

Claims checked: the counts, the paired difference and the overlap follow the per-run flags; the
verdict can come out "more", "fewer" or "no detectable difference"; a study on real episodes
counts what the evaluation's episodes say.
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.rotor_divergence import compare, study, verdict


def test_compare_counts_pairs_and_overlap():
    expert = np.array([True, False, False, True, False])
    residual = np.array([[True, False, True, False, False],
                         [False, False, True, False, False]])
    out = compare(expert, residual, [0, 100], list(range(10, 15)))
    assert out["expert"]["lost"] == 2 and out["expert"]["runs"] == 5
    assert out["residual"]["lost"] == 3 and out["residual"]["runs"] == 10
    assert [s["lost"] for s in out["per_seed"]] == [2, 1]
    # per episode: mean over seeds minus the expert's flag
    assert out["difference"]["mean"] == pytest.approx(np.mean([0.5 - 1, 0, 1, 0 - 1, 0]))
    assert out["overlap"] == {"both": 1, "residual_only": 2, "expert_only_saved_by_every_seed": 1,
                              "expert_lost_seeds": [10, 13]}
    with pytest.raises(ValueError, match="residual_lost must be"):
        compare(expert, residual[:, :4], [0, 100], list(range(5)))


def test_verdict_can_say_more_fewer_or_neither():
    n = 400
    none = np.zeros(n, dtype=bool)
    many = np.zeros(n, dtype=bool)
    many[::4] = True
    assert verdict(compare(none, many[None, :], [0], list(range(n)))["difference"]) == "more"
    assert verdict(compare(many, none[None, :], [0], list(range(n)))["difference"]) == "fewer"
    assert verdict(compare(many, many[None, :], [0], list(range(n)))["difference"]) == "no detectable difference"


def test_study_counts_the_evaluation_episodes():
    from agents.evaluate import evaluate_policy_on, load_pretrained_rotor, model_policy, zero_policy

    model, spec, seed, _ = load_pretrained_rotor()[0]
    kwargs = {**spec.env_kwargs, "duration": 0.3}
    out = study([(seed, model, spec)], spec.env_id, kwargs, episodes=4, seed=1_000_050)
    assert out["episodes"] == 4 and out["training_seeds"] == [seed]
    seeds = list(range(1_000_050, 1_000_054))
    eps, _ = evaluate_policy_on(spec.env_id, kwargs, seeds,
                                lambda env: model_policy(model, env.single_observation_space, spec.normalizer()))
    expert, _ = evaluate_policy_on(spec.env_id, kwargs, seeds, lambda env: zero_policy(env.action_space))
    assert out["residual"]["lost"] == sum(e.diverged for e in eps)
    assert out["expert"]["lost"] == sum(e.diverged for e in expert)
    assert out["relative_change"]["rmse"]["pairs"] == sum(not (a.diverged or b.diverged) for a, b in zip(eps, expert))
    with pytest.raises(ValueError, match="evaluation seeds must be"):
        study([(seed, model, spec)], spec.env_id, kwargs, episodes=2, seed=10)


@pytest.mark.parametrize("script", ["rotor_divergence_study.py", "rotor_geometric_tuning.py",
                                    "rotor_residual_analysis.py", "rotor_shield_study.py"])
def test_the_study_scripts_refuse_bad_input_with_status_2(script):
    import subprocess
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "scripts" / script
    proc = subprocess.run([sys.executable, str(path), "--episodes", "1"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and "--episodes must be at least 2" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_the_chance_that_an_equally_safe_residual_meets_the_target_is_the_binomial_sum():
    from agents.rotor_divergence import chance_of_no_more_lost

    # one expert episode, two residual runs: (1 - p)^2 when the expert flies its episode, else 1
    for p in (0.0, 0.3, 0.9, 1.0):
        assert chance_of_no_more_lost(p, 1, 2) == pytest.approx((1 - p) ** 3 + p, abs=1e-15)
    rng = np.random.default_rng(0)
    expert, residual = rng.binomial(50, 0.007, 200_000), rng.binomial(250, 0.007, 200_000)
    assert chance_of_no_more_lost(0.007, 50, 250) == pytest.approx(np.mean(residual / 250 <= expert / 50), abs=0.005)
    assert chance_of_no_more_lost(0.007, 50, 250) < 0.5  # (the report's sample decides little at this rate)


def test_the_draws_of_the_lost_episodes_say_whether_they_are_the_slow_motors():
    from agents.rotor_divergence import _draws_sentence, lost_draws

    tau = np.linspace(0.01, 0.08, 100)
    reference = np.array(["butterfly", "lissajous"] * 50, dtype=object)
    expert = np.zeros(100, dtype=bool)
    expert[[95, 99]] = True
    residual = np.zeros((2, 100), dtype=bool)
    residual[0, 97] = residual[1, 99] = True
    d = lost_draws(expert, residual, tau, reference)
    assert d["expert_lost_motor_tau"] == pytest.approx([tau[95], tau[99]])
    assert d["residual_lost_motor_tau"] == pytest.approx([tau[97], tau[99]])
    assert d["lost_references"] == {"lissajous": 4}
    assert d["share_at_least_lost_min"] == pytest.approx(0.05)
    assert "they are the slow motors" in _draws_sentence(d)
    residual[1, 2] = True  # a fast motor lost too (a butterfly episode)
    d = lost_draws(expert, residual, tau, reference)
    assert d["share_at_least_lost_min"] == pytest.approx(0.98)
    assert "not confined to the slow end" in _draws_sentence(d)
    assert d["lost_references"] == {"butterfly": 1, "lissajous": 4}


def test_episode_draws_are_the_plants_the_vector_env_draws():
    from agents.evaluate import load_pretrained_rotor
    from agents.rotor_divergence import episode_draws

    spec = load_pretrained_rotor()[0][1]
    seeds = [1_000_050, 1_000_051, 1_000_052]
    tau, reference = episode_draws(spec.env_id, spec.env_kwargs, seeds)
    assert tau.shape == (3,) and ((0.01 <= tau) & (tau <= 0.08)).all()
    assert set(reference) <= {"butterfly", "lissajous"}
    again, _ = episode_draws(spec.env_id, spec.env_kwargs, seeds[::-1])
    assert again[::-1].tolist() == tau.tolist()  # each episode's draw is its seed's
