"""The control laws: compiled kernels against independent numpy versions of (18) and Section V-A."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import NumpyARPTNSMC, NumpyCNTSMC, NumpyFTRZNN, random_states

from controllers import (
    ARPTNSMC,
    CNTSMC,
    FTRZNN,
    FuzzyGainConfig,
    SingularInputGainError,
    arptnsmc_constant,
    make_controller,
)
from quad_env.params import PAPER_PARAMS, QuadrotorParams

DT = 1e-3
N_STEPS = 6


def _compare(compiled, reference_factory, seed, n=16, steps=N_STEPS, rtol=1e-9):
    """Step the compiled controller and one numpy controller per drone on fresh random states."""
    rng = np.random.default_rng(seed)
    compiled.reset(n)
    refs = [reference_factory() for _ in range(n)]
    for _ in range(steps):
        x, ref = random_states(rng, n)
        u = compiled(x, ref, DT)
        for i in range(n):
            want_u, want_s = refs[i](x[i], ref[i], DT)
            assert np.all(np.isfinite(want_u))  # a test set-up that stays in range
            scale = np.maximum(np.abs(want_u), 1e-9)
            assert np.all(np.abs(u[i] - want_u) <= rtol * scale + 1e-12), (i, u[i], want_u)
            assert np.allclose(compiled.sliding_variable[i], want_s, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_arptnsmc_equals_numpy_law_18(seed):
    assert ARPTNSMC().derivative == "designed"  # the documented default reading of chi_2
    _compare(ARPTNSMC(), lambda: NumpyARPTNSMC(PAPER_PARAMS), seed)


@pytest.mark.parametrize("seed", [0, 1])
def test_arptnsmc_difference_derivative_equals_numpy(seed):
    _compare(ARPTNSMC(derivative="difference"), lambda: NumpyARPTNSMC(PAPER_PARAMS, derivative="difference"), seed)


def test_arptnsmc_with_other_parameters_equals_numpy():
    kw = dict(tp=0.7, alpha=3.0, beta=0.4, mu=2.0, eps1=0.05)
    config = FuzzyGainConfig(chi1_centers=(0.0, 0.1, 0.3, 0.6), chi2_centers=(0.0, 1.0, 2.0), chi1_max=0.6,
                             chi2_max=2.0)
    plant = QuadrotorParams(mass=0.3, inertia_x=1e-3, inertia_y=2e-3, inertia_z=3e-3, rotor_inertia=1e-4)
    # (alpha = 3: fed unrelated random states, not a closed loop, the integral state grows
    # like (dt P1)^n, so only a few steps stay finite)
    _compare(ARPTNSMC(fuzzy=config, nominal=plant, **kw),
             lambda: NumpyARPTNSMC(plant, config=config, **kw), seed=7, steps=3)
    _compare(ARPTNSMC(fuzzy=config, nominal=plant, derivative="difference", **kw),
             lambda: NumpyARPTNSMC(plant, config=config, derivative="difference", **kw), seed=8)


@pytest.mark.parametrize("derivative", ["designed", "difference"])
def test_arptnsmc_derivative_readings_with_other_surface_equal_numpy(derivative):
    kw = dict(tp=0.5, eps1=0.03)
    _compare(ARPTNSMC(derivative=derivative, **kw),
             lambda: NumpyARPTNSMC(PAPER_PARAMS, derivative=derivative, **kw), 6)


def test_arptnsmc_constant_gain_equals_numpy():
    _compare(arptnsmc_constant(3.0), lambda: NumpyARPTNSMC(PAPER_PARAMS, c3=3.0), 4)
    _compare(arptnsmc_constant(c3=0.5, tp=4.0), lambda: NumpyARPTNSMC(PAPER_PARAMS, c3=0.5, tp=4.0), 5)


@pytest.mark.parametrize("seed", [0, 1])
def test_cntsmc_equals_numpy(seed):
    _compare(CNTSMC(), lambda: NumpyCNTSMC(PAPER_PARAMS), seed)


def test_cntsmc_with_other_parameters_equals_numpy():
    kw = dict(eta3=1.5, c1=1.0, c2=3.0, eps2=0.02, k1=3.0, k2=0.5, k3=2.0, k4=0.7)
    _compare(CNTSMC(**kw), lambda: NumpyCNTSMC(PAPER_PARAMS, **kw), 8)


@pytest.mark.parametrize("seed", [0, 1])
def test_ftrznn_equals_numpy(seed):
    _compare(FTRZNN(), lambda: NumpyFTRZNN(PAPER_PARAMS), seed)


def test_ftrznn_with_other_parameters_equals_numpy():
    kw = dict(eta3=1.5, c1=1.0, c2=3.0, eps2=0.02, eta4=2.0, k5=0.5, k6=0.3, k7=2.0, k8=0.0, beta=0.5)
    _compare(FTRZNN(**kw), lambda: NumpyFTRZNN(PAPER_PARAMS, **kw), 9)


@pytest.mark.parametrize("name", ["arptnsmc", "arptnsmc-const", "cntsmc", "ftrznn"])
def test_batch_equals_per_drone(name):
    rng = np.random.default_rng(11)
    n = 5
    batch = make_controller(name)
    singles = [make_controller(name) for _ in range(n)]
    batch.reset(n)
    for c in singles:
        c.reset(1)
    for _ in range(4):
        x, ref = random_states(rng, n)
        u = batch(x, ref, DT)
        for i, c in enumerate(singles):
            assert np.array_equal(u[i], c(x[i:i + 1], ref[i], DT)[0])
            assert np.array_equal(batch.sliding_variable[i], c.sliding_variable[0])


@pytest.mark.parametrize("name", ["arptnsmc", "arptnsmc-const", "cntsmc", "ftrznn"])
def test_reset_clears_internal_state(name):
    rng = np.random.default_rng(12)
    c = make_controller(name)
    inputs = [random_states(rng, 3) for _ in range(4)]
    c.reset(3)
    first = [c(x, ref, DT).copy() for x, ref in inputs]
    c.reset(3)
    second = [c(x, ref, DT).copy() for x, ref in inputs]
    for a, b in zip(first, second):
        assert np.array_equal(a, b)
    c.reset(3)
    fresh = c.initial_state(3)
    assert type(c.state) is type(fresh) and c.state._fields == fresh._fields
    for name_, value in zip(fresh._fields, c.state):
        assert np.array_equal(value, getattr(fresh, name_)) and not np.any(value), name_
        assert value.shape[-1] == 3  # lane arrays: the last axis is the drone


def test_state_records_hold_only_the_persistent_state():
    # what a user can read between steps is the law's memory, named, nothing else
    assert make_controller("arptnsmc").initial_state(2)._fields == (
        "integral", "prev_s", "prev_v", "has_prev", "omega_bar")
    assert make_controller("cntsmc").initial_state(2)._fields == ("integral", "omega_bar")
    assert make_controller("ftrznn").initial_state(2)._fields == ("omega_bar",)


def test_integral_state_changes_the_next_command():
    # the same (x, ref) twice: ARPTNSMC's second command differs through int P1(s) (and chi_2)
    rng = np.random.default_rng(13)
    x, ref = random_states(rng, 2)
    for name in ("arptnsmc", "cntsmc"):
        c = make_controller(name)
        c.reset(2)
        u1 = c(x, ref, DT).copy()
        u2 = c(x, ref, DT)
        assert not np.allclose(u1, u2)
    c = make_controller("ftrznn")  # memoryless except Omega_bar (gyroscopic terms of roll and pitch)
    c.reset(2)
    u1 = c(x, ref, DT).copy()
    u2 = c(x, ref, DT)
    assert np.array_equal(u2[:, [0, 1, 2, 5]], u1[:, [0, 1, 2, 5]])
    assert not np.array_equal(u2[:, 3:5], u1[:, 3:5])


def test_singular_attitude_raises():
    x = np.zeros((1, 12))
    x[0, 4] = math.pi / 2
    for name in ("arptnsmc", "cntsmc", "ftrznn"):
        c = make_controller(name)
        c.reset(1)
        with pytest.raises(SingularInputGainError):
            c(x, np.zeros(18), DT)


def test_interface_errors():
    c = ARPTNSMC()
    c.reset(2)
    with pytest.raises(ValueError, match="reset"):
        c(np.zeros((3, 12)), np.zeros(18), DT)
    with pytest.raises(ValueError):
        c(np.zeros((2, 12)), np.zeros(18), 0.0)
    with pytest.raises(ValueError):
        c.reset(0)
    for bad in (dict(tp=0.0), dict(tp=-1.0), dict(mu=float("nan")), dict(alpha=0.5), dict(beta=1.5),
                dict(derivative="guess")):
        with pytest.raises(ValueError):
            ARPTNSMC(**bad)
    with pytest.raises(ValueError):
        arptnsmc_constant(-1.0)
    with pytest.raises(ValueError):
        CNTSMC(c1=5.0, c2=3.0)
    with pytest.raises(ValueError):
        make_controller("pid")


def test_reference_next_of_the_wrong_shape_is_a_value_error_that_names_it():
    """A scalar or a row count other than 1 or n was an IndexError or numpy's broadcast error."""
    c = make_controller("arptnsmc", discretization="implicit")
    c.reset(2)
    x = np.zeros((2, 12))
    for bad in (0.0, np.zeros(11), np.zeros((3, 12)), np.zeros((2, 2, 12))):
        with pytest.raises(ValueError, match="reference_next"):
            c(x, np.zeros(18), DT, reference_next=bad)
    c.reset(2)
    one_row = c(x, np.zeros(18), DT, reference_next=np.zeros((1, 12)))
    c.reset(2)
    np.testing.assert_array_equal(one_row, c(x, np.zeros(18), DT, reference_next=np.zeros(12)))


