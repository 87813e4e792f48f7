"""The simulator's loops: the lane-wise ARPTNSMC loop equals the per-drone loop exactly,
divergence is stopped and reported without NaN, records and shapes."""

from typing import NamedTuple

import numba
import numpy as np
import pytest

import quad_env.parallel
import quad_env.simulator as simulator
from controllers import ARPTNSMC, CNTSMC, FTRZNN, arptnsmc_constant
from quad_env.references import make_reference

simulator_block_size = simulator.block_size
real_thread_count = quad_env.parallel.thread_count
BUTTERFLY_X0 = np.array([-0.4, 0, -0.5, 0, 0.3, 0, -0.1, 0, 0.3, 0, 0.4, 0])


def _initial_states(n, seed=0):
    return BUTTERFLY_X0 + np.random.default_rng(seed).normal(scale=0.2, size=(n, 12))


@pytest.mark.parametrize("controller", [ARPTNSMC, lambda: ARPTNSMC(derivative="difference"),
                                        lambda: arptnsmc_constant(3.0), CNTSMC, FTRZNN,
                                        lambda: ARPTNSMC(discretization="implicit"),
                                        lambda: arptnsmc_constant(3.0, discretization="implicit"),
                                        lambda: CNTSMC(discretization="implicit"),
                                        lambda: FTRZNN(discretization="implicit")])
@pytest.mark.parametrize("disturbance", [None, "sine", "hybrid"])
def test_a_drone_does_not_depend_on_its_block_or_thread(monkeypatch, controller, disturbance):
    # Lane loops run SIMD over full vectors and scalar over the remainder: a drone's numbers
    # must be the same in a block of 37, of 8, alone, and on one or two threads.
    import quad_env.parallel as parallel

    x0 = _initial_states(37)  # not a multiple of the vector width
    runs = []
    for block, threads in ((None, None), (8, None), (1, None), (None, 1)):
        fixed_block = (lambda n, block=block: block) if block else simulator_block_size
        fixed_threads = (lambda threads=threads: threads) if threads else real_thread_count
        monkeypatch.setattr(simulator, "block_size", fixed_block)
        monkeypatch.setattr(parallel, "thread_count", fixed_threads)
        runs.append(simulator.simulate(controller(), "butterfly", disturbance, x0=x0, duration=1.0, dt=2e-3))
    for other in runs[1:]:
        for field in ("state", "control", "sliding", "final_state", "steps"):
            assert np.array_equal(getattr(runs[0], field), getattr(other, field)), field


@pytest.mark.parametrize("disturbance", [0.0, "sine", "hybrid", "5+6*sin(6*pi*t+1)", "[1, 0, 0, 0, 0, sin(t)]"])
def test_every_disturbance_gives_a_writable_table_of_one_numba_type(disturbance):
    """The closed loop is compiled for the disturbance table's numba type (read-only or not):
    a broadcast view of values at every time is read-only, a copy of a broadcast row is not; the
    table is a new writable array for both, so a controller's closed loop compiles once for
    every disturbance (a second compile costs 20 s or more on a 2-core machine)."""
    import numba

    from quad_env.disturbances import make_disturbance
    from quad_env.loop import closed_loop

    table = simulator.disturbance_table(make_disturbance(disturbance), 50, 1e-3, 2)
    assert table.flags.writeable and table.flags.c_contiguous and table.shape == (50, 2, 3, 6)
    assert numba.typeof(table) == numba.typeof(np.zeros((1, 1, 3, 6)))
    simulator.simulate(ARPTNSMC(), "butterfly", 0.0, duration=0.01)
    compiled = len(closed_loop.overloads)
    simulator.simulate(ARPTNSMC(), "butterfly", disturbance, duration=0.01)
    assert len(closed_loop.overloads) == compiled


def test_batch_equals_single_runs():
    x0 = _initial_states(5, seed=3)
    batch = simulator.simulate(ARPTNSMC(), "lissajous", 3.0, x0=x0, duration=0.5)
    for i in range(5):
        single = simulator.simulate(ARPTNSMC(), "lissajous", 3.0, x0=x0[i], duration=0.5)
        assert np.array_equal(single.state[:, 0], batch.state[:, i])


@pytest.mark.parametrize("controller", [ARPTNSMC, FTRZNN])
@pytest.mark.parametrize("n", [1, 8])
def test_divergence_is_stopped_and_reported_without_nan(controller, n):
    # 7000 x the paper's base state (Fig. 7's largest) at a coarse control period diverges
    huge = 7000.0 * np.array([0.4, 0, 0.5, 0, -0.3, 0, 0, 0, 0, 0, 0, 0])
    x0 = np.vstack([huge] + [BUTTERFLY_X0] * (n - 1))
    result = simulator.simulate(controller(), "butterfly", None, x0=x0, duration=2.0, dt=1e-2)
    assert result.status[0] == "diverged"
    assert result.steps[0] < 200
    assert np.all(result.status[1:] == "ok")
    for array in (result.state, result.control, result.sliding, result.final_state):
        assert np.all(np.isfinite(array))
    # records after the stop repeat the last finite sample
    k = result.steps[0]
    assert np.array_equal(result.state[k:, 0], np.repeat(result.state[k - 1:k, 0], result.t.size - k, axis=0))


