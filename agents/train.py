"""Train a residual agent (SAC, TD3 or PPO from Stable-Baselines3) on a tracking environment.

CleanRL-style: :func:`train` reads top to bottom, and the whole run is described by one
:class:`agents.config.TrainConfig`. The run folder ``config.out`` receives

=============================  ===========================================================
``config.yml``                 the exact configuration (hyperparameters resolved)
``checkpoints/model_N.zip``    the last checkpoint, at N steps (every ``checkpoint_freq`` steps)
``checkpoints/replay_buffer_N.pkl``  its replay buffer (SAC, TD3)
``checkpoints/vec_normalize_N.pkl``  its observation normalisation statistics (when normalised)
``checkpoints/latest.json``    which files the last checkpoint is (and its steps, starts);
                               written last, atomically, so a crash mid-save leaves the
                               previous checkpoint usable
``best_model.zip`` (+ ``.json``)  the best model so far by :func:`selection_key`: the fewest
                               diverged evaluation episodes, then the best mean return
``final_model.zip`` (+ ``.json``) the model at the end of training; each zip has a JSON
                               sidecar (:mod:`agents.policy`: environment, frame stacking,
                               frozen observation normalisation) that evaluation reads
``evaluations.csv``            one row per evaluation: steps, wall seconds, mean/std return,
                               mean tracking RMSE, mean chattering index, diverged share
                               (the learning curve; metrics as in :mod:`agents.evaluate`)
``tb/``                        TensorBoard logs (``tensorboard --logdir runs/NAME/tb``)
``summary.json``               at the end: steps, wall time, the best evaluation, interrupted or not
=============================  ===========================================================

Evaluation during training flies ``eval_episodes`` episodes on separate environments seeded
``EVAL_SEED_BASE + k`` (the same episodes every time) with the deterministic policy.

Resuming (``resume=True``) loads the last checkpoint: the model with its optimiser and
entropy-coefficient state, the replay buffer and the step count; the evaluation history is
cut back to that step (rows written after the checkpoint are re-done), and training goes on
until ``config.timesteps`` with fresh training episodes (the next training seed range).
"""

from __future__ import annotations

import csv
import json
import os
import time
from pathlib import Path

import numpy as np

from agents.config import EVAL_SEED_BASE, TrainConfig

EVAL_FIELDS = ("steps", "wall_s", "return_mean", "return_std", "rmse_mean", "chattering_mean", "diverged_share")


def _write_json(path: Path, data: dict) -> None:
    from agents.policy import json_ready

    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(json_ready(data), indent=2, allow_nan=False))
    os.replace(tmp, path)


def read_evaluations(path) -> list[dict]:
    """Rows of ``evaluations.csv`` as dicts of floats (empty if the file does not exist)."""
    path = Path(path)
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def _truncate_evaluations(path: Path, max_steps: int) -> None:
    rows = [r for r in read_evaluations(path) if r["steps"] <= max_steps]
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=EVAL_FIELDS)
        writer.writeheader()
        for r in rows:
            writer.writerow({k: (int(r[k]) if k == "steps" else r[k]) for k in EVAL_FIELDS})


def selection_key(row: dict) -> tuple:
    """How evaluations during training rank (smaller is better): the share of diverged episodes
    first, then the mean return (higher is better).

    By the mean return alone a policy that loses episodes can win: an episode that diverges
    early stops collecting the per-step costs, and with no alive bonus those may sum to more
    than the divergence penalty (the paper benchmark's reward: about -130 for a full episode,
    -100 and a few steps' costs for one that ends early).
    """
    return (float(row["diverged_share"]), -float(row["return_mean"]))


