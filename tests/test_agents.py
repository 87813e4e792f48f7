"""Residual-RL agents: smoke training, save/load, zero residual = expert, evaluation JSON, resume.

Kept short: one-second episodes of the residual benchmark, a few hundred training steps.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

from agents.config import (  # noqa: E402
    EVAL_SEED_BASE,
    HELDOUT_SEED_BASE,
    TrainConfig,
    merge_env_kwargs,
    parse_key_values,
    resolve_hyperparams,
)
from agents.evaluate import METRIC_KEYS, evaluate, run_episodes, zero_policy  # noqa: E402
from agents.residual import build_model, load_model  # noqa: E402
from agents.train import read_evaluations, selection_key, train  # noqa: E402
from quad_env.cli import main  # noqa: E402

ENV_ID = "QuadTrackingResidual-v0"
# the residual benchmark, with one-second episodes so that the tests stay short
SHORT = {"preset": "residual-benchmark", "duration": 1.0}
SMOKE = {
    "sac": {"learning_starts": 100, "batch_size": 32, "buffer_size": 2000},
    "td3": {"learning_starts": 100, "batch_size": 32, "buffer_size": 2000},
    "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 2},
}


def _config(tmp_path, algo="sac", timesteps=300, name=None, **kw):
    hyper = resolve_hyperparams(algo, ENV_ID, SMOKE[algo])
    env_kwargs = merge_env_kwargs(hyper, SHORT)  # the YAML's reward and authority + the short benchmark
    return TrainConfig(algo=algo, env_id=ENV_ID, env_kwargs=env_kwargs, timesteps=timesteps, seed=0, n_envs=2,
                       out=str(tmp_path / (name or algo)), hyperparams=hyper, eval_freq=200, eval_episodes=2,
                       progress=False, **kw)


def _vector_env(n):
    from agents.environments import make_vector_env

    return make_vector_env(ENV_ID, n, SHORT)


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory):
    """One short SAC run shared by the tests that need a trained model."""
    tmp = tmp_path_factory.mktemp("sac")
    config = _config(tmp, "sac", timesteps=300)
    summary = train(config)
    return config, summary


# --------------------------------------------------------------------------------------
# Training
# --------------------------------------------------------------------------------------
def test_smoke_training_sac_writes_the_run_folder(sac_run):
    config, summary = sac_run
    out = __import__("pathlib").Path(config.out)
    assert summary["steps"] == 300
    for name in ("config.yml", "best_model.zip", "final_model.zip", "evaluations.csv", "checkpoints/latest.json"):
        assert (out / name).exists(), name
    assert any((out / "tb").rglob("events.out.tfevents.*"))
    saved = TrainConfig.load(out / "config.yml")
    assert saved.hyperparams == config.hyperparams and saved.env_kwargs == config.env_kwargs
    assert saved.env_kwargs["preset"] == "residual-benchmark" and saved.hyperparams["frame_stack"] == 2
    side = json.loads((out / "best_model.json").read_text())  # what evaluation needs to feed the policy
    assert side["env_kwargs"] == config.env_kwargs and side["frame_stack"] == 2
    assert len(side["obs_normalization"]["mean"]) == 2 * 45
    rows = read_evaluations(out / "evaluations.csv")
    assert [r["steps"] for r in rows] == [0, 200, 300]
    assert all(np.isfinite(r["rmse_mean"]) for r in rows)
    latest = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert latest["steps"] == 300 and (out / "checkpoints" / latest["replay_buffer"]).exists()
    # the blocks the shipped JSON publishes are written by train itself
    for name in ("best_model.json", "final_model.json"):
        training = json.loads((out / name).read_text())["training"]
        assert training["total_steps"] == 300 and training["wall_clock_s"] > 0
        assert training["selected"].startswith(name.replace(".json", ".zip"))
    assert side["evaluation_during_training"]["steps"] in [r["steps"] for r in rows]
    best = min(rows, key=selection_key)  # (the first of equal keys: a later one must be strictly better)
    assert side["evaluation_during_training"]["steps"] == best["steps"]


def test_selection_prefers_fewer_diverged_episodes_over_a_higher_return():
    """An episode that diverges early stops paying the per-step costs, so by return alone a
    policy that loses episodes can rank first; the selection ranks the diverged share first."""
    safe = {"diverged_share": 0.0, "return_mean": -130.0}
    losing = {"diverged_share": 0.1, "return_mean": -120.0}
    better = {"diverged_share": 0.0, "return_mean": -125.0}
    assert min([losing, safe, better], key=selection_key) is better
    assert selection_key(safe) < selection_key(losing)


def test_the_train_command_records_its_command_line(tmp_path):
    out = tmp_path / "cli"
    argv = ["train", "--algo", "sac", "--env", ENV_ID, "--timesteps", "100", "--n-envs", "1", "--eval-freq", "100",
            "--eval-episodes", "1", "--no-progress", "--out", str(out), "--hyperparams", "learning_starts=50",
            "batch_size=16", "--env-kwargs", "duration=0.5"]
    assert main(argv) == 0
    assert json.loads((out / "final_model.json").read_text())["training"]["command"] == "quadtrack " + " ".join(argv)


def test_training_env_kwargs_reach_the_training_environments_alone(tmp_path, monkeypatch):
    """``train_env_kwargs`` (domain randomisation for training): merged over ``env_kwargs`` for
    the training environments; the evaluation environments, the saved policy's environment and
    the config's ``env_kwargs`` stay the task's; the training block says what trained it."""
    import agents.environments as environments

    made = {"training": [], "evaluation": []}
    make_training, make_vector = environments.make_training_vec_env, environments.make_vector_env

    def training(env_id, n_envs, seed, env_kwargs=None, **kw):
        made["training"].append(dict(env_kwargs))
        return make_training(env_id, n_envs, seed, env_kwargs, **kw)

    def evaluation(env_id, n, env_kwargs=None):
        made["evaluation"].append(dict(env_kwargs))
        return make_vector(env_id, n, env_kwargs)

    monkeypatch.setattr(environments, "make_training_vec_env", training)
    monkeypatch.setattr(environments, "make_vector_env", evaluation)
    wider = {"mass_scale": [0.7, 1.3], "reward_weights": {"position": 1.0}}
    config = _config(tmp_path, "sac", timesteps=200, train_env_kwargs=wider)
    train(config)
    task = config.env_kwargs
    assert made["training"] == [{**task, "mass_scale": [0.7, 1.3],
                                 "reward_weights": {**task["reward_weights"], "position": 1.0}}]
    assert made["evaluation"] == [task] and "mass_scale" not in task
    out = tmp_path / "sac"
    assert TrainConfig.load(out / "config.yml").train_env_kwargs == wider
    for name in ("best_model.json", "final_model.json"):
        side = json.loads((out / name).read_text())
        assert side["env_kwargs"] == task and side["training"]["train_env_kwargs"] == wider
    with pytest.raises(ValueError, match="mapping"):
        TrainConfig(train_env_kwargs=[1]).validate()


def test_the_train_command_refuses_bad_training_env_kwargs(tmp_path, capsys):
    out = tmp_path / "bad"
    assert main(["train", "--env", ENV_ID, "--timesteps", "100", "--out", str(out),
                 "--train-env-kwargs", "mass_scal=[0.7,1.3]"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "mass_scal" in err and "Traceback" not in err and not out.exists()


def test_the_train_command_refuses_a_run_folder_it_cannot_make_before_training(tmp_path, capsys, monkeypatch):
    import agents.train

    def refuse(*args, **kwargs):
        raise AssertionError("training started although --out cannot be made")

    monkeypatch.setattr(agents.train, "train", refuse)
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    for out, words in ((blocked / "run", "cannot create folder"), (blocked, "exists and is not a folder")):
        assert main(["train", "--env", ENV_ID, "--timesteps", "100", "--out", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("quadtrack train: error: --out") and words in err, err
        assert "Traceback" not in err


BAD_HYPERPARAMS = ["foo=1", "normalize=foo", "normalize={foo: 1}", "residual_init_std=0", "warmup_noise_std=-1",
                   "policy_kwargs={foo: 1}", "frame_stack=abc", "frame_stack=0", "gamma=abc", "learning_rate=-1",
                   # SB3 refused these with an AssertionError (a traceback), or only once training had
                   # started (the run folder made), or not at all in a short run (tau=abc)
                   "learning_rate=abc", "policy_kwargs={net_arch: abc}", "policy_kwargs=abc", "batch_size=-1",
                   "batch_size=2.5", "train_freq=0", "tau=abc", "tau=2", "gradient_steps=abc", "buffer_size=0",
                   "learning_starts=-1", "ent_coef=abc", "ent_coef=auto_x", "target_update_interval=0"]


def test_the_train_command_refuses_bad_hyperparameters_before_making_the_run_folder(tmp_path, capsys, monkeypatch):
    """Hyperparameters the run would refuse only once started (its own keys, the algorithm's
    constructor) are refused with the rest of the input: one line, status 2, no folder, so
    that the same --out takes the corrected command."""
    import agents.train

    def refuse(*args, **kwargs):
        raise AssertionError("training started with bad hyperparameters")

    monkeypatch.setattr(agents.train, "train", refuse)
    out = tmp_path / "run"
    for item in BAD_HYPERPARAMS:
        code = main(["train", "--env", "QuadResidualBenchmark-v0", "--timesteps", "100", "--n-envs", "1",
                     "--hyperparams", item, "--out", str(out), "--no-progress"])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, (item, err)
        assert err.startswith("quadtrack train: error: "), err
        assert item.split("=")[0] in err or "bad hyperparameters" in err, err
        assert not out.exists(), item
    code = main(["train", "--env", "QuadResidualBenchmark-v0", "--timesteps", "100", "--n-envs", "1",
                 "--device", "nosuch", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("quadtrack train: error: unknown device 'nosuch'") and not out.exists()
    # the library's train() builds the model before it makes the folder
    config = _config(tmp_path, "sac", timesteps=100, name="lib")
    config.hyperparams["policy_kwargs"] = {"foo": 1}
    with pytest.raises(ValueError, match="bad hyperparameters"):
        train(config)
    assert not (tmp_path / "lib").exists()


@pytest.mark.parametrize("algo", ["td3", "ppo"])
def test_smoke_training_td3_ppo(tmp_path, algo):
    config = _config(tmp_path, algo, timesteps=256)
    summary = train(config)
    assert summary["steps"] >= 256
    from agents.policy import load_policy, model_policy

    model, spec = load_policy(tmp_path / algo / "final_model.zip")
    assert spec.algo == algo and model.num_timesteps == summary["steps"]
    env = _vector_env(2)
    obs, _ = env.reset(seed=[HELDOUT_SEED_BASE, HELDOUT_SEED_BASE + 1])
    action = model_policy(model, env.single_observation_space, spec.normalizer())(obs)
    assert action.shape == (2, 6) and np.all(np.abs(action) <= 1)
    env.close()


def test_resume_continues_the_step_count(sac_run, tmp_path):
    import shutil

    config, _ = sac_run
    run = tmp_path / "resumed"
    shutil.copytree(config.out, run)
    assert main(["train", "--out", str(run), "--resume", "--timesteps", "500", "--no-progress"]) == 0
    latest = json.loads((run / "checkpoints" / "latest.json").read_text())
    assert latest["steps"] == 500 and latest["starts"] == 1
    model = load_model(run / "checkpoints" / latest["model"])
    assert model.num_timesteps == 500
    model.load_replay_buffer(run / "checkpoints" / latest["replay_buffer"])
    assert model.replay_buffer.pos * model.replay_buffer.n_envs == 500  # no transition lost
    steps = [r["steps"] for r in read_evaluations(run / "evaluations.csv")]
    assert steps == [0, 200, 300, 400, 500]
    # a finished run cannot be resumed without more steps; a fresh run cannot overwrite it
    assert main(["train", "--out", str(run), "--resume", "--no-progress"]) == 2
    assert main(["train", "--out", str(run), "--timesteps", "100", "--no-progress"]) == 2
    assert main(["train", "--out", str(tmp_path / "empty"), "--resume", "--no-progress"]) == 2


def test_resume_refuses_the_options_that_define_a_run(sac_run, tmp_path, capsys):
    """--resume goes on with the run's config.yml: an option that would change the run is
    refused (even one given with its default value), not silently ignored."""
    import shutil

    config, _ = sac_run
    run = tmp_path / "resumed"
    shutil.copytree(config.out, run)
    argv = ["train", "--out", str(run), "--resume", "--timesteps", "400", "--no-progress", "--algo", "td3",
            "--hyperparams", "learning_rate=0.1", "--eval-freq", "50", "--seed", "0"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "drop --algo, --seed, --hyperparams, --eval-freq" in err, err
    assert json.loads((run / "checkpoints" / "latest.json").read_text())["steps"] == 300  # nothing ran


def test_an_interrupted_run_keeps_what_it_collected_and_resumes(tmp_path, monkeypatch):
    from agents.residual import ResidualSAC

    original = ResidualSAC.train

    def interrupted_train(self, *args, **kwargs):
        if self.num_timesteps >= 250:
            raise KeyboardInterrupt
        return original(self, *args, **kwargs)

    monkeypatch.setattr(ResidualSAC, "train", interrupted_train)
    config = _config(tmp_path, "sac", timesteps=400, name="interrupted")
    with pytest.raises(KeyboardInterrupt):
        train(config)
    out = tmp_path / "interrupted"
    latest = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert latest["steps"] >= 250
    # a save that died before latest.json was replaced leaves stray files: they are ignored
    (out / "checkpoints" / "model_999.zip").write_bytes(b"not a zip")
    monkeypatch.setattr(ResidualSAC, "train", original)
    assert main(["train", "--out", str(out), "--resume", "--no-progress"]) == 0
    model = load_model(out / "final_model.zip")
    assert model.num_timesteps == 400
    model.load_replay_buffer(out / "checkpoints" / json.loads((out / "checkpoints" / "latest.json").read_text())
                             ["replay_buffer"])
    assert model.replay_buffer.pos * model.replay_buffer.n_envs == 400


@pytest.fixture(scope="module")
def scheduled_run(tmp_path_factory):
    """A short run whose checkpoints (every 100 steps) fall between its evaluations (every 200);
    the steps of each save_checkpoint call are recorded."""
    import agents.train

    config = _config(tmp_path_factory.mktemp("scheduled"), "sac", timesteps=300, checkpoint_freq=100)
    saved, original = [], agents.train.save_checkpoint

    def recording(model, *args, **kwargs):
        saved.append(int(model.num_timesteps))
        return original(model, *args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(agents.train, "save_checkpoint", recording)
        train(config)
    return config, saved


def test_checkpoints_are_taken_every_checkpoint_freq_steps_between_evaluations(scheduled_run):
    from pathlib import Path

    config, saved = scheduled_run
    assert saved == [100, 200, 300]
    assert [r["steps"] for r in read_evaluations(Path(config.out) / "evaluations.csv")] == [0, 200, 300]
    ckpt = Path(config.out) / "checkpoints"  # only the last checkpoint's files are kept
    assert sorted(p.name for p in ckpt.iterdir()) == ["latest.json", "model_300.json", "model_300.zip",
                                                      "replay_buffer_300.pkl", "vec_normalize_300.pkl"]


def test_every_evaluation_reaches_tensorboard_at_its_step(scheduled_run):
    from pathlib import Path

    event_accumulator = pytest.importorskip("tensorboard.backend.event_processing.event_accumulator")
    config, _ = scheduled_run
    (folder,) = {p.parent for p in (Path(config.out) / "tb").rglob("events.out.tfevents.*")}
    events = event_accumulator.EventAccumulator(str(folder))
    events.Reload()
    for tag in ("eval/mean_reward", "eval/rmse", "eval/chattering", "eval/diverged_share"):
        assert [e.step for e in events.Scalars(tag)] == [0, 200, 300], tag
    returns = [r["return_mean"] for r in read_evaluations(Path(config.out) / "evaluations.csv")]
    np.testing.assert_allclose([e.value for e in events.Scalars("eval/mean_reward")], returns, rtol=1e-6)


# --------------------------------------------------------------------------------------
# Residual practice# --------------------------------------------------------------------------------------
# Residual practice
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("algo", ["sac", "td3", "ppo"])
def test_zero_initialised_actor_outputs_a_zero_residual(algo):
    from agents.environments import make_training_vec_env

    env = make_training_vec_env(ENV_ID, 1, 0, SHORT)
    model = build_model(algo, env, resolve_hyperparams(algo, ENV_ID, SMOKE[algo]), seed=0)
    obs = np.random.default_rng(0).uniform(-1, 1, (8,) + env.observation_space.shape).astype(np.float32)
    action, _ = model.predict(obs, deterministic=True)
    assert np.array_equal(action, np.zeros_like(action))
    env.close()


def test_warmup_is_a_small_noise_around_zero_not_uniform():
    from agents.environments import make_training_vec_env

    env = make_training_vec_env(ENV_ID, 4, 0, SHORT)
    hyper = resolve_hyperparams("sac", ENV_ID, {"learning_starts": 10_000, "warmup_noise_std": 0.05})
    model = build_model("sac", env, hyper, seed=0)
    actions = np.concatenate([model._sample_action(10_000, None, 4)[0] for _ in range(200)])
    assert abs(actions.mean()) < 0.01 and 0.04 < actions.std() < 0.06
    model.warmup = "uniform"  # SB3's behaviour, for contrast
    actions = np.concatenate([model._sample_action(10_000, None, 4)[0] for _ in range(200)])
    assert actions.std() > 0.5
    env.close()


def test_save_load_predict_round_trip(sac_run, tmp_path):
    config, _ = sac_run
    model = load_model(__import__("pathlib").Path(config.out) / "final_model.zip")
    obs = np.random.default_rng(1).uniform(-1, 1, (5,) + model.observation_space.shape).astype(np.float32)
    before, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "copy.zip")
    again = load_model(tmp_path / "copy.zip")
    after, _ = again.predict(obs, deterministic=True)
    np.testing.assert_array_equal(before, after)
    assert again.warmup == "zero" and again.num_timesteps == model.num_timesteps


# --------------------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------------------
def test_evaluation_with_a_zero_residual_equals_the_expert():
    from agents.environments import make_training_vec_env

    env = make_training_vec_env(ENV_ID, 1, 0, SHORT)
    model = build_model("sac", env, resolve_hyperparams("sac", ENV_ID), seed=0)
    result = evaluate(ENV_ID, SHORT, model, episodes=3)
    assert result["policies"]["residual"] == result["policies"]["expert"]
    # the comparison can fail: a constant residual changes the episodes
    import torch

    with torch.no_grad():
        model.actor.mu.bias.fill_(0.5)
    result = evaluate(ENV_ID, SHORT, model, episodes=3)
    assert result["policies"]["residual"]["rmse"] != result["policies"]["expert"]["rmse"]
    env.close()


def test_evaluation_feeds_the_policy_as_training_did():
    """Frame stacking and frozen VecNormalize statistics on the evaluation side equal SB3's wrappers."""
    from agents.environments import make_training_vec_env, normalize_options
    from agents.policy import ObsNormalizer, model_policy

    seed = HELDOUT_SEED_BASE
    venv = make_training_vec_env(ENV_ID, 2, seed, SHORT, frame_stack=2, normalize=normalize_options(True))
    model = build_model("sac", venv, resolve_hyperparams("sac", ENV_ID, {"residual_zero_init": False}), seed=0)
    obs = venv.reset()
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-0.2, 0.2, (2, 6)).astype(np.float32) for _ in range(30)]
    for a in actions[:10]:  # move the running statistics away from (0, 1)
        obs, *_ = venv.step(a)
    venv.training = False
    normalizer = ObsNormalizer.from_vec_normalize(venv)
    assert not np.allclose(normalizer.mean, 0.0)
    # replay the same episodes from their start on the evaluation side
    venv.seed(seed)
    obs = venv.reset()
    env = _vector_env(2)
    raw, _ = env.reset(seed=[seed, seed + 1])
    policy = model_policy(model, env.single_observation_space, normalizer)
    for a in actions:
        expected, _ = model.predict(obs, deterministic=True)
        np.testing.assert_allclose(policy(raw), expected, atol=1e-6)
        obs, *_ = venv.step(a)
        raw, *_ = env.step(a)
    venv.close()
    env.close()


