"""The package's one check of a scalar parameter (quad_env.checks) and the callers that use it:
the same values accepted and refused, with the same one-line message, everywhere."""

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from controllers.activations import activation_params, check_positive
from controllers.arptnsmc import ARPTNSMC
from quad_env.checks import BOUNDS, positive_number, real_number, whole_number
from quad_env.cli import UserError
from quad_env.commands.simulate import check_positive as check_option
from quad_env.envs.core import make_env_params
from quad_env.metrics import settling_time
from quad_env.simulator import simulate

NUMBERS = [3, 2.5, np.float32(0.25), np.float64(1e-300), np.int64(7), np.uint8(4), Fraction(1, 3),
           np.array(0.5), np.array(2, dtype=np.int32)]
NOT_NUMBERS = [True, False, np.True_, "5", b"5", None, [1.0], (1.0,), np.array([1.0]), np.zeros((1, 1)),
               np.array(True), np.array("5"), 1 + 2j, {}]
NOT_FINITE = [float("nan"), float("inf"), -float("inf"), np.float64("nan"), np.array(np.inf), 10**400,
              Fraction(-(10**400), 3)]


@pytest.mark.parametrize("value", NUMBERS, ids=repr)
def test_numbers_are_accepted_as_floats(value):
    got = positive_number("x", value)
    assert type(got) is float and got == float(value)


@pytest.mark.parametrize("value", NOT_NUMBERS + NOT_FINITE, ids=repr)
@pytest.mark.parametrize("bound", [None, "positive", "nonnegative"])
def test_non_numbers_and_non_finite_values_are_refused_in_one_line(value, bound):
    with pytest.raises(ValueError) as info:
        real_number("gain", value, bound=bound)
    message = str(info.value)
    assert message.startswith("gain must be a finite number") and "\n" not in message
    assert message.endswith(f"got {value!r}")


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_the_bounds(v):
    assert real_number("x", v) == v
    if v > 0:
        assert positive_number("x", v) == v
    else:
        with pytest.raises(ValueError, match=r"^x must be a finite number > 0, got "):
            positive_number("x", v)
    if v >= 0:
        assert real_number("x", v, bound="nonnegative") == v
    else:
        with pytest.raises(ValueError, match=r"^x must be a finite number >= 0, got "):
            real_number("x", v, bound="nonnegative")


def test_the_error_type_is_the_callers():
    with pytest.raises(UserError, match=r"^--dt must be a finite number > 0, got 0\.0$"):
        positive_number("--dt", 0.0, error=UserError)
    with pytest.raises(ValueError, match="bound must be one of"):
        real_number("x", 1.0, bound="negative")


# Each caller: one value every caller refused or accepted differently before the shared check
# (a string the simulator parsed, a bool the metrics' band took as 1, a 0-d array the
# controllers and the environments refused).
def test_callers_refuse_text_and_flags():
    with pytest.raises(ValueError, match=r"^duration must be a finite number > 0, got '1'$"):
        simulate(ARPTNSMC(), duration="1")
    with pytest.raises(ValueError, match=r"^band must be a finite number > 0, got True$"):
        settling_time(np.arange(3) * 0.1, np.zeros((3, 1, 6)), band=True)
    with pytest.raises(ValueError, match=r"^T_p must be a finite number > 0, got '2'$"):
        activation_params(tp="2")
    with pytest.raises(ValueError, match=r"^dt must be a finite number > 0, got True$"):
        make_env_params(False, {"dt": True})
    with pytest.raises(UserError, match=r"^--tp \(T_p\) must be a finite number > 0, got -1\.0$"):
        check_option(-1.0, "--tp (T_p)")


def test_callers_accept_numpy_scalars_and_0d_arrays():
    assert check_positive("mu", np.array(5.0)) == 5.0
    assert activation_params(tp=np.array(3.0)).tp == 3.0
    params = make_env_params(False, {"dt": np.array(0.02), "duration": np.float32(0.5)})
    assert (params.dt, params.duration) == (0.02, 0.5)
    t = np.arange(200) * 0.01
    assert np.array_equal(settling_time(t, np.zeros((200, 1, 6)), band=np.array(0.1)),
                          settling_time(t, np.zeros((200, 1, 6)), band=0.1))


