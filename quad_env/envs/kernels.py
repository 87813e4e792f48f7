"""Compiled reset and step of the tracking environments: one call for a batch of drones.

The data (gymnax style, :mod:`quad_env.envs.core` builds the first, :mod:`quad_env.envs.batch`
allocates the others), all lane-major (:mod:`quad_env.lanes`: column b is drone b):

* :class:`~quad_env.envs.core.EnvConfig`: everything fixed for the environment (read-only);
* :class:`DroneLanes`: the state of every drone between steps;
* :class:`EnvOutputs`: what a call returns (observation, reward, flags, info arrays);
* :class:`EnvScratch`: scratch lanes, overwritten by every call;
* the expert's parameter record, nominal plant and state record (the residual environment).

:func:`env_blocks` runs blocks of drones; in each, drones with ``reset[b]`` start their
episode (the episode's draws are written into the lanes by :meth:`DroneBatch.write_episode`)
and drones with ``active[b]`` take one step; the others are left as they are. Per block:

1. the resets (drone by drone), then, row by row over the drones, the commanded acceleration
   (expert + residual, or the agent's), u through the nominal G^-1 at the measured attitude,
   the action-delay buffer, and, where a disturbance acts, the disturbance of the period (the
   shared table, or the drone's sum of sinusoids);
2. the plant (:func:`quad_env.plant.advance`, lane-wise over the block), the divergence
   check, the safe box, the reward's error terms, and the noisy measurement;
3. the expert's next command on the new measurements (:func:`controllers.kernels.control_lanes`,
   lane-wise; only drones that were reset or stepped keep its result);
4. the observation, the divergence penalty and the flags.

A drone gives bit-identical numbers whichever block, thread or batch size steps it.
"""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

import numba
import numpy as np
from numba.core import types
from numba.experimental import structref
from numba.extending import intrinsic, overload

from controllers.activations import p2_scalar
from controllers.cascade import lag_gain
from controllers.kernels import REF_NEXT, ControlScratch, control_lanes
from controllers.rates import SPEED_TAU, rate_loop_lane
from quad_env._numba_cache import OVERLOAD_OPTIONS, implementation
from quad_env.envs.core import (
    OBS_ATTITUDE,
    OBS_ERROR,
    OBS_EXPERT,
    OBS_PREV_ACTION,
    OBS_RATE,
    OBS_REF_ACCEL,
    OBS_REF_VELOCITY,
    OBS_ROTOR_COMMANDS,
    OBS_ROTOR_SPEEDS,
    OBS_SLIDING,
)
from quad_env.envs.noise import counter_uniform, inverse_normal_cdf
from quad_env.lanes import LARGEST_FLOAT, borrowed, clear_beyond, copy_lane, lane_range, shifted, zero_lanes
from quad_env.model import SINGULAR_TOLERANCE, input_gain_lane
from quad_env.parallel import block_done, claim_block, current_call, next_call
from quad_env.params import PlantParams
from quad_env.plant import LaneDisturbance, RK4Work, advance
from quad_env.rotors import ROTOR_INPUT_NAMES
from quad_env.vecmath import cos_product_lanes

jit = numba.njit(cache=True, nogil=True, error_model="numpy")

#: The row of the rotor plant's command that holds the allocation's saturation flag.
SATURATED = ROTOR_INPUT_NAMES.index("saturated")

# Small per-drone helpers: plain compiled functions, which LLVM inlines into the phases' loops.
# (Inlined by numba, inline="always", they put a reference-count increment and decrement of
# every array they touch into each iteration, and those loops stayed scalar.)
per_drone = jit

SMOOTH_CLIP = 10.0  # |change of commanded acceleration| / smoothness_scale counted up to this
RESYNC_STEPS = 50  # steps between fresh evaluations of the rotated sines of a random disturbance
SAVE_TILT = 1e-3  # the expert saves the state of drones with |tilt| below this (singular G: below 1e-6)


class StepRow(enum.IntEnum):
    """Rows of ``EnvScratch.step_rows`` (:func:`_after_plant`): the six tracking errors (ERROR + j),
    the reward's three sums of squares, the reward, and whether the drone left the safe box (1.0)."""

    ERROR = 0
    POSITION = 6
    ATTITUDE = 7
    VELOCITY = 8
    REWARD = 9
    OUT_OF_BOX = 10


STEP_ROWS = StepRow.OUT_OF_BOX + 1


class DroneLanes(NamedTuple):
    """The state of N drones between calls (lane arrays; K sinusoid terms, D delay steps)."""

    x: np.ndarray           #: (12, N) true state [Gamma_1; Gamma_2]
    meas: np.ndarray        #: (12, N) measured state (true state + sensor noise)
    tilt: np.ndarray        #: (N,) cos(phi) cos(theta) of the measurement
    expert_u: np.ndarray    #: (6, N) the expert's u at the current instant
    expert_acc: np.ndarray  #: (6, N) G(measured) expert_u, the expert's commanded acceleration
    acc_prev: np.ndarray    #: (6, N) previous total commanded acceleration
    action_prev: np.ndarray  #: (6, N) previous (clipped) action
    control_prev: np.ndarray  #: (6, N) the command applied over the previous period (command_variation)
    delay_buffer: np.ndarray  #: (D + 1, 6, N) ring buffer of commands
    plant: PlantParams      #: the episode's plant, one array (N,) per field
    d_offset: np.ndarray    #: (6, N) random disturbance: offset
    d_amplitude: np.ndarray  #: (6, K, N) amplitudes
    d_frequency: np.ndarray  #: (6, K, N) angular frequencies [rad/s]
    d_phase: np.ndarray     #: (6, K, N) phases
    d_onset: np.ndarray     #: (N,) switch-on time (-inf: always on)
    d_shared: np.ndarray    #: (N,) bool: the six channels are equal
    d_rotation: np.ndarray  #: (4, 6, K, N) sin, cos of the phase at the step start; cos, sin of w h / 2
    noise_key: np.ndarray   #: (N,) uint64 counter-based noise key of the episode
    step: np.ndarray        #: (N,) int64 control step k of the episode
    reference: np.ndarray   #: (N,) int64 index of the episode's reference
    status: np.ndarray      #: (N,) int64, non-zero: the last step ended the episode


class EnvOutputs(NamedTuple):
    """What a call writes for every drone it reset or stepped."""

    obs: np.ndarray         #: (N, obs_size) float32 observation
    reward: np.ndarray      #: (N,)
    terminated: np.ndarray  #: (N,) bool
    truncated: np.ndarray   #: (N,) bool
    diverged: np.ndarray    #: (N,) bool
    error: np.ndarray       #: (N, 6) true tracking error after the step (drone-major, as handed out)
    error_norm: np.ndarray  #: (N,) its Euclidean norm
    control: np.ndarray     #: (N, 6) the u applied to the plant
    residual: np.ndarray    #: (N, 6) residual_scale * action (the agent's acceleration)
    expert_control: np.ndarray  #: (N, control size) residual env: the expert's u before the call, after it where reset


