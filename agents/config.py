"""The training configuration: one dataclass, resolved from the hyperparameter YAML files.

A run is described entirely by a :class:`TrainConfig`. ``quadtrack train`` builds it from
the command line, :func:`resolve_hyperparams` fills the algorithm's settings from
``agents/hyperparams/<algo>.yml`` (rl-baselines3-zoo's layout: one top-level entry per
environment id) and applies the ``--hyperparams k=v`` overrides, and the result is written
as ``config.yml`` beside the checkpoints, so a run folder always says exactly how it was made.

Seed ranges
-----------
Training, evaluation during training and the final held-out evaluation never share an
episode seed:

=========================  ==============================================================
training environments      sub-environment ``i`` of the ``r``-th start of a run (``r = 0``
                           first start, ``r = 1`` first ``--resume``, ...) is reset once
                           with seed ``seed + r * n_envs + i``; its later episodes continue
                           that generator. Must stay below :data:`EVAL_SEED_BASE`.
evaluation during training episode ``k`` uses seed ``EVAL_SEED_BASE + k`` (100,000 + k), the
                           same episodes at every evaluation, so the curve is comparable.
held-out evaluation        ``quadtrack evaluate`` seeds episode ``k`` with ``seed + k`` and
                           requires ``seed >= HELDOUT_SEED_BASE`` (default 1,000,000).
=========================  ==============================================================
"""

from __future__ import annotations

import copy
import dataclasses
import importlib.resources
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from quad_env.checks import positive_number, real_number, whole_number

ALGORITHMS = ("sac", "td3", "ppo")
EVAL_SEED_BASE = 100_000
HELDOUT_SEED_BASE = 1_000_000

#: Keys of a hyperparameter entry that are not keyword arguments of the SB3 algorithm.
#: ``n_timesteps``, ``policy``, ``n_envs``, ``frame_stack``, ``normalize`` and ``env_kwargs``
#: follow rl-baselines3-zoo (``normalize``: false, true or a mapping of ``VecNormalize`` options
#: such as ``{norm_obs: true, norm_reward: false}``; ``env_kwargs``: ``gym.make`` keyword
#: arguments, under those given with ``--env-kwargs``); ``train_env_kwargs``, this package's, is
#: merged over ``env_kwargs`` for the training environments alone (under ``--train-env-kwargs``);
#: the ``residual_*`` and ``warmup*`` keys are this package's residual practice (see
#: :mod:`agents.residual`).
NON_ALGORITHM_KEYS = (
    "n_timesteps",
    "policy",
    "n_envs",
    "env_kwargs",
    "train_env_kwargs",
    "frame_stack",
    "normalize",
    "residual_zero_init",
    "residual_init_std",
    "warmup",
    "warmup_noise_std",
)

#: Defaults of the residual practice, used where a hyperparameter entry does not set them.
RESIDUAL_DEFAULTS = {
    "residual_zero_init": True,  # zero the actor's output layer: the first episodes fly like the expert
    "residual_init_std": 0.05,  # initial exploration std (SAC/PPO log-std, TD3 Gaussian action noise)
    "warmup": "zero",  # warm-up actions: "zero" (zero residual + noise) or "uniform" (SB3's default)
    "warmup_noise_std": 0.05,  # std of the warm-up noise around the zero residual
}


