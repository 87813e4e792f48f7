"""Training sweeps over seeds and hyperparameters on Ray Tune (``quadtrack sweep``).

A sweep is a set of *trials*; a trial is one training run (:func:`agents.train.train`, the
code path of ``quadtrack train``: same run-folder layout, checkpoints, evaluations.csv) with
one configuration (hyperparameter overrides) and one training seed, followed by an
evaluation of its model on held-out episodes (seeds ``eval_seed + k``, ``eval_seed >=
1,000,000``; :mod:`agents.evaluate`'s episodes and metrics). The configurations are

* ``search="grid"``: the cartesian product of the ``--grid`` values (one configuration, the
  ``--hyperparams`` alone, without a grid), each trained with every seed;
* ``search="optuna"``: ``trials`` configurations suggested by Optuna (TPE, seeded) inside
  Ray Tune (``OptunaSearch`` over the YAML search space of :func:`parse_space`), each again
  trained with every seed (Tune's ``Repeater``); Optuna is told the mean of the objective
  (``metric``, lower is better) over the seeds.

Layout of a sweep folder ``DIR``::

    DIR/sweep.json             the sweep's definition (written first; --resume reads it)
    DIR/summary.json           every trial and the aggregates (rewritten as trials finish)
    DIR/trials/<name>/         one run folder per trial, <name> = <config id>-seed<seed>:
        config.yml, checkpoints/, evaluations.csv, best_model.zip, final_model.zip, tb/ ...
                               (exactly what ``quadtrack train`` writes) and the sweep's
                               bookkeeping beside it:
        trial.json             configuration, seed, search parameters
        attempts.jsonl         one line per start of the trial (fresh / resume / evaluate)
        heldout.json           the held-out evaluation: its presence marks the trial finished
        error.txt              the traceback of the last failed attempt
    DIR/tune/                  Ray Tune's own experiment folders (not needed to resume)

The bookkeeping lives in the run folders and is written atomically, so it survives a
``kill -9`` of the whole command: ``--resume`` skips every trial with a ``heldout.json``
(it is never started again), continues the others from their last checkpoint
(``train(config, resume=True)``), starts afresh a trial that never reached one, and only
evaluates one whose training had ended. A trial holds an exclusive lock on its folder while
it runs (released by the kernel when its process dies), so a resumed trial waits for a
straggling worker of the killed sweep instead of writing beside it.

Ray is imported only inside the functions that need it.
"""

from __future__ import annotations

import copy
import dataclasses
import fcntl
import hashlib
import itertools
import json
import math
import os
import re
import shutil
import socket
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from agents.config import (
    ALGORITHMS,
    HELDOUT_SEED_BASE,
    TrainConfig,
    merge_env_kwargs,
    resolve_hyperparams,
    yaml_value,
)

#: the metrics of each trial in summary.json (held-out evaluation of its model), aggregated over trials
AGGREGATE_METRICS = ("rmse", "chattering", "max_error", "control_effort", "diverged_share")
#: objectives the Optuna search may minimise
OBJECTIVES = ("rmse", "chattering", "max_error")
SPACE_TYPES = ("uniform", "loguniform", "int", "logint", "choice")
TRIALS_DIR = "trials"
SPEC_FILE = "sweep.json"
SUMMARY_FILE = "summary.json"
FINISHED_FILE = "heldout.json"
_SWEEP_DIR_KEY = "_sweep_dir"
_TRIAL_KEY = "_trial"
_CPUS_KEY = "_cpus"
_TRIAL_INDEX = "__trial_index__"  # set by Tune's Repeater: which seed of the configuration
#: files of a training run that a fresh start removes (a start that never reached a checkpoint)
_RUN_OUTPUTS = ("config.yml", "config.yml.tmp", "evaluations.csv", "summary.json", "best_model.zip", "best_model.json",
                "final_model.zip", "final_model.json", "checkpoints", "tb")


# ---------------------------------------------------------------------------------------
# Parsing: --grid values and the YAML search space
# ---------------------------------------------------------------------------------------
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")
parse_value = yaml_value  # a command-line value: YAML, with 1e-4 read as a number


def _split_top_level(text: str) -> list[str]:
    """Split at commas outside brackets and braces: ``[64,64],[32,32]`` is two values."""
    parts, depth, current = [], 0, []
    for ch in text:
        if ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append("".join(current))
            current = []
        else:
            current.append(ch)
    parts.append("".join(current))
    return parts


def parse_grid(items) -> dict:
    """``["learning_rate=1e-4,3e-4", "batch_size=64,256"]`` -> ``{"learning_rate": [1e-4, 3e-4], ...}``."""
    grid = {}
    for item in items or ():
        key, sep, text = str(item).partition("=")
        key = key.strip()
        if not sep or not key or not text.strip():
            raise ValueError(f"--grid {item!r} is not of the form key=v1,v2,...")
        if key in grid:
            raise ValueError(f"--grid gives {key} twice")
        try:
            values = [parse_value(part) for part in _split_top_level(text)]
        except yaml.YAMLError as exc:
            raise ValueError(f"--grid {key}: cannot parse {text!r} ({str(exc).splitlines()[0]})") from None
        canonical = [json.dumps(v, sort_keys=True) for v in values]
        if len(set(canonical)) != len(canonical):
            raise ValueError(f"--grid {key} lists a value twice")
        grid[key] = values
    return grid


def _number(spec: dict, key: str, name: str, integer: bool = False):
    if key not in spec:
        raise ValueError(f"search space {name}: missing {key!r}")
    value = spec[key]
    if isinstance(value, str) and _NUMBER.match(value.strip()):
        value = float(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"search space {name}: {key} must be a number, got {spec[key]!r}")
    if integer:
        if float(value) != int(value):
            raise ValueError(f"search space {name}: {key} must be an integer, got {spec[key]!r}")
        return int(value)
    return float(value)


