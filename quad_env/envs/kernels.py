"""Compiled reset and step of the tracking environments, one call per batch of drones.

One environment step of drone i, with nothing allocated per drone:

* phase A (:func:`_advance`): the commanded acceleration (expert + residual, or the
  agent's), u through the nominal G^-1 at the measured attitude, the action-delay buffer,
  the disturbance at the RK4 stage times, the plant (:func:`quad_env.simulator.advance_plant`),
  the safe box, the reward's error terms, and the noisy measurement of the new state;
* the expert's next command on that measurement: for ARPTNSMC lane-wise over blocks of
  :data:`BLOCK` drones (:func:`controllers.arptnsmc.arptnsmc_block`, SIMD over drones, whose
  lanes are independent and give the same numbers as one lane), otherwise per drone
  (:func:`controllers.dispatch.controller_step`);
* phase C (:func:`_finish`): the observation, the divergence penalty and the flags.

:func:`step_range` / :func:`reset_range` run drones ``lo <= i < hi`` serially (the single
environments call them with one drone); :func:`step_chunks` / :func:`reset_chunks` split
the batch into contiguous chunks and run them in parallel (``prange``). A chunk copies a
drone's rows into private work arrays, so the shared arrays are only read and written
element by element, never sliced into views (whose reference counts, shared by the
threads, would bounce between the cores). A drone gives bit-identical numbers whichever
chunk, thread, block or batch size steps it.

Shared arrays (N drones): ``x`` (N, 12) true state; ``meas`` (N, 12) measured state; ``cs``
(N, S) expert state; ``uexp`` (N, 6) the expert's u at the current instant and ``aexp``
(N, 6) = G(meas) uexp; ``acmd_prev``, ``act_prev`` (N, 6) previous commanded acceleration
and action; ``ubuf`` (N, D + 1, 6) delay ring buffer; ``pp`` (N, 16) plant; ``d_off`` (N, 6),
``d_amp``, ``d_freq``, ``d_phase`` (N, 6, K), ``d_onset`` (N,), ``d_shared`` (N,), ``d_rot``
(N, 4, 6, K) the per-drone sum of sinusoids (``d_shared``: the six channels are equal;
``d_rot``: see :func:`_disturbance`); ``key`` (N,) noise keys;
``step`` (N,) the control step k; ``ref_idx`` (N,); ``status`` (N,) (non-zero: the next step
terminates). Outputs: ``obs`` (N, obs_size) float32, ``reward`` (N,), ``terminated``,
``truncated``, ``diverged`` (N,) bool, ``err`` (N, 6) the true tracking error, ``ctrl`` (N, 6)
the u applied to the plant, ``resacc`` (N, 6) scale * action.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from controllers.activations import p2_scalar
from controllers.arptnsmc import AS_TILT, arptnsmc_block
from controllers.base import KIND_ARPTNSMC
from controllers.dispatch import controller_step
from quad_env.envs.core import (
    C_ATT_LIMIT,
    C_DELAY,
    C_DIST_MODE,
    C_DIV_LIMIT,
    C_DT,
    C_EXPERT_SCALE,
    C_H,
    C_HORIZON,
    C_NOISE,
    C_NOISE_ON,
    C_NSUB,
    C_OBS_CLIP,
    C_OFFSET,
    C_POS_LIMIT,
    C_RATE_LIMIT,
    C_REUSE_SLIDING,
    C_RESIDUAL,
    C_SCALE,
    C_SMOOTH,
    C_SPEED_LIMIT,
    C_SURFACE,
    C_WEIGHTS,
    OBS_ATTITUDE,
    OBS_ERROR,
    OBS_EXPERT,
    OBS_PREV_ACTION,
    OBS_RATE,
    OBS_REF_ACCEL,
    OBS_REF_VELOCITY,
    OBS_SLIDING,
    REF_ACCEL_OBS_SCALE,
)
from quad_env.envs.noise import step_normals
from quad_env.model import SINGULAR_TOLERANCE, input_gain_from_tilt_into, omega_bar_from_input
from quad_env.simulator import advance_plant

jit = numba.njit(cache=True, nogil=True, error_model="numpy")

SMOOTH_CLIP = 10.0  # |change of commanded acceleration| / smoothness_scale counted up to this
BLOCK = 32  # drones per lane-wise block of the ARPTNSMC expert
RESYNC_STEPS = 50  # steps between fresh evaluations of the rotated sines of a random disturbance


@jit
def _clip(v, c):
    if v != v:  # NaN never reaches an observation
        return 0.0
    if v > c:
        return c
    if v < -c:
        return -c
    return v


@jit
def _workspace(n_cs, n_sub):
    """Private work arrays of one chunk: xi, mi, csi, ue, ae, ppi, ref, q, g, u, ss, last, nz, work, dk."""
    return (np.empty(12), np.empty(12), np.empty(n_cs), np.empty(6), np.empty(6), np.empty(16), np.empty(18),
            np.empty(6), np.empty(6), np.empty(6), np.empty(6), np.empty(12), np.empty(12), np.empty((5, 12)),
            np.empty((n_sub, 3, 6)))


@jit
def _measure(cfg, key, k, xi, mi, nz):
    """mi = xi + std * n(key, k) (counter-based normals), or mi = xi without noise."""
    if cfg[C_NOISE_ON] > 0.5:
        step_normals(key, k, nz)
        for j in range(12):
            mi[j] = xi[j] + cfg[C_NOISE + j] * nz[j]
    else:
        for j in range(12):
            mi[j] = xi[j]


@jit
def _expert(kind, cp, pn, mi, t, ref, csi, dt, ue, ae, q, g, ss):
    """The expert's u (ue) and commanded acceleration ae = G(mi) ue (t: the tilt of mi);
    returns its status."""
    status = controller_step(kind, cp, pn, mi, ref, csi, dt, ue, ss, q, g)
    if status != 0:
        for j in range(6):
            ue[j] = 0.0
            ae[j] = 0.0
        return status
    input_gain_from_tilt_into(pn, t, g)
    for j in range(6):
        ae[j] = ue[j] * g[j]
    return 0


@jit
def _observe(i, cfg, residual, mi, ref, ae, ss, expert_ran, act_prev, obs):
    """Row i of the observation (layout OBS_* of quad_env.envs.core), clipped. ``ss`` is the
    sliding variable the expert computed on this measurement (``expert_ran``); when the
    expert is ARPTNSMC it is the s of (15) and is reused."""
    clip = cfg[C_OBS_CLIP]
    tp = cfg[C_SURFACE]
    alpha = cfg[C_SURFACE + 1]
    beta = cfg[C_SURFACE + 2]
    lam = cfg[C_SURFACE + 3]
    eps1 = cfg[C_SURFACE + 4]
    iota1 = cfg[C_SURFACE + 5]
    iota2 = cfg[C_SURFACE + 6]
    reuse = residual and expert_ran and cfg[C_REUSE_SLIDING] > 0.5
    for j in range(6):
        e = mi[j] - ref[j]
        de = mi[6 + j] - ref[6 + j]
        if reuse:
            s = ss[j]
        else:
            s = de + p2_scalar(e, tp, alpha, beta, lam, eps1, iota1, iota2)
        obs[i, OBS_ERROR + j] = _clip(e, clip)
        obs[i, OBS_RATE + j] = _clip(de, clip)
        obs[i, OBS_SLIDING + j] = _clip(s, clip)
        obs[i, OBS_REF_VELOCITY + j] = _clip(ref[6 + j], clip)
        obs[i, OBS_REF_ACCEL + j] = _clip(ref[12 + j] / REF_ACCEL_OBS_SCALE, clip)
        obs[i, OBS_PREV_ACTION + j] = act_prev[i, j]
        if residual:
            obs[i, OBS_EXPERT + j] = _clip((ae[j] - cfg[C_OFFSET + j]) / cfg[C_EXPERT_SCALE + j], clip)
    for j in range(3):
        obs[i, OBS_ATTITUDE + j] = _clip(mi[3 + j], clip)


@jit
def _load_reference(ref_tables, r, k, ref):
    for j in range(18):
        ref[j] = ref_tables[r, k, j]


@jit
def _disturbance(i, k, cfg, dist_table, d_off, d_amp, d_freq, d_phase, d_onset, d_shared, d_rot, dk):
    """delta at t_k + q h + {0, h/2, h} into dk (n_sub, 3, 6): the shared table, or drone i's
    sum of sinusoids ``offset + sum_m a_m sin(w_m t + phi_m)``, zero before its onset.

    The sines are carried from stage to stage by rotation: ``d_rot[i, 0]``, ``d_rot[i, 1]``
    hold sin and cos of ``w_m t + phi_m`` at the current step's start, ``d_rot[i, 2]``,
    ``d_rot[i, 3]`` the cos and sin of ``w_m h / 2``; every :data:`RESYNC_STEPS` steps (and at
    k = 0) they are evaluated afresh, so rounding never accumulates over more than that.
    """
    n_sub = dk.shape[0]
    if int(cfg[C_DIST_MODE]) == 1:
        for q in range(n_sub):
            for st in range(3):
                for j in range(6):
                    dk[q, st, j] = dist_table[k, q, st, j]
        return
    dt = cfg[C_DT]
    h = cfg[C_H]
    n_terms = d_amp.shape[2]
    channels = 1 if d_shared[i] else 6
    if k % RESYNC_STEPS == 0:
        t0 = k * dt
        for j in range(channels):
            for m in range(n_terms):
                theta = d_freq[i, j, m] * t0 + d_phase[i, j, m]
                d_rot[i, 0, j, m] = math.sin(theta)
                d_rot[i, 1, j, m] = math.cos(theta)
    for q in range(n_sub):
        for st in range(3):
            if st > 0:
                for j in range(channels):
                    for m in range(n_terms):
                        sn = d_rot[i, 0, j, m]
                        cn = d_rot[i, 1, j, m]
                        cw = d_rot[i, 2, j, m]
                        sw = d_rot[i, 3, j, m]
                        d_rot[i, 0, j, m] = sn * cw + cn * sw
                        d_rot[i, 1, j, m] = cn * cw - sn * sw
            t = k * dt + (q + 0.5 * st) * h
            if not (t >= d_onset[i]):
                for j in range(6):
                    dk[q, st, j] = 0.0
                continue
            for j in range(channels):
                acc = d_off[i, j]
                for m in range(n_terms):
                    acc += d_amp[i, j, m] * d_rot[i, 0, j, m]
                dk[q, st, j] = acc
            if channels == 1:
                for j in range(1, 6):
                    dk[q, st, j] = dk[q, st, 0]


@jit
def _finish(i, cfg, residual, expert_ran, bad, mi, ref, ae, ss, act_prev, obs, reward, terminated, truncated,
            diverged, status, step):
    """Phase C of a step (or reset): observation, divergence penalty, flags."""
    _observe(i, cfg, residual, mi, ref, ae, ss, expert_ran, act_prev, obs)
    if bad:
        reward[i] -= cfg[C_WEIGHTS + 6]
    status[i] = 1 if bad else 0
    terminated[i] = bad
    diverged[i] = bad
    truncated[i] = (not bad) and step[i] >= int(cfg[C_HORIZON])


@jit
def _advance(i, cfg, pn, ref_tables, ref_idx, dist_table, x, meas, uexp, aexp, acmd_prev, act_prev, ubuf, pp,
             d_off, d_amp, d_freq, d_phase, d_onset, d_shared, d_rot,
             key, step, status, tilt, action, reward, err, ctrl,
             resacc, xi, mi, ue, ae, ppi, ref, g, u, last, nz, work, dk):
    """Phase A of a step of drone i: command, delay, disturbance, plant, safe box, measurement.

    Writes x, meas, step, err, ctrl, resacc, acmd_prev, act_prev and the reward without the
    divergence penalty; leaves the new measurement in ``mi`` and the reference of step k + 1
    in ``ref``. Returns True when the drone diverged or left the safe box.
    """
    residual = cfg[C_RESIDUAL] > 0.5
    h = cfg[C_H]
    n_sub = dk.shape[0]
    k = step[i]
    for j in range(12):
        xi[j] = x[i, j]
        mi[j] = meas[i, j]
    for j in range(16):
        ppi[j] = pp[i, j]
    for j in range(6):
        ue[j] = uexp[i, j]
        ae[j] = aexp[i, j]
    bad = status[i] != 0
    # 1. commanded acceleration and u = G^-1(Gamma_1 measured) a_cmd with the nominal G
    t_meas = tilt[i]  # cos(phi) cos(theta) of the measurement, kept from the last measurement
    input_gain_from_tilt_into(pn, t_meas, g)
    if abs(t_meas) < SINGULAR_TOLERANCE:
        bad = True
        for j in range(6):
            g[j] = 1.0
    effort = 0.0
    smooth = 0.0
    for j in range(6):
        a = min(max(action[i, j], -1.0), 1.0)
        res = cfg[C_SCALE + j] * a
        if residual:
            u[j] = ue[j] + res / g[j]
            acmd = ae[j] + res
        else:
            acmd = cfg[C_OFFSET + j] + res
            u[j] = acmd / g[j]
        resacc[i, j] = res
        if k > 0:
            dsm = _clip((acmd - acmd_prev[i, j]) / cfg[C_SMOOTH + j], SMOOTH_CLIP)
            smooth += dsm * dsm
        effort += a * a
        acmd_prev[i, j] = acmd
        act_prev[i, j] = a
    # 2. action delay: a ring buffer of D + 1 commands; the first command is held until k = D
    delay = int(cfg[C_DELAY])
    if delay > 0:
        slot = k % (delay + 1)
        for j in range(6):
            ubuf[i, slot, j] = u[j]
        src = (k - delay) % (delay + 1) if k >= delay else 0
        for j in range(6):
            u[j] = ubuf[i, src, j]
    for j in range(6):
        ctrl[i, j] = u[j]
    # 3. disturbance and plant
    _disturbance(i, k, cfg, dist_table, d_off, d_amp, d_freq, d_phase, d_onset, d_shared, d_rot, dk)
    for j in range(12):
        last[j] = xi[j]
    ob = omega_bar_from_input(ppi, u)
    if advance_plant(ppi, xi, u, ob, h, dk, n_sub, work, cfg[C_DIV_LIMIT]) != 0:
        bad = True
        for j in range(12):
            xi[j] = last[j]
    k1 = k + 1
    step[i] = k1
    _load_reference(ref_tables, ref_idx[i], k1, ref)
    # 4. safe box on the true state; clipped errors for the reward
    pos_lim = cfg[C_POS_LIMIT]
    att_lim = cfg[C_ATT_LIMIT]
    spd_lim = cfg[C_SPEED_LIMIT]
    rate_lim = cfg[C_RATE_LIMIT]
    e_pos = 0.0
    e_att = 0.0
    e_vel = 0.0
    for j in range(6):
        e = xi[j] - ref[j]
        de = xi[6 + j] - ref[6 + j]
        err[i, j] = e
        lim = pos_lim if j < 3 else att_lim
        vlim = spd_lim if j < 3 else rate_lim
        if not (abs(e) <= lim) or not (abs(xi[6 + j]) <= vlim):
            bad = True
        ec = _clip(e, lim)
        dc = _clip(de, 2.0 * vlim)
        if j < 3:
            e_pos += ec * ec
        else:
            e_att += ec * ec
        e_vel += dc * dc
    reward[i] = (cfg[C_WEIGHTS] - cfg[C_WEIGHTS + 1] * math.sqrt(e_pos) - cfg[C_WEIGHTS + 2] * math.sqrt(e_att)
                 - cfg[C_WEIGHTS + 3] * math.sqrt(e_vel) - cfg[C_WEIGHTS + 4] * effort / 6.0
                 - cfg[C_WEIGHTS + 5] * smooth / 6.0)
    # 5. measurement of the new state
    _measure(cfg, key[i], k1, xi, mi, nz)
    tilt[i] = math.cos(mi[3]) * math.cos(mi[4])
    if not residual and not bad and abs(tilt[i]) < SINGULAR_TOLERANCE:
        bad = True
    for j in range(12):
        x[i, j] = xi[j]
        meas[i, j] = mi[j]
    return bad


@jit
def _gather_lane(i, lane, meas, ref_tables, ref_idx, step, cs, X, REF, CS):
    for j in range(12):
        X[j, lane] = meas[i, j]
    r = ref_idx[i]
    k = step[i]
    for j in range(18):
        REF[j, lane] = ref_tables[r, k, j]
    for j in range(cs.shape[1]):
        CS[j, lane] = cs[i, j]


@jit
def _process(lo, hi, reset, mask, cfg, kind, cp, pn, cs0, ref_tables, ref_idx, dist_table, x, meas, cs, uexp,
             aexp, acmd_prev, act_prev, ubuf, pp, d_off, d_amp, d_freq, d_phase, d_onset, d_shared, d_rot, key, step,
             status, tilt, action, obs, reward, terminated, truncated, diverged, err, ctrl, resacc):
    """Reset (``reset``) or step the drones lo <= i < hi selected by ``mask``, serially.

    Drones are taken in blocks of :data:`BLOCK` lanes. Phase A (per drone) advances the
    plant and measures; the expert then runs on the measurements, lane-wise over the block
    for ARPTNSMC (:func:`controllers.arptnsmc.arptnsmc_block`, whose lanes are independent
    and bit-identical to its one-lane result) or per drone otherwise; phase C (per drone)
    observes and completes the reward.
    """
    residual = cfg[C_RESIDUAL] > 0.5
    lanewise = residual and kind == KIND_ARPTNSMC
    n_cs = cs.shape[1]
    n_sub = int(cfg[C_NSUB])
    dt = cfg[C_DT]
    xi, mi, csi, ue, ae, ppi, ref, q, g, u, ss, last, nz, work, dk = _workspace(n_cs, n_sub)
    cpl = cp.copy()  # private copies: the controllers slice their parameter vectors
    pnl = pn.copy()
    xb = np.empty(12 * BLOCK)
    refb = np.empty(18 * BLOCK)
    csb = np.empty(n_cs * BLOCK)
    ub = np.empty(6 * BLOCK)
    sb = np.empty(6 * BLOCK)
    lanes = np.empty(BLOCK, dtype=np.int64)
    bad = np.zeros(BLOCK, dtype=np.bool_)
    ran = np.zeros(BLOCK, dtype=np.bool_)
    sl = np.zeros((BLOCK, 6))
    for blo in range(lo, hi, BLOCK):
        bhi = min(blo + BLOCK, hi)
        # phase A
        for i in range(blo, bhi):
            if not mask[i]:
                continue
            b = i - blo
            ran[b] = False
            if reset:
                step[i] = 0
                for j in range(n_cs):
                    cs[i, j] = cs0[j]
                for j in range(6):
                    acmd_prev[i, j] = 0.0
                    act_prev[i, j] = 0.0
                    ctrl[i, j] = 0.0
                    resacc[i, j] = 0.0
                    uexp[i, j] = 0.0
                    aexp[i, j] = 0.0
                for r in range(ubuf.shape[1]):
                    for j in range(6):
                        ubuf[i, r, j] = 0.0
                for j in range(12):
                    xi[j] = x[i, j]
                _load_reference(ref_tables, ref_idx[i], 0, ref)
                _measure(cfg, key[i], 0, xi, mi, nz)
                tilt[i] = math.cos(mi[3]) * math.cos(mi[4])
                for j in range(12):
                    meas[i, j] = mi[j]
                for j in range(6):
                    err[i, j] = xi[j] - ref[j]
                reward[i] = 0.0
                bad[b] = False
            else:
                bad[b] = _advance(i, cfg, pnl, ref_tables, ref_idx, dist_table, x, meas, uexp, aexp, acmd_prev,
                                  act_prev, ubuf, pp, d_off, d_amp, d_freq, d_phase, d_onset, d_shared, d_rot,
                                  key, step,
                                  status, tilt, action, reward, err, ctrl, resacc, xi, mi, ue, ae, ppi, ref, g, u, last,
                                  nz, work, dk)
        # the expert on the new measurements
        if residual:
            n_lanes = 0
            for i in range(blo, bhi):
                if mask[i] and not bad[i - blo]:
                    if lanewise:
                        lanes[n_lanes] = i
                        n_lanes += 1
                    else:
                        for j in range(12):
                            mi[j] = meas[i, j]
                        for j in range(n_cs):
                            csi[j] = cs[i, j]
                        _load_reference(ref_tables, ref_idx[i], step[i], ref)
                        if _expert(kind, cpl, pnl, mi, tilt[i], ref, csi, dt, ue, ae, q, g, ss) != 0:
                            bad[i - blo] = True
                        else:
                            ran[i - blo] = True
                            for j in range(n_cs):
                                cs[i, j] = csi[j]
                        for j in range(6):
                            uexp[i, j] = ue[j]
                            aexp[i, j] = ae[j]
                        for j in range(6):
                            sl[i - blo, j] = ss[j]  # its sliding variable, for phase C
            if n_lanes > 0:
                X = xb[:12 * n_lanes].reshape((12, n_lanes))
                REF = refb[:18 * n_lanes].reshape((18, n_lanes))
                CS = csb[:n_cs * n_lanes].reshape((n_cs, n_lanes))
                U = ub[:6 * n_lanes].reshape((6, n_lanes))
                S = sb[:6 * n_lanes].reshape((6, n_lanes))
                for lane in range(n_lanes):
                    _gather_lane(lanes[lane], lane, meas, ref_tables, ref_idx, step, cs, X, REF, CS)
                arptnsmc_block(cpl, pnl, X, REF, CS, dt, U, S)
                for lane in range(n_lanes):
                    i = lanes[lane]
                    if not (abs(CS[AS_TILT, lane]) >= SINGULAR_TOLERANCE):
                        bad[i - blo] = True
                        for j in range(6):
                            uexp[i, j] = 0.0
                            aexp[i, j] = 0.0
                        continue
                    ran[i - blo] = True
                    for j in range(n_cs):
                        cs[i, j] = CS[j, lane]
                    input_gain_from_tilt_into(pnl, tilt[i], g)
                    for j in range(6):
                        uexp[i, j] = U[j, lane]
                        aexp[i, j] = U[j, lane] * g[j]
                        sl[i - blo, j] = S[j, lane]
        # phase C
        for i in range(blo, bhi):
            if not mask[i]:
                continue
            b = i - blo
            for j in range(12):
                mi[j] = meas[i, j]
            for j in range(6):
                ae[j] = aexp[i, j]
                ss[j] = sl[b, j]
            _load_reference(ref_tables, ref_idx[i], step[i], ref)
            _finish(i, cfg, residual, ran[b], bad[b], mi, ref, ae, ss, act_prev, obs, reward, terminated,
                    truncated, diverged, status, step)


@jit
def step_range(lo, hi, active, cfg, kind, cp, pn, cs0, ref_tables, ref_idx, dist_table, x, meas, cs, uexp,
               aexp, acmd_prev, act_prev, ubuf, pp, d_off, d_amp, d_freq, d_phase, d_onset, d_shared, d_rot, key, step,
               status, tilt, action, obs, reward, terminated, truncated, diverged, err, ctrl, resacc):
    """Step the active drones lo <= i < hi, serially."""
    _process(lo, hi, False, active, cfg, kind, cp, pn, cs0, ref_tables, ref_idx, dist_table, x, meas, cs, uexp,
             aexp, acmd_prev, act_prev, ubuf, pp, d_off, d_amp, d_freq, d_phase, d_onset, d_shared, d_rot, key, step,
             status, tilt, action, obs, reward, terminated, truncated, diverged, err, ctrl, resacc)


@jit
def reset_range(lo, hi, mask, cfg, kind, cp, pn, cs0, ref_tables, ref_idx, dist_table, x, meas, cs, uexp,
                aexp, acmd_prev, act_prev, ubuf, pp, d_off, d_amp, d_freq, d_phase, d_onset, d_shared, d_rot, key, step,
                status, tilt, action, obs, reward, terminated, truncated, diverged, err, ctrl, resacc):
    """Start the episodes of the masked drones lo <= i < hi (x, plant, disturbance, key written)."""
    _process(lo, hi, True, mask, cfg, kind, cp, pn, cs0, ref_tables, ref_idx, dist_table, x, meas, cs, uexp,
             aexp, acmd_prev, act_prev, ubuf, pp, d_off, d_amp, d_freq, d_phase, d_onset, d_shared, d_rot, key, step,
             status, tilt, action, obs, reward, terminated, truncated, diverged, err, ctrl, resacc)


@numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def step_chunks(n_chunks, active, cfg, kind, cp, pn, cs0, ref_tables, ref_idx, dist_table, x, meas, cs, uexp,
                aexp, acmd_prev, act_prev, ubuf, pp, d_off, d_amp, d_freq, d_phase, d_onset, d_shared, d_rot, key, step,
                status, tilt, action, obs, reward, terminated, truncated, diverged, err, ctrl, resacc):
    """:func:`step_range` on ``n_chunks`` contiguous chunks of the drones, in parallel."""
    n = x.shape[0]
    for c in numba.prange(n_chunks):
        _process(c * n // n_chunks, (c + 1) * n // n_chunks, False, active, cfg, kind, cp, pn, cs0, ref_tables,
                 ref_idx, dist_table, x, meas, cs, uexp, aexp, acmd_prev, act_prev, ubuf, pp, d_off, d_amp, d_freq,
                 d_phase, d_onset, d_shared, d_rot, key, step, status, tilt, action, obs, reward, terminated, truncated,
                 diverged, err, ctrl, resacc)


@numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def reset_chunks(n_chunks, mask, cfg, kind, cp, pn, cs0, ref_tables, ref_idx, dist_table, x, meas, cs, uexp,
                 aexp, acmd_prev, act_prev, ubuf, pp, d_off, d_amp, d_freq, d_phase, d_onset, d_shared, d_rot,
                 key, step,
                 status, tilt, action, obs, reward, terminated, truncated, diverged, err, ctrl, resacc):
    """:func:`reset_range` on ``n_chunks`` contiguous chunks of the drones, in parallel."""
    n = x.shape[0]
    for c in numba.prange(n_chunks):
        _process(c * n // n_chunks, (c + 1) * n // n_chunks, True, mask, cfg, kind, cp, pn, cs0, ref_tables,
                 ref_idx, dist_table, x, meas, cs, uexp, aexp, acmd_prev, act_prev, ubuf, pp, d_off, d_amp, d_freq,
                 d_phase, d_onset, d_shared, d_rot, key, step, status, tilt, action, obs, reward, terminated, truncated,
                 diverged, err, ctrl, resacc)