class EnvScratch(NamedTuple):
    """Scratch lanes of a call."""

    command: np.ndarray     #: (6, N) the command held over the period
    action_lanes: np.ndarray  #: (6, N) the action in lanes, then the residual (_commands)
    held: np.ndarray        #: (held_size, N) the plant's per-period values (model (5): quad_env.model.HeldRow)
    work: RK4Work
    last: np.ndarray        #: (12, N) the state before the plant step
    disturbance: np.ndarray  #: (substeps, 3, 6, N) delta at the RK4 stage times
    reference: np.ndarray   #: (REF_ROWS, N) the reference rows of each drone's current and next sample
    now: np.ndarray         #: (18, N) the reference at each drone's step after the plant (_after_plant, _observe)
    step_rows: np.ndarray   #: (STEP_ROWS, N) _after_plant's error terms and reward (rows: StepRow)
    obs_rows: np.ndarray    #: (obs_size, N) float32: the observation in lanes, before its transposition
    expert_u: np.ndarray    #: (6, N) the expert's new command
    sliding: np.ndarray     #: (6, N) its sliding variable
    singular: np.ndarray    #: (N,) bool
    terms: ControlScratch
    bad: np.ndarray         #: (N,) bool: diverged, out of the safe box or singular this call
    stepped: np.ndarray     #: (N,) bool: takes a step in this call
    expert_ran: np.ndarray  #: (N,) bool: the expert's command is valid
    effort: np.ndarray      #: (N,) sum of squared actions
    smooth: np.ndarray      #: (N,) sum of squared normalised command changes
    variation: np.ndarray   #: (N,) sum of |normalised change of the applied command| (command_variation)
    predicted: np.ndarray   #: (n_state, N) rotors, delay compensation: the state the expert acts on
    pred_held: np.ndarray   #: the predictor's plant scratch: held values, RK4 work, zero disturbance
    pred_work: RK4Work
    pred_command: np.ndarray
    pred_zero: np.ndarray


class NoExpert(NamedTuple):
    """The expert record of the tracking environment (no expert)."""

    present: bool


