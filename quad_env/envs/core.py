"""Static configuration of the tracking environments: :class:`EnvParams` and its arrays.

Gymnax style: everything that does not change during an episode lives in the frozen
:class:`EnvParams`, built and validated once by :func:`make_env_params` from the keyword
arguments of ``gym.make``; everything that does lives in the per-drone arrays of
:class:`quad_env.envs.batch.DroneBatch`, and the compiled kernels of
:mod:`quad_env.envs.kernels` are functions of (state arrays, params arrays).
:func:`build_config` turns the params into the record the kernels read (:class:`EnvConfig`:
the settings, the reference tables, the shared disturbance table).

The keyword arguments are documented in :data:`KWARG_DOCS` (and in docs/ENVIRONMENTS.md).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from controllers.activations import ActivationParams, activation_params
from quad_env.checks import real_number, whole_number
from quad_env.params import PAPER_PARAMS, QuadrotorParams

REWARD_TERMS = ("alive", "position", "attitude", "velocity", "effort", "smoothness", "divergence", "saturation",
                "command_variation")
DEFAULT_REWARD_WEIGHTS = {"alive": 1.0, "position": 1.0, "attitude": 0.25, "velocity": 0.0,
                          "effort": 0.01, "smoothness": 0.01, "divergence": 100.0, "saturation": 0.0,
                          "command_variation": 0.0}
DEFAULT_SAFE_BOX = {"position": 3.0, "attitude": 1.2, "speed": 20.0, "rate": 50.0}
DEFAULT_INITIAL_SPREAD = (0.5, 0.3, 0.2, 0.2)
DEFAULT_TRACKING_SCALE = 20.0
DEFAULT_RESIDUAL_SCALE = 5.0
DEFAULT_EXPERT_OBS_SCALE = 50.0   #: m/s^2 (rad/s^2) of the expert command per observation unit
RANDOM_HYBRID = "random-hybrid"
HYBRID_RANGE_KEYS = ("offset_range", "amplitude_range", "frequency_range_hz", "n_terms", "per_channel", "channels")

# --------------------------------------------------------------------------------------
# Observation layout
# --------------------------------------------------------------------------------------
OBS_ERROR = 0          # eps = Gamma_1 - Gamma_d (measured), m and rad
OBS_RATE = 6           # eps' = Gamma_2 - Gamma_d' (measured), m/s and rad/s
OBS_SLIDING = 12       # s = eps' + P2(eps), eq. (15)
OBS_ATTITUDE = 18      # phi, theta, psi (measured), rad
OBS_REF_VELOCITY = 21  # Gamma_d', m/s and rad/s
OBS_REF_ACCEL = 27     # Gamma_d'' / 10, (m/s^2, rad/s^2) / 10
OBS_PREV_ACTION = 33   # the previous action, in [-1, 1]
OBS_EXPERT = 39        # residual env: (G u_expert - offset) / expert_obs_scale
OBS_SIZE_TRACKING = 39
OBS_SIZE_RESIDUAL = 45
OBS_ROTOR_SPEEDS = 4   # rotors: 4 more entries after the above, w_i / w_hover - 1 (measured)
OBS_ROTOR_COMMANDS = 4  # rotors, observe_rotor_commands: 4 more, the applied w_cmd_i / w_hover - 1
DYNAMICS = ("paper", "rotors")
DEFAULT_VEHICLE = "crazyflie"
DEFAULT_MOTOR_TAU = 0.02
DEFAULT_THRUST_TO_WEIGHT = 2.5
#: The tracking env's action on the rotor plant: the four rotor commands, or collective thrust
#: and body rates through the flight controller's rate loop (:mod:`controllers.rates`).
ACTION_TYPES = ("rotor-speeds", "thrust-rates")
#: thrust-rates: the body rate [rad/s] of a = +-1 on p, q, r by default (about 290 deg/s).
DEFAULT_BODY_RATE_SCALE = 5.0
REF_ACCEL_OBS_SCALE = 10.0

OBS_NAMES = ([f"error_{c}" for c in ("x", "y", "z", "phi", "theta", "psi")]
             + [f"error_rate_{c}" for c in ("x", "y", "z", "phi", "theta", "psi")]
             + [f"sliding_{c}" for c in ("x", "y", "z", "phi", "theta", "psi")]
             + ["phi", "theta", "psi"]
             + [f"ref_velocity_{c}" for c in ("x", "y", "z", "phi", "theta", "psi")]
             + [f"ref_accel_{c}" for c in ("x", "y", "z", "phi", "theta", "psi")]
             + [f"prev_action_{j}" for j in range(6)]
             + [f"expert_accel_{c}" for c in ("x", "y", "z", "phi", "theta", "psi")])
ROTOR_OBS_NAMES = [f"rotor_speed_{i}" for i in range(1, 5)]
ROTOR_COMMAND_OBS_NAMES = [f"rotor_command_{i}" for i in range(1, 5)]


def obs_names(residual: bool, dynamics: str = "paper", rotor_commands: bool = False) -> list:
    """Names of the observation entries of an environment (``rotor_commands``: with
    ``observe_rotor_commands=True``)."""
    names = OBS_NAMES[:OBS_SIZE_RESIDUAL if residual else OBS_SIZE_TRACKING]
    if dynamics == "rotors":
        names = names + ROTOR_OBS_NAMES + (ROTOR_COMMAND_OBS_NAMES if rotor_commands else [])
    return names

KWARG_DOCS = {
    "preset": "name of a scenario in quad_env.envs.presets.PRESETS; explicit kwargs override it",
    "reference": "a reference name, a Reference, a list of them (one drawn per episode) or 'random' (all)",
    "disturbance": "None/'none', a number, a paper name, an expression of t, a Disturbance, or "
                   "'random-hybrid' (drawn per episode)",
    "disturbance_ranges": "ranges of 'random-hybrid' (offset_range, amplitude_range, "
                          "frequency_range_hz, n_terms, per_channel, channels)",
    "onset": "switch-on time of the disturbance [s] (Heaviside), None = always on",
    "initial_state": "'paper' (the reference's printed state), 'random' (around the reference) or 12 numbers",
    "initial_state_order": "'interleaved' (as printed in the paper) or 'grouped' for 12 numbers",
    "initial_spread": "half-widths of 'random' (position m, attitude rad, velocity m/s, rate rad/s)",
    "dynamics": "'paper' (model (5), six free inputs; default) or 'rotors' (four lagged, saturated rotors)",
    "vehicle": "rotors: the vehicle preset of quad_env.rotors (crazyflie, paper); default crazyflie",
    "motor_tau": "rotors: motor time constant tau_m [s], a number or a range (low, high) drawn per episode",
    "thrust_to_weight": "rotors: thrust of the four rotors at full speed over the nominal weight",
    "expert_motor_tau": "rotors: tau_m of the expert's model of the motors (default: the low end of motor_tau)",
    "action_type": "rotors, tracking env: 'rotor-speeds' (the four rotor commands; default) or 'thrust-rates' "
                   "(collective thrust and body rates through a rate loop and the allocation)",
    "rate_gain": "rotors, tracking env, thrust-rates: k_omega [1/s] of the body-rate loop (default 20)",
    "delay_compensation": "rotors, residual env: the expert acts on the state predicted action_delay periods "
                          "ahead by its nominal model (a Smith predictor)",
    "observe_rotor_commands": "rotors: four more observation entries, the rotor commands applied in the period "
                              "just flown (w_cmd / w_hover - 1; 0 at a reset)",
    "expert": "residual env: a registered controller's name (controllers.registry) or a compiled Controller",
    "expert_kwargs": "residual env: keyword arguments of the expert",
    "tp": "T_p of ARPTNSMC (the expert's and the observed surface's)",
    "dt": "control period [s]",
    "substeps": "RK4 plant steps per control period",
    "duration": "episode length [s] (truncation)",
    "action_scale": "tracking env: authority per channel (m/s^2 x3, rad/s^2 x3; rotors: rad/s x4; "
                    "thrust-rates: N, rad/s x3) of a = +-1",
    "action_offset": "tracking env: command at a = 0 (default: hover; rotors: the hover speed; "
                     "thrust-rates: m g and zero rates)",
    "residual_scale": "residual env: residual authority per channel (m/s^2 x3, rad/s^2 x3)",
    "residual_filter": "residual env: memory beta in [0, 1) of a first-order low-pass on the action "
                       "(a_k = beta a_{k-1} + (1 - beta) action; default 0, no filter)",
    "mass_scale": "plant mass / nominal: a number or a range (low, high) drawn per episode",
    "inertia_scale": "plant inertias / nominal: number or range",
    "drag_scale": "plant drag and friction coefficients / nominal: number or range",
    "plant": "QuadrotorParams of the plant before scaling (default: the nominal)",
    "nominal": "QuadrotorParams the expert and the action mapping G^-1 use (default: Table II)",
    "sensor_noise": "Gaussian std: one number, 4 (pos m, att rad, vel m/s, rate rad/s) or 12",
    "action_delay": "steps between a command and its application to the plant",
    "reward_weights": "dict overriding " + ", ".join(REWARD_TERMS),
    "smoothness_scale": "normalisation of the change of commanded acceleration (6 or one number)",
    "safe_box": "dict overriding position (|eps| m), attitude (|eps| rad), speed (m/s), rate (rad/s)",
    "divergence_limit": "magnitude of a state entry counted as numerical divergence",
    "obs_clip": "observation entries are clipped to [-obs_clip, obs_clip]",
    "expert_obs_scale": "residual env: the expert's command (gravity removed) is divided by this in the observation",
    "max_episode_steps": "vector env: truncation after this many steps (gym.make_vec passes it)",
}


def _err(message: str) -> ValueError:
    return ValueError(message)


def _finite(name: str, value, *, positive: bool = False, nonneg: bool = False) -> float:
    """A scalar keyword, by the package's one check (:func:`quad_env.checks.real_number`)."""
    return real_number(name, value, bound="positive" if positive else ("nonnegative" if nonneg else None),
                       error=_err)


