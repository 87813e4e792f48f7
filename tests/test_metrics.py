"""Metrics of quad_env.metrics on hand-made signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_env.metrics import chattering_index, run_summary, settling_time, tail_mask, tracking_metrics

DT = 0.01
T = np.arange(200) * DT  # 0 .. 1.99 s


def _errors(max_abs):
    """(T, 6) errors whose max_j |eps_j| is ``max_abs`` (carried by channel 2, others smaller)."""
    e = np.zeros((len(max_abs), 6))
    e[:, 2] = -np.asarray(max_abs)
    e[:, 4] = 0.5 * np.asarray(max_abs)
    return e


def test_settling_time_first_instant_after_which_error_stays_in_band():
    m = np.where(T < 0.5, 1.0, 0.005)
    m[30] = 0.02  # an excursion before the final entry does not count...
    assert settling_time(T, _errors(m))[0] == pytest.approx(0.5)
    m[120] = 0.011  # ...but a later one moves the settling time
    assert settling_time(T, _errors(m), hold=0.5)[0] == pytest.approx(1.21)


def test_settling_needs_the_band_held_for_the_hold_time():
    # An error that oscillates through the band and is inside only for the last 90 ms of the
    # run (FTRZNN under 3 sin 3t) has not settled: the default hold is 1 s.
    m = 0.02 * np.abs(np.sin(3 * T)) + 0.005
    m[-9:] = 0.005
    assert math.isnan(settling_time(T, _errors(m))[0])
    assert settling_time(T, _errors(m), hold=0.0)[0] == pytest.approx(T[-9])
    # held exactly 1 s (from 1.0 s to the end at 2.0 s) counts; 0.99 s does not
    m = np.where(T < 1.0, 1.0, 0.005)
    assert settling_time(T, _errors(m))[0] == pytest.approx(1.0)
    m[100] = 1.0
    assert math.isnan(settling_time(T, _errors(m))[0])
    # a run shorter than the hold must stay inside to its end from its start
    short = np.arange(50) * DT
    assert settling_time(short, _errors(np.full(50, 0.001)))[0] == 0.0
    assert math.isnan(settling_time(short, _errors(np.r_[1.0, np.full(49, 0.001)]))[0])


def test_settling_time_edge_cases():
    assert settling_time(T, _errors(np.full(200, 0.001)))[0] == 0.0  # always inside
    never = np.full(200, 0.001)
    never[-1] = 0.5
    assert math.isnan(settling_time(T, _errors(never))[0])  # outside at the end
    # the band is on max_j |eps_j|, not on the norm: six channels at 0.009 are inside 0.01
    e = np.full((200, 6), 0.009)
    assert settling_time(T, e, band=0.01)[0] == 0.0
    assert settling_time(T, e, band=0.005)[0] != 0.0
    # no records (a run with record_every=0): a ValueError that says so, as tail_mask's (an IndexError)
    with pytest.raises(ValueError, match="^no records to settle in"):
        settling_time(np.zeros(0), np.zeros((0, 6)))


def test_tail_rmse_max_iae_itae_effort():
    # ||eps|| = 3 on the first half, a ramp on the tail (t >= 1): 4-6 scaled
    norm = np.where(T < 1.0, 3.0, 0.1 * T)
    e = np.zeros((200, 6))
    e[:, 0] = norm * 0.6
    e[:, 1] = -norm * 0.8  # 0.6^2 + 0.8^2 = 1
    u = np.zeros((200, 6))
    u[:, 3] = 2.0
    m = tracking_metrics(T, e, u)
    tail = norm[T >= 1.0]
    assert m.rmse_tail[0] == pytest.approx(math.sqrt(np.mean(tail ** 2)), rel=1e-12)
    assert m.max_error_tail[0] == pytest.approx(0.199, rel=1e-12)
    assert m.iae[0] == pytest.approx(np.sum(norm) * DT, rel=1e-12)
    assert m.itae[0] == pytest.approx(np.sum(T * norm) * DT, rel=1e-12)
    assert m.control_effort[0] == pytest.approx(4.0 * 200 * DT, rel=1e-12)
    assert np.all(m.chattering == 0.0)


def test_tail_start_is_half_the_run_by_default_and_can_be_set():
    mask = tail_mask(T)
    assert T[mask][0] == pytest.approx(1.0)
    assert T[tail_mask(T, 1.5)][0] == pytest.approx(1.5)
    with pytest.raises(ValueError):
        tail_mask(T, 5.0)


def test_chattering_index_of_bang_bang_and_smooth_inputs():
    u = np.zeros((200, 6))
    u[:, 0] = np.where(np.arange(200) % 2 == 0, 1.0, -1.0)  # flips every step: |du| = 2
    u[:, 1] = np.sin(2 * np.pi * T)  # smooth: total variation over [1, 1.99] close to 4 * 0.99
    u[:, 2] = 5.0  # constant
    c = chattering_index(T, u)[0]
    tail = T[T >= 1.0]
    duration = tail[-1] - tail[0]
    assert c[0] == pytest.approx(2.0 * (len(tail) - 1) / duration, rel=1e-12)
    assert c[1] == pytest.approx(np.sum(np.abs(np.diff(np.sin(2 * np.pi * tail)))) / duration, rel=1e-12)
    assert c[1] < 5.0 < c[0]
    assert c[2] == 0.0


def test_metrics_are_batched_over_drones():
    rng = np.random.default_rng(0)
    e = rng.normal(0, 0.01, (200, 3, 6))
    u = rng.normal(0, 1, (200, 3, 6))
    m = tracking_metrics(T, e, u)
    for i in range(3):
        single = tracking_metrics(T, e[:, i], u[:, i])
        assert single.rmse_tail[0] == pytest.approx(m.rmse_tail[i], rel=1e-13)
        assert single.iae[0] == pytest.approx(m.iae[i], rel=1e-13)
        assert np.allclose(single.chattering[0], m.chattering[i], rtol=1e-13, atol=0)


def test_metrics_of_a_run_without_records_are_a_clear_error():
    with pytest.raises(ValueError, match="no records"):
        tracking_metrics(np.zeros(0), np.zeros((0, 6)), np.zeros((0, 6)))
    with pytest.raises(ValueError, match="no records"):
        tail_mask(np.zeros(0))


def test_metrics_refuse_non_finite_records():
    e = np.zeros((200, 6))
    e[5, 0] = np.nan
    with pytest.raises(ValueError):
        tracking_metrics(T, e, np.zeros((200, 6)))


class _Result:
    """A stand-in for SimulationResult with just what run_summary reads."""

    def __init__(self, status, steps):
        self.t = T
        self.error = _errors(np.where(T < 0.3, 1.0, 0.001))[:, None, :]
        self.control = np.zeros((200, 1, 6))
        self.status = np.array([status])
        self.steps = np.array([steps])
        self.dt = DT


def test_run_summary_keys_and_divergence():
    ok = run_summary(_Result("ok", 200))
    assert ok["diverged"] is False and ok["status"] == "ok"
    assert ok["settling_time"] == pytest.approx(0.3)
    assert len(ok["chattering"]) == 6
    for key in ("rmse_tail", "max_error_tail", "iae", "itae", "control_effort"):
        assert isinstance(ok[key], float)
    bad = run_summary(_Result("diverged", 42))
    assert bad["diverged"] is True
    assert bad["settling_time"] is None and bad["chattering"] is None
    assert bad["diverged_at"] == pytest.approx(0.42)