def parse_space(text: str, source: str = "search space") -> dict:
    """Read a YAML search space into ``{name: {"type", "low", "high"} | {"type": "choice", "values"}}``.

    The file maps each hyperparameter (dotted names reach into mappings:
    ``policy_kwargs.net_arch``) to a distribution::

        learning_rate: {type: loguniform, low: 1.0e-4, high: 1.0e-3}
        gamma: {type: uniform, low: 0.9, high: 0.99}
        batch_size: {type: choice, values: [64, 128, 256]}
        gradient_steps: {type: int, low: 1, high: 4}        # low and high included
        buffer_size: {type: logint, low: 10000, high: 1000000}
        policy_kwargs.net_arch: {type: choice, values: [[64, 64], [256, 256]]}

    Raises ValueError with a one-line message for anything else.
    """
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        first = " ".join(str(exc).split())
        raise ValueError(f"{source} does not parse as YAML: {first}") from None
    if not isinstance(data, dict) or not data:
        raise ValueError(f"{source} must be a mapping of hyperparameter names to distributions")
    space = {}
    for name, spec in data.items():
        if not isinstance(name, str) or not name or name.startswith("_"):
            raise ValueError(f"{source}: bad hyperparameter name {name!r}")
        if not isinstance(spec, dict) or "type" not in spec:
            raise ValueError(f"{source} {name}: expected a mapping with a type ({', '.join(SPACE_TYPES)})")
        kind = spec["type"]
        if kind not in SPACE_TYPES:
            raise ValueError(f"{source} {name}: unknown type {kind!r}; choose one of {', '.join(SPACE_TYPES)}")
        allowed = {"type", "values"} if kind == "choice" else {"type", "low", "high"}
        extra = set(spec) - allowed
        if extra:
            raise ValueError(f"{source} {name}: unexpected {', '.join(sorted(map(str, extra)))}")
        if kind == "choice":
            values = spec.get("values")
            if not isinstance(values, list) or not values:
                raise ValueError(f"{source} {name}: choice needs a non-empty list of values")
            values = [parse_value(v) if isinstance(v, str) else v for v in values]
            canonical = [json.dumps(v, sort_keys=True) for v in values]
            if len(set(canonical)) != len(canonical):
                raise ValueError(f"{source} {name}: a choice value is listed twice")
            space[name] = {"type": "choice", "values": values}
            continue
        integer = kind in ("int", "logint")
        low, high = _number(spec, "low", name, integer), _number(spec, "high", name, integer)
        if not low < high:
            raise ValueError(f"{source} {name}: low must be below high, got {low} and {high}")
        if kind in ("loguniform", "logint") and low <= 0:
            raise ValueError(f"{source} {name}: {kind} needs low > 0, got {low}")
        space[name] = {"type": kind, "low": low, "high": high}
    return space


def optuna_distributions(space: dict) -> dict:
    """The Optuna distributions of a parsed space (choices of lists or mappings are offered to
    Optuna as their JSON text, which :func:`decode_params` turns back into values)."""
    from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

    out = {}
    for name, spec in space.items():
        kind = spec["type"]
        if kind == "choice":
            out[name] = CategoricalDistribution([_encode_choice(v) for v in spec["values"]])
        elif kind in ("uniform", "loguniform"):
            out[name] = FloatDistribution(spec["low"], spec["high"], log=kind == "loguniform")
        else:
            out[name] = IntDistribution(spec["low"], spec["high"], log=kind == "logint")
    return out


def _encode_choice(value):
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return "json:" + json.dumps(value, sort_keys=True)


def decode_params(params: dict) -> dict:
    """Search parameters (as Optuna suggests them) -> hyperparameter overrides."""
    out = {}
    for name, value in params.items():
        if isinstance(value, str) and value.startswith("json:"):
            value = json.loads(value[len("json:"):])
        out[name] = value
    return out


def nest(overrides: dict) -> dict:
    """``{"policy_kwargs.net_arch": [64]}`` -> ``{"policy_kwargs": {"net_arch": [64]}}``."""
    out: dict = {}
    for key, value in overrides.items():
        parts = key.split(".")
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"hyperparameter {key}: {part} is both a value and a mapping")
        node[parts[-1]] = copy.deepcopy(value)
    return out


