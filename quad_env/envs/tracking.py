"""``QuadTracking-v0``: the agent commands the six virtual inputs of model (5) directly."""

from __future__ import annotations

from quad_env.envs.base import QuadEnvBase


class QuadTrackingEnv(QuadEnvBase):
    """
    ## Description

    Position-and-attitude tracking with the quadrotor model (5) of the ARPTNSMC paper,
    ``Gamma_1' = Gamma_2``, ``Gamma_2' = Q(Gamma_2) + G(Gamma_1) u + delta(t)``, integrated by
    RK4 with the command held over each control period (default 100 Hz). The agent
    chooses the commanded acceleration of the six channels (x, y, z, phi, theta, psi);
    it is mapped to the virtual inputs u through the nominal G^-1.

    ## Action Space

    ``Box(-1, 1, (6,), float32)``. Action ``a`` (clipped to [-1, 1]) commands the
    acceleration ``a_cmd = action_offset + action_scale * a`` (m/s^2 for x, y, z; rad/s^2
    for phi, theta, psi), then ``u = G^-1(Gamma_1_measured) a_cmd`` with the nominal G.
    Defaults: ``action_scale = 20`` on every channel and ``action_offset = [0, 0, g, 0, 0, 0]``
    (a = 0 hovers: it cancels gravity). An action of the wrong shape or with a NaN/inf
    entry raises ``ValueError``.

    On the rotor plant (``dynamics="rotors"``) the action is ``Box(-1, 1, (4,), float32)``:
    the four rotor-speed commands ``w_hover + (w_max - w_hover) a_i`` [rad/s] by default, or
    with ``action_type="thrust-rates"`` the collective thrust ``m g (1 + a_0)`` [N] and the
    body rates ``5 a_1..a_3`` [rad/s], which the flight controller's rate loop
    (:mod:`controllers.rates`) turns into rotor commands (docs/ENVIRONMENTS.md, "On the
    rotor plant").

    ## Observation Space

    ``Box(float32, (39,))``; every entry is clipped to ``[-obs_clip, obs_clip]`` (default 10),
    the previous action to [-1, 1]. Measured quantities carry the sensor noise.

    | Index | Observation                                         | Unit           |
    |-------|-----------------------------------------------------|----------------|
    | 0-5   | tracking error eps = Gamma_1 - Gamma_d, eq. (6)     | m x3, rad x3   |
    | 6-11  | eps' = Gamma_2 - Gamma_d'                           | m/s, rad/s     |
    | 12-17 | sliding variable s = eps' + P2(eps) of (15)         | m/s, rad/s     |
    | 18-20 | attitude phi, theta, psi                            | rad            |
    | 21-26 | reference velocity Gamma_d'                         | m/s, rad/s     |
    | 27-32 | reference acceleration Gamma_d'' / 10               | 10 m/s^2, ...  |
    | 33-38 | previous action                                     | 1              |

    P2 is the differentiable PTAF (12) with T_p (``tp``, default 2), alpha = 2,
    beta = 0.2, epsilon_1 = 0.01.

    ## Rewards

    Dense, per step, from the TRUE (noise-free) state after the step::

        r = w_alive - w_position ||eps_xyz|| - w_attitude ||eps_angles|| - w_velocity ||eps'||
            - w_effort mean(a^2) - w_smoothness mean(((a_cmd,k - a_cmd,k-1) / smoothness_scale)^2)
            - w_divergence [terminated] - w_saturation [rotor command saturated]
            - w_command_variation mean(|u_k - u_k-1| / control_scale)

    Each error is clipped to the safe box (eps' to twice the speed and rate limits) and
    each normalised change of commanded acceleration to [-10, 10], so with the default
    safe box r >= w_alive - 5.2 w_position - 2.1 w_attitude - 187 w_velocity - w_effort
    - 100 w_smoothness - w_divergence - w_saturation - 10 w_command_variation. Default weights
    (``reward_weights``): alive 1, position 1 /m, attitude 0.25 /rad, velocity 0,
    effort 0.01, smoothness 0.01 (``smoothness_scale`` 10 m/s^2 or rad/s^2), divergence 100,
    saturation 0 (rotor plant only: the applied rotor command was cut by the allocation,
    the flag of :func:`quad_env.rotors.allocate_lane`), command_variation 0 (the L1 change of
    the command applied to the plant, ``info["control"]``, since the previous step, each entry
    over its ``control_scale``: w_max on the rotor plant, so the change of the normalised rotor
    command; ``smoothness_scale`` times m or J_x, J_y, J_z on model (5); clipped to 10 and 0
    on an episode's first step; :func:`quad_env.envs.core.control_scale`). The chattering
    index that evaluation reports is the same total variation over time, so this is the term
    that pays for it directly.

    ## Starting State

    ``initial_state="paper"`` (default): the reference's printed initial state (Sections V-B,
    V-C, read as interleaved). ``"random"``: [Gamma_d(0), Gamma_d'(0)] plus uniform offsets
    of half-width ``initial_spread`` = (0.5 m, 0.3 rad, 0.2 m/s, 0.2 rad/s). Or 12 numbers.

    ## Episode End

    1. Termination (``info["diverged"] = True``): the true state leaves the safe box
       ``|eps_xyz| <= 3 m``, ``|eps_angles| <= 1.2 rad``, ``|x', y', z'| <= 20 m/s``,
       ``|phi', theta', psi'| <= 50 rad/s`` (``safe_box``), a state entry is non-finite or
       beyond ``divergence_limit``, or G(Gamma_1) is singular. The observation then
       describes the last finite state.
    2. Truncation: ``duration`` seconds (default 10) or ``max_episode_steps`` of the
       registration (1000).

    ## Info

    ``error`` (6, true eps), ``error_norm``, ``control`` (the u applied to the plant, 6),
    ``diverged``, ``time``; at reset also ``reference`` and ``plant_scales``.

    ## Arguments

    ``gym.make("QuadTracking-v0", **kwargs)``: ``render_mode`` ("rgb_array", "human"),
    ``preset``, ``reference``, ``disturbance``, ``disturbance_ranges``, ``onset``,
    ``initial_state``, ``initial_state_order``, ``initial_spread``, ``tp``, ``dt``,
    ``substeps``, ``duration``, ``action_scale``, ``action_offset``, ``mass_scale``,
    ``inertia_scale``, ``drag_scale``, ``plant``, ``nominal``, ``sensor_noise``,
    ``action_delay``, ``reward_weights``, ``smoothness_scale``, ``safe_box``,
    ``divergence_limit``, ``obs_clip``, ``dynamics``, ``vehicle``, ``motor_tau``,
    ``expert_motor_tau``, ``thrust_to_weight``, ``action_type``, ``rate_gain``,
    ``observe_rotor_commands``; see docs/ENVIRONMENTS.md and
    :data:`quad_env.envs.core.KWARG_DOCS`.
    """

    residual = False
