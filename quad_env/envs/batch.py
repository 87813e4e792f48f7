"""The per-drone state of N drones and the two operations on it: reset rows, step all.

:class:`DroneBatch` owns the arrays described in :mod:`quad_env.envs.kernels`, allocated
once; :meth:`DroneBatch.reset_rows` writes drawn :class:`~quad_env.envs.episode.Episode`
rows and runs the compiled reset, :meth:`DroneBatch.step` runs the compiled step over the
active drones. The single environments hold a batch of one drone (serial kernels), the
vector environment a batch of N (parallel kernels). Output arrays are overwritten by each
call: callers copy what they hand out.
"""

from __future__ import annotations

import functools

import numpy as np

from quad_env.envs import kernels
from quad_env.envs.core import C_H, EnvParams, EnvTables, build_tables
from quad_env.envs.episode import Episode


class DroneBatch:
    """State arrays of ``n`` drones of one environment configuration."""

    def __init__(self, params: EnvParams, n: int, parallel: bool = False, tables: EnvTables | None = None):
        self.params = params
        self.tables = tables or build_tables(params)
        self.n = n = int(n)
        self.parallel = bool(parallel)
        t = self.tables
        k = t.n_terms
        s = t.cs0.size
        self.x = np.zeros((n, 12))
        self.meas = np.zeros((n, 12))
        self.cs = np.zeros((n, s))
        self.uexp = np.zeros((n, 6))
        self.aexp = np.zeros((n, 6))
        self.acmd_prev = np.zeros((n, 6))
        self.act_prev = np.zeros((n, 6))
        self.ubuf = np.zeros((n, params.action_delay + 1, 6))
        self.pp = np.tile(t.base_plant, (n, 1))
        self.d_off = np.zeros((n, 6))
        self.d_amp = np.zeros((n, 6, k))
        self.d_freq = np.zeros((n, 6, k))
        self.d_phase = np.zeros((n, 6, k))
        self.d_onset = np.full(n, -np.inf)
        self.d_shared = np.zeros(n, dtype=np.bool_)
        self.d_rot = np.zeros((n, 4, 6, k))
        self.key = np.zeros(n, dtype=np.uint64)
        self.step_count = np.zeros(n, dtype=np.int64)
        self.ref_idx = np.zeros(n, dtype=np.int64)
        self.status = np.zeros(n, dtype=np.int64)
        self.tilt = np.ones(n)
        self.plant_scales = np.ones((n, 3))
        # outputs
        self.obs = np.zeros((n, params.obs_size), dtype=np.float32)
        self.reward = np.zeros(n)
        self.terminated = np.zeros(n, dtype=np.bool_)
        self.truncated = np.zeros(n, dtype=np.bool_)
        self.diverged = np.zeros(n, dtype=np.bool_)
        self.err = np.zeros((n, 6))
        self.ctrl = np.zeros((n, 6))
        self.resacc = np.zeros((n, 6))
        self._all = np.ones(n, dtype=np.bool_)
        self._no_action = np.zeros((n, 6))
        if self.parallel and n > 1:
            import numba

            chunks = min(n, 4 * numba.get_num_threads())
            self._step_kernel = functools.partial(kernels.step_chunks, chunks)
            self._reset_kernel = functools.partial(kernels.reset_chunks, chunks)
        else:
            self._step_kernel = functools.partial(kernels.step_range, 0, n)
            self._reset_kernel = functools.partial(kernels.reset_range, 0, n)

    # ----------------------------------------------------------------------------------
    def write_episode(self, i: int, ep: Episode) -> None:
        """Store drone i's drawn episode (before :meth:`reset_rows` runs the kernel)."""
        self.ref_idx[i] = ep.reference_index
        self.x[i] = ep.initial_state
        self.pp[i] = ep.plant_vector
        self.plant_scales[i] = ep.plant_scales
        self.d_off[i] = ep.dist_offset
        self.d_amp[i] = ep.dist_amplitudes
        self.d_freq[i] = ep.dist_frequencies
        self.d_phase[i] = ep.dist_phases
        self.d_onset[i] = ep.dist_onset
        self.d_shared[i] = ep.dist_shared
        half = 0.5 * self.tables.cfg[C_H] * ep.dist_frequencies
        self.d_rot[i, 2] = np.cos(half)
        self.d_rot[i, 3] = np.sin(half)
        self.key[i] = np.uint64(ep.noise_key)

    def _arrays(self, action: np.ndarray) -> tuple:
        t = self.tables
        return (t.cfg, t.kind, t.cp, t.pn, t.cs0, t.ref_tables, self.ref_idx, t.dist_table, self.x, self.meas,
                self.cs, self.uexp, self.aexp, self.acmd_prev, self.act_prev, self.ubuf, self.pp, self.d_off,
                self.d_amp, self.d_freq, self.d_phase, self.d_onset, self.d_shared, self.d_rot, self.key,
                self.step_count, self.status, self.tilt, action, self.obs, self.reward, self.terminated,
                self.truncated, self.diverged, self.err, self.ctrl, self.resacc)

    def reset_rows(self, mask: np.ndarray | None = None) -> None:
        """Run the compiled reset for the drones in ``mask`` (all when None)."""
        rows = self._all if mask is None else mask
        self._reset_kernel(rows, *self._arrays(self._no_action))
        self.reward[rows] = 0.0
        self.terminated[rows] = False
        self.truncated[rows] = False
        self.diverged[rows] = False

    def step(self, action: np.ndarray, active: np.ndarray | None = None) -> None:
        """Run the compiled step with ``action`` (N, 6) float64 for the ``active`` drones."""
        self._step_kernel(self._all if active is None else active, *self._arrays(action))

    # ----------------------------------------------------------------------------------
    def reference_row(self, i: int) -> np.ndarray:
        """[Gamma_d, Gamma_d', Gamma_d''] of drone i at its current step."""
        k = min(int(self.step_count[i]), self.tables.ref_tables.shape[1] - 1)
        return self.tables.ref_tables[self.ref_idx[i], k]
