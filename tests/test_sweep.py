"""``quadtrack sweep``: trials on Ray Tune, the summary, --resume after a kill -9, Optuna, bad input.

Kept short: one-second episodes of the residual benchmark, a few hundred training steps per
trial, two CPUs.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")
pytest.importorskip("optuna")
pytest.importorskip("stable_baselines3")

from agents.sweep import (  # noqa: E402
    SweepSpec,
    config_id,
    create_sweep,
    extend_sweep,
    parse_grid,
    parse_space,
    read_attempts,
    run_trial,
    trial_name,
)
from quad_env import cli  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TINY = ["--algo", "sac", "--env", "QuadTrackingResidual-v0", "--env-kwargs", "preset=residual-benchmark",
        "duration=1.0", "--hyperparams", "learning_starts=100", "batch_size=32", "buffer_size=2000",
        "--n-envs", "2", "--eval-freq", "200", "--checkpoint-freq", "200", "--train-eval-episodes", "2",
        "--eval-episodes", "2", "--num-cpus", "2"]
TRIAL_KEYS = {"seed", "config", "status", "rmse", "chattering", "max_error", "diverged_share", "wall_seconds",
              "run_dir"}


def run_cli(capsys, *argv):
    try:
        rc = cli.main(list(argv))
    except SystemExit as exc:
        rc = exc.code
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _quadtrack(*argv, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "quad_env.cli", *argv], cwd=ROOT, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def _session_pids(sid: int) -> list[int]:
    """Processes of the session ``sid`` (the sweep command and everything it started)."""
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        if int(fields[3]) == sid and fields[0] != "Z":
            pids.append(int(entry))
    return pids


def _kill_session(proc) -> None:
    """kill -9 the whole sweep command (its process group), then wait for Ray's workers of that
    session to go too (they follow their raylet within seconds); stragglers are killed by pid."""
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 30
    while _session_pids(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.5)
    for pid in _session_pids(proc.pid):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


# --------------------------------------------------------------------------------------
# Parsing
# --------------------------------------------------------------------------------------
def test_grid_values_are_yaml_with_numbers_and_lists():
    grid = parse_grid(["learning_rate=1e-4,3e-4", "policy_kwargs.net_arch=[64,64],[32]", "gamma=0.9"])
    assert grid == {"learning_rate": [1e-4, 3e-4], "policy_kwargs.net_arch": [[64, 64], [32]], "gamma": [0.9]}
    for bad in (["learning_rate"], ["learning_rate="], ["lr=1,1"], ["a=[1,2"]):
        with pytest.raises(ValueError):
            parse_grid(bad)


def test_search_space_file():
    space = parse_space("learning_rate: {type: loguniform, low: 1e-4, high: 1e-3}\n"
                        "batch_size: {type: choice, values: [64, 256]}\n"
                        "gradient_steps: {type: int, low: 1, high: 4}\n")
    assert space["learning_rate"] == {"type": "loguniform", "low": 1e-4, "high": 1e-3}
    assert space["batch_size"]["values"] == [64, 256] and space["gradient_steps"]["high"] == 4
    for text in ("learning_rate: {type: loguniform, low: 1e-4", "- a\n- b", "lr: {type: gaussian}",
                 "lr: {type: uniform, low: 2, high: 1}", "lr: {type: loguniform, low: 0, high: 1}",
                 "n: {type: int, low: 1.5, high: 3}", "c: {type: choice, values: []}",
                 "lr: {type: uniform, low: 0, high: 1, step: 2}"):
        with pytest.raises(ValueError) as info:
            parse_space(text)
        assert "\n" not in str(info.value)


# --------------------------------------------------------------------------------------
# Bad input: one line, exit 2, nothing started (no Ray, no sweep folder)
# --------------------------------------------------------------------------------------
@pytest.fixture
def nothing_starts(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("Ray was started although the input was bad")

    monkeypatch.setattr(ray, "init", refuse)


BAD = {
    "unknown algorithm": ["--algo", "dqn"],
    "unreachable address": ["--address", "127.0.0.1:1"],
    "malformed address": ["--address", "nowhere"],
    "unparsable space file": ["--search", "optuna", "--trials", "2", "--space", "{tmp}/space.yml"],
    "missing space file": ["--search", "optuna", "--trials", "2", "--space", "{tmp}/none.yml"],
    "optuna without trials": ["--search", "optuna", "--space", "{tmp}/good.yml"],
    "grid and optuna": ["--search", "optuna", "--trials", "2", "--space", "{tmp}/good.yml",
                        "--grid", "gamma=0.9,0.95"],
    "space without optuna": ["--space", "{tmp}/good.yml"],
    "unknown hyperparameter": ["--grid", "learnig_rate=1e-4,1e-3"],
    # values the trials would refuse once started (the algorithm's constructor, the package's own keys)
    "a grid value the algorithm refuses": ["--grid", "learning_rate=-1,1e-3"],
    "a frame stack that is not an integer": ["--hyperparams", "frame_stack=abc"],
    "bad grid": ["--grid", "learning_rate"],
    "seed twice": ["--seeds", "1", "1"],
    "seed in the evaluation range": ["--seeds", "100000"],
    "held-out seed too low": ["--eval-seed", "5"],
    "unknown environment": ["--env", "NoSuchEnv-v0"],
    "bad environment keyword value": ["--env-kwargs", "initial_spread=(0.3, 0.1, 0.3, 0.1)"],  # (YAML: a string)
    "unknown environment keyword": ["--env-kwargs", "initial_sprad=0.2"],
    "unknown training environment keyword": ["--train-env-kwargs", "initial_sprad=0.2"],
    "resume without a sweep": ["--resume"],
    "zero cpus per trial": ["--cpus-per-trial", "0"],
    "more cpus per trial than the machine": ["--cpus-per-trial", "3"],
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_one_line_exit_2_nothing_started(case, capsys, tmp_path, nothing_starts):
    (tmp_path / "space.yml").write_text("learning_rate: {type: loguniform, low: 1e-4\n")
    (tmp_path / "good.yml").write_text("learning_rate: {type: loguniform, low: 1e-4, high: 1e-3}\n")
    out = tmp_path / "sweep"
    extra = [a.replace("{tmp}", str(tmp_path)) for a in BAD[case]]
    base = [] if case == "resume without a sweep" else ["--timesteps", "100", "--num-cpus", "2"]
    rc, _, err = run_cli(capsys, "sweep", *base, *extra, "--out", str(out))
    assert rc == 2, err
    assert err.count("\n") == 1 and err.startswith("quadtrack sweep: error:") and "Traceback" not in err
    assert not out.exists()


def test_a_sweep_folder_that_cannot_be_made_is_refused_before_anything_starts(capsys, tmp_path, nothing_starts):
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    for out, words in ((blocked / "sweep", "cannot create folder"), (blocked, "exists and is not a folder")):
        rc, _, err = run_cli(capsys, "sweep", "--timesteps", "100", "--num-cpus", "2", "--out", str(out))
        assert rc == 2, err
        assert err.count("\n") == 1 and err.startswith("quadtrack sweep: error: --out") and words in err, err


def test_training_env_kwargs_go_to_every_trial_and_the_command_line():
    spec = SweepSpec(seeds=[0, 100], env_kwargs={"duration": 1.0}, train_env_kwargs={"mass_scale": [0.7, 1.3]},
                     grid={"gamma": [0.9, 0.95]})
    for config in spec.grid_configurations():
        for seed in spec.seeds:
            tc = spec.train_config(config, seed, "unused")
            assert tc.train_env_kwargs == {"mass_scale": [0.7, 1.3]} and "mass_scale" not in tc.env_kwargs
            assert tc.training_env_kwargs() == {**tc.env_kwargs, "mass_scale": [0.7, 1.3]}
    assert "--train-env-kwargs mass_scale=[0.7, 1.3]" in spec.command_line().replace("'", "")
    assert SweepSpec.from_dict(spec.to_dict()) == spec
    old = spec.to_dict()
    del old["train_env_kwargs"]  # (a sweep.json written before the option)
    assert SweepSpec.from_dict(old).train_env_kwargs == {}


def test_resume_refuses_a_new_definition(capsys, tmp_path, nothing_starts):
    out = tmp_path / "sweep"
    create_sweep(out, SweepSpec(seeds=[0]))
    rc, _, err = run_cli(capsys, "sweep", "--resume", "--out", str(out), "--grid", "gamma=0.9,0.95")
    assert rc == 2 and "--grid" in err
    rc, _, err = run_cli(capsys, "sweep", "--seeds", "0", "--out", str(out))  # not over an existing sweep
    assert rc == 2 and "--resume" in err


# --------------------------------------------------------------------------------------
# One trial, without Ray: what a start does in each state of its folder
# --------------------------------------------------------------------------------------
def test_trial_states_fresh_finished_trained_never_checkpointed(tmp_path):
    from agents.evaluate import evaluate
    from agents.policy import load_policy

    spec = SweepSpec(algo="sac", env_id="QuadTrackingResidual-v0",
                     env_kwargs={"preset": "residual-benchmark", "duration": 1.0}, seeds=[0],
                     hyperparams={"learning_starts": 100, "batch_size": 32, "buffer_size": 2000}, timesteps=200,
                     n_envs=2, eval_freq=100, checkpoint_freq=100, train_eval_episodes=1, eval_episodes=2,
                     model="final")
    sweep = tmp_path / "sweep"
    create_sweep(sweep, spec)
    config = {"learning_rate": 1e-3}
    folder = sweep / "trials" / trial_name(config, 0)
    first = run_trial(sweep, config, 0)
    assert [a["mode"] for a in read_attempts(folder)] == ["fresh"]
    # the same code path as quadtrack train, and the evaluation is agents.evaluate's
    model, pspec = load_policy(folder / "final_model.zip")
    reference = evaluate(pspec.env_id, pspec.env_kwargs, model, episodes=2, normalizer=pspec.normalizer())
    assert first["policies"]["policy"] == reference["policies"]["residual"]
    assert first["policies"]["expert"] == reference["policies"]["expert"]
    assert len(first["per_episode"]["policy"]) == 2
    # finished: returned as it is, not started again
    assert run_trial(sweep, config, 0) == first and len(read_attempts(folder)) == 1
    # killed after training, before the evaluation was written: evaluated only, not retrained
    (folder / "heldout.json").unlink()
    csv_before = (folder / "evaluations.csv").read_text()
    again = run_trial(sweep, config, 0)
    assert [a["mode"] for a in read_attempts(folder)] == ["fresh", "evaluate"]
    assert (folder / "evaluations.csv").read_text() == csv_before and again["policies"] == first["policies"]
    # killed before its first checkpoint: started afresh (train() would refuse the folder)
    other = {"learning_rate": 3e-4}
    stale = sweep / "trials" / trial_name(other, 0)
    stale.mkdir(parents=True)
    (stale / "config.yml").write_text("algo: sac\n")
    run_trial(sweep, other, 0)
    assert [a["mode"] for a in read_attempts(stale)] == ["fresh"] and (stale / "heldout.json").exists()
    assert config_id(config) != config_id(other)


def test_a_finished_sweep_trains_for_longer(tmp_path, capsys, nothing_starts):
    """``--resume --timesteps N`` above the sweep's budget continues the finished trials from their
    last checkpoint, with the evaluation history, and evaluates them again."""
    from agents.train import read_evaluations

    spec = SweepSpec(algo="sac", env_id="QuadTrackingResidual-v0",
                     env_kwargs={"preset": "residual-benchmark", "duration": 1.0}, seeds=[0],
                     hyperparams={"learning_starts": 100, "batch_size": 32, "buffer_size": 2000}, timesteps=200,
                     n_envs=2, eval_freq=100, checkpoint_freq=100, train_eval_episodes=1, eval_episodes=2)
    sweep = tmp_path / "sweep"
    create_sweep(sweep, spec)
    folder = sweep / "trials" / trial_name({}, 0)
    first = run_trial(sweep, {}, 0)
    assert first["steps"] == 200
    # not above the budget: refused, one line, nothing changed
    for steps in ("200", "150"):
        rc, _, err = run_cli(capsys, "sweep", "--resume", "--timesteps", steps, "--out", str(sweep))
        assert rc == 2 and "above" in err and err.count("\n") == 1, err
    assert (folder / "heldout.json").exists() and "extended" not in json.loads((sweep / "sweep.json").read_text())
    with pytest.raises(ValueError, match="above"):
        extend_sweep(sweep, 200)
    # above it: the trial is unfinished again, its held-out result kept under the old budget's name
    assert extend_sweep(sweep, 400) == [folder.name]
    record = json.loads((sweep / "sweep.json").read_text())
    assert record["spec"]["timesteps"] == 400 and "--timesteps 400" in record["command"]
    assert record["extended"][0]["timesteps_before"] == 200 and "--timesteps 200" in record["extended"][0][
        "command_before"]
    assert not (folder / "heldout.json").exists()
    assert json.loads((folder / "heldout-200.json").read_text()) == first
    again = run_trial(sweep, {}, 0)
    assert [a["mode"] for a in read_attempts(folder)] == ["fresh", "resume"]
    assert read_attempts(folder)[1]["steps_at_start"] == 200
    assert again["steps"] == 400 and json.loads((folder / "checkpoints" / "latest.json").read_text())["steps"] == 400
    assert [row["steps"] for row in read_evaluations(folder / "evaluations.csv")] == [0, 100, 200, 300, 400]
    assert run_trial(sweep, {}, 0) == again  # finished at the new budget


# --------------------------------------------------------------------------------------
# The sweep end to end: 2 seeds x 2 learning rates, a kill -9, --resume
# --------------------------------------------------------------------------------------
@pytest.mark.slow
def test_sweep_end_to_end_and_resume_after_kill(tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = ["sweep", *TINY, "--seeds", "0", "10", "--grid", "learning_rate=1e-4,1e-3", "--timesteps", "600",
            "--model", "final", "--out", str(out)]
    proc = _quadtrack(*argv, start_new_session=True)
    # the kill comes once a first trial has finished: within 240 s on a quiet 2-core machine, but
    # a loaded one compiling cold caches once took longer, so the wait allows 600 s
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and proc.poll() is None:
        if list(out.glob("trials/*/heldout.json")):
            break
        time.sleep(0.2)
    assert proc.poll() is None, "the sweep ended before it could be killed: " + proc.communicate()[1][-2000:]
    assert list(out.glob("trials/*/heldout.json")), "no trial finished within the 600 s wait"
    _kill_session(proc)  # kill -9 of the whole command, mid-sweep
    killed_at = time.time()
    finished = {p.parent.name for p in out.glob("trials/*/heldout.json")}
    checkpoints = {p.parent.parent.name: json.loads(p.read_text())["steps"]
                   for p in out.glob("trials/*/checkpoints/latest.json")}
    started = {p.name: len(read_attempts(p)) for p in out.glob("trials/*")}
    assert 1 <= len(finished) < 4
    assert all(started[name] == 1 for name in finished)

    resumed = _quadtrack("sweep", "--resume", "--out", str(out), "--num-cpus", "2")
    stdout, stderr = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["trials"]) == 4 and summary["counts"]["finished"] == 4
    for trial in summary["trials"]:
        assert TRIAL_KEYS <= set(trial) and trial["status"] == "finished"
        assert trial["rmse"] > 0 and trial["wall_seconds"] > 0 and Path(trial["run_dir"]).is_dir()
        attempts = read_attempts(trial["run_dir"])
        name = Path(trial["run_dir"]).name
        starts_after_kill = [a for a in attempts if a["time"] > killed_at]
        if name in finished:  # finished trials are not started again
            assert starts_after_kill == []
        else:
            assert len(starts_after_kill) == 1
            if name in checkpoints:  # unfinished ones continue from their last checkpoint
                assert starts_after_kill[0]["mode"] in ("resume", "evaluate")
                assert starts_after_kill[0]["steps_at_start"] == checkpoints[name]
    for metric in ("rmse", "chattering", "max_error", "diverged_share"):
        agg = summary["aggregate"][metric]
        assert {"mean", "iqm", "ci95"} <= set(agg) and agg["ci95"][0] <= agg["mean"] <= agg["ci95"][1]
    assert summary["aggregate"]["rmse"]["n"] == 4 and len(summary["configurations"]) == 2
    assert {json.dumps(c["config"]) for c in summary["configurations"]} == {'{"learning_rate": 0.0001}',
                                                                          '{"learning_rate": 0.001}'}
    assert "learning_rate=0.0001" in stdout and "all trials" in stdout  # the table
    # the trials are quadtrack train runs: a run folder per trial, with every seed and config
    runs = sorted(Path(t["run_dir"]).name for t in summary["trials"])
    assert len(set(runs)) == 4 and all((out / "trials" / r / "final_model.zip").exists() for r in runs)
    command = json.loads((out / "sweep.json").read_text())["command"]  # what trained each model, in its sidecar
    assert all(json.loads((out / "trials" / r / "final_model.json").read_text())["training"]["command"] == command
               for r in runs)
    # every trial started once more than before the kill, except the finished ones
    counts = {Path(t["run_dir"]).name: len(read_attempts(t["run_dir"])) for t in summary["trials"]}
    assert counts == {name: started.get(name, 0) + (name not in finished) for name in counts}
    # nothing left to do: a second --resume starts nothing (not even Ray)
    rc, stdout, _ = run_cli(capsys, "sweep", "--resume", "--out", str(out))
    assert rc == 0 and "4 finished" in stdout and not ray.is_initialized()
    assert counts == {Path(t["run_dir"]).name: len(read_attempts(t["run_dir"])) for t in summary["trials"]}
    # learning curves of every trial: mean and band per configuration; a single run still plots
    rc, _, _ = run_cli(capsys, "plot-run", str(out))
    assert rc == 0 and (out / "learning_curves.png").stat().st_size > 10_000
    rc, _, _ = run_cli(capsys, "plot-run", summary["trials"][0]["run_dir"], "--out", str(tmp_path / "one.png"))
    assert rc == 0 and (tmp_path / "one.png").stat().st_size > 10_000


@pytest.mark.slow
def test_optuna_search_repeats_seeds_and_resumes_with_what_it_knows(tmp_path, capsys):
    (tmp_path / "space.yml").write_text("learning_rate: {type: loguniform, low: 1e-4, high: 1e-3}\n"
                                        "policy_kwargs.net_arch: {type: choice, values: [[16, 16], [32, 32]]}\n")
    out = tmp_path / "tpe"
    rc, stdout, err = run_cli(capsys, "sweep", *TINY, "--seeds", "0", "10", "--search", "optuna", "--trials", "2",
                              "--space", str(tmp_path / "space.yml"), "--timesteps", "200", "--out", str(out),
                              "--json")
    assert rc == 0, err
    assert not ray.is_initialized()
    summary = json.loads(stdout)
    assert summary["counts"]["finished"] == 4 and len(summary["configurations"]) == 2
    for conf in summary["configurations"]:  # each suggested configuration trained with every seed
        assert sorted(conf["seeds"]) == [0, 10] and conf["finished"] == 2
        assert 1e-4 <= conf["config"]["learning_rate"] <= 1e-3
        assert conf["config"]["policy_kwargs.net_arch"] in ([16, 16], [32, 32])
    first = summary["trials"][0]
    config_yml = (Path(first["run_dir"]) / "config.yml").read_text()
    assert f"learning_rate: {first['config']['learning_rate']}" in config_yml  # the suggestion was trained
    # an interrupted search: one trial lost its evaluation, and one more configuration is wanted
    (Path(first["run_dir"]) / "heldout.json").unlink()
    data = json.loads((out / "sweep.json").read_text())
    data["spec"]["trials"] = 3
    (out / "sweep.json").write_text(json.dumps(data))
    rc, stdout, err = run_cli(capsys, "sweep", "--resume", "--out", str(out), "--num-cpus", "2", "--json")
    assert rc == 0, err
    summary = json.loads(stdout)
    assert summary["counts"]["finished"] == 6 and len(summary["configurations"]) == 3
    modes = {Path(t["run_dir"]).name: [a["mode"] for a in read_attempts(t["run_dir"])] for t in summary["trials"]}
    assert modes.pop(Path(first["run_dir"]).name) == ["fresh", "evaluate"]
    assert all(m == ["fresh"] for m in modes.values())
    assert "optuna: 1 configuration(s) x 2 seed(s) to run, 2 known" in err


# --------------------------------------------------------------------------------------
# Ray stays optional: nothing outside the sweep and Monte Carlo code imports it
# --------------------------------------------------------------------------------------
RAY_MODULES = {"agents/sweep.py", "agents/montecarlo.py", "agents/cluster.py", "agents/sweep_plots.py",
               "quad_env/commands/sweep.py", "quad_env/commands/montecarlo.py"}


def test_the_package_imports_without_ray():
    code = ("import sys, quad_env, agents, quad_env.cli, quad_env.envs\n"
            "quad_env.cli.build_parser()\n"
            "import agents.config, agents.train, agents.evaluate, agents.policy, agents.environments, "
            "agents.residual, agents.plots, agents.stats, agents.sweep, agents.montecarlo, agents.sweep_plots, "
            "agents.cluster\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('ray', 'optuna'))\n"
            "print(bad)\nsys.exit(1 if bad else 0)\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=_env(), capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr[-2000:]


def test_only_the_sweep_and_montecarlo_modules_mention_ray_imports():
    import re

    pattern = re.compile(r"^\s*(import ray\b|from ray\b|import optuna\b|from optuna\b)", re.M)
    offenders = []
    for package in ("quad_env", "controllers", "agents"):
        for path in (ROOT / package).rglob("*.py"):
            rel = path.relative_to(ROOT).as_posix()
            if pattern.search(path.read_text()) and rel not in RAY_MODULES:
                offenders.append(rel)
    assert offenders == []