@dataclass
class TrainConfig:
    """Everything that defines a training run.

    Attributes
    ----------
    algo : {"sac", "td3", "ppo"}
    env_id : Gymnasium id (the package's ``QuadTrackingResidual-v0`` by default; any Box env works).
    env_kwargs : keyword arguments of ``gym.make`` for training and evaluation environments.
    train_env_kwargs : keyword arguments merged over ``env_kwargs`` for the training
        environments alone (:meth:`training_env_kwargs`): training on a wider randomisation
        than the task is judged on (domain randomisation). The evaluations during training,
        the saved policy's environment and ``quadtrack evaluate`` use ``env_kwargs``.
    timesteps : total environment steps (all sub-environments together).
    seed : base seed (see the module docstring for the seed ranges).
    n_envs : number of training sub-environments.
    out : run folder (checkpoints, best model, config.yml, evaluations.csv, TensorBoard logs).
    hyperparams : the resolved algorithm settings (YAML entry + overrides); written to config.yml.
    eval_freq : environment steps between evaluations.
    eval_episodes : episodes per evaluation during training.
    checkpoint_freq : environment steps between checkpoints (model, replay buffer, normaliser),
        taken at the first rollout start at or after each multiple (with the evaluation when one
        is due then); also at the end of training.
    device : torch device ("cpu" by default: small networks are faster there).
    torch_threads : torch intra-op threads (1 keeps a shared machine usable).
    progress : show a progress bar.
    starts : how many times this run has been started (0 before the first start; used by the
        training seed range).
    """

    algo: str = "sac"
    env_id: str = "QuadTrackingResidual-v0"
    env_kwargs: dict = field(default_factory=dict)
    train_env_kwargs: dict = field(default_factory=dict)
    timesteps: int = 200_000
    seed: int = 0
    n_envs: int = 1
    out: str = "runs/residual-sac"
    hyperparams: dict = field(default_factory=dict)
    eval_freq: int = 10_000
    eval_episodes: int = 5
    checkpoint_freq: int = 50_000
    device: str = "cpu"
    torch_threads: int = 1
    progress: bool = True
    starts: int = 0

    def validate(self) -> None:
        """Raise ValueError with a one-line message for an inconsistent configuration."""
        if self.algo not in ALGORITHMS:
            raise ValueError(f"unknown algorithm {self.algo!r}; choose one of {', '.join(ALGORITHMS)}")
        for name in ("timesteps", "n_envs", "eval_freq", "eval_episodes", "checkpoint_freq", "torch_threads"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if self.training_seed_end() > EVAL_SEED_BASE:
            raise ValueError(f"training seeds seed + starts * n_envs + i must stay below {EVAL_SEED_BASE} "
                             f"(held out for evaluation); got up to {self.training_seed_end() - 1}")
        if self.eval_episodes > HELDOUT_SEED_BASE - EVAL_SEED_BASE:
            raise ValueError("too many evaluation episodes")
        if not all(isinstance(m, dict) for m in (self.env_kwargs, self.train_env_kwargs, self.hyperparams)):
            raise ValueError("env_kwargs, train_env_kwargs and hyperparams must be mappings")

    def training_env_kwargs(self) -> dict:
        """``gym.make`` keyword arguments of the training environments: ``env_kwargs``, then
        ``train_env_kwargs`` over them (nested mappings such as ``reward_weights`` key by key)."""
        return merge_env_kwargs({"env_kwargs": self.env_kwargs}, self.train_env_kwargs)

    def training_seed_end(self) -> int:
        """One past the largest training seed this run will have used after its current start."""
        return self.seed + (self.starts + 1) * self.n_envs

    def training_seed(self) -> int:
        """Seed of sub-environment 0 for the current start (sub-environment i adds i)."""
        return self.seed + self.starts * self.n_envs

    def to_dict(self) -> dict:
        """The configuration as plain data (NumPy numbers, which the checks take, as Python's:
        config.yml is safe YAML, which cannot hold them)."""
        return _plain(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: dict) -> TrainConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"unknown configuration keys: {', '.join(sorted(unknown))}")
        return cls(**copy.deepcopy(data))

    def save(self, path: str | Path) -> None:
        """Write the configuration as YAML (atomically: a crash leaves the old file)."""
        path = Path(path)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path) -> TrainConfig:
        return cls.from_dict(yaml.safe_load(Path(path).read_text()))


_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def yaml_value(text: str):
    """``yaml.safe_load`` of a command-line value, except that ``1e-4``-style numbers (strings
    in YAML 1.1) are floats."""
    value = yaml.safe_load(text) if text.strip() else None
    if isinstance(value, str) and _NUMBER.match(value.strip()):
        value = float(value)
    return value