def test_record_every_and_shapes():
    r = simulator.simulate(ARPTNSMC(), "hover", None, duration=0.1, dt=1e-3, record_every=10)
    assert r.t.shape == (10,) and r.state.shape == (10, 1, 12) and r.reference.shape == (10, 18)
    assert np.allclose(np.diff(r.t), 1e-2)
    none = simulator.simulate(ARPTNSMC(), "hover", None, duration=0.1, dt=1e-3, record_every=0)
    assert none.state.shape == (0, 1, 12) and np.all(np.isfinite(none.final_state))
    assert np.allclose(none.final_state, r.final_state)


def test_substeps_refine_the_plant_integration():
    coarse = simulator.simulate(ARPTNSMC(), "butterfly", "hybrid", duration=0.5, dt=1e-3, substeps=1)
    fine = simulator.simulate(ARPTNSMC(), "butterfly", "hybrid", duration=0.5, dt=1e-3, substeps=4)
    assert np.max(np.abs(coarse.final_state - fine.final_state)) < 1e-6


@pytest.mark.parametrize("kwargs, message", [
    ({"dt": 0.0}, "dt"), ({"dt": float("nan")}, "dt"), ({"duration": -1.0}, "duration"),
    ({"substeps": 0}, "substeps"), ({"x0": np.zeros(11)}, "12"),
])
def test_bad_arguments_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        simulator.simulate(ARPTNSMC(), make_reference("butterfly"), None, **kwargs)


def test_arguments_of_the_wrong_kind_are_refused_in_words_that_name_them():
    # (before: AttributeError "'NoneType' object has no attribute 'reset'"; numpy's "could not
    # convert string to float"; an AttributeError on .record(); a nominal model of 5 accepted,
    # failing only at the first call; alpha="2" a TypeError of '<')
    with pytest.raises(TypeError, match=r"^controller must be a Controller .*, got NoneType$"):
        simulator.simulate(None, "butterfly", None, duration=0.01)
    with pytest.raises(ValueError, match=r"^x0 must be 12 numbers or an \(N, 12\) array of them, got 'abc'$"):
        simulator.simulate(ARPTNSMC(), "butterfly", None, x0="abc", duration=0.01)
    with pytest.raises(TypeError, match=r"^plant must be a registered plant's parameters .*, got int$"):
        simulator.simulate(ARPTNSMC(), "butterfly", None, plant=5, duration=0.01)
    with pytest.raises(TypeError, match=r"^nominal must be a QuadrotorParams, got int$"):
        ARPTNSMC(nominal=5)
    with pytest.raises(ValueError, match=r"^alpha must be a finite number, got '2'$"):
        ARPTNSMC(alpha="2")


def _python_controller(inner, fault=None):
    """A controller written in Python (not compiled) that calls ``inner`` each step; ``fault``
    (step, drone, kind) makes one command non-finite or the whole answer the wrong shape."""
    from controllers.base import Controller

    class Wrapped(Controller):
        name = "wrapped"

        def reset(self, n=1):
            super().reset(n)
            inner.reset(n)
            self.k = 0

        def compute(self, state, reference, dt):
            u = inner(state, reference, dt)
            self.sliding_variable = inner.sliding_variable
            if fault is not None and self.k == fault[0]:
                if fault[2] == "nan":
                    u = u.copy()
                    u[fault[1], 2] = np.nan
                else:
                    u = u[:, :5]
            self.k += 1
            return u

    return Wrapped()


@pytest.mark.parametrize("controller", [ARPTNSMC, CNTSMC, FTRZNN])
def test_a_python_controller_runs_the_same_closed_loop(controller):
    # _python_loop: the same plant step, records and freeze as the compiled loop, so a Python
    # controller that returns the compiled law's commands gives the compiled run exactly.
    x0 = _initial_states(5, seed=3)
    compiled = simulator.simulate(controller(), "butterfly", "sine", x0=x0, duration=1.0, dt=1e-3)
    python = simulator.simulate(_python_controller(controller()), "butterfly", "sine", x0=x0, duration=1.0,
                                dt=1e-3)
    for field in ("state", "control", "sliding", "final_state", "steps", "status"):
        assert np.array_equal(getattr(compiled, field), getattr(python, field)), field


@pytest.mark.parametrize("kind", ["nan", "shape"])
def test_a_python_controller_that_fails_is_stopped_as_diverged(kind):
    x0 = _initial_states(3, seed=4)
    run = simulator.simulate(_python_controller(ARPTNSMC(), fault=(7, 1, kind)), "butterfly", None, x0=x0,
                             duration=0.05, dt=1e-3)
    stopped = [1] if kind == "nan" else [0, 1, 2]
    for i in range(3):
        if i in stopped:
            assert run.status[i] == "diverged" and run.steps[i] == 7
            assert np.all(run.state[7:, i] == run.state[7, i])  # frozen from that step
        else:
            assert run.status[i] == "ok" and run.steps[i] == 50
    assert np.all(np.isfinite(run.state)) and np.all(np.isfinite(run.control))