def test_the_environments_take_0d_arrays_for_scale_ranges_and_counts():
    """ENVIRONMENTS.md: a number may be a 0-d array; the plant scales (a number or a range) and the
    counts (substeps, action_delay) refused one."""
    params = make_env_params(False, {"mass_scale": np.array(1.1), "inertia_scale": np.float32(0.5),
                                     "substeps": np.array(2), "action_delay": np.array(1, dtype=np.int32)})
    assert (params.mass_scale, params.inertia_scale) == ((1.1, 1.1), (0.5, 0.5))
    assert (params.substeps, params.action_delay) == (2, 1)
    assert type(params.substeps) is int and type(params.action_delay) is int
    for text in ("1.1", "12"):  # ("12" was read as its characters: the range (1, 2))
        with pytest.raises(ValueError, match=rf"^mass_scale must be a number or a pair \(low, high\), got '{text}'$"):
            make_env_params(False, {"mass_scale": text})
    with pytest.raises(ValueError, match=r"^mass_scale must be a finite number > 0, got True$"):
        make_env_params(False, {"mass_scale": True})
    with pytest.raises(ValueError, match=r"^inertia_scale must be a finite number, got True$"):
        make_env_params(False, {"inertia_scale": (True, 2.0)})
    assert make_env_params(False, {"drag_scale": np.array([0.5, 2])}).drag_scale == (0.5, 2.0)
    for value in (True, 2.0, np.array(2.0), 0, "2"):
        with pytest.raises(ValueError, match=r"^substeps must be an integer >= 1, got "):
            make_env_params(False, {"substeps": value})
    with pytest.raises(ValueError, match=r"^action_delay must be an integer >= 0 \(steps\), got -1$"):
        make_env_params(False, {"action_delay": -1})


def test_a_whole_number():
    assert whole_number("n", np.array(3)) == 3 and type(whole_number("n", np.uint8(3))) is int
    for value in (True, np.True_, 3.0, np.array(3.0), "3", None, np.array([3]), -1):
        with pytest.raises(ValueError, match=r"^n must be an integer >= 0, got "):
            whole_number("n", value)
    with pytest.raises(UserError, match=r"^--k must be an integer >= 2 \(steps\), got 1$"):
        whole_number("--k", 1, minimum=2, unit=" (steps)", error=UserError)


def test_the_thrust_to_weight_ratio_is_a_number_above_one_or_inf():
    from quad_env.rotors import make_vehicle

    assert make_vehicle(thrust_to_weight=np.array(3)).thrust_to_weight == 3.0
    assert make_vehicle(thrust_to_weight=float("inf")).thrust_to_weight == float("inf")  # (no saturation)
    for value in ("3.0", True, float("nan")):
        with pytest.raises(ValueError, match=r"^thrust-to-weight ratio must be a finite number, got "):
            make_vehicle(thrust_to_weight=value)
    with pytest.raises(ValueError, match=r"^thrust-to-weight ratio must be > 1"):
        make_vehicle(thrust_to_weight=1)


def _every_caller():
    """(what the message names, bound, a call of one caller with the value) for each caller."""
    from agents.config import check_hyperparams
    from controllers.cascade import Cascade, check_speed_tau
    from controllers.ftrznn import FTRZNN
    from controllers.fuzzy import FuzzyGainConfig
    from controllers.geometric import Geometric
    from quad_env.disturbances import ConstantDisturbance, OnsetDisturbance, SinusoidDisturbance, make_disturbance
    from quad_env.model import rk4_step
    from quad_env.params import QuadrotorParams
    from quad_env.references import Butterfly, Circle
    from quad_env.rotors import make_vehicle

    vehicle = make_vehicle("crazyflie")
    return [
        ("quadrotor parameter mass", "positive", lambda v: QuadrotorParams(mass=v)),
        ("quadrotor parameter gravity", "nonnegative", lambda v: QuadrotorParams(gravity=v)),
        ("onset [s]", "nonnegative", lambda v: make_disturbance("sine", onset=v)),
        ("onset_time", None, lambda v: OnsetDisturbance(make_disturbance("sine"), v)),
        ("period", "positive", lambda v: Butterfly(period=v)),
        ("radius", None, lambda v: Circle(radius=v)),
        ("motor time constant tau_m", "nonnegative", lambda v: make_vehicle("crazyflie", motor_tau=v)),
        ("geometric controller gain kx", "positive", lambda v: Geometric(vehicle, kx=v)),
        ("constant gain c3", "nonnegative", lambda v: ARPTNSMC(constant_gain=v)),
        ("k8", "nonnegative", lambda v: FTRZNN(k8=v)),
        ("rotor-speed feedback time constant", "nonnegative", check_speed_tau),
        ("command filter frequency", "positive",
         lambda v: Cascade(ARPTNSMC(nominal=vehicle.body), ARPTNSMC(nominal=vehicle.body), vehicle,
                           filter_frequency=v)),
        ("control period dt", "positive", lambda v: ARPTNSMC()(np.zeros(12), np.zeros(18), v)),
        ("step h", "positive", lambda v: rk4_step(np.zeros(12), np.zeros(6), v)),
        ("residual_init_std", "positive", lambda v: check_hyperparams("sac", {"residual_init_std": v})),
        ("warmup_noise_std", "nonnegative", lambda v: check_hyperparams("sac", {"warmup_noise_std": v})),
        ("value", None, lambda v: ConstantDisturbance(v)),
        ("amplitude", None, lambda v: SinusoidDisturbance(amplitude=v)),
        ("beta", None, lambda v: FTRZNN(beta=v)),
        ("max_tilt", None,
         lambda v: Cascade(ARPTNSMC(nominal=vehicle.body), ARPTNSMC(nominal=vehicle.body), vehicle, max_tilt=v)),
        ("fuzzy universe chi1_max", "positive", lambda v: FuzzyGainConfig(chi1_max=v)),
        ("fuzzy universe chi2_max", "positive", lambda v: FuzzyGainConfig(chi2_max=v)),
    ]