@structref.register
class EnvRecordsType(types.StructRef):
    """numba type of :class:`EnvRecords`."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class EnvRecords(structref.StructRefProxy):
    """The records every phase of a step reads and writes, whatever the expert, in one object.

    ``config`` (EnvConfig), ``nominal`` (the expert's nominal plant), ``lanes`` (DroneLanes),
    ``outputs`` (EnvOutputs) and ``scratch`` (EnvScratch). Their numba type depends on the plant
    (model (5) or the rotor plant), not on the expert: the phases that take this object alone
    (the commands on model (5), the delay, the disturbance, the reward terms, the measurement,
    the observation) are compiled once per plant and then loaded from the cache for every expert
    and discretisation; only the expert's own phase and :func:`env_blocks` compile per expert.
    """

    def __new__(cls, config, nominal, lanes, outputs, scratch):
        return structref.StructRefProxy.__new__(cls, config, nominal, lanes, outputs, scratch)


structref.define_proxy(EnvRecords, EnvRecordsType, ["config", "nominal", "lanes", "outputs", "scratch"])


@structref.register
class ExpertRecordsType(types.StructRef):
    """numba type of :class:`ExpertRecords`."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class ExpertRecords(structref.StructRefProxy):
    """The expert's records: its parameter record (``expert``; :class:`NoExpert` for the tracking
    environment), its state (``expert_state``, every drone) and the saved state
    (``expert_saved``, one block wide)."""

    def __new__(cls, expert, expert_state, expert_saved):
        return structref.StructRefProxy.__new__(cls, expert, expert_state, expert_saved)


structref.define_proxy(ExpertRecords, ExpertRecordsType, ["expert", "expert_state", "expert_saved"])


@structref.register
class EnvDataType(types.StructRef):
    """numba type of :class:`EnvData`."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class EnvData(structref.StructRefProxy):
    """Everything the kernels of one environment read and write, in one object:
    ``records`` (:class:`EnvRecords`) and ``experts`` (:class:`ExpertRecords`).

    The records are built once per environment; passing them as one object costs the compiled
    call about a microsecond instead of the tens it costs to hand numba each record (a single
    environment steps one drone, so that cost would dominate its step). They are two objects
    within it so that the phases that do not use the expert take an object whose type does not
    depend on the expert (:class:`EnvRecords`).
    """

    def __new__(cls, records, experts):
        return structref.StructRefProxy.__new__(cls, records, experts)


structref.define_proxy(EnvData, EnvDataType, ["records", "experts"])


@numba.njit(cache=True)
def make_env_records(config, nominal, lanes, outputs, scratch):
    """The :class:`EnvRecords` of these records (built in compiled code, so that numba types it once)."""
    return EnvRecords(borrowed(config), borrowed(nominal), borrowed(lanes), borrowed(outputs), borrowed(scratch))


@numba.njit(cache=True)
def make_expert_records(expert, expert_state, expert_saved):
    """The :class:`ExpertRecords` of these records."""
    return ExpertRecords(borrowed(expert), borrowed(expert_state), borrowed(expert_saved))


@numba.njit(cache=True)
def make_env_data(records, experts):
    """The :class:`EnvData` of an :class:`EnvRecords` and an :class:`ExpertRecords`."""
    return EnvData(records, experts)


@numba.njit(cache=True)
def set_outputs(records, outputs):
    """Point ``records`` (:class:`EnvRecords`) at the arrays of ``outputs`` (:class:`EnvOutputs`; the
    caller keeps them alive: :meth:`~quad_env.envs.batch.DroneBatch.renew_outputs`)."""
    records.outputs = borrowed(outputs)


@numba.njit(cache=True)
def copy_finite(source, target):
    """``target[:] = source`` (C-contiguous arrays of one size; float32 or float64 into
    float64) in one pass; whether every entry is finite. The vector env's check of its actions:
    NumPy's cast, then its sum, took two passes."""
    s, t = source.reshape(-1), target.reshape(-1)
    bad = 0
    for i in range(s.shape[0]):
        v = np.float64(s[i])
        t[i] = v
        bad |= np.int64(not (abs(v) <= LARGEST_FLOAT))  # (an integer "or": the loop vectorises)
    return bad == 0


# --------------------------------------------------------------------------------------
# Per-drone pieces
# --------------------------------------------------------------------------------------
@per_drone
def _clip(v, c):
    """v clipped to [-c, c]; 0 for NaN (NaN never reaches an observation). Selects, not
    branches: the observation's 45 entries per drone took a branch each."""
    r = v if v == v else 0.0
    r = c if r > c else r
    return -c if r < -c else r


@per_drone
def _stepped(reset, active, b):
    """Drone b takes a step in this call (it is active and not being reset)."""
    return active[b] and not reset[b]


@per_drone
def _all_stepped(reset, active, lo, hi):
    """Every drone of lo..hi takes a step in this call (:func:`_stepped`)."""
    for b in range(lo, hi):
        if not _stepped(reset, active, b):
            return False
    return True


@jit
def _measure(data, select, lo, hi):
    """meas = x + std * n(key, k) with k each drone's current step (counter-based normals,
    :mod:`quad_env.envs.noise`), or meas = x; then tilt = cos(phi) cos(theta) of it. For the
    drones with ``select[b]``."""
    cfg, lanes = data.config, data.lanes
    if cfg.noise_on:
        for j in range(12):
            std = cfg.noise_std[j]
            for b in range(*lane_range(lo, hi)):
                if select[b]:
                    counter = np.uint64(lanes.step[b]) * np.uint64(12) + np.uint64(j)
                    lanes.meas[j, b] = lanes.x[j, b] + std * inverse_normal_cdf(
                        counter_uniform(lanes.noise_key[b], counter))
    first_exact = 12 if cfg.noise_on else 0  # the rotor plant's speeds: measured without noise
    for j in range(first_exact, lanes.x.shape[0]):
        for b in range(*lane_range(lo, hi)):
            if select[b]:
                lanes.meas[j, b] = lanes.x[j, b]
    # tilt of every drone of the block in one vectorised pass (the values of cos_product), into
    # a row of the integrator's scratch, free outside the plant step; kept for the selected
    tilt = data.scratch.work.stage[0]
    cos_product_lanes(lanes.meas[3], lanes.meas[4], tilt, lo, hi)
    for b in range(*lane_range(lo, hi)):
        if select[b]:
            lanes.tilt[b] = tilt[b]


@per_drone
def _common_step(step, select, lo, hi):
    """The step k that every selected drone of lo..hi is at, or -1 (none selected, or they differ)."""
    k = -1
    for b in range(lo, hi):
        if select[b]:
            if k < 0:
                k = step[b]
            elif step[b] != k:
                return -1
    return k


@jit
def _disturbances(data, select, lo, hi):
    """delta at t_k + q h + {0, h/2, h} (k each drone's step) into scr.disturbance: the shared
    table, or each drone's sum of sinusoids ``offset + sum_m a_m sin(w_m t + phi_m)``, zero
    before its onset, for the drones with ``select[b]``.

    The sines are carried from stage to stage by rotation: ``d_rotation[0]``, ``[1]`` hold sin and
    cos of ``w_m t + phi_m`` at the current step's start, ``[2]``, ``[3]`` the cos and sin of
    ``w_m h / 2``; every :data:`RESYNC_STEPS` steps (and at k = 0) they are evaluated afresh,
    so rounding never accumulates over more than that. (A drone whose six channels are
    equal has six equal rows, so every channel is computed alike.)
    """
    cfg, lanes, scr = data.config, data.lanes, data.scratch
    d = scr.disturbance
    n_sub = d.shape[0]
    if not cfg.random_disturbance:
        k = _common_step(lanes.step, select, lo, hi)
        if k >= 0:  # every selected drone at the same step (episodes started together): one row for all
            for q in range(n_sub):
                for st in range(3):
                    for j in range(6):
                        value = cfg.dist_table[k, q, st, j]
                        for b in range(*lane_range(lo, hi)):
                            if select[b]:
                                d[q, st, j, b] = value
            return
        for q in range(n_sub):
            for st in range(3):
                for j in range(6):
                    for b in range(*lane_range(lo, hi)):
                        if select[b]:
                            d[q, st, j, b] = cfg.dist_table[lanes.step[b], q, st, j]
        return
    dt = cfg.dt
    h = cfg.h
    rot = lanes.d_rotation
    n_terms = lanes.d_amplitude.shape[1]
    for j in range(6):
        for m in range(n_terms):
            for b in range(*lane_range(lo, hi)):
                k = lanes.step[b]
                if select[b] and k % RESYNC_STEPS == 0:
                    theta = lanes.d_frequency[j, m, b] * (k * dt) + lanes.d_phase[j, m, b]
                    rot[0, j, m, b] = math.sin(theta)
                    rot[1, j, m, b] = math.cos(theta)
    for q in range(n_sub):
        for st in range(3):
            if st > 0:
                for j in range(6):
                    for m in range(n_terms):
                        for b in range(*lane_range(lo, hi)):
                            if select[b]:
                                sn = rot[0, j, m, b]
                                cn = rot[1, j, m, b]
                                cw = rot[2, j, m, b]
                                sw = rot[3, j, m, b]
                                rot[0, j, m, b] = sn * cw + cn * sw
                                rot[1, j, m, b] = cn * cw - sn * sw
            for j in range(6):
                for b in range(*lane_range(lo, hi)):
                    if select[b]:
                        t = lanes.step[b] * dt + (q + 0.5 * st) * h
                        acc = lanes.d_offset[j, b]
                        for m in range(n_terms):
                            acc += lanes.d_amplitude[j, m, b] * rot[0, j, m, b]
                        d[q, st, j, b] = acc if t >= lanes.d_onset[b] else 0.0


@per_drone
def _reset_lane(cfg, lanes, out, b):
    """Start drone b's episode (its initial state, plant, disturbance and key already written)."""
    lanes.step[b] = 0
    lanes.status[b] = 0
    for j in range(6):
        lanes.acc_prev[j, b] = 0.0
        lanes.action_prev[j, b] = 0.0
        lanes.control_prev[j, b] = 0.0
        lanes.expert_u[j, b] = 0.0
        lanes.expert_acc[j, b] = 0.0
        out.control[b, j] = 0.0
        out.residual[b, j] = 0.0
    for r in range(lanes.delay_buffer.shape[0]):
        for j in range(6):
            lanes.delay_buffer[r, j, b] = 0.0
    r = lanes.reference[b]
    for j in range(6):
        out.error[b, j] = lanes.x[j, b] - cfg.ref_tables[r, 0, j]
    out.reward[b] = 0.0


@per_drone
def _count_action(lanes, scr, j, b, a, acmd, smoothness):
    """The reward's effort and smoothness terms of channel j of drone b (action a, commanded
    acceleration or normalised command acmd), and the previous-action bookkeeping."""
    if lanes.step[b] > 0:
        dsm = _clip((acmd - lanes.acc_prev[j, b]) / smoothness, SMOOTH_CLIP)
        scr.smooth[b] += dsm * dsm
    scr.effort[b] += a * a
    lanes.acc_prev[j, b] = acmd
    lanes.action_prev[j, b] = a


@per_drone
def _filtered(cfg, lanes, j, b, a):
    """The residual env's ``residual_filter``: the action a of channel j through the first-order
    low-pass ``beta a_prev + (1 - beta) a`` (a_prev, the filter's state, is the observed previous
    action; 0 at the episode's start). a itself when beta = 0."""
    beta = cfg.residual_filter
    if beta == 0.0:
        return a
    return beta * lanes.action_prev[j, b] + (1.0 - beta) * a


@jit
def _commands(data, action, reset, active, lo, hi):
    """Phase 1 of the stepped drones: commanded acceleration (expert + residual, or the agent's),
    u through the nominal G^-1 at the measured attitude, and the action-delay buffer.

    Channel by channel over the drones: the action (N, 6) is first copied into lanes, and the
    residual goes back into the drone-major ``out.residual`` at the end. Every drone's values
    are computed, in loops of few arrays each; the stepped drones' reward terms and
    previous-action state are stored (:func:`_count_action`, its parts in loops of their own
    where the whole block steps). The loops write out :func:`_filtered` and :func:`_count_action`
    (the rotor plant's commands call them) and test the block with :func:`_all_stepped`. In
    alternating phase profiles (scripts/env_cost.py's clock, 2026-12-23) one loop calling
    :func:`_count_action` made the phase 20-30 ns per drone-step slower, and calling
    :func:`_filtered` while testing ``scr.stepped`` with :func:`_all_true` (set at the block's
    start) 4-10 ns slower; calling :func:`_filtered` alone could not be told apart.
    """
    cfg, pn, lanes, out, scr = data.config, data.nominal, data.lanes, data.outputs, data.scratch
    for b in range(*lane_range(lo, hi)):
        if _stepped(reset, active, b):
            scr.bad[b] = lanes.status[b] != 0 or abs(lanes.tilt[b]) < SINGULAR_TOLERANCE
            scr.effort[b] = 0.0
            scr.smooth[b] = 0.0
    act = scr.action_lanes
    for b in range(*lane_range(lo, hi)):
        for j in range(6):
            act[j, b] = action[b, j]
    m = pn.mass
    every = _all_stepped(reset, active, lo, hi)  # (the common case: no test per drone)
    beta = cfg.residual_filter
    # rows of the integrator's scratch, free before the plant step: the clipped and filtered
    # action and the commanded acceleration of a channel
    clipped, commanded = scr.work.stage[0], scr.work.stage[1]
    for j in range(6):
        # G of the nominal model: 1/m, 1/m, tilt/m, 1/J_x, 1/J_y, 1/J_z (1 where G is singular)
        gain = 1.0 / m if j < 3 else 1.0 / (pn.inertia_x if j == 3 else (pn.inertia_y if j == 4 else pn.inertia_z))
        scale = cfg.action_scale[j]
        offset = cfg.action_offset[j]
        smoothness = cfg.smoothness_scale[j]
        # every drone's values, in loops of few arrays each, which vectorise (with all of it in
        # one loop LLVM needed more run-time overlap checks than it makes, and the loop ran one
        # drone at a time); the rows of the drones that do not step are not used (act and
        # scr.command: env_blocks zeroes their command), their state is left alone below
        for b in range(*lane_range(lo, hi)):
            a = min(max(act[j, b], -1.0), 1.0)
            clipped[b] = a if beta == 0.0 else beta * lanes.action_prev[j, b] + (1.0 - beta) * a  # (_filtered)
        for b in range(*lane_range(lo, hi)):
            act[j, b] = scale * clipped[b]  # the residual, for out.residual below
        for b in range(*lane_range(lo, hi)):
            t_meas = lanes.tilt[b]
            gj = 1.0 if abs(t_meas) < SINGULAR_TOLERANCE else (t_meas / m if j == 2 else gain)
            scr.command[j, b] = (lanes.expert_u[j, b] + act[j, b] / gj if cfg.residual
                                 else (offset + act[j, b]) / gj)
        for b in range(*lane_range(lo, hi)):
            commanded[b] = lanes.expert_acc[j, b] + act[j, b] if cfg.residual else offset + act[j, b]
        # the reward's action terms and the previous-action state of the stepped drones (_count_action)
        if every:
            for b in range(*lane_range(lo, hi)):
                dsm = _clip((commanded[b] - lanes.acc_prev[j, b]) / smoothness, SMOOTH_CLIP)
                scr.smooth[b] += dsm * dsm if lanes.step[b] > 0 else 0.0
            for b in range(*lane_range(lo, hi)):
                scr.effort[b] += clipped[b] * clipped[b]
            for b in range(*lane_range(lo, hi)):
                lanes.acc_prev[j, b] = commanded[b]
            for b in range(*lane_range(lo, hi)):
                lanes.action_prev[j, b] = clipped[b]
        else:
            for b in range(*lane_range(lo, hi)):
                if _stepped(reset, active, b):
                    _count_action(lanes, scr, j, b, clipped[b], commanded[b], smoothness)
    for b in range(*lane_range(lo, hi)):
        if _stepped(reset, active, b):
            for j in range(6):
                out.residual[b, j] = act[j, b]


@jit
def _rotor_commands(data, action, reset, active, lo, hi):
    """Phase 1 on the rotor plant: the tracking env's rotor commands ``offset + scale a``
    (the plant clips them to [0, w_max]), or the residual env's residual virtual accelerations
    ``residual_scale a`` (into ``out.residual``; :func:`_rotor_expert_commands` then runs the
    expert with them). The smoothness term counts the change of the normalised rotor command
    (tracking) or of the total virtual acceleration, expert plus residual (residual env)."""
    cfg, lanes, out, scr = data.config, data.lanes, data.outputs, data.scratch
    for b in range(*lane_range(lo, hi)):
        if _stepped(reset, active, b):
            scr.bad[b] = lanes.status[b] != 0
            scr.effort[b] = 0.0
            scr.smooth[b] = 0.0
    for j in range(cfg.action_scale.shape[0]):
        scale = cfg.action_scale[j]
        offset = cfg.action_offset[j] if not cfg.residual else 0.0
        smoothness = cfg.smoothness_scale[j]
        for b in range(*lane_range(lo, hi)):
            if not _stepped(reset, active, b):
                continue
            a = _filtered(cfg, lanes, j, b, min(max(action[b, j], -1.0), 1.0))
            res = scale * a
            if cfg.residual:
                acmd = lanes.expert_acc[j, b] + res
                out.residual[b, j] = res
            else:
                acmd = a
                out.residual[b, j] = 0.0
                scr.command[j, b] = offset + res
            _count_action(lanes, scr, j, b, a, acmd, smoothness)
    if not cfg.residual:
        for j in range(cfg.action_scale.shape[0], 6):
            for b in range(*lane_range(lo, hi)):
                if _stepped(reset, active, b):
                    scr.command[j, b] = 0.0


@jit
def _rate_loop(data, reset, active, lo, hi):
    """The tracking env's ``action_type="thrust-rates"`` on the rotor plant: the command of the
    period, collective thrust and body rates (after the action delay), through the flight
    controller's rate loop and allocation on the measurement of t_k
    (:func:`controllers.rates.rate_loop_lane`, the nominal vehicle), into the four rotor
    commands and the saturation flag; ``out.control`` gets the rotor commands."""
    cfg, lanes, out, scr = data.config, data.lanes, data.outputs, data.scratch
    kappa = lag_gain(data.nominal, SPEED_TAU, cfg.dt)
    for b in range(lo, hi):
        if _stepped(reset, active, b):
            rate_loop_lane(data.nominal, cfg.rate_gain, kappa, lanes.meas, b, scr.command[0, b], scr.command[1, b],
                           scr.command[2, b], scr.command[3, b], scr.command)
            for j in range(4):
                out.control[b, j] = scr.command[j, b]


@jit
def _delay_and_apply(data, reset, active, lo, hi):
    """The action-delay ring buffer of D + 1 commands (the first command is held until k = D),
    then ``out.control``: the command applied to the plant."""
    cfg, lanes, out, scr = data.config, data.lanes, data.outputs, data.scratch
    delay = cfg.delay
    if delay > 0:
        for j in range(6):
            for b in range(*lane_range(lo, hi)):
                if _stepped(reset, active, b):
                    lanes.delay_buffer[lanes.step[b] % (delay + 1), j, b] = scr.command[j, b]
        for j in range(6):
            for b in range(*lane_range(lo, hi)):
                if _stepped(reset, active, b):
                    k = lanes.step[b]
                    scr.command[j, b] = lanes.delay_buffer[(k - delay) % (delay + 1) if k >= delay else 0, j, b]
    for b in range(*lane_range(lo, hi)):  # (drone by drone: each drone's row of out.control is contiguous)
        if _stepped(reset, active, b):
            for j in range(6):
                out.control[b, j] = scr.command[j, b]


@jit
def _command_variation(data, lo, hi):
    """The reward's ``command_variation`` term of the stepped drones: the L1 change of the command
    applied to the plant (``out.control``, after the delay and the rate loop) since the previous
    period, channel j divided by ``cfg.control_scale[j]`` and clipped at SMOOTH_CLIP, summed over
    the channels into ``scr.variation`` (0 on an episode's first step); the applied command is
    kept in ``lanes.control_prev``. Skipped when the term's weight is 0 (``scr.variation`` is
    then not read)."""
    cfg, lanes, out, scr = data.config, data.lanes, data.outputs, data.scratch
    if cfg.reward.command_variation == 0.0:
        return
    for b in range(*lane_range(lo, hi)):
        if not scr.stepped[b]:
            continue
        total = 0.0
        for j in range(cfg.control_scale.shape[0]):
            u = out.control[b, j]
            if lanes.step[b] > 0:
                total += _clip(abs(u - lanes.control_prev[j, b]) / cfg.control_scale[j], SMOOTH_CLIP)
            lanes.control_prev[j, b] = u
        scr.variation[b] = total


@jit
def _after_plant(data, reset, active, lo, hi):
    """Phase 2 of the stepped drones, after the plant: divergence (back to the last state),
    the step count, the safe box, the reward's error terms and the reward (the measurement
    follows, :func:`_measure`). The reference at the new step goes into ``scr.now``, which
    :func:`_observe` reads too."""
    cfg, lanes, out, scr = data.config, data.lanes, data.outputs, data.scratch
    w = cfg.reward
    n_act = float(cfg.action_scale.shape[0])
    # whether each drone's new state is within the divergence limit, row by row (loops over
    # drones that vectorise), into a row of the integrator's scratch, free after the plant step
    within = scr.work.stage[0]
    for b in range(*lane_range(lo, hi)):
        within[b] = 1.0
    clear_beyond(within, lanes.x, cfg.divergence_limit, lo, hi)  # (NaN too)
    for b in range(*lane_range(lo, hi)):
        if not _stepped(reset, active, b):
            continue
        if within[b] == 0.0:
            scr.bad[b] = True
            for j in range(lanes.x.shape[0]):
                lanes.x[j, b] = scr.last[j, b]
        lanes.step[b] += 1
    _gather_reference(data, scr.now, lo, hi, 0, False)
    # the error terms and the reward of every drone of the block, row by row, into step_rows;
    # then kept for the stepped drones only. Each loop writes one row: with more, LLVM needs
    # more run-time overlap checks than it makes, and the loop stays scalar.
    now, rows, r = scr.now, scr.step_rows, StepRow
    for row in (r.POSITION, r.ATTITUDE, r.VELOCITY, r.OUT_OF_BOX):
        for b in range(*lane_range(lo, hi)):
            rows[row, b] = 0.0
    for j in range(6):
        lim = cfg.position_limit if j < 3 else cfg.attitude_limit
        vlim = cfg.speed_limit if j < 3 else cfg.rate_limit
        tracked = cfg.tracked[j]  # 0 for phi, theta on the rotor plant (their reference rows are 0)
        error, squares = rows[r.ERROR + j], rows[r.POSITION if j < 3 else r.ATTITUDE]
        out_of_box, velocity = rows[r.OUT_OF_BOX], rows[r.VELOCITY]
        for b in range(*lane_range(lo, hi)):
            inside = abs(lanes.x[j, b] - now[j, b]) <= lim and abs(lanes.x[6 + j, b]) <= vlim
            out_of_box[b] = out_of_box[b] if inside else 1.0
        for b in range(*lane_range(lo, hi)):
            error[b] = (lanes.x[j, b] - now[j, b]) * tracked
        for b in range(*lane_range(lo, hi)):
            ec = _clip(error[b], lim)
            squares[b] += ec * ec
        for b in range(*lane_range(lo, hi)):
            dc = _clip((lanes.x[6 + j, b] - now[6 + j, b]) * tracked, 2.0 * vlim)
            velocity[b] += dc * dc
    for b in range(*lane_range(lo, hi)):
        rows[r.REWARD, b] = (w.alive - w.position * math.sqrt(rows[r.POSITION, b])
                                - w.attitude * math.sqrt(rows[r.ATTITUDE, b])
                                - w.velocity * math.sqrt(rows[r.VELOCITY, b]) - w.effort * scr.effort[b] / n_act
                                - w.smoothness * scr.smooth[b] / n_act)
    if w.command_variation != 0.0:
        n_control = float(cfg.control_scale.shape[0])
        for b in range(*lane_range(lo, hi)):
            rows[r.REWARD, b] -= w.command_variation * scr.variation[b] / n_control
    if cfg.rotors and w.saturation != 0.0:  # the applied command's saturation flag (quad_env.rotors.allocate_lane)
        saturated = scr.command[SATURATED]
        for b in range(*lane_range(lo, hi)):
            rows[r.REWARD, b] -= w.saturation * saturated[b]
    for b in range(*lane_range(lo, hi)):
        if not _stepped(reset, active, b):
            continue
        if rows[r.OUT_OF_BOX, b] != 0.0:
            scr.bad[b] = True
        for j in range(6):
            out.error[b, j] = rows[r.ERROR + j, b]
        out.reward[b] = rows[r.REWARD, b]


@jit
def _observe(data, reset, active, lo, hi):
    """Phase 4: the observation rows (layout OBS_* of quad_env.envs.core), clipped, the divergence
    penalty and the flags of the reset and stepped drones. The sliding variable of an ARPTNSMC
    expert is the s of (15) it just computed and is reused.

    The observation is computed row by row into ``scr.obs_rows`` (loops over drones, which
    vectorise; the reference rows from ``scr.now``, :func:`_after_plant`), then written drone by
    drone into ``out.obs`` (N, size), whose rows are drones."""
    cfg, lanes, out, scr = data.config, data.lanes, data.outputs, data.scratch
    clip = cfg.obs_clip
    obs, rows, now = out.obs, scr.obs_rows, scr.now
    for j in range(6):
        for b in range(*lane_range(lo, hi)):
            rows[OBS_ERROR + j, b] = _clip(lanes.meas[j, b] - now[j, b], clip)
            rows[OBS_RATE + j, b] = _clip(lanes.meas[6 + j, b] - now[6 + j, b], clip)
    if cfg.residual and cfg.reuse_sliding and _all_true(scr.expert_ran, lo, hi):
        for j in range(6):
            for b in range(*lane_range(lo, hi)):
                rows[OBS_SLIDING + j, b] = _clip(scr.sliding[j, b], clip)
    else:
        reuse = cfg.residual and cfg.reuse_sliding
        for j in range(6):
            for b in range(*lane_range(lo, hi)):
                if reuse and scr.expert_ran[b]:
                    s = scr.sliding[j, b]
                else:
                    e = lanes.meas[j, b] - now[j, b]
                    s = (lanes.meas[6 + j, b] - now[6 + j, b]) + p2_scalar(e, cfg.surface)
                rows[OBS_SLIDING + j, b] = _clip(s, clip)
    for j in range(3):
        for b in range(*lane_range(lo, hi)):
            rows[OBS_ATTITUDE + j, b] = _clip(lanes.meas[3 + j, b], clip)
    for j in range(6):
        for b in range(*lane_range(lo, hi)):
            rows[OBS_REF_VELOCITY + j, b] = _clip(now[6 + j, b], clip)
    for j in range(6):
        for b in range(*lane_range(lo, hi)):
            rows[OBS_REF_ACCEL + j, b] = _clip(now[12 + j, b] / cfg.ref_accel_scale, clip)
    for j in range(6):
        for b in range(*lane_range(lo, hi)):
            rows[OBS_PREV_ACTION + j, b] = lanes.action_prev[j, b]
    if cfg.residual:
        for j in range(6):
            offset, scale = cfg.expert_obs_offset[j], cfg.expert_obs_scale[j]
            for b in range(*lane_range(lo, hi)):
                rows[OBS_EXPERT + j, b] = _clip((lanes.expert_acc[j, b] - offset) / scale, clip)
    size = obs.shape[1]
    if cfg.rotors:  # the measured rotor speeds, w_i / w_hover - 1, after the other entries
        first = size - OBS_ROTOR_SPEEDS - (OBS_ROTOR_COMMANDS if cfg.observe_commands else 0)
        inv_hover = 1.0 / cfg.rotor_hover
        for j in range(4):
            for b in range(*lane_range(lo, hi)):
                rows[first + j, b] = _clip(lanes.meas[12 + j, b] * inv_hover - 1.0, clip)
        if cfg.observe_commands:  # then the rotor commands applied in the period just flown (0 at a reset)
            for j in range(4):
                for b in range(*lane_range(lo, hi)):
                    applied = out.control[b, j] * inv_hover - 1.0 if _stepped(reset, active, b) else 0.0
                    rows[first + 4 + j, b] = _clip(applied, clip)
    # drone by drone: each drone's row of obs is written contiguously, then its flags
    for b in range(*lane_range(lo, hi)):
        if not (reset[b] or active[b]):
            continue
        for c in range(size):
            obs[b, c] = rows[c, b]
        norm = 0.0
        for j in range(6):
            norm += out.error[b, j] * out.error[b, j]
        out.error_norm[b] = math.sqrt(norm)
        bad = scr.bad[b]
        if bad:
            out.reward[b] -= cfg.reward.divergence
        lanes.status[b] = 1 if bad else 0
        out.terminated[b] = bad
        out.diverged[b] = bad
        out.truncated[b] = (not bad) and lanes.step[b] >= cfg.horizon


@per_drone
def _expert_control(lanes, out, reset, only_reset, lo, hi):
    """out.expert_control of the drones lo..hi (those with ``reset[b]`` if ``only_reset``): the
    expert's u in lanes.expert_u, drone by drone."""
    for b in range(*lane_range(lo, hi)):
        if only_reset and not reset[b]:
            continue
        for j in range(out.expert_control.shape[1]):
            out.expert_control[b, j] = lanes.expert_u[j, b]


@per_drone
def _all_true(flags, lo, hi):
    """Every flag of lo..hi is set."""
    for b in range(lo, hi):
        if not flags[b]:
            return False
    return True


# --------------------------------------------------------------------------------------
# The expert (residual environment)
# --------------------------------------------------------------------------------------
@jit
def _expert_lanes(data, experts, reset, active, lo, hi):
    """The expert's command on the new measurements of the reset and stepped drones.

    Its state is saved first and put back where its result is not used: drones left as
    they are, drones that went bad earlier in the step (their command and acceleration are
    kept) and drones where G is singular at the measurement (their command is zeroed).
    """
    cp, pn, cfg, lanes, scr = experts.expert, data.nominal, data.config, data.lanes, data.scratch
    est, est_saved = experts.expert_state, experts.expert_saved
    _fill_reference(data, lo, hi)
    # the state of the drones whose result may go unused is saved (a copy of every drone's
    # state, each step, cost a tenth of the phase); G is singular where |tilt| < SINGULAR_TOLERANCE
    # (control_lanes computes the same tilt from the same measurement), far inside SAVE_TILT
    for b in range(*lane_range(lo, hi)):
        if reset[b]:
            zero_lanes(est, b, b + 1)
        if not (reset[b] or active[b]) or scr.bad[b] or not (abs(lanes.tilt[b]) >= SAVE_TILT):
            copy_lane(est_saved, est, b)
    control_lanes(cp, pn, lanes.meas, scr.reference, est, cfg.dt, scr.expert_u, scr.sliding, scr.singular,
                  scr.terms, lo, hi)
    # whether each drone's command and sliding variable are finite (a law that overflowed, far
    # from the reference: treated as a singular G), row by row into the integrator's scratch
    finite = scr.work.stage[0]
    for b in range(*lane_range(lo, hi)):
        finite[b] = 1.0
    clear_beyond(finite, scr.expert_u, LARGEST_FLOAT, lo, hi)
    clear_beyond(finite, scr.sliding, LARGEST_FLOAT, lo, hi)
    for b in range(lo, hi):  # the (rare) drones whose result is not used
        if not (reset[b] or active[b]) or scr.bad[b]:
            copy_lane(est, est_saved, b)
        elif scr.singular[b] or finite[b] == 0.0:
            if scr.singular[b]:  # (saved above; an overflowed law's state is zeroed at the reset that follows)
                copy_lane(est, est_saved, b)
            scr.bad[b] = True
            for j in range(6):
                lanes.expert_u[j, b] = 0.0
                lanes.expert_acc[j, b] = 0.0
        else:
            scr.expert_ran[b] = True
    for j in range(6):  # and the others, row by row
        for b in range(*lane_range(lo, hi)):
            if scr.expert_ran[b]:
                u = scr.expert_u[j, b]
                lanes.expert_u[j, b] = u
                lanes.expert_acc[j, b] = u * input_gain_lane(pn, b, lanes.tilt[b])[j]


@per_drone
def _same_sample(lanes, lo, hi):
    """Every drone of lo..hi is at the same step of the same reference."""
    k, r = lanes.step[lo], lanes.reference[lo]
    for b in range(lo, hi):
        if lanes.step[b] != k or lanes.reference[b] != r:
            return False
    return True


@jit
def _fill_reference(data, lo, hi, ahead=0):
    """scr.reference of every drone: its reference at step k + ``ahead`` (k its current step;
    k itself while k < ``ahead``, where the delay compensation of :func:`_expert_input` does not
    predict) and the next-sample rows one step later (both clipped to the table)."""
    _gather_reference(data, data.scratch.reference, lo, hi, ahead, True)


@jit
def _gather_reference(data, ref, lo, hi, ahead, with_next):
    """The 18 reference rows of every drone of lo..hi at step k + ``ahead`` (:func:`_fill_reference`)
    into ``ref``, and with ``with_next`` the 12 rows of the next sample after them (REF_NEXT)."""
    cfg, lanes = data.config, data.lanes
    last = cfg.ref_tables.shape[1] - 1
    # drone by drone: each drone's two table rows are read contiguously and its indices
    # computed once (row by row, the gather recomputed them for each of the 30 rows)
    if lo < hi and _same_sample(lanes, lo, hi):  # (episodes started together on one reference)
        k = lanes.step[lo]
        k_now = min(k + ahead if k >= ahead else k, last)
        k_next = min(k_now + 1, last)
        r = lanes.reference[lo]
        for j in range(18):
            value = cfg.ref_tables[r, k_now, j]
            for b in range(*lane_range(lo, hi)):
                ref[j, b] = value
        if with_next:
            for j in range(12):
                value = cfg.ref_tables[r, k_next, j]
                for b in range(*lane_range(lo, hi)):
                    ref[REF_NEXT + j, b] = value
        return
    for b in range(*lane_range(lo, hi)):
        k = lanes.step[b]
        k_now = min(k + ahead if k >= ahead else k, last)
        k_next = min(k_now + 1, last)  # (at the truncation step the command is never applied)
        r = lanes.reference[b]
        for j in range(18):
            ref[j, b] = cfg.ref_tables[r, k_now, j]
        if with_next:
            for j in range(12):
                ref[REF_NEXT + j, b] = cfg.ref_tables[r, k_next, j]


@jit
def _expert_input(data, lo, hi):
    """The state the rotor expert acts on, and the reference rows it tracks (into scr.reference).

    Without ``delay_compensation``: the measurement and the reference at t_k. With it (and an
    action delay D > 0): the command computed now reaches the plant at t_{k+D}, so the expert
    acts on the state predicted there, by integrating its nominal rotor model (``pn``: the
    nominal body, the fastest tau_m, no disturbance) from the measurement over the D periods
    with the commands already in flight (the delay buffer), and tracks the reference at k + D:
    a Smith predictor. In the first D steps, whose commands are not all known yet, it acts on
    the measurement. Returns the state lanes to use.
    """
    pn, cfg, lanes, scr = data.nominal, data.config, data.lanes, data.scratch
    delay = cfg.delay
    if not cfg.predict or delay == 0:
        _fill_reference(data, lo, hi)
        return lanes.meas
    _fill_reference(data, lo, hi, delay)
    X = scr.predicted
    for j in range(X.shape[0]):
        for b in range(lo, hi):
            X[j, b] = lanes.meas[j, b]
    for i in range(delay):
        for j in range(6):
            for b in range(lo, hi):
                k = lanes.step[b]
                # the command applied over [t_{k+i}, t_{k+i+1}] was issued at step k + i - D
                scr.pred_command[j, b] = lanes.delay_buffer[(k + i - delay) % (delay + 1), j, b] if k >= delay else 0.0
        advance(pn, X, scr.pred_command, scr.pred_held, LaneDisturbance(scr.pred_zero), cfg.n_sub, cfg.h,
                scr.pred_work, lo, hi)
    for j in range(X.shape[0]):
        for b in range(lo, hi):
            if lanes.step[b] < delay:  # not all commands in flight are known: no prediction
                X[j, b] = lanes.meas[j, b]
    return X


@jit
def _rotor_expert_observe(data, experts, reset, active, lo, hi):
    """Phase 3 on the rotor plant: the expert's virtual accelerations at the new measurement
    without a residual (``est.virtual``, :data:`controllers.cascade.RESIDUAL_DOC`), for the
    observation. A dry run: the expert's state is put back afterwards, and phase 1 of the
    next step runs it for real, with the residual."""
    cp, pn, cfg, lanes, scr = experts.expert, data.nominal, data.config, data.lanes, data.scratch
    est, est_saved = experts.expert_state, experts.expert_saved
    X = _expert_input(data, lo, hi)
    for b in range(lo, hi):
        if reset[b]:
            zero_lanes(est, b, b + 1)
        copy_lane(est_saved, est, b)
        for j in range(6):
            est.residual[j, b] = 0.0
    control_lanes(cp, pn.body, X, scr.reference, est, cfg.dt, scr.expert_u, scr.sliding, scr.singular,
                  scr.terms, lo, hi)
    for b in range(lo, hi):
        if (reset[b] or active[b]) and not scr.bad[b]:
            if scr.singular[b]:
                scr.bad[b] = True
            else:
                scr.expert_ran[b] = True
                for j in range(6):
                    lanes.expert_acc[j, b] = est.virtual[j, b]
                    lanes.expert_u[j, b] = scr.expert_u[j, b] if j < 4 else 0.0
        copy_lane(est, est_saved, b)


@jit
def _rotor_expert_commands(data, experts, reset, active, lo, hi):
    """Phase 1 of the residual env on the rotor plant, after the residual of the action
    (:func:`_rotor_commands`, into ``out.residual``): the expert at the measurement of t_k with
    that residual added to its virtual accelerations; its rotor commands (and saturation flag)
    are the command of the period. Drones that do not step keep their state. (With
    ``delay_compensation`` it acts on the predicted state, :func:`_expert_input`.)"""
    cp, pn, cfg, out, scr = experts.expert, data.nominal, data.config, data.outputs, data.scratch
    est, est_saved = experts.expert_state, experts.expert_saved
    X = _expert_input(data, lo, hi)
    for b in range(lo, hi):
        copy_lane(est_saved, est, b)
        stepped = _stepped(reset, active, b)
        for j in range(6):
            est.residual[j, b] = out.residual[b, j] if stepped else 0.0
    control_lanes(cp, pn.body, X, scr.reference, est, cfg.dt, scr.expert_u, scr.sliding, scr.singular,
                  scr.terms, lo, hi)
    for b in range(lo, hi):
        if not _stepped(reset, active, b):
            copy_lane(est, est_saved, b)
            continue
        if scr.singular[b]:
            scr.bad[b] = True
        for j in range(6):
            scr.command[j, b] = scr.expert_u[j, b] if j < 5 else 0.0
            est.residual[j, b] = 0.0


def _is_rotor_plant(plant) -> bool:
    from quad_env.rotors import RotorParams

    return getattr(plant, "instance_class", None) is RotorParams


def _field(data, path):
    """The numba type of the field at ``path`` ("expert", "lanes.plant", ...) of a structref type
    (:class:`EnvRecords`, :class:`ExpertRecords`): fields of the structref, then of the records in it."""
    typ = data
    for name in path.split("."):
        typ = typ.field_dict[name] if isinstance(typ, types.StructRef) else typ.types[typ.fields.index(name)]
    return typ


def expert_phase(data, experts, reset, active, lo, hi):
    """Phase 3: the expert (nothing for the tracking environment's :class:`NoExpert`; the dry
    run of :func:`_rotor_expert_observe` on the rotor plant)."""


# The phase overloads below pick, by the types of the records, the phase's function and compile
# that function's own code as their implementation (quad_env._numba_cache.implementation; the
# rate phase keeps its small wrapper, which reads run-time flags of the config); those that do
# not use the expert take EnvRecords alone, so they compile once per plant.
@overload(expert_phase, jit_options=OVERLOAD_OPTIONS)
def _expert_phase(data, experts, reset, active, lo, hi):
    if getattr(_field(experts, "expert"), "instance_class", None) is NoExpert:
        return lambda data, experts, reset, active, lo, hi: None
    if _is_rotor_plant(_field(data, "lanes.plant")):
        def rotor_impl(data, experts, reset, active, lo, hi):
            _rotor_expert_observe(data, experts, reset, active, lo, hi)
        return implementation(_rotor_expert_observe, rotor_impl)

    def impl(data, experts, reset, active, lo, hi):
        _expert_lanes(data, experts, reset, active, lo, hi)
    return implementation(_expert_lanes, impl)


def command_phase(data, action, reset, active, lo, hi):
    """Phase 1: the commands of the stepped drones (:func:`_commands` on model (5),
    :func:`_rotor_commands` on the rotor plant; with an expert on the rotor plant,
    :func:`expert_command_phase` follows)."""


@overload(command_phase, jit_options=OVERLOAD_OPTIONS)
def _command_phase(data, action, reset, active, lo, hi):
    if not _is_rotor_plant(_field(data, "lanes.plant")):
        def impl(data, action, reset, active, lo, hi):
            _commands(data, action, reset, active, lo, hi)
        return implementation(_commands, impl)

    def rotor_impl(data, action, reset, active, lo, hi):
        _rotor_commands(data, action, reset, active, lo, hi)
    return implementation(_rotor_commands, rotor_impl)


def expert_command_phase(data, experts, reset, active, lo, hi):
    """Phase 1, after :func:`command_phase`: the expert with the residual on the rotor plant
    (:func:`_rotor_expert_commands`; nothing on model (5) or without an expert)."""


@overload(expert_command_phase, jit_options=OVERLOAD_OPTIONS)
def _expert_command_phase(data, experts, reset, active, lo, hi):
    if not _is_rotor_plant(_field(data, "lanes.plant")) or \
            getattr(_field(experts, "expert"), "instance_class", None) is NoExpert:
        return lambda data, experts, reset, active, lo, hi: None

    def impl(data, experts, reset, active, lo, hi):
        _rotor_expert_commands(data, experts, reset, active, lo, hi)
    return implementation(_rotor_expert_commands, impl)


def rate_phase(data, reset, active, lo, hi):
    """Phase 1, after the delay: the rate loop of :func:`_rate_loop` where the tracking env on
    the rotor plant takes thrust and body rates (nothing on model (5) or with an expert)."""


@overload(rate_phase, jit_options=OVERLOAD_OPTIONS)
def _rate_phase(data, reset, active, lo, hi):
    if not _is_rotor_plant(_field(data, "lanes.plant")):
        return lambda data, reset, active, lo, hi: None

    def impl(data, reset, active, lo, hi):
        if data.config.thrust_rates and not data.config.residual:  # (the residual env: an expert)
            _rate_loop(data, reset, active, lo, hi)
    return impl


# --------------------------------------------------------------------------------------
# The call
# --------------------------------------------------------------------------------------
#: The phases of :func:`env_blocks` that a ``clock`` times, in the order of a step
#: (scripts/env_cost.py's phase table; :data:`quad_env.benchmark.ENV_PHASES` names them).
CLOCK_PHASES = ("commands", "delay", "disturbance", "plant", "after_plant", "measure", "expert", "observe")


@intrinsic
def _cycle_counter(typingctx):
    """The processor's time-stamp counter (``llvm.readcyclecounter``)."""
    import llvmlite.ir as ir

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.readcyclecounter", fnty=ir.FunctionType(ir.IntType(64), []))
        return builder.call(fn, [])
    return types.uint64(), codegen


def clock_tick(clock, phase):
    """With a ``clock`` (uint64 array, one slot per :data:`CLOCK_PHASES` and one for the last
    reading): add the counter's cycles since the last tick to ``clock[phase]`` (phase -1: start).
    With ``clock=None`` (the environments' calls) nothing is compiled in."""


@overload(clock_tick, jit_options={"cache": True})
def _clock_tick(clock, phase):
    if isinstance(clock, (types.NoneType, types.Omitted)):
        return lambda clock, phase: None

    def impl(clock, phase):
        now = _cycle_counter()
        last = clock.shape[0] - 1
        if phase >= 0:
            clock[phase] += now - clock[last]
        clock[last] = now
    return impl


@jit
def env_blocks(blocks, block, reset, active, action, clock, data, helper):
    """Reset (``reset``) or step (``active``) the drones of the blocks of ``block`` drones that
    this thread claims from ``blocks`` (:func:`quad_env.parallel.claim_block`), in the
    environment ``data`` (:class:`EnvData`; module docstring). Run it on all blocks with
    :class:`quad_env.parallel.ServedBlocks` (or on one thread with a counter [0, n_blocks]),
    each thread with its own ``data``; ``helper`` is 0 for the calling thread, t >= 1 for
    helper thread t, which serves the next calls too (:func:`quad_env.parallel.next_call`).
    ``clock`` is ``None`` (the environments), or the table of time-stamp counts that
    :func:`clock_tick` fills between the phases (scripts/env_cost.py).

    ``data``'s scratch lanes and saved expert state are ``block`` drones wide, one set per
    thread: each block addresses them from its first drone on (:func:`quad_env.lanes.shifted`),
    so they stay in the cache while the thread runs its blocks, and only the drones' state,
    the outputs and the tables travel through memory, whatever N.

    The phases loop over the drones per row (state component, channel), the layout of the
    lane arrays, so that consecutive drones touch consecutive memory and the loops vectorise.
    The gather of each drone's rows of the reference table (:func:`_gather_reference`, into
    lanes that the expert, the reward terms and the observation read) goes drone by drone: a
    drone's table row is contiguous, and its two indices are found once (one row for all
    where every drone of the block is at the same sample). What the user gets drone-major (the
    observation, errors, commands) is written drone by drone at the end of its phase.
    The phases take ``data.records`` (:class:`EnvRecords`, one pointer), the expert's phases
    ``data.experts`` too (:class:`ExpertRecords`), and read the records they use from them:
    handed the records themselves, a call copies every field of every record (about a thousand
    values) whatever the phase reads, which made up a third of a single drone's step. The
    records' type does not depend on the expert, so the phases that take them alone compile
    once per plant; an environment with another expert or discretisation compiles its expert's
    phase and this loop only (what that saves: docs/PERFORMANCE.md, "Compiling").
    (The phase overloads are not inlined by numba, ``inline="always"``: tried so, the block
    loop's own loops after them did not run, as numba's IR inlining of
    :func:`controllers.kernels.control_lanes` once dropped the stores of the loops after it.)

    The phases are called from the block loop itself, not from a function per block: numba
    optimises and emits the machine code of every compiled function over everything it calls,
    so each level of calls between Python and the phases did that work again for the whole
    kernel when a configuration compiles (a block function and a wrapper without the clock were
    two such levels, a fifth of a first ``gym.make``'s compilation on a cold cache).
    """
    n = reset.shape[0]  # (the lane arrays may be wider: DroneBatch.width)
    records, experts = data.records, data.experts
    scratch, saved = records.scratch, experts.expert_saved
    moved = False
    call = current_call(blocks)
    ib = claim_block(blocks)
    while True:
        if ib < 0:  # this call's blocks are all claimed
            if moved:  # (moving a record updates the reference count of each of its arrays: once per call)
                records.scratch = scratch
                experts.expert_saved = saved
                moved = False
            call = next_call(blocks, helper, call)  # (a helper: the next call's number; else -1)
            if call < 0:
                break
            ib = claim_block(blocks)
            continue
        lo = ib * block
        hi = min(n, lo + block)
        if lo > 0:  # (block 0 uses them as they are)
            records.scratch = shifted(scratch, lo)
            experts.expert_saved = shifted(saved, lo)
            moved = True
        elif moved:  # (a helper's claim that came after the next call had started)
            records.scratch = scratch
            experts.expert_saved = saved
            moved = False
        cfg, lanes, out, scr = records.config, records.lanes, records.outputs, records.scratch
        clock_tick(clock, -1)
        # 1. resets, commands and the disturbance of the period
        any_reset = False
        for b in range(*lane_range(lo, hi)):
            scr.bad[b] = False
            scr.expert_ran[b] = False
            if reset[b]:
                any_reset = True
                _reset_lane(cfg, lanes, out, b)
        if any_reset:  # (most steps reset no drone of the block)
            _measure(records, reset, lo, hi)
        if cfg.residual:  # the expert's u that this call's commands start from, drone-major as handed out
            _expert_control(lanes, out, reset, False, lo, hi)
        command_phase(records, action, reset, active, lo, hi)
        expert_command_phase(records, experts, reset, active, lo, hi)
        clock_tick(clock, 0)
        _delay_and_apply(records, reset, active, lo, hi)
        rate_phase(records, reset, active, lo, hi)
        for b in range(*lane_range(lo, hi)):
            scr.stepped[b] = _stepped(reset, active, b)
            if not scr.stepped[b]:
                for j in range(6):
                    scr.command[j, b] = 0.0
        _command_variation(records, lo, hi)
        clock_tick(clock, 1)
        if cfg.disturbed:  # (without a disturbance, scr.disturbance holds the zeros it was made with)
            _disturbances(records, scr.stepped, lo, hi)
        clock_tick(clock, 2)
        # 2. the plant, for the stepped drones (the others are put back), and what follows it
        n_state = lanes.x.shape[0]
        for j in range(n_state):
            for b in range(*lane_range(lo, hi)):
                scr.last[j, b] = lanes.x[j, b]
        if cfg.shared_plant:  # one plant for all drones (no episode draws it): no per-drone parameter reads
            advance(cfg.plant, lanes.x, scr.command, scr.held, LaneDisturbance(scr.disturbance), cfg.n_sub, cfg.h,
                    scr.work, lo, hi)
        else:
            advance(lanes.plant, lanes.x, scr.command, scr.held, LaneDisturbance(scr.disturbance), cfg.n_sub, cfg.h,
                    scr.work, lo, hi)
        for j in range(n_state):
            for b in range(*lane_range(lo, hi)):
                if not scr.stepped[b]:
                    lanes.x[j, b] = scr.last[j, b]
        clock_tick(clock, 3)
        _after_plant(records, reset, active, lo, hi)
        clock_tick(clock, 4)
        _measure(records, scr.stepped, lo, hi)
        if not cfg.residual:
            for b in range(*lane_range(lo, hi)):
                if scr.stepped[b] and not scr.bad[b] and abs(lanes.tilt[b]) < SINGULAR_TOLERANCE:
                    scr.bad[b] = True
        clock_tick(clock, 5)
        # 3. the expert's next command on the new measurements
        expert_phase(records, experts, reset, active, lo, hi)
        if cfg.residual and any_reset:  # a reset drone's is the one of its first instant
            _expert_control(lanes, out, reset, True, lo, hi)
        clock_tick(clock, 6)
        # 4. observation and flags
        _observe(records, reset, active, lo, hi)
        clock_tick(clock, 7)
        block_done(blocks)
        ib = claim_block(blocks)