def test_paper_defaults():
    a = ARPTNSMC()
    assert (a.tp, a.alpha, a.beta, a.mu, a.eps1) == (2.0, 2.0, 0.2, 16 / math.pi, 0.01)
    assert arptnsmc_constant().constant_gain == 3.0
    c = CNTSMC()
    assert (c.eta3, c.c1, c.c2, c.eps2, c.k1, c.k2, c.k3, c.k4) == (2.0, 3.0, 5.0, 0.01, 2.0, 2.0, 1.0, 1.0)
    f = FTRZNN()
    assert (f.eta4, f.k5, f.k6, f.k7, f.k8, f.beta) == (1.0, 1.0, 0.5, 1.0, 1.0, 0.2)


@pytest.mark.parametrize("discretization", ["explicit", "implicit"])
@pytest.mark.parametrize("name", ["arptnsmc", "arptnsmc-const"])
def test_block_fast_paths_give_the_numbers_of_the_general_path(name, discretization):
    """The ARPTNSMC takes cheaper paths for a whole block whose errors all lie in p2's band
    (p2_in_band), whose s and v all lie below SMALL_XI (p1_parts_small) and whose angles all
    lie within SMALL_ANGLE (fast_cos_small); the implicit law in the passes it shares with the
    explicit one (s, v and p1's parts before its solves). Drones near the reference, flown one
    by one, take them; batched with one far-off drone, the same drones take the general paths.
    Both must give the same bits. (The implicit law reads p1's parts through the fuzzy gain
    only: with the constant gain its case checks the band and the angles alone; a relative
    change of 1e-6 in p1_parts_small's rho term fails the fuzzy cases of both laws.)"""
    from controllers.activations import SMALL_XI
    from quad_env.vecmath import SMALL_ANGLE

    rng = np.random.default_rng(21)
    n = 6
    near = [make_controller(name, discretization=discretization) for _ in range(n - 1)]
    batch = make_controller(name, discretization=discretization)
    batch.reset(n)
    for c in near:
        c.reset(1)
    for _ in range(5):
        x, ref = random_states(rng, n)
        ref[:, 3:6] = rng.uniform(-0.3, 0.3, (n, 3))
        x[1:, :12] = ref[1:, :12] + rng.uniform(-0.004, 0.004, (n - 1, 12))  # in the band: |eps| <= 0.01
        x[0, :3] = ref[0, :3] + 2.0  # far off: outside the band, |s| > SMALL_XI
        x[0, 3] = 1.1  # beyond SMALL_ANGLE
        u = batch(x, ref, DT)
        assert np.max(np.abs(batch.sliding_variable[1:])) < SMALL_XI < np.max(np.abs(batch.sliding_variable[0]))
        assert np.max(np.abs(x[1:, 3:5])) < SMALL_ANGLE < abs(x[0, 3])
        for i, c in enumerate(near, start=1):
            assert np.array_equal(u[i], c(x[i:i + 1], ref[i], DT)[0])
            assert np.array_equal(batch.sliding_variable[i], c.sliding_variable[0])