def _merge(base: dict, extra: dict) -> dict:
    merged = copy.deepcopy(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


def config_id(config: dict) -> str:
    """Eight hex digits naming a configuration (its canonical JSON's SHA-1)."""
    return hashlib.sha1(json.dumps(config, sort_keys=True).encode()).hexdigest()[:8]


def trial_name(config: dict, seed: int) -> str:
    return f"{config_id(config)}-seed{seed}"


def describe_config(config: dict) -> str:
    """``k=v`` pairs of a configuration (``-`` for none), as in the table."""
    if not config:
        return "-"
    return " ".join(f"{k}={_short(v)}" for k, v in config.items())


def _short(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return json.dumps(value, separators=(",", ":")) if not isinstance(value, str) else value


# ---------------------------------------------------------------------------------------
# The sweep's definition
# ---------------------------------------------------------------------------------------
@dataclass
class SweepSpec:
    """Everything that defines a sweep (``DIR/sweep.json``); the run-time settings (Ray address,
    CPUs per trial) are not part of it and may change on ``--resume``."""

    algo: str = "sac"
    env_id: str = "QuadTrackingResidual-v0"
    env_kwargs: dict = field(default_factory=dict)   # --env-kwargs (over the YAML's env_kwargs)
    train_env_kwargs: dict = field(default_factory=dict)  # --train-env-kwargs (training environments alone)
    seeds: list = field(default_factory=lambda: [0])
    hyperparams: dict = field(default_factory=dict)  # --hyperparams (dotted keys allowed)
    grid: dict = field(default_factory=dict)         # --grid: {name: [values]}
    search: str = "grid"                              # "grid" or "optuna"
    trials: int | None = None                         # optuna: configurations to try
    space: dict | None = None                         # optuna: parse_space(...) of --space
    space_file: str | None = None
    search_seed: int = 0
    metric: str = "rmse"
    timesteps: int | None = None                      # None: the YAML's n_timesteps
    n_envs: int | None = None                         # None: the YAML's n_envs
    eval_freq: int = 10_000
    checkpoint_freq: int = 50_000
    train_eval_episodes: int = 5
    eval_episodes: int = 20
    eval_seed: int = HELDOUT_SEED_BASE
    model: str = "best"                               # evaluate best_model.zip or final_model.zip
    torch_threads: int = 1

    # -- configurations -------------------------------------------------------------------
    def grid_configurations(self) -> list[dict]:
        """The grid's configurations in order (the last --grid key varies fastest)."""
        if not self.grid:
            return [{}]
        keys = list(self.grid)
        return [dict(zip(keys, values)) for values in itertools.product(*(self.grid[k] for k in keys))]

    def train_config(self, config: dict, seed: int, out) -> TrainConfig:
        """The :class:`TrainConfig` of one trial, built as ``quadtrack train`` builds it."""
        overrides = _merge(nest(self.hyperparams), nest(config))
        hyper = resolve_hyperparams(self.algo, self.env_id, overrides)
        timesteps = self.timesteps if self.timesteps is not None else int(float(hyper.get("n_timesteps", 100_000)))
        n_envs = self.n_envs if self.n_envs is not None else int(hyper.get("n_envs", 1))
        env_kwargs = merge_env_kwargs(hyper, self.env_kwargs)
        train_env_kwargs = merge_env_kwargs(hyper, self.train_env_kwargs, key="train_env_kwargs")
        return TrainConfig(algo=self.algo, env_id=self.env_id, env_kwargs=env_kwargs,
                           train_env_kwargs=train_env_kwargs, timesteps=timesteps,
                           seed=int(seed), n_envs=n_envs, out=str(out), hyperparams=hyper,
                           eval_freq=self.eval_freq, eval_episodes=self.train_eval_episodes,
                           checkpoint_freq=self.checkpoint_freq, device="cpu", torch_threads=self.torch_threads,
                           progress=False)

    def command_line(self) -> str:
        """An equivalent ``quadtrack sweep`` command (for the summary and the docs)."""
        import shlex

        parts = ["quadtrack", "sweep", "--algo", self.algo, "--env", self.env_id,
                 "--seeds", *map(str, self.seeds)]
        if self.env_kwargs:
            parts += ["--env-kwargs", *(f"{k}={_yaml_inline(v)}" for k, v in self.env_kwargs.items())]
        if self.train_env_kwargs:
            parts += ["--train-env-kwargs", *(f"{k}={_yaml_inline(v)}" for k, v in self.train_env_kwargs.items())]
        if self.hyperparams:
            parts += ["--hyperparams", *(f"{k}={_yaml_inline(v)}" for k, v in self.hyperparams.items())]
        if self.grid:
            parts += ["--grid", *(f"{k}=" + ",".join(_yaml_inline(v) for v in vs) for k, vs in self.grid.items())]
        if self.search == "optuna":
            parts += ["--search", "optuna", "--trials", str(self.trials), "--space", str(self.space_file)]
            if self.search_seed:
                parts += ["--search-seed", str(self.search_seed)]
        if self.metric != "rmse":
            parts += ["--metric", self.metric]
        if self.timesteps is not None:
            parts += ["--timesteps", str(self.timesteps)]
        if self.n_envs is not None:
            parts += ["--n-envs", str(self.n_envs)]
        defaults = SweepSpec()
        for name, flag in (("eval_freq", "--eval-freq"), ("checkpoint_freq", "--checkpoint-freq"),
                           ("train_eval_episodes", "--train-eval-episodes"), ("eval_episodes", "--eval-episodes"),
                           ("eval_seed", "--eval-seed"), ("model", "--model"), ("torch_threads", "--threads")):
            if getattr(self, name) != getattr(defaults, name):
                parts += [flag, str(getattr(self, name))]
        return shlex.join(parts)

    # -- persistence ----------------------------------------------------------------------
    def to_dict(self) -> dict:
        return copy.deepcopy(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: dict) -> SweepSpec:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"unknown sweep keys: {', '.join(sorted(unknown))}")
        return cls(**copy.deepcopy(data))

    @classmethod
    def load(cls, sweep_dir) -> SweepSpec:
        path = Path(sweep_dir) / SPEC_FILE
        if not path.exists():
            raise ValueError(f"{sweep_dir} holds no sweep (no {SPEC_FILE})")
        try:
            return cls.from_dict(json.loads(path.read_text())["spec"])
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            raise ValueError(f"unreadable {path}: {exc}") from None


def _yaml_inline(value) -> str:
    if isinstance(value, str):
        return value
    return yaml.safe_dump(value, default_flow_style=True, width=10_000).strip().removesuffix("...").strip()


def validate_spec(spec: SweepSpec) -> None:
    """Check a sweep definition completely (one-line ValueError); nothing is started or written."""
    from agents.environments import env_spec

    if spec.algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {spec.algo!r}; choose one of {', '.join(ALGORITHMS)}")
    env_spec(spec.env_id)
    if not spec.seeds:
        raise ValueError("--seeds needs at least one seed")
    if len(set(spec.seeds)) != len(spec.seeds):
        raise ValueError("--seeds lists a seed twice")
    if spec.search not in ("grid", "optuna"):
        raise ValueError(f"unknown search {spec.search!r}; choose grid or optuna")
    if spec.metric not in OBJECTIVES:
        raise ValueError(f"unknown metric {spec.metric!r}; choose one of {', '.join(OBJECTIVES)}")
    if spec.model not in ("best", "final"):
        raise ValueError(f"--model must be best or final, got {spec.model!r}")
    for name in ("eval_freq", "checkpoint_freq", "train_eval_episodes", "eval_episodes", "torch_threads"):
        value = getattr(spec, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name.replace('_', '-')} must be a positive integer, got {value!r}")
    from agents.evaluate import held_out_seeds

    held_out_seeds(spec.eval_seed, spec.eval_episodes)
    if spec.search == "optuna":
        if spec.grid:
            raise ValueError("--grid and --search optuna exclude each other (put the values in the --space file)")
        if not spec.space:
            raise ValueError("--search optuna needs --space FILE.yml")
        if not isinstance(spec.trials, int) or spec.trials < 1:
            raise ValueError("--search optuna needs --trials N (N >= 1 configurations)")
        clash = set(spec.space) & set(spec.hyperparams)
        if clash:
            raise ValueError(f"{', '.join(sorted(clash))} both fixed (--hyperparams) and searched (--space)")
        probes = _space_corners(spec.space)
    else:
        if spec.trials is not None or spec.space is not None:
            raise ValueError("--trials and --space need --search optuna")
        clash = set(spec.grid) & set(spec.hyperparams)
        if clash:
            raise ValueError(f"{', '.join(sorted(clash))} both fixed (--hyperparams) and in --grid")
        probes = spec.grid_configurations()
    from agents.train import check_run

    for config in probes:
        for seed in spec.seeds:
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise ValueError(f"seeds must be non-negative integers, got {seed!r}")
            tc = spec.train_config(config, seed, "unused")
            tc.validate()
        # as quadtrack train checks a run, before any trial starts: the environment keywords, the
        # hyperparameters, the device, and the model built once (its constructor's own checks)
        check_run(tc, build=True)


def _space_corners(space: dict) -> list[dict]:
    """A configuration at each end of every range and each choice (enough to check the names and
    the seed ranges; the values in between are of the same kind)."""
    probes = []
    for name, spec in space.items():
        values = spec["values"] if spec["type"] == "choice" else [spec["low"], spec["high"]]
        probes += [{name: v} for v in values]
    return probes


def training_seed_overlaps(spec: SweepSpec) -> list[tuple[int, int]]:
    """Pairs of seeds whose first-start training seed ranges ``seed .. seed + n_envs - 1`` overlap
    (their training episodes are then partly the same; space seeds by at least n_envs)."""
    configs = spec.grid_configurations() if spec.search == "grid" else [{}]
    n_envs = spec.train_config(configs[0], spec.seeds[0], "unused").n_envs
    seeds = sorted(spec.seeds)
    return [(a, b) for a, b in itertools.combinations(seeds, 2) if abs(a - b) < n_envs]


# ---------------------------------------------------------------------------------------
# One trial (runs in a Ray worker; also callable directly)
# ---------------------------------------------------------------------------------------
def _write_json(path: Path, data) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


class _FolderLock:
    """Exclusive ``flock`` on ``folder/.lock``; waits up to ``timeout`` s for another holder."""

    def __init__(self, folder: Path, timeout: float = 300.0):
        self.path = folder / ".lock"
        self.timeout = timeout

    def __enter__(self):
        self.file = open(self.path, "a+")
        deadline = time.monotonic() + self.timeout
        while True:
            try:
                fcntl.flock(self.file, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return self
            except BlockingIOError:
                if time.monotonic() > deadline:
                    self.file.close()
                    raise RuntimeError(f"{self.path.parent} stays locked by another process") from None
                time.sleep(0.5)

    def __exit__(self, *exc):
        fcntl.flock(self.file, fcntl.LOCK_UN)
        self.file.close()
        return False


def read_attempts(folder) -> list[dict]:
    path = Path(folder) / "attempts.jsonl"
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:  # a line cut by a kill
            continue
    return rows


def _record_attempt(folder: Path, entry: dict) -> None:
    with (folder / "attempts.jsonl").open("a") as f:
        f.write(json.dumps(entry) + "\n")
        f.flush()
        os.fsync(f.fileno())


def _clear_run_outputs(folder: Path) -> None:
    for name in _RUN_OUTPUTS:
        path = folder / name
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()


def _finalize_from_checkpoint(folder: Path, checkpoint: dict) -> None:
    """Training ended but the final model was not saved (killed in between): the last
    checkpoint, taken at the end of training, is the final model."""
    from agents.policy import sidecar_path

    src = folder / "checkpoints" / checkpoint["model"]
    shutil.copyfile(src, folder / "final_model.zip.tmp")
    os.replace(folder / "final_model.zip.tmp", folder / "final_model.zip")
    if sidecar_path(src).exists():
        shutil.copyfile(sidecar_path(src), folder / "final_model.json")


def _episode_rows(episodes, dt) -> list[dict]:
    from agents.evaluate import METRIC_KEYS, episode_metrics

    rows = []
    for e in episodes:
        m = episode_metrics(e, dt)
        rows.append({"seed": e.seed, "diverged": e.diverged, **{k: (None if m is None else m[k]) for k in METRIC_KEYS}})
    return rows


def heldout_evaluation(model_path, episodes: int, seed: int) -> dict:
    """The held-out evaluation of a saved model: its policy (and, in a residual environment, the
    expert alone: the zero residual) on episodes seeded ``seed + k``.

    ``{"model", "env_id", "env_kwargs", "episodes", "seed", "policies": {"policy": summary,
    "expert": summary}, "per_episode": {"policy": [{"seed", "diverged", "rmse", ...}], ...}}``
    where a summary is :func:`agents.evaluate.summarize` (so ``policies["policy"]`` equals
    ``agents.evaluate.evaluate(...)["policies"]["residual"]`` for the same model and episodes).
    """
    from agents.evaluate import evaluate_policy_on, held_out_seeds, summarize, zero_policy
    from agents.policy import load_policy, model_policy

    model, spec = load_policy(model_path)
    if spec is None:
        raise ValueError(f"{model_path} has no description of its environment")
    seeds = held_out_seeds(seed, episodes)
    found = {}

    def policy_factory(env):
        found["expert"] = getattr(getattr(env, "params", None), "expert", None) is not None
        return model_policy(model, env.single_observation_space, spec.normalizer())

    eps, dt = evaluate_policy_on(spec.env_id, spec.env_kwargs, seeds, policy_factory)
    result = {"model": str(model_path), "env_id": spec.env_id, "env_kwargs": spec.env_kwargs,
              "episodes": len(seeds), "seed": seed, "policies": {"policy": summarize(eps, dt)},
              "per_episode": {"policy": _episode_rows(eps, dt)}}
    if found.get("expert"):
        expert_eps, dt = evaluate_policy_on(spec.env_id, spec.env_kwargs, seeds,
                                            lambda env: zero_policy(env.action_space))
        result["policies"]["expert"] = summarize(expert_eps, dt)
        result["per_episode"]["expert"] = _episode_rows(expert_eps, dt)
    return result


def run_trial(sweep_dir, config: dict, seed: int, *, search_params: dict | None = None,
              cpus: int | None = None) -> dict:
    """Train (or resume, or only evaluate) one trial and evaluate it; returns its ``heldout.json``.

    A trial whose ``heldout.json`` exists is finished: it is returned as it is, nothing starts.
    """
    sweep_dir = Path(sweep_dir)
    spec = SweepSpec.load(sweep_dir)
    name = trial_name(config, seed)
    folder = sweep_dir / TRIALS_DIR / name
    folder.mkdir(parents=True, exist_ok=True)
    with _FolderLock(folder):
        done = _read_json(folder / FINISHED_FILE)
        if done is not None:
            return done
        if not (folder / "trial.json").exists():
            _write_json(folder / "trial.json", {"name": name, "config_id": config_id(config), "config": config,
                                                "seed": seed, "search_params": search_params,
                                                "created": time.time()})
        tc = spec.train_config(config, seed, folder)
        latest = _read_json(folder / "checkpoints" / "latest.json")
        if latest is not None and int(latest["steps"]) >= tc.timesteps:
            mode = "evaluate"
        elif latest is not None:
            mode = "resume"
        else:
            mode = "fresh"
        attempts = read_attempts(folder)
        _record_attempt(folder, {"attempt": len(attempts) + 1, "mode": mode, "time": time.time(),
                                 "steps_at_start": int(latest["steps"]) if latest else 0, "pid": os.getpid(),
                                 "node": socket.gethostname()})
        (folder / "error.txt").unlink(missing_ok=True)
        try:
            return _train_and_evaluate(folder, spec, tc, mode, latest, cpus)
        except Exception:  # (an interruption is not an error: the trial is just unfinished)
            (folder / "error.txt").write_text(traceback.format_exc())
            raise


def _train_and_evaluate(folder: Path, spec: SweepSpec, tc: TrainConfig, mode: str, latest, cpus) -> dict:
    from agents.train import train

    if cpus:
        import numba

        numba.set_num_threads(max(1, min(int(cpus), numba.config.NUMBA_NUM_THREADS)))
    started = time.perf_counter()
    command = spec.command_line()  # (the models' sidecars record the sweep that trained them)
    if mode == "fresh":
        _clear_run_outputs(folder)  # a start that never reached a checkpoint
        train(tc, command=command)
    elif mode == "resume":
        train(tc, resume=True, command=command)  # loads config.yml and the last checkpoint
    elif not (folder / "final_model.zip").exists():
        _finalize_from_checkpoint(folder, latest)
    train_attempt = time.perf_counter() - started
    train_summary = _read_json(folder / "summary.json") or {}
    latest = _read_json(folder / "checkpoints" / "latest.json") or {}
    model_path = folder / f"{spec.model}_model.zip"
    if not model_path.exists():
        model_path = folder / "final_model.zip"
    t0 = time.perf_counter()
    result = heldout_evaluation(model_path, spec.eval_episodes, spec.eval_seed)
    eval_seconds = time.perf_counter() - t0
    train_seconds = float(train_summary.get("wall_s", latest.get("wall_s", train_attempt)))
    result.update({"name": folder.name, "seed": tc.seed, "steps": int(latest.get("steps", 0)),
                   "train_seconds": train_seconds, "eval_seconds": eval_seconds,
                   "wall_seconds": train_seconds + eval_seconds, "finished": time.time()})
    _write_json(folder / FINISHED_FILE, result)
    return result


def objective_values(result: dict | None) -> dict:
    """The numbers a trial reports to Tune (inf where every episode diverged)."""
    stats = (result or {}).get("policies", {}).get("policy", {})
    out = {}
    for key in AGGREGATE_METRICS:
        value = stats.get(key)
        value = value.get("mean") if isinstance(value, dict) else value
        out[key] = float("inf") if value is None else float(value)
    return out


def tune_trainable(config: dict) -> dict:
    """Ray Tune's function trainable: one trial (:func:`run_trial`), its metrics as the result."""
    sweep_dir = config[_SWEEP_DIR_KEY]
    if _TRIAL_KEY in config:
        trial = config[_TRIAL_KEY]
        overrides, seed, params = trial["config"], int(trial["seed"]), trial.get("search_params")
    else:  # suggested by Optuna (through Tune's Repeater, which numbers the seeds)
        spec = SweepSpec.load(sweep_dir)
        params = {k: config[k] for k in spec.space}
        overrides = decode_params(params)
        seed = int(spec.seeds[int(config.get(_TRIAL_INDEX, 0))])
    result = run_trial(sweep_dir, overrides, seed, search_params=params, cpus=config.get(_CPUS_KEY))
    return objective_values(result)


# ---------------------------------------------------------------------------------------
# State of a sweep folder and its summary
# ---------------------------------------------------------------------------------------
def known_trials(sweep_dir) -> dict:
    """``{name: trial.json}`` of every trial folder that has started."""
    root = Path(sweep_dir) / TRIALS_DIR
    out = {}
    if root.is_dir():
        for folder in sorted(root.iterdir()):
            info = _read_json(folder / "trial.json")
            if info is not None:
                out[folder.name] = info
    return out


def expected_trials(spec: SweepSpec, sweep_dir) -> list[dict]:
    """The trials of the sweep in table order: ``[{"name", "config", "seed", "search_params"}]``.

    Grid: every configuration x seed, in order. Optuna: the configurations suggested so far
    (in the order of their first start), each with every seed.
    """
    if spec.search == "grid":
        configs = [(c, None) for c in spec.grid_configurations()]
    else:
        groups = {}
        for info in sorted(known_trials(sweep_dir).values(), key=lambda i: i.get("created", 0)):
            groups.setdefault(config_id(info["config"]), (info["config"], info.get("search_params")))
        configs = list(groups.values())
    return [{"name": trial_name(c, s), "config": c, "seed": s, "search_params": p}
            for c, p in configs for s in spec.seeds]


def is_finished(sweep_dir, name: str) -> bool:
    return (Path(sweep_dir) / TRIALS_DIR / name / FINISHED_FILE).exists()


def trial_entry(sweep_dir, trial: dict) -> dict:
    """The summary entry of one trial (from its folder)."""
    folder = Path(sweep_dir) / TRIALS_DIR / trial["name"]
    result = _read_json(folder / FINISHED_FILE)
    attempts = read_attempts(folder)
    entry = {"name": trial["name"], "seed": trial["seed"], "config": trial["config"],
             "config_id": config_id(trial["config"])}
    if result is not None:
        status = "finished"
    elif (folder / "error.txt").exists():
        status = "error"
    elif attempts:
        status = "unfinished"
    else:
        status = "pending"
    entry["status"] = status
    stats = (result or {}).get("policies", {}).get("policy", {})
    for key in AGGREGATE_METRICS:
        value = stats.get(key)
        entry[key] = value.get("mean") if isinstance(value, dict) else value
    expert = (result or {}).get("policies", {}).get("expert")
    entry["expert"] = None if expert is None else {k: (expert[k]["mean"] if isinstance(expert[k], dict)
                                                       else expert[k]) for k in AGGREGATE_METRICS}
    entry.update({
        "wall_seconds": None if result is None else result.get("wall_seconds"),
        "train_seconds": None if result is None else result.get("train_seconds"),
        "steps": None if result is None else result.get("steps"),
        "attempts": len(attempts),
        "run_dir": str(folder),
        "model": None if result is None else result.get("model"),
    })
    if status == "error":
        lines = [ln for ln in (folder / "error.txt").read_text().strip().splitlines() if ln.strip()]
        entry["error"] = lines[-1] if lines else "error"
    return entry


def build_summary(sweep_dir, spec: SweepSpec | None = None, extra: dict | None = None) -> dict:
    """summary.json of a sweep folder: every trial, per-configuration and overall aggregates."""
    from agents.stats import aggregate

    sweep_dir = Path(sweep_dir)
    spec = spec or SweepSpec.load(sweep_dir)
    trials = [trial_entry(sweep_dir, t) for t in expected_trials(spec, sweep_dir)]
    finished = [t for t in trials if t["status"] == "finished"]
    configurations = []
    for cid in dict.fromkeys(t["config_id"] for t in trials):
        mine = [t for t in trials if t["config_id"] == cid]
        done = [t for t in mine if t["status"] == "finished"]
        configurations.append({"config_id": cid, "config": mine[0]["config"], "seeds": [t["seed"] for t in mine],
                               "finished": len(done), "aggregate": aggregate(done, AGGREGATE_METRICS)})
    complete = [c for c in configurations if c["finished"] == len(spec.seeds)
                and c["aggregate"][spec.metric]["mean"] is not None]
    best = min(complete, key=lambda c: c["aggregate"][spec.metric]["mean"]) if complete else None
    counts = {s: sum(t["status"] == s for t in trials) for s in ("finished", "error", "unfinished", "pending")}
    summary = {
        "command": spec.command_line(),
        "sweep": spec.to_dict(),
        "grid": spec.grid_configurations() if spec.search == "grid" else None,
        "counts": counts,
        "trials": trials,
        "aggregate": aggregate(finished, AGGREGATE_METRICS),
        "configurations": configurations,
        "best": None if best is None else {"config_id": best["config_id"], "config": best["config"],
                                           "metric": spec.metric, spec.metric: best["aggregate"][spec.metric]},
        "statistics": "aggregate: over the finished trials (one value per trial: the mean over its "
                      f"{spec.eval_episodes} held-out episodes); mean, interquartile mean (iqm) and 95 % "
                      "percentile bootstrap intervals (ci95 of the mean, iqm_ci95), bootstrap seed 0",
    }
    summary.update(extra or {})
    return summary


def write_summary(sweep_dir, spec: SweepSpec | None = None, extra: dict | None = None) -> dict:
    summary = build_summary(sweep_dir, spec, extra)
    _write_json(Path(sweep_dir) / SUMMARY_FILE, summary)
    return summary


def _fmt(value, digits: int = 4) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return f"{value:.{digits}g}"


def _pct(share) -> str:
    return "n/a" if share is None else f"{100 * share:.0f} %"


def _fmt_ci(stat: dict) -> str:
    if stat.get("mean") is None:
        return "n/a"
    lo, hi = stat["ci95"]
    return f"{stat['mean']:.4g} [{lo:.4g}, {hi:.4g}]"


def _table(header, rows) -> list[str]:
    widths = [max(len(str(r[i])) for r in (header, *rows)) for i in range(len(header))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(header, widths)).rstrip(),
             "  ".join("-" * w for w in widths)]
    return lines + ["  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]


def format_summary(summary: dict) -> str:
    """The sweep as plain text: one row per trial, then mean [95 % CI] and IQM per configuration."""
    sweep = summary["sweep"]
    c = summary["counts"]
    lines = [f"sweep of {sweep['algo']} on {sweep['env_id']}: {len(summary['trials'])} trials "
             f"({c['finished']} finished, {c['error']} failed, {c['unfinished'] + c['pending']} to run); "
             f"held-out evaluation: {sweep['eval_episodes']} episodes from seed {sweep['eval_seed']}, "
             f"{sweep['model']} model"]
    rows = [(t["name"], t["seed"], describe_config(t["config"]), t["status"], _fmt(t["rmse"]), _fmt(t["chattering"]),
             _fmt(t["max_error"]), _pct(t["diverged_share"]),
             _fmt(t["wall_seconds"], 3)) for t in summary["trials"]]
    lines += _table(("trial", "seed", "config", "status", "RMSE", "chattering", "max error", "diverged", "wall [s]"),
                    rows)
    lines.append("")
    agg_rows = []
    for conf in summary["configurations"]:
        a = conf["aggregate"]
        agg_rows.append((describe_config(conf["config"]), f"{conf['finished']}/{len(conf['seeds'])}",
                         _fmt_ci(a["rmse"]), _fmt(a["rmse"]["iqm"]), _fmt_ci(a["chattering"]),
                         _fmt_ci(a["max_error"]), _pct(a["diverged_share"]["mean"])))
    if len(summary["configurations"]) > 1:
        a = summary["aggregate"]
        agg_rows.append(("all trials", f"{c['finished']}/{len(summary['trials'])}", _fmt_ci(a["rmse"]),
                         _fmt(a["rmse"]["iqm"]), _fmt_ci(a["chattering"]), _fmt_ci(a["max_error"]),
                         _pct(a["diverged_share"]["mean"])))
    lines += _table(("configuration", "seeds", "RMSE mean [95% CI]", "RMSE IQM", "chattering mean [95% CI]",
                     "max error mean [95% CI]", "diverged"), agg_rows)
    if summary.get("best") and len(summary["configurations"]) > 1:
        best = summary["best"]
        lines.append(f"best configuration by mean {best['metric']}: {describe_config(best['config'])}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# Running a sweep on Ray Tune
# ---------------------------------------------------------------------------------------
def _trial_dirname(trial) -> str:
    return f"trial_{trial.trial_id}"


def _tuner(ray, trainable_config: dict, sweep_dir: Path, cpus: int, *, search_alg=None, num_samples: int = 1,
           on_complete=None):
    from ray import tune

    class Progress(tune.Callback):
        def on_trial_complete(self, iteration, trials, trial, **info):
            if on_complete is not None:
                on_complete(trial.config, trial.last_result, None)

        def on_trial_error(self, iteration, trials, trial, **info):
            if on_complete is not None:
                on_complete(trial.config, None, "error")

    stamp = time.strftime("%Y%m%d-%H%M%S") + f"-{os.getpid()}"
    return tune.Tuner(
        tune.with_resources(tune_trainable, {"cpu": cpus}),
        param_space=trainable_config,
        tune_config=tune.TuneConfig(search_alg=search_alg, num_samples=num_samples, reuse_actors=True,
                                    trial_dirname_creator=_trial_dirname),
        run_config=tune.RunConfig(name=f"tune-{stamp}", storage_path=str(sweep_dir / "tune"), verbose=0,
                                  failure_config=tune.FailureConfig(max_failures=0), callbacks=[Progress()]),
    )


def pending_trials(spec: SweepSpec, sweep_dir) -> list[dict]:
    """The expected trials that have not finished (never started, unfinished or failed)."""
    return [t for t in expected_trials(spec, sweep_dir) if not is_finished(sweep_dir, t["name"])]


def work_left(spec: SweepSpec, sweep_dir) -> bool:
    """Whether a trial is left to run (an unfinished one, or an Optuna configuration to suggest)."""
    if pending_trials(spec, sweep_dir):
        return True
    if spec.search == "optuna":
        known = {config_id(t["config"]) for t in expected_trials(spec, sweep_dir)}
        return len(known) < spec.trials
    return False


def run_sweep(sweep_dir, *, ray, cpus_per_trial: int = 1, log=None) -> dict:
    """Run every unfinished trial of the sweep in ``sweep_dir`` (``sweep.json`` written) on the
    initialised Ray ``ray``; returns the summary (also written to ``summary.json``)."""
    sweep_dir = Path(sweep_dir).resolve()
    spec = SweepSpec.load(sweep_dir)
    log = log or (lambda text: print(text, file=sys.stderr, flush=True))
    base = {_SWEEP_DIR_KEY: str(sweep_dir), _CPUS_KEY: int(cpus_per_trial)}

    def on_complete(config, result, error):
        if _TRIAL_KEY in config:
            name = config[_TRIAL_KEY]["name"]
        else:
            params = {k: config[k] for k in spec.space}
            name = trial_name(decode_params(params), spec.seeds[int(config.get(_TRIAL_INDEX, 0))])
        if error:
            log(f"trial {name}: failed (see {sweep_dir / TRIALS_DIR / name / 'error.txt'})")
        else:
            log(f"trial {name}: {spec.metric} {_fmt((result or {}).get(spec.metric))}")
        write_summary(sweep_dir, spec)

    # 1. Known trials that have not finished: every grid trial; for Optuna, the seeds still
    #    missing from configurations already suggested (by a sweep that was interrupted).
    todo = pending_trials(spec, sweep_dir)
    if todo:
        log(f"{len(todo)} trial(s) to run, {cpus_per_trial} CPU(s) each")
        space = dict(base)
        space[_TRIAL_KEY] = _grid_search([{k: t[k] for k in ("name", "config", "seed", "search_params")}
                                          for t in todo])
        _tuner(ray, space, sweep_dir, cpus_per_trial, on_complete=on_complete).fit()
    # 2. Optuna: the configurations still to suggest, told the results of the finished ones.
    #    The sampler's seed is search_seed + the number of configurations known, so a resumed
    #    search does not draw its first random points again; a suggestion that repeats a known
    #    configuration is not trained twice (its trials are finished), and another round asks
    #    for the configurations still missing (three rounds at most).
    for _ in range(3 if spec.search == "optuna" else 0):
        summary = build_summary(sweep_dir, spec)
        remaining = spec.trials - len(summary["configurations"])
        if remaining <= 0:
            break
        import optuna
        from ray.tune.search import Repeater
        from ray.tune.search.optuna import OptunaSearch

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        points, rewards = [], []
        known = expected_trials(spec, sweep_dir)
        for conf in summary["configurations"]:
            value = conf["aggregate"][spec.metric]["mean"]
            params = next((t.get("search_params") for t in known if config_id(t["config"]) == conf["config_id"]),
                          None)
            if params is not None and value is not None and conf["finished"] == len(spec.seeds):
                points.append(params)
                rewards.append(value)
        searcher = OptunaSearch(optuna_distributions(spec.space), metric=spec.metric, mode="min",
                                seed=spec.search_seed + len(summary["configurations"]),
                                points_to_evaluate=points or None, evaluated_rewards=rewards or None)
        log(f"optuna: {remaining} configuration(s) x {len(spec.seeds)} seed(s) to run"
            + (f", {len(points)} known" if points else ""))
        _tuner(ray, dict(base), sweep_dir, cpus_per_trial,
               search_alg=Repeater(searcher, repeat=len(spec.seeds), set_index=True),
               num_samples=remaining * len(spec.seeds), on_complete=on_complete).fit()
    return write_summary(sweep_dir, spec)


def _grid_search(values: list):
    from ray import tune

    return tune.grid_search(values)


def check_extension(spec: SweepSpec, sweep_dir, timesteps: int) -> None:
    """A one-line ValueError unless ``timesteps`` is above the most environment steps a trial of
    the sweep trains (``--timesteps``, or the YAML's): what :func:`extend_sweep` needs."""
    budget = max((spec.train_config(t["config"], t["seed"], sweep_dir).timesteps
                  for t in expected_trials(spec, sweep_dir)), default=0)
    if int(timesteps) <= budget:
        raise ValueError(f"the sweep trains {budget:,} steps per trial; give --timesteps above that "
                         f"to train it for longer")


def extend_sweep(sweep_dir, timesteps: int) -> list[str]:
    """Train the sweep in ``sweep_dir`` for longer: ``timesteps`` steps per trial from now on.

    ``sweep.json`` records the new budget (its ``"extended"`` list keeps each earlier one, and its
    command is the new budget's), and every trial that finished with fewer steps is made
    unfinished again: its ``heldout.json`` is renamed ``heldout-<steps>.json`` (kept). A
    ``--resume`` then continues each such trial from its last checkpoint, as ``quadtrack train
    --resume --timesteps`` does (``agents.train``: the model, its optimiser and replay buffer,
    the evaluation history; fresh training episodes), selects its model over the whole
    evaluation history and evaluates it on the held-out episodes again. Returns the names of
    the trials made unfinished. Raises a one-line ValueError if ``timesteps`` is not above the
    sweep's budget.
    """
    sweep_dir = Path(sweep_dir)
    spec = SweepSpec.load(sweep_dir)
    check_extension(spec, sweep_dir, timesteps)
    record = json.loads((sweep_dir / SPEC_FILE).read_text())
    record.setdefault("extended", []).append({"time": time.time(), "timesteps_before": spec.timesteps,
                                              "command_before": record.get("command")})
    spec.timesteps = int(timesteps)
    record["spec"] = spec.to_dict()
    record["command"] = spec.command_line()
    _write_json(sweep_dir / SPEC_FILE, record)
    reopened = []
    for trial in expected_trials(spec, sweep_dir):
        folder = sweep_dir / TRIALS_DIR / trial["name"]
        done = _read_json(folder / FINISHED_FILE)
        steps = None if done is None else int(done.get("steps", 0))
        if steps is not None and steps < spec.timesteps:
            os.replace(folder / FINISHED_FILE, folder / f"heldout-{steps}.json")
            reopened.append(trial["name"])
    return reopened


def create_sweep(sweep_dir, spec: SweepSpec, extra: dict | None = None) -> Path:
    """Write ``sweep.json`` into a new sweep folder (refused if the folder already holds a sweep)."""
    sweep_dir = Path(sweep_dir)
    if (sweep_dir / SPEC_FILE).exists():
        raise ValueError(f"{sweep_dir} already holds a sweep; continue it with --resume or pick another --out")
    if (sweep_dir / TRIALS_DIR).exists():
        raise ValueError(f"{sweep_dir} has a {TRIALS_DIR}/ folder but no {SPEC_FILE}; pick another --out")
    sweep_dir.mkdir(parents=True, exist_ok=True)
    _write_json(sweep_dir / SPEC_FILE, {"spec": spec.to_dict(), "command": spec.command_line(),
                                        "created": time.time(), **(extra or {})})
    return sweep_dir
