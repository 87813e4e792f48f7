"""Named scenarios: sets of environment keyword arguments.

``gym.make("QuadTrackingResidual-v0", preset="residual-benchmark")`` applies one; explicit
keyword arguments override the preset's. ``QuadResidualBenchmark-v0`` is registered as the
residual environment with ``preset="residual-benchmark"``.

``residual-benchmark`` (issue 4, item 4)
    * references: butterfly and Lissajous (Sections V-B, V-C), one drawn per episode;
    * control at 100 Hz (dt = 0.01 s), one RK4 substep, 10 s episodes;
    * hybrid sinusoidal disturbances drawn per episode, ``offset + sum_k a_k sin(2 pi f_k t + phi_k)``,
      three terms, the same on the six channels: offset in [0, 3], amplitudes in [0, 4]
      (m/s^2 or rad/s^2), frequencies in [0.5, 5] Hz, phases in [0, 2 pi);
    * the plant's mass and inertia off the nominal (the controller's) values by up to
      +-20 %, each drawn uniformly per episode;
    * Gaussian sensor noise on what the expert and the agent measure: std 0.001 m in
      position, 0.001 rad in attitude, 0.005 m/s in velocity, 0.005 rad/s in angular rate;
    * the initial state drawn around the reference's start: +-0.1 m, +-0.05 rad,
      +-0.05 m/s, +-0.05 rad/s (uniform).

    What ARPTNSMC (the default expert) does there. The random initial states and the
    narrower disturbance ranges were chosen to keep the share of diverging episodes small
    (the last sentence gives the alternatives):

    .. generated: residual-benchmark-statistics
    ARPTNSMC alone (a zero residual) over 1024 episodes (seeds 1 to 1024): the tail (t >= 5
    s) tracking RMSE of the six-channel error has a median of 0.0019 (0.001 without the
    sensor noise) and the chattering index on u1..u3 a median of 157 N/s (70.4 N/s without
    the noise). 2.0 % of the episodes diverge (the latest at 4.24 s; 80.0 % of them plants
    lighter than nominal by 12 % or more). From the paper's printed initial states instead
    of the random ones around the reference's start, 9.7 % diverge; with the wider
    disturbance ranges of sample_hybrid_disturbance's defaults (offsets up to 6, amplitudes
    up to 8), 6.3 %. (Measured by scripts/preset_statistics.py.)
    .. end generated: residual-benchmark-statistics
"""

from __future__ import annotations

RESIDUAL_BENCHMARK = {
    "reference": ("butterfly", "lissajous"),
    "dt": 0.01,
    "substeps": 1,
    "duration": 10.0,
    "disturbance": "random-hybrid",
    "disturbance_ranges": {
        "offset_range": (0.0, 3.0),
        "amplitude_range": (0.0, 4.0),
        "frequency_range_hz": (0.5, 5.0),
        "n_terms": 3,
        "per_channel": False,
    },
    "mass_scale": (0.8, 1.2),
    "inertia_scale": (0.8, 1.2),
    "sensor_noise": (0.001, 0.001, 0.005, 0.005),
    "initial_state": "random",
    "initial_spread": (0.1, 0.05, 0.05, 0.05),
}

ROTOR_RESIDUAL_BENCHMARK = {
    "dynamics": "rotors",
    "vehicle": "crazyflie",
    "reference": ("butterfly", "lissajous"),
    "dt": 0.01,
    "substeps": 2,
    "duration": 10.0,
    "motor_tau": (0.01, 0.08),
    "thrust_to_weight": 2.5,
    "disturbance": "random-hybrid",
    "disturbance_ranges": {
        "offset_range": (-1.0, 1.0),
        "amplitude_range": (0.0, 1.0),
        "frequency_range_hz": (0.1, 2.0),
        "n_terms": 3,
        "per_channel": True,
        "channels": "xyz",
    },
    "mass_scale": (0.8, 1.2),
    "inertia_scale": (0.8, 1.2),
    "sensor_noise": (0.001, 0.001, 0.005, 0.005),
    "action_delay": 1,
    "initial_state": "random",
    "initial_spread": (0.1, 0.05, 0.05, 0.05),
    "expert": "arptnsmc",
    # The cascade ARPTNSMC, implicit, with slower laws and command filter than the rotor
    # simulator's defaults (there inner T_p = 2, eps_1 = 0.01, outer T_p = 10, eps_1 = 0.05,
    # w_f = 35 rad/s; here inner 10 and 0.05, outer 40 and 0.1, w_f = 20 rad/s), and
    # acting on the state predicted one period ahead (the action delay): without these it
    # diverges in nearly every episode. docs/RESIDUAL_RL.md has the measurements
    # (scripts/rotor_benchmark_statistics.py).
    "expert_kwargs": {"discretization": "implicit", "tp": 10.0, "eps1": 0.05, "outer": {"tp": 40.0, "eps1": 0.1},
                      "filter_frequency": 20.0},
    "delay_compensation": True,
    # The expert's model of the motors (its delay compensation and rotor-speed feedback): tuned on
    # episodes of its own, the lowest tail RMSE among the models that lose no more episodes than
    # the environments' default, the low end of motor_tau (scripts/rotor_expert_tuning.py).
    "expert_motor_tau": 0.015,
}

PRESETS: dict[str, dict] = {
    "residual-benchmark": RESIDUAL_BENCHMARK,
    "rotor-residual-benchmark": ROTOR_RESIDUAL_BENCHMARK,
}
#: Keywords of a preset that only the residual environment takes (QuadTracking-v0 with a
#: preset drops them, so pure RL flies the same scenario).
RESIDUAL_ONLY = ("expert", "expert_kwargs", "residual_scale", "expert_obs_scale", "delay_compensation",
                 "residual_filter")
#: Keywords that only the tracking environment takes (its action mapping).
TRACKING_ONLY = ("action_scale", "action_offset", "action_type", "rate_gain")
#: Keywords of what a policy observes, not of the scenario: a trained model's own
#: (agents.evaluate.pure_rl_env_kwargs takes them from the pure-RL model, not the residual's).
OBSERVATION_ONLY = ("observe_rotor_commands",)


def preset_names() -> list[str]:
    """Names accepted by the ``preset`` keyword."""
    return list(PRESETS)