CALLERS = 22  #: rows of _every_caller()


def test_every_row_of_the_callers_table_is_tested():
    assert len(_every_caller()) == CALLERS


@pytest.mark.parametrize("index", range(CALLERS))
def test_every_scalar_parameter_is_checked_by_the_one_check(index):
    # (before the shared check these refused text with numpy's or float()'s own error, took a
    # bool as 0 or 1, or said "must be > 0" or "a finite positive number" in words of their own)
    name, bound, call = _every_caller()[index]
    out_of_bound = {None: [], "positive": [0.0, -1.0], "nonnegative": [-1e-9]}[bound]
    for value in [True, "1", float("nan"), float("inf"), *out_of_bound]:
        with pytest.raises(ValueError) as info:
            call(value)
        assert str(info.value) == f"{name} must be a finite number{BOUNDS[bound]}, got {value!r}", value
    call(np.array(0.5))  # a 0-d array is a number


def _every_count():
    """(what the message names, the least value, a call of one caller with the value) for each
    caller of the shared integer check (quad_env.checks.whole_number)."""
    from controllers.base import Controller
    from quad_env.disturbances import sample_hybrid_disturbance
    from quad_env.envs.vector import make_vector_env
    from quad_env.experiments.scenarios import fig7_initial_state

    rng = np.random.default_rng(0)
    return [
        ("substeps", 1, lambda v: simulate(ARPTNSMC(), "hover", duration=0.002, substeps=v)),
        ("record_every", 0, lambda v: simulate(ARPTNSMC(), "hover", duration=0.002, record_every=v)),
        ("substeps", 1, lambda v: make_env_params(False, {"substeps": v})),
        ("action_delay", 0, lambda v: make_env_params(False, {"action_delay": v})),
        ("max_episode_steps", 1, lambda v: make_env_params(False, {}, max_episode_steps=v)),
        ("num_envs", 1, lambda v: make_vector_env("QuadTracking-v0", num_envs=v)),
        ("p", 1, fig7_initial_state),
        ("n_terms", 0, lambda v: sample_hybrid_disturbance(rng, n_terms=v)),
        ("number of drones", 1, lambda v: Controller.reset(ARPTNSMC(), v)),
    ]


COUNTS = 9  #: rows of _every_count()


def test_every_row_of_the_counts_table_is_tested():
    assert len(_every_count()) == COUNTS


@pytest.mark.parametrize("index", range(COUNTS))
def test_every_count_is_checked_by_the_one_integer_check(index):
    # (before the shared check the simulator's substeps and record_every and Fig. 7's p took a
    # bool as 0 or 1 and a whole float such as 2.0; the others had copies of their own)
    name, minimum, call = _every_count()[index]
    unit = " (steps)" if name == "action_delay" else ""
    for value in [True, 2.0, np.float64(2.0), "2", minimum - 1]:  # (None: max_episode_steps unset)
        with pytest.raises(ValueError) as info:
            call(value)
        assert str(info.value) == f"{name} must be an integer >= {minimum}{unit}, got {value!r}", value
    call(np.array(minimum + 1))  # a 0-d integer array is an integer
    call(np.int64(minimum + 1))
