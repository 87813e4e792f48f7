"""Batched vector environments: N drones stepped by one compiled, parallel call.

:class:`QuadTrackingVectorEnv` and :class:`QuadTrackingResidualVectorEnv` implement
Gymnasium 1.x's :class:`gymnasium.vector.VectorEnv` for the two tracking environments; they
are the ``vector_entry_point`` of ``QuadTracking-v0`` and ``QuadTrackingResidual-v0``::

    envs = gym.make_vec("QuadTrackingResidual-v0", num_envs=1024, vectorization_mode="vector_entry_point")

Equivalence with single environments
------------------------------------
Drone i has its own ``numpy.random.Generator``, created exactly as ``Env.reset(seed=...)``
creates one (``gymnasium.utils.seeding.np_random(seed + i)`` for ``reset(seed=seed)``), and
draws its episodes with the same function as the single environment; the sensor noise is a
counter-based function of the episode's key (:mod:`quad_env.envs.noise`) and the step is the
same per-drone kernel. So drone i equals a ``gym.make`` environment seeded ``seed + i``
step for step, as in ``SyncVectorEnv``, including the autoresets.

Autoreset
---------
``autoreset_mode`` (keyword; ``metadata["autoreset_mode"]``): ``"NextStep"`` (default, as
``SyncVectorEnv``): the step after a drone's episode ended resets it (its reward is 0,
``terminated = truncated = False``, its action ignored). ``"SameStep"``: a drone whose
episode ends is reset in the same step; ``infos["final_obs"]`` and ``infos["final_info"]``
hold its last observation and info. ``"Disabled"``: call ``reset(options={"reset_mask": m})``.
In every mode a drone reset by a step has its reset's info in that step's info (``reference``
and ``plant_scales`` included, their masks true for the drones reset), as in ``SyncVectorEnv``;
a masked reset's ``"_"`` masks are its mask.
Episodes are truncated after ``duration`` seconds or ``max_episode_steps`` steps
(``gym.make_vec`` passes the registration's 1000), whichever comes first.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quad_env.checks import whole_number
from quad_env.envs.base import action_space, check_action, frames_per_second, observation_space
from quad_env.envs.batch import DroneBatch
from quad_env.envs.core import make_env_params
from quad_env.envs.kernels import copy_finite
from quad_env.envs.snapshot import Snapshot
from quad_env.parallel import compiled_entry

_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))


def _mode(value) -> AutoresetMode:
    if isinstance(value, AutoresetMode):
        return value
    for m in AutoresetMode:
        if str(value).lower().replace("-", "").replace("_", "") == m.value.lower():
            return m
    raise ValueError(f"autoreset_mode must be one of {', '.join(m.value for m in AutoresetMode)}, got {value!r}")


class _QuadVectorBase(Snapshot, VectorEnv):
    residual = False
    _rebuilt = ("params", "_renderer", "_copy_finite")  # (Snapshot: made by __init__ again)
    _batch_attribute = "batch"

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP, render_mode: str | None = None,
                 **kwargs: Any):
        self._keep_arguments(num_envs, max_episode_steps=max_episode_steps, autoreset_mode=autoreset_mode,
                             render_mode=render_mode, **kwargs)
        num_envs = whole_number("num_envs", num_envs, minimum=1)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"the vector environment renders drone 0 with render_mode='rgb_array' only, "
                             f"got {render_mode!r}")
        self.num_envs = int(num_envs)
        self.params = make_env_params(self.residual, kwargs, max_episode_steps=max_episode_steps)
        self.batch = DroneBatch(self.params, self.num_envs, parallel=True)
        self.autoreset_mode = _mode(autoreset_mode)
        self.metadata = {"render_modes": ["rgb_array"], "render_fps": frames_per_second(self.params.dt),
                         "autoreset_mode": self.autoreset_mode}
        self.render_mode = render_mode
        self.single_observation_space = observation_space(self.params)
        self.single_action_space = action_space(self.params)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list = [None] * self.num_envs
        self._seeds: list = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._action = self.batch.actions  # (the batch's own: its parallel calls read it without a copy)
        self._started = False
        self._renderer = None
        self._path: list = []
        self._copy_finite: dict = {}
        self._reference_names = np.array([r.name for r in self.params.references], dtype=object)

    # ----------------------------------------------------------------------------------
    @property
    def np_random_seeds(self) -> tuple:
        """The seed each drone's generator was created from (None: unseeded / not yet)."""
        return tuple(self._seeds)

    @property
    def np_random_generators(self) -> tuple:
        """The per-drone generators (used at resets only)."""
        return tuple(self._rngs)

    @property
    def states(self) -> np.ndarray:
        """True plant states (N, 12), (N, 16) on the rotor plant, a copy."""
        return self.batch.x.copy()

    def _draw(self, rows) -> None:
        b = self.batch
        for i in rows:
            ep = b.draw(self._rngs[i])
            b.write_episode(int(i), ep)

    def _infos(self, expert_u: np.ndarray | None, copy: bool = True, rows: np.ndarray | None = None) -> dict:
        """The info dict of the batch's outputs: copies of them, or (``copy=False``, outputs that
        :meth:`DroneBatch.renew_outputs` made for this step alone) the arrays themselves; the
        ``"_"`` masks are ``rows`` (a masked reset: the drones it reset), else every drone."""
        b = self.batch
        own = (lambda a: a.copy()) if copy else np.ascontiguousarray  # (the rotor plant's control is a view)
        info = {
            "error": own(b.err),
            "error_norm": own(b.error_norm),
            "control": own(b.ctrl),
            "diverged": own(b.diverged),
            "time": b.step_count * self.params.dt,
        }
        if self.residual:
            info["expert_control"] = expert_u
            info["residual_acceleration"] = own(b.resacc)
        masks = np.ones((len(info), self.num_envs), dtype=np.bool_)  # (one array for the "_" masks: rows of it)
        if rows is not None:
            masks[:] = rows
        for key, mask in zip(list(info), masks):
            info["_" + key] = mask
        return info

    def _add_reset_info(self, info: dict, rows: np.ndarray | None) -> None:
        """Add what a reset's info has beyond a step's (``reference``, ``plant_scales``) to
        ``info``, for the drones of ``rows`` (all when None) as SyncVectorEnv does: the values of
        every drone, the ``"_"`` masks true for ``rows``."""
        b = self.batch
        info["reference"] = self._reference_names[b.ref_idx]
        info["plant_scales"] = b.plant_scales.copy()
        mask = np.ones(self.num_envs, dtype=np.bool_) if rows is None else rows.copy()
        info["_reference"] = mask
        info["_plant_scales"] = mask

    # ----------------------------------------------------------------------------------
    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        """Reset all drones (or ``options["reset_mask"]``); ``seed`` int gives drone i ``seed + i``."""
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed list must have num_envs = {self.num_envs} entries, got {len(seeds)}")
        mask = None
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"])
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},)")
            if not mask.any():
                raise ValueError("options['reset_mask'] must select at least one drone")
        rows = np.flatnonzero(mask) if mask is not None else np.arange(self.num_envs)
        for i in rows:
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], self._seeds[i] = seeding.np_random(seeds[i])
        self._draw(rows)
        b = self.batch
        if self._started:  # (the last step's outputs were handed out as they are: the reset must not write them)
            b.renew_outputs(copy=mask is not None)
        b.reset_rows(mask)
        if mask is None:
            self._autoreset[:] = False
        else:
            self._autoreset[mask] = False
        self._started = True
        info = self._infos(b.uexp.copy() if self.residual else None, rows=mask)
        self._add_reset_info(info, mask)
        if self.render_mode is not None and (mask is None or mask[0]):
            self._path = [b.x[0, :3].copy()]
        return b.obs.copy(), info

    def _check_actions(self, actions) -> None:
        k = self.params.action_size
        if type(actions) is np.ndarray and actions.shape == (self.num_envs, k):
            # the common case: one compiled pass that copies and tells whether every entry is finite
            if k == 6 and actions.dtype in _FLOATS and actions.flags.c_contiguous:
                copy = self._copy_finite.get(actions.dtype)
                if copy is None:  # (its compiled entry point for this dtype, called without the dispatcher)
                    copy = self._copy_finite[actions.dtype] = compiled_entry(copy_finite, actions[:0], self._action[:0])
                if copy(actions, self._action):
                    return
            elif actions.dtype.kind == "f":  # (one copy, and one sum that is finite when every entry is)
                target = self._action[:, :k]
                np.copyto(target, actions)
                if math.isfinite(float(target.sum())):
                    return
        self._action[:, :k] = check_action(actions, (self.num_envs, k), "actions")  # the kernel clips to [-1, 1]

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        self._check_actions(actions)
        b = self.batch
        mode = self.autoreset_mode
        some_over = np.count_nonzero(self._autoreset) > 0  # (count_nonzero: a third of any()'s time)
        if mode == AutoresetMode.DISABLED and some_over:
            raise RuntimeError("autoreset is disabled and some episodes are over: reset them with "
                               "reset(options={'reset_mask': mask})")
        # the call below resets or steps all N drones, so it writes every entry of fresh outputs,
        # which are handed out as they are (no copies; DroneBatch.renew_outputs)
        b.renew_outputs()
        if mode == AutoresetMode.NEXT_STEP and some_over:
            rows = np.flatnonzero(self._autoreset)
            self._draw(rows)
            reset_mask = self._autoreset.copy()
            b.run(reset=reset_mask, active=~reset_mask, action=self._action)  # one call: reset and step
        else:
            b.step(self._action)
        obs, reward, terminated, truncated = b.obs, b.reward, b.terminated, b.truncated
        infos = self._infos(b.expert_control if self.residual else None, copy=False)
        done = terminated | truncated
        if mode == AutoresetMode.NEXT_STEP and some_over:  # (the drones reset by this call: their reset's info)
            self._add_reset_info(infos, reset_mask)
        if self.render_mode is not None:
            if mode == AutoresetMode.NEXT_STEP and some_over and reset_mask[0]:
                self._path = []
            self._path.append(b.x[0, :3].copy())
        if mode == AutoresetMode.SAME_STEP and done.any():
            rows = np.flatnonzero(done)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in rows:
                final_obs[i] = obs[i].copy()
            final_info = {k: v.copy() for k, v in infos.items() if not k.startswith("_")}
            for k in list(final_info):
                final_info["_" + k] = done.copy()
            self._draw(rows)
            b.renew_outputs(copy=True)  # (the reset writes the done drones' rows; what was handed out keeps the step's)
            b.reset_rows(done)
            obs[done] = b.obs[done]
            # a done drone's info is its reset's, as in SyncVectorEnv (its last step's: final_info)
            after_reset = self._infos(b.uexp if self.residual else None, copy=False)
            for key, value in after_reset.items():
                if not key.startswith("_"):
                    infos[key][done] = value[done]
            self._add_reset_info(infos, done)
            infos["final_obs"] = final_obs
            infos["_final_obs"] = done.copy()
            infos["final_info"] = final_info
            infos["_final_info"] = done.copy()
            if self.render_mode is not None and done[0]:
                self._path = [b.x[0, :3].copy()]
        else:
            self._autoreset = done
        return obs, reward, terminated, truncated, infos

    # ----------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            return None
        from quad_env.envs.render import TrajectoryRenderer

        if self._renderer is None:
            self._renderer = TrajectoryRenderer(interactive=False, title=f"{type(self).__name__} drone 0")
        b = self.batch
        reference = b.config.ref_tables[int(b.ref_idx[0]), :, :3]
        path = np.array(self._path) if self._path else np.zeros((0, 3))
        name = self.params.references[int(b.ref_idx[0])].name
        return (self._renderer.draw(path, reference, name, float(b.step_count[0] * self.params.dt)),)

    def close_extras(self, **kwargs) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class QuadTrackingVectorEnv(_QuadVectorBase):
    """N drones of ``QuadTracking-v0`` in one compiled, parallel call (module docstring).

    Parameters
    ----------
    num_envs : int
        Number of drones N.
    max_episode_steps : int, optional
        Truncation after this many steps (``gym.make_vec`` passes the registration's).
    autoreset_mode : {"NextStep", "SameStep", "Disabled"}
        See the module docstring.
    render_mode : None or "rgb_array"
        ``render()`` returns a one-frame tuple showing drone 0.
    **kwargs
        The keyword arguments of ``QuadTracking-v0``.
    """

    residual = False


class QuadTrackingResidualVectorEnv(_QuadVectorBase):
    """N drones of ``QuadTrackingResidual-v0`` in one compiled, parallel call (module docstring).

    Parameters as :class:`QuadTrackingVectorEnv`; ``**kwargs`` are those of
    ``QuadTrackingResidual-v0`` (``preset="residual-benchmark"`` included).
    """

    residual = True


def make_vector_env(env_id: str = "QuadTrackingResidual-v0", num_envs: int = 1, **kwargs) -> _QuadVectorBase:
    """The vector environment of a registered id, with the registration's defaults applied."""
    import gymnasium as gym

    import quad_env  # noqa: F401  (registers the ids)

    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