def _vector(name: str, value, n: int, *, positive: bool = False, nonneg: bool = False) -> tuple:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise _err(f"{name} must be a number or {n} numbers, got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise _err(f"{name} must be a number or {n} numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise _err(f"{name} must be finite, got {arr.tolist()}")
    if positive and np.any(arr <= 0):
        raise _err(f"{name} must be > 0, got {arr.tolist()}")
    if nonneg and np.any(arr < 0):
        raise _err(f"{name} must be >= 0, got {arr.tolist()}")
    return tuple(float(v) for v in arr)


def _scale_range(name: str, value, *, zero_ok: bool = False) -> tuple[float, float]:
    """A plant scale factor: a number (fixed) or (low, high) drawn uniformly per episode
    (``zero_ok``: 0 is allowed, as for tau_m)."""
    if isinstance(value, (numbers.Real, np.ndarray, np.generic)) and np.ndim(value) == 0:
        v = _finite(name, value, positive=not zero_ok, nonneg=zero_ok)  # (a bool: the shared check refuses it)
        return (v, v)
    try:
        pair = not isinstance(value, (str, bytes, dict)) and np.ndim(value) == 1 and len(value) == 2
    except (TypeError, ValueError):  # (a ragged sequence)
        pair = False
    if not pair:  # (a string was read as its characters: "12" gave the range (1, 2))
        raise _err(f"{name} must be a number or a pair (low, high), got {value!r}")
    lo, hi = (_finite(name, x) for x in value)  # (finite, or refused by the shared check)
    if not ((0 <= lo if zero_ok else 0 < lo) and lo <= hi):
        raise _err(f"{name} must satisfy {'0 <=' if zero_ok else '0 <'} low <= high, got {value!r}")
    if zero_ok and lo == 0.0 and hi > 0.0:
        raise _err(f"{name}: a range must not include 0 (the rotors would switch between lagged and instant)")
    return (lo, hi)


def _sensor_noise(value) -> tuple:
    if value is None:
        return (0.0,) * 12
    try:
        arr = None if isinstance(value, (str, dict)) else np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is None:
        raise _err(f"sensor_noise must be numbers, got {value!r}")
    if arr.ndim == 0:
        arr = np.full(12, float(arr))
    elif arr.shape == (4,):
        arr = np.repeat(arr, 3)
    if arr.shape != (12,):
        raise _err(f"sensor_noise needs one number, 4 (position, attitude, velocity, rate) or 12, "
                   f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise _err(f"sensor_noise must be finite and >= 0, got {arr.tolist()}")
    return tuple(float(v) for v in arr)


def _flag(name: str, value) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise _err(f"{name} must be True or False, got {value!r}")
    return bool(value)


def _dict_override(name: str, value, defaults: dict) -> dict:
    if value is None:
        return dict(defaults)
    if not isinstance(value, dict):
        raise _err(f"{name} must be a dict with keys {', '.join(defaults)}, got {value!r}")
    unknown = [k for k in value if k not in defaults]
    if unknown:
        raise _err(f"{name} has no key {unknown[0]!r}; valid keys: {', '.join(defaults)}")
    out = dict(defaults)
    for k, v in value.items():
        out[k] = _finite(f"{name}[{k!r}]", v, nonneg=True)
    return out


@dataclass(frozen=True)
class EnvParams:
    """Everything about an environment that stays fixed across episodes (validated).

    Built by :func:`make_env_params`; see :data:`KWARG_DOCS` for the meaning of each field.
    Ranges are (low, high) pairs; equal ends mean a fixed value.
    """

    residual: bool
    references: tuple            # Reference instances; one is drawn per episode when > 1
    disturbance: Any             # a Disturbance (fixed) or None for the random family
    random_disturbance: bool
    disturbance_ranges: tuple    # sorted (key, value) pairs for sample_hybrid_disturbance
    onset: float | None
    initial_state: Any           # "paper", "random" or a grouped tuple of 12
    initial_spread: tuple        # 12 half-widths (grouped layout)
    expert: Any                  # a compiled Controller (residual env) or None
    surface: tuple               # tp, alpha, beta, mu, eps1 of the observed surface (15)
    dt: float
    substeps: int
    duration: float
    action_scale: tuple
    action_offset: tuple
    mass_scale: tuple
    inertia_scale: tuple
    drag_scale: tuple
    plant: QuadrotorParams
    nominal: QuadrotorParams
    sensor_noise: tuple
    action_delay: int
    reward_weights: tuple        # in the order of REWARD_TERMS
    smoothness_scale: tuple
    safe_box: tuple              # position, attitude, speed, rate
    divergence_limit: float
    obs_clip: float
    expert_obs_offset: tuple
    expert_obs_scale: tuple
    max_episode_steps: int | None = None
    preset: str | None = None
    dynamics: str = "paper"       #: "paper" (model (5)) or "rotors"
    vehicle: Any = None           #: rotors: the nominal RotorVehicle (the expert's model; its w_max is the plant's)
    motor_tau: tuple = (0.0, 0.0)  #: rotors: tau_m range of the plant
    delay_compensation: bool = False  #: rotors: the expert acts on the state predicted action_delay ahead
    observe_rotor_commands: bool = False  #: rotors: the applied rotor commands are observed too
    action_type: str = "rotor-speeds"  #: rotors, tracking env: ACTION_TYPES
    rate_gain: float = 0.0        #: rotors, tracking env, thrust-rates: k_omega [1/s] of the rate loop
    residual_filter: float = 0.0  #: residual env: memory of the low-pass on the agent's action (0: none)
    kwargs: dict = field(default_factory=dict, compare=False, hash=False)

    @property
    def n_steps(self) -> int:
        """Control steps of an episode of ``duration`` seconds."""
        return max(1, int(round(self.duration / self.dt)))

    @property
    def horizon(self) -> int:
        """Steps after which an episode is truncated (duration, or max_episode_steps if shorter)."""
        if self.max_episode_steps is None:
            return self.n_steps
        return min(self.n_steps, int(self.max_episode_steps))

    @property
    def rotors(self) -> bool:
        return self.dynamics == "rotors"

    @property
    def obs_size(self) -> int:
        base = OBS_SIZE_RESIDUAL if self.residual else OBS_SIZE_TRACKING
        if not self.rotors:
            return base
        return base + OBS_ROTOR_SPEEDS + (OBS_ROTOR_COMMANDS if self.observe_rotor_commands else 0)

    @property
    def obs_names(self) -> list:
        """Names of the observation entries, in order (:func:`obs_names`)."""
        return obs_names(self.residual, self.dynamics, self.observe_rotor_commands)

    @property
    def action_size(self) -> int:
        """6 (virtual accelerations; the residual everywhere), 4 (rotor commands: tracking on rotors)."""
        return 4 if self.rotors and not self.residual else 6

    @property
    def control_size(self) -> int:
        """Entries of ``info["control"]``: u1..u6 (model (5)) or the four rotor-speed commands."""
        return 4 if self.rotors else 6

    @property
    def weights(self) -> dict:
        return dict(zip(REWARD_TERMS, self.reward_weights))

    @property
    def noise_on(self) -> bool:
        return any(v > 0 for v in self.sensor_noise)

    @property
    def reference_names(self) -> tuple:
        return tuple(r.name for r in self.references)


def _references(spec) -> tuple:
    from quad_env.references import Reference, make_reference, reference_names

    if isinstance(spec, str) and spec.strip().lower() == "random":
        spec = reference_names()
    if isinstance(spec, (str, Reference)):
        spec = [spec]
    try:
        items = list(spec)
    except TypeError:
        raise _err(f"reference must be a name, a Reference or a list of them, got {spec!r}") from None
    if not items:
        raise _err("reference list is empty")
    return tuple(make_reference(r) for r in items)


def _expert(spec, kwargs, tp, nominal, vehicle=None, nominal_given=False):
    """The residual env's expert: ``spec`` a registered name (built with ``kwargs``, ``tp`` and
    the ``nominal`` model) or a compiled :class:`~controllers.base.Controller`, which is used as
    it is: ``tp`` and a given ``nominal`` must then be its own (a keyword the env would drop
    silently is refused instead)."""
    from controllers import make_controller
    from controllers.base import Controller

    dynamics = "paper" if vehicle is None else "rotors"
    if isinstance(spec, Controller):
        if kwargs:
            raise _err("expert_kwargs cannot be combined with a Controller instance")
        law = getattr(spec, "inner", spec)  # a cascade: its attitude law (the observed surface's, _surface)
        if tp is not None and getattr(law, "name", "") != "arptnsmc":
            raise _err(f"tp applies to the ARPTNSMC experts only, not to {spec.describe()}")
        if tp is not None and float(law.tp) != tp:
            raise _err(f"tp={tp:g} is not the expert's own T_p ({float(law.tp):g}): an expert given as a "
                       f"Controller keeps its parameters; set T_p on it (ARPTNSMC(tp=...)) or leave tp out")
        if nominal_given and vehicle is None and spec.nominal != nominal:
            raise _err("nominal is not the expert's own nominal model: an expert given as a Controller keeps "
                       "its model; give it to the controller (nominal=...) or leave nominal out")
        if getattr(spec, "dynamics", "paper") != dynamics:
            raise _err(f"the expert {spec.describe()} is not a controller of dynamics {dynamics!r}")
        if not spec.compiled:
            from controllers.registry import controller_names

            raise _err(f"the expert must be a compiled controller ({', '.join(controller_names())})")
        return spec
    if not isinstance(spec, str):
        raise _err(f"expert must be a controller name or a Controller, got {spec!r}")
    if kwargs is not None and not isinstance(kwargs, dict):
        raise _err(f"expert_kwargs must be a dict of the expert's parameters, got {kwargs!r}")
    kw = dict(kwargs or {})
    key = spec.strip().lower().replace("_", "-")
    if key.startswith("arptnsmc"):
        # chi_2 from the designed flow (the controller's default too), pinned so that the
        # environments' scenarios do not change with the controller's default.
        kw.setdefault("derivative", "designed")
        if tp is not None:
            kw["tp"] = tp
    elif tp is not None:
        raise _err(f"tp applies to the ARPTNSMC experts only, not to {spec!r}")
    if vehicle is None:
        kw.setdefault("nominal", nominal)
    try:
        return make_controller(key, dynamics=dynamics, vehicle=vehicle, **kw)
    except TypeError as exc:
        raise _err(f"bad expert_kwargs for {spec!r}: {exc}") from None


def _surface(expert, tp) -> tuple:
    """(T_p, alpha, beta, mu, epsilon_1) of the observed sliding surface (15): the ARPTNSMC
    expert's own, else the paper's with ``tp``."""
    t_p, alpha, beta, mu, eps1 = 2.0, 2.0, 0.2, 16.0 / math.pi, 0.01
    if tp is not None:
        t_p = _finite("tp", tp, positive=True)
    law = getattr(expert, "inner", expert)  # a cascade: its attitude law
    if law is not None and getattr(law, "name", "") == "arptnsmc":
        t_p, alpha, beta, mu, eps1 = law.tp, law.alpha, law.beta, law.mu, law.eps1
    return (float(t_p), float(alpha), float(beta), float(mu), float(eps1))


def _initial_state(spec, order) -> Any:
    from quad_env.references import check_state_order, initial_state_from_order

    order = check_state_order(order, "initial_state_order")
    if isinstance(spec, str):
        key = spec.strip().lower()
        if key not in ("paper", "random"):
            raise _err(f"initial_state must be 'paper', 'random' or 12 numbers, got {spec!r}")
        return key
    x0 = initial_state_from_order(spec, order)
    if abs(math.cos(x0[3]) * math.cos(x0[4])) < 1e-3:
        raise _err("initial_state has phi or theta at +-pi/2, where G(Gamma_1) is singular")
    return tuple(float(v) for v in x0)


def _disturbance(spec, onset, ranges):
    from quad_env.disturbances import make_disturbance, sample_hybrid_disturbance

    if ranges is not None and not isinstance(ranges, dict):
        raise _err(f"disturbance_ranges must be a dict with keys among {', '.join(HYBRID_RANGE_KEYS)}, "
                   f"got {ranges!r}")
    if isinstance(spec, str) and spec.strip().lower().replace("_", "-") == RANDOM_HYBRID:
        r = dict(ranges or {})
        unknown = [k for k in r if k not in HYBRID_RANGE_KEYS]
        if unknown:
            raise _err(f"disturbance_ranges has no key {unknown[0]!r}; valid keys: {', '.join(HYBRID_RANGE_KEYS)}")
        # validate by drawing once from a throw-away generator
        sample_hybrid_disturbance(np.random.default_rng(0), **r)
        return None, True, tuple(sorted(r.items()))
    if ranges:
        raise _err("disturbance_ranges applies to disturbance='random-hybrid' only")
    try:
        return make_disturbance(spec, onset=onset), False, ()
    except TypeError as exc:  # (a spec of an unsupported type: the user's keyword)
        raise _err(f"disturbance: {exc}; give a number, a name, an expression of t or 6 of those") from None


def make_env_params(residual: bool, kwargs: dict | None = None, *, max_episode_steps=None) -> EnvParams:
    """Validate the keyword arguments of an environment and build its :class:`EnvParams`.

    ``kwargs["preset"]`` (a name of :data:`quad_env.envs.presets.PRESETS`) supplies
    defaults that the other keyword arguments override. Raises ``ValueError`` with a one-line
    message for anything invalid, including an unknown keyword.
    """
    from quad_env.envs.presets import PRESETS, RESIDUAL_ONLY, TRACKING_ONLY

    given = dict(kwargs or {})
    preset = given.pop("preset", None)
    merged: dict = {}
    if preset is not None:
        if not isinstance(preset, str) or preset not in PRESETS:
            raise _err(f"unknown preset {preset!r}; valid presets: {', '.join(PRESETS)}")
        # QuadTracking-v0 with a residual preset flies the same scenario without the expert
        merged.update({k: v for k, v in PRESETS[preset].items() if residual or k not in RESIDUAL_ONLY})
        if "disturbance" in given and "disturbance_ranges" not in given:
            merged.pop("disturbance_ranges", None)  # the preset's ranges belong to its random family
        if "expert" in given and "expert_kwargs" not in given and given["expert"] != PRESETS[preset].get("expert"):
            merged.pop("expert_kwargs", None)  # the preset's expert parameters belong to its expert
    merged.update(given)
    only_tracking, only_residual = set(TRACKING_ONLY), set(RESIDUAL_ONLY)
    valid = set(KWARG_DOCS) - {"preset", "max_episode_steps"} - (only_tracking if residual else only_residual)
    for k in merged:
        if k not in valid:
            if k in only_residual or k in only_tracking:
                other = "QuadTrackingResidual-v0" if k in only_residual else "QuadTracking-v0"
                raise _err(f"keyword {k!r} belongs to {other}")
            raise _err(f"unknown keyword {k!r}; valid keywords: {', '.join(sorted(valid))}")
    g = merged.get

    dt = _finite("dt", g("dt", 0.01), positive=True)
    substeps = whole_number("substeps", g("substeps", 1), minimum=1, error=_err)
    duration = _finite("duration", g("duration", 10.0), positive=True)
    if duration < dt:
        raise _err(f"duration {duration} is shorter than one control period dt = {dt}")
    dynamics = g("dynamics", "paper")
    if dynamics not in DYNAMICS:
        raise _err(f"dynamics must be one of {', '.join(DYNAMICS)}, got {dynamics!r}")
    rotors = dynamics == "rotors"
    for k in ("vehicle", "motor_tau", "thrust_to_weight", "delay_compensation", "expert_motor_tau", "action_type",
              "rate_gain", "observe_rotor_commands"):
        if k in merged and not rotors:
            if k not in given:  # (the preset's)
                raise _err(f"preset {preset!r} is a scenario of the rotor plant (its {k!r}); "
                           f"it cannot be flown with dynamics={dynamics!r}")
            raise _err(f"keyword {k!r} applies to dynamics='rotors' only")
    vehicle = None
    motor_tau = (0.0, 0.0)
    if rotors:
        from quad_env.rotors import BODIES, make_vehicle

        vname = g("vehicle", DEFAULT_VEHICLE)
        if not isinstance(vname, str) or vname.strip().lower() not in BODIES:
            raise _err(f"vehicle must be one of {', '.join(BODIES)}, got {vname!r}")
        motor_tau = _scale_range("motor_tau", g("motor_tau", DEFAULT_MOTOR_TAU), zero_ok=True)
        nominal = g("nominal", BODIES[vname.strip().lower()])
        if not isinstance(nominal, QuadrotorParams):
            raise _err("nominal must be a QuadrotorParams")
        try:
            # the expert's model of the motors: by default the fastest tau_m of the range (its
            # rotor-speed feedback is then never too strong for the plant's; docs/ENVIRONMENTS.md)
            expert_tau = _finite("expert_motor_tau", g("expert_motor_tau", motor_tau[0]), nonneg=True)
            vehicle = make_vehicle(vname, expert_tau, _finite("thrust_to_weight", g(
                "thrust_to_weight", DEFAULT_THRUST_TO_WEIGHT)), body=nominal)
        except ValueError as exc:
            raise _err(str(exc)) from None
    else:
        nominal = g("nominal", PAPER_PARAMS)
    if not isinstance(nominal, QuadrotorParams):
        raise _err("nominal must be a QuadrotorParams")
    plant = g("plant", nominal)
    if not isinstance(plant, QuadrotorParams):
        raise _err("plant must be a QuadrotorParams")
    tp = g("tp", None)
    if tp is not None:
        tp = _finite("tp", tp, positive=True)
    action_type = g("action_type", ACTION_TYPES[0])
    if action_type not in ACTION_TYPES:
        raise _err(f"action_type must be one of {', '.join(ACTION_TYPES)}, got {action_type!r}")
    if "rate_gain" in merged and action_type != "thrust-rates":
        raise _err("keyword 'rate_gain' applies to action_type='thrust-rates' only")
    rate_gain = 0.0
    if action_type == "thrust-rates":
        from controllers.rates import DEFAULT_RATE_GAIN

        rate_gain = _finite("rate_gain", g("rate_gain", DEFAULT_RATE_GAIN), positive=True)
    if residual:
        expert = _expert(g("expert", "arptnsmc"), g("expert_kwargs", None), tp, nominal, vehicle,
                         nominal_given="nominal" in merged)
        scale = _vector("residual_scale", g("residual_scale", DEFAULT_RESIDUAL_SCALE), 6, nonneg=True)
        offset = (0.0,) * 6
        # The expert's command is observed gravity removed and / 50: at the paper's initial
        # states its entries reach ~375 m/s^2 (7.5 after scaling), in flight tens of m/s^2.
        expert_obs_offset = (0.0, 0.0, nominal.gravity, 0.0, 0.0, 0.0)
        expert_obs_scale = _vector("expert_obs_scale", g("expert_obs_scale", DEFAULT_EXPERT_OBS_SCALE), 6,
                                   positive=True)
        residual_filter = _finite("residual_filter", g("residual_filter", 0.0), nonneg=True)
        if residual_filter >= 1.0:
            raise _err(f"residual_filter must be in [0, 1), got {residual_filter}")
    else:
        residual_filter = 0.0
        expert = None
        if action_type == "thrust-rates":  # a = 0: the nominal weight m g and zero rates; T in [0, 2 m g]
            weight = vehicle.weight
            scale = _vector("action_scale", g("action_scale", (weight,) + (DEFAULT_BODY_RATE_SCALE,) * 3), 4,
                            positive=True)
            offset = _vector("action_offset", g("action_offset", (weight, 0.0, 0.0, 0.0)), 4)
        elif rotors:  # a = 0: hover speed; a = 1: w_max; a = -1: 2 w_hover - w_max
            hover, top = vehicle.hover_speed, vehicle.w_max
            span = top - hover if math.isfinite(top) else hover
            scale = _vector("action_scale", g("action_scale", span), 4, positive=True)
            offset = _vector("action_offset", g("action_offset", hover), 4)
        else:
            scale = _vector("action_scale", g("action_scale", DEFAULT_TRACKING_SCALE), 6, positive=True)
            offset = _vector("action_offset", g("action_offset", (0.0, 0.0, nominal.gravity, 0.0, 0.0, 0.0)), 6)
        expert_obs_offset = (0.0,) * 6
        expert_obs_scale = (1.0,) * 6
    dist, random_dist, ranges = _disturbance(g("disturbance", None), g("onset", None), g("disturbance_ranges", None))
    onset = g("onset", None)
    if onset is not None:
        onset = _finite("onset", onset, nonneg=True)
    spread4 = _vector("initial_spread", g("initial_spread", DEFAULT_INITIAL_SPREAD), 4, nonneg=True)
    delay = whole_number("action_delay", g("action_delay", 0), unit=" (steps)", error=_err)
    weights = _dict_override("reward_weights", g("reward_weights", None), DEFAULT_REWARD_WEIGHTS)
    box = _dict_override("safe_box", g("safe_box", None), DEFAULT_SAFE_BOX)
    for k, v in box.items():
        if v <= 0:
            raise _err(f"safe_box[{k!r}] must be > 0, got {v}")
    if max_episode_steps is not None:
        max_episode_steps = whole_number("max_episode_steps", max_episode_steps, minimum=1, error=_err)
    return EnvParams(
        residual=bool(residual),
        references=_references(g("reference", "butterfly")),
        disturbance=dist,
        random_disturbance=random_dist,
        disturbance_ranges=ranges,
        onset=onset,
        initial_state=_initial_state(g("initial_state", "paper"), g("initial_state_order", "interleaved")),
        initial_spread=tuple(np.repeat(spread4, 3).tolist()),
        expert=expert,
        surface=_surface(expert, tp),
        dt=dt,
        substeps=int(substeps),
        duration=duration,
        action_scale=scale,
        action_offset=offset,
        mass_scale=_scale_range("mass_scale", g("mass_scale", 1.0)),
        inertia_scale=_scale_range("inertia_scale", g("inertia_scale", 1.0)),
        drag_scale=_scale_range("drag_scale", g("drag_scale", 1.0)),
        plant=plant,
        nominal=expert.nominal if expert is not None and not rotors else nominal,
        sensor_noise=_sensor_noise(g("sensor_noise", None)),
        action_delay=int(delay),
        reward_weights=tuple(weights[k] for k in REWARD_TERMS),
        smoothness_scale=_vector("smoothness_scale", g("smoothness_scale", 10.0), 6, positive=True),
        safe_box=tuple(box[k] for k in ("position", "attitude", "speed", "rate")),
        divergence_limit=_finite("divergence_limit", g("divergence_limit", 1e6), positive=True),
        obs_clip=_finite("obs_clip", g("obs_clip", 10.0), positive=True),
        expert_obs_offset=expert_obs_offset,
        expert_obs_scale=expert_obs_scale,
        max_episode_steps=max_episode_steps,
        preset=preset,
        dynamics=dynamics,
        vehicle=vehicle,
        motor_tau=motor_tau,
        delay_compensation=_flag("delay_compensation", g("delay_compensation", False)),
        observe_rotor_commands=_flag("observe_rotor_commands", g("observe_rotor_commands", False)),
        action_type=action_type,
        rate_gain=rate_gain,
        residual_filter=residual_filter,
        kwargs=merged,
    )


# --------------------------------------------------------------------------------------
# The configuration record of the kernels
# --------------------------------------------------------------------------------------
class RewardWeights(NamedTuple):
    """The reward's weights (the terms of :data:`REWARD_TERMS`)."""

    alive: float
    position: float
    attitude: float
    velocity: float
    effort: float
    smoothness: float
    divergence: float
    saturation: float  #: rotor plant: per step whose applied rotor command was cut by the allocation
    command_variation: float  #: mean |change of the applied command| / control_scale per step (L1)


class EnvConfig(NamedTuple):
    """:class:`EnvParams` as the compiled kernels read it (built once per environment by
    :func:`build_config`; read-only in the kernels)."""

    dt: float                   #: control period [s]
    h: float                    #: RK4 step dt / substeps
    n_sub: int                  #: RK4 substeps per control period
    delay: int                  #: action delay [steps]
    residual: bool              #: the residual environment (an expert flies)
    obs_clip: float
    divergence_limit: float
    position_limit: float       #: safe box |eps_xyz| [m]
    attitude_limit: float       #: safe box |eps_angles| [rad]
    speed_limit: float          #: safe box |x', y', z'| [m/s]
    rate_limit: float           #: safe box |phi', theta', psi'| [rad/s]
    horizon: int                #: truncation after this many steps
    noise_on: bool
    random_disturbance: bool    #: per-drone random sums of sinusoids (else the shared table)
    disturbed: bool             #: a disturbance acts: random, or a shared table not all 0 (else its phase is skipped)
    reuse_sliding: bool         #: the expert (ARPTNSMC) computes the observed s of (15) itself
    reward: RewardWeights
    surface: ActivationParams   #: the observed surface (15)
    action_scale: np.ndarray    #: (action size,) authority of a = +-1 (tracking) or of the residual
    action_offset: np.ndarray   #: (action size,) command at zero action (tracking env only; rotors: speed, thrust)
    noise_std: np.ndarray       #: (12,) sensor noise std per state component
    smoothness_scale: np.ndarray  #: (6,) normalisation of the change of commanded acceleration
    control_scale: np.ndarray   #: (control size,) normalisation of the applied command's change (command_variation)
    expert_obs_offset: np.ndarray  #: (6,) subtracted from the expert's commanded acceleration
    expert_obs_scale: np.ndarray  #: (6,) then divided by this in the observation
    ref_accel_scale: float      #: the reference acceleration is divided by this
    rotors: bool                #: the rotor plant (16 states; rotor commands)
    tracked: np.ndarray         #: (6,) 1 for the channels whose error counts (rotors: not phi, theta)
    rotor_hover: float          #: rotors: the nominal hover speed (observation scale) [rad/s]
    predict: bool               #: rotors: delay compensation of the expert (kernels._expert_input)
    observe_commands: bool      #: rotors: the applied rotor commands are observed (after the rotor speeds)
    thrust_rates: bool          #: rotors, tracking env: the action is thrust and body rates (kernels._rate_loop)
    rate_gain: float            #: k_omega [1/s] of that rate loop
    residual_filter: float      #: residual env: memory beta of the low-pass on the action (0: none)
    shared_plant: bool          #: no episode draws the plant (episode.fixed_plant): the kernels read ``plant``
    plant: object               #: that plant as one record of scalars (PlantParams; RotorParams on rotors)
    ref_tables: np.ndarray      #: (R, horizon + 1, 18) [Gamma_d, Gamma_d', Gamma_d''] at t = k dt
    dist_table: np.ndarray      #: (horizon, substeps, 3, 6) shared disturbance (or a (1, ...) dummy)


def control_scale(params: EnvParams) -> np.ndarray:
    """The normalisation of the reward's ``command_variation`` term, per entry of ``info["control"]``:
    w_max on the rotor plant (the change of the normalised rotor command), and on model (5) the
    ``smoothness_scale`` carried to u through the nominal model (m for u1..u3, J_x, J_y, J_z for
    u4..u6), so that both action terms count a change of one scale alike."""
    if params.rotors:
        return np.full(4, float(params.vehicle.w_max))
    pn = params.nominal
    inertia = (pn.mass, pn.mass, pn.mass, pn.inertia_x, pn.inertia_y, pn.inertia_z)
    return np.asarray(params.smoothness_scale, dtype=np.float64) * np.asarray(inertia, dtype=np.float64)


def build_config(params: EnvParams) -> EnvConfig:
    """The kernel record of ``params`` (reference tables sampled at the control instants)."""
    from quad_env.references import sample_reference_table
    from quad_env.simulator import disturbance_table

    horizon = params.horizon
    times = np.arange(horizon + 1) * params.dt
    ref_tables = np.ascontiguousarray(np.stack([sample_reference_table(r, times) for r in params.references]))
    tracked = np.ones(6)
    if params.rotors:
        # phi_d, theta_d are not tracked on the rotor plant (they follow from the position loop):
        # their rows are zeroed, so the observation's phi, theta "errors" are the attitude itself,
        # and the error's phi, theta entries (info, reward, metrics) are 0.
        for row in (3, 4, 9, 10, 15, 16):
            ref_tables[:, :, row] = 0.0
        tracked[3:5] = 0.0
    if params.random_disturbance:
        dist_tab = np.zeros((1, params.substeps, 3, 6))
    else:
        dist_tab = disturbance_table(params.disturbance, horizon, params.dt, params.substeps)
    reuse = params.expert is not None and params.expert.name == "arptnsmc" and not params.rotors
    shared_plant, plant = _shared_plant_record(params)
    arr = lambda v: np.ascontiguousarray(v, dtype=np.float64)  # noqa: E731
    return EnvConfig(
        dt=float(params.dt), h=float(params.dt / params.substeps), n_sub=int(params.substeps),
        delay=int(params.action_delay), residual=bool(params.residual), obs_clip=float(params.obs_clip),
        divergence_limit=float(params.divergence_limit),
        position_limit=params.safe_box[0], attitude_limit=params.safe_box[1], speed_limit=params.safe_box[2],
        rate_limit=params.safe_box[3], horizon=int(horizon), noise_on=bool(params.noise_on),
        random_disturbance=bool(params.random_disturbance),
        disturbed=bool(params.random_disturbance) or bool(np.any(dist_tab != 0.0)), reuse_sliding=bool(reuse),
        reward=RewardWeights(*(float(w) for w in params.reward_weights)),
        surface=activation_params(*params.surface),
        action_scale=arr(params.action_scale), action_offset=arr(params.action_offset),
        noise_std=arr(params.sensor_noise), smoothness_scale=arr(params.smoothness_scale),
        control_scale=arr(control_scale(params)),
        expert_obs_offset=arr(params.expert_obs_offset), expert_obs_scale=arr(params.expert_obs_scale),
        ref_accel_scale=float(REF_ACCEL_OBS_SCALE), rotors=bool(params.rotors), tracked=tracked,
        rotor_hover=float(params.vehicle.hover_speed) if params.rotors else 1.0,
        predict=bool(params.delay_compensation), observe_commands=bool(params.observe_rotor_commands),
        thrust_rates=params.action_type == "thrust-rates",
        rate_gain=float(params.rate_gain), residual_filter=float(params.residual_filter),
        shared_plant=shared_plant, plant=plant, ref_tables=ref_tables,
        dist_table=dist_tab)  # (writable either way, as disturbance_table makes it: one numba type)


def _shared_plant_record(params: EnvParams) -> tuple:
    """``(shared, record)`` of :class:`EnvConfig`: where no episode draws the plant
    (:func:`quad_env.envs.episode.fixed_plant`), True and every episode's plant as one record of
    scalars, which the environment kernel's plant step reads in place of the drones' own
    records (the closed loop's code: docs/PERFORMANCE.md). Else False and the configured plant,
    a record of the same type that no kernel reads (a configuration has one compiled kernel
    either way)."""
    from quad_env.envs.episode import fixed_plant

    fixed = fixed_plant(params)
    plant, tau = (params.plant, float(params.motor_tau[0])) if fixed is None else fixed
    record = plant.record()
    if params.rotors:
        from quad_env.rotors import RotorParams, inverse_tau

        record = RotorParams(record, inverse_tau(tau), tau == 0.0, float(params.vehicle.w_max))
    return fixed is not None, record


def paper_initial_states(params: EnvParams) -> np.ndarray:
    """(R, 12) grouped initial state printed for each configured reference."""
    from quad_env.references import initial_state_from_order

    return np.stack([initial_state_from_order(r.paper_initial_state(), "interleaved") for r in params.references])


def describe_params(params: EnvParams) -> dict:
    """A JSON-ready summary of the configuration (for logs and run folders)."""
    d = {f.name: getattr(params, f.name) for f in dataclasses.fields(params) if f.name != "kwargs"}
    d["references"] = [r.name for r in params.references]
    d["disturbance"] = RANDOM_HYBRID if params.random_disturbance else params.disturbance.describe()
    d["disturbance_ranges"] = dict(params.disturbance_ranges)
    d["expert"] = params.expert.describe() if params.expert is not None else None
    d["plant"] = dataclasses.asdict(params.plant)
    d["nominal"] = dataclasses.asdict(params.nominal)
    d["reward_weights"] = params.weights
    d["safe_box"] = dict(zip(("position", "attitude", "speed", "rate"), params.safe_box))
    d["vehicle"] = params.vehicle.describe() if params.vehicle is not None else None
    return d
