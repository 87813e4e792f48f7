"""quad_env: the quadrotor model (5) of the ARPTNSMC paper, its references, disturbances,
closed-loop simulator, metrics and Gymnasium environments.

Importing the package registers the Gymnasium ids (the environment modules themselves are
imported lazily, through the entry-point strings, when an environment is made):

* ``QuadTracking-v0``: the agent commands the six accelerations (quad_env.envs.tracking);
* ``QuadTrackingResidual-v0``: an expert (ARPTNSMC by default) plus the agent's residual;
* ``QuadResidualBenchmark-v0``: the residual environment with ``preset="residual-benchmark"``;
* ``QuadRotorResidualBenchmark-v0``: the residual environment on the rotor plant with
  ``preset="rotor-residual-benchmark"`` (docs/RESIDUAL_RL.md).

Each has a ``vector_entry_point`` (quad_env.envs.vector), so
``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")`` steps N drones in
one compiled call; ``gym.make("quad_env:QuadTracking-v0")`` works without importing first.
"""

import quad_env._numba_cache  # noqa: F401  (before any kernel is compiled)

__version__ = "0.1.0"

ENV_IDS = ("QuadTracking-v0", "QuadTrackingResidual-v0", "QuadResidualBenchmark-v0", "QuadRotorResidualBenchmark-v0")


def register_envs() -> None:
    """Register the environment ids with Gymnasium (idempotent)."""
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:  # gymnasium missing: the simulator and controllers still work
        return
    entries = (
        ("QuadTracking-v0", "quad_env.envs.tracking:QuadTrackingEnv",
         "quad_env.envs.vector:QuadTrackingVectorEnv", {}),
        ("QuadTrackingResidual-v0", "quad_env.envs.residual:QuadTrackingResidualEnv",
         "quad_env.envs.vector:QuadTrackingResidualVectorEnv", {}),
        ("QuadResidualBenchmark-v0", "quad_env.envs.residual:QuadTrackingResidualEnv",
         "quad_env.envs.vector:QuadTrackingResidualVectorEnv", {"preset": "residual-benchmark"}),
        ("QuadRotorResidualBenchmark-v0", "quad_env.envs.residual:QuadTrackingResidualEnv",
         "quad_env.envs.vector:QuadTrackingResidualVectorEnv", {"preset": "rotor-residual-benchmark"}),
    )
    for env_id, entry, vector_entry, kwargs in entries:
        if env_id in registry:
            continue
        register(id=env_id, entry_point=entry, vector_entry_point=vector_entry, max_episode_steps=1000,
                 kwargs=dict(kwargs))


register_envs()
