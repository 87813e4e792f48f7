"""A saved policy: the Stable-Baselines3 zip and a JSON sidecar that says how to feed it.

Every model zip written by :mod:`agents.train` (``best_model.zip``, ``final_model.zip``,
checkpoints) gets a sidecar with the same stem (``best_model.json``)::

    {"algo": "sac", "env_id": "QuadResidualBenchmark-v0", "env_kwargs": {...},
     "frame_stack": 2, "obs_normalization": {"mean": [...], "var": [...], "clip": 10.0,
     "epsilon": 1e-08} or null, "steps": 200000}

so that evaluation flies the policy exactly as it was trained: the environment and its
keyword arguments (the residual scale changes what an action means), the frame stacking of
``VecFrameStack`` (oldest first, zeros before the first observation of an episode) and then
the observation normalisation of ``VecNormalize`` (of the stacked observation) frozen at
save time.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class ObsNormalizer:
    """``VecNormalize``'s observation normalisation with frozen statistics."""

    mean: list
    var: list
    clip: float = 10.0
    epsilon: float = 1e-8

    def __call__(self, obs):
        mean = np.asarray(self.mean, dtype=np.float64)
        var = np.asarray(self.var, dtype=np.float64)
        out = np.clip((np.asarray(obs, dtype=np.float64) - mean) / np.sqrt(var + self.epsilon), -self.clip, self.clip)
        return out.astype(np.float32)

    @classmethod
    def from_vec_normalize(cls, venv) -> ObsNormalizer | None:
        if venv is None or not getattr(venv, "norm_obs", False):
            return None
        return cls(mean=[float(v) for v in venv.obs_rms.mean], var=[float(v) for v in venv.obs_rms.var],
                   clip=float(venv.clip_obs), epsilon=float(venv.epsilon))


@dataclass
class PolicySpec:
    """How a saved model is fed (the sidecar's content)."""

    algo: str
    env_id: str
    env_kwargs: dict = field(default_factory=dict)
    frame_stack: int = 1
    obs_normalization: dict | None = None
    steps: int = 0

    def normalizer(self) -> ObsNormalizer | None:
        return None if self.obs_normalization is None else ObsNormalizer(**self.obs_normalization)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> PolicySpec:
        names = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in data.items() if k in names})


def sidecar_path(zip_path) -> Path:
    """``X.zip`` -> ``X.json``."""
    path = Path(zip_path)
    return path.with_suffix(".json") if path.suffix == ".zip" else Path(str(path) + ".json")


def spec_of(model, config) -> PolicySpec:
    """The sidecar of ``model`` trained under the :class:`agents.config.TrainConfig` ``config``."""
    normalizer = ObsNormalizer.from_vec_normalize(model.get_vec_normalize_env())
    return PolicySpec(algo=config.algo, env_id=config.env_id, env_kwargs=dict(config.env_kwargs),
                      frame_stack=int(config.hyperparams.get("frame_stack", 1) or 1),
                      obs_normalization=None if normalizer is None else asdict(normalizer),
                      steps=int(model.num_timesteps))


def json_ready(value):
    """``value`` with every non-finite float replaced by None, recursively through dicts, lists
    and tuples: JSON has no NaN or infinity (``json.dumps`` writes them, and readers refuse the
    file), and an evaluation whose episodes all diverged has no RMSE."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    return value


def save_policy(model, path, spec: PolicySpec, extra: dict | None = None) -> Path:
    """Write the model zip and its sidecar (``extra`` keys are added to the JSON)."""
    path = Path(path)
    model.save(path)
    data = spec.to_dict()
    data.update(extra or {})
    tmp = sidecar_path(path).with_suffix(".json.tmp")
    tmp.write_text(json.dumps(json_ready(data), indent=2, allow_nan=False))
    os.replace(tmp, sidecar_path(path))
    return path


def update_sidecar(zip_path, **blocks) -> Path:
    """Add (or replace) top-level ``blocks`` in the sidecar of ``zip_path`` (atomically)."""
    side = sidecar_path(zip_path)
    if not side.exists():
        raise ValueError(f"{zip_path} has no sidecar {side.name} (written by quadtrack train)")
    data = json.loads(side.read_text())
    data.update(blocks)
    tmp = side.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(json_ready(data), indent=2, allow_nan=False))
    os.replace(tmp, side)
    return side


def read_spec(zip_path) -> PolicySpec | None:
    """The sidecar of a model zip, else one built from ``config.yml`` of its run folder, else None."""
    path = Path(zip_path)
    side = sidecar_path(path)
    if side.exists():
        try:
            return PolicySpec.from_dict(json.loads(side.read_text()))
        except (json.JSONDecodeError, TypeError) as exc:
            raise ValueError(f"unreadable policy description {side}: {exc}") from None
    from agents.config import TrainConfig

    for folder in (path.resolve().parent, path.resolve().parent.parent):
        if (folder / "config.yml").exists():
            cfg = TrainConfig.load(folder / "config.yml")
            if cfg.hyperparams.get("normalize"):
                raise ValueError(f"{path} was trained with observation normalisation but has no "
                                 f"{side.name} beside it")
            return PolicySpec(algo=cfg.algo, env_id=cfg.env_id, env_kwargs=dict(cfg.env_kwargs),
                              frame_stack=int(cfg.hyperparams.get("frame_stack", 1) or 1))
    return None


def load_policy(zip_path, algo: str | None = None):
    """(model, spec or None) of a saved model zip (unpickled: load only files you trust)."""
    from agents.residual import load_model

    path = Path(zip_path)
    if not str(zip_path).strip():
        raise ValueError("empty model file name")
    if not path.exists():
        raise ValueError(f"model file not found: {path}")
    if not path.is_file():
        raise ValueError(f"{path} is not a model file (a folder?)")
    spec = read_spec(path)
    model = load_model(path, algo=algo or (spec.algo if spec else None))
    return model, spec


def frame_stack_of(model, observation_space) -> int:
    """How many observations the model sees side by side, from the widths of the spaces."""
    width = int(np.prod(observation_space.shape[-1:]))
    model_width = int(model.observation_space.shape[-1])
    if model_width % width or model_width < width:
        raise ValueError(f"the model expects observations of width {model_width}, "
                         f"the environment gives {width}")
    return model_width // width


def model_policy(model, observation_space=None, normalizer: ObsNormalizer | None = None):
    """The deterministic policy of an SB3 model, fed as it was trained.

    ``observation_space`` is the (single) observation space of the environment: the frame
    stacking is read from the widths. The returned policy keeps the stack of one batch of
    episodes: use a fresh one per batch (as :func:`agents.evaluate.evaluate_policy_on` does).
    """
    n_stack = 1 if observation_space is None else frame_stack_of(model, observation_space)
    state = {"stack": None}

    def policy(obs):
        obs = np.asarray(obs, dtype=np.float32)
        if n_stack > 1:
            if state["stack"] is None:
                state["stack"] = np.zeros(obs.shape[:-1] + (obs.shape[-1] * n_stack,), dtype=np.float32)
            stack = state["stack"]
            stack[...] = np.roll(stack, -obs.shape[-1], axis=-1)
            stack[..., -obs.shape[-1]:] = obs
            obs = stack
        if normalizer is not None:
            obs = normalizer(obs)
        action, _ = model.predict(obs, deterministic=True)
        return action

    return policy