def test_episode_records_come_from_info():
    env = _vector_env(2)
    seeds = [HELDOUT_SEED_BASE, HELDOUT_SEED_BASE + 1]
    episodes = run_episodes(env, seeds, zero_policy(env.action_space))
    for ep in episodes:
        assert ep.error.shape == (100, 6) and ep.control.shape == (100, 6) and not ep.diverged
    again = run_episodes(env, seeds, zero_policy(env.action_space))
    np.testing.assert_array_equal(episodes[1].control, again[1].control)  # seeded episodes repeat
    assert not np.array_equal(episodes[0].error, episodes[1].error)
    env.close()


def test_evaluate_json_has_the_documented_fields(sac_run, capsys):
    config, _ = sac_run
    model = f"{config.out}/best_model.zip"
    code = main(["evaluate", "--model", model, "--episodes", "2", "--json", "--env-kwargs", "duration=1.0"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) == {"episodes", "policies", "relative_change", "per_seed", "largest_rmse_change"}
    assert result["episodes"] == 2
    assert set(result["policies"]) == {"expert", "residual"}
    assert set(result["relative_change"]) == {"rmse", "chattering", "max_error"}
    assert {"mean", "ci95"} <= set(result["relative_change"]["rmse"]) and len(result["per_seed"]) == 1
    for name, stats in result["policies"].items():
        assert set(stats) == set(METRIC_KEYS) | {"diverged_share"} | ({"aggregate"} if name == "residual" else set())
        for key in METRIC_KEYS:
            assert set(stats[key]) == {"mean", "std"} and stats[key]["mean"] >= 0
        assert 0.0 <= stats["diverged_share"] <= 1.0
    # pure RL only when given (here: the same zip flown on QuadTracking-v0 would not fit its
    # observation, so train a tiny pure-RL model)
    code = main(["evaluate", "--model", model, "--episodes", "2"])
    assert code == 0
    assert "residual vs expert" in capsys.readouterr().out


def test_evaluate_several_models_reports_per_seed_and_pooled(sac_run, capsys, monkeypatch):
    config, _ = sac_run
    best, final = f"{config.out}/best_model.zip", f"{config.out}/final_model.zip"
    code = main(["evaluate", "--model", best, final, "--episodes", "2", "--json", "--env-kwargs", "duration=1.0",
                 "--baselines", "lowpass", "--lowpass-alpha", "0.5"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert len(result["per_seed"]) == 2 and set(result["relative_change_to"]) == {"lowpass"}
    assert result["lowpass"] == {"alpha": 0.5} and "lowpass" in result["policies"]
    assert result["relative_change"]["rmse"]["pairs"] <= 4
    assert main(["evaluate", "--model", best, "--baselines", "magic"]) == 2
    assert main(["evaluate", "--model", best, final, "--record"]) == 2
    assert main(["evaluate", "--model", best, "--lowpass-alpha", "1.5"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 3
    # the geometric baseline flies the rotor plant only: refused with the input on this paper-plant
    # environment (it was a traceback from evaluate_models, once the evaluation had begun)
    import agents.evaluate

    def refuse(*args, **kwargs):
        raise AssertionError("the evaluation started with a baseline its environment cannot fly")

    monkeypatch.setattr(agents.evaluate, "evaluate_models", refuse)
    assert main(["evaluate", "--model", best, "--baselines", "geometric", "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--baselines geometric on " in err and "rotors only" in err, err


def test_evaluate_pure_rl(tmp_path, capsys):
    # a pure-RL model that has not learned yet and commands hover (zero output): it stays in
    # the safe box for the short episodes, so its metrics exist
    hyper = resolve_hyperparams("sac", "QuadTracking-v0", {**SMOKE["sac"], "learning_starts": 1000,
                                                           "residual_zero_init": True, "warmup": "zero"})
    config = TrainConfig(algo="sac", env_id="QuadTracking-v0", env_kwargs=dict(SHORT), timesteps=100, n_envs=1,
                         out=str(tmp_path / "pure"), hyperparams=hyper, eval_freq=100, eval_episodes=1,
                         progress=False)
    train(config)
    res = tmp_path / "residual.zip"
    from agents.environments import make_training_vec_env

    env = make_training_vec_env(ENV_ID, 1, 0, SHORT)
    build_model("sac", env, resolve_hyperparams("sac", ENV_ID), seed=0).save(res)
    env.close()
    code = main(["evaluate", "--model", str(res), "--pure-rl", str(tmp_path / "pure" / "final_model.zip"),
                 "--episodes", "3", "--json", "--env-kwargs", "preset=residual-benchmark", "duration=1.0"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["policies"]) == {"expert", "residual", "pure_rl"}
    pure = result["policies"]["pure_rl"]
    assert pure["diverged_share"] < 1 and pure["rmse"]["std"] > 0  # the randomised benchmark episodes


def _plain_sb3_model(path, frame_stack=1):
    """A Stable-Baselines3 zip without a sidecar (saved by SB3 itself, not by quadtrack train)."""
    from stable_baselines3 import SAC

    from agents.environments import make_training_vec_env

    env = make_training_vec_env(ENV_ID, 1, 0, SHORT, frame_stack=frame_stack)
    SAC("MlpPolicy", env, seed=0, buffer_size=100).save(path)
    env.close()
    return str(path)


def test_evaluate_flies_a_plain_model_beside_a_described_one(sac_run, tmp_path, capsys):
    """A model without a sidecar, given with one that has it, flies the described model's
    environment (the sidecars that exist must agree)."""
    config, _ = sac_run
    plain = _plain_sb3_model(tmp_path / "plain.zip", frame_stack=2)  # (the described model's observation)
    best = f"{config.out}/best_model.zip"
    code = main(["evaluate", "--model", plain, best, "--episodes", "2", "--json", "--env-kwargs", "duration=1.0"])
    assert code == 0, capsys.readouterr().err
    result = json.loads(capsys.readouterr().out)
    assert [s["model"] for s in result["per_seed"]] == [plain, best]


def test_evaluate_refuses_a_model_that_does_not_fit_its_environment_before_flying(tmp_path, capsys, monkeypatch):
    import agents.evaluate

    def refuse(*args, **kwargs):
        raise AssertionError("episodes flown with a model that does not fit")

    monkeypatch.setattr(agents.evaluate, "evaluate_models", refuse)
    residual = _plain_sb3_model(tmp_path / "residual.zip")
    for argv in (["--model", residual, "--env", "QuadTracking-v0"],  # a residual model on the tracking env
                 ["--model", residual, "--pure-rl", residual]):  # a residual model as the pure-RL one
        assert main(["evaluate", *argv, "--episodes", "2"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err and "does not fit QuadTracking-v0" in err, err


def test_evaluate_record_writes_the_result_and_command_beside_the_model(sac_run, tmp_path, capsys):
    import shutil

    config, _ = sac_run
    model = tmp_path / "best_model.zip"
    shutil.copyfile(f"{config.out}/best_model.zip", model)
    shutil.copyfile(f"{config.out}/best_model.json", tmp_path / "best_model.json")
    argv = ["evaluate", "--model", str(model), "--episodes", "2", "--json", "--record", "--env-kwargs", "duration=1.0"]
    assert main(argv) == 0
    printed = json.loads(capsys.readouterr().out)
    block = json.loads((tmp_path / "best_model.json").read_text())["held_out_evaluation"]
    assert block["command"] == "quadtrack " + " ".join(argv)
    assert block["result"] == printed and block["seed"] == HELDOUT_SEED_BASE
    assert block["models"]["residual"]["total_steps"] == 300  # the training block of the evaluated model
    assert main(["evaluate", "--pretrained", "--record"]) == 2  # the shipped JSON is written by its script


def test_bad_input_exits_with_status_2(sac_run, capsys):
    config, _ = sac_run
    model = f"{config.out}/best_model.zip"
    assert main(["evaluate", "--model", model, "--seed", "5"]) == 2  # not held out
    assert main(["evaluate", "--model", model, "--env-kwargs", "nonsense"]) == 2
    assert main(["evaluate", "--model", str(config.out) + "/missing.zip"]) == 2
    assert main(["train", "--algo", "sac", "--hyperparams", "warmup=sideways", "--out", "x"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 4


# --------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------
def test_key_values_are_yaml_never_python():
    parsed = parse_key_values(["n=3", "x=0.5", "r=butterfly", "a=[64, 64]", "p={net_arch: [32, 32]}",
                               "evil=__import__('os').system('true')"])
    assert parsed == {"n": 3, "x": 0.5, "r": "butterfly", "a": [64, 64], "p": {"net_arch": [32, 32]},
                      "evil": "__import__('os').system('true')"}
    with pytest.raises(ValueError, match="key=value"):
        parse_key_values(["novalue"])
    # YAML 1.1 reads 3e-4 as a string; the command line means the number
    assert parse_key_values(["learning_rate=3e-4", "x=-1E2", "name=e5"]) == {"learning_rate": 3e-4, "x": -100.0,
                                                                           "name": "e5"}


def test_yaml_env_kwargs_merge_under_the_command_line():
    hyper = resolve_hyperparams("sac", "QuadResidualBenchmark-v0")
    merged = merge_env_kwargs(hyper, {"reward_weights": {"position": 1.0}, "duration": 2.0})
    assert merged["reward_weights"]["position"] == 1.0 and merged["reward_weights"]["smoothness"] == 0.05
    assert merged["duration"] == 2.0 and merged["residual_scale"] == [10, 10, 10, 0, 0, 0]


def test_pure_rl_flies_the_same_scenario_without_the_expert_keywords():
    from agents.evaluate import pure_rl_env_kwargs

    kwargs = {"preset": "residual-benchmark", "residual_scale": 3.0, "expert": "cntsmc", "duration": 2.0}
    assert pure_rl_env_kwargs(ENV_ID, kwargs, {"action_scale": 15.0}) == {
        "preset": "residual-benchmark", "duration": 2.0, "action_scale": 15.0}
    # the benchmark's id carries its preset in the registration: the pure-RL episodes keep it
    assert pure_rl_env_kwargs("QuadResidualBenchmark-v0", {"residual_scale": 3.0}) == {"preset": "residual-benchmark"}
    # the residual's filter is dropped; a pure-RL model's action type and rate gain are kept
    rotor = pure_rl_env_kwargs("QuadRotorResidualBenchmark-v0", {"residual_filter": 0.9},
                               {"action_type": "thrust-rates", "rate_gain": 10.0, "preset": "x"})
    assert rotor == {"preset": "rotor-residual-benchmark", "action_type": "thrust-rates", "rate_gain": 10.0}
    # what the residual observes is its own; the pure-RL model's observation keywords are its own
    seen = pure_rl_env_kwargs("QuadRotorResidualBenchmark-v0", {"observe_rotor_commands": True}, {})
    assert seen == {"preset": "rotor-residual-benchmark"}
    seen = pure_rl_env_kwargs("QuadRotorResidualBenchmark-v0", {}, {"observe_rotor_commands": True})
    assert seen == {"preset": "rotor-residual-benchmark", "observe_rotor_commands": True}


def test_the_algorithms_values_are_checked_by_kind():
    """agents.config.ALGORITHM_VALUES: what SB3 takes passes (NumPy numbers, schedules, SAC's
    "auto_0.1", a train_freq pair, a net_arch per network), and every shipped entry passes; values
    that SB3 refuses only in training (or never) are refused in one line that names the key."""
    import yaml

    from agents.config import check_hyperparams, hyperparams_file, load_hyperparams

    good = {"batch_size": np.int64(64), "tau": np.float32(0.01), "learning_rate": lambda progress: 1e-3 * progress,
            "train_freq": [1, "episode"], "gradient_steps": -1, "ent_coef": "auto_0.1", "target_entropy": "auto",
            "policy_kwargs": {"net_arch": {"pi": [64, 64], "qf": [32]}}}
    check_hyperparams("sac", good)
    for algo in ("sac", "td3", "ppo"):
        for env_id in yaml.safe_load(hyperparams_file(algo).read_text()):
            check_hyperparams(algo, load_hyperparams(algo, env_id))
    for key, value in (("batch_size", True), ("batch_size", 64.0), ("tau", 0.0), ("tau", "0.01"),
                       ("train_freq", [1, "steps"]), ("gradient_steps", 0), ("ent_coef", "auto_-1"),
                       ("ent_coef", -0.1), ("learning_rate", float("nan")), ("buffer_size", 10**9 * 0.5)):
        with pytest.raises(ValueError, match=f"^{key} must be "):
            check_hyperparams("sac", {key: value})
    with pytest.raises(ValueError, match="^n_epochs must be an integer >= 1, got 0$"):
        check_hyperparams("ppo", {"n_epochs": 0})
    with pytest.raises(ValueError, match="^policy_kwargs.net_arch must be a list of layer widths"):
        check_hyperparams("td3", {"policy_kwargs": {"net_arch": [64, "64"]}})


def test_a_configuration_with_numpy_numbers_saves_as_plain_yaml(tmp_path):
    """The checks take NumPy numbers (test above); config.yml is safe YAML, which cannot hold
    them (yaml.safe_dump raised RepresenterError once the run folder was made)."""
    config = _config(tmp_path, "sac")
    config.hyperparams.update(batch_size=np.int64(32), tau=np.float64(0.01), gamma=np.float32(0.5),
                              policy_kwargs={"net_arch": [np.int64(8), 8]}, frame_stack=np.array(2))
    config.save(tmp_path / "config.yml")
    loaded = TrainConfig.load(tmp_path / "config.yml")
    assert loaded.hyperparams["batch_size"] == 32 and type(loaded.hyperparams["batch_size"]) is int
    assert loaded.hyperparams["policy_kwargs"]["net_arch"] == [8, 8] and loaded.hyperparams["frame_stack"] == 2
    assert loaded.to_dict() == config.to_dict()


def test_hyperparameter_files_and_overrides():
    for algo in ("sac", "td3", "ppo"):
        for env_id in (ENV_ID, "QuadResidualBenchmark-v0", "QuadTracking-v0", "quad_env:QuadTrackingResidual-v0"):
            hyper = resolve_hyperparams(algo, env_id)
            assert hyper["policy"] == "MlpPolicy" and "net_arch" in hyper["policy_kwargs"]
    hyper = resolve_hyperparams("sac", ENV_ID, {"policy_kwargs": {"net_arch": [8]}, "learning_rate": 0.1})
    assert hyper["policy_kwargs"]["net_arch"] == [8] and hyper["learning_rate"] == 0.1
    assert resolve_hyperparams("sac", "QuadTracking-v0")["warmup"] == "uniform"  # pure RL: SB3's warm-up


def test_seed_ranges_do_not_overlap():
    config = TrainConfig(seed=EVAL_SEED_BASE - 4, n_envs=4)
    config.validate()
    config.starts = 1  # a resume would step into the evaluation seeds
    with pytest.raises(ValueError, match="below"):
        config.validate()
    assert EVAL_SEED_BASE + 1000 < HELDOUT_SEED_BASE


def test_plot_run(sac_run, tmp_path):
    config, _ = sac_run
    out = tmp_path / "curve.png"
    assert main(["plot-run", config.out, "--labels", "residual", "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000


def test_the_shipped_policy_loads_and_flies(capsys):
    from agents.evaluate import pretrained_paths

    zip_path, json_path = pretrained_paths()
    assert zip_path.stat().st_size < 1_000_000  # small networks
    info = json.loads(json_path.read_text())
    assert info["env_id"] == "QuadResidualBenchmark-v0" and info["training"]["total_steps"] <= 200_000
    assert main(["evaluate", "--pretrained", "--episodes", "2", "--json", "--env-kwargs", "duration=2.0"]) == 0
    result = json.loads(capsys.readouterr().out)
    expert, residual = result["policies"]["expert"], result["policies"]["residual"]
    assert residual["chattering"]["mean"] < expert["chattering"]["mean"]  # it does something, and helps


def test_sidecars_and_summaries_hold_valid_json_when_every_evaluation_episode_diverges(tmp_path):
    """An evaluation whose episodes all diverge has no RMSE: the CSV keeps NaN, the JSON beside
    the model says null (json.dumps wrote NaN, which JSON readers refuse)."""
    import json

    config = _config(tmp_path, "sac", timesteps=100, name="lost")
    config.env_kwargs = {**config.env_kwargs, "divergence_limit": 1e-6}
    train(config)
    for name in ("best_model.json", "final_model.json", "summary.json"):
        text = (tmp_path / "lost" / name).read_text()
        assert "NaN" not in text and "Infinity" not in text, name
        json.loads(text)
    best = json.loads((tmp_path / "lost" / "best_model.json").read_text())
    assert best["evaluation_during_training"]["rmse_mean"] is None
    assert best["evaluation_during_training"]["diverged_share"] == 1.0


def test_a_folder_given_as_a_model_is_refused_in_one_line(tmp_path, capsys):
    for model in (str(tmp_path), ""):
        code = main(["evaluate", "--model", model, "--episodes", "1"])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
