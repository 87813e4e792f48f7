"""Residual-RL practice on top of Stable-Baselines3: a learned correction that starts at zero.

The agent's action is a residual acceleration added to the expert's command (in
``QuadTrackingResidual-v0``; see its docstring for the residual scale, the authority in
m/s^2 and rad/s^2 per channel). Three documented options, each a hyperparameter key with a
default in :data:`agents.config.RESIDUAL_DEFAULTS`, make the first episodes fly like the
expert instead of throwing it off:

``residual_zero_init`` (default True)
    The actor's output layer (SAC/TD3 ``mu``, PPO ``action_net``) gets zero weights and
    bias, so the deterministic residual is exactly 0 until the first gradient step; the
    hidden layers keep their random initialisation, so gradients still flow.
``residual_init_std`` (default 0.05)
    Initial exploration noise, in units of the normalised action: for SAC the log-std head
    gets zero weights and bias ``log(std)`` (a state-independent std to start with; the
    entropy coefficient then adapts it), for PPO the log-std parameter is set to
    ``log(std)``, for TD3 it is the std of the Gaussian action noise (unless the
    hyperparameters give an ``action_noise``).
``warmup`` / ``warmup_noise_std`` (default "zero", 0.05)
    During SB3's warm-up (the first ``learning_starts`` steps of SAC and TD3) the actions are
    a zero residual plus Gaussian noise of std ``warmup_noise_std`` (clipped to the action
    bounds) instead of SB3's uniform random actions over the whole box, which would throw the
    expert off. ``warmup: uniform`` restores SB3's behaviour (the pure-RL baseline uses it).
"""

from __future__ import annotations

import math

import numpy as np

from agents.config import algorithm_kwargs
from quad_env.checks import positive_number

try:  # the [rl] extra
    import torch
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.noise import NormalActionNoise
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("the agents need the [rl] extra: pip install 'quadtrack[rl]' "
                      "(torch, stable-baselines3, tensorboard)") from exc


class ZeroResidualWarmup:
    """Mixin for SB3 off-policy algorithms: warm-up with a zero residual plus small noise.

    Attributes ``warmup`` ("zero" or "uniform") and ``warmup_noise_std`` are saved with the
    model. Exploration after the warm-up is the algorithm's own.
    """

    warmup: str = "zero"
    warmup_noise_std: float = 0.05

    def _sample_action(self, learning_starts, action_noise=None, n_envs=1):
        in_warmup = self.num_timesteps < learning_starts and not (self.use_sde and self.use_sde_at_warmup)
        if not in_warmup or self.warmup != "zero":
            return super()._sample_action(learning_starts, action_noise, n_envs)
        shape = (n_envs,) + self.action_space.shape
        scaled = np.clip(self.warmup_noise_std * np.random.standard_normal(shape), -1.0, 1.0)
        scaled = scaled.astype(self.action_space.dtype)
        # Zero of the normalised action is the middle of the box: a zero residual for the
        # symmetric boxes of the residual environments.
        return self.policy.unscale_action(scaled), scaled


class ResidualSAC(ZeroResidualWarmup, SAC):
    """SAC with the zero-residual warm-up (otherwise Stable-Baselines3's SAC)."""


class ResidualTD3(ZeroResidualWarmup, TD3):
    """TD3 with the zero-residual warm-up (otherwise Stable-Baselines3's TD3)."""


ALGORITHM_CLASSES = {"sac": ResidualSAC, "td3": ResidualTD3, "ppo": PPO}


def _zero_linear(layer) -> None:
    with torch.no_grad():
        layer.weight.zero_()
        if layer.bias is not None:
            layer.bias.zero_()


def _last_linear(module):
    layers = [m for m in module.modules() if isinstance(m, torch.nn.Linear)]
    if not layers:
        raise ValueError(f"no linear layer in {module.__class__.__name__}")
    return layers[-1]


