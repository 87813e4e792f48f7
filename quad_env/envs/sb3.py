"""The batched vector environment as a Stable-Baselines3 ``VecEnv``.

SB3 trains on a ``VecEnv`` that resets finished sub-environments in the same step and
puts their last observation in ``info["terminal_observation"]``. :class:`QuadSB3VecEnv`
runs a :class:`~quad_env.envs.vector.QuadTrackingResidualVectorEnv` (or the tracking one)
in ``"SameStep"`` autoreset mode and translates::

    from stable_baselines3 import SAC
    from quad_env.envs.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("QuadTrackingResidual-v0", num_envs=16, preset="residual-benchmark")
    model = SAC("MlpPolicy", venv, seed=0).learn(200_000)

Each info dict holds ``TimeLimit.truncated`` (truncated and not terminated); at an
episode's end also ``terminal_observation``, ``diverged`` and (``monitor=True``, the
default) ``episode`` = {"r": return, "l": length, "t": seconds since creation}, the record
SB3's ``Monitor``/``VecMonitor`` write, so ``ep_rew_mean`` is logged without a wrapper.
``full_info=True`` adds the environment's per-step info (``error_norm``, ``diverged``,
``error``, ``control``, ...) to every dict (slower with many drones). ``seed(s)`` then
``reset()`` seeds drone i with ``s + i``, as SB3's
``DummyVecEnv`` seeds its environments.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from quad_env.envs.vector import QuadTrackingResidualVectorEnv, QuadTrackingVectorEnv, _QuadVectorBase

_IDS = {
    "QuadTracking-v0": (QuadTrackingVectorEnv, {}),
    "QuadTrackingResidual-v0": (QuadTrackingResidualVectorEnv, {}),
    "QuadResidualBenchmark-v0": (QuadTrackingResidualVectorEnv, {"preset": "residual-benchmark"}),
    "QuadRotorResidualBenchmark-v0": (QuadTrackingResidualVectorEnv, {"preset": "rotor-residual-benchmark"}),
}
REGISTERED_MAX_EPISODE_STEPS = 1000


class QuadSB3VecEnv(VecEnv):
    """Stable-Baselines3 view of a quadrotor vector environment (module docstring).

    Parameters
    ----------
    venv : _QuadVectorBase
        A vector environment; it is switched to "SameStep" autoreset.
    monitor : bool
        Add SB3's ``info["episode"]`` record at the end of each episode.
    full_info : bool
        Copy the environment's per-step info into each info dict (slower with many drones).
    """

    def __init__(self, venv: _QuadVectorBase, monitor: bool = True, full_info: bool = False):
        from gymnasium.vector import AutoresetMode

        if not isinstance(venv, _QuadVectorBase):
            raise ValueError("QuadSB3VecEnv wraps a QuadTrackingVectorEnv or QuadTrackingResidualVectorEnv")
        venv.autoreset_mode = AutoresetMode.SAME_STEP
        venv.metadata["autoreset_mode"] = AutoresetMode.SAME_STEP
        self.venv = venv
        self.monitor = bool(monitor)
        self.full_info = bool(full_info)
        self.render_mode = venv.render_mode
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._n_action = venv.params.action_size
        self._actions = np.zeros((venv.num_envs, self._n_action), dtype=np.float64)
        self._returns = np.zeros(venv.num_envs)
        self._lengths = np.zeros(venv.num_envs, dtype=np.int64)
        self._t0 = time.time()

    # -- VecEnv API ----------------------------------------------------------------------
    def reset(self):
        """Reset the drones with the seeds of ``seed`` and the options of ``set_options``.

        The vector environment resets with one options dict for all drones (its
        ``reset_mask`` selects drones), so SB3's per-environment options must all be the same
        (``set_options(dict)`` makes them so): different ones raise ValueError.
        """
        seeds = list(self._seeds)
        options = self._options[0] if self._options else {}
        for other in self._options[1:]:
            if other.keys() != options.keys() or not all(np.array_equal(other[k], options[k]) for k in options):
                raise ValueError("QuadSB3VecEnv resets all drones with one options dict; set_options got "
                                 "different ones per environment (give one dict)")
        obs, info = self.venv.reset(seed=seeds if any(s is not None for s in seeds) else None,
                                    options=dict(options) or None)
        rows = np.asarray(options["reset_mask"]) if "reset_mask" in options else slice(None)
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        self._returns[rows] = 0.0
        self._lengths[rows] = 0
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, self._n_action):
            a = a.reshape(self.num_envs, self._n_action)
        self._actions = a

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        done = terminated | truncated
        self._returns += reward
        self._lengths += 1
        infos: list[dict[str, Any]] = [{"TimeLimit.truncated": False} for _ in range(self.num_envs)]
        # a finished drone's info in the vector env is its new episode's; SB3's is the last step's
        final_info = info.get("final_info", {})
        if self.full_info:
            keys = [k for k in ("error_norm", "diverged", "error", "control", "expert_control",
                                "residual_acceleration") if k in info]
            for i, d in enumerate(infos):
                source = final_info if done[i] else info
                for key in keys:
                    value = source[key][i]
                    d[key] = value.copy() if isinstance(value, np.ndarray) else value.item()
        if done.any():
            final_obs = info["final_obs"]
            elapsed = round(time.time() - self._t0, 6)
            for i in np.flatnonzero(done):
                d = infos[i]
                d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                d["terminal_observation"] = final_obs[i]
                d["diverged"] = bool(final_info["diverged"][i])
                if self.monitor:
                    d["episode"] = {"r": float(self._returns[i]), "l": int(self._lengths[i]), "t": elapsed}
            self._returns[done] = 0.0
            self._lengths[done] = 0
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Set the attribute of the one batched environment: ``indices`` must select every drone."""
        self._check_all_drones(indices, "set_attr")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        """Call the method of the one batched environment: ``indices`` must select every drone."""
        self._check_all_drones(indices, "env_method")
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list:
        """True for SB3's ``Monitor`` (and its base classes) when ``monitor``: the adapter writes
        Monitor's ``info["episode"]`` records, which SB3's ``evaluate_policy`` then reads (the
        raw returns, not VecNormalize's normalised rewards, and without its missing-Monitor warning)."""
        from stable_baselines3.common.monitor import Monitor

        wrapped = self.monitor and issubclass(Monitor, wrapper_class)
        return [wrapped for _ in self._get_indices(indices)]

    def get_images(self):
        frames = self.venv.render()
        return list(frames) if frames is not None else [None]

    def _get_indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices

    def _check_all_drones(self, indices, what: str) -> None:
        """ValueError when ``indices`` select only some drones: the drones are one batched
        environment, whose attributes and methods are those of all of them."""
        chosen = {int(i) for i in self._get_indices(indices)}
        if chosen != set(range(self.num_envs)):
            raise ValueError(f"QuadSB3VecEnv.{what} acts on the one batched environment of all {self.num_envs} "
                             f"drones; indices {sorted(chosen)} select only some")


def make_sb3_vec_env(env_id: str = "QuadTrackingResidual-v0", num_envs: int = 1, *, monitor: bool = True,
                     full_info: bool = False, max_episode_steps: int | None = REGISTERED_MAX_EPISODE_STEPS,
                     **kwargs) -> QuadSB3VecEnv:
    """An SB3 ``VecEnv`` of ``num_envs`` drones of a registered id (with its registration kwargs).

    ``kwargs`` are the environment's keyword arguments; ``max_episode_steps`` defaults to the
    registration's 1000.
    """
    if env_id not in _IDS:
        raise ValueError(f"unknown environment id {env_id!r}; valid ids: {', '.join(_IDS)}")
    cls, defaults = _IDS[env_id]
    merged = {**defaults, **kwargs}
    venv = cls(num_envs, max_episode_steps=max_episode_steps, **merged)
    return QuadSB3VecEnv(venv, monitor=monitor, full_info=full_info)
