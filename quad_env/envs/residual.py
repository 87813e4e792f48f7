"""``QuadTrackingResidual-v0``: an expert controller flies, the agent adds a residual."""

from __future__ import annotations

from quad_env.envs.base import QuadEnvBase


class QuadTrackingResidualEnv(QuadEnvBase):
    """
    ## Description

    Residual control of the quadrotor model (5): at every control step the expert
    (default ARPTNSMC (18); CNTSMC or FTRZNN selectable) computes u_expert from the
    measured state, and the agent's action adds a residual acceleration on top::

        u = u_expert + G^-1(Gamma_1_measured) (residual_scale * a)

    With a = 0 the closed loop is exactly the expert's (the same trajectories as
    ``quad_env.simulator.simulate`` with the same expert, reference, disturbance, x0, dt
    and substeps, when noise, delay and mismatch are off).

    The default expert is ``ARPTNSMC(derivative="designed")`` (chi_2 of the fuzzy gain from
    the designed flow; the controller's default, pinned here so that the scenarios do not
    change with it). Pass ``expert_kwargs`` to change it.

    ## Action Space

    ``Box(-1, 1, (6,), float32)``, clipped to [-1, 1]: the residual acceleration is
    ``residual_scale * a`` (default 5 m/s^2 on x, y, z and 5 rad/s^2 on phi, theta, psi).
    A wrong shape or a NaN/inf entry raises ``ValueError``. With ``residual_filter`` = beta > 0
    the clipped action first passes a first-order low-pass, ``a_k = beta a_{k-1} + (1 - beta)
    action`` (a_{-1} = 0 at each episode's start), and ``a_k`` is the residual's and the
    observed previous action (the filter's state, so the observation stays Markov).

    ## Observation Space

    ``Box(float32, (45,))``, entries clipped to ``[-obs_clip, obs_clip]`` (default 10); the
    first 39 are those of ``QuadTracking-v0`` (errors, sliding variable (15), attitude,
    reference velocity and acceleration / 10, previous action), then

    | Index | Observation                                                   | Unit |
    |-------|---------------------------------------------------------------|------|
    | 39-44 | expert's command (G(Gamma_1) u_expert - [0,0,g,0,0,0]) / 50    | 1    |

    i.e. the expert's commanded acceleration, gravity removed from z, divided by
    ``expert_obs_scale`` (default 50 m/s^2 or rad/s^2): unclipped from the paper's initial
    states (entries up to ~375 m/s^2 at t = 0) and about +-1 in flight.

    ## Rewards

    As ``QuadTracking-v0``: alive bonus minus tracking error, effort (of the residual
    action), smoothness (change of the TOTAL commanded acceleration, expert plus
    residual, so the agent is paid for removing the expert's chattering), the change of the
    command applied to the plant (``command_variation``, default weight 0; the rotor
    benchmark's residual trains with it) and a divergence penalty; weights ``reward_weights``.

    ## Starting State, Episode End

    As ``QuadTracking-v0``. The expert's internal states (integrals) are reset with
    each episode.

    ## Info

    ``error``, ``error_norm``, ``control`` (applied u), ``expert_control`` (u_expert of
    this step), ``residual_acceleration`` (residual_scale * a), ``diverged``, ``time``.

    ## Arguments

    Those of ``QuadTracking-v0`` without its action mapping (``action_scale``, ``action_offset``,
    ``action_type``, ``rate_gain``), plus ``expert``, ``expert_kwargs``, ``residual_scale``,
    ``residual_filter``, ``expert_obs_scale`` and (rotors) ``delay_compensation``,
    ``observe_rotor_commands``; ``preset`` =
    "residual-benchmark" (``QuadResidualBenchmark-v0``) applies the scenario of
    :mod:`quad_env.envs.presets`. See docs/ENVIRONMENTS.md.
    """

    residual = True