def parse_key_values(items, what: str = "option") -> dict:
    """Parse ``["k=v", ...]`` into a dict; each value goes through :func:`yaml_value`.

    So ``n=3`` gives an int, ``x=0.5`` and ``lr=3e-4`` floats, ``name=butterfly`` a string,
    ``net_arch=[64,64]`` a list and ``policy_kwargs={net_arch: [64, 64]}`` a mapping. Nothing
    is ever evaluated as Python.
    """
    out = {}
    for item in items or ():
        key, sep, text = str(item).partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"{what} {item!r} is not of the form key=value")
        try:
            value = yaml_value(text)
        except yaml.YAMLError as exc:
            raise ValueError(f"{what} {key}: cannot parse value {text!r} "
                             f"({str(exc).splitlines()[0]})") from None
        out[key] = value
    return out


def hyperparams_file(algo: str) -> Path:
    """Path of the hyperparameter YAML of ``algo`` shipped with the package."""
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {', '.join(ALGORITHMS)}")
    return Path(str(importlib.resources.files("agents") / "hyperparams" / f"{algo}.yml"))


def load_hyperparams(algo: str, env_id: str) -> dict:
    """The entry of ``env_id`` in ``agents/hyperparams/<algo>.yml``.

    Environment ids may be written with or without a ``module:`` prefix. An id without an
    entry falls back to the ``default`` entry of the file.
    """
    table = yaml.safe_load(hyperparams_file(algo).read_text()) or {}
    short = env_id.split(":")[-1]
    for key in (env_id, short, "default"):
        if key in table:
            return copy.deepcopy(table[key])
    raise ValueError(f"no hyperparameters for {env_id!r} in {hyperparams_file(algo).name} and no default entry")


def resolve_hyperparams(algo: str, env_id: str, overrides: dict | None = None) -> dict:
    """Hyperparameters of a run: residual defaults, then the YAML entry, then ``overrides``.

    Nested mappings (``policy_kwargs``) are merged key by key, so
    ``policy_kwargs={net_arch: [32, 32]}`` keeps the file's other policy settings.
    """
    params = dict(RESIDUAL_DEFAULTS)
    params.update(load_hyperparams(algo, env_id))
    for key, value in (overrides or {}).items():
        if isinstance(value, dict) and isinstance(params.get(key), dict):
            merged = dict(params[key])
            merged.update(value)
            params[key] = merged
        else:
            params[key] = value
    if params.get("warmup") not in ("zero", "uniform"):
        raise ValueError(f"warmup must be 'zero' or 'uniform', got {params.get('warmup')!r}")
    return params


def merge_env_kwargs(hyperparams: dict, overrides: dict | None = None, key: str = "env_kwargs") -> dict:
    """``gym.make`` keyword arguments of a run: the YAML entry's ``env_kwargs`` (or the mapping
    under ``key``: ``train_env_kwargs``), then ``overrides`` (``--env-kwargs``,
    ``--train-env-kwargs``); nested mappings (``reward_weights``) are merged key by key."""
    merged = copy.deepcopy(hyperparams.get(key) or {})
    if not isinstance(merged, dict):
        raise ValueError(f"{key} must be a mapping, got {merged!r}")
    for name, value in (overrides or {}).items():
        if isinstance(value, dict) and isinstance(merged.get(name), dict):
            merged[name] = {**merged[name], **value}
        else:
            merged[name] = value
    return merged


def algorithm_kwargs(hyperparams: dict) -> dict:
    """The part of the hyperparameters passed to the SB3 algorithm's constructor."""
    return {k: copy.deepcopy(v) for k, v in hyperparams.items() if k not in NON_ALGORITHM_KEYS}


def check_algorithm_keys(algo: str, hyperparams: dict) -> None:
    """Refuse a hyperparameter that the SB3 algorithm does not take (before any run starts)."""
    import inspect

    from agents.residual import ALGORITHM_CLASSES

    accepted = set(inspect.signature(ALGORITHM_CLASSES[algo].__init__).parameters) - {"self"}
    unknown = sorted(set(algorithm_kwargs(hyperparams)) - accepted - {"learning_starts"})
    if unknown:
        raise ValueError(f"{algo} has no hyperparameter {', '.join(unknown)}")


