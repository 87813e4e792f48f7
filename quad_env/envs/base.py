"""What the two single environments share: spaces, reset, step, info, rendering.

:class:`QuadEnvBase` holds a :class:`~quad_env.envs.batch.DroneBatch` of one drone and
runs the serial compiled kernels; the subclasses :class:`~quad_env.envs.tracking.QuadTrackingEnv`
and :class:`~quad_env.envs.residual.QuadTrackingResidualEnv` only choose ``residual`` and
carry the documentation.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from quad_env.envs.batch import DroneBatch
from quad_env.envs.core import OBS_PREV_ACTION, EnvParams, make_env_params
from quad_env.envs.snapshot import Snapshot


def observation_space(params: EnvParams) -> spaces.Box:
    """Box of the (clipped) observation: [-obs_clip, obs_clip], the previous action in [-1, 1]."""
    high = np.full(params.obs_size, params.obs_clip, dtype=np.float32)
    high[OBS_PREV_ACTION:OBS_PREV_ACTION + 6] = 1.0
    return spaces.Box(-high, high, dtype=np.float32)


def action_space(params: EnvParams | None = None) -> spaces.Box:
    """Box [-1, 1]^n of the normalised action: n = 6, or 4 rotor commands (tracking on rotors)."""
    n = 6 if params is None else params.action_size
    return spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)


def frames_per_second(dt: float) -> float:
    """``metadata["render_fps"]``: one frame per control step of ``dt`` seconds, so that a video of
    the frames (``gymnasium.wrappers.RecordVideo``) plays in simulated time (an int where 1/dt is one)."""
    fps = 1.0 / float(dt)
    return int(round(fps)) if abs(fps - round(fps)) < 1e-9 * fps else fps


def check_action(action, shape: tuple, name: str = "action") -> np.ndarray:
    """The action as float64 (the kernel clips it to [-1, 1]); ValueError for a wrong shape or a
    non-finite entry. ``shape`` (k,) is one drone's, (N, k) a vector env's (``name`` "actions"),
    whose message names the drone and the channel."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers of shape {shape}, got {type(action).__name__}") from None
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    total = float(a.sum())
    if not math.isfinite(total) and not np.all(np.isfinite(a)):
        bad = tuple(int(b) for b in np.argwhere(~np.isfinite(a))[0])
        where = f"drone {bad[0]}, channel {bad[1]}" if len(bad) == 2 else f"index {bad}"
        raise ValueError(f"{name} has a non-finite entry {a[bad]} at {where}")
    return a


class _DroneViews:
    """Views of the one drone's entries in the batch's arrays, taken once (a step hands out copies)."""

    def __init__(self, batch: DroneBatch):
        out = batch.outputs
        self.obs = out.obs[0]
        self.error = batch.err[0]
        self.control = batch.ctrl[0]
        self.residual = batch.resacc[0]
        self.expert_u = batch.uexp[0]
        self.reward, self.terminated, self.truncated = out.reward, out.terminated, out.truncated
        self.diverged, self.error_norm = out.diverged, out.error_norm
        self.step = batch.step_count