def test_a_law_that_overflows_stops_its_drone_as_diverged_and_leaves_no_inf_in_the_records():
    """FTRZNN's exp(|s|^k6) overflows from a fast initial state that is still within the
    divergence limit: the drone stops as diverged at that step, in the compiled loop as in the
    loop of a Python controller, bit for bit, and its records stay finite (frozen before it)."""
    x0 = np.zeros((3, 12))
    x0[1, 1] = 9e5  # x' of drone 1 (interleaved order): within the 1e6 limit
    runs = [simulator.simulate(law, "butterfly", None, x0=x0, x0_order="interleaved", duration=0.05, dt=1e-3)
            for law in (FTRZNN(), _python_controller(FTRZNN()))]
    for run in runs:
        assert list(run.status) == ["ok", "diverged", "ok"] and run.steps[1] < 50
        for field in ("state", "control", "sliding", "final_state"):
            assert np.all(np.isfinite(getattr(run, field))), field
    for field in ("state", "control", "sliding", "final_state", "steps", "status"):
        assert np.array_equal(getattr(runs[0], field), getattr(runs[1], field)), field


class _FreeFlightParams(NamedTuple):
    """The parameter record of a toy plant: a free body on model (5)'s 12 states (no input)."""

    gain: float


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _free_flight_hold(p, U, held, lo, hi):
    for b in range(lo, hi):
        held[0, b] = 0.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _free_flight_derivative(p, X, U, held, dsrc, q, stage, out, lo, hi):
    for b in range(lo, hi):
        for j in range(6):
            out[j, b] = X[6 + j, b]
            out[6 + j, b] = p.gain * U[j, b]


def test_a_plant_added_by_quad_env_plants_recipe_runs_in_the_simulator():
    """quad_env.plant's recipe for a new plant: a PlantSpec with its lane kernels, registered;
    a controller for model (5)'s states and inputs then runs on it (here a free body: with
    gain 0 it keeps its initial velocity, which RK4 integrates exactly)."""
    from dataclasses import dataclass

    from controllers.registry import make_controller
    from quad_env.model import INPUT_NAMES, STATE_NAMES
    from quad_env.plant import PlantSpec, register_plant

    register_plant(PlantSpec(name="free-flight", record_class=_FreeFlightParams, state_names=STATE_NAMES,
                             input_names=INPUT_NAMES, held_size=1, hold=_free_flight_hold,
                             derivative=_free_flight_derivative, description="a free body (tests)"))

    @dataclass(frozen=True)
    class FreeFlight:
        gain: float = 0.0

        def record(self):
            return _FreeFlightParams(self.gain)

    x0 = np.zeros((1, 12))
    x0[0, 1::2] = [1.0, -0.5, 0.25, 0.0, 0.0, 0.0]  # (interleaved: the velocities)
    run = simulator.simulate(_python_controller(CNTSMC()), "hover", None, x0=x0, plant=FreeFlight(),
                             duration=0.5, dt=0.01)
    assert run.status[0] == "ok" and run.extras == {"dynamics": "free-flight"}
    np.testing.assert_allclose(run.final_state[0, :3], 0.5 * np.array([1.0, -0.5, 0.25]), rtol=1e-12)
    with pytest.raises(ValueError, match=r"the free-flight plant \(12 states, 6 inputs\) needs a controller"):
        simulator.simulate(make_controller("cntsmc", dynamics="rotors"), "hover", None, plant=FreeFlight(),
                           duration=0.01)


def test_an_unregistered_controller_record_is_a_clear_error():
    from typing import NamedTuple

    class NotRegistered(NamedTuple):
        gain: float

    class Stray(ARPTNSMC):
        def record(self):
            return NotRegistered(1.0)

    with pytest.raises(TypeError, match="NotRegistered is not the parameter record of a registered controller"):
        simulator.simulate(Stray(), "butterfly", None, duration=0.01, dt=1e-3)
    with pytest.raises(TypeError, match="register_control"):
        Stray()(BUTTERFLY_X0, np.zeros(18), 1e-3)


def test_padded_lane_arrays_change_no_drone():
    """From 505 drones the fused loop's lane arrays are wider than N (lane_width: rows spread
    over the cache sets); every drone's numbers are still its own single run's."""
    from quad_env.loop import lane_width

    for n in (1, 37, 504, 505, 4096, 16384):
        w = lane_width(n)
        assert w >= n and (w == n if n <= 504 else (w // 8) % 64 == 16 and w - n < 512)
    x0 = _initial_states(600, seed=5)
    batch = simulator.simulate(ARPTNSMC(), "butterfly", "hybrid", x0=x0, duration=0.2)
    assert batch.final_state.shape == (600, 12) and batch.state.shape[1] == 600
    for i in (0, 311, 599):
        single = simulator.simulate(ARPTNSMC(), "butterfly", "hybrid", x0=x0[i], duration=0.2)
        assert np.array_equal(single.state[:, 0], batch.state[:, i])
        assert np.array_equal(single.final_state[0], batch.final_state[i])