def _plain(value):
    """``value`` with NumPy scalars and 0-d arrays, in any nesting of dicts, lists and tuples,
    as Python numbers (a deep copy)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        items = [_plain(v) for v in value]
        return type(value)(*items) if hasattr(value, "_fields") else type(value)(items)  # (a named tuple)
    if isinstance(value, np.generic) or (isinstance(value, np.ndarray) and value.ndim == 0):
        return value.item()
    return copy.deepcopy(value)


def _is_number(value) -> bool:
    """Whether ``value`` is a finite number by the package's one check (:func:`real_number`)."""
    try:
        real_number("value", value)
    except ValueError:
        return False
    return True


def _is_int(value, minimum: int) -> bool:
    """Whether ``value`` is an integer >= ``minimum`` by the package's check of a count
    (:func:`quad_env.checks.whole_number`: a NumPy one too; not a bool, not a whole float)."""
    try:
        whole_number("value", value, minimum=minimum)
    except ValueError:
        return False
    return True


def _number_in(low: float, high: float = math.inf, *, open_low: bool = False):
    return lambda v: _is_number(v) and (v > low if open_low else v >= low) and v <= high


def _train_freq(value) -> bool:
    """An int >= 1, or (n >= 1, "step" | "episode") as SB3's TrainFreq."""
    if isinstance(value, (list, tuple)):
        return len(value) == 2 and _is_int(value[0], 1) and value[1] in ("step", "episode")
    return _is_int(value, 1)


def _ent_coef(value) -> bool:
    """A number >= 0, or SAC's "auto" / "auto_<initial value > 0>"."""
    if isinstance(value, str):
        if value == "auto":
            return True
        head, _, initial = value.partition("_")
        try:
            return head == "auto" and float(initial) > 0.0 and math.isfinite(float(initial))
        except ValueError:
            return False
    return _is_number(value) and value >= 0.0


def _net_arch(value) -> bool:
    """A list of layer widths (ints >= 1), or a dict of such lists (pi, qf, vf)."""
    def widths(v):
        return isinstance(v, (list, tuple)) and all(_is_int(w, 1) for w in v)

    if isinstance(value, dict):
        return all(isinstance(k, str) and widths(v) for k, v in value.items())
    return widths(value)


#: The values the SB3 algorithms' keyword arguments take (what the rl-baselines3-zoo files and
#: ``--hyperparams`` set), checked before a run starts: SB3 refuses several of these only during
#: training (batch_size=-1 when it samples, train_freq=0 when it collects, a non-numeric tau at the
#: first update), some with an AssertionError, or never (tau="abc" in a run too short to update).
#: (description, check); a callable learning_rate or clip_range (a schedule) passes too.
ALGORITHM_VALUES = {
    "learning_rate": ("a number > 0 (or a schedule)", lambda v: callable(v) or _number_in(0.0, open_low=True)(v)),
    "buffer_size": ("an integer >= 1", lambda v: _is_int(v, 1)),
    "learning_starts": ("an integer >= 0", lambda v: _is_int(v, 0)),
    "batch_size": ("an integer >= 1", lambda v: _is_int(v, 1)),
    "tau": ("a number in (0, 1]", _number_in(0.0, 1.0, open_low=True)),
    "train_freq": ("an integer >= 1 or [n, 'step' | 'episode']", _train_freq),
    "gradient_steps": ("an integer >= 1, or -1 (as many as environment steps)", lambda v: v == -1 or _is_int(v, 1)),
    "n_steps": ("an integer >= 1", lambda v: _is_int(v, 1)),
    "ent_coef": ("a number >= 0, 'auto' or 'auto_<initial value>'", _ent_coef),
    "target_update_interval": ("an integer >= 1", lambda v: _is_int(v, 1)),
    "target_entropy": ("'auto' or a number", lambda v: v == "auto" or _is_number(v)),
    "policy_delay": ("an integer >= 1", lambda v: _is_int(v, 1)),
    "target_policy_noise": ("a number >= 0", _number_in(0.0)),
    "target_noise_clip": ("a number >= 0", _number_in(0.0)),
    "n_epochs": ("an integer >= 1", lambda v: _is_int(v, 1)),
    "gae_lambda": ("a number in [0, 1]", _number_in(0.0, 1.0)),
    "clip_range": ("a number > 0 (or a schedule)", lambda v: callable(v) or _number_in(0.0, open_low=True)(v)),
    "clip_range_vf": ("null or a number > 0", lambda v: v is None or callable(v) or _number_in(0.0, open_low=True)(v)),
    "vf_coef": ("a number >= 0", _number_in(0.0)),
    "max_grad_norm": ("a number > 0", _number_in(0.0, open_low=True)),
    "target_kl": ("null or a number > 0", lambda v: v is None or _number_in(0.0, open_low=True)(v)),
    "sde_sample_freq": ("an integer >= 1, or -1 (only at the start of a rollout)", lambda v: v == -1 or _is_int(v, 1)),
    "stats_window_size": ("an integer >= 1", lambda v: _is_int(v, 1)),
    "use_sde": ("true or false", lambda v: isinstance(v, bool)),
    "use_sde_at_warmup": ("true or false", lambda v: isinstance(v, bool)),
    "normalize_advantage": ("true or false", lambda v: isinstance(v, bool)),
    "optimize_memory_usage": ("true or false", lambda v: isinstance(v, bool)),
}