class QuadEnvBase(Snapshot, gym.Env):
    """Common implementation of QuadTracking-v0 and QuadTrackingResidual-v0 (see those).

    ``copy.deepcopy(env)`` and ``pickle`` give an environment that steps as this one does
    (:class:`quad_env.envs.snapshot.Snapshot`)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}
    residual: bool = False
    _rebuilt = ("params", "_views", "_step_batch", "_renderer")  # (Snapshot: made by __init__ again)

    def __init__(self, render_mode: str | None = None, **kwargs: Any):
        self._keep_arguments(render_mode=render_mode, **kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None, 'human' or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.params = make_env_params(self.residual, kwargs)
        self.metadata = dict(type(self).metadata, render_fps=frames_per_second(self.params.dt))
        self._batch = DroneBatch(self.params, 1, parallel=False)
        self.observation_space = observation_space(self.params)
        self.action_space = action_space(self.params)
        self.episode = None
        self._over = True
        self._action = np.zeros((1, 6))
        self._renderer = None
        self._path: list = []
        self._views = _DroneViews(self._batch)
        self._dt = float(self.params.dt)
        self._action_size = self.params.action_size
        self._action_row = self._action[0, :self._action_size]
        self._step_batch = None  # DroneBatch.stepper, made at the first step

    # ----------------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """The true plant state [Gamma_1; Gamma_2] (grouped; the rotor speeds after them on the rotor plant), a copy."""
        return self._batch.x[0].copy()

    @property
    def measured_state(self) -> np.ndarray:
        """The noisy state the agent and the expert observe, a copy."""
        return self._batch.meas[0].copy()

    @property
    def time(self) -> float:
        """Time of the current control instant [s]."""
        return float(self._batch.step_count[0] * self.params.dt)

    @property
    def reference_row(self) -> np.ndarray:
        """[Gamma_d, Gamma_d', Gamma_d''] at the current instant, a copy."""
        return self._batch.reference_row(0).copy()

    @property
    def reference_name(self) -> str:
        return self.params.references[int(self._batch.ref_idx[0])].name

    # ----------------------------------------------------------------------------------
    def _info(self, expert_u: np.ndarray | None) -> dict:
        v = self._views
        info = {
            "error": v.error.copy(),
            "error_norm": float(v.error_norm[0]),  # computed by the kernel, as for the vector env
            "control": v.control.copy(),
            "diverged": bool(v.diverged[0]),
            "time": int(v.step[0]) * self._dt,
        }
        if self.residual:
            info["expert_control"] = expert_u
            info["residual_acceleration"] = v.residual.copy()
        return info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        b = self._batch
        self.episode = b.draw(self.np_random)
        b.write_episode(0, self.episode)
        b.reset_rows()
        self._over = False
        info = self._info(b.uexp[0].copy() if self.residual else None)
        info["reference"] = self.reference_name
        info["plant_scales"] = tuple(float(v) for v in b.plant_scales[0])
        if self.render_mode is not None:
            self._path = [b.x[0, :3].copy()]
            if self.render_mode == "human":
                self.render()
        return b.obs[0].copy(), info

    def step(self, action):
        if self._over:
            raise RuntimeError("the episode is over (terminated, truncated or never started): call reset()")
        n = self._action_size
        if type(action) is np.ndarray and action.shape == (n,) and action.dtype.kind == "f":
            # the common case, checked in Python floats (a microsecond)
            if not math.isfinite(sum(action.tolist())):
                check_action(action, (n,))  # raises, naming the entry
            self._action_row[:] = action
        else:
            self._action_row[:] = check_action(action, (n,))
        b = self._batch
        v = self._views
        expert_u = v.expert_u.copy() if self.residual else None
        if self._step_batch is None:
            self._step_batch = b.stepper(self._action)
        self._step_batch()
        terminated = bool(v.terminated[0])
        truncated = bool(v.truncated[0])
        self._over = terminated or truncated
        if self.render_mode is not None:
            self._path.append(b.x[0, :3].copy())
            if self.render_mode == "human" and (b.step_count[0] % 10 == 0 or self._over):
                self.render()
        return v.obs.copy(), float(v.reward[0]), terminated, truncated, self._info(expert_u)

    # ----------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from quad_env.envs.render import TrajectoryRenderer

        if self._renderer is None:
            self._renderer = TrajectoryRenderer(interactive=self.render_mode == "human",
                                                title=type(self).__name__)
        b = self._batch
        reference = b.config.ref_tables[int(b.ref_idx[0]), :, :3]
        path = np.array(self._path) if self._path else np.zeros((0, 3))
        frame = self._renderer.draw(path, reference, self.reference_name, self.time)
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