def actor_output_layers(model) -> list:
    """The linear layers that produce the (mean) action: the ones zeroed by ``residual_zero_init``."""
    if isinstance(model, SAC):
        return [_last_linear(model.actor.mu)]
    if isinstance(model, TD3):
        # the target actor is a copy; zero both so that the first targets match the actor
        return [_last_linear(model.actor.mu), _last_linear(model.actor_target.mu)]
    if isinstance(model, PPO):
        return [model.policy.action_net]
    raise ValueError(f"unsupported algorithm {model.__class__.__name__}")


def zero_init_actor(model) -> None:
    """Zero the actor's output layer(s): the deterministic action is 0 everywhere."""
    for layer in actor_output_layers(model):
        _zero_linear(layer)


def set_initial_std(model, std: float) -> None:
    """Initial exploration std of SAC (log-std head) or PPO (log-std parameter)."""
    positive_number("residual_init_std", std)
    with torch.no_grad():
        if isinstance(model, SAC):
            head = model.actor.log_std
            if isinstance(head, torch.nn.Linear):
                head.weight.zero_()
                head.bias.fill_(math.log(std))
            else:  # gSDE: a parameter
                head.fill_(math.log(std))
        elif isinstance(model, PPO):
            model.policy.log_std.fill_(math.log(std))


def build_model(algo: str, env, hyperparams: dict, *, seed: int, tensorboard_log=None,
                device: str = "cpu", verbose: int = 0):
    """Create the SB3 model of a run and apply the residual practice of the hyperparameters."""
    if algo not in ALGORITHM_CLASSES:
        raise ValueError(f"unknown algorithm {algo!r}")
    cls = ALGORITHM_CLASSES[algo]
    kwargs = algorithm_kwargs(hyperparams)
    init_std = hyperparams.get("residual_init_std", 0.05)
    if algo == "td3" and "action_noise" not in kwargs and init_std is not None:
        dim = int(np.prod(env.action_space.shape))
        kwargs["action_noise"] = NormalActionNoise(np.zeros(dim), float(init_std) * np.ones(dim))
    if algo == "ppo":
        kwargs.pop("learning_starts", None)
    try:
        model = cls(hyperparams.get("policy", "MlpPolicy"), env, seed=seed, device=device,
                    tensorboard_log=tensorboard_log, verbose=verbose, **kwargs)
    except (TypeError, ValueError, AssertionError) as exc:  # (an unknown keyword, a refused value: SB3 asserts some)
        raise ValueError(f"bad hyperparameters for {algo}: {exc}") from None
    if algo in ("sac", "td3"):
        model.warmup = str(hyperparams.get("warmup", "zero"))
        model.warmup_noise_std = float(hyperparams.get("warmup_noise_std", 0.05))
    if hyperparams.get("residual_zero_init", True):
        zero_init_actor(model)
    if algo in ("sac", "ppo") and init_std is not None:
        set_initial_std(model, float(init_std))
    return model


def load_model(path, algo: str | None = None, env=None, device: str = "cpu", **kwargs):
    """Load a saved model; the algorithm is read from the zip when not given.

    .. warning:: Stable-Baselines3 unpickles parts of the zip: load only files you trust (a
       model from someone else can execute arbitrary code).
    """
    path = str(path)
    if algo is None:
        algo = detect_algorithm(path)
    if algo not in ALGORITHM_CLASSES:
        raise ValueError(f"unknown algorithm {algo!r}")
    return ALGORITHM_CLASSES[algo].load(path, env=env, device=device, **kwargs)


def detect_algorithm(path) -> str:
    """Which of sac/td3/ppo saved the zip at ``path`` (from its policy class)."""
    import json
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data").decode())
    except FileNotFoundError:
        raise ValueError(f"model file not found: {path}") from None
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError):
        raise ValueError(f"not a Stable-Baselines3 model zip: {path}") from None
    module = str(data.get("policy_class", {}).get(":serialized:", "")) + " " + \
        str(data.get("policy_class", {}).get("__module__", ""))
    for name in ("sac", "td3", "ppo"):
        if f"stable_baselines3.{name}." in module:
            return name
    if "actor_critic" in module or "common.policies" in module:
        return "ppo"
    raise ValueError(f"cannot tell the algorithm of {path}; pass it explicitly")