def _make_callback(config: TrainConfig, out: Path, eval_env, wall_offset: float, best: tuple):
    """The run's callback: progress bar, evaluation, best model and checkpoints."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm.auto import tqdm

    from agents.evaluate import control_period, run_episodes, summarize
    from agents.policy import ObsNormalizer, model_policy, save_policy, spec_of

    eval_seeds = [EVAL_SEED_BASE + k for k in range(config.eval_episodes)]
    eval_dt = control_period(eval_env)

    def next_multiple(steps: int, freq: int) -> int:
        """The first multiple of ``freq`` after ``steps``: when the next evaluation or checkpoint is due."""
        return (steps // freq + 1) * freq

    class RunCallback(BaseCallback):
        def __init__(self):
            super().__init__()
            self.best = best  # selection_key of the best evaluation so far
            self.next_eval = None
            self.bar = None
            self.started = time.perf_counter()

        def wall_s(self) -> float:
            """Seconds of training so far, the runs before a resume included."""
            return wall_offset + time.perf_counter() - self.started

        def _on_training_start(self):
            self.next_eval = next_multiple(self.num_timesteps, config.eval_freq)
            self.next_checkpoint = next_multiple(self.num_timesteps, config.checkpoint_freq)
            self.bar = tqdm(total=config.timesteps, initial=self.num_timesteps, unit="step",
                            disable=not config.progress, dynamic_ncols=True, desc=f"{config.algo} {config.env_id}")
            if self.num_timesteps == 0:  # the starting point (for a zero-initialised residual: the expert)
                self.evaluate_and_checkpoint(checkpoint=False)

        def _on_step(self):
            self.bar.update(self.model.num_timesteps - self.bar.n)
            return True

        def _on_rollout_start(self):
            # At a rollout start the step count, the weights and the replay buffer agree:
            # the right moment for an evaluation and a checkpoint (each on its own schedule).
            checkpoint = self.num_timesteps >= self.next_checkpoint
            if self.num_timesteps >= self.next_eval:
                self.evaluate_and_checkpoint(checkpoint)
                self.next_eval = next_multiple(self.num_timesteps, config.eval_freq)
            elif checkpoint:
                save_checkpoint(self.model, out, config, self.wall_s(), self.best)
            if checkpoint:
                self.next_checkpoint = next_multiple(self.num_timesteps, config.checkpoint_freq)

        def _on_training_end(self):
            self.bar.update(self.model.num_timesteps - self.bar.n)
            self.bar.close()

        def evaluate_and_checkpoint(self, checkpoint: bool = True):
            normalizer = ObsNormalizer.from_vec_normalize(self.model.get_vec_normalize_env())
            episodes = run_episodes(eval_env, eval_seeds,
                                    model_policy(self.model, eval_env.single_observation_space, normalizer))
            returns = np.array([e.reward for e in episodes])
            stats = summarize(episodes, eval_dt)
            rmse, chattering = stats["rmse"]["mean"], stats["chattering"]["mean"]
            row = {"steps": int(self.num_timesteps), "wall_s": self.wall_s(),
                   "return_mean": float(returns.mean()), "return_std": float(returns.std()),
                   "rmse_mean": float("nan") if rmse is None else rmse,
                   "chattering_mean": float("nan") if chattering is None else chattering,
                   "diverged_share": stats["diverged_share"]}
            path = out / "evaluations.csv"
            new = not path.exists()
            with path.open("a", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=EVAL_FIELDS)
                if new:
                    writer.writeheader()
                writer.writerow(row)
            self.logger.record("eval/mean_reward", row["return_mean"])
            self.logger.record("eval/rmse", row["rmse_mean"])
            self.logger.record("eval/chattering", row["chattering_mean"])
            self.logger.record("eval/diverged_share", row["diverged_share"])
            self.logger.dump(self.num_timesteps)  # (as SB3's EvalCallback: else the next dump's step, or lost)
            key = selection_key(row)
            if key < self.best:
                self.best = key
                save_policy(self.model, out / "best_model.zip", spec_of(self.model, config),
                            {"evaluation_during_training": row})
            self.bar.set_postfix(eval_return=f"{row['return_mean']:.4g}", rmse=f"{row['rmse_mean']:.3g}")
            if checkpoint:
                save_checkpoint(self.model, out, config, row["wall_s"], self.best)

    return RunCallback()


def _write_training_blocks(out: Path, config: TrainConfig, steps: int, wall_s: float, command: str | None) -> None:
    """The ``training`` block of the sidecars of best_model.zip and final_model.zip (train())."""
    from agents.config import EVAL_SEED_BASE
    from agents.policy import sidecar_path, update_sidecar

    seeds = f"seeds {EVAL_SEED_BASE}-{EVAL_SEED_BASE + config.eval_episodes - 1}"
    block = {"command": command, "total_steps": steps, "wall_clock_s": round(wall_s, 1)}
    if config.train_env_kwargs:  # (the policy's env_kwargs are the evaluation's; these trained it too)
        block["train_env_kwargs"] = config.train_env_kwargs
    selected = {"best_model.zip": f"best_model.zip: the fewest diverged episodes, then the best mean return, "
                                  f"of the evaluations on {seeds}",
                "final_model.zip": f"final_model.zip: the model after {steps} steps"}
    for name, text in selected.items():
        if sidecar_path(out / name).exists():
            update_sidecar(out / name, training={**block, "selected": text})


def save_checkpoint(model, out: Path, config: TrainConfig, wall_s: float, best: tuple) -> None:
    """Write ``model_<steps>.zip`` (+ ``replay_buffer_<steps>.pkl``), then ``latest.json``.

    ``latest.json`` is replaced atomically after the files it names are complete, and the
    previous checkpoint's files are removed only then: an interruption at any point leaves a
    consistent last checkpoint.
    """
    from agents.policy import save_policy, sidecar_path, spec_of

    ckpt = out / "checkpoints"
    ckpt.mkdir(exist_ok=True)
    steps = int(model.num_timesteps)
    files = {"model": f"model_{steps}.zip", "replay_buffer": None, "vec_normalize": None}
    save_policy(model, ckpt / files["model"], spec_of(model, config))
    if getattr(model, "replay_buffer", None) is not None:
        files["replay_buffer"] = f"replay_buffer_{steps}.pkl"
        model.save_replay_buffer(ckpt / files["replay_buffer"])
    if model.get_vec_normalize_env() is not None:
        files["vec_normalize"] = f"vec_normalize_{steps}.pkl"
        model.get_vec_normalize_env().save(str(ckpt / files["vec_normalize"]))
    latest = ckpt / "latest.json"
    previous = json.loads(latest.read_text()) if latest.exists() else {}
    _write_json(latest, {"steps": steps, "starts": config.starts, "wall_s": wall_s,
                         "best_diverged_share": best[0], "best_return": -best[1], **files})
    for key in files:
        old = previous.get(key)
        if old and old != files[key]:
            (ckpt / old).unlink(missing_ok=True)
            if key == "model":
                sidecar_path(ckpt / old).unlink(missing_ok=True)


def _restore_vec_normalize(env, path: Path):
    """Put the checkpoint's VecNormalize statistics into the (fresh) training env's VecNormalize.

    The file is unpickled: resume only runs you trust."""
    import pickle

    from stable_baselines3.common.vec_env import VecNormalize

    layer = env
    while not isinstance(layer, VecNormalize):
        layer = getattr(layer, "venv", None)
        if layer is None:
            raise ValueError("the checkpoint has VecNormalize statistics but the run does not normalise")
    with open(path, "rb") as f:
        saved = pickle.load(f)
    layer.obs_rms, layer.ret_rms = saved.obs_rms, saved.ret_rms
    return env


def check_run(config: TrainConfig, resume: bool = False, build: bool = True) -> tuple[TrainConfig, dict | None]:
    """Check a run before anything starts; returns the configuration to train with (the saved
    one when resuming) and the last checkpoint's record (None for a new run).

    Raises a one-line ValueError for an inconsistent configuration, environment keywords the
    environment refuses, hyperparameters the run would refuse (:func:`agents.config.check_hyperparams`;
    for a new run and ``build`` the model is also built once, on a throwaway training environment,
    so that the algorithm's constructor refuses its bad values now rather than after the run
    folder is made), a folder that already holds a run, or nothing to resume. Writes nothing.
    """
    from agents.config import check_hyperparams
    from agents.environments import check_env_kwargs

    out = Path(config.out)
    latest = out / "checkpoints" / "latest.json"
    checkpoint = None
    if resume:
        if not latest.exists():
            raise ValueError(f"nothing to resume in {out}: no checkpoints/latest.json")
        saved = TrainConfig.load(out / "config.yml")
        saved.timesteps = config.timesteps  # what a resume may change: train for longer,
        saved.progress = config.progress    # the progress bar and where the folder now lives
        saved.out = str(out)
        config = saved
        checkpoint = json.loads(latest.read_text())
        config.starts = int(checkpoint["starts"]) + 1
        if int(checkpoint["steps"]) >= config.timesteps:
            raise ValueError(f"the run already has {checkpoint['steps']} steps; "
                             f"give --timesteps above that to train for longer")
    elif latest.exists():
        raise ValueError(f"{out} already holds a run; use --resume to continue it or pick another --out")
    elif (out / "config.yml").exists():
        raise ValueError(f"{out} holds a run that never reached a checkpoint; remove it or pick another --out")
    config.validate()
    check_env_kwargs(config.env_id, config.env_kwargs)
    if config.train_env_kwargs:
        check_env_kwargs(config.env_id, config.training_env_kwargs())
    check_hyperparams(config.algo, config.hyperparams)
    _check_device(config.device)
    if build and checkpoint is None:  # (resuming: the saved configuration built its model when it began)
        from agents.residual import build_model

        env = _training_env(config)
        try:
            build_model(config.algo, env, config.hyperparams, seed=config.seed, device=config.device)
        finally:
            env.close()
    return config, checkpoint


def _check_device(device: str) -> None:
    """One-line ValueError for a device name torch does not know (``--device nosuch``)."""
    import torch

    try:
        torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise ValueError(f"unknown device {device!r}: {str(exc).splitlines()[0]}") from None


def _training_env(config: TrainConfig):
    """The training ``VecEnv`` of a run (:func:`agents.environments.make_training_vec_env`)."""
    from agents.environments import make_training_vec_env, normalize_options

    normalize = normalize_options(config.hyperparams.get("normalize"), float(config.hyperparams.get("gamma", 0.99)))
    return make_training_vec_env(config.env_id, config.n_envs, config.training_seed(), config.training_env_kwargs(),
                                 frame_stack=int(config.hyperparams.get("frame_stack", 1) or 1), normalize=normalize)


def train(config: TrainConfig, resume: bool = False, command: str | None = None) -> dict:
    """Run (or resume) the training described by ``config``; returns a summary dict.

    At the end the JSON beside ``best_model.zip`` and ``final_model.zip`` gets a ``training``
    block: ``command`` (the one given, e.g. the ``quadtrack train`` command line), ``total_steps``,
    ``wall_clock_s`` (the whole run, evaluations included, summed over resumes), ``selected``
    (which model this is and on which evaluation seeds it was chosen).
    """
    import torch

    from agents.environments import make_vector_env
    from agents.policy import save_policy, spec_of
    from agents.residual import build_model, load_model

    # 1. The checks (check_run; the model it would build on a throwaway environment is built
    #    for real below, before the run folder is made: a value only the algorithm's constructor
    #    refuses leaves no folder behind).
    config, checkpoint = check_run(config, resume, build=False)
    out = Path(config.out)

    # 2. Seeding and threads: one torch thread keeps a shared machine usable and is the
    #    fastest for these small networks anyway.
    torch.set_num_threads(config.torch_threads)

    # 3. Environments: training sub-environment i seeded training_seed() + i, made with
    #    training_env_kwargs() (env_kwargs, then train_env_kwargs over them); evaluation
    #    environments apart, made with env_kwargs, seeded EVAL_SEED_BASE + k at every evaluation.
    env = _training_env(config)
    if checkpoint is not None and checkpoint.get("vec_normalize"):
        env = _restore_vec_normalize(env, out / "checkpoints" / checkpoint["vec_normalize"])
    eval_env = make_vector_env(config.env_id, config.eval_episodes, config.env_kwargs)

    # 4. The model: new (with the residual practice of agents.residual) or the last checkpoint.
    wall_offset, best = 0.0, (float("inf"), float("inf"))
    if checkpoint is None:
        model = build_model(config.algo, env, config.hyperparams, seed=config.seed,
                            tensorboard_log=str(out / "tb"), device=config.device)
    else:
        model = load_model(out / "checkpoints" / checkpoint["model"], algo=config.algo, env=env,
                           device=config.device, tensorboard_log=str(out / "tb"))
        if checkpoint.get("replay_buffer"):
            model.load_replay_buffer(out / "checkpoints" / checkpoint["replay_buffer"])
        model.set_random_seed(config.training_seed())
        model._last_obs = None  # start fresh training episodes (SB3 resets the env)
        wall_offset = float(checkpoint["wall_s"])
        best = (float(checkpoint.get("best_diverged_share", 0.0)), -float(checkpoint["best_return"]))
        if (out / "best_model.json").exists():  # a best model saved after the checkpoint stays the best
            saved_best = json.loads((out / "best_model.json").read_text()).get("evaluation_during_training")
            if saved_best:
                best = min(best, selection_key(saved_best))
        _truncate_evaluations(out / "evaluations.csv", int(checkpoint["steps"]))

    # 5. The run folder and the configuration beside the checkpoints.
    out.mkdir(parents=True, exist_ok=True)
    config.save(out / "config.yml")

    # 6. Train until config.timesteps environment steps in all.
    callback = _make_callback(config, out, eval_env, wall_offset, best)  # (its clock starts here)
    interrupted = False
    try:
        model.learn(total_timesteps=config.timesteps - model.num_timesteps, callback=callback,
                    reset_num_timesteps=checkpoint is None, tb_log_name="run", progress_bar=False)
    except KeyboardInterrupt:
        interrupted = True
    wall = callback.wall_s()

    # 7. The final evaluation, checkpoint and model (also after Ctrl-C: nothing collected is lost).
    if not interrupted:
        callback.evaluate_and_checkpoint()
        wall = callback.wall_s()
        save_policy(model, out / "final_model.zip", spec_of(model, config))
        _write_training_blocks(out, config, int(model.num_timesteps), wall, command)
    else:
        save_checkpoint(model, out, config, wall, callback.best)
    env.close()
    eval_env.close()
    summary = {"steps": int(model.num_timesteps), "wall_s": wall, "best_return": -callback.best[1],
               "best_diverged_share": callback.best[0],
               "interrupted": interrupted, "out": str(out)}
    _write_json(out / "summary.json", summary)
    if interrupted:
        raise KeyboardInterrupt
    return summary