def check_algorithm_values(hyperparams: dict) -> None:
    """One-line ValueError for a value of an SB3 keyword argument that is not of its kind
    (:data:`ALGORITHM_VALUES`), and for a ``policy_kwargs`` that is not a mapping or whose
    ``net_arch`` is not layer widths."""
    for key, value in algorithm_kwargs(hyperparams).items():
        if key in ALGORITHM_VALUES:
            what, ok = ALGORITHM_VALUES[key]
            if not ok(value):
                raise ValueError(f"{key} must be {what}, got {value!r}")
    policy_kwargs = hyperparams.get("policy_kwargs")
    if policy_kwargs is not None:
        if not isinstance(policy_kwargs, dict):
            raise ValueError(f"policy_kwargs must be a mapping of the policy's keyword arguments, "
                             f"got {policy_kwargs!r}")
        if "net_arch" in policy_kwargs and not _net_arch(policy_kwargs["net_arch"]):
            raise ValueError("policy_kwargs.net_arch must be a list of layer widths (integers >= 1) or a mapping "
                             f"of such lists (pi, qf, vf), got {policy_kwargs['net_arch']!r}")


def check_hyperparams(algo: str, hyperparams: dict) -> None:
    """One-line ValueError for hyperparameters a run would refuse only once it has started.

    The keys the SB3 algorithm does not take (:func:`check_algorithm_keys`) and the values of
    the keys this package reads itself (:data:`NON_ALGORITHM_KEYS`: ``frame_stack``,
    ``normalize``, ``gamma`` (also the normaliser's), the residual practice's); the kinds of
    the algorithm's own keyword arguments (:func:`check_algorithm_values`), whose other checks
    are left to its constructor, which :func:`agents.train.check_run` calls once on a
    throwaway environment.
    """
    from agents.environments import normalize_options

    check_algorithm_keys(algo, hyperparams)
    check_algorithm_values(hyperparams)
    frame_stack = hyperparams.get("frame_stack")
    if frame_stack is not None and not _is_int(frame_stack, 1):
        raise ValueError(f"frame_stack must be a positive integer, got {frame_stack!r}")
    gamma = hyperparams.get("gamma", 0.99)
    if not _is_number(gamma) or not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be a number in [0, 1], got {gamma!r}")
    normalize_options(hyperparams.get("normalize"), float(gamma))  # (its keys: VecNormalize's constructor)
    init_std = hyperparams.get("residual_init_std", RESIDUAL_DEFAULTS["residual_init_std"])
    if init_std is not None:  # (null: SB3's own initial std)
        positive_number("residual_init_std", init_std)
    real_number("warmup_noise_std", hyperparams.get("warmup_noise_std", RESIDUAL_DEFAULTS["warmup_noise_std"]),
                bound="nonnegative")
    if hyperparams.get("warmup", "zero") not in ("zero", "uniform"):
        raise ValueError(f"warmup must be 'zero' or 'uniform', got {hyperparams.get('warmup')!r}")
