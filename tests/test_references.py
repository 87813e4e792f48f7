"""Tests of quad_env.references: formulas, analytic derivatives, shapes, state orders."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_env.references import (
    REFERENCES,
    Butterfly,
    Circle,
    FigureEight,
    Helix,
    Hover,
    Lissajous,
    Reference,
    initial_state_from_order,
    initial_states_from_order,
    make_reference,
    reference_names,
    sample_reference_table,
    state_to_order,
)

ALL_NAMES = ["butterfly", "lissajous", "hover", "circle", "figure-eight", "helix"]

# Non-default instances too, so that parameters enter the derivative checks.
REFERENCE_CASES = [
    Butterfly(),
    Lissajous(),
    Hover(),
    Circle(),
    FigureEight(),
    Helix(),
    Butterfly(amplitude=0.8, period=7.0, center=(0.3, -0.5), height=1.2),
    Lissajous(amplitude=(0.7, 1.3), frequency=(1.5, 2.5), phase=(0.2, -0.4), center=(1.0, 2.0)),
    Circle(radius=2.0, angular_speed=-1.3, center=(0.5, -0.5), height=1.0),
    FigureEight(amplitude=1.7, angular_speed=0.9, center=(-1.0, 0.2)),
    Helix(radius=0.6, angular_speed=1.1, climb_rate=-0.2, height=2.0),
]
IDS = [repr(r) for r in REFERENCE_CASES]

H_VEL = 1e-5
# Central FD truncation error is h²/6·|f'''| ≲ 1e-8 for these references, round-off
# ~1e-16·|f|/h ≈ 1e-10: a tolerance of 1e-6 relative to the local magnitude is tight
# compared with any wrong coefficient (errors of order 1e-2 .. 1).
RTOL = 1e-6


def _fd_check(ref: Reference, t: np.ndarray) -> None:
    p, v, a = ref.evaluate(t)
    p_plus, v_plus, _ = ref.evaluate(t + H_VEL)
    p_minus, v_minus, _ = ref.evaluate(t - H_VEL)
    fd_v = (p_plus - p_minus) / (2 * H_VEL)
    fd_a = (v_plus - v_minus) / (2 * H_VEL)
    scale_v = 1.0 + np.abs(v).max()
    scale_a = 1.0 + np.abs(a).max()
    np.testing.assert_allclose(v, fd_v, rtol=RTOL, atol=RTOL * scale_v)
    np.testing.assert_allclose(a, fd_a, rtol=RTOL, atol=RTOL * scale_a)


# ----------------------------------------------------------------------------- derivatives


@pytest.mark.parametrize("ref", REFERENCE_CASES, ids=IDS)
@settings(max_examples=60, deadline=None)
@given(t=st.floats(min_value=0.0, max_value=60.0, allow_nan=False))
def test_derivatives_match_finite_differences(ref, t):
    _fd_check(ref, np.float64(t))


@pytest.mark.parametrize("ref", REFERENCE_CASES, ids=IDS)
def test_derivatives_match_finite_differences_dense_grid(ref):
    _fd_check(ref, np.linspace(0.0, 120.0, 4001))


def test_fd_check_detects_a_wrong_derivative():
    """The check itself must fail for a slightly wrong derivative."""

    @dataclasses.dataclass(frozen=True)
    class Wrong(Lissajous):
        def _translational(self, t):
            pos, vel, acc = super()._translational(t)
            return pos, (vel[0] * 1.001, vel[1], vel[2]), acc

    with pytest.raises(AssertionError):
        _fd_check(Wrong(), np.linspace(0.0, 60.0, 101))


# ----------------------------------------------------------------------------- paper formulas


PAPER_TIMES = [0.0, 0.37, 1.0, 2.5, 5.0, 7.77, 13.0, 29.9, 44.4, 60.0]


@pytest.mark.parametrize("t", PAPER_TIMES)
def test_butterfly_equals_paper_formula(t):
    # Section V-B, written out independently of the implementation.
    pi1 = math.exp(math.cos(math.pi * t / 5)) - 2 * math.cos(4 * math.pi * t / 5) - math.sin(math.pi * t / 60) ** 5
    expected = [
        0.5 * math.sin(math.pi * t / 5) * pi1,
        -1 + 0.5 * math.cos(math.pi * t / 5) * pi1,
        0.5,
        0.1,
        0.1,
        0.1,
    ]
    pos, _, _ = Butterfly().evaluate(t)
    np.testing.assert_allclose(pos, expected, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("t", PAPER_TIMES)
def test_lissajous_equals_paper_formula(t):
    # Section V-C.
    expected = [math.sin(3 * t + 1.5 * math.pi), math.sin(2 * t), 0.5, 0.1, 0.1, 0.1]
    pos, _, _ = Lissajous().evaluate(t)
    np.testing.assert_allclose(pos, expected, rtol=1e-13, atol=1e-13)


def test_butterfly_known_values():
    # t = 0: π1 = e − 2, x = 0, y = −1 + 0.5 (e − 2).
    pos, _, _ = Butterfly().evaluate(0.0)
    assert pos[0] == pytest.approx(0.0, abs=1e-15)
    assert pos[1] == pytest.approx(-1 + 0.5 * (math.e - 2), abs=1e-14)
    # t = 5: cos(π) = −1, cos(4π) = 1, sin^5(π/12): x = 0, y = −1 − 0.5 π1.
    pi1 = math.exp(-1) - 2 - math.sin(math.pi / 12) ** 5
    pos, _, _ = Butterfly().evaluate(5.0)
    assert pos[0] == pytest.approx(0.0, abs=1e-14)
    assert pos[1] == pytest.approx(-1 - 0.5 * pi1, abs=1e-14)


def test_butterfly_repeats_after_120_seconds():
    t = np.linspace(0.0, 30.0, 301)
    p0, v0, a0 = Butterfly().evaluate(t)
    p1, v1, a1 = Butterfly().evaluate(t + 120.0)
    np.testing.assert_allclose(p1, p0, atol=1e-10)
    np.testing.assert_allclose(v1, v0, atol=1e-10)
    np.testing.assert_allclose(a1, a0, atol=1e-9)


def test_butterfly_period_rescales_time():
    t = np.linspace(0.0, 50.0, 201)
    np.testing.assert_allclose(
        Butterfly(period=20.0).position(2 * t), Butterfly().position(t), atol=1e-12
    )


def test_extra_reference_formulas():
    t = np.array([0.0, 0.7, 3.1, 11.0])
    w = 0.5
    p = Circle().position(t)
    np.testing.assert_allclose(p[:, 0], np.cos(w * t), atol=1e-15)
    np.testing.assert_allclose(p[:, 1], np.sin(w * t), atol=1e-15)
    p = FigureEight().position(t)
    np.testing.assert_allclose(p[:, 0], np.sin(w * t), atol=1e-15)
    np.testing.assert_allclose(p[:, 1], np.sin(w * t) * np.cos(w * t), atol=1e-15)
    p, v, a = Helix().evaluate(t)
    np.testing.assert_allclose(p[:, 2], 0.5 + 0.05 * t, atol=1e-15)
    np.testing.assert_allclose(v[:, 2], 0.05)
    np.testing.assert_allclose(a[:, 2], 0.0)
    p, v, a = Hover(setpoint=(1.0, -2.0, 3.0)).evaluate(t)
    np.testing.assert_allclose(p[:, :3], np.tile([1.0, -2.0, 3.0], (4, 1)))
    assert not v.any() and not a.any()


# ----------------------------------------------------------------------------- shapes, attitude


@pytest.mark.parametrize("name", ALL_NAMES)
@pytest.mark.parametrize("shape", [(), (7,), (3, 4), (2, 1, 5)])
def test_shapes_and_dtype(name, shape):
    ref = make_reference(name)
    t = np.linspace(0.0, 10.0, int(np.prod(shape))).reshape(shape)
    for arr in ref.evaluate(t):
        assert arr.shape == shape + (6,)
        assert arr.dtype == np.float64
        assert np.all(np.isfinite(arr))


@pytest.mark.parametrize("name", ALL_NAMES)
def test_vectorized_equals_scalar(name):
    ref = make_reference(name)
    t = np.array([[0.0, 1.3], [17.0, 59.5]])
    vec = ref.evaluate(t)
    for idx in np.ndindex(t.shape):
        scal = ref.evaluate(float(t[idx]))
        assert scal[0].shape == (6,)
        for a, b in zip(vec, scal):
            np.testing.assert_allclose(a[idx], b, rtol=0, atol=1e-15)


def test_python_scalar_and_list_inputs():
    pos, vel, acc = Butterfly().evaluate(1)
    assert pos.shape == vel.shape == acc.shape == (6,)
    pos, _, _ = Butterfly().evaluate([0.0, 1.0, 2.0])
    assert pos.shape == (3, 6)


@pytest.mark.parametrize("name", ALL_NAMES)
def test_default_attitude_is_paper_value(name):
    pos, vel, acc = make_reference(name).evaluate(np.linspace(0, 20, 11))
    np.testing.assert_array_equal(pos[:, 3:], 0.1)
    np.testing.assert_array_equal(vel[:, 3:], 0.0)
    np.testing.assert_array_equal(acc[:, 3:], 0.0)


def test_configurable_attitude():
    ref = make_reference("lissajous", attitude=(0.0, -0.2, 0.3))
    pos, _, _ = ref.evaluate(np.array([0.0, 4.0]))
    np.testing.assert_array_equal(pos[:, 3:], [[0.0, -0.2, 0.3]] * 2)


def test_attitude_is_keyword_only_and_positional_args_are_parameters():
    assert Circle(2.0, 0.3).radius == 2.0
    assert Circle(2.0, 0.3).attitude == (0.1, 0.1, 0.1)
    assert Butterfly(0.5).amplitude == 0.5


def test_references_are_frozen_and_hashable():
    ref = Butterfly()
    with pytest.raises(dataclasses.FrozenInstanceError):
        ref.amplitude = 1.0  # type: ignore[misc]
    assert hash(ref) == hash(Butterfly())
    assert ref == Butterfly()


@pytest.mark.parametrize("name", reference_names())
def test_every_reference_keeps_the_base_methods(name):
    """Reference.position(t), evaluate(t) and a call are the same on every registered reference:
    a subclass's field must not hide a method (Hover's set-point field was once named position)."""
    ref = make_reference(name)
    t = np.array([0.0, 0.7, 3.1])
    p, v, a = ref.evaluate(t)
    np.testing.assert_array_equal(ref.position(t), p)
    np.testing.assert_array_equal(ref(t)[1], v)
    assert ref.position(0.5).shape == (6,)
    assert dataclasses.replace(ref) == ref


def test_hover_takes_its_former_keyword_with_a_deprecation_warning():
    with pytest.warns(DeprecationWarning, match="setpoint"):
        old = Hover(position=(1.0, -2.0, 3.0))
    assert old == Hover(setpoint=(1.0, -2.0, 3.0)) == Hover((1.0, -2.0, 3.0))
    np.testing.assert_array_equal(old.position(0.0)[:3], [1.0, -2.0, 3.0])


@pytest.mark.parametrize(
    "build",
    [
        lambda: Butterfly(period=0.0),
        lambda: Butterfly(amplitude=float("nan")),
        lambda: Circle(center=(0.0,)),
        lambda: Hover(setpoint=(0.0, 0.0)),
        lambda: Lissajous(attitude=(0.1, 0.1)),
        lambda: Helix(climb_rate=float("inf")),
    ],
)
def test_bad_parameters_refused(build):
    with pytest.raises(ValueError):
        build()


# ----------------------------------------------------------------------------- registry


def test_registry_names():
    assert reference_names() == ALL_NAMES
    assert list(REFERENCES) == ALL_NAMES
    for name, cls in REFERENCES.items():
        assert cls.name == name
        assert isinstance(make_reference(name), cls)


def test_make_reference_variants():
    assert make_reference("Figure_Eight") == FigureEight()
    ref = Circle(radius=3.0)
    assert make_reference(ref) is ref
    assert make_reference(ref, height=2.0) == Circle(radius=3.0, height=2.0)
    assert make_reference(Helix, climb_rate=0.1) == Helix(climb_rate=0.1)
    assert make_reference("circle", radius=2.0).radius == 2.0


def test_make_reference_unknown_name():
    with pytest.raises(ValueError) as info:
        make_reference("spiral")
    msg = str(info.value)
    assert "\n" not in msg
    assert "spiral" in msg
    for name in ALL_NAMES:
        assert name in msg


def test_make_reference_unknown_parameter():
    with pytest.raises(ValueError, match="radius"):
        make_reference("circle", radiuss=2.0)


# ----------------------------------------------------------------------------- initial states


def test_paper_initial_states():
    np.testing.assert_array_equal(
        Butterfly().paper_initial_state(), [-0.4, 0, -0.5, 0, 0.3, 0, -0.1, 0, 0.3, 0, 0.4, 0]
    )
    np.testing.assert_array_equal(
        Lissajous().paper_initial_state(), [-0.4, 0, 0.4, 0, 0.35, 0, -0.1, 0, 0.3, 0, 0.4, 0]
    )
    x0 = initial_state_from_order(Butterfly().paper_initial_state())
    np.testing.assert_array_equal(x0, [-0.4, -0.5, 0.3, -0.1, 0.3, 0.4, 0, 0, 0, 0, 0, 0])


def test_extra_initial_states():
    np.testing.assert_allclose(
        Hover().paper_initial_state(), [-0.4, 0, 0.4, 0, 0.3, 0, -0.1, 0, 0.3, 0, 0.4, 0], atol=1e-15
    )
    np.testing.assert_allclose(
        Circle().paper_initial_state(), [0.6, 0, 0.4, 0, 0.3, 0, -0.1, 0, 0.3, 0, 0.4, 0], atol=1e-15
    )
    np.testing.assert_allclose(
        Helix().paper_initial_state(), [0.6, 0, 0.4, 0, 0.3, 0, -0.1, 0, 0.3, 0, 0.4, 0], atol=1e-15
    )
    np.testing.assert_allclose(
        FigureEight().paper_initial_state(), [-0.4, 0, 0.4, 0, 0.3, 0, -0.1, 0, 0.3, 0, 0.4, 0], atol=1e-15
    )


@pytest.mark.parametrize("name", ALL_NAMES)
def test_initial_states_start_off_but_near_the_reference(name):
    ref = make_reference(name)
    x0 = initial_state_from_order(ref.paper_initial_state())
    assert x0.shape == (12,)
    gd = ref.evaluate(0.0)[0]
    err = np.linalg.norm(x0[:6] - gd)
    assert 0.1 < err < 2.0
    np.testing.assert_array_equal(x0[6:], 0.0)  # all start at rest


finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
vec12 = st.lists(finite, min_size=12, max_size=12)


@settings(max_examples=100, deadline=None)
@given(v=vec12, order=st.sampled_from(["interleaved", "grouped"]))
def test_order_round_trip(v, order):
    grouped = initial_state_from_order(v, order)
    np.testing.assert_array_equal(state_to_order(grouped, order), v)
    np.testing.assert_array_equal(initial_state_from_order(state_to_order(grouped, order), order), grouped)


@settings(max_examples=50, deadline=None)
@given(v=vec12)
def test_interleaved_mapping(v):
    g = initial_state_from_order(v, "interleaved")
    for i in range(6):
        assert g[i] == v[2 * i]  # position / angle
        assert g[6 + i] == v[2 * i + 1]  # its rate
    np.testing.assert_array_equal(initial_state_from_order(v, "grouped"), v)


@settings(max_examples=50, deadline=None)
@given(rows=st.lists(vec12, min_size=1, max_size=5), order=st.sampled_from(["interleaved", "grouped"]))
def test_batch_order_conversion_is_the_rowwise_one(rows, order):
    batch = initial_states_from_order(np.array(rows), order)
    np.testing.assert_array_equal(batch, np.stack([initial_state_from_order(r, order) for r in rows]))


def test_batch_order_conversion_names_the_bad_drone():
    x0 = np.zeros((4, 12))
    x0[2, 5] = np.inf
    with pytest.raises(ValueError, match=r"^x0 of drone 2 has a non-finite entry at index 5$"):
        initial_states_from_order(x0)
    with pytest.raises(ValueError, match="interleaved"):
        initial_states_from_order(np.zeros((2, 12)), "rowwise")


def test_order_conversion_returns_copies():
    v = np.arange(12.0)
    g = initial_state_from_order(v, "grouped")
    g[0] = 99.0
    assert v[0] == 0.0


@pytest.mark.parametrize(
    "bad, message",
    [
        (list(range(11)), "x0 needs 12 numbers, got 11"),
        (list(range(13)), "x0 needs 12 numbers, got 13"),
        ([0, 0, 0, float("nan")] + [0] * 8, "x0 has a non-finite entry at index 3"),
        ([0] * 11 + [float("inf")], "x0 has a non-finite entry at index 11"),
        (np.zeros((3, 4)), "x0 needs 12 numbers"),
        (["a"] * 12, "x0 needs 12 numbers"),
        (1.0, "x0 needs 12 numbers"),
    ],
)
def test_bad_x0_refused(bad, message):
    with pytest.raises(ValueError) as info:
        initial_state_from_order(bad)
    assert str(info.value).startswith(message)
    assert "\n" not in str(info.value)


def test_bad_order_refused():
    with pytest.raises(ValueError, match="interleaved"):
        initial_state_from_order([0] * 12, "rowwise")
    with pytest.raises(ValueError, match="grouped"):
        state_to_order([0] * 12, "rowwise")


# ----------------------------------------------------------------------------- tables


@pytest.mark.parametrize("name", ALL_NAMES)
def test_sample_reference_table(name):
    ref = make_reference(name)
    dt = 0.01
    times = np.arange(500) * dt
    table = sample_reference_table(ref, times)
    assert table.shape == (500, 18)
    assert table.dtype == np.float64 and table.flags.c_contiguous
    for k in (0, 123, 499):
        p, v, a = ref.evaluate(times[k])
        np.testing.assert_array_equal(table[k], np.concatenate([p, v, a]))
    np.testing.assert_array_equal(sample_reference_table(name, times), table)


def test_sample_reference_table_rejects_bad_times():
    with pytest.raises(ValueError):
        sample_reference_table(Butterfly(), np.zeros((2, 3)))
    with pytest.raises(ValueError):
        sample_reference_table(Butterfly(), [0.0, float("nan")])
