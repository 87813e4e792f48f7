"""Gymnasium environments of quadrotor tracking (see docs/ENVIRONMENTS.md).

* :class:`QuadTrackingEnv` (``QuadTracking-v0``): the agent commands the accelerations;
* :class:`QuadTrackingResidualEnv` (``QuadTrackingResidual-v0``): expert + residual;
* :class:`QuadTrackingVectorEnv`, :class:`QuadTrackingResidualVectorEnv`: N drones in one
  compiled call (Gymnasium 1.x ``VectorEnv``, their ``vector_entry_point``);
* :class:`QuadSB3VecEnv`: the vector environment as a Stable-Baselines3 ``VecEnv``;
* :data:`PRESETS`: named scenarios (``preset="residual-benchmark"``).

Names are imported lazily, so ``import quad_env.envs`` compiles nothing.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "QuadTrackingEnv": "quad_env.envs.tracking",
    "QuadTrackingResidualEnv": "quad_env.envs.residual",
    "QuadTrackingVectorEnv": "quad_env.envs.vector",
    "QuadTrackingResidualVectorEnv": "quad_env.envs.vector",
    "make_vector_env": "quad_env.envs.vector",
    "QuadSB3VecEnv": "quad_env.envs.sb3",
    "make_sb3_vec_env": "quad_env.envs.sb3",
    "EnvParams": "quad_env.envs.core",
    "make_env_params": "quad_env.envs.core",
    "PRESETS": "quad_env.envs.presets",
    "run_env_benchmarks": "quad_env.envs.benchmark",
}

__all__ = list(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'quad_env.envs' has no attribute {name!r}")
